"""The six OMPL planners: the state space, the tracked motions, exact validity, the
heading across +-180 degrees, seeding, exit hygiene, failures, budgets.

Tests that assert what a planner finds stop it on a work budget (max_motion_checks)
under a generous time budget, so that a loaded machine does not change them.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from tunnelbench.bench.execute import build_problem, run_once
from tunnelbench.geometry import Circle, Drift, DriftNetwork, validate_path
from tunnelbench.geometry.motion import segments
from tunnelbench.planners import ompl_planners as op
from tunnelbench.planners.base import (
    HOLONOMIC,
    MACHINE,
    PlannerError,
    Status,
    available,
    make,
    planner_class,
)

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
OMPL = (
    "ompl-rrtstar",
    "ompl-rrtconnect",
    "ompl-bitstar",
    "ompl-prmstar",
    "ompl-informedrrtstar",
    "ompl-aorrtc",
)
OPTIMIZING = tuple(n for n in OMPL if n != "ompl-rrtconnect")
SLACK_S = 0.3  # what a plan may run past its budget (OMPL checks its deadline between steps)
WORK = {"max_motion_checks": 4000}  # the work budget of the tests that assert a result
ROOMY_S = 60.0  # their time budget: far above what the work takes on a loaded machine
TWENTY = math.radians(20.0)


def _run(scenario, query, planner, params=None, budget=ROOMY_S, seed=0):
    return run_once(
        scenario, scenario.query(query), planner, {**WORK, **(params or {})}, budget, seed
    )


def _python(code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (OMPL's seed and leak report are per process)."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def with_motion(scene, **changes):
    return dataclasses.replace(scene, motion=dataclasses.replace(scene.motion, **changes))


def _validate(scene, scenario, problem, path):
    return validate_path(scene, path, scenario.metrics, problem.start_pose, problem.goal_pose)


def _problem(scenario, query, budget=ROOMY_S, seed=0, scene=None):
    problem = build_problem(scenario, scenario.query(query), budget, seed)
    return problem if scene is None else dataclasses.replace(problem, scene=scene)


def test_registered_with_summaries():
    for name in OMPL:
        assert name in available()
        cls = planner_class(name)
        assert cls.summary().startswith("OMPL ")
        assert cls.deterministic is False
        assert 0 < cls.default_budget_s <= 3


def test_importing_the_modules_does_not_import_ompl():
    proc = _python(
        """
        import sys
        import tunnelbench.planners.ompl_planners
        import tunnelbench.planners.ompl_control
        assert "ompl" not in sys.modules, sorted(m for m in sys.modules if "ompl" in m)
        """
    )
    assert proc.returncode == 0, proc.stderr


# ----- the state space and the motions ----------------------------------------------
def _validator(problem, planner="ompl-rrtconnect", **params):
    """The run frame and the OMPL space of a plan, as plan() builds them."""
    p = make(planner, **params)
    run = op.OmplRun.open(problem, p.params.collision)
    assert run.refusal() is None
    return run, op._space_information(problem, p.setup(problem), run, p.valid_sampler)


def _verdicts(sp, motions):
    """checkMotion of the space's MotionValidator for (pose, pose) pairs."""
    a, b = sp.si.allocState(), sp.si.allocState()
    out = []
    for pa, pb in motions:
        sp.set_state(a, np.array(pa, dtype=float))
        sp.set_state(b, np.array(pb, dtype=float))
        out.append(bool(sp.si.checkMotion(a, b)))
    return out


def test_the_state_space_is_world_se2_over_the_regions_box(roadheader, tmp_path):
    problem = _problem(roadheader, "M->O2")
    _, sp = _validator(problem)
    space = sp.si.getStateSpace()
    bounds = space.getBounds()
    x0, y0, x1, y1 = problem.space.bounds
    assert (bounds.low[0], bounds.low[1], bounds.high[0], bounds.high[1]) == (x0, y0, x1, y1)
    # the start and goal states are the query's poses exactly
    state = sp.si.allocState()
    for pose in (problem.start_pose, problem.goal_pose):
        sp.set_state(state, pose)
        assert np.array_equal(sp.to_pose(state), pose)
    # headings wrap: 178 and -178 degrees are 4 degrees apart, whichever way round
    metric = sp.helpers[0]
    a, b = np.array([0.0, 8.0, math.radians(178)]), np.array([0.0, 8.0, math.radians(-178)])
    reach = roadheader.scene.footprint.reach
    assert metric.distance(a, b) == pytest.approx(reach * math.radians(4), rel=1e-6)
    assert metric.distance(b, a) == pytest.approx(metric.distance(a, b))


def test_the_distance_makes_a_sideways_step_dear(roadheader):
    """The Reeds-Shepp distance of the tracked space: a turn in place costs yaw_scale_m
    per radian, a step sideways far more than the same step ahead."""
    _, sp = _validator(_problem(roadheader, "M->O2"))
    d = sp.helpers[0].distance
    a = np.array([0.0, 8.0, 0.0])
    step = np.eye(3)  # one metre across, one ahead, one radian
    ahead, aside = d(a, a + step[1]), d(a, a + step[0])
    assert ahead == pytest.approx(1.0) and aside > 5 * ahead
    turn = d(a, a + 0.3 * step[2])
    assert turn == pytest.approx(0.3 * roadheader.scene.footprint.reach)


@pytest.mark.parametrize("reverse", [True, False])
def test_the_tracked_motion_validator(reverse, roadheader):
    scene = with_motion(roadheader.scene, reverse=reverse)
    problem = _problem(roadheader, "M->O2", scene=scene)
    run, sp = _validator(problem)
    motions = [
        ((0.0, 6.0, 0.0), (0.5, 9.0, 0.1)),  # forwards, 9.5 degrees off the axis
        ((0.0, 6.0, 0.0), (1.2, 7.0, 0.0)),  # 50 degrees off the axis: no way within the rule
        ((0.0, 8.0, 0.0), (0.5, 6.0, 0.1)),  # backwards, 14 degrees off the axis
        ((0.0, 6.0, 0.0), (0.0, 6.0, 0.3)),  # a pivot
    ]
    assert _verdicts(sp, motions) == [True, False, reverse, True]
    assert run.rejected[("motion", "heading")] >= 1


def test_turn_drive_turn_first_then_the_curve(roadheader):
    """A motion is the direct turn-drive-turn where that passes, else the Reeds-Shepp
    curve driven as short pivots and drives; with follow_curves off, never a curve."""
    problem = _problem(roadheader, "M->O2")
    a, b = np.array([0.5, 6.0, 0.0]), np.array([0.5, 9.0, 0.0])  # straight ahead
    _, sp = _validator(problem)
    assert sp.motions.check(a, b) and np.array_equal(sp.motions.poses(a, b), [a, b])
    c = np.array([-0.5, 10.0, 0.0])  # 1 m across in 4 m: pivots of 14 degrees
    assert sp.motions.check(a, c) and len(sp.motions.poses(a, c)) == 4
    assert sp.motions.accepted_by == {0: 2}
    # 0.75 m across in 3.8 m, ending at 14 degrees: the direct motion's pivot at the end
    # sweeps the body's front into the wall; the curve does not
    e, f = np.array([0.0, 3.5, 0.0]), np.array([0.75, 7.3, 0.24])
    assert sp.motions.check(e, f)
    poses = sp.motions.poses(e, f)
    assert len(poses) > 20 and sp.motions.accepted_by[1] == 1
    seg = segments(poses, roadheader.scene.footprint.length)
    assert seg.slip_deg.max() < 1e-6  # pivots and straight drives only
    assert np.abs(seg.dtheta[seg.pivot]).max() <= math.radians(3.0)
    _, plain = _validator(problem, follow_curves=False)
    assert not plain.motions.check(e, f)


def test_drive_polyline_pivots_at_its_vertices_and_merges_straight_drives():
    points = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [-1.0, 3.0, 0.5]])
    poses = op.drive_polyline(points, reverse=True, still=1e-7)
    # straight ahead to (0, 2), a pivot there to the last chord's heading, the chord, a pivot
    psi = math.atan2(1.0, 1.0)
    assert np.allclose(poses, [[0, 0, 0], [0, 2, 0], [0, 2, psi], [-1, 3, psi], [-1, 3, 0.5]])
    seg = segments(poses, 9.375)
    assert seg.slip_deg.max() < 1e-9
    # the same points the other way, facing as before: driven backwards, unless the
    # model forbids it (then forwards, pivoting round at both vertices)
    back = op.drive_polyline(points[::-1].copy(), reverse=True, still=1e-7)
    assert np.allclose(back[[0, -1]], points[[-1, 0]])
    seg = segments(back, 9.375)
    assert seg.reverse.sum() == 2 and seg.slip_deg.max() < 1e-9
    ahead = segments(op.drive_polyline(points[::-1].copy(), reverse=False, still=1e-7), 9.375)
    assert ahead.reverse.sum() == 0 and np.abs(ahead.dtheta[ahead.pivot]).max() > 3.0
    # no length: one pivot
    still = op.drive_polyline(np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.2]]), True, 1e-7)
    assert np.array_equal(still, [[1.0, 1.0, 0.0], [1.0, 1.0, 0.2]])


def test_the_returned_path_is_the_checked_motions_poses(lab, monkeypatch):
    """The path is exactly the concatenated poses of the motions the validator
    accepted between the solution's waypoints, so the validator densifies it as the
    checks did."""
    accepted, built = {}, []
    checked, path_of = op.Motions._checked_poses, op.Motions.path

    def spy(self, a, b):
        poses = checked(self, a, b)
        if poses is not None:
            accepted[(op._key(a), op._key(b))] = poses.copy()
        return poses

    def spy_path(self, waypoints):
        built.append(np.array(waypoints))
        return path_of(self, waypoints)

    monkeypatch.setattr(op.Motions, "_checked_poses", spy)
    monkeypatch.setattr(op.Motions, "path", spy_path)
    problem = _problem(lab, "S1->G")
    result = make("ompl-rrtconnect", **WORK).plan(problem)
    assert result.status == Status.SOLVED, result.message
    ((waypoints,),) = [built]
    assert len(waypoints) >= 3  # obstacle B blocks the straight line
    # A motion checked the other way round (b -> a, as the goal tree grows) serves a -> b
    # reversed, as Motions.check reuses it; which pieces come so depends on how far the
    # simplifier got within its time cap.
    pieces = [
        accepted[(op._key(a), op._key(b))]
        if (op._key(a), op._key(b)) in accepted
        else accepted[(op._key(b), op._key(a))][::-1]
        for a, b in itertools.pairwise(waypoints)
    ]
    expected = np.concatenate([pieces[0][:1], *(p[1:] for p in pieces)])
    assert np.array_equal(result.path, expected)
    assert np.array_equal(expected[0], problem.start_pose)
    assert np.array_equal(expected[-1], problem.goal_pose)
    report = _validate(lab.scene, lab, problem, result.path)
    assert report.valid, report.problems
    assert report.metrics["max_slip_deg"] < 1e-6  # pivots and straight drives only


def test_sub_motions_of_accepted_motions_pass_only_in_lenient_mode(roadheader):
    """OMPL's simplifier takes parts of accepted motions as valid; so does the lenient
    mode that AORRTC's solve() runs in: states on the space's curve of an accepted
    motion, in the space's own distance."""
    _, sp = _validator(_problem(roadheader, "M->O2"))
    motions, metric = sp.motions, sp.helpers[0]
    a, b = np.array([0.0, 6.0, 0.0]), np.array([0.5, 9.0, 0.1])
    motions.accepted(a, b, strict=True)
    on = metric.poses(a, b, 0.5)
    mid, quarter = on[len(on) // 2], on[len(on) // 4]
    assert motions.sub_motion(a, mid) and motions.sub_motion(mid, b)
    assert motions.sub_motion(quarter, mid)  # a state inserted on an inserted one
    assert not motions.sub_motion(a, mid + np.array([0.01, 0.0, 0.0]))  # off the curve
    assert not motions.sub_motion(a, np.array([0.0, 12.0, 0.0]))  # beyond its end
    assert motions.lenient_accepts == 3
    assert len(motions.strict) == 1


def test_repair_drops_a_waypoint_the_strict_check_refuses(roadheader):
    _, sp = _validator(_problem(roadheader, "M->O2"), follow_curves=False)
    start, goal = np.array([0.0, 6.0, 0.0]), np.array([0.0, 11.0, 0.0])
    bad = np.array([1.2, 8.5, 0.0])  # 50 degrees off the axis from both ends
    assert np.array_equal(op._repair(np.stack([start, bad, goal]), sp.motions), [start, goal])
    beside = np.array([2.0, 6.0, 0.0])  # beside the start, against the wall
    assert op._repair(np.stack([start, beside]), sp.motions) is None


def test_a_motion_asked_again_and_again_is_refused_at_last(roadheader):
    _, sp = _validator(_problem(roadheader, "M->O2"))
    motions = sp.motions
    a, b = np.array([0.0, 6.0, 0.0]), np.array([0.0, 7.0, 0.0])
    asked = [motions.spinning(a, b) for _ in range(op._MAX_REPEATS + 2)]
    assert not any(asked[: op._MAX_REPEATS]) and all(asked[op._MAX_REPEATS :])
    assert not motions.spinning(b, a)  # another motion starts the count again
    assert motions.repeat_refusals == 2


# ----- the planners in the machine's motion ---------------------------------------
@pytest.mark.parametrize("planner", OMPL)
@pytest.mark.parametrize(("scenario", "query"), [("roadheader", "O2->M"), ("lab", "S2->G")])
def test_solves_bundled_query_with_exactly_valid_path(planner, scenario, query, request):
    sc = request.getfixturevalue(scenario)
    rec = _run(sc, query, planner)
    assert rec["status"] == "solved", rec["message"]
    assert rec["valid"] and rec["motion_class"] == MACHINE, rec["message"]
    path = np.array(rec["path"])
    q = sc.query(query)
    assert np.allclose(path[0], q.start) and np.allclose(path[-1], q.goal)
    stats = rec["stats"]
    # the work budget bounds the search (a motion may try two ways: +1); the re-checks
    # of the returned path come after it
    assert stats["collision_checks"] > 0
    assert stats["search_motion_checks"] <= WORK["max_motion_checks"] + 1
    assert stats["motion_checks"] >= stats["search_motion_checks"]
    assert stats["search_time_s"] >= 0 and stats["smoothing_time_s"] >= 0
    assert "expansions" in stats and stats["approximate"] is False
    assert stats["path_poses"] == len(path)
    metrics = rec["metrics"]
    assert metrics["max_heading_deg"] <= 20 + 1e-6
    assert metrics["drivable"] and metrics["max_slip_deg"] < 1e-6


# The drift of mine-junction.toml, facing -y (180 degrees) on both sides of the
# wrap: 34 m straight ahead, and the same 34 m backwards.
ACROSS_PI = {
    "forwards": ((0.0, 95.0, 178.0), (0.0, 61.0, -178.0)),
    "backwards": ((0.0, 61.0, 178.0), (0.0, 95.0, -178.0)),
}


@pytest.fixture(scope="module")
def junction():
    from tunnelbench.bench.scenario import load_scenario

    return load_scenario(SCENARIOS / "mine-junction.toml")


@pytest.mark.parametrize("planner", OMPL)
@pytest.mark.parametrize("way", list(ACROSS_PI))
def test_headings_either_side_of_pi(planner, way, junction):
    """178 to -178 degrees is a 4 degree turn: a straight 34 m drive, solved within a
    small work budget by every planner (not lost at the wrap of the heading)."""
    (x0, y0, t0), (x1, y1, t1) = ACROSS_PI[way]
    q = dataclasses.replace(
        junction.query("turn-right"),
        start=(x0, y0, math.radians(t0)),
        goal=(x1, y1, math.radians(t1)),
    )
    rec = run_once(junction, q, planner, {"max_motion_checks": 400}, ROOMY_S, 0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    assert rec["stats"]["search_motion_checks"] <= 400 + 1
    assert rec["metrics"]["length_m"] <= 34.0 * 1.05
    reverse_m = rec["metrics"]["reverse_m"]
    assert reverse_m > 30.0 if way == "backwards" else reverse_m < 4.0


def test_aorrtc_runs_when_the_straight_line_is_free(roadheader):
    """AORRTC runs (no shortcut) and finds the free straight motion's length."""
    rec = _run(roadheader, "D1->O1", "ompl-aorrtc")
    assert rec["valid"], rec["message"]
    stats = rec["stats"]
    assert stats["planner_status"] == "Exact solution"
    assert stats["goal_ray_refusals"] >= 1  # its opening connect was trapped
    assert stats["lenient_accepts"] >= 0 and stats["repeat_refusals"] >= 0
    assert stats["expansions"] > 2
    assert rec["metrics"]["length_m"] <= 1.01 * rec["metrics"]["straight_m"]


def test_se2_is_the_holonomic_reference(roadheader):
    assert make("ompl-rrtconnect", space="se2").motion_class() == HOLONOMIC
    assert make("ompl-rrtconnect").motion_class() == MACHINE
    assert make("ompl-rrtconnect", space="reeds-shepp").motion_class() == MACHINE
    # O1 -> M slides 0.67 m sideways over 5.2 m: collision-free and at the goal, not drivable
    rec = _run(roadheader, "O1->M", "ompl-rrtconnect", {"space": "se2"})
    assert rec["motion_class"] == HOLONOMIC
    assert rec["status"] == "invalid" and rec["not_drivable"], rec["message"]
    assert not rec["collides"] and not rec["goal_missed"]
    assert "slip" in rec["message"]


@pytest.mark.parametrize(("scenario", "query"), [("roadheader", "O1->M"), ("lab", "S1->G")])
def test_reeds_shepp_space(scenario, query, request):
    sc = request.getfixturevalue(scenario)
    rec = _run(sc, query, "ompl-rrtconnect", {"space": "reeds-shepp"})
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    assert rec["stats"]["turn_radius_m"] == sc.scene.motion.min_turn_radius
    # Reeds-Shepp curves drive along the machine's axis (forwards or backwards):
    # the chords of the returned poses slip by half their heading change.
    assert rec["metrics"]["max_slip_deg"] < 1.0
    assert rec["metrics"]["max_heading_deg"] <= 20 + 1e-6


def test_reeds_shepp_radius_is_the_motion_models(roadheader):
    """A no-pivot model with a wider radius: the validator checks the curvature
    bound 1 / R, and the path meets it because the planner used R."""
    scene = with_motion(roadheader.scene, pivot=False, min_turn_radius=4.0)
    problem = _problem(roadheader, "M->O1", scene=scene)
    result = make("ompl-rrtconnect", space="reeds-shepp", **WORK).plan(problem)
    assert result.status == Status.SOLVED, result.message
    assert result.stats["turn_radius_m"] == 4.0
    report = _validate(scene, roadheader, problem, result.path)
    assert report.valid, report.problems
    assert report.metrics["max_curvature_per_m"] <= 1.01 / 4.0


def test_spaces_that_need_what_the_model_forbids_fail_with_a_message(roadheader):
    no_pivot = _problem(roadheader, "M->O2", scene=with_motion(roadheader.scene, pivot=False))
    result = make("ompl-rrtconnect").plan(no_pivot)
    assert result.status == Status.FAILED and result.path is None
    assert "forbids pivots" in result.message
    no_reverse = _problem(roadheader, "M->O2", scene=with_motion(roadheader.scene, reverse=False))
    result = make("ompl-rrtconnect", space="reeds-shepp").plan(no_reverse)
    assert result.status == Status.FAILED and result.path is None
    assert "forbids reversing" in result.message
    # a start that collides is an invalid query whatever the space
    bad = dataclasses.replace(no_pivot, start=(2.5, 6.0, 0.0))
    assert make("ompl-rrtconnect").plan(bad).status == Status.INVALID_QUERY


def test_no_reversing_means_no_way_back(roadheader):
    """O1 -> M lies behind the start: forwards only and within 20 degrees, unreachable."""
    problem = _problem(
        roadheader, "O1->M", budget=0.5, scene=with_motion(roadheader.scene, reverse=False)
    )
    result = make("ompl-rrtconnect").plan(problem)
    assert result.status in (Status.FAILED, Status.TIMEOUT), result.message
    assert result.path is None


def test_predictor_collision_model(lab):
    rec = _run(lab, "S2->G", "ompl-rrtconnect", {"collision": "predictor"})
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    # checked at validate_step under the predictor, so the densified path stays below T
    assert rec["metrics"]["max_risk"] <= lab.scene.field.T + 1e-9


def _blocked_lab(lab):
    """The lab passage with a row of circles right across it at y = 1.25."""
    row = tuple(Circle(f"w{i}", x, 1.25, 0.05) for i, x in enumerate(np.arange(-0.3, 0.31, 0.06)))
    return dataclasses.replace(lab.scene, obstacles=(*lab.scene.obstacles, *row))


@pytest.mark.parametrize("planner", OMPL)
def test_infeasible_problem_fails_within_budget(planner, lab):
    problem = _problem(lab, "S1->G", budget=0.5, scene=_blocked_lab(lab))
    t0 = time.perf_counter()
    result = make(planner).plan(problem)
    wall = time.perf_counter() - t0
    assert result.status in (Status.FAILED, Status.TIMEOUT), result.message
    assert result.path is None
    assert wall <= 0.5 + SLACK_S


@pytest.mark.parametrize("planner", OMPL)
def test_the_work_budget_ends_the_search(planner, lab):
    """max_motion_checks stops a search that cannot succeed, whatever the clock says,
    and the message says which budget ran out."""
    problem = _problem(lab, "S1->G", scene=_blocked_lab(lab))
    result = make(planner, max_motion_checks=60).plan(problem)
    assert result.status == Status.TIMEOUT and result.path is None, result.message
    assert "within 60 motion checks" in result.message
    assert 60 <= result.stats["motion_checks"] <= 62
    assert result.stats["search_time_s"] < 0.5 * ROOMY_S


@pytest.mark.parametrize("planner", OPTIMIZING)
def test_full_budget_is_respected(planner, lab):
    """cost_threshold_factor = 0 runs the whole budget, and no longer."""
    budget = 1.0
    rec = run_once(lab, lab.query("S2->G"), planner, {"cost_threshold_factor": 0.0}, budget, 0)
    assert rec["time_s"] <= budget + SLACK_S
    assert rec["status"] in ("solved", "timeout"), rec["message"]
    assert rec["valid"] == (rec["status"] == "solved"), rec["message"]
    if planner != "ompl-aorrtc":  # AORRTC may also stop when it proves its path optimal
        assert rec["stats"]["search_time_s"] > 0.5 * budget


def test_aorrtc_with_a_free_straight_line_ends_within_its_budget(roadheader):
    """Running on past the optimum, OMPL 2.0.1's AORRTC can loop in its connect
    step (which never looks at the deadline), asking one motion again and
    again; refusing a motion asked a thousand times in a row ends it."""
    budget = 1.0
    q = roadheader.query("D1->O1")
    rec = run_once(roadheader, q, "ompl-aorrtc", {"cost_threshold_factor": 0.0}, budget, 0)
    assert rec["time_s"] <= budget + SLACK_S
    assert rec["status"] == "solved" and rec["valid"], rec["message"]


def test_invalid_query(lab):
    problem = dataclasses.replace(_problem(lab, "S1->G", budget=0.5), start=(-0.15, 0.3, 0.0))
    result = make("ompl-rrtconnect").plan(problem)
    assert result.status == Status.INVALID_QUERY and result.path is None
    assert "start" in result.message


def test_a_start_outside_the_planning_region_is_an_invalid_query(roadheader):
    """The corridor's planning range is part of the scenario: a start below it."""
    problem = dataclasses.replace(_problem(roadheader, "M->O2"), start=(0.0, 1.0, 0.0))
    result = make("ompl-rrtconnect").plan(problem)
    assert result.status == Status.INVALID_QUERY, result.message
    assert "start lies outside the planning region" in result.message


def test_problem_is_not_mutated(roadheader):
    problem = build_problem(roadheader, roadheader.query("D1->O1"), 1.0, 3)
    before = dataclasses.astuple(problem)
    make("ompl-rrtstar").plan(problem)
    assert dataclasses.astuple(problem) == before


@pytest.mark.parametrize(
    ("planner", "params", "fragment"),
    [
        ("ompl-rrtstar", {"space": "se3"}, "space"),
        ("ompl-rrtstar", {"space": "bounded-se2"}, "space"),
        ("ompl-rrtstar", {"collision": "grid"}, "collision"),
        ("ompl-prmstar", {"cost_threshold_factor": 0.5}, "cost_threshold_factor"),
        ("ompl-aorrtc", {"motion_check": "certified"}, "unknown parameter"),
        ("ompl-rrtconnect", {"cost_threshold_factor": 1.1}, "unknown parameter"),
        ("ompl-rrtconnect", {"turning_radius_m": 3.0}, "unknown parameter"),
        ("ompl-rrtconnect", {"lateral_scale": 3.0}, "unknown parameter"),
        ("ompl-bitstar", {"range_m": 1.0}, "unknown parameter"),
        ("ompl-informedrrtstar", {"interpolate_step": -1.0}, "interpolate_step"),
        ("ompl-rrtstar", {"yaw_scale_m": -1.0}, "yaw_scale_m"),
        ("ompl-rrtstar", {"max_motion_checks": -1}, "max_motion_checks"),
        ("ompl-rrtstar", {"max_motion_checks": 2.5}, "whole number"),
    ],
)
def test_bad_parameters_are_rejected(planner, params, fragment):
    with pytest.raises(PlannerError, match=fragment):
        make(planner, **params)


def test_the_parameter_docs_name_every_parameter():
    """`tunnelbench list ompl-...` prints these docs: each field is described."""
    for name in OMPL:
        cls = planner_class(name)
        docs = "\n".join(c.__doc__ or "" for c in cls.Params.__mro__)
        for f in dataclasses.fields(cls.Params):
            assert f"{f.name} [" in docs, (name, f.name)
        assert "lateral_scale" not in docs and "chart" not in docs


# ----- seeds and a quiet exit ----------------------------------------------------------
def _plan_cli(seed: int, out: Path) -> subprocess.CompletedProcess:
    # simplify=false: the simplifier runs under a wall-clock cap, so only the
    # planner's own sampling is reproducible under any machine load.
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "tunnelbench.bench.cli",
            "plan",
            str(SCENARIOS / "paper-obstacles.toml"),
            "--query",
            "S2->G",
            "--planner",
            "ompl-rrtconnect",
            "--seed",
            str(seed),
            "--budget-s",
            str(ROOMY_S),
            "--set",
            "simplify=false",
            "--set",
            "max_motion_checks=4000",
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


def test_same_seed_same_path_in_fresh_processes(tmp_path):
    runs = [_plan_cli(seed, tmp_path / f"{i}.csv") for i, seed in enumerate((7, 7, 8))]
    for proc in runs:
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr == ""  # no OMPL log lines, no nanobind leak report
        record = json.loads(proc.stdout)
        assert record["valid"] and record["seeded"] is True
    first, second, other = (
        np.loadtxt(tmp_path / f"{i}.csv", delimiter=",", skiprows=1) for i in range(3)
    )
    assert np.array_equal(first, second)
    assert first.shape != other.shape or not np.array_equal(first, other)


def test_quiet_exit_and_seed_bookkeeping_in_one_process():
    """Every planner and space in one process: nothing on stdout or stderr from OMPL
    or nanobind, every plan seeded, and a plan repeated after the others gives the
    path of its first run (each plan reseeds OMPL)."""
    proc = _python(
        """
        import json
        from tunnelbench.bench.scenario import load_scenario
        from tunnelbench.bench.execute import run_once
        lab = load_scenario("scenarios/paper-obstacles.toml")
        free = load_scenario("scenarios/paper-obstacle-free.toml")
        runs = [(free, "M->O2", name, {}) for name in (
            "ompl-rrtstar", "ompl-rrtconnect", "ompl-bitstar", "ompl-prmstar",
            "ompl-informedrrtstar", "ompl-aorrtc")]
        runs += [(lab, "S2->G", "ompl-bitstar", {}), (lab, "S2->G", "ompl-aorrtc", {}),
                 (free, "O1->M", "ompl-rrtconnect", {"space": "reeds-shepp"}),
                 (free, "O1->M", "ompl-aorrtc", {"space": "reeds-shepp"}),
                 (free, "M->O1", "ompl-rrtconnect", {"space": "se2"})]
        out = []
        for sc, q, name, params in runs:
            params = {"max_motion_checks": 4000, **params}
            rec = run_once(sc, sc.query(q), name, params, 60.0, 5)
            ok = rec["valid"] or (params.get("space") == "se2" and not rec["collides"])
            out.append((ok, rec["stats"]["seeded"], rec["message"], rec["path"]))
        again = run_once(lab, lab.query("S2->G"), "ompl-bitstar", {"max_motion_checks": 4000},
                         60.0, 5)
        out.append((again["valid"], again["stats"]["seeded"], again["message"], again["path"]))
        print("RESULT " + json.dumps(out))
        """,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "leaked" not in proc.stderr
    assert proc.stderr == ""
    lines = proc.stdout.splitlines()
    assert len(lines) == 1 and lines[0].startswith("RESULT ")
    results = json.loads(lines[0][len("RESULT ") :])
    assert all(ok for ok, _, _, _ in results), [r[:3] for r in results]
    assert all(seeded is True for _, seeded, _, _ in results)
    assert not any("earlier plan" in message for _, _, message, _ in results)
    assert results[-1][3] == results[6][3]  # lab S2->G by BIT*, seed 5, again


def test_a_tunnel_network_is_planned_in_the_same_space(roadheader):
    """A one-drift network holding the paper's query: the same world SE2 space (the
    region's box), with a path the validator accepts."""
    drift = Drift("a", ((0.0, 0.0), (0.0, 20.0)), 6.0)
    scene = dataclasses.replace(roadheader.scene, tunnel=DriftNetwork((drift,)))
    problem = _problem(roadheader, "M->O2", scene=scene)
    result = make("ompl-rrtconnect", **WORK).plan(problem)
    assert result.status == Status.SOLVED, result.message
    report = _validate(scene, roadheader, problem, result.path)
    assert report.valid, report.problems
    assert not any("chart" in k for k in result.stats)
