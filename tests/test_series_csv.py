"""io.series_csv: the series CSV files written by a worker process are the files written
here, values round-trip exactly, and a worker's error reaches the caller."""

from __future__ import annotations

import os

import numpy as np
import pytest

from orchardnav.io import series_csv as sc


def _jobs(directory, k: int) -> list[sc.Job]:
    rng = np.random.default_rng(5)
    out = []
    for i in range(k):
        v = rng.normal(size=(200, 7))
        v[::9, 3] = np.nan
        v[:, 0] = np.arange(200) * 0.05  # time stamps with binary-inexact values
        out.append((str(directory / f"s{i}.csv"), "t,a,b,c,d,e,f", v))
    return out


def test_a_worker_writes_the_files_written_here_and_they_round_trip(tmp_path):
    here, there = tmp_path / "here", tmp_path / "worker"
    here.mkdir()
    there.mkdir()
    sc.start(_jobs(here, 6), background=False).wait()
    pending = sc.start(_jobs(there, 6), background=True)
    if (os.cpu_count() or 1) > 1:  # handed to the worker, a task per file
        assert len(pending._tasks) == 6
    pending.wait()
    for path, header, values in _jobs(here, 6):
        name = path.rsplit("/", 1)[-1]
        assert (there / name).read_bytes() == (here / name).read_bytes()
        lines = (here / name).read_text().splitlines()
        assert lines[0] == header and len(lines) == 201
        back = np.loadtxt(here / name, delimiter=",", skiprows=1)
        np.testing.assert_array_equal(back, values)  # %.17g: exact, NaN where NaN


def test_few_files_are_written_at_once(tmp_path):
    jobs = _jobs(tmp_path, sc.MIN_BACKGROUND - 1)
    sc.start(jobs, background=True)  # not waited for: below the worker's threshold
    assert all((tmp_path / f"s{i}.csv").is_file() for i in range(len(jobs)))


def test_a_worker_error_is_raised_by_wait(tmp_path):
    jobs = _jobs(tmp_path / "missing", 6)  # the directory does not exist
    pending = sc.start(jobs, background=True)
    with pytest.raises(OSError):
        pending.wait()
    pending.wait()  # once raised, nothing is left to wait for


@pytest.mark.parametrize("shape", [(0, 4), (1, 1), (300, 47), (513, 3)])
def test_the_files_are_the_bytes_of_numpy_savetxt(tmp_path, shape):
    """write_csv's blocks of rows give np.savetxt's file byte for byte: NaN, infinities,
    -0.0, integers, tiny and huge values, any number of rows around the block size."""
    rng = np.random.default_rng(6)
    v = rng.normal(size=shape) * 10.0 ** rng.integers(-300, 300, size=shape)
    flat = v.reshape(-1)
    for i, special in enumerate([np.nan, np.inf, -np.inf, -0.0, 4.0, -1.0, 0.1, 1e-320]):
        if i < flat.size:
            flat[i * 7 % flat.size] = special
    header = ",".join(f"c{j}" for j in range(shape[1]))
    sc.write_csv(str(tmp_path / "a.csv"), header, v)
    np.savetxt(tmp_path / "b.csv", v, delimiter=",", header=header, comments="", fmt="%.17g")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_series_written_early_are_not_written_again_and_are_the_same_bytes(tmp_path):
    """``cli_sim.SeriesFiles``: the files of a share written while waiting are skipped by
    ``write_outputs``; every file has the bytes of a run that wrote them all at the end."""
    import dataclasses

    from orchardnav.cli_sim import SeriesFiles, write_outputs
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    scn = load_scenario("vineyard")
    scn = dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=3.0))
    res = run_closed_loop(scn, get_methods(["proposed", "baseline"]), [0, 1, 2], record={0, 2})
    early = dataclasses.replace(res, runs={"proposed": res.runs["proposed"]})
    files = SeriesFiles(tmp_path / "a")
    for step in files.steps(early):
        step()
    assert sorted(p.name for p in files.done) == ["proposed_trial0.csv", "proposed_trial2.csv"]
    mark = tmp_path / "a" / "series" / "proposed_trial2.csv"
    kept = mark.read_bytes()
    mark.write_bytes(b"written early\n")  # write_outputs must leave it
    out_a = write_outputs(res, {}, tmp_path / "a", plots=False, files=files)
    out_b = write_outputs(res, {}, tmp_path / "b", plots=False)
    assert mark.read_bytes() == b"written early\n"
    mark.write_bytes(kept)
    assert [p.name for p in out_a] == [p.name for p in out_b] and len(out_a) == 5
    for pa, pb in zip(out_a, out_b, strict=True):
        assert pa.read_bytes() == pb.read_bytes(), pa.name
