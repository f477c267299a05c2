"""Geodesy (WGS84): geodetic <-> ECEF <-> local east-north-up coordinates.

Pure core: NumPy arrays; latitude and longitude in degrees WGS84, heights and coordinates in m.
"""

from __future__ import annotations

import math

import numpy as np

WGS84_A = 6378137.0
"""WGS84 semi-major axis, m."""
WGS84_F = 1.0 / 298.257223563
"""WGS84 flattening."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""WGS84 first eccentricity squared."""


# ---------------------------------------------------------------------------------------------
# Geodesy (WGS84)
# ---------------------------------------------------------------------------------------------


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
    phi = np.radians(np.asarray(lat, dtype=float))
    lam = np.radians(np.asarray(lon, dtype=float))
    h = np.asarray(h, dtype=float)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
    return np.stack(
        [
            (n + h) * np.cos(phi) * np.cos(lam),
            (n + h) * np.cos(phi) * np.sin(lam),
            (n * (1.0 - WGS84_E2) + h) * np.sin(phi),
        ],
        axis=-1,
    )


def ecef_to_geodetic(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic latitude, longitude (degrees) and height (m) of ECEF points (WGS84).

    Parameters
    ----------
    xyz : ndarray, shape (n, 3)
        ECEF coordinates, m.

    Returns
    -------
    lat, lon, h : ndarray, shape (n,)

    Notes
    -----
    Fixed-point iteration on the latitude (converges to 1e-12 rad in a few steps away from
    the poles, which is all field data needs).
    """
    xyz = np.atleast_2d(np.asarray(xyz, dtype=float))
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    p = np.hypot(x, y)
    lam = np.arctan2(y, x)
    phi = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(10):
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
        h = p / np.cos(phi) - n
        phi_new = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + h)))
        if np.max(np.abs(phi_new - phi)) < 1e-14:
            phi = phi_new
            break
        phi = phi_new
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
    h = p / np.cos(phi) - n
    return np.degrees(phi), np.degrees(lam), h


def _enu_matrix(lat0: float, lon0: float) -> np.ndarray:
    phi, lam = math.radians(lat0), math.radians(lon0)
    return np.array(
        [
            [-math.sin(lam), math.cos(lam), 0.0],
            [-math.sin(phi) * math.cos(lam), -math.sin(phi) * math.sin(lam), math.cos(phi)],
            [math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)],
        ]
    )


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

    Examples
    --------
    >>> enu = geodetic_to_enu(np.array([36.0]), np.array([140.001]), 36.0, 140.0)
    >>> round(float(enu[0, 0]), 2), round(float(enu[0, 1]), 2)
    (90.16, 0.0)
    """
    d = geodetic_to_ecef(lat, lon, h) - geodetic_to_ecef(np.array(lat0), np.array(lon0), h0)
    return d @ _enu_matrix(lat0, lon0).T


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
    origin = geodetic_to_ecef(np.array(lat0), np.array(lon0), h0)
    return ecef_to_geodetic(origin + enu @ _enu_matrix(lat0, lon0))
