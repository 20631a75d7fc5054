"""ompl-control-kpiece and ompl-control-rrt: the unicycle model, the exact join to the
goal, drivable and collision-free paths on the paper's queries, the motion model's
limits, the work budget, seeds and a quiet exit. Every plan stops on a work budget
(max_propagations) or on reaching the goal, under a time budget that does not bind."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import tunnelbench.planners.ompl_control as oc_planner
from tunnelbench.bench.execute import assess, build_problem
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.geometry import Circle, driving_directions, validate_path
from tunnelbench.planners.base import MACHINE, PlannerError, Status, make

ROOT = Path(__file__).resolve().parents[1]
PLANNERS = ("ompl-control-kpiece", "ompl-control-rrt")
BUDGET_S = 120.0  # far above what the work budgets take on a loaded machine


def with_motion(scene, **changes):
    return dataclasses.replace(scene, motion=dataclasses.replace(scene.motion, **changes))


def _problem(scenario, query, budget=BUDGET_S, seed=0, scene=None):
    problem = build_problem(scenario, scenario.query(query), budget, seed)
    return problem if scene is None else dataclasses.replace(problem, scene=scene)


def _python(code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


# ----- the model ------------------------------------------------------------------
def _euler(model, pose, v, w, t, n=20000):
    x, y, theta = pose
    dt = t / n
    for _ in range(n):
        x, y, theta = model.move((x, y, theta), v, w, dt)
    return x, y, theta


def test_unicycle_arcs_in_closed_form():
    model = oc_planner.Unicycle(v_max=1.0, w_max=1.0, reverse=True, pivot=True, min_turn_radius=1.0)
    start = (0.2, 5.0, 0.1)
    # straight: along the forward vector (-sin theta, cos theta), backwards for v < 0
    assert model.move(start, 1.0, 0.0, 2.0) == pytest.approx(
        (0.2 - 2 * math.sin(0.1), 5.0 + 2 * math.cos(0.1), 0.1)
    )
    assert model.move(start, -1.0, 0.0, 2.0) == pytest.approx(
        (0.2 + 2 * math.sin(0.1), 5.0 - 2 * math.cos(0.1), 0.1)
    )
    # a pivot: no translation
    assert model.move(start, 0.0, 0.5, 1.0) == pytest.approx((0.2, 5.0, 0.6))
    # an arc of radius v / w, against many small steps of the same formula
    arc = model.move(start, 0.8, 0.4, 1.5)
    assert arc == pytest.approx(_euler(model, start, 0.8, 0.4, 1.5), abs=1e-9)
    # a quarter circle of radius 1 turning left (CCW) from facing +y ends at (-1, 1) from its start
    quarter = model.move((0.0, 0.0, 0.0), 1.0, 1.0, math.pi / 2)
    assert quarter == pytest.approx((-1.0, 1.0, math.pi / 2))


def test_without_pivots_the_turn_rate_is_held_to_the_radius():
    model = oc_planner.Unicycle(
        v_max=1.0, w_max=1.0, reverse=True, pivot=False, min_turn_radius=2.0
    )
    assert model.move((0.0, 0.0, 0.0), 0.0, 1.0, 1.0) == (0.0, 0.0, 0.0)
    assert model.move((0.0, 0.0, 0.0), 0.5, 1.0, 1.0)[2] == pytest.approx(0.25)  # |w| <= |v| / R


# ----- the registry and the parameters -------------------------------------------------
@pytest.mark.parametrize("name", PLANNERS)
def test_registered_as_machine_planners(name):
    planner = make(name)
    assert planner.motion_class() == MACHINE
    assert type(planner).deterministic is False
    assert type(planner).summary().startswith("OMPL ")


def test_work_budget_grows_with_the_route(roadheader):
    curve = load_scenario(ROOT / "scenarios" / "mine-curve.toml")
    planner = make("ompl-control-rrt")
    short = planner.work_budget(_problem(roadheader, "M->O2"))
    long = planner.work_budget(_problem(curve, "through"))
    length = roadheader.scene.footprint.length
    route = _problem(curve, "through").space.route_length_m
    assert long == math.ceil(2000 * (1 + route / length)) and long > 8 * short
    assert (
        make("ompl-control-rrt", max_propagations=500).work_budget(_problem(curve, "through"))
        == 500
    )


def test_kpiece_cells_are_metres_on_the_planning_space(roadheader, lab):
    kpiece = make("ompl-control-kpiece")
    assert kpiece.projection_cell(_problem(roadheader, "M->O2")) == pytest.approx(
        0.1 * roadheader.scene.footprint.length
    )
    assert make("ompl-control-kpiece", cell_m=0.5).projection_cell(_problem(lab, "S1->G")) == 0.5


@pytest.mark.parametrize(
    ("name", "params", "fragment"),
    [
        ("ompl-control-kpiece", {"collision": "grid"}, "collision"),
        ("ompl-control-kpiece", {"w_max_deg_s": 0.0}, "w_max_deg_s"),
        ("ompl-control-kpiece", {"step_s": -0.1}, "step_s"),
        ("ompl-control-kpiece", {"min_steps": 5, "max_steps": 2}, "min_steps"),
        ("ompl-control-kpiece", {"max_propagations": -1}, "max_propagations"),
        ("ompl-control-kpiece", {"cell_m": -1.0}, "cell_m"),
        ("ompl-control-kpiece", {"goal_bias": 0.1}, "unknown parameter"),
        ("ompl-control-rrt", {"goal_bias": 1.5}, "goal_bias"),
        ("ompl-control-rrt", {"goal_reach_m": -1.0}, "goal_reach_m"),
        ("ompl-control-rrt", {"propagations_per_length": 0}, "propagations_per_length"),
        ("ompl-control-rrt", {"space": "tracked"}, "unknown parameter"),
    ],
)
def test_bad_parameters_are_rejected(name, params, fragment):
    with pytest.raises(PlannerError, match=fragment):
        make(name, **params)


# ----- planning -----------------------------------------------------------------------
def _check_on_goal(sc, query, problem, result):
    """Solved: starts on the start, ends on the goal, drivable, free, valid for the runner."""
    assert result.status == Status.SOLVED, result.message
    path = result.path
    assert np.allclose(path[0], problem.start_pose)
    assert np.allclose(path[-1], problem.goal_pose)  # joined exactly, not near
    assert result.stats["goal_error_m"] == pytest.approx(0.0, abs=1e-9)
    assert 0 < result.stats["joined_from_m"] < result.stats["goal_region_m"]
    report = validate_path(sc.scene, path, sc.metrics, problem.start_pose, problem.goal_pose)
    assert report.collision_free and report.drivable, report.problems
    verdict = assess(sc, sc.query(query), result)
    assert verdict.valid and verdict.status == Status.SOLVED, verdict.message


@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("query", ["M->O2", "O1->M"])
def test_paper_queries_reach_the_goal_exactly(roadheader, name, query):
    """Forwards (M->O2) and backwards (O1->M) relocations of the roadheader, seed 0."""
    problem = _problem(roadheader, query)
    result = make(name, max_propagations=3000).plan(problem)
    _check_on_goal(roadheader, query, problem, result)
    assert result.stats["propagations"] <= 3000 + 20  # checked between extensions
    # between the tree's poses the heading changes by at most w_max x step_s (2 degrees)
    tree = result.path[: len(result.path) - result.stats["join_poses"] + 1]
    assert np.abs(np.diff(tree[:, 2])).max() <= math.radians(2.0) + 1e-9


@pytest.mark.parametrize("name", PLANNERS)
def test_among_obstacles_the_lab_robot_reaches_the_goal(lab, name):
    problem = _problem(lab, "S2->G")
    result = make(name, max_propagations=8000).plan(problem)
    _check_on_goal(lab, "S2->G", problem, result)


def test_rrt_backs_through_the_bend_in_whole_controls():
    """RRT holds each control for ten steps, and OMPL drops the motions that a collision
    cuts short. With 1-20 steps this seed's tree piled up against the walls backing
    through mine-curve's bend and never joined the goal (4.5 m off after 150000
    steps); now it solves the query within its default work budget."""
    curve = load_scenario(ROOT / "scenarios" / "mine-curve.toml")
    problem = _problem(curve, "back", seed=940585806)
    planner = make("ompl-control-rrt")
    result = planner.plan(problem)
    _check_on_goal(curve, "back", problem, result)
    assert result.stats["propagations"] <= planner.work_budget(problem)
    tree = len(result.path) - result.stats["join_poses"] + 1
    assert tree - 1 == 10 * result.stats["controls"]  # whole controls, none cut short


def test_forwards_only_when_reversing_is_forbidden(roadheader):
    scene = with_motion(roadheader.scene, reverse=False)
    problem = _problem(roadheader, "M->O2", scene=scene)
    result = make("ompl-control-rrt", max_propagations=3000).plan(problem)
    assert result.status == Status.SOLVED, result.message
    length = roadheader.scene.footprint.length
    assert (driving_directions(result.path, length) >= 0).all()
    report = validate_path(scene, result.path, roadheader.metrics)
    assert report.drivable, report.problems


@pytest.mark.parametrize("name", PLANNERS)
def test_without_pivots_the_join_is_refused(roadheader, name):
    scene = with_motion(roadheader.scene, pivot=False, min_turn_radius=4.0)
    result = make(name).plan(_problem(roadheader, "M->O2", scene=scene))
    assert result.status == Status.FAILED and result.path is None
    assert "forbids pivots" in result.message


@pytest.mark.parametrize("name", PLANNERS)
def test_blocked_passage_fails_on_its_work_budget(lab, name):
    row = tuple(Circle(f"w{i}", x, 1.25, 0.05) for i, x in enumerate(np.arange(-0.3, 0.31, 0.06)))
    scene = dataclasses.replace(lab.scene, obstacles=(*lab.scene.obstacles, *row))
    problem = _problem(lab, "S1->G", scene=scene)
    result = make(name, max_propagations=1500).plan(problem)
    assert result.status == Status.FAILED and result.path is None, result.message
    assert "work budget spent (1500 propagation steps)" in result.message
    assert result.stats["propagations"] >= 1500
    assert result.stats["goal_error_m"] > 0.5  # the row is 0.85 m before the goal


def test_invalid_query(lab):
    problem = dataclasses.replace(_problem(lab, "S1->G"), start=(-0.15, 0.3, 0.0))
    result = make("ompl-control-rrt").plan(problem)
    assert result.status == Status.INVALID_QUERY and result.path is None


# ----- seeds and a quiet exit ---------------------------------------------------------
_SEEDED = """
import json, sys
import tunnelbench.planners.ompl_control
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.bench.execute import run_once
sc = load_scenario("scenarios/paper-obstacle-free.toml")
rec = run_once(sc, sc.query("M->O1"), sys.argv[2], {"max_propagations": 3000},
               60.0, int(sys.argv[1]))
print(json.dumps({"path": rec["path"], "seeded": rec["stats"]["seeded"],
                  "propagations": rec["stats"]["propagations"], "status": rec["status"]}))
"""


def _seeded(seed: int, name: str) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", _SEEDED, str(seed), name],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # no OMPL log lines, no nanobind leak report
    return json.loads(proc.stdout)


@pytest.mark.parametrize("name", PLANNERS)
def test_same_seed_same_path_in_fresh_processes(name):
    """Reaching the goal or the work budget, not the clock, stops the search."""
    first, second, other = _seeded(7, name), _seeded(7, name), _seeded(8, name)
    assert first["seeded"] and first["status"] == "solved"
    assert first["propagations"] == second["propagations"]
    assert first["path"] is not None and first["path"] == second["path"]
    assert other["path"] != first["path"]


def test_quiet_exit_after_several_plans():
    proc = _python(
        """
        import tunnelbench.planners.ompl_control
        from tunnelbench.bench.scenario import load_scenario
        from tunnelbench.bench.execute import run_once
        lab = load_scenario("scenarios/paper-obstacles.toml")
        free = load_scenario("scenarios/paper-obstacle-free.toml")
        runs = ((free, "D1->O1", "ompl-control-kpiece"), (lab, "S2->G", "ompl-control-rrt"),
                (free, "O2->M", "ompl-control-rrt"))
        for sc, q, p in runs:
            run_once(sc, sc.query(q), p, {"max_propagations": 800}, 30.0, 1)
        run_once(free, free.query("M->O1"), "ompl-rrtconnect", {}, 1.0, 1)
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "" and proc.stdout == ""
