"""The paper's values beside ours, and the paper's claims checked from the data.

The paper's two methods are played by two variants (ROLES): its "before" by
astar-conventional (weighted A* on the 8-connected grid of Fig. 8 left: L0 of
the ablation ladder, the paper's own baseline), its "after" by pf-astar (L4).
paper_rows() puts the paper's Table 3/6 values beside our medians, with our
expansions and collision checks per run next to time: time compares machines,
they compare algorithms. role_ratios() and claims_markdown() check whether
the "after" method is shorter, smoother, faster and cheaper than the "before"
one, per query and over all queries. Which of the paper's four changes buys
what is the ladder's business (bench/report/ladder.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from tunnelbench.bench.report.tables import SPEC, fmt, md_table, missing

# The paper's two methods and the variants that play them here: its "before" as
# printed (L0 of the ladder) and its improved A* (L4).
ROLES = {"before": "astar-conventional", "after": "pf-astar"}
BELOW_BOUND = "below straight-line bound"
# Hardware-free cost figures, medians per valid run (summary columns <name>_median).
COSTS = ("expansions", "collision_checks")
PAPER_GIVES_NO_COSTS = "not given"


def _summary_row(summary: pd.DataFrame, scenario: str, query: str, variant: str) -> Any:
    sel = summary[
        (summary["scenario"] == scenario)
        & (summary["query"] == query)
        & (summary["variant"] == variant)
    ]
    return None if sel.empty else sel.iloc[0]


def _ratio(ours: Any, paper: Any) -> float:
    if missing(ours) or missing(paper) or not paper:
        return math.nan
    return float(ours) / float(paper)


def straight_line(query: Any) -> float:
    """Distance between the query's start and goal positions (m)."""
    return float(math.hypot(query.goal[0] - query.start[0], query.goal[1] - query.start[1]))


def paper_rows(summary: pd.DataFrame, scenario: str, queries: Sequence[Any]) -> list[list[str]]:
    """One row per query x paper role: paper value, ours (median), ratio ours/paper;
    after time, our expansions and collision checks per run (the paper gives none)."""
    out = []
    for q in queries:
        if q.paper is None:
            continue
        for role, variant in ROLES.items():
            pv = getattr(q.paper, role)
            if pv is not None:
                r = _summary_row(summary, scenario, q.name, variant)
                out.append(_paper_row(q, role, variant, pv, r))
    return out


def _paper_row(q: Any, role: str, variant: str, pv: Any, r: Any) -> list[str]:
    straight = straight_line(q)
    ours_label = variant if r is not None else f"{variant} (no runs)"
    if r is not None:
        ours_label += f" ({int(r['valid_runs'])}/{int(r['runs'])} valid)"
    cells = [q.name, role, ours_label]
    for m, paper_value in (
        ("time_s", pv.time_s),
        ("length_m", pv.length_m),
        ("max_turn_rad", pv.max_turn_rad),
    ):
        ours = r[f"{m}_median"] if r is not None else math.nan
        ratio = _ratio(ours, paper_value)
        cells += [fmt(paper_value, "g"), fmt(ours, SPEC[m][0]), fmt(ratio, ".3f")]
        if m == "time_s":
            cells += [PAPER_GIVES_NO_COSTS, *(fmt(cost_median(r, c), ".0f") for c in COSTS)]
        if m == "length_m":
            cells.append(f"{straight:.4f}")
    heading = r["max_heading_change_rad_median"] if r is not None else math.nan
    cells.append(fmt(heading, SPEC["max_heading_change_rad"][0]))
    below = pv.length_m is not None and pv.length_m < straight - 1e-9
    cells.append(BELOW_BOUND if below else "")
    return cells


def cost_median(row: Any, cost: str) -> float:
    """Median of a cost figure (expansions, collision_checks) over the row's valid runs;
    nan when the summary does not carry it."""
    if row is None:
        return math.nan
    value = row.get(f"{cost}_median", math.nan)
    return math.nan if missing(value) else float(value)


PAPER_HEADERS = (
    "query",
    "paper role",
    "ours",
    "paper time s",
    "ours time s",
    "time ours/paper",
    "paper expansions",
    "ours expansions",
    "ours collision checks",
    "paper length m",
    "ours length m",
    "length ours/paper",
    "straight line m",
    "paper max turn rad",
    "ours max turn rad",
    "max turn ours/paper",
    "ours max heading change rad",
    "check",
)

TURN_NOTE = (
    "max turn is the paper's figure: the largest change of the direction of motion "
    "between consecutive segments of the track. It cannot see turns in place (pivots), "
    "which change the heading without moving; max heading change is the largest heading "
    "change between consecutive poses, pivots included. The paper gives no max heading "
    "change."
)
COST_NOTE = (
    "Time ours/paper compares machines (ours against the paper's i5-8250U laptop, "
    "language not stated; our milliseconds are mostly Python overhead). Expansions "
    "(nodes closed) and collision checks (poses the planner's collision model "
    "evaluated), medians per valid run, compare algorithms: they do not depend on the "
    "hardware. The paper gives no expansions and no collision checks, so they have no "
    "ours/paper ratio."
)
# sections prints PIVOT_NOTE under the paper-vs-ours table: both notes.
PIVOT_NOTE = f"{TURN_NOTE} {COST_NOTE}"


@dataclass(frozen=True)
class RoleRatios:
    """Ratios of medians after/before of one query, ours and the paper's, per claim metric."""

    query: str
    ours: dict[str, float]
    paper: dict[str, float]


# (metric, adjective, noun) of each claim; smoother is checked on both turn figures,
# faster on time (our machine, both roles) and on expansions (hardware-free).
_CLAIMS = (
    ("length_m", "shorter", "length"),
    ("max_turn_rad", "smoother (smaller max turn)", "max turn"),
    (
        "max_heading_change_rad",
        "smoother by max heading change (pivots included)",
        "max heading change",
    ),
    ("time_s", "faster", "planning time"),
    ("expansions", "cheaper (fewer expansions, hardware-free)", "expansions"),
)


def _median(row: Any, metric: str) -> float:
    return cost_median(row, metric) if metric in COSTS else row[f"{metric}_median"]


def role_ratios(summary: pd.DataFrame, scenario: str, queries: Sequence[Any]) -> list[RoleRatios]:
    """after / before (pf-astar / astar-conventional) ratios of medians per query where
    both have valid runs."""
    out = []
    for q in queries:
        after = _summary_row(summary, scenario, q.name, ROLES["after"])
        before = _summary_row(summary, scenario, q.name, ROLES["before"])
        if after is None or before is None or not after["valid_runs"] or not before["valid_runs"]:
            continue
        ours = {m: _ratio(_median(after, m), _median(before, m)) for m, _, _ in _CLAIMS}
        paper = {}
        for m, _, _ in _CLAIMS:
            pa = getattr(q.paper.after, m, None) if q.paper and q.paper.after else None
            pb = getattr(q.paper.before, m, None) if q.paper and q.paper.before else None
            paper[m] = _ratio(pa, pb)
        out.append(RoleRatios(q.name, ours, paper))
    return out


def _gmean(values: Sequence[float]) -> float:
    vals = [v for v in values if not missing(v) and v > 0]
    return float(np.exp(np.mean(np.log(vals)))) if vals else math.nan


NEGLIGIBLE = 0.01  # a ratio of medians within 1% of 1 is called negligible


def _magnitude(gm: float) -> str:
    if missing(gm):
        return "n/a"
    if gm < 1:
        return f"{(1 - gm) * 100:.3g}% lower"
    if gm < 2:
        return f"{(gm - 1) * 100:.3g}% higher"
    return f"{gm:.3g} times as high"


def claims_markdown(ratios: Sequence[RoleRatios], where: str, unchecked: str = "") -> str:
    """Whether the paper's "after" (pf-astar) is shorter, smoother, faster and cheaper
    than its "before" (astar-conventional, L0 of the ladder), from the data.

    Per claim: in how many queries the ratio of medians after/before is below
    1, its geometric mean over the queries and range, and the paper's own
    after/before ratio on the same queries (the paper gives no expansions).
    """
    a, b = ROLES["after"], ROLES["before"]
    roles = (
        f"the paper's 'before' is {b} (L0 of the ladder, the paper's own baseline: weighted "
        f"A* on the 8-connected grid of Fig. 8 left), its 'after' {a} (L4); which rung buys "
        "what is in 'What each contribution buys'"
    )
    if not ratios:
        reason = unchecked or f"no query has valid runs of both {a} and {b}"
        return f"- {where}: cannot be checked: {reason}. ({roles[0].upper()}{roles[1:]}.)"
    lines = []
    for m, adjective, noun in _CLAIMS:
        vals = [r.ours[m] for r in ratios if not missing(r.ours[m])]
        if not vals:
            lines.append(f"- {where}, {noun}: no comparable medians.")
            continue
        n, wins, gm = len(vals), sum(v < 1 for v in vals), _gmean(vals)
        if wins == n:
            verdict = f"yes: {a} is {adjective} than {b} in each of the {n} queries"
        elif wins == 0:
            verdict = f"no: {a} is not {adjective} than {b} in any of the {n} queries"
        else:
            verdict = f"only partly: {a} is {adjective} than {b} in {wins} of {n} queries"
        if not missing(gm) and abs(1 - gm) < NEGLIGIBLE:
            verdict += ", but the difference is negligible (under 1%)"
        paper_gm = _gmean([r.paper[m] for r in ratios])
        paper = (
            f"; the paper's after/before ratio on the same queries: {fmt(paper_gm, '.3f')} "
            f"({_magnitude(paper_gm)})"
            if not missing(paper_gm)
            else "; the paper gives no such figure for these queries"
        )
        lines.append(
            f"- {where}, {noun}: {verdict}. Ratio of medians {a}/{b}: geometric mean "
            f"{fmt(gm, '.4f')} ({_magnitude(gm)}), range {fmt(min(vals), '.4f')} to "
            f"{fmt(max(vals), '.4f')}{paper}."
        )
    lines.append(
        f"  ({len(ratios)} queries with valid runs of both variants; {roles}. Time is "
        "measured on one machine for both; expansions do not depend on it.)"
    )
    return "\n".join(lines)


def ratio_table(ratios: Sequence[RoleRatios]) -> str:
    """Per query, per claim metric: our ratio of medians and the paper's."""
    headers = ["query"]
    for _, _, noun in _CLAIMS:
        headers += [f"{noun}: ours", f"{noun}: paper"]
    rows = []
    for r in ratios:
        cells = [r.query]
        for m, _, _ in _CLAIMS:
            cells += [fmt(r.ours[m], ".4f"), fmt(r.paper[m], ".4f")]
        rows.append(cells)
    return md_table(headers, rows)


def missing_roles(summary: pd.DataFrame) -> str:
    """Why the claims cannot be checked: a role with no runs or no valid run ("" if none);
    a role whose paths are collision-free but not valid (it slides) says how many."""
    parts = []
    for variant in (ROLES["before"], ROLES["after"]):
        sel = summary[summary["variant"] == variant]
        if sel.empty:
            parts.append(f"no runs of {variant} were recorded")
        elif not sel["valid_runs"].sum():
            why = f"{variant} has no valid run ({int(sel['runs'].sum())} runs"
            free = int(sel["collision_free_runs"].sum()) if "collision_free_runs" in sel else 0
            if free:
                why += (
                    f"; {free} returned a path certified collision-free and at the goal that "
                    "the machine cannot drive"
                )
            parts.append(why + ")")
    return "; ".join(parts)
