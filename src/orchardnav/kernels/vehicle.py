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
        from orchardnav.kernels import vehicle_nb, world_nb
        from orchardnav.kernels.world import _world_constants
        from orchardnav.world.terramechanics import jh_table

        self._world_nb, self._vehicle_nb = world_nb, vehicle_nb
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
        """``sensors.gnss.gnss_epoch`` by its compiled twin (``kernels.world``)."""
        from orchardnav.kernels.world import gnss_epoch
        from orchardnav.sensors.gnss import outage_flags

        p = self._gnss
        return gnss_epoch(state, pose, density, normals, uniforms, p, *outage_flags(p, t))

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
