"""Actuator lag and dead time from recorded sprocket commands and encoder readings.

Model (both sides, the same parameters): the command ``u(t)`` is held between its time
stamps (zero-order hold); the sprocket speed follows ``u(t - d)`` with a first-order lag,
``tau dw/dt = u(t - d) - w``. Encoder reading ``k`` is the mean speed over
``(t_{k-1}, t_k]`` (``encoder_model="mean"``, a count difference) or the speed at ``t_k``
(``"instant"``). The response is computed exactly on a fine grid (``h`` = 2 ms; the delayed
command is averaged over each grid step, so the residuals are continuous in ``d``) and
(tau, d) are fitted with ``least_squares`` (soft-L1). Standard errors as in
:mod:`orchardnav.calibration.model` (clusters: 5 s blocks). Rate limits and saturation are
not modelled; their samples are down-weighted by the robust loss.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from orchardnav._types import Array
from orchardnav.calibration.model import RESOLUTION, cluster_covariance, robust_weights
from orchardnav.errors import UserError


@dataclass(frozen=True)
class ActuatorFit:
    """Estimated lag ``tau`` [s] and dead time ``latency`` [s], their standard errors and
    correlation, the encoder residual RMS [rad/s] and whether each is observable."""

    tau: float
    latency: float
    std_tau: float
    std_latency: float
    correlation: float
    rms: float
    n_samples: int
    observable_tau: bool
    observable_latency: bool


def response(
    t_cmd: Array,
    cmd: Array,
    t_enc: Array,
    tau: float,
    latency: float,
    w0: float,
    encoder_model: str = "mean",
    h: float = 0.002,
) -> Array:
    """Predicted encoder readings (N,) [rad/s] for one side (see the module docstring)."""
    from scipy.signal import lfilter

    t0 = float(t_cmd[0])
    n = math.ceil((float(t_enc[-1]) - t0) / h) + 2
    grid = t0 + h * np.arange(n)
    # cumulative integral of the zero-order-hold command, extended with its last value
    tc = np.r_[t_cmd, grid[-1] + 1.0]
    area = np.r_[0.0, np.cumsum(cmd * np.diff(tc))]

    def C(t: Array) -> Array:
        before = t < tc[0]
        out = np.interp(t, tc, area)
        return np.where(before, 0.0, out)

    ubar = (C(grid[1:] - latency) - C(grid[:-1] - latency)) / h  # mean input per step
    a = math.exp(-h / tau)
    w_end = lfilter([1.0 - a], [1.0, -a], ubar, zi=[a * w0])[0]
    w = np.r_[w0, w_end]  # speed at the grid points
    if encoder_model == "instant":
        return np.interp(t_enc, grid, w)
    mean_step = ubar + (w[:-1] - ubar) * (tau / h) * (1.0 - a)
    ang = np.r_[0.0, np.cumsum(mean_step * h)]
    t_prev = np.r_[t_enc[0] - (t_enc[1] - t_enc[0]), t_enc[:-1]]
    return (np.interp(t_enc, grid, ang) - np.interp(t_prev, grid, ang)) / (t_enc - t_prev)


def fit_actuator(
    t_cmd: Array,
    cmd_left: Array,
    cmd_right: Array,
    t_enc: Array,
    omega_left: Array,
    omega_right: Array,
    encoder_model: str = "mean",
    tau0: float = 0.1,
    latency0: float = 0.02,
) -> ActuatorFit:
    """Fit (tau, latency) [s] to the encoder readings inside the command span.

    Raises:
        ValueError: fewer than 50 encoder samples inside the command span.
    """
    from scipy.optimize import least_squares

    if encoder_model not in ("mean", "instant"):
        raise UserError(f"encoder_model must be 'mean' or 'instant', not {encoder_model!r}")
    sel = (t_enc > t_cmd[0] + 1.0) & (t_enc <= t_cmd[-1] + 0.5)
    idx = np.flatnonzero(sel)
    if idx.size < 50:
        raise UserError("fewer than 50 encoder samples inside the span of the commands")
    lo = max(int(idx[0]) - 1, 0)
    te = t_enc[lo : int(idx[-1]) + 1]
    meas = [omega_left[lo : int(idx[-1]) + 1], omega_right[lo : int(idx[-1]) + 1]]
    cmds = [cmd_left, cmd_right]
    start = t_cmd[0]
    tc0 = t_cmd[t_cmd >= start]
    first = 1 if lo < int(idx[0]) else 0

    def w_start(side: int) -> float:
        # speed at the first command time: the encoder reading nearest to it
        k = int(np.argmin(np.abs(t_enc - start)))
        return float((omega_left, omega_right)[side][k])

    w0 = (w_start(0), w_start(1))
    scale = max(float(np.median(np.abs(np.diff(meas[0])))), 1e-3)

    def fun(p: Array) -> Array:
        out = []
        for s in (0, 1):
            pred = response(tc0, cmds[s], te, p[0], p[1], w0[s], encoder_model)
            out.append((pred - meas[s])[first:] / scale)
        return np.concatenate(out)

    res = least_squares(
        fun,
        np.array([tau0, latency0]),
        bounds=([1e-3, 0.0], [5.0, 1.0]),
        loss="soft_l1",
        f_scale=3.0,
        x_scale=[0.05, 0.05],
        diff_step=1e-4,
    )
    p = res.x
    r = fun(p)
    J = np.empty((r.size, 2))
    for i, hstep in enumerate((1e-4, 1e-4)):
        e = np.zeros(2)
        e[i] = hstep
        J[:, i] = (fun(p + e) - fun(p - e)) / (2 * hstep)
    w = robust_weights(r, "soft_l1", 3.0)
    tt = np.r_[te[first:], te[first:]]
    clusters = ((tt - tt.min()) // 5.0).astype(np.intp)
    cv = cluster_covariance(J, r, w, clusters, 2)
    sd = np.sqrt(np.diag(cv.cov))
    corr = float(cv.cov[0, 1] / (sd[0] * sd[1])) if np.all(np.isfinite(sd)) else math.nan
    ok = [
        bool(np.isfinite(sd[i]) and sd[i] <= RESOLUTION[k])
        for i, k in enumerate(("actuator_tau", "actuator_latency"))
    ]
    return ActuatorFit(
        tau=float(p[0]),
        latency=float(p[1]),
        std_tau=float(sd[0]),
        std_latency=float(sd[1]),
        correlation=corr,
        rms=float(np.sqrt(np.mean((r * scale) ** 2))),
        n_samples=int(r.size),
        observable_tau=ok[0],
        observable_latency=ok[1],
    )


__all__ = ["ActuatorFit", "fit_actuator", "response"]
