"""Shared test helpers: hypothesis strategies for rotations, scipy adapters."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

settings.register_profile(
    "mavkin", deadline=None, max_examples=200, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("mavkin")

IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def unit_quaternions(draw):
    """Unit quaternions, scalar first, uniformly-ish over SO(3) (normalised 4-vectors)."""
    v = np.array([draw(finite) for _ in range(4)])
    n = np.linalg.norm(v)
    if n < 1e-3:
        v, n = np.array([1.0, 0.0, 0.0, 0.0]), 1.0
    return v / n


@st.composite
def rotation_vectors(draw, max_angle: float = np.pi):
    axis = np.array([draw(finite) for _ in range(3)])
    n = np.linalg.norm(axis)
    if n < 1e-3:
        axis, n = np.array([0.0, 0.0, 1.0]), 1.0
    angle = draw(st.floats(0.0, max_angle))
    return axis / n * angle


def scipy_to_quat(r) -> np.ndarray:
    """scipy Rotation (active, scalar last) -> our quaternion (scalar first, [NB] = R(q))."""
    x = r.as_quat()
    return np.concatenate([x[..., 3:], x[..., :3]], axis=-1)


def scipy_dcm(r) -> np.ndarray:
    """Our [BN] of a scipy Rotation: scipy's active matrix is [NB]."""
    return np.swapaxes(r.as_matrix(), -1, -2)


def same_rotation_quat(a, b, atol=1e-12) -> bool:
    """Quaternions equal up to sign."""
    a, b = np.asarray(a), np.asarray(b)
    d = np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))
    return bool(np.all(d <= atol))


def require(module: str):
    """Import a module; skip locally when missing, fail in CI (where everything must exist)."""
    try:
        return __import__(module)
    except ImportError:
        if IN_CI:
            raise
        pytest.skip(f"{module} not installed")
