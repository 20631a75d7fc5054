"""grid-astar: the classical grid-occupancy A* that the paper calls "traditional".

The footprint is rasterized once at a fixed heading of 0 (world frame: the
idealized configuration-space grid), the occupancy grid and the
configuration-space map are built lazily, tile by tile, where the search
goes, and A* searches the 8-connected cells. The machine never turns: every
diagonal or lateral move is a sideways slide, which is exactly what the
benchmark contrasts with heading-aware planners.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely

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


def configuration_space(occupied: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """blocked[i, j]: the footprint placed at cell (i, j) of the inner block touches an
    occupied cell.

    occupied covers the inner block plus a margin of the offsets' reach on
    every side (max |di| rows, max |dj| columns), so each footprint cell of an
    inner cell is inside it. The answer is grid.collides_cells over the inner
    cells, computed as a dilation: the offsets of each lateral row are split
    into runs of consecutive cells, and each run is one box sum over a prefix
    sum along y, so the cost is (number of runs) x (number of cells), with no
    loop over cells.
    """
    di, dj = offsets[:, 0], offsets[:, 1]
    pi, pj = _reach(offsets)
    nx, ny = occupied.shape[0] - 2 * pi, occupied.shape[1] - 2 * pj
    prefix = np.zeros((occupied.shape[0], occupied.shape[1] + 1), dtype=np.int32)
    np.cumsum(occupied, axis=1, out=prefix[:, 1:])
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


def _reach(offsets: np.ndarray) -> tuple[int, int]:
    """How far (cells) the footprint's offsets reach along i and along j."""
    return int(np.abs(offsets[:, 0]).max(initial=0)), int(np.abs(offsets[:, 1]).max(initial=0))


class GridTooLarge(Exception):
    """The search has reached more cells than max_cells."""


class CSpace:
    """The configuration-space map, built tile by tile when the search first reaches
    a tile (the occupancy tiles it needs too, the footprint's reach around it).

    A cell is blocked when the footprint at heading 0 placed there touches an
    occupied cell, or when its centre lies outside the planning area: a
    version-1 corridor's range (more than half a cell outside y_range), or
    elsewhere the corridor around the route from start to goal. Tiles hold
    flat bytes (i-major) for the search's inner loop.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        inside: Callable[[np.ndarray, np.ndarray], np.ndarray],
        max_cells: int,
    ) -> None:
        self.grid, self.inside, self.max_cells = grid, inside, max_cells
        self.tile = grid.tile
        self.pi, self.pj = _reach(grid.offsets)
        self.blocked: dict[tuple[int, int], bytes] = {}
        self.free_cells = 0

    @property
    def cells(self) -> int:
        return len(self.blocked) * self.tile * self.tile

    def build(self, key: tuple[int, int]) -> bytes:
        """The blocked flags of tile key, flat (i-major), computing it on first use."""
        if key in self.blocked:
            return self.blocked[key]
        if self.cells + self.tile**2 > self.max_cells:
            raise GridTooLarge
        n, (ti, tj) = self.tile, key
        i0, j0 = ti * n, tj * n
        block = self.grid.occupied_block(
            i0 - self.pi, j0 - self.pj, i0 + n + self.pi, j0 + n + self.pj
        )
        blocked = configuration_space(block, self.grid.offsets)
        ii, jj = np.meshgrid(np.arange(i0, i0 + n), np.arange(j0, j0 + n), indexing="ij")
        centres = self.grid.centre_of(np.column_stack([ii.ravel(), jj.ravel()]))
        blocked |= ~self.inside(centres[:, 0], centres[:, 1]).reshape(n, n)
        self.free_cells += int((~blocked).sum())
        self.blocked[key] = blocked.astype(np.uint8).tobytes()
        return self.blocked[key]

    def heuristic(self, key: tuple[int, int], goal: tuple[int, int]) -> list[float]:
        """The Euclidean distance in cells from each cell of tile key to goal, flat."""
        n, (ti, tj) = self.tile, key
        ii, jj = np.meshgrid(
            np.arange(ti * n, ti * n + n), np.arange(tj * n, tj * n + n), indexing="ij"
        )
        return np.hypot(ii - goal[0], jj - goal[1]).ravel().tolist()

    def blocked_cells(self, cells: np.ndarray) -> np.ndarray:
        """Whether each cell (N, 2) is blocked."""
        n = self.tile
        out = np.empty(len(cells), dtype=bool)
        for k, (i, j) in enumerate(np.asarray(cells, dtype=np.int64).tolist()):
            ti, li = divmod(i, n)
            tj, lj = divmod(j, n)
            out[k] = bool(self.build((ti, tj))[li * n + lj])
        return out


@register("grid-astar")
class GridAStar(Planner):
    """Classical 8-connected grid A* at a fixed heading of 0 (the "traditional" baseline).

    The footprint is rasterized once at theta = 0 into the scene's occupancy
    grid (tunnelbench.geometry.OccupancyGrid: cells touching rock or any
    obstacle), a configuration-space map says which cells the footprint may
    occupy (in a version-1 corridor, cells whose centre lies more than half a
    cell outside the planning range are excluded; in other tunnels, cells
    whose centre lies outside the corridor around the route from start to
    goal, scene.map.route), both computed by tiles when the search first
    reaches them (the occupancy tiles within the footprint's reach of a
    configuration-space tile), so nothing is sized by the tunnel, and A*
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
    configuration-space tiles built, plus the grid poses checked for the
    query and the path's pieces); search_time_s (the whole plan: tiles and
    search); smoothing_time_s (always 0.0, nothing is smoothed); grid_cells
    (cells of the occupancy tiles built), occupancy_tiles, cspace_tiles,
    free_cells (of the tiles built), resolution_m, and cell_path_cells /
    cell_path_length_m of the unthinned cell path.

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
        max_cells: fail (status failed) once the search would build more
            configuration-space cells than this (default 4000000): too much
            memory and time.
        corridor_margin_wb: outside a version-1 corridor, how far beyond the
            route's drifts (in body widths W_b) cell centres may lie
            (default 1.0: the drifts beside a junction and its chamfers).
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
        corridor_margin_wb: float = 1.0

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
            if self.corridor_margin_wb < 0:
                return f"corridor_margin_wb must be >= 0, got {self.corridor_margin_wb}"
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
        checker = CollisionChecker(scene, "grid", res)
        cspace: CSpace | None = None

        def done(status: Status, path: np.ndarray | None, message: str) -> PlanResult:
            stats["search_time_s"] = time.perf_counter() - t0
            stats["grid_cells"] = checker.grid.cells_built
            stats["occupancy_tiles"] = checker.grid.tiles_built
            # One footprint test per cell of the configuration-space tiles.
            built = cspace.cells if cspace is not None else 0
            stats["cspace_tiles"] = len(cspace.blocked) if cspace is not None else 0
            stats["free_cells"] = cspace.free_cells if cspace is not None else 0
            stats["collision_checks"] = checker.checks + built
            return PlanResult(status, path, dict(stats), message)

        refused = check_start_goal(problem, checker)
        if refused:
            return done(refused.status, None, refused.message)
        try:
            inside = _planning_area(problem, self.params.corridor_margin_wb, res)
        except ValueError as exc:
            return done(Status.FAILED, None, str(exc))
        cspace = CSpace(checker.grid, inside, self.params.max_cells)
        if deadline.expired():
            return done(Status.TIMEOUT, None, "time budget spent before the search")
        try:
            return done(*self._search(problem, checker, cspace, deadline, stats))
        except GridTooLarge:
            message = (
                f"the search reached {cspace.cells} cells of the grid at {res:g} m "
                f"(max_cells {self.params.max_cells}); raise resolution"
            )
            return done(Status.FAILED, None, message)

    def _search(
        self,
        problem: Problem,
        checker: CollisionChecker,
        cspace: CSpace,
        deadline: Deadline,
        stats: dict[str, float | int],
    ) -> tuple[Status, np.ndarray | None, str]:
        """Join start and goal to free cells, search the cells, and build the path."""
        grid, step = checker.grid, problem.validate_step
        start, goal = problem.start_pose, problem.goal_pose
        first = _join_cell(checker, cspace, start, step, leaving=True)
        last = _join_cell(checker, cspace, goal, step, leaving=False)
        if first is None or last is None:
            which = "start" if first is None else "goal"
            return Status.FAILED, None, f"no free cell joins the {which}"
        cells_path, expansions, timed_out = _astar(cspace, first, last, deadline)
        stats["expansions"] = expansions
        if timed_out:
            return Status.TIMEOUT, None, f"time budget spent after {expansions} expansions"
        if cells_path is None:
            return Status.FAILED, None, "no cell path: the open list ran empty"
        stats["cell_path_cells"] = len(cells_path)
        stats["cell_path_length_m"] = grid.resolution * _cell_length(cells_path)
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
        if not _grid_free(checker, densify(path, problem.scene.footprint.reach, step)):
            return Status.FAILED, None, "a straight piece of the path is blocked (grid)"
        return Status.SOLVED, path, ""


def _planning_area(
    problem: Problem, margin_wb: float, res: float
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Where cell centres may lie: a version-1 corridor's range (half a cell of
    slack), elsewhere the corridor around the route from start to goal, margin_wb
    body widths beyond its drifts. Raises ValueError when no route joins them."""
    scene = problem.scene
    if scene.map.kind == "corridor":
        lo, hi = scene.tunnel.y_range
        lo, hi = lo - res / 2, hi + res / 2

        def in_range(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            return (y >= lo) & (y <= hi)

        return in_range
    route = scene.map.route(problem.start_pose[:2], problem.goal_pose[:2])
    area = route.corridor(margin_wb * scene.footprint.W_b)
    shapely.prepare(area)

    def in_corridor(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return shapely.contains_xy(area, x, y)

    return in_corridor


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
    cspace: CSpace,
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
    base = grid.cell_of(pose[:2])[0]
    d = np.arange(-2, 3)
    ci, cj = np.meshgrid(base[0] + d, base[1] + d, indexing="ij")
    cand = np.column_stack([ci.ravel(), cj.ravel()])
    cand = cand[~cspace.blocked_cells(cand)]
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


# (di, dj, cost, diagonal): a diagonal move needs both orthogonal cells beside it free
_MOVES = [(1, 0, 1.0, False), (-1, 0, 1.0, False), (0, 1, 1.0, False), (0, -1, 1.0, False)]
_MOVES += [(a, b, _SQRT2, True) for a in (1, -1) for b in (1, -1)]


def _astar(
    cspace: CSpace,
    start: tuple[int, int],
    goal: tuple[int, int],
    deadline: Deadline,
) -> tuple[np.ndarray | None, int, bool]:
    """A* over free cells: (cell path (M, 2) or None, expansions, timed out).

    The map is the lazily built configuration space: a tile is computed when
    the search first looks at one of its cells. Costs are in cells; the
    heuristic is the Euclidean distance to the goal cell. Ties in f go to the
    smaller h, then to the earlier push.
    """
    n = cspace.tile
    tiles: dict[tuple[int, int], tuple[bytes, list[float]]] = {}

    def cell(i: int, j: int) -> tuple[int, float]:
        """(blocked, heuristic) of cell (i, j)."""
        ti, li = divmod(i, n)
        tj, lj = divmod(j, n)
        tile = tiles.get((ti, tj))
        if tile is None:
            tile = tiles[(ti, tj)] = (cspace.build((ti, tj)), cspace.heuristic((ti, tj), goal))
        k = li * n + lj
        return tile[0][k], tile[1][k]

    h0 = cell(*start)[1]
    g: dict[tuple[int, int], float] = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    closed: set[tuple[int, int]] = set()
    heap = [(h0, h0, 0, start)]
    pushes, expansions = 1, 0
    while heap:
        _, _, _, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        expansions += 1
        if u == goal:
            chain = [u]
            while chain[-1] != start:
                chain.append(parent[chain[-1]])
            return np.array(chain[::-1], dtype=np.int64), expansions, False
        if expansions % _DEADLINE_EVERY == 0 and deadline.expired():
            return None, expansions, True
        i, j = u
        gu = g[u]
        for di, dj, cost, diagonal in _MOVES:
            v = (i + di, j + dj)
            wall, hv = cell(*v)
            if wall or v in closed:
                continue
            if diagonal and (cell(i + di, j)[0] or cell(i, j + dj)[0]):
                continue
            gv = gu + cost
            if gv < g.get(v, math.inf):
                g[v] = gv
                parent[v] = u
                heapq.heappush(heap, (gv + hv, hv, pushes, v))
                pushes += 1
    return None, expansions, False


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
