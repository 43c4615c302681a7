"""Shared fixtures: the real receiver logs in ``<checkout parent>/shared/data/gnss``, and
a path that runs over itself (``reverse_route``).

CI clones the repository next to a copy of ``shared/`` (``<dir>/p`` and ``<dir>/shared``),
so from ``tests/`` the folder is ``parents[2] / "shared" / "data" / "gnss"``. Tests that
use it are skipped only when that folder is absent; a missing file inside an existing
folder is a failure, not a skip.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

GNSS_DATA_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "gnss"


@pytest.fixture(scope="session")
def gnss_dir() -> Path:
    """The shared folder of real GNSS logs (skips the test if it does not exist)."""
    if not GNSS_DATA_DIR.is_dir():
        pytest.skip(f"shared GNSS data folder not found: {GNSS_DATA_DIR}")
    return GNSS_DATA_DIR


@pytest.fixture(scope="session")
def gnss_file(gnss_dir: Path) -> Callable[[str], Path]:
    """``gnss_file(name)`` -> path of a log in the shared folder; fails if it is missing."""

    def get(name: str) -> Path:
        path = gnss_dir / name
        assert path.is_file(), f"expected shared GNSS log is missing: {path}"
        return path

    return get


@pytest.fixture(scope="session")
def reverse_route():
    """A 20 m row driven forwards, then back in reverse (a cusp at its end): the samples
    of the two legs lie on each other, so nearest samples tie."""
    import numpy as np

    from orchardnav.paths.path import Path as RoutePath

    s = np.arange(0.0, 40.0 + 1e-9, 0.05)
    fwd = s <= 20.0
    x = np.where(fwd, s, 40.0 - s)
    h = np.where(fwd, 0.0, np.pi)
    seg = np.where(fwd, 0, 1)
    return RoutePath.from_samples(x, np.zeros_like(s), h, np.zeros_like(s), seg, ("row", "reverse"))
