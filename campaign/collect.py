"""Collect a campaign: its tuned TOML, the markdown table, the convergence plots.

python campaign/collect.py            campaign 2 (campaign/c2 -> campaign/tuned-2.toml)
python campaign/collect.py 1          campaign 1 (campaign/c1 -> campaign/tuned-1.toml)

The TOML is built from each method's ``best.toml`` alone (its first line names the method,
the best trial and the objective), so ``python campaign/collect.py`` rewrites
campaign/tuned-2.toml byte for byte from the kept campaign/c2/METHOD/best.toml files;
campaign 2's TOML is the packaged defaults (copied to src/orchardnav/navigation/tuned.toml).
The table of docs/tuning.md and the plots docs/img/tune2-METHOD.png (campaign 1:
tune-METHOD.png) need what a fresh ``bash campaign/run_campaign.sh`` writes beside each
best.toml (``summary.json``, ``convergence.png``); the repository keeps only the
best.toml files, so without them the table is not printed and no plot is copied.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tomllib
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IMG = ROOT / "docs/img"
FAMILY = {"1": 2, "2": 3}  # members of the tuning family per campaign
#: the first line ``orchardnav tune`` writes into best.toml
HEAD = re.compile(r"# orchardnav tune --method (\S+): best of (\d+) trials \(trial (\d+)\), "
                  r"objective (\S+) m")  # fmt: skip
ORDER = [
    "paper", "proposed", "baseline", "baseline-centre", "imm+stanley", "ekf+improved",
    "ekf-robust", "mpc", "pure-pursuit", "proposed-no-imm", "proposed-no-ff",
    "proposed-no-preview", "proposed-no-dynamic", "proposed-no-slipcomp",
]  # fmt: skip


def _best(d: Path) -> tuple[str, int, int, str, str]:
    """Method, trials, best trial, objective (5 decimals) and the text of d/best.toml."""
    text = (d / "best.toml").read_text()
    m = HEAD.match(text.splitlines()[0])
    if m is None:
        raise SystemExit(f"{d / 'best.toml'}: not written by orchardnav tune")
    tomllib.loads(text)
    # best.toml prints 6 decimals; the TOML's comment 5 (as summary.json's value gave them)
    value = Decimal(m.group(4)).quantize(Decimal("0.00001"), ROUND_HALF_UP)
    return m.group(1), int(m.group(2)), int(m.group(3)), str(value), text


def main(campaign: str = "2") -> None:
    camp = ROOT / "campaign" / f"c{campaign}"
    tuned = ROOT / f"campaign/tuned-{campaign}.toml"
    prefix = "tune-" if campaign == "1" else f"tune{campaign}-"
    if not camp.is_dir():
        raise SystemExit(f"{camp}: no campaign outputs (bash campaign/run_campaign.sh first)")
    found = [(*_best(d), d) for d in sorted(camp.iterdir()) if (d / "best.toml").is_file()]
    found.sort(key=lambda x: ORDER.index(x[0]) if x[0] in ORDER else 99)
    lines = [
        "# Tuned defaults of the methods (orchardnav tune; docs/tuning.md).",
        f"# Written by campaign/collect.py from campaign {campaign}'s best.toml files: the",
        f"# equal-budget campaign (60 Optuna TPE trials per method, the tuning family x"
        f" {FAMILY[campaign]} members,",
        "# tuning seeds 100000-100003). navigation/methods.py applies these to its reference",
        "# definitions.",
    ]
    rows = []
    for method, trials, best_trial, value, best, d in found:
        body = [ln for ln in best.splitlines() if not ln.startswith("#")]
        lines += ["", f"# {method}: objective {value} m, trial {best_trial} of {trials}"]
        lines += [ln for ln in body if ln.strip()]
        f = d / "summary.json"
        if f.is_file():
            s = json.loads(f.read_text())
            edges = ", ".join(f"{e['param']} {e['edge']}" for e in s["edge_hits"]) or "none"
            vals = ", ".join(f"{k.split('.', 1)[1]} {v:.3g}" for k, v in s["best_params"].items())
            rows.append(
                f"| {s['method']} | {s['trials']} | {s['cpu_s']:.0f} | {s['best_value']:.4f} | "
                f"{s['best_rmse_mean']:.4f} | {s['best_failed']} | {edges} | {vals} | "
                f"{s.get('wall_s', float('nan')):.0f} | {s['best_trial']} |"
            )
        png = d / "convergence.png"
        if png.is_file():
            IMG.mkdir(parents=True, exist_ok=True)
            shutil.copy(png, IMG / f"{prefix}{method.replace('+', '-')}.png")
    text = "\n".join(lines) + "\n"
    tomllib.loads(text)
    tuned.write_text(text)
    print(f"wrote {tuned.relative_to(ROOT)} ({len(found)} methods)")
    if len(rows) < len(found):
        print("no summary.json beside every best.toml (a fresh run_campaign.sh writes them):")
        print("table not printed; docs/tuning.md keeps the campaign's table")
        return
    n = 4 * FAMILY[campaign]
    print(
        "| method | trials | CPU [s] | best objective [m] | mean RMSE [m] | failed trials"
        f" (of {n}) | edge hits | chosen values | wall [s] | best at trial |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main(*sys.argv[1:2])
