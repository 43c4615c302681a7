"""A tractor's field log and its coverage plan, generated (seeded) with known answers.

The log is in the layout real receivers/tractor terminals write: ``time`` as ISO 8601
with an offset, ``lat``/``lon``, ``fix_quality`` as text (``RTK Fixed``, ``RTK Float``,
``DGPS``, ``Invalid``), ``heading_deg`` as an azimuth (clockwise from north) and 40
other columns. The vehicle drives the strips of the plan in a serpentine, each at its
own known lateral offset (left of the direction of travel), with headland U-turns
between them. The plan is a strip table ``scanline, start_lat, start_lon, end_lat,
end_lon, include, crop``; its last strip is not driven and has ``include = 0``.

Run it to write the two files (used by docs/field-logs.md):

    python tests/field_fixture.py OUTDIR
"""

from __future__ import annotations

import math
import sys
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np

LAT0, LON0 = 48.7733478, 8.9120819
AZIMUTH_DEG = 30.0  # strips run 30 deg east of north
LENGTH = 40.0  # [m]
SPACING = 3.0  # [m]
#: Known lateral offset of each driven strip [m], left of the direction of travel.
OFFSETS = {"101": 0.012, "102": -0.034, "103": 0.050, "104": 0.0, "105": -0.021}
SPEED = 1.5  # [m/s]
RATE = 10.0  # [Hz]
NOISE = 0.003  # [m] position noise (1 sigma per axis)
EXTRA = 40


def _frame() -> tuple[np.ndarray, np.ndarray]:
    yaw = math.radians(90.0 - AZIMUTH_DEG)
    u = np.array([math.cos(yaw), math.sin(yaw)])  # along the strips
    v = np.array([-u[1], u[0]])  # across, to the left
    return u, v


def drive() -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 2) in the strip frame (along, across) [m], travel yaw in that frame)."""
    ds = SPEED / RATE
    pts: list[np.ndarray] = []
    yaws: list[np.ndarray] = []
    ids = list(OFFSETS)

    def line(u0: float, u1: float, v: float) -> None:
        n = max(2, round(abs(u1 - u0) / ds))
        u = np.linspace(u0, u1, n, endpoint=False)
        pts.append(np.column_stack([u, np.full(n, v)]))
        yaws.append(np.full(n, 0.0 if u1 > u0 else math.pi))

    def arc(uc: float, vc: float, r: float, a0: float, a1: float) -> None:
        n = max(2, round(abs(a1 - a0) * r / ds))
        a = np.linspace(a0, a1, n, endpoint=False)
        pts.append(np.column_stack([uc + r * np.cos(a), vc + r * np.sin(a)]))
        yaws.append(a + math.copysign(math.pi / 2, a1 - a0))

    head = 3.0  # straight run into the headland beyond each strip end [m]
    for k, sid in enumerate(ids):
        fwd = k % 2 == 0
        v = k * SPACING + (OFFSETS[sid] if fwd else -OFFSETS[sid])
        if k == 0:
            line(-head - 5.0, 0.0, v)  # lead-in from the field entrance
        line(0.0, LENGTH, v) if fwd else line(LENGTH, 0.0, v)
        end = LENGTH if fwd else 0.0
        out = end + head if fwd else end - head
        line(end, out, v)
        if k + 1 < len(ids):
            nxt = (k + 1) * SPACING + (-OFFSETS[ids[k + 1]] if fwd else OFFSETS[ids[k + 1]])
            r, vc = 0.5 * (nxt - v), 0.5 * (nxt + v)
            if fwd:
                arc(out, vc, r, -math.pi / 2, math.pi / 2)  # left U-turn
            else:
                arc(out, vc, r, -math.pi / 2, -3 * math.pi / 2)  # right U-turn
            line(out, end, nxt)
        else:
            line(out, out + (head if fwd else -head), v)
    return np.concatenate(pts), np.concatenate(yaws)


def write(out_dir: Path, seed: int = 17) -> tuple[Path, Path]:
    """Write ``tractor_log.csv`` and ``coverage_plan.csv`` into ``out_dir``."""
    from orchardnav.geometry.frames import enu_to_geodetic, yaw_to_azimuth_deg

    rng = np.random.default_rng(seed)
    u, v = _frame()
    st, yaw_s = drive()
    xy = st[:, :1] * u + st[:, 1:] * v
    yaw = np.arctan2(u[1], u[0]) + yaw_s
    n = xy.shape[0]
    xy = xy + rng.normal(0.0, NOISE, (n, 2))
    lat, lon, _ = enu_to_geodetic(xy[:, 0], xy[:, 1], np.zeros(n), LAT0, LON0, 0.0)
    az = yaw_to_azimuth_deg(yaw + rng.normal(0.0, math.radians(0.1), n))
    fix = np.array(["RTK Fixed"] * n, dtype=object)
    fix[rng.choice(n, 25, replace=False)] = "RTK Float"
    fix[rng.choice(n, 10, replace=False)] = "DGPS"
    invalid = rng.choice(n, 6, replace=False)
    fix[invalid] = "Invalid"
    t0 = datetime(2026, 8, 3, 19, 53, 11, 391000, tzinfo=timezone(timedelta(hours=2)))
    names = ["time", "lat", "lon", "fix_quality", "heading_deg"]
    extra = [f"aux_{i:02d}" for i in range(EXTRA - 4)] + [
        "speed_kmh", "engine_rpm", "pto_rpm", "implement_depth_cm",
    ]  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / "tractor_log.csv"
    with log.open("w", encoding="utf-8") as fh:
        fh.write(",".join(names + extra) + "\n")
        for i in range(n):
            t = (t0 + timedelta(seconds=i / RATE)).isoformat(timespec="milliseconds")
            la, lo = (f"{lat[i]:.10f}", f"{lon[i]:.10f}") if i not in invalid[:3] else ("", "")
            cells = [t, la, lo, str(fix[i]), f"{az[i]:.3f}"]
            cells += [f"{x:.2f}" for x in rng.normal(0, 1, EXTRA)]
            fh.write(",".join(cells) + "\n")
    plan = out_dir / "coverage_plan.csv"
    ids = [*OFFSETS, "106"]
    with plan.open("w", encoding="utf-8") as fh:
        fh.write("scanline,start_lat,start_lon,end_lat,end_lon,include,crop\n")
        for k, sid in enumerate(ids):
            a = k * SPACING * v
            b = a + LENGTH * u
            la, lo, _ = enu_to_geodetic(np.array([a[0], b[0]]), np.array([a[1], b[1]]),
                                        np.zeros(2), LAT0, LON0, 0.0)  # fmt: skip
            inc = 0 if sid == "106" else 1
            fh.write(f"{sid},{la[0]:.10f},{lo[0]:.10f},{la[1]:.10f},{lo[1]:.10f},{inc},apple\n")
    return log, plan


if __name__ == "__main__":
    for f in write(Path(sys.argv[1] if len(sys.argv) > 1 else ".")):
        print(f)
