"""User-facing errors: one line naming the file, field or line; the CLI exits with code 2."""

from __future__ import annotations


class UserError(Exception):
    """Bad input from the user (config, path, log). The CLI prints ``error: <msg>`` and exits 2."""
