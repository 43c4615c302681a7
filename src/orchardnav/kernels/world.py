"""The compiled twins of the world and sensor step: ``world.terramechanics.
slip_from_physics`` (broadcasting wrapper), ``world.truth.advance`` (one control period of
the world) and ``sensors.gnss.gnss_epoch`` (one receiver epoch); the numpy functions stay
the reference (tests/test_kernels.py compares both)."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from orchardnav.sensors.gnss import GnssParams, GnssState
    from orchardnav.sensors.measurements import GnssBatch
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
        bucket_index(tab_f),
    )  # fmt: skip
    return out.reshape((*shape, 3))


#: equal buckets of [0, 1) of the Janosi-Hanamoto table's index (a power of two: the
#: bucket of a fraction, ``int(rho * JH_BUCKETS)``, is then exact)
JH_BUCKETS = 4096

_BUCKETS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def bucket_index(tab_f: np.ndarray) -> np.ndarray:
    """For each bucket edge k / JH_BUCKETS (k = 0 .. JH_BUCKETS) of [0, 1), the last index
    i with tab_f[i] <= it (``world_nb._interp``'s start). ``tab_f``: increasing, in
    [0, 1). Cached by identity (the entry holds the table)."""
    hit = _BUCKETS.get(id(tab_f))
    if hit is None:
        f = np.asarray(tab_f, dtype=float)
        if f.size < 2 or f[0] < 0.0 or f[-1] >= 1.0 or np.any(np.diff(f) <= 0):
            raise ValueError("the Janosi-Hanamoto table must increase inside [0, 1)")
        edges = np.arange(JH_BUCKETS + 1) / JH_BUCKETS
        idx = np.searchsorted(f, edges, side="right").astype(np.int64) - 1
        if len(_BUCKETS) >= 16:
            _BUCKETS.clear()
        hit = _BUCKETS[id(tab_f)] = (tab_f, idx)
    return hit[1]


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

    const = (terrain, vehicle, ou_sigma, ou_tau, tab_f, tab_x)
    key = (*map(id, const), dt_control, n_sub)
    hit = _WORLD_CONSTANTS.get(key)
    if hit is None:
        if len(_WORLD_CONSTANTS) >= 16:
            _WORLD_CONSTANTS.clear()
        args = _world_constants(dt_control, n_sub, terrain, vehicle, ou_sigma, ou_tau, tab_f, tab_x)
        hit = _WORLD_CONSTANTS[key] = (const, args)
    c = np.ascontiguousarray
    pose, omega, phi, ou, slip = world_nb.advance(
        c(world.pose, float), c(world.omega, float), c(world.phi, float), c(world.ou, float),
        c(world.soil, float), c(target, float), c(normals, float), *hit[1],
    )  # fmt: skip
    return WorldState(pose, omega, phi, ou, world.soil), slip


_GNSS_CONSTANTS: dict[int, tuple[GnssParams, tuple]] = {}


def _gnss_constants(p: GnssParams, forced_all: bool, forced_head: bool) -> tuple:
    """The arguments of ``gnss_nb.gnss_epoch`` after the state and the draws: fixed by the
    receiver's parameters ``p`` (computed once per parameter object, found by identity:
    this runs at every epoch) and the outage flags."""
    hit = _GNSS_CONSTANTS.get(id(p))  # the entry holds p: its id is not reused meanwhile
    if hit is None:
        dt = 1.0 / p.rate_hz
        ou = []
        biases = ((p.float_bias_sigma, p.float_bias_tau), (p.dgps_bias_sigma, p.dgps_bias_tau))
        for sigma, tau in biases:
            a = np.exp(-dt / np.asarray(tau, dtype=float))  # as world.noise.ou_step
            ou += [float(a), float(np.asarray(sigma, dtype=float) * np.sqrt(1.0 - a * a))]
        nan = np.nan
        sig = np.array([1.0, 1.0, p.sigma_dgps, p.sigma_float, p.sigma_fixed])
        hsig = np.array(
            [nan, nan, p.sigma_heading_dgps, p.sigma_heading_float, p.sigma_heading_fixed]
        )
        nominal = np.array(
            [nan, nan, np.hypot(p.sigma_dgps, p.dgps_bias_sigma),
             np.hypot(p.sigma_float, p.float_bias_sigma), p.sigma_fixed]
        )  # fmt: skip
        head = (*_fix_chain_table(p), float(p.min_rate), dt)
        tail = (
            np.array(ou), sig, hsig, nominal, np.array(p.heading_drop_rate, float),
            float(1.0 - np.exp(-p.heading_recover_rate * dt)),
            np.array(p.multipath_prob, float), np.array(p.multipath_jump, float),
            np.array(p.lever_arm, float), float(p.heading_offset),
            float(p.reported_accuracy_spread),
        )  # fmt: skip
        if len(_GNSS_CONSTANTS) >= 16:
            _GNSS_CONSTANTS.clear()
        hit = _GNSS_CONSTANTS[id(p)] = (p, (head, tail))
    head, tail = hit[1]
    return (*head, forced_all, forced_head, *tail)


#: the constant arguments of ``world_nb.advance`` by the identity of what they come from
#: (this runs every control period; identity, not equality: no hashing of parameters).
#: An entry holds those objects, so their ids are not reused while it exists (a
#: ``Terrain`` is not changed after it is built; the parameter dataclasses are frozen).
_WORLD_CONSTANTS: dict[tuple, tuple[tuple, tuple]] = {}


def _world_constants(
    dt_control: float, n_sub: int, terrain: Terrain, vehicle: TrackedVehicleParams,
    ou_sigma: np.ndarray, ou_tau: np.ndarray, tab_f: np.ndarray, tab_x: np.ndarray,
) -> tuple:  # fmt: skip
    """The arguments of ``world_nb.advance`` after the state, the targets and the normals."""
    h = dt_control / n_sub
    lag = 1.0 - np.exp(-h / vehicle.actuator_tau)  # as world.actuator.actuator_response
    ou_a = np.exp(-dt_control / ou_tau)  # as world.noise.ou_step
    return (
        ou_a, ou_sigma * np.sqrt(1.0 - ou_a * ou_a),
        np.ascontiguousarray(terrain._patch_box, float),
        float(terrain.downhill), float(np.sin(terrain.slope)), float(np.cos(terrain.slope)),
        h, (1.0 - lag) ** np.arange(1, n_sub + 1), float(lag),
        float(vehicle.max_sprocket_accel * h), float(vehicle.max_sprocket_speed),
        float(vehicle.sprocket_radius), float(vehicle.track_gauge), float(vehicle.mass),
        float(vehicle.contact_length), float(vehicle.track_width), float(vehicle.cg_height),
        tab_f, tab_x, bucket_index(tab_f),
    )  # fmt: skip


@functools.lru_cache(maxsize=16)
def _fix_chain_table(p: GnssParams) -> tuple[np.ndarray, ...]:
    """The fix-type chain of ``sensors.gnss._transitions`` as arrays indexed by fix code:
    number of destinations, destination codes, rate bases and slopes [1/s]."""
    from orchardnav.sensors.gnss import _transitions

    n_out = np.zeros(5, dtype=np.int64)
    dest = np.zeros((5, 3), dtype=np.int64)
    base, slope = np.zeros((5, 3)), np.zeros((5, 3))
    for src, outs in _transitions(p).items():
        n_out[src] = len(outs)
        for j, (d, (r0, r1)) in enumerate(outs):
            dest[src, j], base[src, j], slope[src, j] = d, r0, r1
    return n_out, dest, base, slope


def gnss_epoch(
    state: GnssState,
    pose: np.ndarray,
    density: np.ndarray,
    normals: np.ndarray,
    uniforms: np.ndarray,
    p: GnssParams,
    forced_all: bool,
    forced_head: bool,
) -> tuple[GnssState, GnssBatch]:
    """``sensors.gnss.gnss_epoch`` (after its outage windows are evaluated)."""
    from orchardnav.kernels import gnss_nb
    from orchardnav.sensors.gnss import GnssState
    from orchardnav.sensors.measurements import GnssBatch

    c = np.ascontiguousarray
    fix, bf, bd, h_ok, z, h_acc, head_acc = gnss_nb.gnss_epoch(
        c(state.fix, np.int64), c(state.bias_float, float), c(state.bias_dgps, float),
        c(state.heading_ok, np.bool_), c(pose, float), c(density, float), c(normals, float),
        c(uniforms, float), *_gnss_constants(p, bool(forced_all), bool(forced_head)),
    )  # fmt: skip
    batch = GnssBatch(z, fix, h_acc, head_acc, np.ones(fix.shape, bool))
    return GnssState(fix, bf, bd, h_ok), batch
