"""The node's loop: transports in threads, one queue, one consumer that owns the navigator.

Design (docs/vehicle.md argues it): every transport (receiver stream, gpsd, DDS, CAN) is a
thread that only parses and puts events on one :class:`queue.Queue`. The main thread
takes them in order, feeds :class:`~orchardnav.runtime.Navigator` (encoders, then GNSS,
then the command at each control tick — the same order the simulator uses), runs the
:class:`~orchardnav.node.watchdog.Watchdog`, publishes, records. Nothing but the main
thread touches the navigator, the watchdog or the recorder, so there are no locks around
them; a slow or broken input can only delay its own thread.

Time base: the node clock is the monotonic clock anchored to the Unix time at start
(never jumps, comparable with logs), or the ``clock`` topic with ``use_sim_time``. With
``stamps = "receive"`` an input's time is its arrival on that clock (minus the vehicle
file's GNSS latency for fixes); with ``"header"`` it is the message's stamp (all sources
must then share one clock, e.g. chrony on the robot or sim time).
"""

from __future__ import annotations

import json
import math
import queue
import signal
import sys
import threading
import time
from collections import Counter
from typing import Any, TextIO

from orchardnav.errors import UserError
from orchardnav.node import events as E
from orchardnav.node.config import NodeConfig
from orchardnav.node.fixes import REJECTED, Datum, FixFrame
from orchardnav.node.links import LinkContext, VehicleLink, has_encoders, open_links
from orchardnav.node.messages import HEADING_TYPES, diagnostics_values
from orchardnav.node.watchdog import Inputs, Watchdog, WatchdogParams

SQRT2 = math.sqrt(2.0)


class NodeClock:
    """Monotonic seconds anchored to the Unix time at start, or sim time from ``clock``."""

    def __init__(self, sim: bool = False) -> None:
        self.sim = sim
        self.wall0 = time.time()
        self.mono0 = time.monotonic()
        self.sim_t = math.nan

    def __call__(self) -> float:
        if self.sim:
            return self.sim_t
        return self.wall0 + (time.monotonic() - self.mono0)


class Node:
    """``orchardnav node``: build from a :class:`NodeConfig`, then :meth:`run`."""

    def __init__(self, cfg: NodeConfig, out: TextIO | None = None) -> None:
        self.cfg = cfg
        self.out = out if out is not None else sys.stdout
        self.q: queue.Queue[Any] = queue.Queue(maxsize=10000)
        self.clock = NodeClock(cfg.node.use_sim_time)
        self.stop_event = threading.Event()
        self.bad: Counter[str] = Counter()
        self.links: dict[str, bool] = {}
        self.vehicle_links: list[VehicleLink] = []
        self.rec: Any = None
        self.status: Any = None
        self._setup_navigation()
        from orchardnav.navigation.methods import uses_gyro

        self.fuse_gyro = uses_gyro(self.method) and (
            has_encoders(cfg) or bool(self.cfg.node.scenario)
        )
        self.wd = Watchdog(
            WatchdogParams(
                cfg.watchdog.fix_max_age,
                cfg.watchdog.encoder_max_age,
                cfg.watchdog.enable_timeout,
                cfg.watchdog.require_enable,
            )
        )
        self.t_fix = math.nan
        self.t_enc = math.nan
        self.t_nav = -math.inf
        self.fix_type = 0
        self.fix_type_msg: tuple[float, int] | None = None
        self.heading: tuple[float, float, float] | None = None  # (t, yaw, acc)
        self.last_cmd: Any = None
        self.last_out = (0.0, 0.0)
        self.n_fix = 0
        self.n_commands = 0
        self.t_diag = -math.inf
        self.rx_input = math.nan  # monotonic arrival of the oldest input not yet commanded
        self.cmd_latency = math.nan  # last tick's input-to-command latency [s]
        self.t_ticked = -math.inf  # tick_on_clock: time of the last tick

    @property
    def datum(self) -> Datum | None:
        """The ENU datum of the fixes (lat [deg], lon [deg], h [m]; None until known)."""
        return self.fixes.datum

    @datum.setter
    def datum(self, value: Datum | None) -> None:
        self.fixes.datum = value

    @property
    def lever(self) -> tuple[float, float]:
        """The antenna's lever arm (forward, left) [m] from the reference point."""
        return self.fixes.lever

    @lever.setter
    def lever(self, value: tuple[float, float]) -> None:
        self.fixes.lever = value

    # ------------------------------------------------------------------------- setup
    def _setup_navigation(self) -> None:
        from orchardnav.io.route_io import read_route
        from orchardnav.navigation.methods import METHODS
        from orchardnav.runtime import Navigator

        c = self.cfg.node
        if c.method not in METHODS:
            raise UserError(
                f"[node] method = {c.method!r}: unknown (one of {', '.join(sorted(METHODS))})"
            )
        self.fixes = FixFrame()
        self.vfile = None
        vehicle = None
        self.heading_offset = self.cfg.gnss.heading_offset
        self.latency = 0.0
        if c.vehicle:
            from orchardnav.vehicle.file import load_vehicle_file

            self.vfile = load_vehicle_file(c.vehicle)
            vehicle = self.vfile.vehicle
            self.lever = (float(self.vfile.lever_forward), float(self.vfile.lever_left))
            self.heading_offset = float(self.vfile.heading_offset)
            self.latency = float(self.vfile.latency)
        if c.datum:
            d = list(c.datum) + [0.0] * (3 - len(c.datum))
            self.datum = (float(d[0]), float(d[1]), float(d[2]))
        if c.scenario:
            self._setup_scenario()
            return
        path = None
        if c.path:
            path, rdatum = read_route(c.path, datum=self.datum, crs=c.crs or None)
            if self.datum is None and rdatum is not None:
                self.datum = tuple(float(v) for v in rdatum)  # type: ignore[assignment]
        self.path = path
        method: Any = METHODS[c.method]
        if not has_encoders(self.cfg):
            from orchardnav.navigation.setup import gnss_only_method

            method = gnss_only_method(method)
        self.method = method
        boundary = None
        if c.boundary:
            from orchardnav.io.rows_io import read_boundary

            boundary = read_boundary(c.boundary, self.datum, crs=c.crs or None)
        self.nav = Navigator(
            path, method=method, vehicle=vehicle, speed=c.speed, resume=c.resume,
            boundary=boundary,
        )  # fmt: skip

    def _setup_scenario(self) -> None:
        """SIL: the navigator exactly as ``orchardnav run`` configures it for a scenario
        (the pipeline moves fixes to the reference point and adds the heading offset, so
        the node's own lever arm and offset stay zero)."""
        from orchardnav.io.bagwriter import SIM_DATUM
        from orchardnav.navigation.methods import METHODS
        from orchardnav.runtime import Navigator
        from orchardnav.sim.build import navigator_setup
        from orchardnav.sim.scenario import load_scenario

        c = self.cfg.node
        if c.vehicle or c.path or c.boundary or c.resume:
            raise UserError("[node] scenario: give no path, vehicle, boundary or resume with it")
        setup = navigator_setup(load_scenario(c.scenario))
        if self.datum is None:
            self.datum = SIM_DATUM
        self.lever = (0.0, 0.0)
        self.heading_offset = 0.0
        self.path = setup.path
        c.rate_hz = setup.rate_hz
        c.speed = setup.speed
        self.method = METHODS[c.method]
        self.nav = Navigator(
            self.path,
            method=self.method,
            vehicle=setup.vehicle,
            limits=setup.limits,
            integrity=setup.integrity,
            params=setup.params,
        )

    def _emit(self, ev: Any) -> None:
        if hasattr(ev, "rx") and not math.isfinite(ev.rx):
            ev.rx = time.monotonic()
        try:
            self.q.put_nowait(ev)
        except queue.Full:
            self.bad["node.queue_full"] += 1

    def _start_links(self) -> None:
        """Open the vehicle links the config asks for (node/links.py), then start them."""
        self.vehicle_links = open_links(LinkContext(self.cfg, self._emit, self.clock))
        for link in self.vehicle_links:
            link.start()

    # ---------------------------------------------------------------------- events
    def handle(self, ev: Any) -> None:
        """Apply one event (main thread only)."""
        rx = getattr(ev, "rx", math.nan)
        if math.isfinite(rx) and not rx >= self.rx_input:  # the oldest since the command
            self.rx_input = rx
        if isinstance(ev, E.Encoders):
            self._encoders(ev)
        elif isinstance(ev, E.GnssEpoch):
            self._gnss(ev)
        elif isinstance(ev, E.Heading):
            self.heading = (ev.t, ev.yaw, ev.acc)
            if self.rec is not None:
                self._record_raw("/gnss/heading", HEADING_TYPES[self.cfg.dds.heading_type], ev)
        elif isinstance(ev, E.Enable):
            self._enable(ev)
        elif isinstance(ev, E.Bad):
            self.bad[f"{ev.source}.{ev.reason}"] += ev.n
        elif isinstance(ev, E.FixTypeMsg):
            self.fix_type_msg = (ev.t, ev.value)
            if self.rec is not None:
                self.rec.uint8(self._rt(ev.t), ev.value)
        elif isinstance(ev, E.Link):
            self.links[ev.source] = ev.up
        elif isinstance(ev, E.YawRate):
            self._yaw_rate(ev)
        elif isinstance(ev, E.PlanMsg):
            self._plan(ev)
        elif isinstance(ev, E.ClockMsg):
            if self.clock.sim:
                if math.isfinite(self.clock.sim_t) and ev.clock < self.clock.sim_t:
                    self.bad["clock.backwards"] += 1
                else:
                    self.clock.sim_t = ev.clock

    def _rt(self, t: float) -> float:
        """A record time: never negative (bags need t >= 0)."""
        return t if math.isfinite(t) and t >= 0 else 0.0

    def _record_raw(self, topic: str, msgtype: str, ev: Any) -> None:
        if ev.raw is not None:
            try:
                self.rec.raw(topic, msgtype, self._rt(ev.t), ev.raw)
            except ValueError:
                self.bad["record.type_clash"] += 1

    def _encoders(self, ev: E.Encoders) -> None:
        if self.rec is not None:
            if ev.raw is not None:
                self._record_raw("/joint_states", "sensor_msgs/msg/JointState", ev)
            elif math.isfinite(ev.left) and math.isfinite(ev.right):
                self.rec.joint_states(self._rt(ev.t), ev.left, ev.right)
        if not (math.isfinite(ev.left) and math.isfinite(ev.right)):
            self.bad[f"{ev.source}.encoders_non_finite"] += 1
            return
        t = ev.t
        if self.cfg.node.stamps == "receive":
            t = max(t, self.t_nav)  # arrival order is time order
        if self.nav.add_encoders(t, ev.left, ev.right):
            self.t_enc = t
            self.t_nav = max(self.t_nav, t)

    def _yaw_rate(self, ev: E.YawRate) -> None:
        """``imu/data``: recorded; fused when the method has a gyro (and encoders: the
        gyro measures the yaw rate against the encoders' model)."""
        if self.rec is not None:
            self._record_raw("/imu/data", "sensor_msgs/msg/Imu", ev)
        if not self.fuse_gyro:
            return
        if not math.isfinite(ev.rate):
            self.bad[f"{ev.source}.imu_non_finite"] += 1
            return
        t = ev.t
        if self.cfg.node.stamps == "receive":
            t = max(t, self.t_nav)  # arrival order is time order
        self.nav.add_imu(t, ev.rate)
        self.t_nav = max(self.t_nav, t)

    def _yaw(self, heading: float) -> float:
        """The fix's heading [rad], else the estimate's yaw (NaN: neither)."""
        if math.isfinite(heading):
            return heading
        est = self.nav.estimate()
        return float(est.pose[2]) if est is not None else math.nan

    def _gnss(self, ev: E.GnssEpoch) -> None:
        if self.rec is not None:
            if ev.raw is not None:
                self._record_raw("/gnss/fix", "sensor_msgs/msg/NavSatFix", ev)
            else:
                self.rec.navsatfix(
                    self._rt(ev.t),
                    ev.lat,
                    ev.lon,
                    ev.height,
                    ev.fix,
                    ev.h_acc / SQRT2,
                    reported=True,
                )
                self.rec.uint8(self._rt(ev.t), ev.fix)
                if math.isfinite(ev.heading):
                    self.rec.heading_imu(self._rt(ev.t), ev.heading, ev.heading_acc)
        self.n_fix += 1
        fix = ev.fix
        if ev.source == "dds" and self.fix_type_msg is not None:
            t_ft, ft = self.fix_type_msg
            near = abs(ev.t - t_ft) <= 1.5 or not math.isfinite(t_ft)  # NaN: before sim time
            if near and (ft >= 3) == (fix >= 3) and 0 <= ft <= 4:
                fix = ft  # the lossless fix type (RTK fixed vs float)
        self.fix_type = fix
        heading, hacc = ev.heading, ev.heading_acc
        if (
            not math.isfinite(heading)
            and self.heading is not None
            and abs(ev.t - self.heading[0]) <= 0.1
        ):
            _, heading, hacc = self.heading
        if math.isfinite(heading):
            heading = heading + self.heading_offset
        if fix <= 0 and not math.isfinite(heading):
            return  # no position and no heading: nothing to use
        p = self.fixes.place(ev.lat, ev.lon, ev.height, fix, lambda: self._yaw(heading))
        if p.reason in REJECTED:
            self.bad[f"{ev.source}.{p.reason}"] += 1
            return
        if p.new_datum:
            self._write_meta(ev.t)
        if p.reason:
            self.bad[f"gnss.{p.reason}"] += 1
        x, y = p.x, p.y
        t = ev.t - self.latency if self.cfg.node.stamps == "receive" else ev.t
        if self.nav.add_gnss(t, x, y, heading, fix, ev.h_acc / SQRT2, hacc):
            self.t_fix = ev.t
        self.t_nav = max(self.t_nav, t)

    def _enable(self, ev: E.Enable) -> None:
        cfg = self.cfg.enable
        if ev.source != cfg.source:
            self.bad[f"enable.foreign_source.{ev.source}"] += 1
            return
        if ev.source == "dds" and cfg.writers and ev.writer not in cfg.writers:
            self.bad["enable.foreign_writer"] += 1
            return
        if self.rec is not None:
            self.rec._add(
                "/orchardnav/enable",
                "std_msgs/msg/Bool",
                self._rt(ev.t),
                self.rec.T["std_msgs/msg/Bool"](data=ev.value),
            )
        self.wd.enable(self.clock(), ev.value)

    def _plan(self, ev: E.PlanMsg) -> None:
        import numpy as np

        from orchardnav.paths.path import Path

        xy = np.asarray(ev.xy, dtype=float).reshape(-1, 2)
        if xy.shape[0] < 2 or not np.all(np.isfinite(xy)):
            self.bad["plan.invalid"] += 1
            return
        keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-3])
        xy = xy[keep]
        if xy.shape[0] < 2:
            self.bad["plan.invalid"] += 1
            return
        try:
            p = Path.from_samples(xy[:, 0], xy[:, 1], ds=0.05)
        except (ValueError, UserError):
            self.bad["plan.invalid"] += 1
            return
        # the runtime has no set_path(): swap the path of the one pipeline (reported)
        self.path = p
        self.nav.set_path(p)
        self._publish_path(ev.t)

    # ---------------------------------------------------------------------- outputs
    def _write_meta(self, t: float) -> None:
        if self.rec is None:
            return
        info = {
            "node": "orchardnav node",
            "datum": list(self.datum) if self.datum else None,
            "method": self.cfg.node.method,
            "lever_forward": self.lever[0],
            "lever_left": self.lever[1],
            "heading_offset": self.heading_offset,
            "latency": self.latency,
            "route": self.cfg.node.path,
            "config": self.cfg.model_dump(),
        }
        self.rec.string(self._rt(t), json.dumps(info, sort_keys=True, default=str))

    def _publish_path(self, t: float) -> None:
        if self.path is None:
            return
        if self.rec is not None:
            self.rec.reference(self._rt(t), self.path)
        for link in self.vehicle_links:
            link.path(self._rt(t), self.path)

    def tick(self, t: float) -> None:
        """One control tick at node time ``t`` [s]."""
        c = self.nav.command(t)
        self.t_nav = max(self.t_nav, t)
        est = self.nav.estimate()
        ok = self.wd.step(Inputs(t, est is not None, self.t_fix, self.t_enc, c.status == "stop"))
        if self.cfg.node.estimate_only:
            left = right = 0.0
        else:
            left, right = (c.omega_left, c.omega_right) if ok else (0.0, 0.0)
            self._command(t, left, right, c.speed if ok else 0.0, c.yaw_rate if ok else 0.0)
        self.cmd_latency = time.monotonic() - self.rx_input  # NaN: no new input
        self.rx_input = math.nan
        self.last_cmd = c
        self.last_out = (left, right)
        if est is not None:
            self._odometry(t, est)
        if t - self.t_diag >= 1.0 / self.cfg.node.diagnostics_hz - 1e-6:
            self.t_diag = t
            self._diagnostics(t, c, est)
        if self.status is not None:
            mode = "-"
            if est is not None and len(est.mode_names):
                j = int(est.mode_probabilities.argmax())
                mode = f"{est.mode_names[j]} {float(est.mode_probabilities[j]):.2f}"
            from orchardnav.sensors.fix import FixType

            self.status.update(
                t,
                fix=FixType(min(max(self.fix_type, 0), 4)).key,
                fix_age=t - self.t_fix,
                e_y=c.e_y,
                mode=mode,
                left=left,
                right=right,
                status=c.status,
                watchdog=self.wd.state if not self.cfg.node.estimate_only else "estimate-only",
                reason=self.wd.reason,
            )

    def _command(self, t: float, left: float, right: float, v: float, w: float) -> None:
        self.n_commands += 1
        if self.rec is not None:
            self.rec.commands(self._rt(t), left, right)
        for link in self.vehicle_links:
            link.command(self._rt(t), left, right, v, w)

    def _odometry(self, t: float, est: Any) -> None:
        x, y, th = (float(v) for v in est.pose)
        if self.rec is not None:
            self.rec.odometry(self._rt(t), x, y, th, est.covariance)
        for link in self.vehicle_links:
            link.odometry(self._rt(t), x, y, th, est.covariance)

    def diagnostics_values(self, t: float, c: Any, est: Any) -> tuple[int, str, dict[str, str]]:
        """(level, message, values) of the node's diagnostics at ``t`` [s]
        (:func:`orchardnav.node.messages.diagnostics_values`)."""
        return diagnostics_values(self, t, c, est)

    def _diagnostics(self, t: float, c: Any, est: Any) -> None:
        level, message, vals = self.diagnostics_values(t, c, est)
        if self.rec is not None:
            self.rec.diagnostics(self._rt(t), level, message, vals)
        for link in self.vehicle_links:
            link.diagnostics(self._rt(t), level, message, vals)

    # -------------------------------------------------------------------------- run
    def _open_recorder(self) -> None:
        r = self.cfg.record
        if not r.file:
            return
        from orchardnav.node.recorder import StreamRecorder

        def again(rec: Any) -> None:
            t = self.clock()
            self._write_meta(t)
            if self.path is not None:
                rec.reference(self._rt(t), self.path)

        self.rec = StreamRecorder(r.file, r.overwrite, r.max_mb * 1e6, r.max_s, on_rotate=again)

    def run(self, install_signals: bool = True) -> int:
        """Run until a signal, :attr:`stop_event` or ``duration``; returns the exit code."""
        cfg = self.cfg
        old: dict[int, Any] = {}
        why = ["stopped"]
        if install_signals and threading.current_thread() is threading.main_thread():

            def on_signal(signum: int, _frame: Any) -> None:
                why[0] = signal.Signals(signum).name
                self.stop_event.set()

            for s in (signal.SIGINT, signal.SIGTERM):
                old[s] = signal.signal(s, on_signal)
        try:
            self._open_recorder()
            self._start_links()
            if (cfg.node.status == "on") or (cfg.node.status == "auto" and self.out.isatty()):
                from orchardnav.node.status import StatusLine

                self.status = StatusLine(self.out)
            t0 = self.clock()
            if math.isfinite(t0):
                self._write_meta(t0)
                self._publish_path(t0)
            period = 1.0 / cfg.node.rate_hz
            next_tick = t0 if math.isfinite(t0) else math.nan
            t_start_mono = time.monotonic()
            while not self.stop_event.is_set():
                now = self.clock()
                if not math.isfinite(next_tick) and math.isfinite(now):
                    next_tick = now  # sim time: first clock message
                wait = (
                    0.01
                    if not math.isfinite(next_tick) or self.clock.sim
                    else max(0.0, next_tick - now)
                )
                try:
                    ev = self.q.get(timeout=min(wait, 0.1))
                    self.handle(ev)
                    while True:  # drain what is there without waiting
                        self.handle(self.q.get_nowait())
                except queue.Empty:
                    pass
                now = self.clock()
                if cfg.node.tick_on_clock and self.clock.sim:
                    if math.isfinite(now) and now > self.t_ticked:  # lockstep: every clock
                        self.t_ticked = now
                        self.tick(now)
                elif math.isfinite(next_tick) and now >= next_tick:
                    self.tick(now)
                    next_tick += period
                    if next_tick < now:  # fell behind: no burst of ticks
                        next_tick = now + period
                if cfg.node.duration > 0 and time.monotonic() - t_start_mono >= cfg.node.duration:
                    why[0] = "duration"
                    break
            return 0
        finally:
            self.shutdown(why[0])
            for s, h in old.items():
                signal.signal(s, h)

    def shutdown(self, why: str = "shutdown") -> None:
        """Final zero command, then close everything (idempotent)."""
        if getattr(self, "_closed", False):
            return
        self._closed = True
        self.wd.shutdown(why)
        t = self.clock()
        t = t if math.isfinite(t) else max(self.t_nav, 0.0)
        if not self.cfg.node.estimate_only:
            try:
                self._command(t, 0.0, 0.0, 0.0, 0.0)
            except Exception:  # a broken transport must not keep the recording open
                self.bad["node.final_command_failed"] += 1
        if self.status is not None:
            self.status.close()
        for link in self.vehicle_links:
            link.stop()
        for link in reversed(self.vehicle_links):  # DDS last: the final command leaves
            link.close()
        if self.rec is not None:
            self.rec.close()


def run_node(cfg: NodeConfig, install_signals: bool = True) -> int:
    """Build and run a node (the CLI's entry)."""
    node = Node(cfg)
    return node.run(install_signals)


__all__ = ["Node", "NodeClock", "run_node"]
