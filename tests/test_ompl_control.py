"""ompl-control-kpiece: the unicycle model, the goal error it reports, drivable
and collision-free paths, the motion model's limits, seeds and a quiet exit."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import tunnelbench.planners.ompl_control as oc_planner
from tunnelbench.bench.execute import assess, build_problem
from tunnelbench.geometry import Circle, driving_directions, validate_path
from tunnelbench.planners.base import MACHINE, PlannerError, Status, make

ROOT = Path(__file__).resolve().parents[1]
NAME = "ompl-control-kpiece"
SHORT = {"max_propagations": 2000}  # a small work budget keeps these tests quick


def with_motion(scene, **changes):
    return dataclasses.replace(scene, motion=dataclasses.replace(scene.motion, **changes))


def _problem(scenario, query, budget=3.0, seed=0, scene=None):
    problem = build_problem(scenario, scenario.query(query), budget, seed)
    return problem if scene is None else dataclasses.replace(problem, scene=scene)


def _python(code: str, timeout: float = 90) -> subprocess.CompletedProcess:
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


# ----- planning -----------------------------------------------------------------------
def test_registered_as_a_machine_planner():
    planner = make(NAME)
    assert planner.motion_class() == MACHINE
    assert type(planner).deterministic is False
    assert type(planner).summary().startswith("OMPL ")


def _check_found_path(sc, query, problem, result):
    """A returned path: its goal error as reported, drivable and free, judged by the runner."""
    stats, path = result.stats, result.path
    assert np.hypot(*(path[-1, :2] - problem.goal_pose[:2])) == pytest.approx(stats["goal_error_m"])
    assert np.allclose(path[0], problem.start_pose)
    report = validate_path(sc.scene, path, sc.metrics, problem.start_pose, problem.goal_pose)
    assert report.collision_free and report.drivable, report.problems
    # one pose per propagation step: at most 1 degree of heading change, half that of slip
    assert np.abs(np.diff(path[:, 2])).max() <= math.radians(1.0) + 1e-9
    assert report.metrics["max_slip_deg"] <= 0.5 + 1e-6
    # it lands near the goal, not on it: the runner counts it solved only within goal_tol
    verdict = assess(sc, sc.query(query), result)
    within = stats["goal_error_m"] <= sc.metrics.goal_tol and (
        stats["goal_heading_error_deg"] <= sc.metrics.goal_heading_tol_deg
    )
    assert verdict.valid == within
    if not within:
        assert verdict.status == "invalid" and verdict.flags["goal_missed"]
        assert stats["approximate"] is True and result.message.startswith("approximate")


def test_reports_its_goal_error_and_returns_a_drivable_free_path(roadheader):
    # a time budget far above the work budget's needs: the work budget ends the search
    problem = _problem(roadheader, "O1->M", budget=60.0)
    result = make(NAME, **SHORT).plan(problem)
    assert result.status == Status.SOLVED, result.message  # within approach_m (2.3 m)
    stats = result.stats
    assert stats["goal_error_m"] > 0 and stats["goal_heading_error_deg"] >= 0
    assert stats["expansions"] == stats["propagations"] >= SHORT["max_propagations"]
    _check_found_path(roadheader, "O1->M", problem, result)


def test_among_obstacles_a_path_or_its_closest_approach(lab):
    """Past the obstacles it returns the path; short of approach_m, only the error."""
    problem = _problem(lab, "S1->G")
    result = make(NAME, max_propagations=4000).plan(problem)
    assert result.stats["goal_error_m"] > 0
    if result.status == Status.SOLVED:
        _check_found_path(lab, "S1->G", problem, result)
    else:
        assert result.status == Status.TIMEOUT and result.path is None, result.message
        approach = 0.25 * lab.scene.footprint.length
        assert result.stats["goal_error_m"] > approach
        assert "closest approach" in result.message


def test_forwards_only_when_reversing_is_forbidden(roadheader):
    scene = with_motion(roadheader.scene, reverse=False)
    problem = _problem(roadheader, "M->O2", scene=scene)
    result = make(NAME, **SHORT).plan(problem)
    assert result.status == Status.SOLVED, result.message
    length = roadheader.scene.footprint.length
    assert (driving_directions(result.path, length) >= 0).all()
    report = validate_path(scene, result.path, roadheader.metrics)
    assert report.drivable, report.problems


def test_curvature_bound_when_pivots_are_forbidden(roadheader):
    scene = with_motion(roadheader.scene, pivot=False, min_turn_radius=4.0)
    problem = _problem(roadheader, "M->O2", scene=scene)
    result = make(NAME, **SHORT).plan(problem)
    assert result.status == Status.SOLVED, result.message
    report = validate_path(scene, result.path, roadheader.metrics)
    assert report.drivable and report.metrics["pivots"] == 0, report.problems


def test_blocked_passage_fails_within_budget(lab):
    row = tuple(Circle(f"w{i}", x, 1.25, 0.05) for i, x in enumerate(np.arange(-0.3, 0.31, 0.06)))
    scene = dataclasses.replace(lab.scene, obstacles=(*lab.scene.obstacles, *row))
    problem = _problem(lab, "S1->G", budget=1.0, scene=scene)
    t0 = time.perf_counter()
    result = make(NAME, max_propagations=0).plan(problem)  # the time budget only
    wall = time.perf_counter() - t0
    assert result.status in (Status.FAILED, Status.TIMEOUT), result.message
    assert result.path is None
    assert wall <= 1.0 + 0.3
    assert result.stats["goal_error_m"] > 0.5  # the row is 0.85 m before the goal


def test_invalid_query(lab):
    problem = dataclasses.replace(_problem(lab, "S1->G"), start=(-0.15, 0.3, 0.0))
    result = make(NAME).plan(problem)
    assert result.status == Status.INVALID_QUERY and result.path is None


@pytest.mark.parametrize(
    ("params", "fragment"),
    [
        ({"collision": "grid"}, "collision"),
        ({"w_max_deg_s": 0.0}, "w_max_deg_s"),
        ({"step_s": -0.1}, "step_s"),
        ({"min_steps": 5, "max_steps": 2}, "min_steps"),
        ({"max_propagations": -1}, "max_propagations"),
        ({"space": "tracked"}, "unknown parameter"),
    ],
)
def test_bad_parameters_are_rejected(params, fragment):
    with pytest.raises(PlannerError, match=fragment):
        make(NAME, **params)


# ----- seeds and a quiet exit ---------------------------------------------------------
_SEEDED = """
import json, sys
import tunnelbench.planners.ompl_control
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.bench.execute import run_once
sc = load_scenario("scenarios/paper-obstacle-free.toml")
rec = run_once(sc, sc.query("M->O2"), "ompl-control-kpiece", {"max_propagations": 1500},
               10.0, int(sys.argv[1]))
print(json.dumps({"path": rec["path"], "seeded": rec["stats"]["seeded"],
                  "propagations": rec["stats"]["propagations"], "status": rec["status"]}))
"""


def _seeded(seed: int) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", _SEEDED, str(seed)],
        capture_output=True,
        text=True,
        timeout=90,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # no OMPL log lines, no nanobind leak report
    return json.loads(proc.stdout)


def test_same_seed_same_path_in_fresh_processes():
    """The work budget, not the clock, stops the search: a seed reproduces."""
    first, second, other = _seeded(7), _seeded(7), _seeded(8)
    assert first["seeded"] and first["propagations"] >= 1500  # checked between iterations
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
        for sc, q in ((free, "D1->O1"), (lab, "S2->G"), (free, "O2->M")):
            run_once(sc, sc.query(q), "ompl-control-kpiece", {"max_propagations": 800}, 3.0, 1)
        run_once(free, free.query("M->O1"), "ompl-rrtconnect", {}, 1.0, 1)
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "" and proc.stdout == ""
