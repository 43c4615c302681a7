"""What several commands share: the ``--jobs`` option and clearing an output directory of
an earlier run's outputs (``run``, ``benchmark``)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable
from pathlib import Path as FsPath

import typer

JOBS_HELP = "local worker processes: N >= 1, or -1 for all cores"


def check_jobs(value: int | None) -> int | None:
    """``--jobs`` callback: -1 (all cores) or at least 1; 0 and below -1 are refused
    (a usage error naming the option: one line, exit 2)."""
    if value is not None and value != -1 and value < 1:
        raise typer.BadParameter(f"{value}: give N >= 1 processes, or -1 for all cores")
    return value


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
