"""The ablation ladder: what each of the paper's four changes buys.

The paper's improved A* adds four things to its "before" method. Five
variants, each adding one, form the ladder (bundled as [[variants]]):

| rung | label | adds |
|---|---|---|
| L0 | astar-conventional | the "before": weighted A* on Fig. 8 (left) |
| L1 | ladder-1-neighbourhood (= weighted-astar) | the heading-limited neighbourhood |
| L2 | ladder-2-posture | the posture term k abs(theta_c - theta_e) |
| L3 | ladder-3-exp-risk | the exp(P_U) segment of the heuristic |
| L4 | pf-astar | Bezier smoothing |

For every query that both a rung and the rung below answered with a path
(certified collision-free and at the goal, drivable or not), the section
shows the change from the rung below: ratios of medians for expansions,
collision checks, time and length, differences of medians for max turn, max
heading change and min clearance, and the drivable share of each. A
geometric mean over the queries sums each ratio up. The paper's three
claims (faster, shorter, smoother) are then traced to the rungs that produce
them, and checked for L4 against L0, the paper's own baseline.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from tunnelbench.bench.report.tables import collision_free_only, md_table

RUNGS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("L0", ("astar-conventional",), "the paper's before: weighted A* on Fig. 8 (left)"),
    ("L1", ("ladder-1-neighbourhood", "weighted-astar"), "+ the heading-limited neighbourhood"),
    ("L2", ("ladder-2-posture",), "+ the posture term k |theta_c - theta_e|"),
    ("L3", ("ladder-3-exp-risk",), "+ the exp(P_U) segment of the heuristic"),
    ("L4", ("pf-astar",), "+ Bezier smoothing (the paper's improved A*)"),
)
# metric, title, how a change is shown ("ratio" of medians or "diff" of medians)
METRICS: tuple[tuple[str, str, str], ...] = (
    ("expansions", "expansions", "ratio"),
    ("collision_checks", "collision checks", "ratio"),
    ("time_s", "time", "ratio"),
    ("length_m", "length", "ratio"),
    ("max_turn_rad", "max turn (rad)", "diff"),
    ("max_heading_change_rad", "max heading change (rad)", "diff"),
    ("min_clearance_m", "min clearance (m)", "diff"),
)
NEGLIGIBLE = 0.01  # a geometric-mean ratio within 1 % of 1 buys nothing
CLAIMS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("faster", "lower time and fewer expansions", ("time_s", "expansions")),
    ("shorter", "a shorter path", ("length_m",)),
    (
        "smoother",
        "a smaller max turn and max heading change",
        ("max_turn_rad", "max_heading_change_rad"),
    ),
)


@dataclass(frozen=True)
class RungStats:
    """Medians of one rung on one (scenario, query) over its answered runs."""

    rung: str
    variant: str
    answered: int
    runs: int
    drivable: float  # share of answered runs that are drivable
    medians: dict[str, float]


def rung_variants(frame: pd.DataFrame) -> dict[str, str]:
    """rung -> the variant label that plays it in these runs (first match)."""
    present = set(frame["variant"].unique())
    out = {}
    for rung, labels, _ in RUNGS:
        found = next((v for v in labels if v in present), None)
        if found is not None:
            out[rung] = found
    return out


def rung_stats(g: pd.DataFrame, rung: str, variant: str) -> RungStats:
    """The answered runs' medians of one variant on one query (g: its runs)."""
    ok = g[collision_free_only(g)]
    med = {m: float(ok[m].median()) if len(ok) and m in ok else math.nan for m, _, _ in METRICS}
    drivable = float(ok["drivable"].fillna(False).astype(bool).mean()) if len(ok) else math.nan
    return RungStats(rung, variant, len(ok), len(g), drivable, med)


def ladder_table(frame: pd.DataFrame) -> dict[tuple[str, str], dict[str, RungStats]]:
    """(scenario, query) -> rung -> its stats, for the queries any rung ran."""
    rungs = rung_variants(frame)
    out: dict[tuple[str, str], dict[str, RungStats]] = {}
    for (scen, query), g in frame.groupby(["scenario", "query"], sort=False):
        row = {}
        for rung, variant in rungs.items():
            mine = g[g["variant"] == variant]
            if len(mine):
                row[rung] = rung_stats(mine, rung, variant)
        if row:
            out[(str(scen), str(query))] = row
    return out


def change(metric: str, how: str, upper: RungStats, lower: RungStats) -> float:
    """upper's median over lower's (ratio) or minus it (diff); nan without both."""
    a, b = upper.medians.get(metric, math.nan), lower.medians.get(metric, math.nan)
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if how == "ratio":
        return a / b if b > 0 else math.nan
    return a - b


def gmean(values: Sequence[float]) -> float:
    vals = [v for v in values if not math.isnan(v) and v > 0]
    return float(np.exp(np.mean(np.log(vals)))) if vals else math.nan


def amean(values: Sequence[float]) -> float:
    vals = [v for v in values if not math.isnan(v)]
    return float(np.mean(vals)) if vals else math.nan


def step_changes(
    table: dict[tuple[str, str], dict[str, RungStats]], upper: str, lower: str
) -> tuple[list[list[str]], dict[str, float]]:
    """Per-query rows of the change from rung `lower` to `upper`, and the summary
    (geometric mean of ratios, mean of differences) per metric."""
    rows, per_metric = [], {m: [] for m, _, _ in METRICS}
    for (scen, query), row in table.items():
        if upper not in row or lower not in row:
            continue
        u, lo = row[upper], row[lower]
        cells = [scen, query]
        for m, _, how in METRICS:
            v = change(m, how, u, lo)
            per_metric[m].append(v)
            cells.append(_show(v, how))
        cells.append(f"{_pct(lo.drivable)} -> {_pct(u.drivable)}")
        rows.append(cells)
    summary = {
        m: (gmean(v) if how == "ratio" else amean(v))
        for (m, _, how), v in zip(METRICS, per_metric.values(), strict=True)
    }
    summary["queries"] = len(rows)
    return rows, summary


def _show(v: float, how: str) -> str:
    if math.isnan(v):
        return "-"
    return f"x{v:.3g}" if how == "ratio" else f"{v:+.4f}"


def _pct(v: float) -> str:
    return "-" if math.isnan(v) else f"{v:.0%}"


def claim_verdicts(table: dict[tuple[str, str], dict[str, RungStats]]) -> list[str]:
    """For each claim: the rungs that produce it, and L4 against L0."""
    order = [r for r, _, _ in RUNGS]
    lines = []
    for claim, meaning, metrics in CLAIMS:
        producers = []
        for lower, upper in itertools.pairwise(order):
            _, s = step_changes(table, upper, lower)
            if s["queries"] and all(_improves(m, s[m]) for m in metrics):
                producers.append(upper)
        _, whole = step_changes(table, "L4", "L0")
        if not whole["queries"]:
            verdict = "cannot be checked against L0: no query has answered runs of both"
        else:
            held = [m for m in metrics if _improves(m, whole[m])]
            verdict = (
                f"holds against L0 over {whole['queries']} queries"
                if len(held) == len(metrics)
                else f"does not hold against L0 over {whole['queries']} queries"
            )
            verdict += " (" + ", ".join(f"{m} {_show(whole[m], _how(m))}" for m in metrics) + ")"
        made = ", ".join(producers) if producers else "no single rung"
        lines.append(f"- **{claim}** ({meaning}): produced by {made}; {verdict}.")
    base = [row["L0"].drivable for row in table.values() if "L0" in row and row["L0"].answered]
    if base and np.mean(base) < 1:
        lines.append(
            f"- Against L0 these compare with paths the machine cannot drive: only "
            f"{np.mean(base):.0%} of L0's answered runs are drivable (a grid A* whose poses "
            "keep one heading slides sideways, so its heading never changes)."
        )
    return lines


def _how(metric: str) -> str:
    return next(how for m, _, how in METRICS if m == metric)


def _improves(metric: str, value: float) -> bool:
    """A change that lowers the metric by more than NEGLIGIBLE (ratio) or at all (diff)."""
    if math.isnan(value):
        return False
    return value < 1 - NEGLIGIBLE if _how(metric) == "ratio" else value < -1e-9


def ladder_section(frame: pd.DataFrame) -> list[str]:
    """## What each contribution buys: the ladder, one step at a time, and the claims."""
    table = ladder_table(frame)
    rungs = rung_variants(frame)
    if len(rungs) < 2:
        return []
    md = [
        "## What each contribution buys",
        "",
        'The paper\'s improved A* adds four things to its "before" method; each rung of '
        "the ladder adds one. Medians over the runs that returned a path certified "
        "collision-free and at the goal (drivable or not); a change is the ratio "
        "(x) or difference (+/-) of the medians against the rung below, per query, "
        "then the geometric mean of the ratios (mean of the differences) over the "
        "queries both rungs answered. Max turn is the paper's figure and cannot see "
        "turns in place; max heading change can. Expansions and collision checks do "
        "not depend on the hardware; time does.",
        "",
        md_table(
            ["rung", "variant", "adds"],
            [[r, rungs.get(r, "(not run)"), text] for r, _, text in RUNGS],
        ),
        "",
    ]
    order = [r for r, _, _ in RUNGS]
    heads = ["scenario", "query", *(t for _, t, _ in METRICS), "drivable (below -> this)"]
    summary_rows = []
    for lower, upper in itertools.pairwise(order):
        if lower not in rungs or upper not in rungs:
            continue
        rows, s = step_changes(table, upper, lower)
        md += [f"### {upper} against {lower}: {dict((r, t) for r, _, t in RUNGS)[upper]}", ""]
        md += [md_table(heads, rows) if rows else "No query has answered runs of both rungs.", ""]
        summary_rows.append(
            [f"{upper} / {lower}", s["queries"], *(_show(s[m], how) for m, _, how in METRICS)]
        )
    if summary_rows:
        md += [
            "### The ladder in one table (geometric means over queries)",
            "",
            md_table(["step", "queries", *(t for _, t, _ in METRICS)], summary_rows),
            "",
        ]
    md += ["### The paper's claims, rung by rung", "", *claim_verdicts(table), ""]
    return md
