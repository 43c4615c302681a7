"""Text and CSV basics for every reader: read a file, sniff the delimiter, NaN tokens, numbers.

One place for what :mod:`~orchardnav.io.csvlog`, :mod:`~orchardnav.io.route_io`, the
wheel-speed readers (:mod:`~orchardnav.io.wheel_csv`) and the scenario waypoints share:

* :func:`read_bytes` / :func:`read_text`: a file's content, or one-line
  :class:`~orchardnav.errors.UserError` naming it (missing, a directory, unreadable, over a
  size limit, not UTF-8); a UTF-8 byte-order mark is dropped.
* :func:`data_lines`: the non-blank lines that are not ``#`` comments, with 1-based numbers.
* :func:`sniff_delimiter`: ``,`` ``;`` or tab, whichever the header holds most of.
* :data:`NAN_TOKENS` and :func:`parse_float`: empty, ``nan``, ``na``, ``n/a``, ``none``,
  ``null`` and ``-`` (any case) are an unknown value (NaN); anything else must be a number.
* :class:`CsvTable`: a header and rows read lazily, with cell-count and size checks.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from orchardnav import limits
from orchardnav.errors import UserError

#: Cell values (after strip, lower-case) that mean "unknown" (NaN) in every CSV reader.
NAN_TOKENS = frozenset({"", "nan", "na", "n/a", "none", "null", "-"})
#: Delimiters a header may use; :func:`sniff_delimiter` picks one.
DELIMITERS = (",", ";", "\t")


def read_bytes(path: str | os.PathLike[str], what: str, limit: limits.Limit | None = None) -> bytes:
    """The bytes of ``path`` (a ``what``, e.g. ``"route CSV"``) or a one-line UserError."""
    path = Path(path)
    if limit is not None and path.is_file():
        limits.check_file(path, limit)
    try:
        return path.read_bytes()
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a {what}") from None
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None


def read_text(
    path: str | os.PathLike[str],
    what: str,
    limit: limits.Limit | None = None,
    *,
    strict: bool = True,
    allow_empty: bool = True,
) -> str:
    """The text of ``path`` decoded as UTF-8 (BOM dropped).

    ``strict``: a file that is not UTF-8 is a UserError (``not a text file``); otherwise
    undecodable bytes become U+FFFD and the reader's own checks reject the lines.
    ``allow_empty=False``: a file of only white space is a UserError (``empty file``).
    """
    data = read_bytes(path, what, limit)
    if not allow_empty and not data.strip():
        raise UserError(f"{path}: empty file")
    try:
        return data.decode("utf-8-sig", errors="strict" if strict else "replace")
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file (not UTF-8); expected a {what}") from None


def data_lines(text: str) -> Iterator[tuple[int, str]]:
    """(line number, line) of the non-blank lines that are not ``#`` comments, lazily."""
    for i, ln in enumerate(io.StringIO(text, newline=None), start=1):
        ln = ln.rstrip("\n")
        if ln.strip() and not ln.lstrip().startswith("#"):
            yield i, ln


def sniff_delimiter(header: str, default: str | None = ",") -> str | None:
    """The delimiter of a header line: the most frequent of ``,`` ``;`` tab (ties: that
    order); ``default`` when the line holds none of them."""
    delim = max(DELIMITERS, key=header.count)
    return delim if header.count(delim) else default


def split_header(line: str, delimiter: str) -> list[str]:
    """The stripped column names of a header line."""
    return [h.strip() for h in next(csv.reader([line], delimiter=delimiter))]


def is_nan_token(cell: str) -> bool:
    """True when ``cell`` is one of :data:`NAN_TOKENS` (an unknown value)."""
    return cell.strip().lower() in NAN_TOKENS


def parse_float(cell: str) -> float:
    """``cell`` as a float; NaN for a :data:`NAN_TOKENS` cell; ValueError otherwise."""
    s = cell.strip()
    return math.nan if s.lower() in NAN_TOKENS else float(s)


def number(cell: str, path: str | os.PathLike[str], line: int, col: str) -> float:
    """:func:`parse_float` of a cell, or a UserError naming the file, line and column."""
    try:
        return parse_float(cell)
    except ValueError:
        raise UserError(
            f"{path}: line {line}: column {col!r} is not a number: {cell.strip()!r}"
        ) from None


class CsvTable:
    """A delimited text table read lazily: the header now, the rows on each pass.

    The header's column count is checked against :data:`orchardnav.limits.CSV_COLUMNS`
    and the number of data rows against ``max_rows`` (if given) before any cell is parsed, so a
    hostile file is refused in one cheap scan; the rows are then parsed in one streaming
    pass per call of :meth:`rows` (memory: the text plus the columns asked for).
    ``no_delimiter`` is the error text for a header without a delimiter (``None``: a
    one-column table with ``,``).
    """

    def __init__(
        self,
        text: str,
        path: str | os.PathLike[str],
        max_rows: limits.Limit | None,
        what: str,
        no_delimiter: str | None = None,
    ) -> None:
        first = next(data_lines(text), None)
        if first is None:
            raise UserError(f"{path}: empty file (only comments)")
        head = first[1]
        delim = sniff_delimiter(head, default=None if no_delimiter else ",")
        if delim is None:
            raise UserError(f"{path}: {no_delimiter} (first line: {head[:40]!r})")
        limits.check(head.count(delim) + 1, limits.CSV_COLUMNS, "header", str(path))
        self.text, self.path, self.delim = text, path, delim
        self.header = split_header(head, delim)
        self.n = sum(1 for _ in data_lines(text)) - 1
        if max_rows is not None:
            limits.check(self.n, max_rows, what, str(path))

    def rows(self) -> Iterator[tuple[int, list[str]]]:
        """(line number, cells) of every data row, parsed as the pass goes."""
        line = [0]

        def feed() -> Iterator[str]:
            for i, ln in data_lines(self.text):
                line[0] = i
                yield ln

        reader = csv.reader(feed(), delimiter=self.delim)
        next(reader, None)  # the header
        for r in reader:
            yield line[0], r

    def index(self, *names: str) -> int | None:
        """Index of the first of ``names`` that is a column (case-insensitive), else None."""
        low = [h.lower() for h in self.header]
        for n in names:
            if n.lower() in low:
                return low.index(n.lower())
        return None

    def columns(
        self, wanted: dict[str, int], strings: dict[str, int] | None = None
    ) -> tuple[dict[str, NDArray[np.float64]], dict[str, list[str]], NDArray[np.intp]]:
        """Numeric columns ``wanted`` (name -> index), string columns ``strings`` and the
        line number of every row, in one pass. One-line UserError for a row whose cell
        count differs from the header's or a non-numeric cell."""
        ncol = len(self.header)
        num = {k: np.empty(self.n) for k in wanted}
        txt: dict[str, list[str]] = {k: [] for k in (strings or {})}
        lines = np.empty(self.n, dtype=np.intp)
        for k, (ln, r) in enumerate(self.rows()):
            if len(r) != ncol:
                raise UserError(f"{self.path}: line {ln}: {len(r)} cells, the header has {ncol}")
            lines[k] = ln
            for name, i in wanted.items():
                num[name][k] = number(r[i], self.path, ln, name)
            for name, i in (strings or {}).items():
                txt[name].append(r[i].strip())
        return num, txt, lines


__all__ = [
    "DELIMITERS",
    "NAN_TOKENS",
    "CsvTable",
    "data_lines",
    "is_nan_token",
    "number",
    "parse_float",
    "read_bytes",
    "read_text",
    "sniff_delimiter",
    "split_header",
]
