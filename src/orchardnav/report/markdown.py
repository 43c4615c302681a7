"""Markdown summaries of runs and benchmarks (GitHub tables, plain text otherwise).

The HTML report (:mod:`orchardnav.report.html`) renders these same tables, so the two
never disagree.
"""

from __future__ import annotations

from typing import Any

from orchardnav.report.intervals import clip_notes, interval, reduction_interval


def footer() -> str:
    """The last line of every report (Markdown and HTML): the orchardnav that wrote it."""
    from orchardnav import __version__

    return f"Written by orchardnav {__version__}."


def _f(v: Any, nd: int = 4) -> str:
    if v is None:
        return "–"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if x != x:
        return "nan"
    return f"{x:.{nd}f}"


def _range(c: Any, nd: int = 4) -> str:
    """A range (smallest–largest) with ``nd`` decimals; "–" for none."""
    if not c:
        return "–"
    return f"{_f(c[0], nd)}–{_f(c[1], nd)}"


def _ci(c: Any, n: int | None, nd: int = 4) -> str:
    """A 95 % CI of ``n`` trials (``n = 1: no interval`` below two)."""
    return interval(c, n, lambda x: _f(x, nd))


def _reduction(pct: Any, ci: Any, n: int | None) -> str:
    """An RMSE reduction [%] with its 95 % CI, the CI's upper end cut at 100 % (marked)."""
    if not ci:
        return _pct(pct)
    return f"{_pct(pct)} ({reduction_interval(ci, n, lambda x: _f(x, 1))})"


def _pct(v: Any) -> str:
    return "–" if v is None else f"{_f(v, 1)} %"


def _clip_note(rows: list[list[Any]]) -> list[str]:
    """A blank line and the note on reductions cut at 100 % when a row has one, else []."""
    notes = clip_notes(rows)
    return ["", *notes] if notes else []


def _row(cells: list[Any]) -> str:
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def _table(headers: list[str], rows: list[list[Any]]) -> list[str]:
    out = [_row(headers), _row(["---"] * len(headers))]
    out += [_row(r) for r in rows]
    return out


def success_cell(row: dict[str, Any]) -> str:
    """'k/n' trials that succeeded; 'k/n*' in a timed experiment (within +-0.5 m only)."""
    if row.get("success") is None:
        return "–"
    return f"{row['success']}/{row['success_of']}" + ("*" if row.get("success_timed") else "")


SUCCESS_NOTE = (
    "Success (first column): the trial finished the route and its |e_y| stayed within "
    "±0.5 m; * marks an experiment without a route end (a fixed run time), judged by the "
    "±0.5 m alone."
)


def reproduce_command(summary: dict[str, Any]) -> str:
    """The command that reruns a summary's experiment (scenario.toml = its TOML)."""
    seeds = summary["seeds"]
    methods = ",".join(summary["methods"])
    return (
        f"orchardnav run scenario.toml --seed {seeds[0]} --trials {len(seeds)} --methods {methods}"
    )


def _time(m: dict[str, Any]) -> str:
    """Mean trial time and mean time slowed or stopped by the integrity monitor [s]."""
    tr = m["trials"]
    n = max(len(tr), 1)
    t = sum(x["time_s"] for x in tr) / n
    ss = sum(x["safety"]["slow_s"] + x["safety"]["stop_s"] for x in tr) / n
    return f"{t:.0f} ({ss:.0f})"


# --------------------------------------------------------------------------- one run
def run_markdown(summary: dict[str, Any], title: bool = True) -> str:
    """Markdown summary of one run: per-method statistics, paired comparisons,
    control effort, row clearance and filter consistency. ``title``: the document form
    (a heading and the :func:`footer`), else a section of a larger page."""
    lines: list[str] = []
    if title:
        lines += [f"# orchardnav run: {summary['scenario']}", ""]
    seeds = summary["seeds"]
    lines += [
        f"{summary.get('description', '')}. Path {summary['path']['length_m']:.1f} m, "
        f"{summary['trials']} trials, seeds {seeds[0]}..{seeds[-1]}, "
        f"speed {summary.get('speed_mps', float('nan')):.2f} m/s.",
        "",
    ]
    clr = summary.get("clearance", {})
    ctl = summary.get("control", {})
    vb = summary.get("paired", {}).get("vs_baseline", {})
    rows = []
    for name, m in summary["methods"].items():
        la, he = m["aggregate"]["lateral"], m["aggregate"]["heading"]
        c = vb.get(name)
        rows.append(
            [
                name,
                f"{_f(la['mean'])} ({_f(la['std'])}; {_ci(la['mean_ci95'], len(m['trials']))})",
                f"{_f(la['rmse'])} ({_range(la['rmse_range'])})",
                _f(la["max_mean"], 3),
                f"{_f(he['mean'])} ({_f(he['std'])})",
                "–"
                if name not in clr
                else f"{clr[name]['within']}/{clr[name]['trials']} ({clr[name]['success']})",
                "–" if name not in ctl else _f(ctl[name]["rms_yaw_accel"], 3),
                "–"
                if c is None
                else _reduction(c["reduction_pct"], c["reduction_pct_ci95"], c["trials"]),
                _time(m),
            ]
        )
    lines += ["## Per method (|e_y| [m] against the true pose, across trials)", ""]
    lines += _table(
        [
            "method",
            "mean |e_y| (sd; 95 % CI)",
            "RMSE mean (per-trial range)",
            "mean max",
            "mean |e_θ| [rad] (sd)",
            "max |e_y| ≤ 0.5 m (and finished)",
            "RMS dω/dt [rad/s²]",
            "RMSE reduction vs baseline (95 % CI)",
            "time [s] (slow+stop)",
        ],
        rows,
    )
    lines += _clip_note(rows)
    vp = summary.get("paired", {}).get("vs_proposed", {})
    if vp:
        lines += ["", "## Paired against proposed (per-trial RMSE, common random numbers)", ""]
        rows = [
            [
                n,
                _f(-c["diff_mean"]),
                _ci([-c["diff_ci95"][1], -c["diff_ci95"][0]], c["trials"]),
                _f(c["p_value"], 4),
                f"{c['trials'] - c['wins']}/{c['trials']}",
            ]
            for n, c in vp.items()
        ]
        lines += _table(
            [
                "method",
                "RMSE(method) − RMSE(proposed) [m]",
                "95 % CI (paired t)",
                "p",
                "trials worse than or equal to proposed",
            ],
            rows,
        )
    cons = summary.get("consistency", {})
    if cons:
        lines += [
            "",
            "## Filter consistency (NEES against the true pose, NIS; ratio = mean / dof)",
            "",
        ]
        rows = []
        for n, c in cons.items():
            if not c:
                continue
            pn, hn, ni = c["position_nees"], c["heading_nees"], c["nis"]
            rows.append(
                [
                    n,
                    f"{_f(pn['ratio'], 2)} ({pn.get('verdict', '')})",
                    _f(pn["ensemble"]["fraction_inside"], 2),
                    f"{_f(hn['ratio'], 2)} ({hn.get('verdict', '')})",
                    _f(hn["ensemble"]["fraction_inside"], 2),
                    f"{_f(ni['ratio'], 2)} ({ni.get('verdict', '')})",
                ]
            )
        lines += _table(
            [
                "method",
                "position NEES ratio",
                "share of steps in 95 % band",
                "heading NEES ratio",
                "share in band",
                "NIS ratio",
            ],
            rows,
        )
    if "mpc_solver" in summary:
        s = summary["mpc_solver"]
        lines += [
            "",
            f"MPC: {int(s['solves'])} OSQP solves in this process, mean OSQP solve "
            f"{s['mean_solve_us']:.0f} µs, mean update+solve per vehicle-step "
            f"{s['mean_wall_us']:.0f} µs, {int(s['failures'])} fallbacks.",
        ]
    lines += ["", f"Reproduce: `{reproduce_command(summary)}`", ""]
    if title:
        lines += [footer(), ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- benchmarks
def _verdict(ours: float | None, paper: float | None, higher_better: bool = False) -> str:
    if ours is None or paper is None or ours != ours:
        return ""
    r = ours / paper
    if higher_better:
        r = 1.0 / r if r > 0 else float("inf")
    if r < 0.9:
        return "beats"
    if r <= 1.1:
        return "meets"
    return "misses"


def paper_comparison(bench: dict[str, Any]) -> list[tuple[str, str, str, float, float, str]]:
    """The proposed method against the paper's numbers, per experiment of a ``benchmark
    paper`` document: rows (experiment, quantity, kind, paper, ours, verdict). ``kind`` is
    "error" (both in SI units), "bound" (the paper gives an upper bound) or "pct" (an RMSE
    reduction in %). The Markdown report and the terminal table both print these rows."""
    rows: list[tuple[str, str, str, float, float, str]] = []
    for name, s in bench["experiments"].items():
        p = s.get("paper", {})
        if "proposed" not in s["methods"]:
            continue
        la = s["methods"]["proposed"]["aggregate"]["lateral"]
        he = s["methods"]["proposed"]["aggregate"]["heading"]
        for key, ours, theirs in (
            ("mean |e_y|", la["mean"], p.get("lateral", {}).get("mean")),
            ("RMSE", la["rmse"], p.get("lateral", {}).get("rmse")),
            ("mean max |e_y|", la["max_mean"], p.get("lateral", {}).get("max_mean")),
            ("mean |e_θ|", he["mean"], p.get("heading", {}).get("mean")),
        ):
            if theirs is not None:
                rows.append((name, key, "error", theirs, ours, _verdict(ours, theirs)))
        if "bound" in p.get("heading", {}):
            b, ours = p["heading"]["bound"], he["max_mean"]
            rows.append((name, "max |e_θ|", "bound", b, ours, "meets" if ours <= b else "misses"))
        red = s.get("comparison", {}).get("lateral_rmse_reduction_pct")
        theirs = p.get("lateral_rmse_reduction_pct")
        if theirs is not None and red is not None:
            rows.append(
                (name, "RMSE reduction", "pct", theirs, red,
                 _verdict(red, theirs, higher_better=True))
            )  # fmt: skip
    return rows


def paper_markdown(bench: dict[str, Any]) -> list[str]:
    lines = [
        "## The paper's experiments: published numbers beside orchardnav's",
        "",
        "|e_y| [m] against the true pose (RMSE vs GNSS: against the GNSS-measured pose at "
        "10 Hz, what a field test measures); sd and CI across trials (Student t, 95 %); "
        "reduction = lower mean lateral RMSE than the baseline, CI from the paired t-test "
        "on the per-trial RMSE differences. " + SUCCESS_NOTE,
        "",
    ]
    rows = []
    for r in bench["table"]:
        src = "**paper**" if r["source"] == "paper" else r["method"]
        sd = _f(r["lateral_std"])
        if r["source"] != "paper":
            sd += f" (within {_f(r.get('lateral_std_within'))})"
        rows.append(
            [
                r["experiment"],
                src,
                success_cell(r),
                r["trials"],
                _f(r["lateral_mean"]),
                sd,
                _ci(r["lateral_mean_ci95"], r["trials"]),
                _f(r["heading_mean"]),
                _f(r["heading_std"]),
                _range(r["rmse_range"]),
                _f(r["rmse_mean"]),
                _f(r["max_mean"], 3),
                _f(r.get("rmse_measured_mean")),
                _reduction(r["reduction_pct"], r["reduction_pct_ci95"], r["trials"]),
            ]
        )
    lines += _table(
        [
            "experiment",
            "source / method",
            "success",
            "trials",
            "mean |e_y|",
            "sd",
            "95 % CI",
            "mean |e_θ| [rad]",
            "sd",
            "RMSE range",
            "RMSE mean",
            "mean max",
            "RMSE vs GNSS",
            "RMSE reduction",
        ],
        rows,
    )
    lines += _clip_note(rows)
    lines += ["", "### Proposed method against the paper", ""]
    labels = {
        "max |e_θ|": "max |e_θ| (mean over trials)",
        "RMSE reduction": "RMSE reduction vs baseline",
    }
    fmt = {"error": _f, "bound": lambda b: f"≤ {b}", "pct": _pct}
    vrows = [
        [name, labels.get(key, key), fmt[kind](theirs), (_pct if kind == "pct" else _f)(ours), v]
        for name, key, kind, theirs, ours, v in paper_comparison(bench)
    ]
    lines += _table(["experiment", "quantity", "paper", "orchardnav", "verdict"], vrows)
    lines += [
        "",
        "Verdict: 'beats' when orchardnav's error is more than 10 % lower than the paper's "
        "(reduction: more than 10 % higher), 'meets' within ±10 %, else 'misses'.",
    ]
    return lines


def stress_markdown(bench: dict[str, Any]) -> list[str]:
    lines = [
        "## Stress scenarios (the vineyard with one thing changed)",
        "",
        "Row clearance: the share of trials whose maximum |e_y| stays within ±0.5 m; "
        "success: within ±0.5 m AND at the end of the route (the integrity monitor stops a "
        "vehicle whose estimate is too uncertain or more than 1 m off the path; a stopped "
        "vehicle keeps adding its standing error to the trial statistics, so read the RMSE "
        "with the route share and the RMSE while moving). Δ vs proposed: RMSE(method) − "
        "RMSE(proposed), paired t 95 % CI. " + SUCCESS_NOTE,
        "",
    ]
    rows = []
    for r in bench["table"]:
        rows.append(
            [
                r["scenario"],
                r["method"],
                success_cell(r),
                f"{_f(r['rmse_mean'])} ({_ci(r['rmse_ci95'], r.get('trials'))})",
                _f(r.get("rmse_moving")),
                _f(r["max_mean"], 3),
                _f(r["max_max"], 3),
                f"{100 * r['clearance_share']:.0f} %",
                "–" if r.get("route_share") is None else f"{100 * r['route_share']:.0f} %",
                f"{r['time_s_mean']:.0f} ({r['slow_stop_s_mean']:.0f}); {r['stops']}",
                _pct(r["reduction_vs_baseline_pct"]),
                "–"
                if r["diff_vs_proposed"] is None
                else f"{_f(r['diff_vs_proposed'])} "
                f"({_ci(r['diff_vs_proposed_ci95'], r.get('trials'))})",
            ]
        )
    lines += _table(
        [
            "scenario",
            "method",
            "success",
            "RMSE mean (95 % CI) [m]",
            "RMSE moving [m]",
            "mean max [m]",
            "worst max [m]",
            "within ±0.5 m",
            "route covered",
            "time [s] (slow+stop); stops",
            "reduction vs baseline",
            "Δ vs proposed [m]",
        ],
        rows,
    )
    return lines


def ablation_markdown(bench: dict[str, Any]) -> list[str]:
    lines = [
        "## Ablation: each part of the proposed method switched off alone",
        "",
        "Δ = RMSE(variant) − RMSE(proposed) per trial (paired, common random numbers), mean "
        "and Student-t 95 % CI; positive Δ means the part that was switched off helps. "
        + SUCCESS_NOTE,
        "",
    ]
    rows = []
    for r in bench["table"]:
        if r["method"] == "proposed":
            rows.append(
                [r["method"], success_cell(r), _f(r["rmse_mean"]), _f(r["max_mean"], 3)] + ["–"] * 4
            )
            continue
        rows.append(
            [
                r["method"],
                success_cell(r),
                _f(r["rmse_mean"]),
                _f(r["max_mean"], 3),
                f"{_f(r['delta_rmse'])} ({_ci(r['delta_rmse_ci95'], r.get('trials'))})",
                _pct(r["delta_pct"]),
                f"{_f(r['p_value'], 4)} / {_f(r.get('wilcoxon_p'), 4)}",
                f"{r['worse_in']}/{r['trials']}",
            ]
        )
    lines += _table(
        [
            "variant",
            "success",
            "RMSE mean [m]",
            "mean max [m]",
            "Δ RMSE [m] (95 % CI)",
            "Δ %",
            "p (paired t / Wilcoxon)",
            "trials worse or equal",
        ],
        rows,
    )
    return lines


def consistency_markdown(bench: dict[str, Any]) -> list[str]:
    """Filter consistency and control effort of every method in every experiment."""
    lines = [
        "## Filter consistency and control effort",
        "",
        "NEES against the true pose (position 2 dof, heading 1 dof) and NIS, as mean / dof "
        "(1 = consistent, > 1 optimistic: the covariance is too small); the verdict uses "
        "the chi-square 95 % bounds of the time average over all samples, 'in band' is the "
        "share of time steps whose ensemble average over the trials lies inside its 95 % "
        "band. Control: RMS yaw-rate command and RMS of its rate (smoothness).",
        "",
    ]
    rows = []
    for name, s in bench["experiments"].items():
        for m, c in s.get("consistency", {}).items():
            if not c:
                continue
            pn, hn, ni = c["position_nees"], c["heading_nees"], c["nis"]
            ctl = s.get("control", {}).get(m, {})
            rows.append(
                [
                    name,
                    m,
                    f"{_f(pn['ratio'], 2)} ({pn.get('verdict', '')})",
                    _f(pn["ensemble"]["fraction_inside"], 2),
                    f"{_f(hn['ratio'], 2)} ({hn.get('verdict', '')})",
                    _f(hn["ensemble"]["fraction_inside"], 2),
                    f"{_f(ni['ratio'], 2)} ({ni.get('verdict', '')})",
                    _f(ctl.get("rms_yaw_rate"), 3),
                    _f(ctl.get("rms_yaw_accel"), 3),
                ]
            )
    lines += _table(
        [
            "experiment",
            "method",
            "position NEES / 2",
            "in band",
            "heading NEES / 1",
            "in band",
            "NIS / dof",
            "RMS ω [rad/s]",
            "RMS dω/dt [rad/s²]",
        ],
        rows,
    )
    return lines


def benchmark_markdown(bench: dict[str, Any], document: bool = True) -> str:
    """Markdown summary of a benchmark (paper, stress or ablation); ``document``: with
    the :func:`footer` (else the top of the HTML page, which has its own)."""
    kind = bench["benchmark"]
    lines = [f"# orchardnav benchmark {kind}", ""]
    if kind == "paper":
        lines += paper_markdown(bench)
    elif kind == "stress":
        lines += stress_markdown(bench)
    elif kind == "ablation":
        lines += ablation_markdown(bench)
    lines += ["", *consistency_markdown(bench)]
    lines += ["", f"Wall time: {bench['wall_time_s']:.1f} s.", ""]
    from orchardnav.evaluation.benchmark import experiment_folder

    for name, s in bench["experiments"].items():
        folder = experiment_folder(name)
        lines.append(f"- {name}: `{reproduce_command(s)}` (scenario.toml in `{folder}/`)")
    lines.append("")
    if document:
        lines += [footer(), ""]
    return "\n".join(lines)
