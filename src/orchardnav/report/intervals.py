"""How every table prints a confidence interval: the terminal tables, ``report.md``,
``report.html``, ``benchmark.md``/``.html`` and ``campaign/bench_table.py``.

- Fewer than two trials give no interval (a Student-t interval needs an sd): the cell says
  ``n = 1: no interval``, never ``21.7 (21.7–21.7)``. The JSON keeps the degenerate
  ``[m, m]`` of :func:`orchardnav.metrics.mean_ci`.
- An RMSE reduction [%] cannot exceed 100 % (an RMSE is not negative), but the t-interval
  of a paired difference can. Its upper end is cut at 100 and marked ``†``; the table's
  note (:data:`CLIP_NOTE`) says why. The cut interval is the t-interval intersected with
  the possible values, so it covers the true reduction as often as the t-interval.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

#: an RMSE reduction [%] is at most this
REDUCTION_MAX_PCT = 100.0
#: marks an upper end cut at :data:`REDUCTION_MAX_PCT`
CLIP_MARK = "†"
CLIP_NOTE = (
    f"{CLIP_MARK} the 95 % t-interval reaches above 100 %; a reduction cannot exceed 100 % "
    "(an RMSE is not negative), so its upper end is printed as 100."
)


def no_interval(n: int | None) -> str | None:
    """``"n = 1: no interval"`` for fewer than two trials, else None (``n`` None: unknown)."""
    if n is not None and n < 2:
        return f"n = {n}: no interval"
    return None


def interval(
    ci: Sequence[Any] | None,
    n: int | None,
    fmt: Callable[[float], str],
    sep: str = "–",
    upper: float | None = None,
) -> str:
    """A confidence interval ``ci`` = (low, high) of ``n`` trials as text: bounds formatted
    by ``fmt`` and joined by ``sep``; "–" for no ``ci``; bounds above ``upper`` printed as
    ``upper`` and marked with :data:`CLIP_MARK`."""
    none = no_interval(n)
    if none is not None:
        return none
    if not ci:
        return "–"
    lo, hi = float(ci[0]), float(ci[1])
    if upper is not None and hi > upper:
        return f"{fmt(min(lo, upper))}{sep}{fmt(upper)}{CLIP_MARK}"
    return f"{fmt(lo)}{sep}{fmt(hi)}"


def reduction_interval(
    ci: Sequence[Any] | None, n: int | None, fmt: Callable[[float], str], sep: str = "–"
) -> str:
    """:func:`interval` of an RMSE reduction [%], cut at :data:`REDUCTION_MAX_PCT`."""
    return interval(ci, n, fmt, sep, upper=REDUCTION_MAX_PCT)


def ci_phrase(
    ci: Sequence[Any] | None,
    n: int | None,
    fmt: Callable[[float], str],
    upper: float | None = None,
) -> str:
    """``"95 % CI <low> to <high>"`` (:func:`interval`) in a sentence, or
    ``"n = 1: no interval"``."""
    return no_interval(n) or f"95 % CI {interval(ci, n, fmt, ' to ', upper)}"


def clip_notes(cells: Sequence[Any]) -> list[str]:
    """``[CLIP_NOTE]`` when one of ``cells`` (texts, or rows of texts) carries the mark."""
    flat = (c for x in cells for c in (x if isinstance(x, list | tuple) else [x]))
    return [CLIP_NOTE] if any(CLIP_MARK in str(c) for c in flat) else []


__all__ = [
    "CLIP_MARK",
    "CLIP_NOTE",
    "REDUCTION_MAX_PCT",
    "ci_phrase",
    "clip_notes",
    "interval",
    "no_interval",
    "reduction_interval",
]
