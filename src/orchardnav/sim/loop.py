"""The closed loop: the simulated vehicle (world at 100 Hz, encoders at 20 Hz, GNSS at 10 Hz)
driven by the navigation pipeline the vehicle runs.

The simulator is a vehicle: each control period the world and its sensors produce exactly
what a vehicle's drivers deliver — encoder readings, GNSS epochs (position, heading, fix
type, the receiver's accuracy) — and one :class:`~orchardnav.navigation.pipeline.
NavigationPipeline` per method consumes them (encoders, then GNSS, then the command, as
on the vehicle) and returns the sprocket commands that drive the world, with one control
period of latency. Everything the navigator receives and sends is recorded for the trials
asked for (:class:`TrialSeries`), enough to replay it bit for bit (``run --bag``).

All trials of all methods step together as one batch for the world (index b = method * N
+ trial), so the world and the sensors are computed once per step for all of them; trial
n of every method draws from the same generator (seed + n): common random numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from orchardnav._types import Array
from orchardnav.kernels.backends import Backend
from orchardnav.metrics import AbsErrorAccumulator
from orchardnav.navigation.methods import Method, uses_gyro
from orchardnav.navigation.pipeline import CommandBatch, NavigationPipeline, PipelineParams
from orchardnav.paths.path import Path, Projection
from orchardnav.results import (
    ErrorStats,
    GnssCounts,
    HeadingStats,
    RejectedCounts,
    SafetyCounts,
    TrialResult,
)
from orchardnav.safety import integrity as ig
from orchardnav.sensors import encoders as enc
from orchardnav.sensors import gnss as gn
from orchardnav.sensors import gyro as gy
from orchardnav.sensors.fix import FixType
from orchardnav.sim.build import build_path
from orchardnav.sim.scenario import Scenario
from orchardnav.world import truth
from orchardnav.world.noise import DrawBlock, NamedNoise

#: The random-draw blocks of a trial that share its generator ``default_rng(seed)``, in
#: their historic column order (world/noise.py): published numbers depend on this layout.
#: A new consumer of random numbers is NOT appended here: it is given to ``NamedNoise`` as
#: an ``own`` block, with a generator of its own, so that no existing stream shifts.
SHARED_BLOCKS = (
    DrawBlock("world", n_normal=truth.N_NORMAL),
    DrawBlock("encoders", n_normal=enc.N_NORMAL),
    DrawBlock("gnss", n_normal=gn.N_NORMAL, n_uniform=gn.N_UNIFORM),
)

#: the gyro's draw block: its own generator (added after the shared blocks), drawn only
#: in runs with a method that fuses a gyro (every other run is unchanged, bit for bit)
GYRO_BLOCK = DrawBlock(gy.BLOCK_NAME, n_normal=gy.N_NORMAL)

#: channels of a recorded time series, in order (one row per control period)
SERIES_CHANNELS = (
    "t",
    # the truth
    "x",
    "y",
    "theta",
    "s",
    "e_y",
    "e_theta",
    "slip_left",
    "slip_right",
    "slip_angle",
    # what the navigator received: encoder reading, GNSS epoch (fix -1: none this period)
    "enc_left",
    "enc_right",
    "fix",
    "z_x",
    "z_y",
    "z_theta",
    "h_acc",
    "heading_acc",
    # what it computed and sent
    "x_est",
    "y_est",
    "theta_est",
    "cov_xx",
    "cov_xy",
    "cov_yy",
    "cov_xth",
    "cov_yth",
    "cov_thth",
    "sigma_lat",
    "e_y_est",
    "e_theta_est",
    "s_est",
    "omega_cmd",
    "v_cmd",
    "u_left",
    "u_right",
    "slip_left_est",
    "slip_right_est",
    "slip_angle_est",
    "status",
    "reason",
    "nis",
    "nis_dof",
    # the field test's view: the lateral error of the fix
    "e_y_measured",
    "active",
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

    def csv_table(self, every: int = 1) -> tuple[str, Array]:
        """The CSV header line and the values: every channel, then the mode
        probabilities, of every ``every``-th control period from the first (rows 0,
        every, 2 every, ...: samples as recorded, none interpolated)."""
        cols = list(self.data) + [f"mu_{n}" for n in self.mode_names]
        mat = np.column_stack(
            [self.data[c][::every] for c in self.data] + [self.mode_probs[::every]]
        )
        return ",".join(cols), mat

    def to_csv(self, path: str, every: int = 1) -> None:
        """Write every channel and the mode probabilities as one CSV file (``.csv.gz``:
        gzip) of every ``every``-th control period (``io.series_csv.write_csv``)."""
        from orchardnav.io.series_csv import write_csv

        write_csv(path, *self.csv_table(every))


@dataclass
class MethodRun:
    """Per-trial statistics and recorded series of one method."""

    method: Method
    trials: list[TrialResult]
    series: dict[int, TrialSeries] = field(default_factory=dict)
    controller_stats: dict[str, float] | None = None


@dataclass
class LoopResult:
    """Everything a closed-loop run produced."""

    scenario: Scenario
    path: Path
    seeds: list[int]
    runs: dict[str, MethodRun]
    radius_violations: list[tuple[float, float, float]]


def pipeline_params(scenario: Scenario) -> PipelineParams:
    """The navigation pipeline's parameters for a scenario (speed, control period and what
    the navigator believes about the antenna)."""
    a = scenario.antenna
    return PipelineParams(
        speed=scenario.speed,
        control_period=1.0 / scenario.sim.control_hz,
        lever_arm=(a.lever_forward, a.lever_left),
        heading_offset=a.heading_offset,
    )


def make_pipeline(
    scenario: Scenario, method: Method, path: Path, n: int, backend: Backend | None = None
) -> NavigationPipeline:
    """The pipeline of ``method`` for n vehicles, configured as the scenario's navigator
    (``backend``: its numeric steps; None: the user's choice,
    ``NavigationPipeline.default_backend``)."""
    return NavigationPipeline(
        method,
        path,
        n,
        vehicle=scenario.vehicle,
        limits=scenario.limits,
        integrity=scenario.integrity,
        params=pipeline_params(scenario),
        backend=backend,
    )


class _Vehicles:
    """The simulated vehicles of a run: world, terrain and sensors for B = M x N trials."""

    def __init__(
        self, scenario: Scenario, path: Path, seeds: list[int], n_methods: int, backend: Backend,
        gyro: bool = False,
    ):  # fmt: skip
        sim = scenario.sim
        self.sc = scenario
        self.true_vehicle = scenario.truth_vehicle or scenario.vehicle
        self.dt = 1.0 / sim.control_hz
        self.n_sub = round(sim.world_hz / sim.control_hz)
        self.gnss_every = round(sim.control_hz / scenario.gnss.rate_hz)
        self.M, self.N = n_methods, len(seeds)
        self.terrain = truth.Terrain(scenario.terrain, scenario.canopy)
        self.noise = NamedNoise(seeds, SHARED_BLOCKS, own=(GYRO_BLOCK,) if gyro else ())
        init_n = self.noise.initial(3 + gn.N_INITIAL)
        init_u = self.noise.initial_uniform(self.terrain.n_uniform)
        ini = scenario.initial
        x0, y0, h0, _ = path.sample(np.zeros(self.N))
        lat = ini.lateral_offset + ini.sigma_lateral * init_n[:, 0]
        pose0 = np.stack(
            [
                x0 - lat * np.sin(h0),
                y0 + lat * np.cos(h0),
                h0 + ini.heading_offset + ini.sigma_heading * init_n[:, 1],
            ],
            axis=-1,
        )
        soil = self.terrain.draw_trial(init_u)
        self.world = truth.init_world(self.tile(pose0), self.tile(soil))
        self.gstate = gn.init_state(scenario.gnss, self.tile(init_n[:, 3 : 3 + gn.N_INITIAL]))
        lat_steps = round(scenario.gnss.latency / self.dt)
        self.history = [self.world.pose.copy()] * (lat_steps + 1)
        self.phi_prev = self.world.phi.copy()
        self.u_enc: Array | None = None
        self.pending = np.zeros((self.B, 2))  # command of the last period (one period latency)
        self.slip = np.zeros((self.B, 3))
        self.gyro: gy.GyroState | None = None  # the yaw-rate gyro (only when a method uses it)
        self.gyro_rate: Array | None = None  # its reading of the last period (B,) [rad/s]
        if gyro:
            g0 = self.tile(self.noise.initial_of(gy.BLOCK_NAME, gy.N_INITIAL))
            self.gyro = gy.GyroState(self.world.pose[:, 2], g0, scenario.gyro)
        sc = scenario
        self._steps = backend.vehicles(
            self.terrain, self.true_vehicle, sc.encoders, sc.gnss, self.dt, self.n_sub
        )  # the sensors' and the world's numeric steps

    @property
    def B(self) -> int:
        return self.M * self.N

    def tile(self, a: Array) -> Array:
        """``a`` (N, ...) repeated for the M methods (B, ...); one method: ``a`` itself."""
        return a if self.M == 1 else np.concatenate([a] * self.M, axis=0)

    def sense(
        self, k: int, active: Array | None = None
    ) -> tuple[float, Array, gn.GnssBatch | None, Array]:
        """The sensor outputs of control period k: time, encoder readings (B, 2), the GNSS
        epoch (or None) and the world normals for the period's integration. Only the seeds
        with a trial still driving (``active`` (B,), default all) draw new noise blocks:
        a finished trial's sensors are no longer read (its rows are stale)."""
        t = k * self.dt
        live = None
        if active is not None:  # a seed draws while one of its methods' trials drives
            live = active if self.M == 1 else active.reshape(self.M, self.N).any(axis=0)
        draws = self.noise.step(live)
        nw = self.tile(draws.normal("world"))
        ne = self.tile(draws.normal("encoders"))
        ng = self.tile(draws.normal("gnss"))
        uniforms = self.tile(draws.uniform("gnss"))
        w = self.world
        steps = self._steps
        u = steps.encoder_speeds(w.phi, self.phi_prev, ne)
        faults = self.sc.encoders.faults
        self.u_enc = enc.apply_faults(u, t, self.dt, faults, self.u_enc) if faults else u
        self.phi_prev = w.phi.copy()
        if self.gyro is not None:
            ngy = self.tile(draws.normal(gy.BLOCK_NAME))
            self.gyro_rate = gy.gyro_rates(self.gyro, w.pose[:, 2], self.dt, ngy, self.sc.gyro)
        batch = None
        if k % self.gnss_every == 0:
            meas_pose = self.history[0]
            dens = steps.density(meas_pose[:, 0], meas_pose[:, 1])
            self.gstate, batch = steps.gnss_epoch(self.gstate, meas_pose, dens, t, ng, uniforms)
        return t, self.u_enc, batch, nw

    def drive(self, u_cmd: Array, nw: Array, active: Array) -> None:
        """Apply last period's command, integrate one period; this period's is pending.
        Only the trials still driving (``active``) move: a finished trial's world is no
        longer observed (its statistics and series end with it), so it stays where it
        stopped (slip NaN) instead of costing a world step to the end of the batch."""
        if active.all():
            self.world, self.slip = self._advance(self.world, self.pending, nw)
        else:
            idx = np.flatnonzero(active)
            part = truth.WorldState(*(a[idx] for a in self.world))
            part, slip = self._advance(part, self.pending[idx], nw[idx])
            rows = zip(self.world, part, strict=True)
            self.world = truth.WorldState(*(_put(a, idx, b) for a, b in rows))
            self.slip = np.full((self.B, 3), np.nan)
            self.slip[idx] = slip
        self.pending = u_cmd
        self.history = [*self.history[1:], self.world.pose.copy()]

    def _advance(
        self, world: truth.WorldState, target: Array, nw: Array
    ) -> tuple[truth.WorldState, Array]:
        """``truth.advance`` of one control period (by the backend)."""
        return self._steps.advance(world, target, nw)


def _put(full: Array, idx: Array, part: Array) -> Array:
    """A copy of ``full`` with rows ``idx`` replaced by ``part``."""
    out = full.copy()
    out[idx] = part
    return out


def _span(*names: str) -> slice:
    """The rows of consecutive ``SERIES_CHANNELS`` ``names`` (checked: a reordering of the
    channels fails here, at import, not as silently shifted columns)."""
    i = SERIES_CHANNELS.index(names[0])
    assert SERIES_CHANNELS[i : i + len(names)] == names, names
    return slice(i, i + len(names))


_C_T, _C_ACTIVE = SERIES_CHANNELS.index("t"), SERIES_CHANNELS.index("active")
_C_POSE = _span("x", "y", "theta")
_C_PROJ = _span("s", "e_y", "e_theta")
_C_SLIP = _span("slip_left", "slip_right", "slip_angle")
_C_ENC = _span("enc_left", "enc_right")
_C_FIX = SERIES_CHANNELS.index("fix")
_C_Z = _span("z_x", "z_y", "z_theta")
_C_ACC = _span("h_acc", "heading_acc")
_C_XEST = _span("x_est", "y_est", "theta_est")
_C_COV = _span("cov_xx", "cov_xy", "cov_yy", "cov_xth", "cov_yth", "cov_thth")
_COV_I, _COV_J = np.array([0, 0, 1, 0, 1, 2]), np.array([0, 1, 1, 2, 2, 2])
_C_CMD = _span("sigma_lat", "e_y_est", "e_theta_est", "s_est", "omega_cmd", "v_cmd")
_C_U = _span("u_left", "u_right")
_C_SLIP_EST = _span("slip_left_est", "slip_right_est", "slip_angle_est")
_C_STATUS = _span("status", "reason")
_C_NIS = _span("nis", "nis_dof")
_C_EY_M = SERIES_CHANNELS.index("e_y_measured")


def _as_slice(idx: Array) -> slice | Array:
    """The increasing indices ``idx`` as a slice when they are consecutive (indexing with
    it gives views, not copies), else ``idx``."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


#: the groups of channels ``kernels.record_nb`` writes, by their first channel (in the
#: order of its group indices)
RECORD_GROUPS = (
    "t", "x", "s", "slip_left", "enc_left", "fix", "z_x", "h_acc", "x_est", "cov_xx",
    "sigma_lat", "u_left", "slip_left_est", "status", "nis", "e_y_measured", "active",
)  # fmt: skip
_RECORD_CH = np.array([SERIES_CHANNELS.index(c) for c in RECORD_GROUPS], dtype=np.int64)

#: the GNSS arrays the compiled recording reads in a period without an epoch (not read)
_NO_BATCH = gn.GnssBatch(
    np.zeros((1, 3)), np.zeros(1, dtype=np.int64), np.zeros(1), np.zeros(1),
    np.zeros(1, dtype=np.bool_),
)  # fmt: skip


class _Recorder:
    """Series of the trials asked for (all methods), one row per control period, written
    into buffers of ``capacity`` periods (grown by doubling past it): the channels
    (periods, channels, recorded vehicles) and each method's mode probabilities (periods,
    recorded trials, models). ``np.empty``: pages are used only as periods are written.
    Column ``i * len(idx) + j`` of a row is method i's recorded trial ``idx[j]``."""

    def __init__(
        self, record: set[int], M: int, N: int, pipes: list[NavigationPipeline], capacity: int,
        backend: Backend,
    ) -> None:  # fmt: skip
        self.idx = sorted(record)
        self.b = np.array([m * N + i for m in range(M) for i in self.idx], dtype=int)
        self.pipes, self.N = pipes, N
        r = len(self.idx)
        self._cols = [slice(i * r, (i + 1) * r) for i in range(M)]
        self._jidx = np.array(self.idx, dtype=np.intp)
        self._j = _as_slice(self._jidx)  # views where they can be
        self._b = _as_slice(self.b)
        self.k = 0  # periods recorded
        cap = max(int(capacity), 1) if self.b.size else 0
        self.buf = np.empty((cap, len(SERIES_CHANNELS), self.b.size))
        self.mu = [np.empty((cap, r, len(p.model_names))) for p in pipes]
        self._nb = backend.recorder()  # the compiled copies (None: reference)

    def __bool__(self) -> bool:
        return bool(self.b.size)

    def _grow(self) -> None:
        cap = 2 * self.buf.shape[0]
        self.buf = np.concatenate([self.buf, np.empty_like(self.buf)])[:cap]
        self.mu = [np.concatenate([m, np.empty_like(m)])[:cap] for m in self.mu]

    def add(
        self,
        t: float,
        pose: Array,
        u_enc: Array,
        batch: gn.GnssBatch | None,
        outs: list[CommandBatch],
        truth: tuple[Array, Array, Array],
        ey_m: Array,
        active: Array,
    ) -> None:
        """Write control period t's row: the true pose (B, 3) and its projection ``truth``
        (s, e_y, e_theta (B,)),
        the encoder readings (B, 2), the GNSS epoch (None: none this period), each
        method's command batch and estimate, the fix's lateral error ``ey_m`` (B,) and
        ``active`` (B,). The true slip follows with :meth:`set_slip`."""
        if self.k == self.buf.shape[0]:
            self._grow()
        if self._nb is not None:
            self._add_compiled(t, pose, u_enc, batch, outs, truth, ey_m, active)
            return
        row, b, j = self.buf[self.k], self._b, self._j
        row[_C_T] = t
        row[_C_POSE] = pose[b].T
        row[_C_PROJ] = (truth[0][b], truth[1][b], truth[2][b])
        row[_C_SLIP] = np.nan
        row[_C_ENC] = u_enc[b].T
        if batch is not None:
            row[_C_FIX] = np.where(batch.arrived[b], batch.fix[b], -1)
            row[_C_Z] = batch.z[b].T
            row[_C_ACC] = (batch.h_acc[b], batch.heading_acc[b])
        else:
            row[_C_FIX] = -1
            row[_C_Z] = np.nan
            row[_C_ACC] = np.nan
        for i, (p, o) in enumerate(zip(self.pipes, outs, strict=True)):
            r = row[:, self._cols[i]]  # a view: method i's recorded trials
            x, P, slip, mu = p.outputs(self._jidx)
            r[_C_XEST] = x.T
            r[_C_COV] = P[:, _COV_I, _COV_J].T
            pr = o.proj
            r[_C_CMD] = (o.sigma_lat[j], pr.e_y[j], pr.e_theta[j], pr.s[j], o.omega[j], o.v[j])
            r[_C_U] = o.u[j].T
            r[_C_SLIP_EST] = slip.T
            r[_C_STATUS] = (o.status[j], o.reason[j])
            if batch is not None:
                r[_C_NIS] = (p.last_nis[j], p.last_dof[j])
            else:
                r[_C_NIS] = ((np.nan,), (0.0,))
            self.mu[i][self.k] = mu
        row[_C_EY_M] = ey_m[b]
        row[_C_ACTIVE] = active[b]
        self.k += 1

    def _add_compiled(
        self, t: float, pose: Array, u_enc: Array, batch: gn.GnssBatch | None,
        outs: list[CommandBatch], truth: tuple[Array, Array, Array], ey_m: Array, active: Array,
    ) -> None:  # fmt: skip
        """:meth:`add` (the same arguments) by the compiled copies (``kernels.record_nb``)."""
        nb, ch = self._nb, _RECORD_CH
        row = self.buf[self.k]
        has = batch is not None
        gb = batch if batch is not None else _NO_BATCH
        nb.vehicles_row(
            row, ch, self.b, float(t), pose, *truth, u_enc, has, gb.arrived, gb.fix, gb.z,
            gb.h_acc, gb.heading_acc, ey_m, active,
        )  # fmt: skip
        j, r = self._jidx, self._jidx.size
        for i, (p, o) in enumerate(zip(self.pipes, outs, strict=True)):
            x, P, slip, mu = p.outputs(j)
            pr = o.proj
            nb.method_row(
                row, ch, i * r, j, x, P, o.sigma_lat, pr.e_y, pr.e_theta, pr.s, o.omega, o.v,
                o.u, slip, o.status, o.reason, has, p.last_nis, p.last_dof,
                self.mu[i][self.k], mu,
            )  # fmt: skip
        self.k += 1

    def set_slip(self, slip: Array) -> None:
        """The true slip (B, 3) of the period last written (known after the world step)."""
        self.buf[self.k - 1, _C_SLIP] = slip[self._b].T

    def series(self, i: int, m: Method, seeds: list[int]) -> dict[int, TrialSeries]:
        out = {}
        k = self.k
        for j, n in enumerate(self.idx):
            col = i * len(self.idx) + j
            data = {c: self.buf[:k, ch, col].copy() for ch, c in enumerate(SERIES_CHANNELS)}
            mu = self.mu[i][:k, j].copy()
            # up to the trial's own end, so that a series does not depend on its batch
            act = np.flatnonzero(data["active"] > 0)
            stop = act[-1] + 1 if act.size else 0
            data = {c: v[:stop] for c, v in data.items()}
            names = self.pipes[i].model_names
            out[n] = TrialSeries(m.name, n, int(seeds[n]), data, names, mu[:stop])
        return out


def control_periods(scenario: Scenario) -> int:
    """The control periods a run of ``scenario`` simulates at most: its duration, or the
    route's time limit (1.5 times the nominal time plus 30 s, at most ``max_time``)."""
    return _n_steps(scenario, build_path(scenario.route, scenario.source_dir))


def _n_steps(scenario: Scenario, path: Path) -> int:
    sim = scenario.sim
    dt = 1.0 / sim.control_hz
    if sim.duration > 0:
        t_end = sim.duration
    else:
        t_end = min(sim.max_time, 1.5 * path.length / scenario.speed + 30.0)
    return round(t_end / dt)


class StepObserver(Protocol):
    """Called once per control period after every navigator commanded (read-only view).

    ``pipes[i]`` is the pipeline of ``methods[i]`` (N vehicles; its estimator and state,
    ``pipes[i].estimator`` / ``pipes[i].state``); ``active`` (M N,) marks the trials still
    driving (index b = i N + n). Used by ``benchmarks/soak.py`` to watch the estimators'
    health without patching them.
    """

    def __call__(
        self, t: float, methods: list[Method], pipes: list[NavigationPipeline], active: Array
    ) -> None: ...


#: the error channels streamed per trial: e_y, e_theta against the truth and the fix's
ERROR_CHANNELS = ("ey", "eth", "ey_m", "eth_m")

#: the safety counts of a trial: path departures, stops, time slowed and stopped [s]
SAFETY_COUNTS = ("departures", "stops", "slow_s", "stop_s")


class _Stats:
    """The streamed per-trial statistics of B trials (errors, GNSS, safety, the end)."""

    def __init__(self, B: int):
        # |e_y|, |e_theta| against the truth, then against the GNSS fix: one (4, B) update
        self.errors = AbsErrorAccumulator((len(ERROR_CHANNELS), B))
        # the counts as rows of one array, updated in place (also by the compiled
        # scoring, kernels.score_nb): the four safety counts, then the GNSS epochs
        self.counts = np.zeros((len(SAFETY_COUNTS) + 1, B))
        self.safety = dict(zip(SAFETY_COUNTS, self.counts[: len(SAFETY_COUNTS)], strict=True))
        self.gnss_epochs = self.counts[len(SAFETY_COUNTS)]
        self.fix_counts = np.zeros((B, 5))
        self._rows = np.arange(B)
        self.finished_at = np.full(B, np.nan)
        self.departed = np.zeros(B, dtype=bool)
        self.prev_status = np.zeros(B, dtype=np.int64)

    def gnss(self, batch: gn.GnssBatch, active: Array) -> None:
        self.gnss_epochs += active
        self.fix_counts[self._rows, batch.fix.clip(0, 4)] += active

    def safety_step(
        self, pt: Projection, use: Array, active: Array, status: Array, at_end: Array, dt: float
    ) -> None:
        sf = self.safety
        dep = use & (np.abs(pt.e_y) > 0.5) & (status == ig.GO)
        sf["departures"] += dep & ~self.departed
        self.departed[...] = dep
        stop_now = active & (status == ig.STOP) & ~at_end
        sf["stops"] += stop_now & (self.prev_status != ig.STOP)
        sf["slow_s"] += dt * (active & (status == ig.SLOW))
        sf["stop_s"] += dt * stop_now
        self.prev_status[...] = np.where(active, status, self.prev_status)


@dataclass
class _Run:
    """Everything one closed-loop run carries from step to step."""

    scenario: Scenario
    methods: list[Method]
    seeds: list[int]
    path: Path
    n_steps: int
    veh: _Vehicles
    pipes: list[NavigationPipeline]
    slices: list[slice]
    rec: _Recorder
    stats: _Stats
    active: Array
    s_true: Array
    legs: tuple[Array, Array]  # the path's leg bounds (s_lo, s_hi) [m]
    observers: Sequence[StepObserver] = ()
    t: float = 0.0
    score: Any = None  # the compiled scoring (kernels.score), None: the numpy reference


def run_closed_loop(
    scenario: Scenario,
    methods: list[Method],
    seeds: list[int],
    record: set[int] | None = None,
    progress: Callable[[float], None] | None = None,
    *,
    observers: Sequence[StepObserver] = (),
    pipelines: Callable[[Scenario, Method, Path, int], Any] | None = None,
) -> LoopResult:
    """Run every method on every seed; record time series for trial indices in ``record``;
    call every ``observers`` entry after each control period (:class:`StepObserver`).
    ``pipelines``: builds each method's navigator instead of :func:`make_pipeline` (the
    software-in-the-loop vehicle: a stand-in whose navigator is a node in another process)."""
    run = _setup(scenario, methods, seeds, record, observers, pipelines)
    for k in range(run.n_steps):
        if not _step(run, k):
            break
        if progress is not None and k % 200 == 0:
            progress(k / run.n_steps)
    if progress is not None:
        progress(1.0)
    return _finish(run)


def _setup(
    scenario: Scenario,
    methods: list[Method],
    seeds: list[int],
    record: set[int] | None,
    observers: Sequence[StepObserver] = (),
    pipelines: Callable[[Scenario, Method, Path, int], Any] | None = None,
) -> _Run:
    """The path, the simulated vehicles, one pipeline per method, the recorder, the stats."""
    path = build_path(scenario.route, scenario.source_dir)
    M, N = len(methods), len(seeds)
    if pipelines is None:
        pipes = [make_pipeline(scenario, m, path, N) for m in methods]
    else:
        pipes = [pipelines(scenario, m, path, N) for m in methods]
    backend = world_backend(pipes)
    gyro = any(uses_gyro(m) for m in methods)
    veh = _Vehicles(scenario, path, list(seeds), M, backend, gyro=gyro)
    n_steps = _n_steps(scenario, path)
    return _Run(
        scenario=scenario,
        methods=list(methods),
        seeds=list(seeds),
        path=path,
        n_steps=n_steps,
        veh=veh,
        pipes=pipes,
        slices=[slice(i * N, (i + 1) * N) for i in range(M)],
        rec=_Recorder({i for i in (record or set()) if 0 <= i < N}, M, N, pipes, n_steps, backend),
        stats=_Stats(veh.B),
        active=np.ones(veh.B, dtype=bool),
        s_true=np.zeros(veh.B),
        legs=path.leg_bounds(),
        observers=tuple(observers),
        score=backend.score(path),  # None: ``_score``, the reference
    )


def world_backend(pipes: Sequence[Any]) -> Backend:
    """The numeric steps of the simulated world: its pipelines' backend (the first's; all
    are built alike), or, beside stand-ins of navigators that run elsewhere (``sim-vehicle``:
    no backend here), the one a pipeline built here would take."""
    got = getattr(pipes[0], "backend", None) if pipes else None
    return got if isinstance(got, Backend) else NavigationPipeline.default_backend()


def _navigate(run: _Run, t: float, u_enc: Array, batch: gn.GnssBatch | None) -> list[CommandBatch]:
    """The navigators: encoders, gyro (methods that fuse one), GNSS, command (what a
    vehicle's node does)."""
    outs: list[CommandBatch] = []
    active = run.active
    rate = run.veh.gyro_rate
    for m, pipe, sl in zip(run.methods, run.pipes, run.slices, strict=True):
        pipe.encoders(t, u_enc[sl], active[sl])
        if rate is not None and uses_gyro(m):
            pipe.imu(t, rate[sl], active[sl])
        if batch is not None:
            sub = gn.GnssBatch(*(a[sl] for a in batch))
            pipe.gnss(t, sub._replace(arrived=sub.arrived & active[sl]))
        outs.append(pipe.command(t, active[sl]))
    return outs


def _step(run: _Run, k: int) -> bool:
    """Control period k: sense, navigate, score against the truth, record, drive.
    Returns whether any trial is still driving."""
    veh, st = run.veh, run.stats
    B, dt = veh.B, veh.dt
    active = run.active
    t, u_enc, batch, nw = veh.sense(k, active)
    run.t = t
    outs = _navigate(run, t, u_enc, batch)
    for obs in run.observers:
        obs(t, run.methods, run.pipes, active)
    u_cmd = np.concatenate([o.u for o in outs])
    status = np.concatenate([o.status for o in outs])
    at_end = np.concatenate([o.at_end for o in outs])
    if run.score is not None:  # the compiled twin (orchardnav.kernels); _score: reference
        leg = np.concatenate([p.leg for p in run.pipes]) if run.legs[0].size > 1 else None
        proj, ey_m, still = run.score(
            t, dt, veh.world.pose, batch, run.s_true, leg, active,
            np.asarray(status, np.int64), np.asarray(at_end, np.bool_), st.errors.data,
            st.counts, st.departed, st.prev_status, st.fix_counts, st.finished_at,
        )  # fmt: skip
        truth = (proj[0, :B], proj[1, :B], proj[2, :B])
    else:
        truth, ey_m, still = _score(run, t, batch, status, at_end)
    run.s_true = truth[0]
    if run.rec:
        run.rec.add(t, veh.world.pose, u_enc, batch, outs, truth, ey_m, active)
    run.active = still
    veh.drive(u_cmd, nw, active)
    if run.rec:
        run.rec.set_slip(veh.slip)
    return bool(run.active.any())


def _score(
    run: _Run, t: float, batch: gn.GnssBatch | None, status: Array, at_end: Array
) -> tuple[tuple[Array, Array, Array], Array, Array]:
    """Score control period t against the truth: the GNSS counts, the projection of the
    true pose (and of the fix), the safety counts and the errors, the trials that reached
    the end. Returns the truth's projection (s, e_y, e_theta (B,)), the fix's lateral
    error (B,) and the trials still driving after t (B,)."""
    veh, path, st = run.veh, run.path, run.stats
    B, dt = veh.B, veh.dt
    active = run.active
    if batch is not None:
        st.gnss(batch, active)

    # --- errors against the truth (and against the GNSS fix, what a field test sees)
    qs = [veh.world.pose]
    if batch is not None:
        has = batch.position_present()
        qs.append(np.where(np.isfinite(batch.z), batch.z, veh.world.pose))
    q = np.concatenate(qs, axis=0)
    sg = np.concatenate([run.s_true] * len(qs))
    legs = {}
    leg_lo, leg_hi = run.legs
    n_legs = leg_lo.size
    if n_legs > 1:  # a route with pivots or cusps: the truth stays on its navigator's leg
        leg = np.minimum(np.concatenate([p.leg for p in run.pipes]), n_legs - 1)
        legs = dict(s_lo=np.tile(leg_lo[leg], len(qs)), s_hi=np.tile(leg_hi[leg], len(qs)))
    pr = _project_truth(path, q, sg, legs, np.concatenate([active] * len(qs)))
    pt = Projection(*(a[:B] for a in pr))
    use = active & (pt.s < path.length - 1e-6)
    st.safety_step(pt, use, active, status, at_end, dt)
    if batch is not None:
        pm = Projection(*(a[B:] for a in pr))
        ey_m = np.where(has, pm.e_y, np.nan)
        use_m = use & has
        errors = np.array([pt.e_y, pt.e_theta, ey_m, pm.e_theta])
        masks = np.array([use, use, use_m, use_m & np.isfinite(batch.z[:, 2])])
        st.errors.add(errors, masks)
    else:
        ey_m = np.full(B, np.nan)
        st.errors.add(np.array([pt.e_y, pt.e_theta, ey_m, ey_m]), use)

    # --- the end of the path: the estimate reached the end -> stopped, finished
    done = active & at_end
    st.finished_at[...] = np.where(done, t, st.finished_at)
    return (pt.s, pt.e_y, pt.e_theta), ey_m, active & ~done


def _project_truth(
    path: Path, q: Array, sg: Array, legs: dict[str, Array], rows: Array
) -> Projection:
    """The truth (and fix) poses q (K, 3) projected onto the path with the hints sg, for
    the ``rows`` of trials still driving; the other rows are NaN (index 0): a finished
    trial's errors are no longer scored, and each row's projection does not depend on the
    others, so the driving trials' results are the same as with every row projected."""
    if rows.all():
        return path.project(
            q[:, 0], q[:, 1], q[:, 2], s_guess=sg, window_back=1.0, window_ahead=2.0, **legs
        )
    idx = np.flatnonzero(rows)
    sub = {k: v[idx] for k, v in legs.items()}
    part = path.project(
        q[idx, 0], q[idx, 1], q[idx, 2], s_guess=sg[idx], window_back=1.0, window_ahead=2.0,
        **sub,
    )  # fmt: skip
    out = []
    for a in part:
        full = np.zeros(rows.size, a.dtype) if a.dtype.kind != "f" else np.full(rows.size, np.nan)
        full[idx] = a
        out.append(full)
    return Projection(*out)


def _finish(run: _Run) -> LoopResult:
    """Per-trial results and recorded series of every method."""
    N = len(run.seeds)
    runs: dict[str, MethodRun] = {}
    for i, (m, pipe) in enumerate(zip(run.methods, run.pipes, strict=True)):
        trials = [_trial(i * N + n, n, run.seeds, run.stats, run.t, pipe) for n in range(N)]
        mr = MethodRun(m, trials, controller_stats=pipe.controller_stats())
        if run.rec:
            mr.series = run.rec.series(i, m, run.seeds)
        runs[m.name] = mr
    sc = run.scenario
    viol = (
        run.path.radius_violations(sc.route.r_min) if sc.route.kind in ("rows", "waypoints") else []
    )
    return LoopResult(sc, run.path, run.seeds, runs, viol)


def _trial(
    b: int, n: int, seeds: list[int], st: _Stats, t_last: float, pipe: NavigationPipeline
) -> TrialResult:
    """The statistics of trial n (batch index b) of one method."""
    finished_at, safety = st.finished_at, st.safety
    gnss_epochs, fix_counts = st.gnss_epochs, st.fix_counts
    err = {name: st.errors.result((k, b)) for k, name in enumerate(ERROR_CHANNELS)}
    head, head_m = err["eth"], err["eth_m"]
    c = {k: int(v[n]) for k, v in pipe.counters.items()}
    fin = bool(np.isfinite(finished_at[b]))
    return TrialResult(
        seed=int(seeds[n]),
        lateral=ErrorStats.from_dict(err["ey"]),
        heading=HeadingStats.of(head),
        lateral_measured=ErrorStats.from_dict(err["ey_m"]),
        heading_measured=HeadingStats.of(head_m),
        finished=fin,
        time_s=float(finished_at[b]) if fin else float(t_last),
        gnss=GnssCounts(
            epochs=int(gnss_epochs[b]),
            fix_types={FixType(f).key: int(fix_counts[b, f]) for f in range(5)},
        ),
        safety=SafetyCounts(
            departures=int(safety["departures"][b]),
            stops=int(safety["stops"][b]),
            slow_s=float(safety["slow_s"][b]),
            stop_s=float(safety["stop_s"][b]),
        ),
        rejected=RejectedCounts(
            position=c["gated_position"],
            heading=c["gated_heading"],
            invalid=c["non_finite"],
            encoder=c["implausible_encoder"],
        ),
    )
