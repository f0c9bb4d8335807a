"""Gyro-only attitude propagators, one per parameterisation, per sample (plain floats).

The same gyro samples integrated four ways side by side, so that each set's
behaviour is visible: the quaternion with the exact exponential step, the
DCM with the Rodrigues step and Premerlani-Bizard renormalisation, the MRP
with RK4 on Schaub eq. (3.163) and shadow switching, and the 3-2-1 Euler
angles with RK4 on ``dE/dt = B(E) w`` (Schaub eq. 3.57), which is singular at
pitch +-90 deg: within ``euler_singular_deg`` of it the Euler propagator flags
the singularity, stops, and re-initialises from the quaternion propagator once
pitch is back below ``euler_resume_deg``.

Body rates in rad/s (FRD), time in s. Each step uses the trapezoid of two
successive samples as the constant rate over the interval.

:class:`GyroPropagators` is the reference; :func:`gyro_propagators` gives the same four
compiled (``_propagators.c``: 1.5 us a sample instead of 15-17, ``bench/estimator.py``)
where the extension was built, the reference elsewhere. ``COMPILED`` says which;
``MAVKIN_PURE_PYTHON=1`` in the environment picks the reference anyway.
"""

from __future__ import annotations

import math
import os

from .scalar import attitude_to_quat, quat_step, quat_to_attitude

try:
    from ._propagators import Propagators as _Kernel
except ImportError:  # built without a C compiler: the reference runs
    _Kernel = None

COMPILED = _Kernel is not None and os.environ.get("MAVKIN_PURE_PYTHON") != "1"


class QuaternionPropagator:
    name = "quat"

    def __init__(self, q) -> None:
        self.q = list(q)

    def step(self, wx: float, wy: float, wz: float, dt: float) -> None:
        self.q = quat_step(self.q, wx, wy, wz, dt)

    def quat(self) -> list[float]:
        return self.q if self.q[0] >= 0 else [-v for v in self.q]


class DcmPropagator:
    """``[BN]`` as 9 floats (row-major), Rodrigues step ``[B'N] = exp(-[w~] dt) [BN]``."""

    name = "dcm"

    def __init__(self, q) -> None:
        w, x, y, z = q
        self.c = [
            w * w + x * x - y * y - z * z, 2 * (x * y + w * z), 2 * (x * z - w * y),
            2 * (x * y - w * z), w * w - x * x + y * y - z * z, 2 * (y * z + w * x),
            2 * (x * z + w * y), 2 * (y * z - w * x), w * w - x * x - y * y + z * z,
        ]  # fmt: skip

    def step(self, wx: float, wy: float, wz: float, dt: float) -> None:
        ax, ay, az = wx * dt, wy * dt, wz * dt
        th2 = ax * ax + ay * ay + az * az
        if th2 < 1e-10:
            s, k = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
        else:
            th = math.sqrt(th2)
            s, k = math.sin(th) / th, (1.0 - math.cos(th)) / th2
        # R = I - s [a~] + k [a~]^2, [a~]^2 = a a^T - th2 I
        r00 = 1.0 + k * (ax * ax - th2)
        r11 = 1.0 + k * (ay * ay - th2)
        r22 = 1.0 + k * (az * az - th2)
        r01 = s * az + k * ax * ay
        r10 = -s * az + k * ax * ay
        r02 = -s * ay + k * ax * az
        r20 = s * ay + k * ax * az
        r12 = s * ax + k * ay * az
        r21 = -s * ax + k * ay * az
        c = self.c
        n = [
            r00 * c[0] + r01 * c[3] + r02 * c[6], r00 * c[1] + r01 * c[4] + r02 * c[7], r00 * c[2] + r01 * c[5] + r02 * c[8],
            r10 * c[0] + r11 * c[3] + r12 * c[6], r10 * c[1] + r11 * c[4] + r12 * c[7], r10 * c[2] + r11 * c[5] + r12 * c[8],
            r20 * c[0] + r21 * c[3] + r22 * c[6], r20 * c[1] + r21 * c[4] + r22 * c[7], r20 * c[2] + r21 * c[5] + r22 * c[8],
        ]  # fmt: skip
        # Premerlani-Bizard renormalisation of rows 0 and 1, row 2 = r0 x r1
        e = n[0] * n[3] + n[1] * n[4] + n[2] * n[5]
        a0 = [n[0] - 0.5 * e * n[3], n[1] - 0.5 * e * n[4], n[2] - 0.5 * e * n[5]]
        a1 = [n[3] - 0.5 * e * n[0], n[4] - 0.5 * e * n[1], n[5] - 0.5 * e * n[2]]
        a2 = [
            a0[1] * a1[2] - a0[2] * a1[1],
            a0[2] * a1[0] - a0[0] * a1[2],
            a0[0] * a1[1] - a0[1] * a1[0],
        ]
        out = []
        for r in (a0, a1, a2):
            f = 0.5 * (3.0 - (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]))
            out.extend((r[0] * f, r[1] * f, r[2] * f))
        self.c = out

    def quat(self) -> list[float]:
        c = self.c
        tr = c[0] + c[4] + c[8]
        t = (1.0 + tr, 1.0 + 2 * c[0] - tr, 1.0 + 2 * c[4] - tr, 1.0 + 2 * c[8] - tr)
        m = max(range(4), key=t.__getitem__)
        r = 0.5 / math.sqrt(t[m])  # Sheppard: divide row m of 4 b b^T by 4 |b_m|
        if m == 0:
            q = [t[0], c[5] - c[7], c[6] - c[2], c[1] - c[3]]
        elif m == 1:
            q = [c[5] - c[7], t[1], c[1] + c[3], c[6] + c[2]]
        elif m == 2:
            q = [c[6] - c[2], c[1] + c[3], t[2], c[5] + c[7]]
        else:
            q = [c[1] - c[3], c[6] + c[2], c[5] + c[7], t[3]]
        q = [v * r for v in q]
        return q if q[0] >= 0 else [-v for v in q]


class MrpPropagator:
    """MRP with RK4 on ``ds/dt = 1/4 ((1 - s.s) I + 2 [s~] + 2 s s^T) w``; shadow set when ``|s| > 1``."""

    name = "mrp"

    def __init__(self, q) -> None:
        w, x, y, z = q if q[0] >= 0 else [-v for v in q]
        self.s = [x / (1 + w), y / (1 + w), z / (1 + w)]
        self.switches = 0

    @staticmethod
    def _rate(s0, s1, s2, wx, wy, wz):
        n2 = s0 * s0 + s1 * s1 + s2 * s2
        sw = s0 * wx + s1 * wy + s2 * wz
        a = 1.0 - n2
        return (
            0.25 * (a * wx + 2 * (s1 * wz - s2 * wy) + 2 * s0 * sw),
            0.25 * (a * wy + 2 * (s2 * wx - s0 * wz) + 2 * s1 * sw),
            0.25 * (a * wz + 2 * (s0 * wy - s1 * wx) + 2 * s2 * sw),
        )

    def step(self, wx: float, wy: float, wz: float, dt: float) -> None:
        s0, s1, s2 = self.s
        f = self._rate
        k1 = f(s0, s1, s2, wx, wy, wz)
        h = 0.5 * dt
        k2 = f(s0 + h * k1[0], s1 + h * k1[1], s2 + h * k1[2], wx, wy, wz)
        k3 = f(s0 + h * k2[0], s1 + h * k2[1], s2 + h * k2[2], wx, wy, wz)
        k4 = f(s0 + dt * k3[0], s1 + dt * k3[1], s2 + dt * k3[2], wx, wy, wz)
        c = dt / 6.0
        s0 += c * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        s1 += c * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        s2 += c * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        n2 = s0 * s0 + s1 * s1 + s2 * s2
        if n2 > 1.0:
            s0, s1, s2 = -s0 / n2, -s1 / n2, -s2 / n2
            self.switches += 1
        self.s = [s0, s1, s2]

    def quat(self) -> list[float]:
        s0, s1, s2 = self.s
        n2 = s0 * s0 + s1 * s1 + s2 * s2
        d = 1.0 / (1.0 + n2)
        return [(1.0 - n2) * d, 2 * s0 * d, 2 * s1 * d, 2 * s2 * d]


class Euler321Propagator:
    """3-2-1 Euler angles by RK4 on ``dE/dt = B(E) w``; honest about pitch +-90 deg.

    ``singular`` is True while the propagator is stopped near the singularity;
    ``singular_events`` counts how often that happened; ``quat()`` is None then.
    """

    name = "euler321"

    def __init__(self, q, singular_deg: float = 85.0, resume_deg: float = 80.0) -> None:
        self.roll, self.pitch, self.yaw = quat_to_attitude(*q)
        self.limit = math.radians(singular_deg)
        self.resume = math.radians(resume_deg)
        self.singular = abs(self.pitch) > self.limit
        self.singular_events = 0
        self.reinits = 0

    @staticmethod
    def _rate(roll, pitch, p, q, r):
        sr, cr = math.sin(roll), math.cos(roll)
        cp = math.cos(pitch)
        yaw_dot = (sr * q + cr * r) / cp
        return p + math.sin(pitch) * yaw_dot, cr * q - sr * r, yaw_dot

    def step(self, p: float, q: float, r: float, dt: float, reference_quat=None) -> None:
        if self.singular:
            if reference_quat is not None:
                roll, pitch, yaw = quat_to_attitude(*reference_quat)
                if abs(pitch) < self.resume:
                    self.roll, self.pitch, self.yaw = roll, pitch, yaw
                    self.singular = False
                    self.reinits += 1
            return
        f = self._rate
        ro, pi, ya = self.roll, self.pitch, self.yaw
        k1 = f(ro, pi, p, q, r)
        h = 0.5 * dt
        k2 = f(ro + h * k1[0], pi + h * k1[1], p, q, r)
        k3 = f(ro + h * k2[0], pi + h * k2[1], p, q, r)
        k4 = f(ro + dt * k3[0], pi + dt * k3[1], p, q, r)
        c = dt / 6.0
        ro += c * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        pi += c * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        ya += c * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        if abs(pi) > self.limit:
            self.singular = True
            self.singular_events += 1
            return
        self.roll = (ro + math.pi) % (2 * math.pi) - math.pi
        self.pitch = pi
        self.yaw = (ya + math.pi) % (2 * math.pi) - math.pi

    def quat(self) -> list[float] | None:
        if self.singular:
            return None
        return attitude_to_quat(self.roll, self.pitch, self.yaw)


class GyroPropagators:
    """The four propagators, seeded from one attitude and stepped with the same samples."""

    def __init__(self, q) -> None:
        self.reset(q)

    def reset(self, q) -> None:
        self.quaternion = QuaternionPropagator(q)
        self.dcm = DcmPropagator(q)
        self.mrp = MrpPropagator(q)
        self.euler = Euler321Propagator(q)
        self._prev: tuple[float, float, float] | None = None
        self._quats: dict[str, list[float] | None] | None = None
        self._row: tuple[float, ...] | None = None

    def step(self, gx: float, gy: float, gz: float, dt: float) -> None:
        if self._prev is None or dt <= 0:
            self._prev = (gx, gy, gz)
            if dt <= 0:
                return
        px, py, pz = self._prev
        wx, wy, wz = 0.5 * (gx + px), 0.5 * (gy + py), 0.5 * (gz + pz)
        self._prev = (gx, gy, gz)
        self._quats = self._row = None
        self.quaternion.step(wx, wy, wz, dt)
        self.dcm.step(wx, wy, wz, dt)
        self.mrp.step(wx, wy, wz, dt)
        self.euler.step(wx, wy, wz, dt, self.quaternion.q)

    def quats(self) -> dict[str, list[float] | None]:
        """Each propagator's attitude as a quaternion (scalar first, ``q[0] >= 0``; None
        for Euler angles stopped at their singularity). The same object until the next
        step: the caller must not change it."""
        if self._quats is None:
            self._quats = {
                "quat": self.quaternion.quat(),
                "dcm": self.dcm.quat(),
                "mrp": self.mrp.quat(),
                "euler321": self.euler.quat(),
            }
        return self._quats

    def row(self) -> tuple[float, ...]:
        """:meth:`quats` as one tuple of 16 floats in its order (quat, dcm, mrp, euler321),
        NaN for a None: what a batch of statistics gathers. The same until the next step."""
        if self._row is None:
            nan4 = (math.nan,) * 4
            self._row = tuple(v for q in self.quats().values() for v in (nan4 if q is None else q))
        return self._row


class CompiledGyroPropagators:
    """:class:`GyroPropagators` in C, with the same interface: ``step``, ``quats``,
    ``reset`` and the ``quaternion.q``, ``dcm.c``, ``mrp.s``/``switches`` and
    ``euler.singular``/``singular_events``/``reinits``/``roll``... of the four."""

    def __init__(self, q) -> None:
        k = self._k = _Kernel(list(q))
        # bound methods of the kernel: a call is one C call, no Python frame
        self.step = k.step
        self.quats = k.quats
        self.row = k.row
        # the kernel holds all four's attributes (q, c, s, switches, singular, ...): each
        # propagator's name is the kernel itself, read per sample with no Python in between
        self.quaternion = self.dcm = self.mrp = self.euler = k

    def reset(self, q) -> None:
        self._k.reset(list(q))


def gyro_propagators(q) -> GyroPropagators | CompiledGyroPropagators:
    """The four propagators seeded from ``q``: compiled where built (``COMPILED``)."""
    return CompiledGyroPropagators(q) if COMPILED else GyroPropagators(q)
