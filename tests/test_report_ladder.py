"""The ablation ladder section, on synthetic run records with known figures."""

from __future__ import annotations

import math

import pytest

from tunnelbench.bench.report.ladder import (
    claim_verdicts,
    ladder_section,
    ladder_table,
    rung_variants,
    step_changes,
)
from tunnelbench.bench.report.tables import run_frame

# Per rung: expansions, time, length, max turn, max heading change, drivable.
FIGURES = {
    "astar-conventional": (400, 0.20, 5.60, 0.785, 0.785, False),
    "ladder-1-neighbourhood": (100, 0.05, 5.26, 0.080, 0.080, True),
    "ladder-2-posture": (80, 0.05, 5.26, 0.080, 0.080, True),
    "ladder-3-exp-risk": (80, 0.06, 5.25, 0.070, 0.070, True),
    "pf-astar": (80, 0.07, 5.248, 0.020, 0.070, True),
}


def record(variant, query, repeat, scale=1.0, answered=True):
    exp, t, length, turn, heading, drivable = FIGURES[variant]
    metrics = {
        "collision_free": answered,
        "certified": True,
        "goal_reached": answered,
        "drivable": drivable,
        "length_m": length * scale,
        "max_turn_rad": turn,
        "max_heading_change_rad": heading,
        "min_clearance_m": 0.3,
    }
    return {
        "type": "run",
        "scenario": "paper",
        "query": query,
        "planner": variant,
        "variant": variant,
        "repeat": repeat,
        "seed": repeat,
        "status": "solved" if drivable and answered else "invalid",
        "valid": drivable and answered,
        "motion_class": "machine",
        "time_s": t * scale,
        "metrics": metrics,
        "stats": {"expansions": exp, "collision_checks": 10 * exp},
        "path": [[0, 0, 0], [0, 1, 0]],
    }


def frame(records):
    return run_frame(records)


def full(scale_b=1.0):
    recs = []
    for v in FIGURES:
        for r in range(3):
            recs.append(record(v, "a", r))
            recs.append(record(v, "b", r, scale=scale_b))
    return frame(recs)


def test_rungs_are_found_by_label_with_weighted_astar_standing_in_for_l1():
    f = full()
    assert rung_variants(f) == {
        "L0": "astar-conventional",
        "L1": "ladder-1-neighbourhood",
        "L2": "ladder-2-posture",
        "L3": "ladder-3-exp-risk",
        "L4": "pf-astar",
    }
    recs = [
        {**record("ladder-1-neighbourhood", "a", 0), "variant": "weighted-astar"},
        record("pf-astar", "a", 0),
    ]
    assert rung_variants(frame(recs)) == {"L1": "weighted-astar", "L4": "pf-astar"}


def test_step_changes_are_ratios_and_differences_of_medians():
    table = ladder_table(full())
    rows, s = step_changes(table, "L1", "L0")
    assert s["queries"] == 2 and len(rows) == 2
    assert s["expansions"] == pytest.approx(100 / 400)
    assert s["collision_checks"] == pytest.approx(0.25)
    assert s["time_s"] == pytest.approx(0.25)
    assert s["length_m"] == pytest.approx(5.26 / 5.60)
    assert s["max_turn_rad"] == pytest.approx(0.080 - 0.785)
    assert rows[0][-1] == "0% -> 100%"  # L0 slides, L1 drives
    _, s4 = step_changes(table, "L4", "L3")
    assert s4["max_turn_rad"] == pytest.approx(0.020 - 0.070)
    assert s4["max_heading_change_rad"] == pytest.approx(0.0)


def test_unanswered_runs_do_not_enter_the_medians():
    recs = [record("astar-conventional", "a", r, answered=False) for r in range(3)]
    recs += [record("ladder-1-neighbourhood", "a", r) for r in range(3)]
    table = ladder_table(frame(recs))
    assert table[("paper", "a")]["L0"].answered == 0
    assert math.isnan(table[("paper", "a")]["L0"].medians["expansions"])
    rows, s = step_changes(table, "L1", "L0")
    assert s["queries"] == 1 and rows[0][2] == "-"


def test_claims_name_the_rungs_that_produce_them_and_check_l4_against_l0():
    lines = claim_verdicts(ladder_table(full()))
    faster, shorter, smoother = lines[:3]
    # Only L1 (the neighbourhood) cuts both time and expansions; L2 cuts expansions only.
    assert "**faster**" in faster and "produced by L1;" in faster
    assert "holds against L0 over 2 queries" in faster
    assert "produced by L1;" in shorter and "holds against L0" in shorter
    # L4 smooths max turn but not max heading change (its pivots stay): L3 does both.
    assert "produced by L1, L3;" in smoother
    # L0 slides in these records: the comparison says so.
    assert "cannot drive: only 0% of L0's answered runs are drivable" in lines[3]


def test_the_section_renders_every_step_and_the_summary():
    md = "\n".join(ladder_section(full()))
    for title in ("L1 against L0", "L2 against L1", "L3 against L2", "L4 against L3"):
        assert f"### {title}" in md
    assert "The ladder in one table" in md and "x0.25" in md
    assert ladder_section(frame([record("pf-astar", "a", 0)])) == []
