"""Compiled kernels of the navigation step (optional, numba) and their selection.

The numpy code in ``estimation``, ``paths``, ``control``, ``world``, ``sensors``,
``safety``, ``navigation`` and ``sim.loop`` (the scoring and recording of a period) is
the readable reference; the kernels here compute the
same quantities with plain loops compiled by numba (``cache=True``: compiled once per
machine, in ``__pycache__``). They give the same bits as the
reference, whose small matrix products, sums and inverses run in the kernels' order
(``estimation.ordered``): tests/test_bit_identity.py compares every method's closed loop
and the pipeline's events with ``==``. That holds where numpy's float64 exp/log/sin/cos
are libm's, as the kernels' are (x86-64 without AVX-512; with it numpy's own SIMD versions
round differently in the last bit, and the closed loop amplifies such a bit within
minutes); everywhere they agree to ~1e-15 per step (tests/test_kernels.py pins 1e-9).

Selection: ``ORCHARDNAV_KERNELS=numba`` (the default when numba is installed, the
``fast`` extra) or ``ORCHARDNAV_KERNELS=numpy`` (the reference; used when numba is
absent), read once when a pipeline and the world are built
(``kernels.backends.select``: the backend object they are built with). Nothing here
imports numba until a kernel is asked for, so ``orchardnav
--help`` stays instant.
"""

from __future__ import annotations

import functools
import importlib
import os

ENV = "ORCHARDNAV_KERNELS"
CHOICES = ("numpy", "numba")


@functools.cache
def _numba_available() -> bool:
    """True when numba imports (an absent or broken install selects the numpy path)."""
    try:
        importlib.import_module("numba")
    except ImportError:
        return False
    return True


def backend() -> str:
    """The kernel implementation in use: ``"numba"`` or ``"numpy"`` (read from the
    environment at each call, so a test can switch it)."""
    return _backend(os.environ.get(ENV, ""))


@functools.lru_cache(maxsize=8)
def _backend(value: str) -> str:
    """:func:`backend` for one value of the environment variable (cached: it is asked
    several times per control step)."""
    want = value.strip().lower()
    if want == "numpy":
        return "numpy"
    if want not in ("", "numba"):
        from orchardnav.errors import UserError

        raise UserError(f"{ENV}={want!r}: expected one of {', '.join(CHOICES)}")
    if _numba_available():
        return "numba"
    if want == "numba":
        from orchardnav.errors import UserError

        raise UserError(f"{ENV}=numba but numba is not installed (pip install orchardnav[fast])")
    return "numpy"


def use_numba() -> bool:
    """True when the compiled kernels are selected."""
    return backend() == "numba"


__all__ = ["CHOICES", "ENV", "backend", "use_numba"]
