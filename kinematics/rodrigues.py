"""Classical (CRP) and modified (MRP) Rodrigues parameters.

CRP ``q = k tan(theta/2) = b_vec / b0`` (Schaub eq. 3.105), singular at 180 deg.
MRP ``s = k tan(theta/4) = b_vec / (1 + b0)`` (Schaub eq. 3.131), singular at
360 deg; the shadow set ``-s/|s|^2`` describes the same rotation, and switching
to it whenever ``|s| > 1`` keeps ``|s| <= 1`` (the short way round).
Arrays are ``(3,)`` or ``(..., 3)``.
"""

from __future__ import annotations

import numpy as np

from ._array import as_vectors, chunked
from .angular import skew
from .errors import SingularityError
from .quaternion import dcm_to_quat, quat_canonical

# |b0| below this makes a CRP meaningless (|q| > 1e12, past 180 deg - 2e-12 rad).
CRP_SINGULAR_TOL = 1e-12


def _sq(v: np.ndarray) -> np.ndarray:
    return np.sum(v * v, axis=-1)


# ---------------------------------------------------------------- CRP


def quat_to_crp(q) -> np.ndarray:
    """CRP ``b_vec / b0``; raises :class:`SingularityError` at 180 deg (``b0 = 0``)."""
    q = as_vectors(q, 4, "q")
    w = q[..., 0]
    bad = np.abs(w) < CRP_SINGULAR_TOL
    if np.any(bad):
        idx = np.flatnonzero(bad)
        raise SingularityError(
            f"CRP undefined at a 180 deg rotation ({idx.size} item(s)); use MRP or a quaternion",
            index=idx,
        )
    return q[..., 1:] / w[..., None]


@chunked(1)
def crp_to_quat(crp) -> np.ndarray:
    """Unit quaternion ``(1, q) / sqrt(1 + q.q)`` of a CRP (Schaub eq. 3.106)."""
    crp = as_vectors(crp, 3, "crp")
    d = 1.0 / np.sqrt(1.0 + _sq(crp))
    return np.concatenate([d[..., None], crp * d[..., None]], axis=-1)


@chunked(1)
def crp_to_dcm(crp) -> np.ndarray:
    """``[BN] = ((1 - q.q) I + 2 q q^T - 2 [q~]) / (1 + q.q)`` (Schaub eq. 3.112)."""
    crp = as_vectors(crp, 3, "crp")
    qq = _sq(crp)[..., None, None]
    outer = crp[..., :, None] * crp[..., None, :]
    return ((1.0 - qq) * np.eye(3) + 2.0 * outer - 2.0 * skew(crp)) / (1.0 + qq)


def dcm_to_crp(dcm) -> np.ndarray:
    """CRP of ``[BN]``; raises :class:`SingularityError` at 180 deg."""
    return quat_to_crp(dcm_to_quat(dcm))


def add_crp(q1, q2) -> np.ndarray:
    """Successive rotations ``q1`` (BN) then ``q2`` (FB) -> FN (Schaub eq. 3.118):

    ``q = (q2 + q1 - q2 x q1) / (1 - q2 . q1)``; raises at a 180 deg composite.
    """
    q1 = as_vectors(q1, 3, "q1")
    q2 = as_vectors(q2, 3, "q2")
    den = 1.0 - np.sum(q2 * q1, axis=-1)
    if np.any(np.abs(den) < CRP_SINGULAR_TOL):
        raise SingularityError("CRP composite is a 180 deg rotation")
    return (q2 + q1 - np.cross(q2, q1)) / den[..., None]


def sub_crp(q, q1) -> np.ndarray:
    """Relative rotation FB from ``q`` (FN) and ``q1`` (BN) (Schaub eq. 3.119)."""
    q = as_vectors(q, 3, "q")
    q1 = as_vectors(q1, 3, "q1")
    den = 1.0 + np.sum(q * q1, axis=-1)
    if np.any(np.abs(den) < CRP_SINGULAR_TOL):
        raise SingularityError("CRP relative rotation is a 180 deg rotation")
    return (q - q1 + np.cross(q, q1)) / den[..., None]


def crp_rate(crp, w) -> np.ndarray:
    """CRP kinematic differential equation ``dq/dt = 1/2 (I + [q~] + q q^T) w`` (Schaub 3.122)."""
    crp = as_vectors(crp, 3, "crp")
    w = as_vectors(w, 3, "w")
    return 0.5 * (w + np.cross(crp, w) + crp * np.sum(crp * w, axis=-1, keepdims=True))


# ---------------------------------------------------------------- MRP


def mrp_shadow(s) -> np.ndarray:
    """The shadow set ``-s / |s|^2`` (same rotation, other way round)."""
    s = as_vectors(s, 3, "mrp")
    n2 = _sq(s)
    if np.any(n2 == 0):
        raise SingularityError("the shadow of the zero MRP is at infinity")
    return -s / n2[..., None]


@chunked(1)
def mrp_switch(s, threshold: float = 1.0) -> np.ndarray:
    """Replace ``s`` by its shadow set where ``|s| > threshold`` (Schaub section 3.8.2)."""
    s = as_vectors(s, 3, "mrp")
    n2 = _sq(s)
    swap = n2 > threshold * threshold
    if not np.any(swap):
        return s
    safe = np.where(swap, n2, 1.0)
    return np.where(swap[..., None], -s / safe[..., None], s)


@chunked(1)
def quat_to_mrp(q) -> np.ndarray:
    """MRP ``b_vec / (1 + b0)`` of the canonical quaternion, so ``|s| <= 1`` (Schaub eq. 3.131)."""
    q = quat_canonical(q)
    return q[..., 1:] / (1.0 + q[..., 0])[..., None]


@chunked(1)
def mrp_to_quat(s) -> np.ndarray:
    """Unit quaternion ``((1 - s.s), 2 s) / (1 + s.s)`` of an MRP (Schaub eq. 3.133)."""
    s = as_vectors(s, 3, "mrp")
    x, y, z = s[..., 0], s[..., 1], s[..., 2]
    n2 = x * x + y * y + z * z
    d = 1.0 / (1.0 + n2)
    d2 = 2.0 * d
    out = np.empty(s.shape[:-1] + (4,))
    out[..., 0] = (1.0 - n2) * d
    out[..., 1] = x * d2
    out[..., 2] = y * d2
    out[..., 3] = z * d2
    return out


@chunked(1)
def mrp_to_dcm(s) -> np.ndarray:
    """``[BN] = I + (8 [s~]^2 - 4 (1 - s.s) [s~]) / (1 + s.s)^2`` (Schaub eq. 3.140)."""
    s = as_vectors(s, 3, "mrp")
    n2 = _sq(s)[..., None, None]
    k = skew(s)
    return np.eye(3) + (8.0 * (k @ k) - 4.0 * (1.0 - n2) * k) / (1.0 + n2) ** 2


@chunked(2)
def dcm_to_mrp(dcm) -> np.ndarray:
    """MRP with ``|s| <= 1`` of ``[BN]`` (through Sheppard's quaternion)."""
    q = dcm_to_quat(dcm)  # already canonical, w >= 0
    return q[..., 1:] / (1.0 + q[..., 0])[..., None]


def add_mrp(s1, s2) -> np.ndarray:
    """Successive rotations ``s1`` (BN) then ``s2`` (FB) -> FN, ``|s| <= 1`` (Schaub eq. 3.152):

    ``s = ((1 - |s1|^2) s2 + (1 - |s2|^2) s1 - 2 s2 x s1) / (1 + |s1|^2 |s2|^2 - 2 s1 . s2)``.
    Where the denominator nears 0 (a composite near 360 deg) ``s1`` is replaced
    by its shadow first, as Basilisk's ``addMRP`` does.
    """
    s1 = as_vectors(s1, 3, "s1")
    s2 = as_vectors(s2, 3, "s2")
    s1, s2 = np.broadcast_arrays(s1, s2)
    n1, n2 = _sq(s1), _sq(s2)
    den = 1.0 + n1 * n2 - 2.0 * np.sum(s1 * s2, axis=-1)
    near = np.abs(den) < 0.1
    if np.any(near):
        s1 = np.where(near[..., None], -s1 / np.where(near, n1, 1.0)[..., None], s1)
        n1 = _sq(s1)
        den = 1.0 + n1 * n2 - 2.0 * np.sum(s1 * s2, axis=-1)
    num = (1.0 - n1)[..., None] * s2 + (1.0 - n2)[..., None] * s1 - 2.0 * np.cross(s2, s1)
    return mrp_switch(num / den[..., None])


def sub_mrp(s, s1) -> np.ndarray:
    """Relative rotation FB from ``s`` (FN) and ``s1`` (BN): ``add_mrp(-s1, s)``."""
    return add_mrp(-as_vectors(s1, 3, "s1"), as_vectors(s, 3, "s"))


def mrp_rate(s, w) -> np.ndarray:
    """MRP kinematic differential equation (Schaub eq. 3.163):

    ``ds/dt = 1/4 ((1 - s.s) I + 2 [s~] + 2 s s^T) w``, ``w`` body rate in B (rad/s).
    """
    s = as_vectors(s, 3, "mrp")
    w = as_vectors(w, 3, "w")
    n2 = _sq(s)[..., None]
    return 0.25 * (
        (1.0 - n2) * w + 2.0 * np.cross(s, w) + 2.0 * s * np.sum(s * w, axis=-1, keepdims=True)
    )


# ---------------------------------------------------------------- CRP <-> MRP


def mrp_to_crp(s) -> np.ndarray:
    """CRP ``2 s / (1 - s.s)`` of an MRP; raises at 180 deg (``|s| = 1``)."""
    s = as_vectors(s, 3, "mrp")
    den = 1.0 - _sq(s)
    if np.any(np.abs(den) < CRP_SINGULAR_TOL):
        raise SingularityError("CRP undefined at a 180 deg rotation (|MRP| = 1)")
    return 2.0 * s / den[..., None]


def crp_to_mrp(crp) -> np.ndarray:
    """MRP ``q / (1 + sqrt(1 + q.q))`` of a CRP, ``|s| < 1``."""
    crp = as_vectors(crp, 3, "crp")
    return crp / (1.0 + np.sqrt(1.0 + _sq(crp)))[..., None]


def mrp_to_prv(s) -> np.ndarray:
    """Principal rotation vector of an MRP: ``4 atan(|s|) s/|s|``, stable near 0."""
    s = as_vectors(s, 3, "mrp")
    n = np.sqrt(_sq(s))
    small = n < 1e-8
    safe = np.where(small, 1.0, n)
    f = np.where(small, 4.0 * (1.0 - n * n / 3.0), 4.0 * np.arctan(n) / safe)
    return s * f[..., None]


def prv_to_mrp(prv) -> np.ndarray:
    """MRP ``k tan(theta/4)`` of a principal rotation vector, then switched to ``|s| <= 1``."""
    prv = as_vectors(prv, 3, "prv")
    th = np.sqrt(_sq(prv))
    small = th < 1e-8
    safe = np.where(small, 1.0, th)
    f = np.where(small, 0.25 * (1.0 + th * th / 48.0), np.tan(0.25 * th) / safe)
    return mrp_switch(prv * f[..., None])
