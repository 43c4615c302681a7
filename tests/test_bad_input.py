"""Bad input to every CLI command, as a user runs it (``python -m orchardnav ...``).

Every case must answer with exactly one line on stderr starting ``error:``, exit code 2 and
no traceback, within a few seconds.

Each case is its own process running ``python -m orchardnav ARGS`` (``runpy`` of the
package's ``__main__``, stdin from /dev/null, stdout/stderr captured). To keep ~90 cases
within a few seconds, a runner process imports the CLI and its heavy dependencies once
and forks one child per case (``_RUNNER``); ``test_forked_runner_matches_a_real_subprocess``
checks on a sample that a plain ``subprocess.run([python, "-m", "orchardnav", ...])``
gives the same exit code and stderr. Cases marked ``xfail(strict=True)`` are known
failures reported to the owners of the code (docs/faults.md); the marker goes when they
are fixed.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

NMEA_NO_FIX = (
    "$GPGGA,120000.00,4807.038,N,01131.000,E,0,00,99.9,545.4,M,46.9,M,,*4D\r\n"
    "$GPRMC,120000.00,V,4807.038,N,01131.000,E,0.0,0.0,230394,,,N*55\r\n"
)
PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)) * 4

# file name -> content (bytes) or None for "make a directory"; "sock" is a unix socket
FILES: dict[str, bytes | None] = {
    "empty.toml": b"",
    "empty.csv": b"",
    "empty.log": b"",
    "empty.geojson": b"",
    "binary.toml": PNG,
    "binary.csv": PNG,
    "binary.log": PNG,
    "nmea.toml": NMEA_NO_FIX.encode(),
    "nofix.nmea": NMEA_NO_FIX.encode(),
    "adir.toml": None,
    "adir.csv": None,
    "adir.log": None,
    "syntax.toml": b"speed = = 1\n",
    "negative.toml": b"speed = -1.0\n",
    "type.toml": b'speed = "fast"\n',
    "unknown.toml": b"colour = 1\n",
    "section.toml": b"[weather]\nrain = true\n",
    "kind.toml": b'[route]\nkind = "spiral"\n',
    "nan.toml": b"speed = nan\n",
    "rate.toml": b"[gnss]\nrate_hz = 7.0\n",
    "fault.toml": b"[[encoders.faults]]\nstart = 5.0\nend = 1.0\n",
    "outage.toml": b"[[gnss.outages]]\nstart = 5.0\nend = 1.0\n",
    "wp_missing.toml": b'[route]\nkind = "waypoints"\nfile = "nowhere.csv"\n',
    "wp_one.toml": b'[route]\nkind = "waypoints"\nfile = "one.csv"\n',
    "wp_dup.toml": b'[route]\nkind = "waypoints"\nfile = "dup.csv"\n',
    "wp_nofile.toml": b'[route]\nkind = "waypoints"\n',
    "one.csv": b"x,y\n0,0\n",
    "dup.csv": b"x,y\n1,1\n1,1\n1,1\n",
    "header.csv": b"x,y\n",
    "nan.csv": b"x,y\n0,0\nnan,1\n10,0\n",
    "text.csv": b"x,y\n0,zero\n10,0\n",
    "nocols.csv": b"a,b\n0,0\n10,0\n",
    "zigzag.csv": b"x,y\n0,0\n5,0\n5.5,3\n6,0\n12,0\n",
    "line.csv": b"x,y\n0,0\n50,0\n",
    "far.csv": b"x,y\n10000,10000\n10050,10000\n",
    "point.geojson": json.dumps(
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [11.5, 48.1]}}
    ).encode(),
    "notgeo.geojson": b'{"type": "Foo"}',
    "broken.geojson": b'{"type": "FeatureCollection", "features": [',
    "enc_nocols.csv": b"time,a\n0,1\n",
    "enc_text.csv": b"t,omega_left,omega_right\n0,fast,1\n",
    "track.csv": b"t,x,y,fix\n0,0,0,4\n0.1,0.1,0,4\n0.2,0.2,0,4\n",
    "rows.csv": b"id,start_x,start_y,end_x,end_y\n1,0,0,50,0\n2,0,3.5,50,3.5\n",
    "rows_one.csv": b"id,start_x,start_y,end_x,end_y\n1,0,0,50,0\n",
    "rows_nocols.csv": b"id,a,b\n1,0,0\n2,0,3.5\n",
    "bowtie.geojson": json.dumps(
        {"type": "Polygon", "coordinates": [[[-5, -5], [60, 10], [60, -5], [-5, 10], [-5, -5]]]}
    ).encode(),
}

# (id, command words; "{name}" is a path in the fixture folder, "{out}" a fresh output path)
CASES: list[tuple[str, list[str]]] = [
    # ---- run
    ("run-missing", ["run", "{missing.toml}"]),
    ("run-directory", ["run", "{adir.toml}"]),
    ("run-socket", ["run", "{sock}"]),
    ("run-empty", ["run", "{empty.toml}", "--trials", "1"]),
    ("run-binary", ["run", "{binary.toml}"]),
    ("run-wrong-format-nmea", ["run", "{nmea.toml}"]),
    ("run-toml-syntax", ["run", "{syntax.toml}"]),
    ("run-toml-negative", ["run", "{negative.toml}"]),
    ("run-toml-type", ["run", "{type.toml}"]),
    ("run-toml-unknown-key", ["run", "{unknown.toml}"]),
    ("run-toml-unknown-section", ["run", "{section.toml}"]),
    ("run-toml-bad-literal", ["run", "{kind.toml}"]),
    ("run-toml-nan", ["run", "{nan.toml}"]),
    ("run-toml-rate", ["run", "{rate.toml}"]),
    ("run-toml-encoder-fault-order", ["run", "{fault.toml}"]),
    ("run-toml-outage-order", ["run", "{outage.toml}"]),
    ("run-waypoints-missing", ["run", "{wp_missing.toml}", "--out", "{out}"]),
    ("run-waypoints-one-point", ["run", "{wp_one.toml}", "--out", "{out}"]),
    ("run-waypoints-duplicates", ["run", "{wp_dup.toml}", "--out", "{out}"]),
    ("run-waypoints-no-file", ["run", "{wp_nofile.toml}"]),
    ("run-unknown-method", ["run", "straight", "--methods", "nope"]),
    ("run-zero-trials", ["run", "straight", "--trials", "0"]),
    ("run-out-is-a-file", ["run", "vineyard", "--trials", "1", "--out", "{line.csv}"]),
    ("run-methods-file-missing", ["run", "straight", "--methods-file", "{missing.toml}"]),
    ("run-methods-file-scenario", ["run", "straight", "--methods-file", "{negative.toml}"]),
    ("run-zero-jobs", ["run", "straight", "--jobs", "0"]),
    ("run-negative-jobs", ["run", "straight", "--jobs", "-5"]),
    # ---- methods
    ("methods-extra-argument", ["methods", "proposed"]),
    # ---- tune
    ("tune-evaluation-seeds", ["tune", "--method", "baseline", "--seeds", "0-3"]),
    ("tune-bad-seeds", ["tune", "--seeds", "abc"]),
    ("tune-unknown-method", ["tune", "--method", "nope"]),
    ("tune-workers-no-storage", ["tune", "--workers", "2", "--seeds", "100000-100000"]),
    ("tune-bad-storage", ["tune", "--storage", "nosuch://x", "--seeds", "100000-100000"]),
    ("tune-missing-scenario", ["tune", "{missing.toml}", "--method", "baseline"]),
    # ---- scenarios / scenario show
    ("scenario-show-unknown", ["scenario", "show", "nope"]),
    ("scenario-show-path", ["scenario", "show", "{negative.toml}"]),
    # ---- inspect
    ("inspect-missing", ["inspect", "{missing.log}"]),
    ("inspect-directory", ["inspect", "{adir.log}"]),
    ("inspect-socket", ["inspect", "{sock}"]),
    ("inspect-empty", ["inspect", "{empty.log}"]),
    ("inspect-binary", ["inspect", "{binary.log}"]),
    ("inspect-no-fix", ["inspect", "{nofix.nmea}"]),
    ("inspect-toml", ["inspect", "{negative.toml}"]),
    ("inspect-bad-format-option", ["inspect", "{nofix.nmea}", "--format", "gpx"]),
    # ---- route fit
    ("route-fit-missing", ["route", "fit", "{missing.csv}", "--out", "{out}"]),
    ("route-fit-directory", ["route", "fit", "{adir.csv}", "--out", "{out}"]),
    ("route-fit-socket", ["route", "fit", "{sock}", "--out", "{out}"]),
    ("route-fit-empty", ["route", "fit", "{empty.csv}", "--out", "{out}"]),
    ("route-fit-binary", ["route", "fit", "{binary.csv}", "--out", "{out}"]),
    ("route-fit-header-only", ["route", "fit", "{header.csv}", "--out", "{out}"]),
    ("route-fit-one-point", ["route", "fit", "{one.csv}", "--out", "{out}"]),
    ("route-fit-duplicates", ["route", "fit", "{dup.csv}", "--out", "{out}"]),
    ("route-fit-nan", ["route", "fit", "{nan.csv}", "--out", "{out}"]),
    ("route-fit-text-value", ["route", "fit", "{text.csv}", "--out", "{out}"]),
    ("route-fit-no-xy-columns", ["route", "fit", "{nocols.csv}", "--out", "{out}"]),
    ("route-fit-strict-radius", ["route", "fit", "{zigzag.csv}", "--strict", "--out", "{out}"]),
    ("route-fit-geojson-one-point", ["route", "fit", "{point.geojson}", "--out", "{out}"]),
    ("route-fit-geojson-wrong", ["route", "fit", "{notgeo.geojson}", "--out", "{out}"]),
    ("route-fit-geojson-broken", ["route", "fit", "{broken.geojson}", "--out", "{out}"]),
    ("route-fit-geojson-empty", ["route", "fit", "{empty.geojson}", "--out", "{out}"]),
    ("route-fit-bad-r-min", ["route", "fit", "{line.csv}", "--r-min", "-1", "--out", "{out}"]),
    ("route-fit-bad-ds", ["route", "fit", "{line.csv}", "--ds", "0", "--out", "{out}"]),
    ("route-fit-out-is-dir", ["route", "fit", "{line.csv}", "--out", "{adir.csv}"]),
    # ---- route generate
    *[
        (f"route-generate-{tag}", ["route", "generate", *args, "--out", "{out}"])
        for tag, args in [
            ("zero-rows", ["--rows", "0", "--length", "50", "--spacing", "3", "--r-min", "2"]),
            (
                "negative-length",
                ["--rows", "2", "--length", "-5", "--spacing", "3", "--r-min", "2"],
            ),
            ("zero-spacing", ["--rows", "2", "--length", "50", "--spacing", "0", "--r-min", "2"]),
            ("zero-r-min", ["--rows", "2", "--length", "50", "--spacing", "3", "--r-min", "0"]),
            ("nan-r-min", ["--rows", "2", "--length", "50", "--spacing", "3", "--r-min", "nan"]),
            ("inf-length", ["--rows", "2", "--length", "inf", "--spacing", "3", "--r-min", "2"]),
            (
                "bad-turn",
                [
                    "--rows",
                    "2",
                    "--length",
                    "50",
                    "--spacing",
                    "3",
                    "--r-min",
                    "2",
                    "--first-turn",
                    "up",
                ],
            ),
            (
                "nan-azimuth",
                [
                    "--rows",
                    "2",
                    "--length",
                    "50",
                    "--spacing",
                    "3",
                    "--r-min",
                    "2",
                    "--azimuth",
                    "nan",
                ],
            ),
            (
                "bad-datum",
                [
                    "--rows",
                    "2",
                    "--length",
                    "50",
                    "--spacing",
                    "3",
                    "--r-min",
                    "2",
                    "--origin-lat",
                    "95",
                    "--origin-lon",
                    "0",
                ],
            ),
            ("missing-option", ["--rows", "2", "--length", "50", "--spacing", "3"]),
        ]
    ],
    # ---- route rows
    ("route-rows-missing", ["route", "rows", "{missing.csv}", "--out", "{out}"]),
    ("route-rows-missing-columns", ["route", "rows", "{rows_nocols.csv}", "--out", "{out}"]),
    ("route-rows-one-row", ["route", "rows", "{rows_one.csv}", "--out", "{out}"]),
    (
        "route-rows-self-intersecting-boundary",
        [
            "route",
            "rows",
            "{rows.csv}",
            "--headland-boundary",
            "{bowtie.geojson}",
            "--out",
            "{out}",
        ],
    ),
    (
        "route-rows-unknown-turn",
        ["route", "rows", "{rows.csv}", "--turn", "loop", "--out", "{out}"],
    ),
    (
        "route-rows-bad-order",
        ["route", "rows", "{rows.csv}", "--order", "skip-x", "--out", "{out}"],
    ),
    ("route-rows-bad-crs", ["route", "rows", "{rows.csv}", "--crs", "EPSG:0", "--out", "{out}"]),
    # ---- evaluate
    (
        "evaluate-reference-missing",
        ["evaluate", "--reference", "{missing.csv}", "--track", "{track.csv}"],
    ),
    (
        "evaluate-reference-empty",
        ["evaluate", "--reference", "{empty.csv}", "--track", "{track.csv}"],
    ),
    (
        "evaluate-reference-directory",
        ["evaluate", "--reference", "{adir.csv}", "--track", "{track.csv}"],
    ),
    (
        "evaluate-reference-one-point",
        ["evaluate", "--reference", "{one.csv}", "--track", "{track.csv}"],
    ),
    (
        "evaluate-reference-duplicates",
        ["evaluate", "--reference", "{dup.csv}", "--track", "{track.csv}"],
    ),
    (
        "evaluate-reference-binary",
        ["evaluate", "--reference", "{binary.csv}", "--track", "{track.csv}"],
    ),
    (
        "evaluate-track-missing",
        ["evaluate", "--reference", "{line.csv}", "--track", "{missing.log}"],
    ),
    ("evaluate-track-empty", ["evaluate", "--reference", "{line.csv}", "--track", "{empty.log}"]),
    ("evaluate-track-binary", ["evaluate", "--reference", "{line.csv}", "--track", "{binary.log}"]),
    ("evaluate-track-socket", ["evaluate", "--reference", "{line.csv}", "--track", "{sock}"]),
    ("evaluate-track-no-fix", ["evaluate", "--reference", "{line.csv}", "--track", "{nofix.nmea}"]),
    ("evaluate-track-far-away", ["evaluate", "--reference", "{far.csv}", "--track", "{track.csv}"]),
    # ---- replay
    ("replay-missing", ["replay", "{missing.log}", "--out", "{out}"]),
    ("replay-directory", ["replay", "{adir.log}", "--out", "{out}"]),
    ("replay-empty", ["replay", "{empty.log}", "--out", "{out}"]),
    ("replay-binary", ["replay", "{binary.log}", "--out", "{out}"]),
    ("replay-no-fix", ["replay", "{nofix.nmea}", "--out", "{out}"]),
    (
        "replay-encoders-missing",
        ["replay", "{track.csv}", "--encoders", "{missing.csv}", "--out", "{out}"],
    ),
    (
        "replay-encoders-empty",
        ["replay", "{track.csv}", "--encoders", "{empty.csv}", "--out", "{out}"],
    ),
    (
        "replay-encoders-no-columns",
        ["replay", "{track.csv}", "--encoders", "{enc_nocols.csv}", "--out", "{out}"],
    ),
    (
        "replay-encoders-text",
        ["replay", "{track.csv}", "--encoders", "{enc_text.csv}", "--out", "{out}"],
    ),
    (
        "replay-encoders-binary",
        ["replay", "{track.csv}", "--encoders", "{binary.csv}", "--out", "{out}"],
    ),
    (
        "replay-reference-one-point",
        ["replay", "{track.csv}", "--reference", "{one.csv}", "--out", "{out}"],
    ),
    ("replay-unknown-method", ["replay", "{track.csv}", "--method", "nope", "--out", "{out}"]),
    ("replay-out-is-a-file", ["replay", "{track.csv}", "--out", "{line.csv}"]),
    # ---- calibrate
    ("calibrate-missing", ["calibrate", "{missing.log}"]),
    ("calibrate-directory", ["calibrate", "{adir.log}"]),
    ("calibrate-binary", ["calibrate", "{binary.log}"]),
    ("calibrate-no-fix", ["calibrate", "{nofix.nmea}", "--encoders", "{missing.csv}"]),
    ("calibrate-no-encoders", ["calibrate", "{track.csv}"]),
    ("calibrate-missing-encoders", ["calibrate", "{track.csv}", "--encoders", "{missing.csv}"]),
    ("calibrate-check-missing", ["calibrate", "{track.csv}", "--check", "{missing.toml}"]),
    # ---- benchmark (when the build has it)
    ("benchmark-unknown-scenario", ["benchmark", "stress", "--scenarios", "nope"]),
    ("benchmark-missing-scenario-file", ["benchmark", "stress", "--scenarios", "{missing.toml}"]),
    ("benchmark-invalid-toml-value", ["benchmark", "stress", "--scenarios", "{negative.toml}"]),
    ("benchmark-binary-scenario", ["benchmark", "ablation", "--scenario", "{binary.toml}"]),
    ("benchmark-unknown-method", ["benchmark", "paper", "--methods", "nope"]),
    ("benchmark-zero-trials-scale", ["benchmark", "paper", "--trials-scale", "0"]),
    ("benchmark-nan-trials-scale", ["benchmark", "paper", "--trials-scale", "nan"]),
    ("benchmark-unknown-subcommand", ["benchmark", "nope"]),
    ("benchmark-negative-jobs", ["benchmark", "paper", "--jobs", "-5"]),
    ("benchmark-zero-jobs", ["benchmark", "ablation", "--jobs", "0"]),
    # ---- node (each fails before any transport starts)
    ("node-config-missing", ["node", "--config", "{missing.toml}"]),
    ("node-config-syntax", ["node", "--config", "{syntax.toml}"]),
    ("node-config-unknown-table", ["node", "--config", "{section.toml}"]),
    ("node-config-binary", ["node", "--config", "{binary.toml}"]),
    ("node-no-input", ["node"]),
    ("node-bad-transport", ["node", "--transport", "zenoh"]),
    ("node-bad-gnss-scheme", ["node", "--gnss", "ftp://127.0.0.1:1"]),
    ("node-negative-age", ["node", "--gnss", "tcp://127.0.0.1:1", "--fix-max-age", "-1"]),
    ("node-bad-set", ["node", "--set", "colour=red"]),
    ("node-unknown-set", ["node", "--set", "node.colour=1"]),
    ("node-path-missing", ["node", "--gnss", "tcp://127.0.0.1:1", "--path", "{missing.csv}"]),
    ("node-path-one-point", ["node", "--gnss", "tcp://127.0.0.1:1", "--path", "{one.csv}"]),
    ("node-record-not-mcap", ["node", "--gnss", "tcp://127.0.0.1:1", "--record", "{out}/x.db3"]),
    ("node-dbc-missing", ["node", "--can", "virtual:x", "--dbc", "{missing.csv}"]),
    ("node-enable-dds-no-dds", ["node", "--gnss", "tcp://127.0.0.1:1", "--enable-source", "dds"]),
    ("node-bad-distro", ["node", "--transport", "dds", "--ros-distro", "rolling"]),
    # ---- software in the loop
    ("sil-unknown-scenario", ["sil", "no-such-scenario"]),
    ("sil-scenario-syntax", ["sil", "{syntax.toml}"]),
    ("sil-bad-transport", ["sil", "straight", "--transport", "zenoh"]),
    ("sil-nmea-lockstep", ["sil", "straight", "--transport", "nmea"]),
    ("sim-vehicle-missing", ["sim-vehicle", "{missing.toml}"]),
    ("sim-vehicle-bad-transport", ["sim-vehicle", "straight", "--transport", "zenoh"]),
    ("sim-vehicle-lockstep-nmea", ["sim-vehicle", "straight", "--lockstep", "--nmea-port", "0"]),
    # ---- unknown command / option
    ("unknown-command", ["frobnicate"]),
    ("unknown-option", ["run", "straight", "--colour", "red"]),
]

#: known failures, reported (docs/faults.md); strict: the marker must go once fixed
KNOWN: dict[str, str] = {}
#: a correct error is immediate; a case still running after this many seconds failed
#: (known failures that start real work get a shorter leash)
TIMEOUT_S = 10.0
TIMEOUT_KNOWN_S = 3.0
#: cases also run as a plain `python -m orchardnav` subprocess (one per command)
REAL = [
    "run-toml-negative",
    "scenario-show-unknown",
    "inspect-binary",
    "route-fit-one-point",
    "route-generate-zero-rows",
    "evaluate-track-empty",
    "replay-encoders-no-columns",
    "unknown-command",
]

_RUNNER = r"""
import importlib, json, os, runpy, signal, sys, tempfile, time, traceback
cases = json.load(sys.stdin)
import orchardnav.cli  # noqa: F401  the CLI and, below, what its commands import lazily
for name in ("numpy", "scipy.interpolate", "scipy.spatial", "pydantic", "rich.console",
             "rich.table", "orchardnav.sim.scenario", "orchardnav.sim.methods",
             "orchardnav.io.detect", "orchardnav.io.route_io", "orchardnav.paths",
             "orchardnav.evaluation.drive", "orchardnav.evaluation.replay"):
    try:
        importlib.import_module(name)
    except Exception:
        pass
jobs = int(os.environ.get("BAD_INPUT_JOBS", "2"))
results, running, queue = {}, {}, list(cases)
while queue or running:
    while queue and len(running) < jobs:
        c = queue.pop(0)
        fo, fe = tempfile.TemporaryFile(), tempfile.TemporaryFile()
        sys.stdout.flush(); sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                os.chdir(c["cwd"])
                os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
                os.dup2(fo.fileno(), 1)
                os.dup2(fe.fileno(), 2)
                os.environ["COLUMNS"] = "200"
                sys.argv = ["orchardnav", *c["args"]]
                try:
                    runpy.run_module("orchardnav", run_name="__main__", alter_sys=True)
                    code = 0
                except SystemExit as e:
                    if e.code is None or isinstance(e.code, int):
                        code = e.code or 0
                    else:
                        print(e.code, file=sys.stderr)
                        code = 1
                except BaseException:
                    traceback.print_exc()
                    code = 1
            finally:
                try:
                    sys.stdout.flush(); sys.stderr.flush()
                finally:
                    os._exit(code)
        running[pid] = (c, fo, fe, time.monotonic())
    time.sleep(0.005)
    for pid, (c, fo, fe, t0) in list(running.items()):
        done, status = os.waitpid(pid, os.WNOHANG)
        timed_out = False
        if not done and time.monotonic() - t0 > c["timeout"]:
            os.kill(pid, signal.SIGKILL)
            done, status = os.waitpid(pid, 0)
            timed_out = True
        if done:
            fo.seek(0); fe.seek(0)
            results[c["id"]] = dict(
                rc=os.waitstatus_to_exitcode(status), timed_out=timed_out,
                stdout=fo.read().decode("utf-8", "replace"),
                stderr=fe.read().decode("utf-8", "replace"),
            )
            del running[pid]
json.dump(results, sys.stdout)
"""


def _commands() -> set[str]:
    r = subprocess.run(
        [sys.executable, "-m", "orchardnav", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "COLUMNS": "120"},
    )
    # the plain help (rich_markup_mode=None) lists "  name  description" under "Commands:"
    listing = r.stdout.partition("Commands:")[2]
    return set(re.findall(r"^  (\w[\w-]*)\s", listing, flags=re.M))


@pytest.fixture(scope="session")
def folder(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bad")
    for name, content in FILES.items():
        if content is None:
            (d / name).mkdir()
        else:
            (d / name).write_bytes(content)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.bind(str(d / "sock"))  # the socket file stays after close: open() fails (ENXIO)
    sock.close()
    return d


def _argv(d: Path, case_id: str, words: list[str]) -> list[str]:
    out = []
    for w in words:
        if w == "{out}":
            out.append(str(d / f"out-{case_id}"))
        elif w.startswith("{") and w.endswith("}"):
            out.append(str(d / w[1:-1]))
        else:
            out.append(w)
    return out


@pytest.fixture(scope="session")
def results(folder):
    cases = [
        dict(
            id=cid,
            args=_argv(folder, cid, words),
            cwd=str(folder),
            timeout=TIMEOUT_KNOWN_S if cid in KNOWN else TIMEOUT_S,
        )
        for cid, words in CASES
    ]
    r = subprocess.run(
        [sys.executable, "-c", _RUNNER],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "BAD_INPUT_JOBS": str(max(2, os.cpu_count() or 1))},
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), _commands(), {c["id"]: c["args"] for c in cases}


def _params():
    for cid, words in CASES:
        marks = [pytest.mark.xfail(strict=True, reason=KNOWN[cid])] if cid in KNOWN else []
        yield pytest.param(cid, words[0], id=cid, marks=marks)


def _check(r: dict, cmd: str) -> None:
    assert not r["timed_out"], f"still running after {TIMEOUT_S} s (killed): {cmd}"
    out = r["stdout"] + r["stderr"]
    assert "Traceback" not in out, f"{cmd}\n{out}"
    lines = r["stderr"].strip().splitlines()
    assert len(lines) == 1, f"{cmd}: stderr has {len(lines)} lines:\n{r['stderr']}"
    assert lines[0].startswith("error:"), f"{cmd}: {lines[0]}"
    assert r["rc"] == 2, f"{cmd}: exit {r['rc']}"


@pytest.mark.parametrize("case_id, command", list(_params()))
def test_bad_input_is_one_error_line_and_exit_2(results, case_id, command):
    done, commands, argv = results
    if command not in commands and case_id != "unknown-command":
        pytest.skip(f"no '{command}' command in this build")
    _check(done[case_id], "python -m orchardnav " + " ".join(argv[case_id]))


def test_every_command_has_bad_input_cases(results):
    _, commands, _ = results
    covered = {words[0] for _, words in CASES}
    assert commands, "could not read the command list from --help"
    assert commands - {"scenarios"} <= covered, f"commands without cases: {commands - covered}"


def test_forked_runner_matches_a_real_subprocess(results, folder):
    done, _, argv = results
    words = dict(CASES)

    def real(cid):
        return subprocess.run(
            [sys.executable, "-m", "orchardnav", *_argv(folder, cid, words[cid])],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=folder,
            stdin=subprocess.DEVNULL,
            env={**os.environ, "COLUMNS": "200"},
        )

    with ThreadPoolExecutor(max_workers=4) as pool:
        got = dict(zip(REAL, pool.map(real, REAL), strict=True))
    for cid in REAL:
        r = got[cid]
        cmd = "python -m orchardnav " + " ".join(argv[cid])
        _check(dict(rc=r.returncode, timed_out=False, stdout=r.stdout, stderr=r.stderr), cmd)
        assert r.returncode == done[cid]["rc"] and r.stderr == done[cid]["stderr"], cmd


def test_scenarios_lists_builtins_and_ignores_stdin():
    r = subprocess.run(
        [sys.executable, "-m", "orchardnav", "scenarios"],
        capture_output=True,
        text=True,
        timeout=60,
        input="garbage\n",
    )
    assert r.returncode == 0 and "vineyard" in r.stdout and r.stderr == ""


def _without_file_override() -> list[str]:
    """A command prefix under which chmod 000 stops this process from reading: none for a
    normal user; for root (CI runs as root) util-linux's setpriv dropping the two
    capabilities that let root read any file."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    assert setpriv, "running as root needs util-linux's setpriv to drop CAP_DAC_OVERRIDE"
    caps = "-dac_override,-dac_read_search"
    return [setpriv, f"--inh-caps={caps}", f"--bounding-set={caps}"]


def test_unreadable_file_permissions(tmp_path):
    prefix = _without_file_override()
    f = tmp_path / "locked.toml"
    f.write_text("speed = 1.0\n")
    f.chmod(0)
    try:
        for args in (
            ["run", str(f)],
            ["inspect", str(f)],
            ["route", "fit", str(f), "--out", str(tmp_path / "o")],
        ):
            r = subprocess.run(
                [*prefix, sys.executable, "-m", "orchardnav", *args],
                capture_output=True,
                text=True,
                timeout=120,
            )
            lines = r.stderr.strip().splitlines()
            assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("error:"), args
            assert "Traceback" not in r.stderr
    finally:
        f.chmod(0o600)
