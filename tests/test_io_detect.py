"""The log-format table of io/detect.py: one entry per format decides detection and reader."""

from __future__ import annotations

import inspect

import pytest

from orchardnav.errors import UserError
from orchardnav.io import detect


def test_every_format_in_the_table_has_a_reader_with_keyword_options() -> None:
    assert detect.FORMATS == tuple(f.name for f in detect.REGISTRY)
    for f in detect.REGISTRY:
        read, options_of = detect._reader(f.name)
        assert callable(read)
        assert any(
            p.kind is inspect.Parameter.KEYWORD_ONLY
            for p in inspect.signature(options_of).parameters.values()
        ), f.name


@pytest.mark.parametrize(
    ("name", "content", "want"),
    [
        ("a.log", b"$GPGGA,120000.00,4600.0,N,01100.0,E,4,12,0.8,200,M,0,M,,*00\r\n", "nmea"),
        ("a.log", b"$GPTXT,01*00\r\n\xb5\x62\x01\x07", "ubx"),  # mixed: the UBX reader's
        ("a.log", b"#ROSBAG V2.0\n", "rosbag"),
        ("a.txt", b"t,lat,lon\n1,46,11\n", "csv"),
        ("a.nmea", b"anything", "nmea"),
        ("a.mcap", b"anything", "rosbag"),
        ("a.tsv", b"anything", "csv"),
    ],
)
def test_detection_from_magic_extension_and_content(tmp_path, name, content, want) -> None:
    p = tmp_path / name
    p.write_bytes(content)
    assert detect.detect_format(p) == want


def test_unknown_format_is_a_user_error(tmp_path) -> None:
    p = tmp_path / "a.bin"
    p.write_bytes(b"\x00\x01\x02")
    with pytest.raises(UserError, match="unknown log format"):
        detect.detect_format(p)
    with pytest.raises(UserError, match="formats: nmea, ubx, rosbag, csv"):
        detect._reader("gpx")
