"""Simulated dual-antenna GNSS-RTK receiver under canopy (specification §3).

The fix type follows a continuous-time Markov chain over {RTK fixed, RTK float, DGPS,
none} whose rates are linear in the canopy density c at the antenna,
``rate = max(min_rate, base + slope * c)`` [1/s], sampled per epoch. RTK float carries a
slowly varying (Ornstein-Uhlenbeck) bias, DGPS a larger one; multipath adds single-epoch
jumps; the heading can drop out alone. The receiver reports its own accuracy: the
nominal sigma of the current fix type times a log-normal factor (it does not know the
current bias or a multipath jump). Defaults and their sources: docs/world-parameters.md.
"""

from __future__ import annotations

from typing import Annotated, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field, model_validator
from pydantic.dataclasses import dataclass

from orchardnav._types import Array
from orchardnav.geometry.angles import wrap_angle
from orchardnav.sensors.fix import FixType
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.world.noise import ou_step

STRICT = ConfigDict(extra="forbid", frozen=True)
Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Rate = tuple[float, float]

#: Normals and uniforms one epoch consumes.
N_NORMAL = 9
N_UNIFORM = 5
N_INITIAL = 4


@dataclass(config=STRICT)
class Outage:
    """A forced outage window [start, end] [s]: ``all`` (no fix) or ``heading`` only."""

    start: NonNeg
    end: NonNeg
    kind: Literal["all", "heading"] = "all"

    @model_validator(mode="after")
    def _ordered(self) -> Outage:
        if self.end <= self.start:
            raise ValueError("outage end must be after its start")
        return self


@dataclass(config=STRICT)
class GnssParams:
    """Receiver model. Sigmas are per axis [m] or heading [rad]; rates (base, slope) [1/s]."""

    rate_hz: Annotated[float, Field(gt=0, le=100)] = 10.0
    sigma_fixed: Pos = 0.01
    sigma_heading_fixed: Pos = 0.0035
    sigma_float: Pos = 0.05
    float_bias_sigma: NonNeg = 0.15
    float_bias_tau: Pos = 30.0
    sigma_heading_float: Pos = 0.01
    sigma_dgps: Pos = 0.3
    dgps_bias_sigma: NonNeg = 0.4
    dgps_bias_tau: Pos = 60.0
    sigma_heading_dgps: Pos = 0.03
    fixed_to_float: Rate = (0.002, 0.12)
    fixed_to_none: Rate = (0.0005, 0.01)
    float_to_fixed: Rate = (0.3, -0.5)
    float_to_dgps: Rate = (0.002, 0.03)
    float_to_none: Rate = (0.001, 0.01)
    dgps_to_float: Rate = (0.2, -0.2)
    dgps_to_none: Rate = (0.002, 0.01)
    none_to_float: Rate = (0.5, -0.4)
    none_to_dgps: Rate = (0.1, 0.0)
    min_rate: NonNeg = 0.005
    multipath_prob: Rate = (0.0005, 0.004)
    multipath_jump: tuple[NonNeg, NonNeg] = (0.3, 1.5)
    heading_drop_rate: Rate = (0.002, 0.02)
    heading_recover_rate: Pos = 0.5
    reported_accuracy_spread: NonNeg = 0.2
    lever_arm: tuple[float, float] = (0.0, 0.0)
    heading_offset: Annotated[float, Field(ge=-3.15, le=3.15)] = 0.0
    latency: NonNeg = 0.0
    outages: tuple[Outage, ...] = ()
    start_fix: Literal["rtk_fixed", "rtk_float", "dgps", "none"] = "rtk_fixed"


class GnssState(NamedTuple):
    """Receiver state of B simulated vehicles."""

    fix: NDArray[np.int64]  # (B,) FixType codes
    bias_float: Array  # (B, 2) [m]
    bias_dgps: Array  # (B, 2) [m]
    heading_ok: NDArray[np.bool_]  # (B,)


_STATES = (FixType.RTK_FIXED, FixType.RTK_FLOAT, FixType.DGPS, FixType.NONE)


def _transitions(p: GnssParams) -> dict[FixType, list[tuple[FixType, Rate]]]:
    return {
        FixType.RTK_FIXED: [(FixType.RTK_FLOAT, p.fixed_to_float), (FixType.NONE, p.fixed_to_none)],
        FixType.RTK_FLOAT: [
            (FixType.RTK_FIXED, p.float_to_fixed),
            (FixType.DGPS, p.float_to_dgps),
            (FixType.NONE, p.float_to_none),
        ],
        FixType.DGPS: [(FixType.RTK_FLOAT, p.dgps_to_float), (FixType.NONE, p.dgps_to_none)],
        FixType.NONE: [(FixType.RTK_FLOAT, p.none_to_float), (FixType.DGPS, p.none_to_dgps)],
    }


def init_state(p: GnssParams, normals: Array) -> GnssState:
    """Initial receiver state; biases start from their stationary laws. normals (B, 4)."""
    b = normals.shape[0]
    fix = np.full(b, FixType[p.start_fix.upper()].value, dtype=np.int64)
    return GnssState(
        fix,
        p.float_bias_sigma * normals[:, 0:2],
        p.dgps_bias_sigma * normals[:, 2:4],
        np.ones(b, dtype=bool),
    )


def _rate(r: Rate, c: Array, floor: float) -> Array:
    return np.maximum(floor, r[0] + r[1] * c)


def step_fix_chain(fix: Array, u: Array, c: Array, dt: float, p: GnssParams) -> Array:
    """Advance the fix-type chain by dt [s] with one uniform draw per vehicle."""
    new = fix.copy()
    for src, outs in _transitions(p).items():
        sel = fix == src
        if not np.any(sel):
            continue
        rates = np.stack([_rate(r, c, p.min_rate) for _, r in outs], axis=-1)  # (B, k)
        total = rates.sum(axis=-1)
        p_leave = 1.0 - np.exp(-total * dt)
        # partition [0, p_leave) proportionally to the rates
        safe = np.where(total > 0, total, 1.0)
        edges = np.cumsum(rates, axis=-1) / safe[:, None] * p_leave[:, None]
        dest_idx = np.sum(u[:, None] >= edges, axis=-1)  # k means "stay"
        dests = np.array([d.value for d, _ in outs] + [src.value])
        new = np.where(sel, dests[dest_idx], new)
    return new


def outage_flags(p: GnssParams, t: float) -> tuple[bool, bool]:
    """Whether an outage window of ``p`` holds at t [s]: one of kind ``all`` (no fix),
    and any (no heading)."""
    if not p.outages:
        return False, False
    forced_all = any(o.kind == "all" and o.start <= t <= o.end for o in p.outages)
    return forced_all, any(o.start <= t <= o.end for o in p.outages)


def gnss_epoch(
    state: GnssState,
    pose: Array,
    density: Array,
    t: float,
    normals: Array,
    uniforms: Array,
    p: GnssParams,
) -> tuple[GnssState, GnssBatch]:
    """One receiver epoch at time t [s] for true poses (B, 3).

    ``normals`` (B, 9) and ``uniforms`` (B, 5) are this epoch's draws (always consumed).
    """
    dt = 1.0 / p.rate_hz
    c = density
    forced_all, forced_head = outage_flags(p, t)
    fix = step_fix_chain(state.fix, uniforms[:, 0], c, dt, p)
    if forced_all:
        fix = np.zeros_like(fix)
    bf = ou_step(state.bias_float, normals[:, 0:2], p.float_bias_sigma, p.float_bias_tau, dt)
    bd = ou_step(state.bias_dgps, normals[:, 2:4], p.dgps_bias_sigma, p.dgps_bias_tau, dt)
    drop = _rate(p.heading_drop_rate, c, 0.0)
    p_drop = 1.0 - np.exp(-drop * dt)
    p_rec = 1.0 - np.exp(-p.heading_recover_rate * dt)
    h_ok = np.where(state.heading_ok, uniforms[:, 1] >= p_drop, uniforms[:, 1] < p_rec)

    # antenna position (lever arm forward/left in the body frame)
    th = pose[:, 2]
    lf, ll = p.lever_arm
    ax = pose[:, 0] + lf * np.cos(th) - ll * np.sin(th)
    ay = pose[:, 1] + lf * np.sin(th) + ll * np.cos(th)

    is_fixed = fix == FixType.RTK_FIXED
    is_float = fix == FixType.RTK_FLOAT
    is_dgps = fix == FixType.DGPS
    sig = np.select(
        [is_fixed, is_float, is_dgps], [p.sigma_fixed, p.sigma_float, p.sigma_dgps], 1.0
    )
    bias = np.where(is_float[:, None], bf, np.where(is_dgps[:, None], bd, 0.0))
    mp_prob = np.clip(p.multipath_prob[0] + p.multipath_prob[1] * c, 0.0, 1.0)
    jump = uniforms[:, 2] < mp_prob
    ang = 2.0 * np.pi * uniforms[:, 3]
    mag = p.multipath_jump[0] + (p.multipath_jump[1] - p.multipath_jump[0]) * uniforms[:, 4]
    jx = np.where(jump, mag * np.cos(ang), 0.0)
    jy = np.where(jump, mag * np.sin(ang), 0.0)
    zx = ax + bias[:, 0] + sig * normals[:, 4] + jx
    zy = ay + bias[:, 1] + sig * normals[:, 5] + jy
    hsig = np.select(
        [is_fixed, is_float, is_dgps],
        [p.sigma_heading_fixed, p.sigma_heading_float, p.sigma_heading_dgps],
        np.nan,
    )
    has_head = h_ok & (fix != FixType.NONE) & ~forced_head
    # the antenna baseline sits heading_offset [rad] off the vehicle axis: the receiver
    # reports theta - heading_offset (specification §1: theta = raw + mounting_offset)
    zth = np.where(has_head, wrap_angle(th - p.heading_offset + hsig * normals[:, 6]), np.nan)
    nominal = np.select(
        [is_fixed, is_float, is_dgps],
        [
            p.sigma_fixed,
            np.hypot(p.sigma_float, p.float_bias_sigma),
            np.hypot(p.sigma_dgps, p.dgps_bias_sigma),
        ],
        np.nan,
    )
    spread = p.reported_accuracy_spread
    h_acc = nominal * np.exp(spread * normals[:, 7])
    head_acc = np.where(has_head, hsig * np.exp(spread * normals[:, 8]), np.nan)
    none = fix == FixType.NONE
    z = np.stack([np.where(none, np.nan, zx), np.where(none, np.nan, zy), zth], axis=-1)
    batch = GnssBatch(z, fix, np.where(none, np.nan, h_acc), head_acc, np.ones(fix.shape, bool))
    return GnssState(fix, bf, bd, h_ok), batch
