"""Array types used across orchardnav (one place instead of an alias in every module).

Shapes and units are documented where the arrays are used; ``N`` is the batch of
vehicles, ``r`` the number of motion models.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

Array: TypeAlias = NDArray[np.float64]
"""A float64 array (positions [m], angles [rad], speeds [rad/s], ...)."""

BoolArray: TypeAlias = NDArray[np.bool_]
"""A boolean mask, usually (N,)."""

IntArray: TypeAlias = NDArray[np.int64]
"""An int64 array (fix-type codes, counters, ids)."""

IndexArray: TypeAlias = NDArray[np.intp]
"""Row indices into a batch (``np.flatnonzero`` of a mask)."""

__all__ = ["Array", "BoolArray", "IndexArray", "IntArray"]
