"""``orchardnav tune``: Optuna over a method's declared tunable parameters (docs/tuning.md)."""

from __future__ import annotations

import sys
import time
from pathlib import Path as FsPath
from typing import Annotated, Any

import typer

from orchardnav.cli import _options as opt
from orchardnav.cli.common import require_directory
from orchardnav.errors import UserError


def parse_seeds(text: str) -> list[int]:
    """``a-b`` (inclusive) or ``a``; tuning seeds only (>= 100,000), else one UserError line."""
    from orchardnav.sim.seeds import require_tuning_seeds

    parts = text.strip().split("-")
    try:
        if len(parts) == 1:
            lo = hi = int(parts[0])
        elif len(parts) == 2:
            lo, hi = int(parts[0]), int(parts[1])
        else:
            raise ValueError
    except ValueError:
        raise UserError(f"--seeds {text!r}: expected a-b, e.g. 100000-100003") from None
    if hi < lo or hi - lo >= 10_000:
        raise UserError(f"--seeds {text!r}: expected a-b with a <= b and at most 10,000 seeds")
    return require_tuning_seeds(range(lo, hi + 1), "tune")


class _Bar:
    """A rich progress bar on stderr (only on a terminal)."""

    def __init__(self, label: str, enabled: bool):
        self.label, self.enabled, self.bar, self.task = label, enabled, None, None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(
                TextColumn(self.label),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total)
        self.bar.update(self.task, completed=done)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def tune(
    scenarios: Annotated[
        list[str] | None,
        typer.Argument(
            help="scenarios to tune on (built-in names or TOML files); default: the "
            "randomized tuning family (docs/tuning.md), never the evaluation scenarios",
            show_default=False,
        ),
    ] = None,
    method: Annotated[str, typer.Option("--method", "-m", help="the method to tune")] = "proposed",
    budget: Annotated[
        int, typer.Option("--budget", "-b", min=1, max=100_000, help="Optuna trials to add")
    ] = 60,
    seeds: Annotated[
        str, typer.Option("--seeds", help="tuning seeds a-b (>= 100000; evaluation seeds refused)")
    ] = "100000-100003",
    storage: Annotated[
        str | None,
        typer.Option(
            "--storage",
            help="Optuna RDB URL (sqlite:///study.db, postgresql://...): resumable, shared",
            show_default=False,
        ),
    ] = None,
    workers: Annotated[
        int, typer.Option("--workers", "-w", min=1, max=256, help="worker processes")
    ] = 1,
    out: Annotated[FsPath | None, typer.Option("--out", "-o", help="output directory")] = None,
    study: Annotated[
        str | None, typer.Option("--study", help="study name (default: tune-METHOD)")
    ] = None,
    family_size: Annotated[
        int, typer.Option("--family", min=1, max=64, help="tuning-family members")
    ] = 2,
    sampler_seed: Annotated[int, typer.Option("--sampler-seed", help="TPE seed")] = 0,
    json_out: opt.SummaryJson = False,
) -> None:
    """Tune a method's declared parameters with Optuna (TPE) on tuning seeds; write the
    best as a methods file (OUT/best.toml) for `run --methods-file` or a scenario."""
    import json

    from orchardnav.navigation.methods import REFERENCE

    seed_list = parse_seeds(seeds)
    if method not in REFERENCE:
        raise UserError(f"--method: unknown method '{method}' (known: {', '.join(REFERENCE)})")
    if not REFERENCE[method].tunable:
        raise UserError(f"--method {method}: declares no tunable parameters")
    try:
        import optuna  # noqa: F401
    except ImportError:
        raise UserError("tune needs optuna: pip install 'orchardnav[tune]'") from None
    from orchardnav.tuning.study import TuneSpec, build_scenarios, run_study, write_outputs

    spec = TuneSpec(
        method=method,
        scenarios=tuple(scenarios or ()),
        seeds=tuple(seed_list),
        family_size=family_size,
        sampler_seed=sampler_seed,
    )
    build_scenarios(spec)  # bad scenario input fails here, before any worker starts
    out_dir = out or FsPath("orchardnav-tune") / method
    require_directory(out_dir)
    bar = _Bar(f"tune {method}", enabled=sys.stderr.isatty())
    t0 = time.perf_counter()
    try:
        st = run_study(spec, budget, storage, workers, study or f"tune-{method}", progress=bar)
    finally:
        bar.close()
    summary: dict[str, Any] = write_outputs(st, spec, out_dir)
    summary["wall_s"] = time.perf_counter() - t0
    summary["workers"] = workers
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    if json_out:
        typer.echo(json.dumps(summary, indent=1))
        return
    from orchardnav.report.console import echo_wrapped

    echo_wrapped(
        f"{method}: best objective {summary['best_value']:.5f} m (trial {summary['best_trial']}"
        f" of {summary['trials']}; mean RMSE {summary['best_rmse_mean']:.5f} m, "
        f"{summary['best_failed']} failed trials); CPU {summary['cpu_s']:.0f} s"
    )
    for k, v in summary["best_params"].items():
        typer.echo(f"  {k} = {v:.6g}")
    for e in summary["edge_hits"]:
        echo_wrapped(
            f"  edge: {e['param']} = {e['value']:.6g} at the {e['edge']} end of "
            f"[{e['low']:g}, {e['high']:g}]: widen the range and rerun",
            "    ",
        )
    echo_wrapped(f"wrote {out_dir}/best.toml, trials.csv, summary.json, convergence.png")


__all__ = ["parse_seeds", "tune"]
