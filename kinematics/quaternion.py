"""Euler parameters (unit quaternions), scalar first ``(w, x, y, z)``.

The quaternion ``b`` of frame B relative to N gives ``[BN]`` by Schaub and
Junkins, *Analytical Mechanics of Space Systems*, eq. (3.97); equivalently
``[NB] = R(b)``, the active rotation of the Hamilton product, which is also
MAVLink's ATTITUDE_QUATERNION convention (body to NED). Successive rotations
compose as ``b_FN = b_BN (x) b_FB`` (Hamilton product ``quat_multiply``).
Arrays are ``(4,)`` or ``(..., 4)``.
"""

from __future__ import annotations

import numpy as np

from ._array import as_matrices, as_vectors, chunked


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product ``p (x) q`` of scalar-first quaternions."""
    p = as_vectors(p, 4, "p")
    q = as_vectors(q, 4, "q")
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_conjugate(q) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)``; the inverse rotation of a unit quaternion."""
    q = as_vectors(q, 4, "q")
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q) -> np.ndarray:
    """Scale each quaternion to unit norm (raises on a zero quaternion)."""
    q = as_vectors(q, 4, "q")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise ValueError("cannot normalise a zero quaternion")
    return q / n


@chunked(1)
def quat_canonical(q) -> np.ndarray:
    """Sign-canonical form: the same rotation with ``w >= 0``.

    For ``w == 0`` exactly the first non-zero vector component is made positive,
    so that equal rotations always print equal.
    """
    q = as_vectors(q, 4, "q")
    sign = np.copysign(1.0, q[..., 0])
    zero_w = q[..., 0] == 0
    if np.any(zero_w):
        sign = np.where(zero_w, 1.0, sign)
        v = q[..., 1:]
        first = np.take_along_axis(v, np.argmax(v != 0, axis=-1)[..., None], axis=-1)[..., 0]
        sign = np.where(zero_w & (first < 0), -1.0, sign)
    return q * sign[..., None]


@chunked(1)
def quat_to_dcm(q) -> np.ndarray:
    """``[BN]`` from the Euler parameters of B relative to N (Schaub eq. 3.97).

    The quaternion need not be exactly unit: it is used as given, so normalise
    first if it has drifted.
    """
    q = as_vectors(q, 4, "q")
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = ww + xx - yy - zz
    out[..., 0, 1] = 2.0 * (xy + wz)
    out[..., 0, 2] = 2.0 * (xz - wy)
    out[..., 1, 0] = 2.0 * (xy - wz)
    out[..., 1, 1] = ww - xx + yy - zz
    out[..., 1, 2] = 2.0 * (yz + wx)
    out[..., 2, 0] = 2.0 * (xz + wy)
    out[..., 2, 1] = 2.0 * (yz - wx)
    out[..., 2, 2] = ww - xx - yy + zz
    return out


@chunked(2)
def dcm_to_quat(dcm) -> np.ndarray:
    """Euler parameters from ``[BN]`` by Sheppard's method (Schaub eqs. 3.94-3.95).

    The largest of ``4 b_i^2`` (``1 + tr``, ``1 + 2 C_ii - tr``) is taken as the
    pivot, so no division by a small number occurs anywhere, 180 deg included.
    The result is sign-canonical (``w >= 0``).
    """
    c = as_matrices(dcm)
    c00, c01, c02 = c[..., 0, 0], c[..., 0, 1], c[..., 0, 2]
    c10, c11, c12 = c[..., 1, 0], c[..., 1, 1], c[..., 1, 2]
    c20, c21, c22 = c[..., 2, 0], c[..., 2, 1], c[..., 2, 2]
    tr = c00 + c11 + c22
    t0, t1, t2, t3 = 1.0 + tr, 1.0 + 2 * c00 - tr, 1.0 + 2 * c11 - tr, 1.0 + 2 * c22 - tr
    tm = np.maximum(np.maximum(t0, t1), np.maximum(t2, t3))
    # One-hot float masks of the pivot (first maximum): cheaper than argmax/choose.
    i0 = t0 == tm
    i1 = (t1 == tm) & ~i0
    i2 = (t2 == tm) & ~(i0 | i1)
    f0, f1, f2 = i0.astype(np.float64), i1.astype(np.float64), i2.astype(np.float64)
    f3 = 1.0 - f0 - f1 - f2
    d12, d20, d01 = c12 - c21, c20 - c02, c01 - c10
    s01, s20, s12 = c01 + c10, c20 + c02, c12 + c21
    # Row m of the symmetric matrix 4 b b^T; dividing by 2 sqrt(t_m) = 4 |b_m| gives b.
    w = f0 * tm + f1 * d12 + f2 * d20 + f3 * d01
    x = f0 * d12 + f1 * tm + f2 * s01 + f3 * s20
    y = f0 * d20 + f1 * s01 + f2 * tm + f3 * s12
    z = f0 * d01 + f1 * s20 + f2 * s12 + f3 * tm
    # Dividing by the signed value makes w >= 0 (canonical) in the same step.
    scale = np.copysign(0.5 / np.sqrt(tm), w)
    out = np.empty(c.shape[:-2] + (4,))
    out[..., 0] = w * scale
    out[..., 1] = x * scale
    out[..., 2] = y * scale
    out[..., 3] = z * scale
    if np.any(out[..., 0] == 0):  # 180 deg: apply the tie rule of quat_canonical
        return quat_canonical(out)
    return out


def quat_rate(q, w) -> np.ndarray:
    """Quaternion kinematic differential equation ``dq/dt = 1/2 q (x) (0, w)``.

    ``w`` is the body angular velocity of B relative to N, in B (rad/s);
    equals Schaub eq. (3.104) ``dq/dt = 1/2 [B(q)] w``.
    """
    q = as_vectors(q, 4, "q")
    w = as_vectors(w, 3, "w")
    zero = np.zeros(np.broadcast_shapes(q.shape[:-1], w.shape[:-1]) + (1,))
    return 0.5 * quat_multiply(
        q, np.concatenate([zero, np.broadcast_to(w, zero.shape[:-1] + (3,))], axis=-1)
    )


@chunked(1)
def quat_exp(rotvec) -> np.ndarray:
    """Unit quaternion ``(cos(theta/2), k sin(theta/2))`` of a rotation vector ``K = k theta``.

    Stable at ``theta -> 0`` (uses ``sinc``).
    """
    rotvec = as_vectors(rotvec, 3, "rotvec")
    theta = np.linalg.norm(rotvec, axis=-1)
    half = 0.5 * theta
    # np.sinc(x) = sin(pi x)/(pi x)
    s = 0.5 * np.sinc(half / np.pi)
    return np.concatenate([np.cos(half)[..., None], rotvec * s[..., None]], axis=-1)


@chunked(1)
def quat_log(q) -> np.ndarray:
    """Rotation vector ``k theta`` (rad) of a unit quaternion, ``theta`` in [0, pi].

    The quaternion is taken to its canonical sign first; stable near 0 and at pi.
    """
    q = quat_canonical(q)
    w = q[..., 0]
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    theta = 2.0 * np.arctan2(n, w)
    small = n < 1e-8
    safe_n = np.where(small, 1.0, n)
    # theta / sin(theta/2) -> 2/w (1 - n^2 / (3 w^2)) as n -> 0
    ws = np.where(small, w, 1.0)
    factor = np.where(small, 2.0 / ws * (1.0 - n * n / (3.0 * ws * ws)), theta / safe_n)
    return v * factor[..., None]


def add_quat(q1, q2) -> np.ndarray:
    """Successive rotations: ``q1 = b_BN``, ``q2 = b_FB`` -> ``b_FN`` (Basilisk ``addEP``)."""
    return quat_multiply(q1, q2)


def sub_quat(q, q1) -> np.ndarray:
    """Relative rotation: ``q = b_FN``, ``q1 = b_BN`` -> ``b_FB`` (Basilisk ``subEP``)."""
    return quat_multiply(quat_conjugate(q1), q)


def quat_angle_between(q1, q2) -> np.ndarray:
    """Angle (rad, in [0, pi]) of the rotation taking ``q1`` to ``q2``; sign-insensitive."""
    d = sub_quat(q2, q1)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))
