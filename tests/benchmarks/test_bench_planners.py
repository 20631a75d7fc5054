"""Every planner on every paper query, timed by pytest-benchmark (pedantic, fixed rounds).

The path of the last round is validated exactly and its metrics go into
extra_info, so `pytest --benchmark-compare` and the session report carry
quality beside time. Seeded OMPL planners share this process's RNG stream
(OMPL takes one seed per process), so their rounds are not replays;
`tunnelbench run` gives each seeded run its own process.
"""

from __future__ import annotations

import pytest
from helpers import DEMO_PLANNER, SCENARIOS, goal_missed_only

from tunnelbench.bench.execute import (
    assess,
    build_problem,
    make_planner,
    planner_settings,
    warm_up,
)
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.planners.base import MACHINE, available, planner_class

CASES = [
    (scenario, q.name)
    for scenario in ("paper-obstacle-free", "paper-obstacles")
    for q in load_scenario(SCENARIOS / f"{scenario}.toml").queries
]


@pytest.fixture(scope="module")
def scenarios():
    loaded = {
        s: load_scenario(SCENARIOS / f"{s}.toml")
        for s in ("paper-obstacle-free", "paper-obstacles")
    }
    for sc in loaded.values():
        warm_up(sc)  # as the runner's workers do: no round pays for the models' first use
    return loaded


# planner -> what it is known to miss, as measured: its runs may be invalid for missing
# the goal and for nothing else (the assertion below checks that). It still solves
# nothing, so its rows show 0 % success.
GOAL_ONLY = {
    "ompl-control-kpiece": "kinodynamic KPIECE lands near the goal, not on it: 3-34 cm off the "
    "roadheader's goals (goal_tol 1 cm), 0.9-3.5 cm off the lab's or short of its obstacles "
    "(goal_tol 1 mm), over 5 seeds per query",
}


def _planners() -> list:
    """Every planner but the test suite's throwaway third-party one (not part of the
    reference results)."""
    return [pytest.param(name, id=name) for name in available() if name != DEMO_PLANNER]


@pytest.mark.parametrize("planner", _planners())
@pytest.mark.parametrize(("scenario", "query"), CASES)
def test_planner(benchmark, scenarios, bench_rows, planner, scenario, query):
    sc = scenarios[scenario]
    q = sc.query(query)
    params, budget = planner_settings(sc, planner, query=q)
    problem = build_problem(sc, q, budget, seed=0)
    p = make_planner(planner, params)
    rounds = 5 if planner_class(planner).deterministic else 3
    result = benchmark.pedantic(p.plan, args=(problem,), rounds=rounds, iterations=1)
    verdict = assess(sc, q, result)
    status, valid, metrics = verdict.status, verdict.valid, verdict.metrics
    info = {
        "scenario": scenario,
        "query": query,
        "planner": planner,
        "variant": planner,
        "status": status,
        "valid": valid,
        "motion_class": p.motion_class(),
        **verdict.flags,
        "message": verdict.message,
        "budget_s": budget,
        **{k: v for k, v in metrics.items() if isinstance(v, (int, float, bool))},
        **{k: v for k, v in result.stats.items() if k in ("expansions", "collision_checks")},
    }
    benchmark.extra_info.update(info)
    stats = benchmark.stats.stats
    bench_rows.append({**info, "time_s": stats.median, "time_min_s": stats.min, "rounds": rounds})
    # A planner that drives like the machine never returns an invalid path, and a
    # deterministic one solves every bundled paper query. A seeded one may fail with a
    # message (the report counts it): all planners share this process, so OMPL's
    # generator continues one stream and a run does not reproduce its seed (AORRTC
    # failed its solution's re-check on S1->G once so). A holonomic reference must at
    # least be collision-free and reach the goal (that it slides is its finding).
    if planner in GOAL_ONLY and status == "invalid":
        assert goal_missed_only(verdict.flags), verdict.message
    elif p.motion_class() == MACHINE:
        assert status != "invalid", verdict.message
        if planner_class(planner).deterministic or status == "solved":
            assert status == "solved" and valid, verdict.message
        else:
            assert status in ("failed", "timeout") and verdict.message, status
    else:
        assert not verdict.flags["collides"] and not verdict.flags["goal_missed"], verdict.message
