"""Recovery of the vehicle parameters on simulated calibration drives (docs/calibration.md).

    .venv/bin/python benchmarks/calibration_recovery.py                 # seeds 100000-100002
    .venv/bin/python benchmarks/calibration_recovery.py --seeds 100000-100019 --json

Each seed: simulate the built-in calibration route with the true parameters of issue 19
(radius +3 %, gauge +8 %, lever arm 0.4 m forward / 0.1 m left, heading offset 1.5 deg,
lag 0.15 s, one control period of dead time), write GNSS/encoder/command CSVs, read them
back with the CLI's readers and calibrate. Prints, per parameter, the error per seed, the
worst error against the acceptance tolerance and the largest |error| / std (the 3-sigma
test). ``--straight`` drives a straight line of the same length instead.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time

from orchardnav.calibration.calibrate import calibrate
from orchardnav.calibration.inputs import check_drive, load_drive
from orchardnav.calibration.route import calibration_route
from orchardnav.calibration.simulate import TrueVehicle, simulate_drive

TOL = {  # acceptance tolerances of issue 19 (relative for the radius and the gauge)
    "sprocket_radius": ("rel", 0.005),
    "radius_left": ("rel", 0.005),
    "radius_right": ("rel", 0.005),
    "gauge": ("rel", 0.01),
    "lever_forward": ("abs", 0.02),
    "lever_left": ("abs", 0.02),
    "heading_offset": ("abs", math.radians(0.1)),
    "actuator_tau": ("abs", 0.02),
    "actuator_latency": ("abs", 0.02),
}


def true_values(tv: TrueVehicle, nominal_slip: float = 0.03) -> dict[str, float]:
    """What calibrate should return for ``tv`` (rolling radii r (1 - mean slip))."""
    rho = tv.radius * (1.0 - tv.slip)
    return {
        "sprocket_radius": rho / (1.0 - nominal_slip),
        "radius_left": rho,
        "radius_right": rho,
        "gauge": tv.gauge,
        "lever_forward": tv.lever_forward,
        "lever_left": tv.lever_left,
        "heading_offset": tv.heading_offset,
        "actuator_tau": tv.tau,
        "actuator_latency": tv.latency,
    }


def run_seed(seed: int, straight: bool = False) -> dict[str, dict[str, float | str | None]]:
    """Calibrate one simulated drive; per parameter: value, std, error, z, status."""
    drive = simulate_drive(seed, route=calibration_route(straight_only=straight))
    with tempfile.TemporaryDirectory() as tmp:
        g, e, c = drive.write(tmp)
        data = load_drive(g, e, c)
        checks = check_drive(data, partial=straight)
        res = calibrate(data, checks=checks)
    truth = true_values(drive.truth)
    out: dict[str, dict[str, float | str | None]] = {}
    for name, tv in truth.items():
        est = res.estimate(name)
        err = None if est.value is None else est.value - tv
        z = None if err is None or not est.std else err / est.std
        out[name] = {
            "value": est.value,
            "std": est.std,
            "true": tv,
            "error": err,
            "z": z,
            "status": est.status,
        }
    return out


def _fmt_err(name: str, err: float | None) -> str:
    if err is None:
        return "unobs."
    kind, _ = TOL[name]
    if kind == "rel":
        return f"{100 * err / true_values(TrueVehicle())[name]:+.3f} %"
    if name == "heading_offset":
        return f"{math.degrees(err):+.4f} deg"
    unit = "mm" if name.startswith("lever") else "ms"
    return f"{1000 * err:+.1f} {unit}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="100000-100002", help="A-B or a,b,c")
    ap.add_argument("--straight", action="store_true", help="straight-only drive")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if "-" in a.seeds:
        lo, hi = (int(v) for v in a.seeds.split("-"))
        seeds = list(range(lo, hi + 1))
    else:
        seeds = [int(v) for v in a.seeds.split(",")]
    t0 = time.perf_counter()
    runs = {s: run_seed(s, a.straight) for s in seeds}
    wall = time.perf_counter() - t0
    if a.json:
        json.dump({"seeds": seeds, "runs": runs, "wall_s": wall}, sys.stdout, indent=2)
        return 0
    print(
        f"| parameter | true | {' | '.join(f'error seed {s}' for s in seeds)} | "
        "tolerance | max abs(error)/std |"
    )
    print("|---|---|" + "---|" * len(seeds) + "---|---|")
    all_ok = True
    for name in TOL:
        tv = true_values(TrueVehicle())[name]
        errs = [runs[s][name]["error"] for s in seeds]
        zs = [abs(runs[s][name]["z"]) for s in seeds if runs[s][name]["z"] is not None]
        kind, tol = TOL[name]
        lim = tol * abs(tv) if kind == "rel" else tol
        ok = all(e is not None and abs(e) <= lim for e in errs) and all(z <= 3 for z in zs)
        all_ok &= ok or a.straight
        tol_txt = f"{100 * tol:g} %" if kind == "rel" else _fmt_err(name, tol).lstrip("+")
        tv_txt = f"{math.degrees(tv):.2f} deg" if name == "heading_offset" else f"{tv:.4f}"
        print(
            f"| {name} | {tv_txt} | {' | '.join(_fmt_err(name, e) for e in errs)} | "
            f"{tol_txt} | {max(zs) if zs else float('nan'):.2f} |"
        )
    print(
        f"\n{len(seeds)} seed(s), {wall:.1f} s; "
        + ("all within tolerance and 3 sigma" if all_ok else "NOT all within")
    )
    return 0 if all_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
