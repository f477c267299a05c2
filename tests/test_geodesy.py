"""vbisi.field.geodesy (pymap3d) against hand-written WGS84 formulas (the closed forms it replaced)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vbisi.field import geodesy

A = 6378137.0
F = 1.0 / 298.257223563
E2 = F * (2.0 - F)
# a few ulps of an ECEF coordinate (6.4e6 m: one ulp is 9.3e-10 m)
TOL_M = 5e-9


def ecef_closed_form(lat, lon, h):
    phi, lam = np.radians(lat), np.radians(lon)
    n = A / np.sqrt(1.0 - E2 * np.sin(phi) ** 2)
    return np.stack(
        [
            (n + h) * np.cos(phi) * np.cos(lam),
            (n + h) * np.cos(phi) * np.sin(lam),
            (n * (1 - E2) + h) * np.sin(phi),
        ],
        axis=-1,
    )


def geodetic_by_iteration(xyz):
    x, y, z = xyz.T
    p = np.hypot(x, y)
    phi = np.arctan2(z, p * (1.0 - E2))
    for _ in range(20):
        n = A / np.sqrt(1.0 - E2 * np.sin(phi) ** 2)
        h = p / np.cos(phi) - n
        phi = np.arctan2(z, p * (1.0 - E2 * n / (n + h)))
    n = A / np.sqrt(1.0 - E2 * np.sin(phi) ** 2)
    return np.degrees(phi), np.degrees(np.arctan2(y, x)), p / np.cos(phi) - n


def enu_rotation(lat0, lon0):
    phi, lam = math.radians(lat0), math.radians(lon0)
    return np.array(
        [
            [-math.sin(lam), math.cos(lam), 0.0],
            [-math.sin(phi) * math.cos(lam), -math.sin(phi) * math.sin(lam), math.cos(phi)],
            [math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)],
        ]
    )


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(0)
    n = 500
    return rng.uniform(-80, 80, n), rng.uniform(-180, 180, n), rng.uniform(-100, 5000, n)


def test_constants():
    assert (geodesy.WGS84_A, geodesy.WGS84_F, geodesy.WGS84_E2) == (A, F, E2)


def test_ecef_equals_the_closed_form(points):
    lat, lon, h = points
    np.testing.assert_allclose(
        geodesy.geodetic_to_ecef(lat, lon, h), ecef_closed_form(lat, lon, h), rtol=0, atol=TOL_M
    )
    # a scalar height broadcasts
    assert geodesy.geodetic_to_ecef(lat[:3], lon[:3]).shape == (3, 3)


def test_geodetic_equals_the_iteration(points):
    lat, lon, h = points
    xyz = ecef_closed_form(lat, lon, h)
    la, lo, hh = geodesy.ecef_to_geodetic(xyz)
    la0, lo0, h0 = geodetic_by_iteration(xyz)
    np.testing.assert_allclose(np.radians(la - la0) * A, 0.0, atol=TOL_M)
    np.testing.assert_allclose(np.radians(lo - lo0) * A, 0.0, atol=TOL_M)
    np.testing.assert_allclose(hh, h0, atol=TOL_M)


def test_enu_equals_the_rotated_ecef_difference():
    rng = np.random.default_rng(1)
    lat0, lon0, h0 = 36.08, 140.1, 25.0
    lat = lat0 + rng.uniform(-0.02, 0.02, 300)
    lon = lon0 + rng.uniform(-0.02, 0.02, 300)
    h = rng.uniform(-5, 60, 300)
    ref = (ecef_closed_form(lat, lon, h) - ecef_closed_form(lat0, lon0, h0)) @ enu_rotation(lat0, lon0).T
    enu = geodesy.geodetic_to_enu(lat, lon, lat0, lon0, h, h0)
    np.testing.assert_allclose(enu, ref, rtol=0, atol=TOL_M)
    back = geodesy.enu_to_geodetic(enu, lat0, lon0, h0)
    np.testing.assert_allclose(np.radians(back[0] - lat) * A, 0.0, atol=TOL_M)
    np.testing.assert_allclose(np.radians(back[1] - lon) * A, 0.0, atol=TOL_M)
    np.testing.assert_allclose(back[2], h, atol=TOL_M)
