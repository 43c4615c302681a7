"""Batch kinematic calibration: pure functions on arrays (specification §2 kinematics).

Model (``docs/calibration.md``). Encoder reading ``k`` at ``t_k`` is the mean sprocket speed
over ``(t_{k-1}, t_k]`` (what a count difference gives). With the effective rolling radii
``rho_l = r_l (1 - i_l)``, ``rho_r`` [m] and the effective gauge ``B`` [m], interval ``k``
moves the reference point (track centre) by

    ds_k = (rho_l w_l,k + rho_r w_r,k) dt_k / 2      dth_k = (rho_r w_r,k - rho_l w_l,k) dt_k / B

along the mid-interval heading. The drive is cut into windows of ``window`` seconds
(multiple shooting); each window ``w`` has its own free initial pose (x0, y0, th0), so an
encoder integration never runs longer than one window and its drift stays small. Inside a
window the antenna and the receiver heading are predicted as

    antenna(t) = ref(t - dt_g) + R(th(t - dt_g)) [l_f, l_l]
    heading_raw(t) = th(t - dt_g) - psi          (specification §1: th = raw + offset psi)

with the GNSS latency ``dt_g`` [s]. Residuals are whitened by the fix's own sigma and fitted
with ``scipy.optimize.least_squares`` (soft-L1 loss). Standard errors come from the Jacobian
at the solution: the Gauss-Newton covariance scaled by the residual variance, and a
cluster-robust (sandwich) covariance with the windows as clusters (it absorbs the
within-window correlation that slip variation causes); each parameter gets the larger of the
two. A parameter the drive does not excite is reported as unobservable: either its column is
(numerically) a combination of the others (eigen-analysis of the normalised information
matrix of the global parameters after eliminating the window poses), or its standard error
exceeds :data:`RESOLUTION`. Unobservable parameters are then held at their prior value and
the fit is repeated for the rest.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orchardnav._types import Array
from orchardnav.errors import UserError

#: Global parameters of the kinematic fit, in this order (units: m, m, m, m, m, rad, s).
PARAMETERS: tuple[str, ...] = (
    "radius_left",
    "radius_right",
    "gauge",
    "lever_forward",
    "lever_left",
    "heading_offset",
    "gnss_latency",
)
UNITS: dict[str, str] = {
    "radius_left": "m",
    "radius_right": "m",
    "gauge": "m",
    "lever_forward": "m",
    "lever_left": "m",
    "heading_offset": "rad",
    "gnss_latency": "s",
    "actuator_tau": "s",
    "actuator_latency": "s",
}
#: A parameter is observable when its standard error is at most this (absolute, or relative
#: to the value for the keys ending in "_rel"). Chosen as a fifth to a half of what matters
#: for path tracking: 1 cm of lateral error at 10 m from 0.1 % radius, etc.
RESOLUTION: dict[str, float] = {
    "radius_rel": 0.005,
    "gauge_rel": 0.01,
    "lever_forward": 0.02,
    "lever_left": 0.02,
    "heading_offset": math.radians(0.2),
    "gnss_latency": 0.02,
    "actuator_tau": 0.02,
    "actuator_latency": 0.02,
}
_COND_TOL = 1e-10  # eigenvalue of the normalised information below this: a null direction


@dataclass(frozen=True, eq=False)
class DriveData:
    """One calibration drive, on one clock (float seconds), ENU metres, radians.

    Attributes:
        t_enc, omega_left, omega_right: encoder samples (N,) [s, rad/s]; reading k is the mean
            speed over (t_{k-1}, t_k].
        t_pos, x, y, sigma_pos: antenna positions (M,) [s, m, m] and per-axis 1-sigma [m].
        t_head, heading, sigma_head: raw receiver heading (H,) [s, rad ENU yaw, rad].
        t_cmd, cmd_left, cmd_right: sprocket commands (K,) [s, rad/s], or None.
        source: where the drive came from (for messages and the vehicle file).
    """

    t_enc: Array
    omega_left: Array
    omega_right: Array
    t_pos: Array
    x: Array
    y: Array
    sigma_pos: Array
    t_head: Array
    heading: Array
    sigma_head: Array
    t_cmd: Array | None = None
    cmd_left: Array | None = None
    cmd_right: Array | None = None
    source: str = ""

    @property
    def has_commands(self) -> bool:
        """True when sprocket commands were recorded."""
        return self.t_cmd is not None and self.t_cmd.size > 0


@dataclass(frozen=True)
class FitOptions:
    """Options of the kinematic fit.

    Attributes:
        window: multiple-shooting window length [s].
        gap_max: an encoder gap longer than this [s] breaks a window.
        min_fixes: a window with fewer position fixes is dropped.
        loss, f_scale: robust loss of ``least_squares`` and its scale (whitened units).
        fit_gnss_latency: also estimate the GNSS latency (else held at the prior).
        hac_lags: windows either side whose errors may be correlated (Newey-West
            bandwidth of the sandwich covariance; 4 windows of 5 s = 20 s of slip memory).
    """

    window: float = 5.0
    gap_max: float = 0.5
    min_fixes: int = 20
    loss: str = "soft_l1"
    f_scale: float = 3.0
    fit_gnss_latency: bool = False
    hac_lags: int = 4


def default_prior(radius: float = 0.15, gauge: float = 0.90, nominal_slip: float = 0.03) -> Array:
    """Prior/initial values of :data:`PARAMETERS` (effective radii r (1 - slip), gauge, zeros)."""
    rho = radius * (1.0 - nominal_slip)
    return np.array([rho, rho, gauge, 0.0, 0.0, 0.0, 0.0])


# ---------------------------------------------------------------------------- dead reckoning
def dead_reckon(
    dt: Array, omega_left: Array, omega_right: Array, rho_l: float, rho_r: float, gauge: float
) -> tuple[Array, Array, Array, Array]:
    """Cumulative heading and position on the encoder grid from a zero pose.

    ``dt`` (N,) interval lengths [s] (dt[0] unused, the grid starts at sample 0), speeds
    (N,) [rad/s]. Returns (theta (N,), x (N,), y (N,), dtheta (N,)) [rad, m, m, rad]; each
    interval moves along its mid-interval heading (exact for constant-curvature arcs to
    second order).
    """
    sl = rho_l * omega_left * dt
    sr = rho_r * omega_right * dt
    sl[0] = sr[0] = 0.0
    dth = (sr - sl) / gauge
    ds = 0.5 * (sl + sr)
    th = np.cumsum(dth)
    mid = th - 0.5 * dth
    x = np.cumsum(ds * np.cos(mid))
    y = np.cumsum(ds * np.sin(mid))
    return th, x, y, dth


@dataclass(frozen=True, eq=False)
class Problem:
    """A drive cut into windows, ready for :func:`residuals` (built by :func:`make_problem`)."""

    data: DriveData
    dt: Array  # (N,) encoder interval lengths, dt[0] = 0
    win_start: NDArray[np.intp]  # (W,) encoder index of each window's start
    win_end: NDArray[np.intp]  # (W,) encoder index of each window's end (inclusive)
    pos_idx: NDArray[np.intp]  # indices into data.t_pos of the fixes used
    pos_win: NDArray[np.intp]
    head_idx: NDArray[np.intp]
    head_win: NDArray[np.intp]

    @property
    def n_windows(self) -> int:
        """Number of windows (each with three pose parameters)."""
        return int(self.win_start.size)

    @property
    def n_residuals(self) -> int:
        """Residual count: two per fix, one per heading."""
        return 2 * int(self.pos_idx.size) + int(self.head_idx.size)

    def clusters(self) -> NDArray[np.intp]:
        """Window id of every residual (the clusters of the sandwich covariance)."""
        return np.concatenate([self.pos_win, self.pos_win, self.head_win])


def make_problem(data: DriveData, options: FitOptions) -> Problem:
    """Cut the drive into windows of ``options.window`` seconds between encoder gaps."""
    t = data.t_enc
    dt = np.r_[0.0, np.diff(t)]
    starts, ends = [], []
    breaks = np.flatnonzero(dt > options.gap_max)
    bounds = [0, *breaks.tolist(), t.size]
    for a0, b0 in itertools.pairwise(bounds):
        a = a0
        while a < b0 - 1:
            b = int(np.searchsorted(t, t[a] + options.window, side="right")) - 1
            b = min(max(b, a + 1), b0 - 1)
            if t[b0 - 1] - t[b] < 0.5 * options.window:  # a short tail joins this window
                b = b0 - 1
            starts.append(a)
            ends.append(b)
            a = b
    ws = np.asarray(starts, dtype=np.intp)
    we = np.asarray(ends, dtype=np.intp)

    def assign(tm: Array) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        if tm.size == 0 or ws.size == 0:
            return np.empty(0, np.intp), np.empty(0, np.intp)
        w = np.searchsorted(t[ws], tm, side="right") - 1
        ok = (w >= 0) & (tm <= t[we[np.clip(w, 0, None)]]) & (tm > t[ws[np.clip(w, 0, None)]])
        idx = np.flatnonzero(ok)
        return idx.astype(np.intp), w[idx].astype(np.intp)

    pi, pw = assign(data.t_pos)
    counts = np.bincount(pw, minlength=ws.size)
    keep = counts >= options.min_fixes
    remap = np.full(ws.size, -1, dtype=np.intp)
    remap[keep] = np.arange(int(keep.sum()))
    hi, hw = assign(data.t_head)
    pm, hm = remap[pw] >= 0, remap[hw] >= 0
    return Problem(
        data=data,
        dt=dt,
        win_start=ws[keep],
        win_end=we[keep],
        pos_idx=pi[pm],
        pos_win=remap[pw[pm]],
        head_idx=hi[hm],
        head_win=remap[hw[hm]],
    )


def _interp_on_grid(
    t_grid: Array, tq: Array, lo: NDArray[np.intp], hi: NDArray[np.intp]
) -> tuple[NDArray[np.intp], Array]:
    """Interval index k (t_{k-1} < tq <= t_k) and fraction, clipped to [lo+1, hi]."""
    k = np.clip(np.searchsorted(t_grid, tq, side="left"), lo + 1, hi)
    f = np.clip((tq - t_grid[k - 1]) / (t_grid[k] - t_grid[k - 1]), 0.0, 1.0)
    return k, f


def predict(prob: Problem, g: Array, poses: Array) -> tuple[Array, Array, Array]:
    """Predicted antenna x, y at the used fixes and raw heading at the used headings.

    ``g``: the global parameters (:data:`PARAMETERS`), ``poses`` (W, 3) window start poses.
    """
    d = prob.data
    th, px, py, dth = dead_reckon(prob.dt, d.omega_left, d.omega_right, g[0], g[1], g[2])
    lf, ll, psi, lat = g[3], g[4], g[5], g[6]

    def at(tq: Array, w: NDArray[np.intp]) -> tuple[Array, Array, Array]:
        a, b = prob.win_start[w], prob.win_end[w]
        k, f = _interp_on_grid(d.t_enc, tq - lat, a, b)
        thq = th[k - 1] + f * dth[k]
        xq = px[k - 1] + f * (px[k] - px[k - 1])
        yq = py[k - 1] + f * (py[k] - py[k - 1])
        phi = poses[w, 2] - th[a]
        c, s = np.cos(phi), np.sin(phi)
        dx, dy = xq - px[a], yq - py[a]
        theta = phi + thq
        return poses[w, 0] + c * dx - s * dy, poses[w, 1] + s * dx + c * dy, theta

    xr, yr, thp = at(d.t_pos[prob.pos_idx], prob.pos_win)
    c, s = np.cos(thp), np.sin(thp)
    xa = xr + c * lf - s * ll
    ya = yr + s * lf + c * ll
    _, _, thh = at(d.t_head[prob.head_idx], prob.head_win)
    return xa, ya, thh - psi


def residuals(prob: Problem, g: Array, poses: Array) -> Array:
    """Whitened residuals: [x (M), y (M), heading (H)], model minus measurement over sigma."""
    d = prob.data
    xa, ya, hp = predict(prob, g, poses)
    i, j = prob.pos_idx, prob.head_idx
    sp = d.sigma_pos[i]
    dh = np.angle(np.exp(1j * (hp - d.heading[j])))
    return np.concatenate([(xa - d.x[i]) / sp, (ya - d.y[i]) / sp, dh / d.sigma_head[j]])


def initial_poses(prob: Problem, g: Array) -> Array:
    """Window start poses from the first fix and heading of each window (lever arm removed)."""
    d = prob.data
    W = prob.n_windows
    poses = np.zeros((W, 3))
    t0 = d.t_enc[prob.win_start]
    for w in range(W):
        pi = prob.pos_idx[prob.pos_win == w]
        hj = prob.head_idx[prob.head_win == w]
        if hj.size:
            th0 = float(d.heading[hj[0]] + g[5])
        else:  # course over ground between the first and the last fix of the window
            dx, dy = d.x[pi[-1]] - d.x[pi[0]], d.y[pi[-1]] - d.y[pi[0]]
            th0 = math.atan2(dy, dx) if math.hypot(dx, dy) > 0.2 else 0.0
        k = int(np.argmin(np.abs(d.t_pos[pi] - t0[w])))
        c, s = math.cos(th0), math.sin(th0)
        poses[w] = (
            d.x[pi[k]] - (c * g[3] - s * g[4]),
            d.y[pi[k]] - (s * g[3] + c * g[4]),
            th0,
        )
    # refine each window's pose with the globals held (cheap, makes the joint fit robust)
    for w in range(W):
        poses[w] = _fit_window_pose(prob, g, poses, w)
    return poses


def _fit_window_pose(prob: Problem, g: Array, poses: Array, w: int) -> Array:
    from scipy.optimize import least_squares

    sel_p = prob.pos_win == w
    sel_h = prob.head_win == w
    sub = Problem(
        data=prob.data,
        dt=prob.dt,
        win_start=prob.win_start[w : w + 1],
        win_end=prob.win_end[w : w + 1],
        pos_idx=prob.pos_idx[sel_p],
        pos_win=np.zeros(int(sel_p.sum()), np.intp),
        head_idx=prob.head_idx[sel_h],
        head_win=np.zeros(int(sel_h.sum()), np.intp),
    )
    res = least_squares(
        lambda p: residuals(sub, g, p.reshape(1, 3)), poses[w], loss="soft_l1", f_scale=3.0
    )
    return res.x


# ---------------------------------------------------------------------------- covariance
@dataclass(frozen=True, eq=False)
class Covariance:
    """Covariance of the free global parameters and the diagnostics behind it."""

    cov: Array  # (p, p)
    naive: Array  # (p, p) Gauss-Newton, scaled by the residual variance
    sandwich: Array  # (p, p) cluster-robust
    s2: float  # residual variance factor (whitened units)
    null: list[int]  # indices (into the free globals) found in a null direction


def robust_weights(r: Array, loss: str, f_scale: float) -> Array:
    """IRLS weights rho'(z), z = (r / f_scale)^2, of scipy's robust losses."""
    z = (r / f_scale) ** 2
    if loss == "linear":
        return np.ones_like(z)
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))
    if loss == "cauchy":
        return 1.0 / (1.0 + z)
    raise ValueError(f"unknown loss {loss!r}")


def cluster_covariance(
    J: Array, r: Array, w: Array, clusters: NDArray[np.intp], n_global: int, lags: int = 0
) -> Covariance:
    """Covariance of the first ``n_global`` columns of ``J`` (the rest are nuisance).

    ``J`` (m, n) Jacobian of the whitened residuals ``r`` (m,), ``w`` (m,) IRLS weights,
    ``clusters`` (m,) cluster id per residual, in time order. The sandwich's middle term
    sums the cluster scores' outer products and, with ``lags`` > 0, those of clusters up to
    ``lags`` apart with Bartlett weights (Newey-West): errors correlated across neighbouring
    windows (slowly varying slip) then count as what they are. Null directions (exact
    non-identifiability,
    normalised eigenvalue below 1e-10) are reported in ``null`` (the column with the largest
    loading on each) and excluded before inverting.
    """
    sw = np.sqrt(w)
    Jw = J * sw[:, None]
    rw = r * sw
    m, n = J.shape
    norms = np.linalg.norm(Jw, axis=0)
    norms[norms == 0] = 1.0
    H = (Jw / norms).T @ (Jw / norms)
    free = list(range(n))
    null: list[int] = []
    for _ in range(n_global):
        ev, V = np.linalg.eigh(H[np.ix_(free, free)])
        if ev[0] > _COND_TOL * max(ev[-1], 1e-300):
            break
        v = V[:, 0]
        glob = [i for i, c in enumerate(free) if c < n_global]
        if not glob:
            break
        worst = max(glob, key=lambda i: abs(v[i]))
        null.append(free[worst])
        free.pop(worst)
    Hf = H[np.ix_(free, free)]
    Hinv = np.linalg.pinv(Hf, rcond=1e-14, hermitian=True)
    Jn = (Jw / norms)[:, free]
    s2 = float(rw @ rw / max(m - len(free), 1))
    naive = s2 * Hinv
    scores = Jn * rw[:, None]
    G = np.zeros((int(clusters.max()) + 1 if clusters.size else 1, len(free)))
    np.add.at(G, clusters, scores)
    n_cl = G.shape[0]
    corr = n_cl / max(n_cl - 1, 1) * (m - 1) / max(m - len(free), 1)
    meat = G.T @ G
    for lag in range(1, min(lags, n_cl - 1) + 1):
        c = G[lag:].T @ G[:-lag]
        meat += (1.0 - lag / (lags + 1.0)) * (c + c.T)
    sand = corr * Hinv @ meat @ Hinv
    gpos = [i for i, c in enumerate(free) if c < n_global]
    scale = norms[[free[i] for i in gpos]]
    nv = naive[np.ix_(gpos, gpos)] / np.outer(scale, scale)
    sv = sand[np.ix_(gpos, gpos)] / np.outer(scale, scale)
    dn, ds_ = np.sqrt(np.diag(nv)), np.sqrt(np.abs(np.diag(sv)))
    f = np.maximum(dn, ds_) / np.where(ds_ > 0, ds_, 1.0)
    cov = sv * np.outer(f, f)
    full_g = [free[i] for i in gpos]
    out = np.full((n_global, n_global), np.nan)
    on, os_ = out.copy(), out.copy()
    ix = np.ix_(full_g, full_g)
    out[ix], on[ix], os_[ix] = cov, nv, sv
    return Covariance(cov=out, naive=on, sandwich=os_, s2=s2, null=sorted(null))


def numeric_jacobian(fun: Any, p: Array, steps: Array) -> Array:
    """Central-difference Jacobian of ``fun`` at ``p`` with per-parameter ``steps``."""
    f0 = fun(p)
    J = np.empty((f0.size, p.size))
    for i in range(p.size):
        e = np.zeros_like(p)
        e[i] = steps[i]
        J[:, i] = (fun(p + e) - fun(p - e)) / (2.0 * steps[i])
    return J


# ---------------------------------------------------------------------------- the fit
@dataclass(frozen=True, eq=False)
class KinematicFit:
    """Result of :func:`fit_kinematics` (arrays in :data:`PARAMETERS` order).

    ``value`` holds the estimate for observable parameters and the prior for the others;
    ``std`` is NaN where a parameter is held (unobservable or not estimated); ``status`` is
    "observable", "unobservable" or "held" (not estimated by choice) per parameter.
    """

    value: Array
    std: Array
    cov: Array
    status: tuple[str, ...]
    poses: Array
    rms_position: float
    rms_heading: float
    n_fixes: int
    n_headings: int
    n_windows: int
    s2: float
    reasons: dict[str, str] = field(default_factory=dict)

    @property
    def observable(self) -> NDArray[np.bool_]:
        """Boolean mask of the parameters given a number."""
        return np.array([s == "observable" for s in self.status])

    def correlation(self) -> Array:
        """Correlation matrix of the parameters (NaN rows/columns for the held ones)."""
        d = np.sqrt(np.diag(self.cov))
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.cov / np.outer(d, d)


def _steps(g: Array) -> Array:
    return np.array([1e-6, 1e-6, 1e-5, 1e-4, 1e-4, 1e-5, 1e-4])


def _solve(
    prob: Problem, g0: Array, free: list[int], options: FitOptions
) -> tuple[Array, Array, Any]:
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    W = prob.n_windows
    nf = len(free)
    poses0 = initial_poses(prob, g0)

    def unpack(p: Array) -> tuple[Array, Array]:
        g = g0.copy()
        g[free] = p[:nf]
        return g, p[nf:].reshape(W, 3)

    def fun(p: Array) -> Array:
        g, poses = unpack(p)
        return residuals(prob, g, poses)

    clusters = prob.clusters()
    sp = lil_matrix((clusters.size, nf + 3 * W), dtype=int)
    sp[:, :nf] = 1
    for j in range(3):
        sp[np.arange(clusters.size), nf + 3 * clusters + j] = 1
    p0 = np.r_[g0[free], poses0.ravel()]
    res = least_squares(
        fun,
        p0,
        jac_sparsity=sp.tocsr(),
        loss=options.loss,
        f_scale=options.f_scale,
        x_scale="jac",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-10,
        max_nfev=200,
    )
    g, poses = unpack(res.x)
    return g, poses, (res, fun)


def fit_kinematics(
    data: DriveData,
    prior: Array | None = None,
    options: FitOptions | None = None,
    hold: dict[str, float] | None = None,
) -> KinematicFit:
    """Estimate :data:`PARAMETERS` from one drive (see the module docstring).

    Args:
        data: the drive.
        prior: initial values, and the values of parameters that end up unobservable
            (default :func:`default_prior`).
        options: :class:`FitOptions`.
        hold: parameters held at a given value (not estimated), e.g. from a vehicle file.

    Raises:
        ValueError: fewer than two usable windows.
    """
    options = options or FitOptions()
    g0 = default_prior() if prior is None else np.asarray(prior, dtype=float).copy()
    hold = dict(hold or {})
    if not options.fit_gnss_latency and "gnss_latency" not in hold:
        hold["gnss_latency"] = float(g0[6])
    for k, v in hold.items():
        g0[PARAMETERS.index(k)] = v
    prob = make_problem(data, options)
    if prob.n_windows < 2:
        raise UserError("fewer than two usable windows of encoder data with GNSS fixes")
    if prob.head_idx.size == 0:
        hold.setdefault("heading_offset", float(g0[5]))
    reasons: dict[str, str] = {}
    held = {PARAMETERS.index(k) for k in hold}
    unobs: set[int] = set()
    for _ in range(len(PARAMETERS) + 1):
        free = [i for i in range(len(PARAMETERS)) if i not in held and i not in unobs]
        if not free:
            raise UserError("no parameter left to estimate")
        g, poses, (res, fun) = _solve(prob, g0, free, options)
        p = res.x
        steps = np.r_[_steps(g)[free], np.full(3 * prob.n_windows, 1e-5)]
        J = numeric_jacobian(fun, p, steps)
        r = fun(p)
        w = robust_weights(r, options.loss, options.f_scale)
        cv = cluster_covariance(J, r, w, prob.clusters(), len(free), lags=options.hac_lags)
        new = set()
        for i in cv.null:
            new.add(free[i])
            reasons[PARAMETERS[free[i]]] = "not excited (no information in this drive)"
        if not new:  # only after the exact null directions are gone, judge the precision
            for i, gi in enumerate(free):
                sd = math.sqrt(cv.cov[i, i])
                name = PARAMETERS[gi]
                lim = _resolution(name, g[gi])
                if not (sd <= lim):
                    new.add(gi)
                    reasons[name] = f"standard error {sd:.3g} > {lim:.3g} {UNITS[name]}"
        if not new:
            break
        unobs |= new
    free = [i for i in range(len(PARAMETERS)) if i not in held and i not in unobs]
    cov = np.full((len(PARAMETERS), len(PARAMETERS)), np.nan)
    ix = np.ix_(free, free)
    cov[ix] = cv.cov[: len(free), : len(free)]
    status = tuple(
        "observable" if i in free else ("unobservable" if i in unobs else "held")
        for i in range(len(PARAMETERS))
    )
    value = g0.copy()
    value[free] = g[free]
    n_p = prob.pos_idx.size
    rp = r[: 2 * n_p] * np.r_[data.sigma_pos[prob.pos_idx], data.sigma_pos[prob.pos_idx]]
    rh = r[2 * n_p :] * data.sigma_head[prob.head_idx]
    return KinematicFit(
        value=value,
        std=np.sqrt(np.diag(cov)),
        cov=cov,
        status=status,
        poses=poses,
        rms_position=float(np.sqrt(np.mean(rp**2))) if rp.size else math.nan,
        rms_heading=float(np.sqrt(np.mean(rh**2))) if rh.size else math.nan,
        n_fixes=int(n_p),
        n_headings=int(prob.head_idx.size),
        n_windows=prob.n_windows,
        s2=cv.s2,
        reasons=reasons,
    )


def _resolution(name: str, value: float) -> float:
    if name.startswith("radius"):
        return RESOLUTION["radius_rel"] * abs(value)
    if name == "gauge":
        return RESOLUTION["gauge_rel"] * abs(value)
    return RESOLUTION[name]


def residual_rms(
    data: DriveData, g: Array, options: FitOptions | None = None
) -> tuple[float, float]:
    """RMS position [m] and heading [rad] residual of a drive under fixed parameters ``g``
    (only the window poses are fitted): how well a calibration explains another drive."""
    options = options or FitOptions()
    prob = make_problem(data, options)
    if prob.n_windows < 1:
        raise UserError("no usable window of encoder data with GNSS fixes")
    poses = initial_poses(prob, np.asarray(g, dtype=float))
    r = residuals(prob, g, poses)
    n_p = prob.pos_idx.size
    rp = r[: 2 * n_p] * np.r_[data.sigma_pos[prob.pos_idx], data.sigma_pos[prob.pos_idx]]
    rh = r[2 * n_p :] * data.sigma_head[prob.head_idx]
    return (
        float(np.sqrt(np.mean(rp**2))) if rp.size else math.nan,
        float(np.sqrt(np.mean(rh**2))) if rh.size else math.nan,
    )


__all__ = [
    "PARAMETERS",
    "RESOLUTION",
    "UNITS",
    "Covariance",
    "DriveData",
    "FitOptions",
    "KinematicFit",
    "cluster_covariance",
    "dead_reckon",
    "default_prior",
    "fit_kinematics",
    "make_problem",
    "predict",
    "residual_rms",
    "residuals",
]
