"""Simulation commands: ``run``, ``scenarios``, ``scenario show``, ``methods``.

Heavy imports (numpy, the simulator, matplotlib, rich) happen inside the commands so that
``orchardnav --help`` stays instant.
"""

from __future__ import annotations

import functools
import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path as FsPath
from typing import Annotated, Any

import typer

from orchardnav import VERSION_KEY, __version__
from orchardnav.cli import _options as opt
from orchardnav.cli.common import (
    Progress,
    clear_earlier_outputs,
    require_directory,
    use_methods_file,
)
from orchardnav.errors import UserError

scenario_app = typer.Typer(
    help="Inspect built-in scenarios.", no_args_is_help=True, rich_markup_mode=None
)


def _mm(v: float | None, nd: int = 1) -> str:
    from orchardnav.report.console import mm

    return mm(v, nd)


def _table(title: str) -> Any:
    from orchardnav.report.console import compact_table

    return compact_table(title)


def print_tables(summary: dict[str, Any]) -> None:
    """The paper's Table 1 per method (|e_y| in mm, |e_theta| in mrad, as the paper
    prints them), the aggregate and the RMSE reduction. Fits 80 columns."""
    from rich.markup import escape

    from orchardnav.report.console import console
    from orchardnav.report.intervals import REDUCTION_MAX_PCT, ci_phrase, clip_notes

    con = console()
    con.print(
        f"[bold]{escape(summary['scenario'])}[/bold]: {escape(summary['description'])}  "
        f"(path {summary['path']['length_m']:.1f} m, {summary['trials']} trials, "
        f"seeds {summary['seeds'][0]}..{summary['seeds'][-1]})"
    )
    for name, m in summary["methods"].items():
        t = _table(f"{name}: |e_y| [mm] against the true pose, |e_θ| [mrad]")
        for c in ("seed", "max", "min", "mean", "std", "RMSE", "θ mean", "θ max", "GNSS", "rej"):
            t.add_column(c, justify="right", no_wrap=False, overflow="fold")
        for tr in m["trials"]:
            la, he = tr["lateral"], tr["heading"]
            rej = tr["rejected"]["position"] + tr["rejected"]["heading"]
            t.add_row(
                str(tr["seed"]),
                _mm(la["max"]),
                _mm(la["min"], 3),
                _mm(la["mean"]),
                _mm(la["std"]),
                _mm(la["rmse"]),
                _mm(he["mean"], 2),
                _mm(he["max"], 1),
                _mm(tr["lateral_measured"]["rmse"]),
                str(rej),
            )
        a = m["aggregate"]["lateral"]
        h = m["aggregate"]["heading"]
        ci = a["mean_ci95"]
        t.add_section()
        t.add_row(
            "all",
            _mm(a["max_mean"]),
            _mm(a["min_mean"], 3),
            _mm(a["mean"]),
            _mm(a["std"]),
            _mm(a["rmse"]),
            _mm(h["mean"], 2),
            _mm(h["max_mean"], 1),
            _mm(m["aggregate"]["lateral_measured"]["rmse"]),
            str(m["rejected_measurements"]),
            style="bold",
        )
        con.print(t)
        ci_s = ci_phrase(ci, len(m["trials"]), lambda x: _mm(x, 2))
        con.print(
            f"  mean |e_y| {_mm(a['mean'], 2)} mm (sd of trial means {_mm(a['std'], 2)}, "
            f"{ci_s}); RMSE per trial "
            f"{_mm(a['rmse_range'][0], 2)}-{_mm(a['rmse_range'][1], 2)}, mean "
            f"{_mm(a['rmse'], 2)}; mean max {_mm(a['max_mean'], 2)} mm; mean |e_θ| "
            f"{_mm(h['mean'], 2)} mrad (sd {_mm(h['std'], 2)}). 'all': means over the "
            "trials (std: sd of the trial means); GNSS: RMSE of the measured positions; rej: "
            "rejected measurements",
            highlight=False,
        )
    comp = summary.get("comparison", {})
    ref = comp.get("reference")
    for name, c in comp.items():
        if not isinstance(c, dict):
            continue
        pct = "{:.1f} %".format
        ci_s = ci_phrase(c["per_trial_ci95_pct"], c["trials"], pct, REDUCTION_MAX_PCT)
        con.print(
            f"[bold]{escape(name)} vs {escape(str(ref))}[/bold]: lateral RMSE reduction "
            f"{c['pct']:.1f} % (per-trial mean {c['per_trial_mean_pct']:.1f} %, "
            f"{ci_s}; better in {c['wins']}/{c['trials']} trials)"
            + "".join(f"\n  {escape(n)}" for n in clip_notes([ci_s]))
        )


class SeriesFiles:
    """The recorded series' CSV files of a run in ``out/series``, each written once: those
    of this process's own share while the run's workers finish (:meth:`steps`), the
    others with the outputs (:func:`write_outputs` skips the ones in ``done``). A file
    holds every ``every``-th control period; ``fmt``: ``csv`` or ``csv.gz``."""

    def __init__(self, out: FsPath, every: int = 1, fmt: str = "csv") -> None:
        self.out, self.every, self.fmt = out, every, fmt
        self.done: set[FsPath] = set()

    def path(self, name: str, trial: int) -> FsPath:
        return self.out / "series" / f"{name.replace('+', '_')}_trial{trial}.{self.fmt}"

    def job(self, name: str, trial: int, ser: Any) -> tuple[str, str, Any]:
        """The file of one series (a TrialSeries): (path, header line, values)."""
        return (str(self.path(name, trial)), *ser.csv_table(self.every))

    def steps(self, part: Any) -> Iterator[Callable[[], None]]:
        """One step per recorded series of ``part`` (a LoopResult), each writing its file."""
        for name, run in part.runs.items():
            for n in sorted(run.series):
                yield functools.partial(self._write, name, n, run.series[n])

    def _write(self, name: str, trial: int, ser: Any) -> None:
        from orchardnav.io.series_csv import write_csv

        p = self.path(name, trial)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            write_csv(*self.job(name, trial, ser))
        except OSError:
            return  # written (or reported) again with the outputs
        self.done.add(p)


#: every file ``run`` writes into its --out directory, as globs relative to it: a rerun
#: into the same directory removes these first (``cli.common.clear_earlier_outputs``)
RUN_OUTPUTS = (
    "summary.json",  # write_outputs
    "series/*_trial*.csv",  # SeriesFiles.path
    "path_trial*.png",  # report.plots.plot_path
    "errors_trial*.png",  # report.plots.plot_errors
    "modes_*_trial*.png",  # report.plots.plot_modes
    "report.html",  # report.html.write_report
    "report.md",
    "scenario.toml",
    "bags/*_trial*.mcap",  # sim.record.write_run_bags (--bag)
)


def write_outputs(
    res: Any, summary: dict[str, Any], out: FsPath, plots: bool = True, report: Any = None,
    files: SeriesFiles | None = None,
) -> list[FsPath]:  # fmt: skip
    """summary.json, per-trial CSV series and PNG plots into ``out``, then ``report()``
    (the HTML report) if given. The CSV files are written by one worker process meanwhile
    when there are several (``io.series_csv``); they are complete when this returns.
    ``files``: the series files, of which those in ``files.done`` are written already."""
    from orchardnav.io.series_csv import start
    from orchardnav.report import plots as pl

    files = SeriesFiles(out) if files is None else files
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "series").mkdir(exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create directory: {exc.strerror}") from None
    written = [out / "summary.json"]
    (out / "summary.json").write_text(
        json.dumps(summary, indent=2, allow_nan=True), encoding="utf-8"
    )
    jobs = []
    for name, run in res.runs.items():
        for n, ser in run.series.items():
            p = files.path(name, n)
            if p not in files.done:
                jobs.append(files.job(name, n, ser))
            written.append(p)
    pending = start(jobs, background=plots or report is not None)  # else: nothing to overlap
    try:  # the CSV worker is waited for also when a plot or the report fails
        if plots:
            trials = sorted({n for run in res.runs.values() for n in run.series})
            if trials:
                t0 = trials[0]
                written.append(pl.plot_path(res, t0, out))
                written.append(pl.plot_errors(res, t0, out))
                for run in res.runs.values():
                    if t0 in run.series:
                        p = pl.plot_modes(run.series[t0], out)
                        if p is not None:
                            written.append(p)
        if report is not None:
            report()
    finally:
        pending.wait()
    return written


def _plot_imports() -> tuple:
    from orchardnav.report.plots import PREPARE

    return PREPARE


def run(
    scenario: Annotated[
        str, typer.Argument(help="built-in name (see `orchardnav scenarios`) or a TOML file")
    ] = "vineyard",
    trials: Annotated[
        int, typer.Option("--trials", "-n", min=1, max=100000, help="number of trials")
    ] = 6,
    seed: Annotated[
        int, typer.Option("--seed", "-s", min=0, help="first seed; trials use seed..seed+N-1")
    ] = 0,
    methods: Annotated[
        str,
        typer.Option(
            "--methods",
            "-m",
            help="comma-separated method names (`orchardnav methods` lists them)",
        ),
    ] = "proposed,baseline",
    out: Annotated[FsPath, typer.Option("--out", "-o", help="output directory")] = FsPath(
        "orchardnav-out"
    ),
    json_out: Annotated[
        bool, typer.Option("--json", help="print the summary JSON to stdout instead of tables")
    ] = False,
    series: Annotated[
        int | None,
        typer.Option(
            "--series",
            min=0,
            help="write time series for the first K trials (default: all, at most 20)",
        ),
    ] = None,
    series_rate: Annotated[
        float | None,
        typer.Option(
            "--series-rate",
            help="rows per second of the series files [Hz]: the control rate or a whole "
            "fraction of it (default: the GNSS rate, 10 Hz in the built-in scenarios)",
            show_default=False,
        ),
    ] = None,
    series_format: Annotated[
        str, typer.Option("--series-format", help="series files: csv or csv.gz (gzip)")
    ] = "csv",
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="write PNG plots")] = True,
    bag: Annotated[
        bool,
        typer.Option(
            "--bag", help="also write each recorded trial as a ROS 2 bag (mcap) in DIR/bags"
        ),
    ] = False,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs",
            "-j",
            help=f"{opt.JOBS_HELP} (default: all cores where they pay; below 50 "
            "trials only for a long run of several methods)",
            callback=opt.check_jobs,
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="address of a Dask scheduler to run the trials on"),
    ] = None,
    methods_file: opt.MethodsFile = None,
    vehicle: Annotated[
        FsPath | None,
        typer.Option(
            "--vehicle",
            help="vehicle.toml (orchardnav calibrate) for the navigator; the simulated "
            "vehicle stays the scenario's",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Run the closed loop: every method on the same seeds, Table-1 statistics, outputs in --out."""
    from orchardnav.evaluation.summary import build_summary
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.parallel import run_trials
    from orchardnav.sim.scenario import apply_vehicle_file, load_scenario

    sc = load_scenario(scenario)
    if vehicle is not None:
        from orchardnav.vehicle.file import load_vehicle_file

        sc = apply_vehicle_file(sc, load_vehicle_file(vehicle))
    names = [m.strip() for m in methods.split(",") if m.strip()]
    if not names:
        raise UserError("--methods: give at least one method")
    use_methods_file(methods_file)
    meths = get_methods(names, sc.methods)
    require_directory(out)
    seeds = list(range(seed, seed + trials))
    k = min(trials, 20) if series is None else min(series, trials)
    from orchardnav.limits import check_run_size

    k, note = check_run_size(sc, trials, len(meths), k, series is not None)
    if note:
        typer.echo(note, err=True)
    src = FsPath(scenario)
    text = src.read_text() if plots and src.is_file() else None  # before clearing --out
    inputs = [p for p in (src, methods_file, vehicle) if p is not None]
    clear_earlier_outputs(out, RUN_OUTPUTS, keep=inputs)
    prog = Progress(
        f"{sc.name}: {trials} trials x {len(meths)} methods", enabled=sys.stderr.isatty()
    )
    files = _series_files(sc, out, series_rate, series_format)
    t0 = time.perf_counter()
    try:
        res = run_trials(
            sc,
            meths,
            seeds,
            record=set(range(k)),
            n_jobs=-1 if jobs is None else jobs,
            scheduler=scheduler,
            progress=prog,
            idle=_plot_imports() if plots else (),
            own_share=files.steps,
        )
    finally:
        prog.close()
    wall = time.perf_counter() - t0
    summary = build_summary(res, seed)
    summary["wall_time_s"] = wall
    summary["outputs"] = str(out)
    summary[VERSION_KEY] = __version__
    report = None
    if plots:
        from orchardnav.report.html import write_report

        def report() -> None:
            write_report(res, summary, out, scenario_text=text)

    write_outputs(res, summary, out, plots=plots, report=report, files=files)
    if bag:
        from orchardnav.sim.record import write_run_bags

        write_run_bags(res, out / "bags")
    if json_out:
        typer.echo(json.dumps(summary, indent=2))
    else:
        from orchardnav.elapsed import since_start

        print_tables(summary)
        # one line a path is on (a path is not wrapped), then the command's time
        typer.echo(
            f"wrote {out}/: summary.json, series/*.{files.fmt}"
            + (", PNG plots, report.html" if plots else "")
        )
        typer.echo(f"done in {since_start():.1f} s (the whole command, from its start)")


def _series_files(sc: Any, out: FsPath, rate_hz: float | None, fmt: str) -> SeriesFiles:
    """The series files of ``run``: ``rate_hz`` rows a second (None: the scenario's
    GNSS rate, which divides its control rate), ``fmt`` csv or csv.gz."""
    from orchardnav.io.series_csv import check_format, series_every

    rate = sc.gnss.rate_hz if rate_hz is None else rate_hz
    return SeriesFiles(out, series_every(sc.sim.control_hz, rate), check_format(fmt))


def scenarios() -> None:
    """List the built-in scenarios."""
    from orchardnav.report.console import echo_wrapped
    from orchardnav.sim.scenario import builtin_names, load_scenario

    for n in builtin_names():
        echo_wrapped(f"{n:16s} {load_scenario(n).description}", indent=" " * 17)


def methods_list(
    json_out: Annotated[
        bool, typer.Option("--json", help="print name, summary and description as JSON")
    ] = False,
) -> None:
    """List every method with what it is (for run --methods and the node's method)."""
    from orchardnav.navigation.methods import METHODS

    if json_out:
        rows = [
            {"name": n, "summary": m.brief, "description": m.description}
            for n, m in METHODS.items()
        ]
        typer.echo(json.dumps({"methods": rows, VERSION_KEY: __version__}, indent=2))
        return
    width = max(len(n) for n in METHODS)
    for n, m in METHODS.items():
        typer.echo(f"{n:{width}s}  {m.brief}")


@scenario_app.command("show")
def scenario_show(name: Annotated[str, typer.Argument(help="built-in scenario name")]) -> None:
    """Print a built-in scenario's TOML (copy it, edit it, pass the file to `run`)."""
    from orchardnav.sim.scenario import builtin_text

    typer.echo(builtin_text(name), nl=False)


__all__ = [
    "RUN_OUTPUTS",
    "SeriesFiles",
    "methods_list",
    "print_tables",
    "run",
    "scenario_app",
    "scenario_show",
    "scenarios",
    "write_outputs",
]
