"""The error-state Kalman filter's kernel (mavkin.kinematics.eskf): as Python against the
textbook equations in numpy and scipy's rotations (the dense ``F P F^T + Q``, the Kalman
update ``(I - K H) P``, the injection ``Exp(dtheta) [NB]``), and the same file compiled
by Cython (``_eskf``) against the Python, to the bit. The measurement models are
tests/test_error_state_models.py's."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from mavkin.kinematics import eskf
from mavkin.kinematics.deadreckoning import STANDARD_GRAVITY
from mavkin.kinematics.error_state_models import gravity_rows, heading_row
from scipy.spatial.transform import Rotation

from .conftest import assert_built_on_ci, skip_without_kernel

WALKS = (1e-4, 2e-3, 1e3, 1e3)  # gyro and accel bias walks, bias limits (none here)


def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rot(k) -> Rotation:
    w, x, y, z = k.attitude()
    return Rotation.from_quat([x, y, z, w])


def _with_covariance(k, P: np.ndarray):
    """``k`` with covariance ``P``: blocks set, cross terms through the Python attribute
    (the compiled class has no setter for them: the tests build their state in Python)."""
    k.P = [float(v) for v in P.ravel()]
    return k


def _random(rng: random.Random):
    k = eskf.ErrorStateKernel(*WALKS)
    k.set_attitude(*(rng.gauss(0, 1) for _ in range(4)))
    k.shift([rng.gauss(0, 5) for _ in range(3)], [rng.gauss(0, 50) for _ in range(3)])
    k.bg = [rng.gauss(0, 0.01) for _ in range(3)]  # the Python class: its state is open
    k.ba = [rng.gauss(0, 0.1) for _ in range(3)]
    A = np.array([[rng.gauss(0, 0.1) for _ in range(15)] for _ in range(15)])
    P = A @ A.T + np.diag([rng.uniform(1e-4, 1e-2) for _ in range(15)])
    return _with_covariance(k, P), P


@pytest.mark.parametrize("seed", range(20))
def test_predict_is_the_dense_linearised_step(seed: int) -> None:
    rng = random.Random(seed)
    k, P = _random(rng)
    R0 = _rot(k)
    C = R0.as_matrix()
    v0 = np.array(k.velocity())
    p0 = np.array(k.position())
    bg, ba = np.array(k.gyro_bias()), np.array(k.accel_bias())
    gyro = np.array([rng.gauss(0, 1) for _ in range(3)])
    accel = np.array([rng.gauss(0, 3) for _ in range(3)]) + [0, 0, -9.8]
    dt = rng.uniform(0.002, 0.05)
    q_theta, q_vel = rng.uniform(1e-8, 1e-6), rng.uniform(1e-6, 1e-4)
    k.predict(10.0, dt, *gyro, *accel, q_theta, q_vel)
    # A: the error dynamics, dense, with the specific force of the interval's middle
    w, f_b = gyro - bg, accel - ba
    f_n = C @ (f_b + 0.5 * dt * np.cross(w, f_b))
    A = np.zeros((15, 15))
    A[0:3, 9:12] = -C
    A[3:6, 0:3] = -_skew(f_n)
    A[3:6, 12:15] = -C
    A[6:9, 3:6] = np.eye(3)
    F = np.eye(15) + A * dt
    Q = np.diag([q_theta] * 3 + [q_vel] * 3 + [0.0] * 3 + [WALKS[0] ** 2 * dt] * 3
                + [WALKS[1] ** 2 * dt] * 3)  # fmt: skip
    expected = F @ P @ F.T + Q
    got = np.array(k.covariance()).reshape(15, 15)
    assert np.allclose(got, expected, rtol=1e-12, atol=1e-15)
    assert np.array_equal(got, got.T)
    # the nominal state: velocity and position (trapezoid), attitude turned in body frame
    v1 = v0 + (f_n + [0.0, 0.0, STANDARD_GRAVITY]) * dt
    assert np.allclose(k.velocity(), v1, rtol=0, atol=1e-12)
    assert np.allclose(k.position(), p0 + 0.5 * (v0 + v1) * dt, rtol=0, atol=1e-12)
    R1 = R0 * Rotation.from_rotvec((gyro - bg) * dt)
    assert (_rot(k).inv() * R1).magnitude() < 1e-12
    assert np.allclose(np.array(k.rotation()).reshape(3, 3), R1.as_matrix(), atol=1e-12)


@pytest.mark.parametrize("seed", range(10))
def test_the_velocity_step_of_a_turning_vehicle_is_the_rotated_forces_integral(seed):
    """A constant body rate and specific force over the interval: the velocity gained is
    the integral of the turning attitude times the force (scipy's rotations, a fine sum).
    Taken at the middle of the interval the error is second order in the angle turned;
    at its start (the force rotated by the start's attitude) first order, and over 10x
    larger here."""
    rng = random.Random(300 + seed)
    k, _ = _random(rng)
    R0 = _rot(k)
    v0 = np.array(k.velocity())
    bg, ba = np.array(k.gyro_bias()), np.array(k.accel_bias())
    gyro = np.array([rng.gauss(0, 1.5) for _ in range(3)])
    accel = np.array([rng.gauss(0, 4) for _ in range(3)]) + [0, 0, -9.8]
    dt = 0.02
    k.predict(10.0, dt, *gyro, *accel, 1e-8, 1e-6)
    w, f_b = gyro - bg, accel - ba
    ts = (np.arange(4000) + 0.5) * dt / 4000
    turned = (R0 * Rotation.from_rotvec(np.outer(ts, w))).apply(f_b)
    exact = turned.mean(axis=0) * dt + [0.0, 0.0, STANDARD_GRAVITY * dt]
    err = np.linalg.norm(np.array(k.velocity()) - v0 - exact)
    at_start = np.linalg.norm(R0.apply(f_b) * dt + [0.0, 0.0, STANDARD_GRAVITY * dt] - exact)
    angle = np.linalg.norm(w) * dt
    assert err <= 0.2 * angle**2 * np.linalg.norm(f_b) * dt + 1e-12
    assert err * 10 < at_start


@pytest.mark.parametrize("seed", range(20))
def test_fuse_is_the_kalman_update_and_the_injection(seed: int) -> None:
    rng = random.Random(100 + seed)
    k, P = _random(rng)
    R0 = _rot(k)
    state0 = [np.array(k.velocity()), np.array(k.position()), np.array(k.gyro_bias()),
              np.array(k.accel_bias())]  # fmt: skip
    H = np.array([rng.gauss(0, 1) if rng.random() < 0.4 else 0.0 for _ in range(15)])
    H[rng.randrange(15)] = 1.0
    r = rng.uniform(0.01, 1.0)
    S = H @ P @ H + r
    y = rng.gauss(0, 1) * math.sqrt(S)
    gate = 5.0
    ratio = k.fuse(list(H), y, r, gate)
    assert ratio == pytest.approx(y * y / S / gate**2, rel=1e-12)
    K = P @ H / S
    expected = (np.eye(15) - np.outer(K, H)) @ P
    got = np.array(k.covariance()).reshape(15, 15)
    assert np.allclose(got, expected, rtol=1e-10, atol=1e-14)
    assert np.array_equal(got, got.T)
    dx = K * y
    assert (_rot(k).inv() * (Rotation.from_rotvec(dx[0:3]) * R0)).magnitude() < 1e-12
    for got_, before, part in zip(
        (k.velocity(), k.position(), k.gyro_bias(), k.accel_bias()), state0,
        (dx[3:6], dx[6:9], dx[9:12], dx[12:15]), strict=True,
    ):  # fmt: skip
        assert np.allclose(got_, before + part, rtol=0, atol=1e-12)


def test_the_biases_are_held_within_their_limits() -> None:
    k = eskf.ErrorStateKernel(1e-4, 2e-3, 0.01, 0.2)
    k.set_block(9, [1.0] * 3)
    k.set_block(12, [1.0] * 3)
    H = [0.0] * 15
    H[9], H[13] = 1.0, 1.0
    k.fuse(H, 100.0, 1e-6, 1e9)
    assert k.gyro_bias()[0] == 0.01 and k.accel_bias()[1] == 0.2


def test_an_innovation_beyond_the_gate_changes_nothing() -> None:
    k, P = _random(random.Random(7))
    H = [0.0] * 15
    H[3] = 1.0
    S = P[3, 3] + 0.1
    before = (k.covariance(), k.attitude(), k.velocity())
    ratio = k.fuse(H, 5.01 * math.sqrt(S), 0.1, 5.0)
    assert ratio > 1.0
    assert (k.covariance(), k.attitude(), k.velocity()) == before
    assert k.fuse(H, 4.99 * math.sqrt(S), 0.1, 5.0) < 1.0
    assert k.velocity() != before[2]


def test_state_at_interpolates_the_history_and_knows_its_span() -> None:
    k = eskf.ErrorStateKernel(*WALKS)
    for i in range(1, 101):  # 1 m/s^2 north for 1 s
        k.predict(i * 0.01, 0.01, 0, 0, 0, 1.0, 0, -STANDARD_GRAVITY, 0, 0)
    v, p = k.state_at(0.905)
    assert v == pytest.approx((0.905, 0, 0), abs=1e-12)
    # between the samples at 0.90 and 0.91 s, where the trapezoid is exact: linear between
    assert p[0] == pytest.approx(0.5 * (0.5 * 0.9**2 + 0.5 * 0.91**2), abs=1e-12)
    assert k.state_at(2.0)[0] == pytest.approx((1.0, 0, 0), abs=1e-12)  # after: the newest
    assert k.state_at(0.0) is None  # before the oldest kept
    for i in range(101, 101 + eskf.HISTORY):
        k.predict(i * 0.01, 0.01, 0, 0, 0, 0.0, 0, -STANDARD_GRAVITY, 0, 0)
    assert k.state_at(0.905) is None  # fallen out of the ring


@pytest.mark.parametrize("kept", [5, eskf.HISTORY + 7])
def test_a_shift_moves_the_history_with_the_state(kept: int) -> None:
    # a reset to a measurement: the delayed comparisons after it see the same offset
    k = eskf.ErrorStateKernel(*WALKS)
    k.predict(0.01, 0.01, 0, 0, 0, 0.0, 0, -STANDARD_GRAVITY, 0, 0)
    k.forget_history()  # the ring starts again somewhere in the middle
    for i in range(kept):
        k.predict(0.02 + i * 0.01, 0.01, 0, 0, 0, 1.0, 0, -STANDARD_GRAVITY, 0, 0)
    t = 0.02 + (kept - 3) * 0.01
    before = k.state_at(t)
    k.shift((1.0, -2.0, 0.5), (10.0, 0.0, -3.0))
    v, p = k.state_at(t)
    assert v == pytest.approx(np.add(before[0], (1.0, -2.0, 0.5)), abs=1e-12)
    assert p == pytest.approx(np.add(before[1], (10.0, 0.0, -3.0)), abs=1e-12)


def _drive(k, rng: random.Random) -> list:
    """A random run of every kernel call; the state after each, for comparison."""
    out = []
    t = 0.0
    for _ in range(300):
        dt = rng.choice([0.005, 0.02, rng.uniform(0.001, 0.1)])
        t += dt
        k.predict(t, dt, *(rng.gauss(0, 1) for _ in range(3)),
                  *(rng.gauss(0, 3) for _ in range(2)), rng.gauss(-9.8, 1),
                  rng.uniform(1e-9, 1e-6), rng.uniform(1e-7, 1e-4))  # fmt: skip
        c = rng.random()
        if c < 0.2:
            H = [0.0] * 15
            H[3 + rng.randrange(6)] = 1.0
            out.append(k.fuse(H, rng.gauss(0, 0.5), rng.uniform(0.01, 0.5), 5.0))
        elif c < 0.3:
            out.append(k.fuse(heading_row(k.rotation()), rng.gauss(0, 0.2), 0.04, 5.0))
        elif c < 0.4:
            accel = (rng.gauss(0, 2), rng.gauss(0, 2), -9.8)
            yn, hn, ye, he = gravity_rows(k.rotation(), k.accel_bias(), accel, (0.1, 0.0))
            out.append((k.fuse(hn, yn, 0.5, 5.0), k.fuse(he, ye, 0.5, 5.0)))
        elif c < 0.42:
            k.set_block(rng.choice([0, 3, 6, 9, 12]), [0.01, 0.02, 0.03])
        elif c < 0.44:
            k.inflate(0, 1e-4)
        elif c < 0.45:
            k.forget_history()
        elif c < 0.47:
            k.shift([rng.gauss(0, 1) for _ in range(3)], [rng.gauss(0, 5) for _ in range(3)])
        elif c < 0.48:
            k.rotate(*(rng.gauss(0, 0.1) for _ in range(3)))
        out.append((k.attitude(), k.velocity(), k.position(), k.gyro_bias(), k.accel_bias(),
                    k.covariance(), k.state_at(t - rng.uniform(0, 0.3))))  # fmt: skip
    return out


@skip_without_kernel(eskf._Kernel is not None)
@pytest.mark.parametrize("seed", range(10))
def test_the_compiled_kernel_is_the_python_to_the_bit(seed: int) -> None:
    py = eskf.ErrorStateKernel(*WALKS)
    c = eskf._Kernel(*WALKS)
    for k in (py, c):
        k.set_attitude(0.9, 0.1, -0.2, 0.3)
        k.set_block(0, [1e-3, 1e-3, 0.1])
        k.set_block(9, [1e-5] * 3)
    assert _drive(py, random.Random(seed)) == _drive(c, random.Random(seed))


def test_the_kernel_is_built_on_ci() -> None:
    assert_built_on_ci(eskf._Kernel is not None, "kinematics/eskf.py (_eskf)")


@pytest.mark.parametrize("seed", range(30))
def test_turn_to_declination_brings_the_field_to_the_declination_about_the_axis(seed: int):
    """The turn about a (tilted) body z axis that puts the magnetic field's heading on the
    declination: checked by turning the field with scipy and reading its heading."""
    from mavkin.kinematics.compass import turn_to_declination

    rng = random.Random(500 + seed)
    axis = np.array([rng.gauss(0, 0.3), rng.gauss(0, 0.3), 1.0])
    axis /= np.linalg.norm(axis)
    dip = rng.uniform(-1.2, 1.2)
    field = np.array([math.cos(dip) * math.cos(rng.uniform(-3, 3)),
                      math.cos(dip) * math.sin(rng.uniform(-3, 3)), math.sin(dip)])  # fmt: skip
    decl = rng.uniform(-0.5, 0.5)
    beta = turn_to_declination(tuple(axis), tuple(field), decl)
    # every turn that does it, by search (the heading on the declination, pointing along it)
    found = []
    for other in np.linspace(-math.pi, math.pi, 3601):
        mo = Rotation.from_rotvec(other * axis).apply(field)
        if abs(mo[1] * math.cos(decl) - mo[0] * math.sin(decl)) < 2e-3 and (
            mo[0] * math.cos(decl) + mo[1] * math.sin(decl) > 0
        ):
            found.append(other)
    if not found:  # the field too near the axis: no turn reaches the declination
        assert beta is None
        return
    m = Rotation.from_rotvec(beta * axis).apply(field)
    assert math.atan2(m[1], m[0]) == pytest.approx(decl, abs=1e-9)
    assert abs(beta) <= min(abs(f) for f in found) + 0.01  # the smaller turn (grid: 1.7 mrad)


def test_turn_to_declination_about_the_field_itself_is_none():
    from mavkin.kinematics.compass import turn_to_declination

    assert turn_to_declination((0.0, 0.0, 1.0), (0.0, 0.0, 0.5), 0.1) is None


@pytest.mark.parametrize("true_delay", [0.15, 0.12, 0.072])
def test_the_gps_delay_is_where_the_velocity_changes_match_best(true_delay):
    """Our velocity the truth with an error of its own that drifts (the velocity change
    all but cancels it), the GPS's the same truth ``true_delay`` late, at 5 Hz: that delay
    is found to 5 ms, between the candidates (0.05 s apart) where it lies between them,
    the prior in use until then."""
    from mavkin.kinematics.gps_delay import GpsDelay

    def truth(t):
        return (3.0 * math.sin(0.8 * t), 2.0 * math.cos(0.5 * t))

    def ours(t):
        vn, ve = truth(t)
        return (vn + 2.0 * math.sin(0.05 * t), ve - 0.5, 0.0)

    g = GpsDelay((0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3), 0.2, 50, 0.1)
    for k in range(1, 200):
        t = 10.0 + 0.2 * k
        vn, ve = truth(t - true_delay)
        g.fix(t, (vn, ve, None), ours)
        if not g.chosen:
            assert g.delay == 0.1  # the prior meanwhile
    assert g.chosen and g.delay == pytest.approx(true_delay, abs=0.005)


def test_the_delays_parabola_has_its_least_between_the_neighbours():
    """The vertex of the parabola through three points of ``(x - 0.072)^2``; at an end of
    the candidates, or where the three do not curve upwards, the least candidate."""
    from mavkin.kinematics.gps_delay import vertex

    xs = (0.0, 0.05, 0.1, 0.15, 0.2)
    assert vertex(xs, [(x - 0.072) ** 2 + 1.0 for x in xs]) == pytest.approx(0.072, abs=1e-12)
    assert vertex(xs, [(x - 0.3) ** 2 for x in xs]) == 0.2  # beyond the last: the last
    assert vertex(xs, [(x + 0.1) ** 2 for x in xs]) == 0.0
    assert vertex(xs, [3.0, 2.0, 1.0, 1.0, 2.0]) == pytest.approx(0.125)  # a flat bottom


def test_the_delay_found_so_far_is_in_use_from_the_early_fixes():
    """With ``early`` 10: the prior for the first 9 scored pairs, the parabola's least of
    the pairs so far from the 10th (near the true delay already), chosen at the 50th."""
    from mavkin.kinematics.gps_delay import GpsDelay

    def truth(t):
        return (3.0 * math.sin(0.8 * t), 2.0 * math.cos(0.5 * t), 0.0)

    g = GpsDelay((0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3), 0.2, 50, 0.1, early=10)
    delays = []
    for k in range(1, 200):
        t = 10.0 + 0.2 * k
        g.fix(t, truth(t - 0.17), truth)
        delays.append((g.pairs, g.delay, g.chosen))
    assert all(d == 0.1 for n, d, _ in delays if n < 10)
    assert all(abs(d - 0.17) < 0.005 for n, d, _ in delays if n >= 10)
    assert all(c == (n >= 50) for n, _, c in delays)


def test_corrections_before_a_time_are_the_ones_made_before_it():
    """The sum of the corrections made strictly before ``t`` (an entry of the history at
    a fusion's own time was kept before it), and at most ``span`` s of them kept."""
    from mavkin.kinematics.gps_delay import Corrections

    c = Corrections(span=2.0)
    for i in range(1, 101):
        c.add(0.1 * i, 1.0, -2.0)  # one of (1, -2) at 0.1, 0.2, ..., 10.0 s
    assert c.before(100.0) == (100.0, -200.0)
    assert c.before(9.0) == pytest.approx((89.0, -178.0))  # those at 0.1 .. 8.9 s
    assert c.before(9.05) == pytest.approx((90.0, -180.0))
    assert len(c) <= 22


def test_the_filter_finds_the_simulators_gps_delay(tmp_path):
    """The simulator's GPS is 0.2 s late: the delay our filter finds on its square, scored
    on the IMU's own velocity changes, is that to 10 ms (scored on our velocity as the
    fixes corrected it, the delay in use draws the choice: 0.27 s)."""
    from mavkin.commands.analyze import analyze

    from .conftest import write_sim_tlog

    path = write_sim_tlog(tmp_path / "s.tlog", 150.0, scenario="square", seed=1)
    r = analyze(path, progress=False, keep_pipelines=True)
    d = r["_pipelines"][1].filter.diag.gps_delay
    assert d == pytest.approx(0.2, abs=0.01)
