"""Collect a campaign: its tuned TOML, the markdown table, the convergence plots.

python campaign/collect.py            campaign 2 (campaign/c2 -> campaign/tuned-2.toml)
python campaign/collect.py 1          campaign 1 (campaign/METHOD -> campaign/tuned-1.toml)

Campaign 2's TOML is the packaged defaults (copied to src/orchardnav/navigation/tuned.toml).
"""

from __future__ import annotations

import json
import shutil
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IMG = ROOT / "docs/img"
FAMILY = {"1": 2, "2": 3}  # members of the tuning family per campaign


def main(campaign: str = "2") -> None:
    CAMP = ROOT / "campaign" / ("c2" if campaign == "2" else "")
    TUNED = ROOT / f"campaign/tuned-{campaign}.toml"
    prefix = "tune-" if campaign == "1" else f"tune{campaign}-"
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
        f"# Written by campaign/collect.py from campaign {campaign}'s best.toml files: the",
        f"# equal-budget campaign (60 Optuna TPE trials per method, the tuning family x"
        f" {FAMILY[campaign]} members,",
        "# tuning seeds 100000-100003). navigation/methods.py applies these to its reference",
        "# definitions.",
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
            f"{s['best_rmse_mean']:.4f} | {s['best_failed']} | {edges} | {vals} | "
            f"{s.get('wall_s', float('nan')):.0f} | {s['best_trial']} |"
        )
        png = d / "convergence.png"
        if png.is_file():
            shutil.copy(png, IMG / f"{prefix}{s['method'].replace('+', '-')}.png")
    text = "\n".join(lines) + "\n"
    tomllib.loads(text)
    TUNED.write_text(text)
    n = 4 * FAMILY[campaign]
    print(
        "| method | trials | CPU [s] | best objective [m] | mean RMSE [m] | failed trials"
        f" (of {n}) | edge hits | chosen values | wall [s] | best at trial |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main(*sys.argv[1:2])
