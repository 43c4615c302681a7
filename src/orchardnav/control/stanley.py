"""Stanley (the baseline) and the improved Stanley of the paper, batched.

Sign conventions (specification §1): e_y > 0 when the vehicle is left of the path,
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

from typing import Annotated

import numpy as np
from pydantic import ConfigDict, Field
from pydantic.dataclasses import dataclass as pdataclass

from orchardnav._types import Array

#: gains are validated on construction (pydantic): a one-field error, no silent nonsense
GAINS_CONFIG = ConfigDict(extra="forbid")
Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]


@pdataclass(frozen=True, config=GAINS_CONFIG)
class StanleyGains:
    """Original Stanley: lateral gain k [1/s] and soft speed k_soft [m/s]."""

    k: Pos = 1.0
    k_soft: NonNeg = 0.5


@pdataclass(frozen=True, config=GAINS_CONFIG)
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

    k_e: Pos = 1.5
    k_theta: NonNeg = 1.0
    k_soft: NonNeg = 0.5
    k_psi: NonNeg | None = None
    preview_time: NonNeg = 0.4
    dynamic: bool = True
    v_ref: Pos = 1.0
    sigma_ref: Pos = 0.05
    gain_min: Annotated[float, Field(ge=0, le=1)] = 0.3
    c_kappa: NonNeg = 1.0
    feedforward: bool = True


@pdataclass(frozen=True, config=GAINS_CONFIG)
class FrontAxleStanleyGains:
    """Hoffmann et al. (2007) Stanley on a front-axle-equivalent point (the baseline).

    Attributes:
        k: cross-track gain [1/s]. k_soft: softening speed [m/s].
        front_distance: distance of the reference point ahead of the centre [m]; None means
            L_eq (the front axle of the bicycle that omega = v tan(delta) / L_eq describes).
        k_yaw_damping: gain of Hoffmann's yaw-rate damping term [s] (0: off).
    """

    k: Pos = 3.0
    k_soft: NonNeg = 0.3
    front_distance: NonNeg | None = None
    k_yaw_damping: NonNeg = 0.0


@pdataclass(frozen=True, config=GAINS_CONFIG)
class PaperGains:
    """The paper's improved Stanley, eq. (20)-(21), as printed (method ``paper``).

    Attributes:
        k_e: lateral gain of arctan(k_e e_y / v) [1/s] (no softening constant).
        k_theta: heading gain [-].
        k_psi: feed-forward coefficient of arctan(k_psi / g) [m]; None means L_eq.
        k1, k2: gains of eq. (19), delta = k1 e_y + k2 e_theta, ADDED to eq. (20) [rad/m,
            -]. 0 (default): ``paper`` reads eq. (19) as the small-error form of (20)'s
            feedback on the filter-corrected errors (k1 = k_e / v, k2 = k_theta), so it is
            not added a second time (docs/paper.md).
    """

    k_e: Pos = 5.0 / 1.5
    k_theta: NonNeg = 2.5
    k_psi: NonNeg | None = None
    k1: NonNeg = 0.0
    k2: NonNeg = 0.0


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


def front_axle_stanley(
    e_fa: Array,
    e_theta_fa: Array,
    v: Array,
    gains: FrontAxleStanleyGains,
    yaw_rate: Array | None = None,
    yaw_rate_path: Array | None = None,
) -> Array:
    """Hoffmann et al. (2007) steering angle [rad] from the front point's cross-track error
    e_fa [m] and the heading error at its foot point e_theta_fa [rad], signs of specification §1:
    delta = -e_theta_fa - atan(k e_fa / (k_s + v)) - k_d (yaw_rate - yaw_rate_path)."""
    e, th, v = _finite(e_fa), _finite(e_theta_fa), np.abs(_finite(v))
    delta = -th - np.arctan(gains.k * e / (gains.k_soft + v))
    if gains.k_yaw_damping and yaw_rate is not None and yaw_rate_path is not None:
        delta = delta - gains.k_yaw_damping * (_finite(yaw_rate) - _finite(yaw_rate_path))
    return delta


def pose_compensation(e_y_hat: Array, e_theta_hat: Array, k1: float, k2: float) -> Array:
    """The paper's eq. (19), delta = k1 e_y + k2 e_theta on the filter-corrected errors of
    eq. (17)-(18), with the signs of specification §1 (both terms oppose the error):
    delta = -k1 e_y - k2 e_theta."""
    return -k1 * _finite(e_y_hat) - k2 * _finite(e_theta_hat)


def paper_law(
    e_y_hat: Array,
    e_theta_hat: Array,
    v: Array,
    curvature: Array,
    gains: PaperGains,
    wheelbase_eq: float,
) -> Array:
    """The paper's eq. (20)-(21) as printed, on the filter-corrected errors ê_y, ê_theta:

        delta = arctan(k_e e_y / v) + k_theta e_theta + psi,   psi = arctan(k_psi / g),

    mapped to specification §1 (e_y > 0 left of the path, e_theta = theta - theta_path,
    delta > 0 turns left): both feedback terms change sign so that they oppose the error,
    and 1 / g is the signed curvature kappa at the foot point (g the radius of curvature,
    + for a left turn), so delta = -arctan(k_e e_y / v) - k_theta e_theta +
    arctan(k_psi kappa). No softening constant: at v = 0 the lateral term is -pi/2 sgn(e_y)
    (arctan2). Plus eq. (19) with gains k1, k2 (0 by default, see :class:`PaperGains`)."""
    e, th, v = _finite(e_y_hat), _finite(e_theta_hat), np.abs(_finite(v))
    k_psi = wheelbase_eq if gains.k_psi is None else gains.k_psi
    delta = -np.arctan2(gains.k_e * e, v) - gains.k_theta * th
    delta = delta + np.arctan(k_psi * _finite(curvature))
    if gains.k1 or gains.k2:
        delta = delta + pose_compensation(e, th, gains.k1, gains.k2)
    return delta
