"""Command-line interface: thin, parses arguments, calls the library, prints.

Heavy imports (numpy, matplotlib, ...) happen inside the commands so that
``orchardnav --help`` is instant.
"""

from __future__ import annotations

import contextlib
import os
import sys
import traceback
from typing import Annotated, Any

import typer
import typer.core

from orchardnav.errors import DEBUG_ENV, UserError, bug_message, debug_enabled, one_line


class _Group(typer.core.TyperGroup):
    """The top-level group: an exception escaping any command goes to :func:`report_failure`."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except (*_usage_error_types(), *_control_flow_types(), KeyboardInterrupt):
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


def report_failure(exc: BaseException) -> int:
    """The one CLI failure path: print one line on stderr for ``exc``, return the exit code.

    * :class:`~orchardnav.errors.UserError` (bad input) and :class:`OSError` (a file that cannot
      be read or written): ``error: <msg>``, exit 2.
    * A broken stdout pipe (``orchardnav ... | head``): nothing, exit 1.
    * Anything else is a bug: ``error: internal error (a bug): <Type>: <msg> — please report
      it ...``, exit 1.

    With ``ORCHARDNAV_DEBUG=1`` or ``--debug`` the traceback is printed first.
    """
    if isinstance(exc, BrokenPipeError):  # stdout closed early (e.g. piped into head)
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    if debug_enabled():
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    if isinstance(exc, UserError):
        typer.echo(f"error: {one_line(exc)}", err=True)
        return 2
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        typer.echo(f"error: {where}{one_line(exc.strerror or exc)}", err=True)
        return 2
    typer.echo(bug_message(exc), err=True)
    return 1


def _register() -> None:
    from orchardnav import cli_sim

    cli_sim.register(app)
    __import__("orchardnav.cli_bench", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_calibrate", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_routes", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_node", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_sil", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_tune", fromlist=["register"]).register(app)
    try:
        from orchardnav import cli_field
    except ImportError:  # field tools not built yet
        return
    cli_field.register(app)


_register()


def _click_modules() -> list[object]:
    """The click the parser uses: typer's vendored copy (``typer._click``, typer >= 0.20)
    and/or a standalone ``click`` (older typer). Neither is required to be importable."""
    import importlib

    mods = []
    for name in ("typer._click", "click"):
        try:
            mods.append(importlib.import_module(name))
        except ImportError:
            pass
    return mods


def _usage_error_types() -> tuple[type[BaseException], ...]:
    """Exception base classes of the CLI parser's usage errors."""
    types: list[type[BaseException]] = (
        [typer.TyperException] if hasattr(typer, "TyperException") else []
    )
    types += [m.ClickException for m in _click_modules() if hasattr(m, "ClickException")]
    return tuple(types)


def _control_flow_types() -> tuple[type[BaseException], ...]:
    """Parser exceptions that end a command on purpose (``typer.Exit``, ``Abort``)."""
    types: list[type[BaseException]] = [typer.Exit]
    if hasattr(typer, "Abort"):
        types.append(typer.Abort)
    for m in _click_modules():
        exc = getattr(m, "exceptions", None)
        types += [getattr(exc, n) for n in ("Exit", "Abort") if hasattr(exc, n)]
    return tuple(types)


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
    errors = _usage_error_types()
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
