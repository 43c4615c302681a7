"""The closed loop: world at 100 Hz, encoders/prediction/control at 20 Hz, GNSS at 10 Hz.

All methods and trials step together as one batch (index b = method * N + trial), so
the world, the sensors and the path projections are computed once per step for all of
them, while each method's estimator and controller act on its own slice. Trial n of
every method draws from the same generator (seed + n): common random numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orchardnav.control.registry import ControlInput, yaw_rate_command
from orchardnav.control.tracks import curvature_speed_limit, limit_yaw_rate, sprocket_speeds
from orchardnav.estimation.tracked import PoseEstimator, lateral_std
from orchardnav.evaluation.stats import AbsErrorAccumulator
from orchardnav.paths.path import Path, Projection
from orchardnav.safety import integrity as ig
from orchardnav.sensors import encoders as enc
from orchardnav.sensors import gnss as gn
from orchardnav.sensors.fix import FixType
from orchardnav.sim.build import build_path
from orchardnav.sim.methods import Method
from orchardnav.sim.scenario import Scenario
from orchardnav.world import truth
from orchardnav.world.noise import TrialNoise

Array = NDArray[np.float64]

#: channels of a recorded time series, in order
SERIES_CHANNELS = (
    "t",
    "x",
    "y",
    "theta",
    "x_est",
    "y_est",
    "theta_est",
    "sigma_lat",
    "s",
    "e_y",
    "e_theta",
    "e_y_est",
    "omega_cmd",
    "u_left",
    "u_right",
    "slip_left",
    "slip_right",
    "slip_angle",
    "slip_left_est",
    "slip_right_est",
    "slip_angle_est",
    "fix",
    "z_x",
    "z_y",
    "z_theta",
    "e_y_measured",
    "active",
    "cov_xx",
    "cov_xy",
    "cov_yy",
    "cov_thth",
    "nis",
    "nis_dof",
    "status",
)


@dataclass
class TrialSeries:
    """One trial's time series at the control rate (named arrays)."""

    method: str
    trial: int
    seed: int
    data: dict[str, Array]
    mode_names: list[str]
    mode_probs: Array  # (K, r)

    def to_csv(self, path: str) -> None:
        """Write every channel and the mode probabilities as one CSV file."""
        cols = list(self.data) + [f"mu_{n}" for n in self.mode_names]
        mat = np.column_stack([self.data[c] for c in self.data] + [self.mode_probs])
        np.savetxt(path, mat, delimiter=",", header=",".join(cols), comments="", fmt="%.6g")


@dataclass
class MethodRun:
    """Per-trial statistics and recorded series of one method."""

    method: Method
    trials: list[dict[str, Any]]
    series: dict[int, TrialSeries] = field(default_factory=dict)


@dataclass
class LoopResult:
    """Everything a closed-loop run produced."""

    scenario: Scenario
    path: Path
    seeds: list[int]
    runs: dict[str, MethodRun]
    radius_violations: list[tuple[float, float, float]]


def run_closed_loop(
    scenario: Scenario,
    methods: list[Method],
    seeds: list[int],
    record: set[int] | None = None,
    progress: Callable[[float], None] | None = None,
) -> LoopResult:
    """Run every method on every seed; record time series for trial indices in ``record``."""
    path = build_path(scenario.route, scenario.source_dir)
    sim = scenario.sim
    dt = 1.0 / sim.control_hz
    n_sub = round(sim.world_hz / sim.control_hz)
    gnss_every = round(sim.control_hz / scenario.gnss.rate_hz)
    v_ref = scenario.speed
    length = path.length
    if sim.duration > 0:
        t_end = sim.duration
    else:
        t_end = min(sim.max_time, 1.5 * length / v_ref + 30.0)
    n_steps = round(t_end / dt)
    M, N = len(methods), len(seeds)
    B = M * N
    record = set() if record is None else {i for i in record if 0 <= i < N}
    veh, lim = scenario.vehicle, scenario.limits
    terrain = truth.Terrain(scenario.terrain, scenario.canopy)

    def tile(a: Array) -> Array:
        return np.concatenate([a] * M, axis=0)

    n_norm = truth.N_NORMAL + enc.N_NORMAL + gn.N_NORMAL
    noise = TrialNoise(seeds, n_normal=n_norm, n_uniform=gn.N_UNIFORM)
    init_n = noise.initial(3 + gn.N_INITIAL)
    init_u = noise.initial_uniform(1 + terrain.n_patches)
    ini = scenario.initial
    x0, y0, h0, _ = path.sample(np.zeros(N))
    lat = ini.lateral_offset + ini.sigma_lateral * init_n[:, 0]
    pose0 = np.stack(
        [
            x0 - lat * np.sin(h0),
            y0 + lat * np.cos(h0),
            h0 + ini.heading_offset + ini.sigma_heading * init_n[:, 1],
        ],
        axis=-1,
    )
    firm, patch = terrain.draw_trial(init_u)
    world = truth.init_world(tile(pose0), tile(firm), tile(patch))
    gstate = gn.init_state(scenario.gnss, tile(init_n[:, 3 : 3 + gn.N_INITIAL]))
    lat_steps = round(scenario.gnss.latency / dt)
    history = [world.pose.copy()] * (lat_steps + 1)

    slices = [slice(i * N, (i + 1) * N) for i in range(M)]
    # consecutive methods with the same estimator share one batched estimator
    groups: list[tuple[PoseEstimator, slice, list[int]]] = []
    for i, m in enumerate(methods):
        if groups and methods[groups[-1][2][-1]].estimator == m.estimator:
            est, sl, idx = groups[-1]
            groups[-1] = (est, slice(sl.start, slices[i].stop), [*idx, i])
        else:
            groups.append((PoseEstimator(m.estimator, veh, dt), slices[i], [i]))
    states: list[Any] = [None] * len(groups)
    est_of = {i: g[0] for g in groups for i in g[2]}

    s_true = np.zeros(B)
    s_est = np.zeros(B)
    omega_prev = np.zeros(B)
    pending = np.zeros((B, 2))  # command issued last period (one period of latency)
    u_cmd_last = np.zeros((B, 2))
    active = np.ones(B, dtype=bool)
    phi_prev = world.phi.copy()
    acc = {k: AbsErrorAccumulator(B) for k in ("ey", "eth", "ey_m", "eth_m")}
    counts = {
        k: np.zeros(B)
        for k in (
            "rejected_position",
            "rejected_heading",
            "invalid",
            "gnss_epochs",
            "implausible_encoder",
        )
    }
    fix_counts = np.zeros((B, 5))
    # encoder plausibility: readings are checked against the drive model's response to the
    # commands (a stuck, zero or spiking encoder is replaced by that model, and counted)
    u_enc: Array | None = None
    u_exp_mean = world.omega.copy()
    u_exp_end = world.omega.copy()
    enc_tol = np.concatenate(
        [
            np.full(
                N,
                np.inf if m.estimator.encoder_tolerance is None else m.estimator.encoder_tolerance,
            )
            for m in methods
        ]
    )
    rec_idx = sorted(record)
    rec_b = np.array([m * N + i for m in range(M) for i in rec_idx], dtype=int)
    rec: dict[str, list[Array]] = {c: [] for c in SERIES_CHANNELS}
    rec_mu: list[list[Array]] = [[] for _ in range(M)]
    r_max = max(g[0].imm.n_models for g in groups)
    mu_all = np.zeros((B, r_max))
    x_hat = np.zeros((B, 3))
    P_hat = np.zeros((B, 3, 3))
    slip_hat = np.zeros((B, 3))
    finished_at = np.full(B, np.nan)
    integ = ig.init_integrity(B)
    fix_used = np.zeros(B, dtype=bool)
    departed = np.zeros(B, dtype=bool)
    safety = {k: np.zeros(B) for k in ("departures", "stops", "slow_s", "stop_s")}

    for k in range(n_steps):
        t = k * dt
        normals, uniforms = noise.step()
        normals = tile(normals)
        uniforms = tile(uniforms)
        nw = normals[:, : truth.N_NORMAL]
        ne = normals[:, truth.N_NORMAL : truth.N_NORMAL + enc.N_NORMAL]
        ng = normals[:, truth.N_NORMAL + enc.N_NORMAL :]

        # --- sensors
        u_enc = enc.encoder_speeds(world.phi, phi_prev, dt, ne, scenario.encoders, t=t, last=u_enc)
        phi_prev = world.phi.copy()
        u_in, enc_bad = enc.check_speeds(u_enc, u_exp_mean, enc_tol)
        counts["implausible_encoder"] += active & np.any(enc_bad, axis=1)
        gnss_now = k % gnss_every == 0
        batch = None
        if gnss_now:
            meas_pose = history[0]
            dens = terrain.density(meas_pose[:, 0], meas_pose[:, 1])
            gstate, batch = gn.gnss_epoch(gstate, meas_pose, dens, t, ng, uniforms, scenario.gnss)
            counts["gnss_epochs"] += active
            fix_counts[np.arange(B), np.clip(batch.fix, 0, 4)] += active

        # --- estimation, per method
        nis_now = np.full(B, np.nan)
        fix_used[:] = False
        nis_dof = np.zeros(B)
        for g, (est, sl, _) in enumerate(groups):
            n_g = sl.stop - sl.start
            if states[g] is None:
                z0 = batch.z[sl] if batch is not None else np.full((n_g, 3), np.nan)
                xs, ys, hs, _ = path.sample(np.zeros(n_g))
                start = np.stack([xs, ys, hs], axis=-1)
                z0 = np.where(np.isfinite(z0), z0, start)
                states[g] = est.init(z0, batch.fix[sl] if batch is not None else None)
            else:
                states[g] = est.predict(states[g], u_in[sl], dt)
                if batch is not None:
                    sub = gn.GnssBatch(*(a[sl] for a in batch))
                    states[g], cnt = est.update(states[g], sub)
                    counts["rejected_position"][sl] += cnt.rejected_position & active[sl]
                    counts["rejected_heading"][sl] += cnt.rejected_heading & active[sl]
                    counts["invalid"][sl] += cnt.invalid & active[sl]
                    nis_now[sl] = cnt.nis
                    fix_used[sl] = sub.position_present() & ~cnt.rejected_position & ~cnt.invalid
                    nis_dof[sl] = cnt.dof
            x_hat[sl], P_hat[sl] = est.fused(states[g])
            mu_all[sl, : est.imm.n_models] = states[g].mu
            slip_hat[sl] = est.slip(states[g], u_cmd_last[sl])

        # --- one projection call for the estimate, the truth and (at epochs) the fix
        qs = [x_hat, world.pose]
        if batch is not None:
            has = batch.position_present()
            zq = np.where(np.isfinite(batch.z), batch.z, world.pose)
            qs.append(zq)
        q = np.concatenate(qs, axis=0)
        sg = np.concatenate([s_est, s_true] + ([s_true] if batch is not None else []))
        # progress per control period is <= 0.1 m at 2 m/s: a 3 m window suffices; the
        # projection falls back to a global search for anything farther
        pr = path.project(q[:, 0], q[:, 1], q[:, 2], s_guess=sg, window_back=1.0, window_ahead=2.0)
        pe = Projection(*(a[:B] for a in pr))
        pt = Projection(*(a[B : 2 * B] for a in pr))
        s_est = pe.s
        sig_lat = lateral_std(P_hat, pe.heading_p)
        prev_status = integ.status
        integ = ig.integrity_step(
            integ, t, sig_lat, fix_used, pe.e_y, pe.e_theta, scenario.integrity
        )
        safety["stops"] += active & (integ.status == ig.STOP) & (prev_status != ig.STOP)
        safety["slow_s"] += dt * (active & (integ.status == ig.SLOW))
        safety["stop_s"] += dt * (active & (integ.status == ig.STOP))
        v = np.where(active, v_ref * ig.speed_factor(integ.status, scenario.integrity), 0.0)
        for m, sl in zip(methods, slices, strict=True):
            if m.curvature_speed:
                v[sl] = curvature_speed_limit(v[sl], path, pe.s[sl], lim.max_yaw_rate)
        omega = np.zeros(B)
        for m, sl in zip(methods, slices, strict=True):
            inp = ControlInput(
                x_hat[sl],
                Projection(*(f[sl] for f in pe)),
                path,
                v[sl],
                sig_lat[sl],
                omega_prev[sl],
                dt,
                veh,
                lim,
            )
            omega[sl] = yaw_rate_command(m.controller, m.gains, inp)
        omega = limit_yaw_rate(omega * (v > 0), omega_prev, dt, lim)
        omega = np.where(active, omega, 0.0)
        omega_prev = omega
        comp = np.zeros((B, 3))
        for m, sl in zip(methods, slices, strict=True):
            if m.slip_compensation:
                comp[sl] = slip_hat[sl]
        u_cmd = sprocket_speeds(v, omega, veh, comp, lim)
        u_cmd = np.where(active[:, None], u_cmd, 0.0)
        u_cmd_last = u_cmd

        # --- errors against the truth (and against the GNSS fix, what a field test sees)
        s_true = pt.s
        in_path = s_true < length - 1e-6
        use = active & in_path
        acc["ey"].add(pt.e_y, use)
        dep = use & (np.abs(pt.e_y) > 0.5) & (integ.status == ig.GO)
        safety["departures"] += dep & ~departed
        departed = dep
        acc["eth"].add(pt.e_theta, use)
        ey_m = np.full(B, np.nan)
        if batch is not None:
            pm = Projection(*(a[2 * B :] for a in pr))
            ey_m = np.where(has, pm.e_y, np.nan)
            acc["ey_m"].add(ey_m, use & has)
            acc["eth_m"].add(pm.e_theta, use & has & np.isfinite(batch.z[:, 2]))

        if rec_b.size:
            z = batch.z if batch is not None else np.full((B, 3), np.nan)
            fx = batch.fix if batch is not None else np.full(B, -1)
            row = dict(
                t=np.full(B, t),
                x=world.pose[:, 0],
                y=world.pose[:, 1],
                theta=world.pose[:, 2],
                x_est=x_hat[:, 0],
                y_est=x_hat[:, 1],
                theta_est=x_hat[:, 2],
                sigma_lat=sig_lat,
                s=s_true,
                e_y=pt.e_y,
                e_theta=pt.e_theta,
                e_y_est=pe.e_y,
                omega_cmd=omega,
                u_left=u_cmd[:, 0],
                u_right=u_cmd[:, 1],
                slip_left=np.zeros(B),
                slip_right=np.zeros(B),
                slip_angle=np.zeros(B),
                slip_left_est=slip_hat[:, 0],
                slip_right_est=slip_hat[:, 1],
                slip_angle_est=slip_hat[:, 2],
                fix=fx.astype(float),
                z_x=z[:, 0],
                z_y=z[:, 1],
                z_theta=z[:, 2],
                e_y_measured=ey_m,
                active=active.astype(float),
                cov_xx=P_hat[:, 0, 0],
                cov_xy=P_hat[:, 0, 1],
                cov_yy=P_hat[:, 1, 1],
                cov_thth=P_hat[:, 2, 2],
                nis=nis_now,
                nis_dof=nis_dof,
                status=integ.status.astype(float),
            )
            for c in SERIES_CHANNELS:
                rec[c].append(np.asarray(row[c])[rec_b].copy())
            for i in range(M):
                r_i = est_of[i].imm.n_models
                rec_mu[i].append(mu_all[slices[i]][rec_idx, :r_i].copy())

        # --- end of the path: the estimate reached the end -> stop
        done = active & (s_est >= length - 0.05)
        finished_at = np.where(done, t, finished_at)
        active = active & ~done

        # --- world: apply last period's command, integrate one period
        world, slip_true = truth.advance(world, pending, dt, n_sub, nw, terrain, veh)
        u_exp_mean, u_exp_end = enc.expected_speeds(u_exp_end, pending, dt, n_sub, veh)
        pending = u_cmd
        if rec_b.size:
            rec["slip_left"][-1] = slip_true[rec_b, 0]
            rec["slip_right"][-1] = slip_true[rec_b, 1]
            rec["slip_angle"][-1] = slip_true[rec_b, 2]
        history = [*history[1:], world.pose.copy()]
        if progress is not None and k % 200 == 0:
            progress(k / n_steps)
        if not np.any(active):
            break

    runs: dict[str, MethodRun] = {}
    for i, m in enumerate(methods):
        trials = []
        for n in range(N):
            b = i * N + n
            lat_s = acc["ey"].result(b)
            head = acc["eth"].result(b)
            trials.append(
                dict(
                    seed=int(seeds[n]),
                    lateral=lat_s,
                    heading={kk: head[kk] for kk in ("mean", "std", "max")},
                    lateral_measured=acc["ey_m"].result(b),
                    heading_measured={
                        kk: acc["eth_m"].result(b)[kk] for kk in ("mean", "std", "max")
                    },
                    finished=bool(np.isfinite(finished_at[b])),
                    time_s=float(finished_at[b]) if np.isfinite(finished_at[b]) else float(t),
                    gnss=dict(
                        epochs=int(counts["gnss_epochs"][b]),
                        fix_types={FixType(f).key: int(fix_counts[b, f]) for f in range(5)},
                    ),
                    safety=dict(
                        departures=int(safety["departures"][b]),
                        stops=int(safety["stops"][b]),
                        slow_s=float(safety["slow_s"][b]),
                        stop_s=float(safety["stop_s"][b]),
                    ),
                    rejected=dict(
                        position=int(counts["rejected_position"][b]),
                        heading=int(counts["rejected_heading"][b]),
                        invalid=int(counts["invalid"][b]),
                        encoder=int(counts["implausible_encoder"][b]),
                    ),
                )
            )
        run = MethodRun(m, trials)
        if rec_b.size:
            for j, n in enumerate(rec_idx):
                col = i * len(rec_idx) + j
                data = {c: np.array([r[col] for r in rec[c]]) for c in SERIES_CHANNELS}
                mu = np.array([r[j] for r in rec_mu[i]])
                # up to the trial's own end, so that a series does not depend on its batch
                act = np.flatnonzero(data["active"] > 0)
                stop = act[-1] + 1 if act.size else 0
                data = {c: v[:stop] for c, v in data.items()}
                mu = mu[:stop]
                run.series[n] = TrialSeries(
                    m.name, n, int(seeds[n]), data, est_of[i].model_names, mu
                )
        runs[m.name] = run
    if progress is not None:
        progress(1.0)
    viol = (
        path.radius_violations(scenario.route.r_min)
        if scenario.route.kind in ("rows", "waypoints")
        else []
    )
    return LoopResult(scenario, path, list(seeds), runs, viol)
