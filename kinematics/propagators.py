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

A Cython pure-Python-mode module: this file runs as Python, and pip compiles the same
file to C as ``mavkin.kinematics._propagators`` where it finds a compiler (the state in
C doubles, a step one C call, ``bench/estimator.py`` measures both).
:func:`gyro_propagators` gives the compiled classes where they were built
(:data:`COMPILED`; ``MAVKIN_PURE_PYTHON=1`` picks these anyway).
"""

from __future__ import annotations

import math

from .compiled import PURE_PYTHON, twin
from .scalar import DOMAIN, attitude_to_quat, quat_to_attitude

try:
    import cython
except ModuleNotFoundError:  # running as Python without Cython installed
    from . import _cython as cython

if cython.compiled:  # the C library's, which Python's math calls for finite floats
    from cython.cimports.libc.math import cos, isinf, sin, sqrt
else:
    from math import cos, isinf, sin, sqrt

PI = cython.declare(cython.double, math.pi)
NAN4 = (math.nan, math.nan, math.nan, math.nan)  # a row's four floats for no quaternion


@cython.final
@cython.cclass
class QuaternionPropagator:
    """The quaternion, stepped by the exact exponential ``q (x) exp(w dt / 2)`` and
    renormalised."""

    w: cython.double
    x: cython.double
    y: cython.double
    z: cython.double

    def __init__(self, q) -> None:
        self.w, self.x, self.y, self.z = q[0], q[1], q[2], q[3]

    @property
    def q(self) -> list[float]:
        """The quaternion, scalar first (not sign-canonical)."""
        return [self.w, self.x, self.y, self.z]

    @cython.ccall
    def step(self, wx: cython.double, wy: cython.double, wz: cython.double, dt: cython.double):
        """``q (x) exp(w dt / 2)`` for the constant body rate ``w`` (rad/s) over ``dt`` (s)."""
        w, x, y, z = self.w, self.x, self.y, self.z
        hx, hy, hz = 0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt
        a2 = hx * hx + hy * hy + hz * hz
        if a2 < 1e-8:
            c, sc = 1.0 - 0.5 * a2, 1.0 - a2 / 6.0
        else:
            a = sqrt(a2)
            if isinf(a):  # as Python's cos(inf) does: compiled, C's would give NaN
                raise ValueError(DOMAIN)
            c, sc = cos(a), sin(a) / a
        px, py, pz = hx * sc, hy * sc, hz * sc
        nw = w * c - x * px - y * py - z * pz
        nx = w * px + x * c + y * pz - z * py
        ny = w * py - x * pz + y * c + z * px
        nz = w * pz + x * py - y * px + z * c
        inv = 1.0 / sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        self.w, self.x, self.y, self.z = nw * inv, nx * inv, ny * inv, nz * inv

    def quat(self) -> list[float]:
        if self.w >= 0:
            return [self.w, self.x, self.y, self.z]
        return [-self.w, -self.x, -self.y, -self.z]


@cython.final
@cython.cclass
class DcmPropagator:
    """``[BN]`` as 9 floats (row-major), Rodrigues step ``[B'N] = exp(-[w~] dt) [BN]``,
    then Premerlani-Bizard renormalisation."""

    m: cython.double[9]  # [BN], row-major

    def __init__(self, q) -> None:
        w, x, y, z = q[0], q[1], q[2], q[3]
        self.m = [
            w * w + x * x - y * y - z * z, 2 * (x * y + w * z), 2 * (x * z - w * y),
            2 * (x * y - w * z), w * w - x * x + y * y - z * z, 2 * (y * z + w * x),
            2 * (x * z + w * y), 2 * (y * z - w * x), w * w - x * x - y * y + z * z,
        ]  # fmt: skip

    @property
    def c(self) -> list[float]:
        """``[BN]``, row-major."""
        return [self.m[i] for i in range(9)]

    @cython.ccall
    def step(self, wx: cython.double, wy: cython.double, wz: cython.double, dt: cython.double):
        ax, ay, az = wx * dt, wy * dt, wz * dt
        th2 = ax * ax + ay * ay + az * az
        if th2 < 1e-10:
            s, k = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
        else:
            th = sqrt(th2)
            s, k = sin(th) / th, (1.0 - cos(th)) / th2
        # R = I - s [a~] + k [a~]^2, [a~]^2 = a a^T - th2 I; its rows 0 and 1 (row 2 of
        # the result is rebuilt from theirs)
        r00 = 1.0 + k * (ax * ax - th2)
        r11 = 1.0 + k * (ay * ay - th2)
        r01 = s * az + k * ax * ay
        r10 = -s * az + k * ax * ay
        r02 = -s * ay + k * ax * az
        r12 = s * ax + k * ay * az
        c0, c1, c2, c3, c4 = self.m[0], self.m[1], self.m[2], self.m[3], self.m[4]
        c5, c6, c7, c8 = self.m[5], self.m[6], self.m[7], self.m[8]
        # rows 0 and 1 of R [BN]; row 2 is rebuilt from them
        n0, n1, n2 = r00 * c0 + r01 * c3 + r02 * c6, r00 * c1 + r01 * c4 + r02 * c7, r00 * c2 + r01 * c5 + r02 * c8  # fmt: skip
        n3, n4, n5 = r10 * c0 + r11 * c3 + r12 * c6, r10 * c1 + r11 * c4 + r12 * c7, r10 * c2 + r11 * c5 + r12 * c8  # fmt: skip
        # Premerlani-Bizard renormalisation of rows 0 and 1, row 2 = r0 x r1
        e = n0 * n3 + n1 * n4 + n2 * n5
        a00, a01, a02 = n0 - 0.5 * e * n3, n1 - 0.5 * e * n4, n2 - 0.5 * e * n5
        a10, a11, a12 = n3 - 0.5 * e * n0, n4 - 0.5 * e * n1, n5 - 0.5 * e * n2
        a20 = a01 * a12 - a02 * a11
        a21 = a02 * a10 - a00 * a12
        a22 = a00 * a11 - a01 * a10
        f = 0.5 * (3.0 - (a00 * a00 + a01 * a01 + a02 * a02))
        self.m[0], self.m[1], self.m[2] = a00 * f, a01 * f, a02 * f
        f = 0.5 * (3.0 - (a10 * a10 + a11 * a11 + a12 * a12))
        self.m[3], self.m[4], self.m[5] = a10 * f, a11 * f, a12 * f
        f = 0.5 * (3.0 - (a20 * a20 + a21 * a21 + a22 * a22))
        self.m[6], self.m[7], self.m[8] = a20 * f, a21 * f, a22 * f

    @cython.locals(m=cython.int)
    def quat(self) -> list[float]:
        """Shepperd's method: the largest of the four ``4 q_i^2`` picks the row."""
        c0, c1, c2, c3, c4 = self.m[0], self.m[1], self.m[2], self.m[3], self.m[4]
        c5, c6, c7, c8 = self.m[5], self.m[6], self.m[7], self.m[8]
        tr = c0 + c4 + c8
        t0, t1, t2, t3 = 1.0 + tr, 1.0 + 2 * c0 - tr, 1.0 + 2 * c4 - tr, 1.0 + 2 * c8 - tr
        m, tm = 0, t0
        if t1 > tm:
            m, tm = 1, t1
        if t2 > tm:
            m, tm = 2, t2
        if t3 > tm:
            m, tm = 3, t3
        r = 0.5 / sqrt(tm)  # divide row m of 4 b b^T by 4 |b_m|
        if m == 0:
            q = [t0 * r, (c5 - c7) * r, (c6 - c2) * r, (c1 - c3) * r]
        elif m == 1:
            q = [(c5 - c7) * r, t1 * r, (c1 + c3) * r, (c6 + c2) * r]
        elif m == 2:
            q = [(c6 - c2) * r, (c1 + c3) * r, t2 * r, (c5 + c7) * r]
        else:
            q = [(c1 - c3) * r, (c6 + c2) * r, (c5 + c7) * r, t3 * r]
        return q if q[0] >= 0 else [-q[0], -q[1], -q[2], -q[3]]


@cython.final
@cython.cclass
class MrpPropagator:
    """MRP with RK4 on ``ds/dt = 1/4 ((1 - s.s) I + 2 [s~] + 2 s s^T) w``; the shadow set
    ``-s / s.s`` when ``|s| > 1``."""

    s0: cython.double
    s1: cython.double
    s2: cython.double
    switches = cython.declare(cython.int, visibility="readonly")  # to the shadow set

    def __init__(self, q) -> None:
        w, x, y, z = (q[0], q[1], q[2], q[3]) if q[0] >= 0 else (-q[0], -q[1], -q[2], -q[3])
        self.s0, self.s1, self.s2 = x / (1 + w), y / (1 + w), z / (1 + w)
        self.switches = 0

    @property
    def s(self) -> list[float]:
        return [self.s0, self.s1, self.s2]

    @cython.ccall
    def step(self, wx: cython.double, wy: cython.double, wz: cython.double, dt: cython.double):
        s0, s1, s2 = self.s0, self.s1, self.s2
        k1x, k1y, k1z = _mrp_rate(s0, s1, s2, wx, wy, wz)
        h = 0.5 * dt
        k2x, k2y, k2z = _mrp_rate(s0 + h * k1x, s1 + h * k1y, s2 + h * k1z, wx, wy, wz)
        k3x, k3y, k3z = _mrp_rate(s0 + h * k2x, s1 + h * k2y, s2 + h * k2z, wx, wy, wz)
        k4x, k4y, k4z = _mrp_rate(s0 + dt * k3x, s1 + dt * k3y, s2 + dt * k3z, wx, wy, wz)
        c = dt / 6.0
        s0 += c * (k1x + 2 * k2x + 2 * k3x + k4x)
        s1 += c * (k1y + 2 * k2y + 2 * k3y + k4y)
        s2 += c * (k1z + 2 * k2z + 2 * k3z + k4z)
        n2 = s0 * s0 + s1 * s1 + s2 * s2
        if n2 > 1.0:
            s0, s1, s2 = -s0 / n2, -s1 / n2, -s2 / n2
            self.switches += 1
        self.s0, self.s1, self.s2 = s0, s1, s2

    def quat(self) -> list[float]:
        s0, s1, s2 = self.s0, self.s1, self.s2
        n2 = s0 * s0 + s1 * s1 + s2 * s2
        d = 1.0 / (1.0 + n2)
        return [(1.0 - n2) * d, 2 * s0 * d, 2 * s1 * d, 2 * s2 * d]


@cython.cfunc
@cython.inline
def _mrp_rate(
    s0: cython.double, s1: cython.double, s2: cython.double,
    wx: cython.double, wy: cython.double, wz: cython.double,
) -> tuple[cython.double, cython.double, cython.double]:  # fmt: skip
    """``ds/dt`` of Schaub eq. (3.163)."""
    n2 = s0 * s0 + s1 * s1 + s2 * s2
    sw = s0 * wx + s1 * wy + s2 * wz
    a = 1.0 - n2
    return (
        0.25 * (a * wx + 2 * (s1 * wz - s2 * wy) + 2 * s0 * sw),
        0.25 * (a * wy + 2 * (s2 * wx - s0 * wz) + 2 * s1 * sw),
        0.25 * (a * wz + 2 * (s0 * wy - s1 * wx) + 2 * s2 * sw),
    )


@cython.cfunc
@cython.inline
def _euler321_rate(
    roll: cython.double, pitch: cython.double, p: cython.double, q: cython.double,
    r: cython.double,
) -> tuple[cython.double, cython.double, cython.double]:  # fmt: skip
    """``dE/dt = B(E) w`` for 3-2-1 angles (Schaub eq. 3.57): roll, pitch, yaw rates."""
    sr, cr = sin(roll), cos(roll)
    cp = cos(pitch)
    yaw_dot = (sr * q + cr * r) / cp
    return p + sin(pitch) * yaw_dot, cr * q - sr * r, yaw_dot


@cython.final
@cython.cclass
class Euler321Propagator:
    """3-2-1 Euler angles by RK4 on ``dE/dt = B(E) w``; honest about pitch +-90 deg.

    ``singular`` is True while the propagator is stopped near the singularity;
    ``singular_events`` counts how often that happened; ``quat()`` is None then.
    """

    roll = cython.declare(cython.double, visibility="public")
    pitch = cython.declare(cython.double, visibility="public")
    yaw = cython.declare(cython.double, visibility="public")
    limit = cython.declare(cython.double, visibility="readonly")
    resume = cython.declare(cython.double, visibility="readonly")
    singular = cython.declare(cython.bint, visibility="readonly")
    singular_events = cython.declare(cython.int, visibility="readonly")
    reinits = cython.declare(cython.int, visibility="readonly")

    def __init__(self, q, singular_deg: float = 85.0, resume_deg: float = 80.0) -> None:
        self.roll, self.pitch, self.yaw = quat_to_attitude(q[0], q[1], q[2], q[3])
        self.limit = math.radians(singular_deg)
        self.resume = math.radians(resume_deg)
        self.singular = abs(self.pitch) > self.limit
        self.singular_events = 0
        self.reinits = 0

    @cython.ccall
    def step(
        self, p: cython.double, q: cython.double, r: cython.double, dt: cython.double,
        reference: QuaternionPropagator | None = None,
    ):  # fmt: skip
        """One interval; stopped at the singularity, it restarts from ``reference`` once
        that is back below ``resume``."""
        if self.singular:
            if reference is not None:
                roll, pitch, yaw = quat_to_attitude(
                    reference.w, reference.x, reference.y, reference.z
                )
                if abs(pitch) < self.resume:
                    self.roll, self.pitch, self.yaw = roll, pitch, yaw
                    self.singular = False
                    self.reinits += 1
            return
        ro, pi, ya = self.roll, self.pitch, self.yaw
        k1r, k1p, k1y = _euler321_rate(ro, pi, p, q, r)
        h = 0.5 * dt
        k2r, k2p, k2y = _euler321_rate(ro + h * k1r, pi + h * k1p, p, q, r)
        k3r, k3p, k3y = _euler321_rate(ro + h * k2r, pi + h * k2p, p, q, r)
        k4r, k4p, k4y = _euler321_rate(ro + dt * k3r, pi + dt * k3p, p, q, r)
        c = dt / 6.0
        ro += c * (k1r + 2 * k2r + 2 * k3r + k4r)
        pi += c * (k1p + 2 * k2p + 2 * k3p + k4p)
        ya += c * (k1y + 2 * k2y + 2 * k3y + k4y)
        if abs(pi) > self.limit:
            self.singular = True
            self.singular_events += 1
            return
        self.roll = (ro + PI) % (2 * PI) - PI
        self.pitch = pi
        self.yaw = (ya + PI) % (2 * PI) - PI

    def quat(self) -> list[float] | None:
        if self.singular:
            return None
        return attitude_to_quat(self.roll, self.pitch, self.yaw)


@cython.final
@cython.cclass
class GyroPropagators:
    """The four propagators, seeded from one attitude and stepped with the same samples:
    ``quaternion``, ``dcm``, ``mrp``, ``euler``."""

    quaternion = cython.declare(QuaternionPropagator, visibility="readonly")
    dcm = cython.declare(DcmPropagator, visibility="readonly")
    mrp = cython.declare(MrpPropagator, visibility="readonly")
    euler = cython.declare(Euler321Propagator, visibility="readonly")
    have_prev: cython.bint
    px: cython.double
    py: cython.double
    pz: cython.double
    _quats: object
    _row: object

    def __init__(self, q) -> None:
        self.reset(q)

    def reset(self, q) -> None:
        """Seed all four from the quaternion ``q`` (scalar first, 4 floats)."""
        if len(q) != 4:
            raise ValueError(f"a quaternion has 4 floats, not {len(q)}")
        self.quaternion = QuaternionPropagator(q)
        self.dcm = DcmPropagator(q)
        self.mrp = MrpPropagator(q)
        self.euler = Euler321Propagator(q)
        self.have_prev = False
        self._quats = self._row = None

    @cython.ccall
    def step(self, gx: cython.double, gy: cython.double, gz: cython.double, dt: cython.double):
        """One gyro sample (rad/s, body) ``dt`` s after the last: the trapezoid of the two
        as the rate over the interval. No interval (``dt <= 0``) moves nothing."""
        if not self.have_prev or dt <= 0:
            self.px, self.py, self.pz = gx, gy, gz
            self.have_prev = True
            if dt <= 0:
                return
        wx, wy, wz = 0.5 * (gx + self.px), 0.5 * (gy + self.py), 0.5 * (gz + self.pz)
        self.px, self.py, self.pz = gx, gy, gz
        self._quats = self._row = None
        self.quaternion.step(wx, wy, wz, dt)
        self.dcm.step(wx, wy, wz, dt)
        self.mrp.step(wx, wy, wz, dt)
        self.euler.step(wx, wy, wz, dt, self.quaternion)

    def quats(self) -> dict:
        """Each propagator's attitude as a quaternion (scalar first, ``q[0] >= 0``; None
        for Euler angles stopped at their singularity), by name. The same object until
        the next step: the caller must not change it."""
        if self._quats is None:
            self._quats = {
                "quat": self.quaternion.quat(),
                "dcm": self.dcm.quat(),
                "mrp": self.mrp.quat(),
                "euler321": self.euler.quat(),
            }
        return self._quats

    def row(self) -> tuple:
        """:meth:`quats` as one tuple of 16 floats in its order (quat, dcm, mrp, euler321),
        NaN for a None: what a batch of statistics gathers. The same until the next step."""
        if self._row is None:
            q = self.quats()
            e = q["euler321"]
            self._row = (*q["quat"], *q["dcm"], *q["mrp"], *(NAN4 if e is None else e))
        return self._row


_twin = twin("_propagators", cython.compiled)
COMPILED = _twin is not None and not PURE_PYTHON
CompiledGyroPropagators = _twin.GyroPropagators if _twin is not None else None


def gyro_propagators(q) -> GyroPropagators:
    """The four propagators seeded from ``q``: compiled where built (:data:`COMPILED`)."""
    return CompiledGyroPropagators(q) if COMPILED else GyroPropagators(q)


def quaternion_propagator(q) -> QuaternionPropagator:
    """A :class:`QuaternionPropagator` seeded from ``q``: compiled where built."""
    return _twin.QuaternionPropagator(q) if COMPILED else QuaternionPropagator(q)
