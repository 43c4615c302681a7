"""Offset-free improved Stanley: slip-angle feed-forward and integral action with anti-windup.

Under a constant side slip alpha the vehicle's course is theta + alpha (specification §2:
the velocity points along theta + alpha). The improved Stanley law
delta = -k_theta e_theta - atan(k_e e_y / (k_s + v)) + ff settles on a straight where
delta = 0 and the course is along the path, e_theta = -alpha, so

    e_y,ss = k_theta alpha (k_s + v) / k_e          (small angles).

Two remedies, both here (docs/control.md, "Offset-free control"):

1. **Slip-angle feed-forward:** steer the estimated *course* error e_theta + alpha_hat
   instead of the heading error; with alpha_hat = alpha the equilibrium is e_y = 0.
2. **Integral action:** delta_I = -k_i int e_y dt, for what the estimate misses (a bias in
   alpha_hat, a yaw disturbance). Anti-windup: the integral is clamped so that
   |delta_I| <= i_max and only integrates while |e_y| < int_band, |kappa ahead| <
   int_kappa (not through a headland turn's transient), v > 0.1 m/s and the previous yaw-rate
   command is not saturated in the direction the integral pushes (conditional integration).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as pdataclass

from orchardnav._types import Array
from orchardnav.control.stanley import GAINS_CONFIG, ImprovedStanleyGains, NonNeg, Pos

MIN_SPEED = 0.1  # [m/s] no integration below this speed
SIGMA3_CAP = 0.45  # [m] largest method-level 3-sigma threshold (row clearance 0.5 m less 0.05)


@pdataclass(frozen=True, config=GAINS_CONFIG)
class OffsetFreeStanleyGains(ImprovedStanleyGains):
    """Improved Stanley gains plus the offset-free terms.

    Attributes:
        slip_feedforward: steer the course error e_theta + alpha_hat (needs a slip estimate).
        alpha_max: |alpha_hat| used by the feed-forward at most [rad].
        k_i: integral gain [rad/(m s)] (0: no integral action).
        i_max: bound of the integral term |delta_I| [rad].
        int_band: integrate only while |e_y| is below this [m].
        int_kappa: integrate only while |kappa ahead| is below this [1/m].
        traction: traction control in the pipeline (control/traction.py; off by default,
            ``proposed+slip`` turns it on).
        slip_on, slip_full: estimated track slip [-] where the slow-down starts / reaches
            ``traction_min_factor``.
        traction_min_factor: speed and yaw-rate-limit factor at large slip [-].
        yaw_min_factor: the yaw-rate limit is scaled by max(f, yaw_min_factor) [-] (the
            heading loop keeps this much authority at a crawl).
        max_accel: speed ramp (increase limit) of the speed command [m/s^2].
        slip_comp_max: cap of the slip used by the slip compensation [-].
        yaw_tau: low-pass time constant of the estimated yaw rate (apparent slip) [s].
        sigma_speed: a SLOW on the 3-sigma alone scales the speed continuously
            (safety.integrity.sigma_speed_factor) instead of halving it.
        stop_sigma3, slow_sigma3: the integrity monitor's 3-sigma lateral thresholds for
            this method [m] (None: the scenario's); at most ``SIGMA3_CAP`` (the row
            clearance less a margin: docs/faults.md, "Method-level integrity thresholds").
    """

    slip_feedforward: bool = True
    alpha_max: Annotated[float, Field(ge=0, le=1.0)] = 0.3
    k_i: NonNeg = 0.3
    i_max: Pos = 0.1
    int_band: Pos = 0.2
    int_kappa: Pos = 0.05
    traction: bool = False
    slip_on: Annotated[float, Field(ge=0, le=0.9)] = 0.15
    slip_full: Annotated[float, Field(gt=0, le=0.95)] = 0.3
    traction_min_factor: Annotated[float, Field(gt=0, le=1)] = 0.1
    yaw_min_factor: Annotated[float, Field(gt=0, le=1)] = 0.5
    max_accel: Pos = 0.2
    slip_comp_max: Annotated[float, Field(ge=0, le=0.9)] = 0.25
    yaw_tau: Pos = 0.5
    sigma_speed: bool = False
    stop_sigma3: Annotated[float, Field(gt=0, le=0.45)] | None = None
    slow_sigma3: Annotated[float, Field(gt=0, le=0.45)] | None = None

    def __post_init__(self) -> None:
        if not self.slip_full > self.slip_on:
            raise ValueError("slip_full must be > slip_on")


@dataclass
class IntegralMemory:
    """Per-vehicle integral of e_y [m s] (owned by the navigation pipeline)."""

    integral: Array


def new_memory(n: int) -> IntegralMemory:
    """A zero integrator for n vehicles."""
    return IntegralMemory(np.zeros(int(n)))


def course_error(e_theta: Array, alpha_hat: Array | None, gains: OffsetFreeStanleyGains) -> Array:
    """The error the heading term steers [rad]: e_theta + alpha_hat (clipped) with the
    feed-forward, else e_theta."""
    e = np.where(np.isfinite(e_theta), e_theta, 0.0)
    if not gains.slip_feedforward or alpha_hat is None:
        return e
    a = np.clip(np.where(np.isfinite(alpha_hat), alpha_hat, 0.0), -gains.alpha_max, gains.alpha_max)
    return e + a


def integral_step(
    integral: Array,
    e_y: Array,
    v: Array,
    kappa_ahead: Array,
    omega_prev: Array,
    max_yaw_rate: float,
    dt: float,
    gains: OffsetFreeStanleyGains,
) -> Array:
    """The integral of e_y [m s] after dt [s], with the conditional integration and the
    clamp of the module docstring (pure)."""
    if gains.k_i <= 0.0:
        return integral
    e = np.where(np.isfinite(e_y), e_y, 0.0)
    push = -np.sign(e)  # the integral's term -k_i I grows against e_y: turns towards -e
    sat = (np.abs(omega_prev) >= 0.999 * max_yaw_rate) & (np.sign(omega_prev) == push)
    on = (
        (np.abs(e) < gains.int_band)
        & (np.abs(np.nan_to_num(kappa_ahead)) < gains.int_kappa)
        & (np.abs(np.nan_to_num(v)) > MIN_SPEED)
        & ~sat
    )
    lim = gains.i_max / gains.k_i
    return np.clip(np.where(on, integral + e * dt, integral), -lim, lim)


def integral_term(integral: Array, gains: OffsetFreeStanleyGains) -> Array:
    """delta_I = -k_i I [rad], |delta_I| <= i_max."""
    return np.clip(-gains.k_i * integral, -gains.i_max, gains.i_max)


def steady_offset(alpha: float, v: float, gains: ImprovedStanleyGains) -> float:
    """The improved Stanley's steady lateral offset [m] on a straight under a constant
    slip angle alpha [rad] at speed v [m/s] (module docstring), small angles, nominal
    gains: k_theta alpha (k_s + v) / k_e."""
    return gains.k_theta * alpha * (gains.k_soft + v) / gains.k_e


__all__ = [
    "IntegralMemory",
    "OffsetFreeStanleyGains",
    "course_error",
    "integral_step",
    "integral_term",
    "new_memory",
    "steady_offset",
]
