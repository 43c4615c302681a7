"""A fix in the node's map frame (node/fixes.py): datum from the first fix, range checks,
the lever arm with the fix's heading or the estimate's yaw."""

from __future__ import annotations

import math

import pytest

from orchardnav.node.fixes import FixFrame


def test_datum_from_the_first_valid_fix_only() -> None:
    f = FixFrame()
    assert f.place(95.0, 11.0, 200.0, 4, lambda: 0.0).reason == "gnss_out_of_range"
    assert f.datum is None
    assert f.place(math.nan, 11.0, 200.0, 4, lambda: 0.0).reason == "gnss_non_finite"
    p = f.place(46.0, 11.0, math.nan, 4, lambda: 0.0)
    assert p.new_datum and (p.x, p.y) == (0.0, 0.0) and f.datum == (46.0, 11.0, 0.0)
    q = f.place(46.0 + 1e-5, 11.0, 200.0, 4, lambda: 0.0)
    assert not q.new_datum and q.y == pytest.approx(1.1113, abs=1e-3)


def test_no_position_fix_gives_nan_and_asks_no_yaw() -> None:
    def never() -> float:
        raise AssertionError("yaw asked")

    p = FixFrame(lever=(1.0, 0.0)).place(46.0, 11.0, 0.0, 0, never)
    assert math.isnan(p.x) and p.reason == "" and not p.new_datum


def test_lever_arm_moves_the_antenna_to_the_reference_point() -> None:
    f = FixFrame(datum=(46.0, 11.0, 0.0), lever=(1.0, 0.5))
    p = f.place(46.0, 11.0, 0.0, 4, lambda: math.pi / 2)  # facing north
    assert (p.x, p.y) == pytest.approx((0.5, -1.0))
    n = f.place(46.0, 11.0, 0.0, 4, lambda: math.nan)
    assert n.reason == "lever_arm_no_heading" and (n.x, n.y) == pytest.approx((0.0, 0.0))
