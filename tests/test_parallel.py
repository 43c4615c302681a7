"""Parallel trials (joblib, Dask) give bit-identical results to one process."""

import dataclasses

import numpy as np
import pytest

from orchardnav.sim import parallel as par
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.methods import get_methods
from orchardnav.sim.parallel import MAX_CHUNK, _chunks, _ranges, run_trials
from orchardnav.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def setup():
    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=6.0))
    methods = get_methods(["proposed", "baseline"])
    ref = run_closed_loop(sc, methods, [10, 11, 12, 13], record={1, 3})
    return sc, methods, ref


def _same(a, b):
    for name in a.runs:
        assert a.runs[name].trials == b.runs[name].trials
        assert sorted(a.runs[name].series) == sorted(b.runs[name].series)
        for k, ser in a.runs[name].series.items():
            other = b.runs[name].series[k]
            assert ser.trial == other.trial == k
            for c in ser.data:
                np.testing.assert_array_equal(ser.data[c], other.data[c])


def test_chunks_cover_all_trials():
    for n, k in ((5, 2), (1000, 3), (7, 7), (3, 5)):
        parts = _chunks(n, k)
        assert [i for r in parts for i in r] == list(range(n))
        sizes = [len(r) for r in parts]
        assert max(sizes) - min(sizes) <= 1


def test_joblib_chunks_equal_one_process(setup):
    sc, methods, ref = setup
    res = run_trials(sc, methods, [10, 11, 12, 13], record={1, 3}, n_jobs=2, chunk_trials=1)
    _same(ref, res)


def test_methods_split_over_workers_equal_one_process(setup, monkeypatch):
    """Below METHOD_SPLIT_BELOW trials the workers take a share of the methods each (the
    first here): the same bits as one process, the methods in their order."""
    sc, methods, ref = setup
    calls = []
    orig = par._run_method_groups

    def counted(*args):
        calls.append(args[1])
        return orig(*args)

    monkeypatch.setattr(par, "_run_method_groups", counted)
    res = run_trials(sc, methods, [10, 11, 12, 13], record={1, 3}, n_jobs=2)
    assert len(calls) == 1 and len(ref.seeds) < par.METHOD_SPLIT_BELOW
    assert list(res.runs) == list(ref.runs) == [m.name for m in methods]
    assert res.seeds == ref.seeds
    _same(ref, res)


def test_few_trials_use_a_worker_for_a_share_of_the_methods_of_a_long_run(setup):
    """Below METHOD_SPLIT_BELOW trials: with n_jobs=-1 a worker only for several methods
    running SPLIT_FROM_METHOD_PERIODS method-periods (``orchardnav run`` with defaults),
    else this process; an explicit n_jobs > 1 splits the methods, or the trials of one."""
    from orchardnav.sim.loop import control_periods

    sc, _, _ = setup  # 6 s: 120 control periods
    full = load_scenario("vineyard")  # the whole route
    assert control_periods(sc) == 120
    assert control_periods(full) * 2 >= par.SPLIT_FROM_METHOD_PERIODS
    assert par._few_trials_plan(full, 2, -1) == "methods"
    assert par._few_trials_plan(full, 1, -1) == par._few_trials_plan(sc, 2, -1) == "one"
    assert par._few_trials_plan(sc, 2, 2) == "methods"
    assert par._few_trials_plan(sc, 1, 2) == "trials"


@pytest.mark.slow
def test_dask_local_cluster_equals_one_process(setup):
    distributed = pytest.importorskip("dask.distributed")
    sc, methods, ref = setup
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        res = run_trials(
            sc, methods, [10, 11, 12, 13], record={1, 3}, scheduler=cluster.scheduler_address
        )
    _same(ref, res)


def test_chunks_are_one_per_worker_and_at_most_max_chunk():
    """The default chunking: one chunk per worker (local processes or a cluster's worker
    threads), never more than MAX_CHUNK trials, never an empty chunk; every trial once."""
    cases = [(1000, 2, 2), (1000, 1, 2), (5, 8, 5), (3 * MAX_CHUNK + 1, 2, 4), (7, 3, 3)]
    for n, workers, k in cases:
        ranges = _ranges(n, workers, None)
        assert len(ranges) == k, (n, workers)
        assert [i for r in ranges for i in r] == list(range(n))
        assert max(len(r) for r in ranges) <= MAX_CHUNK and min(len(r) for r in ranges) > 0
    assert [len(r) for r in _ranges(10, 2, 4)] == [4, 4, 2]  # chunk_trials given


class _Future:
    """A stand-in future that is done after ``polls`` calls of ``done()``."""

    def __init__(self, polls: int) -> None:
        self.polls = polls

    def done(self) -> bool:
        self.polls -= 1
        return self.polls < 0


def test_idle_steps_run_in_order_only_while_workers_run():
    ran = []
    steps = [lambda i=i: ran.append(i) for i in range(4)]
    par._while_waiting(steps, [_Future(2)])  # running at the first two polls
    assert ran == [0, 1]
    ran.clear()
    par._while_waiting(steps, [_Future(0)])  # done already: nothing to wait for
    assert ran == []
    par._while_waiting(steps, [_Future(0), _Future(1)])  # until every worker is done
    assert ran == [0]


def test_idle_steps_change_no_result(setup):
    """``idle`` steps run here at most once each while the worker simulates (none in one
    process), and the results are the same bits."""
    sc, methods, ref = setup
    ran = []
    steps = (lambda: ran.append("a"), lambda: ran.append("b"))
    res = run_trials(sc, methods, [10, 11, 12, 13], record={1, 3}, n_jobs=2, idle=steps)
    assert ran in ([], ["a"], ["a", "b"])
    _same(ref, res)
    ran.clear()
    res = run_trials(sc, methods, [10, 11, 12, 13], record={1, 3}, n_jobs=1, idle=steps)
    assert ran == []
    _same(ref, res)


def test_own_share_steps_get_this_process_share_and_change_no_result(setup):
    """``own_share`` is called with this process's share (its methods, the run's trial
    numbers) while the worker simulates, its steps after ``idle``; the results are the
    same bits (none of it in one process)."""
    sc, methods, ref = setup
    seen, ran = [], []

    def own(part):
        seen.append((sorted(part.runs), {n: sorted(r.series) for n, r in part.runs.items()}))
        yield lambda: ran.append("own")

    res = run_trials(sc, methods, [10, 11, 12, 13], record={1, 3}, n_jobs=2,
                     idle=(lambda: ran.append("idle"),), own_share=own)  # fmt: skip
    _same(ref, res)
    assert len(seen) <= 1 and ran in ([], ["idle"], ["idle", "own"])
    if seen:  # the worker was still running when this share was done
        names, series = seen[0]
        assert set(names) < set(ref.runs) and all(v == [1, 3] for v in series.values())
    seen.clear()
    ran.clear()
    res = run_trials(sc, methods, [10, 11, 12, 13], record={1, 3}, n_jobs=1, own_share=own)
    assert seen == [] and ran == []
    _same(ref, res)


def test_own_share_steps_are_made_lazily_and_stop_with_the_workers():
    made = []

    def own(part):
        for i in range(5):
            made.append(i)
            yield lambda: None

    ran = []
    idle = (lambda: ran.append("idle"),)
    par._while_waiting(par._steps(object(), own, idle), [_Future(3)])
    assert ran == ["idle"]  # the idle steps first
    assert made == [0, 1, 2]  # the third is made, the workers are done before it runs
