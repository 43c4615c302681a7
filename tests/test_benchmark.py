"""Benchmarks: paired statistics, clearance, stress scenarios, the paper table, the CLI."""

import dataclasses
import json
import subprocess
import sys
import tomllib
import types

import numpy as np
import pytest
from scipy import stats

from orchardnav.evaluation import benchmark as bm
from orchardnav.results import (
    ErrorStats,
    GnssCounts,
    HeadingStats,
    RejectedCounts,
    SafetyCounts,
    TrialResult,
)
from orchardnav.sim.build import build_path
from orchardnav.sim.scenario import builtin_names, load_scenario, parse_scenario


def test_paired_comparison_matches_a_paired_t_test():
    base = np.array([0.10, 0.12, 0.08, 0.11, 0.09])
    new = np.array([0.05, 0.07, 0.05, 0.06, 0.04])
    c = bm.paired_comparison(base, new)
    d = base - new
    half = stats.t.ppf(0.975, 4) * d.std(ddof=1) / np.sqrt(5)
    assert c["diff_mean"] == pytest.approx(d.mean())
    assert c["diff_ci95"] == pytest.approx([d.mean() - half, d.mean() + half])
    assert c["p_value"] == pytest.approx(stats.ttest_rel(base, new).pvalue)
    assert c["wilcoxon_p"] == pytest.approx(stats.wilcoxon(base, new).pvalue)
    assert c["reduction_pct"] == pytest.approx(100 * (base.mean() - new.mean()) / base.mean())
    lo, hi = c["reduction_pct_ci95"]
    assert lo < c["reduction_pct"] < hi
    assert c["wins"] == 5 and c["trials"] == 5
    same = bm.paired_comparison(base, base)
    assert same["diff_mean"] == 0 and np.isnan(same["p_value"]) and np.isnan(same["wilcoxon_p"])


def test_clearance_share_counts_trials_within_half_a_metre():
    def trial(mx: float, fin: bool) -> TrialResult:
        lat = ErrorStats(max=mx, min=0.0, mean=mx / 2, std=0.0, rmse=mx / 2, signed_mean=0.0, n=1)
        head = HeadingStats(0.0, 0.0, 0.0)
        return TrialResult(
            seed=0, lateral=lat, heading=head, lateral_measured=lat, heading_measured=head,
            finished=fin, time_s=1.0, gnss=GnssCounts(0, {}), safety=SafetyCounts(0, 0, 0, 0),
            rejected=RejectedCounts(0, 0, 0, 0),
        )  # fmt: skip

    trials = [trial(m, f) for m, f in ((0.1, True), (0.6, True), (0.5, False), (0.49, True))]
    c = bm.clearance(trials)
    assert c["within"] == 3 and c["trials"] == 4 and c["share"] == pytest.approx(0.75)
    assert c["finished"] == 3 and c["success"] == 2 and c["success_share"] == 0.5


def test_motion_excludes_time_stopped_and_measures_the_route_covered():
    data = dict(
        active=np.array([1, 1, 1, 1, 0.0]),
        s=np.array([0.0, 1.0, 2.0, 2.0, 2.0]),
        status=np.array([0, 0, 2, 2, 2.0]),
        e_y=np.array([0.1, -0.1, 0.5, 0.5, 0.9]),
    )
    ser = types.SimpleNamespace(data=data)
    m = bm.motion([ser], path_length=8.0)
    assert m["route_share"] == pytest.approx(0.25)
    assert m["rmse_moving"] == pytest.approx(0.1) and m["max_moving"] == pytest.approx(0.1)


@pytest.mark.parametrize("name", builtin_names())
def test_scenario_toml_round_trips_every_builtin(name):
    sc = load_scenario(name)
    text = bm.scenario_toml(sc)
    back = parse_scenario(tomllib.loads(text), "<dump>")
    assert back == sc
    assert bm.scenario_source(sc) is not None


STRESS_CHANGES = {
    "vineyard-2ms": lambda v, s: dataclasses.replace(s, speed=v.speed),
    "severe-slip": lambda v, s: dataclasses.replace(s, terrain=v.terrain),
    "side-slope": lambda v, s: dataclasses.replace(s, terrain=v.terrain),
    "outage": lambda v, s: dataclasses.replace(s, gnss=v.gnss),
    "dense-canopy": lambda v, s: dataclasses.replace(s, canopy=v.canopy),
}


@pytest.mark.parametrize("name", bm.STRESS_SCENARIOS)
def test_stress_scenarios_change_only_what_they_are_about(name):
    v = load_scenario("vineyard")
    s = load_scenario(name)
    assert s != dataclasses.replace(v, name=s.name, description=s.description)
    undone = STRESS_CHANGES[name](v, s)
    assert undone == dataclasses.replace(v, name=s.name, description=s.description)


def test_stress_scenario_values():
    assert load_scenario("vineyard-2ms").speed == 2.0
    assert all(p.soil == "very-soft" for p in load_scenario("severe-slip").terrain.patches)
    t = load_scenario("side-slope").terrain
    assert t.side_slope_deg == 10.0 and t.downhill_yaw_deg == -90.0  # across the E-W rows
    assert [z.density for z in load_scenario("dense-canopy").canopy.zones] == [0.7]
    sc = load_scenario("outage")
    (o,) = sc.gnss.outages
    assert o.kind == "all" and o.end - o.start == 20.0
    # the outage falls inside the first row at the nominal speed (the vehicle is mid-row)
    path = build_path(sc.route)
    s = np.linspace(o.start, o.end, 21) * sc.speed
    kinds = {path.segment_kinds[i] for i in path.segment[np.searchsorted(path.s, s)]}
    assert kinds == {"row"}


def _short(name, duration):
    sc = load_scenario(name)
    return dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))


@pytest.fixture(scope="module")
def paper_small():
    scs = {n: _short(n, 10.0) for n in ("straight", "circle", "vineyard")}
    return bm.paper_benchmark(
        trials_scale=0.1, methods=["proposed", "baseline"], n_jobs=1, scenarios=scs
    )


def test_paper_benchmark_json_keys_and_table(paper_small):
    bench, exps = paper_small
    assert [e.name for e in exps] == ["straight", "circle", "vineyard"]
    text = bm.to_json(bench)
    b = json.loads(text)
    for name, n in (("straight", 2), ("circle", 2), ("vineyard", 1)):
        e = b["experiments"][name]
        assert e["trials"] == n and e["seeds"] == list(range(n))
        for m in ("proposed", "baseline"):
            agg = e["methods"][m]["aggregate"]
            assert set(agg["lateral"]) >= {"mean", "std", "rmse", "max_mean", "mean_ci95"}
            assert set(agg["heading"]) >= {"mean", "std"}
        assert isinstance(e["comparison"]["lateral_rmse_reduction_pct"], float)
        assert e["paired"]["vs_baseline"]["proposed"]["trials"] == n
        assert e["paper"] == bm.PAPER[name]
        assert "[route]" in e["scenario_toml"] and e["consistency"]["proposed"]
    rows = bench["table"]
    assert sum(r["source"] == "paper" for r in rows) == 3
    assert {r["method"] for r in rows if r["source"] == "orchardnav"} == {"proposed", "baseline"}
    p = next(r for r in rows if r["experiment"] == "vineyard" and r["source"] == "paper")
    assert p["rmse_mean"] == 0.021 and p["reduction_pct"] == 42.7
    assert bench["wall_time_s"] > 0


def test_stress_table_and_ablation_table_signs(paper_small):
    bench, _ = paper_small
    rows = bm.stress_table(bench)
    r = next(x for x in rows if x["method"] == "baseline" and x["scenario"] == "straight")
    s = bench["experiments"]["straight"]
    rb = s["methods"]["baseline"]["aggregate"]["lateral"]["rmse"]
    rp = s["methods"]["proposed"]["aggregate"]["lateral"]["rmse"]
    assert r["diff_vs_proposed"] == pytest.approx(rb - rp)
    assert 0.0 <= r["clearance_share"] <= 1.0
    abl = bm.ablation_table({"experiments": {"straight": s}})
    a = next(x for x in abl if x["method"] == "baseline")
    assert a["delta_rmse"] == pytest.approx(rb - rp)
    assert a["delta_rmse_ci95"][0] <= a["delta_rmse"] <= a["delta_rmse_ci95"][1]


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "orchardnav", *args], capture_output=True, text=True, timeout=600
    )


def test_cli_benchmark_ablation_on_a_short_scenario(tmp_path):
    f = tmp_path / "short.toml"
    f.write_text(
        'name = "short"\nspeed = 1.0\n[route]\nkind = "circle"\nradius = 8.0\n'
        "[sim]\nduration = 10.0\n"
    )
    out = tmp_path / "abl"
    r = _cli(
        "benchmark", "ablation", "--scenario", str(f), "--trials-scale", "0.1",
        "--jobs", "1", "--json", "--out", str(out),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    b = json.loads(r.stdout)
    assert b["benchmark"] == "ablation"
    (e,) = b["experiments"].values()
    assert list(e["methods"]) == list(bm.ABLATION_METHODS) and e["trials"] == 1
    assert {row["method"] for row in b["table"]} == set(bm.ABLATION_METHODS)
    for p in ("benchmark.html", "benchmark.md", "benchmark.json", "short/scenario.toml"):
        assert (out / p).is_file(), p
    md = (out / "benchmark.md").read_text()
    assert "proposed-no-imm" in md and "Δ RMSE" in md
    assert "(n = 1: no interval)" in md  # one trial: not "x (x–x)"


@pytest.mark.parametrize(
    "args",
    [
        ["benchmark", "stress", "--methods", "nope"],
        ["benchmark", "stress", "--scenarios", "no-such-scenario"],
        ["benchmark", "paper", "--trials-scale", "0"],
    ],
)
def test_cli_benchmark_bad_input_is_one_line_exit_2(args):
    r = _cli(*args)
    assert r.returncode == 2
    assert r.stderr.startswith("error:") and r.stderr.count("\n") == 1


def test_success_is_the_first_column_of_every_comparison():
    """Issue 12: success (finished and within +-0.5 m) leads every benchmark table; in a
    timed experiment (no route end) it is the clearance alone, marked '*'."""
    from orchardnav.evaluation.benchmark import success_fields, timed_experiment
    from orchardnav.report.markdown import success_cell

    def trials(*times):
        return dict(trials=[dict(time_s=t) for t in times])

    routed = dict(
        clearance=dict(
            a=dict(within=6, success=4, trials=6, finished=4),
            b=dict(within=5, success=5, trials=6, finished=6),
        ),
        methods=dict(a=trials(480.0, 748.0), b=trials(479.0)),
        path=dict(length_m=478.7),
        speed_mps=1.0,
    )
    timed = dict(
        clearance=dict(a=dict(within=19, success=0, trials=20, finished=0)),
        methods=dict(a=trials(120.0, 120.0)),
        path=dict(length_m=130.0),
        speed_mps=1.0,
    )
    stuck = dict(routed, methods=dict(a=trials(748.0), b=trials(748.0)))  # nobody finished
    assert not timed_experiment(routed) and timed_experiment(timed)
    assert not timed_experiment(stuck)
    assert success_cell(success_fields(routed, "a")) == "4/6"
    assert success_cell(success_fields(routed, "b")) == "5/6"
    assert success_cell(success_fields(timed, "a")) == "19/20*"
    assert success_cell({}) == "–"
    from orchardnav.report.markdown import ablation_markdown, stress_markdown

    row = dict(method="proposed", trials=6, rmse_mean=0.01, max_mean=0.05)
    row.update(success_fields(routed, "a"))
    lines = ablation_markdown({"table": [row]})
    header = next(ln for ln in lines if ln.startswith("| variant"))
    assert header.split("|")[2].strip() == "success"
    assert "| proposed | 4/6 |" in "\n".join(lines)
    srow = dict(
        scenario="s", method="m", rmse_mean=0.01, rmse_ci95=[0.0, 0.02], max_mean=0.1,
        max_max=0.2, clearance_share=1.0, route_share=1.0, rmse_moving=0.01, time_s_mean=10.0,
        slow_stop_s_mean=0.0, stops=0, reduction_vs_baseline_pct=None, diff_vs_proposed=None,
    )  # fmt: skip
    srow.update(success_fields(routed, "b"))
    header = next(ln for ln in stress_markdown({"table": [srow]}) if ln.startswith("| scen"))
    assert header.split("|")[3].strip() == "success"


def test_experiment_folders_are_plain_names():
    from orchardnav.evaluation.benchmark import experiment_folder

    assert experiment_folder("vineyard") == "vineyard"
    assert experiment_folder("my (from vineyard)") == "my-from-vineyard"
    assert experiment_folder("../x/y") == "x-y"
    for odd in ("", ".", "..", "()"):
        assert experiment_folder(odd) == "experiment"
