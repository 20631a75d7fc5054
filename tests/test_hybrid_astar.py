"""hybrid-astar: primitives, heuristic admissibility, solving, reversing, failure, determinism."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
import shapely

from tunnelbench.bench.execute import build_problem, run_once
from tunnelbench.geometry import Circle, count_cusps, densify, driving_directions, validate_path
from tunnelbench.planners.base import (
    CollisionChecker,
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
)

NAME = "hybrid-astar"


def forward(theta: np.ndarray) -> np.ndarray:
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def remaining_length(path: np.ndarray) -> np.ndarray:
    """Length of the path from each pose to its end."""
    seg = np.hypot(*np.diff(path[:, :2], axis=0).T)
    return np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])


@pytest.fixture(scope="module")
def lab_s2(lab):
    """One solved lab query, planned once for the tests that inspect its path."""
    query = lab.query("S2->G")
    problem = build_problem(lab, query, 10.0, seed=0)
    result = make(NAME).plan(problem)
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
        {"step_wb": 0.0},
        {"heading_bin_deg": -1.0},
        {"reverse_penalty": 0.5},
        {"shot_every": 0},
        {"heuristic_weight": 0.9},
        {"holonomic_hop": 1},
        {"path_spacing_wb": 1.0},
        {"no_such_parameter": 1},
    ],
)
def test_bad_parameters_are_rejected(bad):
    with pytest.raises(PlannerError):
        make(NAME, **bad)


# ----- motion primitives ----------------------------------------------------------
@pytest.mark.parametrize("theta0_deg", [-20.0, -19.0, -5.0, 0.0, 3.3, 17.5, 20.0])
def test_primitives_keep_the_heading_limit_and_the_curvature_bound(theta0_deg):
    theta_max = math.radians(20.0)
    radius, step, spacing = 0.2, 0.04, 0.002
    prims = Primitives.build(radius, levels=2, length=step, spacing=spacing)
    start = np.array([0.01, 1.0, math.radians(theta0_deg)])
    poses, arc_len, direction, kappa = prims.expand(start, theta_max)
    assert len(poses) >= 2  # at least straight ahead and straight back
    assert (np.abs(poses[..., 2]) <= theta_max).all()
    assert ((arc_len >= 0) & (arc_len <= step + 1e-12)).all()
    full = np.concatenate([np.broadcast_to(start, (len(poses), 1, 3)), poses], axis=1)
    d = np.diff(full, axis=1)
    ds = np.hypot(d[..., 0], d[..., 1])
    # Evenly spaced samples, no farther apart than the path spacing.
    assert (ds <= spacing + 1e-9).all()
    assert np.allclose(ds.sum(axis=1), step, rtol=1e-4)
    # Curvature never exceeds 1 / R, and the machine moves along its axis:
    # forward primitives ahead, reverse ones behind (the mean heading of a chord).
    # (A chord is shorter than its arc by a factor sinc(dtheta / 2) ~ 1 - 2e-5.)
    assert (np.abs(d[..., 2]) <= ds / radius * (1 + 1e-4) + 1e-12).all()
    mid = full[:, :-1, 2] + d[..., 2] / 2
    along = (d[..., :2] * forward(mid)).sum(axis=-1)
    assert (direction[:, None] * along >= ds * np.cos(np.abs(d[..., 2]) / 2) - 1e-12).all()
    # No two primitives coincide (a saturated arc is not a second straight line).
    ends = poses[:, -1]
    gaps = np.hypot(*(ends[:, None, :2] - ends[None, :, :2]).transpose(2, 0, 1))
    gaps += np.abs(ends[:, None, 2] - ends[None, :, 2])
    assert (gaps + np.eye(len(ends)) > 1e-9).all()
    assert set(np.unique(direction)) == {-1.0, 1.0}
    assert (np.abs(kappa) <= 1 / radius + 1e-12).all()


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
    half = scene.tunnel.width / 2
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
    """Both terms are at most the remaining length of a solved, valid path."""
    problem, result = lab_s2
    assert result.status is Status.SOLVED
    path = result.path
    p = make(NAME).params
    wb = lab.scene.footprint.W_b
    lo, hi = lab.scene.tunnel.y_range
    rest = remaining_length(path)
    rs = ReedsShepp(problem.motion.min_turn_radius, problem.goal_pose, extent=10.0)
    half = lab.scene.tunnel.width / 2
    bound = DistanceField.build(
        lab.scene,
        shapely.box(-half, lo, half, hi),
        problem.goal_pose,
        p.cell_size_wb * wb,
        p.holonomic_hop,
    )
    idx = np.arange(0, len(path), 7)
    h_rs = np.array([rs.distance(path[i]) for i in idx])
    h_holo = np.array([bound(*path[i, :2]) for i in idx])
    # The returned poses are chords of arcs: relative slack for the chord error.
    assert (h_rs <= rest[idx] * (1 + 1e-4) + 1e-9).all()
    assert (h_holo <= rest[idx] + 1e-9).all()
    # The planner's cost of its own path is at least its length and at least
    # the heuristic at the start: the heuristic did not overestimate.
    assert result.stats["path_cost"] >= rest[0] * (1 - 1e-4)
    assert max(h_rs[0], h_holo[0]) <= result.stats["path_cost"]


# ----- solving -------------------------------------------------------------------------
def test_solves_a_lab_query_and_passes_exact_validation(lab):
    rec = run_once(lab, lab.query("S1->G"), NAME, {}, 10.0, seed=0)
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
    assert rec["stats"]["collision_checks"] > 0


def test_path_is_free_under_its_own_model_at_validate_step(lab, lab_s2):
    problem, result = lab_s2
    checker = CollisionChecker(lab.scene, "predictor")
    dense = densify(result.path, lab.scene.footprint.reach, problem.validate_step)
    assert not checker.blocked(dense).any()
    # Consecutive poses are close: linear interpolation is the arc's motion.
    step = np.hypot(*np.diff(result.path[:, :2], axis=0).T)
    assert step.max() <= 0.01 * lab.scene.footprint.W_b * 1.001


@pytest.mark.parametrize("query", ["D1->O1", "O1->D2"])
def test_roadheader_queries_are_valid(roadheader, query):
    rec = run_once(roadheader, roadheader.query(query), NAME, {}, 10.0, seed=0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]


@pytest.mark.parametrize("params", [{}, {"reverse_penalty": 10.0, "switch_penalty_wb": 5.0}])
def test_reverses_on_o1_to_m(roadheader, params):
    """O1->M goes back in y while the machine faces +y: it must drive in reverse."""
    q = roadheader.query("O1->M")
    rec = run_once(roadheader, q, NAME, params, 10.0, seed=0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    path = np.asarray(rec["path"])
    d = np.diff(path, axis=0)
    along = (d[:, :2] * forward(path[:-1, 2] + d[:, 2] / 2)).sum(axis=1)
    assert (along <= 1e-12).all()  # never forward
    assert along.sum() < -0.99 * math.hypot(*(q.goal_pose - q.start_pose)[:2])
    assert count_cusps(path, roadheader.scene.footprint.length) == 0
    assert rec["stats"]["direction_switches"] == 0
    assert rec["metrics"]["max_heading_deg"] <= 20.0 + 1e-9


def test_grid_model_runs(roadheader):
    rec = run_once(roadheader, roadheader.query("M->O2"), NAME, {"collision": "grid"}, 10.0, 0)
    assert rec["status"] == "solved", rec["message"]


# ----- failure ----------------------------------------------------------------------
def blocked_lab_scene(lab):
    """The lab passage cut by a row of touching circles at y = 1.2."""
    row = tuple(
        Circle(f"X{i}", float(x), 1.2, 0.06) for i, x in enumerate(np.arange(-0.3, 0.31, 0.1))
    )
    return dataclasses.replace(lab.scene, obstacles=row)


def lab_problem(lab, scene, budget):
    base = build_problem(lab, lab.query("S2->G"), budget, seed=0)
    return dataclasses.replace(base, scene=scene)


def test_blocked_tunnel_fails_without_a_path(lab):
    scene = blocked_lab_scene(lab)
    result = make(NAME).plan(lab_problem(lab, scene, 5.0))
    assert result.status is Status.FAILED
    assert result.path is None


def test_blocked_tunnel_without_the_holonomic_proof_stops_in_budget(lab):
    scene = blocked_lab_scene(lab)
    budget = 1.5
    t0 = time.perf_counter()
    result = make(NAME, holonomic=False).plan(lab_problem(lab, scene, budget))
    elapsed = time.perf_counter() - t0
    assert result.status in (Status.FAILED, Status.TIMEOUT)
    assert result.path is None
    assert elapsed < budget + 1.0
    assert result.stats["expansions"] > 0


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
    again = make(NAME).plan(dataclasses.replace(problem, seed=12345))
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
    problem = build_problem(roadheader, roadheader.query("M->O2"), 10.0, seed=0)
    problem = dataclasses.replace(problem, scene=scene)
    result = make(NAME).plan(problem)
    assert result.status is Status.SOLVED, result.message
    report = validate_path(
        scene, result.path, roadheader.metrics, problem.start_pose, problem.goal_pose
    )
    assert report.valid, report.problems


def test_primitives_and_curves_without_reversing():
    prims = Primitives.build(0.2, levels=2, length=0.04, spacing=0.002, reverse=False)
    assert (prims.direction == 1.0).all() and len(prims.direction) == 5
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
    """A 0.6 m side step over 2 m needs a cusp at R = 3.5 m: with reversing the
    planner takes one, without it it searches forwards only and fails."""
    base = build_problem(roadheader, roadheader.query("M->O2"), 10.0, seed=0)
    step = dataclasses.replace(base, start=(0.0, 6.0, 0.0), goal=(0.6, 8.0, 0.0))
    length = roadheader.scene.footprint.length
    with_reverse = make(NAME).plan(step)
    assert with_reverse.status is Status.SOLVED
    assert count_cusps(with_reverse.path, length) >= 1
    forward_only = with_motion(roadheader.scene, reverse=False)
    result = make(NAME).plan(dataclasses.replace(step, scene=forward_only))
    assert result.status is Status.FAILED and result.path is None
    assert "open list empty" in result.message
    # A query it can drive forwards is still solved, and validated as drivable.
    scene = with_motion(lab.scene, reverse=False)
    problem = dataclasses.replace(build_problem(lab, lab.query("S2->G"), 10.0, 0), scene=scene)
    result = make(NAME).plan(problem)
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
