"""The simulated truth: a tracked vehicle on slipping ground with a lagging drive.

Between two control instants the world integrates the kinematics at the world rate
(100 Hz by default) with the actuator lag, rate limit and saturation; the slow random
processes (Ornstein-Uhlenbeck slip and slip-angle variation, yaw disturbance) and the
soil lookup are sampled once per control period (exact OU discretisation), since their
time constants (>= 0.5 s) are much longer than the 50 ms period.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from orchardnav.vehicle import kinematics
from orchardnav.vehicle.actuator import drive_response
from orchardnav.vehicle.params import TrackedVehicleParams
from orchardnav.world.noise import ou_step
from orchardnav.world.params import CanopyParams, TerrainParams

Array = NDArray[np.float64]

#: Normals one control period of the world consumes: OU common slip, slip l, slip r,
#: slip angle, yaw disturbance.
N_NORMAL = 5


class WorldState(NamedTuple):
    """Truth of B vehicles."""

    pose: Array  # (B, 3) [m, m, rad]
    omega: Array  # (B, 2) actual sprocket speeds [rad/s]
    phi: Array  # (B, 2) sprocket angles [rad] (for the encoders)
    ou: Array  # (B, 5) OU states: common slip, slip l, slip r, slip angle, yaw disturbance
    firm_slip: Array  # (B,) this trial's firm-ground slip
    patch_slip: Array  # (B, K) this trial's slip of each patch


class Terrain:
    """Vectorised lookups in the terrain and canopy maps."""

    def __init__(self, terrain: TerrainParams, canopy: CanopyParams):
        self.params = terrain
        self.canopy = canopy
        self._patch_box = np.array([[*p.x, *p.y] for p in terrain.patches]).reshape(-1, 4)
        self._patch_range = np.array([p.slip for p in terrain.patches]).reshape(-1, 2)
        self._zone_box = np.array([[*z.x, *z.y] for z in canopy.zones]).reshape(-1, 4)
        self._zone_density = np.array([z.density for z in canopy.zones])
        self.slope = np.radians(terrain.side_slope_deg)
        self.downhill = np.radians(terrain.downhill_yaw_deg)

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

    def draw_trial(self, uniforms: Array) -> tuple[Array, Array]:
        """Per-trial firm slip (B,) and patch slips (B, K) from uniforms (B, 1 + K)."""
        lo, hi = self.params.firm_slip
        firm = lo + (hi - lo) * uniforms[:, 0]
        r = self._patch_range
        patch = r[:, 0] + (r[:, 1] - r[:, 0]) * uniforms[:, 1 : 1 + self.n_patches]
        return firm, patch

    def base_slip(self, x: Array, y: Array, firm: Array, patch: Array) -> Array:
        """Base slip ratio at positions (B,): the firm value, or the largest patch slip."""
        if self.n_patches == 0:
            return firm
        inside = self._inside(x, y, self._patch_box)
        val = np.where(inside, patch, -np.inf).max(axis=-1)
        return np.where(np.isfinite(val), val, firm)

    def density(self, x: Array, y: Array) -> Array:
        """Canopy density (B,) at positions."""
        base = np.full(x.shape, self.canopy.open_density)
        if self._zone_box.shape[0] == 0:
            return base
        inside = self._inside(x, y, self._zone_box)
        val = np.where(inside, self._zone_density, -np.inf).max(axis=-1)
        return np.maximum(base, np.where(np.isfinite(val), val, 0.0))


def init_world(pose0: Array, firm: Array, patch: Array) -> WorldState:
    b = pose0.shape[0]
    return WorldState(
        pose0.copy(), np.zeros((b, 2)), np.zeros((b, 2)), np.zeros((b, 5)), firm, patch
    )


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
    tp = terrain.params
    sd = tp.ou_slip_diff_sigma
    sigma = np.array([tp.ou_slip_sigma, sd, sd, tp.ou_alpha_sigma, tp.yaw_disturbance_sigma])
    tau = np.array([tp.ou_slip_tau] * 3 + [tp.ou_alpha_tau, tp.yaw_disturbance_tau])
    ou = ou_step(world.ou, normals, sigma, tau, dt_control)
    pose = world.pose
    base = terrain.base_slip(pose[:, 0], pose[:, 1], world.firm_slip, world.patch_slip)
    lat = terrain.slope * np.sin(terrain.downhill - pose[:, 2])  # lateral slope, + downhill left
    base = base + tp.slope_slip_gain * np.abs(lat)
    alpha0 = tp.slope_slip_angle_gain * lat + ou[:, 3]

    r, B = vehicle.sprocket_radius, vehicle.track_gauge
    dt = dt_control / n_sub
    omega_seq = drive_response(world.omega, target, dt_control, n_sub, vehicle)
    wn = r * (omega_seq[..., 1] - omega_seq[..., 0]) / B  # (B, K) nominal yaw rate
    vn = 0.5 * r * (omega_seq[..., 0] + omega_seq[..., 1])
    eta = np.empty((*omega_seq.shape[:2], 3))
    common = base + ou[:, 0]
    eta[..., 0] = np.clip((common + ou[:, 1])[:, None] - tp.turn_slip_gain * wn, -0.5, 0.95)
    eta[..., 1] = np.clip((common + ou[:, 2])[:, None] + tp.turn_slip_gain * wn, -0.5, 0.95)
    eta[..., 2] = alpha0[:, None] - tp.turn_slip_angle_gain * vn * wn
    pose = kinematics.integrate(pose, omega_seq, eta, dt, r, B, ou[:, 4])
    phi = world.phi + dt * omega_seq.sum(axis=1)
    omega = omega_seq[:, -1]
    new = WorldState(pose, omega, phi, ou, world.firm_slip, world.patch_slip)
    return new, eta.mean(axis=1)
