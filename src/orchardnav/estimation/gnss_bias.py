"""GNSS position bias that is not white: a first-order Gauss-Markov state per fix type.

An RTK-float, DGPS or single-point solution carries a slowly varying error (wrong or
unresolved ambiguities, atmosphere); an RTK-fixed one does not. The bias b = (b_x, b_y)
[m] is a state with

    b+ = phi b,  phi = exp(-T / tau[fix]),  Q_b = sigma_b[fix]^2 (1 - phi^2) I,
    z_pos = p + b + v   (float, DGPS, single)      z_pos = p + v   (RTK fixed)

Time constants: docs/world-parameters.md (float 30 s, DGPS 60 s), as the brief of issue 13
asks; the stationary sigmas are a user's figures for a receiver of this class (specification
§3: float 0.1-0.3 m with bias, DGPS ~0.5 m), tunable as ``bias_scale``.

Fix-type changes (the bias belongs to one solution, ``regime``):
- into float / DGPS / single from any other type: a new solution with its own error, so
  the bias restarts at 0 with variance sigma_b^2 and no correlation with the rest;
- into RTK fixed: the measurement no longer contains b, the position is corrected to the
  fix through its own covariance, which the bias has kept honest during float (P_pp grew
  with the bias it could not tell apart from the position); this pulls the estimate back
  at the first fixed epoch (tests/test_gnss_bias.py).

The white part of the measurement: the receiver reports the *total* error; the part the
bias state carries is taken out, sigma_white^2 = max(rep^2 - sigma_b^2, floor^2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from orchardnav._types import Array
from orchardnav.sensors.fix import FixType

N_BIAS = 2


@dataclass(frozen=True)
class BiasModel:
    """Gauss-Markov bias per FixType (tuples indexed NONE, SINGLE, DGPS, FLOAT, FIXED).

    Attributes:
        sigma: stationary std of each bias axis [m] (0 for RTK fixed: no bias).
        tau: correlation time [s].
        white_floor: lower bound of the white measurement std [m].
        scale: multiplier of every sigma (the tunable ``bias_scale``) [-].
    """

    sigma: tuple[float, ...] = (0.0, 1.0, 0.4, 0.15, 0.0)
    tau: tuple[float, ...] = (60.0, 60.0, 60.0, 30.0, 30.0)
    white_floor: tuple[float, ...] = (1.0, 0.5, 0.2, 0.03, 0.01)
    scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("sigma", "tau", "white_floor"):
            if len(getattr(self, name)) != 5:
                raise ValueError(f"BiasModel.{name} needs one entry per FixType (5)")
        if not all(t > 0 for t in self.tau) or not self.scale > 0:
            raise ValueError("BiasModel: tau and scale must be > 0")

    def sigma_of(self, fix: NDArray[np.int64]) -> Array:
        """Stationary bias std [m] for fix types (N,)."""
        return self.scale * np.asarray(self.sigma, float)[np.clip(fix, 0, 4)]

    def tau_of(self, fix: NDArray[np.int64]) -> Array:
        """Correlation time [s] for fix types (N,)."""
        return np.asarray(self.tau, float)[np.clip(fix, 0, 4)]


def biased(fix: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Fix types whose position carries the bias state (single, DGPS, float)."""
    f = np.asarray(fix)
    return (f >= FixType.SINGLE) & (f <= FixType.RTK_FLOAT)


def propagate(model: BiasModel, regime: NDArray[np.int64], T: float) -> tuple[Array, Array]:
    """(phi (N,), q (N,)) of the bias over T [s] in its regime: b+ = phi b, Q_b = q I."""
    phi = np.exp(-T / model.tau_of(regime))
    sig = model.sigma_of(regime)
    return phi, sig**2 * (1.0 - phi * phi)


def restart(
    x: Array, P: Array, sel: NDArray[np.bool_], sigma: Array, i0: int
) -> tuple[Array, Array]:
    """State (N, n) and covariance (N, n, n) with the bias block at columns i0, i0+1
    restarted where ``sel``: mean 0, variance sigma^2 (N,), no cross-covariance."""
    if not np.any(sel):
        return x, P
    x, P = x.copy(), P.copy()
    b = slice(i0, i0 + N_BIAS)
    x[sel, b] = 0.0
    P[sel, b, :] = 0.0
    P[sel, :, b] = 0.0
    P[sel, i0, i0] = sigma[sel] ** 2
    P[sel, i0 + 1, i0 + 1] = sigma[sel] ** 2
    return x, P


def white_sigma(model: BiasModel, fix: NDArray[np.int64], reported: Array) -> Array:
    """White position std [m] per axis: the reported total less the modelled bias,
    sigma^2 = max(rep^2 - sigma_b^2, floor^2) (the floor when nothing is reported)."""
    f = np.clip(fix, 0, 4)
    floor = np.asarray(model.white_floor, float)[f]
    rep = np.where(np.isfinite(reported), reported, 0.0)
    sb = model.sigma_of(f)
    return np.sqrt(np.maximum(rep**2 - sb**2, floor**2))


__all__ = ["N_BIAS", "BiasModel", "biased", "propagate", "restart", "white_sigma"]
