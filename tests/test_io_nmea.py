"""NMEA reader: real receiver logs (counts checked against an independent line scan),
synthetic sentences with correct checksums, and corrupted input."""

from __future__ import annotations

import calendar
import math
import re
from collections import Counter
from functools import reduce

import numpy as np
import pytest

from orchardnav.errors import UserError
from orchardnav.geometry.angles import wrap_angle
from orchardnav.io.detect import read_log
from orchardnav.io.nmea import HDOP_SIGMA_M, parse_nmea_bytes, read_nmea
from orchardnav.sensors.fix import FixType

TRIMBLE = "gpsd-trimble-nmea-rtk.nmea"
SKYTRAQ = "gpsd-skytraq-px1172rh-dual-antenna.nmea"
STATIC = "nmea_navsat_driver-static-rtk.nmea"


# ---------------------------------------------------------------------- helpers
def sentence(body: str) -> str:
    """'$' + body + '*HH' with the correct NMEA checksum."""
    cs = reduce(lambda a, c: a ^ ord(c), body, 0)
    return f"${body}*{cs:02X}"


def nmea_bytes(*bodies: str, eol: str = "\r\n") -> bytes:
    return "".join(sentence(b) + eol for b in bodies).encode("ascii")


_LINE = re.compile(r"^\$([A-Z]{2})([A-Z]{3}),([^*]*)\*([0-9A-F]{2})\s*$")


def scan(path, stype: str) -> list[list[str]]:
    """Independent scan: data fields of every intact sentence of one type (any talker)."""
    out = []
    for line in path.read_bytes().decode("latin-1").splitlines():
        m = _LINE.match(line)
        if not m or m.group(2) != stype:
            continue
        body = line[1 : line.index("*")]
        if reduce(lambda a, c: a ^ ord(c), body, 0) != int(m.group(4), 16):
            continue
        out.append(m.group(3).split(","))
    return out


def tod(s: str) -> float:
    return int(s[0:2]) * 3600 + int(s[2:4]) * 60 + float(s[4:])


def gga(
    t: str,
    q: int = 4,
    lat: str = "4846.4008666",
    lon: str = "00854.7249096",
    talker: str = "GN",
    hdop: str = "0.5",
) -> str:
    return f"{talker}GGA,{t},{lat},N,{lon},E,{q},12,{hdop},419.166,M,47.535,M,0.0,0000"


def rmc(t: str, date: str, mode: str = "R", status: str = "A") -> str:
    return f"GNRMC,{t},{status},4846.4008666,N,00854.7249096,E,0.011,,{date},,,{mode},V"


# ---------------------------------------------------------------------- real logs
def test_trimble_fix_counts_match_independent_scan(gnss_file):
    path = gnss_file(TRIMBLE)
    log = read_nmea(path)
    ggas = scan(path, "GGA")
    by_quality = Counter(int(f[5]) for f in ggas)
    # what an independent look at the file shows: quality 2 (DGPS) then 4 (RTK fixed)
    assert by_quality == {2: 104, 4: 18}
    s = log.summary()
    assert s["epochs"] == len(ggas) == 122
    assert s["fix_types"] == {
        "rtk_fixed": by_quality[4],
        "rtk_float": 0,
        "dgps": by_quality[2],
        "single": 0,
        "none": 0,
    }
    # first all DGPS, then all RTK fixed, in file order
    expected = [FixType.DGPS] * 104 + [FixType.RTK_FIXED] * 18
    assert log.fix.tolist() == [int(f) for f in expected]
    assert s["bad_lines"] == 0
    assert s["skipped"] == {"comment": 9}  # gpsd's '#' header lines


def test_trimble_time_rate_and_gap(gnss_file):
    path = gnss_file(TRIMBLE)
    log = read_nmea(path)
    times = [tod(f[0]) for f in scan(path, "GGA")]
    gaps = np.diff(times)
    s = log.summary()
    assert s["time_base"] == "unix"
    assert s["rate_hz"] == pytest.approx(10.0, rel=1e-4)
    assert s["time_span_s"] == pytest.approx(times[-1] - times[0], abs=1e-3)
    assert s["time_span_s"] == pytest.approx(641.9, abs=1e-3)
    assert s["max_gap_s"] == pytest.approx(gaps.max(), abs=1e-3)
    assert 629.0 < s["max_gap_s"] < 631.0  # the ~630 s gap between the two segments
    # date from RMC (180320) + time of day
    t0 = calendar.timegm((2020, 3, 18, 13, 28, 19)) + 0.6
    assert log.t[0] == pytest.approx(t0, abs=1e-6)
    assert s["start_utc"].startswith("2020-03-18T13:28:19.6")


def test_trimble_first_epoch_values(gnss_file):
    log = read_nmea(gnss_file(TRIMBLE))
    # $GNGGA,132819.60,4134.49795459,N,09345.03431408,W,2,10,0.9,278.161,M,-31.442,M,...
    assert log.lat[0] == pytest.approx(41 + 34.49795459 / 60, abs=1e-12)
    assert log.lon[0] == pytest.approx(-(93 + 45.03431408 / 60), abs=1e-12)
    assert log.height[0] == pytest.approx(278.161 - 31.442, abs=1e-9)  # ellipsoidal
    assert log.n_sats[0] == 10
    assert log.hdop[0] == pytest.approx(0.9)
    assert log.h_acc[0] == pytest.approx(0.9 * HDOP_SIGMA_M[FixType.DGPS])  # no GST
    assert np.isnan(log.heading).all() and np.isnan(log.heading_acc).all()
    assert log.speed is not None
    assert log.speed[0] == pytest.approx(0.148 * 1852 / 3600)


def test_skytraq_dual_antenna_float_and_heading(gnss_file):
    path = gnss_file(SKYTRAQ)
    log = read_nmea(path)
    ggas = scan(path, "GGA")
    assert {int(f[5]) for f in ggas} == {5}
    s = log.summary()
    assert s["epochs"] == len(ggas) == 9
    assert s["fix_types"]["rtk_float"] == 9
    assert sum(s["fix_types"].values()) == 9
    hdt = np.array([float(f[0]) for f in scan(path, "HDT")])
    assert hdt.size == 9
    # the data README says "244.2-244.7 deg" (rounded); the file holds 244.17 ... 244.67
    assert hdt.min() == pytest.approx(244.17) and hdt.max() == pytest.approx(244.67)
    assert s["heading_epochs"] == 9
    # THS and HDT agree in this log; the reader uses them converted to ENU yaw
    ths = np.array([float(f[0]) for f in scan(path, "THS")])
    np.testing.assert_allclose(ths, hdt)
    expected = wrap_angle(np.pi / 2 - np.radians(hdt))
    np.testing.assert_allclose(log.heading, expected, atol=1e-12)
    # numerically: 244.28 deg azimuth (WSW) is yaw -154.28 deg, i.e. pointing west-south-west
    assert hdt[0] == pytest.approx(244.28)
    assert log.heading[0] == pytest.approx(math.radians(90 - 244.28), abs=1e-12)
    assert -np.pi < log.heading.min() and log.heading.max() <= np.pi
    assert s["bad_lines"] == 0
    assert s["skipped"]["unused:GSV"] == 42 and s["skipped"]["unused:GSA"] == 36
    # date from RMC/ZDA 29 March 2022
    assert log.t[0] == pytest.approx(calendar.timegm((2022, 3, 29, 0, 38, 32)))
    assert s["rate_hz"] == pytest.approx(1.0)


def test_static_rtk_fixed_scatter(gnss_file):
    path = gnss_file(STATIC)
    log = read_nmea(path)
    s = log.summary()
    assert s["epochs"] == len(scan(path, "GGA")) == 120
    assert s["fix_types"]["rtk_fixed"] == 120
    assert s["rate_hz"] == pytest.approx(2.0)
    assert s["time_span_s"] == pytest.approx(59.5)
    e, n, u = log.to_enu(float(log.lat.mean()), float(log.lon.mean()), float(log.height.mean()))
    # Epoch-to-epoch jitter of a fixed RTK solution is millimetres (measured 1.3 / 1.1 mm);
    # 5 mm is well above that and far below the 1 cm per-axis sigma of the receiver model.
    assert np.diff(e).std() / np.sqrt(2) < 0.005
    assert np.diff(n).std() / np.sqrt(2) < 0.005
    # The antenna is not quite still: the solution creeps ~0.34 m in 60 s, and the
    # receiver's own RMC speed says the same (mean 7 mm/s vs 7 mm/s along the track).
    # A uniform drift at speed v over T has a 2-D std of v T / sqrt(12), which bounds the
    # scatter (measured 0.106 m horizontally: 0.080 m east, 0.070 m north).
    assert log.speed is not None
    v = float(np.nanmean(log.speed))
    path_rate = np.sum(np.hypot(np.diff(e), np.diff(n))) / s["time_span_s"]
    assert v == pytest.approx(path_rate, rel=0.25)
    std_h = float(np.sqrt(e.var() + n.var()))
    assert std_h < v * s["time_span_s"] / np.sqrt(12)
    assert e.std() < 0.10 and n.std() < 0.10
    assert u.std() < 0.05
    assert log.h_acc == pytest.approx(log.hdop * HDOP_SIGMA_M[FixType.RTK_FIXED])


def test_line_endings_do_not_matter(gnss_file):
    raw = gnss_file(STATIC).read_bytes()
    crlf = parse_nmea_bytes(raw)
    lf = parse_nmea_bytes(raw.replace(b"\r\n", b"\n"))
    cr = parse_nmea_bytes(raw.replace(b"\r\n", b"\r"))
    for other in (lf, cr):
        np.testing.assert_array_equal(other.t, crlf.t)
        np.testing.assert_array_equal(other.lat, crlf.lat)
        assert other.bad_lines == 0


# ---------------------------------------------------------------------- corrupted input
def _lines(gnss_file) -> list[bytes]:
    return gnss_file(STATIC).read_bytes().split(b"\r\n")


def _flip_checksum(line: bytes) -> bytes:
    head, cs = line.rsplit(b"*", 1)
    return head + b"*" + b"%02X" % (int(cs[:2], 16) ^ 0x5A)


def test_flipped_checksums_are_counted_and_skipped(gnss_file):
    lines = _lines(gnss_file)
    gga_idx = [i for i, ln in enumerate(lines) if ln.startswith(b"$GNGGA")]
    rng = np.random.default_rng(7)
    flipped = sorted(rng.choice(gga_idx, size=7, replace=False).tolist())
    for i in flipped:
        lines[i] = _flip_checksum(lines[i])
    log = parse_nmea_bytes(b"\r\n".join(lines))
    assert log.bad_lines == 7
    assert log.skipped["checksum"] == 7
    # the RMC of those epochs still gives the position and (mode R) the fix, not the height
    assert len(log) == 120
    assert int(np.count_nonzero(np.isnan(log.height))) == 7
    assert int(np.count_nonzero(np.isnan(log.hdop))) == 7
    assert (log.fix == FixType.RTK_FIXED).all()


def test_flipped_gga_and_rmc_lose_the_epoch(gnss_file):
    lines = _lines(gnss_file)
    # epoch k is lines 2k (RMC) and 2k+1 (GGA)
    for k in (3, 50, 99):
        lines[2 * k] = _flip_checksum(lines[2 * k])
        lines[2 * k + 1] = _flip_checksum(lines[2 * k + 1])
    log = parse_nmea_bytes(b"\r\n".join(lines))
    assert len(log) == 117
    assert log.bad_lines == 6


def test_truncated_lines(gnss_file):
    lines = _lines(gnss_file)
    rng = np.random.default_rng(11)
    cut = sorted(rng.choice(np.arange(1, 2 * 120, 2), size=5, replace=False).tolist())  # GGAs
    for i in cut:
        lines[i] = lines[i][: int(rng.integers(8, len(lines[i]) - 4))]
    data = b"\r\n".join(lines)
    data = data.rstrip(b"\r\n")[:-10]  # the last line (a GGA) is cut too, no end of line
    log = parse_nmea_bytes(data)
    assert log.skipped["no_checksum"] == 6
    assert log.bad_lines == 6
    assert len(log) == 120  # the RMC of each damaged epoch remains
    assert int(np.count_nonzero(np.isnan(log.height))) == 6


def test_random_binary_between_lines_loses_nothing(gnss_file):
    lines = _lines(gnss_file)
    rng = np.random.default_rng(2024)
    out: list[bytes] = []
    for i, ln in enumerate(lines):
        out.append(ln)
        if i % 17 == 5:
            out.append(
                rng.integers(0, 256, size=int(rng.integers(1, 80)), dtype=np.uint8).tobytes()
            )
    log = parse_nmea_bytes(b"\r\n".join(out))
    ref = read_nmea(gnss_file(STATIC))
    assert len(log) == 120
    np.testing.assert_array_equal(log.t, ref.t)
    np.testing.assert_array_equal(log.lat, ref.lat)
    np.testing.assert_array_equal(log.height, ref.height)
    assert log.bad_lines >= 1


def test_random_binary_inside_lines(gnss_file):
    lines = _lines(gnss_file)
    rng = np.random.default_rng(99)
    hit = sorted(rng.choice(np.arange(1, 2 * 120, 2), size=10, replace=False).tolist())  # GGAs
    for i in hit:
        junk = rng.integers(0, 256, size=int(rng.integers(1, 40)), dtype=np.uint8).tobytes()
        pos = int(rng.integers(1, len(lines[i]) - 1))
        lines[i] = lines[i][:pos] + junk + lines[i][pos:]
    log = parse_nmea_bytes(b"\r\n".join(lines))
    assert len(log) == 120
    assert int(np.count_nonzero(np.isnan(log.height))) == 10
    assert log.bad_lines >= 10


def test_non_utf8_and_nul_bytes_never_raise():
    good = nmea_bytes(gga("120000.00"), rmc("120000.00", "010524"))
    data = b"\xff\xfe\x00garbage\x80\r\n" + good + b"$GNGGA,\xe9\xe8*00\r\n\x00\x00"
    log = parse_nmea_bytes(data)
    assert len(log) == 1
    assert log.skipped["not_nmea"] >= 1
    assert log.skipped["non_ascii"] == 1


def test_empty_input():
    log = parse_nmea_bytes(b"")
    assert len(log) == 0
    s = log.summary()
    assert s["epochs"] == 0 and s["rate_hz"] is None
    assert set(s["fix_types"]) == {"rtk_fixed", "rtk_float", "dgps", "single", "none"}


def test_no_fix_at_all_is_a_user_error(tmp_path):
    path = tmp_path / "nofix.nmea"
    path.write_bytes(nmea_bytes(*(f"GPGGA,1200{s:02d}.00,,,,,0,00,99.9,,M,,M,," for s in range(5))))
    log = read_nmea(path)
    assert len(log) == 5 and (log.fix == FixType.NONE).all()
    with pytest.raises(UserError, match=r"nofix\.nmea: no position fix"):
        read_log(path)


@pytest.mark.parametrize(
    "content",
    [b"", b"\x00" * 100, bytes(np.random.default_rng(5).integers(0, 256, 5000, dtype=np.uint8))],
)
def test_read_log_bad_files_are_user_errors(tmp_path, content):
    path = tmp_path / "bad.log"
    path.write_bytes(content)
    with pytest.raises(UserError, match=r"bad\.log"):
        read_log(path)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(UserError, match="no such file"):
        read_nmea(tmp_path / "nope.nmea")
    with pytest.raises(UserError, match="directory"):
        read_nmea(tmp_path)
    with pytest.raises(UserError, match="no such file"):
        read_log(tmp_path / "nope.nmea")


def test_invalid_fields_are_bad_not_fatal():
    data = nmea_bytes(
        gga("120000.00", lat="48xx.1"),  # not a number
        gga("120000.50", lat="4877.0000"),  # 77 minutes
        "GNGGA,126100.00,4846.4,N,00854.7,E,4,12,0.5,1,M,1,M,,",  # 61 minutes
        gga("120001.00"),
    )
    log = parse_nmea_bytes(data)
    assert len(log) == 1
    assert log.skipped["bad_field"] == 3 and log.bad_lines == 3


# ---------------------------------------------------------------------- synthetic sentences
def test_midnight_and_new_year_crossing_with_dates():
    stamps = [
        ("235959.00", "311223"),
        ("235959.50", "311223"),
        ("000000.00", "010124"),
        ("000000.50", "010124"),
    ]
    bodies = []
    for t, d in stamps:
        bodies += [rmc(t, d), gga(t)]
    log = parse_nmea_bytes(nmea_bytes(*bodies))
    t0 = calendar.timegm((2023, 12, 31, 23, 59, 59))
    np.testing.assert_allclose(log.t, t0 + np.array([0.0, 0.5, 1.0, 1.5]))
    assert log.time_base == "unix"
    assert log.summary()["rate_hz"] == pytest.approx(2.0)


def test_midnight_crossing_date_only_before_midnight():
    bodies = [
        rmc("235959.00", "280224"),
        gga("235959.00"),
        gga("235959.50"),
        gga("000000.00"),
        gga("000000.50"),
    ]
    log = parse_nmea_bytes(nmea_bytes(*bodies))
    t0 = calendar.timegm((2024, 2, 28, 23, 59, 59))
    np.testing.assert_allclose(log.t, t0 + np.array([0.0, 0.5, 1.0, 1.5]))


def test_midnight_crossing_without_date():
    log = parse_nmea_bytes(nmea_bytes(*(gga(t) for t in ("235959.5", "000000.0", "000000.5"))))
    assert log.time_base == "time_of_day"
    np.testing.assert_allclose(log.t, [86399.5, 86400.0, 86400.5])


def test_late_sentence_from_before_midnight_goes_to_its_epoch():
    bodies = [
        gga("235959.50"),
        gga("000000.00"),
        "GNGST,235959.50,0.02,0.01,0.01,0,0.012,0.009,0.02",
    ]
    log = parse_nmea_bytes(nmea_bytes(*bodies))
    assert len(log) == 2
    np.testing.assert_allclose(log.t, [86399.5, 86400.0])
    assert log.h_acc[0] == pytest.approx(math.hypot(0.012, 0.009))
    assert log.h_acc[1] == pytest.approx(0.5 * HDOP_SIGMA_M[FixType.RTK_FIXED])


@pytest.mark.parametrize("talker", ["GP", "GN", "GL", "GA", "GB", "GQ"])
def test_any_talker(talker):
    log = parse_nmea_bytes(nmea_bytes(gga("101010.00", talker=talker, q=5)))
    assert len(log) == 1 and log.fix[0] == FixType.RTK_FLOAT


@pytest.mark.parametrize(
    ("quality", "fix"),
    [
        (0, FixType.NONE),
        (1, FixType.SINGLE),
        (2, FixType.DGPS),
        (4, FixType.RTK_FIXED),
        (5, FixType.RTK_FLOAT),
        (6, FixType.NONE),
    ],
)
def test_gga_quality_mapping(quality, fix):
    log = parse_nmea_bytes(nmea_bytes(gga("101010.00", q=quality)))
    assert log.fix.tolist() == [int(fix)]


def test_gst_sets_h_acc():
    bodies = [gga("120000.00"), "GPGST,120000.00,0.02,0.015,0.01,30,0.012,0.009,0.02"]
    log = parse_nmea_bytes(nmea_bytes(*bodies))
    assert log.h_acc[0] == pytest.approx(0.015)


def test_rmc_only_epochs_and_modes():
    bodies = [
        rmc("120000.00", "010524", mode="R"),
        rmc("120001.00", "010524", mode="F"),
        rmc("120002.00", "010524", mode="D"),
        rmc("120003.00", "010524", mode="A"),
        rmc("120004.00", "010524", mode="E"),
        rmc("120005.00", "010524", status="V"),
    ]
    log = parse_nmea_bytes(nmea_bytes(*bodies))
    expected = [
        FixType.RTK_FIXED,
        FixType.RTK_FLOAT,
        FixType.DGPS,
        FixType.SINGLE,
        FixType.NONE,
        FixType.NONE,
    ]
    assert log.fix.tolist() == [int(f) for f in expected]
    assert np.isnan(log.height).all()
    assert log.lat[0] == pytest.approx(48 + 46.4008666 / 60)


def test_heading_sentences_and_priority():
    bodies = [
        gga("120000.00"),
        "GNTHS,10.0,A",
        "GNHDT,20.0,T",  # THS preferred
        gga("120001.00"),
        "GNTHS,10.0,V",
        "GNHDT,30.0,T",  # THS invalid -> HDT
        gga("120002.00"),
        "GNHPR,120002.00,40.0,1.0,0.0,4,20,1.0,0000",
        gga("120003.00"),
        "PSTI,036,120003.000,010524,50.0,2.77,0.00,R",
        gga("120004.00"),
        "PTNL,AVR,120004.00,+60.0,Yaw,+0.01,Tilt,,,1.01,3,1.1,16",
        gga("120005.00"),
        "GNHPR,120005.00,70.0,1.0,0.0,0,20,1.0,0000",  # QF 0: invalid
        gga("120006.00"),
        "PSTI,036,120006.000,010524,80.0,2.77,0.00,N",  # mode N: invalid
        gga("120007.00"),
        "GNHDT,,T",  # empty
    ]
    log = parse_nmea_bytes(nmea_bytes(*bodies), heading_offset=0.1)
    az = np.array([10.0, 30.0, 40.0, 50.0, 60.0, np.nan, np.nan, np.nan])
    np.testing.assert_allclose(log.heading, wrap_angle(np.pi / 2 - np.radians(az) + 0.1))
    assert log.summary()["heading_epochs"] == 5
    assert log.time_base == "unix"  # the PSTI,036 date


def test_untimed_sentence_before_any_epoch():
    log = parse_nmea_bytes(nmea_bytes("GNHDT,20.0,T", gga("120000.00"), "GNHDT,25.0,T"))
    assert log.skipped["no_epoch"] == 1
    assert log.heading[0] == pytest.approx(math.radians(65.0))


def test_vtg_speed_preferred():
    bodies = [rmc("120000.00", "010524"), "GNVTG,90.0,T,,M,1.0,N,3.6,K,D", gga("120000.00")]
    log = parse_nmea_bytes(nmea_bytes(*bodies))
    assert log.speed is not None and log.course is not None
    assert log.speed[0] == pytest.approx(1.0)
    assert log.course[0] == pytest.approx(0.0)  # due east


def test_wrong_checksum_case_and_missing_checksum():
    good = sentence(gga("120000.00"))
    lower = good[:-2] + good[-2:].lower()  # hex case does not matter
    data = "\r\n".join([lower, good.split("*")[0], sentence(gga("120001.00"))]).encode()
    log = parse_nmea_bytes(data)
    assert len(log) == 2
    assert log.skipped["no_checksum"] == 1


def test_two_sentences_on_one_line_and_junk_prefix():
    a, b = sentence(gga("120000.00")), sentence(gga("120001.00"))
    log = parse_nmea_bytes(f"x*x{a}{b}\r\n".encode())  # a "*": not a logger's prefix
    assert len(log) == 2
    assert log.skipped["not_nmea"] == 1 and log.bad_lines == 1
    log = parse_nmea_bytes(f"xx{a}{b}\r\n".encode())  # short printable text: a prefix
    assert len(log) == 2 and log.bad_lines == 0 and log.skipped["logger_prefix"] == 1


STATIC = "nmea_navsat_driver-static-rtk.nmea"


def _prefixed(raw: bytes) -> bytes:
    """Every line of ``raw`` behind a logger's ``[HH:MM:SS] `` time prefix."""
    lines = raw.splitlines()
    stamps = (f"[11:{17 + i // 60:02d}:{i % 60:02d}] ".encode() for i in range(len(lines)))
    return b"\n".join(p + ln for p, ln in zip(stamps, lines, strict=True)) + b"\n"


def test_logger_prefix_is_stripped_and_not_bad(tmp_path, gnss_file):
    raw = gnss_file(STATIC).read_bytes()
    f = tmp_path / "prefixed.log"
    f.write_bytes(_prefixed(raw))
    plain, pre = read_nmea(gnss_file(STATIC)), read_nmea(f)
    assert len(pre) == len(plain) == 120
    for name in ("t", "lat", "lon", "height", "fix", "h_acc", "n_sats", "hdop"):
        assert np.array_equal(getattr(pre, name), getattr(plain, name), equal_nan=True), name
    assert pre.bad_lines == 0 and plain.bad_lines == 0
    assert pre.skipped == {"logger_prefix": 240}
    assert pre.notes == (
        "240 line(s) carried a logger prefix before '$' (e.g. '[11:17:00]'), stripped",
    )
    assert pre.summary()["epoch_sentences"] == plain.summary()["epoch_sentences"]
    assert plain.summary()["epoch_sentences"] == {"GGA+RMC": 120}


def test_logger_prefix_before_a_broken_checksum_is_still_bad():
    good, bad = sentence(gga("120000.00")), sentence(gga("120001.00"))
    bad = bad[:-2] + ("00" if bad[-2:] != "00" else "11")
    log = parse_nmea_bytes(f"[12:00:00] {good}\n[12:00:01] {bad}\n".encode())
    assert len(log) == 1 and log.bad_lines == 2  # the prefix and the sentence
    assert log.skipped == {"logger_prefix": 1, "not_nmea": 1, "checksum": 1}
    long_prefix = "x" * 65  # longer than a logger's
    assert parse_nmea_bytes(f"{long_prefix}{good}\n".encode()).skipped == {"not_nmea": 1}


def test_epoch_sentences_count_the_sentences_that_formed_each_epoch(gnss_file):
    gga_rmc = [ln for ln in gnss_file(STATIC).read_bytes().splitlines() if ln][:6]
    alone = sentence(gga("092545.00"))
    log = parse_nmea_bytes(b"\n".join([*gga_rmc, alone.encode()]))
    assert log.sentences == ("GGA+RMC",) * 3 + ("GGA",)
    assert log.summary()["epoch_sentences"] == {"GGA+RMC": 3, "GGA": 1}
    assert log.select(np.array([3])).summary()["epoch_sentences"] == {"GGA": 1}
