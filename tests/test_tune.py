"""`orchardnav tune`, method configuration tables and the tuning objective (issue 12).

Fast: a 6 m straight scenario, a budget of 2-3 trials, one tuning seed.
"""

import json
import subprocess
import sys
import tomllib

import pytest

from orchardnav.errors import UserError


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "orchardnav", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


@pytest.fixture
def tiny(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(
        'name = "tiny"\nspeed = 1.0\n[route]\nkind = "straight"\nlength = 6.0\n'
        "[sim]\nmax_time = 30.0\n"
    )
    return f


def _tune(tiny, tmp_path, *extra):
    return _cli(
        "tune", str(tiny), "--method", "baseline", "--seeds", "100000-100000",
        "--out", str(tmp_path / "out"), "--json", *extra,
    )  # fmt: skip


def test_evaluation_seeds_are_refused_with_one_line():
    r = _cli("tune", "--method", "baseline", "--seeds", "0-3")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "seed 0 is an evaluation seed" in lines[0]
    r = _cli("tune", "--method", "baseline", "--seeds", "99999-100001")
    assert r.returncode == 2 and "seed 99999" in r.stderr


@pytest.mark.slow
def test_sqlite_study_resumes_and_continues_the_trial_count(tiny, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    r1 = _tune(tiny, tmp_path, "--budget", "2", "--storage", url)
    assert r1.returncode == 0, r1.stderr
    assert json.loads(r1.stdout)["trials"] == 2
    r2 = _tune(tiny, tmp_path, "--budget", "2", "--storage", url)
    assert r2.returncode == 0, r2.stderr
    s2 = json.loads(r2.stdout)
    assert s2["trials"] == 4
    rows = (tmp_path / "out" / "trials.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == [0, 1, 2, 3]
    # the resumed study did not redraw the first study's points
    pts = {tuple(r.split(",")[5:]) for r in rows}
    assert len(pts) == 4
    # another method on the same study name is refused, one line
    r3 = _cli(
        "tune", str(tiny), "--method", "paper", "--seeds", "100000-100000", "--budget", "1",
        "--storage", url, "--study", "tune-baseline", "--out", str(tmp_path / "o3"),
    )  # fmt: skip
    assert r3.returncode == 2 and len(r3.stderr.strip().splitlines()) == 1
    assert "stored method" in r3.stderr


def test_best_toml_round_trips_into_run_methods_file(tiny, tmp_path):
    r = _tune(tiny, tmp_path, "--budget", "2")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    best = summary["best_params"]
    f = tmp_path / "out" / "best.toml"
    from orchardnav.navigation.config import load_methods_file
    from orchardnav.navigation.methods import METHODS, REFERENCE, get_methods

    cfg = load_methods_file(f, REFERENCE)
    (m,) = get_methods(["baseline"], cfg)
    assert m.gains.k == pytest.approx(best["gains.k"], rel=1e-5)
    assert m.gains.k_soft == pytest.approx(best["gains.k_soft"], rel=1e-5)
    assert m.estimator.noise.sigma_pos == pytest.approx(best["estimator.sigma_pos"], rel=1e-5)
    ref_q = REFERENCE["baseline"].estimator.hypotheses[0].sigma_u
    q = best["estimator.process_noise"]
    assert m.estimator.hypotheses[0].sigma_u == pytest.approx(ref_q * q, rel=1e-5)
    assert m.gains != METHODS["baseline"].gains
    # the CLI takes the file; the result equals the tuner's own evaluation of those values
    runs = []
    for extra in ((), ("--methods-file", str(f))):
        rr = _cli(
            "run", str(tiny), "--methods", "baseline", "--trials", "1", "--seed", "100000",
            "--no-plots", "--json", "--out", str(tmp_path / f"run{len(runs)}"), *extra,
        )  # fmt: skip
        assert rr.returncode == 0, rr.stderr
        runs.append(json.loads(rr.stdout)["methods"]["baseline"]["trials"][0]["lateral"]["rmse"])
    assert runs[0] != runs[1]
    rows = (tmp_path / "out" / "trials.csv").read_text().splitlines()
    best_row = [r for r in rows[1:] if int(r.split(",")[0]) == summary["best_trial"]]
    assert float(best_row[0].split(",")[2]) == pytest.approx(runs[1], rel=1e-4)


def test_methods_tables_are_validated_one_line_naming_the_field(tmp_path):
    from orchardnav.navigation.config import load_methods_file
    from orchardnav.navigation.methods import REFERENCE

    cases = {
        "[methods.proposed.gains]\nk_e = -5\n": "methods.proposed.gains.k_e: Input should be",
        "[methods.proposed.gains]\nk_q = 1\n": "methods.proposed.gains.k_q: unknown key",
        "[methods.proposed.estimator]\ninflation = 0.5\n": "methods.proposed.estimator.inflation",
        "[methods.proposed]\ncolour = 1\n": "methods.proposed.colour: unknown key",
        "[methods.nope.gains]\nk = 1\n": "methods.nope: unknown method",
        "[methods.mpc.gains]\nhorizon = 0\n": "methods.mpc.gains.horizon",
    }
    for i, (text, want) in enumerate(cases.items()):
        f = tmp_path / f"m{i}.toml"
        f.write_text(text)
        with pytest.raises(UserError) as e:
            load_methods_file(f, REFERENCE)
        assert str(f) in str(e.value) and want in str(e.value)
        assert "\n" not in str(e.value)
    # the gains classes validate on construction too
    from pydantic import ValidationError

    from orchardnav.control.stanley import ImprovedStanleyGains

    with pytest.raises(ValidationError, match="k_e"):
        ImprovedStanleyGains(k_e=-5)


def test_scenario_methods_tables_apply_and_are_validated(tmp_path):
    from orchardnav.navigation.methods import METHODS, get_methods
    from orchardnav.sim.scenario import load_scenario

    base = 'name = "s"\n[route]\nkind = "straight"\nlength = 6.0\n'
    f = tmp_path / "s.toml"
    f.write_text(
        base
        + '[methods."imm+stanley".gains]\nk = 7.5\n[methods.baseline]\nintegrity_speed = true\n'
    )
    sc = load_scenario(str(f))
    a, b = get_methods(["imm+stanley", "baseline"], sc.methods)
    assert a.gains.k == 7.5 and a.gains.k_soft == METHODS["imm+stanley"].gains.k_soft
    assert b.integrity_speed and not METHODS["baseline"].integrity_speed
    # the effective TOML of a benchmark reads back to the same scenario
    from orchardnav.evaluation.benchmark import scenario_toml
    from orchardnav.sim.scenario import parse_scenario

    again = parse_scenario(tomllib.loads(scenario_toml(sc)), "again", sc.source_dir)
    assert again.methods == sc.methods
    f.write_text(base + "[methods.proposed.gains]\nk_e = -5\n")
    r = _cli("run", str(f), "--trials", "1", "--no-plots")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"error: {f}: methods.proposed.gains.k_e: Input should be greater than 0 (got -5)"
    ]


def test_edge_hits_are_reported():
    from orchardnav.tuning.study import edge_hits

    hits = edge_hits(
        "baseline",
        {
            "gains.k": 29.9,  # log range [0.3, 30]: top 2 %
            "gains.k_soft": 0.3,  # inside
            "estimator.sigma_pos": 0.0101,  # log range [0.01, 1]: bottom
            "estimator.process_noise": 1.0,  # inside
        },
    )
    assert [(h["param"], h["edge"]) for h in hits] == [
        ("gains.k", "high"),
        ("estimator.sigma_pos", "low"),
    ]


def test_penalty_makes_a_method_that_stops_early_lose():
    from types import SimpleNamespace as NS

    from orchardnav.tuning.objective import FAILED_COST, PENALTY_M, score_trials

    def t(rmse, mx, fin):  # the fields of a TrialResult the objective reads
        return NS(
            lateral=NS(rmse=rmse, max=mx),
            finished=fin,
            time_s=60.0,
            safety=NS(slow_s=0.0, stop_s=0.0),
        )

    drives = [t(0.04, 0.12, True)] * 4
    stops = [t(0.005, 0.02, False)] + [t(0.005, 0.02, True)] * 3  # better RMSE, one stop
    leaves = [t(0.02, 0.6, True)] + [t(0.02, 0.05, True)] * 3  # leaves +-0.5 m once
    v_d, _, f_d = score_trials(drives)
    v_s, r_s, f_s = score_trials(stops)
    v_l, _, f_l = score_trials(leaves)
    assert (f_d, f_s, f_l) == (0, 1, 1)
    assert r_s < 0.04 and v_s > v_d and v_l > v_d
    assert v_s == pytest.approx((3 * 0.005 + FAILED_COST) / 4)
    assert FAILED_COST > 0.5 + PENALTY_M  # worse than any trial that succeeds
    # a failure costs the same however far off it stood: no gradient towards the
    # standing error of a trial no configuration gets through
    far = [t(1.3, 1.4, False)] + [t(0.005, 0.02, True)] * 3
    assert score_trials(far)[0] == pytest.approx(v_s)


def test_crawling_in_slow_is_penalised_beyond_the_allowance():
    """Campaign 1's loophole: a configuration held in SLOW for the whole route wins by
    driving slowly. Up to 10 % SLOW/STOP is free, then the cost ramps to the penalty."""
    from types import SimpleNamespace as NS

    from orchardnav.tuning.objective import (
        DEGRADED_FREE,
        PENALTY_M,
        degraded_penalty,
        degraded_share,
        score_trials,
    )

    def t(rmse, slow, stop, time_s=100.0):
        return NS(
            lateral=NS(rmse=rmse, max=0.1),
            finished=True,
            time_s=time_s,
            safety=NS(slow_s=slow, stop_s=stop),
        )

    assert degraded_share(t(0.01, 30.0, 20.0)) == pytest.approx(0.5)
    assert degraded_share(t(0.01, 5.0, 0.0, time_s=0.0)) == 0.0
    assert degraded_penalty(DEGRADED_FREE) == 0.0
    assert degraded_penalty(1.5 * DEGRADED_FREE) == pytest.approx(PENALTY_M / 2)
    assert degraded_penalty(1.0) == PENALTY_M
    fast = [t(0.05, 5.0, 0.0)] * 4  # 5 % SLOW: free
    crawl = [t(0.02, 100.0, 0.0)] * 4  # SLOW all the way: better RMSE, loses
    v_f, _, _ = score_trials(fast)
    v_c, r_c, f_c = score_trials(crawl)
    assert v_f == pytest.approx(0.05)
    assert f_c == 0 and r_c < 0.05 and v_c == pytest.approx(0.02 + PENALTY_M)


def test_a_real_stop_is_penalised(tiny):
    """A trial that runs out of time before the end of the route is a failure."""
    import dataclasses

    from orchardnav.navigation.methods import METHODS
    from orchardnav.sim.scenario import load_scenario
    from orchardnav.tuning.objective import evaluate

    sc = load_scenario(str(tiny))
    short = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, max_time=3.0))
    ok = evaluate(METHODS["baseline"], [sc], [100000])
    cut = evaluate(METHODS["baseline"], [short], [100000])
    assert ok.failed == 0 and cut.failed == 1
    assert cut.value > ok.value


def test_family_members_are_fixed_by_seed_and_inside_the_ranges():
    from orchardnav.tuning import family as fam

    a, b = fam.family(100000, 3), fam.family(100000, 3)
    assert a == b and a != fam.family(100001, 3)
    for sc in a:
        assert fam.SPEED[0] <= sc.speed <= fam.SPEED[1]
        assert fam.SLOPE_DEG[0] <= sc.terrain.side_slope_deg <= fam.SLOPE_DEG[1]
        assert sc.terrain.ground in fam.GROUND
        assert sc.route.n_rows == 2 and sc.route.row_length == fam.ROW_LENGTH
        assert 0.0 <= sc.canopy.zones[0].density <= fam.CANOPY[1]


def test_tuned_defaults_are_the_package_data():
    from orchardnav.navigation.config import apply_config
    from orchardnav.navigation.methods import METHODS, REFERENCE, TUNED

    for name, cfg in TUNED.items():
        assert METHODS[name] == apply_config(REFERENCE[name], cfg)
    for name in REFERENCE:
        assert REFERENCE[name].tunable, name
