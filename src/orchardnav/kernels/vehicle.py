"""The simulated vehicles' sensors and world step by the kernels directly (``sim.loop.
_Vehicles`` with the kernels selected): the encoder readings, the canopy density, the
GNSS epoch and the world's control period, their constant arguments prepared once per run
instead of at every call of the public twins (``sensors.encoders.encoder_speeds``,
``world.truth.Terrain.density``, ``sensors.gnss.gnss_epoch``, ``world.truth.advance``).
The same kernels with the same arguments, so the same bits (tests/test_bit_identity.py);
the numpy functions stay the reference. About 25 us less per control period, which is a
tenth of a short run's period (docs/speed.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from orchardnav.sensors.encoders import EncoderParams
    from orchardnav.sensors.gnss import GnssParams, GnssState
    from orchardnav.sensors.measurements import GnssBatch
    from orchardnav.vehicle.params import TrackedVehicleParams
    from orchardnav.world.truth import Terrain, WorldState


class CompiledVehicles:
    """The kernels' calls of a run's vehicles (one terrain, true vehicle and sensors)."""

    def __init__(
        self, terrain: Terrain, vehicle: TrackedVehicleParams, encoders: EncoderParams,
        gnss: GnssParams, dt: float, n_sub: int,
    ) -> None:  # fmt: skip
        from orchardnav.kernels import gnss_nb, vehicle_nb, world_nb
        from orchardnav.kernels.world import _world_constants, gnss_constant_parts
        from orchardnav.world.terramechanics import jh_table

        self._world_nb, self._vehicle_nb, self._gnss_nb = world_nb, vehicle_nb, gnss_nb
        self._world_args = _world_constants(
            dt, n_sub, terrain, vehicle, terrain.ou_sigma, terrain.ou_tau, *jh_table()
        )
        self._enc = (2.0 * np.pi / encoders.cpr, float(dt), float(encoders.sigma))
        zones = terrain._zone_box
        self._zones = None
        if zones.shape[0]:
            dens = terrain._zone_density
            self._zones = (zones, dens, float(terrain.canopy.open_density))
        self._open = float(terrain.canopy.open_density)
        self._gnss = gnss
        # the GNSS kernel's constants before and after its outage flags
        self._g_head, self._g_tail = gnss_constant_parts(gnss)
        self._outages = tuple((o.kind == "all", o.start, o.end) for o in gnss.outages)

    def encoder_speeds(
        self, phi: np.ndarray, phi_prev: np.ndarray, normals: np.ndarray
    ) -> np.ndarray:
        """``sensors.encoders.encoder_speeds`` before its faults (B, 2) [rad/s]."""
        c = np.ascontiguousarray
        return self._vehicle_nb.encoder_speeds(c(phi), c(phi_prev), *self._enc, c(normals))

    def density(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``Terrain.density`` (B,)."""
        if self._zones is None:
            return np.full(x.shape, self._open)
        c = np.ascontiguousarray
        return self._vehicle_nb.density(c(x), c(y), *self._zones)

    def gnss_epoch(
        self, state: GnssState, pose: np.ndarray, density: np.ndarray, t: float,
        normals: np.ndarray, uniforms: np.ndarray,
    ) -> tuple[GnssState, GnssBatch]:  # fmt: skip
        """``sensors.gnss.gnss_epoch`` (its outage windows evaluated here, as there)."""
        from orchardnav.sensors.gnss import GnssState
        from orchardnav.sensors.measurements import GnssBatch

        forced_all = any(a and t0 <= t <= t1 for a, t0, t1 in self._outages)
        forced_head = any(t0 <= t <= t1 for _, t0, t1 in self._outages)
        c = np.ascontiguousarray
        fix, bf, bd, h_ok, z, h_acc, head_acc = self._gnss_nb.gnss_epoch(
            c(state.fix, np.int64), c(state.bias_float, float), c(state.bias_dgps, float),
            c(state.heading_ok, np.bool_), c(pose, float), c(density, float), c(normals, float),
            c(uniforms, float), *self._g_head, forced_all, forced_head, *self._g_tail,
        )  # fmt: skip
        batch = GnssBatch(z, fix, h_acc, head_acc, np.ones(fix.shape, bool))
        return GnssState(fix, bf, bd, h_ok), batch

    def advance(
        self, world: WorldState, target: np.ndarray, normals: np.ndarray
    ) -> tuple[WorldState, np.ndarray]:
        """``world.truth.advance`` of one control period: the world and the mean slip."""
        from orchardnav.world.truth import WorldState

        c = np.ascontiguousarray
        pose, omega, phi, ou, slip = self._world_nb.advance(
            c(world.pose), c(world.omega), c(world.phi), c(world.ou), c(world.soil),
            c(target, float), c(normals), *self._world_args,
        )  # fmt: skip
        return WorldState(pose, omega, phi, ou, world.soil), slip


__all__ = ["CompiledVehicles"]
