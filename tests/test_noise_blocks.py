"""Named random-draw blocks: the shared blocks keep the historic per-trial stream, and a
block added later draws from its own generator, shifting no other stream."""

from __future__ import annotations

import numpy as np

from orchardnav.sim.loop import SHARED_BLOCKS
from orchardnav.world.noise import DrawBlock, NamedNoise, TrialNoise, block_generator

SEEDS = [0, 7, 123456]


def _draws(noise, steps=450):  # > 2 blocks of 200: crosses a refill
    out = []
    for _ in range(steps):
        d = noise.step()
        out.append({n: (d.normal(n).copy(), d.uniform(n).copy()) for n in d.names()})
    return out


def test_shared_blocks_are_the_historic_trial_stream():
    n_norm = sum(b.n_normal for b in SHARED_BLOCKS)
    n_unif = sum(b.n_uniform for b in SHARED_BLOCKS)
    old = TrialNoise(SEEDS, n_normal=n_norm, n_uniform=n_unif)
    new = NamedNoise(SEEDS, SHARED_BLOCKS)
    assert np.array_equal(old.initial(5), new.initial(5))
    for _ in range(450):
        on, ou = old.step()
        d = new.step()
        assert np.array_equal(np.hstack([d.normal(b.name) for b in SHARED_BLOCKS]), on)
        assert np.array_equal(np.hstack([d.uniform(b.name) for b in SHARED_BLOCKS]), ou)
    # and that stream is default_rng(seed) itself, in blocks of 200 steps
    g = np.random.default_rng(SEEDS[1])
    g.standard_normal(5)
    first = g.standard_normal((200, n_norm))
    again = NamedNoise(SEEDS, SHARED_BLOCKS)
    again.initial(5)
    d = again.step()
    assert np.array_equal(np.hstack([d.normal(b.name) for b in SHARED_BLOCKS])[1], first[0])


def test_adding_a_named_block_leaves_every_existing_draw_unchanged():
    base = _draws(NamedNoise(SEEDS, SHARED_BLOCKS))
    imu = DrawBlock("imu", n_normal=6, n_uniform=1)
    more = _draws(NamedNoise(SEEDS, SHARED_BLOCKS, own=[imu]))
    for a, b in zip(base, more, strict=True):
        for blk in SHARED_BLOCKS:
            assert np.array_equal(a[blk.name][0], b[blk.name][0])
            assert np.array_equal(a[blk.name][1], b[blk.name][1])
    # the new block's draws: its own generator per trial, the same whatever else exists
    g = block_generator(SEEDS[2], "imu")
    assert np.array_equal(more[0]["imu"][0][2], g.standard_normal((200, 6))[0])
    lidar = DrawBlock("lidar", n_normal=2)
    both = _draws(NamedNoise(SEEDS, SHARED_BLOCKS, own=[lidar, imu]), steps=3)
    assert np.array_equal(both[2]["imu"][0], more[2]["imu"][0])
    assert not np.array_equal(both[2]["lidar"][0], both[2]["imu"][0][:, :2])


def test_block_generators_differ_by_name_and_seed():
    a = block_generator(0, "imu").standard_normal(4)
    assert not np.array_equal(a, block_generator(0, "lidar").standard_normal(4))
    assert not np.array_equal(a, block_generator(1, "imu").standard_normal(4))
    assert np.array_equal(a, block_generator(0, "imu").standard_normal(4))


def test_live_trials_draw_the_same_when_others_stop_drawing():
    """A trial that stops using its draws (``live`` False: finished) no longer refills its
    blocks; the live trials' draws, own blocks included, are exactly those of a full run."""
    own = [DrawBlock("imu", n_normal=2, n_uniform=1)]
    full = _draws(NamedNoise(SEEDS, SHARED_BLOCKS, own))
    part = NamedNoise(SEEDS, SHARED_BLOCKS, own)
    live = np.array([True, True, True])
    for k, ref in enumerate(full):
        if k == 150:
            live = np.array([True, False, True])  # trial 1 finishes before the refill at 200
        d = part.step(live)
        for name, (n_ref, u_ref) in ref.items():
            assert np.array_equal(d.normal(name)[live], n_ref[live])
            assert np.array_equal(d.uniform(name)[live], u_ref[live])
        if k == 250:  # the finished trial's rows still hold the first block (step 50)
            assert np.array_equal(d.normal("world")[1], full[50]["world"][0][1])
            assert not np.array_equal(d.normal("world")[1], ref["world"][0][1])
