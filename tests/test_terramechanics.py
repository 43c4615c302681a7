"""The world's terramechanics (world/terramechanics.py, world/soil.py): closed forms,
monotonicity, and the acceptance tests of issue 11 (constant-thrust slip per soil class
inside the class's range; side slip on a cross slope grows with the angle and with soil
weakness)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orchardnav.vehicle.params import TrackedVehicleParams
from orchardnav.world import terramechanics as tm
from orchardnav.world import truth
from orchardnav.world.params import CanopyParams, TerrainParams
from orchardnav.world.soil import SOIL_CLASSES, SOIL_NAMES, soil_class

VEH = TrackedVehicleParams()
W_T = 0.5 * VEH.mass * tm.G  # load of one track [N]
QUIET = dict(strength_sigma=0.0, strength_diff_sigma=0.0, ou_alpha_sigma=0.0,
             yaw_disturbance_sigma=0.0)  # fmt: skip


# ------------------------------------------------------------------------ closed forms
def test_janosi_hanamoto_fraction_limits_and_monotone():
    x = np.geomspace(1e-8, 1e3, 2000)
    f = tm.jh_fraction(x)
    assert np.all(np.diff(f) > 0) and f[0] == pytest.approx(0.5e-8, rel=1e-6)
    assert tm.jh_fraction(np.array(1.0)) == pytest.approx(np.exp(-1.0))  # 1 - (1 - 1/e) = 1/e
    assert f[-1] == pytest.approx(1.0 - 1e-3, rel=1e-6)


def test_slip_for_thrust_inverts_the_thrust_slip_curve_and_is_odd():
    rng = np.random.default_rng(0)
    f_max = rng.uniform(300.0, 3000.0, 500)
    K = rng.uniform(0.005, 0.05, 500)
    i = rng.uniform(-0.3, 0.6, 500)
    F = tm.thrust_for_slip(i, f_max, K, VEH.contact_length)
    back = tm.slip_for_thrust(F, f_max, K, VEH.contact_length)
    np.testing.assert_allclose(back, i, rtol=1e-6, atol=1e-8)
    small = np.abs(i) < 0.45  # odd inside the clip range [-0.5, 0.95]
    Fs, fm, Ks = F[small], f_max[small], K[small]
    np.testing.assert_allclose(
        tm.slip_for_thrust(-Fs, fm, Ks, 0.9), -tm.slip_for_thrust(Fs, fm, Ks, 0.9), atol=1e-12
    )
    # beyond the soil's strength the track spins
    assert tm.slip_for_thrust(np.array(2.0), np.array(1.0), np.array(0.02), 0.9) == tm.MAX_SLIP


def test_slip_grows_with_thrust_and_K_and_falls_with_strength():
    F = np.linspace(50.0, 900.0, 50)
    i = tm.slip_for_thrust(F, 1500.0, 0.02, 0.9)
    assert np.all(np.diff(i) > 0)
    assert tm.slip_for_thrust(500.0, 1500.0, 0.03, 0.9) > tm.slip_for_thrust(
        500.0, 1500.0, 0.02, 0.9
    )
    assert tm.slip_for_thrust(500.0, 2000.0, 0.02, 0.9) < tm.slip_for_thrust(
        500.0, 1500.0, 0.02, 0.9
    )


def test_lateral_resistance_coefficient_follows_the_empirical_law():
    mu, B = 0.7, VEH.track_gauge
    assert tm.lateral_coefficient(mu, 1.0, 0.0, B) == 0.0  # straight: no turning moment
    assert tm.lateral_coefficient(mu, 0.0, 0.5, B) == pytest.approx(mu / 0.925)  # pivot
    for R in (1.0, 2.5, 10.0):
        got = tm.lateral_coefficient(mu, 1.0, 1.0 / R, B)
        assert got == pytest.approx(mu / (0.925 + 0.15 * R / B))
    assert tm.lateral_coefficient(mu, 1.0, -0.4, B) == -tm.lateral_coefficient(mu, 1.0, 0.4, B)


# ------------------------------------------------------------------ the world, driven
def _drive(ground: str, uniforms: float | np.ndarray, seconds: float, turn: float = 0.0,
           slope: float = 0.0, downhill: float = -90.0, heading: float = 0.0):  # fmt: skip
    """Constant sprocket speeds (1 m/s, yaw rate ``turn``) from steady state; returns the
    world and the mean slip of the last period per vehicle."""
    tp = TerrainParams(ground=ground, side_slope_deg=slope, downhill_yaw_deg=downhill, **QUIET)
    ter = truth.Terrain(tp, CanopyParams())
    u = np.asarray(uniforms, dtype=float)
    u = np.full((1, 5), float(u)) if u.ndim == 0 else u.reshape(-1, 5)
    n = u.shape[0]
    soil = ter.draw_trial(u)
    pose0 = np.zeros((n, 3))
    pose0[:, 2] = heading
    world = truth.init_world(pose0, soil)
    om = 1.0 / VEH.sprocket_radius
    d = turn * VEH.track_gauge / 2 / VEH.sprocket_radius
    target = np.tile([om - d, om + d], (n, 1))
    world = world._replace(omega=target.copy())  # already at speed: no acceleration
    etas = []
    for _ in range(round(seconds / 0.05)):
        world, eta = truth.advance(world, target, 0.05, 5, np.zeros((n, 5)), ter, VEH)
        etas.append(eta)
    return world, np.array(etas)


@pytest.mark.parametrize("name", SOIL_NAMES)
@pytest.mark.parametrize("grade_deg", [0.0, 5.0])
def test_constant_thrust_gives_a_steady_slip_inside_the_class_range(name, grade_deg):
    """Straight drive at constant speed (constant thrust: motion resistance, plus a 5 deg
    climb): the world's slip, measured from the distance covered, settles at a value inside
    the range the class's published parameters give (docs/world-parameters.md)."""
    rng = np.random.default_rng(11)
    u = rng.random((8, 5))
    extra = np.sin(np.radians(grade_deg))
    # downhill to the west, heading east: climbing; the cross slope is zero
    world, etas = _drive(name, u.ravel(), 3.0, slope=grade_deg, downhill=180.0)
    lo, hi = tm.cruise_slip_range(soil_class(name), VEH, extra_thrust_ratio=extra)
    i = etas[-1, :, 0]
    assert np.all(np.abs(etas[-1] - etas[-10]) < 1e-9)  # steady
    np.testing.assert_allclose(etas[-1, :, 1], i, atol=1e-12)  # both tracks alike
    assert np.all((i >= lo - 1e-9) & (i <= hi + 1e-9)), (i, lo, hi)
    # the slip the kinematics realised: 1 - distance / (r omega t)
    dist = world.pose[:, 0]
    realised = 1.0 - dist / (1.0 * 3.0)
    if hi < tm.MAX_SLIP:
        np.testing.assert_allclose(realised, i, atol=2e-3)


def test_soil_classes_order_by_slip_and_very_soft_is_severe():
    mid = {n: tm.steady_slip(c.mid(), c.mid()[3] * W_T, VEH) for n, c in SOIL_CLASSES.items()}
    assert mid["firm"] < mid["loose"] < mid["very-soft"]
    assert mid["firm"] < mid["wet"] < mid["very-soft"]
    assert mid["very-soft"] >= 0.1
    # specification §3: severe slip >= 0.3
    assert tm.cruise_slip_range(SOIL_CLASSES["very-soft"], VEH)[1] >= 0.3


def _side_slip(name: str, slope: float) -> float:
    _, etas = _drive(name, 0.5, 0.5, slope=slope, downhill=-90.0, heading=0.0)
    return float(etas[-1, 0, 2])


def test_cross_slope_side_slip_grows_with_the_angle_and_with_soil_weakness():
    """Heading east with downhill to the south: the vehicle slides downhill (to its right,
    alpha < 0); |alpha| grows with the slope and from firm to very soft soil."""
    table = {n: [_side_slip(n, s) for s in (0.0, 5.0, 10.0, 15.0)] for n in SOIL_NAMES}
    for n, a in table.items():
        assert a[0] == 0.0
        assert all(x < 0 for x in a[1:]), (n, a)
        assert np.all(np.diff(np.abs(a)) > 0), (n, a)
    for s in (1, 2, 3):
        mags = [abs(table[n][s]) for n in ("firm", "loose", "wet", "very-soft")]
        assert np.all(np.diff(mags) > 0), (s, mags)
    # the downhill side is to the left when heading west: the sign flips
    _, etas = _drive("loose", 0.5, 0.5, slope=10.0, downhill=-90.0, heading=np.pi)
    assert etas[-1, 0, 2] > 0


def test_turning_makes_the_outer_track_push_and_the_inner_one_brake():
    for name in ("firm", "loose", "wet"):
        _, straight = _drive(name, 0.5, 1.0)
        _, left = _drive(name, 0.5, 1.0, turn=0.4)
        _, gentle = _drive(name, 0.5, 1.0, turn=0.1)
        il, ir = left[-1, 0, 0], left[-1, 0, 1]
        assert ir > straight[-1, 0, 1] > 0 and il < straight[-1, 0, 0]  # outer (right) +
        assert il < 0  # the inner track brakes: skid
        assert ir - il > gentle[-1, 0, 1] - gentle[-1, 0, 0] > 0  # tighter turn, more
        assert left[-1, 0, 2] < 0  # outward side slip in a left turn
        _, right = _drive(name, 0.5, 1.0, turn=-0.4)
        np.testing.assert_allclose(right[-1, 0, [1, 0]], left[-1, 0, [0, 1]], atol=1e-12)


def test_soil_patches_override_the_ground_last_one_wins_and_params_are_in_range():
    tp = TerrainParams(
        ground="firm",
        patches=(
            {"x": (0.0, 10.0), "y": (-1.0, 1.0), "soil": "wet"},
            {"x": (5.0, 10.0), "y": (-1.0, 1.0), "soil": "very-soft"},
        ),
    )
    ter = truth.Terrain(tp, CanopyParams())
    u = np.random.default_rng(1).random((50, ter.n_uniform))
    soil = ter.draw_trial(u)
    for j, name in enumerate(("firm", "wet", "very-soft")):
        r = soil_class(name).ranges()
        assert np.all((soil[:, j] >= r[:, 0]) & (soil[:, j] <= r[:, 1]))
    x = np.array([-3.0, 2.0, 7.0] * 2)
    y = np.zeros(6)
    got = ter.soil_at(x, y, soil[:6])
    np.testing.assert_array_equal(got[[0, 3]], soil[[0, 3], 0])
    np.testing.assert_array_equal(got[[1, 4]], soil[[1, 4], 1])
    np.testing.assert_array_equal(got[[2, 5]], soil[[2, 5], 2])


def test_unknown_soil_class_is_a_validation_error_naming_the_classes():
    from orchardnav.errors import UserError
    from orchardnav.sim.scenario import parse_scenario

    with pytest.raises(UserError, match=r"terrain.patches.0.soil.*very-soft"):
        parse_scenario(
            {"terrain": {"patches": [{"x": [0, 1], "y": [0, 1], "soil": "quicksand"}]}}, "<t>"
        )
    with pytest.raises(UserError, match="unknown key"):  # the old slip ranges are gone
        parse_scenario(
            {
                "terrain": {
                    "patches": [{"x": [0, 1], "y": [0, 1], "soil": "wet", "slip": [0.1, 0.2]}]
                }
            },
            "<t>",
        )


def test_heavier_vehicle_slips_more_on_cohesive_soil():
    heavy = dataclasses.replace(VEH, mass=2 * VEH.mass)
    c = SOIL_CLASSES["wet"].mid()
    light = tm.steady_slip(c, c[3] * W_T, VEH)
    hv = tm.steady_slip(c, c[3] * 2 * W_T, heavy)
    assert hv > light  # cohesion does not scale with the load


# ------------------------------------------------------------------------------ seeds
def test_tuning_refuses_evaluation_seeds_in_one_line():
    from orchardnav.errors import UserError
    from orchardnav.sim.seeds import TUNING_SEED_MIN, require_tuning_seeds

    assert require_tuning_seeds(range(100000, 100004)) == [100000, 100001, 100002, 100003]
    for bad in ([0, 1], [99_999], [100_000, 5]):
        with pytest.raises(UserError) as err:
            require_tuning_seeds(bad, "tune_gains")
        msg = str(err.value)
        assert "\n" not in msg and "evaluation seed" in msg and f"{TUNING_SEED_MIN:,}" in msg
    with pytest.raises(UserError):
        require_tuning_seeds([])


def test_the_tuning_scripts_use_the_seed_rule():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "benchmarks"
    for name in ("tune_gains.py", "tune_peers.py", "tune_bracket.py"):
        text = (root / name).read_text(encoding="utf-8")
        assert "require_tuning_seeds(" in text, name


def test_canopy_density_is_the_largest_of_open_sky_and_the_zones_containing_the_point():
    """Terrain.density against a point-by-point reading of CanopyParams: overlapping
    zones (the largest wins), zone edges (inside), points outside every zone (open)."""
    from orchardnav.world.params import CanopyZone

    zones = (
        CanopyZone(x=(0.0, 10.0), y=(0.0, 4.0), density=0.3),
        CanopyZone(x=(5.0, 20.0), y=(2.0, 6.0), density=0.8),
        CanopyZone(x=(8.0, 9.0), y=(-1.0, 3.0), density=0.1),
    )
    for open_density in (0.0, 0.5):
        ter = truth.Terrain(TerrainParams(), CanopyParams(open_density=open_density, zones=zones))
        rng = np.random.default_rng(4)
        x = np.concatenate([rng.uniform(-5, 25, 300), [0.0, 10.0, 5.0, 20.0]])
        y = np.concatenate([rng.uniform(-3, 9, 300), [0.0, 4.0, 2.0, 6.0]])
        want = np.array([
            max([open_density] + [z.density for z in zones
                                  if z.x[0] <= xi <= z.x[1] and z.y[0] <= yi <= z.y[1]])
            for xi, yi in zip(x, y, strict=True)
        ])  # fmt: skip
        np.testing.assert_array_equal(ter.density(x, y), want)
        assert {0.8, open_density} <= set(want.tolist())  # open sky and a winning zone seen
    bare = truth.Terrain(TerrainParams(), CanopyParams(open_density=0.2))
    np.testing.assert_array_equal(bare.density(np.zeros(3), np.ones(3)), np.full(3, 0.2))
