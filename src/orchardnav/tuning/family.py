"""The tuning family: short randomized scenarios, never the named evaluation scenarios.

Each member is one row, one headland turn and the next row (``n_rows = 2``, rows of
``ROW_LENGTH`` m), with the world drawn from the ranges of docs/world-parameters.md:

- speed U(0.5, 2.0) m/s (the paper's 1.0 m/s to the 2.0 m/s stress scenario),
- side slope U(0, 10) deg (the side-slope stress scenario has 10 deg), downhill direction
  U(-180, 180) deg,
- ground soil class uniform over firm / loose / wet, one patch of U(5, 15) m across both
  rows with a class uniform over the same three (``very-soft`` is left out: its range
  is extrapolated and every method spins and fails on it, a stress case, not a tuning
  one: the first draws with it failed every trial of every method),
- canopy density in the rows U(0, 0.5) (vineyard 0.25; dense-canopy's 0.7 stays a
  stress case), 0.02 outside,
- first turn left or right.

Member k of a family is drawn from ``numpy.random.default_rng((FAMILY_TAG, first_seed,
k))``: a family is fixed by its first tuning seed and its size, so every Optuna trial is
scored on the same worlds (common random numbers) and a resumed study on the same ones.
"""

from __future__ import annotations

from typing import Any

import numpy as np

FAMILY_TAG = 12_012  # separates the family draws from every other use of the seeds
ROW_LENGTH = 15.0  # [m]: sized by measurement (docs/tuning.md)
SPEED = (0.5, 2.0)  # [m/s]
SLOPE_DEG = (0.0, 10.0)
GROUND = ("firm", "loose", "wet")
PATCH = ("firm", "loose", "wet")
PATCH_LENGTH = (5.0, 15.0)  # [m]
CANOPY = (0.0, 0.5)
SPACING, R_MIN, HEADLAND, LEAD = 3.75, 2.5, 3.0, 2.0


def member_dict(first_seed: int, k: int) -> dict[str, Any]:
    """The scenario mapping of family member ``k`` (see the module docstring)."""
    rng = np.random.default_rng((FAMILY_TAG, int(first_seed), int(k)))
    speed = float(rng.uniform(*SPEED))
    slope = float(rng.uniform(*SLOPE_DEG))
    downhill = float(rng.uniform(-180.0, 180.0))
    ground = str(rng.choice(GROUND))
    patch_soil = str(rng.choice(PATCH))
    plen = float(rng.uniform(*PATCH_LENGTH))
    px = float(rng.uniform(0.0, ROW_LENGTH - plen))
    density = float(rng.uniform(*CANOPY))
    turn = str(rng.choice(("left", "right")))
    sgn = 1.0 if turn == "left" else -1.0
    y_rows = sorted((-sgn * SPACING / 2, sgn * 1.5 * SPACING))
    length = 2 * ROW_LENGTH + np.pi * SPACING + 2 * (HEADLAND + LEAD)
    return dict(
        name=f"family-{first_seed}-{k}",
        description=(
            f"tuning family member {k}: {speed:.2f} m/s, slope {slope:.1f} deg towards "
            f"{downhill:.0f} deg, {ground} ground, {patch_soil} patch, canopy {density:.2f}"
        ),
        speed=speed,
        route=dict(
            kind="rows",
            n_rows=2,
            row_length=ROW_LENGTH,
            spacing=SPACING,
            r_min=R_MIN,
            headland=HEADLAND,
            lead_in=LEAD,
            lead_out=LEAD,
            first_turn=turn,
        ),
        limits=dict(max_yaw_rate=0.8, max_yaw_accel=2.0, max_steer=1.2),
        terrain=dict(
            ground=ground,
            side_slope_deg=slope,
            downhill_yaw_deg=downhill,
            patches=[dict(x=[px, px + plen], y=list(y_rows), soil=patch_soil)],
        ),
        canopy=dict(
            open_density=0.02,
            zones=[dict(x=[0.0, ROW_LENGTH], y=list(y_rows), density=density)],
        ),
        sim=dict(max_time=float(3.0 * length / speed + 30.0)),
    )


def family(first_seed: int, size: int) -> list[Any]:
    """``size`` validated family scenarios for the tuning seed ``first_seed``."""
    from orchardnav.sim.scenario import parse_scenario

    return [
        parse_scenario(member_dict(first_seed, k), f"<tuning family {first_seed}/{k}>")
        for k in range(size)
    ]


__all__ = ["ROW_LENGTH", "family", "member_dict"]
