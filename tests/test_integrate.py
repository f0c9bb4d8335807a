import numpy as np
import pytest
from mavkin import kinematics as k
from scipy.spatial.transform import Rotation as R

from .conftest import scipy_to_quat


def constant_rate_case(n=10_001, duration=50.0):
    w = np.array([0.3, -0.2, 0.5])
    t = np.linspace(0.0, duration, n)
    gyro = np.tile(w, (n, 1))
    q0 = k.attitude_to_quat(0.1, 0.2, 0.3)
    # Closed form, independent of our code: scipy composes [NB](t) = [NB](0) exp(w t).
    r = R.from_quat(np.roll(q0, -1)) * R.from_rotvec(w[None, :] * t[:, None])
    return gyro, t, q0, scipy_to_quat(r)


def angle_error(q, ref):
    return k.quat_angle_between(q, ref)


def test_constant_rate_10000_steps_quaternion():
    gyro, t, q0, ref = constant_rate_case()
    out = k.propagate(gyro, t, q0, "quat")
    assert out.shape == (t.size, 4)
    assert np.all(out[:, 0] >= 0)
    assert angle_error(out, ref).max() < 1e-9


def test_constant_rate_10000_steps_dcm():
    gyro, t, q0, ref = constant_rate_case()
    out = k.propagate(gyro, t, k.quat_to_dcm(q0), "dcm")
    assert np.all(k.is_dcm(out, tol=1e-12))
    assert angle_error(k.dcm_to_quat(out), ref).max() < 1e-9


def test_constant_rate_10000_steps_mrp():
    gyro, t, q0, ref = constant_rate_case()
    out = k.propagate(gyro, t, k.quat_to_mrp(q0), "mrp")
    assert np.linalg.norm(out, axis=1).max() <= 1 + 1e-12
    # The rotation passes 180 deg several times: shadow switching happened.
    assert np.linalg.norm(out, axis=1).max() > 0.99
    assert angle_error(k.mrp_to_quat(out), ref).max() < 1e-9


def test_single_exact_steps_and_rk4():
    w = np.array([0.1, 0.4, -0.3])
    q0 = k.attitude_to_quat(0.5, -0.3, 2.0)
    ref = scipy_to_quat(R.from_quat(np.roll(q0, -1)) * R.from_rotvec(w * 0.7))
    assert angle_error(k.quat_step(q0, w, 0.7), ref) < 1e-14
    c = k.dcm_step(k.quat_to_dcm(q0), w, 0.7)
    assert angle_error(k.dcm_to_quat(c), ref) < 1e-14
    # RK4 on the MRP ODE, 700 steps of 1 ms: fourth order, tiny error.
    s = k.quat_to_mrp(q0)
    for i in range(700):
        s = k.rk4_step(lambda x, _t: k.mrp_rate(x, w), s, i * 1e-3, 1e-3)
    assert angle_error(k.mrp_to_quat(s), ref) < 1e-12


def coning_truth(t, amp=0.05, freq=2.0):
    """Classical coning: q(t) = exp(a cos(Wt) x + a sin(Wt) y) about a fixed frame,
    whose body rate is known in closed form (w = 2 * vec(q* dq/dt))."""
    omega = 2 * np.pi * freq
    rv = amp * np.stack([np.cos(omega * t), np.sin(omega * t), np.zeros_like(t)], axis=-1)
    r = R.from_rotvec(rv)
    # Body rate by central differences of the scipy truth (independent of our integrator).
    h = 1e-6
    rp = R.from_rotvec(
        amp * np.stack([np.cos(omega * (t + h)), np.sin(omega * (t + h)), 0 * t], -1)
    )
    rm = R.from_rotvec(
        amp * np.stack([np.cos(omega * (t - h)), np.sin(omega * (t - h)), 0 * t], -1)
    )
    w = ((r.inv() * rp).as_rotvec() - (r.inv() * rm).as_rotvec()) / (2 * h)
    return scipy_to_quat(r), w


def test_coning_motion_second_order_accuracy():
    errors = {}
    for rate in (100, 200):
        t = np.arange(0, 10, 1 / rate)
        truth, w = coning_truth(t)
        with_coning = k.propagate(w, t, truth[0], "quat", coning=True)
        without = k.propagate(w, t, truth[0], "quat", coning=False)
        errors[rate] = angle_error(with_coning, truth).max(), angle_error(without, truth).max()
    # Second order: doubling the sample rate quarters the error.
    assert 3.5 < errors[100][0] / errors[200][0] < 4.5
    # Coning drift that the plain trapezoid misses; the Bortz term removes about half of it.
    assert errors[200][0] < 0.6 * errors[200][1]
    for rep, init, back in (
        ("dcm", k.quat_to_dcm(truth[0]), k.dcm_to_quat),
        ("mrp", k.quat_to_mrp(truth[0]), k.mrp_to_quat),
    ):
        out = back(k.propagate(w, t, init, rep))
        assert angle_error(out, with_coning).max() < 1e-9


def test_euler321_propagation_agrees_away_from_singularity():
    t = np.linspace(0, 5, 1001)
    w = np.stack([0.2 * np.sin(t), 0.1 + 0 * t, 0.3 * np.cos(t)], axis=-1)
    q0 = k.attitude_to_quat(0.1, 0.2, 0.3)
    e = k.propagate(w, t, k.quat_to_euler(q0, "321"), "euler321")
    q = k.propagate(w, t, q0, "quat")
    assert angle_error(k.euler_to_quat(e, "321"), q).max() < 1e-8


def test_euler321_propagation_reports_singularity_through_pitch_90():
    t = np.linspace(0, 10, 2001)
    gyro = np.tile([0.0, 0.3, 0.0], (t.size, 1))  # pitch up at 0.3 rad/s: 90 deg at 5.236 s
    with pytest.raises(k.SingularityError) as info:
        k.propagate(gyro, t, np.zeros(3), "euler321")
    assert 5.1 < info.value.t < 5.3
    assert info.value.index == int(np.searchsorted(t, info.value.t))
    # The quaternion goes straight through.
    q = k.propagate(gyro, t, [1.0, 0, 0, 0], "quat")
    _, pitch, _ = k.quat_to_attitude(q[-1])
    assert pitch == pytest.approx(np.pi - 3.0, abs=1e-9)


def test_propagate_validates_input():
    with pytest.raises(ValueError, match="representation"):
        k.propagate(np.zeros((3, 3)), np.arange(3.0), [1, 0, 0, 0], "rpy")
    with pytest.raises(ValueError, match="non-decreasing"):
        k.propagate(np.zeros((3, 3)), np.array([0, 2, 1.0]), [1, 0, 0, 0])
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        k.propagate(np.zeros((3, 3)), np.arange(4.0), [1, 0, 0, 0])


def test_propagate_odd_and_tiny_lengths():
    for n in (1, 2, 3, 7, 64, 65):
        t = np.arange(n) * 0.01
        g = np.tile([0.1, 0.2, 0.3], (n, 1))
        out = k.propagate(g, t, [1.0, 0, 0, 0])
        ref = k.quat_exp(np.array([0.1, 0.2, 0.3]) * t[:, None])
        assert angle_error(out, ref).max() < 1e-13
