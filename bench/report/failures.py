"""Why runs fail: a reason per run, failures.csv, counts by reason, goals never reached.

Every run that is not valid gets one reason: its status and, for an invalid
path, the kind of the validator's first problem ("invalid: slip"), for a
planner's failure the first clause of its message without the figures in
parentheses and with numbers as N ("failed: start inside the planner's
safety margin", "failed: open list empty after N expansions"). A timeout
is "timeout". failures.csv lists every such run; report.md shows the counts.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import pandas as pd

from tunnelbench.bench.report.tables import (
    FLAG_COLUMNS,
    FLAG_TEXT,
    class_rank,
    fmt,
    grouped,
    has_path,
    md_table,
    missing,
    motion_classes,
    valid_runs,
)
from tunnelbench.planners.status import STATUSES, Status

FAILURE_COLUMNS = (
    "scenario",
    "query",
    "variant",
    "motion_class",
    "repeat",
    "seed",
    "status",
    "reason",
    "flags",
    "message",
)

# The validator's problems (geometry.validation, geometry.motion) by how they start.
_PROBLEM_KINDS = (
    (r"collides\b", "collides"),
    (r"not certified free\b", "not certified collision-free"),
    (r"slip\b", "slip"),
    (r"turn in place\b", "pivot not allowed"),
    (r"drives backwards\b", "reversing not allowed"),
    (r"heading\b", "heading limit"),
    (r"curvature\b", "curvature bound"),
    (r"starts .* from the start\b", "start missed"),
    (r"starts .* off the start heading\b", "start heading missed"),
    (r"ends .* from the goal\b", "goal missed"),
    (r"ends .* off the goal heading\b", "goal heading missed"),
    (r"malformed path\b", "malformed path"),
)
_MAX_REASON = 90


def problem_kind(problem: str) -> str:
    """The kind of one validator problem, e.g. "slip" for "slip 7.3 deg > 2 at pose 14"."""
    text = problem.strip()
    for pattern, kind in _PROBLEM_KINDS:
        if re.match(pattern, text):
            return kind
    return _clause(text)


def _clause(message: str) -> str:
    """The first clause of a message, without parenthesised figures, on one line."""
    lines = str(message).strip().splitlines()
    first = lines[0].split("; ", 1)[0] if lines else ""
    first = re.sub(r"\s*\([^)]*\)", "", first)
    # Counts and sizes vary from run to run; a signal or an exit status does not.
    first = re.sub(r"(?<!signal )(?<!status )(?<![\w.])-?\d+(?:\.\d+)?(?:e-?\d+)?\b", "N", first)
    first = " ".join(first.split()).rstrip(" .;:,")
    error = re.match(r"(\w+(?:Error|Exception|Interrupt))\b", first)
    if error:  # an exception's own text varies from run to run
        return error.group(1)
    return first if len(first) <= _MAX_REASON else first[: _MAX_REASON - 3] + "..."


def failure_reason(status: str, message: Any) -> str:
    """One reason for a run that is not valid: its status and the kind of its first problem."""
    status = str(status)
    if status == Status.TIMEOUT:
        return status
    text = "" if missing(message) else str(message)
    if status == Status.INVALID:
        first = text.split("; ", 1)[0]
        return f"{status}: {problem_kind(first)}" if first.strip() else status
    clause = _clause(text)
    return f"{status}: {clause}" if clause else status


def not_valid(frame: pd.DataFrame) -> pd.DataFrame:
    """Every run that is not a valid solved run, in frame order."""
    return frame[~frame.index.isin(valid_runs(frame).index)]


def failures_table(frame: pd.DataFrame) -> pd.DataFrame:
    """failures.csv: every failed, timed-out, invalid or crashed run with its reason.

    flags names the flags set (collides, not_drivable, goal_missed), joined
    by "+"; motion_class is the variant's class.
    """
    bad = not_valid(frame)
    classes = motion_classes(frame)
    rows = []
    for _, r in bad.iterrows():
        flags = "+".join(f for f in FLAG_COLUMNS if not missing(r[f]) and bool(r[f]))
        rows.append(
            {
                "scenario": r["scenario"],
                "query": r["query"],
                "variant": r["variant"],
                "motion_class": classes.get(r["variant"], ""),
                "repeat": r["repeat"],
                "seed": r["seed"],
                "status": r["status"],
                "reason": _reason(r, flags),
                "flags": flags,
                "message": "" if missing(r["message"]) else str(r["message"]),
            }
        )
    return pd.DataFrame(rows, columns=FAILURE_COLUMNS)


def _reason(row: pd.Series, flags: str) -> str:
    """failure_reason, or for an invalid run without a message its first flag."""
    reason = failure_reason(row["status"], row["message"])
    if reason == Status.INVALID and flags:
        return f"{reason}: {FLAG_TEXT[flags.split('+')[0]]}"
    return reason


def _status_rank(reason: str) -> int:
    status = reason.split(":", 1)[0]
    return STATUSES.index(status) if status in STATUSES else len(STATUSES)


def reason_counts(failures: pd.DataFrame) -> pd.DataFrame:
    """Per motion class and reason: the number of runs and how they split over variants.

    Columns motion_class, reason, runs, variants ("grid-astar 12, ..."),
    ordered by class, then by status (in Status order), then by count.
    """
    rows = []
    for (motion_class, reason), g in failures.groupby(["motion_class", "reason"], sort=False):
        per = g["variant"].value_counts()
        per = per.sort_index().sort_values(ascending=False, kind="stable")
        rows.append(
            {
                "motion_class": motion_class,
                "reason": reason,
                "runs": len(g),
                "variants": ", ".join(f"{v} {n}" for v, n in per.items()),
            }
        )
    rows.sort(
        key=lambda r: (
            class_rank(r["motion_class"]),
            r["motion_class"],
            _status_rank(r["reason"]),
            -r["runs"],
            r["reason"],
        )
    )
    return pd.DataFrame(rows, columns=["motion_class", "reason", "runs", "variants"])


def reason_counts_markdown(failures: pd.DataFrame) -> str:
    """The counts by reason of every run that is not valid, grouped by motion class."""
    if failures.empty:
        return "Every run is valid."
    counts = reason_counts(failures)
    return grouped(
        counts,
        lambda rows: md_table(
            ["reason", "runs", "by variant"],
            [[r["reason"], int(r["runs"]), r["variants"]] for _, r in rows.iterrows()],
        ),
    )


# ----- goals never reached ---------------------------------------------------------------
_TOLERANCE = re.compile(r"from the goal \(tolerance ([0-9.eE+-]+)\)")


def recorded_goal_tol(messages: pd.Series) -> float | None:
    """The goal tolerance the validator named in its problems, if any message holds one."""
    for msg in messages.dropna():
        m = _TOLERANCE.search(str(msg))
        if m:
            return float(m.group(1))
    return None


def never_reached_lines(frame: pd.DataFrame, goal_tol: Mapping[str, float | None]) -> list[str]:
    """A line per variant that never reaches the goal within goal_tol.

    A variant qualifies when the validator judged some of its paths and none
    reached the goal, or when it returned no path at all and its failed runs
    carry the planner's own goal error (stats goal_error_m). goal_tol maps a
    scenario name of frame to its tolerance (None: unknown; the tolerance
    named in the validator's messages is used then). The line gives the
    median goal error. Nothing here loosens the tolerance.
    """
    lines = []
    for variant, g in frame.groupby("variant", sort=False):
        judged = g[g["goal_reached"].notna()]
        if len(judged):
            if judged["goal_reached"].astype(bool).any():
                continue
            errors = judged["goal_error_m"].dropna()
        elif not has_path(g).any():
            errors = g.loc[g["status"] != Status.SOLVED, "goal_error_m"].dropna()
        else:
            continue
        if not len(errors):
            continue
        tol = _tolerance_text(g, goal_tol)
        median = fmt(errors.median(), ".4g")
        if len(judged):
            what = (
                f"none of its {len(judged)} runs with a path reaches the goal within the "
                f"tolerance ({tol}); median goal error {median} m over those runs"
            )
        else:
            what = (
                f"none of its {len(g)} runs returned a path; the planner reports a median "
                f"goal error of {median} m ({tol})"
            )
        lines.append(
            f"- `{variant}` never reaches the goal: {what}. It counts as solved only "
            "within the tolerance, which is not loosened for it."
        )
    return lines


def _tolerance_text(g: pd.DataFrame, goal_tol: Mapping[str, float | None]) -> str:
    tols = {goal_tol.get(s) for s in g["scenario"].unique()} - {None}
    if not tols and recorded_goal_tol(g["message"]) is not None:
        tols = {recorded_goal_tol(g["message"])}
    if not tols:
        return "goal_tol unknown: the scenario file was not found"
    return f"goal_tol = {', '.join(f'{t:g}' for t in sorted(tols))} m"
