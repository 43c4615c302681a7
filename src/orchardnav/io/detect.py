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

The formats, their extensions, magic and content sniffing are one table,
:data:`REGISTRY` (a new format is one :class:`LogFormat` entry there).

Missing file, directory, empty file, unknown format, and a log without a single
position epoch are :class:`~orchardnav.errors.UserError` naming the file.
"""

from __future__ import annotations

import inspect
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from pathlib import Path
from typing import Any

from orchardnav import limits
from orchardnav.errors import UserError
from orchardnav.io.record import GnssLog, require_position

_BAG_MAGIC = (b"#ROSBAG", b"SQLite format 3\x00", b"\x89MCAP")
_NMEA_START = re.compile(rb"\$(?:[A-Z]{5},|P[A-Z]{3})")
_UBX_START = re.compile(rb"\xb5\x62[\x01-\x2a\xf0\xf1]")  # sync + a known class byte
_SNIFF = 65536


def _sniff_ubx(head: bytes) -> bool:
    """A UBX sync with a plausible class byte anywhere (a mixed stream is UBX's)."""
    return _UBX_START.search(head) is not None


def _sniff_nmea(head: bytes) -> bool:
    """An NMEA sentence start and no UBX sync (NMEA text never holds the byte 0xB5)."""
    return _NMEA_START.search(head) is not None and not _sniff_ubx(head)


def _sniff_csv(head: bytes) -> bool:
    """Printable text whose first non-comment line has a delimiter."""
    text = head.decode("utf-8", errors="replace")
    first = next(
        (ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")), ""
    )
    binary = any(b < 0x20 and b not in (0x09, 0x0A, 0x0D) for b in head)
    return not binary and any(d in first for d in (",", ";", "\t"))


@dataclass(frozen=True)
class LogFormat:
    """One readable log format: how it is recognised and which function reads it.

    ``reader`` and ``options_of`` are ``"module:function"`` (imported when used);
    ``options_of`` is the function whose keyword-only parameters are the format's
    options (default: the reader). ``magic``: first bytes that decide before any
    extension; ``sniff(head)``: the content test, tried in table order.
    """

    name: str
    reader: str
    extensions: tuple[str, ...] = ()
    magic: tuple[bytes, ...] = ()
    sniff: Callable[[bytes], bool] | None = None
    options_of: str = ""


#: The one table of log formats (a new format is one entry here and its reader module).
REGISTRY: tuple[LogFormat, ...] = (
    LogFormat("nmea", "orchardnav.io.nmea:read_nmea", (".nmea",), sniff=_sniff_nmea),
    LogFormat("ubx", "orchardnav.io.ubx:read_ubx", (".ubx",), sniff=_sniff_ubx),
    LogFormat(
        "rosbag",
        "orchardnav.io.rosbag:read_rosbag",
        (".bag", ".db3", ".mcap"),
        magic=_BAG_MAGIC,
        options_of="orchardnav.io.rosbag:read_bag",
    ),
    LogFormat("csv", "orchardnav.io.csvlog:read_csv", (".csv", ".tsv"), sniff=_sniff_csv),
)
FORMATS: tuple[str, ...] = tuple(f.name for f in REGISTRY)
_BY_NAME = {f.name: f for f in REGISTRY}


def _read_head(path: Path) -> bytes:
    try:
        with path.open("rb") as fh:
            head = fh.read(_SNIFF)
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not head:
        raise UserError(f"{path}: empty file")
    return head


def _by_content(path: Path, head: bytes) -> str:
    """The format of a file from its magic, then its extension, then its content."""
    for f in REGISTRY:
        if f.magic and head.startswith(f.magic):
            return f.name
    ext = path.suffix.lower()
    for f in REGISTRY:
        if ext in f.extensions:
            return f.name
    for f in REGISTRY:
        if f.sniff is not None and f.sniff(head):
            return f.name
    raise UserError(f"{path}: unknown log format (not NMEA, UBX, ROS bag or CSV)")


def detect_format(path: str | os.PathLike[str]) -> str:
    """The format name (one of :data:`FORMATS`) of the log at ``path``."""
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag"
        raise UserError(f"{path}: is a directory, not a log (a ROS 2 bag has metadata.yaml)")
    return _by_content(path, _read_head(path))


def _function(spec: str) -> Callable[..., Any]:
    module, _, name = spec.partition(":")
    return getattr(import_module(module), name)


def _reader(fmt: str) -> tuple[Callable[..., Any], Callable[..., Any]]:
    """(reader, the function whose keyword-only parameters are its options) of ``fmt``."""
    f = _BY_NAME.get(fmt)
    if f is None:
        raise UserError(f"unknown log format {fmt!r} (formats: {', '.join(FORMATS)})")
    return _function(f.reader), _function(f.options_of or f.reader)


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


__all__ = ["FORMATS", "REGISTRY", "LogFormat", "detect_format", "read_log"]
