import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavkin import kinematics as k
from scipy.spatial.transform import Rotation as R

from .conftest import scipy_dcm, scipy_to_quat, unit_quaternions

SEQS = k.SEQUENCES


def scipy_seq(seq: str) -> str:
    # Our passive [BN] = R_k R_j R_i is scipy's intrinsic (upper-case) active sequence ijk.
    return "".join("XYZ"[int(c) - 1] for c in seq)


def angles_for(seq, a1, a2, a3):
    if k.euler.is_symmetric(seq):
        return np.array([a1, 0.05 + a2 * (np.pi - 0.1), a3])
    return np.array([a1, a2 * (np.pi / 2 - 0.05), a3])


@pytest.mark.parametrize("seq", SEQS)
def test_euler_to_dcm_matches_scipy(seq):
    rng = np.random.default_rng(int(seq))
    angles = rng.uniform(-np.pi, np.pi, size=(500, 3))
    r = R.from_euler(scipy_seq(seq), angles)
    assert np.abs(k.euler_to_dcm(angles, seq) - scipy_dcm(r)).max() < 1e-14
    q = k.euler_to_quat(angles, seq)
    assert np.all(q[:, 0] >= 0)
    ref = scipy_to_quat(r)
    assert np.abs(np.minimum(np.abs(q - ref).max(-1), np.abs(q + ref).max(-1))).max() < 1e-14


@pytest.mark.parametrize("seq", SEQS)
def test_dcm_to_euler_matches_scipy(seq):
    r = R.random(500, random_state=int(seq))
    mine = k.dcm_to_euler(scipy_dcm(r), seq)
    ref = r.as_euler(scipy_seq(seq))
    diff = np.angle(np.exp(1j * (mine - ref)))
    assert np.abs(diff).max() < 1e-12


@pytest.mark.parametrize("seq", SEQS)
@given(a1=st.floats(-3.1, 3.1), a2=st.floats(-1, 1), a3=st.floats(-3.1, 3.1))
def test_round_trip_away_from_singularity(seq, a1, a2, a3):
    if k.euler.is_symmetric(seq):
        a2 = abs(a2)
    e = angles_for(seq, a1, a2, a3)
    back = k.dcm_to_euler(k.euler_to_dcm(e, seq), seq)
    assert np.abs(np.angle(np.exp(1j * (back - e)))).max() <= 1e-12
    back_q = k.quat_to_euler(k.euler_to_quat(e, seq), seq)
    assert np.abs(np.angle(np.exp(1j * (back_q - e)))).max() <= 1e-12


@pytest.mark.parametrize("seq", SEQS)
@given(q=unit_quaternions())
def test_any_rotation_reproduced(seq, q):
    e, singular = k.quat_to_euler(q, seq, return_singular=True)
    assert k.euler.is_symmetric(seq) or abs(e[1]) <= np.pi / 2 + 1e-15
    assert np.abs(k.euler_to_dcm(e, seq) - k.quat_to_dcm(q)).max() <= 1e-12


@pytest.mark.parametrize("seq", [s for s in SEQS if s[0] != s[2]])
@pytest.mark.parametrize("mid", [np.pi / 2, -np.pi / 2])
def test_gimbal_lock_asymmetric_folds_into_first_angle(seq, mid):
    e = np.array([0.7, mid, -0.4])
    c = k.euler_to_dcm(e, seq)
    back, singular = k.dcm_to_euler(c, seq, return_singular=True)
    assert bool(singular)
    assert back[2] == 0.0
    assert back[1] == pytest.approx(mid, abs=1e-8)
    assert np.abs(k.euler_to_dcm(back, seq) - c).max() <= 1e-12
    assert k.euler_singular(back, seq)


@pytest.mark.parametrize("seq", [s for s in SEQS if s[0] == s[2]])
@pytest.mark.parametrize("mid", [0.0, np.pi])
def test_gimbal_lock_symmetric(seq, mid):
    e = np.array([0.7, mid, -0.4])
    c = k.euler_to_dcm(e, seq)
    back, singular = k.dcm_to_euler(c, seq, return_singular=True)
    assert bool(singular)
    assert back[2] == 0.0
    assert np.abs(k.euler_to_dcm(back, seq) - c).max() <= 1e-12


def test_pitch_90_mavlink_helpers():
    c = k.attitude_to_dcm(0.3, np.pi / 2, 1.0)
    roll, pitch, yaw = k.dcm_to_attitude(c)
    assert roll == 0.0 and pitch == pytest.approx(np.pi / 2)
    # At +90 deg pitch only yaw - roll is observable: 1.0 - 0.3.
    assert yaw == pytest.approx(0.7, abs=1e-9)
    assert np.abs(k.attitude_to_dcm(roll, pitch, yaw) - c).max() <= 1e-12


def test_mavlink_order_and_frame():
    # Yaw 90 deg: body x (forward) points east: v_B = [BN] v_N maps east (0,1,0) to forward.
    c = k.attitude_to_dcm(0.0, 0.0, np.pi / 2)
    assert np.allclose(c @ np.array([0.0, 1.0, 0.0]), [1.0, 0.0, 0.0])
    # Pitch up 10 deg: gravity (down in N) appears with negative... forward component -g sin(p)
    c = k.attitude_to_dcm(0.0, np.radians(10), 0.0)
    g_b = c @ np.array([0.0, 0.0, 1.0])
    assert g_b[0] == pytest.approx(-np.sin(np.radians(10)))
    r, p, y = k.quat_to_attitude(k.attitude_to_quat(0.1, -0.2, 3.0))
    assert (r, p, y) == pytest.approx((0.1, -0.2, 3.0))


@pytest.mark.parametrize("seq", SEQS)
def test_euler_rates_matrix_against_scipy_finite_difference(seq):
    rng = np.random.default_rng(7)
    sym = k.euler.is_symmetric(seq)
    for _ in range(20):
        e = angles_for(seq, *rng.uniform(-1, 1, 3) * [3, 1, 3])
        if sym:
            e[1] = abs(e[1])
        w = rng.normal(size=3)
        de = k.euler_rate(e, w, seq)
        h = 1e-6
        # Independent: scipy builds the rotation; w = vee(-dC/dt C^T).
        cp = scipy_dcm(R.from_euler(scipy_seq(seq), e + h * de))
        cm = scipy_dcm(R.from_euler(scipy_seq(seq), e - h * de))
        c = scipy_dcm(R.from_euler(scipy_seq(seq), e))
        wx = -(cp - cm) / (2 * h) @ c.T
        w_num = np.array([wx[2, 1], wx[0, 2], wx[1, 0]])
        assert np.allclose(w_num, w, atol=1e-7)
        m_inv = k.euler_rates_matrix_inverse(e, seq)
        assert np.allclose(m_inv @ de, w, atol=1e-12)


def test_euler_321_gamma_closed_form():
    yaw, pitch, roll = 0.3, 0.4, -0.5
    b = k.euler_rates_matrix([yaw, pitch, roll], "321")
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    ref = np.array([[0, sr, cr], [0, cr * cp, -sr * cp], [cp, sr * sp, cr * sp]]) / cp
    assert np.allclose(b, ref, atol=1e-15)


@pytest.mark.parametrize("seq", SEQS)
def test_euler_rates_raise_at_singularity(seq):
    mid = 0.0 if k.euler.is_symmetric(seq) else np.pi / 2
    with pytest.raises(k.SingularityError) as info:
        k.euler_rate([0.1, mid, 0.2], [0.1, 0.2, 0.3], seq)
    assert info.value.index.tolist() == [0]


@pytest.mark.parametrize("seq", ["321", "313", "123"])
@given(q1=unit_quaternions(), q2=unit_quaternions())
def test_add_sub_euler(seq, q1, q2):
    e1 = k.quat_to_euler(q1, seq)
    e2 = k.quat_to_euler(q2, seq)
    e = k.add_euler(e1, e2, seq)
    assert np.abs(k.euler_to_dcm(e, seq) - k.quat_to_dcm(q2) @ k.quat_to_dcm(q1)).max() < 1e-12
    back = k.sub_euler(e, e1, seq)
    assert np.abs(k.euler_to_dcm(back, seq) - k.quat_to_dcm(q2)).max() < 1e-12


def test_bad_sequence_is_named():
    with pytest.raises(ValueError, match="'322'"):
        k.euler_to_dcm([0, 0, 0], "322")


def test_batch_shapes():
    e = np.zeros((2, 5, 3))
    assert k.euler_to_dcm(e, "321").shape == (2, 5, 3, 3)
    assert k.dcm_to_euler(np.broadcast_to(np.eye(3), (4, 3, 3)), "313").shape == (4, 3)


@pytest.mark.parametrize("seq", ["321", "313", "123"])
def test_mrp_to_euler_matches_scipy(seq):
    r = R.random(10_000, random_state=9)  # more than one block of the batch code
    ref = r.as_euler(scipy_seq(seq))
    got = k.mrp_to_euler(r.as_mrp(), seq)
    assert np.abs(np.angle(np.exp(1j * (got - ref)))).max() < 1e-12


@given(
    st.floats(-math.pi, math.pi),
    st.floats(-1e-6, 1e-6) | st.floats(-math.pi / 2, math.pi / 2),
    st.floats(-math.pi, math.pi),
    st.sampled_from([1.0, -1.0]),
)
def test_the_batch_and_per_sample_quat_to_attitude_agree_even_at_the_gimbal_lock(r, dp, y, sign):
    """One formula under one name: kinematics.quat_to_attitude on arrays and
    kinematics.scalar.quat_to_attitude on floats give the same angles, also within 1e-6
    rad of pitch +-90 deg (where quat_to_euler's convention differs)."""
    from mavkin.kinematics import scalar

    pitch = math.copysign(math.pi / 2, dp) - dp if abs(dp) < 1e-5 else dp
    q = sign * k.attitude_to_quat(r, pitch, y)
    batch = k.quat_to_attitude(q)
    one = scalar.quat_to_attitude(*q.tolist())
    for b, s in zip(batch, one, strict=True):
        assert abs(math.remainder(float(b) - s, 2 * math.pi)) < 1e-12


def test_quat_to_attitude_names_a_bad_shape():
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 4\)"):
        k.quat_to_attitude([1.0, 0.0, 0.0])
