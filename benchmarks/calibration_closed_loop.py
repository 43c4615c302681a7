"""Closed loop on a vehicle the navigator does not know, before and after `orchardnav calibrate`.

The simulated vehicle differs from the defaults the navigator is configured with (issue 19's
acceptance): sprocket radius +3 %, track gauge +8 %, actuator lag 0.15 s, GNSS antenna 0.4 m
ahead / 0.1 m left, dual-antenna heading mounting offset 1.5 deg. For each of three
calibration seeds (tuning seeds, >= 100000):

1. the simulated vehicle drives the built-in calibration route (`orchardnav route
   calibration`) with the default navigator, recorded as a navigation record (`run --bag`);
2. `orchardnav calibrate` estimates the vehicle file from that record;

then the vineyard (evaluation seeds 0-5, proposed method) is run three times on the same
mismatched vehicle: navigator with the defaults, with the calibrated file, and with the
true parameters (matched). Prints a table and, with --json, the numbers.

    python benchmarks/calibration_closed_loop.py [--trials 6] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from orchardnav.calibration.route import calibration_route
from orchardnav.navigation.methods import get_methods
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.record import write_run_bags
from orchardnav.sim.scenario import AntennaSpec, RouteSpec, apply_vehicle_file, load_scenario
from orchardnav.vehicle.file import VehicleFile, load_vehicle_file, write_vehicle_file

RADIUS, GAUGE, LAG = 1.03, 1.08, 0.15
LEVER = (0.4, 0.1)
OFFSET = math.radians(1.5)
CAL_SEEDS = (100000, 100001, 100002)


def mismatched(sc):
    """The scenario's world with the true vehicle and antenna set away from the defaults;
    the navigator keeps the defaults."""
    v = sc.vehicle
    truth = dataclasses.replace(
        v,
        sprocket_radius=v.sprocket_radius * RADIUS,
        track_gauge=v.track_gauge * GAUGE,
        actuator_tau=LAG,
    )
    gnss = dataclasses.replace(sc.gnss, lever_arm=LEVER, heading_offset=OFFSET)
    return dataclasses.replace(sc, truth_vehicle=truth, gnss=gnss)


def calibration_scenario(tmp: Path):
    """An open, firm field driving the calibration route (waypoints every 0.5 m)."""
    route = calibration_route()
    p = route.path
    keep = np.unique(np.concatenate([np.arange(0, len(p), 10), [len(p) - 1]]))
    f = tmp / "cal.csv"
    with f.open("w") as fh:
        fh.write("x,y\n")
        for i in keep:
            fh.write(f"{float(p.x[i])!r},{float(p.y[i])!r}\n")
    base = load_scenario("straight")
    sc = dataclasses.replace(
        base,
        name="calibration-drive",
        route=RouteSpec(kind="waypoints", file=str(f)),
        sim=dataclasses.replace(base.sim, duration=0.0),
        limits=load_scenario("vineyard").limits,
        source_dir=str(tmp),
    )
    return mismatched(sc)


def rmse(sc, seeds, vehicle_file=None):
    if vehicle_file is not None:
        sc = apply_vehicle_file(sc, vehicle_file)
    tr = run_closed_loop(sc, get_methods(["proposed"]), seeds).runs["proposed"].trials
    return float(np.mean([t.lateral.rmse for t in tr])), [t.finished for t in tr]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    t0 = time.perf_counter()
    out: dict = {"calibrations": []}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        cal_sc = calibration_scenario(tmp)
        files = []
        for seed in CAL_SEEDS:
            res = run_closed_loop(cal_sc, get_methods(["proposed"]), [seed], record={0})
            bag = write_run_bags(res, tmp / f"bags{seed}")[0]
            vt = tmp / f"vehicle{seed}.toml"
            proc = subprocess.run(
                [sys.executable, "-m", "orchardnav", "calibrate", str(bag), "--out", str(vt),
                 "--json"],
                capture_output=True, text=True, check=False,
            )  # fmt: skip
            if proc.returncode != 0:
                raise SystemExit(f"calibrate failed for seed {seed}: {proc.stderr.strip()}")
            vf = load_vehicle_file(vt)
            files.append(vf)
            out["calibrations"].append(
                {
                    "seed": seed,
                    "sprocket_radius": vf.vehicle.sprocket_radius,
                    "track_gauge": vf.vehicle.track_gauge,
                    "actuator_tau": vf.vehicle.actuator_tau,
                    "lever_forward": vf.lever_forward,
                    "lever_left": vf.lever_left,
                    "heading_offset_deg": math.degrees(vf.heading_offset),
                }
            )
        vine = mismatched(load_scenario("vineyard"))
        truth = vine.truth_vehicle
        assert truth is not None
        matched = VehicleFile(
            vehicle=truth, lever_forward=LEVER[0], lever_left=LEVER[1], heading_offset=OFFSET
        )
        write_vehicle_file(matched, tmp / "true.toml")
        seeds = list(range(args.trials))
        out["vineyard_seeds"] = seeds
        out["rmse_default"], fin_d = rmse(vine, seeds)
        out["rmse_matched"], fin_m = rmse(vine, seeds, matched)
        out["rmse_calibrated"] = []
        for vf in files:
            r, _ = rmse(vine, seeds, vf)
            out["rmse_calibrated"].append(r)
        out["finished_default"] = sum(fin_d)
        out["finished_matched"] = sum(fin_m)
    out["ratio_calibrated_to_matched"] = [r / out["rmse_matched"] for r in out["rmse_calibrated"]]
    out["wall_s"] = time.perf_counter() - t0
    out["antenna_told_default"] = dataclasses.asdict(AntennaSpec())
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print("calibrated vehicle files (truth: r x1.03 = "
          f"{0.15 * RADIUS:.4f} m, B x1.08 = {0.9 * GAUGE:.4f} m, tau {LAG} s, lever "
          f"{LEVER}, offset 1.5 deg):")  # fmt: skip
    for c in out["calibrations"]:
        print(f"  seed {c['seed']}: r {c['sprocket_radius']:.4f} B {c['track_gauge']:.4f} "
              f"tau {c['actuator_tau']:.3f} lever ({c['lever_forward']:.3f}, "
              f"{c['lever_left']:.3f}) offset {c['heading_offset_deg']:.3f} deg")  # fmt: skip
    print(f"vineyard RMSE, seeds 0-{args.trials - 1}, proposed, on the mismatched vehicle:")
    fin = out["finished_default"]
    print(f"  navigator defaults   {out['rmse_default']:.4f} m ({fin} finished)")
    print(f"  true parameters      {out['rmse_matched']:.4f} m")
    for c, r in zip(out["calibrations"], out["rmse_calibrated"], strict=True):
        print(
            f"  calibrated ({c['seed']}) {r:.4f} m  ({100 * (r / out['rmse_matched'] - 1):+.1f} %)"
        )
    print(f"({out['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
