"""Sweeps: the per-value table, the thresholds of each variant, the figures worth drawing.

A sweep runs one scenario at several values of a key (say tunnel.width). The
tables pool the queries of each value; sweep_thresholds() gives, per query and
variant, the hardest swept value at which the variant still has a valid run
and the easiest at which it has none (the sweep's `harder` says which way is
harder: smaller values, as for a width, or larger, as for an obstacle).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from tunnelbench.bench.report.tables import (
    base_name,
    collision_free_only,
    fmt,
    grouped,
    md_table,
    motion_classes,
    num,
    scenario_order,
    share,
    valid_runs,
)
from tunnelbench.bench.scenario import HARDER
from tunnelbench.planners.status import STATUSES, Status


def sweep_groups(frame: pd.DataFrame) -> dict[tuple[str, str], list[str]]:
    """(base scenario, swept keys) -> its swept scenario names, in frame order."""
    groups: dict[tuple[str, str], list[str]] = {}
    for name, sweep in scenario_order(frame):
        if sweep:
            groups.setdefault((base_name(name, sweep), ",".join(sweep)), []).append(name)
    return groups


PICKS_PER_QUERY = 4


def sweep_picks(
    frame: pd.DataFrame, names: Sequence[str], most: int = PICKS_PER_QUERY
) -> list[tuple[str, str]]:
    """(scenario, query) pairs of a sweep worth a path figure.

    Per query: the first and last swept value (in sweep order) and the values
    where the set of variants with a valid run changes most from the previous
    value's (the most variants gained or lost), at most `most` values in all,
    in sweep order. This bounds the figures (and the time) of long sweeps.
    """
    picks = []
    for qname in frame["query"].unique():
        here = [n for n in names if ((frame["scenario"] == n) & (frame["query"] == qname)).any()]
        valid = [
            frozenset(
                valid_runs(frame[(frame["scenario"] == n) & (frame["query"] == qname)])["variant"]
            )
            for n in here
        ]
        ends = {0, len(here) - 1}
        changes = sorted(
            (k for k in range(1, len(here)) if valid[k] != valid[k - 1] and k not in ends),
            key=lambda k: (-len(valid[k] ^ valid[k - 1]), k),
        )
        chosen = sorted(ends | set(changes[: max(0, most - len(ends))]))
        picks += [(here[k], qname) for k in chosen]
    return picks


def _sweep_value_text(sweep: Mapping[str, Any]) -> str:
    return ", ".join(
        f"{k} = {v:g}" if isinstance(v, (int, float)) else f"{k} = {v}" for k, v in sweep.items()
    )


def sweep_markdown(frame: pd.DataFrame) -> str:
    """Per swept value x variant, pooled over queries: success, collision-free only,
    failures, median time and clearance over valid runs.

    One table per motion class, drives-like-the-machine first.
    """
    rows = []
    classes = motion_classes(frame)
    for (_scen, variant), g in frame.groupby(["scenario", "variant"], sort=False):
        ok = valid_runs(g)
        failures = ", ".join(
            f"{int((g['status'] == s).sum())} {s}"
            for s in STATUSES
            if s != Status.SOLVED and (g["status"] == s).any()
        )
        rows.append(
            {
                "motion_class": classes.get(variant, ""),
                "cells": [
                    _sweep_value_text(g["sweep"].iloc[0]),
                    variant,
                    len(g),
                    share(len(ok), len(g)),
                    share(int(collision_free_only(g).sum()), len(g)),
                    failures or "-",
                    fmt(ok["time_s"].median() if len(ok) else math.nan, ".3g"),
                    fmt(ok["min_clearance_m"].median() if len(ok) else math.nan, ".4f"),
                ],
            }
        )
    headers = [
        "value",
        "variant",
        "runs",
        "success",
        "collision-free only",
        "failures",
        "time s median",
        "min clearance m median",
    ]
    table = pd.DataFrame(rows, columns=["motion_class", "cells"])
    text = grouped(table, lambda sub: md_table(headers, sub["cells"]))
    return text + "\n\nPooled over the queries of each value; per query see summary.csv."


THRESHOLD_COLUMNS = (
    "query",
    "variant",
    "motion_class",
    "values",
    "hardest_valid",
    "easiest_without_valid",
    "monotone",
    "hardest_collision_free",
)


def sweep_thresholds(frame: pd.DataFrame, key: str, harder: str = "smaller") -> pd.DataFrame:
    """Per query x variant of a one-key sweep: where valid runs start and stop.

    harder says which way the sweep gets harder: "smaller" (a tunnel width, a
    chamfer) or "larger" (the size of parked equipment). hardest_valid: the
    hardest swept value with at least one valid run; easiest_without_valid:
    the easiest value with none (NaN when there is no such value). monotone
    is False when a variant has no valid run at a value easier than one where
    it has: the sweep does not order it. hardest_collision_free: the hardest
    value with a collision-free-only run (certified free and at the goal,
    drivable or not), the figure a holonomic reference reaches. Values that
    are not numbers are left out.
    """
    if harder not in HARDER:
        raise ValueError(f"harder must be one of {HARDER}, got {harder!r}")
    hardest, easiest = (min, max) if harder == "smaller" else (max, min)
    classes = motion_classes(frame)
    rows = []
    for (query, variant), g in frame.groupby(["query", "variant"], sort=False):
        ok_at: dict[float, bool] = {}
        free_at: set[float] = set()
        for _scen, runs in g.groupby("scenario", sort=False):
            value = num(runs["sweep"].iloc[0].get(key))
            if not math.isnan(value):
                ok_at[value] = ok_at.get(value, False) or not valid_runs(runs).empty
                if collision_free_only(runs).any():
                    free_at.add(value)
        if not ok_at:
            continue
        good = [v for v, ok in ok_at.items() if ok]
        bad = [v for v, ok in ok_at.items() if not ok]
        limit = hardest(good) if good else math.nan
        fails = easiest(bad) if bad else math.nan
        rows.append(
            {
                "query": query,
                "variant": variant,
                "motion_class": classes.get(variant, ""),
                "values": len(ok_at),
                "hardest_valid": limit,
                "easiest_without_valid": fails,
                "monotone": not (good and bad and hardest(limit, fails) == limit),
                "hardest_collision_free": hardest(free_at) if free_at else math.nan,
            }
        )
    return pd.DataFrame(rows, columns=THRESHOLD_COLUMNS)


def thresholds_markdown(frame: pd.DataFrame, key: str, harder: str = "smaller") -> str:
    """The thresholds table of one sweep, one table per motion class."""
    if "," in key:
        return f"(No thresholds: the sweep varies several keys together, {key}.)"
    table = sweep_thresholds(frame, key, harder)
    if table.empty:
        return f"(No thresholds: the values of {key} are not numbers.)"
    hard, easy = ("smallest", "largest") if harder == "smaller" else ("largest", "smallest")
    easier = "larger" if harder == "smaller" else "smaller"

    def render(rows: pd.DataFrame) -> str:
        cells = []
        for _, r in rows.iterrows():
            note = "" if r["monotone"] else f"not monotone: no valid run at a {easier} value"
            cells.append(
                [
                    r["query"],
                    r["variant"],
                    fmt(r["hardest_valid"], "g"),
                    fmt(r["easiest_without_valid"], "g"),
                    fmt(r["hardest_collision_free"], "g"),
                    note,
                ]
            )
        headers = [
            "query",
            "variant",
            f"{hard} {key} with a valid run",
            f"{easy} {key} without one",
            f"{hard} {key} collision-free only",
            "note",
        ]
        return md_table(headers, cells)

    return grouped(table, render) + (
        "\n\n'-': the variant has a valid run at no swept value (first column) or at "
        "every one (second column). collision-free only: a path certified free and at the "
        "goal, drivable or not (what a planner that ignores the motion model reaches)."
    )
