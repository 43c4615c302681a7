"""Controllers behind one interface: a yaw-rate command from the estimate and the path.

A controller is a function ``fn(gains, ControlInput) -> omega_cmd (N,) [rad/s]`` (before
the yaw-rate magnitude and rate limits, which the caller applies uniformly). Register
new ones with ``@register("name")``; a ``Method`` names its controller and carries its
gains (a frozen dataclass), so the simulator and the runtime need no change.

A controller with memory between calls (the MPC's solvers and warm starts) registers a
factory too, ``@register("name", memory=factory)``; ``factory(gains, n, control_period,
vehicle, limits)`` builds the memory of n vehicles, which the navigation pipeline owns
(one per pipeline, never shared between pipelines) and passes back as
``ControlInput.memory``. Nothing per vehicle lives in module globals.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from orchardnav._types import Array
from orchardnav.control.offset_free import (
    IntegralMemory,
    OffsetFreeStanleyGains,
    course_error,
    integral_step,
    integral_term,
    new_memory,
)
from orchardnav.control.stanley import (
    FrontAxleStanleyGains,
    ImprovedStanleyGains,
    PaperGains,
    StanleyGains,
    front_axle_stanley,
    paper_law,
    stanley,
)
from orchardnav.control.stanley import improved_stanley as reference_improved_stanley
from orchardnav.control.tracks import CommandLimits, yaw_rate_from_steer
from orchardnav.paths.path import Path, Projection
from orchardnav.vehicle.params import TrackedVehicleParams


class ControlInput(NamedTuple):
    """What a controller may use (N vehicles)."""

    pose: Array  # (N, 3) estimated pose
    proj: Projection  # the estimate projected onto the path
    path: Path
    v: Array  # (N,) speed command [m/s]
    sigma_lat: Array  # (N,) lateral std of the estimate [m]
    omega_prev: Array  # (N,) last yaw-rate command [rad/s]
    dt: float  # time since the last command [s]
    vehicle: TrackedVehicleParams
    limits: CommandLimits
    memory: Any = None  # the controller's own memory (see the module docstring), or None
    slip: Array | None = None  # (N, 3) estimated [i_l, i_r, alpha], for controllers that use it
    #: the improved Stanley law's numeric step: control.stanley.improved_stanley, or the
    #: pipeline backend's compiled twin of it (kernels.backends)
    improved_stanley: Callable[..., Array] = reference_improved_stanley


ControllerFn = Callable[[Any, ControlInput], Array]
MemoryFactory = Callable[[Any, int, float, TrackedVehicleParams, CommandLimits], Any]
CONTROLLERS: dict[str, ControllerFn] = {}
MEMORY: dict[str, MemoryFactory] = {}
#: controllers that read ``ControlInput.slip`` (the pipeline estimates it for them)
USES_SLIP: set[str] = set()


def register(
    name: str, memory: MemoryFactory | None = None, uses_slip: bool = False
) -> Callable[[ControllerFn], ControllerFn]:
    """Decorator: make ``fn`` available as controller ``name`` (with a memory factory;
    ``uses_slip``: it reads the slip estimate ``ControlInput.slip``)."""

    def deco(fn: ControllerFn) -> ControllerFn:
        CONTROLLERS[name] = fn
        if memory is not None:
            MEMORY[name] = memory
        if uses_slip:
            USES_SLIP.add(name)
        return fn

    return deco


def make_memory(
    controller: str,
    gains: Any,
    n: int,
    control_period: float,
    vehicle: TrackedVehicleParams,
    limits: CommandLimits,
) -> Any:
    """A fresh memory for n vehicles of ``controller`` (None for memoryless controllers)."""
    factory = MEMORY.get(controller)
    return None if factory is None else factory(gains, n, control_period, vehicle, limits)


def _steer_to_yaw_rate(delta: Array, inp: ControlInput) -> Array:
    d = np.clip(delta, -inp.limits.max_steer, inp.limits.max_steer)
    return yaw_rate_from_steer(d, inp.v, inp.vehicle.wheelbase_eq)


@register("stanley")
def _stanley(gains: StanleyGains, inp: ControlInput) -> Array:
    return _steer_to_yaw_rate(stanley(inp.proj.e_y, inp.proj.e_theta, inp.v, gains), inp)


@register("improved")
def _improved(gains: ImprovedStanleyGains, inp: ControlInput) -> Array:
    ka = inp.path.curvature_ahead(inp.proj.s, gains.preview_time * np.abs(inp.v))
    delta = inp.improved_stanley(
        inp.proj.e_y, inp.proj.e_theta, inp.v, ka, gains, inp.vehicle.wheelbase_eq, inp.sigma_lat
    )
    return _steer_to_yaw_rate(delta, inp)


def _offset_free_memory(
    gains: OffsetFreeStanleyGains, n: int, control_period: float,
    vehicle: TrackedVehicleParams, limits: CommandLimits,
) -> IntegralMemory:  # fmt: skip
    return new_memory(n)


@register("improved-offset-free", memory=_offset_free_memory, uses_slip=True)
def _improved_offset_free(gains: OffsetFreeStanleyGains, inp: ControlInput) -> Array:
    """Improved Stanley on the course error e_theta + alpha_hat, plus integral action with
    anti-windup (control/offset_free.py)."""
    ka = inp.path.curvature_ahead(inp.proj.s, gains.preview_time * np.abs(inp.v))
    alpha = None if inp.slip is None else inp.slip[:, 2]
    e_c = course_error(inp.proj.e_theta, alpha, gains)
    delta = inp.improved_stanley(
        inp.proj.e_y, e_c, inp.v, ka, gains, inp.vehicle.wheelbase_eq, inp.sigma_lat
    )
    mem = inp.memory
    if mem is not None:
        mem.integral = integral_step(
            mem.integral, inp.proj.e_y, inp.v, ka, inp.omega_prev, inp.limits.max_yaw_rate,
            inp.dt, gains,
        )  # fmt: skip
        delta = delta + integral_term(mem.integral, gains)
    return _steer_to_yaw_rate(delta, inp)


@register("stanley-front")
def _stanley_front(gains: FrontAxleStanleyGains, inp: ControlInput) -> Array:
    """Hoffmann et al. (2007): the cross-track error of the point ``front_distance`` (L_eq)
    ahead of the centre, projected onto the path near s + d; the heading error at that
    foot point; the yaw-rate damping term with the last yaw-rate command as the measured
    yaw rate (the estimate carries no yaw rate) and v kappa at the foot point as the path's."""
    d = inp.vehicle.wheelbase_eq if gains.front_distance is None else gains.front_distance
    x, y, th = inp.pose[:, 0], inp.pose[:, 1], inp.pose[:, 2]
    guess = np.asarray(inp.proj.s, dtype=float) + d
    pf = inp.path.project(
        x + d * np.cos(th), y + d * np.sin(th), th, s_guess=guess, window_back=1.0,
        window_ahead=2.0,
    )  # fmt: skip
    delta = front_axle_stanley(
        pf.e_y, pf.e_theta, inp.v, gains, inp.omega_prev, inp.v * pf.curvature
    )
    return _steer_to_yaw_rate(delta, inp)


@register("paper")
def _paper(gains: PaperGains, inp: ControlInput) -> Array:
    """The paper's eq. (20)-(21) at the foot point of the estimate (no preview)."""
    delta = paper_law(
        inp.proj.e_y, inp.proj.e_theta, inp.v, inp.proj.curvature, gains,
        inp.vehicle.wheelbase_eq,
    )  # fmt: skip
    return _steer_to_yaw_rate(delta, inp)


def yaw_rate_command(controller: str, gains: Any, inp: ControlInput) -> Array:
    """The named controller's yaw-rate command; never NaN."""
    w = CONTROLLERS[controller](gains, inp)
    return np.where(np.isfinite(w), w, 0.0)
