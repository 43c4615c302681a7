"""Controllers behind one interface: a yaw-rate command from the estimate and the path.

A controller is a function ``fn(gains, ControlInput) -> omega_cmd (N,) [rad/s]`` (before
the yaw-rate magnitude and rate limits, which the caller applies uniformly). Register
new ones with ``@register("name")``; a ``Method`` names its controller and carries its
gains (a frozen dataclass), so the simulator and the runtime need no change.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from orchardnav.control.stanley import (
    ImprovedStanleyGains,
    StanleyGains,
    improved_stanley,
    stanley,
)
from orchardnav.control.tracks import CommandLimits, yaw_rate_from_steer
from orchardnav.paths.path import Path, Projection
from orchardnav.vehicle.params import TrackedVehicleParams

Array = NDArray[np.float64]


class ControlInput(NamedTuple):
    """What a controller may use (N vehicles)."""

    pose: Array  # (N, 3) estimated pose
    proj: Projection  # the estimate projected onto the path
    path: Path
    v: Array  # (N,) speed command [m/s]
    sigma_lat: Array  # (N,) lateral std of the estimate [m]
    omega_prev: Array  # (N,) last yaw-rate command [rad/s]
    dt: float  # control period [s]
    vehicle: TrackedVehicleParams
    limits: CommandLimits


ControllerFn = Callable[[Any, ControlInput], Array]
CONTROLLERS: dict[str, ControllerFn] = {}


def register(name: str) -> Callable[[ControllerFn], ControllerFn]:
    """Decorator: make ``fn`` available as controller ``name``."""

    def deco(fn: ControllerFn) -> ControllerFn:
        CONTROLLERS[name] = fn
        return fn

    return deco


def _steer_to_yaw_rate(delta: Array, inp: ControlInput) -> Array:
    d = np.clip(delta, -inp.limits.max_steer, inp.limits.max_steer)
    return yaw_rate_from_steer(d, inp.v, inp.vehicle.wheelbase_eq)


@register("stanley")
def _stanley(gains: StanleyGains, inp: ControlInput) -> Array:
    return _steer_to_yaw_rate(stanley(inp.proj.e_y, inp.proj.e_theta, inp.v, gains), inp)


@register("improved")
def _improved(gains: ImprovedStanleyGains, inp: ControlInput) -> Array:
    ka = inp.path.curvature_ahead(inp.proj.s, gains.preview_time * np.abs(inp.v))
    delta = improved_stanley(
        inp.proj.e_y, inp.proj.e_theta, inp.v, ka, gains, inp.vehicle.wheelbase_eq, inp.sigma_lat
    )
    return _steer_to_yaw_rate(delta, inp)


def yaw_rate_command(controller: str, gains: Any, inp: ControlInput) -> Array:
    """The named controller's yaw-rate command; never NaN."""
    w = CONTROLLERS[controller](gains, inp)
    return np.where(np.isfinite(w), w, 0.0)
