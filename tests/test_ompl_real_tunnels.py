"""The OMPL planners in real tunnels: the route chart, the heading limit about the
local axis, a bend and a T junction, sampling that stays on the route, and the
version-1 corridor's code path unchanged.

Each planner either solves with a path that the validator accepts or fails
with a message; never a 'solved' path that is invalid.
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
BUDGET_S = 5.0
TWENTY = math.radians(20.0)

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


def bend_end(distance: float) -> tuple[float, float, float]:
    """The pose on the bend's axis `distance` metres past the arc's end, facing along it."""
    pts = np.array([[0.0, 0.0], [0.0, 60.0], [-51.96152422706632, 90.0]])
    corner, out = pts[1], (pts[2] - pts[1]) / np.hypot(*(pts[2] - pts[1]))
    p = corner + out * (30.0 * math.tan(math.radians(30)) + distance)
    return (float(p[0]), float(p[1]), 60.0)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ompl-real")
    return {
        "bend": scenario(tmp, BEND, query((0.0, 35.0, 0.0), bend_end(5.0)), "bend"),
        "tee": scenario(tmp, TEE, query((0.0, 25.0, 0.0), (25.0, 50.0, -90.0)), "tee"),
    }


def _problem(sc, budget=BUDGET_S, seed=0):
    return build_problem(sc, sc.queries[0], budget, seed)


@pytest.fixture(scope="module")
def records(scenes):
    """One run of every OMPL planner (and the holonomic reference) on both scenes,
    through the runner's own code (validate_path decides 'solved')."""
    out = {}
    for name, sc in scenes.items():
        for planner in (*GEOMETRIC, KPIECE):
            out[(name, planner)] = run_once(sc, sc.queries[0], planner, {}, BUDGET_S, seed=0)
        out[(name, "se2")] = run_once(
            sc, sc.queries[0], "ompl-rrtconnect", {"space": "se2"}, BUDGET_S, seed=0
        )
    return out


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
    else:
        assert rec["message"], rec["status"]
        if planner == KPIECE and rec["status"] == "invalid":
            # KPIECE may return an approximate path near the goal: invalid for the
            # goal only, never for a collision or the motion model.
            assert goal_missed_only(rec), rec["message"]
        else:
            assert rec["status"] != "invalid" or planner == "se2", rec["message"]


@pytest.mark.parametrize("scene", ["bend", "tee"])
def test_the_tracked_planners_solve_the_bend_and_the_turn(records, scene):
    """The bend and a turn into a 6 m chamfered cross-cut are within every geometric
    planner's reach in a few seconds; the holonomic reference is collision-free."""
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


# ----- the chart --------------------------------------------------------------------------
def test_the_chart_maps_the_start_and_goal_and_round_trips(scenes):
    for sc in scenes.values():
        problem = _problem(sc)
        chart = op.route_chart(problem)
        for c, pose in ((chart.start, problem.start), (chart.goal, problem.goal)):
            back = chart.world(c)
            assert np.allclose(back[:2], pose[:2], atol=1e-6)
            assert abs(float(op.wrap(back[2] - pose[2]))) < 1e-6
        # any chart point maps back to itself
        rng = np.random.default_rng(1)
        lo, hi = np.array(chart.lower), np.array(chart.upper)
        for c in rng.uniform(lo, hi, (20, 3)):
            pose = np.array(chart.world(tuple(c)))
            again = chart.coordinates(pose, float(c[1]))
            assert np.allclose(again, c, atol=1e-6)


def test_along_a_straight_drift_the_chart_is_the_corridor_shifted(tmp_path):
    straight = '[tunnel]\n[[tunnel.drifts]]\nname = "d"\ncentreline = [[0.0, -20.0], [0.0, 80.0]]\n'
    sc = scenario(
        tmp_path, straight + "width = 6.0\n", query((0.5, 10.0, 0.1), (0.0, 40.0, 0.0)), "s"
    )
    problem = _problem(sc)
    chart = op.route_chart(problem)
    c = (0.7, 12.0, -0.2)
    assert np.allclose(chart.world(c), (0.7, 10.0 + 12.0, -0.2))
    # the lateral band and heading bounds are the corridor's
    corridor = load_scenario(SCENARIOS / "paper-obstacle-free.toml")
    band = op.x_bounds(build_problem(corridor, corridor.queries[0], 1.0, 0))
    assert chart.lower[0] == pytest.approx(band[0]) and chart.upper[0] == pytest.approx(band[1])
    assert chart.upper[2] == pytest.approx(problem.theta_max)
    # s covers the route plus a machine length at either end, nothing of the rest
    fp = sc.scene.footprint
    assert chart.lower[1] == pytest.approx(-fp.length)
    assert chart.upper[1] == pytest.approx(30.0 + fp.length, abs=1e-6)


def test_the_chart_widens_over_a_junction_only(scenes):
    problem = _problem(scenes["tee"])
    chart = op.route_chart(problem)
    tmap = scenes["tee"].scene.map
    centre = chart.frame.point(chart.knots, np.zeros_like(chart.knots))
    inside = tmap.in_junction(centre)
    assert inside.any() and (chart.head_gain[inside] > 1).all()
    # the turn is 90 degrees: theta_max + 90 degrees of heading in the junction
    assert chart.head_gain.max() * TWENTY == pytest.approx(TWENTY + math.pi / 2, rel=0.05)
    far = np.abs(chart.knots - chart.knots[inside].mean()) > 15.0
    assert (chart.head_gain[far] == 1).all() and (chart.lat_gain[far] == 1).all()


def test_a_query_with_no_route_or_facing_back_fails_with_a_message(roadheader):
    apart = DriftNetwork(
        (
            Drift("a", ((0.0, 0.0), (0.0, 20.0)), 6.0),
            Drift("b", ((50.0, 0.0), (50.0, 20.0)), 6.0),
        )
    )
    scene = dataclasses.replace(roadheader.scene, tunnel=apart)
    base = build_problem(roadheader, roadheader.query("M->O2"), 2.0, 0)
    far = dataclasses.replace(base, scene=scene, goal=(50.0, 10.0, 0.0))
    result = make("ompl-rrtconnect").plan(far)
    assert result.status == Status.FAILED and "no route" in result.message
    one = dataclasses.replace(scene, tunnel=DriftNetwork(apart.drifts[:1]))
    back = dataclasses.replace(base, scene=one, goal=(0.0, 11.0, math.pi))
    for name in ("ompl-rrtconnect", KPIECE):
        result = make(name).plan(back)
        assert result.status == Status.FAILED and "faces the other way" in result.message
    result = make("ompl-rrtconnect", space="reeds-shepp").plan(dataclasses.replace(base, scene=one))
    assert result.status == Status.FAILED and "reeds-shepp" in result.message


# ----- the motion in a real tunnel ----------------------------------------------------------
def test_turn_drive_turn_about_any_axis_takes_the_smaller_pivots():
    a = np.array([0.0, 0.0, math.pi])  # facing -y
    ahead = op.turn_drive_turn_free(a, np.array([0.0, -5.0, math.pi]), True, 1e-6)
    assert len(ahead) == 2 and np.allclose(ahead[:, 2], math.pi)  # forwards, no pivot
    behind = op.turn_drive_turn_free(a, np.array([0.0, 5.0, math.pi]), True, 1e-6)
    assert len(behind) == 2  # backwards, still facing -y
    # forwards only, the goal behind: a half-turn pivot, refused
    assert op.turn_drive_turn_free(a, np.array([0.0, 5.0, math.pi]), False, 1e-6) is None
    # across a drift's axis and a little back: the smaller pivots decide the direction
    side = op.turn_drive_turn_free(a, np.array([1.0, 0.5, math.pi]), True, 1e-6)
    assert len(side) == 4 and abs(float(op.wrap(side[1, 2] - math.pi))) < math.pi / 2


def test_the_heading_limit_is_checked_about_the_local_axis(scenes):
    problem = _problem(scenes["bend"])
    run = op.OmplRun.open(problem, "exact", "auto")
    edges = run.edges
    edges.offsets, edges.dense_step = problem.scene.heading_offset, 0.094
    # before the arc the axis is +y; after it, 60 degrees to the left
    along = (np.array([0.0, 30.0, 0.0]), np.array([0.3, 40.0, 0.0]))
    across = (np.array([0.0, 30.0, 0.0]), np.array([-3.0, 36.0, 0.4]))  # 27 deg off +y
    after = bend_end(3.0)
    later = np.array(bend_end(12.0))
    later[2] = math.radians(later[2])
    beyond = np.array([*after[:2], math.radians(60.0)])
    assert edges.tracked_free(*along)
    assert not edges.tracked_free(*across) and edges.heading_refusals == 1
    assert edges.tracked_free(beyond, later)
    assert not edges.tracked_free(np.array([*after[:2], 0.0]), later)  # facing +y there


# ----- sampling stays on the route --------------------------------------------------------
def _route_band(sc, problem):
    """The route's centre-line, extended a machine length past both ends, grown by
    half the widest drift plus the rounding of its corners: where the chart lies."""
    tmap = sc.scene.map
    route = tmap.route(problem.start_pose[:2], problem.goal_pose[:2])
    line = route.line.copy()
    ext = sc.scene.footprint.length
    for end, nxt in ((0, 1), (-1, -2)):
        d = line[end] - line[nxt]
        line[end] = line[end] + d / np.hypot(*d) * ext
    width = max(tmap.axes[a].width for a in route.axes)
    corner = op._CORNER_RADIUS * width * (1 - math.cos(math.pi / 4))  # 90 degree turn
    return shapely.LineString(line).buffer(width / 2 + corner + 1e-6)


@pytest.mark.parametrize("planner", ["ompl-rrtconnect", "ompl-bitstar", "ompl-prmstar"])
def test_every_state_lies_on_the_route(scenes, planner, monkeypatch):
    """Every state the planner asks about (sampled, interpolated, simplified) maps to
    a pose within the route's drifts, not elsewhere in the network."""
    poses = []
    world = op.RouteChart.world

    def spy(self, c):
        pose = world(self, c)
        poses.append(pose)
        return pose

    monkeypatch.setattr(op.RouteChart, "world", spy)
    sc = scenes["tee"]
    problem = _problem(sc)
    result = make(planner).plan(problem)
    assert result.status == Status.SOLVED, result.message
    band = _route_band(sc, problem)
    xy = np.array(poses)[:, :2]
    outside = ~shapely.contains_xy(band, xy[:, 0], xy[:, 1])
    # A lucky first sample can solve the turn (start, one pose in the junction,
    # goal), so the count is not asserted beyond "some".
    assert len(xy) >= 1 and int(outside.sum()) == 0


def test_the_whole_chart_maps_onto_the_route(scenes):
    """Any chart coordinate within the chart's bounds (where the sampler draws)
    maps to a pose within the route's drifts, and the chart spans the route."""
    sc = scenes["tee"]
    problem = _problem(sc)
    chart = op.route_chart(problem)
    rng = np.random.default_rng(7)
    c = rng.uniform(chart.lower, chart.upper, size=(2000, 3))
    xy = np.array([chart.world(tuple(row)) for row in c])[:, :2]
    band = _route_band(sc, problem)
    assert int((~shapely.contains_xy(band, xy[:, 0], xy[:, 1])).sum()) == 0
    assert np.ptp(xy[:, 0]) > 15 and np.ptp(xy[:, 1]) > 15


def test_space_bounds_follow_the_route_not_the_network(roadheader):
    """A 2 km side drift changes nothing in the chart of a 20 m query."""
    main = Drift("main", ((0.0, 0.0), (0.0, 100.0)), 6.0)
    side = Drift("side", ((0.0, 80.0), (2000.0, 80.0)), 6.0)
    base = build_problem(roadheader, roadheader.query("M->O2"), 2.0, 0)
    base = dataclasses.replace(base, start=(0.0, 20.0, 0.0), goal=(0.0, 40.0, 0.0))
    charts = []
    for drifts in ((main,), (main, side)):
        scene = dataclasses.replace(roadheader.scene, tunnel=DriftNetwork(drifts))
        charts.append(op.route_chart(dataclasses.replace(base, scene=scene)))
    assert charts[0].lower == charts[1].lower and charts[0].upper == charts[1].upper
    assert charts[1].upper[1] - charts[1].lower[1] < 20.0 + 2 * 9.5


# ----- the corridor's code path is unchanged -------------------------------------------------
# sha256 of the path (float64 bytes) that each run returned before the real-tunnel
# charts landed (commit b7a55c3), in a fresh process with the given seed; runs that
# stop at a first solution or a work budget, so that the machine's load does not
# change them.
BEFORE = {
    ("paper-obstacles", "S2->G", "ompl-rrtconnect", 3, '{"simplify": false}'): (
        "65bfa43cb8a83a5c3dda79730ab9e4e9fba01695973dbf3f08ed748bc2325b55"
    ),
    ("paper-obstacle-free", "O2->M", "ompl-rrtconnect", 3, '{"simplify": false}'): (
        "2b4c6fee420a5eeab52ef3c5ec5a6abc65d7b312a76203e5a427420dc2be5fd8"
    ),
    ("paper-obstacle-free", "M->O1", "ompl-rrtconnect", 3, '{"simplify": false, "space": "se2"}'): (
        "479f46708b43c2a12fd495bc33650ec3695164beeae6e9b3d3ea8961bc26963a"
    ),
    ("paper-obstacle-free", "D1->O1", KPIECE, 7, '{"max_propagations": 2000}'): (
        "64264659980e372464dcdb077090fbe2f9654d2d176f711ef737c6834f80fea2"
    ),
}

_DIGEST = """
import hashlib, json, sys
import numpy as np
from tunnelbench.bench.execute import build_problem
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.planners.base import make
scenario, query, planner, seed, params = json.loads(sys.argv[1])
sc = load_scenario(f"scenarios/{scenario}.toml")
result = make(planner, **json.loads(params)).plan(build_problem(sc, sc.query(query), 8.0, seed))
path = np.ascontiguousarray(result.path, dtype=float)
print(hashlib.sha256(path.tobytes()).hexdigest())
"""


def test_corridor_paths_are_those_of_before_the_charts():
    procs = {
        case: subprocess.Popen(
            [sys.executable, "-c", textwrap.dedent(_DIGEST), json.dumps(case)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        for case in BEFORE
    }
    for case, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        assert out.strip() == BEFORE[case], case


def test_a_solved_bend_path_is_what_the_validator_accepts(scenes):
    """The planner's own result, validated directly: the returned poses are the
    world poses of the turn-drive-turn motions the validator accepted."""
    sc = scenes["bend"]
    problem = _problem(sc, seed=4)
    result = make("ompl-rrtconnect").plan(problem)
    assert result.status == Status.SOLVED, result.message
    report = validate_path(sc.scene, result.path, sc.metrics, problem.start_pose, problem.goal_pose)
    assert report.valid, report.problems
    assert report.metrics["max_slip_deg"] < 1e-6
    assert result.stats["chart_length_m"] == pytest.approx(
        sc.scene.map.route(problem.start_pose[:2], problem.goal_pose[:2]).length, rel=0.01
    )
