"""Run the numpy reference and the numba kernels side by side; print what differs in a bit.

    python tests/bit_identity.py events proposed 400
    python tests/bit_identity.py loop vineyard 20 proposed,baseline

``events``: two ``NavigationPipeline``s of one method (one per backend) fed the same
encoder, GNSS and command events (outliers the gate rejects, a float-fix stretch, an
outage, missing headings, headings near +/- pi, a NaN encoder reading); after each event
the IMM state (x, P, mu) and the command output are compared with ``==``.
``loop``: ``run_closed_loop`` of the scenario shortened to the duration [s], two trials,
once per backend; every recorded series and every trial summary compared with ``==``.

Prints one JSON object: ``{"compared": N, "differences": [...]}`` (the first few).
tests/test_bit_identity.py runs it in a subprocess with numpy's AVX-512 dispatch turned
off (``NPY_DISABLE_CPU_FEATURES``): there numpy's float64 ``exp``/``log``/``sin``/... are
SIMD versions that round differently from libm, which the kernels call.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys

import numpy as np

ENV = "ORCHARDNAV_KERNELS"
KINDS = ("numpy", "numba")


def _same(a, b) -> bool:
    """Equal bit for bit (NaN equal to NaN) through tuples, NamedTuples and dataclasses."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        a, b = dataclasses.asdict(a), dataclasses.asdict(b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(u, v) for u, v in zip(a, b, strict=True))
    if isinstance(a, np.ndarray | float | np.floating):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape or a.dtype != b.dtype:
            return False
        if a.dtype.kind == "f":  # also the sign of zero
            same = (a == b) & (np.signbit(a) == np.signbit(b))
            return bool(np.all(same | (np.isnan(a) & np.isnan(b))))
        return bool(np.all(a == b))
    return a == b


def events(method: str, cycles: int) -> dict:
    from orchardnav.navigation.methods import get_methods
    from orchardnav.navigation.pipeline import NavigationPipeline
    from orchardnav.paths.routes import row_route
    from orchardnav.sensors.measurements import GnssBatch

    n = 4
    route = row_route()
    pipes = {}
    for kind in KINDS:
        os.environ[ENV] = kind
        pipes[kind] = NavigationPipeline(get_methods([method])[0], route, n)
    rng = np.random.default_rng(1)
    diffs: list[str] = []
    compared = 0

    def check(tag: str, outs: dict | None = None) -> None:
        nonlocal compared
        a, b = pipes["numpy"].state, pipes["numba"].state
        if a is None and b is None:
            return
        for f in ("x", "P", "mu"):
            compared += 1
            if not _same(getattr(a.imm, f), getattr(b.imm, f)):
                diffs.append(f"{tag}: {f}")
        if outs is not None:
            compared += 1
            if not _same(outs["numpy"], outs["numba"]):
                diffs.append(f"{tag}: command")

    pos = np.zeros((n, 3))
    for k in range(cycles):
        t = 0.05 * k
        u = rng.normal(6.7, 0.3, (n, 2))
        if k % 97 == 5:
            u[1, 0] = np.nan  # encoder dropout
        pos[:, 0] = 1.0 * t
        pos[:, 1] = 0.05 * np.sin(0.3 * t)
        z = pos + rng.normal(0.0, [0.02, 0.02, 0.01], (n, 3))
        fix = np.full(n, 4)
        h_acc = np.full(n, 0.01)
        if 100 < k < 160:  # float fix
            fix[0], h_acc[0] = 5, 0.3
            z[0, :2] += rng.normal(0.0, 0.3, 2)
        if k % 50 == 7:
            z[2, :2] += 2.0  # outlier: gated
        if 200 < k < 260:
            z[3, 2] = np.nan  # no heading
        if k % 61 == 0:
            z[1, 2] += 3.1 + (k % 3) * 0.1  # heading jumps across +/- pi
        arrived = np.ones(n, dtype=bool)
        if 300 < k < 340:
            arrived[0] = False  # outage
        batch = GnssBatch(z, fix, h_acc, np.full(n, 0.003), arrived)
        for kind, p in pipes.items():
            os.environ[ENV] = kind
            p.encoders(t, u)
        check(f"cycle {k} encoders")
        if k % 2 == 0:
            for kind, p in pipes.items():
                os.environ[ENV] = kind
                p.gnss(t, batch)
            check(f"cycle {k} gnss")
        outs = {}
        for kind, p in pipes.items():
            os.environ[ENV] = kind
            outs[kind] = p.command(t)
        check(f"cycle {k} command", outs)
    return {"compared": compared, "differences": diffs[:10]}


def loop(scenario: str, duration: float, methods: list[str]) -> dict:
    from orchardnav.navigation.methods import get_methods
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario(scenario)
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))
    out = {}
    for kind in KINDS:
        os.environ[ENV] = kind
        res = run_closed_loop(sc, get_methods(methods, sc.methods), [0, 1], record={0, 1})
        out[kind] = res.runs
    diffs: list[str] = []
    compared = 0
    for name, run in out["numpy"].items():
        other = out["numba"][name]
        for trial, s in run.series.items():
            for ch, a in s.data.items():
                compared += 1
                if not _same(np.asarray(a), np.asarray(other.series[trial].data[ch])):
                    diffs.append(f"{name} trial {trial}: series {ch}")
        compared += 1
        if not _same(list(run.trials), list(other.trials)):
            diffs.append(f"{name}: trial summaries")
    return {"compared": compared, "differences": diffs[:10]}


def main(argv: list[str]) -> None:
    if argv[0] == "events":
        report = events(argv[1], int(argv[2]))
    else:
        report = loop(argv[1], float(argv[2]), argv[3].split(","))
    print(json.dumps(report))


if __name__ == "__main__":
    main(sys.argv[1:])
