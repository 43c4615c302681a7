"""The compiled twins of ``world.terramechanics.slip_from_physics`` (broadcasting wrapper)
and ``world.truth.advance`` (one control period of the world); the numpy functions stay
the reference (tests/test_kernels.py compares both)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from orchardnav.vehicle.params import TrackedVehicleParams
    from orchardnav.world.truth import Terrain, WorldState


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


def advance(
    world: WorldState,
    target: np.ndarray,
    dt_control: float,
    n_sub: int,
    normals: np.ndarray,
    terrain: Terrain,
    vehicle: TrackedVehicleParams,
    ou_sigma: np.ndarray,
    ou_tau: np.ndarray,
    tab_f: np.ndarray,
    tab_x: np.ndarray,
) -> tuple[WorldState, np.ndarray]:
    """``world.truth.advance`` (same arguments plus its OU parameters and the
    Janosi-Hanamoto table)."""
    from orchardnav.kernels import world_nb
    from orchardnav.world.truth import WorldState

    h = dt_control / n_sub
    lag = 1.0 - np.exp(-h / vehicle.actuator_tau)  # as world.actuator.actuator_response
    ou_a = np.exp(-dt_control / ou_tau)  # as world.noise.ou_step
    c = np.ascontiguousarray
    pose, omega, phi, ou, slip = world_nb.advance(
        c(world.pose, float), c(world.omega, float), c(world.phi, float), c(world.ou, float),
        c(world.soil, float), c(target, float), c(normals, float), ou_a,
        ou_sigma * np.sqrt(1.0 - ou_a * ou_a), c(terrain._patch_box, float),
        float(terrain.downhill), float(np.sin(terrain.slope)), float(np.cos(terrain.slope)),
        h, (1.0 - lag) ** np.arange(1, n_sub + 1), float(lag),
        float(vehicle.max_sprocket_accel * h), float(vehicle.max_sprocket_speed),
        float(vehicle.sprocket_radius), float(vehicle.track_gauge), float(vehicle.mass),
        float(vehicle.contact_length), float(vehicle.track_width), float(vehicle.cg_height),
        tab_f, tab_x,
    )  # fmt: skip
    return WorldState(pose, omega, phi, ou, world.soil), slip
