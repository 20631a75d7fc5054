"""grid-astar: grid-occupancy A* for a tracked machine, driven pivot, straight, pivot.

The classical grid planner of tracked machines: A* over the 8-connected cells
of an occupancy grid of the planning space's region (geometry.space), where
the machine faces the way it moves. Its states are a cell and a grid heading;
from a state the machine drives one cell forwards along its heading (or
backwards, where reversing is allowed) or pivots in place to the next grid
heading. The footprint at each heading is rasterized once
(geometry.OccupancyGrid), and configuration-space tiles per heading are built
where the search goes, in the region only. The start and the goal join the
grid by straight drives checked exactly through the space; the path found is
checked again exactly, whole.

The holonomic reference (heading = "fixed"; the bundled variant
grid-astar-holonomic) is the same search with one heading, the start's: every
move keeps it, so diagonal and lateral moves slide sideways.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import shapely

from tunnelbench.geometry import OccupancyGrid, body_to_world, motion_heading, wrap
from tunnelbench.geometry.space import PlanningSpace, SpaceChecker
from tunnelbench.planners.base import (
    HOLONOMIC,
    MACHINE,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Status,
    check_start_goal,
    reverse_refusal,
)

_DEADLINE_EVERY = 256  # expansions between two looks at the clock
_HEADING_EPS = 1e-9  # rad of slack on the heading limit, the validator's
_SWEEP_STEP = math.radians(0.5)  # angle between the sampled footprints of a pivot's sweep
_REPAIRS = 8  # searches again after the exact check refuses a grid motion
_SAME = 1e-12  # rad or m: smaller differences are none
_BISECT_RAD = math.radians(0.1)  # how closely the largest free pivot at an end is found
_START, _GRID, _GOAL = 0, 1, 2  # kinds of heap entries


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


def grid_steps(connectivity: int) -> np.ndarray:
    """The cell steps (K, 2) of the grid's moves, in order of their heading."""
    reach = 1 if connectivity == 8 else 2
    steps = [
        (a, b)
        for a in range(-reach, reach + 1)
        for b in range(-reach, reach + 1)
        if max(abs(a), abs(b)) >= 1 and math.gcd(a, b) == 1
    ]
    steps.sort(key=lambda s: float(motion_heading(np.array(s, float))) % (2 * math.pi))
    return np.array(steps, dtype=np.int64)


def sweep_offsets(scene: Any, resolution: float, a: float, b: float) -> np.ndarray:
    """The cells (K, 2), relative to the pose's cell, that the footprint touches while
    it turns in place from heading a to heading b the short way.

    The footprint is placed at headings at most _SWEEP_STEP apart and their
    union is widened by reach x step / 2, the farthest any point of the outline
    lies from its nearest sampled place, so the shape covers the whole sweep."""
    fp = scene.footprint
    turn = float(wrap(b - a))
    n = max(1, math.ceil(abs(turn) / _SWEEP_STEP))
    poses = np.zeros((n + 1, 3))
    poses[:, 2] = a + np.linspace(0.0, turn, n + 1)
    shapes = shapely.polygons(body_to_world(poses, fp.key_points))
    pad = fp.reach * abs(turn) / n / 2  # a mitre (limit >= 1) holds the round buffer
    shape = shapely.union_all(shapes).buffer(pad, join_style="mitre", mitre_limit=2.0)
    shapely.prepare(shape)
    k = math.ceil(fp.reach / resolution) + 2
    gi, gj = (g.ravel() for g in np.mgrid[-k : k + 1, -k : k + 1])
    x, y, h = gi * resolution, gj * resolution, resolution / 2
    touched = shapely.intersects(shape, shapely.box(x - h, y - h, x + h, y + h))
    return np.column_stack([gi[touched], gj[touched]])


class GridTooLarge(Exception):
    """The search has reached more configuration-space cells than max_cells."""


class CSpace:
    """The grid's states, free or not, built tile by tile where the search goes.

    A state is a cell and one of the facings (headings). It is free when the
    cell's centre lies in the planning region, the facing keeps the heading
    rule there (the local axis is looked up once per tile) and the footprint
    at that facing, placed at the centre, touches no occupied cell of the
    grid (so it is free in truth). A pivot between facings p and p + 1 is
    free at a cell when both states and the heading between them keep the
    rule and the footprint's sweep touches no occupied cell. Tiles hold flat
    bytes (i-major) for the search's inner loop; the occupancy tiles
    (OccupancyGrid, heading-free) are shared by every facing.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        space: PlanningSpace,
        facings: np.ndarray,
        max_cells: int,
    ) -> None:
        self.grid, self.space, self.max_cells = grid, space, max_cells
        self.facings = np.asarray(facings, dtype=float).reshape(-1)
        self.tile = grid.tile
        self.free_tiles: dict[tuple[int, int, int], bytes] = {}
        self.pivot_tiles: dict[tuple[int, int, int], bytes] = {}
        self.cells = 0  # configuration-space cells built (one footprint test each)
        self.free_cells = 0
        self._axes: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}
        self._offsets: dict[tuple[str, int], np.ndarray] = {}

    # ----- footprints ----------------------------------------------------------------
    def offsets(self, f: int) -> np.ndarray:
        """The footprint's cells at facing f (OccupancyGrid's rasterization)."""
        key = ("facing", f)
        if key not in self._offsets:
            scene, res = self.space.scene, self.grid.resolution
            self._offsets[key] = OccupancyGrid.build(scene, res, self.facings[f]).offsets
        return self._offsets[key]

    def pivot_offsets(self, p: int) -> np.ndarray:
        """The cells of the footprint's sweep from facing p to facing p + 1."""
        key = ("pivot", p)
        if key not in self._offsets:
            a, b = self.facings[p], self.facings[(p + 1) % len(self.facings)]
            self._offsets[key] = sweep_offsets(self.space.scene, self.grid.resolution, a, b)
        return self._offsets[key]

    # ----- tiles ------------------------------------------------------------------------
    def _axis(self, ti: int, tj: int) -> tuple[np.ndarray, ...]:
        """Inside-the-region flags and the local axis of tile (ti, tj)'s cell centres."""
        key = (ti, tj)
        if key not in self._axes:
            n = self.tile
            ii, jj = np.meshgrid(
                np.arange(ti * n, ti * n + n), np.arange(tj * n, tj * n + n), indexing="ij"
            )
            centres = self.grid.centre_of(np.column_stack([ii.ravel(), jj.ravel()]))
            inside = self.space.inside(centres)
            axis = np.zeros(n * n)
            two_way = np.zeros(n * n, dtype=bool)
            junction = np.zeros(n * n, dtype=bool)
            if inside.any():
                axis[inside], two_way[inside], junction[inside] = self.space.local_axis(
                    centres[inside]
                )
            self._axes[key] = (inside, axis, two_way, junction)
        return self._axes[key]

    def rule_ok(self, ti: int, tj: int, theta: float) -> np.ndarray:
        """Cells (flat) of tile (ti, tj) inside the region where heading theta keeps the rule."""
        inside, axis, two_way, junction = self._axis(ti, tj)
        return inside & self.space.rule_at(np.full(axis.shape, theta), axis, two_way, junction)

    def _blocked(self, ti: int, tj: int, offsets: np.ndarray) -> np.ndarray:
        """Footprint-blocked cells (flat) of tile (ti, tj) for offsets."""
        if self.cells + self.tile**2 > self.max_cells:
            raise GridTooLarge
        self.cells += self.tile**2
        n, (pi, pj) = self.tile, _reach(offsets)
        i0, j0 = ti * n, tj * n
        block = self.grid.occupied_block(i0 - pi, j0 - pj, i0 + n + pi, j0 + n + pj)
        return configuration_space(block, offsets).ravel()

    def free_tile(self, key: tuple[int, int, int]) -> bytes:
        """The free flags of the states of tile (ti, tj) at facing f, flat (i-major)."""
        tile = self.free_tiles.get(key)
        if tile is None:
            ti, tj, f = key
            ok = self.rule_ok(ti, tj, self.facings[f])
            if ok.any():
                ok &= ~self._blocked(ti, tj, self.offsets(f))
            self.free_cells += int(ok.sum())
            tile = self.free_tiles[key] = ok.astype(np.uint8).tobytes()
        return tile

    def pivot_tile(self, key: tuple[int, int, int]) -> bytes:
        """Where the pivot between facings p and p + 1 is free in tile (ti, tj), flat."""
        tile = self.pivot_tiles.get(key)
        if tile is None:
            ti, tj, p = key
            a, b = self.facings[p], self.facings[(p + 1) % len(self.facings)]
            ok = self.rule_ok(ti, tj, a) & self.rule_ok(ti, tj, b)
            ok &= self.rule_ok(ti, tj, a + float(wrap(b - a)) / 2)
            if ok.any():
                ok &= ~self._blocked(ti, tj, self.pivot_offsets(p))
            tile = self.pivot_tiles[key] = ok.astype(np.uint8).tobytes()
        return tile

    def reader(self, pivots: bool) -> Callable[[int, int, int], int]:
        """The search's lookup (i, j, k) -> 1 where free, 0 where not: of the states at
        facing k, or (pivots) of the pivots k (between facings k and k + 1)."""
        n = self.tile
        tiles, build = (
            (self.pivot_tiles, self.pivot_tile) if pivots else (self.free_tiles, self.free_tile)
        )

        def read(i: int, j: int, k: int) -> int:
            ti, li = divmod(i, n)
            tj, lj = divmod(j, n)
            tile = tiles.get((ti, tj, k))
            if tile is None:
                tile = build((ti, tj, k))
            return tile[li * n + lj]

        return read

    def free_states(self, cells: np.ndarray, f: int) -> np.ndarray:
        """Whether the states (cell, f) are free, for cells (N, 2)."""
        n = self.tile
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        out = np.zeros(len(cells), dtype=bool)
        keys = cells // n
        local = (cells[:, 0] % n) * n + cells[:, 1] % n
        for key in {tuple(k) for k in keys.tolist()}:
            mine = np.flatnonzero((keys[:, 0] == key[0]) & (keys[:, 1] == key[1]))
            tile = np.frombuffer(self.free_tile((key[0], key[1], f)), dtype=np.uint8)
            out[mine] = tile[local[mine]] != 0
        return out


class _Found(NamedTuple):
    """A path the search found: poses, the grid's transitions among them as (first
    pose, last pose, (state, next state)), and the start join's index (-1: direct)."""

    path: np.ndarray
    pieces: list[tuple[int, int, tuple[tuple[int, int, int], tuple[int, int, int]]]]
    start_join: int


@dataclass(frozen=True)
class _Join:
    """A straight drive between a pose and a grid state: pivot at the pose onto the
    drive heading psi, drive, pivot onto the other end's heading. swing: psi less
    the pose's heading (rad), the turn that the pivot at the pose sweeps."""

    cost: float
    cell: tuple[int, int]
    facing: int
    psi: float
    swing: float


class GridAStar(Planner):
    """Grid-occupancy A* that faces the way it moves: 8-connected cells, pivot-drive-pivot.

    The search: states are a cell of the occupancy grid of the planning
    space's region (problem.space.region) and a grid heading (the 8
    directions of the moves; 16 with connectivity 16). From a state the
    machine drives one cell along its heading, forwards, or backwards where
    the motion model allows reversing, keeping the heading; or, where pivots
    are allowed, it turns in place to the next grid heading. A state is
    allowed when its cell's centre lies in the region, its heading keeps the
    heading rule there (space.heading_ok: within theta_max of the local drift
    axis, either way along a two-way one, anything in a junction) and the
    footprint at that heading touches no occupied cell (cells that touch rock
    or an obstacle, geometry.OccupancyGrid, rasterized once per heading). A
    move needs every state over the cells of its bounding box free at its
    heading, and a pivot the sweep of the footprint between the two headings
    (sampled every 0.5 deg, widened to cover the arcs between): so whatever
    the grid accepts is collision-free in truth. Configuration-space tiles are
    built per heading where the search goes, in the region only, so the cost
    follows the region and never the mine. Costs are metres driven plus
    pivot_cost x reach per radian pivoted; the heuristic is the straight
    distance to the goal (admissible and consistent).

    Within a drift whose axis lies along a grid heading, only the moves
    along it keep a heading limit below 22.5 deg: no diagonal or lateral
    move does, and outside junctions no pivot between two grid headings
    does, so the machine changes columns only in junctions. The start and
    the goal therefore join the grid by straight drives (pivot at the pose
    onto the drive's heading, drive, pivot onto the state's heading;
    backwards too where reversing is allowed) to any free state up to a
    machine length away (join_length), and, when the goal lies that close,
    the start joins the goal directly. Joins are candidate edges whose
    heading rule is tested when they are made; the machine at both ends of
    the drive is tested exactly when the search first takes one, and the
    whole motion is checked exactly through the space (space.motion_ok,
    python-fcl, at problem.validate_step) lazily: a goal's join when its
    entry is popped, a start's once a path through it is found (the search
    runs again without it if it is refused). A refused pivot at the start or
    the goal bounds, by bisection, the pivots tried there. Where the drift's
    axis is more than theta_max off every grid heading (20-25 deg in a
    bend), no move keeps the rule, and the failure says where; connectivity
    16 has no such gap at 20 deg.

    The path: the start's join, the grid's straight runs, with a pivot at
    each corner (at most 45 deg per pose), and the goal's join, ending with
    the pivot onto the goal's heading. It is checked exactly, whole, through
    the space; a grid motion the exact check refuses (the region or the rule
    between two cell centres) is taken out and the search runs again, up to
    8 times, then the planner fails naming the motion. shortcut replaces runs
    of the path by single turn-drive-turn motions checked the same way.

    heading = "fixed" is the holonomic reference: one heading, the start's,
    every move of the 8-connected grid keeps it (diagonal and lateral moves
    slide), no pivots, and the start and the goal join the free cells within
    two of theirs by slides; only the goal's final pivot turns. Motion class
    HOLONOMIC.

    Deterministic: the seed is not used. Stats: expansions (states closed);
    collision_checks (one footprint test per configuration-space cell built,
    plus the exact checker's poses); search_time_s (the whole plan);
    smoothing_time_s (the shortcut pass, else 0.0); grid_cells (cells of the
    occupancy tiles built), occupancy_tiles, cspace_tiles, free_cells (free
    states of the tiles built), resolution_m, join_checks (joins checked
    exactly), joins_refused, repairs, cell_path_cells and
    cell_path_length_m (the states between the joins and the length driven
    on the grid).

    Parameters:
        heading: "motion" (default: the machine faces the way it moves) or
            "fixed" (the start's heading throughout: the sliding reference).
        connectivity: 8 (default) or 16 (adds the knight's moves, headings
            26.6 deg apart at most).
        resolution: cell size in metres; 0.0 (default) means
            resolution_frac * W_b, scaled to the machine.
        resolution_frac: cell size as a fraction of the body width W_b when
            resolution is 0 (default 0.05: 17.5 cm for the roadheader, 1 cm
            for the 0.2 m lab robot).
        join_length: how far the start and the goal may join the grid, in
            machine lengths; 0.0 (default) means one machine length for
            heading "motion" and the cells within two of the pose's cell for
            "fixed" (a slide may go any way).
        pivot_cost: the cost of a pivot per radian, in multiples of the
            footprint's reach (default 0.1): the path prefers fewer turns.
        thin: keep only the poses where the motion changes (default true);
            the path's geometry is unchanged.
        shortcut: replace runs of the path by single turn-drive-turn motions
            (slides for heading "fixed"), each checked exactly (default false).
        max_cells: fail once the search would build more configuration-space
            cells than this (default 4000000).
        max_expansions: fail once this many states are closed (0, the
            default: no limit); a work budget that does not depend on speed.
    """

    default_budget_s = 10.0

    @dataclass(frozen=True)
    class Params:
        heading: str = "motion"
        connectivity: int = 8
        resolution: float = 0.0
        resolution_frac: float = 0.05
        join_length: float = 0.0
        pivot_cost: float = 0.1
        thin: bool = True
        shortcut: bool = False
        max_cells: int = 4_000_000
        max_expansions: int = 0

        def check(self) -> str:
            if self.heading not in ("motion", "fixed"):
                return f"heading must be 'motion' or 'fixed' (got {self.heading!r})"
            if self.connectivity not in (8, 16):
                return f"connectivity must be 8 or 16 (got {self.connectivity})"
            if self.resolution < 0:
                return f"resolution must be >= 0 (0 = auto), got {self.resolution}"
            if not self.resolution_frac > 0:
                return f"resolution_frac must be > 0, got {self.resolution_frac}"
            if self.join_length < 0:
                return f"join_length must be >= 0 (0 = auto), got {self.join_length}"
            if self.pivot_cost < 0:
                return f"pivot_cost must be >= 0, got {self.pivot_cost}"
            if self.max_cells < 1:
                return f"max_cells must be >= 1, got {self.max_cells}"
            if self.max_expansions < 0:
                return f"max_expansions must be >= 0 (0 = no limit), got {self.max_expansions}"
            return ""

    def motion_class(self) -> str:
        """MACHINE: it faces the way it moves; HOLONOMIC for the fixed heading (slides)."""
        return MACHINE if self.params.heading == "motion" else HOLONOMIC

    def resolution_for(self, scene: Any) -> float:
        """The cell size used on scene, in metres."""
        p = self.params
        return p.resolution if p.resolution > 0 else p.resolution_frac * scene.footprint.W_b

    def plan(self, problem: Problem) -> PlanResult:
        t0 = time.perf_counter()
        deadline = Deadline(problem.time_budget_s)
        space = problem.space
        run = _Run(self.params, problem, space, self.resolution_for(problem.scene), deadline)
        refused = check_start_goal(problem, run.exact)
        if refused is None and self.params.heading == "motion":
            refused = reverse_refusal(problem)
        if refused:
            return run.result(refused.status, None, refused.message, t0)
        if deadline.expired():
            return run.result(Status.TIMEOUT, None, "time budget spent before the search", t0)
        try:
            status, path, message = run.solve()
        except GridTooLarge:
            status, path = Status.FAILED, None
            message = (
                f"the search reached {run.cspace.cells} configuration-space cells at "
                f"{run.res:g} m (max_cells {self.params.max_cells}); raise resolution"
            )
        return run.result(status, path, message, t0)


class _Run:
    """One plan(): the grid, its states, the joins, the search and the path."""

    def __init__(
        self,
        params: GridAStar.Params,
        problem: Problem,
        space: PlanningSpace,
        res: float,
        deadline: Deadline,
    ) -> None:
        self.p, self.space, self.res = params, space, res
        self.deadline = deadline
        self.scene = problem.scene
        self.motion = problem.scene.motion
        self.exact: SpaceChecker = space.checker("exact")
        self.step = problem.validate_step
        self.start, self.goal = problem.start_pose, problem.goal_pose
        self.fixed = params.heading == "fixed"
        steps = grid_steps(8 if self.fixed else params.connectivity)
        if self.fixed:
            facings = np.array([self.start[2]])
        else:
            facings = motion_heading(steps.astype(float))
        self.steps, self.facings = steps, facings
        self.grid = OccupancyGrid.build(problem.scene, res)
        self.cspace = CSpace(self.grid, space, self.facings, params.max_cells)
        self.pivot_m = params.pivot_cost * problem.scene.footprint.reach
        if params.join_length > 0:
            self.join_radius = params.join_length * problem.scene.footprint.length
        elif self.fixed:  # the nearest cells: a slide may go any way
            self.join_radius = 2 * math.sqrt(2) * res
        else:  # room for a drive within the heading rule
            self.join_radius = problem.scene.footprint.length
        self.stats: dict[str, Any] = {
            "expansions": 0,
            "collision_checks": 0,
            "search_time_s": 0.0,
            "smoothing_time_s": 0.0,
            "grid_cells": 0,
            "resolution_m": res,
            "join_checks": 0,
            "joins_refused": 0,
            "repairs": 0,
        }
        self._verdicts: dict[Any, bool] = {}
        # The largest pivot at the start / the goal, each way (True: left), found exact.
        self._swing_limit = {end: {True: math.inf, False: math.inf} for end in ("start", "goal")}

    def result(
        self, status: Status, path: np.ndarray | None, message: str, t0: float
    ) -> PlanResult:
        stats = self.stats
        stats["search_time_s"] = time.perf_counter() - t0 - stats["smoothing_time_s"]
        stats["grid_cells"] = self.grid.cells_built
        stats["occupancy_tiles"] = self.grid.tiles_built
        stats["cspace_tiles"] = len(self.cspace.free_tiles) + len(self.cspace.pivot_tiles)
        stats["free_cells"] = self.cspace.free_cells
        stats["collision_checks"] = self.cspace.cells + self.exact.checks
        return PlanResult(status, path, dict(stats), message)

    # ----- motions -----------------------------------------------------------------------
    def state_pose(self, state: tuple[int, int, int]) -> np.ndarray:
        i, j, f = state
        return np.array([*self.grid.centre_of(np.array([i, j])), self.facings[f]])

    def turn(self, pose: np.ndarray, theta: float) -> np.ndarray:
        """The poses after pose of a pivot onto theta (none when already there)."""
        turn = float(wrap(theta - pose[2]))
        if abs(turn) <= _SAME:
            return np.zeros((0, 3))
        return self.space.pivot(pose, turn)[1:]

    def drive(self, a: np.ndarray, b: np.ndarray, psi: float) -> np.ndarray:
        """a, pivot onto psi, straight to b's point, pivot onto b's heading."""
        out = [a[None]]
        if math.hypot(b[0] - a[0], b[1] - a[1]) > self.space.still:
            out.append(self.turn(a, psi))
            mid = np.array([b[0], b[1], psi])
            out.append(mid[None])
            out.append(self.turn(mid, b[2]))
        else:
            out.append(self.turn(a, b[2]))
        path = np.vstack(out)
        path[-1] = b
        return path

    def join_motion(self, join: _Join, leaving: bool) -> np.ndarray:
        """The poses of a join, from the start to its state or from its state to the goal."""
        state = self.state_pose((*join.cell, join.facing))
        if leaving:
            return self.drive(self.start, state, join.psi)
        return self.drive(state, self.goal, join.psi)

    def verified(self, key: Any, poses: np.ndarray) -> bool:
        """Whether the machine may make the motion, checked exactly once per key."""
        if key not in self._verdicts:
            self._verdicts[key] = self.space.motion_ok(poses, self.exact, step=self.step)
        return self._verdicts[key]

    # ----- joins -------------------------------------------------------------------------------
    def joins(self, pose: np.ndarray, leaving: bool) -> list[_Join]:
        """The candidate joins of pose with the grid's free states within join_length,
        whose poses keep the heading rule (tested on the local axis of the pose and of
        each cell, looked up once)."""
        space, grid = self.space, self.grid
        radius = self.join_radius
        lo = grid.cell_of(pose[:2] - radius)[0]
        hi = grid.cell_of(pose[:2] + radius)[0]
        ii, jj = np.meshgrid(
            np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij"
        )
        cells = np.column_stack([ii.ravel(), jj.ravel()])
        centres = grid.centre_of(cells)
        d = centres - pose[:2] if leaving else pose[:2] - centres
        dist = np.hypot(d[:, 0], d[:, 1])
        keep = (dist <= radius) & space.inside(centres)
        cells, centres, d, dist = cells[keep], centres[keep], d[keep], dist[keep]
        if not len(cells):
            return []
        axis, two_way, junction = space.local_axis(centres)
        p_axis, p_two, p_junction = space.local_axis(pose[None, :2])

        def rule(theta: np.ndarray, at_pose: bool) -> np.ndarray:
            if at_pose:
                return space.rule_at(theta, p_axis, p_two, p_junction)
            return space.rule_at(theta, axis, two_way, junction)

        still = dist <= space.still
        if self.fixed:
            options = [np.full(len(cells), self.facings[0])]
        else:
            options = [motion_heading(d)]
            if self.motion.reverse:
                options.append(wrap(options[0] + math.pi))
        out: list[_Join] = []
        for f, h_f in enumerate(self.facings):
            for psi in options:
                psi = np.where(still, h_f, psi)
                swing = wrap(psi - pose[2])
                turn_pose = np.abs(swing)
                turn_cell = np.abs(wrap(h_f - psi))
                ok = rule(psi, True) & rule(psi, False) & rule(np.full(len(psi), h_f), False)
                ok &= rule(pose[2] + wrap(psi - pose[2]) / 2, True)
                ok &= rule(psi + wrap(h_f - psi) / 2, False)
                if not self.motion.pivot:
                    ok &= (turn_pose <= _SAME) & (turn_cell <= _SAME)
                if not ok.any():
                    continue
                idx = np.flatnonzero(ok)
                idx = idx[self.cspace.free_states(cells[idx], f)]
                cost = dist[idx] + self.pivot_m * (turn_pose[idx] + turn_cell[idx])
                out.extend(
                    _Join(
                        c, (int(cells[k, 0]), int(cells[k, 1])), f, float(psi[k]), float(swing[k])
                    )
                    for c, k in zip(cost.tolist(), idx.tolist(), strict=True)
                )
        out.sort(key=lambda j: (j.cost, j.cell, j.facing, j.psi))
        return out

    def direct(self) -> np.ndarray | None:
        """The start's direct drive to the goal, when it lies within join_length."""
        radius = self.join_radius
        d = self.goal[:2] - self.start[:2]
        if math.hypot(*d) > radius:
            return None
        if self.fixed:
            return self.drive(self.start, self.goal, self.facings[0])
        options = [float(motion_heading(d))]
        if self.motion.reverse:
            options.append(float(wrap(options[0] + math.pi)))
        best = min(
            options, key=lambda psi: abs(wrap(psi - self.start[2])) + abs(wrap(self.goal[2] - psi))
        )
        return self.drive(self.start, self.goal, best)

    # ----- the search ----------------------------------------------------------------------------
    def solve(self) -> tuple[Status, np.ndarray | None, str]:
        """Search, check the path exactly, and search again without what it refuses."""
        starts = self.joins(self.start, leaving=True)
        ends = self.joins(self.goal, leaving=False)
        direct = self.direct()
        if not starts and direct is None:
            return Status.FAILED, None, self._no_join("start")
        if not ends and direct is None:
            return Status.FAILED, None, self._no_join("goal")
        refused: set[int] = set()  # start joins the exact check refused
        forbidden: set[tuple[tuple[int, int, int], tuple[int, int, int]]] = set()
        while True:
            found = self.search(starts, ends, direct, refused, forbidden)
            if not isinstance(found, _Found):
                return found
            k = found.start_join
            if k >= 0 and not self._check_join(("start", k), self.join_motion(starts[k], True)):
                refused.add(k)
                self._learn("start", starts[k])
                continue
            bad = self.refused_piece(found.path, found.pieces)
            if bad is None:
                return Status.SOLVED, self.finish(found.path), ""
            where, transition = bad
            at = ", ".join(f"{v:.3f}" for v in where)
            if transition is None:
                return Status.FAILED, None, f"the exact check refused the path at ({at})"
            if self.stats["repairs"] == _REPAIRS:
                message = f"the exact check refused a grid motion at ({at}) after "
                return Status.FAILED, None, message + f"{_REPAIRS} repairs"
            forbidden.add(transition)
            self.stats["repairs"] += 1

    def _no_join(self, which: str) -> str:
        at = ""
        if self.fixed:
            at = f" at the fixed heading ({math.degrees(self.facings[0]):.1f} deg, the start's)"
        return (
            f"no free grid state joins the {which} within {self.join_radius:.3g} m{at}: every "
            "candidate breaks the heading rule or is blocked on the grid"
        )

    def search(
        self,
        starts: list[_Join],
        ends: list[_Join],
        direct: np.ndarray | None,
        refused: set[int],
        forbidden: set[tuple[tuple[int, int, int], tuple[int, int, int]]],
    ) -> _Found | tuple[Status, None, str]:
        """A* from the start's joins to the goal's, without the refused start joins and
        the forbidden grid transitions: the path found, or (status, None, message).

        Joins are taken lazily: a goal join is checked exactly when its entry
        is popped (dropped if refused), a start join once a path through it
        is found (solve() searches again without it if refused)."""
        cs, grid, deadline = self.cspace, self.grid, self.deadline
        res = self.res
        ox, oy = grid.origin
        gx, gy = float(self.goal[0]), float(self.goal[1])
        moves = self._moves()
        pivots = self._pivots()
        goal_of: dict[tuple[int, int, int], list[int]] = {}
        for k, join in enumerate(ends):
            goal_of.setdefault((*join.cell, join.facing), []).append(k)

        free, pivot_free = cs.reader(pivots=False), cs.reader(pivots=True)

        def h(i: int, j: int) -> float:
            return math.hypot(ox + i * res - gx, oy + j * res - gy)

        heap: list[tuple] = []
        count = 0
        for k, join in enumerate(starts):
            if k in refused or not self._swing_ok("start", join):
                continue
            hv = h(*join.cell)
            heap.append(
                (join.cost + hv, hv, count, join.cost, (*join.cell, join.facing), None, _START, k)
            )
            count += 1
        if direct is not None:
            length = float(np.hypot(*np.diff(direct[:, :2], axis=0).T).sum())
            turned = float(np.abs(wrap(np.diff(direct[:, 2]))).sum())
            cost = length + self.pivot_m * turned
            heap.append((cost, 0.0, count, cost, None, None, _GOAL, -1))
            count += 1
        heapq.heapify(heap)
        best: dict[tuple[int, int, int], float] = {}
        parent: dict[tuple[int, int, int], tuple[Any, int]] = {}
        closed: set[tuple[int, int, int]] = set()
        expansions = self.stats["expansions"]
        limit = self.p.max_expansions
        nearest = (math.inf, None)
        while heap:
            _, hv, _, g, state, pred, kind, ref = heapq.heappop(heap)
            if kind == _GOAL:
                if ref < 0:
                    motion = direct
                elif self._swing_ok("goal", ends[ref]) and self._ends_free(ends, ref, False):
                    motion = self.join_motion(ends[ref], leaving=False)
                else:
                    continue
                if not self._check_join(("goal", ref), motion):
                    if ref >= 0:
                        self._learn("goal", ends[ref])
                    if deadline.expired():
                        self.stats["expansions"] = expansions
                        return (
                            Status.TIMEOUT,
                            None,
                            f"time budget spent after {expansions} expansions",
                        )
                    continue
                self.stats["expansions"] = expansions
                return self._path(pred, parent, starts, motion)
            if state in closed:
                continue
            if kind == _GRID and g > best.get(state, math.inf):
                continue
            if kind == _START and not self._ends_free(starts, ref, True):
                continue
            closed.add(state)
            parent[state] = (pred, ref if kind == _START else -1)
            expansions += 1
            if hv < nearest[0]:
                nearest = (hv, state)
            if limit and expansions >= limit:
                self.stats["expansions"] = expansions
                return Status.FAILED, None, f"expansion budget spent (max_expansions {limit})"
            if expansions % _DEADLINE_EVERY == 0 and deadline.expired():
                self.stats["expansions"] = expansions
                return Status.TIMEOUT, None, f"time budget spent after {expansions} expansions"
            i, j, f = state
            for k in goal_of.get(state, ()):
                gv = g + ends[k].cost
                heapq.heappush(heap, (gv, 0.0, count, gv, None, state, _GOAL, k))
                count += 1
            succ = [
                ((i + di, j + dj, f), cost)
                for di, dj, cost, sides in moves[f]
                if free(i + di, j + dj, f) and all(free(i + a, j + b, f) for a, b in sides)
            ]
            succ += [
                ((i, j, f2), cost)
                for f2, p, cost in pivots[f]
                if free(i, j, f2) and pivot_free(i, j, p)
            ]
            for v, cost in succ:
                if v in closed or (forbidden and (state, v) in forbidden):
                    continue
                gv = g + cost
                if gv < best.get(v, math.inf):
                    best[v] = gv
                    hn = hv if v[2] != f else h(v[0], v[1])
                    heapq.heappush(heap, (gv + hn, hn, count, gv, v, state, _GRID, -1))
                    count += 1
        self.stats["expansions"] = expansions
        return Status.FAILED, None, self._exhausted(expansions, nearest)

    def _check_join(self, key: Any, motion: np.ndarray) -> bool:
        fresh = key not in self._verdicts
        ok = self.verified(key, motion)
        if fresh:
            self.stats["join_checks"] += 1
            self.stats["joins_refused"] += int(not ok)
        return ok

    def _ends_free(self, joins: list[_Join], k: int, leaving: bool) -> bool:
        """Join k's quick exact test, before its whole motion is checked: the machine
        at both ends of its drive is free."""
        key = ("ends", leaving, k)
        if key not in self._verdicts:
            join = joins[k]
            state = self.state_pose((*join.cell, join.facing))
            pose = self.start if leaving else self.goal
            ends = np.array([[*pose[:2], join.psi], [*state[:2], join.psi]])
            self.exact.checks += 2
            self._verdicts[key] = not bool(self.space.collides(ends).any())
        return self._verdicts[key]

    def _swing_ok(self, which: str, join: _Join) -> bool:
        """Whether the join's pivot at its pose stays within what the exact check allows."""
        return abs(join.swing) <= self._swing_limit[which][join.swing > 0]

    def _learn(self, which: str, join: _Join) -> None:
        """After a refused join: when the pivot at its pose alone is refused, bisect for
        the largest pivot that way the exact check accepts; joins that pivot farther
        there are refused without a check (a smaller pivot is part of a larger one)."""
        angle = abs(join.swing)
        if angle <= _SAME:
            return
        pose = self.start if which == "start" else self.goal
        side = math.copysign(1.0, join.swing)

        def ok(turn: float) -> bool:
            motion = self.space.pivot(pose, side * turn)
            return self.space.motion_ok(motion, self.exact, step=self.step)

        if ok(angle):
            return
        lo, hi = 0.0, angle
        while hi - lo > _BISECT_RAD:
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        limits = self._swing_limit[which]
        limits[join.swing > 0] = min(limits[join.swing > 0], lo)

    def _moves(self) -> list[list[tuple[int, int, float, tuple]]]:
        """Per facing: (di, dj, cost in m, the other cells of the move's box)."""
        res = self.res
        out = []
        for f in range(len(self.facings)):
            if self.fixed:
                steps = list(self.steps)
            else:
                steps = [self.steps[f]] + ([-self.steps[f]] if self.motion.reverse else [])
            mine = []
            for di, dj in (tuple(int(v) for v in s) for s in steps):
                box = [
                    (a, b)
                    for a in range(min(0, di), max(0, di) + 1)
                    for b in range(min(0, dj), max(0, dj) + 1)
                    if (a, b) not in ((0, 0), (di, dj))
                ]
                mine.append((di, dj, res * math.hypot(di, dj), tuple(box)))
            out.append(mine)
        return out

    def _pivots(self) -> list[list[tuple[int, int, float]]]:
        """Per facing: (next facing, pivot index, cost) of the pivots to its neighbours."""
        k = len(self.facings)
        if self.fixed or not self.motion.pivot or k < 2:
            return [[] for _ in range(k)]
        out = []
        for f in range(k):
            up, down = (f + 1) % k, (f - 1) % k
            mine = []
            for f2, p in ((up, f), (down, down)):
                turned = abs(float(wrap(self.facings[f2] - self.facings[f])))
                mine.append((f2, p, self.pivot_m * turned))
            out.append(mine)
        return out

    def _exhausted(self, expansions: int, nearest: tuple[float, Any]) -> str:
        message = f"no grid path: the open list ran empty after {expansions} expansions"
        if nearest[1] is not None:
            x, y, _ = self.state_pose(nearest[1])
            message += f", {nearest[0]:.3g} m from the goal at best ({x:.2f}, {y:.2f})"
        if self.stats["joins_refused"]:
            message += f"; the exact check refused {self.stats['joins_refused']} joins"
        gap = self._heading_gap()
        return message + (f"; {gap}" if gap else "")

    def _heading_gap(self) -> str:
        """Where along the shortest route no grid heading keeps the rule, if anywhere."""
        route = self.space.route
        if route is None or len(route.line) < 2:
            return ""
        line = shapely.LineString(route.line)
        s = np.arange(0.0, line.length, 0.5)
        pts = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
        axis, two_way, junction = self.space.local_axis(pts)
        ok = np.zeros(len(pts), dtype=bool)
        for h_f in self.facings:
            ok |= self.space.rule_at(np.full(len(pts), h_f), axis, two_way, junction)
        if ok.all():
            return ""
        k = int(np.flatnonzero(~ok)[0])
        off = np.abs(wrap(self.facings[:, None] - axis[k])).min()
        what = (
            "the fixed heading"
            if self.fixed
            else f"every one of the {len(self.facings)} grid headings"
        )
        return (
            f"at ({pts[k, 0]:.1f}, {pts[k, 1]:.1f}) on the shortest route the drift axis runs at "
            f"{math.degrees(float(wrap(axis[k]))):.1f} deg and {what} lies more than theta_max "
            f"({math.degrees(self.space.theta_max):g} deg) off it (nearest {math.degrees(off):.1f} "
            "deg): no move keeps the heading rule there"
        )

    # ----- the path -------------------------------------------------------------------------------
    def _path(
        self, last: Any, parent: dict, starts: list[_Join], goal_motion: np.ndarray
    ) -> _Found:
        """The path found: its poses from the start to the goal, the grid's pieces among
        them and the start join (-1 for the direct drive)."""
        if last is None:  # the direct drive
            self.stats["cell_path_cells"] = 0
            self.stats["cell_path_length_m"] = 0.0
            return _Found(goal_motion, [], -1)
        chain = [last]
        while parent[chain[-1]][0] is not None:
            chain.append(parent[chain[-1]][0])
        chain.reverse()
        start_ref = parent[chain[0]][1]
        first = self.join_motion(starts[start_ref], leaving=True)
        states = np.array([self.state_pose(s) for s in chain])
        self.stats["cell_path_cells"] = len(chain)
        self.stats["cell_path_length_m"] = float(np.hypot(*np.diff(states[:, :2], axis=0).T).sum())
        k0 = len(first) - 1
        path = np.vstack([first[:-1], states, goal_motion[1:]])
        pieces = [(k0 + m, k0 + m + 1, (chain[m], chain[m + 1])) for m in range(len(chain) - 1)]
        return _Found(path, pieces, start_ref)

    def refused_piece(self, path: np.ndarray, pieces: list) -> tuple | None:
        """None when the exact check accepts the whole path; else the first pose of the
        refused grid transition and the transition (None when no grid transition is
        refused on its own: the joins were checked on their own too)."""
        if self.space.motion_ok(path, self.exact, step=self.step):
            return None

        def ok(lo: int, hi: int) -> bool:  # pieces lo .. hi - 1
            return self.space.motion_ok(
                path[pieces[lo][0] : pieces[hi - 1][1] + 1], self.exact, step=self.step
            )

        lo, hi = 0, len(pieces)
        while hi - lo > 1:  # a refused piece in lo .. hi - 1, if any
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if ok(lo, mid) else (lo, mid)
        if not pieces or ok(lo, lo + 1):
            return tuple(path[0]), None
        return tuple(path[pieces[lo][0]]), pieces[lo][2]

    def finish(self, path: np.ndarray) -> np.ndarray:
        """Thinned and, with shortcut, shortened; the problem's exact start and goal."""
        if self.p.thin:
            path = thin(path)
        if self.p.shortcut:
            t = time.perf_counter()
            path = self.shortcut(path)
            self.stats["smoothing_time_s"] = time.perf_counter() - t
        return path

    def connect(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The one motion a -> b of the mode: turn-drive-turn, or a slide for "fixed"."""
        if self.fixed:
            return np.stack([a, b])
        return self.space.turn_drive_turn(a, b)

    def shortcut(self, path: np.ndarray) -> np.ndarray:
        """Greedy shortcuts: from each kept pose, the farthest later pose that one
        motion reaches, checked exactly."""
        out = [path[0]]
        k = 0
        while k < len(path) - 1:
            for m in range(len(path) - 1, k, -1):
                if m == k + 1:
                    out.extend(path[k + 1 : m + 1])
                    break
                motion = self.connect(path[k], path[m])
                if motion is not None and self.space.motion_ok(motion, self.exact, step=self.step):
                    out.extend(motion[1:])
                    break
            k = m
        return np.array(out)


def thin(path: np.ndarray) -> np.ndarray:
    """The path without the poses inside straight runs (same heading, same direction)
    and without repeated poses; its geometry is unchanged."""
    keep = np.concatenate([[True], np.any(np.abs(np.diff(path, axis=0)) > _SAME, axis=1)])
    path = path[keep]
    if len(path) < 3:
        return path if len(path) > 1 else np.vstack([path, path])
    d1, d2 = path[1:-1] - path[:-2], path[2:] - path[1:-1]
    turn = (np.abs(d1[:, 2]) > _SAME) | (np.abs(d2[:, 2]) > _SAME)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    dot = d1[:, 0] * d2[:, 0] + d1[:, 1] * d2[:, 1]
    scale = np.hypot(d1[:, 0], d1[:, 1]) * np.hypot(d2[:, 0], d2[:, 1])
    bend = (np.abs(cross) > 1e-9 * scale) | (dot <= 0)
    return path[np.concatenate([[True], turn | bend, [True]])]
