"""The navigation pipeline: one batched step that the simulator and the vehicle both run.

A :class:`NavigationPipeline` owns everything per vehicle that navigation needs between
inputs — estimator state, filter time, the held encoder reading, the path-projection hint,
the integrity monitor, the controller's memory (MPC warm starts), the commands issued and
the drive model of the encoder check — for N vehicles of one method (N = 1 on a vehicle,
N trials in a Monte Carlo run). Three events feed it, each batched with a mask of the
vehicles it concerns:

``encoders(t, u, arrived)``
    sprocket speeds [rad/s] measured at t. A reading is the mean speed since the previous
    reading (differenced counts), so the estimate is predicted from the filter time to t
    *with this reading*; it is then held as the input until the next one. Before use it
    is checked against the drive model's response to the commands this pipeline issued
    (first-order lag, rate limit, saturation, ``drive_latency``): one implausible side is
    a sensor fault and is replaced by the model (counted); both sides implausible means
    the drive is not following the commands (e-stop, manual driving, stall), and the
    readings are trusted. Without a command issued yet the check is off.
``imu(t, rate)``
    a yaw-rate gyro reading [rad/s] at t: the mean rate since the previous reading (as an
    encoder reading is). Predicted to t with the held encoder reading, then fused (gated)
    by estimators that have a gyro (``update_gyro``: method ``proposed+imu``); every other
    method ignores it.
``gnss(t, batch)``
    a GNSS epoch at t: predicted to t with the held reading, then a (partial, gated,
    fix-aware) update. An epoch up to ``late_tolerance`` older than the filter time is
    applied at the filter time (receiver latency); older ones are out of order. The first
    valid fix starts the filter (heading from the receiver, else the path's direction).
``command(t)``
    predicts to t, projects the fused estimate onto the path (windowed around the last
    projection), runs the integrity monitor, the speed (integrity factor, curvature speed
    limit), the controller, the yaw-rate limits and the sprocket mapping (slip
    compensation with the slip estimated for the held reading). No estimate, the end of
    the path or an integrity STOP give exactly zero on both tracks (no rate-limited
    unwinding of the yaw rate, so a stopped vehicle never counter-rotates its tracks).

Events for one time stamp are applied in the order encoders, imu, GNSS, command (the simulator
does so; replay sorts recorded inputs the same way). Time stamps are float seconds, the
caller's clock; nothing reads a wall clock. Inputs that are not finite, out of order or
duplicated are rejected and counted (:attr:`NavigationPipeline.counters`), never raised;
every command is finite.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field
from pydantic.dataclasses import dataclass

from orchardnav._types import Array, BoolArray
from orchardnav.control import traction as tc
from orchardnav.control.registry import (
    USES_SLIP,
    ControlInput,
    make_memory,
    yaw_rate_command,
)
from orchardnav.control.tracks import (
    CommandLimits,
    limit_yaw_rate,
    sprocket_speeds,
)
from orchardnav.estimation.registry import make_estimator
from orchardnav.estimation.tracked import lateral_std
from orchardnav.geometry.angles import wrap_angle
from orchardnav.geometry.polygon import check_polygon, signed_margin
from orchardnav.kernels.backends import Backend, kernel_array, select
from orchardnav.navigation.drive import DriveModel
from orchardnav.navigation.events import ReferenceEvents, advance_checks, stale
from orchardnav.navigation.methods import Method
from orchardnav.paths.path import Path, Projection
from orchardnav.safety import integrity as ig
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.vehicle.params import TrackedVehicleParams

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]

#: counters kept per vehicle (the rejected or replaced inputs, by reason)
COUNTER_NAMES = (
    "out_of_order",
    "duplicate",
    "non_finite",
    "gated_position",
    "gated_heading",
    "implausible_encoder",
    "time_jump",
    "gated_gyro",
)
_CMD_HISTORY = 4  # commands remembered for the drive model of the encoder check


@dataclass(config=ConfigDict(extra="forbid", frozen=True))
class PipelineParams:
    """How the pipeline runs (one set of defaults for the simulator and the vehicle).

    Attributes:
        speed: cruise speed [m/s].
        control_period: nominal time between commands [s] (the first command's rate-limit
            interval and the MPC's model; later commands use the actual interval).
        max_step: longest single prediction step [s]; longer intervals are split.
        late_tolerance: a GNSS epoch up to this much older than the filter time [s] is
            applied at the filter time; older ones are out of order.
        max_gap: a forward jump of the time stamps longer than this [s] is not
            dead-reckoned: the estimate is dropped (``time_jump``) until the next fix.
        drive_latency: command-to-drive latency the encoder check assumes [s].
        end_margin: the vehicle stops when the estimate is this close to the end [m].
        window_back, window_ahead: projection search window about the last projection [m]
            (a global search takes over for anything farther, see ``Path.project``).
        lever_arm: the GNSS antenna's position ahead of and left of the vehicle's
            reference point (forward, left) [m]; fixes are moved to the reference point.
        heading_offset: dual-antenna mounting offset [rad] added to the receiver's heading
            (specification §1); ``orchardnav calibrate`` measures both.
        pivot_yaw_rate, pivot_gain, pivot_tolerance: a pivot (turn in place, a heading jump
            of the path) is driven at v = 0 with yaw rate clip(gain x heading error,
            +/- pivot_yaw_rate) [rad/s, 1/s] until the error is below the tolerance [rad].
        stop_decel, creep_speed: before a pivot or a cusp the speed is limited to
            max(creep_speed, sqrt(2 stop_decel d)) at distance d [m] from it [m/s^2, m/s].
        geofence_clearance, geofence_sigma: with a geofence the vehicle stops (reason
            ``geofence``) when its estimated position is less than clearance [m] plus
            geofence_sigma x the lateral standard deviation inside the polygon.
        resume_heading: with ``resume``, the start searches the route for the nearest
            sample whose vehicle heading is within this angle [rad] of the vehicle's.
    """

    speed: Annotated[float, Field(gt=0, le=5)] = 1.0
    control_period: Annotated[float, Field(gt=0, le=1)] = 0.05
    max_step: Annotated[float, Field(gt=0, le=1)] = 0.05
    late_tolerance: NonNeg = 0.1
    max_gap: Pos = 2.0
    drive_latency: NonNeg = 0.05
    end_margin: NonNeg = 0.05
    window_back: Pos = 1.0
    window_ahead: Pos = 2.0
    lever_arm: tuple[float, float] = (0.0, 0.0)
    heading_offset: Annotated[float, Field(ge=-3.15, le=3.15)] = 0.0
    pivot_yaw_rate: Pos = 0.5
    pivot_gain: Pos = 2.0
    pivot_tolerance: Pos = 0.03
    stop_decel: Pos = 0.5
    creep_speed: Pos = 0.15
    geofence_clearance: NonNeg = 0.0
    geofence_sigma: NonNeg = 3.0
    resume_heading: Annotated[float, Field(gt=0, le=3.1416)] = 0.785


class CommandBatch(NamedTuple):
    """What :meth:`NavigationPipeline.command` returns for N vehicles."""

    u: Array  # (N, 2) sprocket command [left, right] [rad/s]
    v: Array  # (N,) speed command [m/s]
    omega: Array  # (N,) yaw-rate command [rad/s]
    proj: Projection  # the fused estimate projected onto the path (NaN without estimate)
    sigma_lat: Array  # (N,) lateral std of the estimate [m]
    status: NDArray[np.int64]  # (N,) integrity GO/SLOW/STOP (STOP without estimate or at end)
    reason: NDArray[np.int64]  # (N,) integrity reason bits
    has_estimate: BoolArray  # (N,)
    at_end: BoolArray  # (N,) the estimate reached the end of the path


class NavigationPipeline:
    """Estimator + integrity + controller state and step for N vehicles of one method.

    Args:
        method: the estimator/controller combination.
        path: the reference path, or None to estimate only (commands are then zero and
            a filter without a receiver heading starts at ``default_heading``).
        n: number of vehicles.
        vehicle, limits, integrity, params: chassis, command limits, integrity monitor and
            pipeline parameters (defaults when None).
        drive_model: the encoder check's drive model (``navigation.drive``; default
            nominal values, never the simulated world's actuator).
        boundary: geofence, an ENU polygon (K, 2) [m]; leaving it (less than the clearance
            inside, see ``PipelineParams``) stops the vehicle for good (integrity reason
            ``geofence``; a new pipeline is needed to drive again). Default: the path's
            own ``geofence``.
        resume: start from the route sample nearest the vehicle whose heading agrees with
            the vehicle's (within ``params.resume_heading``) instead of the plain nearest
            point; after a loss of the estimate, continue where it stopped.

    Paths with stops (``Path.stops``) are driven leg by leg: the projection stays on the
    leg the vehicle is on; reaching a pivot the vehicle turns in place (v = 0) to the next
    leg's heading; reaching a cusp it changes direction. On a reverse leg the controller
    sees the mirrored problem (the vehicle's heading + pi, errors in the direction of
    travel, a positive speed) and the speed command is negated, so every registered
    controller drives reverse segments unchanged.

    With the compiled kernels the events update the pipeline's own arrays in place
    (``t_filter``, ``has_estimate``, ``s_hint``, ``u``, the estimator state, the
    counters): copy what you keep across events. What the methods return (commands,
    projections, ``fused()``) is always new.
    """

    def __init__(
        self,
        method: Method,
        path: Path | None,
        n: int = 1,
        vehicle: TrackedVehicleParams | None = None,
        limits: CommandLimits | None = None,
        integrity: ig.IntegrityParams | None = None,
        params: PipelineParams | None = None,
        drive_model: DriveModel | None = None,
        boundary: NDArray[np.float64] | None = None,
        resume: bool = False,
        backend: Backend | None = None,
    ) -> None:
        # the numeric steps (kernels.backends): chosen here, once (None: the user's choice)
        self.backend = backend if backend is not None else self.default_backend()
        self.method = method
        self.path = None if path is None else self.backend.path(path)
        self.n = int(n)
        self.vehicle = vehicle or TrackedVehicleParams()
        self.limits = limits or CommandLimits()
        self.integrity = integrity or ig.IntegrityParams()
        self.params = params or PipelineParams()
        self.drive_model = drive_model or DriveModel()
        over = {
            k: getattr(method.gains, k, None) for k in ("stop_sigma3", "slow_sigma3")
        }  # method-level thresholds (proposed+slip's gains), never above SIGMA3_CAP
        over = {k: float(v) for k, v in over.items() if v is not None}
        if over:
            self.integrity = dataclasses.replace(self.integrity, **over)
        if not method.integrity_speed:  # the monitor still stops; it does not slow down
            self.integrity = dataclasses.replace(self.integrity, slow_speed_factor=1.0)
        self.estimator = self.backend.estimator(make_estimator(method.estimator, self.vehicle))
        n = self.n
        self.state: Any = None  # the estimator's state; rows of vehicles without estimate: unused
        self.has_estimate = np.zeros(n, dtype=bool)
        self.t_filter = np.full(n, np.nan)  # time of the estimate [s] (NaN: none yet)
        self.t_enc = np.full(n, -np.inf)  # last accepted encoder reading [s]
        self.t_gnss = np.full(n, -np.inf)  # last GNSS epoch taken [s]
        self.t_imu = np.full(n, -np.inf)  # last gyro reading taken [s]
        self.has_gyro = hasattr(self.estimator, "update_gyro")
        self.t_cmd = np.full(n, np.nan)  # last command [s]
        self.u = np.zeros((n, 2))  # held encoder reading [rad/s]
        self.s_hint = np.full(n, np.nan)  # last projection [m] (NaN: global search)
        self.integ = ig.init_integrity(n)
        self.fix_used = np.zeros(n, dtype=bool)  # a fix was accepted since the last command
        self.omega_prev = np.zeros(n)
        self.v_prev = np.zeros(n)  # last speed command magnitude [m/s] (traction control)
        self.th_prev = np.full(n, np.nan)  # heading estimate at the last command [rad]
        self.w_hat = np.zeros(n)  # low-passed estimated yaw rate [rad/s]
        self.drive = np.zeros((n, 2))  # drive model's sprocket speeds [rad/s]
        self.cmd_t = np.full((n, _CMD_HISTORY), np.nan)  # newest last
        self.cmd_u = np.zeros((n, _CMD_HISTORY, 2))
        self.last_nis = np.full(n, np.nan)
        self.last_dof = np.zeros(n)
        # the counters, one row per name; ``counters`` holds views of the rows (added to in
        # place, here and by the compiled events)
        self._counts = np.zeros((len(COUNTER_NAMES), n), dtype=np.int64)
        self.counters = {k: self._counts[i] for i, k in enumerate(COUNTER_NAMES)}
        self.default_heading = np.zeros(n)  # [rad] start heading without receiver or path
        self.resume = bool(resume)
        self._fence_from_path = boundary is None  # the path's geofence (set_path swaps it)
        if boundary is None and path is not None:
            boundary = path.geofence
        self.boundary = None if boundary is None else check_polygon(boundary, "geofence")
        self.fenced = np.zeros(n, dtype=bool)  # left the geofence: stopped for good
        self.leg = np.zeros(n, dtype=np.intp)  # leg of a path with stops
        self.pivoting = np.zeros(n, dtype=bool)  # turning in place at the end of the leg
        self.s_last = np.full(n, np.nan)  # last progress [m], kept across a lost estimate
        self._ctrl: tuple[Path, Array] | None = None  # the controller's view of the legs
        self._command: Any = None  # the backend's whole command (False: none; None: not made)
        self._steps: Any = None  # the backend's event steps (made at the first event)
        self._all = np.ones(n, dtype=bool)  # every vehicle (the events' default; never written)
        self._drive_expected = self.backend.drive_expected(self)
        self._track_command = self.backend.track_command(self)
        self._integrity_step = self.backend.integrity_step
        self._speed_factor = self.backend.speed_factor
        self._speed_limit = self.backend.curvature_speed_limit
        self._improved_stanley = self.backend.improved_stanley  # the controllers' step
        self.memory = make_memory(
            method.controller, method.gains, n, self.params.control_period, self.vehicle,
            self.limits,
        )  # fmt: skip

    @staticmethod
    def default_backend() -> Backend:
        """The backend of a pipeline built without one: the user's choice
        (``kernels.backends.select``: ``ORCHARDNAV_KERNELS``). The one place a backend is
        chosen; the simulated world runs on its pipelines' (``sim.loop``)."""
        return select()

    # ------------------------------------------------------------------ helpers
    @property
    def model_names(self) -> list[str]:
        return self.estimator.model_names

    def _count(self, name: str, mask: BoolArray) -> None:
        if mask.any():  # most events count nothing: skip the in-place add
            self.counters[name] += mask

    def _advance(self, t: Array, mask: BoolArray, u: Array) -> BoolArray:
        """Predict the estimate of the vehicles in ``mask`` to t with input u; returns the
        vehicles whose time moved to t (the others were out of order and are counted)."""
        p = self.params
        a = advance_checks(t, mask, self.t_filter, self.has_estimate, p.max_gap, p.max_step)
        self._count("out_of_order", a.back)
        if a.jump.any():  # do not dead-reckon across a long jump: drop the estimate
            self.has_estimate = a.has_estimate
            self.s_hint = np.where(a.jump, np.nan, self.s_hint)
            self._count("time_jump", a.jump)
        self._predict(a.go, a.dt, u, a.k_all)
        self.t_filter = np.where(a.ok, t, self.t_filter)
        return a.ok

    def _predict(self, go: BoolArray, dt: Array, u: Array, k_all: int) -> None:
        """Predict the estimate of the vehicles ``go`` over dt (N,) [s] with input u, in
        steps of at most ``max_step``: ``k_all`` > 0 steps when every vehicle predicts
        over one interval (one call per step), else by groups of one interval."""
        if k_all > 0:
            h = float(dt[0]) / k_all
            for _ in range(k_all):
                self.state = self.estimator.predict(self.state, u, h)
        elif go.any():
            self._predict_rows(go, dt, u)

    def _predict_rows(self, go: BoolArray, dt: Array, u: Array) -> None:
        """:meth:`_predict` of vehicles with different intervals (those with one interval
        together)."""
        assert self.state is not None
        steps = np.ceil(dt / self.params.max_step - 1e-9).astype(int)
        dts = dt[go]  # one interval for all (the common case): no sort
        vals = dts[:1] if (dts == dts[0]).all() else np.unique(dts)
        for val in vals:
            sel = go & (dt == val)
            k = int(steps[sel][0])
            h = float(val) / k
            if sel.all():
                for _ in range(k):
                    self.state = self.estimator.predict(self.state, u, h)
            else:
                idx = np.flatnonzero(sel)
                part = self.estimator.take(self.state, idx)
                for _ in range(k):
                    part = self.estimator.predict(part, u[idx], h)
                self.state = self.estimator.put(self.state, idx, part)

    def _drive_expected_reference(self, t0: Array, t1: Array, sel: BoolArray) -> Array:
        """Drive model's mean sprocket speeds over [t0, t1] for the vehicles in ``sel``,
        from the commands issued (``drive_latency``); updates the model state (the numpy
        reference of ``_drive_expected``, the backend's step)."""
        idx = np.flatnonzero(sel)
        h = t1[idx] - t0[idx]
        eff = self.cmd_t[idx] + self.params.drive_latency  # when each command takes effect
        n_sub = self.drive_model.substeps(h)

        omega0 = self.drive[idx]
        start = self._targets(idx, t0[idx])
        changes = np.isfinite(eff) & (eff > t0[idx, None] + 1e-9) & (eff < t1[idx, None] - 1e-9)
        mean = np.empty((idx.size, 2))
        end = np.empty((idx.size, 2))
        for k in np.unique(n_sub):
            g = n_sub == k
            const = g & ~changes.any(axis=1)
            if const.any():
                for hv in np.unique(h[const]):
                    c = const & (h == hv)
                    seq = self.drive_model.response(omega0[c], start[c], float(hv), int(k))
                    mean[c], end[c] = seq.mean(axis=1), seq[:, -1]
            var = g & ~const
            for i in np.flatnonzero(var):  # a command took effect inside the interval
                om = omega0[i : i + 1]
                step = h[i] / k
                acc = np.zeros((1, 2))
                for j in range(k):
                    tgt = self._targets(idx[i : i + 1], t0[idx[i : i + 1]] + j * step)
                    om = self.drive_model.response(om, tgt, step, 1)[:, -1]
                    acc += om
                mean[i], end[i] = acc[0] / k, om[0]
        self.drive[idx] = end
        return mean

    def _targets(self, rows: NDArray[np.intp], tau: Array) -> Array:
        """The command in effect at times tau (len(rows),) for the vehicles ``rows``: the
        newest one issued at least ``drive_latency`` before (zero before the first)."""
        eff = self.cmd_t[rows] + self.params.drive_latency
        on = np.isfinite(eff) & (eff <= tau[:, None] + 1e-9)
        j = np.where(on.any(axis=1), _CMD_HISTORY - 1 - np.argmax(on[:, ::-1], axis=1), -1)
        got = self.cmd_u[rows, np.maximum(j, 0)]
        return np.where((j >= 0)[:, None], got, 0.0)

    # ------------------------------------------------------------------ events
    def _event_steps(self) -> Any:
        """The backend's event steps of this pipeline (``navigation.events``; made at the
        first event, from ``params``, the method and the drive model)."""
        if self._steps is None:
            self._steps = self.backend.events(self) or ReferenceEvents(self)
        return self._steps

    def _event_done(
        self, counted: bool, cnt: Array, jump: BoolArray, hes: BoolArray, go: BoolArray,
        dt: Array, u: Array, k_all: int,
    ) -> None:  # fmt: skip
        """What both events do after their checks: count, drop the estimates of a time
        jump, predict the vehicles that go."""
        if counted:
            # the steps count the events' counters: every name but the gyro's (last)
            for name, c in zip(COUNTER_NAMES, cnt, strict=False):
                self._count(name, c)
        if jump.any():
            self.has_estimate = hes
            self.s_hint = np.where(jump, np.nan, self.s_hint)
        self._predict(go, dt, u, k_all)

    def encoders(self, t: float | Array, u: Array, arrived: BoolArray | None = None) -> BoolArray:
        """Sprocket speeds u (N, 2) [rad/s] measured at t [s] (scalar or (N,)) for the
        vehicles in ``arrived`` (default all). Returns the readings accepted."""
        n = self.n
        t = kernel_array(_times(t, n), float)
        u = kernel_array(np.asarray(u, dtype=float).reshape(n, 2), float)
        m = self._all if arrived is None else kernel_array(arrived, np.bool_)
        ev = self._event_steps()
        if ev.encoder_step is not None and self.state is not None:  # the whole event
            return ev.encoder_step(t, u, m)
        uo, ok, go, dt, k_all, cnt, counted, hes, jump, tf, uh, te = ev.encoder_event(t, u, m)
        self._event_done(counted, cnt, jump, hes, go, dt, uo, k_all)
        self.t_filter, self.u, self.t_enc = tf, uh, te
        return ok

    def imu(
        self, t: float | Array, rate: float | Array, arrived: BoolArray | None = None
    ) -> BoolArray:
        """Yaw-rate gyro readings ``rate`` (N,) [rad/s] (the mean over the interval since
        the previous reading) at t [s] for the vehicles in ``arrived`` (default all).
        Returns the readings fused (always none for a method without a gyro: it ignores
        them). Non-finite, duplicate and out-of-order readings are rejected and counted;
        gated ones are counted as ``gated_gyro``."""
        n = self.n
        if not self.has_gyro:
            return np.zeros(n, dtype=bool)
        t = _times(t, n)
        rate = np.broadcast_to(np.asarray(rate, dtype=float), (n,))
        m = np.ones(n, dtype=bool) if arrived is None else np.asarray(arrived, dtype=bool)
        bad = m & ~(np.isfinite(t) & np.isfinite(rate))
        self._count("non_finite", bad)
        m = m & ~bad
        m = m & ~stale(t, self.t_imu, m, self._counts)
        ok = self._advance(t, m, self.u)
        # the interval the reading averages over: since the previous one (the control
        # period for the first), bounded
        prev = self.t_imu
        dt = np.where(np.isfinite(prev), t - np.where(np.isfinite(prev), prev, t), 0.0)
        dt = np.where(dt > 0, dt, self.params.control_period)
        dt = np.clip(dt, 1e-3, self.params.max_gap)
        self.t_imu = np.where(ok, t, self.t_imu)
        use = ok & self.has_estimate
        if not use.any():
            return np.zeros(n, dtype=bool)
        assert self.state is not None
        self.state, rej = self.estimator.update_gyro(  # type: ignore[attr-defined]
            self.state, np.where(use, rate, 0.0), self.u, dt, use
        )
        self._count("gated_gyro", rej)
        return use & ~rej

    def gnss(self, t: float | Array, batch: GnssBatch) -> BoolArray:
        """A GNSS epoch at t [s] for the vehicles where ``batch.arrived``. Returns the
        vehicles whose position was used (not gated, valid)."""
        t = kernel_array(_times(t, self.n), float)
        ev = self._event_steps()
        if ev.gnss_step is not None and self.state is not None:  # one call but for starts
            used, start, a_start, z_ref = ev.gnss_step(t, batch)
            used = self._gnss_start(used, start, a_start, batch._replace(z=z_ref))
            self.fix_used = self.fix_used | used  # a new array: results handed out stay
            return used
        _, ok, go, dt, k_all, cnt, counted, hes, jump, tf, tg = ev.gnss_event(t, batch.arrived)
        self._event_done(counted, cnt, jump, hes, go, dt, self.u, k_all)
        self.t_filter = tf
        batch = self._to_reference_point(batch)
        self.t_gnss = tg
        n = self.n
        self.last_nis = np.full(n, np.nan)
        self.last_dof = np.zeros(n)
        pos_ok, invalid, start, upd, a_inv, a_start, a_upd = ev.gnss_masks(ok, batch)
        if a_inv:
            self._count("non_finite", invalid)
        used = self._gnss_start(np.zeros(n, dtype=bool), start, a_start, batch)
        if a_upd:
            assert self.state is not None
            sub = batch._replace(arrived=batch.arrived & upd)
            self.state, cnt_u = self.estimator.update(self.state, sub)
            self._count("gated_position", upd & cnt_u.rejected_position)
            self._count("gated_heading", upd & cnt_u.rejected_heading)
            used = used | (upd & pos_ok & ~cnt_u.rejected_position & ~cnt_u.invalid)
            self.last_nis = np.where(upd, cnt_u.nis, np.nan)
            self.last_dof = np.where(upd, cnt_u.dof, 0.0)
        self.fix_used = self.fix_used | used  # a new array: results handed out stay
        return used

    def _gnss_start(
        self, used: BoolArray, start: BoolArray, a_start: bool, batch: GnssBatch
    ) -> BoolArray:
        """Start the filters of ``start`` (``a_start``: any) at the fixes of ``batch`` (at
        the reference point); returns ``used`` with the started vehicles."""
        if a_start:
            self._start(start, batch)
            used = used | start
        return used

    def set_path(self, path: Path | None) -> None:
        """Follow a new path (e.g. a ``plan`` message) from the next command on: the
        projection restarts with a global search, on the path's first leg (not turning),
        with no progress yet; a geofence taken from the old path is the new path's. The
        estimate, the integrity state and a latched geofence stop are kept."""
        if self._fence_from_path:
            fence = None if path is None else path.geofence
            self.boundary = None if fence is None else check_polygon(fence, "geofence")
        self.path = None if path is None else self.backend.path(path)
        n = self.n
        self.s_hint = np.full(n, np.nan)
        self.s_last = np.full(n, np.nan)
        self.leg = np.zeros(n, dtype=np.intp)
        self.pivoting = np.zeros(n, dtype=bool)
        self._ctrl = None
        self._command = None

    def _to_reference_point(self, batch: GnssBatch) -> GnssBatch:
        """Receiver heading + mounting offset; antenna position -> reference point (along
        the corrected heading, else the estimate's)."""
        lf, ll = self.params.lever_arm
        off = self.params.heading_offset
        if lf == 0.0 and ll == 0.0 and off == 0.0:
            return batch
        from orchardnav.geometry.angles import wrap_angle

        z = batch.z.copy()
        z[:, 2] = np.where(np.isfinite(z[:, 2]), wrap_angle(z[:, 2] + off), np.nan)
        if lf != 0.0 or ll != 0.0:
            th = z[:, 2]
            if self.state is not None:
                th_est = self.estimator.fused(self.state)[0][:, 2]
                th = np.where(np.isfinite(th) | ~self.has_estimate, th, th_est)
            th = np.where(np.isfinite(th), th, 0.0)
            c, s = np.cos(th), np.sin(th)
            z[:, 0] = z[:, 0] - lf * c + ll * s
            z[:, 1] = z[:, 1] - lf * s - ll * c
        return batch._replace(z=z)

    def _start(self, sel: BoolArray, batch: GnssBatch) -> None:
        """Start the filters of ``sel`` at their fixes (heading: receiver, else path)."""
        idx = np.flatnonzero(sel)
        z = batch.z[idx]
        if self.path is not None:
            guess = self.path.project(z[:, 0], z[:, 1], np.zeros(idx.size)).heading_p
        else:
            guess = self.default_heading[idx]
        th = np.where(np.isfinite(z[:, 2]), z[:, 2], guess)
        x0 = np.stack([z[:, 0], z[:, 1], th], axis=-1)
        part = self.estimator.init(x0, batch.fix[idx], batch.h_acc[idx])
        if self.state is None:
            full = self.estimator.init(np.zeros((self.n, 3)))
            self.state = self.estimator.put(full, idx, part)
        else:
            self.state = self.estimator.put(self.state, idx, part)
        self.has_estimate = self.has_estimate | sel
        if self.path is not None:
            # from the route's start when the vehicle is near it (a closed route's start
            # and end coincide), else the nearest point (Path.project's global fallback)
            pr0 = self.path.project(
                x0[:, 0], x0[:, 1], x0[:, 2], s_guess=np.zeros(idx.size),
                window_back=0.0, window_ahead=self.params.window_ahead,
            )  # fmt: skip
            # new arrays (not written in place): arrays handed out before stay as they were
            self.s_hint, self.leg, self.pivoting = (
                self.s_hint.copy(), self.leg.copy(), self.pivoting.copy()
            )  # fmt: skip
            self.s_hint[idx] = pr0.s
            if self.resume:
                self.s_hint[idx] = self._resume_s(x0, self.s_last[idx])
            n_legs = self.path.stops.s.size + 1
            self.leg[idx] = np.minimum(self.path.leg_of(self.s_hint[idx]), n_legs - 1)
            self.pivoting[idx] = False
        self.integ = self.integ._replace(
            t_last_fix=np.where(sel, self.t_filter, self.integ.t_last_fix)
        )

    def _resume_s(self, x0: Array, s_last: Array) -> Array:
        """Arc length [m] to resume from for poses x0 (K, 3): where the vehicle stopped
        (``s_last``, if it is within 1 m there and its heading agrees), else the nearest
        route sample whose vehicle heading is within ``resume_heading`` of the pose's
        (the plain nearest point when no sample agrees)."""
        path, p = self.path, self.params
        assert path is not None
        out = np.empty(x0.shape[0])
        lo, hi = path.leg_bounds()
        for i, (x, y, th) in enumerate(x0):
            if np.isfinite(s_last[i]):
                leg = min(int(path.leg_of(s_last[i])), lo.size - 1)
                pr = path.project(
                    x, y, th, s_guess=s_last[i], window_back=2.0, window_ahead=2.0,
                    s_lo=lo[leg], s_hi=hi[leg],
                )  # fmt: skip
                if float(pr.distance) < 1.0 and abs(float(pr.e_theta)) < p.resume_heading:
                    out[i] = float(pr.s)
                    continue
            d2 = (path.x - x) ** 2 + (path.y - y) ** 2
            agree = np.abs(wrap_angle(path.body_heading - th)) < p.resume_heading
            if np.any(agree):
                d2 = np.where(agree, d2, np.inf)
            out[i] = float(path.s[int(np.argmin(d2))])
        return out

    def _legs(self, x: Array, est: BoolArray) -> tuple[Array, Array, Array, Array]:
        """Leg bookkeeping of a path with stops: finishes the pivots that reached their
        heading, returns the leg bounds (lo, hi) [m], the direction (+1/-1) and the
        heading [rad] the controller sees (the vehicle's, + pi on reverse legs; the
        projection's e_theta is against the vehicle heading already: the same value)."""
        path, p = self.path, self.params
        assert path is not None
        st = path.stops
        lo_all, hi_all = path.leg_bounds()
        j = np.minimum(self.leg, st.s.size - 1)
        err = wrap_angle(st.heading_out[j] - x[:, 2])
        done = est & self.pivoting & (np.abs(err) < p.pivot_tolerance)
        if done.any():
            self.leg = np.where(done, self.leg + 1, self.leg)
            self.s_hint = np.where(done, st.s[j], self.s_hint)
            self.pivoting = self.pivoting & ~done
        leg = np.minimum(self.leg, lo_all.size - 1)
        lo, hi = lo_all[leg], hi_all[leg]
        k = np.clip(np.rint(lo / path.ds).astype(np.intp), 0, len(path) - 1)
        dirn = path.direction[k].astype(float)
        return lo, hi, dirn, x[:, 2] + np.where(dirn < 0, np.pi, 0.0)

    def command(self, t: float | Array, active: BoolArray | None = None) -> CommandBatch:
        """Commands at t [s] for the vehicles in ``active`` (default all; the others get
        zero, keep their state and are not projected: NaN, index -1)."""
        n = self.n
        t = _times(t, n)
        # the whole command in one call where the backend offers it for this pipeline
        # (kernels.command: None when an estimate is to be predicted to t first)
        whole = self._whole_command() if self.state is not None else None
        if whole is not None:
            act = self._all if active is None else kernel_array(active, np.bool_)
            out = whole(self, kernel_array(t, float), act)
            if out is not None:
                return CommandBatch(*out)
        act = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        act = act & np.isfinite(t)
        ahead = act & self.has_estimate & (t > self.t_filter)
        if ahead.any():
            self._advance(t, ahead, self.u)
        if whole is not None:
            out = whole(self, kernel_array(t, float), kernel_array(act, np.bool_))
            assert out is not None  # every vehicle's estimate is at t now
            return CommandBatch(*out)
        est = act & self.has_estimate
        nan = np.full(n, np.nan)
        if self.state is not None:
            x, P = self.estimator.fused(self.state)
        else:
            x, P = np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1))
        if self.path is None:
            return self._no_path(t, act, est)
        p = self.params
        path = self.path
        st = path.stops
        has_stops = st.s.size > 0
        if has_stops:
            lo, hi, dirn, th_ctrl = self._legs(x, est)
        else:
            lo, hi, dirn, th_ctrl = None, None, np.ones(n), x[:, 2]
        pr = path.project(
            x[:, 0], x[:, 1], x[:, 2], s_guess=self.s_hint,
            window_back=p.window_back, window_ahead=p.window_ahead, s_lo=lo, s_hi=hi,
        )  # fmt: skip
        if has_stops:  # reaching a stop: a cusp switches leg now, a pivot starts turning
            assert hi is not None
            j = np.minimum(self.leg, st.s.size - 1)
            arrive = est & (self.leg < st.s.size) & ~self.pivoting & (pr.s >= hi - p.end_margin)
            self.pivoting = self.pivoting | (arrive & st.pivot[j])
            cusp = arrive & ~st.pivot[j]
            if cusp.any():
                self.leg = np.where(cusp, self.leg + 1, self.leg)
                self.s_hint = np.where(cusp, st.s[j], self.s_hint)
                lo, hi, dirn, th_ctrl = self._legs(x, est)
                pr = path.project(
                    x[:, 0], x[:, 1], x[:, 2], s_guess=self.s_hint,
                    window_back=p.window_back, window_ahead=p.window_ahead, s_lo=lo, s_hi=hi,
                )  # fmt: skip
        self.s_hint = np.where(est, pr.s, self.s_hint)
        self.s_last = np.where(est, pr.s, self.s_last)
        c_path, c_pr, c_x = path, pr, x  # what the controller sees
        if has_stops:  # the leg with a straight run-out, the mirrored pose on reverse legs
            if self._ctrl is None:
                c, offs = path.with_runouts(5.0)
                self._ctrl = (self.backend.path(c), offs)
            c_path, offs = self._ctrl
            off = offs[np.minimum(self.leg, offs.size - 1)]
            k_off = np.rint(off / path.ds).astype(np.intp)
            c_pr = pr._replace(s=pr.s + off, index=pr.index + k_off)
            c_x = np.column_stack([x[:, 0], x[:, 1], th_ctrl])
        sig = lateral_std(P, pr.heading_p)
        at_end = est & (pr.s >= path.length - p.end_margin) & (self.leg >= st.s.size)
        run = est & ~at_end
        e_th = pr.e_theta
        piv = self.pivoting & run
        if piv.any():  # turning in place: heading error = distance outside the sweep
            j = np.minimum(self.leg, st.s.size - 1)
            h_in, h_out = st.heading_in[j], st.heading_out[j]
            sweep = wrap_angle(h_out - h_in)
            a = wrap_angle(x[:, 2] - h_in) * np.sign(sweep)
            inside = (a >= 0) & (a <= np.abs(sweep))
            off = np.minimum(
                np.abs(wrap_angle(x[:, 2] - h_in)), np.abs(wrap_angle(x[:, 2] - h_out))
            )
            e_th = np.where(piv, np.where(inside, 0.0, off), e_th)
        new = self._integrity_step(
            self.integ, np.where(run, t, 0.0), sig, self.fix_used & run, pr.e_y, e_th,
            self.integrity,
        )  # fmt: skip
        self.integ = ig.IntegrityState(
            *(np.where(run, a, b) for a, b in zip(new, self.integ, strict=True))
        )
        self.fix_used = np.where(act, False, self.fix_used)
        status = np.where(run, self.integ.status, ig.STOP)
        reason = np.where(run, self.integ.reason, 0)
        if self.boundary is not None:  # geofence: a hard limit, latched
            margin = signed_margin(x[:, 0], x[:, 1], self.boundary)
            need = p.geofence_clearance + p.geofence_sigma * np.where(np.isfinite(sig), sig, 0.0)
            self.fenced = self.fenced | (est & (margin < need))
            status = np.where(self.fenced & act, ig.STOP, status)
            reason = np.where(self.fenced & run, reason | ig.REASON_GEOFENCE, reason)
        if getattr(self.method.gains, "sigma_speed", False):
            f_int = ig.sigma_speed_factor(status, reason, sig, self.integrity)
        else:
            f_int = self._speed_factor(status, self.integrity)
        v = np.where(run, p.speed * f_int, 0.0)
        if self.method.curvature_speed:
            v = np.where(v > 0, self._speed_limit(v, c_path, c_pr.s, self.limits.max_yaw_rate), 0.0)
        pivot_go = np.zeros(n, dtype=bool)
        if has_stops:  # slow down before a stop, stand still while pivoting
            assert hi is not None
            before = self.leg < st.s.size
            d = np.maximum(hi - pr.s - p.end_margin, 0.0)
            v_stop = np.maximum(p.creep_speed, np.sqrt(2.0 * p.stop_decel * d))
            v = np.where(before & (v > 0), np.minimum(v, v_stop), v)
            pivot_go = self.pivoting & run & (status != ig.STOP)
            v = np.where(self.pivoting, 0.0, v)
        # the time since the last command (rate limits); vehicles of one batch share it
        since = np.where(np.isfinite(self.t_cmd), np.maximum(t - self.t_cmd, 1e-3), np.nan)
        since = since[act & np.isfinite(since)]
        dt_cmd = float(since.max()) if since.size else p.control_period
        m = self.method
        # the slip estimate (pure in the state): for the slip compensation and the
        # controllers that read it (control.registry.USES_SLIP)
        slip_est = self.estimator.slip(self.state, self.u) if (
            (m.slip_compensation or m.controller in USES_SLIP) and self.state is not None
        ) else None  # fmt: skip
        traction = bool(getattr(m.gains, "traction", False))
        f_slip: Array | float = 1.0
        if traction:  # less speed while a track slips, a speed ramp (control/traction.py)
            g = m.gains
            w_raw = np.where(
                np.isfinite(self.th_prev), wrap_angle(x[:, 2] - self.th_prev) / dt_cmd, 0.0
            )
            self.w_hat = np.where(
                est, tc.yaw_rate_lowpass(self.w_hat, w_raw, dt_cmd, g.yaw_tau), 0.0
            )
            self.th_prev = np.where(est, x[:, 2], np.nan)
            i_app = tc.apparent_slip(
                self.omega_prev, self.w_hat, self.v_prev, self.vehicle.track_gauge
            )
            f_slip = tc.slip_factor(slip_est, g, np.where(est, i_app, 0.0))
            v_tc = tc.ramp_speed(v * f_slip, self.v_prev, dt_cmd, m.gains.max_accel)
            v = np.where(v > 0, v_tc, v)
            self.v_prev = np.where(act, v, self.v_prev)
        inp = ControlInput(
            c_x, c_pr, c_path, v, sig, self.omega_prev, dt_cmd, self.vehicle, self.limits,
            self.memory, slip_est, self._improved_stanley,
        )  # fmt: skip
        w = yaw_rate_command(m.controller, m.gains, inp)
        if pivot_go.any():
            j = np.minimum(self.leg, st.s.size - 1)
            err = wrap_angle(st.heading_out[j] - x[:, 2])
            w_piv = np.clip(p.pivot_gain * err, -p.pivot_yaw_rate, p.pivot_yaw_rate)
            w = np.where(pivot_go, w_piv, w)
        slip = slip_est if m.slip_compensation else None
        if slip is not None and m.slip_compensation_common:  # the mean on both tracks
            slip = slip.copy()
            slip[:, :2] = np.mean(slip[:, :2], axis=1, keepdims=True)
        if traction:  # the same factor on the yaw-rate limit; do not feed a spin
            w = tc.limit_yaw(
                w, np.maximum(f_slip, m.gains.yaw_min_factor), self.limits.max_yaw_rate
            )
            slip = tc.cap_compensation(slip, m.gains)
        u, v, w = self._track_command(w, v, pivot_go, dirn, slip, act, t, dt_cmd)
        if est.all():  # every vehicle has an estimate: the projection as it is
            proj = pr
        else:  # NaN without an estimate; a vehicle not commanded is not projected (-1)
            proj = Projection(
                *(np.where(est, f, nan) if f.dtype.kind == "f" else np.where(act, f, -1)
                  for f in pr)
            )  # fmt: skip
        return CommandBatch(
            u=np.where(act[:, None], u, 0.0),
            v=v,
            omega=w,
            proj=proj,
            sigma_lat=np.where(est, sig, nan),
            status=np.where(act, status, ig.STOP).astype(np.int64),
            reason=reason.astype(np.int64),
            has_estimate=est,
            at_end=at_end,
        )

    def _whole_command(self) -> Any:
        """The backend's whole command of this pipeline (``Backend.command``: when its
        method and path allow one), else None (made on first use and after ``set_path``)."""
        if self._command is None:
            self._command = self.backend.command(self) or False
        return self._command or None

    def _track_command_reference(
        self, w: Array, v: Array, pivot_go: BoolArray, dirn: Array, slip: Array | None,
        act: BoolArray, t: Array, dt_cmd: float,
    ) -> tuple[Array, Array, Array]:  # fmt: skip
        """The yaw-rate limits, no yaw rate when stopped, the leg's direction, the sprocket
        mapping (slip compensation with ``slip`` (N, 3), None: off) and the bookkeeping of
        the commands issued to the vehicles in ``act``. Returns the sprocket commands
        (N, 2), the speed and the yaw rate commands (the numpy reference of
        ``_track_command``, the backend's step)."""
        w = limit_yaw_rate(w, self.omega_prev, dt_cmd, self.limits)
        moving = (v > 0) | pivot_go
        w = np.where(moving, w, 0.0)  # stopped: no yaw rate, no counter-rotating tracks
        v = v * dirn  # reverse legs: the mirrored problem's speed, negated
        u = sprocket_speeds(v, w, self.vehicle, slip, self.limits)
        u = np.where(moving[:, None] & np.isfinite(u), u, 0.0)
        self.omega_prev = np.where(act, w, self.omega_prev)
        self.t_cmd = np.where(act, t, self.t_cmd)
        if act.any():
            self.cmd_t[act] = np.concatenate([self.cmd_t[act, 1:], t[act, None]], axis=1)
            self.cmd_u[act] = np.concatenate([self.cmd_u[act, 1:], u[act, None, :]], axis=1)
        return u, v, w

    def _no_path(self, t: Array, act: BoolArray, est: BoolArray) -> CommandBatch:
        """Estimation only: zero commands, STOP (no path to follow)."""
        n = self.n
        nan = np.full(n, np.nan)
        proj = Projection(nan, nan, nan, nan, nan, nan, nan, np.zeros(n, dtype=np.intp), nan)
        self.t_cmd = np.where(act, t, self.t_cmd)
        z = np.zeros(n)
        stop = np.full(n, ig.STOP, dtype=np.int64)
        no = np.zeros(n, dtype=bool)
        return CommandBatch(np.zeros((n, 2)), z, z, proj, nan, stop, z.astype(np.int64), est, no)

    # ------------------------------------------------------------------ outputs
    def fused(self) -> tuple[Array, Array]:
        """Fused pose (N, 3) and covariance (N, 3, 3) (NaN rows without estimate)."""
        if self.state is None:
            return np.full((self.n, 3), np.nan), np.full((self.n, 3, 3), np.nan)
        x, P = self.estimator.fused(self.state)
        h = self.has_estimate
        return np.where(h[:, None], x, np.nan), np.where(h[:, None, None], P, np.nan)

    def mode_probabilities(self) -> Array:
        """(N, r) mode probabilities (NaN rows without estimate)."""
        r = self.estimator.n_models
        if self.state is None:
            return np.full((self.n, r), np.nan)
        mu = self.estimator.mode_probabilities(self.state)
        return np.where(self.has_estimate[:, None], mu, np.nan)

    def slip(self) -> Array:
        """(N, 3) mode-weighted slip [i_l, i_r, alpha] for the held reading."""
        if self.state is None:
            return np.full((self.n, 3), np.nan)
        s = self.estimator.slip(self.state, self.u)
        return np.where(self.has_estimate[:, None], s, np.nan)

    def outputs(self, rows: NDArray[np.intp]) -> tuple[Array, Array, Array, Array]:
        """:meth:`fused` (pose, covariance), :meth:`slip` and :meth:`mode_probabilities`
        of the vehicles ``rows`` (r,) (what a recorder stores): one kernel call where the
        estimator has one (``outputs``), else the three."""
        fast = getattr(self.estimator, "outputs", None)
        if self.state is not None and fast is not None:
            got = fast(self.state, self.u, rows, self.has_estimate)
            if got is not None:
                return got
        x, P = self.fused()
        return x[rows], P[rows], self.slip()[rows], self.mode_probabilities()[rows]

    def controller_stats(self) -> dict[str, float] | None:
        """The controller memory's statistics (the MPC's solve counts), if it keeps any."""
        st = getattr(self.memory, "stats", None)
        return None if st is None else dict(st)


def _times(t: float | Array, n: int) -> Array:
    """The time stamps t [s] (a scalar or (n,)) as an (n,) float array (read-only when
    ``t`` is an array; a scalar gives a fresh array without a broadcast view)."""
    if isinstance(t, (float, int)):  # the runtime's case: no asarray, no np.full
        out = np.empty(n)
        out.fill(t)
        return out
    a = np.asarray(t, dtype=float)
    if a.ndim == 0:
        return np.full(n, float(a))
    return np.broadcast_to(a, (n,))


__all__ = ["COUNTER_NAMES", "CommandBatch", "NavigationPipeline", "PipelineParams"]
