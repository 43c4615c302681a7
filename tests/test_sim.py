"""The closed loop: determinism, common random numbers, invariants, convergence."""

import dataclasses

import numpy as np
import pytest

from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.methods import get_methods
from orchardnav.sim.scenario import load_scenario


def _short(name, duration, **initial):
    sc = load_scenario(name)
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))
    if initial:
        sc = dataclasses.replace(sc, initial=dataclasses.replace(sc.initial, **initial))
    return sc


def _rmse(res, method):
    return [t.lateral.rmse for t in res.runs[method].trials]


def test_same_seed_gives_identical_results_whatever_the_batch():
    sc = _short("vineyard", 15.0)
    a = run_closed_loop(sc, get_methods(["proposed", "baseline"]), [3, 4, 5])
    b = run_closed_loop(sc, get_methods(["baseline"]), [5])
    c = run_closed_loop(sc, get_methods(["proposed", "baseline"]), [3, 4, 5])
    assert _rmse(a, "baseline")[2] == _rmse(b, "baseline")[0]  # bit-identical
    assert a.runs["proposed"].trials == c.runs["proposed"].trials
    assert _rmse(a, "proposed") != _rmse(a, "baseline")


@pytest.mark.slow
@pytest.mark.parametrize("kernels", ["numpy", "numba"])
def test_trials_finishing_early_give_the_same_results_as_alone(monkeypatch, kernels):
    """A finished trial stops moving (only the trials still driving take a world step): the
    others' results and series are bit-identical to running each alone."""
    if kernels == "numba":
        pytest.importorskip("numba")
    monkeypatch.setenv("ORCHARDNAV_KERNELS", kernels)
    sc = load_scenario("straight")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=0.0, max_time=300.0))
    sc = dataclasses.replace(sc, route=dataclasses.replace(sc.route, length=20.0))
    methods, seeds = get_methods(["proposed", "baseline"]), [0, 1, 2]
    sc = dataclasses.replace(sc, speed=1.0)
    batch = run_closed_loop(sc, methods, seeds, record={0, 1, 2})
    times = {t.time_s for run in batch.runs.values() for t in run.trials}
    assert len(times) > 1 and all(t.finished for r in batch.runs.values() for t in r.trials)
    # compiled kernels: bit-identical. The numpy reference evaluates the world on the rows
    # still driving, and numpy's vectorised arithmetic may round differently for another
    # number of rows (seen with numpy 2.4: relative differences of ~1e-12 in the world's
    # slip, growing slowly along the trial): equal to 1e-9 there, the tolerance between
    # the numpy reference and the kernels (docs/speed.md).
    rtol = 0.0 if kernels == "numba" else 1e-9
    for i, seed in enumerate(seeds):
        alone = run_closed_loop(sc, methods, [seed], record={0})
        for name, run in alone.runs.items():
            ta = _flat(dataclasses.asdict(run.trials[0]))
            tb = _flat(dataclasses.asdict(batch.runs[name].trials[i]))
            assert ta.keys() == tb.keys()
            for k, v in ta.items():
                np.testing.assert_allclose(v, tb[k], rtol=rtol, atol=rtol * 1e-3, err_msg=k)
            a, b = run.series[0].data, batch.runs[name].series[i].data
            assert a.keys() == b.keys()
            for c in a:
                np.testing.assert_allclose(a[c], b[c], rtol=rtol, atol=rtol * 1e-3, err_msg=c)
            assert np.all(np.isfinite(b["slip_left"]))  # the world moved to the trial's end


def _flat(d: dict, prefix: str = "") -> dict:
    """Nested dict of numbers -> {"a.b": value} (a trial's statistics, for comparison)."""
    out: dict = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_trial_statistics_are_ordered_and_series_are_consistent():
    sc = _short("vineyard", 30.0)
    res = run_closed_loop(sc, get_methods(["proposed", "baseline"]), [0, 1], record={0})
    for run in res.runs.values():
        for t in run.trials:
            la = t.lateral
            assert 0 <= la.min <= la.mean <= la.rmse <= la.max
            assert t.heading.mean <= t.heading.max
            m = t.lateral_measured
            assert m.min <= m.mean <= m.rmse <= m.max
        ser = run.series[0]
        np.testing.assert_allclose(ser.mode_probs.sum(axis=1), 1.0, atol=1e-9)
        assert np.all(ser.data["sigma_lat"] > 0)
        # recorded errors reproduce the streamed statistics
        e = ser.data["e_y"][ser.data["active"] > 0]
        assert np.sqrt(np.mean(e**2)) == pytest.approx(run.trials[0].lateral.rmse, rel=1e-9)
    assert res.runs["proposed"].series[0].mode_probs.shape[1] == 3


@pytest.mark.parametrize("method", ["proposed", "baseline"])
def test_controller_converges_from_an_initial_offset(method):
    sc = _short("straight", 40.0, lateral_offset=0.5, heading_offset=0.0)
    open_sky = dataclasses.replace(sc.canopy, zones=(), open_density=0.0)
    sc = dataclasses.replace(sc, canopy=open_sky)
    res = run_closed_loop(sc, get_methods([method]), [0], record={0})
    d = res.runs[method].series[0].data
    assert abs(d["e_y"][0]) == pytest.approx(0.5, abs=0.02)
    late = np.abs(d["e_y"][d["t"] > 30.0])
    assert late.max() < 0.05


def test_vehicle_stops_at_the_end_of_the_path():
    sc = _short("straight", 0.0)
    sc = dataclasses.replace(sc, route=dataclasses.replace(sc.route, length=15.0))
    res = run_closed_loop(sc, get_methods(["proposed"]), [0], record={0})
    t = res.runs["proposed"].trials[0]
    assert t.finished and t.time_s < 20.0
    d = res.runs["proposed"].series[0].data
    assert d["s"][-1] == pytest.approx(15.0, abs=0.3)  # stopped at the end, not beyond
