"""What the commands share: the one failure path (:func:`report_failure`), a progress bar
on stderr, clearing an output directory of an earlier run's outputs (``run``,
``benchmark``), writing a JSON result and printing a reader's notes.

Imports nothing heavy at module level (``orchardnav --help`` stays instant).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
import traceback
from collections.abc import Iterable
from pathlib import Path as FsPath
from typing import Any

import typer

from orchardnav.errors import UserError, bug_message, debug_enabled, one_line


# ------------------------------------------------------------------------------ failures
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


def usage_error_types() -> tuple[type[BaseException], ...]:
    """Exception base classes of the CLI parser's usage errors."""
    types: list[type[BaseException]] = (
        [typer.TyperException] if hasattr(typer, "TyperException") else []
    )
    types += [m.ClickException for m in _click_modules() if hasattr(m, "ClickException")]
    return tuple(types)


def control_flow_types() -> tuple[type[BaseException], ...]:
    """Parser exceptions that end a command on purpose (``typer.Exit``, ``Abort``)."""
    types: list[type[BaseException]] = [typer.Exit]
    if hasattr(typer, "Abort"):
        types.append(typer.Abort)
    for m in _click_modules():
        exc = getattr(m, "exceptions", None)
        types += [getattr(exc, n) for n in ("Exit", "Abort") if hasattr(exc, n)]
    return tuple(types)


# ------------------------------------------------------------------------------ progress
class Progress:
    """A rich progress bar on stderr that appears only once a run has taken over a second.
    Called with the finished fraction (0..1); :meth:`close` removes it."""

    def __init__(self, label: str, enabled: bool = True):
        self.label, self.enabled = label, enabled
        self.t0 = time.perf_counter()
        self.bar: Any = None
        self.task: Any = None

    def __call__(self, frac: float) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            if time.perf_counter() - self.t0 < 1.0:
                return
            from rich.console import Console
            from rich.progress import BarColumn, TextColumn, TimeRemainingColumn
            from rich.progress import Progress as RichProgress

            self.bar = RichProgress(
                TextColumn(self.label),
                BarColumn(),
                TextColumn("{task.percentage:>3.0f}%"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=1.0)
        self.bar.update(self.task, completed=frac)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


# ------------------------------------------------------------------------------ outputs
def earlier_outputs(
    out: FsPath, patterns: Iterable[str], keep: Iterable[FsPath] = ()
) -> list[FsPath]:
    """The files in ``out`` that match ``patterns`` (globs relative to ``out``, e.g.
    ``series/*_trial*.csv``): what a command writes, left there by an earlier run; the
    files in ``keep`` (this command's inputs) excepted."""
    if not out.is_dir():
        return []
    kept = {p.resolve() for p in keep}
    found = {p for pat in patterns for p in out.glob(pat) if p.is_file()}
    return sorted(p for p in found if p.resolve() not in kept)


def clear_earlier_outputs(
    out: FsPath, patterns: Iterable[str], keep: Iterable[FsPath] = ()
) -> list[FsPath]:
    """Remove from ``out`` the files an earlier run of the same command wrote there
    (:func:`earlier_outputs`) and the folders they leave empty, before a new run writes
    its own; say so on stderr in one line when there were any. Every other file stays.
    Returns the removed files."""
    old = earlier_outputs(out, patterns, keep)
    if not old:
        return []
    typer.echo(f"replacing the outputs of an earlier run in {out}", err=True)
    for p in old:
        p.unlink(missing_ok=True)
    for d in sorted({p.parent for p in old}, key=lambda d: len(d.parts), reverse=True):
        if d != out:
            with contextlib.suppress(OSError):  # not empty: a file of the user's is there
                d.rmdir()
    return old


def require_directory(out: FsPath) -> None:
    """Refuse an ``--out`` that exists and is not a directory (one UserError line)."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a directory")


def write_json(res: dict[str, Any], f: FsPath) -> None:
    """``res`` as indented JSON (no NaN) into ``f``, with a final newline."""
    f.write_text(json.dumps(res, indent=2, allow_nan=False) + "\n")


def use_methods_file(path: FsPath | None) -> None:
    """``--methods-file``: put its ``[methods.NAME]`` tables over the defaults (None: none)."""
    if path is not None:
        from orchardnav.navigation.methods import use_methods_file as use

        use(str(path))


def print_notes(res: dict[str, Any]) -> None:
    """The reader's notes of a result (``res["notes"]``), one ``note:`` line each."""
    notes = res.get("notes") or []
    if notes:
        from orchardnav.report.console import console

        con = console()
        for note in notes:  # wrapped to the terminal, no markup in file or column names
            con.print(f"note: {note}", markup=False, highlight=False)


__all__ = [
    "Progress",
    "clear_earlier_outputs",
    "control_flow_types",
    "earlier_outputs",
    "print_notes",
    "report_failure",
    "require_directory",
    "usage_error_types",
    "use_methods_file",
    "write_json",
]
