"""Euler angles of all 12 sequences.

A sequence ``"ijk"`` (axes 1, 2, 3) means ``[BN] = R_k(a3) R_j(a2) R_i(a1)`` with
the passive elementary rotations of Schaub eq. (3.32), e.g.
``R3(a) = [[c, s, 0], [-s, c, 0], [0, 0, 1]]``; ``angles[..., 0]`` is the
first rotation ``a1``. For ``"321"`` the angles are ``(yaw, pitch, roll)``,
MAVLink's set; :func:`attitude_to_dcm` and :func:`dcm_to_attitude` take
and give them in MAVLink order ``(roll, pitch, yaw)``. Angles in rad.

Asymmetric sets (``"123"``, ``"321"`` ...) are singular at a middle angle of
+-90 deg, symmetric ones (``"313"`` ...) at 0 and 180 deg. There the
conversions from a rotation set the third angle to 0 and fold the rotation
into the first, so the result still reproduces the rotation exactly;
:func:`euler_singular` tells a caller that it happened.
"""

from __future__ import annotations

import math

import numpy as np

from ._array import as_matrices, as_vectors, chunked
from .errors import SingularityError
from .quaternion import dcm_to_quat, quat_canonical, quat_conjugate, quat_multiply, quat_to_dcm
from .rodrigues import mrp_to_quat

SEQUENCES = (
    "121", "123", "131", "132", "212", "213",
    "231", "232", "312", "313", "321", "323",
)  # fmt: skip

# Within this relative distance of gimbal lock the split between first and
# third angle is rounding noise; conversions fold there, which moves the
# rotation by at most about 1e-14.
_FOLD_EPS = 4e-15
DEFAULT_SINGULAR_TOL = 1e-6


def _parse(seq: str) -> tuple[int, int, int]:
    if not isinstance(seq, str) or len(seq) != 3 or seq not in SEQUENCES:
        raise ValueError(f"unknown Euler sequence {seq!r}: use one of {', '.join(SEQUENCES)}")
    return int(seq[0]) - 1, int(seq[1]) - 1, int(seq[2]) - 1


def _levi(i: int, j: int, k: int) -> int:
    return (i - j) * (j - k) * (k - i) // 2


def is_symmetric(seq: str) -> bool:
    """True for the symmetric (proper Euler) sets like ``"313"``."""
    i, _, k = _parse(seq)
    return i == k


def _half_cos_sin(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``cos(a/2), sin(a/2)`` from one ``tan(a/4)`` (half the transcendental calls):
    with ``t = tan(a/4)``, ``sin = 2t/(1+t^2)`` and ``cos = (1-t^2)/(1+t^2)``, which
    hold for every angle; at the poles of tan (a = 2 pi + 4 k pi) the float result
    is about 1.6e16 and the formulas give the limits (cos -1, sin 0)."""
    t = np.tan(0.25 * a)
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return (1.0 - t2) * inv, 2.0 * t * inv


@chunked(1)
def euler_to_quat(angles, seq: str) -> np.ndarray:
    """Quaternion (scalar first, canonical sign) of Euler angles of sequence ``seq``.

    ``[NB] = R_i^T R_j^T R_k^T`` are active rotations about the moving axes, so
    ``b = q_i(a1) (x) q_j(a2) (x) q_k(a3)`` with ``q_n(a) = (cos a/2, sin a/2 e_n)``.
    """
    i, j, k = _parse(seq)
    a = as_vectors(angles, 3, "angles")
    c1, s1 = _half_cos_sin(a[..., 0])
    c2, s2 = _half_cos_sin(a[..., 1])
    c3, s3 = _half_cos_sin(a[..., 2])
    # p = q_i (x) q_j with i != j: (c1 c2, s1 c2 e_i + c1 s2 e_j + s1 s2 e_i x e_j)
    m = 3 - i - j
    e_ij = _levi(i, j, m)
    pw = c1 * c2
    pv = [None, None, None]
    pv[i] = s1 * c2
    pv[j] = c1 * s2
    pv[m] = e_ij * s1 * s2
    # r = p (x) (c3, s3 e_k) = (pw c3 - s3 pv_k, pw s3 e_k + c3 pv + s3 pv x e_k)
    out = np.empty(a.shape[:-1] + (4,))
    out[..., 0] = pw * c3 - s3 * pv[k]
    for n in range(3):
        val = c3 * pv[n]
        if n == k:
            val = val + pw * s3
        else:
            # (pv x e_k)_n = eps(n, l, k) pv_l for the remaining index l
            l = 3 - n - k
            val = val + _levi(n, l, k) * s3 * pv[l]
        out[..., n + 1] = val
    # canonical sign (w >= 0); w == 0 needs the tie rule
    if np.any(out[..., 0] <= 0):
        return quat_canonical(out)
    return out


@chunked(1)
def quat_to_euler(q, seq: str, *, return_singular: bool = False):
    """Euler angles of sequence ``seq`` from a unit quaternion.

    The direct method of Bernardes and Viollet, "Quaternion to Euler angles
    conversion: a direct, general and computationally efficient method",
    PLoS ONE 17(11), 2022: the middle angle from ``2 atan2(|(c, d)|, |(a, b)|)``
    and the outer ones from the half sum ``atan2(b, a)`` and half difference
    ``atan2(d, c)``; well conditioned everywhere. At gimbal lock the third
    angle is 0 and the first carries the whole rotation.

    Angles: first and third in (-pi, pi]; the middle in [-pi/2, pi/2] for
    asymmetric sets, [0, pi] for symmetric ones. With ``return_singular`` a
    bool array marks the items that were folded.
    """
    i, j, k = _parse(seq)
    q = as_vectors(q, 4, "q")
    # The active composition q_i (x) q_j (x) q_k is the extrinsic sequence k, j, i.
    ei, ej, ek = k, j, i
    proper = ei == ek
    if proper:
        ek = 3 - ei - ej
    sign = _levi(ei, ej, ek)
    w = q[..., 0]
    qi, qj, qk = q[..., ei + 1], q[..., ej + 1], q[..., ek + 1] * sign
    if proper:
        a, b, c, d = w, qi, qj, qk
    else:
        a, b, c, d = w - qj, qi + qk, qj + w, qk - qi
    # |q| = 1, so no overflow: the plain root is enough and faster than hypot
    n_ab = np.sqrt(a * a + b * b)
    n_cd = np.sqrt(c * c + d * d)
    mid = 2.0 * np.arctan2(n_cd, n_ab)
    # e1 = half_sum - half_diff and e3 = half_sum + half_diff, with half_sum =
    # atan2(b, a) and half_diff = atan2(d, c), each as one atan2 of the angle
    # difference / sum identities, so they come out already in (-pi, pi].
    ac, bd, bc, ad = a * c, b * d, b * c, a * d
    e1 = np.arctan2(bc - ad, ac + bd)
    e3 = np.arctan2(bc + ad, ac - bd)
    # Lock at the middle angle 0 (n_cd -> 0) or pi (n_ab -> 0) of the proper form.
    lock0 = n_cd <= _FOLD_EPS * n_ab
    lock1 = n_ab <= _FOLD_EPS * n_cd
    locked = lock0 | lock1
    if np.any(locked):
        # Extrinsic (e1, e2, e3) are our (a3, a2, a1): folding sets our a3 to 0.
        e1 = np.where(locked, 0.0, e1)
        folded = np.where(lock0, 2.0 * np.arctan2(b, a), 2.0 * np.arctan2(d, c))
        e3 = np.where(locked, _wrap(folded), e3)
    if not proper:
        if sign < 0:
            e3 = np.where(e3 == np.pi, np.pi, -e3)  # keep (-pi, pi]
        mid = mid - 0.5 * np.pi
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0] = e3
    out[..., 1] = mid
    out[..., 2] = e1
    if return_singular:
        return out, locked
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap an angle in (-2 pi, 2 pi] to (-pi, pi]."""
    two_pi = 2.0 * np.pi
    return a + two_pi * ((a <= -np.pi).astype(np.float64) - (a > np.pi))


@chunked(1)
def euler_to_dcm(angles, seq: str) -> np.ndarray:
    """``[BN] = R_k(a3) R_j(a2) R_i(a1)`` for sequence ``"ijk"`` (Schaub eq. 3.33 ff.)."""
    return quat_to_dcm(euler_to_quat(angles, seq))


@chunked(2)
def dcm_to_euler(dcm, seq: str, *, return_singular: bool = False):
    """Euler angles of sequence ``seq`` from ``[BN]`` (via Sheppard's quaternion).

    See :func:`quat_to_euler` for ranges and the handling of gimbal lock.
    """
    return quat_to_euler(dcm_to_quat(as_matrices(dcm)), seq, return_singular=return_singular)


@chunked(1)
def mrp_to_euler(mrp, seq: str) -> np.ndarray:
    """Euler angles of sequence ``seq`` from MRPs (through the quaternion, block by block)."""
    return quat_to_euler(mrp_to_quat(mrp), seq)


def euler_singular(angles, seq: str, tol: float = DEFAULT_SINGULAR_TOL) -> np.ndarray:
    """True where the middle angle is within ``tol`` (rad) of the set's singularity.

    That is ``|cos a2| < tol`` for asymmetric sets and ``|sin a2| < tol`` for
    symmetric ones: where ``euler_rates_matrix`` does not exist.
    """
    a = as_vectors(angles, 3, "angles")
    m = a[..., 1]
    return np.abs(np.sin(m) if is_symmetric(seq) else np.cos(m)) < tol


def attitude_to_dcm(roll, pitch, yaw) -> np.ndarray:
    """``[BN]`` (NED to FRD body) from MAVLink roll, pitch, yaw (rad), the 3-2-1 set."""
    return euler_to_dcm(np.stack(np.broadcast_arrays(yaw, pitch, roll), axis=-1), "321")


def dcm_to_attitude(dcm) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MAVLink ``(roll, pitch, yaw)`` (rad) of ``[BN]``; at pitch +-90 deg roll is 0."""
    e = dcm_to_euler(dcm, "321")
    return e[..., 2], e[..., 1], e[..., 0]


def attitude_to_quat(roll, pitch, yaw) -> np.ndarray:
    """Quaternion (scalar first, canonical) from MAVLink roll, pitch, yaw (rad)."""
    return euler_to_quat(np.stack(np.broadcast_arrays(yaw, pitch, roll), axis=-1), "321")


def quat_to_attitude(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MAVLink ``(roll, pitch, yaw)`` (rad) from scalar-first unit quaternion(s), by
    ArduPilot's formula (``atan2``, ``asin``): the batch form of
    :func:`mavkin.kinematics.scalar.quat_to_attitude`, to the same numbers, so that
    per-sample and batch statistics agree. Near pitch +-90 deg roll and yaw are what the
    rounding of ``q`` leaves; :func:`quat_to_euler` (``"321"``) gives the gimbal-lock
    convention instead (roll 0, yaw carrying the rotation)."""
    q = as_vectors(q, 4, "q")
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _axis_columns(a: np.ndarray, seq: str) -> np.ndarray:
    """``M(angles)`` with ``w = M dangles/dt``: columns ``R_k R_j e_i``, ``R_k e_j``, ``e_k``."""
    i, j, k = _parse(seq)
    a2, a3 = a[..., 1], a[..., 2]
    c2, s2, c3, s3 = np.cos(a2), np.sin(a2), np.cos(a3), np.sin(a3)
    shape = a.shape[:-1]
    m = np.zeros(shape + (3, 3))
    # Column 3: e_k.
    m[..., k, 2] = 1.0
    # Column 2: R_k(a3) e_j, with R_n(a) e_l = cos(a) e_l - sin(a) eps(n, l, r) e_r for l != n.
    r = 3 - k - j
    m[..., j, 1] = c3
    m[..., r, 1] = -s3 * _levi(k, j, r)
    # Column 1: R_k(a3) R_j(a2) e_i.
    v = np.zeros(shape + (3,))
    ri = 3 - j - i
    v[..., i] = c2
    v[..., ri] = -s2 * _levi(j, i, ri)
    # apply R_k(a3) to v
    out = np.zeros_like(v)
    out[..., k] = v[..., k]
    for l in range(3):
        if l == k:
            continue
        rr = 3 - k - l
        out[..., l] += c3 * v[..., l]
        out[..., rr] += -s3 * _levi(k, l, rr) * v[..., l]
    m[..., :, 0] = out
    return m


def euler_rates_matrix_inverse(angles, seq: str) -> np.ndarray:
    """``M(angles)`` such that body rate ``w = M dangles/dt``; defined everywhere."""
    return _axis_columns(as_vectors(angles, 3, "angles"), seq)


def euler_rates_matrix(angles, seq: str, tol: float = DEFAULT_SINGULAR_TOL) -> np.ndarray:
    """The ``B(angles)`` (Gamma) matrix of ``dangles/dt = B(angles) w`` (Schaub eq. 3.57 ff.).

    For ``"321"``: ``B = 1/cos(pitch) [[0, s_r, c_r], [0, c_r c_p, -s_r c_p],
    [c_p, s_r s_p, c_r s_p]]``.
    Raises :class:`SingularityError` (with ``index`` of the offending items)
    where :func:`euler_singular` is true with ``tol``.
    """
    a = as_vectors(angles, 3, "angles")
    bad = euler_singular(a, seq, tol)
    if np.any(bad):
        idx = np.flatnonzero(bad)
        raise SingularityError(
            f"Euler set {seq} is singular at middle angle "
            f"{math.degrees(float(a.reshape(-1, 3)[idx[0], 1])):.6f} deg "
            f"({idx.size} item(s)); use a quaternion or MRP there",
            index=idx,
        )
    return np.linalg.inv(_axis_columns(a, seq))


def euler_rate(angles, w, seq: str, tol: float = DEFAULT_SINGULAR_TOL) -> np.ndarray:
    """``dangles/dt = B(angles) w`` (rad/s), ``w`` body rate in B; raises at the singularity."""
    return np.einsum(
        "...ij,...j->...i", euler_rates_matrix(angles, seq, tol), as_vectors(w, 3, "w")
    )


def add_euler(e1, e2, seq: str) -> np.ndarray:
    """Successive rotations ``e1`` (BN) then ``e2`` (FB), result FN, all of sequence ``seq``."""
    return quat_to_euler(quat_multiply(euler_to_quat(e1, seq), euler_to_quat(e2, seq)), seq)


def sub_euler(e, e1, seq: str) -> np.ndarray:
    """Relative rotation FB from ``e`` (FN) and ``e1`` (BN), all of sequence ``seq``."""
    return quat_to_euler(
        quat_multiply(quat_conjugate(euler_to_quat(e1, seq)), euler_to_quat(e, seq)), seq
    )
