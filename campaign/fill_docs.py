"""Put campaign/table.md and the plots into docs/tuning.md (the CAMPAIGN_* markers)."""

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
doc = ROOT / "docs/tuning.md"
s = doc.read_text()
table = (ROOT / "campaign/table.md").read_text().strip()
walls = {}
for log in (ROOT / "campaign").glob("campaign-*.log"):
    for ln in log.read_text().splitlines():
        if " wall " in ln and "parent only" in ln:
            m, rest = ln.split(" wall ", 1)
            if float(rest.split()[0]) > 100:
                walls[m] = float(rest.split()[0])
rows = []
for ln in table.splitlines():
    cells = ln.split("|")
    if len(cells) > 2 and cells[1].strip() in walls:
        m = cells[1].strip()
        best = json.loads((ROOT / f"campaign/{m}/summary.json").read_text())["best_trial"]
        ln = ln.rstrip() + f" {walls[m]:.0f} | {best} |"
    elif ln.startswith("| method"):
        ln = ln.rstrip() + " wall [s] | best at trial |"
    elif ln.startswith("|---"):
        ln = ln.rstrip() + "---|---|"
    rows.append(ln)
plots = []
for m in [r.split("|")[1].strip() for r in rows[2:]]:
    plots.append(f"![{m}](img/tune-{m.replace('+', '-')}.png)")
block = (
    "\n".join(rows) + "\n\nConvergence (objective per trial, best so far):\n\n" + "\n".join(plots)
)
start = s.index("<!-- CAMPAIGN -->") if "<!-- CAMPAIGN -->" in s else s.index("CAMPAIGN_TABLE")
end = (
    s.index("<!-- /CAMPAIGN -->") + len("<!-- /CAMPAIGN -->")
    if "<!-- /CAMPAIGN -->" in s
    else start + len("CAMPAIGN_TABLE")
)
s = s[:start] + "<!-- CAMPAIGN -->\n" + block + "\n<!-- /CAMPAIGN -->" + s[end:]
doc.write_text(s)
