"""The compiled twin of ``NavigationPipeline.command`` for its common case: the improved
Stanley or the front-axle Stanley controller on a path without stops or geofence, no
traction control, an estimator with compiled kernels (``PoseEstimator``). Everything
after the prediction to t is one kernel call (``pipeline_nb.command_compiled``), the
projections' global search included (an exact sweep over the sorted samples in place of
the KD tree: ``path_nb.nearest_sweep``; where two samples are equally near, the KD tree
decides, in a second call). The numpy code of ``NavigationPipeline.command``
stays the reference and runs for every other case; tests/test_kernels.py compares both
to 1e-9.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from orchardnav.navigation.pipeline import NavigationPipeline
    from orchardnav.paths.path import Path

_FALLBACK_DISTANCE = 1.0  # Path.project's default, what command() uses
_CURV_MARGIN, _CURV_HORIZON = 0.7, 1.5  # control.tracks.curvature_speed_limit's defaults
_FRONT_BACK, _FRONT_AHEAD = 1.0, 2.0  # the window of control.registry._stanley_front
_CONTROLLERS = ("improved", "stanley-front")  # pipeline_nb.CONTROLLERS


def eligible(pipe: NavigationPipeline) -> bool:
    """True when ``pipe``'s commands can run compiled (see the module docstring)."""
    m, path = pipe.method, pipe.path
    if path is None or pipe.boundary is not None:
        return False
    if m.controller not in _CONTROLLERS or getattr(m.gains, "traction", False):
        return False
    if getattr(m.gains, "sigma_speed", False) or path.stops.s.size > 0:
        return False
    return getattr(pipe.estimator, "_compiled", None) is not None


class CompiledCommand:
    """The constants of one pipeline's command as arrays, and the kernel call."""

    def __init__(self, pipe: NavigationPipeline) -> None:
        from orchardnav.kernels import pipeline_nb
        from orchardnav.kernels.paths import padded_pair, path_table, sweep
        from orchardnav.paths.path import Projection
        from orchardnav.safety.integrity import IntegrityState

        self._nb = pipeline_nb
        self._projection, self._integrity = Projection, IntegrityState
        path = pipe.path
        assert path is not None
        self.path: Path = path
        p, ig, lim, veh, g, m = (
            pipe.params, pipe.integrity, pipe.limits, pipe.vehicle, pipe.method.gains,
            pipe.method,
        )  # fmt: skip
        w = int(np.ceil((p.window_back + p.window_ahead) / path.ds)) + 2
        self.pad32, x0, y0 = padded_pair(path, w)
        w_f = int(np.ceil((_FRONT_BACK + _FRONT_AHEAD) / path.ds)) + 2
        self.pad32_f = padded_pair(path, w_f)[0]
        front = m.controller == "stanley-front"
        self.path_f = path_table(path)
        L = float(veh.wheelbase_eq)
        vals = {
            "x0": x0, "y0": y0, "ds": path.ds, "length": path.length,
            "window_back": p.window_back, "fallback_distance": _FALLBACK_DISTANCE,
            "end_margin": p.end_margin, "speed": p.speed, "control_period": p.control_period,
            "slow_speed_factor": ig.slow_speed_factor, "slow_sigma3": ig.slow_sigma3,
            "stop_sigma3": ig.stop_sigma3, "slow_fix_age": ig.slow_fix_age,
            "stop_fix_age": ig.stop_fix_age, "stop_lateral": ig.stop_lateral,
            "stop_heading": ig.stop_heading, "resume_factor": ig.resume_factor,
            "max_yaw_rate": lim.max_yaw_rate, "max_yaw_accel": lim.max_yaw_accel,
            "max_steer": lim.max_steer, "max_slip_comp": lim.max_slip_comp,
            "sprocket_radius": veh.sprocket_radius, "track_gauge": veh.track_gauge,
            "max_sprocket_speed": veh.max_sprocket_speed, "wheelbase_eq": L,
            "curv_margin": _CURV_MARGIN, "curv_horizon": _CURV_HORIZON,
            "front_back": _FRONT_BACK,
        }  # fmt: skip
        if front:  # control.stanley.FrontAxleStanleyGains (k in the k_e slot)
            d = L if g.front_distance is None else g.front_distance
            vals.update(k_e=g.k, k_soft=g.k_soft, front_distance=d, k_yaw_damping=g.k_yaw_damping)
        else:  # control.stanley.ImprovedStanleyGains
            vals.update(
                k_e=g.k_e, k_theta=g.k_theta, k_soft=g.k_soft, v_ref=g.v_ref,
                sigma_ref2=g.sigma_ref**2, gain_min=g.gain_min, c_kappa=g.c_kappa,
                k_psi=L if g.k_psi is None else g.k_psi, preview_time=g.preview_time,
            )  # fmt: skip
        self.fp = np.array([float(vals.get(k, 0.0)) for k in pipeline_nb.F_PARAMS])
        ints = {
            "w": w, "m": len(path), "integrity": ig.enabled, "curvature_speed": m.curvature_speed,
            "slip_estimate": m.slip_compensation, "slip_compensation": m.slip_compensation,
            "slip_common": m.slip_compensation_common, "dynamic": getattr(g, "dynamic", False),
            "feedforward": getattr(g, "feedforward", False),
            "controller": pipeline_nb.CONTROLLERS.index(m.controller), "w_front": w_f,
        }  # fmt: skip
        self.ip = np.array([int(ints[k]) for k in pipeline_nb.I_PARAMS], dtype=np.int64)
        b = pipe.estimator._compiled._bank
        self.bank = (b[0], b[1], b[2], b[3])
        self.sweep = sweep(path)
        self._empty = np.full(pipe.n, -2, dtype=np.intp)

    def _search(self, fo: np.ndarray, bo: np.ndarray) -> np.ndarray:
        """The KD tree's sample for the queries a kernel call returned (a tie in the
        sweep: equally near samples, the tree's choice is the reference's); -2 for the
        other vehicles (the kernel's own search)."""
        need = np.flatnonzero(bo[0])
        gd, gi = self.path._tree.query(np.column_stack([fo[4][need], fo[5][need]]))
        use = ~np.isfinite(fo[3][need]) | (gd < 0.5 * fo[7][need])
        g_idx = np.full(bo.shape[1], -2, dtype=np.intp)
        g_idx[need] = np.where(use, np.asarray(gi, dtype=np.intp), -1)
        return g_idx

    def _no_idx(self, n: int) -> np.ndarray:
        """An (n,) index array for the first call (not read)."""
        if self._empty.size != n:
            self._empty = np.full(n, -2, dtype=np.intp)
        return self._empty

    def __call__(self, pipe: NavigationPipeline, t: np.ndarray, act: np.ndarray) -> tuple | None:
        """The command at t for the vehicles ``act`` with a finite t: the fields of the
        pipeline's ``CommandBatch`` in its order (the pipeline builds it: kernels sit below
        navigation), or None (nothing changed) when an estimate is to be predicted to t
        first."""
        imm = pipe.state.imm
        integ = pipe.integ
        args = (
            imm.x, imm.P, imm.mu, pipe.u, *self.bank, self.path_f, self.pad32, self.pad32_f, t,
            act, pipe.has_estimate, pipe.t_filter, pipe.s_hint, pipe.s_last, pipe.t_cmd,
            pipe.omega_prev, pipe.fix_used, integ.status, integ.reason, integ.t_last_fix,
            pipe.cmd_t, pipe.cmd_u, self.fp, self.ip, *self.sweep,
        )  # fmt: skip
        g_idx = gf_idx = self._no_idx(t.size)
        code, fo, io, bo, u = self._nb.command_compiled(*args, 0, g_idx, gf_idx)
        if code == 3:
            return None
        if code == 1:  # a tie in the global search of the estimate's projection
            g_idx = self._search(fo, bo)
            code, fo, io, bo, u = self._nb.command_compiled(*args, 1, g_idx, gf_idx)
        if code == 2:  # a tie in the global search of the front point's projection
            gf_idx = self._search(fo, bo)
            code, fo, io, bo, u = self._nb.command_compiled(*args, 2, g_idx, gf_idx)
        pipe.s_hint, pipe.s_last, pipe.omega_prev, pipe.t_cmd = fo[11], fo[12], fo[13], fo[14]
        pipe.integ = self._integrity(io[3], io[4], fo[15])
        pipe.fix_used = bo[2]
        proj = self._projection(fo[0], fo[1], fo[2], fo[3], fo[4], fo[5], fo[6], io[0], fo[7])
        return u, fo[9], fo[10], proj, fo[8], io[1], io[2], bo[0], bo[1]


def drive_expected(pipe: NavigationPipeline) -> Any:
    """``pipe._drive_expected`` by ``pipeline_nb.drive_expected`` (the same arguments)."""
    from orchardnav.kernels import pipeline_nb

    def step(t0: np.ndarray, t1: np.ndarray, sel: np.ndarray) -> np.ndarray:
        idx = np.flatnonzero(sel)
        n_sub = pipe.drive_model.substeps(t1[idx] - t0[idx])
        dm, lat = pipe.drive_model, float(pipe.params.drive_latency)
        mean, pipe.drive[idx] = pipeline_nb.drive_expected(
            t0[idx], t1[idx], pipe.cmd_t[idx], pipe.cmd_u[idx], pipe.drive[idx],
            n_sub.astype(np.int64), lat, float(dm.max_accel), float(dm.max_speed),
        )  # fmt: skip
        return mean

    return step


def track_command(pipe: NavigationPipeline) -> Any:
    """``pipe._track_command`` by ``pipeline_nb.track_command`` (the same arguments)."""
    from orchardnav.kernels import pipeline_nb

    def step(
        w: np.ndarray, v: np.ndarray, pivot_go: np.ndarray, dirn: np.ndarray,
        slip: np.ndarray | None, act: np.ndarray, t: np.ndarray, dt_cmd: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        lim, veh, f = pipe.limits, pipe.vehicle, float
        c = np.ascontiguousarray
        u, v, w, pipe.omega_prev, pipe.t_cmd = pipeline_nb.track_command(
            c(w, f), c(pipe.omega_prev, f), c(v, f), c(pivot_go, np.bool_), c(dirn, f),
            np.zeros((pipe.n, 3)) if slip is None else c(slip, f), slip is not None,
            c(act, np.bool_), c(t, f), c(pipe.t_cmd, f), pipe.cmd_t, pipe.cmd_u,
            f(lim.max_yaw_accel * dt_cmd), f(lim.max_yaw_rate), f(veh.sprocket_radius),
            f(veh.track_gauge), f(lim.max_slip_comp), f(veh.max_sprocket_speed),
        )  # fmt: skip
        return u, v, w

    return step
