"""The datum of a local ENU frame and horizontal geodetic <-> ENU conversions at its height.

A :data:`Datum` is ``(lat0 [deg], lon0 [deg], h0 [m])``. Every geodetic <-> ENU conversion of
a route or a log happens at the datum's height ``h0`` (orchardnav compares horizontal
positions; converting both at the same height keeps them on the same surface).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orchardnav.errors import UserError
from orchardnav.geometry.frames import enu_to_geodetic, geodetic_to_enu

Datum = tuple[float, float, float]
"""(lat0 [deg], lon0 [deg], h0 [m]) of the local ENU frame."""

_DATUM_CONSISTENCY_TOL = 0.01  # [m] x/y and lat/lon columns of one file must agree this well


def check_datum(lat0: float | None, lon0: float | None, h0: float = 0.0) -> Datum | None:
    """Validate a (lat0, lon0) pair given on the command line; both or neither."""
    if lat0 is None and lon0 is None:
        return None
    if lat0 is None or lon0 is None:
        raise UserError("give both the datum latitude and longitude, or neither")
    lat0, lon0 = float(lat0), float(lon0)
    if not (math.isfinite(lat0) and -90.0 <= lat0 <= 90.0):
        raise UserError(f"datum latitude must be within [-90, 90] degrees, got {lat0}")
    if not (math.isfinite(lon0) and -180.0 <= lon0 <= 360.0):
        raise UserError(f"datum longitude must be within [-180, 360] degrees, got {lon0}")
    return (lat0, lon0, float(h0))


def to_enu(lat: ArrayLike, lon: ArrayLike, datum: Datum) -> tuple[NDArray, NDArray]:
    """Horizontal ENU (x, y) [m] of lat/lon [deg] about ``datum``, at the datum height."""
    lat = np.asarray(lat, dtype=float)
    e, n, _ = geodetic_to_enu(lat, lon, np.full(lat.shape, datum[2]), *datum)
    return np.asarray(e, dtype=float), np.asarray(n, dtype=float)


def to_geodetic(x: ArrayLike, y: ArrayLike, datum: Datum) -> tuple[NDArray, NDArray]:
    """lat/lon [deg] of ENU (x, y) [m] about ``datum`` (up = 0: the datum height)."""
    x = np.asarray(x, dtype=float)
    lat, lon, _ = enu_to_geodetic(x, y, np.zeros(x.shape), *datum)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)


def recover_datum(lat: ArrayLike, lon: ArrayLike, x: ArrayLike, y: ArrayLike) -> Datum:
    """The datum (h0 = 0) about which the points (lat, lon) have ENU coordinates (x, y).

    Starts at the first point shifted by -(x0, y0) and corrects the datum until the first
    point maps onto (x0, y0) (a few fixed-point steps; the ENU map is close to a shift).
    Raises :class:`UserError` when the other points do not agree within 1 cm (the file's
    x/y and lat/lon columns describe different routes).
    """
    lat, lon, x, y = (np.asarray(v, dtype=float) for v in (lat, lon, x, y))
    datum: Datum = (float(lat[0]), float(lon[0]), 0.0)
    la, lo = to_geodetic(-x[0], -y[0], datum)
    datum = (float(la), float(lo), 0.0)
    for _ in range(6):
        e, n = to_enu(lat[0], lon[0], datum)
        rx, ry = float(x[0] - e), float(y[0] - n)
        if math.hypot(rx, ry) < 1e-7:
            break
        la, lo = to_geodetic(-rx, -ry, datum)
        datum = (float(la), float(lo), 0.0)
    e, n = to_enu(lat, lon, datum)
    worst = float(np.max(np.hypot(e - x, n - y)))
    if worst > _DATUM_CONSISTENCY_TOL:
        raise UserError(
            f"the x,y and lat,lon columns disagree by up to {worst:.3f} m; "
            "remove one pair of columns"
        )
    return datum


__all__ = ["Datum", "check_datum", "recover_datum", "to_enu", "to_geodetic"]
