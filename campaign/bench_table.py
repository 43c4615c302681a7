"""Success rate first, then the per-trial statistics across trials, from a benchmark.json.

Intervals as every report prints them (orchardnav.report.intervals): one trial gives no
interval, a reduction's CI is cut at 100 % and marked (the note follows the table).

python campaign/bench_table.py campaign/bench-paper/benchmark.json
"""

import json
import sys

from orchardnav.report.intervals import clip_notes, interval, reduction_interval

b = json.load(open(sys.argv[1]))
print(
    "| experiment | method | success (finished, within ±0.5 m) | RMSE mean [m] (range) "
    "| mean \\|e_y\\| [m] (sd; 95 % CI) | mean max [m] | RMSE reduction vs baseline "
    "(paired 95 % CI; trials better; Wilcoxon p) | time [s] (slow+stop) | position NEES/dof |"
)
print("|---|---|---|---|---|---|---|---|---|")
cells = []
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
            ci = reduction_interval(p["reduction_pct_ci95"], p["trials"], "{:.1f}".format, " to ")
            red = (
                f"{p['reduction_pct']:.1f} % ({ci}; "
                f"{p['wins']}/{p['trials']}; p = {p['wilcoxon_p']:.3g})"
            )
        ci = interval(la.get("mean_ci95"), len(tr), "{:.4f}".format)
        sf = ms["safety"]
        t_mean = sum(t["time_s"] for t in tr) / len(tr)
        slow = (sf["slow_time_s"] + sf["stop_time_s"]) / len(tr)
        nees = e.get("consistency", {}).get(m, {}).get("position_nees", {}).get("ratio")
        nees_s = "–" if nees is None else f"{nees:.2f}"
        cells.append(red)
        print(
            f"| {ename}, {len(tr)} | {m} | {ok} | "
            f"{sum(rm) / len(rm):.4f} ({min(rm):.4f}–{max(rm):.4f}) | {la['mean']:.4f} "
            f"({la['std']:.4f}; {ci}) | {mx:.3f} | {red} | "
            f"{t_mean:.0f} ({slow:.1f}) | {nees_s} |"
        )
for note in clip_notes(cells):
    print(f"\n{note}")
