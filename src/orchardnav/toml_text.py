"""TOML values as text, for the files orchardnav writes (scenarios, vehicle files).

``tomllib`` reads TOML but cannot write it; these files are small and flat, and a writer
that keeps comments next to the values is worth more than a dependency.
"""

from __future__ import annotations

import math
from typing import Any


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


__all__ = ["toml_value"]
