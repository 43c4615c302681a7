"""Command-line interface: thin, parses arguments, calls the library, prints.

Heavy imports (numpy, matplotlib, ...) happen inside the commands so that
``orchardnav --help`` is instant.
"""

from __future__ import annotations

import sys
from typing import Annotated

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
    try:
        from orchardnav import cli_field
    except ImportError:  # field tools not built yet
        return
    cli_field.register(app)


_register()


def main() -> None:
    """Console-script entry point: user errors become one line and exit code 2."""
    try:
        app()
    except UserError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)


__all__ = ["Annotated", "app", "fail", "main"]
