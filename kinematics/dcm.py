"""Direction cosine matrices.

A DCM ``dcm_bn`` (``[BN]``) maps components in frame N to components in
frame B: ``v_B = [BN] v_N``. ``[NB] = [BN]^T`` and ``det [BN] = +1``.
Arrays are ``(3, 3)`` or a batch ``(..., 3, 3)``.
"""

from __future__ import annotations

import numpy as np

from ._array import as_matrices, as_vectors
from .angular import skew
from .errors import NotARotationError

DEFAULT_TOL = 1e-9


def _orthonormality_error(dcm: np.ndarray) -> np.ndarray:
    gram = dcm @ np.swapaxes(dcm, -1, -2)
    return np.max(np.abs(gram - np.eye(3)), axis=(-1, -2))


def is_dcm(dcm, tol: float = DEFAULT_TOL) -> np.ndarray | bool:
    """True where ``dcm`` is orthonormal with ``det = +1`` within ``tol``.

    Returns a bool for a single matrix, a bool array of the batch shape otherwise.
    NaN or inf entries make an item False.
    """
    dcm = as_matrices(dcm)
    ok = np.all(np.isfinite(dcm), axis=(-1, -2))
    with np.errstate(invalid="ignore"):
        ok &= _orthonormality_error(dcm) <= tol
        ok &= np.abs(np.linalg.det(dcm) - 1.0) <= tol * 3
    return bool(ok) if ok.ndim == 0 else ok


def check_dcm(dcm, tol: float = DEFAULT_TOL, name: str = "dcm") -> np.ndarray:
    """Return ``dcm`` as a float array, or raise :class:`NotARotationError`.

    The message names what is wrong (shape, non-finite entries, orthonormality
    error with its size, or a reflection with ``det = -1``) and the first
    offending batch index.
    """
    try:
        dcm = as_matrices(dcm, name)
    except ValueError as exc:
        raise NotARotationError(str(exc)) from None
    flat = dcm.reshape(-1, 3, 3)
    finite = np.all(np.isfinite(flat), axis=(-1, -2))
    if not finite.all():
        i = int(np.argmin(finite))
        raise NotARotationError(f"{name} item {i} has NaN or infinite entries")
    err = _orthonormality_error(flat)
    if (err > tol).any():
        i = int(np.argmax(err))
        raise NotARotationError(
            f"{name} item {i} is not orthonormal: max |C C^T - I| = {err[i]:.3g} > tol {tol:g}"
        )
    det = np.linalg.det(flat)
    if (np.abs(det - 1.0) > 3 * tol).any():
        i = int(np.argmax(np.abs(det - 1.0)))
        kind = "a reflection" if det[i] < 0 else "not a rotation"
        raise NotARotationError(f"{name} item {i} has det = {det[i]:.6g} ({kind}), expected +1")
    return dcm


def orthonormalize(dcm) -> np.ndarray:
    """Nearest rotation matrix in the Frobenius norm (polar decomposition by SVD).

    ``C = U S V^T`` -> ``U diag(1, 1, det(U V^T)) V^T``, so the result has ``det = +1``.
    """
    dcm = as_matrices(dcm)
    u, _, vt = np.linalg.svd(dcm)
    d = np.linalg.det(u @ vt)
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def renormalize(dcm) -> np.ndarray:
    """Cheap renormalisation used by DCM filters (Premerlani and Bizard, "Direction
    Cosine Matrix IMU: Theory", eqs. 18-21).

    The orthogonality error ``e = r0 . r1`` of the first two rows is split
    between them, the third row is rebuilt as their cross product, and each
    row is scaled by the first-order ``(3 - r.r)/2``. Exact only for small
    errors; call it every step, not after large drift.
    """
    dcm = as_matrices(dcm)
    r0, r1 = dcm[..., 0, :], dcm[..., 1, :]
    e = np.sum(r0 * r1, axis=-1, keepdims=True)
    a = r0 - 0.5 * e * r1
    b = r1 - 0.5 * e * r0
    c = np.cross(a, b)
    rows = [0.5 * (3.0 - np.sum(x * x, axis=-1, keepdims=True)) * x for x in (a, b, c)]
    return np.stack(rows, axis=-2)


def compose(dcm_rb, dcm_bn) -> np.ndarray:
    """Successive rotations: ``[RN] = [RB][BN]``."""
    return as_matrices(dcm_rb, "dcm_rb") @ as_matrices(dcm_bn, "dcm_bn")


def relative(dcm_rn, dcm_bn) -> np.ndarray:
    """Relative rotation of R with respect to B: ``[RB] = [RN][BN]^T``."""
    return as_matrices(dcm_rn, "dcm_rn") @ np.swapaxes(as_matrices(dcm_bn, "dcm_bn"), -1, -2)


def dcm_rate(dcm_bn, w) -> np.ndarray:
    """DCM kinematic differential equation ``d[BN]/dt = -[w~][BN]``.

    ``w`` is the angular velocity of B relative to N in B components (rad/s).
    """
    return -skew(as_vectors(w, 3, "w")) @ as_matrices(dcm_bn, "dcm_bn")


def rotation_angle(dcm) -> np.ndarray:
    """Principal rotation angle in [0, pi] (rad) of each DCM, well conditioned everywhere.

    Uses ``atan2(|vee(C - C^T)|/2, (tr C - 1)/2)`` instead of ``acos`` alone.
    """
    dcm = as_matrices(dcm)
    s = 0.5 * np.sqrt(
        (dcm[..., 1, 2] - dcm[..., 2, 1]) ** 2
        + (dcm[..., 2, 0] - dcm[..., 0, 2]) ** 2
        + (dcm[..., 0, 1] - dcm[..., 1, 0]) ** 2
    )
    c = 0.5 * (np.trace(dcm, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(s, c)
