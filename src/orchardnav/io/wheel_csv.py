"""Wheel-speed and track-command CSV readers (``replay --encoders``, ``calibrate``).

* encoder CSV: columns ``t, omega_left, omega_right`` [s, rad/s] (names case-insensitive),
  read into :class:`~orchardnav.io.record.EncoderLog` (``time_base="as_given"``);
* command CSV: ``t`` and ``left``/``right`` (or ``cmd_left``/``cmd_right``,
  ``omega_left``/``omega_right``) [s, rad/s], sorted by time.

``#`` lines are comments; the delimiter (``,`` ``;`` tab) is sniffed from the header
(:mod:`orchardnav.io.text`). Every cell must be a finite number: a missing column, a short
row, an empty, NaN or non-numeric cell or an empty file is a one-line
:class:`~orchardnav.errors.UserError` naming the file (and line).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from orchardnav import limits
from orchardnav._types import Array
from orchardnav.errors import UserError
from orchardnav.io.record import EncoderLog
from orchardnav.io.text import CsvTable, data_lines, read_text


def _table(path: Path, what: str, expected: str) -> CsvTable:
    text = read_text(path, what, limits.LOG_FILE)
    if next(data_lines(text), None) is None:
        raise UserError(f"{path}: empty {what} (expected columns {expected})")
    return CsvTable(text, path, None, what)


def _read(
    path: Path, what: str, expected: str, spec: dict[str, tuple[str, ...]]
) -> tuple[dict[str, Array], NDArray[np.intp]]:
    """The columns of ``spec`` (key -> accepted names, case-insensitive), all finite."""
    table = _table(path, what, expected)
    idx: dict[str, int] = {}
    for key, names in spec.items():
        i = table.index(*names)
        if i is None:
            raise UserError(
                f"{path}: no column {names[0]!r} (expected {expected}; "
                f"columns: {', '.join(h.lower() for h in table.header)})"
            )
        idx[key] = i
    cols, _, lines = table.columns(idx)
    if not lines.size:
        raise UserError(f"{path}: {what} has a header but no samples")
    _finite(cols, lines, path)
    return cols, lines


def _finite(cols: dict[str, Array], lines: NDArray[np.intp], path: Path) -> None:
    for name, v in cols.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise UserError(f"{path}: line {int(lines[bad[0]])}: {name!r} is empty or not finite")


def read_encoder_csv(path: str | os.PathLike[str]) -> EncoderLog:
    """Sprocket speeds from a CSV with columns ``t, omega_left, omega_right`` [s, rad/s]."""
    path = Path(path)
    names = ("t", "omega_left", "omega_right")
    cols, _ = _read(path, "encoder CSV", ",".join(names), {n: (n,) for n in names})
    return EncoderLog(
        t=cols["t"],
        omega_left=cols["omega_left"],
        omega_right=cols["omega_right"],
        source=str(path),
        time_base="as_given",
    )


def read_command_csv(path: str | os.PathLike[str]) -> tuple[Array, Array, Array]:
    """Sprocket commands (t, left, right) [s, rad/s], sorted by time (stable)."""
    spec = {
        "t": ("t",),
        "left": ("left", "cmd_left", "omega_left"),
        "right": ("right", "cmd_right", "omega_right"),
    }
    cols, _ = _read(Path(path), "command CSV", "t,left,right", spec)
    order = np.argsort(cols["t"], kind="stable")
    return cols["t"][order], cols["left"][order], cols["right"][order]


__all__ = ["read_command_csv", "read_encoder_csv"]
