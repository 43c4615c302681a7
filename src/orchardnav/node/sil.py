"""``orchardnav sil``: ``sim-vehicle`` and ``node`` as two OS processes on loopback, supervised.

DDS is pinned to 127.0.0.1 with multicast off (the CycloneDDS configuration every test
uses). The node is configured as the scenario's navigator (``node.scenario``) with the
watchdog armed without an enable (simulation) and its fix age set to the integrity
monitor's stop age, so that the watchdog can only zero a command the navigator zeroes
too (the in-process run has no watchdog; docs/vehicle.md). Lockstep (default): the node
runs on sim time (``use_sim_time``, header stamps, one tick per clock message); real time
(``--realtime``): both on the wall clock, the node stamping inputs on arrival.

Supervision: when either process ends before the trial is over, the other is stopped
(SIGINT: the node sends its final zero command) and the run fails with one line naming the
process that died. The processes' output goes to ``sim-vehicle.log`` and ``node.log`` in
the output directory.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

from orchardnav.errors import UserError


class ProcessDied(UserError):
    """One of the two processes ended before the trial did (the message names it)."""


@dataclass
class SilPlan:
    """The two command lines and their environment."""

    sim: list[str]
    node: list[str]
    env: dict[str, str]
    out: FsPath


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def _toml_str(v: str) -> str:
    return json.dumps(v)  # a TOML basic string


def plan(
    scenario: str,
    seed: int = 0,
    transport: str = "dds",
    domain_id: int = 0,
    realtime: bool = False,
    out: str | os.PathLike[str] | None = None,
    method: str = "proposed",
) -> SilPlan:
    """The sim-vehicle and node command lines of a SIL run (nothing started)."""
    from orchardnav.node.transports.dds import loopback_xml
    from orchardnav.sim.scenario import builtin_names, load_scenario

    if transport not in ("dds", "nmea"):
        raise UserError(f"--transport {transport!r}: expected dds or nmea")
    if transport == "nmea" and not realtime:
        raise UserError("--transport nmea needs --realtime (an NMEA stream has no sim time)")
    sc = load_scenario(scenario)
    ref = scenario if scenario in builtin_names() else str(FsPath(scenario).resolve())
    outdir = FsPath(out) if out is not None else FsPath(tempfile.mkdtemp(prefix="orchardnav-sil-"))
    py = [sys.executable, "-m", "orchardnav"]
    sim = [*py, "sim-vehicle", ref, "--seed", str(seed), "--domain-id", str(domain_id),
           "--out", str(outdir), "--method", method]  # fmt: skip
    node = [*py, "node", "--transport", "dds", "--domain-id", str(domain_id), "--status", "off"]
    sets = {
        "node.scenario": _toml_str(ref),
        "node.method": _toml_str(method),
        "node.diagnostics_hz": repr(float(sc.sim.control_hz)),
        "watchdog.require_enable": "false",
        "watchdog.fix_max_age": repr(float(sc.integrity.stop_fix_age)),
    }
    if realtime:
        if transport == "nmea":
            port = _free_port()
            sim += ["--nmea-port", str(port)]
            node += ["--gnss", f"tcp://127.0.0.1:{port}"]
    else:
        sim.append("--lockstep")
        sets.update({
            "node.use_sim_time": "true",
            "node.stamps": '"header"',
            "node.tick_on_clock": "true",
        })  # fmt: skip
    for k, v in sets.items():
        node += ["--set", f"{k}={v}"]
    env = dict(os.environ)
    env["CYCLONEDDS_URI"] = loopback_xml()
    env["PYTHONUNBUFFERED"] = "1"
    return SilPlan(sim, node, env, outdir)


def _die_with_parent() -> None:
    """In the child (Linux): SIGINT when ``sil`` itself dies, so that a killed supervisor
    leaves no node running (the node then sends its final zero command)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGINT)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _describe(rc: int) -> str:
    if rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return f"exit code {rc}"


def _last_line(path: FsPath) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1][:200] if lines else ""


def _stop(p: subprocess.Popen[bytes], timeout: float = 10.0) -> int:
    """SIGINT (the node's final zero command), then SIGKILL after ``timeout``."""
    if p.poll() is None:
        try:
            p.send_signal(signal.SIGINT)
        except ProcessLookupError:
            pass
    try:
        return p.wait(timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.wait(5.0)


def run_sil(pl: SilPlan, announce: Any = None, timeout: float | None = None) -> dict[str, Any]:
    """Start both processes, supervise them, return the trial's summary.

    Raises :class:`ProcessDied` (one line naming the process) when either ends before the
    trial did; ``announce(line)`` gets the start-up line with both process ids."""
    pl.out.mkdir(parents=True, exist_ok=True)
    summary_file = pl.out / "summary.json"
    if summary_file.exists():
        summary_file.unlink()
    logs = {n: open(pl.out / f"{n}.log", "wb") for n in ("sim-vehicle", "node")}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    interrupted = [False]

    def on_signal(signum: int, _frame: Any) -> None:
        interrupted[0] = True

    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for name, cmd in (("sim-vehicle", pl.sim), ("node", pl.node)):
            procs[name] = subprocess.Popen(
                cmd, env=pl.env, stdin=subprocess.DEVNULL, stdout=logs[name],
                stderr=subprocess.STDOUT, start_new_session=True,
                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
            )  # fmt: skip
        if announce is not None:
            announce(
                f"sil: sim-vehicle pid {procs['sim-vehicle'].pid}, node pid {procs['node'].pid}"
                f" (logs in {pl.out})"
            )
        t_end = None if timeout is None else time.monotonic() + timeout
        sim, node = procs["sim-vehicle"], procs["node"]
        while True:
            if interrupted[0]:
                for p in procs.values():
                    _stop(p)
                raise UserError("sil: interrupted; stopped the sim-vehicle and the node")
            rc_sim, rc_node = sim.poll(), node.poll()
            if rc_sim is not None:
                if rc_sim == 0 and summary_file.is_file():
                    _stop(node)
                    break
                _stop(node)
                why = _last_line(pl.out / "sim-vehicle.log")
                raise ProcessDied(
                    f"sil: the sim-vehicle (pid {sim.pid}) died mid-run ({_describe(rc_sim)})"
                    f"; stopped the node" + (f" [{why}]" if why and rc_sim > 0 else "")
                )
            if rc_node is not None:
                _stop(sim)
                why = _last_line(pl.out / "node.log")
                raise ProcessDied(
                    f"sil: the node (pid {node.pid}) died mid-run ({_describe(rc_node)})"
                    f"; stopped the sim-vehicle" + (f" [{why}]" if why and rc_node > 0 else "")
                )
            if t_end is not None and time.monotonic() > t_end:
                for p in procs.values():
                    _stop(p)
                raise UserError(f"sil: no result within {timeout:.0f} s; stopped both")
            time.sleep(0.05)
    finally:
        for p in procs.values():
            if p.poll() is None:
                _stop(p)
        for f in logs.values():
            f.close()
        for s, h in old.items():
            signal.signal(s, h)
    return json.loads(summary_file.read_text(encoding="utf-8"))


__all__ = ["ProcessDied", "SilPlan", "plan", "run_sil"]
