"""GPS velocity matching on synthetic flights: the tilt and heading error of a known wrong
attitude (scipy's Rotation builds the wrong attitude), the weight of a bad scale, and the
GPS delay found from the data."""

import dataclasses
import math

import numpy as np
import pytest
from mavkin.kinematics.complementary import ComplementarySettings
from mavkin.kinematics.velocitymatch import VelocityMatch
from scipy.spatial.transform import Rotation

G = 9.80665
RATE = 100.0  # Hz of the IMU increments
GPS_HZ = 5.0


def velocity(t):
    """NED m/s: a figure of sinusoids (accelerations up to ~1.6 m/s^2 horizontally)."""
    return np.array(
        [4.0 * math.sin(0.4 * t), 3.0 * math.sin(0.55 * t + 1.0), 0.5 * math.sin(0.3 * t)]
    )


def acceleration(t):
    return np.array(
        [1.6 * math.cos(0.4 * t), 1.65 * math.cos(0.55 * t + 1.0), 0.15 * math.cos(0.3 * t)]
    )


def fly(vm, seconds, wrong=None, scale=1.0, delay=0.0, split=True):
    """IMU increments ``[NB]_est f dt`` (``[NB]_est = wrong^-1 [NB]_true``: the estimate
    is the truth turned by ``wrong``'s inverse) and GPS fixes reporting the velocity
    ``delay`` s late; returns every match."""
    out = []
    n_gps = int(round(RATE / GPS_HZ))
    inv = (wrong or Rotation.identity()).inv()
    x, y, z, w = inv.as_quat()  # the estimate's attitude, had the body been level and north
    for k in range(int(seconds * RATE)):
        t = k / RATE
        if k % n_gps == 0:
            m = vm.fix(t, tuple(velocity(t - delay)), split_heading=split)
            if m is not None:
                out.append(m)
        if vm.started:
            # mid-interval specific force (NED), integrated over dt by the midpoint rule
            f_n = acceleration(t + 0.5 / RATE) - np.array([0.0, 0.0, G])
            inc = inv.apply(f_n * scale) / RATE
            vm.hist.append((t + 1.0 / RATE, *inc, (w, x, y, z)))
    return out


def test_the_match_of_a_turned_estimate_is_its_heading_error():
    vm = VelocityMatch(ComplementarySettings(gps_delay=0.0))
    ms = fly(vm, 30.0, wrong=Rotation.from_rotvec([0.0, 0.0, 0.07]))  # 4 deg of heading
    with_heading = [m for m in ms if m.heading_error is not None]
    assert len(with_heading) > 50  # the flight accelerates most of the time
    for m in with_heading:
        assert m.heading_error == pytest.approx(0.07, abs=1e-4)
        assert m.error[2] == m.heading_error
        assert abs(m.error[0]) < 1e-4 and abs(m.error[1]) < 1e-4  # no tilt once split off
        assert m.weight > 0.99


def test_the_match_of_a_tilted_estimate_is_its_tilt():
    delta = np.array([0.015, -0.012, 0.0])  # 1.1 deg of tilt
    vm = VelocityMatch(ComplementarySettings(gps_delay=0.0))
    ms = fly(vm, 30.0, wrong=Rotation.from_rotvec(delta), split=False)
    assert len(ms) > 100
    for m in ms:
        assert m.error[2] == 0.0
        # f x e / (|f| |e|) is the sine of the turn: the small angle to a few percent,
        # less the part about f itself (f is within 10 deg of vertical here)
        assert m.error[0] == pytest.approx(delta[0], abs=1.5e-3)
        assert m.error[1] == pytest.approx(delta[1], abs=1.5e-3)


def test_an_accelerometer_with_a_wrong_scale_is_weighed_down():
    vm = VelocityMatch(ComplementarySettings(gps_delay=0.0))
    good = fly(vm, 10.0)
    vm = VelocityMatch(ComplementarySettings(gps_delay=0.0))
    bad = fly(vm, 10.0, scale=1.1)  # 10 % long against the 8 % gps_norm_sigma
    assert min(m.weight for m in good) > 0.99
    assert max(m.weight for m in bad) < 0.6


@pytest.mark.parametrize("true_delay", [0.1, 0.2])
def test_the_gps_delay_is_found_from_the_data(true_delay):
    vm = VelocityMatch(ComplementarySettings())  # gps_delay None: estimated
    fly(vm, 60.0, delay=true_delay)
    assert vm.delay == pytest.approx(true_delay)


def test_a_given_gps_delay_is_the_one_in_use_and_reported():
    s = dataclasses.replace(ComplementarySettings(), gps_delay=0.15)
    vm = VelocityMatch(s)
    fly(vm, 20.0, delay=0.25)
    assert vm.delay == 0.15
