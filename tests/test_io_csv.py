"""CSV reader and the GnssLog record itself (to_csv round trip, select, datum, to_enu)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchardnav.errors import UserError
from orchardnav.geometry.frames import enu_to_geodetic
from orchardnav.io.csvlog import read_csv
from orchardnav.io.detect import detect_format, read_log
from orchardnav.io.nmea import read_nmea
from orchardnav.io.record import GnssLog
from orchardnav.sensors.fix import FixType

LAT0, LON0, H0 = 48.7733478, 8.9120819, 466.7


def make_log(n: int = 6) -> GnssLog:
    e = np.linspace(0.0, 5.0, n)
    nn = np.linspace(0.0, -2.0, n)
    lat, lon, h = enu_to_geodetic(e, nn, np.zeros(n), LAT0, LON0, H0)
    fix = np.array([FixType.SINGLE, FixType.RTK_FIXED] + [FixType.RTK_FLOAT] * (n - 2))
    return GnssLog.from_columns(
        1.7e9 + 0.1 * np.arange(n),
        lat=lat,
        lon=lon,
        height=h,
        fix=fix,
        h_acc=np.full(n, 0.02),
        heading=np.linspace(-3.0, 3.0, n),
        n_sats=np.arange(n) + 10,
        hdop=np.full(n, 0.7),
        source="synthetic",
    )


# ---------------------------------------------------------------------- record
def test_record_basics():
    log = make_log()
    assert len(log) == 6
    with pytest.raises(ValueError, match="read-only"):
        log.lat[0] = 0.0
    assert np.isnan(log.heading_acc).all() and log.x is None and log.speed is None
    sub = log.select(log.fix == FixType.RTK_FLOAT)
    assert len(sub) == 4 and sub.source == "synthetic"
    assert len(log.select([0, 2])) == 2
    with pytest.raises(ValueError, match="shape"):
        GnssLog.from_columns([0.0, 1.0], lat=[1.0])
    with pytest.raises(ValueError, match="FixType"):
        GnssLog.from_columns([0.0], fix=[7])


def test_datum_is_first_fixed_epoch_and_to_enu():
    log = make_log()
    lat0, lon0, h0 = log.datum()
    assert (lat0, lon0, h0) == (log.lat[1], log.lon[1], log.height[1])
    e, n, u = log.to_enu()
    assert e[1] == pytest.approx(0.0, abs=1e-9) and n[1] == pytest.approx(0.0, abs=1e-9)
    e, n, u = log.to_enu(LAT0, LON0, H0)
    np.testing.assert_allclose(e, np.linspace(0, 5, 6), atol=1e-6)
    np.testing.assert_allclose(n, np.linspace(0, -2, 6), atol=1e-6)
    np.testing.assert_allclose(u, 0.0, atol=1e-6)


def test_to_enu_without_height_keeps_horizontal():
    log = make_log()
    no_h = GnssLog.from_columns(log.t, lat=log.lat, lon=log.lon, fix=log.fix)
    e, _, u = no_h.to_enu(LAT0, LON0, H0)
    np.testing.assert_allclose(e, np.linspace(0, 5, 6), atol=1e-4)
    assert np.isnan(u).all()


def test_datum_without_position():
    log = GnssLog.from_columns([0.0, 1.0], source="empty.nmea")
    with pytest.raises(UserError, match=r"empty\.nmea: no geodetic position"):
        log.datum()


def test_summary_keys():
    s = make_log().summary()
    for key in (
        "epochs",
        "fix_types",
        "heading_epochs",
        "rate_hz",
        "time_span_s",
        "bad_lines",
        "source",
    ):
        assert key in s
    assert s["fix_types"] == {"rtk_fixed": 1, "rtk_float": 4, "dgps": 0, "single": 1, "none": 0}
    assert s["rate_hz"] == pytest.approx(10.0, rel=1e-5)
    assert s["time_span_s"] == pytest.approx(0.5, abs=1e-5)


def test_to_csv_round_trip(tmp_path):
    log = make_log()
    path = log.to_csv(tmp_path / "out.csv")
    back = read_csv(path, time_base="unix")
    for name, arr in log.columns().items():
        np.testing.assert_array_equal(getattr(back, name), arr, err_msg=name)
    assert back.bad_lines == 0
    assert detect_format(path) == "csv"


def test_to_csv_round_trip_real_log(tmp_path, gnss_file):
    log = read_nmea(gnss_file("gpsd-skytraq-px1172rh-dual-antenna.nmea"))
    back = read_log(log.to_csv(tmp_path / "sky.csv"))
    for name, arr in log.columns().items():
        np.testing.assert_array_equal(getattr(back, name), arr, err_msg=name)


# ---------------------------------------------------------------------- CSV reader
def test_column_mapping(tmp_path):
    p = tmp_path / "trial.csv"
    p.write_text(
        "# exported by a field logger\n"
        "time;latitude;longitude;alt;quality;yaw_deg\n"
        "10.0;48.1;8.1;400.0;rtk_fixed;90\n"
        "10.1;48.2;8.2;;FLOAT;180\n"
        "10.2;48.3;8.3;401.0;;\n"
    )
    cols = {
        "t": "time",
        "lat": "latitude",
        "lon": "longitude",
        "height": "alt",
        "fix": "quality",
        "heading": "yaw_deg",
    }
    log = read_csv(p, columns=cols, heading_unit="azimuth_deg")
    np.testing.assert_allclose(log.t, [10.0, 10.1, 10.2])
    np.testing.assert_allclose(log.lat, [48.1, 48.2, 48.3])
    assert np.isnan(log.height[1])
    assert log.fix.tolist() == [int(FixType.RTK_FIXED), int(FixType.RTK_FLOAT), int(FixType.SINGLE)]
    np.testing.assert_allclose(log.heading[:2], [0.0, -math.pi / 2], atol=1e-12)
    assert log.time_base == "as_given"


def test_missing_mapped_column_names_file_and_column(tmp_path):
    p = tmp_path / "trial.csv"
    p.write_text("time,lat,lon\n1,2,3\n")
    with pytest.raises(UserError, match=r"trial\.csv: no column 'latitude' \(mapped to 'lat'\)"):
        read_csv(p, columns={"t": "time", "lat": "latitude"})
    np.testing.assert_allclose(read_csv(p).t, [1.0])  # "time" is a known spelling of t
    r = tmp_path / "when.csv"
    r.write_text("when,lat,lon\n1,2,3\n")
    with pytest.raises(UserError, match=r"when\.csv: no time column \(tried t, time, "):
        read_csv(r)
    q = tmp_path / "noloc.csv"
    q.write_text("t,lat,speed\n1,2,3\n")
    with pytest.raises(UserError, match=r"noloc\.csv: no column 'lon'"):
        read_csv(q)
    with pytest.raises(UserError, match=r"unknown field\(s\) in the column mapping: latitude"):
        read_csv(p, columns={"latitude": "lat"})


def test_xy_columns(tmp_path):
    p = tmp_path / "enu.csv"
    p.write_text("t,x,y,fix\n0,0.0,0.0,4\n0.1,1.0,0.5,4\n0.2,2.0,1.0,3\n")
    log = read_csv(p)
    assert np.isnan(log.lat).all() and not log.has_geodetic
    assert log.x is not None and log.y is not None
    np.testing.assert_allclose(log.x, [0.0, 1.0, 2.0])
    _, n, _ = log.to_enu()
    np.testing.assert_allclose(n, [0.0, 0.5, 1.0])
    assert log.valid.all()
    assert len(read_log(p)) == 3
    with pytest.raises(UserError, match="no geodetic position"):
        log.datum()
    q = tmp_path / "half.csv"
    q.write_text("t,x\n0,1\n")
    with pytest.raises(UserError, match=r"half\.csv: no column 'y'"):
        read_csv(q)


def test_bad_rows_and_values_are_counted(tmp_path):
    p = tmp_path / "messy.csv"
    p.write_text(
        "t,lat,lon,fix,hdop\n"
        "0,48.0,8.0,4,0.5\n"
        "0.1,48.0\n"  # short row
        "x,48.0,8.0,4,0.5\n"  # bad time
        "0.3,48.0,8.0,4,abc\n"  # bad optional value -> NaN
        "0.4,48.0,8.0,9,0.5\n"  # bad fix code -> default? no: bad value -> NaN -> default
    )
    log = read_csv(p)
    assert len(log) == 3
    assert log.bad_lines == 2 and log.skipped["bad_row"] == 2
    assert log.skipped["bad_value:hdop"] == 1 and log.skipped["bad_value:fix"] == 1
    assert np.isnan(log.hdop[1])
    assert log.fix.tolist() == [4, 4, int(FixType.SINGLE)]


def test_gga_fix_codes_and_default_fix(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("t,lat,lon,q\n0,1,2,4\n1,1,2,5\n2,1,2,0\n")
    log = read_csv(p, columns={"fix": "q"}, fix_codes="gga")
    assert log.fix.tolist() == [int(FixType.RTK_FIXED), int(FixType.RTK_FLOAT), 0]
    q = tmp_path / "nofix.csv"
    q.write_text("t,lat,lon\n0,1,2\n1,,\n")
    log = read_csv(q, default_fix="rtk_fixed")
    assert log.fix.tolist() == [int(FixType.RTK_FIXED), int(FixType.NONE)]


def test_csv_detection_by_content_and_errors(tmp_path):
    p = tmp_path / "trial.txt"
    p.write_text("t\tlat\tlon\n0\t48\t8\n")
    assert detect_format(p) == "csv"
    assert len(read_log(p)) == 1
    e = tmp_path / "empty.csv"
    e.write_text("")
    with pytest.raises(UserError, match=r"empty\.csv: empty file"):
        read_log(e)
    h = tmp_path / "header_only.csv"
    h.write_text("t,lat,lon\n")
    with pytest.raises(UserError, match=r"header_only\.csv: no position fix"):
        read_log(h)
    with pytest.raises(UserError, match="do not apply to csv logs"):
        read_log(p, fix_topic="/fix")
