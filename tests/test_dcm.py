import numpy as np
import pytest
from hypothesis import given
from mavkin import kinematics as k
from scipy.linalg import expm

from .conftest import unit_quaternions


@given(unit_quaternions(), unit_quaternions())
def test_composition_and_relative_are_matrix_products(q1, q2):
    c_bn = k.quat_to_dcm(q1)
    c_rb = k.quat_to_dcm(q2)
    c_rn = k.compose(c_rb, c_bn)
    assert k.is_dcm(c_rn)
    # Independent: v_R = [RB] ([BN] v_N) for a vector
    v = np.array([0.3, -1.2, 2.0])
    assert np.allclose(c_rn @ v, c_rb @ (c_bn @ v), atol=1e-14)
    assert np.allclose(k.relative(c_rn, c_bn), c_rb, atol=1e-14)


def test_check_dcm_names_what_is_wrong():
    with pytest.raises(k.NotARotationError, match="shape"):
        k.check_dcm(np.eye(2))
    with pytest.raises(k.NotARotationError, match="NaN"):
        k.check_dcm(np.full((3, 3), np.nan))
    with pytest.raises(k.NotARotationError, match="not orthonormal"):
        k.check_dcm(np.eye(3) * 1.01)
    with pytest.raises(k.NotARotationError, match="reflection"):
        k.check_dcm(np.diag([1.0, 1.0, -1.0]))
    batch = np.stack([np.eye(3), np.eye(3), 2 * np.eye(3)])
    with pytest.raises(k.NotARotationError, match="item 2"):
        k.check_dcm(batch)
    assert k.check_dcm(np.eye(3)).shape == (3, 3)


def test_is_dcm_batch_and_single():
    assert k.is_dcm(np.eye(3)) is True
    assert k.is_dcm(np.diag([1.0, -1.0, -1.0])) is True
    assert k.is_dcm(np.diag([1.0, 1.0, -1.0])) is False
    out = k.is_dcm(np.stack([np.eye(3), np.zeros((3, 3))]))
    assert out.tolist() == [True, False]


@given(unit_quaternions())
def test_orthonormalize_recovers_rotation_from_noise(q):
    c = k.quat_to_dcm(q)
    rng = np.random.default_rng(0)
    noisy = c + 1e-4 * rng.normal(size=(3, 3))
    fixed = k.orthonormalize(noisy)
    assert k.is_dcm(fixed, tol=1e-12)
    assert np.abs(fixed - c).max() < 1e-3


def test_orthonormalize_is_nearest_rotation():
    # The nearest rotation to diag(2, 1, 0.5) is the identity (polar factor).
    assert np.allclose(k.orthonormalize(np.diag([2.0, 1.0, 0.5])), np.eye(3))
    # A reflection's nearest rotation flips the axis of the smallest singular value.
    r = k.orthonormalize(np.diag([1.0, 1.0, -0.5]))
    assert np.isclose(np.linalg.det(r), 1.0)


def test_renormalize_reduces_drift():
    c = k.attitude_to_dcm(0.3, -0.4, 1.0)
    drifted = c + 1e-5 * np.array([[1, 2, 0], [0, -1, 1], [3, 0, 1.0]])
    before = np.abs(drifted @ drifted.T - np.eye(3)).max()
    after = np.abs(k.renormalize(drifted) @ k.renormalize(drifted).T - np.eye(3)).max()
    assert after < before / 100


def test_dcm_rate_matches_finite_difference():
    c = k.attitude_to_dcm(0.2, 0.1, -0.7)
    w = np.array([0.4, -0.3, 0.9])
    h = 1e-6
    # Independent: the matrix exponential of -[w~] h (scipy), central difference.
    wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    num = (expm(-wx * h) @ c - expm(wx * h) @ c) / (2 * h)
    assert np.allclose(k.dcm_rate(c, w), num, atol=1e-8)
    assert np.allclose(k.dcm_step(c, w, 0.3), expm(-wx * 0.3) @ c, atol=1e-14)


def test_rotation_angle_well_conditioned():
    for angle in (0.0, 1e-9, 0.5, np.pi - 1e-9, np.pi):
        c = k.prv_to_dcm(np.array([0.0, angle, 0.0]))
        assert k.rotation_angle(c) == pytest.approx(angle, abs=1e-14)
