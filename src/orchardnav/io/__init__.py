"""Field-log readers: NMEA 0183, u-blox UBX, ROS 1/2 bags and CSV -> one record type.

Public API (imported lazily, so ``import orchardnav.io`` stays cheap):

* :class:`GnssLog`, :class:`EncoderLog` — the common records (:mod:`.record`);
* :func:`read_log` — any format, chosen from the extension and the first bytes
  (:mod:`.detect`), and :func:`detect_format`;
* :func:`read_nmea`, :func:`read_ubx`, :func:`read_rosbag`, :func:`read_rosbag_encoders`,
  :func:`read_bag`, :func:`read_csv` — the individual readers.

Formats, mappings and decisions are described in ``docs/field-logs.md``.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "GnssLog": "record",
    "EncoderLog": "record",
    "require_position": "record",
    "read_log": "detect",
    "detect_format": "detect",
    "FORMATS": "detect",
    "read_nmea": "nmea",
    "parse_nmea_bytes": "nmea",
    "read_ubx": "ubx",
    "parse_ubx_bytes": "ubx",
    "read_bag": "rosbag",
    "read_rosbag": "rosbag",
    "read_rosbag_encoders": "rosbag",
    "BagContents": "rosbag",
    "read_csv": "csvlog",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'orchardnav.io' has no attribute {name!r}")
    value = getattr(import_module(f"orchardnav.io.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
