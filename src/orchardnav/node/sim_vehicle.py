"""``orchardnav sim-vehicle``: the world and sensors of ``orchardnav run`` for one trial as a
process of its own that publishes what a vehicle publishes and drives its tracks from
``track_controller/commands`` (software in the loop; docs/vehicle.md).

The simulated vehicle is ``run_closed_loop`` itself — the same world, sensors, event order,
error statistics and summary — with its in-process navigation pipeline replaced by
:class:`RemotePipeline`, which turns each call into what a vehicle's drivers do:

====================  =====================================================================
pipeline call          on the wire (specification §11 names, ROS 2 Humble types)
====================  =====================================================================
``encoders(t, u)``     ``joint_states`` (sprocket velocities [rad/s], stamp t)
``imu(t, rate)``       ``imu/data`` (Imu angular_velocity.z [rad/s], stamp t; only for a
                       method with a gyro, ``proposed+imu``)
``gnss(t, epoch)``     ``gnss/heading`` (Imu; "no orientation" when the epoch has none),
                       ``gnss/fix_type`` (UInt8 FixType), ``gnss/fix`` (NavSatFix at the
                       datum height, sigma^2 on the diagonal) — or NMEA on TCP
``command(t)``         ``clock`` = t; lockstep: wait for the node's diagnostics stamped t
                       and take the command it published before them; real time: the
                       newest command received
====================  =====================================================================

The world applies the command it gets with the loop's one control period of latency
(``_Vehicles.drive``), so in lockstep the node's pipeline sees exactly the in-process
inputs at the same times and the trial is the in-process trial (tests/test_sil.py).
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from orchardnav.errors import UserError

#: what the vehicle publishes: topic -> ROS type
OUTPUTS = {
    "joint_states": "sensor_msgs/msg/JointState",
    "imu/data": "sensor_msgs/msg/Imu",
    "gnss/heading": "sensor_msgs/msg/Imu",
    "gnss/fix_type": "std_msgs/msg/UInt8",
    "gnss/fix": "sensor_msgs/msg/NavSatFix",
    "clock": "rosgraph_msgs/msg/Clock",
}
#: what it reads from the node
INPUTS = {
    "track_controller/commands": "std_msgs/msg/Float64MultiArray",
    "diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
#: NMEA GGA quality of a FixType code (NONE, SINGLE, DGPS, RTK_FLOAT, RTK_FIXED)
GGA_QUALITY = {0: 0, 1: 1, 2: 2, 3: 5, 4: 4}


def enu_to_latlon(x: float, y: float, datum: tuple[float, float, float]) -> tuple[float, float]:
    """lat/lon [deg] of the ENU point (x, y) [m] *at the datum height*, so that the node's
    ``to_enu`` (which assumes that height) gives (x, y) back to ~1e-9 m (one correction of
    the up coordinate; at z = 0 the error would be ~3e-8 m at 130 m)."""
    from orchardnav.geometry.frames import enu_to_geodetic

    lat, lon, h = enu_to_geodetic(x, y, 0.0, *datum)
    lat, lon, _ = enu_to_geodetic(x, y, -(float(h) - datum[2]), *datum)
    return float(lat), float(lon)


def _nmea(body: str) -> bytes:
    cs = 0
    for c in body:
        cs ^= ord(c)
    return f"${body}*{cs:02X}\r\n".encode()


def nmea_epoch(t: float, lat: float, lon: float, fix: int, sigma: float, yaw: float) -> bytes:
    """GGA (+ GST with per-axis ``sigma`` [m], + HDT of the ENU ``yaw`` [rad]) of one epoch,
    time of day = t [s] from noon."""
    tod = 43200.0 + t
    hh, rem = divmod(tod, 3600.0)
    mm, ss = divmod(rem, 60.0)
    stamp = f"{int(hh):02d}{int(mm):02d}{ss:06.3f}"
    q = GGA_QUALITY.get(int(fix), 0)
    if q and math.isfinite(lat):
        la, lo = abs(lat), abs(lon)
        dla, dlo = int(la), int(lo)
        pos = (
            f"{dla:02d}{(la - dla) * 60:011.8f},{'N' if lat >= 0 else 'S'},"
            f"{dlo:03d}{(lo - dlo) * 60:011.8f},{'E' if lon >= 0 else 'W'}"
        )
    else:
        pos = ",,,"
    out = _nmea(f"GNGGA,{stamp},{pos},{q},14,0.8,200.000,M,0.000,M,,")
    if q and math.isfinite(sigma):
        out += _nmea(f"GNGST,{stamp},{sigma:.4f},{sigma:.4f},{sigma:.4f},0.0,"
                     f"{sigma:.4f},{sigma:.4f},{2 * sigma:.4f}")  # fmt: skip
    if math.isfinite(yaw):
        az = (90.0 - math.degrees(yaw)) % 360.0
        out += _nmea(f"GNHDT,{az:.4f},T")
    return out


#: how long [s] the first lockstep period waits for the node's answer: its start-up
#: (imports, and on a first run the kernels' compile, 25 s on an idle 2-core machine and
#: several times that under load); every later period waits ``timeout``
FIRST_ANSWER_S = 300.0


class NmeaServer:
    """GNSS as NMEA on a TCP server at 127.0.0.1:port: every client gets every epoch."""

    def __init__(self, port: int) -> None:
        import socket

        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.srv.bind(("127.0.0.1", int(port)))
        except OSError as exc:
            raise UserError(f"--nmea-port {port}: cannot listen on 127.0.0.1: {exc}") from None
        self.port = self.srv.getsockname()[1]
        self.srv.listen(4)
        self.srv.settimeout(0.1)
        self.clients: list[Any] = []
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self.th = threading.Thread(target=self._accept, name="sim-nmea", daemon=True)
        self.th.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                c, _ = self.srv.accept()
            except (TimeoutError, OSError):
                continue
            with self.lock:
                self.clients.append(c)

    def connected(self) -> bool:
        with self.lock:
            return bool(self.clients)

    def send(self, data: bytes) -> None:
        with self.lock:
            for c in list(self.clients):
                try:
                    c.sendall(data)
                except OSError:
                    self.clients.remove(c)

    def close(self) -> None:
        self._stop.set()
        self.th.join(1.0)
        with self.lock:
            for c in self.clients:
                c.close()
            self.clients.clear()
        self.srv.close()


@dataclass
class _Reply:
    """What the node sent for a control period (lockstep) or most recently (real time)."""

    u: tuple[float, float] = (0.0, 0.0)
    status: str = "stop"
    reason: str = "no fix yet"
    leg: int = 0
    counters: dict[str, int] = field(default_factory=dict)
    latency_ms: float = math.nan


class VehicleLink:
    """The vehicle's side of the transports: publish sensor messages, receive commands.

    ``lockstep``: :meth:`command` publishes the clock and blocks until the node's
    diagnostics for that time arrive (``timeout`` [s] without them: the node is gone).
    Real time: :meth:`encoders` first waits for the period's wall-clock time.
    """

    def __init__(
        self,
        domain_id: int,
        datum: tuple[float, float, float],
        lockstep: bool,
        nmea: NmeaServer | None = None,
        timeout: float = 10.0,
        stop: threading.Event | None = None,
    ) -> None:
        from orchardnav.node.messages import MessageBuilder
        from orchardnav.node.transports.dds import DdsBus, loopback_xml

        self.bus = DdsBus("humble", domain_id, "", loopback_xml())
        for name, typ in OUTPUTS.items():
            if nmea is not None and name.startswith("gnss/"):
                continue
            self.bus.add_writer(name, typ)
        for name, typ in INPUTS.items():
            self.bus.add_reader(name, typ, "reliable")
        self.mb = MessageBuilder()
        self.T = self.mb.T
        self.datum = datum
        self.lockstep = lockstep
        self.nmea = nmea
        self.timeout = timeout
        self.stop = stop or threading.Event()
        self.last_u = (0.0, 0.0)
        self.replies: dict[int, _Reply] = {}  # diagnostics stamp [ns] -> reply
        self.latest = _Reply()
        self.wall0 = math.nan
        self.t_start = math.nan  # wall time the period's first message went out
        self.exchange: list[float] = []  # lockstep: wall time of each period's exchange [s]
        self.overhead: list[float] = []  # ... minus the node's input-to-command time [s]
        self.publish: list[float] = []  # lockstep: the vehicle's own publishing [s]
        self.latency: list[float] = []  # node input-to-command [s] per tick
        self.n_commands = 0
        self.bus._attach()

    def _poll(self, timeout: float) -> None:
        """Take what the node sent (waiting up to ``timeout`` [s]): in this thread, in
        write order, so a period's command is seen before its diagnostics."""
        for rec in self.bus.wait_take(timeout):
            self._on_sample(rec)

    # ---------------------------------------------------------------- from the node
    def _on_sample(self, s: Any) -> None:
        msg = self.bus.decode(s.msgtype, s.raw)
        if s.topic == "track_controller/commands":
            d = list(msg.data)
            if len(d) == 2:
                self.last_u = (float(d[0]), float(d[1]))
                self.n_commands += 1
            return
        vals = {kv.key: kv.value for st in msg.status for kv in st.values}
        if "integrity" not in vals:
            return
        ns = int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)
        c = {
            "gated_position": int(vals.get("gated_position", 0)),
            "gated_heading": int(vals.get("gated_heading", 0)),
            "non_finite": int(vals.get("rejected_non_finite", 0)),
            "implausible_encoder": int(vals.get("rejected_implausible_encoder", 0)),
        }
        lat = float(vals.get("input_to_command_ms", "nan"))
        r = _Reply(self.last_u, vals["integrity"], vals.get("reason", ""),
                   int(vals.get("leg", 0)), c, lat)  # fmt: skip
        self.latest = r
        if self.lockstep:
            self.replies[ns] = r
        if math.isfinite(lat):
            self.latency.append(lat * 1e-3)

    def wait_for_node(self, timeout: float = 60.0) -> None:
        """Until the node's endpoints are matched with ours (its readers of what we
        publish, its writers of what we read)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end and not self.stop.is_set():
            ws = [w for w, _ in self.bus._writers.values()]
            w_ok = all(len(w.get_matched_subscriptions()) > 0 for w in ws)
            r_ok = all(len(r.get_matched_publications()) > 0 for r, _, _ in self.bus._readers)
            n_ok = self.nmea is None or self.nmea.connected()
            if w_ok and r_ok and n_ok:
                time.sleep(0.2)  # let the remaining endpoint matches settle
                return
            time.sleep(0.05)
        if not self.stop.is_set():
            raise UserError(f"no node answered on DDS within {timeout:.0f} s")

    # ---------------------------------------------------------------- to the node
    def _header(self, t: float, frame: str) -> Any:
        return self.mb.c._header(t, frame)

    def encoders(self, t: float, left: float, right: float) -> None:
        if self.stop.is_set():
            raise KeyboardInterrupt
        if not self.lockstep:
            if not math.isfinite(self.wall0):
                self.wall0 = time.monotonic() - t
            delay = self.wall0 + t - time.monotonic()
            if delay > 0:
                self.stop.wait(delay)
        self.t_start = time.monotonic()
        self.mb.c.joint_states(t, left, right)
        self.bus.publish("joint_states", self.mb.c.last)

    def imu(self, t: float, rate: float) -> None:
        self.mb.c.yaw_rate_imu(t, rate)
        self.bus.publish("imu/data", self.mb.c.last)

    def gnss(self, t: float, z: Any, fix: int, sigma: float, heading_acc: float) -> None:
        x, y, yaw = (float(v) for v in z)
        pos = fix > 0 and math.isfinite(x) and math.isfinite(y)
        lat, lon = enu_to_latlon(x, y, self.datum) if pos else (math.nan, math.nan)
        if self.nmea is not None:
            self.nmea.send(nmea_epoch(t, lat, lon, fix if pos else 0, sigma, yaw))
            return
        if math.isfinite(yaw):
            self.mb.c.heading_imu(t, yaw, heading_acc)
            self.bus.publish("gnss/heading", self.mb.c.last)
        else:  # the receiver has no heading this epoch (REP 145: covariance[0] = -1)
            self.mb.c.heading_imu(t, 0.0)
            msg = self.mb.c.last
            msg.orientation_covariance[0] = -1.0
            self.bus.publish("gnss/heading", msg)
        self.bus.publish("gnss/fix_type", self.T["std_msgs/msg/UInt8"](data=int(fix)))
        self.mb.c.navsatfix(t, lat, lon, self.datum[2], fix, sigma if pos else math.nan,
                            reported=True)  # fmt: skip
        self.bus.publish("gnss/fix", self.mb.c.last)

    def _clock(self, t: float) -> None:
        ns = round(t * 1e9)
        tm = self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        self.bus.publish("clock", self.T["rosgraph_msgs/msg/Clock"](clock=tm))

    def command(self, t: float) -> _Reply:
        """Publish the clock; the node's reply for this period (lockstep) or its newest."""
        self._clock(t)
        if not self.lockstep:
            self._poll(0.0)
            return self.latest
        ns = round(t * 1e9)
        self.publish.append(time.monotonic() - self.t_start)
        # the first answer includes the node's start-up (a first run compiles its kernels)
        limit = self.timeout if self.exchange else max(self.timeout, FIRST_ANSWER_S)
        end = time.monotonic() + limit
        resend = time.monotonic() + 0.5
        while ns not in self.replies:
            if self.stop.is_set():
                raise KeyboardInterrupt
            now = time.monotonic()
            if now > end:
                raise UserError(f"the node did not answer the clock at t = {t:.2f} s "
                                f"within {limit:.0f} s")  # fmt: skip
            if now > resend:  # a lost best-effort clock: the node ignores a repeat
                self._clock(t)
                resend = now + 0.5
            self._poll(0.05)
        r = self.replies.pop(ns)
        ex = time.monotonic() - self.t_start
        self.exchange.append(ex)
        if math.isfinite(r.latency_ms):
            self.overhead.append(ex - r.latency_ms * 1e-3)
        return r

    def close(self) -> None:
        self.bus.close()
        if self.nmea is not None:
            self.nmea.close()


class RemotePipeline:
    """Stands in for ``NavigationPipeline`` (N = 1) in ``run_closed_loop``: the navigator
    is the node on the other side of :class:`VehicleLink`."""

    def __init__(self, link: VehicleLink) -> None:
        from orchardnav.navigation.pipeline import PipelineParams

        self.link = link
        self.n = 1
        self.model_names: list[str] = []
        self.params = PipelineParams()
        self.leg = np.zeros(1, dtype=np.intp)
        self.counters = {
            k: np.zeros(1, dtype=np.int64)
            for k in ("gated_position", "gated_heading", "non_finite", "implausible_encoder")
        }

    def encoders(self, t: float, u: Any, active: Any = None) -> Any:
        if active is None or bool(np.asarray(active)[0]):
            self.link.encoders(float(t), float(u[0, 0]), float(u[0, 1]))
        return np.ones(1, dtype=bool)

    def imu(self, t: float, rate: Any, active: Any = None) -> Any:
        if active is None or bool(np.asarray(active)[0]):
            self.link.imu(float(t), float(np.asarray(rate)[0]))
        return np.zeros(1, dtype=bool)

    def gnss(self, t: float, batch: Any) -> Any:
        if bool(batch.arrived[0]):
            self.link.gnss(float(t), batch.z[0], int(batch.fix[0]), float(batch.h_acc[0]),
                           float(batch.heading_acc[0]))  # fmt: skip
        return np.zeros(1, dtype=bool)

    def command(self, t: float, active: Any = None) -> Any:
        from orchardnav.navigation.pipeline import CommandBatch
        from orchardnav.paths.path import Projection
        from orchardnav.safety import integrity as ig

        r = self.link.command(float(t))
        self.leg[0] = r.leg
        for k, v in r.counters.items():
            self.counters[k][0] = v
        nan = np.full(1, np.nan)
        status = {"go": ig.GO, "slow": ig.SLOW}.get(r.status, ig.STOP)
        proj = Projection(*([nan] * len(Projection._fields)))
        return CommandBatch(
            u=np.array([r.u], dtype=float),
            v=nan,
            omega=nan,
            proj=proj,
            sigma_lat=nan,
            status=np.array([status], dtype=np.int64),
            reason=np.zeros(1, dtype=np.int64),
            has_estimate=np.array([r.reason != "no fix yet"]),
            at_end=np.array([r.reason == "end of path"]),
        )

    def controller_stats(self) -> None:
        return None


def _stats_ms(v: list[float]) -> dict[str, float]:
    a = np.asarray(v, dtype=float) * 1e3
    a = a[np.isfinite(a)]
    if not a.size:
        return {"n": 0, "median": math.nan, "p99": math.nan, "mean": math.nan, "max": math.nan}
    return {
        "n": int(a.size),
        "median": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "mean": float(a.mean()),
        "max": float(a.max()),
    }


def run_sim_vehicle(
    scenario_name: str,
    seed: int = 0,
    domain_id: int = 0,
    lockstep: bool = False,
    nmea_port: int | None = None,
    out: str | os.PathLike[str] = "orchardnav-sil",
    method: str = "proposed",
    datum: tuple[float, float, float] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run one trial of ``scenario_name`` (seed ``seed``) as the vehicle of a node on DDS
    domain ``domain_id``; write and return ``summary.json`` (``orchardnav run``'s, plus a
    ``sil`` section: mode, transport, timing)."""
    from orchardnav.evaluation.summary import build_summary
    from orchardnav.io.bagwriter import SIM_DATUM
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    if lockstep and nmea_port is not None:
        raise UserError("--lockstep needs the GNSS on DDS (an NMEA stream has no sim time)")
    sc = load_scenario(scenario_name)
    meths = get_methods([method])
    outdir = FsPath(out)
    if outdir.exists() and not outdir.is_dir():
        raise UserError(f"--out {outdir}: exists and is not a directory")
    stop = threading.Event()
    old = {}
    if threading.current_thread() is threading.main_thread():

        def on_signal(signum: int, _frame: Any) -> None:
            stop.set()

        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, on_signal)
    nmea = NmeaServer(nmea_port) if nmea_port is not None else None
    link = VehicleLink(domain_id, datum or SIM_DATUM, lockstep, nmea, stop=stop)
    try:
        if progress:
            progress(f"sim-vehicle: waiting for the node on domain {domain_id}")
        link.wait_for_node()
        if stop.is_set():
            raise KeyboardInterrupt
        t0 = time.perf_counter()
        res = run_closed_loop(sc, meths, [seed], pipelines=lambda *_: RemotePipeline(link))
        if stop.is_set():
            raise KeyboardInterrupt
        wall = time.perf_counter() - t0
    finally:
        link.close()
        for s, h in old.items():
            signal.signal(s, h)
    summary = build_summary(res, seed)
    summary["wall_time_s"] = wall
    summary["outputs"] = str(outdir)
    n = len(link.exchange) if lockstep else None
    lat = _stats_ms(link.latency)
    sil: dict[str, Any] = {
        "mode": "lockstep" if lockstep else "realtime",
        "gnss": "nmea" if nmea is not None else "dds",
        "domain_id": int(domain_id),
        "commands_received": int(link.n_commands),
        "node_input_to_command_ms": lat,
    }
    if lockstep:
        sil["periods"] = n
        sil["exchange_ms"] = _stats_ms(link.exchange)
        sil["overhead_ms"] = _stats_ms(link.overhead)
        sil["vehicle_publish_ms"] = _stats_ms(link.publish)
        sil["wall_per_period_ms"] = 1e3 * wall / max(n or 1, 1)
    summary["sil"] = sil
    outdir.mkdir(parents=True, exist_ok=True)
    (outdir / "summary.json").write_text(
        json.dumps(summary, indent=2, allow_nan=True), encoding="utf-8"
    )
    return summary


__all__ = ["RemotePipeline", "VehicleLink", "enu_to_latlon", "nmea_epoch", "run_sim_vehicle"]
