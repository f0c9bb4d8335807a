"""Plain-float versions of a few conversions, for per-sample hot paths.

Same conventions and names as the batch functions (``[NB] = R(q)``, scalar
first, MAVLink 3-2-1 angles in rad), but on Python floats: a numpy call on one
3-vector costs more than the arithmetic itself.

A Cython pure-Python-mode module: this file runs as Python, and pip compiles the same
file to C as ``mavkin.kinematics._scalar`` where it finds a compiler. The functions of
the compiled module are bound here in place of the Python ones (:data:`COMPILED`;
``MAVKIN_PURE_PYTHON=1`` keeps the Python), which stay as ``py_quat_to_attitude``,
``py_attitude_to_quat``, ``py_nlerp``, ``py_body_to_nav`` and ``py_nav_to_body``. The
exact quaternion step for a constant rate is :class:`.propagators.QuaternionPropagator`'s.
"""

from __future__ import annotations

import math

from .compiled import PURE_PYTHON, twin
from .geodesy import WGS84_A, WGS84_E2

try:
    import cython
except ModuleNotFoundError:  # running as Python without Cython installed
    from . import _cython as cython

if cython.compiled:  # the C library's, which Python's math calls for finite floats
    from cython.cimports.libc.math import asin, atan2, cos, isinf, sin, sqrt
else:
    from math import asin, atan2, cos, isinf, sin, sqrt

DOMAIN = "math domain error"  # what Python's math says of cos(inf), raised here for both


def wrap_pi(a: float) -> float:
    """An angle (rad) wrapped to [-pi, pi] (IEEE remainder: exact, no rounding)."""
    return math.remainder(a, 2.0 * math.pi)


def quat_to_attitude(
    w: cython.double, x: cython.double, y: cython.double, z: cython.double
) -> tuple[float, float, float]:
    """MAVLink ``(roll, pitch, yaw)`` of a unit quaternion (cf. :func:`kinematics.quat_to_attitude`)."""
    roll = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def attitude_to_quat(roll: cython.double, pitch: cython.double, yaw: cython.double) -> list[float]:
    """Canonical quaternion of MAVLink roll, pitch, yaw (cf. :func:`kinematics.attitude_to_quat`)."""
    if isinf(roll) or isinf(pitch) or isinf(yaw):
        raise ValueError(DOMAIN)
    cr, sr = cos(roll / 2), sin(roll / 2)
    cp, sp = cos(pitch / 2), sin(pitch / 2)
    cy, sy = cos(yaw / 2), sin(yaw / 2)
    q = [
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ]
    return q if q[0] >= 0 else [-v for v in q]


@cython.locals(
    w0=cython.double, x0=cython.double, y0=cython.double, z0=cython.double,
    w1=cython.double, x1=cython.double, y1=cython.double, z1=cython.double,
    b=cython.double, c=cython.double, w=cython.double, x=cython.double, y=cython.double,
    z=cython.double, n=cython.double,
)  # fmt: skip
def nlerp(q0, q1, a: cython.double) -> list[float]:
    """Normalised linear interpolation of unit quaternions (shortest way), ``a`` in [0, 1]."""
    w0, x0, y0, z0 = q0
    w1, x1, y1, z1 = q1
    b = a if w0 * w1 + x0 * x1 + y0 * y1 + z0 * z1 >= 0 else -a
    c = 1 - a
    w, x, y, z = c * w0 + b * w1, c * x0 + b * x1, c * y0 + b * y1, c * z0 + b * z1
    n = sqrt(w * w + x * x + y * y + z * z)
    return [w / n, x / n, y / n, z / n]


def times_conjugate(q, p) -> list[float]:
    """``q (x) conj(p)`` of quaternions ``[w, x, y, z]``: with ``[NB] = R(q)``, the
    attitude of a frame that ``p`` turns the body into (``R(q) R(p)^T``)."""
    w0, x0, y0, z0 = q
    w1, x1, y1, z1 = p
    return [
        w0 * w1 + x0 * x1 + y0 * y1 + z0 * z1,
        -w0 * x1 + x0 * w1 - y0 * z1 + z0 * y1,
        -w0 * y1 + x0 * z1 + y0 * w1 - z0 * x1,
        -w0 * z1 - x0 * y1 + y0 * x1 + z0 * w1,
    ]


def turn_about_down(q, delta: float) -> list[float]:
    """``q_z(delta) (x) q``: the attitude turned by ``delta`` (rad) about the navigation down axis."""
    c, s = math.cos(delta / 2), math.sin(delta / 2)
    w, x, y, z = q
    return [c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w]


def nav_to_body(q, v) -> tuple[float, float, float]:
    """``[BN] v``: a NED vector in body axes (``q`` scalar-first, [NB] = R(q))."""
    w, x, y, z = q
    n, e, d = v
    return (
        (w * w + x * x - y * y - z * z) * n + 2.0 * (x * y + w * z) * e + 2.0 * (x * z - w * y) * d,
        2.0 * (x * y - w * z) * n + (w * w - x * x + y * y - z * z) * e + 2.0 * (y * z + w * x) * d,
        2.0 * (x * z + w * y) * n + 2.0 * (y * z - w * x) * e + (w * w - x * x - y * y + z * z) * d,
    )


def body_to_nav(q, v) -> tuple[float, float, float]:
    """``[NB] v``: a body vector in NED axes (``q`` scalar-first, [NB] = R(q))."""
    w, x, y, z = q
    a, b, c = v
    return (
        (w * w + x * x - y * y - z * z) * a + 2.0 * (x * y - w * z) * b + 2.0 * (x * z + w * y) * c,
        2.0 * (x * y + w * z) * a + (w * w - x * x + y * y - z * z) * b + 2.0 * (y * z - w * x) * c,
        2.0 * (x * z - w * y) * a + 2.0 * (y * z + w * x) * b + (w * w - x * x - y * y + z * z) * c,
    )


def geodetic_to_ned(
    lat: float, lon: float, alt: float, lat0: float, lon0: float, alt0: float
) -> tuple[float, float, float]:
    """Local NED (m) of a WGS-84 point (rad, rad, m) about home (cf.
    :func:`kinematics.geodetic_to_ned`): the ECEF difference turned to NED at home."""

    def ecef(la: float, lo: float, h: float) -> tuple[float, float, float]:
        sl, cl = math.sin(la), math.cos(la)
        n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sl * sl)
        return (
            (n + h) * cl * math.cos(lo),
            (n + h) * cl * math.sin(lo),
            (n * (1.0 - WGS84_E2) + h) * sl,
        )

    x, y, z = ecef(lat, lon, alt)
    x0, y0, z0 = ecef(lat0, lon0, alt0)
    dx, dy, dz = x - x0, y - y0, z - z0
    sl, cl = math.sin(lat0), math.cos(lat0)
    so, co = math.sin(lon0), math.cos(lon0)
    return (
        -sl * co * dx - sl * so * dy + cl * dz,
        -so * dx + co * dy,
        -cl * co * dx - cl * so * dy - sl * dz,
    )


py_quat_to_attitude, py_attitude_to_quat, py_nlerp = quat_to_attitude, attitude_to_quat, nlerp
py_body_to_nav, py_nav_to_body = body_to_nav, nav_to_body


_scalar = twin("_scalar", cython.compiled)
COMPILED = _scalar is not None and not PURE_PYTHON
if COMPILED:
    quat_to_attitude = _scalar.quat_to_attitude
    attitude_to_quat = _scalar.attitude_to_quat
    nlerp = _scalar.nlerp
    body_to_nav = _scalar.body_to_nav
    nav_to_body = _scalar.nav_to_body
