"""hybrid-astar: primitives, heuristic, solving through the planning space, the witnessed
junction problems, headings across +-180 degrees, reversing, failure, determinism.

Every result asserted here stops on an expansion budget (max_expansions) or is
deterministic, with a time budget far beyond it: nothing depends on the speed of
the machine that runs the tests.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from helpers import SCENARIOS

from tunnelbench.bench.execute import build_problem, run_once
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.geometry import Circle, count_cusps, driving_directions, validate_path
from tunnelbench.geometry.motion import segments
from tunnelbench.planners import hybrid_astar
from tunnelbench.planners.base import (
    PlannerError,
    Problem,
    Status,
    make,
    planner_class,
)
from tunnelbench.planners.hybrid_astar import (
    DistanceField,
    Dubins,
    HybridAStar,
    Primitives,
    ReedsShepp,
    inradius,
    place,
)

NAME = "hybrid-astar"
WITNESSES = Path(__file__).parent / "data" / "witnesses-v1"
# Far beyond any run here: the expansion budgets decide, not the clock.
NO_CLOCK_S = 600.0


def forward(theta: np.ndarray) -> np.ndarray:
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def remaining_length(path: np.ndarray) -> np.ndarray:
    """Length of the path from each pose to its end."""
    seg = np.hypot(*np.diff(path[:, :2], axis=0).T)
    return np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])


def remaining_pivot(path: np.ndarray, machine_length: float) -> np.ndarray:
    """Radians turned in place from each pose to the path's end."""
    seg = segments(path, machine_length)
    turn = np.where(seg.pivot, np.abs(seg.dtheta), 0.0)
    return np.concatenate([np.cumsum(turn[::-1])[::-1], [0.0]])


@pytest.fixture(scope="module")
def lab_s2(lab):
    """One solved lab query, planned once for the tests that inspect its path."""
    query = lab.query("S2->G")
    problem = build_problem(lab, query, NO_CLOCK_S, seed=0)
    result = make(NAME, max_expansions=2000).plan(problem)
    return problem, result


# ----- registry and parameters -------------------------------------------------
def test_registered_and_every_parameter_documented():
    cls = planner_class(NAME)
    assert cls is HybridAStar
    assert cls.deterministic
    assert cls.default_budget_s > 0
    assert cls.summary()
    doc = (cls.__doc__ or "").split("Parameters", 1)[1]
    names = [f.name for f in dataclasses.fields(cls.Params)]
    starts = {n: doc.find(f"{n}:") for n in names}
    assert all(i >= 0 for i in starts.values()), "undocumented parameters"
    order = [*sorted(starts.values()), len(doc)]
    for f in dataclasses.fields(cls.Params):
        i = starts[f.name]
        block = doc[i : order[order.index(i) + 1]].lower()
        shown = {str(f.default).lower(), f"{f.default:g}" if not isinstance(f.default, str) else ""}
        assert "default" in block and any(v and v in block for v in shown), f.name


@pytest.mark.parametrize(
    "bad",
    [
        {"collision": "fcl"},
        {"collision": "grid"},  # the space's models only: predictor or exact
        {"step_wb": 0.0},
        {"heading_bin_deg": -1.0},
        {"pivot_step_deg": 120.0},
        {"reverse_penalty": 0.5},
        {"shot_every": 0},
        {"heuristic_weight": 0.9},
        {"holonomic_hop": 1},
        {"max_expansions": -1},
        {"no_such_parameter": 1},
    ],
)
def test_bad_parameters_are_rejected(bad):
    with pytest.raises(PlannerError):
        make(NAME, **bad)


def test_plans_through_the_space_only():
    """No corridor and route pair, no reading of the tunnel's width or range: the
    planner sees the mine through problem.space."""
    source = inspect.getsource(hybrid_astar)
    for smell in ("tunnel.width", "y_range", "scene.tunnel", 'kind == "corridor"', "route("):
        assert smell not in source, smell


# ----- motion primitives ----------------------------------------------------------
def roadheader_space(roadheader, query="M->O2"):
    problem = build_problem(roadheader, roadheader.query(query), NO_CLOCK_S, seed=0)
    return problem, problem.space


def test_primitives_follow_the_motion_model(roadheader):
    problem, space = roadheader_space(roadheader)
    motion = problem.motion
    radius = motion.min_turn_radius
    length = roadheader.scene.footprint.length
    prims = Primitives.build(
        space, motion, 0.7, levels=2, pivot_step=math.radians(15.0), long_step=2.8
    )
    # per direction: straight, long straight, arcs at R and 2 R each way; two pivots
    assert len(prims) == 2 * 6 + 2
    assert prims.kinds.count("pivot") == 2
    assert set(prims.direction.tolist()) == {-1.0, 0.0, 1.0}
    for kind, way, turn, poses in zip(
        prims.kinds, prims.direction, prims.turn, prims.poses, strict=True
    ):
        assert np.array_equal(poses[0], np.zeros(3))
        seg = segments(poses, length)
        assert seg.slip_deg.max() <= 0.9 * motion.max_slip_deg + 1e-9
        if kind == "pivot":
            assert seg.still.all() and abs(turn) == pytest.approx(math.radians(15.0))
            continue
        assert not seg.still.any()
        assert (seg.reverse == (way < 0)).all()
        # curvature never beyond 1 / R (a chord is shorter than its arc)
        assert (np.abs(seg.dtheta) <= seg.translation / radius * (1 + 1e-3)).all()
        if kind == "arc":
            assert abs(turn) in (pytest.approx(0.7 / radius), pytest.approx(0.35 / radius))
    # Placed at a pose, a primitive is the same motion started there.
    pose = np.array([0.3, 7.0, math.radians(12.0)])
    i = next(k for k, kind in enumerate(prims.kinds) if kind == "arc" and prims.direction[k] < 0)
    r = 0.7 / abs(prims.turn[i])
    direct = space.arc(pose, r, prims.turn[i], -1, 2 * 0.9 * math.radians(motion.max_slip_deg))
    assert place(pose, prims.poses[i]) == pytest.approx(direct)


def test_primitives_without_reversing_or_pivots(roadheader):
    problem, space = roadheader_space(roadheader)
    motion = dataclasses.replace(problem.motion, reverse=False, pivot=False)
    prims = Primitives.build(space, motion, 0.7, levels=1, pivot_step=math.radians(15.0))
    assert (prims.direction == 1.0).all() and len(prims) == 3
    assert "pivot" not in prims.kinds


# ----- heuristic ---------------------------------------------------------------------
def test_reeds_shepp_frame_and_lengths():
    goal = np.array([0.0, 3.0, 0.0])
    rs = ReedsShepp(1.0, goal, extent=50.0)
    # Straight ahead (+y at theta = 0) and straight back cost their distance.
    assert rs.distance(np.array([0.0, 1.0, 0.0])) == pytest.approx(2.0)
    assert rs.distance(np.array([0.0, 5.0, 0.0])) == pytest.approx(2.0)
    # A sideways offset costs more than the straight line.
    off = np.array([0.5, 1.0, 0.0])
    assert rs.distance(off) > math.hypot(0.5, 2.0)
    curve = rs.curve(off, 400)
    assert np.array_equal(curve[0], off)
    assert np.array_equal(curve[-1], goal)
    # The curve is a motion along the machine's axis in OUR frame: each chord
    # points along +-(-sin theta, cos theta) up to the chord's half-angle.
    d = np.diff(curve, axis=0)
    ds = np.hypot(d[:, 0], d[:, 1])
    mid = curve[:-1, 2] + d[:, 2] / 2
    along = np.abs((d[:, :2] * forward(mid)).sum(axis=1))
    assert np.allclose(along, ds, rtol=1e-4, atol=1e-12)
    assert ds.sum() == pytest.approx(rs.distance(off), rel=1e-3)
    # Turning in place by phi costs R phi: the heuristic's bound on a pivot.
    for phi in (0.2, 1.0, 2.5):
        assert rs.distance(np.array([0.0, 3.0, phi])) == pytest.approx(phi, rel=1e-6)


def test_inradius_of_the_footprints(roadheader, lab):
    assert inradius(roadheader.scene) == pytest.approx(1.325)  # the rear edge
    assert inradius(lab.scene) == pytest.approx(0.1)  # the body's sides


def clear_segments(scene, pts, goal, rho):
    """Whether the straight segment from each point to the goal keeps the origin
    farther than the inradius from every wall and obstacle (a free relaxed path)."""
    t = np.linspace(0.0, 1.0, 200)
    seg = pts[:, None, :] + t[None, :, None] * (goal[None, None, :2] - pts[:, None, :])
    ok = (np.abs(seg[..., 0]) <= scene.tunnel.width / 2 - rho).all(axis=1)
    for c in scene.obstacles:
        ok &= (np.hypot(seg[..., 0] - c.x, seg[..., 1] - c.y) >= c.r + rho).all(axis=1)
    return ok


@pytest.mark.parametrize("which", ["lab", "roadheader"])
def test_holonomic_bound_is_a_lower_bound(which, request):
    sc = request.getfixturevalue(which)
    scene = sc.scene
    goal = sc.queries[0].goal_pose
    lo, hi = scene.tunnel.y_range
    wb = scene.footprint.W_b
    half = scene.tunnel.width / 2
    bound = DistanceField.build(scene, shapely.box(-half, lo, half, hi), goal, 0.1 * wb, hop=6)
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-half, half, 4000), rng.uniform(lo, hi, 4000)])
    values = np.array([bound(x, y) for x, y in pts])
    euclid = np.hypot(pts[:, 0] - goal[0], pts[:, 1] - goal[1])
    # Where the straight line is a free path of the origin, the bound is below it.
    straight = clear_segments(scene, pts, goal, inradius(scene))
    assert straight.sum() > 500
    assert np.isfinite(values[straight]).all()
    assert (values[straight] <= euclid[straight] + 1e-12).all()
    # Without obstacles the walls are all there is: never above the straight line.
    if not scene.obstacles:
        finite = np.isfinite(values)
        assert (values[finite] <= euclid[finite] + 1e-12).all()
    # Both scenes' free space is connected, so the bound is infinite only where
    # no pose can be free: the origin lies within the inradius of a wall or an
    # obstacle, and the footprint overlaps it at every heading.
    blocked = pts[~np.isfinite(values)]
    assert len(blocked)
    poses = np.column_stack([blocked, np.zeros(len(blocked))])
    for theta in np.radians([-20.0, -10.0, 0.0, 10.0, 20.0]):
        poses[:, 2] = theta
        assert scene.collides(poses).all()


def test_heuristic_is_admissible_along_a_found_path(lab, lab_s2):
    """Both terms are at most what the rest of a solved, valid path costs: the 2-D
    bound at most its length, the Reeds-Shepp length at most its length plus R per
    radian pivoted (the default pivot_weight)."""
    problem, result = lab_s2
    assert result.status is Status.SOLVED, result.message
    path = result.path
    p = make(NAME).params
    wb = lab.scene.footprint.W_b
    radius = problem.motion.min_turn_radius
    rest = remaining_length(path)
    rest_pivot = remaining_pivot(path, lab.scene.footprint.length)
    rs = ReedsShepp(radius, problem.goal_pose, extent=10.0)
    bound = problem.space.distance_field(p.cell_size_wb * wb, p.holonomic_hop)
    idx = np.arange(0, len(path), 3)
    h_rs = np.array([rs.distance(path[i]) for i in idx])
    h_2d = bound.at(path[idx, :2])
    # The returned poses are chords of arcs: relative slack for the chord error.
    assert (h_rs <= (rest[idx] + radius * rest_pivot[idx]) * (1 + 1e-3) + 1e-9).all()
    assert (h_2d <= rest[idx] + 1e-9).all()
    # The planner's cost of its own path is at least its length and at least the
    # heuristic at the start.
    assert result.stats["path_cost"] >= rest[0] * (1 - 1e-4)
    assert max(h_rs[0], h_2d[0]) <= result.stats["path_cost"] * (1 + 1e-3)


# ----- solving -------------------------------------------------------------------------
def test_solves_a_lab_query_and_passes_exact_validation(lab):
    rec = run_once(lab, lab.query("S1->G"), NAME, {"max_expansions": 2000}, NO_CLOCK_S, seed=0)
    assert rec["status"] == "solved", rec["message"]
    assert rec["valid"], rec["message"]
    path = np.asarray(rec["path"])
    q = lab.query("S1->G")
    assert np.array_equal(path[0], q.start_pose)
    assert np.array_equal(path[-1], q.goal_pose)
    m = rec["metrics"]
    assert m["collision_free"] and m["min_clearance_m"] > 0
    assert m["max_heading_deg"] <= 20.0 + 1e-9
    for key in ("expansions", "collision_checks", "search_time_s", "smoothing_time_s"):
        assert key in rec["stats"]
    for key in ("rejected_region", "rejected_heading", "rejected_screen", "rejected_certify"):
        assert rec["stats"][key] >= 0
    assert rec["stats"]["collision_checks"] > 0


def test_returned_path_is_certified_and_drivable(lab, lab_s2):
    problem, result = lab_s2
    space = problem.space
    cert = space.certify(result.path)
    assert cert.collision_free and cert.certified
    margin = make(NAME).params.clearance_margin_wb * lab.scene.footprint.W_b
    assert cert.min_clearance_m > margin
    seg = segments(result.path, lab.scene.footprint.length)
    assert seg.slip_deg.max() <= problem.motion.max_slip_deg
    assert space.rule_ok(result.path, step=problem.validate_step)


@pytest.mark.parametrize("query", ["D1->O1", "O1->M", "M->O1"])
@pytest.mark.parametrize("collision", ["exact", "predictor"])
def test_roadheader_queries_are_valid(roadheader, query, collision):
    params = {"collision": collision, "max_expansions": 2000}
    rec = run_once(roadheader, roadheader.query(query), NAME, params, NO_CLOCK_S, seed=0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]


@pytest.mark.parametrize("params", [{}, {"reverse_penalty": 10.0, "cusp_penalty_wb": 5.0}])
def test_reverses_on_o1_to_m(roadheader, params):
    """O1->M goes back in y while the machine faces +y: it must drive in reverse."""
    q = roadheader.query("O1->M")
    rec = run_once(roadheader, q, NAME, {**params, "max_expansions": 2000}, NO_CLOCK_S, seed=0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    path = np.asarray(rec["path"])
    d = np.diff(path, axis=0)
    along = (d[:, :2] * forward(path[:-1, 2] + d[:, 2] / 2)).sum(axis=1)
    assert (along <= 1e-12).all()  # never forward
    assert along.sum() < -0.99 * math.hypot(*(q.goal_pose - q.start_pose)[:2])
    assert count_cusps(path, roadheader.scene.footprint.length) == 0
    assert rec["stats"]["direction_switches"] == 0
    assert rec["metrics"]["max_heading_deg"] <= 20.0 + 1e-9


# ----- the witnessed junction problems -----------------------------------------------
# Five problems that every planner failed before (tests/data/witnesses-v1). With the
# defaults they took 105, 1120, 1230 and 20 expansions; the budgets leave room.
WITNESSED = [
    ("gen-network-s1-0046", "turn-2", 1000),
    ("gen-network-s1-0020", "turn-2", 2500),
    ("gen-network-s1-0026", "turn-1", 2500),
    ("mine-junction-chamfer-2", "back-out", 500),
]


@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "query", "budget"), WITNESSED)
def test_solves_the_witnessed_problems(scenario, query, budget):
    sc = load_scenario(WITNESSES / f"{scenario}.toml")
    q = sc.query(query)
    problem = build_problem(sc, q, NO_CLOCK_S, seed=0)
    result = make(NAME, max_expansions=budget).plan(problem)
    assert result.status is Status.SOLVED, result.message
    report = validate_path(sc.scene, result.path, sc.metrics, q.start_pose, q.goal_pose)
    assert report.valid, report.problems


def test_the_hairpin_witness_is_not_solved_and_says_why():
    """gen-network-s1-0042 turn-1: a 134 degree corner that the witness turns with 9
    cusps and 16.6 m of reversing. Within 300 expansions the search stops at its
    budget and says so, with its rejections by reason."""
    sc = load_scenario(WITNESSES / "gen-network-s1-0042.toml")
    problem = build_problem(sc, sc.query("turn-1"), NO_CLOCK_S, seed=0)
    result = make(NAME, max_expansions=300).plan(problem)
    assert result.status is Status.FAILED and result.path is None
    assert result.message.startswith("expansion budget spent after 300 expansions")
    assert "heading rule" in result.message and "certificate" in result.message
    assert result.stats["expansions"] == 300


# ----- headings across +-180 degrees ----------------------------------------------------
DRIFT = """schema_version = 2
[metadata]
name = "south"
[[tunnel.drifts]]
name = "drift"
centreline = [[0.0, 0.0], [0.0, 60.0]]
width = 6.0
"""


@pytest.fixture(scope="module")
def drift(tmp_path_factory):
    """A straight drift along y; the machine faces -y (heading about 180 degrees)."""
    head = (SCENARIOS / "paper-obstacle-free.toml").read_text()
    robot = head[head.index("[robot]") : head.index("[[queries]]")]
    queries = "".join(
        f'[[queries]]\nname = "{name}"\nstart = {list(s)}\ngoal = {list(g)}\n'
        for name, s, g in [
            ("forwards", (0.3, 40.0, 178.0), (-0.3, 20.0, -178.0)),
            ("backwards", (0.3, 20.0, -178.0), (-0.3, 40.0, 179.5)),
            ("side-step", (0.0, 30.0, 179.0), (0.6, 26.0, -179.0)),
        ]
    )
    path = tmp_path_factory.mktemp("south") / "south.toml"
    path.write_text(DRIFT + robot + queries)
    return load_scenario(path)


@pytest.mark.parametrize("query, way", [("forwards", 1), ("backwards", -1), ("side-step", 0)])
def test_headings_either_side_of_180_degrees(drift, query, way):
    q = drift.query(query)
    rec = run_once(drift, q, NAME, {"max_expansions": 2000}, NO_CLOCK_S, seed=0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    path = np.asarray(rec["path"])
    # The machine turns the short way round: never by more than a few degrees.
    turns = np.abs(np.diff(np.unwrap(path[:, 2])))
    assert turns.sum() < math.radians(30.0)
    assert (np.abs(np.abs(path[:, 2]) - math.pi) <= math.radians(20.0) + 1e-9).all()
    ways = driving_directions(path, drift.scene.footprint.length)
    if way:
        assert (ways[ways != 0] == way).all()


# ----- failure ----------------------------------------------------------------------
def blocked_lab_scene(lab):
    """The lab passage cut by a row of touching circles at y = 1.2."""
    row = tuple(
        Circle(f"X{i}", float(x), 1.2, 0.06) for i, x in enumerate(np.arange(-0.3, 0.31, 0.1))
    )
    return dataclasses.replace(lab.scene, obstacles=row)


def lab_problem(lab, scene):
    base = build_problem(lab, lab.query("S2->G"), NO_CLOCK_S, seed=0)
    return dataclasses.replace(base, scene=scene)


def test_blocked_tunnel_fails_without_a_path(lab):
    result = make(NAME).plan(lab_problem(lab, blocked_lab_scene(lab)))
    assert result.status is Status.FAILED
    assert result.path is None
    assert result.message.startswith("no free way joins start and goal")


def test_blocked_tunnel_without_the_2d_bound_stops_on_its_expansion_budget(lab):
    problem = lab_problem(lab, blocked_lab_scene(lab))
    result = make(NAME, holonomic=False, max_expansions=150).plan(problem)
    assert result.status is Status.FAILED and result.path is None
    assert result.stats["expansions"] <= 150
    assert result.message.startswith(
        ("expansion budget spent after 150 expansions", "search exhausted after")
    )


@pytest.mark.parametrize(
    "start",
    [
        (-0.03, 0.3, 0.0),  # the body's left side cuts obstacle A
        (-0.15, 0.3, 0.0),  # the body swallows obstacle A whole: the predictor,
        # which reads the field on the outline only, calls this pose free
    ],
)
def test_blocked_start_is_an_invalid_query(lab, start):
    problem = build_problem(lab, lab.query("S2->G"), 5.0, seed=0)
    problem = dataclasses.replace(problem, start=start)
    assert lab.scene.collides(np.array(start)).all()
    result = make(NAME).plan(problem)
    assert result.status is Status.INVALID_QUERY, result.message
    assert result.path is None


# ----- determinism and purity -------------------------------------------------------
def test_deterministic_and_does_not_mutate_the_problem(lab, lab_s2):
    problem, first = lab_s2
    before = (problem.start, problem.goal, problem.theta_max, problem.scene.obstacles)
    again = make(NAME, max_expansions=2000).plan(dataclasses.replace(problem, seed=12345))
    assert again.status is Status.SOLVED
    assert np.array_equal(first.path, again.path)
    assert again.stats["expansions"] == first.stats["expansions"]
    assert (problem.start, problem.goal, problem.theta_max, problem.scene.obstacles) == before
    assert isinstance(problem, Problem)


# ----- the motion model decides the steering ------------------------------------------
def with_motion(scene, **changes):
    return dataclasses.replace(scene, motion=dataclasses.replace(scene.motion, **changes))


def test_turning_radius_is_the_motion_models(roadheader):
    """With R = 3 W_b and no pivots the validator holds the path to curvature 1 / R:
    a planner that kept steering at W_b would break it on M->O2."""
    with pytest.raises(PlannerError, match="turn_radius_wb"):
        make(NAME, turn_radius_wb=1.0)
    radius = 3 * roadheader.scene.footprint.W_b
    scene = with_motion(roadheader.scene, pivot=False, min_turn_radius=radius)
    problem = build_problem(roadheader, roadheader.query("M->O2"), NO_CLOCK_S, seed=0)
    problem = dataclasses.replace(problem, scene=scene)
    result = make(NAME, max_expansions=3000).plan(problem)
    assert result.status is Status.SOLVED, result.message
    report = validate_path(
        scene, result.path, roadheader.metrics, problem.start_pose, problem.goal_pose
    )
    assert report.valid, report.problems
    assert not segments(result.path, roadheader.scene.footprint.length).pivot.any()


def test_curves_without_reversing():
    goal = np.array([0.0, 3.0, 0.0])
    rs, dubins = ReedsShepp(1.0, goal, 50.0), Dubins(1.0, goal, 50.0)
    rng = np.random.default_rng(5)
    poses = np.column_stack(
        [rng.uniform(-1, 1, 50), rng.uniform(0, 6, 50), rng.uniform(-0.35, 0.35, 50)]
    )
    # Forward-only curves are a subset: never shorter, and longer behind the goal.
    d_rs = np.array([rs.distance(p) for p in poses])
    d_dub = np.array([dubins.distance(p) for p in poses])
    assert (d_dub >= d_rs - 1e-9).all()
    assert (d_dub[poses[:, 1] > 3.5] > d_rs[poses[:, 1] > 3.5] + 1.0).all()
    curve = dubins.curve(np.array([0.4, 0.5, 0.1]), 400)
    assert (driving_directions(curve, 1.0) >= 0).all()


def test_without_reversing_it_drives_forwards_only(roadheader, lab):
    """A 0.6 m side step over 2 m needs a cusp at R = 3.5 m (a pivot to face the
    goal, 17 degrees, puts the body into the wall): with neither reversing nor
    pivots the search is exhausted, and so it is with pivots. Over 5 m the
    machine pivots by 7 degrees, or steers, and drives forwards only."""
    base = build_problem(roadheader, roadheader.query("M->O2"), NO_CLOCK_S, seed=0)
    step = dataclasses.replace(base, start=(0.0, 6.0, 0.0), goal=(0.6, 8.0, 0.0))
    length = roadheader.scene.footprint.length
    with_reverse = make(NAME, pivot_step_deg=0.0, max_expansions=3000).plan(step)
    assert with_reverse.status is Status.SOLVED, with_reverse.message
    assert count_cusps(with_reverse.path, length) >= 1
    rigid = with_motion(roadheader.scene, reverse=False, pivot=False)
    result = make(NAME, max_expansions=3000).plan(dataclasses.replace(step, scene=rigid))
    assert result.status is Status.FAILED and result.path is None
    assert result.message.startswith("search exhausted after")
    pivoting = with_motion(roadheader.scene, reverse=False)
    result = make(NAME, max_expansions=3000).plan(dataclasses.replace(step, scene=pivoting))
    assert result.status is Status.FAILED and result.path is None
    longer = dataclasses.replace(step, goal=(0.6, 11.0, 0.0), scene=pivoting)
    result = make(NAME, max_expansions=3000).plan(longer)
    assert result.status is Status.SOLVED, result.message
    assert (driving_directions(result.path, length) >= 0).all()
    report = validate_path(
        pivoting, result.path, roadheader.metrics, longer.start_pose, longer.goal_pose
    )
    assert report.valid, report.problems
    # A lab query it can drive forwards is still solved, and validated as drivable.
    scene = with_motion(lab.scene, reverse=False)
    problem = dataclasses.replace(lab_problem(lab, scene))
    result = make(NAME, max_expansions=3000).plan(problem)
    assert result.status is Status.SOLVED, result.message
    assert (driving_directions(result.path, lab.scene.footprint.length) >= 0).all()
    report = validate_path(scene, result.path, lab.metrics, problem.start_pose, problem.goal_pose)
    assert report.valid, report.problems


def test_goal_behind_without_reversing_fails_at_once(roadheader):
    scene = with_motion(roadheader.scene, reverse=False)
    problem = build_problem(roadheader, roadheader.query("O1->M"), 10.0, seed=0)
    result = make(NAME).plan(dataclasses.replace(problem, scene=scene))
    assert result.status is Status.FAILED and result.path is None
    assert "forbids reversing" in result.message
    assert result.stats["expansions"] == 0
