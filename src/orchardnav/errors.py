"""Errors and the one CLI failure path.

``UserError`` is bad input from the user (a config, a path, a log): the CLI prints
``error: <msg>`` on one line and exits 2. It subclasses :class:`ValueError`, so callers that
catch ``ValueError`` keep working. Library code raises it (not a bare ``ValueError``) when the
input, not the code, is wrong; any other exception reaching the CLI is a bug and is reported as
one (exit 1), with the traceback when ``ORCHARDNAV_DEBUG=1`` or ``--debug`` is given.
"""

from __future__ import annotations

import os

#: Where to report a bug (README "Reporting a bug").
REPORT_AT = "the orchardnav issue tracker (see README, 'Reporting a bug')"

#: Environment switch that makes the CLI print tracebacks.
DEBUG_ENV = "ORCHARDNAV_DEBUG"


class UserError(ValueError):
    """Bad input from the user (config, path, log). The CLI prints ``error: <msg>`` and exits 2."""


def debug_enabled() -> bool:
    """True when ``ORCHARDNAV_DEBUG`` is set to anything but ``""``/``0``/``false``/``no``."""
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no", "off")


def one_line(msg: object) -> str:
    """``msg`` with every run of whitespace (newlines included) collapsed to one space."""
    return " ".join(str(msg).split())


def bug_message(exc: BaseException) -> str:
    """The one line printed for an exception that is not bad input (a bug)."""
    return (
        f"error: internal error (a bug): {type(exc).__name__}: {one_line(exc)} — please report "
        f"it with {DEBUG_ENV}=1 output at {REPORT_AT}"
    )


__all__ = ["DEBUG_ENV", "REPORT_AT", "UserError", "bug_message", "debug_enabled", "one_line"]
