"""The simulated truth: a tracked vehicle on deformable ground with a lagging drive.

Between two control instants the world integrates the kinematics at the world rate
(100 Hz by default) with the drive's lag, rate limit and saturation
(``world.actuator``); the slip of every world step follows from the thrust each track
must develop on the soil under it (``world.terramechanics``: Janosi-Hanamoto thrust-slip,
skid-steer turning resistance, side slip on a cross slope). The slow random processes
(Ornstein-Uhlenbeck variation of the soil's shear strength, slip-angle wander, yaw
disturbance) and the soil lookup are sampled once per control period (exact OU
discretisation), since their time constants (>= 0.5 s) are much longer than the 50 ms
period.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from orchardnav._types import Array
from orchardnav.vehicle import kinematics
from orchardnav.vehicle.params import TrackedVehicleParams
from orchardnav.world.actuator import actuator_response
from orchardnav.world.noise import ou_step
from orchardnav.world.params import CanopyParams, TerrainParams
from orchardnav.world.soil import N_SOIL_PARAMS, draw_soil, soil_class
from orchardnav.world.terramechanics import slip_from_physics

#: Normals one control period of the world consumes: OU common soil strength, strength
#: of the left and right track, slip angle, yaw disturbance.
N_NORMAL = 5


class WorldState(NamedTuple):
    """Truth of B vehicles."""

    pose: Array  # (B, 3) [m, m, rad]
    omega: Array  # (B, 2) actual sprocket speeds [rad/s]
    phi: Array  # (B, 2) sprocket angles [rad] (for the encoders)
    ou: Array  # (B, 5) OU states: common strength, strength l, r, slip angle, yaw disturbance
    soil: Array  # (B, 1 + K, N_SOIL_PARAMS) this trial's soil: the ground, then each patch


class Terrain:
    """Vectorised lookups in the terrain and canopy maps."""

    def __init__(self, terrain: TerrainParams, canopy: CanopyParams):
        self.params = terrain
        self.canopy = canopy
        self._patch_box = np.array([[*p.x, *p.y] for p in terrain.patches]).reshape(-1, 4)
        self._classes = [soil_class(terrain.ground)]
        self._classes += [soil_class(p.soil) for p in terrain.patches]
        self._zone_box = np.array([[*z.x, *z.y] for z in canopy.zones]).reshape(-1, 4)
        self._zone_density = np.array([z.density for z in canopy.zones])
        self.slope = np.radians(terrain.side_slope_deg)
        self.downhill = np.radians(terrain.downhill_yaw_deg)
        # the OU processes of the world state's ``ou`` columns: stationary sigma, time constant
        sd, tp = terrain.strength_diff_sigma, terrain
        self.ou_sigma = np.array(
            [tp.strength_sigma, sd, sd, tp.ou_alpha_sigma, tp.yaw_disturbance_sigma]
        )
        self.ou_tau = np.array([tp.strength_tau] * 3 + [tp.ou_alpha_tau, tp.yaw_disturbance_tau])

    @property
    def n_patches(self) -> int:
        return self._patch_box.shape[0]

    @staticmethod
    def _inside(x: Array, y: Array, box: Array) -> Array:
        return (
            (x[:, None] >= box[:, 0])
            & (x[:, None] <= box[:, 1])
            & (y[:, None] >= box[:, 2])
            & (y[:, None] <= box[:, 3])
        )

    @property
    def n_uniform(self) -> int:
        """Uniforms one trial's soil draw consumes (ground and every patch)."""
        return (1 + self.n_patches) * N_SOIL_PARAMS

    def draw_trial(self, uniforms: Array) -> Array:
        """This trial's soil (B, 1 + K, N_SOIL_PARAMS) from uniforms (B, n_uniform): every
        parameter of the ground and of each patch uniform in its class's range."""
        u = uniforms[:, : self.n_uniform].reshape(-1, 1 + self.n_patches, N_SOIL_PARAMS)
        return np.stack([draw_soil(c, u[:, j]) for j, c in enumerate(self._classes)], axis=1)

    def soil_at(self, x: Array, y: Array, soil: Array) -> Array:
        """Soil parameters (B, N_SOIL_PARAMS) at positions (B,): the last patch containing
        the point, else the ground."""
        if self.n_patches == 0:
            return soil[:, 0]
        inside = self._inside(x, y, self._patch_box)  # (B, K)
        k = self.n_patches - np.argmax(inside[:, ::-1], axis=1)  # last containing patch
        j = np.where(inside.any(axis=1), k, 0)
        return soil[np.arange(soil.shape[0]), j]

    def density(self, x: Array, y: Array) -> Array:
        """Canopy density (B,) at positions."""
        if self._zone_box.shape[0] == 0:
            return np.full(x.shape, self.canopy.open_density)
        inside = self._inside(x, y, self._zone_box)
        # the largest of the open density and the zones containing the point
        return np.where(inside, self._zone_density, self.canopy.open_density).max(axis=-1)


def init_world(pose0: Array, soil: Array) -> WorldState:
    b = pose0.shape[0]
    return WorldState(pose0.copy(), np.zeros((b, 2)), np.zeros((b, 2)), np.zeros((b, 5)), soil)


def advance(
    world: WorldState,
    target: Array,
    dt_control: float,
    n_sub: int,
    normals: Array,
    terrain: Terrain,
    vehicle: TrackedVehicleParams,
) -> tuple[WorldState, Array]:
    """Integrate one control period with sprocket targets (B, 2); returns the world and
    the mean true slip [i_l, i_r, alpha] (B, 3) over the period (for plots)."""
    sigma, tau = terrain.ou_sigma, terrain.ou_tau
    ou = ou_step(world.ou, normals, sigma, tau, dt_control)
    pose = world.pose
    soil = terrain.soil_at(pose[:, 0], pose[:, 1], world.soil)  # (B, P)
    rel = terrain.downhill - pose[:, 2]
    sin_b = np.sin(terrain.slope)
    slope_lat = sin_b * np.sin(rel)  # + when downhill is to the vehicle's left
    slope_lon = sin_b * np.cos(rel)  # + when heading downhill
    strength = np.exp(ou[:, [0, 0]] + ou[:, 1:3])  # (B, 2)

    r, B = vehicle.sprocket_radius, vehicle.track_gauge
    dt = dt_control / n_sub
    omega_seq = actuator_response(world.omega, target, dt_control, n_sub, vehicle)
    wn = r * (omega_seq[..., 1] - omega_seq[..., 0]) / B  # (B, K) nominal yaw rate
    vn = 0.5 * r * (omega_seq[..., 0] + omega_seq[..., 1])
    v0 = 0.5 * r * (world.omega[:, 0] + world.omega[:, 1])
    an = np.diff(np.concatenate([v0[:, None], vn], axis=1), axis=1) / dt
    eta = slip_from_physics(
        vn,
        wn,
        an,
        slope_lat[:, None],
        slope_lon[:, None],
        soil[:, None, :],
        strength[:, None, :],
        mass=vehicle.mass,
        gauge=B,
        contact_length=vehicle.contact_length,
        track_width=vehicle.track_width,
        cg_height=vehicle.cg_height,
        cos_slope=float(np.cos(terrain.slope)),
    )
    eta[..., 2] += ou[:, 3:4]  # slip-angle wander from uneven ground
    pose = kinematics.integrate(pose, omega_seq, eta, dt, r, B, ou[:, 4])
    phi = world.phi + dt * omega_seq.sum(axis=1)
    omega = omega_seq[:, -1]
    new = WorldState(pose, omega, phi, ou, world.soil)
    return new, eta.mean(axis=1)
