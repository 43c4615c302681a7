"""Benchmarks: the paper's three experiments, the stress scenarios and the ablation.

Each experiment is one closed-loop run (every method on the same seeds: common random
numbers) summarised by :func:`orchardnav.evaluation.summary.build_summary`, plus:

- ``paired``: every method against the reference (``baseline``) and against ``proposed``:
  the paired t-test on the per-trial RMSE differences (mean difference, its 95 % CI,
  p-value), the reduction of the mean RMSE with the CI of the difference scaled by the
  reference mean, and the mean per-trial % reduction with its 95 % CI;
- ``clearance``: the share of trials whose maximum |e_y| stays within 0.5 m (row clearance)
  and of those that also reached the end of the route (``success``);
- ``motion``: the share of the route covered, and RMSE/maximum while not stopped;
- ``control``: control effort and smoothness (RMS yaw-rate command, RMS of its rate);
- ``consistency``: NEES (position, heading) and NIS tests per method
  (:mod:`orchardnav.evaluation.consistency`);
- ``scenario_toml`` and ``seeds``: what regenerates every number and figure.

The paper's published numbers (specification §7) are in :data:`PAPER`.
"""

from __future__ import annotations

import dataclasses
import json
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from orchardnav.evaluation.consistency import consistency
from orchardnav.evaluation.stats import mean_ci, paired_reduction
from orchardnav.evaluation.summary import build_summary
from orchardnav.results import TrialResult
from orchardnav.sim.loop import LoopResult
from orchardnav.sim.methods import ABLATION_NAMES, get_methods
from orchardnav.sim.parallel import run_trials
from orchardnav.sim.scenario import Scenario, builtin_names, builtin_text, load_scenario
from orchardnav.toml_text import toml_value

#: The paper's numbers (all at 1.0 m/s), specification §7. For the vineyard, "sd 0.017" is
#: the paper's within-trial sd of |e_y| (compare ``lateral.std_within_mean``).
PAPER: dict[str, dict[str, Any]] = {
    "straight": {
        "trials": 20,
        "setting": "120 s, 20 trials, initial heading 0.02 rad, yaw-rate limit 0.2 rad/s",
        "lateral": {"mean": 0.014, "std": 0.0057, "mean_ci95": [0.0116, 0.0164]},
        "heading": {"mean": 0.002, "std": 0.0008},
    },
    "circle": {
        "trials": 20,
        "setting": "radius not given (>= 5 m under the 0.2 rad/s limit)",
        "lateral": {"mean": 0.023, "std": 0.0086},
        "heading": {"mean": 0.033, "std": 0.021},
    },
    "vineyard": {
        "trials": 6,
        "setting": "480 m, 6 trials, GNSS-RTK 10 Hz, rows 100 m, spacing 3.5-4.0 m, R_min 2.5 m",
        "lateral": {
            "rmse": 0.021,
            "rmse_range": [0.017, 0.027],
            "mean": 0.019,
            "std_within_mean": 0.017,
            "max_mean": 0.066,
        },
        "heading": {"bound": 0.03},
        "lateral_rmse_reduction_pct": 42.7,
    },
}

PAPER_EXPERIMENTS: dict[str, int] = {"straight": 20, "circle": 20, "vineyard": 6}
PAPER_METHODS = ("paper", "proposed", "baseline", "ekf-robust")
STRESS_SCENARIOS = ("vineyard-2ms", "severe-slip", "side-slope", "outage", "dense-canopy")
STRESS_METHODS = (
    "proposed",
    "baseline",
    "imm+stanley",
    "ekf+improved",
    "pure-pursuit",
    "mpc",
    "ekf-robust",
)
STRESS_TRIALS = 10
ABLATION_METHODS = ("proposed", *ABLATION_NAMES)
ABLATION_TRIALS = 10
CLEARANCE_M = 0.5


@dataclass
class Experiment:
    """One benchmark experiment: the run, its summary (with the extras) and its TOML."""

    name: str
    result: LoopResult
    summary: dict[str, Any]
    scenario_text: str

    @property
    def folder(self) -> str:
        """The experiment's folder in the benchmark's output directory."""
        return experiment_folder(self.name)


def experiment_folder(name: str) -> str:
    """A folder name for the experiment ``name``: runs of characters other than letters,
    digits, ``.``, ``_`` and ``-`` become one ``-``, and leading dots go, so a scenario
    file's title ("my (from vineyard)" -> "my-from-vineyard") is one plain folder."""
    return re.sub(r"[^A-Za-z0-9._-]+", "-", name).lstrip(".").strip("-") or "experiment"


# --------------------------------------------------------------------------- statistics
def paired_comparison(base: Sequence[float], new: Sequence[float]) -> dict[str, Any]:
    """Paired comparison of per-trial RMSEs on common random numbers (``new`` vs ``base``).

    ``diff_mean``/``diff_ci95``: mean of base - new (positive: ``new`` is better) with the
    paired Student-t 95 % CI; ``reduction_pct`` = 100 (mean base - mean new) / mean base
    and ``reduction_pct_ci95`` the CI of the difference in % of the mean base RMSE;
    ``per_trial_mean_pct``/``per_trial_ci95_pct``: mean and t-CI of the per-trial %
    reductions; ``p_value``: two-sided paired t-test (NaN for < 2 trials or no spread);
    ``wilcoxon_p``: the signed-rank test, robust to one catastrophic trial.
    """
    from orchardnav.evaluation.paired_tests import ttest_rel_p, wilcoxon_p

    b = np.asarray(base, dtype=float)
    n = np.asarray(new, dtype=float)
    d = b - n
    dc = mean_ci(d)
    red = paired_reduction(b, n)
    mb = float(b.mean())
    p = w = float("nan")
    if d.size > 1 and np.std(d) > 0:
        p = ttest_rel_p(b, n)
    if d.size > 1 and np.any(d != 0):
        w = wilcoxon_p(b, n)
    return dict(
        rmse_base=mb,
        rmse_new=float(n.mean()),
        diff_mean=dc["mean"],
        diff_ci95=dc["ci"],
        reduction_pct=red.pct,
        reduction_pct_ci95=[100.0 * c / mb for c in dc["ci"]],
        per_trial_mean_pct=red.per_trial_mean_pct,
        per_trial_ci95_pct=list(red.per_trial_ci95_pct),
        wins=red.wins,
        trials=red.trials,
        p_value=p,
        wilcoxon_p=w,
    )


def clearance(trials: Sequence[TrialResult], limit: float = CLEARANCE_M) -> dict[str, Any]:
    """Share of trials whose maximum |e_y| stays within ``limit`` [m] (row clearance), and
    of trials that also reached the end of the route (``success``): a vehicle that the
    integrity monitor stopped for good stays within the rows but does not do its job."""
    mx = np.array([t.lateral.max for t in trials], dtype=float)
    fin = np.array([bool(t.finished) for t in trials])
    ok = int(np.sum(mx <= limit))
    n = max(mx.size, 1)
    succ = int(np.sum((mx <= limit) & fin))
    return dict(
        limit_m=limit,
        within=ok,
        trials=int(mx.size),
        share=ok / n,
        finished=int(fin.sum()),
        success=succ,
        success_share=succ / n,
    )


def timed_experiment(summary: dict[str, Any]) -> bool:
    """An experiment without a reachable route end: the straight line and the circle run a
    fixed time that is shorter than the route takes at the scenario's speed, so success is
    judged by the clearance alone. (A routed experiment that no method finishes, such as
    severe slip, is not timed: its failures to finish count.)"""
    times = [t["time_s"] for m in summary["methods"].values() for t in m["trials"]]
    if not times:
        return False
    return float(summary["path"]["length_m"]) > float(summary["speed_mps"]) * max(times)


def success_fields(summary: dict[str, Any], method: str) -> dict[str, Any]:
    """The success columns of a comparison row: trials finished and within +-0.5 m
    (within +-0.5 m alone in a timed experiment, flagged ``success_timed``)."""
    c = summary["clearance"][method]
    timed = timed_experiment(summary)
    return dict(
        success=c["within"] if timed else c["success"],
        success_of=c["trials"],
        success_timed=timed,
    )


def motion(series: Sequence[Any], path_length: float) -> dict[str, float]:
    """From recorded series: the share of the route covered (final s / path length) and
    the lateral RMSE and maximum over the samples where the vehicle was not stopped by the
    integrity monitor (the trial statistics include the time spent standing still)."""
    share, rmse, mx = [], [], []
    for ser in series:
        d = ser.data
        act = d["active"] > 0
        if not act.any():
            continue
        share.append(float(d["s"][act][-1] / path_length))
        mov = act & (d["status"] < 2)
        if mov.any():
            e = d["e_y"][mov]
            rmse.append(float(np.sqrt(np.mean(e * e))))
            mx.append(float(np.max(np.abs(e))))
    nan = float("nan")
    return dict(
        route_share=float(np.mean(share)) if share else nan,
        rmse_moving=float(np.mean(rmse)) if rmse else nan,
        max_moving=float(np.mean(mx)) if mx else nan,
        trials=len(share),
    )


def control_effort(series: Sequence[Any]) -> dict[str, float]:
    """Mean over trials of: RMS yaw-rate command, RMS of its rate of change (smoothness),
    largest |rate| [rad/s, rad/s^2] (active samples of the recorded series)."""
    rms, rate, mx = [], [], []
    for ser in series:
        d = ser.data
        m = d["active"] > 0
        w, t = d["omega_cmd"][m], d["t"][m]
        if w.size < 3:
            continue
        dw = np.diff(w) / np.diff(t)
        rms.append(float(np.sqrt(np.mean(w * w))))
        rate.append(float(np.sqrt(np.mean(dw * dw))))
        mx.append(float(np.max(np.abs(dw))))
    nan = float("nan")
    return dict(
        rms_yaw_rate=float(np.mean(rms)) if rms else nan,
        rms_yaw_accel=float(np.mean(rate)) if rate else nan,
        max_yaw_accel=float(np.mean(mx)) if mx else nan,
        trials=len(rms),
    )


def _rmse(trials: Sequence[TrialResult]) -> np.ndarray:
    return np.array([t.lateral.rmse for t in trials], dtype=float)


def add_extras(res: LoopResult, summary: dict[str, Any]) -> dict[str, Any]:
    """Add paired comparisons, clearance, control effort and consistency to ``summary``."""
    runs = res.runs
    paired: dict[str, Any] = {}
    for ref in ("baseline", "proposed"):
        if ref not in runs:
            continue
        base = _rmse(runs[ref].trials)
        paired[f"vs_{ref}"] = {
            name: paired_comparison(base, _rmse(run.trials))
            for name, run in runs.items()
            if name != ref
        }
    summary["paired"] = paired
    summary["clearance"] = {name: clearance(run.trials) for name, run in runs.items()}
    summary["control"] = {}
    summary["consistency"] = {}
    summary["motion"] = {}
    for name, run in runs.items():
        sers = [run.series[k] for k in sorted(run.series)]
        if sers:
            summary["control"][name] = control_effort(sers)
            summary["consistency"][name] = consistency(sers)
            summary["motion"][name] = motion(sers, float(res.path.length))
    return summary


# --------------------------------------------------------------------------- scenarios
_toml_value = toml_value


def _toml_table(d: dict[str, Any], prefix: str, lines: list[str]) -> None:
    scalars = {
        k: v
        for k, v in d.items()
        if v is not None
        and not isinstance(v, dict)
        and not (isinstance(v, list | tuple) and v and isinstance(v[0], dict))
    }
    for k, v in scalars.items():
        lines.append(f"{k} = {_toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append("")
            key = k if k.replace("-", "").replace("_", "").isalnum() else f'"{k}"'
            lines.append(f"[{prefix}{key}]")
            _toml_table(v, f"{prefix}{key}.", lines)
    for k, v in d.items():
        if isinstance(v, list | tuple) and v and isinstance(v[0], dict):
            for item in v:
                lines.append("")
                lines.append(f"[[{prefix}{k}]]")
                _toml_table(item, f"{prefix}{k}.", lines)


def scenario_toml(scenario: Scenario) -> str:
    """Every parameter of ``scenario`` as TOML (``orchardnav run`` reads it back exactly)."""
    d = dataclasses.asdict(scenario)
    d.pop("source_dir", None)
    lines = [f"# Effective parameters of scenario '{scenario.name}' (all fields, by orchardnav)"]
    _toml_table(d, "", lines)
    return "\n".join(lines) + "\n"


def scenario_source(scenario: Scenario) -> str | None:
    """The built-in TOML text when ``scenario`` is an unmodified built-in, else None."""
    if scenario.name in builtin_names() and load_scenario(scenario.name) == scenario:
        return builtin_text(scenario.name)
    return None


# --------------------------------------------------------------------------- runs
def run_experiment(
    scenario: str | Scenario,
    methods: Sequence[str],
    trials: int,
    seed: int = 0,
    n_jobs: int = -1,
    record: int | None = None,
    progress: Callable[[float], None] | None = None,
    label: str | None = None,
) -> Experiment:
    """Run ``methods`` on ``trials`` seeds (seed..seed+trials-1) and summarise.

    ``record``: number of trials whose series are recorded (default all; consistency and
    control effort are computed from the recorded trials).
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    seeds = list(range(seed, seed + trials))
    k = trials if record is None else min(record, trials)
    t0 = time.perf_counter()
    res = run_trials(
        sc,
        get_methods(list(methods), sc.methods),
        seeds,
        record=set(range(k)),
        n_jobs=n_jobs,
        progress=progress,
    )
    wall = time.perf_counter() - t0
    summary = build_summary(res, seed)
    summary["wall_time_s"] = wall
    add_extras(res, summary)
    src = scenario_source(sc)
    text = scenario_toml(sc)
    summary["scenario_toml"] = src if src is not None else text
    summary["scenario_toml_effective"] = text
    mpc_run = res.runs.get("mpc")
    if mpc_run is not None and mpc_run.controller_stats is not None:
        from orchardnav.control.mpc import summarize_stats

        summary["mpc_solver"] = summarize_stats(mpc_run.controller_stats)
    return Experiment(label or sc.name, res, summary, summary["scenario_toml"])


def _scaled(n: int, scale: float) -> int:
    return max(1, round(n * scale))


def _bench(kind: str, experiments: list[Experiment], wall: float, **extra: Any) -> dict:
    return dict(
        benchmark=kind,
        wall_time_s=wall,
        experiments={e.name: e.summary for e in experiments},
        **extra,
    )


def paper_benchmark(
    trials_scale: float = 1.0,
    methods: Sequence[str] = PAPER_METHODS,
    seed: int = 0,
    n_jobs: int = -1,
    progress: Callable[[str], Callable[[float], None] | None] | None = None,
    scenarios: dict[str, str | Scenario] | None = None,
) -> tuple[dict[str, Any], list[Experiment]]:
    """The paper's straight (20), circle (20) and vineyard (6) experiments.

    ``scenarios`` replaces an experiment's built-in scenario (e.g. a short one in tests).
    """
    t0 = time.perf_counter()
    exps = []
    for name, n in PAPER_EXPERIMENTS.items():
        pr = progress(name) if progress else None
        sc = (scenarios or {}).get(name, name)
        n_trials = _scaled(n, trials_scale)
        e = run_experiment(sc, methods, n_trials, seed, n_jobs, progress=pr, label=name)
        e.summary["paper"] = PAPER[name]
        exps.append(e)
    bench = _bench("paper", exps, time.perf_counter() - t0, trials_scale=trials_scale)
    bench["table"] = paper_table(bench)
    return bench, exps


def stress_benchmark(
    trials_scale: float = 1.0,
    methods: Sequence[str] = STRESS_METHODS,
    scenarios: Sequence[str | Scenario] = STRESS_SCENARIOS,
    seed: int = 0,
    n_jobs: int = -1,
    progress: Callable[[str], Callable[[float], None] | None] | None = None,
) -> tuple[dict[str, Any], list[Experiment]]:
    """Every method on every stress scenario (names or Scenario objects)."""
    t0 = time.perf_counter()
    exps = []
    n = _scaled(STRESS_TRIALS, trials_scale)
    for sc in scenarios:
        pr = progress(sc if isinstance(sc, str) else sc.name) if progress else None
        exps.append(run_experiment(sc, methods, n, seed, n_jobs, record=n, progress=pr))
    bench = _bench("stress", exps, time.perf_counter() - t0, trials_scale=trials_scale)
    bench["table"] = stress_table(bench)
    return bench, exps


def ablation_benchmark(
    trials_scale: float = 1.0,
    scenario: str | Scenario = "vineyard",
    seed: int = 0,
    n_jobs: int = -1,
    progress: Callable[[str], Callable[[float], None] | None] | None = None,
) -> tuple[dict[str, Any], list[Experiment]]:
    """Each part of the proposed method switched off alone, paired against ``proposed``."""
    t0 = time.perf_counter()
    n = _scaled(ABLATION_TRIALS, trials_scale)
    label = scenario if isinstance(scenario, str) else scenario.name
    pr = progress(label) if progress else None
    e = run_experiment(scenario, ABLATION_METHODS, n, seed, n_jobs, record=n, progress=pr)
    bench = _bench("ablation", [e], time.perf_counter() - t0, trials_scale=trials_scale)
    bench["table"] = ablation_table(bench)
    return bench, [e]


# --------------------------------------------------------------------------- tables
def paper_table(bench: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows of the paper-vs-orchardnav table: one per experiment and source/method."""
    rows = []
    for name, s in bench["experiments"].items():
        p = PAPER.get(name, {})
        pl, ph = p.get("lateral", {}), p.get("heading", {})
        rows.append(
            dict(
                experiment=name,
                source="paper",
                method="proposed",
                trials=p.get("trials"),
                lateral_mean=pl.get("mean"),
                lateral_std=pl.get("std", pl.get("std_within_mean")),
                lateral_mean_ci95=pl.get("mean_ci95"),
                heading_mean=ph.get("mean"),
                heading_std=ph.get("std"),
                rmse_range=pl.get("rmse_range"),
                rmse_mean=pl.get("rmse"),
                max_mean=pl.get("max_mean"),
                rmse_measured_mean=None,
                reduction_pct=p.get("lateral_rmse_reduction_pct"),
                reduction_pct_ci95=None,
            )
        )
        vs_b = s.get("paired", {}).get("vs_baseline", {})
        for m, ms in s["methods"].items():
            la, he = ms["aggregate"]["lateral"], ms["aggregate"]["heading"]
            lm = ms["aggregate"].get("lateral_measured", {})
            c = vs_b.get(m)
            rows.append(
                dict(
                    experiment=name,
                    source="orchardnav",
                    method=m,
                    trials=s["trials"],
                    lateral_mean=la["mean"],
                    lateral_std=la["std"],
                    lateral_std_within=la["std_within_mean"],
                    lateral_mean_ci95=la["mean_ci95"],
                    heading_mean=he["mean"],
                    heading_std=he["std"],
                    rmse_range=la["rmse_range"],
                    rmse_mean=la["rmse"],
                    max_mean=la["max_mean"],
                    rmse_measured_mean=lm.get("rmse"),
                    mean_measured=lm.get("mean"),
                    reduction_pct=None if c is None else c["reduction_pct"],
                    reduction_pct_ci95=None if c is None else c["reduction_pct_ci95"],
                    **success_fields(s, m),
                )
            )
    return rows


def stress_table(bench: dict[str, Any]) -> list[dict[str, Any]]:
    """Per scenario and method: RMSE (mean, CI), mean max, worst max, clearance share,
    reduction vs baseline and the paired difference vs proposed."""
    rows = []
    for name, s in bench["experiments"].items():
        for m, ms in s["methods"].items():
            la = ms["aggregate"]["lateral"]
            vp = s["paired"].get("vs_proposed", {}).get(m)
            vb = s["paired"].get("vs_baseline", {}).get(m)
            rows.append(
                dict(
                    scenario=name,
                    method=m,
                    trials=s["trials"],
                    rmse_mean=la["rmse"],
                    rmse_ci95=la["rmse_ci95"],
                    max_mean=la["max_mean"],
                    max_max=la["max_max"],
                    clearance_share=s["clearance"][m]["share"],
                    success_share=s["clearance"][m]["success_share"],
                    route_share=s.get("motion", {}).get(m, {}).get("route_share"),
                    rmse_moving=s.get("motion", {}).get(m, {}).get("rmse_moving"),
                    heading_mean=ms["aggregate"]["heading"]["mean"],
                    stops=ms["safety"]["stops"],
                    time_s_mean=float(np.mean([t["time_s"] for t in ms["trials"]])),
                    finished=int(sum(t["finished"] for t in ms["trials"])),
                    slow_stop_s_mean=(ms["safety"]["slow_time_s"] + ms["safety"]["stop_time_s"])
                    / max(len(ms["trials"]), 1),
                    reduction_vs_baseline_pct=None if vb is None else vb["reduction_pct"],
                    diff_vs_proposed=None if vp is None else -vp["diff_mean"],
                    diff_vs_proposed_ci95=None
                    if vp is None
                    else [-vp["diff_ci95"][1], -vp["diff_ci95"][0]],
                    **success_fields(s, m),
                )
            )
    return rows


def ablation_table(bench: dict[str, Any]) -> list[dict[str, Any]]:
    """Per ablated variant: RMSE, and RMSE(variant) - RMSE(proposed) with its paired CI
    (positive: the part that was switched off helps)."""
    rows = []
    for _name, s in bench["experiments"].items():
        prop = s["methods"]["proposed"]["aggregate"]["lateral"]
        for m, ms in s["methods"].items():
            la = ms["aggregate"]["lateral"]
            row = dict(
                method=m,
                trials=s["trials"],
                rmse_mean=la["rmse"],
                max_mean=la["max_mean"],
                **success_fields(s, m),
            )
            if m != "proposed":
                c = s["paired"]["vs_proposed"][m]
                row.update(
                    delta_rmse=-c["diff_mean"],
                    delta_rmse_ci95=[-c["diff_ci95"][1], -c["diff_ci95"][0]],
                    delta_pct=100.0 * (-c["diff_mean"]) / prop["rmse"],
                    p_value=c["p_value"],
                    wilcoxon_p=c["wilcoxon_p"],
                    worse_in=c["trials"] - c["wins"],
                )
            rows.append(row)
    return rows


def to_json(obj: Any) -> str:
    """JSON text of a benchmark dict (NaN kept as NaN, numpy scalars converted)."""

    def default(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(type(o).__name__)

    return json.dumps(obj, indent=2, default=default, allow_nan=True)
