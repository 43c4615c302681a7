"""The compiled twin of ``world.terramechanics.slip_from_physics`` (broadcasting wrapper);
the numpy function stays the reference (tests/test_kernels.py compares both)."""

from __future__ import annotations

import numpy as np


def slip_from_physics(
    v, w, a, slope_lat, slope_lon, soil, strength, mass, gauge, contact_length, track_width,
    cg_height, cos_slope, tab_f, tab_x,
) -> np.ndarray:  # fmt: skip
    """Same arguments as the reference plus its Janosi-Hanamoto table; (..., 3)."""
    from orchardnav.kernels import world_nb

    soil = np.asarray(soil, float)
    strength = np.asarray(strength, float)
    shape = np.broadcast_shapes(
        np.shape(v), np.shape(w), np.shape(a), np.shape(slope_lat), np.shape(slope_lon),
        soil.shape[:-1], strength.shape[:-1],
    )  # fmt: skip

    def flat(x):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(x, float), shape)).reshape(-1)

    def rows(x, k):
        return np.ascontiguousarray(np.broadcast_to(x, (*shape, k))).reshape(-1, k)

    out = world_nb.slip_from_physics(
        flat(v), flat(w), flat(a), flat(slope_lat), flat(slope_lon), rows(soil, 5),
        rows(strength, 2), float(mass), float(gauge), float(contact_length),
        float(track_width), float(cg_height), float(cos_slope), tab_f, tab_x,
    )  # fmt: skip
    return out.reshape((*shape, 3))
