"""Slip as a state: the tracked-vehicle kinematics with eta = (i_l, i_r, alpha) estimated.

Augmented state s = [x, y, theta, i_l, i_r, alpha] (ENU m, m, rad; slip ratios [-]; slip
angle [rad]). The pose follows specification §2 with the *state's* slip; the slip is a
first-order Gauss-Markov process about a prior mean (what a user knows: firm-ground slip
about 0.03, no side slip):

    eta+ = eta_bar + phi (eta - eta_bar),   phi = exp(-T / tau),
    Q_eta = sigma_eta^2 (1 - phi^2)         (stationary std sigma_eta)

Pure functions on arrays with a leading batch axis: ``s`` (N, 6), ``u`` (N, 2).
The Jacobians are analytic (tests/test_slip_state.py checks them against central
differences). docs/estimation.md, "Slip and GNSS bias as states".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orchardnav._types import Array
from orchardnav.geometry.angles import wrap_angle

N_POSE = 3
N_SLIP = 3
N_STATE = N_POSE + N_SLIP
I_L, I_R, ALPHA = 3, 4, 5


@dataclass(frozen=True)
class SlipProcess:
    """Gauss-Markov prior of the slip eta = (i_l, i_r, alpha).

    Attributes:
        mean_slip: prior mean of i_l and i_r [-] (firm ground, the middle of 0.02-0.05).
        sigma_slip: stationary std of each slip ratio [-] (firm ground 0.02-0.05 within
            one sigma, wet/loose 0.10-0.20 within three; the skid of a turn).
        sigma_alpha: stationary std of the slip angle [rad] (0.015 rad ~ 0.9 deg: a cross
            slope on firm ground; soft ground on a steep slope is a few sigma).
        tau: correlation time of the slip [s] (a soil patch at 1 m/s lasts 10-30 m).
        limit_slip: slip ratios are kept inside +-limit_slip after each update [-].
        limit_alpha: the slip angle is kept inside +-limit_alpha [rad].
    """

    mean_slip: float = 0.03
    sigma_slip: float = 0.05
    sigma_alpha: float = 0.015
    tau: float = 20.0
    limit_slip: float = 0.9
    limit_alpha: float = 0.5

    def __post_init__(self) -> None:
        for name in ("sigma_slip", "sigma_alpha", "tau", "limit_slip", "limit_alpha"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"SlipProcess.{name} must be > 0")

    @property
    def mean(self) -> Array:
        """Prior mean (3,) of (i_l, i_r, alpha)."""
        return np.array([self.mean_slip, self.mean_slip, 0.0])

    @property
    def sigma(self) -> Array:
        """Stationary std (3,) of (i_l, i_r, alpha)."""
        return np.array([self.sigma_slip, self.sigma_slip, self.sigma_alpha])


def step(s: Array, u: Array, T: float, r: float, B: float, proc: SlipProcess) -> Array:
    """One Euler step of length T [s] of the augmented state (N, 6); theta wrapped."""
    return step_with_jacobians(s, u, T, r, B, proc)[0]


def step_with_jacobians(
    s: Array, u: Array, T: float, r: float, B: float, proc: SlipProcess
) -> tuple[Array, Array, Array]:
    """Next state (N, 6), F = df/ds (N, 6, 6) and G = df/du (N, 6, 2).

    With k_j = r (1 - i_j), v = (k_l w_l + k_r w_r) / 2, omega = (k_r w_r - k_l w_l) / B,
    c = (cos th - sin th tan a, sin th + cos th tan a):
      d(x, y)+/d th = T v (-c_y, c_x);  d(x, y)+/d i_j = -T r w_j / 2 * c;
      d(x, y)+/d a  = T v sec^2 a (-sin th, cos th);
      d th+/d i_l = T r w_l / B;  d th+/d i_r = -T r w_r / B;  d eta+/d eta = phi I.
    """
    th, il, ir, a = s[:, 2], s[:, I_L], s[:, I_R], s[:, ALPHA]
    wl, wr = u[:, 0], u[:, 1]
    kl, kr = r * (1.0 - il), r * (1.0 - ir)
    v = 0.5 * (kl * wl + kr * wr)
    w = (kr * wr - kl * wl) / B
    ta = np.tan(a)
    ct, st = np.cos(th), np.sin(th)
    cx, cy = ct - st * ta, st + ct * ta
    phi = np.exp(-T / proc.tau)
    mean = proc.mean
    n = s.shape[0]
    out = np.empty((n, N_STATE))
    out[:, 0] = s[:, 0] + T * v * cx
    out[:, 1] = s[:, 1] + T * v * cy
    out[:, 2] = wrap_angle(th + T * w)
    out[:, 3:] = mean + phi * (s[:, 3:] - mean)
    F = np.zeros((n, N_STATE, N_STATE))
    F[:, [0, 1, 2], [0, 1, 2]] = 1.0
    F[:, 0, 2] = -T * v * cy
    F[:, 1, 2] = T * v * cx
    F[:, 0, I_L] = -0.5 * T * r * wl * cx
    F[:, 0, I_R] = -0.5 * T * r * wr * cx
    F[:, 1, I_L] = -0.5 * T * r * wl * cy
    F[:, 1, I_R] = -0.5 * T * r * wr * cy
    sec2 = 1.0 + ta * ta
    F[:, 0, ALPHA] = -T * v * sec2 * st
    F[:, 1, ALPHA] = T * v * sec2 * ct
    F[:, 2, I_L] = T * r * wl / B
    F[:, 2, I_R] = -T * r * wr / B
    F[:, [3, 4, 5], [3, 4, 5]] = phi
    G = np.zeros((n, N_STATE, 2))
    G[:, 0, 0] = 0.5 * T * kl * cx
    G[:, 0, 1] = 0.5 * T * kr * cx
    G[:, 1, 0] = 0.5 * T * kl * cy
    G[:, 1, 1] = 0.5 * T * kr * cy
    G[:, 2, 0] = -T * kl / B
    G[:, 2, 1] = T * kr / B
    return out, F, G


def slip_process_noise(T: float, proc: SlipProcess) -> Array:
    """Discrete process noise (3, 3) of the slip over T [s]: sigma^2 (1 - phi^2) on the
    diagonal, so the stationary std stays sigma whatever the step."""
    phi = np.exp(-T / proc.tau)
    return np.diag(proc.sigma**2 * (1.0 - phi * phi))


def clamp_slip(s: Array, proc: SlipProcess) -> Array:
    """The state with the slip kept inside its physical limits (a projection after an
    update; 1 - i must stay positive for the kinematics and the slip compensation)."""
    out = s.copy()
    out[:, I_L : I_R + 1] = np.clip(out[:, I_L : I_R + 1], -proc.limit_slip, proc.limit_slip)
    out[:, ALPHA] = np.clip(out[:, ALPHA], -proc.limit_alpha, proc.limit_alpha)
    return out


__all__ = [
    "ALPHA",
    "I_L",
    "I_R",
    "N_POSE",
    "N_SLIP",
    "N_STATE",
    "SlipProcess",
    "clamp_slip",
    "slip_process_noise",
    "step",
    "step_with_jacobians",
]
