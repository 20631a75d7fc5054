"""The six OMPL planners: the tracked motion, the spaces, exact validity, seeding,
exit hygiene, failures, budgets."""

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
from tunnelbench.geometry import Circle, Drift, DriftNetwork, densify, validate_path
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
TWENTY = math.radians(20.0)


def _run(scenario, query, planner, params=None, budget=None, seed=0):
    cls = planner_class(planner)
    return run_once(
        scenario, scenario.query(query), planner, params or {}, budget or cls.default_budget_s, seed
    )


def _python(code: str, timeout: float = 60) -> subprocess.CompletedProcess:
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


def _problem(scenario, query, budget=1.0, seed=0, scene=None):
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


# ----- the tracked machine's motion -------------------------------------------------
def test_turn_drive_turn_forwards_within_the_limit():
    a, b = np.array([0.0, 6.0, 0.0]), np.array([0.5, 9.0, 0.1])
    poses = op.turn_drive_turn(a, b, TWENTY, reverse=True, still=1e-6)
    psi = math.atan2(-0.5, 3.0)  # the direction of travel, our heading convention
    expected = [a, (0.0, 6.0, psi), (0.5, 9.0, psi), b]
    assert np.allclose(poses, expected)
    assert op.drive_heading(a, b, TWENTY, reverse=True) == pytest.approx((psi, 1))


def test_turn_drive_turn_refuses_a_drive_heading_beyond_the_limit():
    a = np.array([0.0, 6.0, 0.0])
    for b in ([1.2, 7.0, 0.0], [0.5, 6.0, 0.0], [-2.0, 5.0, 0.2]):  # 50, 90, 63 degrees off axis
        assert op.turn_drive_turn(a, np.array(b), TWENTY, reverse=True, still=1e-6) is None
    # 19.8 degrees off the axis is drivable, 20.2 is not
    ok = np.array([-math.tan(math.radians(19.8)), 7.0, 0.0])
    bad = np.array([-math.tan(math.radians(20.2)), 7.0, 0.0])
    assert op.turn_drive_turn(a, ok, TWENTY, True, 1e-6) is not None
    assert op.turn_drive_turn(a, bad, TWENTY, True, 1e-6) is None


def test_turn_drive_turn_backwards_only_when_reversing_is_allowed():
    a, b = np.array([0.0, 8.0, 0.0]), np.array([0.5, 6.0, 0.1])
    poses = op.turn_drive_turn(a, b, TWENTY, reverse=True, still=1e-6)
    psi = math.atan2(0.5, 2.0)  # facing +y while moving towards -y
    assert np.allclose(poses, [a, (0.0, 8.0, psi), (0.5, 6.0, psi), b])
    assert op.drive_heading(a, b, TWENTY, reverse=True)[1] == -1
    assert op.turn_drive_turn(a, b, TWENTY, reverse=False, still=1e-6) is None


def test_turn_drive_turn_in_place_is_one_pivot_and_needless_pivots_are_left_out():
    a, turned = np.array([0.0, 6.0, 0.0]), np.array([0.0, 6.0, 0.3])
    assert np.array_equal(op.turn_drive_turn(a, turned, TWENTY, True, 1e-6), [a, turned])
    straight = op.turn_drive_turn(a, np.array([0.0, 9.0, 0.0]), TWENTY, True, 1e-6)
    assert len(straight) == 2


def _tracked_verdicts(problem, motions):
    """checkMotion of the tracked space's MotionValidator for (pose, pose) pairs."""
    fp = problem.scene.footprint
    run = op.OmplRun.open(problem, "exact", "auto")
    setup = op._Setup(
        space="tracked",
        yaw_scale=fp.reach,
        lateral_scale=10.0 / math.tan(problem.theta_max),
        radius=problem.motion.min_turn_radius,
        interpolate_step=0.01 * fp.length,
        budget_s=problem.time_budget_s,
    )
    sp = op._space_information(problem, setup, run.edges)
    a, b = sp.si.allocState(), sp.si.allocState()
    out = []
    for pa, pb in motions:
        sp.set_state(a, pa)
        sp.set_state(b, pb)
        out.append(bool(sp.si.checkMotion(a, b)))
    return out, run.edges


@pytest.mark.parametrize("reverse", [True, False])
def test_the_tracked_motion_validator(reverse, roadheader):
    scene = with_motion(roadheader.scene, reverse=reverse)
    problem = _problem(roadheader, "M->O2", scene=scene)
    motions = [
        ((0.0, 6.0, 0.0), (0.5, 9.0, 0.1)),  # forwards, 9.5 degrees off the axis
        ((0.0, 6.0, 0.0), (1.2, 7.0, 0.0)),  # 50 degrees off the axis: no drive heading
        ((0.0, 8.0, 0.0), (0.5, 6.0, 0.1)),  # backwards, 14 degrees off the axis
        ((0.0, 6.0, 0.0), (0.0, 6.0, 0.3)),  # a pivot
    ]
    verdicts, edges = _tracked_verdicts(problem, motions)
    assert verdicts == [True, False, reverse, True]
    assert edges.heading_refusals == (1 if reverse else 2)


def test_the_returned_path_is_the_validated_turn_drive_turn_poses(lab, monkeypatch):
    """Every motion between the solution's waypoints was accepted by the validator,
    and the path is exactly their turn-drive-turn poses (subdivided on the same lines)."""
    accepted = {}
    tracked_free = op.EdgeChecks.tracked_free

    def spy(self, a, b):
        free = tracked_free(self, a, b)
        if free:
            key = (tuple(a.tolist()), tuple(b.tolist()))
            accepted[key] = op.turn_drive_turn(a, b, self.theta_max, self.reverse, self.still)
        return free

    built = []
    tracked_path = op.tracked_path

    def spy_path(waypoints, *args):
        poses = tracked_path(waypoints, *args)
        built.append((waypoints.copy(), poses.copy()))
        return poses

    monkeypatch.setattr(op.EdgeChecks, "tracked_free", spy)
    monkeypatch.setattr(op, "tracked_path", spy_path)
    problem = _problem(lab, "S1->G", budget=2.0)
    result = make("ompl-rrtconnect").plan(problem)
    assert result.status == Status.SOLVED, result.message
    ((waypoints, _),) = built
    assert len(waypoints) >= 3  # obstacle B blocks the straight line
    pieces = [accepted[(tuple(a), tuple(b))] for a, b in itertools.pairwise(waypoints.tolist())]
    corners = np.concatenate([pieces[0][:1], *(p[1:] for p in pieces)])
    corners[0], corners[-1] = problem.start, problem.goal
    fp = lab.scene.footprint
    assert np.array_equal(result.path, densify(corners, fp.reach, 0.01 * fp.length))
    assert result.stats["turn_drive_turn_poses"] == len(corners)
    report = _validate(lab.scene, lab, problem, result.path)
    assert report.valid, report.problems
    assert report.metrics["max_slip_deg"] < 1e-6  # pivots and straight drives only


def _edges(scenario, query="M->O2"):
    return op.OmplRun.open(_problem(scenario, query), "exact", "auto").edges


def test_sub_motions_of_accepted_motions_pass_only_in_lenient_mode(roadheader):
    """OMPL's simplifier takes parts of accepted motions as valid; so does the
    lenient mode that AORRTC's solve() runs in, and nothing else does."""
    edges = _edges(roadheader)
    a, b = np.array([0.0, 6.0, 0.0]), np.array([0.5, 9.0, 0.1])
    edges.accepted(a, b)
    mid, quarter = a + 0.5 * (b - a), a + 0.25 * (b - a)
    assert edges.sub_motion(a, mid) and edges.sub_motion(mid, b)
    assert edges.sub_motion(quarter, mid)  # both inside, a state inserted on an inserted one
    assert not edges.sub_motion(a, mid + np.array([0.01, 0.0, 0.0]))  # off the segment
    assert not edges.sub_motion(a, b + (b - a))  # beyond its end
    assert edges.lenient_accepts == 3


def test_repair_drops_a_waypoint_whose_pivot_collides(roadheader):
    edges = _edges(roadheader)
    start, goal = np.array([0.0, 6.0, 0.0]), np.array([0.0, 11.0, 0.0])
    bad = np.array([1.2, 8.5, 0.0])  # 50 degrees off the axis from both ends
    repaired = op._repair(np.stack([start, bad, goal]), edges)
    assert np.array_equal(repaired, [start, goal])
    beside = np.array([2.0, 6.0, 0.0])  # beside the start: no drive heading reaches it
    assert op._repair(np.stack([start, beside]), edges) is None


def test_a_motion_asked_again_and_again_is_refused_at_last(roadheader):
    edges = _edges(roadheader)
    a, b = np.array([0.0, 6.0, 0.0]), np.array([0.0, 7.0, 0.0])
    asked = [edges.spinning(a, b) for _ in range(op._MAX_REPEATS + 2)]
    assert not any(asked[: op._MAX_REPEATS]) and all(asked[op._MAX_REPEATS :])
    assert not edges.spinning(b, a)  # another motion starts the count again
    assert edges.repeat_refusals == 2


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
    # consecutive poses are close: at most interpolate_step (1% of the length) of outline motion
    step = np.hypot(*np.diff(path[:, :2], axis=0).T)
    assert step.max() <= 0.011 * sc.scene.footprint.length
    stats = rec["stats"]
    assert stats["collision_checks"] > 0
    assert stats["search_time_s"] >= 0 and stats["smoothing_time_s"] >= 0
    assert "expansions" in stats and stats["approximate"] is False
    metrics = rec["metrics"]
    assert metrics["max_heading_deg"] <= 20 + 1e-6
    assert metrics["drivable"] and metrics["max_slip_deg"] < 1e-6


def test_aorrtc_runs_when_the_straight_line_is_free(roadheader):
    """AORRTC runs (no shortcut) and finds the free straight motion's length."""
    rec = _run(roadheader, "D1->O1", "ompl-aorrtc")
    assert rec["valid"], rec["message"]
    stats = rec["stats"]
    assert "shortcut" not in stats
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
    rec = _run(sc, query, "ompl-rrtconnect", {"space": "reeds-shepp"}, budget=4.0)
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
    problem = _problem(roadheader, "M->O1", budget=4.0, scene=scene)
    result = make("ompl-rrtconnect", space="reeds-shepp").plan(problem)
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
    # RRT-Connect stops at its first solution; the budget only matters on a loaded machine
    rec = _run(lab, "S1->G", "ompl-rrtconnect", {"collision": "predictor"}, budget=15.0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    # sampled at validate_step under the predictor, so the densified path stays below T
    assert rec["metrics"]["max_risk"] <= lab.scene.field.T + 1e-9


def test_sampled_exact_motion_check(roadheader):
    rec = _run(roadheader, "M->O1", "ompl-rrtstar", {"motion_check": "sampled"})
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    assert rec["stats"]["clearance_queries"] == 0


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


@pytest.mark.parametrize("planner", OPTIMIZING)
def test_full_budget_is_respected(planner, lab):
    """cost_threshold_factor = 0 runs the whole budget, and no longer."""
    budget = 1.0
    rec = _run(lab, "S1->G", planner, {"cost_threshold_factor": 0.0}, budget=budget)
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
    rec = _run(roadheader, "D1->O1", "ompl-aorrtc", {"cost_threshold_factor": 0.0}, budget=budget)
    assert rec["time_s"] <= budget + SLACK_S
    assert rec["status"] == "solved" and rec["valid"], rec["message"]


def test_invalid_query(lab):
    problem = dataclasses.replace(_problem(lab, "S1->G", budget=0.5), start=(-0.15, 0.3, 0.0))
    result = make("ompl-rrtconnect").plan(problem)
    assert result.status == Status.INVALID_QUERY and result.path is None
    assert "start" in result.message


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
        ("ompl-aorrtc", {"collision": "predictor", "motion_check": "certified"}, "certified"),
        ("ompl-rrtconnect", {"cost_threshold_factor": 1.1}, "unknown parameter"),
        ("ompl-rrtconnect", {"turning_radius_m": 3.0}, "unknown parameter"),
        ("ompl-bitstar", {"range_m": 1.0}, "unknown parameter"),
        ("ompl-informedrrtstar", {"interpolate_step": -1.0}, "interpolate_step"),
        ("ompl-rrtstar", {"lateral_scale": -1.0}, "lateral_scale"),
    ],
)
def test_bad_parameters_are_rejected(planner, params, fragment):
    with pytest.raises(PlannerError, match=fragment):
        make(planner, **params)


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
            "S1->G",
            "--planner",
            "ompl-rrtconnect",
            "--seed",
            str(seed),
            "--set",
            "simplify=false",
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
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
    """Every planner and space in one process: nothing on stdout or stderr
    from OMPL or nanobind, and only the first plan counts as seeded."""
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
            rec = run_once(sc, sc.query(q), name, params, 1.5, 5)
            ok = rec["valid"] or (params.get("space") == "se2" and not rec["collides"])
            out.append((ok, rec["stats"]["seeded"], rec["message"]))
        print("RESULT " + json.dumps(out))
        """,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stderr
    assert "leaked" not in proc.stderr
    assert proc.stderr == ""
    lines = proc.stdout.splitlines()
    assert len(lines) == 1 and lines[0].startswith("RESULT ")
    results = json.loads(lines[0][len("RESULT ") :])
    assert all(ok for ok, _, _ in results), results
    assert [seeded for _, seeded, _ in results] == [True] + [False] * (len(results) - 1)
    assert "earlier plan in this process" in results[1][2]


def test_a_tunnel_network_is_planned_along_its_route(roadheader):
    """A one-drift network holding the paper's query: planned in the route chart
    (tests/test_ompl_real_tunnels.py), with a path the validator accepts."""
    drift = Drift("a", ((0.0, 0.0), (0.0, 20.0)), 6.0)
    scene = dataclasses.replace(roadheader.scene, tunnel=DriftNetwork((drift,)))
    problem = _problem(roadheader, "M->O2", budget=2.0, scene=scene)
    result = make("ompl-rrtconnect").plan(problem)
    assert result.status == Status.SOLVED, result.message
    assert result.stats["chart_length_m"] == pytest.approx(11.2 - 6.0)  # along the axis
    report = _validate(scene, roadheader, problem, result.path)
    assert report.valid, report.problems
