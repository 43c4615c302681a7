"""Live NMEA 0183 (and UBX interleaved, as u-blox ports send) from a receiver stream.

:class:`StreamDecoder` is :class:`orchardnav.io.gnss_stream.GnssDecoder` (the byte-fed
decoder: framing, resynchronisation, epochs) with its output as node events.

:class:`StreamSource` reads ``tcp://HOST:PORT`` (a plain socket) or any pyserial URL
(``serial:///dev/ttyUSB0?baud=115200``, ``socket://``, ``loop://``) in a thread and
reconnects with back-off when the receiver disconnects.
"""

from __future__ import annotations

import socket
import urllib.parse
from typing import Any

from orchardnav.errors import UserError
from orchardnav.node.events import Bad, GnssEpoch
from orchardnav.node.transports.base import Clock, Emit, StreamReader


class StreamDecoder:
    """:class:`~orchardnav.io.gnss_stream.GnssDecoder` with its output as node events
    (:class:`GnssEpoch`, :class:`Bad` named after the link ``source``)."""

    def __init__(self, source: str, idle: float = 0.05) -> None:
        from orchardnav.io.gnss_stream import GnssDecoder

        self.source = source
        self.decoder = GnssDecoder(idle, source, GnssEpoch)
        self.counts = self.decoder.counts

    def feed(self, data: bytes, t: float) -> list[Any]:
        """Take ``data`` that arrived at node time ``t`` [s]; returns complete epochs and
        bad-input counts as events."""
        return self._events(self.decoder.feed(data, t))

    def poll(self, t: float) -> list[Any]:
        """Flush the pending epoch when the stream has been idle for ``idle`` [s]."""
        return self._events(self.decoder.poll(t))

    def close(self) -> list[Any]:
        """Flush what is pending (end of stream / disconnect)."""
        return self._events(self.decoder.close())

    def _events(self, items: list[Any]) -> list[Any]:
        from orchardnav.io.gnss_stream import BadInput

        return [
            Bad(it.t, self.source, it.reason, it.n) if isinstance(it, BadInput) else it
            for it in items
        ]


def parse_url(url: str) -> tuple[str, str, int, dict[str, str]]:
    """(scheme, host, port, query) of ``tcp://``, ``gpsd://``, ``serial://`` URLs."""
    u = urllib.parse.urlsplit(url)
    q = dict(urllib.parse.parse_qsl(u.query))
    try:
        port = u.port or 0
    except ValueError as exc:
        raise UserError(f"bad port in {url!r}") from exc
    return u.scheme, u.hostname or "", port, q


class StreamSource(StreamReader):
    """Reads a receiver stream (``tcp://HOST:PORT`` or a pyserial URL) into events;
    reconnects with back-off; counts disconnects (``disconnects``)."""

    open_errors = (OSError, ValueError, ImportError)

    def __init__(
        self, url: str, emit: Emit, clock: Clock, idle: float = 0.05, name: str = "gnss"
    ) -> None:
        super().__init__(name, emit, clock)
        self.url = url
        self.decoder = StreamDecoder(name, idle)
        self.idle = idle

    def _open(self) -> tuple[Any, str]:
        scheme, host, port, q = parse_url(self.url)
        if scheme == "tcp":
            s = socket.create_connection((host, port), timeout=2.0)
            s.settimeout(self.idle / 2.0)
            return s, self.url
        import serial

        if scheme == "serial":
            dev = self.url.split("://", 1)[1].split("?", 1)[0]
            baud = int(q.get("baud", q.get("baudrate", "115200")))
            return serial.Serial(dev, baudrate=baud, timeout=self.idle / 2.0), self.url
        return serial.serial_for_url(self.url, timeout=self.idle / 2.0), self.url

    def _recv(self, conn: Any) -> bytes | None:
        is_sock = isinstance(conn, socket.socket)
        try:
            data = conn.recv(4096) if is_sock else conn.read(4096)
        except TimeoutError:
            return b""
        except OSError:
            return None
        except Exception:  # pyserial's SerialException on unplug
            return None
        if is_sock and not data:
            return None  # peer closed
        return bytes(data)


def make(ctx: Any) -> StreamSource:
    """The ``stream`` link of :data:`orchardnav.node.links.LINKS`: ``--gnss tcp://HOST:PORT``
    or a pyserial URL (UserError without host/port or without pyserial)."""
    url = ctx.cfg.gnss.url
    scheme, host, port, _ = parse_url(url)
    if scheme == "tcp" and not (host and port):
        raise UserError(f"--gnss {url}: expected tcp://HOST:PORT")
    if scheme != "tcp":
        try:
            import serial  # noqa: F401
        except ImportError:
            raise UserError(
                f"--gnss {url}: needs pyserial (pip install 'orchardnav[serial]')"
            ) from None
    return StreamSource(url, ctx.emit, ctx.clock, ctx.cfg.gnss.epoch_idle)
