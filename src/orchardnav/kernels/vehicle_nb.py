"""Compiled sensor-side lookups of the simulated vehicle (numba, ``cache=True``): the
encoder readings of ``sensors.encoders.encoder_speeds`` (before its fault injection) and
the canopy density of ``world.truth.Terrain.density``, element by element with the same
operations as the numpy reference (tests/test_kernels.py, tests/test_bit_identity.py).
"""

from __future__ import annotations

import numpy as np

from orchardnav.kernels._numba import njit


@njit(cache=True, error_model="numpy")
def encoder_speeds(phi, phi_prev, q, dt, sigma, normals):
    """Readings (B, 2) [rad/s]: whole counts of ``q`` [rad] between the sprocket angles
    ``phi_prev`` and ``phi`` (B, 2) over dt [s], plus ``sigma`` x ``normals`` (B, 2)."""
    nb, nc = phi.shape
    u = np.empty((nb, nc))
    for b in range(nb):
        for i in range(nc):
            counts = np.floor(phi[b, i] / q) - np.floor(phi_prev[b, i] / q)
            u[b, i] = counts * q / dt + sigma * normals[b, i]
    return u


@njit(cache=True, error_model="numpy")
def density(x, y, zone_box, zone_density, open_density):
    """Canopy density (B,) at (x, y): the largest of ``open_density`` and the densities
    of the zones (boxes x0, x1, y0, y1) containing the point."""
    nb = x.size
    out = np.empty(nb)
    for b in range(nb):
        d = -np.inf
        for k in range(zone_box.shape[0]):
            bx = zone_box[k]
            inside = x[b] >= bx[0] and x[b] <= bx[1] and y[b] >= bx[2] and y[b] <= bx[3]
            v = zone_density[k] if inside else open_density
            d = v if v > d or np.isnan(v) else d
        out[b] = d
    return out
