import numpy as np
import pytest
from mavkin import kinematics as k


def test_circle_closes_on_itself():
    u, r = 5.0, 0.2
    period = 2 * np.pi / r
    t = np.linspace(0, period, 5001)
    out = k.planar_dead_reckoning(t, u, yaw_rate=r)
    assert np.hypot(out[-1, 0], out[-1, 1]) < 1e-9
    # Closed form: x = U/r sin(rt), y = U/r (1 - cos(rt)) (heading 0 = north, turning right/east).
    assert np.allclose(out[:, 0], u / r * np.sin(r * t), atol=1e-9)
    assert np.allclose(out[:, 1], u / r * (1 - np.cos(r * t)), atol=1e-9)


def test_lateral_speed_only():
    t = np.linspace(0, 10, 11)
    out = k.planar_dead_reckoning(t, 0.0, v=2.0, heading=np.full(11, np.pi / 2))
    # Facing east, moving right means moving south.
    assert out[-1, 0] == pytest.approx(-20.0)
    assert out[-1, 1] == pytest.approx(0.0, abs=1e-12)


def test_crab_on_circle_with_v():
    # Constant U, V and r: the track is still a circle, of radius sqrt(U^2+V^2)/r.
    u, v, r = 4.0, 1.0, 0.1
    t = np.linspace(0, 2 * np.pi / r, 2001)
    out = k.planar_dead_reckoning(t, u, v=v, yaw_rate=r)
    centre = np.array([-v / r, u / r])
    rad = np.hypot(out[:, 0] - centre[0], out[:, 1] - centre[1])
    assert np.allclose(rad, np.hypot(u, v) / r, atol=1e-9)


def test_step_matches_batch():
    t = np.linspace(0, 20, 201)
    r = 0.05 * np.sin(t)
    u = 3 + np.cos(t)
    out = k.planar_dead_reckoning(t, u, yaw_rate=r, v=0.5, x0=1.0, y0=2.0, heading0=0.3)
    x, y, phi = 1.0, 2.0, 0.3
    for i in range(t.size - 1):
        x, y, phi = k.planar_step(x, y, phi, u[i], 0.5, r[i], t[i + 1] - t[i])
    assert (x, y) == pytest.approx(tuple(out[-1, :2]), abs=1e-10)


def test_needs_exactly_one_heading_source():
    with pytest.raises(ValueError, match="exactly one"):
        k.planar_dead_reckoning([0, 1], 1.0)


def test_strapdown_level_rest_and_free_fall():
    f_level = np.array([0.0, 0.0, -k.STANDARD_GRAVITY])
    p, v, a = k.strapdown_step(np.zeros(3), np.zeros(3), np.eye(3), f_level, 0.1)
    assert np.allclose(a, 0) and np.allclose(v, 0) and np.allclose(p, 0)
    # Free fall: accelerometer reads zero; after 1 s, v_down = g, p_down = g/2.
    t = np.linspace(0, 1, 101)
    p, v = k.strapdown(t, np.zeros((101, 3)), np.broadcast_to(np.eye(3), (101, 3, 3)))
    assert v[-1, 2] == pytest.approx(k.STANDARD_GRAVITY)
    assert p[-1, 2] == pytest.approx(k.STANDARD_GRAVITY / 2)


def test_strapdown_rotated_body_thrust():
    # Yawed 90 deg (nose east), pitched level, accelerating forward at 1 m/s^2.
    c = k.attitude_to_dcm(0.0, 0.0, np.pi / 2)
    f = np.array([1.0, 0.0, -k.STANDARD_GRAVITY])
    _, v, a = k.strapdown_step(np.zeros(3), np.zeros(3), c, f, 1.0)
    assert np.allclose(a, [0.0, 1.0, 0.0], atol=1e-12)
