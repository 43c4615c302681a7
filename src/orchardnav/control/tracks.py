"""Steering angle -> yaw rate -> sprocket speeds for a tracked chassis, with limits.

specification §6: omega_cmd = v tan(delta) / L_eq, then
omega_l,r = (v -/+ omega_cmd B / 2) / r, optionally divided by (1 - i_hat) with the
estimated slip ("pose compensation"). All functions are batched over leading axes.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import ConfigDict, Field
from pydantic.dataclasses import dataclass

from orchardnav._types import Array
from orchardnav.vehicle.params import TrackedVehicleParams

Pos = Annotated[float, Field(gt=0)]


@dataclass(config=ConfigDict(extra="forbid", frozen=True))
class CommandLimits:
    """Bounds on the chassis command.

    Attributes:
        max_steer: |delta| bound [rad].
        max_yaw_rate: |omega_cmd| bound [rad/s] (the paper's simulations: 0.2 rad/s).
        max_yaw_accel: bound on the rate of change of omega_cmd [rad/s^2].
        max_slip_comp: largest slip ratio used in the compensation [-].
    """

    max_steer: Annotated[float, Field(gt=0, lt=1.5)] = 1.2
    max_yaw_rate: Pos = 0.8
    max_yaw_accel: Pos = 2.0
    max_slip_comp: Annotated[float, Field(ge=0, lt=0.9)] = 0.4


def yaw_rate_from_steer(delta: Array, v: Array, wheelbase_eq: float) -> Array:
    """omega = v tan(delta) / L_eq [rad/s]."""
    return v * np.tan(delta) / wheelbase_eq


def limit_yaw_rate(omega: Array, omega_prev: Array, dt: float, limits: CommandLimits) -> Array:
    """Saturate |omega| and its rate of change over the control period dt [s]."""
    step = limits.max_yaw_accel * dt
    omega = np.clip(omega, omega_prev - step, omega_prev + step)
    return np.clip(omega, -limits.max_yaw_rate, limits.max_yaw_rate)


def curvature_speed_limit(
    v: Array, path, s: Array, max_yaw_rate: float, margin: float = 0.7, horizon: float = 1.5
) -> Array:
    """Speed [m/s] at most ``v`` such that the tightest curvature within ``horizon`` seconds
    ahead needs no more than ``margin`` x the yaw-rate limit (v |kappa| <= margin w_max),
    leaving the rest for corrections."""
    v = np.asarray(v, dtype=float)
    kmax = np.zeros_like(v)
    for f in (0.0, 0.25, 0.5, 0.75, 1.0):
        kmax = np.maximum(kmax, np.abs(path.curvature_ahead(s, f * horizon * v)))
    with np.errstate(divide="ignore"):
        lim = np.where(kmax > 1e-9, margin * max_yaw_rate / kmax, np.inf)
    return np.minimum(v, lim)


def sprocket_speeds(
    v: Array,
    omega: Array,
    vehicle: TrackedVehicleParams,
    slip: Array | None = None,
    limits: CommandLimits | None = None,
) -> Array:
    """Sprocket commands (..., 2) = [omega_l, omega_r] [rad/s] for speed v and yaw rate omega.

    With ``slip`` (..., >=2) = estimated [i_l, i_r, ...] each track is sped up by
    1 / (1 - i) so that the achieved track speed matches the wanted one.
    """
    r, B = vehicle.sprocket_radius, vehicle.track_gauge
    vl = v - 0.5 * omega * B
    vr = v + 0.5 * omega * B
    out = np.stack([vl / r, vr / r], axis=-1)
    if slip is not None:
        cap = 0.4 if limits is None else limits.max_slip_comp
        i = np.clip(np.nan_to_num(slip[..., :2]), -cap, cap)
        out = out / (1.0 - i)
    m = vehicle.max_sprocket_speed
    return np.clip(out, -m, m)
