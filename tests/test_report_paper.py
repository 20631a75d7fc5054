"""bench.report.paper: the paper's roles, the hardware-free cost columns and the claims, on a
hand-made summary that carries the cost medians."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from helpers import SCENARIOS

from tunnelbench.bench import load_scenario
from tunnelbench.bench.report.ladder import RUNGS
from tunnelbench.bench.report.paper import (
    PAPER_GIVES_NO_COSTS,
    PAPER_HEADERS,
    ROLES,
    claims_markdown,
    cost_median,
    missing_roles,
    paper_rows,
    role_ratios,
)

# variant -> medians; pf-astar is slower here but expands fewer nodes.
MEDIANS = {
    "pf-astar": {"time_s": 0.02, "length_m": 5.25, "expansions": 40.0, "collision_checks": 900.0},
    "astar-conventional": {
        "time_s": 0.01,
        "length_m": 5.30,
        "expansions": 60.0,
        "collision_checks": 3000.0,
    },
}


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIOS / "paper-obstacle-free.toml")


def summary(scenario, with_costs=True, valid=3):
    rows = []
    for q in scenario.queries:
        for variant, m in MEDIANS.items():
            row = {
                "scenario": scenario.name,
                "query": q.name,
                "variant": variant,
                "runs": 3,
                "valid_runs": valid if variant == ROLES["before"] else 3,
                "collision_free_runs": 3,
                "time_s_median": m["time_s"],
                "length_m_median": m["length_m"],
                "max_turn_rad_median": 0.05,
                "max_heading_change_rad_median": 0.1,
            }
            if with_costs:
                row |= {f"{c}_median": m[c] for c in ("expansions", "collision_checks")}
            rows.append(row)
    return pd.DataFrame(rows)


def test_the_roles_are_the_ladders_ends():
    """The paper's "before" is L0 of the ladder (astar-conventional), its "after" L4."""
    labels = {rung: names for rung, names, _ in RUNGS}
    assert ROLES == {"before": "astar-conventional", "after": "pf-astar"}
    assert ROLES["before"] in labels["L0"] and ROLES["after"] in labels["L4"]


def test_rows_carry_our_costs_next_to_time(scenario):
    rows = paper_rows(summary(scenario), scenario.name, scenario.queries)
    assert len(rows) == 2 * len(scenario.queries)
    col = {h: PAPER_HEADERS.index(h) for h in PAPER_HEADERS}
    assert col["time ours/paper"] + 1 == col["paper expansions"]
    for cells in rows:
        variant = ROLES[cells[1]]
        assert len(cells) == len(PAPER_HEADERS)
        assert cells[col["paper expansions"]] == PAPER_GIVES_NO_COSTS
        assert float(cells[col["ours expansions"]]) == MEDIANS[variant]["expansions"]
        assert float(cells[col["ours collision checks"]]) == MEDIANS[variant]["collision_checks"]


def test_without_cost_medians_the_cells_stay_empty(scenario):
    rows = paper_rows(summary(scenario, with_costs=False), scenario.name, scenario.queries)
    col = PAPER_HEADERS.index("ours expansions")
    assert {cells[col] for cells in rows} == {"-"}
    assert math.isnan(cost_median(None, "expansions"))


def test_claims_check_expansions_and_say_the_paper_gives_none(scenario):
    ratios = role_ratios(summary(scenario), scenario.name, scenario.queries)
    assert len(ratios) == len(scenario.queries)
    md = claims_markdown(ratios, "here")
    [cheaper] = [x for x in md.splitlines() if x.startswith("- here, expansions:")]
    n = len(scenario.queries)
    assert (
        "yes: pf-astar is cheaper (fewer expansions, hardware-free) than astar-conventional "
        f"in each of the {n} queries" in cheaper
    )
    assert f"{40 / 60:.4f}" in cheaper and "the paper gives no such figure" in cheaper
    [timing] = [x for x in md.splitlines() if x.startswith("- here, planning time:")]
    assert "no: pf-astar is not faster than astar-conventional" in timing
    assert "the paper's after/before ratio on the same queries" in timing  # Table 3 times
    assert "expansions do not depend on it" in md


def test_a_before_that_only_slides_cannot_be_checked_and_says_why(scenario):
    s = summary(scenario, valid=0)
    assert role_ratios(s, scenario.name, scenario.queries) == []
    why = missing_roles(s)
    n = 3 * len(scenario.queries)
    assert why.startswith(f"astar-conventional has no valid run ({n} runs; {n} returned a path")
    assert "cannot drive" in why
    md = claims_markdown([], "here", why)
    assert md.startswith(f"- here: cannot be checked: {why}.")
    assert "L0 of the ladder" in md
