"""The complementary filter and the gyro-only propagators in isolation."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavkin import kinematics as k
from mavkin.kinematics.complementary import ComplementaryFilter, ComplementarySettings
from mavkin.kinematics.propagators import GyroPropagators
from mavkin.kinematics.scalar import attitude_to_quat
from scipy.spatial.transform import Rotation as R

from .conftest import scipy_to_quat

G = 9.80665


def static_run(
    f, seconds, gyro=(0.0, 0.0, 0.0), accel=(0.0, 0.0, -G), mag=None, rate=100.0, t0=0.0
):
    n = int(seconds * rate)
    for i in range(1, n + 1):
        f.update(t0 + i / rate, gyro, accel, mag)
    return t0 + n / rate


def test_aligns_from_the_accelerometer_and_magnetometer():
    # truth: roll 10, pitch -5, yaw 40 deg; accelerometer and field in body from scipy
    roll, pitch, yaw = np.radians([10.0, -5.0, 40.0])
    r = R.from_euler("ZYX", [yaw, pitch, roll])  # active [NB]
    f_b = r.inv().apply([0.0, 0.0, -G])
    field_n = np.array([0.23, 0.05, -0.53])
    m_b = r.inv().apply(field_n)
    decl = math.atan2(field_n[1], field_n[0])
    f = ComplementaryFilter(ComplementarySettings(declination=decl))
    static_run(f, 0.2, accel=tuple(f_b), mag=tuple(m_b))
    assert f.diag.aligned
    got = np.degrees(f.euler())
    assert got == pytest.approx([10.0, -5.0, 40.0], abs=0.05)


def test_converges_from_a_wrong_attitude_and_learns_the_gyro_bias():
    bias = np.radians([0.5, -0.3, 0.2])
    f = ComplementaryFilter(ComplementarySettings(init_seconds=0.0))
    f.align(attitude_to_quat(math.radians(8), math.radians(-6), 0.0), 0.0)
    field = (0.23, 0.0, -0.53)
    static_run(f, 300, gyro=tuple(bias), mag=field)
    roll, pitch, yaw = np.degrees(f.euler())
    assert abs(roll) < 0.2 and abs(pitch) < 0.2 and abs(yaw) < 0.5
    assert np.degrees(f.bias) == pytest.approx(np.degrees(bias), abs=0.05)
    assert f.diag.tilt_source == "accelerometer" and f.diag.heading_source == "mag"


def test_accelerometer_ignored_when_not_one_g():
    f = ComplementaryFilter()
    t = static_run(f, 1.0)
    f.update(t + 0.01, (0, 0, 0), (0.0, 0.0, -2 * G))
    assert f.diag.accel_ignored and f.diag.accel_weight == 0.0
    # the up reference is low-passed (accel_lp_tau, 20 ms): the jolt fades in a few samples
    for i in range(2, 12):
        f.update(t + 0.01 * i, (0, 0, 0), (0.0, 0.0, -G))
    assert not f.diag.accel_ignored and 1 <= f.diag.accel_ignored_count <= 3


def test_an_accelerometer_that_reads_the_wrong_g_is_weighed_down_and_the_bias_held():
    """On the ground under heavy vibration an accelerometer can read 0.87 g steadily (seen
    in ArduPilot SITL): its tilt would be wrong, so its weight falls and the bias is held."""
    f = ComplementaryFilter(ComplementarySettings(init_seconds=0.0))
    t = static_run(f, 1.0)
    assert f.diag.accel_weight > 0.99 and not f.diag.bias_held
    tilted = (0.0, 0.87 * G * math.sin(0.2), -0.87 * G * math.cos(0.2))  # 11 deg of false roll
    bias0 = list(f.bias)
    for i in range(1, 1001):  # 10 s
        f.update(t + 0.01 * i, (0, 0, 0), tilted)
    assert f.diag.accel_weight < 0.05 and f.diag.bias_held
    assert f.diag.accel_norm == pytest.approx(0.87 * G, rel=0.01)  # a 3 s running mean
    roll = math.degrees(f.euler()[0])
    # without the weight, 10 s at kp 0.1 roll 7.3 deg towards the false tilt; the running
    # mean of |f| takes a few seconds (accel_norm_tau, 3 s, so that a manoeuvre's own
    # acceleration is not taken for a fault) to see it: 4.2 deg
    assert abs(roll) < 5.0
    moved = max(abs(a - b) for a, b in zip(f.bias, bias0, strict=True))
    assert math.degrees(moved) < 0.1  # deg/s (0.065): learnt for half a second, then held


def test_noise_is_measured_from_the_samples():
    rng = np.random.default_rng(3)
    f = ComplementaryFilter()
    t = 0.0
    for _ in range(2000):  # 10 s at 200 Hz
        t += 0.005
        g = rng.normal(0.0, 0.05, 3)  # rad/s
        a = (0.0, 0.0, -G) + rng.normal(0.0, 2.0, 3)  # m/s^2
        f.update(t, tuple(g), tuple(a))
    assert f.diag.accel_noise == pytest.approx(2.0, rel=0.1)
    assert f.diag.gyro_noise == pytest.approx(0.05, rel=0.1)


def test_centripetal_correction_keeps_tilt_in_a_coordinated_turn():
    # level-ish turn: bank phi, speed V, yaw rate r = g tan(phi) / V; the accelerometer
    # sees only lift along body -z, tilted by phi from the vertical.
    V, phi = 20.0, math.radians(20)  # |f| = 1.06 g: inside the rejection gate
    r = G * math.tan(phi) / V
    settings = ComplementarySettings(init_seconds=0.0, kp=2.0)
    results = {}
    for centripetal in (False, True):
        settings.use_centripetal = centripetal
        f = ComplementaryFilter(settings)
        f.align(attitude_to_quat(phi, 0.0, 0.0), 0.0)
        psi = 0.0
        for i in range(1, 3001):
            t = i / 100
            psi = r * t
            gyro = (0.0, r * math.sin(phi), r * math.cos(phi))  # body rates of the turn
            accel = (0.0, 0.0, -G / math.cos(phi))
            vel = (V * math.cos(psi), V * math.sin(psi), 0.0)
            f.update(t, gyro, accel, None, vel if centripetal else None)
        results[centripetal] = abs(math.degrees(f.euler()[0]) - 20.0)
    assert results[True] < 0.5 < results[False]


def test_gyro_propagators_agree_with_kinematics_propagate():
    rng = np.random.default_rng(3)
    n = 2000
    t = np.arange(n) / 200.0
    gyro = np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)
    q0 = k.quat_normalize([0.9, 0.1, -0.2, 0.3])
    ref = k.propagate(gyro, t, q0, coning=False)
    gp = GyroPropagators(list(q0))
    for i in range(n):
        gp.step(*gyro[i], 0.005 if i else 0.0)
    for name in ("quat", "dcm", "mrp"):
        q = gp.quats()[name]
        assert np.degrees(k.quat_angle_between(q, ref[-1])) < 1e-6, name
    q = gp.quats()["euler321"]
    assert q is not None  # it passed near the singularity once and re-initialised there
    assert np.degrees(k.quat_angle_between(q, ref[-1])) < 1e-4


def test_euler_propagator_flags_pitch_90_and_reinitialises():
    gp = GyroPropagators([1.0, 0.0, 0.0, 0.0])
    dt = 0.005
    n = int(math.pi / 0.5 / dt)
    for _ in range(n):  # pitch up through 180 deg at 0.5 rad/s
        gp.step(0.0, 0.5, 0.0, dt)
    e = gp.euler
    assert e.singular_events == 1 and e.reinits == 1 and not e.singular
    # the others went straight through to an inverted attitude
    q = gp.quats()["quat"]
    assert (
        np.degrees(k.quat_angle_between(q, scipy_to_quat(R.from_euler("Y", n * dt * 0.5)))) < 1e-6
    )
    # the MRP went round the short way: through |s| = 1 at 180 deg, never beyond
    assert np.linalg.norm(gp.mrp.s) <= 1.0 + 1e-12
    assert np.degrees(k.quat_angle_between(gp.quats()["mrp"], q)) < 1e-6
    assert np.degrees(k.quat_angle_between(gp.quats()["euler321"], q)) < 1.0


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_pi_against_the_complex_argument(a):
    from mavkin.kinematics.scalar import wrap_pi

    w = wrap_pi(a)
    assert -math.pi <= w <= math.pi
    # same direction as the unwrapped angle (numpy's complex argument is independent of it)
    assert abs(math.remainder(w - float(np.angle(np.exp(1j * a))), 2 * math.pi)) < 1e-9
