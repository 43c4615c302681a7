"""numba's ``njit`` for the kernel modules, and how this process's compiled code counts
references.

Every compiled call that receives an array increments and decrements the reference count
of the array's memory block (numba's NRT), with an atomic instruction (``lock``): safe
when compiled code runs in several threads at once. orchardnav's kernels hold the GIL
while they run (none is ``nogil`` or ``parallel``), so in a process whose compiled code
all holds the GIL no two of them touch a count at the same time, and a plain increment
gives the same counts. In ``perf`` the atomic increments and decrements of the kernels'
per-vehicle helpers took a third of a Monte Carlo's samples; plain ones made it 10-20 %
faster, with the same bits (docs/speed.md, twelfth session).

``ORCHARDNAV_NRT_REFCOUNT=plain`` selects plain counts for this process and the processes
it starts (they inherit the environment): the ``orchardnav`` command sets it for itself,
its workers and its local Dask cluster, where orchardnav runs only its own compiled code.
A program that imports orchardnav as a library keeps numba's atomic counts unless it sets
the variable (it must not, if it runs ``nogil`` or ``parallel`` numba code of its own). The
switch is numba's own (``numba.core.runtime.nrtdynmod._disable_atomicity``, read once
when numba's runtime starts); it is applied here, before this module's ``njit`` compiles
or loads anything, and only where it can take effect (numba's runtime not yet started,
an interpreter with a GIL). ``refcount_mode()`` says which counts this process uses.
"""

from __future__ import annotations

import os
import sys

from numba import njit

from orchardnav.kernels import REFCOUNT_ENV as ENV

CHOICES = ("atomic", "plain")


def _has_gil() -> bool:
    is_enabled = getattr(sys, "_is_gil_enabled", None)  # Python 3.13+: free-threaded builds
    return True if is_enabled is None else bool(is_enabled())


def _apply() -> None:
    if os.environ.get(ENV, "atomic").strip().lower() != "plain" or not _has_gil():
        return
    from numba.core.runtime import nrt, nrtdynmod

    if hasattr(nrtdynmod, "_disable_atomicity") and not getattr(nrt.rtsys, "_init", True):
        nrtdynmod._disable_atomicity = 1


def refcount_mode() -> str:
    """``"plain"`` or ``"atomic"``: the reference counts of this process's compiled code
    (decided when numba's runtime starts; before that, what it will use)."""
    from numba.core.runtime import nrtdynmod

    return "plain" if getattr(nrtdynmod, "_disable_atomicity", 0) else "atomic"


_apply()

__all__ = ["CHOICES", "ENV", "njit", "refcount_mode"]
