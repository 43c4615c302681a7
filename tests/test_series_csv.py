"""io.series_csv: the series CSV files written by a worker process are the files written
here, values round-trip to 10 significant digits (17: exactly), gzip files hold the same
text, rows are every k-th recorded sample, and a worker's error reaches the caller."""

from __future__ import annotations

import gzip
import os

import numpy as np
import pytest

from orchardnav.errors import UserError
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
        assert np.array_equal(np.isnan(back), np.isnan(values))
        np.testing.assert_allclose(back, values, rtol=5e-10, atol=0)  # 10 digits
        assert not np.array_equal(back[:, 1], values[:, 1])  # rounded: not 17 digits


def test_17_digits_round_trip_exactly_and_gzip_holds_the_same_text(tmp_path):
    ((_, header, values),) = _jobs(tmp_path, 1)
    sc.write_csv(str(tmp_path / "a.csv"), header, values, digits=17)
    back = np.loadtxt(tmp_path / "a.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back, values)  # exact, NaN where NaN
    for digits in (17, sc.DIGITS):
        sc.write_csv(str(tmp_path / "p.csv"), header, values, digits=digits)
        sc.write_csv(str(tmp_path / "z.csv.gz"), header, values, digits=digits)
        plain, zipped = (tmp_path / "p.csv").read_bytes(), (tmp_path / "z.csv.gz").read_bytes()
        assert gzip.decompress(zipped) == plain and len(zipped) < len(plain) / 2
        sc.write_csv(str(tmp_path / "again.csv.gz"), header, values, digits=digits)
        assert (tmp_path / "again.csv.gz").read_bytes() == zipped  # no time stamp nor name


@pytest.mark.parametrize(
    ("rate", "every"), [(20.0, 1), (10.0, 2), (20 / 3, 3), (6.667, 3), (1.0, 20)]
)
def test_a_series_rate_is_the_control_rate_over_a_whole_number(rate, every):
    assert sc.series_every(20.0, rate) == every


@pytest.mark.parametrize("rate", [7.0, 30.0, 6.6, 0.0, -10.0, float("nan"), float("inf"), 1e-320])
def test_other_series_rates_are_refused_in_one_line(rate):
    with pytest.raises(UserError, match=r"^--series-rate \S+: give the control rate 20 Hz") as e:
        sc.series_every(20.0, rate)
    assert "\n" not in str(e.value) and "20, 10, 6.667, 5, 4" in str(e.value)


def test_series_formats():
    assert [sc.check_format(f) for f in sc.FORMATS] == ["csv", "csv.gz"]
    with pytest.raises(UserError) as e:
        sc.check_format("zip")
    assert str(e.value) == "--series-format zip: give one of csv, csv.gz"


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


@pytest.mark.parametrize("digits", [17, sc.DIGITS])
@pytest.mark.parametrize("shape", [(0, 4), (1, 1), (300, 47), (513, 3)])
def test_the_files_are_the_bytes_of_numpy_savetxt(tmp_path, shape, digits):
    """write_csv's blocks of rows give np.savetxt's file byte for byte: NaN, infinities,
    -0.0, integers, tiny and huge values, any number of rows around the block size."""
    rng = np.random.default_rng(6)
    v = rng.normal(size=shape) * 10.0 ** rng.integers(-300, 300, size=shape)
    flat = v.reshape(-1)
    for i, special in enumerate([np.nan, np.inf, -np.inf, -0.0, 4.0, -1.0, 0.1, 1e-320]):
        if i < flat.size:
            flat[i * 7 % flat.size] = special
    header = ",".join(f"c{j}" for j in range(shape[1]))
    sc.write_csv(str(tmp_path / "a.csv"), header, v, digits=digits)
    fmt = f"%.{digits}g"
    np.savetxt(tmp_path / "b.csv", v, delimiter=",", header=header, comments="", fmt=fmt)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


@pytest.fixture(scope="module")
def short_run():
    """3 s of the vineyard, proposed and baseline, seeds 0-2, series of trials 0 and 2."""
    import dataclasses

    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    scn = load_scenario("vineyard")
    scn = dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=3.0))
    return run_closed_loop(scn, get_methods(["proposed", "baseline"]), [0, 1, 2], record={0, 2})


def test_a_series_at_a_lower_rate_is_every_kth_recorded_row_from_the_first(short_run):
    ser = short_run.runs["proposed"].series[0]
    header, full = ser.csv_table()
    assert full.shape[0] == 60  # 3 s at 20 Hz
    for every in (1, 2, 3, 7, 60, 100):
        h, part = ser.csv_table(every)
        assert h == header and part.shape == (-(-60 // every), full.shape[1])
        np.testing.assert_array_equal(part, full[::every])  # the samples, none interpolated
    # at the GNSS rate (10 Hz: every 2nd control period) every fix is kept, rows 0, 2, ...
    fix = full[:, header.split(",").index("fix")]
    assert fix[0] >= 0 and np.all(fix[1::2] == -1) and np.all(fix[::2] >= 0)


@pytest.mark.parametrize(("every", "fmt"), [(1, "csv"), (2, "csv.gz")])
def test_series_written_early_are_not_written_again_and_are_the_same_bytes(
    tmp_path, short_run, every, fmt
):
    """``cli.sim.SeriesFiles``: the files of a share written while waiting are skipped by
    ``write_outputs``; every file has the bytes of a run that wrote them all at the end."""
    import dataclasses

    from orchardnav.cli.sim import SeriesFiles, write_outputs

    res = short_run
    early = dataclasses.replace(res, runs={"proposed": res.runs["proposed"]})
    files = SeriesFiles(tmp_path / "a", every, fmt)
    for step in files.steps(early):
        step()
    names = [f"proposed_trial{n}.{fmt}" for n in (0, 2)]
    assert sorted(p.name for p in files.done) == names
    mark = tmp_path / "a" / "series" / names[1]
    kept = mark.read_bytes()
    mark.write_bytes(b"written early\n")  # write_outputs must leave it
    out_a = write_outputs(res, {}, tmp_path / "a", plots=False, files=files)
    files_b = SeriesFiles(tmp_path / "b", every, fmt)
    out_b = write_outputs(res, {}, tmp_path / "b", plots=False, files=files_b)
    assert mark.read_bytes() == b"written early\n"
    mark.write_bytes(kept)
    assert [p.name for p in out_a] == [p.name for p in out_b] and len(out_a) == 5
    for pa, pb in zip(out_a, out_b, strict=True):
        assert pa.read_bytes() == pb.read_bytes(), pa.name
    header, values = res.runs["baseline"].series[2].csv_table(every)
    text = (tmp_path / "b" / "series" / f"baseline_trial2.{fmt}").read_bytes()
    lines = (gzip.decompress(text) if fmt.endswith("gz") else text).decode().splitlines()
    assert lines[0] == header and len(lines) == 1 + -(-60 // every)
    back = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    np.testing.assert_allclose(back, values, rtol=5e-10, atol=0)
