"""Performance profiles and success against time, on hand-made runs."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from tunnelbench.bench.report.profiles import (
    cost_at,
    first_valid_time,
    performance_profile,
    success_over_time,
)


def runs() -> pd.DataFrame:
    rows = [
        # problem p1: a takes 1 s, b 2 s; p2: a fails, b 4 s; p3 solved by none;
        # p4 infeasible (not counted)
        ("p1", "feasible", "a", True, 1.0, 10.0, 10.0, []),
        ("p1", "feasible", "b", True, 2.0, 12.0, 10.0, [(0.5, 15.0), (1.5, 12.0)]),
        ("p2", "feasible", "a", False, 5.0, math.nan, 20.0, []),
        ("p2", "feasible", "b", True, 4.0, 20.0, 20.0, []),
        ("p3", "feasible", "a", False, 5.0, math.nan, 30.0, []),
        ("p3", "feasible", "b", False, 5.0, math.nan, 30.0, []),
        ("p4", "infeasible", "a", False, 0.1, math.nan, math.nan, []),
        ("p4", "infeasible", "b", False, 0.1, math.nan, math.nan, []),
    ]
    cols = ["problem", "verdict", "variant", "valid", "time_s", "length_m", "best_known_m"]
    return pd.DataFrame(rows, columns=[*cols, "improvements"])


def test_profile_of_time_over_feasible_problems():
    prof = performance_profile(runs(), "time_s", [1.0, 2.0, 10.0])
    # a is best on p1 (rho 1/3 at tau 1) and never solves p2 or p3
    assert prof.loc[1.0, "a"] == pytest.approx(1 / 3)
    assert prof.loc[10.0, "a"] == pytest.approx(1 / 3)
    # b is best on p2, within 2x on p1: 1/3 at tau 1, 2/3 from tau 2 on
    assert prof.loc[1.0, "b"] == pytest.approx(1 / 3)
    assert prof.loc[2.0, "b"] == pytest.approx(2 / 3)
    # p3, solved by none, keeps both below 1
    assert (prof.max() < 1).all()


def test_profile_of_length_uses_medians_over_repeats():
    r = runs()
    extra = r[(r.problem == "p1") & (r.variant == "a")].assign(valid=False, length_m=math.nan)
    r = pd.concat([r, extra, extra])  # a's p1: one valid run of three: median inf
    prof = performance_profile(r, "length_m", [1.0, 1.5])
    assert prof.loc[1.0, "a"] == 0.0
    assert prof.loc[1.0, "b"] == pytest.approx(2 / 3)


def test_success_and_suboptimality_against_time():
    success, subopt = success_over_time(runs(), [0.25, 0.75, 1.0, 3.0, 10.0])
    # b: its p1 run holds a path from 0.5 s (cost 15), its p2 run from 4 s
    assert list(success["b"]) == pytest.approx([0, 1 / 3, 1 / 3, 1 / 3, 2 / 3])
    assert list(success["a"]) == pytest.approx([0, 0, 1 / 3, 1 / 3, 1 / 3])
    # median over b's three runs: p1 at 1.5, p2 inf until 4 s, p3 inf: inf until 10 s
    assert subopt.loc[0.75, "b"] == math.inf
    assert subopt.loc[10.0, "b"] == pytest.approx(1.2)  # median of p1 1.2, p2 1.0, p3 inf


def test_first_valid_time_and_cost_at():
    r = runs().iloc[1]
    assert first_valid_time(r) == 0.5
    assert cost_at(r, 0.4) == math.inf
    assert cost_at(r, 1.0) == 15.0
    assert cost_at(r, 2.0) == 12.0
    assert first_valid_time(runs().iloc[2]) == math.inf


def test_an_anytime_ompl_run_counts_from_its_first_solution():
    # An OMPL planner that searched on after its first solution at 0.8 s and
    # returned at 5 s: solved from 0.8 s on; its length known from 5 s on.
    row = pd.Series(
        {
            "valid": True,
            "time_s": 5.0,
            "length_m": 11.0,
            "improvements": [],
            "first_solution_s": 0.8,
        }
    )
    assert first_valid_time(row) == pytest.approx(0.8)
    assert cost_at(row, 1.0) == math.inf and cost_at(row, 5.0) == 11.0
    # no first solution recorded (NaN in a frame of many runs): its run time
    assert first_valid_time(row.copy().replace({0.8: math.nan})) == pytest.approx(5.0)
    assert first_valid_time(pd.Series({**row, "valid": False})) == math.inf
