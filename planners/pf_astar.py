"""pf-astar (the paper's improved A*) and weighted-astar (step 1 of the ablation ladder).

Both search the same heading-limited lattice (Sec. 3.3.1, Fig. 8 right) and
reject every motion on which the collision predictor exceeds T (Algorithm 2,
line 12). They differ in what the paper changed:

- pf-astar: f = g + b h + k |theta_c - theta_e|, with b exp(P_U) h in place
  of b h where P_U > P_T (Eq. 13); Bezier smoothing of the corners (Sec. 3.4).
  Its switches k = 0, exp_risk = false and smooth = false take each of the
  three away, which gives the ladder's rungs L2 and L3 (bench/report_ladder.py).
- weighted-astar: f = g + b h (Eq. 11) on the same lattice, no smoothing:
  the ladder's L1. The paper's own "before" method, weighted A* on the
  8-connected grid of Fig. 8 (left), is astar-conventional (L0).

The machine's heading is the direction of its motion (reversed when it drives
backwards), so a lattice path turns in place at its waypoints; a smoothed
path turns along its curves instead.

b defaults to 2.0 for both (the b sweep of docs/paper-readings.md section 6:
the fewest expansions whose median lengths stay within 0.5 % of b = 1's), so
that the ladder's rungs share it and each adds one thing.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from tunnelbench.geometry import densify_polylines, motion_heading, wrap
from tunnelbench.geometry.motion import segments
from tunnelbench.planners.base import (
    CollisionChecker,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Status,
    check_start_goal,
    collision_model_problem,
    register,
    reverse_refusal,
)
from tunnelbench.planners.frames import FrameError, RouteFrame
from tunnelbench.planners.smoothing import Corner, max_sample_turn, plan_corners, sample_corner

# Below this slip tolerance (deg) curves are sampled as if it were this one; the
# validator then judges the chords.
_MIN_SLIP_DEG = 0.5


@dataclass(frozen=True)
class _Evaluation:
    """How the search ranks its states (Eq. 11, or Eq. 13 with risk_heuristic), fixed
    for one plan()."""

    b: float
    k: float
    risk_heuristic: bool
    P_T: float


@dataclass
class _Outcome:
    waypoints: np.ndarray | None
    expansions: int
    timed_out: bool


def _heading(d: np.ndarray, direction: float) -> np.ndarray:
    """Machine heading for motion vectors d: along them, or against when reversing."""
    return motion_heading(direction * np.asarray(d, dtype=float))


class _LatticePlanner(Planner):
    """Shared lattice search; subclasses choose the evaluation and smoothing."""

    default_budget_s = 5.0

    def _settings(self, problem: Problem) -> _Evaluation:
        raise NotImplementedError

    def _smooth(self) -> bool:
        return False

    def _check_step(self, problem: Problem) -> float:
        p = self.params
        return p.check_step_m or p.check_frac * problem.scene.footprint.W_b

    def plan(self, problem: Problem) -> PlanResult:
        p = self.params
        deadline = Deadline(problem.time_budget_s)
        t0 = time.perf_counter()
        checker = CollisionChecker(problem.scene, p.collision)
        stats: dict[str, Any] = {
            "expansions": 0,
            "collision_checks": 0,
            "search_time_s": 0.0,
            "smoothing_time_s": 0.0,
            "smoothing_fallbacks": 0,
            "corners": 0,
        }
        refused = check_start_goal(problem, checker) or reverse_refusal(problem)
        if refused:
            stats["collision_checks"] = checker.checks
            return PlanResult(refused.status, None, stats, refused.message)
        if problem.motion.kind == "tracked" and not problem.motion.pivot:
            message = "the lattice turns in place at its nodes and the motion model forbids pivots"
            return PlanResult(Status.FAILED, None, stats, message)
        try:
            geo = _lattice(problem, p)
        except NoLattice as exc:
            stats["collision_checks"] = checker.checks
            return PlanResult(Status.FAILED, None, stats, str(exc))
        check = self._check_step(problem)
        search = _LatticeSearch(p, self._settings(problem), problem, checker, check, geo)
        outcome = search.run(deadline)
        stats["expansions"] = outcome.expansions
        stats["search_time_s"] = time.perf_counter() - t0
        if outcome.waypoints is None:
            stats["collision_checks"] = checker.checks
            if outcome.timed_out:
                message = f"time budget spent after {outcome.expansions} expansions"
                return PlanResult(Status.TIMEOUT, None, stats, message)
            return PlanResult(Status.FAILED, None, stats, "no lattice path")
        t1 = time.perf_counter()
        corners: list[Corner] = []
        if self._smooth():
            corners, fallbacks = self._smooth_corners(problem, checker, outcome.waypoints, geo)
            stats["smoothing_fallbacks"] = fallbacks
            stats["corners"] = len(corners)
        path = _assemble(outcome.waypoints, corners, geo.direction, problem, check)
        path = geo.continuous(path)
        stats["smoothing_time_s"] = time.perf_counter() - t1 if self._smooth() else 0.0
        stats["waypoints"] = len(outcome.waypoints)
        stats["collision_checks"] = checker.checks
        return PlanResult(Status.SOLVED, path, stats)

    # ----- smoothing (Sec. 3.4) -------------------------------------------------
    def _smooth_corners(
        self,
        problem: Problem,
        checker: CollisionChecker,
        waypoints: np.ndarray,
        geo: _StraightLattice | _RouteLattice,
    ) -> tuple[list[Corner], int]:
        """Corners that pass the collision model and the heading limit.

        Every candidate curve is checked in one batched call; a curve that
        collides or breaks the limit falls back to the unsmoothed corner.
        """
        p = self.params
        corners = plan_corners(waypoints, p.min_turn_rad, p.corner_reach)
        if not corners:
            return [], 0
        spacing = self._check_step(problem)
        max_turn = _max_sample_turn(problem)
        poses, owner = [], []
        limit_ok = []
        for idx, c in enumerate(corners):
            pts, tan = sample_corner(c, spacing, max_turn)
            pose = np.column_stack([pts, _heading(tan, geo.direction)])
            limit_ok.append(
                geo.poses_keep_limit(pose)
                and max_sample_turn(tan) <= max_turn
                and _drivable_curve(pose, problem)
            )
            poses.append(pose)
            owner.append(np.full(len(pose) - 1, idx))
        starts = np.vstack([q[:-1] for q in poses])
        stops = np.vstack([q[1:] for q in poses])
        free = checker.motions_free(starts, stops, spacing)
        owner_a = np.concatenate(owner)
        blocked = np.bincount(owner_a, weights=~free, minlength=len(corners)) > 0
        kept = [c for c, b, ok in zip(corners, blocked, limit_ok, strict=True) if ok and not b]
        return kept, len(corners) - len(kept)


# ----- where the lattice lies: a corridor's straight lattice, or a route frame ------
class NoLattice(Exception):
    """The query has no lattice (or grid): its message says why (a failed plan, not an
    error)."""


@dataclass
class _Children:
    """The steps out of one node: arrival poses (m, 3), and per step whether it is
    usable (lateral bound, heading limit), its length, its heading for Eq. 13's
    k term, and the heuristic at its arrival."""

    arrive: np.ndarray
    usable: list[bool]
    length: list[float]
    heading: list[float]
    h: list[float]


class _StraightLattice:
    """The lattice of a version-1 corridor: the frame is the identity up to a
    shift (l = x, s = the distance along y from the start), so it is computed
    in world coordinates directly, as in the paper, with relative motion tables
    shared by all nodes."""

    def __init__(self, problem: Problem) -> None:
        self.sx, self.sy, self.sth = problem.start
        self.gx, self.gy, self.gth = problem.goal
        self.direction = 1.0 if self.gy >= self.sy else -1.0
        self.span = abs(self.gy - self.sy)
        self.width = problem.scene.tunnel.width
        self.half = self.width / 2
        self.theta_max = problem.theta_max
        self.goal_heading = self.gth  # theta_e of Eq. 13
        self.start_heading = self.sth

    def setup(self, step: float, lateral: float, n: int, reach: float, check: float) -> None:
        self.step, self.lateral, self.reach, self.check = step, lateral, reach, check
        offsets = np.arange(-n, n + 1)
        self.shifts = offsets * lateral
        self.headings = _heading(
            np.column_stack([self.shifts, np.full(len(offsets), self.direction * step)]),
            self.direction,
        )
        self.m = len(offsets)
        self.shifts_l = self.shifts.tolist()
        self.headings_l = self.headings.tolist()
        self.lengths_l = [math.hypot(s, step) for s in self.shifts_l]
        # Poses of every child motion relative to the parent, per entering step:
        # turn in place onto the step's heading, then drive one step. The last
        # pose of each child's block is its arrival at the child node.
        zero = 0 * self.shifts
        self.turn_to = np.column_stack([zero, zero, self.headings])
        arrive = np.column_stack(
            [self.shifts, np.full(self.m, self.direction * step), self.headings]
        )
        self.straight = _motion_poses(self.turn_to, arrive, reach, check)
        self.enter_heading = {-1: self.sth, **{c: float(self.headings[c]) for c in range(self.m)}}
        self.tables: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def node_xy(self, state: tuple) -> tuple[float, float]:
        return self.sx + state[0] * self.lateral, self.sy + self.direction * state[1] * self.step

    def table(self, entered: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Relative poses of the motions out of a node entered by step `entered`,
        grouped by child step: (poses, first index, last index)."""
        if entered not in self.tables:
            m = self.m
            here = np.zeros((m, 3))
            here[:, 2] = self.enter_heading[entered]
            pivot = _motion_poses(here, self.turn_to, self.reach, self.check)
            poses = np.vstack([pivot[0], self.straight[0]])
            owner = np.concatenate([pivot[1], self.straight[1]])
            order = np.argsort(owner, kind="stable")
            starts = np.searchsorted(owner[order], np.arange(m))
            ends = np.append(starts[1:], len(order)) - 1
            self.tables[entered] = (poses[order], starts, ends)
        return self.tables[entered]

    def motion(
        self, via: tuple, entered_via: int, heading_in: float, node: tuple, c: int, theta: float
    ) -> np.ndarray:
        """Poses of the motion from state via along step c: turn, then drive."""
        poses, starts, ends = self.table(entered_via)
        vx, vy = self.node_xy(via)
        return poses[starts[c] : ends[c] + 1] + np.array([vx, vy, 0.0])

    def children(self, node: tuple, x: float, y: float) -> _Children:
        cy = y + self.direction * self.step
        arrive = np.column_stack([x + self.shifts, np.full(self.m, cy), self.headings])
        xs = [x + s for s in self.shifts_l]
        usable = [abs(cx) < self.half for cx in xs]
        h = [self.h(cx, cy) for cx in xs]
        return _Children(arrive, usable, self.lengths_l, self.headings_l, h)

    def h(self, x: float, y: float) -> float:
        """The heuristic: the Euclidean distance to the goal."""
        return math.hypot(self.gx - x, self.gy - y)

    def start_h(self) -> float:
        return self.h(self.sx, self.sy)

    def goal_offsets(self, node: tuple, x: float, y: float) -> tuple[float, float]:
        """(along, lateral) from node to the goal in the frame."""
        return abs(self.gy - y), self.gx - x

    def connection(self, x: float, y: float) -> tuple[float, float, bool]:
        """Heading of the final connection from (x, y), its Eq. 13 heading, and
        whether it keeps the heading limit."""
        theta = float(_heading(np.array([self.gx - x, self.gy - y]), self.direction))
        return theta, theta, True

    def poses_keep_limit(self, poses: np.ndarray) -> bool:
        return bool(np.all(np.abs(poses[:, 2]) <= self.theta_max + 1e-12))

    def continuous(self, path: np.ndarray) -> np.ndarray:
        return path


@dataclass(frozen=True)
class RouteSetup:
    """A query's route frame (planners/frames.py) and where its start and goal lie
    in it: direction is +1 when the machine faces along the route's travel and -1
    when it faces against it (it reverses), width the route's narrowest drift."""

    frame: RouteFrame
    direction: float
    width: float
    s0: float
    l0: float
    sg: float
    lg: float


def route_setup(
    problem: Problem,
    corner_radius_frac: float,
    sharp_turn_deg: float,
    search: str = "lattice",
    reverse: bool = True,
) -> RouteSetup:
    """The frame along the route from start to goal (TunnelMap.route), its corners
    sharper than sharp_turn_deg rounded by arcs of corner_radius_frac x the drift
    width; shared by the lattice planners and astar-conventional's grid.

    Raises NoLattice (its message names the search) when the route leaves the
    map, a corner cannot be rounded, the goal does not lie ahead along the route,
    the machine faces against the route and reverse is false, or the goal faces
    the other way.
    """
    scene = problem.scene
    sth = problem.start[2]
    goal = problem.goal_pose
    try:
        route = scene.map.route(problem.start_pose[:2], goal[:2])
    except ValueError as exc:
        raise NoLattice(str(exc)) from None
    width = min(scene.map.axes[a].width for a in route.axes)
    line = route.line
    first = line[min(1, len(line) - 1)] - line[0]
    toward = float(motion_heading(first)) if np.hypot(*first) > 0 else sth
    direction = 1.0 if abs(float(wrap(sth - toward))) <= math.pi / 2 else -1.0
    leaves = "query leaves its drift: " if len(route.axes) > 1 else f"no {search} frame: "
    try:
        frame = RouteFrame.build(
            line,
            direction,
            corner_radius_frac * width,
            math.radians(sharp_turn_deg),
            width / 2,
            0.02 * width,
        )
    except FrameError as exc:
        raise NoLattice(leaves + str(exc)) from None
    turns = round((sth - float(frame.facing_heading(np.array([0.0]))[0])) / math.tau)
    if turns:
        frame = dataclasses.replace(frame, psi=frame.psi + turns * math.tau)
    s0, l0 = frame.coordinates(problem.start_pose[:2], 0.0)
    sg, lg = frame.coordinates(goal[:2], frame.length)
    _check_facing(frame, direction, sg - s0, float(goal[2]), sg, search, reverse)
    return RouteSetup(frame, direction, width, s0, l0, sg, lg)


def _check_facing(
    frame: RouteFrame,
    direction: float,
    span: float,
    goal_heading: float,
    sg: float,
    search: str,
    reverse: bool,
) -> None:
    if span <= 1e-9:
        raise NoLattice("the goal does not lie ahead of the start along the route")
    if direction < 0 and not reverse:
        raise NoLattice(
            "the machine faces against the route and the motion model forbids "
            f"reversing; the {search} keeps the machine's facing and cannot turn it round"
        )
    off = abs(float(frame.relative_heading(goal_heading, sg)))
    if off > math.pi / 2:
        raise NoLattice(
            f"the goal faces the other way along the route; the {search} keeps the "
            "machine's facing and cannot turn it round"
        )


class _RouteLattice:
    """The lattice along a route frame (planners/frames.py): node (i, j) lies at
    s = s0 + j step, l = l0 + i lateral; every step is a straight chord in world
    coordinates whose heading (along it, or against it when reversing) must keep
    the heading limit about the local drift axis at both of its ends."""

    def __init__(self, problem: Problem, params: LatticeParams) -> None:
        scene = problem.scene
        self.scene, self.theta_max = scene, problem.theta_max
        self.goal = problem.goal_pose
        self.sth = problem.start[2]
        reverse = problem.motion.reverse
        setup = route_setup(
            problem, params.corner_radius_frac, params.sharp_turn_deg, "lattice", reverse
        )
        self.frame, self.direction, self.width = setup.frame, setup.direction, setup.width
        self.half = self.width / 2
        self.s0, self.l0, self.sg, self.lg = setup.s0, setup.l0, setup.sg, setup.lg
        self.span = self.sg - self.s0
        self.start_heading = float(self.frame.relative_heading(self.sth, self.s0))
        self.goal_heading = float(self.frame.relative_heading(self.goal[2], self.sg))
        # Node (0, 0) is the start itself.
        self.xy: dict[tuple[int, int], tuple[float, float]] = {(0, 0): problem.start[:2]}

    def setup(self, step: float, lateral: float, n: int, reach: float, check: float) -> None:
        self.step, self.lateral, self.reach, self.check = step, lateral, reach, check
        self.offsets = np.arange(-n, n + 1)
        self.m = len(self.offsets)

    def node_xy(self, state: tuple) -> tuple[float, float]:
        key = (state[0], state[1])
        if key not in self.xy:
            s = self.s0 + state[1] * self.step
            p = self.frame.point(np.array([s]), np.array([self.l0 + state[0] * self.lateral]))
            self.xy[key] = (float(p[0, 0]), float(p[0, 1]))
        return self.xy[key]

    def headings(self, chord: np.ndarray, s_mid: float) -> tuple[np.ndarray, np.ndarray]:
        """Machine headings along chords (continuous with the frame) and their
        offsets from the frame's facing direction at s_mid."""
        ref = float(self.frame.facing_heading(np.array([s_mid]))[0])
        rel = wrap(_heading(chord, self.direction) - ref)
        return ref + rel, rel

    def motion(
        self, via: tuple, entered_via: int, heading_in: float, node: tuple, c: int, theta: float
    ) -> np.ndarray:
        """Poses of the motion from via to node at heading theta: turn, then drive."""
        vx, vy = self.node_xy(via)
        nx, ny = self.node_xy(node)
        line = np.array([[[vx, vy, heading_in], [vx, vy, theta], [nx, ny, theta]]])
        return densify_polylines(line, self.reach, self.check)[0]

    def children(self, node: tuple, x: float, y: float) -> _Children:
        i, j = node[0], node[1]
        s = self.s0 + (j + 1) * self.step
        lat = self.l0 + (i + self.offsets) * self.lateral
        pts = self.frame.point(np.full(self.m, s), lat)
        chord = pts - np.array([x, y])
        theta, rel = self.headings(chord, s - self.step / 2)
        arrive = np.column_stack([pts, theta])
        depart = np.column_stack([np.full(self.m, x), np.full(self.m, y), theta])
        off = self.scene.heading_offset(np.vstack([depart, arrive]))
        limit = self.theta_max + 1e-9
        usable = (off[: self.m] <= limit) & (off[self.m :] <= limit) & (np.abs(lat) < self.half)
        length = np.hypot(chord[:, 0], chord[:, 1])
        h = np.hypot(self.sg - s, self.lg - lat)
        return _Children(arrive, usable.tolist(), length.tolist(), rel.tolist(), h.tolist())

    def start_h(self) -> float:
        """The heuristic: the distance to the goal in the frame, hypot(ds, dl), the
        Euclidean distance of a straight drift; around a bend it follows the
        drift instead of cutting through the rock (the cost g stays the world
        length)."""
        return math.hypot(self.sg - self.s0, self.lg - self.l0)

    def goal_offsets(self, node: tuple, x: float, y: float) -> tuple[float, float]:
        s = self.s0 + node[1] * self.step
        return self.sg - s, self.lg - (self.l0 + node[0] * self.lateral)

    def connection(self, x: float, y: float) -> tuple[float, float, bool]:
        chord = np.array([[self.goal[0] - x, self.goal[1] - y]])
        theta, rel = self.headings(chord, self.sg - self.step / 2)
        poses = np.array([[x, y, theta[0]], [self.goal[0], self.goal[1], theta[0]]])
        ok = bool((self.scene.heading_offset(poses) <= self.theta_max + 1e-9).all())
        return float(theta[0]), float(rel[0]), ok

    def poses_keep_limit(self, poses: np.ndarray) -> bool:
        return bool((self.scene.heading_offset(poses) <= self.theta_max + 1e-9).all())

    def continuous(self, path: np.ndarray) -> np.ndarray:
        out = path.copy()
        out[:, 2] = np.unwrap(out[:, 2])
        return out


def _lattice(problem: Problem, params: LatticeParams) -> _StraightLattice | _RouteLattice:
    """The corridor's straight lattice, or a lattice along the route frame."""
    if problem.scene.map.kind == "corridor":
        return _StraightLattice(problem)
    return _RouteLattice(problem, params)


# ----- the search (Algorithm 2) -------------------------------------------------
_GOAL = ("goal",)  # the state of the final connection to the goal
_START = (0, 0, -1)


class _LatticeSearch:
    """One search of the heading-limited lattice (Algorithm 2) for one plan().

    A state is a lattice node (i lateral units, j rows from the start); with
    heading_states it also carries the step that entered it, which decides
    the turn out of it. Every child motion turns in place onto its step's
    heading and then drives one step. Motions are checked lazily: a child is
    queued once its arrival pose is free, and the whole motion into it is
    checked when it is popped, in the same predictor call as the arrival
    poses of its own children. Where the nodes lie in the world is the
    lattice geometry's business (geo).
    """

    def __init__(
        self,
        params: LatticeParams,
        evaluation: _Evaluation,
        problem: Problem,
        checker: CollisionChecker,
        check_step: float,
        geo: _StraightLattice | _RouteLattice,
    ) -> None:
        self.p, self.s, self.checker, self.geo = params, evaluation, checker, geo
        scene = problem.scene
        self.gx, self.gy, _ = problem.goal
        self.goal = problem.goal
        self.gth = geo.goal_heading
        # Step along the drift, lateral unit and subdivisions per side (Fig. 8).
        step = params.step_m or params.step_frac * geo.width
        n = int(params.subdivisions)
        lateral = step * math.tan(problem.theta_max) / n
        span = geo.span
        if params.fit_rows:
            # Shorten the step so that the goal lies on the last row.
            rows = max(1, math.ceil(span / step - 1e-9))
            step = span / rows
            lateral = step * math.tan(problem.theta_max) / n
        self.step, self.lateral = step, lateral
        self.rows = math.floor(span / step + 1e-9)  # whole rows short of (or on) the goal
        self.connect = params.connect_steps * step
        self.end_slope = min(math.tan(problem.theta_max), params.end_units * lateral / step)
        geo.setup(step, lateral, n, scene.footprint.reach, check_step)
        offsets = np.arange(-n, n + 1)
        self.first_ok = (np.abs(offsets * lateral) <= self.end_slope * step + 1e-12).tolist()
        self.m = len(offsets)
        self.offsets_l = offsets.tolist()
        self.entered_by: dict[Any, int] = {}
        self.heading_in: dict[Any, float] = {}
        self.parent: dict[Any, Any] = {}
        self.closed: set[Any] = set()
        self.heap: list[tuple] = []
        self.counter = 0
        self.expansions = 0

    # ----- evaluation (Eqs. 11 and 13) ----------------------------------------
    def evaluate(self, g: float, hh: float, theta: float, risk: float) -> float:
        s = self.s
        weight = s.b * math.exp(risk) if (s.risk_heuristic and risk > s.P_T) else s.b
        return g + weight * hh + s.k * abs(theta - self.gth)

    def goal_free(self, via: tuple, theta: float) -> bool:
        """Whether the final connection from state via to the goal is free."""
        vx, vy = self.geo.node_xy(via)
        gx, gy, gth = self.goal
        th_in = self.heading_in[via]
        motion = np.array([[vx, vy, th_in], [vx, vy, theta], [gx, gy, theta], [gx, gy, gth]])
        return self.checker.motion_free(motion, self.geo.check)

    # ----- the search ------------------------------------------------------------
    def run(self, deadline: Deadline) -> _Outcome:
        # heap entries: f, h, tie-break, state, parent state, entering step, g,
        # heading of the entering step
        f0 = self.evaluate(0.0, self.geo.start_h(), self.geo.start_heading, 0.0)
        self.heap = [(f0, 0.0, 0, _START, None, -1, 0.0, self.geo.sth)]
        while self.heap:
            if deadline.expired():
                return _Outcome(None, self.expansions, True)
            _, _, _, node, via, c_in, g, theta = heapq.heappop(self.heap)
            if node in self.closed:
                continue
            if node == _GOAL:
                if not self.goal_free(via, theta):
                    continue
                self.parent[node] = via
                return _Outcome(self.trace(node), self.expansions, False)
            self.expand(node, via, c_in, g, theta)
        return _Outcome(None, self.expansions, False)

    def expand(self, node: tuple, via: tuple | None, c_in: int, g: float, theta: float) -> None:
        """Close node if the motion into it is free, and queue its children."""
        j = node[1]
        x, y = self.geo.node_xy(node)
        grows = j < self.rows and not (self.p.fit_rows and j == self.rows - 1)
        # One predictor call: the motion into this node (checked only now,
        # lazily) and the arrival poses of its children.
        if via is not None:
            motion = self.geo.motion(
                via, self.entered_by[via], self.heading_in[via], node, c_in, theta
            )
        else:
            motion = np.zeros((0, 3))
        kids = self.geo.children(node, x, y) if grows else None
        arrive = kids.arrive if kids is not None else np.zeros((0, 3))
        blocked, risk = self.checker.blocked_and_risk(np.vstack([motion, arrive]))
        if blocked[: len(motion)].any():
            return
        self.closed.add(node)
        self.parent[node], self.entered_by[node], self.heading_in[node] = via, c_in, theta
        self.expansions += 1
        if kids is not None:
            k = len(motion)
            self.push_children(node, kids, g, blocked[k:].tolist(), risk[k:].tolist())
        self.push_goal(node, x, y, g)

    def push_children(
        self, node: tuple, kids: _Children, g: float, blocked: list, risk: list
    ) -> None:
        i, j, _ = node
        for c in range(self.m):
            key = (i + self.offsets_l[c], j + 1, c if self.p.heading_states else 0)
            if blocked[c] or not kids.usable[c] or key in self.closed:
                continue
            if j == 0 and not self.first_ok[c]:
                continue
            new_g = g + kids.length[c]
            hh = kids.h[c]
            self.counter += 1
            f = self.evaluate(new_g, hh, kids.heading[c], risk[c])
            theta = float(kids.arrive[c, 2])
            heapq.heappush(self.heap, (f, hh, self.counter, key, node, c, new_g, theta))

    def push_goal(self, node: tuple, x: float, y: float, g: float) -> None:
        """Queue the final connection from node when the goal is in its reach."""
        dy, dx = self.geo.goal_offsets(node, x, y)
        if dy <= self.connect + 1e-9 and dy > 1e-12 and abs(dx) <= self.end_slope * dy + 1e-12:
            theta, rel, ok = self.geo.connection(x, y)
            if not ok:
                return
            new_g = g + math.hypot(self.gx - x, self.gy - y)
            self.counter += 1
            f = self.evaluate(new_g, 0.0, rel, 0.0)
            heapq.heappush(self.heap, (f, 0.0, self.counter, _GOAL, node, -1, new_g, theta))

    def trace(self, node: Any) -> np.ndarray:
        """Waypoints (K, 2) from the start to node."""
        pts = []
        while node is not None:
            pts.append((self.goal[0], self.goal[1]) if node == _GOAL else self.geo.node_xy(node))
            node = self.parent[node]
        return np.array(pts[::-1])


def _motion_poses(
    starts: np.ndarray, ends: np.ndarray, reach: float, max_move: float
) -> tuple[np.ndarray, np.ndarray]:
    """Poses along straight motions, both ends included, and the motion of each."""
    poses, owner = densify_polylines(np.stack([starts, ends], axis=1), reach, max_move)
    order = np.argsort(owner, kind="stable")
    return poses[order], owner[order]


def _max_sample_turn(problem: Problem) -> float:
    """The most a smoothed curve's heading may turn between two of its poses: 1.5 x
    the motion model's max_slip (a chord between two tangent samples slips by
    about half their turn; up to 0.6 of it on the bundled corners)."""
    motion = problem.motion
    if motion.kind == "holonomic":
        return math.inf
    return 1.5 * math.radians(max(motion.max_slip_deg, _MIN_SLIP_DEG))


def _drivable_curve(poses: np.ndarray, problem: Problem) -> bool:
    """Whether the chords between a curve's poses keep the motion model's slip."""
    if problem.motion.kind == "holonomic" or len(poses) < 2:
        return True
    seg = segments(poses, problem.scene.footprint.length)
    return bool(seg.slip_deg.max() <= problem.motion.max_slip_deg)


def _assemble(
    waypoints: np.ndarray,
    corners: list[Corner],
    direction: float,
    problem: Problem,
    spacing: float,
) -> np.ndarray:
    """Poses along the waypoints: turn in place at raw corners, follow kept curves."""
    legs = np.diff(waypoints, axis=0)
    th_leg = _heading(legs, direction)
    by_first = {c.first: c for c in corners}
    out: list[tuple[float, float, float]] = [tuple(problem.start)]

    def turn(x: float, y: float, theta: float) -> None:
        last = out[-1]
        if abs(last[0] - x) > 1e-12 or abs(last[1] - y) > 1e-12:
            out.append((x, y, out[-1][2]))  # drive straight to (x, y) first
        if abs(wrap(theta - out[-1][2])) > 1e-12:
            out.append((x, y, theta))

    turn(*waypoints[0], float(th_leg[0]))
    i = 1
    last_wp = len(waypoints) - 1
    while i < last_wp:
        c = by_first.get(i)
        if c is not None:
            pts, tan = sample_corner(c, spacing, _max_sample_turn(problem))
            theta = _heading(tan, direction)
            turn(*pts[0], float(theta[0]))
            out.extend(
                (float(a), float(b), float(t)) for (a, b), t in zip(pts[1:], theta[1:], strict=True)
            )
            i = c.last + 1
        else:
            turn(*waypoints[i], float(th_leg[i]))
            i += 1
    turn(*waypoints[-1], float(problem.goal[2]))
    return np.array(out)


@dataclass(frozen=True)
class LatticeParams:
    """Hyperparameters of the lattice search shared by pf-astar and weighted-astar
    (b: the weight of Eq. 11 and Eq. 13, 2.0 from the b sweep)."""

    step_m: float = 0.0
    step_frac: float = 1 / 6
    subdivisions: int = 5
    b: float = 2.0
    collision: str = "predictor"
    check_step_m: float = 0.0
    check_frac: float = 0.05
    connect_steps: float = 1.5
    end_units: float = 1.0
    fit_rows: bool = True
    heading_states: bool = False
    corner_radius_frac: float = 0.6
    sharp_turn_deg: float = 10.0

    def check(self) -> str:
        bad = search_params_problem(self)
        if bad:
            return bad
        if self.subdivisions < 1:
            return f"subdivisions must be >= 1 (got {self.subdivisions})"
        if self.end_units <= 0:
            return f"end_units must be > 0 (got {self.end_units})"
        return ""


def search_params_problem(p: Any) -> str:
    """'' when the parameters that the lattice planners and astar-conventional share
    (collision, step_m, step_frac, check_step_m, check_frac, b, connect_steps,
    corner_radius_frac, sharp_turn_deg) are fine, else the message for Params.check()."""
    bad = collision_model_problem(p.collision)
    if bad:
        return bad
    if p.step_m < 0 or p.step_frac <= 0:
        return "step_m must be >= 0 and step_frac > 0"
    if p.check_step_m < 0 or p.check_frac <= 0:
        return "check_step_m must be >= 0 and check_frac > 0"
    if p.b <= 0:
        return f"b must be > 0 (got {p.b})"
    if p.connect_steps < 1:
        return f"connect_steps must be >= 1 (got {p.connect_steps})"
    if p.corner_radius_frac < 0.55:
        # The frame's lines of constant l cross where the radius is under l.
        return f"corner_radius_frac must be >= 0.55 (got {p.corner_radius_frac})"
    if not 0 < p.sharp_turn_deg < 90:
        return f"sharp_turn_deg must be in (0, 90) (got {p.sharp_turn_deg})"
    return ""


@register("pf-astar")
class PFAStar(_LatticePlanner):
    """The paper's improved A*: heading-limited lattice, exp(P_U) heuristic, Bezier smoothing.

    Sec. 3.3-3.4, Eq. 13, Algorithm 2. One step of step_m along the drift
    (forward or backward as the goal needs; the machine keeps its facing)
    with the lateral offset split into `subdivisions` parts on each side, up
    to step_m tan(theta_max) (Fig. 8). In a version-1 corridor "along" is +y.
    Elsewhere the lattice lies in a frame along the route from start to goal
    (TunnelMap.route; planners/frames.py): arc length and lateral offset,
    each node mapped to world coordinates, where the collision checks, the
    predictor and the heading limit (about the local drift axis,
    scene.heading_offset, at both ends of every step) are evaluated; the
    route's corners sharper than sharp_turn_deg (where it changes drifts at
    a junction) are rounded with arcs of corner_radius_frac x the drift
    width, and a query whose corner cannot be rounded fails with "query
    leaves its drift". The heading of a step is its direction of motion. A
    motion on which the predictor exceeds T is rejected. f = g + b h + k
    |theta_c - theta_e| (headings relative to the frame), with b exp(P_U) h
    instead of b h where P_U > P_T; g and h are Euclidean. Off-lattice goals
    are reached by a final connection within the heading limit. The corners
    are then smoothed with cubic, quartic or quintic Bezier curves, sampled
    so that the heading turns by at most 1.5 x max_slip between poses; each
    curve is re-checked and falls back to the raw corner when it collides,
    breaks the limit or slips. The lattice turns in place at its nodes: a
    motion model without pivots is refused.

    The ladder (bench/report_ladder.py) takes the paper's additions away one
    at a time: exp_risk = false and smooth = false is ladder-2-posture (L2),
    smooth = false alone is ladder-3-exp-risk (L3: pf-astar's raw lattice
    path), pf-astar itself is L4; with k = 0 as well it is weighted-astar
    (L1). All share b.

    Parameters (defaults): step_m (0: step_frac x the route's narrowest
    drift width), step_frac (1/6: 1 m in the 6 m tunnel, 0.1 m in the 0.6 m
    passage), subdivisions (5), b (2.0: the b sweep, docs/paper-readings.md
    section 6), k (0.1; 0 drops the posture term), exp_risk (true; false
    drops the exp(P_U) segment of Eq. 13), collision ("predictor"; or
    "exact", "grid"), check_step_m (0: check_frac x W_b; the most any
    outline point moves between two checked poses), check_frac (0.05: under
    the predictor's margin at T = 0.9 in both bundled scenarios, so the
    motions between checked poses are exactly free too), connect_steps (1.5:
    how far the final connection may reach), end_units (1.0: the first and
    the final step shift by at most this many lateral units, keeping the
    turns in place at the start and goal gentle), fit_rows (true: shorten
    the step so the goal lies on a row), heading_states (false: states are
    lattice nodes as in Algorithm 2; true: also the entering step, a
    complete search), corner_radius_frac (0.6: 3.6 m in a 6 m drift, above
    the lateral half-width so the frame's lines never cross), sharp_turn_deg
    (10: the finely sampled arcs of bends turn less per vertex and are
    followed as they are), smooth (true), min_turn_rad (1e-6: smaller
    direction changes are not corners), corner_reach (0.5: a curve may use
    this fraction of each leg).
    """

    @dataclass(frozen=True)
    class Params(LatticeParams):
        k: float = 0.1
        exp_risk: bool = True
        smooth: bool = True
        min_turn_rad: float = 1e-6
        corner_reach: float = 0.5

        def check(self) -> str:
            bad = super().check()
            if bad:
                return bad
            if not 0 < self.corner_reach <= 0.5:
                return f"corner_reach must be in (0, 0.5] (got {self.corner_reach})"
            if self.k < 0:
                return f"k must be >= 0 (got {self.k})"
            return ""

    def _settings(self, problem: Problem) -> _Evaluation:
        # P_T is a reading of the paper: it comes from the scenario's [field].
        p = self.params
        return _Evaluation(b=p.b, k=p.k, risk_heuristic=p.exp_risk, P_T=problem.scene.field.P_T)

    def _smooth(self) -> bool:
        return self.params.smooth


@register("weighted-astar")
class WeightedAStar(_LatticePlanner):
    """Step 1 of the ladder: weighted A* (Eq. 11) on pf-astar's heading-limited lattice.

    The paper's first change alone: the heading-limited neighbourhood of Fig.
    8 (right), with the predictor as the hard test (a motion with risk > T is
    rejected) and f = g + b h, without the posture term k |theta_c -
    theta_e|, without the exp(P_U) segment of the heuristic (Eq. 13) and
    without smoothing. It is pf-astar with k = 0, exp_risk = false and smooth
    = false, and the same b: their paths, expansions and collision checks are
    identical. The paper's "before" method is astar-conventional (the same
    Eq. 11 on the 8-connected grid of Fig. 8, left), L0 of the ladder.

    b is a real weight: 2.0 by default, picked with the bench (the b sweep in
    docs/paper-readings.md, section 6); b = 1 is plain A*.

    Parameters (defaults): step_m (0: step_frac x the route's narrowest
    drift width), step_frac (1/6), subdivisions (5), b (2.0), collision
    ("predictor"; or "exact", "grid"), check_step_m (0: check_frac x W_b),
    check_frac (0.05), connect_steps (1.5), end_units (1.0), fit_rows
    (true), heading_states (false), corner_radius_frac (0.6), sharp_turn_deg
    (10): the same meaning as for pf-astar.
    """

    Params = LatticeParams

    def _settings(self, problem: Problem) -> _Evaluation:
        return _Evaluation(b=self.params.b, k=0.0, risk_heuristic=False, P_T=math.inf)
