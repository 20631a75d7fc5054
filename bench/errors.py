"""User errors: one line on stderr and exit status 2, never a traceback."""

from __future__ import annotations

from tunnelbench.planners.base import suggest

__all__ = ["UserError", "suggest"]


class UserError(Exception):
    """Bad input from the user: a file, a name or a value that cannot be used."""
