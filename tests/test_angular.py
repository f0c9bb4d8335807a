import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from mavkin import kinematics as k

vec = st.lists(st.floats(-10, 10), min_size=3, max_size=3).map(np.array)


@given(vec, vec)
def test_skew_is_cross_product(a, b):
    assert np.allclose(k.skew(a) @ b, np.cross(a, b))
    assert np.allclose(k.unskew(k.skew(a)), a)


def test_transport_theorem_for_body_fixed_vector():
    # A body-fixed vector has zero body derivative; inertially it moves as w x r.
    w = np.array([0.0, 0.0, 1.0])
    r = np.array([1.0, 0.0, 0.0])
    assert np.allclose(k.transport_derivative(np.zeros(3), w, r), [0.0, 1.0, 0.0])


def test_angular_velocity_composition_and_small_rotation():
    assert np.allclose(k.compose_angular_velocity([1, 2, 3], [0.5, 0, -1]), [1.5, 2, 2])
    d = np.array([1e-4, -2e-4, 3e-4])
    assert np.abs(k.small_rotation_dcm(d) - k.prv_to_dcm(d)).max() < 1e-7
    # order of small rotations does not matter to first order
    e = np.array([-3e-4, 1e-4, 2e-4])
    ab = k.prv_to_dcm(d) @ k.prv_to_dcm(e)
    ba = k.prv_to_dcm(e) @ k.prv_to_dcm(d)
    assert np.abs(ab - ba).max() <= np.linalg.norm(d) * np.linalg.norm(e)  # second order
