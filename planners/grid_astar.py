"""grid-astar: the classical grid-occupancy A* that the paper calls "traditional".

The footprint is rasterized once at a fixed heading of 0 (the idealized
configuration-space grid), the configuration-space obstacle map is computed
once per plan, and A* searches the 8-connected cells. The machine never turns:
every diagonal or lateral move is a sideways slide, which is exactly what the
benchmark contrasts with heading-aware planners.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass

import numpy as np

from tunnelbench.geometry import OccupancyGrid, Scene, densify
from tunnelbench.planners.base import (
    HOLONOMIC,
    CollisionChecker,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Status,
    check_start_goal,
    collision_model_problem,
    register,
)

_SQRT2 = math.sqrt(2.0)
_DEADLINE_EVERY = 256  # expansions between two looks at the clock


def configuration_space(grid: OccupancyGrid) -> np.ndarray:
    """blocked[i, j]: the footprint placed at cell (i, j) touches an occupied cell.

    The same answer as grid.collides_cells over every cell (off-grid footprint
    cells count as occupied), computed as a dilation of the occupied map by the
    footprint's offsets. The offsets of each lateral row are split into runs of
    consecutive cells, and each run is one box sum over a prefix sum along y,
    so the cost is (number of runs) x (number of cells), with no loop over cells.
    """
    occupied = grid.occupied
    nx, ny = occupied.shape
    di, dj = grid.offsets[:, 0], grid.offsets[:, 1]
    pi, pj = int(np.abs(di).max(initial=0)), int(np.abs(dj).max(initial=0))
    padded = np.ones((nx + 2 * pi, ny + 2 * pj), dtype=np.int32)
    padded[pi : pi + nx, pj : pj + ny] = occupied
    prefix = np.zeros((padded.shape[0], padded.shape[1] + 1), dtype=np.int32)
    np.cumsum(padded, axis=1, out=prefix[:, 1:])
    blocked = np.zeros((nx, ny), dtype=bool)
    for row in np.unique(di):
        cols = np.sort(dj[di == row])
        breaks = np.flatnonzero(np.diff(cols) > 1)
        lows = np.concatenate([cols[:1], cols[breaks + 1]])
        highs = np.concatenate([cols[breaks], cols[-1:]])
        rows = prefix[pi + row : pi + row + nx]
        for lo, hi in zip(lows, highs, strict=True):
            count = rows[:, pj + hi + 1 : pj + hi + 1 + ny] - rows[:, pj + lo : pj + lo + ny]
            blocked |= count > 0
    return blocked


@register("grid-astar")
class GridAStar(Planner):
    """Classical 8-connected grid A* at a fixed heading of 0 (the "traditional" baseline).

    The footprint is rasterized once at theta = 0 into the scene's occupancy
    grid (tunnelbench.geometry.OccupancyGrid), a configuration-space map says
    which cells the footprint may occupy (cells whose centre lies more than
    half a cell outside the tunnel's planning range are excluded), and A*
    searches the cells with 8-connected moves of cost 1 or sqrt(2) times the
    resolution and the Euclidean distance to the goal cell as its admissible
    (and consistent) heuristic. A diagonal move needs both cells beside it to
    be free (no corner cutting), so every densified pose of a move rounds to
    a free cell. The start joins its nearest free cell centre and the last
    cell joins the exact goal by straight segments, each checked under the
    grid model (densified at problem.validate_step).

    Every pose of the path except the start and the goal has theta = 0: the
    machine never turns, and each diagonal or lateral move is a sideways slide
    (max_slip_deg of 45 or 90 degrees). That is the point of the baseline and
    is not smoothed away. A start or goal heading other than 0 is kept and
    joined to theta = 0 by the end segments, which the heading-blind grid
    cannot judge; exact validation does.

    The grid is an approximation: a pose at a free cell centre is free in
    truth, but between centres it is not guaranteed, and the cell path is
    optimal on the grid only (lengths carry the octile bias of 8-connected
    moves). Deterministic: the seed is not used.

    Stats: expansions; collision_checks (one footprint test per cell of the
    map, plus the grid poses checked for the query and the path's pieces);
    search_time_s (the whole plan: grid, map and search); smoothing_time_s
    (always 0.0, nothing is smoothed); grid_cells, free_cells, resolution_m,
    and cell_path_cells / cell_path_length_m of the unthinned cell path.

    Parameters:
        resolution: cell size in metres; 0.0 (default) means
            resolution_frac * W_b, scaled to the machine.
        resolution_frac: cell size as a fraction of the body width W_b when
            resolution is 0 (default 0.05, the suite's grid-model default:
            17.5 cm for the 3.5 m roadheader, 1 cm for the 0.2 m lab robot,
            whose fixed-heading gaps between the obstacles are a few cm).
        collision: collision model, "grid" only (default "grid"): this is
            the grid planner, so its search and its checks are the
            occupancy grid's, which the benchmark compares with the others.
        thin: drop the cells inside straight runs and keep every turning
            cell (default true); the path's geometry is unchanged.
        max_cells: refuse (status failed) a grid with more cells than this
            (default 4000000), which would need too much memory and time.
    """

    default_budget_s = 10.0

    def motion_class(self) -> str:
        """A holonomic reference: the machine never turns, it slides."""
        return HOLONOMIC

    @dataclass(frozen=True)
    class Params:
        resolution: float = 0.0
        resolution_frac: float = 0.05
        collision: str = "grid"
        thin: bool = True
        max_cells: int = 4_000_000

        def check(self) -> str:
            if self.resolution < 0:
                return f"resolution must be >= 0 (0 = auto), got {self.resolution}"
            if not self.resolution_frac > 0:
                return f"resolution_frac must be > 0, got {self.resolution_frac}"
            bad = collision_model_problem(self.collision, allowed=("grid",))
            if bad:
                return bad
            if self.max_cells < 1:
                return f"max_cells must be >= 1, got {self.max_cells}"
            return ""

    def resolution_for(self, scene: Scene) -> float:
        """The cell size used on scene, in metres."""
        p = self.params
        return p.resolution if p.resolution > 0 else p.resolution_frac * scene.footprint.W_b

    def plan(self, problem: Problem) -> PlanResult:
        t0 = time.perf_counter()
        deadline = Deadline(problem.time_budget_s)
        scene = problem.scene
        res = self.resolution_for(scene)
        stats: dict[str, float | int] = {
            "expansions": 0,
            "collision_checks": 0,
            "search_time_s": 0.0,
            "smoothing_time_s": 0.0,
            "grid_cells": 0,
            "resolution_m": res,
        }

        def done(status: Status, path: np.ndarray | None, message: str) -> PlanResult:
            stats["search_time_s"] = time.perf_counter() - t0
            return PlanResult(status, path, dict(stats), message)

        cells = _estimated_cells(scene, res)
        if cells > self.params.max_cells:
            return done(
                Status.FAILED,
                None,
                f"a grid at {res:g} m would have about {cells} cells (max_cells "
                f"{self.params.max_cells}); raise resolution",
            )
        checker = CollisionChecker(scene, "grid", res)
        grid = checker.grid
        nx, ny = grid.shape
        stats["grid_cells"] = nx * ny
        refused = check_start_goal(problem, checker)
        if refused:
            stats["collision_checks"] = checker.checks
            return done(refused.status, None, refused.message)

        blocked = configuration_space(grid)
        # One test of the footprint per cell for the map.
        cspace_checks = nx * ny
        lo, hi = scene.tunnel.y_range
        cy = grid.origin[1] + np.arange(ny) * res
        blocked[:, (cy < lo - res / 2) | (cy > hi + res / 2)] = True
        stats["free_cells"] = int((~blocked).sum())

        def finish(status: Status, path: np.ndarray | None, message: str) -> PlanResult:
            stats["collision_checks"] = checker.checks + cspace_checks
            return done(status, path, message)

        if deadline.expired():
            return finish(Status.TIMEOUT, None, "time budget spent on the configuration space")

        step = problem.validate_step
        start = problem.start_pose
        goal = problem.goal_pose
        first = _join_cell(checker, blocked, start, step, leaving=True)
        last = _join_cell(checker, blocked, goal, step, leaving=False)
        if first is None or last is None:
            which = "start" if first is None else "goal"
            return finish(Status.FAILED, None, f"no free cell joins the {which}")

        cells_path, expansions, timed_out = _astar(blocked, first, last, deadline)
        stats["expansions"] = expansions
        if timed_out:
            return finish(Status.TIMEOUT, None, f"time budget spent after {expansions} expansions")
        if cells_path is None:
            return finish(Status.FAILED, None, "no cell path: the open list ran empty")
        stats["cell_path_cells"] = len(cells_path)
        stats["cell_path_length_m"] = res * _cell_length(cells_path)
        if self.params.thin:
            cells_path = _corners(cells_path)
        centres = grid.centre_of(cells_path)
        middle = np.column_stack([centres, np.zeros(len(centres))])
        path = np.vstack([start, middle, goal])
        keep = np.concatenate([[True], np.any(np.diff(path, axis=0) != 0, axis=1)])
        path = path[keep]
        if len(path) == 1:  # start == goal
            path = np.vstack([path, goal])
        # Every straight piece must be free under the grid model.
        if not _grid_free(checker, densify(path, scene.footprint.reach, step)):
            return finish(Status.FAILED, None, "a straight piece of the path is blocked (grid)")
        return finish(Status.SOLVED, path, "")


def _estimated_cells(scene: Scene, res: float) -> int:
    """A slight overestimate of the cells that scene.occupancy(res) builds, known beforehand."""
    pad = scene.footprint.reach + res
    lo, hi = scene.tunnel.y_range
    nx = 2 * (math.ceil(scene.tunnel.width / 2 / res) + 1) + 1
    ny = math.ceil((hi - lo + 2 * pad) / res) + 3
    return nx * ny


def _grid_free(checker: CollisionChecker, poses: np.ndarray) -> bool:
    """Whether every pose is free under the grid model.

    The grid judges a pose by the cell it rounds to, so each distinct cell is
    tested once (at its centre) instead of every densified pose.
    """
    grid = checker.grid
    cells = np.unique(grid.cell_of(poses[:, :2]), axis=0)
    centres = np.column_stack([grid.centre_of(cells), np.zeros(len(cells))])
    return not bool(checker.blocked(centres).any())


def _join_cell(
    checker: CollisionChecker,
    blocked: np.ndarray,
    pose: np.ndarray,
    step: float,
    leaving: bool,
) -> tuple[int, int] | None:
    """The nearest free cell whose centre joins pose by a segment free under the grid.

    The pose's own cell (the one grid.cell_of rounds it to, whose verdict
    check_start_goal used) comes first; then the free cells within two
    cells of it, nearest first, ties by index, so the choice is deterministic.
    The segment runs pose -> centre when leaving, centre -> pose otherwise.
    """
    grid = checker.grid
    nx, ny = blocked.shape
    base = grid.cell_of(pose[:2])[0]
    d = np.arange(-2, 3)
    ci, cj = np.meshgrid(base[0] + d, base[1] + d, indexing="ij")
    cand = np.column_stack([ci.ravel(), cj.ravel()])
    inside = (cand[:, 0] >= 0) & (cand[:, 0] < nx) & (cand[:, 1] >= 0) & (cand[:, 1] < ny)
    cand = cand[inside]
    cand = cand[~blocked[cand[:, 0], cand[:, 1]]]
    if not len(cand):
        return None
    dist = np.hypot(*(grid.centre_of(cand) - pose[:2]).T)
    other = np.any(cand != base, axis=1)  # the pose's own cell (the grid's verdict) first
    order = np.lexsort((cand[:, 1], cand[:, 0], dist, other))
    reach = checker.scene.footprint.reach
    for k in order:
        centre = np.array([*grid.centre_of(cand[k]), 0.0])
        seg = np.array([pose, centre] if leaving else [centre, pose])
        if _grid_free(checker, densify(seg, reach, step)):
            return int(cand[k, 0]), int(cand[k, 1])
    return None


def _astar(
    blocked: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    deadline: Deadline,
) -> tuple[np.ndarray | None, int, bool]:
    """A* over free cells: (cell path (M, 2) or None, expansions, timed out).

    Works on the map padded by one blocked ring, so flat neighbour indices
    never wrap. Costs are in cells; the heuristic is the Euclidean distance
    to the goal cell. Ties in f go to the smaller h, then to the earlier push.
    """
    nx, ny = blocked.shape
    w = ny + 2
    pad = np.ones((nx + 2, w), dtype=bool)
    pad[1:-1, 1:-1] = blocked
    ii, jj = np.meshgrid(np.arange(nx + 2), np.arange(w), indexing="ij")
    h_arr = np.hypot(ii - (goal[0] + 1), jj - (goal[1] + 1)).ravel().tolist()
    wall = pad.ravel().tolist()
    s = (start[0] + 1) * w + start[1] + 1
    t = (goal[0] + 1) * w + goal[1] + 1
    # (flat offset, cost, the two orthogonal cells a diagonal move passes)
    moves = [(w, 1.0, 0, 0), (-w, 1.0, 0, 0), (1, 1.0, 0, 0), (-1, 1.0, 0, 0)]
    moves += [(a * w + b, _SQRT2, a * w, b) for a in (1, -1) for b in (1, -1)]
    n = len(wall)
    g = [math.inf] * n
    parent = [-1] * n
    closed = bytearray(n)
    g[s] = 0.0
    heap = [(h_arr[s], h_arr[s], 0, s)]
    pushes = 1
    expansions = 0
    found = False
    while heap:
        _, _, _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = 1
        expansions += 1
        if u == t:
            found = True
            break
        if expansions % _DEADLINE_EVERY == 0 and deadline.expired():
            return None, expansions, True
        gu = g[u]
        for off, cost, side_a, side_b in moves:
            v = u + off
            if wall[v] or closed[v]:
                continue
            if side_a and (wall[u + side_a] or wall[u + side_b]):
                continue
            gv = gu + cost
            if gv < g[v]:
                g[v] = gv
                parent[v] = u
                hv = h_arr[v]
                heapq.heappush(heap, (gv + hv, hv, pushes, v))
                pushes += 1
    if not found:
        return None, expansions, False
    chain = [t]
    while chain[-1] != s:
        chain.append(parent[chain[-1]])
    flat = np.array(chain[::-1], dtype=np.int64)
    return np.column_stack([flat // w - 1, flat % w - 1]), expansions, False


def _cell_length(cells: np.ndarray) -> float:
    """Length of a cell path in cells (1 per lateral or axial move, sqrt(2) per diagonal)."""
    d = np.abs(np.diff(cells, axis=0))
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def _corners(cells: np.ndarray) -> np.ndarray:
    """The cell path's first and last cells and every cell where the move changes."""
    if len(cells) < 3:
        return cells
    d = np.diff(cells, axis=0)
    turn = np.any(d[1:] != d[:-1], axis=1)
    keep = np.concatenate([[True], turn, [True]])
    return cells[keep]
