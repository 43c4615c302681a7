"""Trials split over local processes (joblib) or a Dask cluster, merged in seed order.

Each trial draws from its own generator (seed), so the merged result is bit-identical to
a single-process run whatever the number of workers or chunks.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from orchardnav.errors import UserError
from orchardnav.sim.loop import LoopResult, MethodRun, control_periods, run_closed_loop
from orchardnav.sim.methods import Method
from orchardnav.sim.scenario import Scenario

#: largest number of trials simulated in one batch (bounds the noise buffers' memory)
MAX_CHUNK = 500

#: below this many trials, several methods are split over the local workers instead of
#: the trials: a control period's cost hardly depends on the number of trials, so a
#: share of the trials saves nothing (measured slower than one process), while a share of
#: the methods halves the navigators' part (docs/speed.md)
METHOD_SPLIT_BELOW = 50

#: ``run_trials``' ``own_share``: this process's share of the run -> steps to run while
#: the workers finish
OwnShare = Callable[[LoopResult], Iterable[Callable[[], object]]]

#: below METHOD_SPLIT_BELOW trials and with ``n_jobs=-1``, the smallest run (methods x
#: control periods) given a worker: a worker needs about 1.5 s to start (interpreter,
#: imports, kernels from their cache), which a shorter run does not win back (the default
#: run, 19,370, breaks even; 3 methods x 12 trials of the full route, 29,055, gain 18 %)
SPLIT_FROM_METHOD_PERIODS = 12_000


def _few_trials_plan(scenario: Scenario, n_methods: int, n_jobs: int) -> str:
    """How a run of fewer than METHOD_SPLIT_BELOW trials uses more than one worker:
    ``"methods"`` (a share of the methods each: several methods, asked for with
    ``n_jobs`` > 1 or, with -1, a run of at least SPLIT_FROM_METHOD_PERIODS
    method-periods), ``"trials"`` (one method, ``n_jobs`` > 1 asked for) or ``"one"``
    (``n_jobs`` -1: this process; splitting a few trials saves little, as a period's
    cost hardly depends on their number)."""
    if n_jobs != -1:
        return "methods" if n_methods > 1 else "trials"
    if n_methods > 1 and n_methods * control_periods(scenario) >= SPLIT_FROM_METHOD_PERIODS:
        return "methods"
    return "one"


def _chunks(n: int, k: int) -> list[range]:
    edges = np.linspace(0, n, k + 1).round().astype(int)
    return [range(a, b) for a, b in itertools.pairwise(edges) if b > a]


def _run_chunk(
    scenario: Scenario,
    methods: list[Method],
    seeds: list[int],
    record: set[int],
    run_methods: Sequence[str] = (),
):
    """One chunk (a worker's share); ``run_methods``: every method of the run, whose
    first-run compile the run's processes share (:func:`_share_compile`)."""
    _share_compile(scenario, run_methods, methods)
    return run_closed_loop(scenario, methods, seeds, record=record)


def _share_compile(scenario: Scenario, run_methods: Sequence[str], mine: list[Method]) -> None:
    """The kernels of the run's methods not yet in the cache, compiled once among the
    processes of the run (``kernels.warm``), for the built-in routes without stops (as
    the recorded run's; a route file may have pivots and cusps, whose commands call
    other kernels); nothing for a run in one process (``run_methods`` empty)."""
    if not run_methods or scenario.route.kind not in ("rows", "straight", "circle"):
        return
    from orchardnav.kernels.warm import share_compile

    share_compile(list(run_methods), [m.name for m in mine])


def _merge(parts: list[tuple[range, LoopResult]], seeds: list[int]) -> LoopResult:
    first = parts[0][1]
    runs: dict[str, MethodRun] = {}
    for name, run0 in first.runs.items():
        trials, series = [], {}
        for rng, res in parts:
            run = res.runs[name]
            trials.extend(run.trials)
            for j, ser in run.series.items():
                ser.trial = rng.start + j
                series[rng.start + j] = ser
        stats = [res.runs[name].controller_stats for _, res in parts]
        total = None
        if all(st is not None for st in stats):
            total = {k: sum(st[k] for st in stats) for k in stats[0]}  # type: ignore[index]
        runs[name] = MethodRun(run0.method, trials, series, controller_stats=total)
    return LoopResult(first.scenario, first.path, list(seeds), runs, first.radius_violations)


def _merge_methods(methods: list[Method], parts: list[LoopResult]) -> LoopResult:
    """The runs of method groups (the same seeds) as one result, in ``methods``' order."""
    first = parts[0]
    runs = {name: run for res in parts for name, run in res.runs.items()}
    ordered = {m.name: runs[m.name] for m in methods}
    return LoopResult(first.scenario, first.path, first.seeds, ordered, first.radius_violations)


def _ranges(n: int, workers: int, chunk_trials: int | None) -> list[range]:
    """The trials' index ranges: ``chunk_trials`` each, or by default split evenly over
    the workers, at most MAX_CHUNK trials per chunk so that memory stays bounded
    (statistics stream; series only for the trials asked for). One chunk per worker, not
    more: a chunk's loop is one batch, and its cost per control period hardly depends on
    the batch size, so fewer, larger batches are faster."""
    if chunk_trials is not None:
        return [range(a, min(a + chunk_trials, n)) for a in range(0, n, chunk_trials)]
    k = max(1, min(n, workers), -(-n // MAX_CHUNK))
    return _chunks(n, k)


def _connect(scheduler: str) -> Any:
    """A Dask distributed client of the scheduler at ``scheduler`` (UserError if dask is
    not installed or the scheduler does not answer)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise UserError(
            "--scheduler needs dask[distributed]: pip install 'orchardnav[cluster]'"
        ) from None
    try:
        return Client(scheduler, timeout="10s")
    except OSError as exc:
        raise UserError(f"--scheduler {scheduler}: cannot connect: {exc}") from None


def run_trials(
    scenario: Scenario,
    methods: list[Method],
    seeds: list[int],
    record: set[int] | None = None,
    n_jobs: int = -1,
    scheduler: str | None = None,
    chunk_trials: int | None = None,
    progress: Callable[[float], None] | None = None,
    idle: Sequence[Callable[[], object]] = (),
    own_share: OwnShare | None = None,
) -> LoopResult:
    """Run every method on every seed, in parallel.

    Args:
        n_jobs: local worker processes (joblib; -1 = all cores where they pay, 1 = in this
            process). Below METHOD_SPLIT_BELOW trials the workers take a share of the
            methods each, not of the trials; with -1 only for a long enough run of
            several methods (``_few_trials_plan``).
        scheduler: address of a running Dask distributed scheduler (``tcp://host:8786``)
            to run the chunks on instead of local processes (one chunk per worker thread
            of the cluster).
        chunk_trials: trials per chunk (default: seeds split evenly over the workers).
        idle: steps called in this process, one after the other, when its own share is
            done and as long as local workers are still running (the CLI imports its
            plotting libraries there instead of after the run).
        own_share: called with this process's own share (a LoopResult: the first group
            of methods, or the first chunk of trials, whose trial numbers are the run's)
            when it is done while local workers are still running; the steps it yields
            run after ``idle`` (the CLI writes that share's CSV files there).
    """
    record = set() if record is None else set(record)
    n = len(seeds)

    def chunk_args(ranges: list[range]) -> list[tuple]:
        return [
            (scenario, methods, [seeds[i] for i in r], {i - r.start for i in record if i in r})
            for r in ranges
        ]

    if scheduler is not None:
        with _connect(scheduler) as client:
            threads = max(1, sum(client.nthreads().values()))
            ranges = _ranges(n, threads, chunk_trials)
            names = [m.name for m in methods]
            futs = [client.submit(_run_chunk, *a, names, pure=False) for a in chunk_args(ranges)]
            results = client.gather(futs)
        return _merge(list(zip(ranges, results, strict=True)), seeds)
    import os

    workers = (os.cpu_count() or 1) if n_jobs == -1 else max(1, n_jobs)
    if workers > 1 and n < METHOD_SPLIT_BELOW and chunk_trials is None:
        plan = _few_trials_plan(scenario, len(methods), n_jobs)
        if plan == "methods":
            return _run_method_groups(
                scenario, methods, seeds, record, workers, progress, idle, own_share
            )
        if plan == "one":
            workers = 1
    ranges = _ranges(n, workers, chunk_trials)
    args = chunk_args(ranges)
    if len(ranges) == 1:
        res = run_closed_loop(scenario, methods, seeds, record=record, progress=progress)
        return res
    if workers == 1:  # one process: the chunks (bounded memory) one after the other, here
        done = [run_closed_loop(scenario, methods, a[2], record=a[3], progress=progress if k == 0
                                else None) for k, a in enumerate(args)]  # fmt: skip
        return _merge(list(zip(ranges, done, strict=True)), seeds)
    from joblib.externals.loky import get_reusable_executor

    # The first chunk runs here (with progress), the others in worker processes meanwhile.
    # Not joblib.Parallel: with n_jobs=1 (two workers: this process and one more) it runs
    # its tasks in this process, lazily, after the first chunk -- no parallelism at all.
    pool = get_reusable_executor(max_workers=max(1, min(workers - 1, len(ranges) - 1)))
    names = [m.name for m in methods]
    futures = [pool.submit(_run_chunk, *a, names) for a in args[1:]]
    _share_compile(scenario, names, methods)
    first = run_closed_loop(scenario, methods, args[0][2], record=args[0][3], progress=progress)
    _while_waiting(_steps(first, own_share, idle), futures)
    rest = [f.result() for f in futures]
    return _merge(list(zip(ranges, [first, *rest], strict=True)), seeds)


def _steps(
    first: LoopResult, own_share: OwnShare | None, idle: Sequence[Callable[[], object]]
) -> Iterator[Callable[[], object]]:
    """The steps to run while waiting: ``idle``, then ``own_share``'s of ``first`` (made
    lazily). The CLI's idle steps are work only this process can do (its plotting
    imports), its own share's are files that a worker would write otherwise: that order
    leaves the least for after the run (docs/speed.md)."""
    yield from idle
    if own_share is not None:
        yield from own_share(first)


def _while_waiting(idle: Iterable[Callable[[], object]], futures: list[Any]) -> None:
    """The ``idle`` steps, one after the other, while some of ``futures`` are still
    running (this process would only wait)."""
    for step in idle:
        if all(f.done() for f in futures):
            return
        step()


def _run_method_groups(
    scenario: Scenario,
    methods: list[Method],
    seeds: list[int],
    record: set[int],
    workers: int,
    progress: Callable[[float], None] | None,
    idle: Sequence[Callable[[], object]] = (),
    own_share: OwnShare | None = None,
) -> LoopResult:
    """Every seed, the methods split in groups over the workers (the first group here,
    with progress). Bit-identical to one process: trial n of every method draws from
    seed n's generator whichever methods share its batch (common random numbers)."""
    from joblib.externals.loky import get_reusable_executor

    groups = [methods[r.start : r.stop] for r in _chunks(len(methods), workers)]
    pool = get_reusable_executor(max_workers=len(groups) - 1)
    names = [m.name for m in methods]
    futures = [pool.submit(_run_chunk, scenario, g, seeds, record, names) for g in groups[1:]]
    _share_compile(scenario, names, groups[0])
    first = run_closed_loop(scenario, groups[0], seeds, record=record, progress=progress)
    _while_waiting(_steps(first, own_share, idle), futures)
    return _merge_methods(methods, [first, *(f.result() for f in futures)])
