"""TOML values as text, for the files orchardnav writes (scenarios, vehicle files).

``tomllib`` reads TOML but cannot write it; these files are small and flat, and a writer
that keeps comments next to the values is worth more than a dependency.
"""

from __future__ import annotations

import math
import textwrap
from typing import Any

#: the width [columns] of the commented files orchardnav writes and of every command's
#: printed output (``report.console`` uses it)
WIDTH = 80


def toml_value(v: Any) -> str:
    """One TOML value: bool, int, float (nan, inf), str, or a list/tuple of those."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        esc = v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{esc}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def commented(line: str, doc: str, width: int = WIDTH) -> list[str]:
    """``line # doc`` when it fits ``width`` columns, else ``doc`` wrapped as comment
    lines above ``line``."""
    if not doc or len(f"{line} # {doc}") <= width:
        return [f"{line} # {doc}" if doc else line]
    wrapped = textwrap.wrap(doc, width - 2, break_long_words=False, break_on_hyphens=False)
    return [f"# {w}" for w in wrapped] + [line]


__all__ = ["WIDTH", "commented", "toml_value"]
