"""Polygons in the ENU plane: point inside, distance to the edges, simplicity check.

Used for the headland boundary (geofence) of a block route and by the navigation pipeline's
geofence stop. Polygons are (K, 2) arrays of vertices [m], open or closed rings; all
functions are vectorised over points.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orchardnav import limits
from orchardnav._types import Array as FloatArray
from orchardnav.errors import UserError


def _inside(px: FloatArray, py: FloatArray, poly: FloatArray) -> NDArray[np.bool_]:
    """Points (P,) inside polygon (K, 2) (crossing number; the ring need not be closed)."""
    x0, y0 = poly[:, 0][None, :], poly[:, 1][None, :]
    x1, y1 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    qx, qy = px[:, None], py[:, None]
    crosses = (y0 > qy) != (y1 > qy)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (qy - y0) * (x1 - x0) / (y1 - y0)
    return np.sum(crosses & (qx < xc), axis=1) % 2 == 1


def _edge_distance(px: FloatArray, py: FloatArray, poly: FloatArray) -> FloatArray:
    """Distance [m] of points (P,) to the nearest edge of polygon (K, 2)."""
    ax, ay = poly[:, 0][None, :], poly[:, 1][None, :]
    bx, by = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    dx, dy = bx - ax, by - ay
    L2 = np.maximum(dx * dx + dy * dy, 1e-18)
    t = np.clip(((px[:, None] - ax) * dx + (py[:, None] - ay) * dy) / L2, 0.0, 1.0)
    return np.min(np.hypot(px[:, None] - ax - t * dx, py[:, None] - ay - t * dy), axis=1)


def signed_margin(px: ArrayLike, py: ArrayLike, poly: FloatArray) -> FloatArray:
    """Signed distance [m] of points to a polygon's edges: positive inside, negative outside."""
    px, py = np.atleast_1d(np.asarray(px, float)), np.atleast_1d(np.asarray(py, float))
    d = _edge_distance(px, py, poly)
    return np.where(_inside(px, py, poly), d, -d)


def check_polygon(poly: FloatArray, what: str) -> FloatArray:
    """A simple polygon (K >= 3, finite, not self-intersecting), without the closing vertex."""
    poly = np.asarray(poly, dtype=float)
    if poly.ndim != 2 or poly.shape[1] != 2 or not np.all(np.isfinite(poly)):
        raise UserError(f"{what}: a polygon needs finite (x, y) vertices")
    if poly.shape[0] > 3 and np.allclose(poly[0], poly[-1]):
        poly = poly[:-1]
    limits.check(poly.shape[0], limits.WAYPOINTS, "polygon vertices", what)
    if poly.shape[0] < 3:
        raise UserError(f"{what}: a polygon needs at least 3 distinct vertices")
    a = poly
    b = np.roll(poly, -1, axis=0)
    k = a.shape[0]

    def orient(p: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray:
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
            r[..., 0] - p[..., 0]
        )

    for i in range(k):  # O(K^2) over edges, vectorised per edge
        j = np.arange(i + 2, k)
        if i == 0:
            j = j[j != k - 1]
        if j.size == 0:
            continue
        o1 = orient(a[i], b[i], a[j])
        o2 = orient(a[i], b[i], b[j])
        o3 = orient(a[j], b[j], a[i][None, :])
        o4 = orient(a[j], b[j], b[i][None, :])
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        if np.any(hit):
            jj = int(j[np.flatnonzero(hit)[0]])
            raise UserError(
                f"{what}: the polygon intersects itself (edge {i + 1} crosses edge {jj + 1})"
            )
    area = 0.5 * np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1])
    if abs(area) < 1e-6:
        raise UserError(f"{what}: the polygon has no area")
    return poly


__all__ = ["check_polygon", "signed_margin"]
