"""Geodesy (WGS84): geodetic <-> ECEF <-> local east-north-up coordinates.

Pure core: NumPy arrays; latitude and longitude in degrees WGS84, heights and coordinates in m.
The conversions are pymap3d's (``geodetic2ecef``, ``ecef2geodetic``, ``geodetic2enu``,
``enu2geodetic`` on its default WGS84 ellipsoid); ``tests/test_geodesy.py`` checks them against
the closed-form formulas to a few ulps (5e-9 m). These wrappers keep vbisi's array shapes.
"""

from __future__ import annotations

import numpy as np
import pymap3d

WGS84_A = 6378137.0
"""WGS84 semi-major axis, m."""
WGS84_F = 1.0 / 298.257223563
"""WGS84 flattening."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""WGS84 first eccentricity squared."""


def geodetic_to_ecef(lat: np.ndarray, lon: np.ndarray, h: np.ndarray | float = 0.0) -> np.ndarray:
    """Earth-centred, Earth-fixed coordinates of geodetic points (WGS84).

    Parameters
    ----------
    lat, lon : ndarray, shape (n,)
        Geodetic latitude and longitude, degrees.
    h : float or ndarray, shape (n,)
        Ellipsoidal height, m.

    Returns
    -------
    ndarray, shape (n, 3)
        ECEF x, y, z, m.
    """
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    h = np.broadcast_to(np.asarray(h, dtype=float), np.broadcast_shapes(lat.shape, lon.shape))
    return np.stack(pymap3d.geodetic2ecef(lat, lon, h), axis=-1)


def ecef_to_geodetic(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic latitude, longitude (degrees) and height (m) of ECEF points (WGS84).

    Parameters
    ----------
    xyz : ndarray, shape (n, 3)
        ECEF coordinates, m.

    Returns
    -------
    lat, lon, h : ndarray, shape (n,)
    """
    xyz = np.atleast_2d(np.asarray(xyz, dtype=float))
    lat, lon, h = pymap3d.ecef2geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2])
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), np.asarray(h, dtype=float)


def geodetic_to_enu(
    lat: np.ndarray,
    lon: np.ndarray,
    lat0: float,
    lon0: float,
    h: np.ndarray | float = 0.0,
    h0: float = 0.0,
) -> np.ndarray:
    """East, north, up coordinates (m) in the tangent plane at ``(lat0, lon0, h0)``.

    Parameters
    ----------
    lat, lon : ndarray, shape (n,)
        Degrees, WGS84.
    lat0, lon0 : float
        Origin, degrees.
    h, h0 : float or ndarray
        Ellipsoidal heights of the points and of the origin, m.

    Returns
    -------
    ndarray, shape (n, 3)
        Exact ellipsoidal ECEF differences rotated into the origin's east-north-up frame.

    Examples
    --------
    >>> enu = geodetic_to_enu(np.array([36.0]), np.array([140.001]), 36.0, 140.0)
    >>> round(float(enu[0, 0]), 2), round(float(enu[0, 1]), 2)
    (90.16, 0.0)
    """
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    h = np.broadcast_to(np.asarray(h, dtype=float), np.broadcast_shapes(lat.shape, lon.shape))
    return np.stack(pymap3d.geodetic2enu(lat, lon, h, float(lat0), float(lon0), float(h0)), axis=-1)


def enu_to_geodetic(
    enu: np.ndarray, lat0: float, lon0: float, h0: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`geodetic_to_enu`: degrees latitude, longitude and height (m).

    Parameters
    ----------
    enu : ndarray, shape (n, 3)
        East, north, up, m.
    lat0, lon0, h0 : float
        Tangent-plane origin (degrees, degrees, m).
    """
    enu = np.atleast_2d(np.asarray(enu, dtype=float))
    lat, lon, h = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], enu[:, 2], float(lat0), float(lon0), float(h0))
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), np.asarray(h, dtype=float)
