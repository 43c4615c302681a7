"""Command-line interface: thin, parses arguments, calls the library, prints.

Heavy imports (numpy, matplotlib, ...) happen inside the commands so that
``orchardnav --help`` is instant.
"""

from __future__ import annotations

import sys

import typer

from orchardnav.errors import UserError

app = typer.Typer(
    name="orchardnav",
    help="GNSS-RTK guided trajectory tracking for tracked orchard vehicles.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def fail(msg: str) -> None:
    """Print a one-line error to stderr and exit with code 2."""
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code=2)


def _register() -> None:
    from orchardnav import cli_sim

    cli_sim.register(app)
    __import__("orchardnav.cli_bench", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_calibrate", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_routes", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_node", fromlist=["register"]).register(app)
    __import__("orchardnav.cli_tune", fromlist=["register"]).register(app)
    try:
        from orchardnav import cli_field
    except ImportError:  # field tools not built yet
        return
    cli_field.register(app)


_register()


def _usage_error_types() -> tuple[type[BaseException], ...]:
    """Exception base classes of the CLI parser (typer vendors click in newer releases)."""
    types: list[type[BaseException]] = (
        [typer.TyperException] if hasattr(typer, "TyperException") else []
    )
    try:
        import click

        types.append(click.ClickException)
    except ImportError:
        pass
    return tuple(types)


def main() -> None:
    """Console-script entry point: user and usage errors become one line and exit code 2."""
    errors = _usage_error_types()
    try:
        rv = app(standalone_mode=False)
    except UserError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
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
    sys.exit(rv if isinstance(rv, int) else 0)
