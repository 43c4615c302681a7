"""Benchmark commands: ``orchardnav benchmark paper|stress|ablation`` (docs/benchmark.md).

Heavy imports (numpy, the simulator, matplotlib) happen inside the commands so that
``orchardnav --help`` stays instant.
"""

from __future__ import annotations

import sys
import time
from functools import partial
from pathlib import Path as FsPath
from typing import Annotated, Any

import typer

from orchardnav import VERSION_KEY, __version__
from orchardnav.cli import _options as opt
from orchardnav.cli.common import Progress, clear_earlier_outputs, use_methods_file
from orchardnav.errors import UserError

bench_app = typer.Typer(
    help="The paper's experiments, stress scenarios and the ablation (docs/benchmark.md).",
    no_args_is_help=True,
    rich_markup_mode=None,  # plain help: "[m]" and "[deg]" stay, flags show as flags
)


def _out_option(kind: str) -> Any:
    return typer.Option("--out", "-o", help=f"output directory (default orchardnav-bench/{kind})")


def _methods(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [m.strip() for m in text.split(",") if m.strip()]
    if not names:
        raise UserError("--methods: give at least one method")
    from orchardnav.sim.methods import get_methods

    get_methods(names)  # validates: one-line error naming the unknown method
    return names


def _progress_factory(kind: str):
    bars: list[Any] = []

    def make(name: str):
        for b in bars:
            b.close()
        bars.clear()
        p = Progress(f"{kind}: {name}", enabled=sys.stderr.isatty())
        bars.append(p)
        return p

    def close() -> None:
        for b in bars:
            b.close()

    return make, close


def _run(kind: str, bench_fn: Any, out: FsPath | None, json_out: bool, report: bool) -> None:
    """Run ``bench_fn(progress=...)`` (a benchmark function, its other arguments bound)
    with a progress bar per experiment, time it and write its outputs (``out``, default
    ``orchardnav-bench/KIND``)."""
    make, close = _progress_factory(kind)
    t0 = time.perf_counter()
    try:
        bench, exps = bench_fn(progress=make)
    finally:
        close()
    bench["wall_time_s"] = time.perf_counter() - t0
    _finish(bench, exps, out or FsPath(f"orchardnav-bench/{kind}"), json_out, report)


#: the files a benchmark writes into its --out directory (globs relative to it; report.html's
#: write_benchmark_report and _finish), besides <experiment>/summary.json and
#: <experiment>/scenario.toml per experiment (:func:`_outputs`)
BENCH_OUTPUTS = ("benchmark.json", "benchmark.md", "benchmark.html")
EXPERIMENT_OUTPUTS = ("summary.json", "scenario.toml")


def _outputs(out: FsPath) -> list[str]:
    """The globs of what an earlier benchmark wrote in ``out``: :data:`BENCH_OUTPUTS` and
    the files of the experiments its benchmark.json names (no other folder is touched)."""
    import glob
    import json

    try:
        names = list(json.loads((out / "benchmark.json").read_text())["experiments"])
    except (OSError, ValueError, KeyError, TypeError):
        names = []
    from orchardnav.evaluation.benchmark import experiment_folder

    subdirs = [glob.escape(experiment_folder(n)) for n in names if isinstance(n, str)]
    return [*BENCH_OUTPUTS, *(f"{d}/{f}" for d in subdirs for f in EXPERIMENT_OUTPUTS)]


def _finish(bench: dict, exps: list, out: FsPath, json_out: bool, report: bool) -> None:
    from orchardnav.evaluation.benchmark import to_json
    from orchardnav.report.html import write_benchmark_report
    from orchardnav.report.markdown import benchmark_markdown

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create directory: {exc.strerror}") from None
    clear_earlier_outputs(out, _outputs(out))
    bench["outputs"] = str(out)
    bench[VERSION_KEY] = __version__
    if report:
        write_benchmark_report(bench, exps, out)
    else:
        (out / "benchmark.json").write_text(to_json(bench), encoding="utf-8")
    if json_out:
        typer.echo(to_json(bench))
    else:
        from orchardnav.report.console import echo_wrapped, print_benchmark

        print_benchmark(bench)
        if not report:
            (out / "benchmark.md").write_text(benchmark_markdown(bench), encoding="utf-8")
        echo_wrapped(f"every column, the consistency table and how to rerun: {out}/benchmark.md")
        echo_wrapped(
            f"wrote {out}/benchmark.json"
            + (", benchmark.html" if report else "")
            + ", benchmark.md"
            + f"  ({bench['wall_time_s']:.1f} s)"
        )


@bench_app.command("paper")
def paper(
    json_out: opt.BenchJson = False,
    out: Annotated[FsPath | None, _out_option("paper")] = None,
    trials_scale: opt.TrialsScale = 1.0,
    methods: Annotated[
        str | None,
        typer.Option(
            "--methods",
            "-m",
            help="methods (default paper,proposed,baseline,ekf-robust)",
        ),
    ] = None,
    seed: opt.BenchSeed = 0,
    jobs: opt.Jobs = -1,
    report: opt.BenchReport = True,
    methods_file: opt.MethodsFile = None,
) -> None:
    """straight (20 trials), circle (20), vineyard (6): the paper's table beside orchardnav's."""
    from orchardnav.evaluation.benchmark import PAPER_METHODS, paper_benchmark

    use_methods_file(methods_file)

    names = _methods(methods) or list(PAPER_METHODS)
    _run("paper", partial(paper_benchmark, trials_scale, names, seed, jobs), out, json_out, report)


@bench_app.command("stress")
def stress(
    json_out: opt.BenchJson = False,
    out: Annotated[FsPath | None, _out_option("stress")] = None,
    trials_scale: opt.TrialsScale = 1.0,
    methods: Annotated[
        str | None, typer.Option("--methods", "-m", help="methods (default: every main method)")
    ] = None,
    scenarios: Annotated[
        str | None,
        typer.Option(
            "--scenarios",
            help="scenarios (default vineyard-2ms,severe-slip,side-slope,outage,dense-canopy)",
        ),
    ] = None,
    seed: opt.BenchSeed = 0,
    jobs: opt.Jobs = -1,
    report: opt.BenchReport = True,
    methods_file: opt.MethodsFile = None,
) -> None:
    """Every method on the five stress scenarios (10 trials each): RMSE, maxima, clearance."""
    from orchardnav.evaluation.benchmark import STRESS_METHODS, STRESS_SCENARIOS, stress_benchmark

    use_methods_file(methods_file)
    from orchardnav.sim.scenario import load_scenario

    names = _methods(methods) or list(STRESS_METHODS)
    scs = list(STRESS_SCENARIOS)
    if scenarios is not None:
        scs = [s.strip() for s in scenarios.split(",") if s.strip()]
        for s in scs:
            load_scenario(s)  # one-line error for an unknown scenario
    _run(
        "stress",
        partial(stress_benchmark, trials_scale, names, scs, seed, jobs),
        out,
        json_out,
        report,
    )


@bench_app.command("ablation")
def ablation(
    json_out: opt.BenchJson = False,
    out: Annotated[FsPath | None, _out_option("ablation")] = None,
    trials_scale: opt.TrialsScale = 1.0,
    scenario: Annotated[
        str, typer.Option("--scenario", help="scenario (built-in or TOML file)")
    ] = "vineyard",
    seed: opt.BenchSeed = 0,
    jobs: opt.Jobs = -1,
    report: opt.BenchReport = True,
    methods_file: opt.MethodsFile = None,
) -> None:
    """The proposed method with each part switched off alone (10 trials), paired differences."""
    from orchardnav.evaluation.benchmark import ablation_benchmark

    use_methods_file(methods_file)
    from orchardnav.sim.scenario import load_scenario

    load_scenario(scenario)
    _run(
        "ablation",
        partial(ablation_benchmark, trials_scale, scenario, seed, jobs),
        out,
        json_out,
        report,
    )


__all__ = ["BENCH_OUTPUTS", "ablation", "bench_app", "paper", "stress"]
