"""The one epoch logic of files and streams (io/epochs.py): the file/stream difference is
the ``merge_apart`` parameter, the rollover is one rule for days and GPS weeks."""

from __future__ import annotations

import math
from collections import Counter

from orchardnav.io.epochs import EpochGrouper, EpochParts, Rollover, epoch_solution
from orchardnav.io.gnss_stream import GnssDecoder
from orchardnav.io.nmea import HEADING_SOURCES, POS_SOURCES, read_nmea

POS = (46.0, 11.0, 200.0, 4, 12, 0.8)


def _cs(body: str) -> bytes:
    c = 0
    for ch in body.encode():
        c ^= ch
    return f"${body}*{c:02X}\r\n".encode()


def _gga(hhmmss: str, lat_min: str) -> bytes:
    return _cs(f"GPGGA,{hhmmss},46{lat_min},N,01100.0000,E,4,12,0.8,200.0,M,0.0,M,,")


def test_a_file_merges_an_epoch_that_arrives_apart_a_stream_closes_it() -> None:
    for merge_apart, n in ((True, 2), (False, 3)):
        g = EpochGrouper(merge_apart)
        closed = []
        for key in ("a", "b", "a"):
            done, ep = g.timed(key, 0.0)
            closed += done
            ep.add("GGA", POS)
        closed += g.close()
        assert [e.key for e in closed] == (["a", "b"] if merge_apart else ["a", "b", "a"])
        assert len(closed) == n


def test_duplicates_counted_only_when_asked() -> None:
    c: Counter[str] = Counter()
    p = EpochParts("k", 0.0)
    p.add("GGA", POS, duplicates=c)
    p.add("GGA", (0.0, 0.0, 0.0, 1, 1, 1.0), duplicates=c)
    p.add("GGA", (0.0, 0.0, 0.0, 1, 1, 1.0))
    assert c == Counter({"duplicate:GGA": 1})
    assert p.pos["GGA"] == POS  # the first wins


def test_solution_falls_back_to_hdop_and_names_the_sentences() -> None:
    p = EpochParts("k", 0.0)
    p.add("RMC", (46.1, 11.1, math.nan, 1, -1, math.nan))
    p.add("GGA", POS)
    p.add("HDT", heading_deg=90.0)
    s = epoch_solution(p, POS_SOURCES, HEADING_SOURCES)
    assert (s.lat, s.fix, s.heading_deg) == (46.0, 4, 90.0)
    assert s.h_acc == 0.8 * 0.02  # HDOP x the RTK-fixed sigma at HDOP 1
    assert p.label(POS_SOURCES, HEADING_SOURCES) == "GGA+RMC+HDT"


def test_rollover_next_period_and_late_message() -> None:
    r = Rollover(86400.0)
    assert [r.index(v) for v in (86399.0, 0.5, 86399.5, 1.0)] == [0, 1, 0, 1]


def test_sentences_of_one_time_apart_one_epoch_in_a_file_two_in_a_stream() -> None:
    data = _gga("120000.00", "00.0000") + _gga("120001.00", "00.0010")
    data += _gga("120000.00", "00.0020")  # the first time again, after another
    log = read_nmea(data)
    assert len(log) == 2 and log.skipped.get("duplicate:GGA") == 1
    d = GnssDecoder()
    eps = [e for e in d.feed(data, 0.0) + d.close() if hasattr(e, "lat")]
    assert [round(e.lat, 6) for e in eps] == [
        46.0,
        round(46 + 0.001 / 60, 6),
        round(46 + 0.002 / 60, 6),
    ]
