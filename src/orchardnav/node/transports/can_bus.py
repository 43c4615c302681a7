"""Track encoders, the enable signal and track commands on CAN (python-can + cantools).

``--can INTERFACE:CHANNEL`` is a python-can bus (``socketcan:can0``, ``pcan:PCAN_USBBUS1``,
``virtual:test`` in tests); ``--dbc FILE`` is the user's DBC; message and signal names
come from the ``[can]`` table. Signals are physical values as the DBC scales them;
``encoder_scale`` turns them into rad/s (e.g. 0.104720 for rpm) and ``command_scale``
turns rad/s into the command signal's unit. Frames that do not decode are counted.
"""

from __future__ import annotations

import math
from typing import Any

from orchardnav.errors import UserError
from orchardnav.node.events import Bad, Enable, Encoders, Link
from orchardnav.node.transports.base import Clock, Emit, ReaderThread


def open_bus(spec: str) -> Any:
    """``INTERFACE:CHANNEL`` -> a python-can bus."""
    can = _extra("can", f"--can {spec}")

    iface, _, channel = spec.partition(":")
    if not iface or not channel:
        raise UserError(f"--can {spec!r}: expected INTERFACE:CHANNEL, e.g. socketcan:can0")
    try:
        return can.Bus(interface=iface, channel=channel, receive_own_messages=False)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise UserError(f"--can {spec}: {exc}") from exc


def _extra(module: str, what: str) -> Any:
    """Import python-can or cantools, or one line naming the extra that installs them."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise UserError(
            f"{what}: needs python-can and cantools (pip install 'orchardnav[can]')"
        ) from None


def load_dbc(path: str) -> Any:
    cantools = _extra("cantools", f"--dbc {path}")

    try:
        return cantools.database.load_file(path)
    except FileNotFoundError as exc:
        raise UserError(f"{path}: no such DBC file") from exc
    except Exception as exc:  # cantools raises several parser errors
        raise UserError(f"{path}: not a readable DBC file ({type(exc).__name__})") from exc


def _message(db: Any, cfg: Any, what: str, signals: list[str]) -> Any:
    """The DBC message ``cfg.<what>`` with its ``signals`` (names of fields of ``cfg``);
    None when ``cfg.<what>`` is empty; UserError naming the field when the DBC lacks it."""
    name = getattr(cfg, what)
    if not name:
        return None
    try:
        m = db.get_message_by_name(name)
    except KeyError as exc:
        raise UserError(f"[can] {what} = {name!r}: no such message in the DBC") from exc
    have = {s.name for s in m.signals}
    for s in (getattr(cfg, f) for f in signals):
        if s not in have:
            raise UserError(f"[can] signal {s!r}: not in message {name} of the DBC")
    return m


class CanLink(ReaderThread):
    """Receives encoder and enable frames, sends command frames (one bus)."""

    def __init__(self, bus: Any, db: Any, cfg: Any, emit: Emit, clock: Clock) -> None:
        super().__init__("can", emit, clock)
        self.bus, self.db, self.cfg = bus, db, cfg
        self.enc = _message(
            db, cfg, "encoder_message", ["encoder_left_signal", "encoder_right_signal"]
        )
        self.cmd = _message(
            db, cfg, "command_message", ["command_left_signal", "command_right_signal"]
        )
        self.en = _message(db, cfg, "enable_message", ["enable_signal"])

    def run(self) -> None:
        import can

        self.emit(Link(self.clock(), self.source, True, str(getattr(self.bus, "channel_info", ""))))
        while not self.stopping.is_set():
            try:
                frame = self.bus.recv(0.05)
            except (can.CanError, OSError):
                self.emit(Bad(self.clock(), self.source, "bus_error"))
                self.stopping.wait(0.2)
                continue
            if frame is None or frame.is_error_frame:
                continue
            t = self.clock()
            for m, kind in ((self.enc, "enc"), (self.en, "en")):
                if m is None or frame.arbitration_id != m.frame_id:
                    continue
                try:
                    sig = m.decode(frame.data, decode_choices=False)
                except Exception:  # cantools: bad length / multiplexer
                    self.emit(Bad(t, self.source, "undecodable"))
                    continue
                if kind == "enc":
                    k = self.cfg.encoder_scale
                    left = float(sig[self.cfg.encoder_left_signal]) * k
                    right = float(sig[self.cfg.encoder_right_signal]) * k
                    if not (math.isfinite(left) and math.isfinite(right)):
                        self.emit(Bad(t, self.source, "non_finite"))
                        continue
                    self.emit(Encoders(t, self.source, left, right))
                else:
                    self.emit(Enable(t, "can", bool(sig[self.cfg.enable_signal])))

    def command(self, t: float, left: float, right: float, v: float, w: float) -> None:
        """The link's command output: :meth:`send_command` (speeds [rad/s])."""
        self.send_command(left, right)

    def close(self) -> None:
        """Wait for the thread, then shut the bus down."""
        super().close()
        try:
            self.bus.shutdown()
        except Exception:
            pass

    def send_command(self, left: float, right: float) -> None:
        """Track command [rad/s] through the DBC (clipped to the signals' ranges)."""
        import can

        if self.cmd is None:
            return
        k = self.cfg.command_scale
        vals = {}
        for s, v in ((self.cfg.command_left_signal, left), (self.cfg.command_right_signal, right)):
            sg = self.cmd.get_signal_by_name(s)
            x = v * k
            if sg.minimum is not None:
                x = max(x, sg.minimum)
            if sg.maximum is not None:
                x = min(x, sg.maximum)
            vals[s] = x
        for sg in self.cmd.signals:  # other signals of the frame: 0 (or their minimum)
            vals.setdefault(sg.name, sg.minimum if sg.minimum and sg.minimum > 0 else 0)
        data = self.cmd.encode(vals)
        try:
            self.bus.send(
                can.Message(
                    arbitration_id=self.cmd.frame_id,
                    data=data,
                    is_extended_id=self.cmd.is_extended_frame,
                )
            )
        except (can.CanError, OSError):
            self.emit(Bad(self.clock(), self.source, "send_failed"))


def make(ctx: Any) -> CanLink:
    """The ``can`` link of :data:`orchardnav.node.links.LINKS` (``[can]``: bus and DBC)."""
    cfg = ctx.cfg.can
    if not cfg.dbc:
        raise UserError("--can needs --dbc FILE")
    db = load_dbc(cfg.dbc)
    bus = open_bus(cfg.bus)
    try:
        return CanLink(bus, db, cfg, ctx.emit, ctx.clock)
    except UserError:
        bus.shutdown()
        raise
