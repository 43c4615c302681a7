"""A reader thread with a stop flag, a clock and reconnect back-off."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

Emit = Callable[[Any], None]
Clock = Callable[[], float]


class Backoff:
    """Reconnect delays [s]: ``first``, doubling up to ``cap``; :meth:`reset` on success."""

    def __init__(self, first: float = 0.2, cap: float = 5.0) -> None:
        self.first, self.cap = float(first), float(cap)
        self.delay = self.first

    def next(self) -> float:
        d = self.delay
        self.delay = min(self.cap, self.delay * 2.0)
        return d

    def reset(self) -> None:
        self.delay = self.first


class ReaderThread(threading.Thread):
    """Base of the transports' threads: ``emit`` puts an event on the node's queue,
    ``clock()`` is the node's clock [s], ``stopping`` is set to end the thread."""

    def __init__(self, name: str, emit: Emit, clock: Clock) -> None:
        super().__init__(name=f"orchardnav-{name}", daemon=True)
        self.source = name
        self.emit = emit
        self.clock = clock
        self.stopping = threading.Event()
        self.backoff = Backoff()

    def stop(self) -> None:
        self.stopping.set()

    def wait_retry(self) -> None:
        """Sleep the next back-off delay (returns early when stopping)."""
        self.stopping.wait(self.backoff.next())
