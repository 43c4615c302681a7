"""The simulator's compiled scoring (``kernels.score``) equals its numpy reference
(``sim.loop._score``) bit for bit, period by period, on adversarial inputs: poses on the
path and far from it (the global search), a path over itself (equally near samples: the
KD tree decides), a route with pivots (the truth kept on its navigator's leg), fixes with
NaN components, trials that stop, periods with and without a GNSS epoch. The recorder's
compiled copies are compared over whole closed loops (tests/test_bit_identity.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from orchardnav.sensors.measurements import GnssBatch
from orchardnav.sim import loop

pytest.importorskip("numba", reason="the [fast] extra (numba) is not installed")


def _pivot_route():
    from orchardnav.paths.block import block_route, synthetic_block

    rows, _ = synthetic_block(n_rows=3, length=(20.0, 22.0), margin=2.0)
    return block_route(rows, turn="pivot", r_min=2.5, lead_in=1.0).path


def _stats_copy(st: loop._Stats) -> loop._Stats:
    new = loop._Stats(st.finished_at.size)
    new.errors.data[...] = st.errors.data
    new.counts[...] = st.counts
    new.fix_counts[...] = st.fix_counts
    new.finished_at[...] = st.finished_at
    new.departed[...] = st.departed
    new.prev_status[...] = st.prev_status
    return new


def _state(st: loop._Stats) -> list[np.ndarray]:
    return [st.errors.data, st.counts, st.fix_counts, st.finished_at, st.departed, st.prev_status]


def _bits(a: np.ndarray) -> np.ndarray:
    """``a`` as raw bytes: equal means equal bits (NaN payloads and the sign of zero)."""
    return np.ascontiguousarray(a).view(np.uint8)


def _count_codes(monkeypatch) -> list[int]:
    """The codes ``score_nb.score_period`` returns, call by call."""
    from orchardnav.kernels import score_nb

    codes: list[int] = []
    orig = score_nb.score_period

    def counted(*args):
        out = orig(*args)
        codes.append(out[0])
        return out

    monkeypatch.setattr(score_nb, "score_period", counted)
    return codes


@pytest.mark.parametrize("route", ["row", "reverse", "pivots"])
def test_compiled_scoring_equals_the_reference_bit_for_bit(monkeypatch, route, reverse_route):
    from orchardnav.kernels.score import CompiledScore

    codes = _count_codes(monkeypatch)

    if route == "row":
        from orchardnav.paths.routes import row_route

        path = row_route()
    else:
        path = reverse_route if route == "reverse" else _pivot_route()
    n_legs = path.leg_bounds()[0].size
    assert (n_legs > 1) == (route != "row")  # a cusp, pivots: the truth kept on its leg
    rng = np.random.default_rng(11)
    B, dt = 40, 0.05
    pipes = [SimpleNamespace(leg=np.zeros(B // 2, dtype=np.intp)) for _ in range(2)]
    ref = loop._Stats(B)
    fast = _stats_copy(ref)
    score = CompiledScore(path)
    s_true = rng.uniform(0.0, path.length, B)
    active = np.ones(B, dtype=bool)
    for k in range(60):
        s = np.where(np.isfinite(s_true), s_true, 0.0) + rng.normal(0.0, 0.3, B)
        s = np.clip(s, 0.0, path.length)
        x, y, h, _ = path.sample(s)
        scale = rng.choice([0.02, 0.4, 3.0, 30.0], B)  # on the path ... far off: global search
        pose = np.column_stack([x + rng.normal(0, 1, B) * scale, y + rng.normal(0, 1, B) * scale,
                                h + rng.normal(0, 0.2, B)])  # fmt: skip
        if k % 7 == 3:  # queries exactly on samples of the path over itself: ties
            i = rng.integers(0, len(path), B)
            pose[:, 0], pose[:, 1] = path.x[i], path.y[i]
        if n_legs > 1:
            for p in pipes:
                p.leg = rng.integers(0, n_legs + 1, B // 2)  # past the last leg too
        batch = None
        if k % 2 == 0:
            z = pose + rng.normal(0.0, 0.05, (B, 3))
            z[rng.random((B, 3)) < 0.15] = np.nan
            batch = GnssBatch(z, rng.integers(-1, 5, B), rng.uniform(0.01, 1, B),
                              rng.uniform(0.001, 0.1, B), rng.random(B) < 0.9)  # fmt: skip
        status = rng.integers(0, 3, B).astype(np.int64)
        at_end = rng.random(B) < 0.02
        run = SimpleNamespace(
            veh=SimpleNamespace(world=SimpleNamespace(pose=pose), B=B, dt=dt), path=path,
            stats=ref, active=active, s_true=s_true, legs=path.leg_bounds(), pipes=pipes,
        )  # fmt: skip
        t = k * dt
        truth, ey_m, still = loop._score(run, t, batch, status, at_end)
        leg = np.concatenate([p.leg for p in pipes]) if n_legs > 1 else None
        proj, ey_m_c, still_c = score(
            t, dt, pose, batch, s_true, leg, active, status, at_end, fast.errors.data,
            fast.counts, fast.departed, fast.prev_status, fast.fix_counts, fast.finished_at,
        )  # fmt: skip
        for a, b in [*zip(truth, proj[:, :B], strict=True), (ey_m, ey_m_c), (still, still_c)]:
            assert np.array_equal(_bits(a), _bits(b)), k
        for a, b in zip(_state(ref), _state(fast), strict=True):
            assert np.array_equal(_bits(a), _bits(b)), k
        active, s_true = still, truth[0]
    assert (codes.count(1) > 0) == (route == "reverse")  # ties went to the KD tree
    assert active.sum() < B  # some trials finished on the way
    assert ref.errors.data[0, 2].sum() > 0 and ref.counts[4].sum() > 0  # fixes scored


def test_scoring_asks_the_kd_tree_where_samples_tie(monkeypatch, reverse_route):
    """On the path over itself, a pose far from its hint is searched globally; the two
    laps' samples are equally near, and the kernel hands the choice to the KD tree."""
    from orchardnav.kernels.score import CompiledScore

    calls = _count_codes(monkeypatch)
    path = reverse_route
    score = CompiledScore(path)
    B = 4
    i = np.array([100, 200, 300, 600])  # x = 5, 10, 15 m out, 10 m back
    pose = np.column_stack([path.x[i], path.y[i], path.heading[i]])
    st = loop._Stats(B)
    ones = np.ones(B, dtype=bool)
    proj, _, _ = score(
        0.0, 0.05, pose, None, np.full(B, 19.0), None, ones,
        np.zeros(B, np.int64), ~ones, st.errors.data, st.counts, st.departed, st.prev_status,
        st.fix_counts, st.finished_at,
    )  # fmt: skip
    assert calls == [1, 0]  # a tie, then the call with the KD tree's samples
    assert np.allclose(proj[1, :B], 0.0, atol=1e-9)  # on the path
    _, gi = path._tree.query(pose[:, :2])
    assert np.allclose(proj[0, :B], path.s[gi], atol=1e-6)  # the KD tree's lap


def test_canopy_density_and_encoder_kernels_equal_the_reference(monkeypatch):
    """``Terrain.density`` (overlapping zones, points on their edges, NaN positions) and
    ``encoder_speeds`` (angles on count edges, negative, NaN) give the reference's bits."""
    from orchardnav.kernels.backends import COMPILED, REFERENCE
    from orchardnav.sensors.encoders import EncoderParams
    from orchardnav.world.params import CanopyParams, TerrainParams
    from orchardnav.world.truth import Terrain

    canopy = CanopyParams(
        open_density=0.1,
        zones=(
            {"x": (0.0, 10.0), "y": (0.0, 5.0), "density": 0.6},
            {"x": (5.0, 20.0), "y": (-2.0, 3.0), "density": 0.9},
            {"x": (8.0, 9.0), "y": (1.0, 2.0), "density": 0.05},
        ),
    )
    terrain = Terrain(TerrainParams(), canopy)
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-5, 25, 400), [0.0, 10.0, 5.0, 20.0, np.nan, 8.5]])
    y = np.concatenate([rng.uniform(-5, 8, 400), [0.0, 5.0, -2.0, 3.0, 1.0, np.nan]])
    p = EncoderParams()
    q = 2.0 * np.pi / p.cpr
    phi_prev = rng.uniform(-50, 50, (300, 2))
    phi = phi_prev + rng.normal(0.3, 0.2, (300, 2))
    phi[:20] = np.round(phi[:20] / q) * q  # on a count edge
    phi[20, 0] = np.nan
    normals = rng.normal(size=(300, 2))
    out = {}
    for kind, steps in (("numpy", REFERENCE), ("numba", COMPILED)):
        out[kind] = (
            steps.density(terrain, x, y),
            steps.encoder_speeds(phi, phi_prev, 0.05, normals, p),
        )
    for a, b in zip(out["numpy"], out["numba"], strict=True):
        assert np.array_equal(_bits(a), _bits(b))
    dens = out["numpy"][0]
    # box corners and edges are inside; a NaN position is in no zone: the open density
    assert dens[-6:].tolist() == [0.6, 0.6, 0.9, 0.9, 0.1, 0.1]
    assert set(np.unique(dens[:-2])) <= {0.1, 0.6, 0.9}  # the largest containing zone


@pytest.mark.parametrize("method", ["proposed", "baseline"])
def test_pipeline_outputs_equal_fused_slip_and_mode_probabilities(method):
    """``NavigationPipeline.outputs`` (one kernel call) gives the rows of ``fused``,
    ``slip`` and ``mode_probabilities`` bit for bit: an IMM of three models and a single
    filter, vehicles with and without an estimate (NaN rows), rows in any order."""
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario("vineyard")
    run = loop._setup(sc, get_methods([method], sc.methods), [0, 1, 2, 3], None)
    pipe = run.pipes[0]
    for k in range(60):  # 3 s: encoder and GNSS events, every vehicle with an estimate
        loop._step(run, k)
    pipe.has_estimate = pipe.has_estimate.copy()
    pipe.has_estimate[2] = False  # as before its first fix
    rows = np.array([3, 2, 0], dtype=np.intp)
    x, P = pipe.fused()
    want = (x[rows], P[rows], pipe.slip()[rows], pipe.mode_probabilities()[rows])
    got = pipe.outputs(rows)
    assert pipe.estimator._compiled is not None  # the kernel's path, not the fallback
    for a, b in zip(got, want, strict=True):
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    assert np.all(np.isnan(got[0][1])) and np.all(np.isfinite(got[0][[0, 2]]))


def test_the_world_runs_on_the_backend_of_its_pipelines(monkeypatch):
    """``sim.loop.world_backend``: the run's pipelines' backend, whatever the environment
    says; beside stand-ins of remote navigators (no backend) the one a pipeline built here
    would take (``NavigationPipeline.default_backend``: ``ORCHARDNAV_KERNELS``)."""
    from orchardnav.kernels import ENV
    from orchardnav.kernels.backends import COMPILED, REFERENCE
    from orchardnav.navigation.methods import get_methods
    from orchardnav.navigation.pipeline import NavigationPipeline

    method = get_methods(["proposed"])[0]
    for kind, other in (("numba", REFERENCE), ("numpy", COMPILED)):
        monkeypatch.setenv(ENV, kind)
        mine = NavigationPipeline(method, None, 1)
        assert loop.world_backend([mine]).name == kind
        assert loop.world_backend([NavigationPipeline(method, None, 1, backend=other)]) is other
        assert loop.world_backend([SimpleNamespace()]).name == kind  # a remote stand-in
