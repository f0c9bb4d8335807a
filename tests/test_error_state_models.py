"""The error-state filter's measurement models (mavkin.kinematics.error_state_models):
the heading's and the up reference's rows against finite differences of their
definitions, the Euler angles' sigmas at and away from the singularity, and a fixed
wing's turn acceleration against the level turn's closed form and ``R (w x v)``."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from mavkin.kinematics.deadreckoning import STANDARD_GRAVITY
from mavkin.kinematics.error_state_models import (
    angle_sigma,
    gravity_rows,
    heading_row,
    turn_acceleration,
)
from scipy.spatial.transform import Rotation


def _yaw(C: np.ndarray) -> float:
    return math.atan2(C[1, 0], C[0, 0])


@pytest.mark.parametrize("seed", range(30))
def test_heading_row_is_the_yaw_derivative(seed: int) -> None:
    rng = random.Random(200 + seed)
    euler = (rng.uniform(-3, 3), rng.uniform(-1.4, 1.4), rng.uniform(-3, 3))
    C = Rotation.from_euler("ZYX", euler[::-1]).as_matrix()
    row = heading_row(tuple(C.ravel()))
    eps = 1e-7
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        num = (_yaw(Rotation.from_rotvec(d).as_matrix() @ C)
               - _yaw(Rotation.from_rotvec(-d).as_matrix() @ C)) / (2 * eps)  # fmt: skip
        assert row[i] == pytest.approx(num, abs=1e-6)
    assert row[3:] == [0.0] * 12


@pytest.mark.parametrize("seed", range(30))
def test_gravity_rows_are_the_residual_and_its_derivatives(seed: int) -> None:
    rng = random.Random(300 + seed)
    C = Rotation.random(random_state=300 + seed).as_matrix()
    ba = np.array([rng.gauss(0, 0.2) for _ in range(3)])
    accel = np.array([rng.gauss(0, 2) for _ in range(3)]) + [0, 0, -9.8]
    an, ae = rng.gauss(0, 1), rng.gauss(0, 1)
    yn, hn, ye, he = gravity_rows(tuple(C.ravel()), tuple(ba), accel, (an, ae))

    def residual(dtheta, dba):
        f = Rotation.from_rotvec(dtheta).as_matrix() @ C @ (accel - ba - dba)
        return np.array([f[0] - an, f[1] - ae])

    r0 = residual(np.zeros(3), np.zeros(3))
    assert (yn, ye) == pytest.approx(tuple(-r0), abs=1e-12)
    eps = 1e-6
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        dth = (residual(d, np.zeros(3)) - residual(-d, np.zeros(3))) / (2 * eps)
        dba = (residual(np.zeros(3), d) - residual(np.zeros(3), -d)) / (2 * eps)
        # the true residual is 0: 0 = r0 + H dx, so H is the residual's derivative
        assert (hn[i], he[i]) == pytest.approx(tuple(dth), abs=1e-6)
        assert (hn[12 + i], he[12 + i]) == pytest.approx(tuple(dba), abs=1e-6)
    assert hn[3:12] == he[3:12] == [0.0] * 9


def _euler(C: np.ndarray) -> np.ndarray:
    roll = math.atan2(C[2, 1], C[2, 2])
    pitch = -math.asin(max(-1.0, min(1.0, C[2, 0])))
    return np.array([roll, pitch, _yaw(C)])


@pytest.mark.parametrize("seed", range(20))
def test_angle_sigma_is_the_euler_covariance_to_first_order(seed: int) -> None:
    rng = random.Random(400 + seed)
    euler = (rng.uniform(-3, 3), rng.uniform(-1.3, 1.3), rng.uniform(-3, 3))
    C = Rotation.from_euler("ZYX", euler[::-1]).as_matrix()
    A = np.array([[rng.gauss(0, 0.01) for _ in range(3)] for _ in range(3)])
    Pt = A @ A.T
    eps = 1e-7
    J = np.zeros((3, 3))
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        diff = _euler(Rotation.from_rotvec(d).as_matrix() @ C) - _euler(
            Rotation.from_rotvec(-d).as_matrix() @ C
        )
        J[:, i] = ((diff + math.pi) % (2 * math.pi) - math.pi) / (2 * eps)
    expected = np.sqrt(np.diag(J @ Pt @ J.T))
    got = angle_sigma(list(Pt.ravel()), tuple(C.ravel()))
    assert got == pytest.approx(tuple(expected), rel=1e-5, abs=1e-9)


@pytest.mark.parametrize("pitch_deg", [90.0, -90.0])
def test_angle_sigma_at_the_singularity_is_finite(pitch_deg: float) -> None:
    # at +-90 deg any tilt moves the pitch by its size (and only down): the pitch's sigma
    # is the tilt's; roll and yaw are one angle there, reported finite
    C = Rotation.from_euler("ZYX", [0.3, math.radians(pitch_deg), 0.2]).as_matrix()
    Pt = np.diag([1e-4, 1e-4, 1e-4])
    roll, pitch, yaw = angle_sigma(list(Pt.ravel()), tuple(C.ravel()))
    assert all(math.isfinite(v) for v in (roll, pitch, yaw))
    assert pitch == pytest.approx(0.01, rel=1e-6)


def test_angle_sigma_near_the_singularity_grows_as_tan_pitch() -> None:
    C = Rotation.from_euler("ZYX", [0.3, math.radians(89.9), 0.2]).as_matrix()
    Pt = np.diag([1e-4, 1e-4, 0.0])  # tilt only: yaw and roll move by tan(pitch) of it
    roll, pitch, yaw = angle_sigma(list(Pt.ravel()), tuple(C.ravel()))
    assert pitch == pytest.approx(0.01, rel=1e-4)
    assert yaw == pytest.approx(0.01 * math.tan(math.radians(89.9)), rel=1e-3)


@pytest.mark.parametrize("bank_deg", [-60.0, -20.0, 0.0, 15.0, 45.0])
@pytest.mark.parametrize("heading_deg", [0.0, 120.0, -75.0])
def test_turn_acceleration_is_the_level_turns_centripetal(bank_deg, heading_deg) -> None:
    """A coordinated level turn at bank phi and airspeed V turns at g tan(phi) / V about
    the vertical: its acceleration is horizontal, V times that rate, at right angles to
    the heading, towards the low wing (closed form)."""
    V, phi, psi = 25.0, math.radians(bank_deg), math.radians(heading_deg)
    turn = STANDARD_GRAVITY * math.tan(phi) / V  # rad/s about down
    C = Rotation.from_euler("ZYX", [psi, 0.0, phi]).as_matrix()  # [NB]
    rate = C.T @ np.array([0.0, 0.0, turn])  # the body rate of a turn about down
    an, ae = turn_acceleration(tuple(C.ravel()), tuple(rate), V)
    right = np.array([-math.sin(psi), math.cos(psi)])  # the right wing's direction, level
    assert (an, ae) == pytest.approx(tuple(V * turn * right), abs=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_turn_acceleration_is_the_rate_cross_the_airspeed_in_ned(seed) -> None:
    rng = np.random.default_rng(seed)
    r = Rotation.random(random_state=rng)
    w, V = rng.normal(0, 0.5, 3), rng.uniform(5, 40)
    want = r.as_matrix() @ np.cross(w, [V, 0.0, 0.0])
    got = turn_acceleration(tuple(r.as_matrix().ravel()), tuple(w), V)
    assert got == pytest.approx(tuple(want[:2]), abs=1e-12)
