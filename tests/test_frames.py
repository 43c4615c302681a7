"""Geodetic <-> ENU round trips, azimuth -> yaw with mounting offset, antenna lever arm."""

from __future__ import annotations

import numpy as np
import pytest

from orchardnav.geometry.frames import (
    azimuth_deg_to_yaw,
    enu_to_geodetic,
    geodetic_to_enu,
    yaw_to_azimuth_deg,
)
from orchardnav.io.route_io import (
    antenna_to_reference,
    recover_datum,
    reference_to_antenna,
    to_enu,
    to_geodetic,
)

# a vineyard in Trentino (Italy): realistic latitude, ellipsoidal height
LAT0, LON0, H0 = 46.0664, 11.1211, 250.0
WGS84_A, WGS84_E2 = 6378137.0, 6.69437999014e-3


def _metres(lat1, lon1, lat2, lon2) -> np.ndarray:
    """Horizontal distance [m] between nearby lat/lon points (local radii of curvature)."""
    phi = np.radians(LAT0)
    w = np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
    n_rad = WGS84_A / w
    m_rad = WGS84_A * (1.0 - WGS84_E2) / w**3
    dn = np.radians(np.asarray(lat2) - lat1) * m_rad
    de = np.radians(np.asarray(lon2) - lon1) * n_rad * np.cos(phi)
    return np.hypot(de, dn)


def test_round_trip_within_a_millimetre_over_a_kilometre():
    az = np.radians(np.arange(0.0, 360.0, 22.5))  # 16 directions
    dist = np.array([1.0, 10.0, 100.0, 500.0, 1000.0])
    e = (dist[:, None] * np.sin(az)[None, :]).ravel()
    n = (dist[:, None] * np.cos(az)[None, :]).ravel()
    u = np.zeros_like(e)
    lat, lon, h = enu_to_geodetic(e, n, u, LAT0, LON0, H0)
    # geodetic -> ENU -> geodetic
    e2, n2, u2 = geodetic_to_enu(lat, lon, h, LAT0, LON0, H0)
    lat3, lon3, h3 = enu_to_geodetic(e2, n2, u2, LAT0, LON0, H0)
    assert np.max(_metres(lat, lon, lat3, lon3)) < 1e-3
    assert np.max(np.abs(h3 - h)) < 1e-3
    # ENU -> geodetic -> ENU
    assert np.max(np.hypot(e2 - e, n2 - n)) < 1e-3
    assert np.max(np.abs(u2 - u)) < 1e-3
    # the datum itself is the origin
    o = geodetic_to_enu(LAT0, LON0, H0, LAT0, LON0, H0)
    assert np.allclose(o, 0.0, atol=1e-9)


def test_enu_is_a_tangent_plane_not_a_flat_earth_grid():
    """1 km due east along the parallel: the parallel bends poleward off the tangent plane
    by d^2 tan(lat) / (2 N) ~ 8 cm, and the ellipsoid drops below it by d^2 / (2 R)."""
    phi = np.radians(LAT0)
    n_rad = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2) + H0  # at height H0
    d = 1000.0
    lon1 = LON0 + np.degrees(d / (n_rad * np.cos(phi)))
    e, n, u = geodetic_to_enu(LAT0, lon1, H0, LAT0, LON0, H0)
    assert float(e) == pytest.approx(d, abs=0.01)
    assert float(n) == pytest.approx(d**2 * np.tan(phi) / (2.0 * n_rad), abs=2e-3)
    assert float(n) > 0.07  # a flat-earth conversion would give 0
    assert float(u) == pytest.approx(-(d**2) / (2.0 * n_rad), abs=2e-3)


def test_horizontal_helpers_round_trip_and_recover_the_datum():
    datum = (LAT0, LON0, 0.0)
    rng = np.random.default_rng(3)
    x = rng.uniform(-1000, 1000, 50)
    y = rng.uniform(-1000, 1000, 50)
    lat, lon = to_geodetic(x, y, datum)
    xb, yb = to_enu(lat, lon, datum)
    assert np.max(np.hypot(xb - x, yb - y)) < 1e-3
    # the datum of (lat, lon) <-> (x, y) pairs, recovered from the points alone
    got = recover_datum(lat + 0.0, lon + 0.0, x, y)
    assert _metres(got[0], got[1], LAT0, LON0) < 1e-4
    # x,y that do not belong to lat,lon are refused
    from orchardnav.errors import UserError

    with pytest.raises(UserError, match="disagree"):
        recover_datum(lat, lon, x + np.linspace(0, 1, x.size), y)


@pytest.mark.parametrize(
    ("azimuth", "yaw"),
    [(0.0, np.pi / 2), (90.0, 0.0), (180.0, -np.pi / 2), (270.0, np.pi), (45.0, np.pi / 4)],
)
def test_azimuth_to_yaw(azimuth, yaw):
    assert float(azimuth_deg_to_yaw(azimuth)) == pytest.approx(yaw, abs=1e-12)


def test_azimuth_to_yaw_with_mounting_offset_and_wrap():
    # antennas mounted across the vehicle: the baseline points 90 deg left of forward
    off = -np.pi / 2
    assert float(azimuth_deg_to_yaw(0.0, off)) == pytest.approx(0.0, abs=1e-12)
    assert float(azimuth_deg_to_yaw(90.0, 0.1)) == pytest.approx(0.1, abs=1e-12)
    # wrapped to (-pi, pi]
    y = azimuth_deg_to_yaw(np.array([269.0, 271.0, 359.9, -90.0, 450.0]), 0.0)
    assert np.all((y > -np.pi) & (y <= np.pi))
    assert y[0] == pytest.approx(-np.pi + np.radians(1.0))  # 90 - 269 = -179 deg
    assert y[1] == pytest.approx(np.pi - np.radians(1.0))  # 90 - 271 = -181 = +179 deg
    assert y[3] == pytest.approx(np.pi) and y[4] == pytest.approx(0.0, abs=1e-12)
    # the SkyTraq log's HDT 244.28 deg is yaw -154.28 deg (docs/field-logs.md)
    assert np.degrees(float(azimuth_deg_to_yaw(244.28))) == pytest.approx(-154.28, abs=1e-9)
    # inverse
    az = np.array([0.0, 12.5, 90.0, 181.0, 359.0])
    for offset in (0.0, 0.3, -2.0):
        back = yaw_to_azimuth_deg(azimuth_deg_to_yaw(az, offset), offset)
        assert np.allclose(np.mod(back - az + 180.0, 360.0) - 180.0, 0.0, atol=1e-9)


def test_antenna_to_reference_lever_arm():
    # heading north (yaw pi/2): forward is +y, left is -x
    xr, yr = antenna_to_reference(10.0 - 0.2, 5.0 + 0.5, np.pi / 2, 0.5, 0.2)
    assert float(xr) == pytest.approx(10.0) and float(yr) == pytest.approx(5.0)
    # heading east: forward +x, left +y
    xr, yr = antenna_to_reference(1.5, 2.25, 0.0, 0.5, 0.25)
    assert (float(xr), float(yr)) == pytest.approx((1.0, 2.0))
    # vectorised: inverse of reference_to_antenna and the offset keeps its length
    rng = np.random.default_rng(7)
    x, y = rng.normal(0, 50, 100), rng.normal(0, 50, 100)
    yaw = rng.uniform(-np.pi, np.pi, 100)
    ax, ay = reference_to_antenna(x, y, yaw, 0.8, -0.3)
    assert np.allclose(np.hypot(ax - x, ay - y), np.hypot(0.8, -0.3))
    # forward component along the heading, left component along the left normal
    fwd = (ax - x) * np.cos(yaw) + (ay - y) * np.sin(yaw)
    left = -(ax - x) * np.sin(yaw) + (ay - y) * np.cos(yaw)
    assert np.allclose(fwd, 0.8) and np.allclose(left, -0.3)
    bx, by = antenna_to_reference(ax, ay, yaw, 0.8, -0.3)
    assert np.allclose(bx, x, atol=1e-12) and np.allclose(by, y, atol=1e-12)
