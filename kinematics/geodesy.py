"""WGS-84 geodesy: geodetic <-> ECEF <-> local NED about a home point.

Latitude and longitude in rad, heights in m above the ellipsoid, ECEF and
NED in m. Batch-first: scalars or arrays that broadcast.
"""

from __future__ import annotations

import numpy as np

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B = WGS84_A * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def geodetic_to_ecef(lat, lon, alt) -> np.ndarray:
    """ECEF ``(..., 3)`` of geodetic latitude, longitude (rad) and height (m)."""
    lat, lon, alt = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (lat, lon, alt)))
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    return np.stack(
        [
            (n + alt) * cl * np.cos(lon),
            (n + alt) * cl * np.sin(lon),
            (n * (1.0 - WGS84_E2) + alt) * sl,
        ],
        axis=-1,
    )


def ecef_to_geodetic(ecef) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic ``(lat, lon, alt)`` of ECEF points, by Bowring's iteration (to 1e-9 m)."""
    e = np.asarray(ecef, dtype=np.float64)
    x, y, z = e[..., 0], e[..., 1], e[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(6):
        sl = np.sin(lat)
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
        lat = np.arctan2(z + WGS84_E2 * n * sl, p)
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    # Height by the projection that stays accurate at the poles.
    alt = p * cl + z * sl - WGS84_A * np.sqrt(1.0 - WGS84_E2 * sl * sl)
    return lat, lon, alt


def ecef_to_ned_dcm(lat0, lon0) -> np.ndarray:
    """``[N E]``: maps ECEF components to local NED at ``(lat0, lon0)`` (rad)."""
    sl, cl = np.sin(lat0), np.cos(lat0)
    so, co = np.sin(lon0), np.cos(lon0)
    return np.array(
        [[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]], dtype=np.float64
    )


def geodetic_to_ned(lat, lon, alt, lat0: float, lon0: float, alt0: float) -> np.ndarray:
    """Local NED ``(..., 3)`` (m) of geodetic points about home ``(lat0, lon0, alt0)``."""
    d = geodetic_to_ecef(lat, lon, alt) - geodetic_to_ecef(lat0, lon0, alt0)
    return d @ ecef_to_ned_dcm(lat0, lon0).T


def ned_to_geodetic(ned, lat0: float, lon0: float, alt0: float):
    """Geodetic ``(lat, lon, alt)`` of local NED points (m) about the home point."""
    ecef = np.asarray(ned, dtype=np.float64) @ ecef_to_ned_dcm(lat0, lon0) + geodetic_to_ecef(
        lat0, lon0, alt0
    )
    return ecef_to_geodetic(ecef)
