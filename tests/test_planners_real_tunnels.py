"""The four search planners in real tunnels: a bend, a T junction, parked equipment, an outline.

Each planner either solves with a path that the validator accepts, or fails
with a message; never a 'solved' path that is invalid. Then what makes each
planner local: pf-astar's lattice keeps the
heading limit about the local axis, grid-astar builds only the tiles it
reaches, and hybrid-astar's 2-D bound covers only the planning region.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from helpers import SCENARIOS

from tunnelbench.bench.execute import build_problem, run_once
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.geometry import Box, Drift, DriftNetwork, MetricSettings, validate_path
from tunnelbench.planners.base import Status, check_start_goal, make, reverse_refusal

HEAD = (SCENARIOS / "paper-obstacle-free.toml").read_text()
ROBOT_FIELD_METRICS = HEAD[HEAD.index("[robot]") : HEAD.index("[[queries]]")]
PLANNERS = ["pf-astar", "weighted-astar", "hybrid-astar", "grid-astar"]
BUDGET_S = 4.0
# The lattice planners' results do not depend on the machine's speed: a clock budget that
# never binds, and an expansion budget.
LATTICE = ("pf-astar", "weighted-astar")
WORK = {"max_expansions": 20_000}


def scenario(tmp_path, tunnel: str, queries: str, obstacles: str = "", name: str = "s"):
    text = (
        f'schema_version = 2\n[metadata]\nname = "{name}"\n{tunnel}\n'
        f"{ROBOT_FIELD_METRICS}{obstacles}\n{queries}"
    )
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_scenario(path)


def query(start, goal, name="q"):
    return f'[[queries]]\nname = "{name}"\nstart = {list(start)}\ngoal = {list(goal)}\n'


# A 60 degree bend of 30 m radius; the query runs from before the arc to after it.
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
STRAIGHT = """[tunnel]
[[tunnel.drifts]]
name = "drift"
centreline = [[0.0, 0.0], [0.0, 60.0]]
width = 6.0
"""
PARKED = """[[obstacles]]
kind = "box"
name = "loader"
x = 2.2
y = 30.0
length = 9.0
width = 1.4
angle_deg = 0.0
"""


def bend_end(distance: float) -> tuple[float, float, float]:
    """The pose on the bend's axis `distance` metres past the arc's end, facing along it."""
    pts = np.array([[0.0, 0.0], [0.0, 60.0], [-51.96152422706632, 90.0]])
    corner, out = pts[1], (pts[2] - pts[1]) / np.hypot(*(pts[2] - pts[1]))
    tangent = 30.0 * math.tan(math.radians(30))
    p = corner + out * (tangent + distance)
    return (float(p[0]), float(p[1]), 60.0)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """The four real tunnels with one query each."""
    tmp = tmp_path_factory.mktemp("real")
    (tmp / "pillar.wkt").write_text(
        shapely.box(-6, 0, 6, 80).difference(shapely.box(-1, 35, 1, 45)).wkt
    )
    outline = (
        '[tunnel]\noutline = "pillar.wkt"\n'
        '[[tunnel.axes]]\nname = "main"\ncentreline = [[0.0, 0.0], [0.0, 80.0]]\n'
    )
    return {
        "bend": scenario(tmp, BEND, query((0.0, 35.0, 0.0), bend_end(5.0)), name="bend"),
        "tee": scenario(tmp, TEE, query((0.0, 25.0, 0.0), (25.0, 50.0, -90.0)), name="tee"),
        "parked": scenario(
            tmp, STRAIGHT, query((0.0, 10.0, 0.0), (0.0, 50.0, 0.0)), PARKED, name="parked"
        ),
        "outline": scenario(
            tmp, outline, query((0.0, 15.0, 0.0), (0.0, 65.0, 0.0)), name="outline"
        ),
    }


@pytest.fixture(scope="module")
def records(scenes):
    """One run of every planner on every scene, through the runner's own code."""
    out = {}
    for name, sc in scenes.items():
        for planner in PLANNERS:
            q = sc.queries[0]
            if planner in LATTICE:
                out[(name, planner)] = run_once(sc, q, planner, WORK, 600.0, seed=0)
            else:
                out[(name, planner)] = run_once(sc, q, planner, {}, BUDGET_S, seed=0)
    return out


# ----- solved means valid; otherwise a message ------------------------------------------
@pytest.mark.parametrize("scene", ["bend", "tee", "parked", "outline"])
@pytest.mark.parametrize("planner", PLANNERS)
def test_solves_validly_or_fails_with_a_message(records, scene, planner):
    rec = records[(scene, planner)]
    if rec["status"] in ("solved", "invalid"):
        m = rec["metrics"]
        # A returned path is certified collision-free, reaches the goal and is drivable.
        assert m["collision_free"] and m["certified"] and m["goal_reached"], rec["message"]
        assert rec["status"] == "solved" and rec["valid"], rec["message"]
    else:
        assert rec["status"] in ("failed", "timeout"), rec
        assert rec["message"], rec


@pytest.mark.parametrize("scene", ["bend", "tee", "parked", "outline"])
def test_the_lattice_planners_solve_every_real_tunnel(records, scene):
    for planner in ("pf-astar", "weighted-astar"):
        rec = records[(scene, planner)]
        assert rec["status"] == "solved" and rec["valid"], (planner, rec["message"])


def test_grid_astar_says_why_it_cannot_turn(scenes):
    """It faces the way it moves on 8 headings: in the bend the axis passes 20-25
    degrees, more than theta_max from every grid heading, and the failure says so. Its
    fixed-heading reference cannot face along the cross-cut of the tee at all."""
    sc = scenes["bend"]
    rec = run_once(sc, sc.queries[0], "grid-astar", {}, 60.0, seed=0)
    assert rec["status"] == "failed"
    assert "no move keeps the heading rule" in rec["message"]
    sc = scenes["tee"]
    rec = run_once(sc, sc.queries[0], "grid-astar", {"heading": "fixed"}, 60.0, seed=0)
    assert rec["status"] == "failed"
    assert "at the fixed heading (0.0 deg, the start's)" in rec["message"]


# ----- pf-astar: the lattice follows the route ------------------------------------------
def test_pf_astar_keeps_the_heading_limit_about_the_local_axis(scenes):
    sc = scenes["bend"]
    problem = build_problem(sc, sc.queries[0], 600.0, 0)
    for smooth in (False, True):
        result = make("pf-astar", smooth=smooth, **WORK).plan(problem)
        assert result.status is Status.SOLVED, result.message
        path = result.path
        offset = sc.scene.heading_offset(path)
        assert (offset <= problem.theta_max + 1e-9).all()
        # The heading itself turns with the drift: far past +-theta_max.
        assert np.abs(path[:, 2]).max() > math.radians(50)
    # Raw lattice: every waypoint lies on the route's frame within the half-width.
    route = sc.scene.map.route(problem.start_pose[:2], problem.goal_pose[:2])
    line = shapely.LineString(route.line)
    raw = make("pf-astar", smooth=False, **WORK).plan(problem).path
    assert (shapely.distance(shapely.points(raw[:, :2]), line) < 3.0).all()


def test_pf_astar_follows_a_bend_row_by_row(scenes):
    """The heuristic is the distance in the route's frame: around a bend the
    search expands about one node per row, as in a straight drift (with the
    Euclidean distance through the rock it expanded thousands)."""
    sc = scenes["bend"]
    problem = build_problem(sc, sc.queries[0], 600.0, 0)
    route = sc.scene.map.route(problem.start_pose[:2], problem.goal_pose[:2])
    rows = route.length / (sc.scene.map.width / 6)
    for planner in ("pf-astar", "weighted-astar"):
        result = make(planner, **WORK).plan(problem)
        assert result.status is Status.SOLVED, result.message
        assert result.stats["expansions"] <= 1.5 * rows


def test_pf_astar_turns_into_a_cross_cut_along_a_rounded_route(scenes):
    sc = scenes["tee"]
    problem = build_problem(sc, sc.queries[0], 600.0, 0)
    path = make("pf-astar", **WORK).plan(problem).path
    report = validate_path(sc.scene, path, MetricSettings(), problem.start_pose, problem.goal_pose)
    assert report.valid, report.problems
    # The turn happens inside the junction, where the limit is lifted: the poses
    # that are off both drifts' axes by more than theta_max all lie there.
    off_main = np.abs((path[:, 2] + math.pi / 2) % math.pi - math.pi / 2)
    off_cross = np.abs(path[:, 2] % math.pi - math.pi / 2)
    limit = problem.theta_max + 1e-6
    turning = (off_main > limit) & (off_cross > limit)
    assert turning.sum() > 3
    assert sc.scene.map.in_junction(path[turning, :2]).all()


def test_a_corner_close_to_the_start_is_planned_not_refused(tmp_path):
    """4.5 m short of the junction the route's corner could not be rounded, and the
    route-frame lattice refused the query ("query leaves its drift"). The world
    lattice plans it: a valid path within an expansion budget."""
    sc = scenario(tmp_path, TEE, query((0.0, 45.5, 0.0), (25.0, 50.0, -90.0)))
    problem = build_problem(sc, sc.queries[0], 60.0, 0)
    for planner in ("pf-astar", "weighted-astar"):
        result = make(planner, max_expansions=5000).plan(problem)
        assert result.status is Status.SOLVED, result.message
        report = validate_path(
            sc.scene, result.path, MetricSettings(), problem.start_pose, problem.goal_pose
        )
        assert report.valid, report.problems


def test_manoeuvres_back_into_a_cross_cut(tmp_path):
    """The goal faces out of the cross-cut: the machine must back into it. pf-astar
    keeps its facing and its direction of travel and exhausts its lattice;
    pf-astar-manoeuvres (manoeuvres = true) drives past the junction and backs in (a
    cusp). Both stop on expansion budgets, not on the clock."""
    sc = scenario(tmp_path, TEE, query((0.0, 30.0, 0.0), (25.0, 50.0, 90.0)))
    problem = build_problem(sc, sc.queries[0], 600.0, 0)
    paper = make("pf-astar", max_expansions=6000).plan(problem)
    assert paper.status is Status.FAILED and paper.path is None
    assert paper.message.startswith("no lattice path: search exhausted after")
    result = make("pf-astar", manoeuvres=True, max_expansions=6000).plan(problem)
    assert result.status is Status.SOLVED, result.message
    report = validate_path(
        sc.scene, result.path, MetricSettings(), problem.start_pose, problem.goal_pose
    )
    assert report.valid, report.problems
    assert report.metrics["cusps"] >= 1 and report.metrics["reverse_m"] > 0


@pytest.mark.parametrize("manoeuvres", [False, True])
def test_headings_either_side_of_180_degrees(tmp_path, manoeuvres):
    """Facing down a drift (theta near +-pi): start at 179 deg, goal at -179 deg. The
    lattice's headings cross +-pi; the path's are continuous and it is valid."""
    sc = scenario(tmp_path, STRAIGHT, query((0.0, 40.0, 179.0), (0.5, 10.0, -179.0)))
    problem = build_problem(sc, sc.queries[0], 600.0, 0)
    result = make("pf-astar", manoeuvres=manoeuvres, max_expansions=2000).plan(problem)
    assert result.status is Status.SOLVED, result.message
    report = validate_path(
        sc.scene, result.path, MetricSettings(), problem.start_pose, problem.goal_pose
    )
    assert report.valid, report.problems
    assert np.abs(np.diff(result.path[:, 2])).max() < math.pi / 2
    assert report.metrics["reverse_m"] == 0  # it faces the way it goes


# ----- base: the heading limit and reversing outside a corridor ---------------------------
def test_check_start_goal_judges_the_heading_about_the_local_axis(scenes):
    sc = scenes["bend"]
    problem = build_problem(sc, sc.queries[0], 5.0, 0)
    assert abs(problem.goal[2]) > problem.theta_max  # 60 deg, along the axis there

    class Exact:
        model = "exact"

    assert check_start_goal(problem, Exact()) is None
    off_axis = dataclasses.replace(problem, goal=(*problem.goal[:2], 0.0))
    refused = check_start_goal(off_axis, Exact())
    assert refused.status is Status.INVALID_QUERY
    assert "goal breaks the heading limit (60.0 deg off the drift axis)" in refused.message


def test_reverse_refusal_along_a_drift_and_not_past_a_junction(scenes):
    forwards_only = dataclasses.replace(scenes["parked"].scene.motion, reverse=False)
    sc = scenes["parked"]
    scene = dataclasses.replace(sc.scene, motion=forwards_only)
    problem = dataclasses.replace(
        build_problem(sc, sc.queries[0], 5.0, 0),
        scene=scene,
        start=(0.0, 50.0, 0.0),
        goal=(0.0, 10.0, 0.0),
    )
    refused = reverse_refusal(problem)
    assert refused.status is Status.FAILED
    assert "behind the start along its drift" in refused.message
    # Facing the other way (theta = pi, along the two-way axis) it drives forwards.
    assert reverse_refusal(dataclasses.replace(problem, start=(0.0, 50.0, math.pi))) is None
    # Past a junction the machine might turn round there: nothing is claimed.
    tee = scenes["tee"]
    tee_scene = dataclasses.replace(tee.scene, motion=forwards_only)
    past = dataclasses.replace(
        build_problem(tee, tee.queries[0], 5.0, 0),
        scene=tee_scene,
        start=(0.0, 70.0, 0.0),
        goal=(0.0, 20.0, 0.0),
    )
    assert reverse_refusal(past) is None


# ----- grid-astar: tiles where the search goes ------------------------------------------
def long_drift(sc, length: float):
    """The parked scene's drift stretched to `length` metres (the query unchanged)."""
    drift = Drift("drift", ((0.0, 0.0), (0.0, length)), 6.0)
    return dataclasses.replace(sc.scene, tunnel=DriftNetwork((drift,)))


def test_grid_astar_builds_only_the_tiles_it_reaches(scenes):
    sc = scenes["parked"]
    stats = []
    for length in (100.0, 3000.0):
        problem = dataclasses.replace(
            build_problem(sc, sc.queries[0], 30.0, 0), scene=long_drift(sc, length)
        )
        result = make("grid-astar").plan(problem)
        assert result.status is Status.SOLVED, result.message
        stats.append(result.stats)
    short, long = stats
    # The same tiles whatever the drift's length ...
    for key in ("occupancy_tiles", "cspace_tiles", "grid_cells", "expansions"):
        assert short[key] == long[key], key
    # ... and only those near the 40 m query: tiles of 64 cells (11.2 m) over
    # the query plus the footprint's reach on each side, three columns wide.
    tile_m = 64 * result.stats["resolution_m"]
    reach = problem.scene.footprint.reach
    rows = math.ceil((40 + 2 * reach) / tile_m) + 2
    assert long["cspace_tiles"] <= 3 * rows
    assert long["occupancy_tiles"] <= 5 * (rows + 2)
    assert long["grid_cells"] == long["occupancy_tiles"] * 64 * 64


def test_occupancy_tiles_agree_with_a_shapely_oracle(scenes):
    """A cell is occupied when its square touches rock or an obstacle, in a bend
    with a box, a polygon and a circle."""
    sc = scenes["bend"]
    from tunnelbench.geometry import Circle, PolygonObstacle

    obstacles = (
        Box("b", -2.0, 40.0, 6.0, 1.2, 0.0),
        PolygonObstacle("p", ((2.9, 55.0), (1.5, 56.0), (2.2, 57.5), (2.9, 57.0))),
        Circle("c", -12.0, 79.0, 0.4),
    )
    scene = dataclasses.replace(sc.scene, obstacles=obstacles)
    grid = scene.occupancy(0.25)
    rng = np.random.default_rng(1)
    xy = np.column_stack([rng.uniform(-20, 6, 3000), rng.uniform(30, 90, 3000)])
    cells = grid.cell_of(xy)
    centres = grid.centre_of(cells)
    h = grid.resolution / 2
    squares = shapely.box(
        centres[:, 0] - h, centres[:, 1] - h, centres[:, 0] + h, centres[:, 1] + h
    )
    truth = ~shapely.within(squares, scene.map.region)
    for o in obstacles[:2]:
        truth |= shapely.intersects(squares, o.geometry)
    c = obstacles[2]
    truth |= shapely.distance(squares, shapely.Point(c.x, c.y)) <= c.r
    got = grid.occupied_cells(cells)
    assert truth.any() and (~truth).any()
    np.testing.assert_array_equal(got, truth)


# ----- hybrid-astar: the planning space, not the mine ------------------------------------
def test_hybrid_bound_covers_the_planning_region_not_the_mine(scenes):
    """A side drift off the main drift past the junction: 200 m or 2 km long, the
    2-D bound has the same cells, and each of them meets the planning region."""
    sc = scenes["tee"]
    cells = []
    for length in (200.0, 2000.0):
        side = Drift("side", ((0.0, 70.0), (-length, 70.0)), 6.0)
        net = dataclasses.replace(sc.scene.tunnel, drifts=(*sc.scene.tunnel.drifts, side))
        scene = dataclasses.replace(sc.scene, tunnel=net)
        problem = dataclasses.replace(build_problem(sc, sc.queries[0], 600.0, 0), scene=scene)
        result = make("hybrid-astar", max_expansions=1).plan(problem)
        cells.append(result.stats["holonomic_cells"])
    assert cells[0] == cells[1]
    problem = build_problem(sc, sc.queries[0], 5.0, 0)
    p = make("hybrid-astar").params
    bound = problem.space.distance_field(p.cell_size_wb * 3.5, p.holonomic_hop)
    ij = np.array(list(bound.values))
    centres = np.column_stack(
        [bound.x0 + (ij[:, 0] + 0.5) * bound.cell, bound.y0 + (ij[:, 1] + 0.5) * bound.cell]
    )
    d = shapely.distance(shapely.points(centres), problem.space.region)
    assert (d <= bound.cell / math.sqrt(2) + 1e-9).all()
    assert bound.free_cells < 0.8 * bound.cells  # the walls' inradius band is blocked


def test_hybrid_bound_is_a_lower_bound_in_a_bend(scenes):
    """Below the length of the lattice planner's valid path from each of its poses."""
    sc = scenes["bend"]
    problem = build_problem(sc, sc.queries[0], 600.0, 0)
    path = make("pf-astar", **WORK).plan(problem).path
    rest = np.concatenate([np.cumsum(np.hypot(*np.diff(path[::-1, :2], axis=0).T))[::-1], [0]])
    p = make("hybrid-astar").params
    bound = problem.space.distance_field(p.cell_size_wb * 3.5, p.holonomic_hop)
    values = bound.at(path[:, :2])
    assert np.isfinite(values).all()
    assert (values <= rest + 1e-9).all()
    assert values[0] > 0.9 * rest[0]  # and not a trivial one


def test_hybrid_keeps_the_heading_rule_about_the_local_axis(scenes):
    """Through the bend the heading turns with the drift, to 60 degrees and past
    +-theta_max about +y, and stays within theta_max of the local axis."""
    sc = scenes["bend"]
    problem = build_problem(sc, sc.queries[0], 600.0, 0)
    result = make("hybrid-astar", max_expansions=3000).plan(problem)
    assert result.status is Status.SOLVED, result.message
    path = result.path
    offset = sc.scene.heading_offset(path)
    assert (offset <= problem.theta_max + 1e-9).all()
    assert np.abs(path[:, 2]).max() > math.radians(50)
    report = validate_path(sc.scene, path, sc.metrics, problem.start_pose, problem.goal_pose)
    assert report.valid, report.problems
