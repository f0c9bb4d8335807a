"""Exceptions raised by the kinematics library."""

from __future__ import annotations


class KinematicsError(ValueError):
    """Base class of every error the kinematics library raises on bad input."""


class NotARotationError(KinematicsError):
    """A matrix that was expected to be a direction cosine matrix is not one."""


class SingularityError(KinematicsError):
    """A minimal attitude set (Euler angles, CRP, MRP) was asked for at its singularity.

    ``index`` holds the (flattened) batch indices of the offending items when the
    call was a batch; for a time series (``propagate``) it is the first sample at
    which the singularity was met and ``t`` its time.
    """

    def __init__(self, message: str, index=None, t: float | None = None) -> None:
        super().__init__(message)
        self.index = index
        self.t = t
