"""Run the orchardnav CLI as after ``pip install orchardnav`` without any extra.

The optional extras' top-level modules (``BLOCKED``) are made unimportable by a meta-path
finder, so an ``import cyclonedds`` raises ModuleNotFoundError exactly as in a venv where
the package is not installed (even though the test venv has every extra, ``.[dev]``):

    python tests/no_extras.py run --methods mpc --trials 1

tests/test_no_extras.py runs every command this way. ``ORCHARDNAV_BLOCK`` (comma-separated)
blocks more modules, e.g. a core one, to check the message of a broken install.
"""

from __future__ import annotations

import importlib.abc
import os
import sys

#: Top-level modules of the extras: cluster (dask, distributed), ros2 (cyclonedds), can
#: (can, cantools), serial (serial), crs (pyproj), and optional accelerators/tuners that
#: orchardnav must never need (optuna, numba).
BLOCKED = frozenset(
    {
        "cyclonedds",
        "dask",
        "distributed",
        "can",
        "cantools",
        "serial",
        "pyproj",
        "optuna",
        "numba",
    }
) | {m for m in os.environ.get("ORCHARDNAV_BLOCK", "").split(",") if m}


class _Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):  # type: ignore[no-untyped-def]
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _Blocker())
for _m in [m for m in sys.modules if m.partition(".")[0] in BLOCKED]:
    del sys.modules[_m]

if __name__ == "__main__":
    sys.argv = ["orchardnav", *sys.argv[1:]]
    from orchardnav.cli import main

    main()
