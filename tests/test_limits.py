"""Hostile sizes (issue 18): every case runs the CLI in a subprocess under a 2 GB address-space
cap and a time cap, and must finish or refuse with one line naming the field and the limit
(exit 2) — never a traceback, a MemoryError or a kill. The large sizes are measured by
``benchmarks/limits.py``; here small sizes check that the work grows linearly."""

from __future__ import annotations

import functools
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from orchardnav import limits
from orchardnav.errors import UserError
from orchardnav.paths import routes

CAP_BYTES = 2 * 2**30
CLI = [sys.executable, "-m", "orchardnav"]


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (CAP_BYTES, CAP_BYTES))


def run_capped(args: list[str], cwd: Path, timeout: float = 20.0, env: dict | None = None):
    """Run the CLI under the memory cap; returns (returncode, stdout, stderr, seconds)."""
    t0 = time.perf_counter()
    p = subprocess.run(
        [*CLI, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_cap,
        env={**os.environ, "COLUMNS": "200", **(env or {})},
    )
    return p.returncode, p.stdout, p.stderr, time.perf_counter() - t0


def assert_refused(rc: int, err: str, *words: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err and "MemoryError" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for w in words:
        assert w in lines[0], (w, lines[0])


def straight_toml(length: str, duration: float = 120.0) -> str:
    return f'[route]\nkind = "straight"\nlength = {length}\n\n[sim]\nduration = {duration}\n'


# ----------------------------------------------------------------------------- the cases
@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--rows", "100000", "--length", "100"], ["--rows", "100000", "limit 1000 rows"]),
        (["--rows", "2000", "--length", "100"], ["--rows", "2000", "limit 1000 rows"]),
        (["--rows", "4", "--length", "100000"], ["--length", "100000 m", "limit 2 km"]),
        (["--rows", "450", "--length", "150"], ["route length", "limit 50 km"]),
        (["--rows", "4", "--length", "100", "--ds", "1e-6"], ["samples", "limit 2e6"]),
    ],
    ids=["rows-1e5", "rows-2000", "length-1e5", "route-over-50km", "ds-tiny"],
)
def test_route_generate_hostile_sizes_are_refused_in_seconds(tmp_path, args, words):
    rc, _, err, dt = run_capped(
        ["route", "generate", *args, "--spacing", "3.75", "--r-min", "2.5", "--out", "rg"],
        tmp_path,
    )
    assert_refused(rc, err, *words)
    assert dt < 10.0
    assert not (tmp_path / "rg.csv").exists()


@pytest.mark.parametrize(
    ("toml", "words"),
    [
        (straight_toml("1e7"), ["route.length: 1e7 m is above the limit 50 km"]),
        (straight_toml("2e5"), ["route.length", "limit 50 km"]),
        (straight_toml("130.0", duration=1e9), ["sim.duration", "limit 2 h"]),
        ('[route]\nkind = "rows"\nn_rows = 5000\n', ["route.n_rows", "limit 1000 rows"]),
        ('[route]\nkind = "circle"\nradius = 1e6\n', ["route (radius, laps)", "limit 50 km"]),
    ],
    ids=["straight-1e7", "straight-2e5", "duration-1e9", "rows-5000", "circle-huge"],
)
def test_scenario_hostile_sizes_are_refused_naming_the_file_and_field(tmp_path, toml, words):
    (tmp_path / "scenario.toml").write_text(toml)
    rc, _, err, dt = run_capped(["run", "scenario.toml", "--out", "o"], tmp_path)
    assert_refused(rc, err, "scenario.toml: ", *words)
    assert dt < 10.0


def test_run_trials_times_duration_is_refused(tmp_path):
    rc, _, err, dt = run_capped(["run", "vineyard", "--trials", "100000"], tmp_path)
    assert_refused(rc, err, "--trials x methods x simulated time", "limit 2e7 vehicle-s")
    assert dt < 10.0


def test_limit_override_by_environment(tmp_path):
    (tmp_path / "s.toml").write_text(straight_toml("60000.0"))
    rc, _, err, _ = run_capped(["run", "s.toml"], tmp_path)
    assert_refused(rc, err, "limit 50 km", "ORCHARDNAV_LIMIT_PATH_LENGTH_M")
    env = {"ORCHARDNAV_LIMIT_PATH_LENGTH_M": "nope"}
    rc, _, err, _ = run_capped(["run", "s.toml"], tmp_path, env=env)
    assert_refused(rc, err, "ORCHARDNAV_LIMIT_PATH_LENGTH_M='nope'", "not a number")


def test_route_fit_refuses_too_many_waypoints_before_parsing(tmp_path):
    n = limits.WAYPOINTS.default + 1
    xs = np.arange(n, dtype=float) * 0.1
    (tmp_path / "wp.csv").write_text("x,y\n" + "\n".join(f"{x:.1f},0" for x in xs) + "\n")
    rc, _, err, dt = run_capped(["route", "fit", "wp.csv", "--out", "f"], tmp_path)
    assert_refused(rc, err, "wp.csv", "waypoints", "limit 200000 waypoints")
    assert dt < 10.0


def test_csv_with_1e5_columns_is_refused(tmp_path):
    header = ",".join(["x", "y"] + [f"c{i}" for i in range(100_000)])
    row = ",".join(["0", "0"] + ["1"] * 100_000)
    (tmp_path / "wide.csv").write_text(f"{header}\n{row}\n{row}\n")
    for args in (["route", "fit", "wide.csv", "--out", "f"], ["inspect", "wide.csv"]):
        rc, _, err, dt = run_capped(args, tmp_path)
        assert_refused(rc, err, "wide.csv", "header", "limit 1000 columns")
        assert dt < 10.0


def test_deeply_nested_geojson_is_one_error_line(tmp_path):
    depth = 200_000
    (tmp_path / "deep.geojson").write_text('{"type": "Feature", "geometry": ' + "[" * depth)
    rc, _, err, dt = run_capped(["route", "fit", "deep.geojson", "--out", "f"], tmp_path)
    assert_refused(rc, err, "deep.geojson", "nested too deeply")
    assert dt < 10.0


def test_oversized_log_is_refused_before_reading(tmp_path):
    f = tmp_path / "big.nmea"
    with f.open("wb") as fh:  # sparse: no disk, no read
        fh.truncate(limits.LOG_FILE.default + 1)
    rc, _, err, dt = run_capped(["inspect", "big.nmea"], tmp_path)
    assert_refused(rc, err, "big.nmea", "file size", "limit 128 MiB")
    assert dt < 10.0


def test_bag_of_many_tiny_messages_finishes_under_the_cap(tmp_path):
    from orchardnav.io.bagwriter import BagWriter

    with BagWriter(tmp_path / "tiny.mcap") as bw:
        for i in range(20_000):
            bw.navsatfix(i * 0.01, 48.0 + 1e-8 * i, 11.0, 500.0, 4, sigma=0.02)
    rc, out, err, _ = run_capped(["inspect", "tiny.mcap", "--json"], tmp_path, timeout=60)
    assert rc == 0, err
    assert json.loads(out)["epochs"] == 20_000


@pytest.mark.slow
def test_longest_allowed_route_generate_completes_under_the_cap(tmp_path):
    # 390 rows x 100 m: about 49 km, just inside the path limit
    args = ["--rows", "390", "--length", "100", "--spacing", "3.75", "--r-min", "2.5"]
    rc, _, err, _ = run_capped(
        ["route", "generate", *args, "--out", "rg"],
        tmp_path,
        timeout=60,
    )
    assert rc == 0, err
    assert "Traceback" not in err
    assert (tmp_path / "rg.csv").stat().st_size > 50e6


# ----------------------------------------------------------------------------- linear growth
def _child_cost(code: str) -> tuple[float, float]:
    """(seconds, peak RSS MB) of a fresh interpreter running ``code``."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-c", code], preexec_fn=_cap)
    _, status, ru = os.wait4(p.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    return time.perf_counter() - t0, ru.ru_maxrss / 1024.0


def _measure_in_child(setup: str, stmt: str) -> tuple[float, float]:
    """(best seconds, tracemalloc peak MB) of ``stmt`` in a fresh capped interpreter."""
    code = (
        f"import json, time, tracemalloc\n{setup}\n"
        "best = 1e9\n"
        "for _ in range(3):\n"
        "    t0 = time.perf_counter()\n"
        f"    {stmt}\n"
        "    best = min(best, time.perf_counter() - t0)\n"
        "tracemalloc.start()\n"
        f"{stmt}\n"
        "print(json.dumps([best, tracemalloc.get_traced_memory()[1] / 1e6]))\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, preexec_fn=_cap
    )
    assert p.returncode == 0, p.stderr
    t, m = json.loads(p.stdout)
    return t, m


def test_route_generation_time_and_memory_grow_linearly_with_rows():
    setup = "from orchardnav.paths.routes import row_route"
    t1, m1 = _measure_in_child(setup, "p = row_route(n_rows=40)")
    t2, m2 = _measure_in_child(setup, "p = row_route(n_rows=320)")  # 8x the rows
    # linear: 8x; the old generator was quadratic (64x)
    assert t2 < 16.0 * t1, (t1, t2)
    assert m2 < 12.0 * m1, (m1, m2)


def test_chunked_route_sampling_is_identical_to_one_pass():
    ref = routes.row_route(n_rows=3, row_length=6.0, spacing=3.0)
    for chunk in (1, 3, 64, 997):
        orig = routes._chain
        routes._chain = functools.partial(orig, chunk=chunk)
        try:
            p = routes.row_route(n_rows=3, row_length=6.0, spacing=3.0)
        finally:
            routes._chain = orig
        for a in ("s", "x", "y", "heading", "curvature", "segment"):
            np.testing.assert_array_equal(getattr(p, a), getattr(ref, a))


def test_straight_path_memory_is_a_few_mb_per_km():
    code = (
        "from orchardnav.paths.routes import straight_route\n"
        "import numpy as np\n"
        "p = straight_route({L})\n"
        "p.project(np.ones(6), np.zeros(6), np.zeros(6), s_guess=np.ones(6))\n"
    )
    _, m_small = _child_cost(code.format(L=130.0))
    _, m_big = _child_cost(code.format(L=20_000.0))
    assert (m_big - m_small) / 20.0 < 5.0  # MB per km (was 13 MB/km)


def test_check_message_is_one_line_with_field_value_and_limit():
    with pytest.raises(UserError) as exc:
        limits.check(1e7, limits.PATH_LENGTH, "route.length", "scenario.toml")
    assert str(exc.value).startswith("scenario.toml: route.length: 1e7 m is above the limit 50 km")
    limits.check(50_000, limits.PATH_LENGTH, "route.length")  # at the limit: allowed


def test_route_length_formula_matches_the_generator():
    for args in [(4, 100, 3.75, 2.5, 5, 5, 5), (3, 50, 6, 2.5, 5, 0, 2), (1, 10, 3, 2.5, 0, 0, 0)]:
        p = routes.row_route(*args)
        assert limits.route_length(*args) == pytest.approx(p.length, rel=1e-6)
