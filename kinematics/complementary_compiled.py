"""The complementary filter with its per-sample update compiled (``_complementary.c``).

:class:`~mavkin.kinematics.complementary.ComplementaryFilter` is the reference; this is
the same filter with :meth:`update` one C call (``bench/estimator.py`` measures both),
and the velocity match's loop over the IMU history (``scan_window``) in C. What happens
once in a while stays the reference's own Python: alignment from the sensors, the rest
of GPS velocity matching (:mod:`.velocitymatch`) and the accelerometer-bias Kalman
update (:mod:`.accelbias`), reading and writing the kernel's state through the
attributes below; that update's arithmetic is compiled too (:mod:`.accelbias_kf`, by
Cython). The two agree to the last bit (``tests/test_complementary_compiled.py``).

Where the extension was not built (no C compiler when pip installed mavkin), or with
``MAVKIN_PURE_PYTHON=1`` in the environment, :func:`complementary_filter` gives the
reference. One difference: the compiled filter reads its settings when it is made or
reset, except ``declination``, read every sample as the reference does; the reference
reads every setting every sample.
"""

from __future__ import annotations

import os

from .accelbias import AccelBias
from .complementary import ComplementaryFilter, ComplementarySettings

try:
    from ._complementary import Kernel as _Kernel
    from ._complementary import scan_window as _scan_window
except ImportError:  # built without a C compiler: the reference runs
    _Kernel = _scan_window = None

COMPILED = _Kernel is not None and os.environ.get("MAVKIN_PURE_PYTHON") != "1"


def _kernel_attr(name: str, doc: str) -> property:
    """An attribute of the Python filter that is the kernel's."""

    def get(self):
        return getattr(self._k, name)

    def set_(self, value) -> None:
        setattr(self._k, name, value)

    return property(get, set_, doc=doc)


class _KernelAccelBias(AccelBias):
    """:class:`AccelBias` whose per-sample state (what :meth:`compensate` and
    :meth:`step` keep) is the kernel's: the per-fix update reads and resets it there."""

    started = _kernel_attr("ab_started", "the estimate runs")
    applied = _kernel_attr("applied", "m/s^2, body: what the filter subtracts")
    _raw_prev = _kernel_attr("raw_prev", "the last IMU sample unlike the one before")
    _repeats = _kernel_attr("repeats", "samples since, all alike")
    _spin = _kernel_attr("spin", "rad/s, the fastest body rate since the last fix")
    _dphi = _kernel_attr("dphi", "nav, rad: the filter's own turning since the last fix")
    _gyro_var = _kernel_attr("gyro_var", "rad^2: the gyro noise's share of phi since then")

    def __init__(self, settings: ComplementarySettings, kernel) -> None:
        self._k = kernel
        super().__init__(settings)


class CompiledComplementaryFilter(ComplementaryFilter):
    """:class:`ComplementaryFilter` with the same interface and numbers, its
    ``update(t, gyro, accel, mag=None, vel_ned=None, acc_ned=None)`` in C."""

    q = _kernel_attr("q", "our attitude, [w, x, y, z] ([NB] = R(q))")
    bias = _kernel_attr("bias", "rad/s, body: the gyro bias")
    t = _kernel_attr("t", "s, the last sample's time (None before the first)")
    t0 = _kernel_attr("t0", "s, the first aligned sample's (None before)")
    _gyro_prev = _kernel_attr("gyro_prev", "the gyro sample before (None before the first)")
    _have_mag = _kernel_attr("have_mag", "a magnetometer sample has been seen")
    _gps_he_t = _kernel_attr("gps_he_t", "s, of the last heading error from the GPS")
    _gps_he_mean = _kernel_attr("gps_he_mean", "rad, their running mean")
    _e_gps = _kernel_attr("e_gps", "the last velocity match's tilt error (nav, rad)")
    _e_gps_t = _kernel_attr("e_gps_t", "s, its time")
    _e_gps_w = _kernel_attr("e_gps_w", "its weight, 0..1")
    _dt = _kernel_attr("dt", "s, the last IMU interval")

    def reset(self) -> None:
        k = self._k = _Kernel(self.settings)
        super().reset()  # the reference's state, the kernel's part through the attributes
        self._ab = _KernelAccelBias(self.settings, k)
        self._vm.scan = _scan_window  # the velocity match's loop over the IMU history
        # the rare paths are the reference's own methods
        k.bind(self.diag, self._vm, self._gather_alignment, self._long_gap)
        # the kernel's own method: a sample is one C call, with no Python frame
        self.update = k.update


def complementary_filter(
    settings: ComplementarySettings | None = None,
) -> ComplementaryFilter | CompiledComplementaryFilter:
    """The complementary filter: compiled where built (:data:`COMPILED`), else the
    reference."""
    return CompiledComplementaryFilter(settings) if COMPILED else ComplementaryFilter(settings)
