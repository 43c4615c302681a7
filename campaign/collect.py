"""Collect the campaign: tuned.toml (the packaged defaults), the markdown table, the plots.

python campaign/collect.py        (from the worktree root)
"""

from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CAMP = ROOT / "campaign"
# adopted as the defaults only by copying it to src/orchardnav/navigation/tuned.toml
TUNED = ROOT / "campaign/tuned-1.toml"
IMG = ROOT / "docs/img"


def main() -> None:
    summaries = []
    for d in sorted(CAMP.iterdir()):
        f = d / "summary.json"
        if d.is_dir() and f.is_file():
            summaries.append((d, json.loads(f.read_text())))
    order = [
        "paper", "proposed", "baseline", "baseline-centre", "imm+stanley", "ekf+improved",
        "ekf-robust", "mpc", "pure-pursuit", "proposed-no-imm", "proposed-no-ff",
        "proposed-no-preview", "proposed-no-dynamic", "proposed-no-slipcomp",
    ]  # fmt: skip
    summaries.sort(key=lambda x: order.index(x[1]["method"]) if x[1]["method"] in order else 99)
    lines = [
        "# Tuned defaults of the methods (orchardnav tune; docs/tuning.md).",
        "# Written by campaign/collect.py from campaign/*/best.toml: the equal-budget campaign",
        "# (60 Optuna TPE trials per method, the tuning family x 2 members, tuning seeds",
        "# 100000-100003). navigation/methods.py applies these to its reference definitions.",
    ]
    rows = []
    IMG.mkdir(parents=True, exist_ok=True)
    for d, s in summaries:
        best = (d / "best.toml").read_text()
        body = [ln for ln in best.splitlines() if not ln.startswith("#")]
        lines += ["", f"# {s['method']}: objective {s['best_value']:.5f} m, trial {s['best_trial']}"
                  f" of {s['trials']}"] + [ln for ln in body if ln.strip()]  # fmt: skip
        tomllib.loads(best)
        edges = ", ".join(f"{e['param']} {e['edge']}" for e in s["edge_hits"]) or "none"
        vals = ", ".join(f"{k.split('.', 1)[1]} {v:.3g}" for k, v in s["best_params"].items())
        rows.append(
            f"| {s['method']} | {s['trials']} | {s['cpu_s']:.0f} | {s['best_value']:.4f} | "
            f"{s['best_rmse_mean']:.4f} | {s['best_failed']} | {edges} | {vals} |"
        )
        png = d / "convergence.png"
        if png.is_file():
            shutil.copy(png, IMG / f"tune-{s['method'].replace('+', '-')}.png")
    text = "\n".join(lines) + "\n"
    tomllib.loads(text)
    TUNED.write_text(text)
    print(
        "| method | trials | CPU [s] | best objective [m] | mean RMSE [m] | failed trials"
        " (of 8) | edge hits | chosen values |"
    )
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
