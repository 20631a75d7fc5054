"""Conformance: the same property checks, run on every registered planner.

Each check_* function states one property of the planner contract. They run on
every planner that the registry knows, the third-party one that arrives only
through the entry-point group included. A planner that cannot meet a check
declares it in KNOWN_EXCEPTIONS with the reason. Nothing is skipped: a
declared case still runs, as a strict xfail, so its check must fail with an
AssertionError (a pass, or any other error, fails the test).
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import DEMO_PLANNER, SCENARIOS

from tunnelbench.bench.execute import assess, build_problem, make_planner, planner_settings
from tunnelbench.geometry import Circle
from tunnelbench.planners.base import MACHINE, PlanResult, Status, available, planner_class

PLANNERS = available()

# (planner, check) -> why the planner cannot meet it, as measured.
KNOWN_EXCEPTIONS = {
    (DEMO_PLANNER, "lab"): "a straight line from S1 to G runs through obstacle B",
    # The paper's "before" keeps heading 0 on its 0.1 m grid, anchored at S1 (x = 0.07 +
    # 0.1 k): at y = 0.45, between obstacles A and B, the predictor blocks all six columns
    # (measured). S2's grid, 5 cm over, passes; so does a 5 cm step from S1.
    ("astar-conventional", "lab"): "its 0.1 m grid from S1 has no free node between "
    "obstacles A and B at heading 0",
    # Control RRT backing 34 m up the drift, seed 0: its tree ends 10.8 m short after
    # the 20000 steps (measured). Seeds 3-12 solve it in 660-16200 steps (10 of 10;
    # 9 of 10 when controls were held 1-20 steps, under which seed 0 passed).
    ("ompl-control-rrt", "across-pi-reverse"): "seed 0's tree ends 10.8 m short of the "
    "goal after 20000 propagation steps",
}


def planners_for(check: str, planners: list[str] | None = None) -> list:
    """The planners as parameters; a declared exception runs as a strict xfail."""
    out = []
    for name in PLANNERS if planners is None else planners:
        reason = KNOWN_EXCEPTIONS.get((name, check))
        marks = (
            [pytest.mark.xfail(strict=True, raises=AssertionError, reason=f"known: {reason}")]
            if reason
            else []
        )
        out.append(pytest.param(name, marks=marks, id=name))
    return out


def test_registry_sees_builtin_and_entry_point_planners():
    expected = {
        "pf-astar",
        "weighted-astar",
        "grid-astar",
        "hybrid-astar",
        "ompl-rrtstar",
        "ompl-rrtconnect",
        "ompl-bitstar",
        "ompl-prmstar",
        "ompl-informedrrtstar",
        "ompl-aorrtc",
        DEMO_PLANNER,
    }
    assert expected <= set(PLANNERS)


# ----- the checks ---------------------------------------------------------------
def check_solves_and_validates(result: PlanResult, scenario, query, motion_class: str) -> None:
    """Solved; starts at the start, ends within tolerance of the goal, exactly valid.

    A holonomic reference (motion class HOLONOMIC) must be certified
    collision-free and at the goal; that it is not drivable is its finding.
    """
    assert result.status == Status.SOLVED, result.message
    path = np.asarray(result.path)
    assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 2
    tol = scenario.metrics.goal_tol
    assert np.hypot(*(path[0, :2] - query.start_pose[:2])) <= tol
    assert np.hypot(*(path[-1, :2] - query.goal_pose[:2])) <= tol
    verdict = assess(scenario, query, result)
    assert verdict.metrics["collision_free"] and verdict.metrics["goal_reached"], verdict.message
    if motion_class == MACHINE:
        assert verdict.valid and verdict.status == Status.SOLVED, verdict.message


def check_heading_limit(result: PlanResult, scenario) -> None:
    theta_max = scenario.scene.footprint.theta_max
    assert np.abs(np.asarray(result.path)[:, 2]).max() <= theta_max + 1e-9


def check_reports_failure(result: PlanResult, allowed: set[Status]) -> None:
    """An infeasible query gives one of the allowed statuses and no path."""
    assert result.status in allowed, (result.status, result.message)
    assert result.path is None


def check_problem_not_mutated(problem, snapshot) -> None:
    assert problem_snapshot(problem) == snapshot


def check_budget_respected(wall: float, budget: float) -> None:
    assert wall <= budget * 1.25 + 0.5, (wall, budget)


def check_reproduces(a: dict, b: dict, path_a, path_b) -> None:
    """The same seed gave the same outcome and the same path (validity is judged
    by the checks above; a planner that lands near the goal reproduces too)."""
    assert a["status"] == b["status"], (a["message"], b["message"])
    assert path_a.exists() and path_b.exists(), a["message"]
    assert path_a.read_text() == path_b.read_text()


def problem_snapshot(problem):
    scene = problem.scene
    return (
        problem.start,
        problem.goal,
        problem.theta_max,
        problem.time_budget_s,
        problem.seed,
        scene.tunnel,
        scene.footprint,
        scene.field,
        scene.obstacles,
    )


def plan(scenario, query_name, planner, budget=None, seed=0, scene=None):
    query = scenario.query(query_name)
    params, default_budget = planner_settings(scenario, planner, query=query)
    problem = build_problem(scenario, query, budget or default_budget, seed)
    if scene is not None:
        problem = dataclasses.replace(problem, scene=scene)
    snapshot = problem_snapshot(problem)
    p = make_planner(planner, params)
    t0 = time.perf_counter()
    result = p.plan(problem)
    wall = time.perf_counter() - t0
    check_problem_not_mutated(problem, snapshot)
    return result, wall, query, problem, p.motion_class()


# ----- the suite ------------------------------------------------------------------
@pytest.mark.parametrize("planner", planners_for("roadheader"))
@pytest.mark.parametrize("query", ["D1->O1", "O1->M"])
def test_roadheader_queries(planner, query, roadheader):
    result, _, q, _, motion = plan(roadheader, query, planner)
    check_solves_and_validates(result, roadheader, q, motion)
    check_heading_limit(result, roadheader)


@pytest.mark.parametrize("planner", planners_for("lab"))
def test_lab_query(planner, lab):
    result, _, q, _, motion = plan(lab, "S1->G", planner)
    check_solves_and_validates(result, lab, q, motion)
    check_heading_limit(result, lab)


@pytest.mark.parametrize("planner", planners_for("narrow"))
def test_tunnel_narrower_than_the_machine(planner, roadheader):
    """A 3 m tunnel cannot hold the 3.5 m machine: no path, never a 'solved'."""
    scene = roadheader.scene
    narrow = dataclasses.replace(scene, tunnel=dataclasses.replace(scene.tunnel, width=3.0))
    result, wall, _, problem, _ = plan(roadheader, "M->O2", planner, budget=0.5, scene=narrow)
    check_reports_failure(result, {Status.FAILED, Status.INVALID_QUERY})
    check_budget_respected(wall, problem.time_budget_s)


@pytest.mark.parametrize("planner", planners_for("blocked"))
def test_blocked_passage(planner, lab):
    """A row of obstacles across the passage: start and goal free, no way through."""
    scene = lab.scene
    gate = tuple(Circle(f"g{i}", x, 1.25, 0.05) for i, x in enumerate(np.arange(-0.3, 0.31, 0.06)))
    blocked = dataclasses.replace(scene, obstacles=scene.obstacles + gate)
    result, wall, _, problem, _ = plan(lab, "S1->G", planner, budget=1.0, scene=blocked)
    check_reports_failure(result, {Status.FAILED, Status.TIMEOUT})
    check_budget_respected(wall, problem.time_budget_s)


@pytest.mark.parametrize(
    "planner", planners_for("repeat", [p for p in PLANNERS if planner_class(p).deterministic])
)
def test_deterministic_planners_repeat_themselves(planner, roadheader):
    a, *_ = plan(roadheader, "M->O2", planner, seed=1)
    b, *_ = plan(roadheader, "M->O2", planner, seed=2)
    assert a.status == b.status == Status.SOLVED
    assert np.array_equal(a.path, b.path)


def _plan_in_fresh_process(planner: str, seed: int, out) -> dict:
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "tunnelbench.bench.cli",
            "plan",
            str(SCENARIOS / "paper-obstacle-free.toml"),
            "--query",
            "M->O2",
            "--planner",
            planner,
            "--seed",
            str(seed),
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert "leaked" not in res.stderr
    return json.loads(res.stdout)


@pytest.mark.parametrize(
    "planner", planners_for("seed", [p for p in PLANNERS if not planner_class(p).deterministic])
)
def test_seeded_planners_repeat_in_fresh_processes(planner, tmp_path):
    """OMPL's seed is per process: the same seed in two fresh processes, the same path."""
    a = _plan_in_fresh_process(planner, 7, tmp_path / "a.csv")
    b = _plan_in_fresh_process(planner, 7, tmp_path / "b.csv")
    check_reproduces(a, b, tmp_path / "a.csv", tmp_path / "b.csv")


# ----- real tunnels: the planner plans in the mine, not in a frame --------------------
# Refusals that only a frame, a chart or a corridor built by the suite could give: a
# planner loses to the problem, never to the suite's geometry.
HARNESS_REFUSALS = (
    "no chart",
    "lattice frame",
    "leaves its drift",
    "the route turns with radius",
    "rounding it with radius",
    "no chain of drift axes",
    "in drift networks and outlines",
)
# Work budgets by parameter name: a planner stops on its own work count, so these
# checks do not depend on the machine's speed; the clock budget is a backstop only.
WORK_BUDGETS = {
    "max_expansions": 20_000,
    "max_iterations": 20_000,
    "max_propagations": 20_000,
    "max_motion_checks": 5_000,  # the OMPL geometric planners: a motion check is dear
}
BACKSTOP_S = 300.0


def work_params(planner: str) -> dict:
    fields = {f.name for f in dataclasses.fields(planner_class(planner).Params)}
    return {k: v for k, v in WORK_BUDGETS.items() if k in fields}


def plan_on_work(scenario, query, planner, seed=0):
    params, _ = planner_settings(scenario, planner, query=query)
    params = {**params, **work_params(planner)}
    problem = build_problem(scenario, query, BACKSTOP_S, seed)
    p = make_planner(planner, params)
    return p.plan(problem), problem, p.motion_class()


def check_valid_or_own_failure(result: PlanResult, scenario, query, motion_class: str) -> None:
    """A path is valid (collision-free and at the goal for a holonomic reference); no
    path comes with the planner's own reason, never a frame the suite could not build."""
    if result.status == Status.SOLVED:
        verdict = assess(scenario, query, result)
        assert verdict.metrics["collision_free"] and verdict.metrics["goal_reached"], (
            verdict.message
        )
        if motion_class == MACHINE:
            assert verdict.valid, verdict.message
        return
    assert result.path is None
    assert result.status in (Status.FAILED, Status.TIMEOUT), (result.status, result.message)
    text = result.message.lower()
    assert result.message and not any(h in text for h in HARNESS_REFUSALS), result.message


def _junction(tmp_path_factory, legs: float):
    from tunnelbench.bench.scenario import load_scenario_variants

    return next(
        v
        for v in load_scenario_variants(SCENARIOS / "mine-junction.toml")
        if v.sweep.get("tunnel.chamfers.0.legs") == legs
    )


@pytest.fixture(scope="module")
def real_tunnels(tmp_path_factory):
    from tunnelbench.bench.generate import generate
    from tunnelbench.bench.scenario import load_scenario

    out = tmp_path_factory.mktemp("network")
    network = load_scenario(generate("network", 1, 1, out).files[0])
    return {
        "bend": (load_scenario(SCENARIOS / "mine-curve.toml"), "through"),
        "junction": (_junction(tmp_path_factory, 4.0), "turn-right"),
        "network": (network, network.queries[0].name),
    }


@pytest.mark.parametrize("where", ["bend", "junction", "network"])
@pytest.mark.parametrize("planner", planners_for("real-tunnel"))
def test_real_tunnels(planner, where, real_tunnels):
    sc, name = real_tunnels[where]
    q = sc.query(name)
    result, _, motion = plan_on_work(sc, q, planner)
    check_valid_or_own_failure(result, sc, q, motion)


def _across_pi(sc, reverse: bool):
    """Straight 34 m along mine-junction's main drift, facing -y at headings either side
    of +-180 degrees (178 and -178): forwards down the drift, or backwards up it."""
    from tunnelbench.bench.scenario import Query

    a, b = (0.0, 92.0), (0.0, 58.0)
    if reverse:
        a, b = b, a
    start = (*a, math.radians(178.0))
    goal = (*b, math.radians(-178.0))
    return Query("across-pi-reverse" if reverse else "across-pi", start, goal)


@pytest.mark.parametrize(
    "planner, reverse",
    [
        pytest.param(*p.values, reverse, marks=p.marks, id=f"{p.id}-{way}")
        for reverse, way in ((False, "forwards"), (True, "reverse"))
        for p in planners_for("across-pi-reverse" if reverse else "across-pi")
    ],
)
def test_headings_either_side_of_pi(planner, reverse, real_tunnels):
    sc = real_tunnels["junction"][0]
    q = _across_pi(sc, reverse)
    result, _, motion = plan_on_work(sc, q, planner)
    check_solves_and_validates(result, sc, q, motion)
