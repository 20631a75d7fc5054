"""pf-astar (the paper's improved A*) and weighted-astar (its "before" method).

Both search the same heading-limited lattice (Sec. 3.3.1, Fig. 8) and reject
every motion on which the collision predictor exceeds T (Algorithm 2,
line 12). They differ in what the paper changed:

- pf-astar: f = g + b h + k |theta_c - theta_e|, with b exp(P_U) h in place
  of b h where P_U > P_T (Eq. 13); Bezier smoothing of the corners (Sec. 3.4).
- weighted-astar: f = g + b h (Eq. 11), no smoothing.

The machine's heading is the direction of its motion (reversed when it drives
backwards), so a lattice path turns in place at its waypoints; a smoothed
path turns along its curves instead.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from tunnelbench.geometry import densify_polylines, motion_heading, wrap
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
from tunnelbench.planners.smoothing import Corner, plan_corners, sample_corner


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
        search = _LatticeSearch(
            self.params, self._settings(problem), problem, checker, self._check_step(problem)
        )
        outcome = search.run(deadline)
        stats["expansions"] = outcome.expansions
        stats["search_time_s"] = time.perf_counter() - t0
        if outcome.waypoints is None:
            stats["collision_checks"] = checker.checks
            status = Status.TIMEOUT if outcome.timed_out else Status.FAILED
            return PlanResult(
                status, None, stats, "no lattice path" if not outcome.timed_out else ""
            )
        t1 = time.perf_counter()
        direction = 1.0 if problem.goal[1] >= problem.start[1] else -1.0
        corners: list[Corner] = []
        if self._smooth():
            corners, fallbacks = self._smooth_corners(
                problem, checker, outcome.waypoints, direction
            )
            stats["smoothing_fallbacks"] = fallbacks
            stats["corners"] = len(corners)
        path = _assemble(outcome.waypoints, corners, direction, problem, self._check_step(problem))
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
        direction: float,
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
        poses, owner = [], []
        limit_ok = []
        for idx, c in enumerate(corners):
            pts, tan = sample_corner(c, spacing)
            theta = _heading(tan, direction)
            limit_ok.append(bool(np.all(np.abs(theta) <= problem.theta_max + 1e-12)))
            pose = np.column_stack([pts, theta])
            poses.append(pose)
            owner.append(np.full(len(pose) - 1, idx))
        starts = np.vstack([q[:-1] for q in poses])
        stops = np.vstack([q[1:] for q in poses])
        free = checker.motions_free(starts, stops, spacing)
        owner_a = np.concatenate(owner)
        blocked = np.bincount(owner_a, weights=~free, minlength=len(corners)) > 0
        kept = [c for c, b, ok in zip(corners, blocked, limit_ok, strict=True) if ok and not b]
        return kept, len(corners) - len(kept)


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
    poses of its own children.
    """

    def __init__(
        self,
        params: LatticeParams,
        evaluation: _Evaluation,
        problem: Problem,
        checker: CollisionChecker,
        check_step: float,
    ) -> None:
        self.p, self.s, self.checker = params, evaluation, checker
        scene = problem.scene
        self.check, self.reach = check_step, scene.footprint.reach
        self.sx, self.sy, self.sth = problem.start
        self.gx, self.gy, self.gth = problem.goal
        self.goal = problem.goal
        self.direction = 1.0 if self.gy >= self.sy else -1.0
        # Step along the tunnel, lateral unit and subdivisions per side (Fig. 8).
        step = params.step_m or params.step_frac * scene.tunnel.width
        n = int(params.subdivisions)
        lateral = step * math.tan(problem.theta_max) / n
        span = abs(self.gy - self.sy)
        if params.fit_rows:
            # Shorten the step so that the goal lies on the last row.
            rows = max(1, math.ceil(span / step - 1e-9))
            step = span / rows
            lateral = step * math.tan(problem.theta_max) / n
        self.step, self.lateral = step, lateral
        self.rows = math.floor(span / step + 1e-9)  # whole rows short of (or on) the goal
        self.half = scene.tunnel.width / 2
        self.connect = params.connect_steps * step
        self.end_slope = min(math.tan(problem.theta_max), params.end_units * lateral / step)
        offsets = np.arange(-n, n + 1)
        self.shifts = offsets * lateral
        self.headings = _heading(
            np.column_stack([self.shifts, np.full(len(offsets), self.direction * step)]),
            self.direction,
        )
        self.first_ok = (np.abs(self.shifts) <= self.end_slope * step + 1e-12).tolist()
        self.m = len(offsets)
        self.offsets_l = offsets.tolist()
        self.shifts_l = self.shifts.tolist()
        self.headings_l = self.headings.tolist()
        # Poses of every child motion relative to the parent, per entering step:
        # turn in place onto the step's heading, then drive one step. The last
        # pose of each child's block is its arrival at the child node.
        zero = 0 * self.shifts
        self.turn_to = np.column_stack([zero, zero, self.headings])
        arrive = np.column_stack(
            [self.shifts, np.full(self.m, self.direction * step), self.headings]
        )
        self.straight = _motion_poses(self.turn_to, arrive, self.reach, self.check)
        self.enter_heading = {-1: self.sth, **{c: float(self.headings[c]) for c in range(self.m)}}
        self.tables: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.entered_by: dict[Any, int] = {}
        self.parent: dict[Any, Any] = {}
        self.closed: set[Any] = set()
        self.heap: list[tuple] = []
        self.counter = 0
        self.expansions = 0

    # ----- evaluation (Eqs. 11 and 13) ----------------------------------------
    def h(self, x: float, y: float) -> float:
        return math.hypot(self.gx - x, self.gy - y)

    def evaluate(self, g: float, hh: float, theta: float, risk: float) -> float:
        s = self.s
        weight = s.b * math.exp(risk) if (s.risk_heuristic and risk > s.P_T) else s.b
        return g + weight * hh + s.k * abs(theta - self.gth)

    # ----- motions -------------------------------------------------------------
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

    def into(self, via: tuple, c: int) -> np.ndarray:
        """Poses of the motion from state via along step c: turn, then drive."""
        poses, starts, ends = self.table(self.entered_by[via])
        vx, vy = self.node_xy(via)
        return poses[starts[c] : ends[c] + 1] + np.array([vx, vy, 0.0])

    def goal_free(self, via: tuple) -> bool:
        """Whether the final connection from state via to the goal is free."""
        vx, vy = self.node_xy(via)
        gx, gy = self.gx, self.gy
        theta = float(_heading(np.array([gx - vx, gy - vy]), self.direction))
        th_in = self.enter_heading[self.entered_by[via]]
        motion = np.array([[vx, vy, th_in], [vx, vy, theta], [gx, gy, theta], [gx, gy, self.gth]])
        return self.checker.motion_free(motion, self.check)

    # ----- the search ------------------------------------------------------------
    def run(self, deadline: Deadline) -> _Outcome:
        # heap entries: f, h, tie-break, state, parent state, entering step, g
        f0 = self.evaluate(0.0, self.h(self.sx, self.sy), self.sth, 0.0)
        self.heap = [(f0, 0.0, 0, _START, None, -1, 0.0)]
        while self.heap:
            if deadline.expired():
                return _Outcome(None, self.expansions, True)
            _, _, _, node, via, c_in, g = heapq.heappop(self.heap)
            if node in self.closed:
                continue
            if node == _GOAL:
                if not self.goal_free(via):
                    continue
                self.parent[node] = via
                return _Outcome(self.trace(node), self.expansions, False)
            self.expand(node, via, c_in, g)
        return _Outcome(None, self.expansions, False)

    def expand(self, node: tuple, via: tuple | None, c_in: int, g: float) -> None:
        """Close node if the motion into it is free, and queue its children."""
        j = node[1]
        x, y = self.node_xy(node)
        grows = j < self.rows and not (self.p.fit_rows and j == self.rows - 1)
        cy = y + self.direction * self.step
        # One predictor call: the motion into this node (checked only now,
        # lazily) and the arrival poses of its children.
        motion = self.into(via, c_in) if via is not None else np.zeros((0, 3))
        arrive = (
            np.column_stack([x + self.shifts, np.full(self.m, cy), self.headings])
            if grows
            else np.zeros((0, 3))
        )
        blocked, risk = self.checker.blocked_and_risk(np.vstack([motion, arrive]))
        if blocked[: len(motion)].any():
            return
        self.closed.add(node)
        self.parent[node], self.entered_by[node] = via, c_in
        self.expansions += 1
        if grows:
            k = len(motion)
            self.push_children(node, x, cy, g, blocked[k:].tolist(), risk[k:].tolist())
        self.push_goal(node, x, y, g)

    def push_children(
        self, node: tuple, x: float, cy: float, g: float, blocked: list, risk: list
    ) -> None:
        i, j, _ = node
        for c in range(self.m):
            cx = x + self.shifts_l[c]
            key = (i + self.offsets_l[c], j + 1, c if self.p.heading_states else 0)
            if blocked[c] or abs(cx) >= self.half or key in self.closed:
                continue
            if j == 0 and not self.first_ok[c]:
                continue
            new_g = g + math.hypot(self.shifts_l[c], self.step)
            hh = self.h(cx, cy)
            self.counter += 1
            f = self.evaluate(new_g, hh, self.headings_l[c], risk[c])
            heapq.heappush(self.heap, (f, hh, self.counter, key, node, c, new_g))

    def push_goal(self, node: tuple, x: float, y: float, g: float) -> None:
        """Queue the final connection from node when the goal is in its reach."""
        dy, dx = abs(self.gy - y), self.gx - x
        if dy <= self.connect + 1e-9 and dy > 1e-12 and abs(dx) <= self.end_slope * dy + 1e-12:
            theta = float(_heading(np.array([dx, self.gy - y]), self.direction))
            new_g = g + math.hypot(dx, dy)
            self.counter += 1
            f = self.evaluate(new_g, 0.0, theta, 0.0)
            heapq.heappush(self.heap, (f, 0.0, self.counter, _GOAL, node, -1, new_g))

    def trace(self, node: Any) -> np.ndarray:
        """Waypoints (K, 2) from the start to node."""
        pts = []
        while node is not None:
            pts.append((self.goal[0], self.goal[1]) if node == _GOAL else self.node_xy(node))
            node = self.parent[node]
        return np.array(pts[::-1])


def _motion_poses(
    starts: np.ndarray, ends: np.ndarray, reach: float, max_move: float
) -> tuple[np.ndarray, np.ndarray]:
    """Poses along straight motions, both ends included, and the motion of each."""
    poses, owner = densify_polylines(np.stack([starts, ends], axis=1), reach, max_move)
    order = np.argsort(owner, kind="stable")
    return poses[order], owner[order]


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
            pts, tan = sample_corner(c, spacing)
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
    """Hyperparameters of the lattice search shared by pf-astar and weighted-astar."""

    step_m: float = 0.0
    step_frac: float = 1 / 6
    subdivisions: int = 5
    b: float = 1.0
    collision: str = "predictor"
    check_step_m: float = 0.0
    check_frac: float = 0.05
    connect_steps: float = 1.5
    end_units: float = 1.0
    fit_rows: bool = True
    heading_states: bool = False

    def check(self) -> str:
        bad = collision_model_problem(self.collision)
        if bad:
            return bad
        if self.subdivisions < 1:
            return f"subdivisions must be >= 1 (got {self.subdivisions})"
        if self.step_m < 0 or self.step_frac <= 0:
            return "step_m must be >= 0 and step_frac > 0"
        if self.check_step_m < 0 or self.check_frac <= 0:
            return "check_step_m must be >= 0 and check_frac > 0"
        if self.b <= 0:
            return f"b must be > 0 (got {self.b})"
        if self.connect_steps < 1:
            return f"connect_steps must be >= 1 (got {self.connect_steps})"
        if self.end_units <= 0:
            return f"end_units must be > 0 (got {self.end_units})"
        return ""


@register("pf-astar")
class PFAStar(_LatticePlanner):
    """The paper's improved A*: heading-limited lattice, exp(P_U) heuristic, Bezier smoothing.

    Sec. 3.3-3.4, Eq. 13, Algorithm 2. One step of step_m along the tunnel
    (forward or backward as the goal needs; the machine keeps facing +y) with
    the lateral offset split into `subdivisions` parts on each side, up to
    step_m tan(theta_max) (Fig. 8). The heading of a step is its direction of
    motion. A motion on which the predictor exceeds T is rejected. f = g +
    b h + k |theta_c - theta_e|, with b exp(P_U) h instead of b h where
    P_U > P_T; g and h are Euclidean. Off-lattice goals are reached by a final
    connection within the heading limit. The corners are then smoothed with
    cubic, quartic or quintic Bezier curves; each curve is re-checked and
    falls back to the raw corner when it collides or breaks the limit.

    Parameters (defaults): step_m (0: step_frac x tunnel width), step_frac
    (1/6: 1 m in the 6 m tunnel, 0.1 m in the 0.6 m passage), subdivisions
    (5), b (1.0), k (0.1), collision ("predictor"; or "exact", "grid"),
    check_step_m (0: check_frac x W_b; the most any outline point moves
    between two checked poses), check_frac (0.05: under the predictor's
    margin at T = 0.9 in both bundled scenarios, so the motions between
    checked poses are exactly free too), connect_steps (1.5: how far the
    final connection may reach), end_units (1.0: the first and the final
    step shift by at most this many lateral units, keeping the turns in
    place at the start and goal gentle), fit_rows (true: shorten the step so
    the goal lies on a row), heading_states (false: states are lattice nodes
    as in Algorithm 2; true: also the entering step, a complete search),
    smooth (true), min_turn_rad (1e-6: smaller direction changes are not
    corners), corner_reach (0.5: a curve may use this fraction of each leg).
    """

    @dataclass(frozen=True)
    class Params(LatticeParams):
        k: float = 0.1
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
        return _Evaluation(b=p.b, k=p.k, risk_heuristic=True, P_T=problem.scene.field.P_T)

    def _smooth(self) -> bool:
        return self.params.smooth


@register("weighted-astar")
class WeightedAStar(_LatticePlanner):
    """The paper's "before" method: weighted A* (Eq. 11) on the same lattice, no smoothing.

    An ablation of pf-astar: the same heading-limited neighbourhood and the
    predictor as a hard test (a motion with risk > T is rejected), but
    f = g + b h, without the heading term, the exp(P_U) heuristic or the
    smoothing. Why not an 8-connected grid: a 45 degree step breaks the 20
    degree heading limit, and the T collides at 45 degrees in the 6 m
    tunnel; the paper's "before" max turns of 0.15-0.18 rad are lattice
    corners, not 45 degree steps.

    Parameters (defaults): step_m (0: step_frac x tunnel width), step_frac
    (1/6), subdivisions (5), b (1.0), collision ("predictor"; or "exact",
    "grid"), check_step_m (0: check_frac x W_b), check_frac (0.05),
    connect_steps (1.5), end_units (1.0), fit_rows (true), heading_states
    (false): the same meaning as for pf-astar.
    """

    Params = LatticeParams

    def _settings(self, problem: Problem) -> _Evaluation:
        return _Evaluation(b=self.params.b, k=0.0, risk_heuristic=False, P_T=math.inf)
