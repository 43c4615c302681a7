"""The byte-fed GNSS decoder (io/gnss_stream.py): any chunking gives the same epochs."""

from __future__ import annotations

from pathlib import Path

import pytest

from orchardnav.io.gnss_stream import BadInput, GnssDecoder, GnssFix
from orchardnav.io.nmea import read_nmea

DATA = Path(__file__).parent / "data" / "gnss"


def _decode(data: bytes, chunk: int) -> tuple[list[GnssFix], list[BadInput]]:
    d = GnssDecoder()
    out: list = []
    for i in range(0, len(data), chunk):
        out += d.feed(data[i : i + chunk], 0.0)
    out += d.close()
    return [e for e in out if isinstance(e, GnssFix)], [b for b in out if isinstance(b, BadInput)]


@pytest.mark.parametrize("chunk", [1, 7, 64, 1 << 20])
def test_any_chunking_gives_the_file_readers_epochs(chunk: int) -> None:
    p = DATA / "gpsd-skytraq-px1172rh-dual-antenna.nmea"
    eps, _ = _decode(p.read_bytes(), chunk)
    log = read_nmea(p)
    assert len(eps) == len(log) == 9
    for i, e in enumerate(eps):
        assert e.fix == int(log.fix[i])
        assert e.lat == float(log.lat[i]) and e.lon == float(log.lon[i])
        assert e.heading == float(log.heading[i])


def test_bad_input_is_counted_not_raised() -> None:
    eps, bad = _decode(b"\x00\xffjunk\r\n$GPGGA,bad*00\r\n", 3)
    assert eps == []
    reasons = {b.reason for b in bad}
    assert "garbage_bytes" in reasons and "checksum" in reasons
