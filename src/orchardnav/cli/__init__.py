"""Command-line interface: thin, parses arguments, calls the library, prints.

The typer app, its global options (``--debug``, ``--version``) and :func:`main`, the
console script. One module per command group (``sim``: run, scenarios, scenario, methods;
``bench``; ``calibrate``; ``routes``: the route group; ``inspect``; ``evaluate``;
``replay``; ``node``; ``sil``: sil and sim-vehicle; ``tune``), registered here; the options
several commands take are declared once in ``_options``, what they share (the failure
path, progress bar, clearing outputs) is in ``common``. A command module imports no other
command module.

Heavy imports (numpy, matplotlib, ...) happen inside the commands so that
``orchardnav --help`` is instant.
"""

from __future__ import annotations

import contextlib
import os
import sys
from typing import Annotated, Any

import typer
import typer.core

from orchardnav.cli import (
    bench,
    calibrate,
    evaluate,
    inspect,
    node,
    replay,
    routes,
    sil,
    sim,
    tune,
)
from orchardnav.cli.common import control_flow_types, report_failure, usage_error_types
from orchardnav.errors import DEBUG_ENV


class _Group(typer.core.TyperGroup):
    """The top-level group: an exception escaping any command goes to :func:`report_failure`."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except (*usage_error_types(), *control_flow_types(), KeyboardInterrupt):
            raise
        except Exception as exc:
            code = report_failure(exc)
            ctx.exit(code)


app = typer.Typer(
    name="orchardnav",
    help="GNSS-RTK guided trajectory tracking for tracked orchard vehicles.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=_Group,
    # plain help texts: rich markup would eat the units ("[m]", "[deg]") and typer's rich
    # panels show boolean flags as "--json <bool>"
    rich_markup_mode=None,
)


def _print_version(value: bool) -> None:
    """``--version``: print ``orchardnav X.Y.Z`` and end (eager: before any command)."""
    if value:
        from orchardnav import __version__

        typer.echo(f"orchardnav {__version__}")
        raise typer.Exit(0)


@app.callback()
def _global_options(
    debug: Annotated[
        bool,
        typer.Option(
            "--debug",
            help=f"Show the traceback of an error (same as {DEBUG_ENV}=1).",
        ),
    ] = False,
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            help="Print the version (orchardnav X.Y.Z) and exit.",
            callback=_print_version,
            is_eager=True,
        ),
    ] = False,
) -> None:
    if debug:
        os.environ[DEBUG_ENV] = "1"


def _register() -> None:
    """Every command and command group, in the order ``orchardnav --help`` lists them."""
    app.command("run")(sim.run)
    app.command("scenarios")(sim.scenarios)
    app.command("methods")(sim.methods_list)
    app.command("calibrate")(calibrate.calibrate_cmd)
    app.command("node")(node.node)
    app.command("sim-vehicle")(sil.sim_vehicle)
    app.command("sil")(sil.sil)
    app.command("tune")(tune.tune)
    app.command("inspect")(inspect.inspect_cmd)
    app.command("evaluate")(evaluate.evaluate_cmd)
    app.command("replay")(replay.replay_cmd)
    app.add_typer(sim.scenario_app, name="scenario")
    app.add_typer(bench.bench_app, name="benchmark")
    app.add_typer(routes.route_app, name="route")


_register()


def main() -> None:
    """Console-script entry point: user and usage errors become one line and exit code 2, a bug
    one line and exit code 1 (:func:`report_failure`). It ends the process
    (:func:`_before_exit`)."""
    try:
        _main()
    finally:
        _before_exit()


def _before_exit() -> None:
    """Make the interpreter's exit quick (about 0.1 s instead of 1 s after ``orchardnav
    run``, docs/speed.md): stop the idle local worker processes at once (loky's reusable
    executor; a graceful stop waits for each worker's own interpreter exit), and
    ``gc.freeze()``: the final collection at exit would traverse every object numba,
    matplotlib and the run made, which the process does not need collected. Every output
    is written and closed when a command returns; ``main`` ends the process."""
    import gc

    reusable = sys.modules.get("joblib.externals.loky.reusable_executor")
    pool = getattr(reusable, "_executor", None)  # None: no worker was started
    if pool is not None:
        with contextlib.suppress(Exception):  # stopped already
            pool.shutdown(wait=True, kill_workers=True)
    gc.freeze()


def _main() -> None:
    errors = usage_error_types()
    try:
        rv = app(standalone_mode=False)
    except errors as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":
            ctx = getattr(exc, "ctx", None)
            typer.echo(ctx.get_help() if ctx is not None else str(exc))
            sys.exit(0)
        if type(exc).__name__ in ("Abort",):
            typer.echo("error: aborted", err=True)
            sys.exit(130)
        fmt = getattr(exc, "format_message", None)
        msg = fmt() if callable(fmt) else str(exc)
        typer.echo(f"error: {' '.join(str(msg).split())}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        typer.echo("error: interrupted", err=True)
        sys.exit(130)
    except Exception as exc:  # raised outside a command (e.g. while registering them)
        sys.exit(report_failure(exc))
    sys.exit(rv if isinstance(rv, int) else 0)


__all__ = ["app", "main", "report_failure"]
