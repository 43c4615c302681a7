"""Speed benchmarks: ratios measured side by side in one process (specification §8).

    python benchmarks/speed.py [--json] [--quick]

- IMM-EKF predict+update step (three models, one vehicle) vs FilterPy's IMMEstimator
  with three 3-state Kalman filters (goal >= 20x);
- batched IMM step over 1000 vehicles, per vehicle;
- path projection (windowed, batched) vs a naive nearest-point scan of the 480 m path;
- closed-loop Monte Carlo throughput in simulated vehicle-seconds per wall second
  (IMM-EKF, improved Stanley, world at 100 Hz);
- the single-vehicle runtime cycle (encoders, GNSS, command): median and p99 latency;
- `orchardnav --help` wall time;
- the full-route Monte Carlo through the CLI with two worker processes
  (`orchardnav run vineyard --trials 1000 --methods proposed --series 0 --no-plots --jobs 2`),
  simulated vehicle-seconds (the trials' `time_s`) per wall second;
- the same Monte Carlo through `--scheduler` on a local Dask cluster of two worker
  processes (one thread each, 127.0.0.1), `mc_dask_vehicle_seconds_per_second` (None when
  dask[distributed] is not installed);
- `orchardnav run` with defaults: the first run in a fresh numba cache (compile included,
  `first_run_wall_s`) and the second one (`default_run_wall_s`).
The kernels in use (`ORCHARDNAV_KERNELS`, numba when installed) are reported as `kernels`.
Absolute times depend on the machine and its load; the ratios are what to compare.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _best(fn, repeat: int, number: int) -> float:
    """Best-of-`repeat` mean time per call [s]."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def _best_pair(fn_a, fn_b, repeat: int, number: int) -> tuple[float, float]:
    """Best-of-`repeat` mean times per call [s] of two functions timed in turns."""
    best_a = best_b = np.inf
    for _ in range(repeat):
        best_a = min(best_a, _best(fn_a, 1, number))
        best_b = min(best_b, _best(fn_b, 1, number))
    return best_a, best_b


def bench_imm(n_steps: int) -> dict:
    from filterpy.kalman import IMMEstimator, KalmanFilter

    from orchardnav.estimation.tracked import PoseEstimator
    from orchardnav.sensors.fix import FixType
    from orchardnav.sensors.measurements import GnssBatch
    from orchardnav.sim.methods import PROPOSED_IMM
    from orchardnav.vehicle.params import TrackedVehicleParams

    est = PoseEstimator(PROPOSED_IMM, TrackedVehicleParams())
    rng = np.random.default_rng(0)

    def ours_factory(n):
        st = [est.init(np.zeros((n, 3)))]
        u = np.full((n, 2), 6.7)
        b = GnssBatch(
            rng.normal(0, 0.01, (n, 3)),
            np.full(n, FixType.RTK_FIXED),
            np.full(n, 0.01),
            np.full(n, 0.0035),
            np.ones(n, bool),
        )

        def step():
            s = est.predict(st[0], u, 0.05)
            st[0], _ = est.update(s, b)

        return step

    filters = []
    for q in (1e-4, 4e-4, 8e-4):
        kf = KalmanFilter(dim_x=3, dim_z=3)
        kf.F = np.eye(3)
        kf.H = np.eye(3)
        kf.Q = np.eye(3) * q
        kf.R = np.eye(3) * 1e-4
        filters.append(kf)
    M = np.array([[0.98, 0.01, 0.01], [0.01, 0.98, 0.01], [0.01, 0.01, 0.98]])
    imm = IMMEstimator(filters, np.ones(3) / 3, M)
    z = np.zeros(3)

    def fp_step():
        imm.predict()
        imm.update(z)

    # side by side: the two alternate, so a change of the machine's speed between them
    # (this machine's speed drifts by up to 2x within minutes) shows in both best times
    t_fp, t_one = _best_pair(fp_step, ours_factory(1), 7, n_steps)
    t_1000 = _best(ours_factory(1000), 3, max(10, n_steps // 20))
    return {
        "filterpy_step_us": t_fp * 1e6,
        "orchardnav_step_us": t_one * 1e6,
        "imm_step_speedup_vs_filterpy": t_fp / t_one,
        "orchardnav_batched_1000_per_vehicle_us": t_1000 / 1000 * 1e6,
    }


def bench_projection(n_calls: int) -> dict:
    from orchardnav.paths.routes import row_route

    path = row_route()
    rng = np.random.default_rng(1)
    n = 1000
    s = rng.uniform(0, path.length, n)
    x, y, h, _ = path.sample(s)
    x = x + rng.normal(0, 0.3, n)
    y = y + rng.normal(0, 0.3, n)

    def windowed():
        path.project(x, y, h, s_guess=s)

    def naive():  # nearest sample by a full scan, what a first implementation does
        d2 = (path.x[None, :] - x[:, None]) ** 2 + (path.y[None, :] - y[:, None]) ** 2
        np.argmin(d2, axis=1)

    t_w = _best(windowed, 3, n_calls)
    t_n = _best(naive, 3, max(2, n_calls // 10))
    return {
        "projection_1000_points_ms": t_w * 1e3,
        "naive_scan_1000_points_ms": t_n * 1e3,
        "projection_speedup_vs_scan": t_n / t_w,
        "path_samples": len(path),
    }


def bench_mc(trials: int, duration: float) -> dict:
    import dataclasses

    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))
    out = {}
    for n in (1, trials):
        t0 = time.perf_counter()
        run_closed_loop(sc, get_methods(["proposed"]), list(range(n)))
        wall = time.perf_counter() - t0
        out[f"mc_{n}_trials_wall_s"] = wall
        out[f"mc_{n}_trials_vehicle_seconds_per_second"] = n * duration / wall
    out["mc_vehicle_seconds_per_second"] = out[f"mc_{trials}_trials_vehicle_seconds_per_second"]
    out["mc_trials"] = trials
    out["mc_duration_s"] = duration
    return out


def bench_cycle(n: int) -> dict:
    from orchardnav.paths.routes import straight_route
    from orchardnav.runtime import Navigator
    from orchardnav.sensors.fix import FixType

    nav = Navigator(straight_route(1e4))
    rng = np.random.default_rng(2)
    lat = []
    for k in range(n):
        t = 0.05 * k
        t0 = time.perf_counter()
        nav.add_encoders(t, 6.7, 6.7)
        if k % 2 == 0:
            nav.add_gnss(
                t,
                t * 1.0 + rng.normal(0, 0.01),
                rng.normal(0, 0.01),
                0.0,
                FixType.RTK_FIXED,
                0.01,
                0.0035,
            )
        nav.command(t)
        lat.append(time.perf_counter() - t0)
    lat = np.array(lat[10:]) * 1e6
    gnss = (np.arange(10, n) % 2) == 0  # the cycles with a GNSS epoch (every second one)
    return {
        "cycle_latency_us": {
            "median": float(np.median(lat)),
            "p99": float(np.percentile(lat, 99)),
            "max": float(lat.max()),
            "cycles": int(lat.size),
            # half the cycles carry a GNSS epoch, so the median lies between the two kinds:
            # both medians, to read it
            "median_gnss_cycles": float(np.median(lat[gnss])),
            "median_encoder_only_cycles": float(np.median(lat[~gnss])),
        }
    }


def bench_help() -> dict:
    ts = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "orchardnav", "--help"], capture_output=True, check=True
        )
        ts.append(time.perf_counter() - t0)
    return {"help_wall_s": min(ts)}


def _cli(args: list[str], cwd: str, env: dict[str, str]) -> tuple[float, str]:
    """Wall time [s] and stdout of one ``orchardnav`` command."""
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "orchardnav", *args],
        cwd=cwd, env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return time.perf_counter() - t0, r.stdout


#: runs ``orchardnav ARGS`` and then prints the largest resident set of it and its
#: workers [kB] on stderr: a small interpreter of its own, because a child forked by this
#: process (``subprocess`` uses vfork) starts out with this process's resident set, which
#: ``RUSAGE_CHILDREN`` would report instead (it did: the benchmark's own 370-440 MB)
_RSS_WRAPPER = (
    "import resource, subprocess, sys\n"
    "r = subprocess.run([sys.executable, '-m', 'orchardnav', *sys.argv[1:]])\n"
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr)\n"
    "sys.exit(r.returncode)\n"
)


def _cli_rss(args: list[str], cwd: str, env: dict[str, str]) -> tuple[float, str, float]:
    """Wall time [s], stdout and peak resident set [MB] (the command and its workers) of
    one ``orchardnav`` command."""
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-c", _RSS_WRAPPER, *args],
        cwd=cwd, env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    return wall, r.stdout, int(r.stderr.strip().splitlines()[-1]) / 1024


def bench_cli(trials: int) -> dict:
    """Full-route Monte Carlo with --jobs 2 (kernels compiled already), then the default
    run twice in a fresh numba cache (the first one compiles)."""
    with tempfile.TemporaryDirectory() as tmp:
        args = ["run", "vineyard", "--trials", str(trials), "--methods", "proposed"]
        args += ["--series", "0", "--no-plots", "--jobs", "2", "--json", "--out", "mc"]
        _cli(
            ["run", "straight", "--trials", "1", "--no-plots", "--out", "warm"],
            tmp,
            dict(os.environ),
        )
        wall, out, peak_mb = _cli_rss(args, tmp, dict(os.environ))
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba-cache"))
        first, _ = _cli(["run"], tmp, env)  # empty compile cache: compile included
        second, _ = _cli(["run"], tmp, env)
    summary = json.loads(out)
    sim_s = sum(t["time_s"] for t in summary["methods"]["proposed"]["trials"])
    return {
        "mc_jobs2_trials": trials,
        "mc_jobs2_wall_s": wall,
        "mc_jobs2_vehicle_seconds": sim_s,
        "mc_jobs2_vehicle_seconds_per_second": sim_s / wall,
        "mc_jobs2_peak_rss_mb": peak_mb,
        "first_run_wall_s": first,
        "default_run_wall_s": second,
    }


def bench_dask(trials: int) -> dict:
    """The full-route Monte Carlo of :func:`bench_cli` through ``--scheduler`` on a local
    Dask cluster of two single-threaded worker processes on 127.0.0.1."""
    try:
        from distributed import LocalCluster
    except ImportError:
        return {"mc_dask_vehicle_seconds_per_second": None}
    kw = dict(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1")
    with LocalCluster(**kw, dashboard_address=None) as cluster:
        with tempfile.TemporaryDirectory() as tmp:
            args = ["run", "vineyard", "--trials", str(trials), "--methods", "proposed"]
            args += ["--series", "0", "--no-plots", "--json", "--out", "mc"]
            args += ["--scheduler", cluster.scheduler_address]
            wall, out = _cli(args, tmp, dict(os.environ))
    summary = json.loads(out)
    sim_s = sum(t["time_s"] for t in summary["methods"]["proposed"]["trials"])
    return {"mc_dask_wall_s": wall, "mc_dask_vehicle_seconds_per_second": sim_s / wall}


def main() -> None:
    ap = argparse.ArgumentParser(description="orchardnav speed benchmarks")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    a = ap.parse_args()
    q = a.quick
    try:
        from orchardnav.kernels import backend

        kernels = backend()
    except ImportError:  # a checkout before the compiled kernels
        kernels = "numpy (no kernels package)"
    res: dict = {"kernels": kernels}
    res.update(bench_imm(200 if q else 1000))
    res.update(bench_projection(20 if q else 100))
    res.update(bench_cycle(400 if q else 2000))
    res.update(bench_help())
    res.update(bench_mc(100 if q else 500, 30.0 if q else 60.0))
    res.update(bench_cli(100 if q else 1000))
    res.update(bench_dask(100 if q else 1000))
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k:48s} {v}")


if __name__ == "__main__":
    main()
