"""Stanley (the baseline) and the improved Stanley of the paper, batched.

Sign conventions (SPEC section 1): e_y > 0 when the vehicle is left of the path,
e_theta = wrap(theta - theta_path). Both controllers return a steering angle delta
[rad] (positive turns left); ``control.tracks`` maps it to sprocket speeds.

Original Stanley:  delta = -e_theta - atan(k e_y / (k_s + v)).
Improved Stanley:  delta = -k_theta e_theta - atan(k_e e_y / (k_s + v)) + atan(k_psi kappa_ahead)
with kappa taken ``preview_time * v`` ahead along the path, k_psi = L_eq by default (so the
feed-forward alone yields the yaw rate v kappa the path needs) and, when ``dynamic``,
the gain schedule of docs/control.md:
  k_theta(v) = k_theta0 * min(1, v_ref / |v|)        } constant closed-loop poles of the
  k_e(v) = k_e0 * min(1, (v_ref/|v|)^2 (k_s+|v|)/(k_s+v_ref))  } linearised e_y, e_theta loop
  k_e(sigma) = k_e0 * max(g_min, s0^2 / (s0^2 + sigma_lat^2))   do not chase an uncertain fix
  k_e(kappa) = k_e * 1 / (1 + c_kappa L_eq |kappa|)  softer lateral loop inside tight turns
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class StanleyGains:
    """Original Stanley: lateral gain k [1/s] and soft speed k_soft [m/s]."""

    k: float = 1.0
    k_soft: float = 0.5


@dataclass(frozen=True)
class ImprovedStanleyGains:
    """Improved Stanley gains.

    Attributes:
        k_e: lateral gain [1/s]. k_theta: heading gain [-]. k_soft: soft speed [m/s].
        k_psi: feed-forward coefficient [m]; None means L_eq.
        preview_time: curvature look-ahead time [s] (distance = preview_time * v).
        dynamic: use the gain schedule. v_ref: speed at which k_theta is nominal [m/s].
        sigma_ref: lateral std at which k_e halves [m]. gain_min: floor of that factor.
        c_kappa: lateral-gain softening with curvature [-].
        feedforward: include the curvature feed-forward term.
    """

    k_e: float = 1.5
    k_theta: float = 1.0
    k_soft: float = 0.5
    k_psi: float | None = None
    preview_time: float = 0.4
    dynamic: bool = True
    v_ref: float = 1.0
    sigma_ref: float = 0.05
    gain_min: float = 0.3
    c_kappa: float = 1.0
    feedforward: bool = True


def _finite(a: Array) -> Array:
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, 0.0)


def stanley(e_y: Array, e_theta: Array, v: Array, gains: StanleyGains) -> Array:
    """Original Stanley steering angle [rad]; finite for any finite or NaN input."""
    e_y, e_theta, v = _finite(e_y), _finite(e_theta), np.abs(_finite(v))
    return -e_theta - np.arctan(gains.k * e_y / (gains.k_soft + v))


def improved_stanley(
    e_y: Array,
    e_theta: Array,
    v: Array,
    kappa_ahead: Array,
    gains: ImprovedStanleyGains,
    wheelbase_eq: float,
    sigma_lat: Array | None = None,
) -> Array:
    """Improved Stanley steering angle [rad] (see the module docstring)."""
    e_y, e_theta, v = _finite(e_y), _finite(e_theta), np.abs(_finite(v))
    kappa = _finite(kappa_ahead)
    k_e = np.full(np.shape(e_y), gains.k_e)
    k_th = np.full(np.shape(e_y), gains.k_theta)
    if gains.dynamic:
        # linearised loop: s^2 + (v k_th / L) s + v^2 k_e / (L (k_s + v)) = 0; scaling both
        # gains keeps its poles (bandwidth and damping against the actuator lag) at their
        # v_ref values above v_ref (below it the gains stay nominal: slower, safe)
        vv = np.maximum(v, 1e-3)
        k_th = k_th * np.minimum(1.0, gains.v_ref / vv)
        k_e = k_e * np.minimum(
            1.0, (gains.v_ref / vv) ** 2 * (gains.k_soft + vv) / (gains.k_soft + gains.v_ref)
        )
        if sigma_lat is not None:
            s2 = _finite(sigma_lat) ** 2
            g = gains.sigma_ref**2 / (gains.sigma_ref**2 + s2)
            k_e = k_e * np.maximum(gains.gain_min, g)
        k_e = k_e / (1.0 + gains.c_kappa * wheelbase_eq * np.abs(kappa))
    delta = -k_th * e_theta - np.arctan(k_e * e_y / (gains.k_soft + v))
    if gains.feedforward:
        k_psi = wheelbase_eq if gains.k_psi is None else gains.k_psi
        delta = delta + np.arctan(k_psi * kappa)
    return delta
