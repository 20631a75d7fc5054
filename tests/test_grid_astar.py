"""Tests of the grid-astar planner: contract, validity, optimality on the grid, statuses."""

from __future__ import annotations

import dataclasses
import heapq
import math

import numpy as np
import pytest

from tunnelbench.bench.execute import build_problem, run_once
from tunnelbench.bench.scenario import Scenario, bundled_scenarios, load_scenario
from tunnelbench.geometry import Circle, path_length
from tunnelbench.planners.base import PlannerError, Problem, Status, make
from tunnelbench.planners.grid_astar import CSpace, configuration_space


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
    problem = build_problem(sc, sc.query(query), budget_s=10.0, seed=0)
    return dataclasses.replace(problem, **changes)


def _reference_cspace(grid, y_range: tuple[float, float]) -> np.ndarray:
    """blocked[i, j] from the grid's own per-cell test, plus the documented range rule."""
    nx, ny = grid.shape
    cells = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), -1)
    blocked = grid.collides_cells(cells.reshape(-1, 2)).reshape(nx, ny)
    cy = grid.origin[1] + np.arange(ny) * grid.resolution
    h = grid.resolution / 2
    blocked[:, (cy < y_range[0] - h) | (cy > y_range[1] + h)] = True
    return blocked


def _dijkstra(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Shortest 8-connected path length in cells, diagonals without corner cutting."""
    nx, ny = blocked.shape

    def free_cell(i: int, j: int) -> bool:
        return 0 <= i < nx and 0 <= j < ny and not blocked[i, j]

    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (i, j) = heapq.heappop(heap)
        if (i, j) == goal:
            return d
        if d > dist[(i, j)]:
            continue
        for a in (-1, 0, 1):
            for b in (-1, 0, 1):
                if (a, b) == (0, 0) or not free_cell(i + a, j + b):
                    continue
                if a and b and not (free_cell(i + a, j) and free_cell(i, j + b)):
                    continue
                nd = d + math.hypot(a, b)
                if nd < dist.get((i + a, j + b), math.inf):
                    dist[(i + a, j + b)] = nd
                    heapq.heappush(heap, (nd, (i + a, j + b)))
    return math.inf


# ----- contract and validity ---------------------------------------------------
@pytest.mark.parametrize(
    ("scenario", "query"),
    [
        ("paper-obstacle-free", "D1->O1"),
        ("paper-obstacle-free", "O1->M"),
        ("paper-obstacles", "S1->G"),
    ],
)
def test_bundled_query_is_collision_free_but_slides(scenario: str, query: str) -> None:
    """The grid baseline's finding: a collision-free path that a tracked machine
    cannot drive (it slides), so the runner records it as invalid, not_drivable."""
    sc = _scenario(scenario)
    rec = run_once(sc, sc.query(query), "grid-astar", {}, budget_s=10.0, seed=0)
    assert rec["status"] == "invalid" and not rec["valid"]
    assert rec["not_drivable"] and not rec["collides"] and not rec["goal_missed"]
    assert rec["motion_class"] == "holonomic"
    assert "slip" in rec["message"]
    m = rec["metrics"]
    assert m["collision_free"] and m["certified"] and not m["drivable"]
    assert m["length_m"] >= m["straight_m"] - 1e-9
    # The machine slides: the goal lies sideways of the start, so some move is
    # diagonal or lateral at heading 0 (slip of at least 45 degrees).
    assert m["max_slip_deg"] >= 45.0 - 1e-6
    for key in ("expansions", "collision_checks", "search_time_s", "smoothing_time_s"):
        assert key in rec["stats"]
    assert rec["stats"]["smoothing_time_s"] == 0.0


def test_heading_fixed_and_ends_exact(lab: Scenario) -> None:
    problem = _problem(lab, "S2->G", start=(0.02, 0.15, 0.05))
    result = make("grid-astar").plan(problem)
    assert result.status is Status.SOLVED, result.message
    path = result.path
    np.testing.assert_array_equal(path[0], problem.start_pose)
    np.testing.assert_array_equal(path[-1], problem.goal_pose)
    assert np.all(path[1:-1, 2] == 0.0)
    # Interior poses are cell centres of the planner's grid.
    res = result.stats["resolution_m"]
    grid = lab.scene.occupancy(res)
    centres = grid.centre_of(grid.cell_of(path[1:-1, :2]))
    np.testing.assert_allclose(path[1:-1, :2], centres, atol=1e-9)
    assert problem.start == (0.02, 0.15, 0.05)  # the problem is not mutated


def test_cspace_matches_grid_collides_cells(lab: Scenario) -> None:
    """The configuration space, tile by tile, equals the footprint test per cell."""
    grid = lab.scene.occupancy(0.015)
    cspace = CSpace(grid, lambda x, y: np.ones(len(x), dtype=bool), max_cells=10**9)
    nx, ny = grid.shape
    n = grid.tile
    cells = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), -1).reshape(-1, 2)
    expected = grid.collides_cells(cells)
    got = cspace.blocked_cells(cells)
    assert expected.any() and (~expected).any()
    np.testing.assert_array_equal(got, expected)
    # Only the tiles over the window were built, each once.
    assert len(cspace.blocked) == math.ceil(nx / n) * math.ceil(ny / n)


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


# ----- optimality on the grid ----------------------------------------------------
def test_cell_path_is_optimal_among_obstacles(lab: Scenario) -> None:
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
    result = make("grid-astar", resolution=res).plan(problem)
    assert result.status is Status.SOLVED, result.message
    grid = scene.occupancy(res)
    blocked = _reference_cspace(grid, scene.tunnel.y_range)
    start, goal = (
        tuple(int(v) for v in grid.cell_of(p[:2])[0])
        for p in (problem.start_pose, problem.goal_pose)
    )
    best = _dijkstra(blocked, start, goal)
    assert math.isfinite(best)
    assert result.stats["cell_path_length_m"] == pytest.approx(best * res, rel=1e-9)
    # The whole path: the cell path plus the two joining segments.
    assert path_length(result.path) >= math.dist(problem.start[:2], problem.goal[:2])


def test_octile_distance_in_empty_tunnel(free: Scenario) -> None:
    res = 0.25
    problem = _problem(free, "D1->O1", start=(-1.0, 4.0, 0.0), goal=(1.0, 12.0, 0.0))
    result = make("grid-astar", resolution=res).plan(problem)
    assert result.status is Status.SOLVED, result.message
    grid = free.scene.occupancy(res)
    di, dj = np.abs(grid.cell_of(problem.goal_pose[:2]) - grid.cell_of(problem.start_pose[:2]))[0]
    octile = max(di, dj) + (math.sqrt(2) - 1) * min(di, dj)
    assert result.stats["cell_path_length_m"] == pytest.approx(octile * res, rel=1e-9)


def test_thinning_keeps_the_geometry(lab: Scenario) -> None:
    problem = _problem(lab, "S1->G")
    thin = make("grid-astar").plan(problem)
    full = make("grid-astar", thin=False).plan(problem)
    assert len(thin.path) < len(full.path)
    assert path_length(thin.path) == pytest.approx(path_length(full.path), rel=1e-12)
    # Every kept pose is one of the full path's poses, in order.
    index = [int(np.flatnonzero(np.all(full.path == p, axis=1))[0]) for p in thin.path]
    assert index == sorted(index)


# ----- statuses --------------------------------------------------------------------
def test_blocked_tunnel_fails(lab: Scenario) -> None:
    wall = tuple(Circle(f"w{k}", x, 1.25, 0.05) for k, x in enumerate(np.arange(-0.3, 0.31, 0.06)))
    scene = dataclasses.replace(lab.scene, obstacles=wall)
    result = make("grid-astar").plan(_problem(lab, "S1->G", scene=scene))
    assert result.status is Status.FAILED
    assert result.path is None
    assert result.stats["expansions"] > 0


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
    "params", [{"collision": "exact"}, {"resolution": -0.1}, {"resolution_frac": 0.0}]
)
def test_bad_params_are_rejected(params: dict[str, object]) -> None:
    with pytest.raises(PlannerError):
        make("grid-astar", **params)
