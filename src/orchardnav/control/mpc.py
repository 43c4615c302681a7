"""Linear time-varying MPC on the path-error dynamics, solved with OSQP (a peer controller).

State (Frenet frame of the reference path) x = [e_y, e_theta, omega_a]: lateral and
heading error and the yaw rate the chassis actually produces; input u = yaw-rate command.

    e_y'     = v sin(e_theta)
    e_theta' = omega_a - v kappa(s) / (1 - kappa e_y)  ~  omega_a - v kappa - v kappa^2 e_y
    omega_a' = (u - omega_a) / tau_e,   tau_e = actuator lag + one control period (latency)

discretised per stage of length T (``stage_dt``): the lag exactly (zero-order hold), the
heading with the exact stage mean of omega_a, e_y by the trapezoid rule and linearised
about the previous solution's heading errors (sin, cos at e_bar_k). The curvature kappa_k
is read ahead along the path at the stage midpoints (s + v T (k + 1/2)), so the problem is
time-varying through kappa_k (affine term and the kappa^2 e_y coupling), v and e_bar_k.

Cost (continuous-time weights, each stage weighted by T):
    sum_k T (q_y e_y^2 + q_theta e_theta^2) + x_H' P_f x_H
        + sum_k T r (u_k - v kappa_k)^2 + r_rate sum_k (u_k - u_{k-1})^2 / T,
u_{-1} the last command; P_f the discrete Riccati solution of the straight-path system
(an infinite-horizon tail). Constraints from ``CommandLimits``: |u_k| <= min(max_yaw_rate,
v tan(max_steer) / L_eq), |u_0 - u_{-1}| <= max_yaw_accel dt, |u_k - u_{k-1}| <=
max_yaw_accel T.

One small OSQP problem per vehicle (so a vehicle's command never depends on which other
vehicles share its batch): the sparse matrices are built once per memory (:class:`MpcMemory`,
owned by the navigation pipeline that uses it: one per pipeline, built for its nominal
control period), and each solve only updates q, l, u and the values of A, warm-started
from the previous solution. The speed-dependent cost matrices are kept in a small LRU
cache (:data:`P_CACHE_SIZE` speeds), so a changing speed or a jittering control period
never grows memory. ``adaptive_rho_interval`` is fixed so that runs are deterministic.
Solve statistics: ``MpcMemory.stats`` (and :func:`mpc_stats`, the sum over this process).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import Annotated, Any

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as pdataclass

from orchardnav._types import Array
from orchardnav.control.registry import ControlInput, register
from orchardnav.control.stanley import GAINS_CONFIG, NonNeg, Pos

_V_MIN = 0.05  # [m/s] below this the vehicle is stopped: command 0, no solve


@pdataclass(frozen=True, config=GAINS_CONFIG)
class MpcGains:
    """MPC weights and horizon.

    Attributes:
        q_y: lateral error weight [1/(m^2 s)]. q_theta: heading error weight [1/(rad^2 s)].
        r: weight of the deviation of u from the feed-forward v kappa [s/rad^2].
        r_rate: weight of command changes [s/rad^2 per (rad/s)^2 ... see the module doc].
        horizon: number of stages. stage_dt: stage length [s].
        eps: OSQP absolute and relative tolerance. max_iter: OSQP iteration cap.
    """

    q_y: Pos = 30.0
    q_theta: NonNeg = 3.0
    r: Pos = 1.0
    r_rate: NonNeg = 0.02
    horizon: Annotated[int, Field(ge=1, le=200)] = 20
    stage_dt: Pos = 0.1
    eps: Pos = 1e-5
    max_iter: Annotated[int, Field(ge=1)] = 4000


#: speeds whose cost matrix a memory keeps (least recently used ones are dropped)
P_CACHE_SIZE = 16

# process totals (counters only, no per-vehicle state): what mpc_stats() reports
_TOTALS: dict[str, float] = {"solves": 0, "failures": 0, "solve_s": 0.0, "wall_s": 0.0}


def _zero_stats() -> dict[str, float]:
    return {"solves": 0, "failures": 0, "solve_s": 0.0, "wall_s": 0.0}


def summarize_stats(s: dict[str, float]) -> dict[str, float]:
    """``s`` (solves, failures, solve_s, wall_s) with the means per solve [us] added."""
    out = dict(s)
    n = max(out["solves"], 1)
    out["mean_solve_us"] = 1e6 * out["solve_s"] / n
    out["mean_wall_us"] = 1e6 * out["wall_s"] / n
    return out


def mpc_stats(reset: bool = False) -> dict[str, float]:
    """Solve counts and times in this process: solves, failures (fallback to the
    feed-forward), total OSQP solve time and total wall time of the updates and solves [s],
    and their means per solve [us]."""
    s = summarize_stats(_TOTALS)
    if reset:
        _TOTALS.update(_zero_stats())
    return s


def _osqp_setup(P: Any, q: Array, A: Any, l: Array, u: Array, g: MpcGains) -> Any:
    try:
        import osqp
    except ImportError:  # a core dependency; only a broken install lacks it
        from orchardnav.errors import UserError

        raise UserError("the mpc method needs osqp: pip install osqp") from None

    base = dict(
        verbose=False,
        eps_abs=g.eps,
        eps_rel=g.eps,
        max_iter=g.max_iter,
        adaptive_rho_interval=25,
    )
    solver = osqp.OSQP()
    try:  # osqp >= 1.0
        solver.setup(P, q, A, l, u, warm_starting=True, polishing=False, **base)
    except (TypeError, ValueError):  # osqp 0.6
        solver = osqp.OSQP()
        solver.setup(P, q, A, l, u, warm_start=True, polish=False, **base)
    return solver


class _Layout:
    """Index bookkeeping of one vehicle's QP (fixed sparsity pattern)."""

    def __init__(self, H: int):
        self.H = H
        self.n = 4 * H
        self.m = 5 * H
        self.u0 = 3 * H

    def X(self, k: int, j: int) -> int:  # state j of x_k, k = 1..H
        return 3 * (k - 1) + j

    def U(self, k: int) -> int:
        return 3 * self.H + k


def _terminal(v: float, g: MpcGains, a: float, b: float) -> Array:
    """Discrete Riccati solution of the straight-path system at speed v."""
    from scipy.linalg import solve_discrete_are

    T = g.stage_dt
    A = np.array([[1.0, T * v, 0.5 * T * T * v * b], [0.0, 1.0, T * b], [0.0, 0.0, a]])
    B = np.array([[0.5 * T * T * v * (1 - b)], [T * (1 - b)], [1 - a]])
    Q = T * np.diag([g.q_y, g.q_theta, 0.0])
    R = np.array([[T * g.r]])
    try:
        return solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        return 10.0 * Q


class MpcMemory:
    """N vehicles' OSQP problems, warm starts and linearisation points for one gains set.

    ``dt`` is the nominal control period [s] (the one-period latency in the lag model);
    the rate limit of the first move uses the actual time since the last command.
    """

    def __init__(self, g: MpcGains, n_veh: int, dt: float, tau: float):
        import scipy.sparse as sp

        self.g, self.N, self.dt = g, n_veh, dt
        self.stats = _zero_stats()
        self._reported = _zero_stats()
        H, T = g.horizon, g.stage_dt
        L = self.L = _Layout(H)
        tau_e = tau + dt
        self.a = a = float(np.exp(-T / tau_e))
        self.b = b = float(tau_e / T * (1.0 - a))
        # ---- constraint matrix pattern; variable entries recorded by position
        rows, cols, vals = [], [], []
        self._var: dict[str, list[int]] = {"kap2": [], "cy": []}

        def add(r: int, c: int, v: float, tag: str | None = None) -> None:
            if tag is not None:
                self._var[tag].append(len(vals))
            rows.append(r)
            cols.append(c)
            vals.append(v)

        for k in range(H):
            ry, rt, rw = 3 * k, 3 * k + 1, 3 * k + 2
            # omega_a
            add(rw, L.X(k + 1, 2), 1.0)
            if k > 0:
                add(rw, L.X(k, 2), -a)
            add(rw, L.U(k), -(1.0 - a))
            # e_theta
            add(rt, L.X(k + 1, 1), 1.0)
            if k > 0:
                add(rt, L.X(k, 1), -1.0)
                add(rt, L.X(k, 2), -T * b)
                add(rt, L.X(k, 0), 0.0, "kap2")
            add(rt, L.U(k), -T * (1.0 - b))
            # e_y (trapezoid on e_theta)
            add(ry, L.X(k + 1, 0), 1.0)
            add(ry, L.X(k + 1, 1), 0.0, "cy")
            if k > 0:
                add(ry, L.X(k, 0), -1.0)
                add(ry, L.X(k, 1), 0.0, "cy")
        for k in range(H):
            add(3 * H + k, L.U(k), 1.0)  # |u_k| bound
            add(4 * H + k, L.U(k), 1.0)  # rate
            if k > 0:
                add(4 * H + k, L.U(k - 1), -1.0)
        nnz = len(vals)
        order = sp.csc_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=(L.m, L.n))
        # csc data position of every entry in insertion order
        self._perm = np.empty(nnz, dtype=int)
        self._perm[order.data.astype(int) - 1] = np.arange(nnz)
        self._A_vals = np.array(vals)
        self._A_rows, self._A_cols = np.array(rows), np.array(cols)
        self._cy_stage = np.array(
            [k for k in range(H) for _ in ((0,) if k == 0 else (0, 1))], dtype=int
        )
        self._kap_stage = np.arange(1, H)
        self._sp = sp
        self.solvers: list[Any] = [None] * n_veh
        self.v_set: Array = np.full(n_veh, np.nan)
        self.prev_theta: Array = np.zeros((n_veh, H))
        self._P_cache: OrderedDict[float, Any] = OrderedDict()

    # ---------------------------------------------------------------- matrices
    def _P(self, v: float) -> Any:
        key = round(float(v), 6)
        if key in self._P_cache:
            self._P_cache.move_to_end(key)
        else:
            g, L, H, T = self.g, self.L, self.g.horizon, self.g.stage_dt
            Pd = np.zeros((L.n, L.n))
            for k in range(1, H):
                Pd[L.X(k, 0), L.X(k, 0)] += 2 * T * g.q_y
                Pd[L.X(k, 1), L.X(k, 1)] += 2 * T * g.q_theta
            Pf = _terminal(v, g, self.a, self.b)
            ix = [L.X(H, j) for j in range(3)]
            Pd[np.ix_(ix, ix)] += 2 * Pf
            wr = g.r_rate / T
            for k in range(H):
                Pd[L.U(k), L.U(k)] += 2 * T * g.r + 2 * wr
                if k > 0:
                    Pd[L.U(k - 1), L.U(k - 1)] += 2 * wr
                    Pd[L.U(k - 1), L.U(k)] -= 2 * wr
                    Pd[L.U(k), L.U(k - 1)] -= 2 * wr
            # a fixed pattern for every v: the terminal block is always dense
            pattern = np.zeros_like(Pd, dtype=bool)
            pattern[np.diag_indices(L.n)] = True
            pattern[np.ix_(ix, ix)] = True
            for k in range(1, H):
                pattern[L.U(k - 1), L.U(k)] = pattern[L.U(k), L.U(k - 1)] = True
            up = np.triu(pattern)
            r, c = np.nonzero(up)
            self._P_cache[key] = self._sp.csc_matrix((Pd[r, c], (r, c)), shape=Pd.shape)
            while len(self._P_cache) > P_CACHE_SIZE:
                self._P_cache.popitem(last=False)
        return self._P_cache[key]

    def _A_data(self, v: Array, kappa: Array, cbar: Array) -> Array:
        """Values of A in csc order for N vehicles: (N, nnz)."""
        T = self.g.stage_dt
        vals = np.repeat(self._A_vals[None, :], v.shape[0], axis=0)
        vals[:, self._var["kap2"]] = T * v[:, None] * kappa[:, self._kap_stage] ** 2
        vals[:, self._var["cy"]] = -0.5 * T * v[:, None] * cbar[:, self._cy_stage]
        out = np.empty_like(vals)
        out[:, self._perm] = vals
        return out

    # ---------------------------------------------------------------- solve
    def command(self, inp: ControlInput) -> Array:
        g, L, H, T = self.g, self.L, self.g.horizon, self.g.stage_dt
        t0 = time.perf_counter()
        n = self.N
        v = np.nan_to_num(np.abs(np.asarray(inp.v, dtype=float)))
        ey0 = np.nan_to_num(inp.proj.e_y)
        eth0 = np.nan_to_num(inp.proj.e_theta)
        w_prev = np.nan_to_num(inp.omega_prev)
        lim, veh = inp.limits, inp.vehicle
        mids = (np.arange(H) + 0.5) * T
        kap = inp.path.curvature_ahead(np.nan_to_num(inp.proj.s)[:, None], v[:, None] * mids)
        kap = np.nan_to_num(kap)  # (N, H)
        # linearisation points: the previous solution's heading errors, x_0 replaced
        th = np.concatenate([eth0[:, None], self.prev_theta[:, 1:], self.prev_theta[:, -1:]], 1)
        ebar = 0.5 * (th[:, :-1] + th[:, 1:])  # (N, H)
        cb, sb = np.cos(ebar), np.sin(ebar)
        u_ff = v[:, None] * kap
        rhs = np.zeros((n, 3 * H))
        rhs[:, 2] = self.a * w_prev
        rhs[:, 1::3] = -T * v[:, None] * kap
        rhs[:, 1] += eth0 + T * self.b * w_prev - T * v * kap[:, 0] ** 2 * ey0
        rhs[:, 0::3] = T * v[:, None] * (sb - ebar * cb)
        rhs[:, 0] += ey0 + 0.5 * T * v * cb[:, 0] * eth0
        w_max = np.minimum(lim.max_yaw_rate, v * np.tan(lim.max_steer) / veh.wheelbase_eq)
        du0 = lim.max_yaw_accel * float(inp.dt)
        du = lim.max_yaw_accel * T
        ones = np.ones((n, H))
        lo = np.concatenate(
            [rhs, -w_max[:, None] * ones, (w_prev - du0)[:, None], -du * ones[:, 1:]], 1
        )
        hi = np.concatenate(
            [rhs, w_max[:, None] * ones, (w_prev + du0)[:, None], du * ones[:, 1:]], 1
        )
        q = np.zeros((n, L.n))
        q[:, L.u0 :] = -2.0 * T * g.r * u_ff
        q[:, L.u0] += -2.0 * (g.r_rate / T) * w_prev
        Ax = self._A_data(v, kap, cb)
        out = np.zeros(n)
        for i in range(n):
            vi = float(v[i])
            if vi < _V_MIN:
                self.solvers[i] = None  # restart cold when the vehicle moves again
                continue
            s = self.solvers[i]
            if s is None or self.v_set[i] != vi:
                s = self.solvers[i] = _osqp_setup(
                    self._P(vi), q[i], self._sp_A(Ax[i]), lo[i], hi[i], g
                )
                self.v_set[i] = vi
            else:
                s.update(q=q[i], l=lo[i], u=hi[i], Ax=Ax[i])
            res = _solve(s)
            x = res.x
            self.stats["solves"] += 1
            self.stats["solve_s"] += float(getattr(res.info, "solve_time", 0.0) or 0.0)
            if x is not None and _solved(res) and np.all(np.isfinite(x)):
                out[i] = x[L.u0]
                self.prev_theta[i, 0] = eth0[i]
                self.prev_theta[i, 1:] = x[1 : 3 * (H - 1) : 3]
            else:
                self.stats["failures"] += 1
                out[i] = float(np.clip(u_ff[i, 0], w_prev[i] - du0, w_prev[i] + du0))
                self.solvers[i] = None
        self.stats["wall_s"] += time.perf_counter() - t0
        for k in _TOTALS:
            _TOTALS[k] += self.stats[k] - self._reported[k]
        self._reported = dict(self.stats)
        return out

    def _sp_A(self, Ax: Array) -> Any:
        A = self._sp.csc_matrix(
            (self._A_vals, (self._A_rows, self._A_cols)), shape=(self.L.m, self.L.n)
        )
        A.data[:] = Ax
        return A


def _solve(solver: Any) -> Any:
    try:  # osqp >= 1.0: report failures in the status, not by raising
        return solver.solve(raise_error=False)
    except TypeError:  # osqp 0.6
        return solver.solve()


def _solved(res: Any) -> bool:
    st = str(getattr(res.info, "status", "")).lower()
    return st.startswith("solved")


def _memory(gains: MpcGains, n: int, control_period: float, vehicle: Any, limits: Any) -> MpcMemory:
    return MpcMemory(gains, n, float(control_period), float(vehicle.actuator_tau))


@register("mpc", memory=_memory)
def mpc(gains: MpcGains, inp: ControlInput) -> Array:
    """Yaw-rate command [rad/s] of the LTV MPC (see the module docstring).

    ``inp.memory`` is the :class:`MpcMemory` of these vehicles (the pipeline's); without
    one the call is stateless (a fresh memory, cold start).
    """
    mem = inp.memory
    n = int(np.shape(inp.v)[0])
    if mem is None or mem.N != n or mem.g != gains:
        mem = _memory(gains, n, float(inp.dt), inp.vehicle, inp.limits)
    return mem.command(inp)
