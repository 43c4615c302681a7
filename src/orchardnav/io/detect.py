"""Pick the right reader for a log file: :func:`read_log`.

Order of decision (:func:`detect_format`):

1. a directory with ``metadata.yaml`` is a ROS 2 bag; any other directory is an error;
2. container magic in the first bytes: ``#ROSBAG`` (ROS 1), ``SQLite format 3``
   (ROS 2 ``.db3``), ``\\x89MCAP`` (ROS 2 ``.mcap``) -> ``rosbag``; so are the extensions
   ``.bag``, ``.db3``, ``.mcap``;
3. the extensions ``.csv``/``.tsv`` -> ``csv``, ``.ubx`` -> ``ubx``, ``.nmea`` -> ``nmea``;
4. otherwise the content of the first 64 KiB: whichever comes first of a UBX sync
   (``0xB5 0x62`` followed by a plausible header) and an NMEA sentence start (``$`` +
   five letters + ``,``, or ``$P`` + three letters); without either, printable text
   whose first non-comment line has a delimiter is ``csv``. A UBX sync anywhere in those
   bytes makes it ``ubx`` even when NMEA comes first (a mixed u-blox stream: the UBX
   reader reads both; NMEA text never holds the byte 0xB5).

Missing file, directory, empty file, unknown format, and a log without a single
position epoch are :class:`~orchardnav.errors.UserError` naming the file.
"""

from __future__ import annotations

import inspect
import os
import re
from pathlib import Path
from typing import Any

from orchardnav import limits
from orchardnav.errors import UserError
from orchardnav.io.record import GnssLog, require_position

FORMATS: tuple[str, ...] = ("nmea", "ubx", "rosbag", "csv")
_BAG_MAGIC = (b"#ROSBAG", b"SQLite format 3\x00", b"\x89MCAP")
_BAG_EXT = {".bag", ".db3", ".mcap"}
_EXT = {".csv": "csv", ".tsv": "csv", ".ubx": "ubx", ".nmea": "nmea"}
_NMEA_START = re.compile(rb"\$(?:[A-Z]{5},|P[A-Z]{3})")
_UBX_START = re.compile(rb"\xb5\x62[\x01-\x2a\xf0\xf1]")  # sync + a known class byte
_SNIFF = 65536


def detect_format(path: str | os.PathLike[str]) -> str:
    """The format name (one of :data:`FORMATS`) of the log at ``path``."""
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag"
        raise UserError(f"{path}: is a directory, not a log (a ROS 2 bag has metadata.yaml)")
    try:
        with path.open("rb") as fh:
            head = fh.read(_SNIFF)
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not head:
        raise UserError(f"{path}: empty file")
    ext = path.suffix.lower()
    if head.startswith(_BAG_MAGIC) or ext in _BAG_EXT:
        return "rosbag"
    if ext in _EXT:
        return _EXT[ext]
    m_nmea = _NMEA_START.search(head)
    m_ubx = _UBX_START.search(head)
    if m_nmea or m_ubx:
        return "ubx" if m_ubx else "nmea"
    text = head.decode("utf-8", errors="replace")
    first = next(
        (ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")), ""
    )
    binary = any(b < 0x20 and b not in (0x09, 0x0A, 0x0D) for b in head)
    if not binary and any(d in first for d in (",", ";", "\t")):
        return "csv"
    raise UserError(f"{path}: unknown log format (not NMEA, UBX, ROS bag or CSV)")


def _reader(fmt: str):
    if fmt == "nmea":
        from orchardnav.io.nmea import read_nmea

        return read_nmea, read_nmea
    if fmt == "ubx":
        from orchardnav.io.ubx import read_ubx

        return read_ubx, read_ubx
    if fmt == "rosbag":
        from orchardnav.io.rosbag import read_bag, read_rosbag

        return read_rosbag, read_bag
    if fmt == "csv":
        from orchardnav.io.csvlog import read_csv

        return read_csv, read_csv
    raise UserError(f"unknown log format {fmt!r} (formats: {', '.join(FORMATS)})")


def read_log(path: str | os.PathLike[str], *, fmt: str | None = None, **options: Any) -> GnssLog:
    """Read any supported log into a :class:`GnssLog`; the reader is chosen by
    :func:`detect_format` unless ``fmt`` names it.

    ``options`` go to that reader (e.g. ``columns=`` for CSV, ``fix_topic=`` for bags,
    ``heading_offset=`` for NMEA/UBX/bags); options set to ``None`` are dropped, an option
    the reader does not take is a :class:`UserError`. A log without any position epoch
    (fix better than NONE) is a :class:`UserError` too.
    """
    path = Path(path)
    found = detect_format(path)
    limits.check_file(path, limits.LOG_FILE)
    fmt = found if fmt is None else fmt.lower()
    read, signature_of = _reader(fmt)
    opts = {k: v for k, v in options.items() if v is not None}
    params = inspect.signature(signature_of).parameters
    accepted = {n for n, p in params.items() if p.kind is inspect.Parameter.KEYWORD_ONLY} - {
        "gnss",
        "encoders",
    }
    bad = sorted(set(opts) - accepted)
    if bad:
        raise UserError(
            f"{path}: option(s) {', '.join(bad)} do not apply to {fmt} logs "
            f"(options: {', '.join(sorted(accepted)) or 'none'})"
        )
    log = read(path, **opts)
    return require_position(log, path)


__all__ = ["FORMATS", "detect_format", "read_log"]
