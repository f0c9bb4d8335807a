import numpy as np
import pytest
from hypothesis import given
from mavkin import kinematics as k
from scipy.spatial.transform import Rotation as R

from .conftest import same_rotation_quat, scipy_dcm, scipy_to_quat, unit_quaternions


def test_quat_dcm_against_scipy():
    r = R.random(2000, random_state=3)
    q = scipy_to_quat(r)
    assert np.abs(k.quat_to_dcm(q) - scipy_dcm(r)).max() < 1e-15 * 4
    back = k.dcm_to_quat(scipy_dcm(r))
    assert np.all(back[:, 0] >= 0)
    assert same_rotation_quat(back, q, 1e-15 * 4)


@given(unit_quaternions())
def test_round_trip_and_orthonormal(q):
    c = k.quat_to_dcm(q)
    assert k.is_dcm(c, tol=1e-14)
    assert same_rotation_quat(k.dcm_to_quat(c), q, 1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_multiply_is_composition(q1, q2):
    # b_FN = b_BN (x) b_FB  <->  [FN] = [FB][BN]
    c = k.quat_to_dcm(k.quat_multiply(q1, q2))
    assert np.abs(c - k.quat_to_dcm(q2) @ k.quat_to_dcm(q1)).max() < 1e-14 * 10
    # scipy (active, composition r1 * r2 = apply r2 then r1) agrees: [NF] = [NB][BF]
    r = R.from_quat(np.roll(q1, -1)) * R.from_quat(np.roll(q2, -1))
    assert same_rotation_quat(scipy_to_quat(r), k.add_quat(q1, q2), 1e-14 * 10)
    assert same_rotation_quat(k.sub_quat(k.add_quat(q1, q2), q1), q2, 1e-12)


def test_sheppard_at_180_degrees_each_axis():
    for axis in np.eye(3):
        c = k.prv_to_dcm(axis * np.pi)
        q = k.dcm_to_quat(c)
        assert q[0] == pytest.approx(0.0, abs=1e-15)
        assert np.allclose(np.abs(q[1:]), axis)
        assert np.allclose(k.quat_to_dcm(q), c, atol=1e-15)
    # A generic 180 deg axis too.
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    q = k.dcm_to_quat(k.prv_to_dcm(axis * np.pi))
    assert same_rotation_quat(q, np.concatenate([[0.0], axis]), 1e-15 * 8)


def test_canonical_sign():
    q = k.quat_canonical(np.array([[-0.5, 0.5, 0.5, 0.5], [0.0, 0.0, -1.0, 0.0]]))
    assert q.tolist() == [[0.5, -0.5, -0.5, -0.5], [0.0, 0.0, 1.0, 0.0]]


def test_normalize_and_conjugate():
    q = k.quat_normalize([2.0, 0.0, 0.0, 0.0])
    assert q.tolist() == [1.0, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="zero"):
        k.quat_normalize([0.0, 0.0, 0.0, 0.0])
    p = k.attitude_to_quat(0.1, 0.2, 0.3)
    assert same_rotation_quat(k.quat_multiply(p, k.quat_conjugate(p)), [1, 0, 0, 0], 1e-15)


@given(unit_quaternions())
def test_exp_log_against_scipy_rotvec(q):
    rv = k.quat_log(q)
    ref = R.from_quat(np.roll(q, -1)).as_rotvec()
    # Same rotation; at exactly pi both signs are valid.
    assert np.allclose(k.prv_to_dcm(rv), k.prv_to_dcm(ref), atol=1e-12)
    assert same_rotation_quat(k.quat_exp(rv), q, 1e-12)


def test_exp_log_near_zero():
    v = np.array([1e-12, -2e-12, 3e-13])
    q = k.quat_exp(v)
    assert np.allclose(k.quat_log(q), v, rtol=1e-10, atol=0)


def test_quat_rate_matches_schaub_b_matrix():
    q = k.quat_normalize([0.3, -0.4, 0.5, 0.7])
    w = np.array([0.2, -0.1, 0.4])
    b0, b1, b2, b3 = q
    bmat = np.array([[-b1, -b2, -b3], [b0, -b3, b2], [b3, b0, -b1], [-b2, b1, b0]])
    assert np.allclose(k.quat_rate(q, w), 0.5 * bmat @ w, atol=1e-16 * 10)


def test_angle_between():
    q1 = k.attitude_to_quat(0.0, 0.0, 0.1)
    q2 = k.attitude_to_quat(0.0, 0.0, 0.3)
    assert k.quat_angle_between(q1, q2) == pytest.approx(0.2)
    assert k.quat_angle_between(q1, -q1) == pytest.approx(0.0, abs=1e-15)


@given(unit_quaternions(), unit_quaternions())
def test_add_sub_prv(q1, q2):
    p1, p2 = k.quat_to_prv(q1), k.quat_to_prv(q2)
    p = k.add_prv(p1, p2)
    assert np.abs(k.prv_to_dcm(p) - k.quat_to_dcm(q2) @ k.quat_to_dcm(q1)).max() < 1e-12
    assert np.abs(k.prv_to_dcm(k.sub_prv(p, p1)) - k.quat_to_dcm(q2)).max() < 1e-12
    # the PRV angle is in [0, pi]
    assert np.linalg.norm(p) <= np.pi + 1e-12


def test_scalar_frame_rotations_match_scipy():
    from mavkin.kinematics.scalar import body_to_nav, nav_to_body
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(8)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        R = Rotation.from_quat(q[[1, 2, 3, 0]])  # body to NED
        assert np.allclose(body_to_nav(q, v), R.apply(v), atol=1e-12)
        assert np.allclose(nav_to_body(q, v), R.inv().apply(v), atol=1e-12)
