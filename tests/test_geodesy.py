import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavkin import kinematics as k


def test_ecef_known_points():
    assert np.allclose(k.geodetic_to_ecef(0.0, 0.0, 0.0), [6378137.0, 0, 0])
    x = k.geodetic_to_ecef(np.pi / 2, 0.0, 0.0)
    assert np.allclose(x, [0, 0, 6356752.314245], atol=1e-6)


def test_round_trip_many_points():
    rng = np.random.default_rng(0)
    lat = rng.uniform(-np.pi / 2, np.pi / 2, 1000)
    lon = rng.uniform(-np.pi, np.pi, 1000)
    alt = rng.uniform(-500, 20000, 1000)
    la, lo, al = k.ecef_to_geodetic(k.geodetic_to_ecef(lat, lon, alt))
    assert np.abs(la - lat).max() < 1e-12
    assert np.abs(np.angle(np.exp(1j * (lo - lon)))).max() < 1e-12
    assert np.abs(al - alt).max() < 1e-6


def test_ned_about_home():
    lat0, lon0, alt0 = np.radians(-35.3623), np.radians(149.1657), 584.0
    # 1e-4 deg of latitude north is about 11.09 m at this latitude (meridian arc).
    ned = k.geodetic_to_ned(lat0 + np.radians(1e-4), lon0, alt0, lat0, lon0, alt0)
    assert ned[0] == pytest.approx(11.09, abs=0.01)
    assert abs(ned[1]) < 1e-6
    # east and up
    ned = k.geodetic_to_ned(lat0, lon0 + np.radians(1e-4), alt0 + 10, lat0, lon0, alt0)
    assert ned[1] == pytest.approx(111319.49 * np.cos(lat0) * 1e-4, rel=2e-3)
    assert ned[2] == pytest.approx(-10.0, abs=1e-3)
    back = k.ned_to_geodetic(np.array([100.0, -50.0, -20.0]), lat0, lon0, alt0)
    again = k.geodetic_to_ned(*back, lat0, lon0, alt0)
    assert np.allclose(again, [100.0, -50.0, -20.0], atol=1e-6)


@given(
    st.floats(-1.5, 1.5), st.floats(-3.1, 3.1), st.floats(-500, 10000),
    st.floats(-2e-3, 2e-3), st.floats(-2e-3, 2e-3), st.floats(-300, 300),
)  # fmt: skip
def test_the_per_fix_scalar_ned_is_the_batch_one(lat0, lon0, alt0, dlat, dlon, dalt):
    """The pipeline's plain-float version (one GPS fix at a time) against the numpy one,
    for points up to about 10 km from home."""
    from mavkin.kinematics.scalar import geodetic_to_ned

    args = (lat0 + dlat, lon0 + dlon, alt0 + dalt, lat0, lon0, alt0)
    got = geodetic_to_ned(*args)
    assert np.allclose(got, k.geodetic_to_ned(*args), atol=1e-6)
    assert all(isinstance(v, float) for v in got)


def test_the_scalar_ned_at_a_known_point():
    from mavkin.kinematics.scalar import geodetic_to_ned

    lat0, lon0, alt0 = np.radians(-35.3623), np.radians(149.1657), 584.0
    n, e, d = geodetic_to_ned(lat0 + np.radians(1e-4), lon0, alt0 - 5.0, lat0, lon0, alt0)
    assert n == pytest.approx(11.09, abs=0.01) and abs(e) < 1e-6
    assert d == pytest.approx(5.0, abs=1e-3)
