"""Success rate first, then SPEC section 7 statistics, from a benchmark.json.

python campaign/bench_table.py campaign/bench-paper/benchmark.json
"""

import json
import sys

b = json.load(open(sys.argv[1]))
print(
    "| experiment | method | success (finished, within ±0.5 m) | RMSE mean [m] (range) "
    "| mean \\|e_y\\| [m] (sd; 95 % CI) | mean max [m] | RMSE reduction vs baseline "
    "(paired 95 % CI; trials better; Wilcoxon p) | time [s] (slow+stop) | position NEES/dof |"
)
print("|---|---|---|---|---|---|---|---|---|")
for ename, e in b["experiments"].items():
    # straight and circle run a fixed time shorter than their route: success = within 0.5 m
    times = [t["time_s"] for ms in e["methods"].values() for t in ms["trials"]]
    timed = e["path"]["length_m"] > e["speed_mps"] * max(times)
    for m, ms in e["methods"].items():
        c = e["clearance"][m]
        ok = f"{c['within']}/{c['trials']}*" if timed else f"{c['success']}/{c['trials']}"
        tr = ms["trials"]
        rm = [t["lateral"]["rmse"] for t in tr]
        la = ms["aggregate"]["lateral"]
        mx = sum(t["lateral"]["max"] for t in tr) / len(tr)
        red = "–"
        p = e.get("paired", {}).get("vs_baseline", {}).get(m)
        if p:
            ci = p["reduction_pct_ci95"]
            red = (
                f"{p['reduction_pct']:.1f} % ({ci[0]:.1f} to {ci[1]:.1f}; "
                f"{p['wins']}/{p['trials']}; p = {p['wilcoxon_p']:.3g})"
            )
        ci = la.get("mean_ci95", [float("nan")] * 2)
        sf = ms["safety"]
        t_mean = sum(t["time_s"] for t in tr) / len(tr)
        slow = (sf["slow_time_s"] + sf["stop_time_s"]) / len(tr)
        nees = e.get("consistency", {}).get(m, {}).get("position_nees", {}).get("ratio")
        nees_s = "–" if nees is None else f"{nees:.2f}"
        print(
            f"| {ename}, {len(tr)} | {m} | {ok} | "
            f"{sum(rm) / len(rm):.4f} ({min(rm):.4f}–{max(rm):.4f}) | {la['mean']:.4f} "
            f"({la['std']:.4f}; {ci[0]:.4f}–{ci[1]:.4f}) | {mx:.3f} | {red} | "
            f"{t_mean:.0f} ({slow:.1f}) | {nees_s} |"
        )
