"""numpy with libm's float64 exp/log/sin/cos: its AVX-512 code paths turned off.

On a CPU with AVX-512 numpy's float64 exp, log, sin and cos are its own SIMD versions,
which round differently from libm's in the last bit; the compiled kernels call libm. A
test that compares their bits runs the numpy side in a subprocess with the environment of
:func:`libm_env` (``NPY_DISABLE_CPU_FEATURES``). Without AVX-512 nothing is turned off.
"""

from __future__ import annotations

import os


def no_avx512() -> str:
    """numpy's dispatch targets that use AVX-512 (names of numpy >= 2.3 and older ones)."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_dispatch__

    return " ".join(f for f in __cpu_dispatch__ if "AVX512" in f or f == "X86_V4")


def libm_env() -> dict[str, str]:
    """This process's environment with numpy's AVX-512 paths off and the default kernels."""
    env = dict(os.environ)
    env.pop("ORCHARDNAV_KERNELS", None)
    env["NPY_DISABLE_CPU_FEATURES"] = no_avx512()
    return env
