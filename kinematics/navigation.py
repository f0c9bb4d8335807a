"""Per-sample dead reckoning: the planar model and a GPS-aided 3-D strapdown.

Both work in a local NED frame about a home point (m), with plain floats.

- :class:`PlanarDeadReckoner` (MIT 2.017 section 9.4): heading from the attitude
  estimate, forward speed ``U`` (and lateral ``V`` when known) from the speed
  sensor; each GPS fix restarts it at the fix, and without fixes it runs free.
- :class:`StrapdownNavigator`: ``dv_N/dt = [NB] f_B + g_N``, ``dp_N/dt = v_N``,
  corrected at each GPS fix by a small complementary filter on position and
  velocity (gains ``k_pos``, ``k_vel``) that also learns a navigation-frame
  acceleration bias (``k_bias``); free-running without fixes.

These classes are the reference. ``_navigation.c`` has both in C, with the same
attributes and methods and the same arithmetic to the bit; :func:`planar_dead_reckoner`
and :func:`strapdown_navigator` give the compiled ones where pip built them
(:data:`COMPILED`; ``MAVKIN_PURE_PYTHON=1`` forces the reference).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .deadreckoning import STANDARD_GRAVITY, planar_step

try:
    from ._navigation import Planar as _Planar
    from ._navigation import Strapdown as _Strapdown
except ImportError:  # built without a C compiler: the reference runs
    _Planar = _Strapdown = None

COMPILED = _Planar is not None and os.environ.get("MAVKIN_PURE_PYTHON") != "1"


class PlanarDeadReckoner:
    def __init__(self) -> None:
        self.x = self.y = 0.0
        self.started = False
        self.t: float | None = None

    def restart(self, north: float, east: float, t: float) -> None:
        self.x, self.y = north, east
        self.started = True
        self.t = t

    def step(
        self, t: float, heading: float, u: float, v: float = 0.0, yaw_rate: float = 0.0
    ) -> None:
        """Advance to ``t`` with heading (rad), speeds (m/s) and yaw rate (rad/s) at ``t``."""
        if not self.started:
            return
        dt = t - self.t if self.t is not None else 0.0
        self.t = t
        if dt <= 0.0 or dt > 5.0:
            return
        # start-of-step heading so that the exact arc ends at ``heading``
        self.x, self.y, _ = planar_step(self.x, self.y, heading - yaw_rate * dt, u, v, yaw_rate, dt)


@dataclass
class StrapdownSettings:
    k_pos: float = 0.3  # fraction of the position error removed per fix
    k_vel: float = 0.3  # fraction of the velocity error removed per fix
    k_pos_vel: float = 0.1  # 1/s: velocity correction from the position error
    k_bias: float = 0.002  # 1/s^2: acceleration bias learnt from the position error
    gravity: float = STANDARD_GRAVITY
    max_dt: float = 0.5


class StrapdownNavigator:
    def __init__(self, settings: StrapdownSettings | None = None) -> None:
        self.settings = settings or StrapdownSettings()
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.bias = [0.0, 0.0, 0.0]
        self.started = False
        self.t: float | None = None
        self._a_prev: tuple[float, float, float] | None = None

    def start(self, p, v, t: float) -> None:
        self.p = list(p)
        self.v = list(v)
        self.started = True
        self.t = t
        self._a_prev = None

    def step(self, t: float, q, f_b) -> None:
        """Advance to ``t`` with attitude ``q`` ([NB] = R(q)) and specific force ``f_b`` (m/s^2)."""
        if not self.started:
            return
        dt = t - self.t if self.t is not None else 0.0
        self.t = t
        w, x, y, z = q
        fx, fy, fz = f_b
        # a_N = [NB] f_B + g - bias; [NB] = [BN]^T
        ax = (
            (w * w + x * x - y * y - z * z) * fx
            + 2 * (x * y - w * z) * fy
            + 2 * (x * z + w * y) * fz
        )
        ay = (
            2 * (x * y + w * z) * fx
            + (w * w - x * x + y * y - z * z) * fy
            + 2 * (y * z - w * x) * fz
        )
        az = (
            2 * (x * z - w * y) * fx
            + 2 * (y * z + w * x) * fy
            + (w * w - x * x - y * y + z * z) * fz
        )
        a = (ax - self.bias[0], ay - self.bias[1], az + self.settings.gravity - self.bias[2])
        if dt <= 0.0 or dt > self.settings.max_dt:
            self._a_prev = a
            return
        ap = self._a_prev or a
        self._a_prev = a
        p, v = self.p, self.v
        for i in range(3):
            vn = v[i] + 0.5 * (a[i] + ap[i]) * dt
            p[i] += 0.5 * (v[i] + vn) * dt
            v[i] = vn

    def correct(self, p_fix, v_fix, dt_since_last: float) -> None:
        """Blend in a GPS fix (NED position, and velocity or None)."""
        s = self.settings
        if not self.started:
            self.start(p_fix, v_fix or (0.0, 0.0, 0.0), self.t or 0.0)
            return
        for i in range(3):
            e = p_fix[i] - self.p[i]
            self.p[i] += s.k_pos * e
            self.v[i] += s.k_pos_vel * e
            self.bias[i] -= s.k_bias * e
            if v_fix is not None:
                self.v[i] += s.k_vel * (v_fix[i] - self.v[i])


def planar_dead_reckoner() -> PlanarDeadReckoner:
    """The planar dead reckoner: compiled where built (:data:`COMPILED`)."""
    return _Planar() if COMPILED else PlanarDeadReckoner()


def strapdown_navigator(settings: StrapdownSettings | None = None) -> StrapdownNavigator:
    """The strapdown: compiled where built (:data:`COMPILED`). The compiled one reads the
    settings' gains once, here; the reference reads them at each step."""
    settings = settings or StrapdownSettings()
    return _Strapdown(settings) if COMPILED else StrapdownNavigator(settings)
