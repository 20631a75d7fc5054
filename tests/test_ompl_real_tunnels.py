"""The OMPL planners in real tunnels: the one planning space (no chart, no route
frame), the heading rule about the local axis, a bend and a T junction, either
facing along a drift, Reeds-Shepp curves, the bundled mine scenarios, an outline,
and the witnessed problems that every planner once failed.

Each planner either solves with a path that the validator accepts or fails with a
message of its own; never a 'solved' path that is invalid. Runs that assert a
result stop on a work budget (max_motion_checks; KPIECE's max_propagations) under
a generous time budget, so that a loaded machine does not change them.
"""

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
import shapely
from helpers import SCENARIOS, goal_missed_only

from tunnelbench.bench.execute import build_problem, run_once
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.geometry import Drift, DriftNetwork, validate_path
from tunnelbench.planners import ompl_planners as op
from tunnelbench.planners.base import HOLONOMIC, Status, make

ROOT = Path(__file__).resolve().parents[1]
WITNESSES = Path(__file__).parent / "data" / "witnesses-v1"
HEAD = (SCENARIOS / "paper-obstacle-free.toml").read_text()
ROBOT_FIELD_METRICS = HEAD[HEAD.index("[robot]") : HEAD.index("[[queries]]")]
GEOMETRIC = (
    "ompl-rrtconnect",
    "ompl-rrtstar",
    "ompl-bitstar",
    "ompl-prmstar",
    "ompl-informedrrtstar",
    "ompl-aorrtc",
)
KPIECE = "ompl-control-kpiece"
BUDGET_S = 60.0  # far above what the work budgets take on a loaded machine
WORK = {"max_motion_checks": 3000}
KPIECE_WORK = {"max_propagations": 3000}

# A 60 degree bend of 30 m radius; the query runs through the arc.
BEND = """[tunnel]
[[tunnel.drifts]]
name = "drift"
centreline = [[0.0, 0.0], [0.0, 60.0], [-51.96152422706632, 90.0]]
width = 6.0
bend_radius = 30.0
"""
# A T junction: a cross-cut to the right, both corners of the turn chamfered 6 m.
TEE = """[tunnel]
junction_margin = 3.0
[[tunnel.drifts]]
name = "main"
centreline = [[0.0, 0.0], [0.0, 80.0]]
width = 6.0
[[tunnel.drifts]]
name = "cross"
centreline = [[0.0, 50.0], [50.0, 50.0]]
width = 6.0
[[tunnel.chamfers]]
corner = [3.0, 47.0]
legs = 6.0
[[tunnel.chamfers]]
corner = [3.0, 53.0]
legs = 6.0
"""


def scenario(tmp_path, tunnel: str, queries: str, name: str):
    text = (
        f'schema_version = 2\n[metadata]\nname = "{name}"\n{tunnel}\n'
        f"{ROBOT_FIELD_METRICS}\n{queries}"
    )
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_scenario(path)


def query(start, goal, name="q"):
    return f'[[queries]]\nname = "{name}"\nstart = {list(start)}\ngoal = {list(goal)}\n'


def bend_end(distance: float, facing: float = 60.0) -> tuple[float, float, float]:
    """The pose on the bend's axis `distance` metres past the arc's end."""
    pts = np.array([[0.0, 0.0], [0.0, 60.0], [-51.96152422706632, 90.0]])
    corner, out = pts[1], (pts[2] - pts[1]) / np.hypot(*(pts[2] - pts[1]))
    p = corner + out * (30.0 * math.tan(math.radians(30)) + distance)
    return (float(p[0]), float(p[1]), facing)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ompl-real")
    return {
        "bend": scenario(tmp, BEND, query((0.0, 35.0, 0.0), bend_end(5.0)), "bend"),
        "tee": scenario(tmp, TEE, query((0.0, 25.0, 0.0), (25.0, 50.0, -90.0)), "tee"),
    }


def _problem(sc, budget=BUDGET_S, seed=0, index=0):
    return build_problem(sc, sc.queries[index], budget, seed)


@pytest.fixture(scope="module")
def records(scenes):
    """One run of every OMPL planner (and the holonomic reference) on both scenes,
    through the runner's own code (validate_path decides 'solved')."""
    out = {}
    for name, sc in scenes.items():
        q = sc.queries[0]
        for planner in GEOMETRIC:
            out[(name, planner)] = run_once(sc, q, planner, WORK, BUDGET_S, seed=0)
        out[(name, KPIECE)] = run_once(sc, q, KPIECE, KPIECE_WORK, BUDGET_S, seed=0)
        out[(name, "se2")] = run_once(
            sc, q, "ompl-rrtconnect", {"space": "se2", **WORK}, BUDGET_S, seed=0
        )
    return out


def _own_message(rec) -> None:
    """A run that is not solved says why, in the planner's words: never invalid (a
    KPIECE path may miss the goal only), never a refusal of the harness's."""
    assert rec["message"], rec["status"]
    assert "chart" not in rec["message"] and "no route" not in rec["message"]
    if rec["status"] == "invalid":
        assert goal_missed_only(rec), rec["message"]


# ----- solved means valid; otherwise a message ------------------------------------------
@pytest.mark.parametrize("scene", ["bend", "tee"])
@pytest.mark.parametrize("planner", [*GEOMETRIC, KPIECE, "se2"])
def test_solves_validly_or_fails_with_a_message(records, scenes, scene, planner):
    rec = records[(scene, planner)]
    if rec["status"] == "solved":
        m = rec["metrics"]
        assert rec["valid"] and m["certified"] and m["drivable"], rec["message"]
        path = np.array(rec["path"])
        q = scenes[scene].queries[0]
        assert np.allclose(path[0], q.start) and np.allclose(path[-1], q.goal, atol=0.01)
    elif planner == "se2":
        assert rec["status"] != "invalid" or not rec["collides"], rec["message"]
    elif planner == KPIECE:
        assert rec["status"] != "invalid" or goal_missed_only(rec), rec["message"]
    else:
        _own_message(rec)


@pytest.mark.parametrize("scene", ["bend", "tee"])
def test_the_tracked_planners_solve_the_bend_and_the_turn(records, scene):
    """The bend and a turn into a 6 m chamfered cross-cut are within every geometric
    planner's reach on a small work budget; the holonomic reference is collision-free."""
    failed = {p: records[(scene, p)]["message"] for p in GEOMETRIC}
    failed = {p: m for p, m in failed.items() if records[(scene, p)]["status"] != "solved"}
    assert not failed, failed
    se2 = records[(scene, "se2")]
    assert se2["motion_class"] == HOLONOMIC
    assert se2["status"] != "solved" or se2["valid"]
    assert se2["path"] is None or se2["metrics"]["collision_free"], se2["message"]


def test_kpiece_lands_near_or_says_how_far_it_got(records):
    rec = records[("bend", KPIECE)]
    if rec["path"] is None:
        assert "closest approach" in rec["message"] or "OMPL" in rec["message"]
    else:
        assert rec["metrics"]["collision_free"] and rec["metrics"]["drivable"], rec["message"]
        assert rec["stats"]["goal_error_m"] <= 0.25 * 9.375


# ----- the space ----------------------------------------------------------------------------
def test_states_live_in_the_planning_regions_box(scenes, monkeypatch):
    """Every state a planner asks about lies in the region's bounding box (the state
    space's bounds), and every motion it accepts stays in the region."""
    asked, kept = [], []
    state_ok, motion_ok = op.OmplRun.state_ok, op.OmplRun.motion_ok

    def spy_state(self, pose):
        asked.append(np.array(pose))
        return state_ok(self, pose)

    def spy_motion(self, poses):
        ok = motion_ok(self, poses)
        if ok:
            kept.append(np.array(poses))
        return ok

    monkeypatch.setattr(op.OmplRun, "state_ok", spy_state)
    monkeypatch.setattr(op.OmplRun, "motion_ok", spy_motion)
    sc = scenes["tee"]
    problem = _problem(sc)
    result = make("ompl-bitstar", **WORK).plan(problem)
    assert result.status == Status.SOLVED, result.message
    space = problem.space
    x0, y0, x1, y1 = space.bounds
    xy = np.array(asked)[:, :2]
    assert ((xy >= [x0, y0]) & (xy <= [x1, y1])).all()
    assert all(space.inside(space.dense(p, 0.1)).all() for p in kept)


def test_space_bounds_follow_the_routes_not_the_network(roadheader):
    """A 2 km side drift changes nothing in the state space of a 20 m query far from it."""
    main = Drift("main", ((0.0, 0.0), (0.0, 300.0)), 6.0)
    side = Drift("side", ((0.0, 250.0), (2000.0, 250.0)), 6.0)
    base = build_problem(roadheader, roadheader.query("M->O2"), 2.0, 0)
    base = dataclasses.replace(base, start=(0.0, 20.0, 0.0), goal=(0.0, 40.0, 0.0))
    bounds = []
    for drifts in ((main,), (main, side)):
        scene = dataclasses.replace(roadheader.scene, tunnel=DriftNetwork(drifts))
        bounds.append(dataclasses.replace(base, scene=scene).space.bounds)
    assert bounds[0] == pytest.approx(bounds[1])
    assert bounds[1][2] - bounds[1][0] < 20.0


def test_the_heading_rule_is_checked_about_the_local_axis(scenes):
    _, sp = _validator(_problem(scenes["bend"]))
    motions, run = sp.motions, sp.motions.run
    # before the arc the axis is +y; after it, 60 degrees to the left
    along = (np.array([0.0, 30.0, 0.0]), np.array([0.3, 40.0, 0.0]))
    across = (np.array([0.0, 30.0, 0.0]), np.array([-3.0, 36.0, 0.4]))  # 27 deg off +y
    later = np.array(bend_end(12.0))
    later[2] = math.radians(later[2])
    beyond = np.array([*bend_end(3.0)[:2], math.radians(60.0)])
    assert motions.check(*along)
    assert not motions.check(*across) and run.rejected[("motion", "heading")] >= 1
    assert motions.check(beyond, later)
    assert not motions.check(np.array([*bend_end(3.0)[:2], 0.0]), later)  # facing +y there


def _validator(problem, planner="ompl-rrtconnect", **params):
    p = make(planner, **params)
    run = op.OmplRun.open(problem, p.params.collision)
    assert run.refusal() is None
    return run, op._space_information(problem, p.setup(problem), run, p.valid_sampler)


# ----- either facing, Reeds-Shepp, no way through ------------------------------------------
def test_the_machine_may_face_either_way_along_a_drift(tmp_path):
    """Facing back along the bend (the chart refused it): backing through the arc."""
    start, goal = (0.0, 35.0, 180.0), bend_end(5.0, facing=60.0 - 180.0)
    sc = scenario(tmp_path, BEND, query(start, goal), "bend-back")
    rec = run_once(sc, sc.queries[0], "ompl-rrtconnect", WORK, BUDGET_S, 0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    assert rec["metrics"]["reverse_m"] > 0.8 * rec["metrics"]["length_m"]


@pytest.mark.parametrize("scene", ["bend", "tee"])
def test_reeds_shepp_curves_in_a_real_tunnel(scenes, scene):
    sc = scenes[scene]
    rec = run_once(sc, sc.queries[0], "ompl-rrtconnect", {"space": "reeds-shepp", **WORK}, 60, 0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    assert rec["motion_class"] == "machine"
    assert rec["stats"]["turn_radius_m"] == sc.scene.motion.min_turn_radius
    # curves driven along the machine's axis: no pivots, chords slip by half their turn
    assert rec["metrics"]["max_slip_deg"] < 1.0
    assert rec["metrics"]["max_curvature_per_m"] <= 1.01 / sc.scene.motion.min_turn_radius


def test_no_way_through_fails_with_the_planners_own_message(roadheader):
    apart = DriftNetwork(
        (
            Drift("a", ((0.0, 0.0), (0.0, 20.0)), 6.0),
            Drift("b", ((12.0, 0.0), (12.0, 20.0)), 6.0),
        )
    )
    scene = dataclasses.replace(roadheader.scene, tunnel=apart)
    base = build_problem(roadheader, roadheader.query("M->O2"), BUDGET_S, 0)
    far = dataclasses.replace(base, scene=scene, goal=(12.0, 10.0, 0.0))
    result = make("ompl-rrtconnect", max_motion_checks=300).plan(far)
    assert result.status == Status.TIMEOUT and result.path is None
    assert "no exact solution within 300 motion checks" in result.message


# ----- the bundled mine scenarios and an outline ------------------------------------------
PANEL_WKT = (
    "POLYGON ((-3 0, 3 0, 3 40, 9 40, 9 60, 3 60, 3 100, -3 100, -3 0), "
    "(4 45, 7 45, 7 55, 4 55, 4 45))"
)


@pytest.fixture(scope="module")
def panel(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("panel")
    (tmp / "panel.wkt").write_text(PANEL_WKT)
    tunnel = '[tunnel]\noutline = "panel.wkt"\n'
    return scenario(tmp, tunnel, query((0.0, 10.0, 0.0), (0.0, 90.0, 0.0), "through"), "panel")


BUNDLED = [
    ("mine-curve", "through"),
    ("mine-curve", "back"),
    ("mine-junction", "turn-right"),  # the unchamfered corner: no way round (README)
    ("mine-network", "into-xc1"),
    ("mine-network", "belt-reverse"),
]


@pytest.mark.parametrize("planner", GEOMETRIC)
@pytest.mark.parametrize(("name", "q"), BUNDLED)
def test_bundled_mine_scenarios_valid_or_the_planners_own_message(planner, name, q):
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    rec = run_once(sc, sc.query(q), planner, {"max_motion_checks": 600}, BUDGET_S, 0)
    if rec["status"] == "solved":
        assert rec["valid"], rec["message"]
    else:
        assert rec["status"] in ("failed", "timeout"), rec["message"]
        _own_message(rec)


@pytest.mark.parametrize("planner", GEOMETRIC)
def test_an_outline_is_planned_like_any_tunnel(planner, panel):
    rec = run_once(panel, panel.queries[0], planner, WORK, BUDGET_S, 0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]


# ----- the witnessed problems ------------------------------------------------------------
# Problems that every planner failed when the OMPL planners planned in a route chart
# (tests/data/witnesses-v1). Each run is a fresh process with its own seed, stopped
# by its work budget: the same path on any machine.
# Work budgets a little above what the search took (measured: 605 and 11174 motion
# checks in all, re-checks included, in 0.6 and 5.6 s).
WITNESSED = [
    ("gen-network-s1-0046", "turn-2", "ompl-rrtconnect", {"max_motion_checks": 2000}, 0),
    ("mine-junction-chamfer-2", "back-out", "ompl-rrtconnect", {"max_motion_checks": 12000}, 0),
]

_PLAN = """
import json, sys
from tunnelbench.bench.execute import run_once
from tunnelbench.bench.scenario import load_scenario
path, q, planner, params, seed = json.loads(sys.argv[1])
sc = load_scenario(path)
rec = run_once(sc, sc.query(q), planner, params, 120.0, seed)
print(json.dumps({k: rec[k] for k in ("status", "valid", "message")}))
"""


@pytest.mark.parametrize(("name", "q", "planner", "params", "seed"), WITNESSED)
def test_witnessed_problems_are_solved(name, q, planner, params, seed):
    case = [str(WITNESSES / f"{name}.toml"), q, planner, {**WORK, **params}, seed]
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(_PLAN), json.dumps(case)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    assert rec["status"] == "solved" and rec["valid"], rec["message"]


def test_a_solved_bend_path_is_what_the_validator_accepts(scenes):
    """The planner's own result, validated directly: the returned poses are the
    world poses of the motions the validator accepted."""
    sc = scenes["bend"]
    problem = _problem(sc, seed=4)
    result = make("ompl-rrtconnect", **WORK).plan(problem)
    assert result.status == Status.SOLVED, result.message
    report = validate_path(sc.scene, result.path, sc.metrics, problem.start_pose, problem.goal_pose)
    assert report.valid, report.problems
    assert report.metrics["max_slip_deg"] < 1e-6
    # no shorter than the space's lower bound (a 2-D Dijkstra over the region eroded by
    # the footprint's inradius; the path may cut the inside of the bend, the axis not)
    bound = problem.space.distance_field(0.5)(*problem.start_pose[:2])
    assert 0.8 * problem.space.route_length_m < bound < problem.space.route_length_m
    assert shapely.LineString(result.path[:, :2]).length >= 0.99 * bound
