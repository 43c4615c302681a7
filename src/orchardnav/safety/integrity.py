"""Localization integrity monitor (pure, batched), used by the simulator and the runtime.

From the estimate's lateral standard deviation, the time since the last GNSS position the
estimator accepted, and the estimated tracking errors, each vehicle gets a status:

- ``go``   (0): full speed;
- ``slow`` (1): speed scaled by ``slow_speed_factor``;
- ``stop`` (2): zero sprocket speed.

Escalation is immediate; de-escalation needs the quantity to fall below
``resume_factor`` x its threshold (hysteresis), so the status does not chatter. A vehicle
10 m off the path or facing the wrong way stops with a reason instead of driving on.
"""

from __future__ import annotations

from typing import Annotated, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field
from pydantic.dataclasses import dataclass

from orchardnav._types import Array

Pos = Annotated[float, Field(gt=0)]

GO, SLOW, STOP = 0, 1, 2
STATUS_NAMES = ("go", "slow", "stop")
#: reason bits of a stop or slow-down
REASON_SIGMA, REASON_FIX_AGE, REASON_OFF_PATH, REASON_HEADING = 1, 2, 4, 8
#: the estimate left the geofence (set by the navigation pipeline, latched: a hard limit)
REASON_GEOFENCE = 16
REASON_NAMES = {
    REASON_SIGMA: "uncertainty",
    REASON_FIX_AGE: "fix age",
    REASON_OFF_PATH: "off path",
    REASON_HEADING: "wrong heading",
    REASON_GEOFENCE: "geofence",
}


@dataclass(config=ConfigDict(extra="forbid", frozen=True))
class IntegrityParams:
    """Thresholds of the monitor (scenario section ``[integrity]``).

    Attributes:
        enabled: run the monitor (False: always ``go``).
        slow_sigma3 / stop_sigma3: 3-sigma lateral uncertainty [m] that slows / stops.
        slow_fix_age / stop_fix_age: time since the last accepted GNSS position [s].
        stop_lateral: estimated |e_y| [m] beyond which the vehicle stops (off the path).
        stop_heading: estimated |e_theta| [rad] beyond which it stops (wrong way).
        resume_factor: hysteresis, resume when below this fraction of a threshold.
        slow_speed_factor: speed scale while ``slow``.
    """

    enabled: bool = True
    slow_sigma3: Pos = 0.15
    stop_sigma3: Pos = 0.25
    slow_fix_age: Pos = 3.0
    stop_fix_age: Pos = 15.0
    stop_lateral: Pos = 1.0
    stop_heading: Pos = 1.2
    resume_factor: Annotated[float, Field(gt=0, le=1)] = 0.7
    slow_speed_factor: Annotated[float, Field(gt=0, le=1)] = 0.5


class IntegrityState(NamedTuple):
    status: NDArray[np.int64]  # (N,)
    reason: NDArray[np.int64]  # (N,) bit set
    t_last_fix: Array  # (N,) [s]


def init_integrity(n: int, t0: float = 0.0) -> IntegrityState:
    return IntegrityState(np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.full(n, t0))


def _level(x: Array, slow: float | None, stop: float, prev: Array, k: float) -> Array:
    """Level (GO/SLOW/STOP) of one quantity, with hysteresis against the previous status."""
    lvl = np.zeros(x.shape, dtype=np.int64)
    if slow is not None:
        lvl = np.where(x > slow, SLOW, lvl)
        lvl = np.where((prev >= SLOW) & (x > k * slow), np.maximum(lvl, SLOW), lvl)
    lvl = np.where(x > stop, STOP, lvl)
    lvl = np.where((prev == STOP) & (x > k * stop), STOP, lvl)
    return lvl


def integrity_step(
    state: IntegrityState,
    t: float,
    sigma_lat: Array,
    fix_used: NDArray[np.bool_],
    e_y: Array,
    e_theta: Array,
    p: IntegrityParams,
) -> IntegrityState:
    """Update the status of N vehicles at time t [s]."""
    n = sigma_lat.shape[0]
    t_fix = np.where(fix_used, t, state.t_last_fix)
    if not p.enabled:
        return IntegrityState(np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), t_fix)
    prev = state.status
    k = p.resume_factor
    sig3 = 3.0 * np.where(np.isfinite(sigma_lat), sigma_lat, np.inf)
    age = t - t_fix
    ey = np.abs(np.where(np.isfinite(e_y), e_y, np.inf))
    eth = np.abs(np.where(np.isfinite(e_theta), e_theta, np.pi))
    levels = [
        (_level(sig3, p.slow_sigma3, p.stop_sigma3, prev, k), REASON_SIGMA),
        (_level(age, p.slow_fix_age, p.stop_fix_age, prev, k), REASON_FIX_AGE),
        (_level(ey, None, p.stop_lateral, prev, k), REASON_OFF_PATH),
        (_level(eth, None, p.stop_heading, prev, k), REASON_HEADING),
    ]
    status = np.max(np.stack([lv for lv, _ in levels]), axis=0)
    reason = np.zeros(n, dtype=np.int64)
    for lv, bit in levels:
        reason |= np.where((lv == status) & (status > GO), bit, 0)
    return IntegrityState(status, reason, t_fix)


def sigma_speed_factor(
    status: NDArray[np.int64], reason: NDArray[np.int64], sigma_lat: Array, p: IntegrityParams
) -> Array:
    """Speed scale with a continuous slow-down on the lateral uncertainty (``proposed+slip``
    with ``gains.sigma_speed``): where the only reason of a SLOW is the 3-sigma, the scale
    falls linearly from 1 at 3 sigma = slow_sigma3 to slow_speed_factor at stop_sigma3
    instead of stepping; STOP stays 0 and every other SLOW keeps slow_speed_factor."""
    sig3 = 3.0 * np.where(np.isfinite(sigma_lat), sigma_lat, np.inf)
    span = max(p.stop_sigma3 - p.slow_sigma3, 1e-9)
    x = np.clip((sig3 - p.slow_sigma3) / span, 0.0, 1.0)
    cont = 1.0 - (1.0 - p.slow_speed_factor) * x
    only_sigma = (status == SLOW) & (reason == REASON_SIGMA)
    return np.where(only_sigma, cont, speed_factor(status, p))


def speed_factor(status: NDArray[np.int64], p: IntegrityParams) -> Array:
    """Speed scale per vehicle: 1 (go), slow_speed_factor (slow), 0 (stop)."""
    return np.select([status == GO, status == SLOW], [1.0, p.slow_speed_factor], 0.0)
