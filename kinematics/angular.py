"""Angular velocity: the skew (cross-product) matrix, the transport theorem,
composition of angular velocities and small rotations.

All vectors are batch-first ``(..., 3)``; matrices ``(..., 3, 3)``.
"""

from __future__ import annotations

import numpy as np

from ._array import as_matrices, as_vectors


def skew(v) -> np.ndarray:
    """Return the cross-product matrix ``[v~]`` so that ``[v~] @ u == v x u``.

    ``[v~] = [[0, -v3, v2], [v3, 0, -v1], [-v2, v1, 0]]``.
    """
    v = as_vectors(v, 3, "v")
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def unskew(m) -> np.ndarray:
    """Inverse of :func:`skew`: the vector of the skew-symmetric part of ``m``."""
    m = as_matrices(m, "m")
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def transport_derivative(dfdt_b, w_bn, f) -> np.ndarray:
    """Transport theorem: the inertial derivative of a vector from its body derivative.

    ``N d/dt f = B d/dt f + w_BN x f`` with every vector in the same frame's
    components (typically B). Returns ``N d/dt f``.
    """
    dfdt_b = as_vectors(dfdt_b, 3, "dfdt_b")
    return dfdt_b + np.cross(as_vectors(w_bn, 3, "w_bn"), as_vectors(f, 3, "f"))


def compose_angular_velocity(w_01, w_12) -> np.ndarray:
    """Angular velocity addition ``w_02 = w_01 + w_12``.

    Both inputs must be expressed in the same frame (e.g. both in frame 2's
    components: map ``w_01`` first with ``[20] @ w_01`` if it is known in 0).
    The result is in that same frame.
    """
    return as_vectors(w_01, 3, "w_01") + as_vectors(w_12, 3, "w_12")


def small_rotation_dcm(d_e) -> np.ndarray:
    """First-order DCM of a small rotation vector: ``[BN] ~ I - [dE~]``.

    Valid to first order in ``|dE|`` (rad); the order of small rotations does not
    matter at that order. Not orthonormal: use :func:`kinematics.prv_to_dcm`
    for the exact rotation.
    """
    return np.eye(3) - skew(d_e)
