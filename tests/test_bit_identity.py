"""The numpy reference and the numba kernels give the same bits, event by event and over a
closed loop of every method (issue 16: "the speed work itself moves no result").

tests/test_kernels.py compares them to 1e-9 in this process. Equal to 1e-9 is not enough
for the closed loop: a last-bit difference in a covariance grows, through the IMM's mode
probabilities and the chi-square gate, into a different gating decision within minutes,
and a 480 m route's summary then differs in the third digit. So the reference does its
small matrix products, sums and inverses in the kernels' order (``estimation.ordered``),
and these tests demand ``==``, the sign of zero included.

They run tests/bit_identity.py in a subprocess with numpy's AVX-512 code paths off
(``NPY_DISABLE_CPU_FEATURES``): with them numpy's float64 exp, log, sin and cos are its
own SIMD versions, which round differently from libm's (the kernels call libm). Without
AVX-512 (this development machine) nothing is turned off.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cpu_features import libm_env

pytest.importorskip("numba", reason="the [fast] extra (numba) is not installed")

SCRIPT = Path(__file__).with_name("bit_identity.py")


def _run(*args: str) -> dict:
    env = libm_env()
    out = subprocess.run(
        [sys.executable, str(SCRIPT), *args],
        capture_output=True, text=True, env=env, timeout=600, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.splitlines()[-1])


@pytest.mark.parametrize("method", ["proposed", "baseline", "paper"])
def test_pipeline_events_are_bit_identical(method):
    report = _run("events", method, "400")
    assert report["compared"] > 3000
    assert report["differences"] == []


def _method_halves() -> list[str]:
    from orchardnav.navigation.methods import METHODS

    names = list(METHODS)
    return [",".join(names[: len(names) // 2]), ",".join(names[len(names) // 2 :])]


@pytest.mark.slow
@pytest.mark.parametrize("methods", _method_halves())
def test_closed_loop_of_every_method_is_bit_identical(methods):
    report = _run("loop", "vineyard", "20", methods)
    assert report["compared"] > 40 * len(methods.split(","))
    assert report["differences"] == []
