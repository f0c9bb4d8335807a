import numpy as np
import pytest
from hypothesis import given
from mavkin import kinematics as k
from scipy.spatial.transform import Rotation as R

from .conftest import (
    rotation_vectors,
    same_rotation_quat,
    scipy_dcm,
    scipy_to_quat,
    unit_quaternions,
)


def test_mrp_against_scipy():
    r = R.random(2000, random_state=5)
    # scipy's MRP is the |s| <= 1 set of the active rotation: the same numbers as ours.
    assert np.abs(k.dcm_to_mrp(scipy_dcm(r)) - r.as_mrp()).max() < 1e-14
    s = r.as_mrp()
    assert np.abs(k.mrp_to_dcm(s) - scipy_dcm(r)).max() < 1e-14
    assert same_rotation_quat(k.mrp_to_quat(s), scipy_to_quat(r), 1e-14)


@given(unit_quaternions())
def test_mrp_round_trips(q):
    s = k.quat_to_mrp(q)
    assert np.linalg.norm(s) <= 1 + 1e-15
    assert same_rotation_quat(k.mrp_to_quat(s), q, 1e-12)
    c = k.quat_to_dcm(q)
    assert np.abs(k.mrp_to_dcm(s) - c).max() < 1e-12
    assert k.is_dcm(k.mrp_to_dcm(s), tol=1e-13)


@given(unit_quaternions())
def test_mrp_shadow_is_the_same_rotation(q):
    s = k.quat_to_mrp(q)
    if np.linalg.norm(s) < 1e-3:
        return
    sh = k.mrp_shadow(s)
    assert np.abs(k.mrp_to_dcm(sh) - k.mrp_to_dcm(s)).max() < 1e-9
    sw = k.mrp_switch(sh)
    assert np.abs(k.mrp_to_dcm(sw) - k.mrp_to_dcm(s)).max() < 1e-9
    if np.linalg.norm(s) < 1 - 1e-9:  # at |s| = 1 both sets have unit norm: no switch
        assert np.allclose(sw, s, atol=1e-12)


def test_mrp_switch_at_unit_norm():
    s = np.array([1.0, 0.0, 0.0])  # 180 deg: |s| = 1, its own shadow up to sign
    assert np.array_equal(k.mrp_switch(s), s)
    assert np.allclose(k.mrp_shadow(s), -s)
    assert np.allclose(k.mrp_to_dcm(s), k.mrp_to_dcm(-s))
    just_over = np.array([1.0 + 1e-9, 0.0, 0.0])
    sw = k.mrp_switch(just_over)
    assert np.linalg.norm(sw) < 1.0
    assert np.allclose(k.mrp_to_dcm(sw), k.mrp_to_dcm(just_over), atol=1e-12)
    # threshold parameter
    assert np.array_equal(k.mrp_switch([0.6, 0, 0], threshold=0.5), k.mrp_shadow([0.6, 0, 0]))
    with pytest.raises(k.SingularityError):
        k.mrp_shadow([0.0, 0.0, 0.0])


@given(unit_quaternions(), unit_quaternions())
def test_add_sub_mrp(q1, q2):
    s1, s2 = k.quat_to_mrp(q1), k.quat_to_mrp(q2)
    s = k.add_mrp(s1, s2)
    assert np.linalg.norm(s) <= 1 + 1e-12
    assert np.abs(k.mrp_to_dcm(s) - k.quat_to_dcm(q2) @ k.quat_to_dcm(q1)).max() < 1e-10
    back = k.sub_mrp(s, s1)
    assert np.abs(k.mrp_to_dcm(back) - k.quat_to_dcm(q2)).max() < 1e-10


def test_add_mrp_near_360_composite():
    s = np.array([1.0, 0.0, 0.0])  # 180 deg about x, twice -> identity
    out = k.add_mrp(s, s)
    assert np.allclose(k.mrp_to_dcm(out), np.eye(3), atol=1e-12)


@given(rotation_vectors(max_angle=np.pi - 1e-3))
def test_crp_round_trips(rv):
    q = k.quat_exp(rv)
    c = k.quat_to_crp(q)
    assert np.allclose(c, rv / max(np.linalg.norm(rv), 1e-300) * np.tan(np.linalg.norm(rv) / 2))
    assert np.abs(k.crp_to_dcm(c) - k.quat_to_dcm(q)).max() < 1e-9
    assert same_rotation_quat(k.crp_to_quat(c), q, 1e-12)
    assert np.allclose(k.dcm_to_crp(k.quat_to_dcm(q)), c, rtol=1e-9, atol=1e-12)
    assert np.allclose(k.mrp_to_crp(k.crp_to_mrp(c)), c, rtol=1e-9, atol=1e-12)


def test_crp_singular_at_180():
    with pytest.raises(k.SingularityError, match="180"):
        k.dcm_to_crp(k.prv_to_dcm([0.0, np.pi, 0.0]))
    with pytest.raises(k.SingularityError):
        k.mrp_to_crp([0.0, 1.0, 0.0])


@given(rotation_vectors(max_angle=1.4), rotation_vectors(max_angle=1.4))
def test_add_sub_crp(r1, r2):
    q1, q2 = k.quat_exp(r1), k.quat_exp(r2)
    c = k.add_crp(k.quat_to_crp(q1), k.quat_to_crp(q2))
    assert np.abs(k.crp_to_dcm(c) - k.quat_to_dcm(q2) @ k.quat_to_dcm(q1)).max() < 1e-10
    back = k.sub_crp(c, k.quat_to_crp(q1))
    assert np.allclose(back, k.quat_to_crp(q2), atol=1e-9)


@pytest.mark.parametrize(
    "rate, to_dcm, from_quat",
    [
        (k.mrp_rate, k.mrp_to_dcm, k.quat_to_mrp),
        (k.crp_rate, k.crp_to_dcm, k.quat_to_crp),
        (k.prv_rate, k.prv_to_dcm, k.quat_to_prv),
    ],
)
def test_rates_match_finite_differences(rate, to_dcm, from_quat):
    rng = np.random.default_rng(11)
    for _ in range(30):
        q = k.quat_exp(rng.normal(size=3) * 0.8)
        x = from_quat(q)
        w = rng.normal(size=3)
        xdot = rate(x, w)
        h = 1e-6
        cp, cm, c = to_dcm(x + h * xdot), to_dcm(x - h * xdot), to_dcm(x)
        wx = -(cp - cm) / (2 * h) @ c.T
        assert np.allclose([wx[2, 1], wx[0, 2], wx[1, 0]], w, atol=1e-7)


def test_prv_rate_near_zero_uses_series():
    w = np.array([0.1, 0.2, 0.3])
    assert np.allclose(k.prv_rate(np.zeros(3), w), w)
    assert np.allclose(k.prv_rate([1e-6, 0, 0], w), k.prv_rate([1e-3, 0, 0], w), atol=1e-3)


@given(rotation_vectors())
def test_direct_conversions_agree_with_dcm_path(rv):
    q = k.quat_exp(rv)
    s = k.quat_to_mrp(q)
    assert np.allclose(k.mrp_to_prv(s), k.quat_to_prv(q), atol=1e-12) or np.isclose(
        np.linalg.norm(rv), np.pi
    )
    assert np.abs(k.mrp_to_dcm(k.prv_to_mrp(rv)) - k.prv_to_dcm(rv)).max() < 1e-12
