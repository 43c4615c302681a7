"""orchardnav.quantiles gives scipy.stats' numbers (bit for bit) without importing it."""

import os
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from orchardnav.estimation.gating import chi2_threshold
from orchardnav.metrics import mean_ci
from orchardnav.quantiles import chi2_ppf, t_ppf

PROBS = np.array([1e-9, 0.0005, 0.025, 0.05, 0.1, 0.5, 0.9, 0.95, 0.975, 0.99, 0.9973, 0.999999])


@pytest.mark.parametrize("dof", [1, 2, 3, 5, 6, 12, 60, 600, 2.5])
def test_chi2_ppf_equals_scipy_stats(dof):
    assert np.array_equal(chi2_ppf(PROBS, dof), stats.chi2.ppf(PROBS, dof))
    assert chi2_threshold(0.99, 2) == float(stats.chi2.ppf(0.99, 2))


@pytest.mark.parametrize("df", [1, 2, 3, 4, 5, 9, 29, 199, 999, 7.5])
def test_t_ppf_equals_scipy_stats(df):
    assert np.array_equal(t_ppf(PROBS, df), stats.t.ppf(PROBS, df))


def test_chi2_ppf_edges_and_closed_form():
    # chi2 with 2 dof is exponential with mean 2: ppf(p) = -2 ln(1 - p)
    assert chi2_ppf(0.95, 2) == pytest.approx(-2 * np.log(0.05), rel=1e-14)
    assert chi2_ppf(0.0, 3) == 0.0
    assert chi2_ppf(1.0, 3) == np.inf
    assert np.isnan(chi2_ppf(1.5, 3))


def test_mean_ci_uses_the_t_quantile():
    v = np.array([1.0, 2.0, 4.0, 7.0])
    r = mean_ci(v)
    half = stats.t.ppf(0.975, 3) * v.std(ddof=1) / np.sqrt(4)
    assert r["ci"] == [v.mean() - half, v.mean() + half]


def test_a_run_and_its_report_do_not_import_scipy_stats():
    """Nor scipy.interpolate (waypoint paths only): 0.4-0.9 s each to import. A fresh
    interpreter with the numpy reference (no kernels to compile here), the report's
    paired tests included (evaluation.paired_tests); that the compiled search builds no
    KD tree is tests/test_kernels.py's."""
    code = (
        "import sys\n"
        "from orchardnav.sim.scenario import load_scenario\n"
        "from orchardnav.sim.loop import run_closed_loop\n"
        "from orchardnav.sim.methods import get_methods\n"
        "from orchardnav.evaluation.summary import build_summary\n"
        "import dataclasses\n"
        "sc = load_scenario('vineyard')\n"
        "sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=1.0))\n"
        "res = run_closed_loop(sc, get_methods(['proposed', 'baseline'], sc.methods), [0, 1])\n"
        "summary = build_summary(res, 0)\n"
        "import tempfile\n"
        "from orchardnav.report.html import write_report\n"
        "write_report(res, summary, tempfile.mkdtemp())\n"
        "print(sorted(m for m in sys.modules if m.startswith(('scipy.stats', "
        "'scipy.interpolate'))))\n"
    )
    env = {**os.environ, "ORCHARDNAV_KERNELS": "numpy"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.strip() == "[]"
