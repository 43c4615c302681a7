"""Shared fixtures: the real receiver logs in ``tests/data/gnss`` (their sources and
licences: ``tests/data/README.md``), and a path that runs over itself (``reverse_route``).

The logs are part of the repository, so a test that uses one never skips: a missing
file is a failure.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

GNSS_DATA_DIR = Path(__file__).resolve().parent / "data" / "gnss"


@pytest.fixture(scope="session")
def gnss_dir() -> Path:
    """The folder of real GNSS logs in the repository."""
    assert GNSS_DATA_DIR.is_dir(), f"test data folder is missing: {GNSS_DATA_DIR}"
    return GNSS_DATA_DIR


@pytest.fixture(scope="session")
def gnss_file(gnss_dir: Path) -> Callable[[str], Path]:
    """``gnss_file(name)`` -> path of a real log in ``tests/data/gnss``; fails if missing."""

    def get(name: str) -> Path:
        path = gnss_dir / name
        assert path.is_file(), f"expected test GNSS log is missing: {path}"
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
