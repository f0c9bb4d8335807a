"""The accelerometer's bias, learnt beside the filter (kinematics/accelbias.py), on synthetic
hovering flights built with scipy's Rotation: what yaw turns make observable, what a
vehicle that never turns cannot tell, what the filter gains by subtracting it, and a GPS
glitch counted and left out."""

import math

import numpy as np
import pytest
from mavkin.kinematics.complementary import ComplementaryFilter, ComplementarySettings
from scipy.spatial.transform import Rotation

G = 9.80665
RATE = 50.0  # Hz, IMU
GPS_EVERY = 10  # IMU samples: 5 Hz
MAG_N = np.array([0.22, 0.05, 0.42])  # gauss, NED
BIAS = np.array([0.06, -0.08, 0.04])  # m/s^2, body FRD


def yaw_rate(t: float, turns: bool) -> float:
    """rad/s about down: a 90 deg turn (2 s at 45 deg/s) every 10 s, alternating sides."""
    if not turns or t < 20.0 or t % 10.0 >= 2.0:
        return 0.0
    return math.radians(45.0) * (1.0 if int(t // 10.0) % 2 else -1.0)


def hover(
    seconds: float, turns: bool, glitch_at: float | None = None, compass: bool = True,
    stuck: tuple[float, float] | None = None, **settings,
):  # fmt: skip
    """A level hover (GPS velocity zero, 0.03 m/s of noise), yawing by ``turns``, with
    ``BIAS`` on the accelerometer. Returns the filter and the roll/pitch errors (deg) of
    every sample from 60 s on."""
    rng = np.random.default_rng(7)
    f = ComplementaryFilter(ComplementarySettings(gps_delay=0.0, **settings))
    yaw, errs, frozen = 0.3, [], None
    n = int(seconds * RATE)
    for k in range(n):
        t = k / RATE
        r = yaw_rate(t, turns)
        # the attitude at t (the gyro reads the rate of the interval just ended)
        yaw += r / RATE
        true = Rotation.from_euler("ZYX", [yaw, 0.0, 0.0])  # [NB]: body to NED
        down_b = true.inv().apply([0.0, 0.0, -G])  # specific force of a hover, body
        gyro = (rng.normal(0, 0.002), rng.normal(0, 0.002), r + rng.normal(0, 0.002))
        accel = tuple(down_b + BIAS + rng.normal(0, 0.05, 3))
        mag = tuple(true.inv().apply(MAG_N) + rng.normal(0, 0.002, 3))
        if stuck is not None and stuck[0] <= t < stuck[1]:
            frozen = frozen if stuck[0] < t else (gyro, accel, mag)  # one sample, repeated
            gyro, accel, mag = frozen
        f.update(t, gyro, accel, mag if compass else None)
        if k % GPS_EVERY == 0 and k > 0:  # a fix comes after the IMU sample of its time
            v = rng.normal(0, 0.03, 3)
            if glitch_at is not None and abs(t - glitch_at) < 1e-9:
                v = v + np.array([6.0, -4.0, 0.0])  # one velocity 7 m/s off
            f.gps_velocity(t, tuple(v))
        if t >= 60.0:
            w, x, y, z = f.q
            est = Rotation.from_quat([x, y, z, w])
            e = (true.inv() * est).as_euler("ZYX", degrees=True)  # yaw, pitch, roll
            errs.append((e[2], e[1]))
    return f, np.array(errs)


@pytest.fixture(scope="module")
def turning():
    return hover(240.0, turns=True)


def test_yaw_turns_make_the_horizontal_bias_observable_and_it_is_learnt(turning):
    f, _ = turning
    d = f.diag
    est, sd = np.array(d.accel_bias), np.array(d.accel_bias_sigma)
    # at one heading a body x/y bias looks like a tilt; after a yaw turn it no longer does
    assert np.all(sd < 0.02), sd
    assert np.all(np.abs(est - BIAS) < 3 * sd), (est, sd)
    # known to 3-5 sigmas: subtracted but for its shrinkage (b (1 - (1.5 sigma / b)^2))
    assert np.all(np.abs(np.array(d.accel_bias_applied) - BIAS) < 0.02)
    # the velocity noise is learnt from the innovations: the GPS's 0.03 m/s a component,
    # differenced between fixes
    assert math.sqrt(f._ab._vel_var) == pytest.approx(0.03 * math.sqrt(2), rel=0.25)


def test_subtracting_the_bias_takes_the_tilt_error_it_caused(turning):
    _, errs_on = turning
    _, errs_off = hover(240.0, turns=True, accel_bias=False)
    rms_on = np.sqrt(np.mean(errs_on**2, axis=0))
    rms_off = np.sqrt(np.mean(errs_off**2, axis=0))
    # the bias tilts a filter that trusts its accelerometer by b/g: 0.47 deg roll, 0.35 pitch
    assert rms_off[0] > 0.3 and rms_off[1] > 0.2, rms_off
    assert np.all(rms_on < 0.5 * rms_off), (rms_on, rms_off)


def test_a_vehicle_that_never_turns_learns_only_the_vertical_bias():
    f, _ = hover(180.0, turns=False)
    d = f.diag
    est, sd = np.array(d.accel_bias), np.array(d.accel_bias_sigma)
    # x and y: a tilt error and a bias give the same residual at one heading; the
    # uncertainty stays near its 0.2 m/s^2 prior, and nothing is subtracted
    assert sd[0] > 0.1 and sd[1] > 0.1, sd
    assert d.accel_bias_applied[0] == 0.0 and d.accel_bias_applied[1] == 0.0
    # z: along the thrust, a tilt moves nothing; the GPS's vertical velocity shows it
    assert sd[2] < 0.01 and abs(est[2] - BIAS[2]) < 3 * sd[2], (est, sd)


def test_a_gps_glitch_is_counted_and_left_out():
    f, _ = hover(150.0, turns=True, glitch_at=140.0)
    # the one bad velocity is in two velocity changes, into it and out of it: each is an
    # outlier, or comes when the tilt it implies is too large to learn from
    fixes = f.diag.accel_bias_fixes
    assert 1 <= fixes["outliers"] <= 2 and fixes["used"] > 500, fixes
    assert np.all(np.abs(np.array(f.diag.accel_bias) - BIAS) < 0.02)


def test_nothing_is_learnt_or_subtracted_when_switched_off():
    f, _ = hover(90.0, turns=True, accel_bias=False)
    assert f.diag.accel_bias is None and f.diag.accel_bias_applied == (0.0, 0.0, 0.0)
    f, _ = hover(90.0, turns=True, accel_bias_feedback=False)
    assert f.diag.accel_bias is not None and f.diag.accel_bias_applied == (0.0, 0.0, 0.0)


def test_without_a_compass_the_bias_is_learnt_all_the_same():
    # our heading is then the gyro's alone and drifts; the bias is in the body frame, and
    # our attitude maps the measured integral and the bias alike: the heading error cancels
    f, _ = hover(240.0, turns=True, compass=False)
    est, sd = np.array(f.diag.accel_bias), np.array(f.diag.accel_bias_sigma)
    assert f.diag.heading_source != "mag"
    assert np.all(sd < 0.02) and np.all(np.abs(est - BIAS) < 3 * sd), (est, sd)


def test_a_stuck_imu_teaches_the_bias_nothing():
    # 10 s of one repeated sample while the vehicle goes on turning: nothing is learnt from
    # it, our error is lost track of and found again, and the bias is still the truth's
    f, _ = hover(240.0, turns=True, stuck=(100.5, 110.5))
    d = f.diag
    est, sd = np.array(d.accel_bias), np.array(d.accel_bias_sigma)
    assert d.accel_bias_fixes["lost_track"] >= 1, d.accel_bias_fixes
    assert np.all(sd < 0.02) and np.all(np.abs(est - BIAS) < 3 * sd), (est, sd)
