"""numba for the kernel modules (``from orchardnav.kernels._numba import njit``), with one
change to numba's start-up.

When numba loads its first kernel it imports ``numba.np.arraymath``, which checks that a
BLAS exists for ``np.dot`` by importing ``scipy.linalg`` (with scipy's array-API layer,
which loads ``numpy.f2py`` and more): 0.15-0.25 s in every process that runs a kernel,
a quarter of numba's start-up (docs/speed.md). The kernels call no BLAS or LAPACK
(their small matrix products are written out, in the reference's order), and scipy is a
dependency, so that one check is answered "present" while the module is imported and
numba's own check is put back at once: a kernel that did call ``np.dot`` would run it
when compiled.
"""

from __future__ import annotations

import sys

import numba.np.linalg as _linalg


def _import_arraymath_without_blas_check() -> None:
    check = getattr(_linalg, "ensure_blas", None)
    if check is None or "numba.np.arraymath" in sys.modules:
        return  # another numba, or numba has started already
    _linalg.ensure_blas = lambda: None
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        _linalg.ensure_blas = check


_import_arraymath_without_blas_check()

from numba import njit  # noqa: E402

__all__ = ["njit"]
