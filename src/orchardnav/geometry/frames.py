"""Geodetic <-> local ENU (through pymap3d) and GNSS azimuth <-> ENU yaw.

Degrees appear only here, at the I/O edge.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orchardnav.geometry.angles import wrap_angle


def azimuth_deg_to_yaw(azimuth_deg: ArrayLike, mounting_offset: float = 0.0) -> NDArray[np.float64]:
    """Dual-antenna azimuth [deg, clockwise from true north] to ENU yaw [rad, CCW from east].

    theta = wrap(pi/2 - radians(azimuth) + mounting_offset)  (specification §1).
    """
    return wrap_angle(
        np.pi / 2 - np.radians(np.asarray(azimuth_deg, dtype=float)) + mounting_offset
    )


def yaw_to_azimuth_deg(yaw: ArrayLike, mounting_offset: float = 0.0) -> NDArray[np.float64]:
    """Inverse of :func:`azimuth_deg_to_yaw`; azimuth in [0, 360) degrees."""
    az = np.degrees(np.pi / 2 - (np.asarray(yaw, dtype=float) - mounting_offset))
    return np.mod(az, 360.0)


def geodetic_to_enu(lat_deg, lon_deg, h, lat0_deg: float, lon0_deg: float, h0: float = 0.0):
    """WGS-84 geodetic [deg, deg, m] to ENU [m] about the datum (lat0, lon0, h0)."""
    import pymap3d

    e, n, u = pymap3d.geodetic2enu(
        np.asarray(lat_deg, float),
        np.asarray(lon_deg, float),
        np.asarray(h, float),
        lat0_deg,
        lon0_deg,
        h0,
    )
    return np.asarray(e), np.asarray(n), np.asarray(u)


def enu_to_geodetic(e, n, u, lat0_deg: float, lon0_deg: float, h0: float = 0.0):
    """ENU [m] about the datum to WGS-84 geodetic [deg, deg, m]."""
    import pymap3d

    lat, lon, h = pymap3d.enu2geodetic(
        np.asarray(e, float),
        np.asarray(n, float),
        np.asarray(u, float),
        lat0_deg,
        lon0_deg,
        h0,
    )
    return np.asarray(lat), np.asarray(lon), np.asarray(h)
