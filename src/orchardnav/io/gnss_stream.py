"""A byte-fed GNSS decoder: NMEA 0183 and UBX (interleaved, as u-blox ports send) from a
stream, in chunks of any size.

:class:`GnssDecoder` is fed bytes as they arrive and resynchronises on garbage: a
sentence runs from ``$`` to CR/LF, a UBX frame from ``0xB5 0x62`` over its length field
and Fletcher checksum; bytes that are neither are counted (``garbage_bytes``), as are
sentences with bad checksums or fields (``checksum``, ``malformed``, ``bad_field``). The
per-sentence parsing is :func:`orchardnav.io.nmea.decode_sentence`, the NAV-PVT fix and
the NAV-RELPOSNED heading test are :mod:`orchardnav.io.ubx`'s, and the epochs are
:mod:`orchardnav.io.epochs`' — the same code as the file readers. Never raises on data.

Epochs: sentences are grouped by their UTC time of day like the file reader does
(:class:`~orchardnav.io.epochs.EpochGrouper` with ``merge_apart=False``); untimed
sentences (HDT, THS, VTG) join the current epoch. An epoch is complete when a sentence
of another time arrives or when the stream has been idle for ``idle`` [s] (the
receiver's burst is over); it is stamped with the time its first sentence arrived.
UBX: NAV-PVT (position, fix, hAcc) and NAV-RELPOSNED (heading) by iTOW.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

from orchardnav.io.epochs import EpochGrouper, EpochParts, GnssFix, epoch_solution
from orchardnav.io.nmea import HEADING_SOURCES, POS_SOURCES, add_obs, decode_sentence


@dataclass
class BadInput:
    """``n`` pieces of bad input of one ``reason`` seen at time ``t`` [s]."""

    t: float
    reason: str
    n: int = 1


SYNC = b"\xb5\x62"
MAX_SENTENCE = 256  # NMEA says 82; proprietary sentences run longer
MAX_UBX = 8192
#: An epoch's position and heading sources, most preferred first (UBX, then NMEA).
POS_ORDER = ("PVT", *POS_SOURCES)
HEADING_ORDER = ("RELPOSNED", *HEADING_SOURCES)


class GnssDecoder:
    """Bytes in (any chunking), :class:`~orchardnav.io.epochs.GnssFix` / :class:`BadInput`
    out (see the module docstring); :attr:`counts` holds every count by reason. The epochs
    carry ``source`` and are made as ``epoch_type`` (a :class:`GnssFix` or a subclass, as
    the node's :class:`~orchardnav.node.events.GnssEpoch`)."""

    def __init__(
        self, idle: float = 0.05, source: str = "", epoch_type: type[GnssFix] = GnssFix
    ) -> None:
        self.idle = float(idle)
        self.source = source
        self.epoch_type = epoch_type
        self.buf = bytearray()
        self.counts: Counter[str] = Counter()
        self.epochs = EpochGrouper(merge_apart=False)
        self.t_last = math.nan

    # --- framing --------------------------------------------------------------------
    def feed(self, data: bytes, t: float) -> list[Any]:
        """Take ``data`` that arrived at time ``t`` [s]; returns the epochs it completed and
        the bad input it held."""
        out: list[Any] = []
        self.buf += data
        self.t_last = t
        buf = self.buf
        while buf:
            i_n = buf.find(b"$")
            i_u = buf.find(SYNC)
            starts = [i for i in (i_n, i_u) if i >= 0]
            if not starts:
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                junk = bytes(buf[: len(buf) - keep]).strip(b"\r\n")
                self._bad(out, t, "garbage_bytes", len(junk))
                del buf[: len(buf) - keep]
                break
            i = min(starts)
            if i > 0:
                junk = bytes(buf[:i]).strip(b"\r\n")
                if junk:
                    self._bad(out, t, "garbage_bytes", len(junk))
                del buf[:i]
            if buf[:1] == b"$":
                end = -1
                for j, c in enumerate(buf[: MAX_SENTENCE + 2]):
                    if c in (10, 13):
                        end = j
                        break
                    if j > 0 and c in (0x24, 0xB5):  # a new start inside: this one is cut
                        end = j
                        break
                if end < 0:
                    if len(buf) > MAX_SENTENCE:
                        self._bad(out, t, "too_long", 1)
                        del buf[:1]
                        continue
                    break  # wait for the rest
                line = bytes(buf[:end])
                del buf[:end]
                self._sentence(line, t, out)
            else:
                if len(buf) < 8:
                    break
                n = buf[4] | (buf[5] << 8)
                if n > MAX_UBX:
                    self._bad(out, t, "ubx_garbage", 1)
                    del buf[:2]
                    continue
                if len(buf) < n + 8:
                    break
                frame = bytes(buf[: n + 8])
                from pyubx2.ubxhelpers import calc_checksum

                if calc_checksum(frame[2:-2]) != frame[-2:]:
                    self._bad(out, t, "ubx_checksum", 1)
                    del buf[:2]
                    continue
                del buf[: n + 8]
                self._ubx(frame, t, out)
        return out

    def poll(self, t: float) -> list[Any]:
        """Flush the pending epoch when the stream has been idle for ``idle`` [s]."""
        if self.epochs.current is not None and t - self.t_last >= self.idle:
            return self._flush()
        return []

    def close(self) -> list[Any]:
        """Flush what is pending (end of stream / disconnect)."""
        self.buf.clear()
        return self._flush()

    def _bad(self, out: list[Any], t: float, reason: str, n: int) -> None:
        if n > 0:
            self.counts[reason] += n
            out.append(BadInput(t, reason, n))

    # --- NMEA -----------------------------------------------------------------------
    def _sentence(self, line: bytes, t: float, out: list[Any]) -> None:
        obs, stype = decode_sentence(line.strip())
        if obs is None:
            if stype.startswith("unused"):
                self.counts[stype] += 1
            else:
                self._bad(out, t, stype, 1)
            return
        self.counts["sentences"] += 1
        if obs.tod is None:
            ep = self.epochs.current
        else:
            ep = self._epoch(("nmea", round(obs.tod, 3)), t, out)
        if ep is None:
            self.counts["no_epoch"] += 1
            return
        add_obs(ep, obs)

    # --- UBX ------------------------------------------------------------------------
    def _ubx(self, frame: bytes, t: float, out: list[Any]) -> None:
        from pyubx2 import UBXReader

        from orchardnav.io.ubx import pvt_solution, relpos_heading_valid

        try:
            msg = UBXReader.parse(frame)
        except Exception:  # pyubx2 raises its own error types on odd payloads
            self._bad(out, t, "ubx_malformed", 1)
            return
        ident = getattr(msg, "identity", "")
        if ident not in ("NAV-PVT", "NAV-RELPOSNED"):
            self.counts[f"unused:{ident}"] += 1
            return
        self.counts["ubx"] += 1
        ep = self._epoch(("ubx", float(getattr(msg, "iTOW", -1))), t, out)
        if ident == "NAV-PVT":
            lat, lon, height, fix, h_acc = pvt_solution(msg)
            ep.add("PVT", pos=(lat, lon, height, fix, -1, math.nan))
            ep.h_acc = h_acc  # the latest NAV-PVT's, as the receiver sent it
        elif relpos_heading_valid(msg):
            ep.add("RELPOSNED", heading_deg=float(msg.relPosHeading))
            ep.heading_acc = math.radians(float(msg.accHeading))

    # --- epochs ---------------------------------------------------------------------
    def _epoch(self, key: tuple[str, float], t: float, out: list[Any]) -> EpochParts:
        """The epoch of a message of receiver time ``key`` that arrived at ``t`` [s]; the
        epoch it closes goes to ``out``."""
        closed, ep = self.epochs.timed(key, t)
        for c in closed:
            out.extend(self._epoch_out(c))
        return ep

    def _flush(self) -> list[Any]:
        return [e for c in self.epochs.close() for e in self._epoch_out(c)]

    def _epoch_out(self, ep: EpochParts) -> list[Any]:
        from orchardnav.geometry.frames import azimuth_deg_to_yaw

        if not ep.emitted:
            return []
        sol = epoch_solution(ep, POS_ORDER, HEADING_ORDER)
        h_acc = sol.h_acc if ep.pos else math.nan  # a heading-only epoch has no accuracy
        e = self.epoch_type(
            ep.t, self.source, sol.lat, sol.lon, sol.height, sol.fix, h_acc, rx_time=ep.key[1]
        )
        if math.isfinite(sol.heading_deg):
            e.heading = float(azimuth_deg_to_yaw(sol.heading_deg))
            e.heading_acc = ep.heading_acc
        self.counts["epochs"] += 1
        return [e]


__all__ = ["BadInput", "GnssDecoder", "GnssFix"]
