"""The outcome of a run, importable without numpy (the runner's workers need it early)."""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """Outcome of a run. A planner returns the first four; the runner adds
    invalid (a path that fails exact validation) and crashed (the planner
    raised or its process died)."""

    SOLVED = "solved"
    FAILED = "failed"
    TIMEOUT = "timeout"
    INVALID_QUERY = "invalid_query"
    INVALID = "invalid"
    CRASHED = "crashed"


STATUSES: tuple[str, ...] = tuple(s.value for s in Status)
