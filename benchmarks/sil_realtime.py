"""Issue 15 acceptance: ``orchardnav sil --realtime`` against the in-process loop.

30 s of ``straight`` (the built-in with ``[sim] duration = 30``), seeds 0..4: each seed as
two real-time processes (sim-vehicle + node on loopback DDS, wall clock, the node stamping
inputs on arrival and ticking on its own timer), and the same seeds in-process. Prints
per-seed lateral RMSE, the means, their ratio, the node's input-to-command latency; also
one lockstep run of the full ``straight`` for the transport overhead per control period.

    python benchmarks/sil_realtime.py [--seeds 5] [--transport dds|nmea] [--json]

Wall time: about 40 s per seed (30 s real time plus start-up), plus ~40 s lockstep.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from orchardnav.evaluation.summary import build_summary
from orchardnav.node.transports.dds import loopback_xml
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.methods import get_methods
from orchardnav.sim.scenario import builtin_text, load_scenario


def _sil(args: list[str]) -> dict:
    env = dict(os.environ, CYCLONEDDS_URI=loopback_xml())
    p = subprocess.run(
        [sys.executable, "-m", "orchardnav", "sil", *args, "--json"],
        capture_output=True, text=True, env=env, timeout=900,
    )  # fmt: skip
    if p.returncode != 0:
        raise SystemExit(f"sil failed: {p.stderr.strip().splitlines()[-1:]}")
    return json.loads(p.stdout)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--transport", default="dds")
    ap.add_argument("--domain-id", type=int, default=150)
    ap.add_argument("--no-lockstep", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="sil-rt-"))
    text = builtin_text("straight").replace("duration = 120.0", f"duration = {a.duration}")
    scen = tmp / "straight30.toml"
    scen.write_text(text, encoding="utf-8")
    seeds = list(range(a.seeds))
    rt, lat = [], []
    for s in seeds:
        out = _sil([str(scen), "--seed", str(s), "--realtime", "--transport", a.transport,
                    "--domain-id", str(a.domain_id), "--out", str(tmp / f"rt{s}")])  # fmt: skip
        rt.append(out["methods"]["proposed"]["trials"][0]["lateral"]["rmse"])
        lat.append(out["sil"]["node_input_to_command_ms"])
        print(f"seed {s}: realtime SIL lateral RMSE {rt[-1]:.5f} m", file=sys.stderr)
    sc = load_scenario(str(scen))
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=a.duration))
    ref = build_summary(run_closed_loop(sc, get_methods(["proposed"]), seeds), seeds[0])
    ip = [t["lateral"]["rmse"] for t in ref["methods"]["proposed"]["trials"]]
    res = {
        "duration_s": a.duration,
        "transport": a.transport,
        "seeds": seeds,
        "realtime_rmse": rt,
        "in_process_rmse": ip,
        "mean_realtime": float(np.mean(rt)),
        "mean_in_process": float(np.mean(ip)),
        "ratio": float(np.mean(rt) / np.mean(ip)),
        "latency_ms": lat,
    }
    if not a.no_lockstep:
        ls = _sil(["straight", "--seed", "0", "--domain-id", str(a.domain_id)])["sil"]
        res["lockstep"] = {k: ls[k] for k in ("overhead_ms", "node_input_to_command_ms",
                                              "exchange_ms", "wall_per_period_ms")}  # fmt: skip
    if a.json:
        print(json.dumps(res, indent=2))
        return
    for s, r, i in zip(seeds, rt, ip, strict=True):
        print(f"seed {s}: realtime {r:.5f} m, in-process {i:.5f} m")
    print(f"mean: realtime {res['mean_realtime']:.5f} m, in-process {res['mean_in_process']:.5f}"
          f" m, ratio {res['ratio']:.3f}")  # fmt: skip
    med = [x["median"] for x in lat]
    p99 = [x["p99"] for x in lat]
    print(f"node input-to-command: median {np.median(med):.2f} ms, p99 {np.max(p99):.2f} ms")
    if "lockstep" in res:
        o = res["lockstep"]["overhead_ms"]
        print(f"lockstep overhead per period: median {o['median']:.2f} ms, mean {o['mean']:.2f}"
              f" ms, p99 {o['p99']:.2f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
