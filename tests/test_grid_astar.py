"""Tests of the grid-astar planner: it drives (faces the way it moves), its fixed-heading
reference slides, its configuration space is the grid's, its cell paths are optimal on
the grid, and its statuses."""

from __future__ import annotations

import dataclasses
import heapq
import math

import numpy as np
import pytest

from tunnelbench.bench.execute import build_problem, run_once
from tunnelbench.bench.scenario import Scenario, bundled_scenarios, load_scenario
from tunnelbench.geometry import Circle, OccupancyGrid, motion_heading, path_length, wrap
from tunnelbench.geometry import validate_path as validate
from tunnelbench.planners.base import HOLONOMIC, MACHINE, PlannerError, Problem, Status, make
from tunnelbench.planners.grid_astar import (
    CSpace,
    configuration_space,
    grid_steps,
    sweep_offsets,
)


def _scenario(name: str) -> Scenario:
    for path in bundled_scenarios():
        if path.stem == name:
            return load_scenario(path)
    raise LookupError(name)


@pytest.fixture(scope="module")
def free() -> Scenario:
    return _scenario("paper-obstacle-free")


@pytest.fixture(scope="module")
def lab() -> Scenario:
    return _scenario("paper-obstacles")


def _problem(sc: Scenario, query: str, **changes: object) -> Problem:
    """A problem with a generous budget: results asserted here never depend on speed."""
    problem = build_problem(sc, sc.query(query), budget_s=60.0, seed=0)
    return dataclasses.replace(problem, **changes)


def _valid(sc: Scenario, problem: Problem, path: np.ndarray):
    return validate(sc.scene, path, sc.metrics, start=problem.start_pose, goal=problem.goal_pose)


# ----- the default drives; the fixed heading slides ----------------------------------------
@pytest.mark.parametrize(
    ("scenario", "query"),
    [
        ("paper-obstacle-free", "D1->O1"),
        ("paper-obstacle-free", "O1->M"),  # backwards, facing +y
        ("paper-obstacles", "S1->G"),
    ],
)
def test_default_is_drivable(scenario: str, query: str) -> None:
    """Facing the way it moves, pivoting at corners: the runner records it as solved."""
    sc = _scenario(scenario)
    rec = run_once(sc, sc.query(query), "grid-astar", {}, budget_s=60.0, seed=0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    assert rec["motion_class"] == MACHINE
    m = rec["metrics"]
    assert m["collision_free"] and m["certified"] and m["drivable"] and m["goal_reached"]
    assert m["length_m"] >= m["straight_m"] - 1e-9
    for key in ("expansions", "collision_checks", "search_time_s", "smoothing_time_s"):
        assert key in rec["stats"]
    assert rec["stats"]["smoothing_time_s"] == 0.0


def test_moves_face_the_way_they_move(lab: Scenario) -> None:
    """Every translation runs along the machine's heading (forwards or backwards) and
    every heading change is a pivot in place; between the joins the poses are cell
    centres at grid headings, and each pivot turns at most 45 degrees."""
    problem = _problem(lab, "S2->G")
    result = make("grid-astar", thin=False).plan(problem)
    assert result.status is Status.SOLVED, result.message
    path = result.path
    d = np.diff(path, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    turning = np.abs(wrap(d[:, 2])) > 1e-12
    assert not (moving & turning).any()
    slip = wrap(motion_heading(d[moving, :2]) - path[:-1][moving, 2])
    assert np.all(np.minimum(np.abs(slip), math.pi - np.abs(slip)) < 1e-9)
    assert np.abs(wrap(d[turning, 2])).max(initial=0) <= math.pi / 4 + 1e-12
    # The grid's states: cell centres at one of the 8 headings of the moves.
    res = result.stats["resolution_m"]
    grid = OccupancyGrid.build(lab.scene, res)
    headings = motion_heading(grid_steps(8).astype(float))
    on_grid = np.all(np.abs(grid.centre_of(grid.cell_of(path[:, :2])) - path[:, :2]) < 1e-9, 1)
    at_heading = np.abs(wrap(path[:, 2, None] - headings[None])).min(axis=1) < 1e-12
    assert (on_grid & at_heading).sum() >= result.stats["cell_path_cells"]
    assert _valid(lab, problem, path).valid


@pytest.mark.parametrize(
    ("scenario", "query"), [("paper-obstacle-free", "M->O2"), ("paper-obstacles", "S1->G")]
)
def test_fixed_heading_is_the_sliding_reference(scenario: str, query: str) -> None:
    """heading = "fixed" (the variant grid-astar-holonomic): one heading, the start's,
    collision-free and at the goal, but sliding on the grid's diagonal moves."""
    sc = _scenario(scenario)
    rec = run_once(sc, sc.query(query), "grid-astar", {"heading": "fixed"}, 60.0, seed=0)
    assert rec["status"] == "invalid" and not rec["valid"]
    assert rec["not_drivable"] and not rec["collides"] and not rec["goal_missed"]
    assert rec["motion_class"] == HOLONOMIC
    assert "slip" in rec["message"]
    assert rec["metrics"]["max_slip_deg"] >= 45.0 - 1e-6


def test_fixed_heading_keeps_the_start_heading(lab: Scenario) -> None:
    problem = _problem(lab, "S2->G", start=(0.02, 0.15, 0.05))
    result = make("grid-astar", heading="fixed").plan(problem)
    assert result.status is Status.SOLVED, result.message
    path = result.path
    np.testing.assert_array_equal(path[0], problem.start_pose)
    np.testing.assert_array_equal(path[-1], problem.goal_pose)
    assert np.all(path[:-1, 2] == 0.05)  # the goal's pivot is the only turn
    assert problem.start == (0.02, 0.15, 0.05)  # the problem is not mutated


def test_the_bundled_variant_is_declared_everywhere() -> None:
    for path in bundled_scenarios():
        sc = load_scenario(path)
        variants = {v.label: v for v in sc.spec.variants}
        assert "grid-astar-holonomic" in variants, path.name
        v = variants["grid-astar-holonomic"]
        assert v.planner == "grid-astar" and dict(v.params) == {"heading": "fixed"}
        assert make(v.planner, **v.params).motion_class() == HOLONOMIC


# ----- the configuration space ---------------------------------------------------------------
def test_cspace_matches_grid_collides_cells(lab: Scenario) -> None:
    """Tile by tile, a state at heading 0 in the lab's straight passage is free exactly
    where its centre lies in the region and the footprint's cells are unoccupied."""
    problem = _problem(lab, "S1->G")
    grid = OccupancyGrid.build(lab.scene, 0.015)
    cspace = CSpace(grid, problem.space, np.array([0.0, 0.3]), max_cells=10**9)
    nx, ny = grid.shape
    cells = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), -1).reshape(-1, 2)
    inside = problem.space.inside(grid.centre_of(cells))
    expected = inside & ~grid.collides_cells(cells)
    got = cspace.free_states(cells, 0)
    assert expected.any() and (~expected).any()
    np.testing.assert_array_equal(got, expected)
    # Each facing's footprint is OccupancyGrid's rasterization at that heading.
    tilted = OccupancyGrid.build(lab.scene, 0.015, 0.3).offsets
    np.testing.assert_array_equal(cspace.offsets(1), tilted)


def test_dilation_of_one_occupied_cell_is_the_mirrored_footprint(lab: Scenario) -> None:
    grid = lab.scene.occupancy(0.015)
    pi = int(np.abs(grid.offsets[:, 0]).max())
    pj = int(np.abs(grid.offsets[:, 1]).max())
    occupied = np.zeros((2 * pi + 9, 2 * pj + 9), dtype=bool)
    occupied[pi + 4, pj + 4] = True
    blocked = configuration_space(occupied, grid.offsets)
    # Cell (a, b) is blocked when a footprint offset lands on (4, 4).
    expected = {(4 - di, 4 - dj) for di, dj in grid.offsets.tolist()}
    got = {tuple(c) for c in np.argwhere(blocked).tolist()}
    assert got == {c for c in expected if 0 <= c[0] < 9 and 0 <= c[1] < 9}


def test_pivot_sweep_covers_the_footprint_on_the_way(free: Scenario) -> None:
    res = 0.175
    a, b = 0.0, math.pi / 4
    sweep = {tuple(c) for c in sweep_offsets(free.scene, res, a, b).tolist()}
    for theta in np.linspace(a, b, 13):
        cells = OccupancyGrid.build(free.scene, res, float(theta)).offsets
        assert {tuple(c) for c in cells.tolist()} <= sweep


def test_rule_at_is_the_space_heading_rule() -> None:
    """One axis lookup, many headings: the same verdict as the validator's rule, in a
    junction, along two drifts and past it."""
    sc = _scenario("mine-junction")
    space = build_problem(sc, sc.queries[0], 10.0, 0).space
    poses = space.sample(2000, np.random.default_rng(3))
    poses[:, 2] = np.random.default_rng(4).uniform(-math.pi, math.pi, len(poses))
    axis, two_way, junction = space.local_axis(poses[:, :2])
    got = space.rule_at(poses[:, 2], axis, two_way, junction)
    np.testing.assert_array_equal(got, space.heading_ok(poses))
    assert got.any() and (~got).any() and junction.any()


def test_grid_steps_are_ordered_by_heading() -> None:
    for k in (8, 16):
        steps = grid_steps(k)
        assert len(steps) == k
        heading = motion_heading(steps.astype(float)) % (2 * math.pi)
        assert np.all(np.diff(heading) > 0)
        np.testing.assert_array_equal(steps[0], [0, 1])  # heading 0 faces +y


# ----- optimality on the grid --------------------------------------------------------------
def _reference_length(problem: Problem, res: float, radius: float) -> float:
    """The shortest fixed-heading path: a straight slide from the start to a free cell
    within radius, 8-connected moves without corner cutting between states that are
    free (centre in the region, footprint cells unoccupied), a slide to the goal."""
    grid = OccupancyGrid.build(problem.scene, res)
    space = problem.space

    def is_free(c: tuple[int, int]) -> bool:
        centre = grid.centre_of(np.array(c))
        inside = bool(space.inside(centre[None])[0])
        return inside and not bool(grid.collides_cells(np.array([c]))[0])

    def near(pose: np.ndarray) -> dict[tuple[int, int], float]:
        base = grid.cell_of(pose[:2])[0]
        out = {}
        for a in range(-3, 4):
            for b in range(-3, 4):
                c = (int(base[0] + a), int(base[1] + b))
                d = float(np.hypot(*(grid.centre_of(np.array(c)) - pose[:2])))
                if d <= radius and is_free(c):
                    out[c] = d
        return out

    free_of: dict[tuple[int, int], bool] = {}

    def ok(c: tuple[int, int]) -> bool:
        if c not in free_of:
            free_of[c] = is_free(c)
        return free_of[c]

    targets = near(problem.goal_pose)
    dist = dict(near(problem.start_pose))
    heap = [(d, c) for c, d in dist.items()]
    heapq.heapify(heap)
    best = math.inf
    while heap:
        d, (i, j) = heapq.heappop(heap)
        if d > dist[(i, j)] or d >= best:
            continue
        if (i, j) in targets:
            best = min(best, d + targets[(i, j)])
        for a in (-1, 0, 1):
            for b in (-1, 0, 1):
                v = (i + a, j + b)
                if (a, b) == (0, 0) or not ok(v):
                    continue
                if a and b and not (ok((i + a, j)) and ok((i, j + b))):
                    continue
                nd = d + res * math.hypot(a, b)
                if nd < dist.get(v, math.inf):
                    dist[v] = nd
                    heapq.heappush(heap, (nd, v))
    return best


def test_fixed_heading_path_is_optimal_among_obstacles(lab: Scenario) -> None:
    scene = dataclasses.replace(
        lab.scene,
        obstacles=(
            Circle("P", 0.15, 0.8, 0.06),
            Circle("Q", -0.15, 1.4, 0.05),
            Circle("R", 0.0, 1.8, 0.03),
        ),
    )
    res = 0.02
    problem = _problem(lab, "S1->G", scene=scene)
    result = make("grid-astar", heading="fixed", resolution=res).plan(problem)
    assert result.status is Status.SOLVED, result.message
    best = _reference_length(problem, res, 2 * math.sqrt(2) * res)
    assert math.isfinite(best)
    assert path_length(result.path) == pytest.approx(best, rel=1e-9)


def test_fixed_heading_octile_in_an_empty_tunnel(free: Scenario) -> None:
    res = 0.25
    problem = _problem(free, "D1->O1", start=(-1.0, 4.0, 0.0), goal=(1.0, 12.0, 0.0))
    result = make("grid-astar", heading="fixed", resolution=res).plan(problem)
    assert result.status is Status.SOLVED, result.message
    best = _reference_length(problem, res, 2 * math.sqrt(2) * res)
    assert path_length(result.path) == pytest.approx(best, rel=1e-9)
    # Start and goal are cell centres: the path is no longer than the octile distance.
    octile = res * (32 + (math.sqrt(2) - 1) * 8)
    assert path_length(result.path) <= octile + 1e-9


def test_straight_along_a_column(free: Scenario) -> None:
    """Start and goal on one column, farther apart than a join: through the grid's
    states, one straight drive."""
    problem = _problem(free, "D1->O1", start=(0.0, 2.625, 0.0), goal=(0.0, 13.475, 0.0))
    result = make("grid-astar").plan(problem)
    assert result.status is Status.SOLVED, result.message
    np.testing.assert_allclose(result.path, [problem.start_pose, problem.goal_pose])
    assert result.stats["cell_path_cells"] >= 1


def test_thinning_keeps_the_geometry(lab: Scenario) -> None:
    problem = _problem(lab, "S1->G")
    thin = make("grid-astar").plan(problem)
    full = make("grid-astar", thin=False).plan(problem)
    assert len(thin.path) < len(full.path)
    assert path_length(thin.path) == pytest.approx(path_length(full.path), rel=1e-12)
    # Every kept pose is one of the full path's poses, in order.
    index = [int(np.flatnonzero(np.all(full.path == p, axis=1))[0]) for p in thin.path]
    assert index == sorted(index)


def test_shortcut_is_checked_and_no_longer(lab: Scenario) -> None:
    problem = _problem(lab, "S1->G")
    plain = make("grid-astar").plan(problem)
    short = make("grid-astar", shortcut=True).plan(problem)
    assert short.status is Status.SOLVED, short.message
    assert len(short.path) <= len(plain.path)
    assert path_length(short.path) <= path_length(plain.path) + 1e-9
    assert _valid(lab, problem, short.path).valid


def test_the_path_stays_in_the_planning_region() -> None:
    sc = _scenario("mine-parked")
    problem = _problem(sc, "pass")
    result = make("grid-astar").plan(problem)
    assert result.status is Status.SOLVED, result.message
    assert problem.space.inside(problem.space.dense(result.path)).all()
    assert _valid(sc, problem, result.path).valid


def test_the_exact_check_names_the_refused_grid_transition(lab: Scenario) -> None:
    """What the whole path's exact check refuses is bisected down to one transition,
    which the search then leaves out (solve's repair)."""
    from tunnelbench.planners.base import Deadline
    from tunnelbench.planners.grid_astar import GridAStar, _Run

    problem = _problem(lab, "S1->G")
    run = _Run(GridAStar.Params(), problem, problem.space, 0.01, Deadline(60.0))
    path = np.array([[0.02, 0.2, 0.0], [0.02, 0.25, 0.0], [0.02, 0.3, 0.0], [0.3, 0.3, 0.0]])
    pieces = [(k, k + 1, (("s", k), ("s", k + 1))) for k in range(3)]
    where, transition = run.refused_piece(path, pieces)
    assert transition == (("s", 2), ("s", 3))
    assert where == tuple(path[2])
    assert run.refused_piece(path[:3], pieces[:2]) is None


# ----- where the 8 headings stop ---------------------------------------------------------------
def test_a_bend_between_grid_headings_fails_and_16_connected_drives_it() -> None:
    """The network's 30 degree bend: its axis passes 20-25 degrees, more than theta_max
    from every one of the 8 headings, so no move keeps the rule there; the knight's
    moves of connectivity 16 (26.6 deg) do."""
    sc = _scenario("mine-network")
    problem = _problem(sc, "bend")
    eight = make("grid-astar").plan(problem)
    assert eight.status is Status.FAILED
    assert "no move keeps the heading rule" in eight.message
    sixteen = make("grid-astar", connectivity=16).plan(problem)
    assert sixteen.status is Status.SOLVED, sixteen.message
    assert _valid(sc, problem, sixteen.path).valid


# ----- statuses --------------------------------------------------------------------------------
def _gate(lab: Scenario):
    wall = tuple(Circle(f"w{k}", x, 1.25, 0.05) for k, x in enumerate(np.arange(-0.3, 0.31, 0.06)))
    return dataclasses.replace(lab.scene, obstacles=wall)


def test_blocked_tunnel_fails(lab: Scenario) -> None:
    result = make("grid-astar").plan(_problem(lab, "S1->G", scene=_gate(lab)))
    assert result.status is Status.FAILED
    assert result.path is None
    assert result.stats["expansions"] > 0
    assert "open list ran empty" in result.message


def test_expansion_budget_stops_the_search(lab: Scenario) -> None:
    result = make("grid-astar", max_expansions=50).plan(_problem(lab, "S1->G"))
    assert result.status is Status.FAILED
    assert result.stats["expansions"] == 50
    assert "max_expansions 50" in result.message


def test_start_inside_obstacle_is_invalid(lab: Scenario) -> None:
    scene = dataclasses.replace(lab.scene, obstacles=(Circle("X", 0.07, 0.15, 0.04),))
    result = make("grid-astar").plan(_problem(lab, "S1->G", scene=scene))
    assert result.status is Status.INVALID_QUERY
    assert result.path is None
    assert "start" in result.message


def test_tiny_budget_times_out(lab: Scenario) -> None:
    result = make("grid-astar").plan(_problem(lab, "S1->G", time_budget_s=1e-9))
    assert result.status is Status.TIMEOUT
    assert result.path is None


def test_deterministic_whatever_the_seed(lab: Scenario) -> None:
    planner = make("grid-astar")
    a = planner.plan(_problem(lab, "S2->G", seed=1))
    b = planner.plan(_problem(lab, "S2->G", seed=2))
    np.testing.assert_array_equal(a.path, b.path)
    assert a.stats["expansions"] == b.stats["expansions"]


@pytest.mark.parametrize(
    "params",
    [
        {"collision": "exact"},
        {"heading": "world"},
        {"connectivity": 4},
        {"resolution": -0.1},
        {"resolution_frac": 0.0},
        {"join_length": -1.0},
        {"max_expansions": -1},
    ],
)
def test_bad_params_are_rejected(params: dict[str, object]) -> None:
    with pytest.raises(PlannerError):
        make("grid-astar", **params)
