"""Time and peak memory against input size, for the hostile-size cases of docs/faults.md.

    python benchmarks/limits.py [--json] [--scale F] [--only CASE,...]

Each point runs the CLI (or the library) in a fresh subprocess; peak RSS comes from
``os.wait4`` (that child only), time from the wall clock. For every case the growth
exponent b of time ~ size^b and of (RSS - start-up RSS) ~ size^b is fitted on a log-log
scale: b close to 1 is linear, 2 would be quadratic. ``--scale`` multiplies the sizes
(1 = moderate sizes, a few minutes on 2 cores; 8 reaches a 1 GB NMEA file and a bag of
10^6 messages, which need ORCHARDNAV_LIMIT_LOG_BYTES raised and about 11 GB).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from functools import reduce
from pathlib import Path

import numpy as np

CLI = [sys.executable, "-m", "orchardnav"]


def _run(args: list[str], cwd: Path) -> tuple[float, float, int]:
    """(seconds, peak RSS MB, exit code) of one child process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(args, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, ru = os.wait4(p.pid, 0)
    dt = time.perf_counter() - t0
    p.stderr.close()
    return dt, ru.ru_maxrss / 1024.0, os.waitstatus_to_exitcode(status)


def _sentence(body: str) -> str:
    cs = reduce(lambda a, c: a ^ ord(c), body, 0)
    return f"${body}*{cs:02X}\r\n"


def make_nmea(path: Path, epochs: int) -> None:
    """GGA + RMC at 10 Hz (about 150 bytes per epoch)."""
    with path.open("w", newline="") as fh:
        for i in range(epochs):
            t = i / 10.0
            hh, mm, ss = int(t // 3600) % 24, int(t // 60) % 60, t % 60
            tod = f"{hh:02d}{mm:02d}{ss:05.2f}"
            lat = f"{4807.0 + 1e-5 * (i % 100000):.5f}"
            fh.write(_sentence(f"GPGGA,{tod},{lat},N,01131.000,E,4,12,0.6,545.4,M,46.9,M,1.0,0000"))
            fh.write(_sentence(f"GPRMC,{tod},A,{lat},N,01131.000,E,0.5,90.0,150326,,,R"))


def make_waypoints(path: Path, n: int) -> None:
    x = np.arange(n) * 0.5
    y = 2.0 * np.sin(x / 20.0)
    path.write_text("x,y\n" + "\n".join(f"{a:.3f},{b:.4f}" for a, b in zip(x, y, strict=True)))


def make_bag(path: Path, n: int) -> None:
    from orchardnav.io.bagwriter import BagWriter

    with BagWriter(path, overwrite=True) as bw:
        for i in range(n):
            bw.navsatfix(i * 0.01, 48.0 + 1e-8 * i, 11.0, 500.0, 4, sigma=0.02)


def make_straight(path: Path, length: float) -> None:
    path.write_text(f'[route]\nkind = "straight"\nlength = {length}\n\n[sim]\nduration = 120.0\n')


def cases(scale: float) -> dict[str, tuple[str, list[float], object]]:
    """name -> (size unit, sizes, function(size, tmp) -> argv)."""

    def nmea(n: float, tmp: Path) -> list[str]:
        f = tmp / f"log{int(n)}.nmea"
        make_nmea(f, int(n))
        return [*CLI, "inspect", str(f), "--json"]

    def fit(n: float, tmp: Path) -> list[str]:
        f = tmp / f"wp{int(n)}.csv"
        make_waypoints(f, int(n))
        return [*CLI, "route", "fit", str(f), "--out", str(tmp / "fit")]

    def generate(n: float, tmp: Path) -> list[str]:
        size = ["--rows", str(int(n)), "--length", "100", "--spacing", "3.75", "--r-min", "2.5"]
        return [*CLI, "route", "generate", *size, "--out", str(tmp / "rg")]

    def bag(n: float, tmp: Path) -> list[str]:
        f = tmp / f"b{int(n)}.mcap"
        make_bag(f, int(n))
        return [*CLI, "inspect", str(f), "--json"]

    def straight(n: float, tmp: Path) -> list[str]:
        f = tmp / f"s{int(n)}.toml"
        make_straight(f, n)
        opts = ["--trials", "1", "--json", "--no-plots", "--out", str(tmp / "o")]
        return [*CLI, "run", str(f), *opts]

    s = scale
    return {
        "nmea-inspect": ("epochs", [s * 5e4, s * 2e5, s * 8e5], nmea),
        "route-fit": ("waypoints", [s * 5e3, s * 2e4, s * 8e4], fit),
        "route-generate": ("rows", [s * 20, s * 80, s * 320], generate),
        "bag-inspect": ("messages", [s * 1e4, s * 4e4, s * 1.2e5], bag),
        "run-straight": ("m", [130.0, 1e4, 5e4], straight),
    }


def exponent(sizes: list[float], values: list[float]) -> float:
    """Least-squares slope of log(value) against log(size)."""
    x = np.log(np.asarray(sizes))
    y = np.log(np.maximum(np.asarray(values), 1e-3))
    return float(np.polyfit(x, y, 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    ap.add_argument("--scale", type=float, default=1.0, help="multiply the sizes")
    ap.add_argument("--only", default="", help="comma-separated case names")
    a = ap.parse_args()
    only = {c for c in a.only.split(",") if c}
    out: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        base_t, base_m, _ = _run([*CLI, "--help"], tmp)
        for name, (unit, sizes, make) in cases(a.scale).items():
            if only and name not in only:
                continue
            rows = []
            for n in sizes:
                argv = make(n, tmp)  # type: ignore[operator]
                t, m, rc = _run(argv, tmp)
                rows.append({"size": n, "seconds": t, "peak_rss_mb": m, "exit": rc})
            out[name] = {
                "unit": unit,
                "points": rows,
                "time_exponent": exponent(sizes, [r["seconds"] - base_t for r in rows]),
                "memory_exponent": exponent(sizes, [r["peak_rss_mb"] - base_m for r in rows]),
            }
    if a.json:
        print(json.dumps({"startup": {"seconds": base_t, "peak_rss_mb": base_m}, **out}, indent=2))
        return
    print(f"start-up (orchardnav --help): {base_t:.2f} s, {base_m:.0f} MB")
    print(f"{'case':16s} {'size':>12s} {'unit':>10s} {'time [s]':>9s} {'RSS [MB]':>9s} exit")
    for name, c in out.items():
        for r in c["points"]:
            print(
                f"{name:16s} {r['size']:12.0f} {c['unit']:>10s} {r['seconds']:9.2f} "
                f"{r['peak_rss_mb']:9.0f} {r['exit']:4d}"
            )
        te, me = c["time_exponent"], c["memory_exponent"]
        print(f"{'':16s} growth exponent: time {te:.2f}, memory {me:.2f} (1 = linear)")
    if any(not math.isfinite(c["time_exponent"]) for c in out.values()):
        sys.exit(1)


if __name__ == "__main__":
    main()
