"""Principal rotation vector (angle-axis, rotation vector) ``K = k theta``.

``[BN] = exp(-[K~]) = cos(theta) I - sin(theta) [k~] + (1 - cos(theta)) k k^T``
(Schaub eq. 3.72); ``theta`` in rad. Conversions go through the quaternion,
which keeps them stable near ``theta = 0`` and exactly at 180 deg.
"""

from __future__ import annotations

import numpy as np

from ._array import as_vectors, chunked
from .angular import skew
from .quaternion import dcm_to_quat, quat_conjugate, quat_exp, quat_log, quat_multiply, quat_to_dcm


def prv_to_quat(prv) -> np.ndarray:
    """Quaternion of a principal rotation vector (rad)."""
    return quat_exp(prv)


def quat_to_prv(q) -> np.ndarray:
    """Principal rotation vector (rad, angle in [0, pi]) of a unit quaternion."""
    return quat_log(q)


@chunked(1)
def prv_to_dcm(prv) -> np.ndarray:
    """``[BN]`` of a principal rotation vector: the Rodrigues formula (Schaub eq. 3.72)."""
    return quat_to_dcm(quat_exp(prv))


@chunked(2)
def dcm_to_prv(dcm) -> np.ndarray:
    """Principal rotation vector (the matrix logarithm) of ``[BN]``, angle in [0, pi].

    Exactly at 180 deg the axis sign is that of the canonical quaternion.
    """
    return quat_log(dcm_to_quat(dcm))


def add_prv(p1, p2) -> np.ndarray:
    """Successive rotations ``p1`` (BN) then ``p2`` (FB) -> FN."""
    return quat_log(quat_multiply(quat_exp(p1), quat_exp(p2)))


def sub_prv(p, p1) -> np.ndarray:
    """Relative rotation FB from ``p`` (FN) and ``p1`` (BN)."""
    return quat_log(quat_multiply(quat_conjugate(quat_exp(p1)), quat_exp(p)))


def prv_rate(prv, w) -> np.ndarray:
    """PRV kinematic differential equation (Schaub eq. 3.80):

    ``dK/dt = [I + 1/2 [K~] + 1/theta^2 (1 - (theta/2) cot(theta/2)) [K~]^2] w``

    ``w`` body rate in B (rad/s). Singular only at ``theta = 2 pi``; near 0 the
    coefficient uses its series ``1/12 + theta^2/720``.
    """
    prv = as_vectors(prv, 3, "prv")
    w = as_vectors(w, 3, "w")
    theta = np.linalg.norm(prv, axis=-1)
    small = theta < 1e-4
    th = np.where(small, 1.0, theta)
    coef = np.where(
        small, 1.0 / 12.0 + theta**2 / 720.0, (1.0 - 0.5 * th / np.tan(0.5 * th)) / th**2
    )
    k = skew(prv)
    m = np.eye(3) + 0.5 * k + coef[..., None, None] * (k @ k)
    return np.einsum("...ij,...j->...i", m, w)
