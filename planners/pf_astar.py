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

from tunnelbench.geometry import densify_polylines, wrap
from tunnelbench.geometry.metrics import motion_heading
from tunnelbench.planners.base import (
    CollisionChecker,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Status,
    check_start_goal,
    register,
)
from tunnelbench.planners.smoothing import Corner, plan_corners, sample_corner

_COLLISION_MODELS = ("predictor", "exact", "grid")


@dataclass(frozen=True)
class _Search:
    """What one lattice search needs, fixed for one plan()."""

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

    def _settings(self, problem: Problem) -> _Search:
        raise NotImplementedError

    def _smooth(self) -> bool:
        return False

    # ----- lattice geometry ---------------------------------------------------
    def _lattice(self, problem: Problem) -> tuple[float, float, int]:
        """Step along the tunnel, lateral unit, and subdivisions per side."""
        p = self.params
        scene = problem.scene
        step = p.step_m or p.step_frac * scene.tunnel.width
        n = int(p.subdivisions)
        lateral = step * math.tan(problem.theta_max) / n
        return step, lateral, n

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
        refused = check_start_goal(problem, checker)
        if refused:
            stats["collision_checks"] = checker.checks
            return PlanResult(refused.status, None, stats, refused.message)
        outcome = self._search(problem, checker, deadline)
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

    # ----- the search (Algorithm 2) ---------------------------------------------
    def _search(self, problem: Problem, checker: CollisionChecker, deadline: Deadline) -> _Outcome:
        s = self._settings(problem)
        p = self.params
        step, lateral, n = self._lattice(problem)
        check = self._check_step(problem)
        scene = problem.scene
        reach = scene.footprint.reach
        sx, sy, sth = problem.start
        gx, gy, gth = problem.goal
        direction = 1.0 if gy >= sy else -1.0
        span = abs(gy - sy)
        if p.fit_rows:
            # Shorten the step so that the goal lies on the last row.
            rows = max(1, math.ceil(span / step - 1e-9))
            step = span / rows
            lateral = step * math.tan(problem.theta_max) / n
        rows = math.floor(span / step + 1e-9)  # whole rows short of (or on) the goal
        half = scene.tunnel.width / 2
        connect = p.connect_steps * step
        end_slope = min(math.tan(problem.theta_max), p.end_units * lateral / step)
        offsets = np.arange(-n, n + 1)
        shifts = offsets * lateral
        headings = _heading(
            np.column_stack([shifts, np.full(len(offsets), direction * step)]), direction
        )
        first_ok = (np.abs(shifts) <= end_slope * step + 1e-12).tolist()
        m = len(offsets)
        # Poses of every child motion relative to the parent, per entering step:
        # turn in place onto the step's heading, then drive one step. The last
        # pose of each child's block is its arrival at the child node.
        turn_to = np.column_stack([0 * shifts, 0 * shifts, headings])
        arrive = np.column_stack([shifts, np.full(m, direction * step), headings])
        straight = _motion_poses(turn_to, arrive, reach, check)
        enter_heading = {-1: sth, **{c: float(headings[c]) for c in range(m)}}
        tables: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

        def table(entered: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            if entered not in tables:
                here = np.zeros((m, 3))
                here[:, 2] = enter_heading[entered]
                pivot = _motion_poses(here, turn_to, reach, check)
                poses = np.vstack([pivot[0], straight[0]])
                owner = np.concatenate([pivot[1], straight[1]])
                order = np.argsort(owner, kind="stable")
                starts = np.searchsorted(owner[order], np.arange(m))
                ends = np.append(starts[1:], len(order)) - 1
                tables[entered] = (poses[order], starts, ends)
            return tables[entered]

        def h(x: float, y: float) -> float:
            return math.hypot(gx - x, gy - y)

        def evaluate(g: float, hh: float, theta: float, risk: float) -> float:
            weight = s.b * math.exp(risk) if (s.risk_heuristic and risk > s.P_T) else s.b
            return g + weight * hh + s.k * abs(theta - gth)

        offsets_l = offsets.tolist()
        shifts_l = shifts.tolist()
        headings_l = headings.tolist()
        # As in Algorithm 2 a state is a lattice node; with heading_states it is
        # also the step that entered it, which decides the turn out of it.
        # Motions are checked lazily: a child is queued once its arrival pose
        # is free, and the whole motion into it is checked when it is popped.
        GOAL = ("goal",)
        start = (0, 0, -1)

        def into(via: tuple, c: int) -> np.ndarray:
            """Poses of the motion from state via along step c: turn, then drive."""
            poses, starts, ends = table(entered_by[via])
            vx, vy = sx + via[0] * lateral, sy + direction * via[1] * step
            return poses[starts[c] : ends[c] + 1] + np.array([vx, vy, 0.0])

        def goal_free(via: tuple) -> bool:
            vx, vy = sx + via[0] * lateral, sy + direction * via[1] * step
            theta = float(_heading(np.array([gx - vx, gy - vy]), direction))
            th_in = enter_heading[entered_by[via]]
            motion = np.array([[vx, vy, th_in], [vx, vy, theta], [gx, gy, theta], [gx, gy, gth]])
            return checker.motion_free(motion, check)

        g_cost: dict[Any, float] = {}
        entered_by: dict[Any, int] = {}
        parent: dict[Any, Any] = {}
        closed: set[Any] = set()
        counter = 0
        # heap entries: f, h, tie-break, state, parent state, entering step, g
        open_heap = [(evaluate(0.0, h(sx, sy), sth, 0.0), 0.0, 0, start, None, -1, 0.0)]
        expansions = 0
        while open_heap:
            if deadline.expired():
                return _Outcome(None, expansions, True)
            _, _, _, node, via, c_in, g = heapq.heappop(open_heap)
            if node in closed:
                continue
            if node == GOAL:
                if not goal_free(via):
                    continue
                parent[node] = via
                return _Outcome(
                    _trace(parent, node, sx, sy, lateral, step * direction, problem.goal),
                    expansions,
                    False,
                )
            i, j, _ = node
            x, y = sx + i * lateral, sy + direction * j * step
            grows = j < rows and not (p.fit_rows and j == rows - 1)
            cy = y + direction * step
            # One predictor call: the motion into this node (checked only now,
            # lazily) and the arrival poses of its children.
            motion = into(via, c_in) if via is not None else np.zeros((0, 3))
            arrive = (
                np.column_stack([x + shifts, np.full(m, cy), headings])
                if grows
                else np.zeros((0, 3))
            )
            blocked, risk = checker.blocked_and_risk(np.vstack([motion, arrive]))
            if blocked[: len(motion)].any():
                continue
            closed.add(node)
            parent[node], entered_by[node], g_cost[node] = via, c_in, g
            expansions += 1
            if grows:
                blocked_l = blocked[len(motion) :].tolist()
                risk_l = risk[len(motion) :].tolist()
                for c in range(m):
                    cx = x + shifts_l[c]
                    key = (i + offsets_l[c], j + 1, c if p.heading_states else 0)
                    if blocked_l[c] or abs(cx) >= half or key in closed:
                        continue
                    if j == 0 and not first_ok[c]:
                        continue
                    new_g = g + math.hypot(shifts_l[c], step)
                    hh = h(cx, cy)
                    counter += 1
                    f = evaluate(new_g, hh, headings_l[c], risk_l[c])
                    heapq.heappush(open_heap, (f, hh, counter, key, node, c, new_g))
            dy, dx = abs(gy - y), gx - x
            if dy <= connect + 1e-9 and dy > 1e-12 and abs(dx) <= end_slope * dy + 1e-12:
                theta = float(_heading(np.array([dx, gy - y]), direction))
                new_g = g + math.hypot(dx, dy)
                counter += 1
                f = evaluate(new_g, 0.0, theta, 0.0)
                heapq.heappush(open_heap, (f, 0.0, counter, GOAL, node, -1, new_g))
        return _Outcome(None, expansions, False)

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


def _trace(
    parent: dict, node: Any, sx: float, sy: float, lateral: float, dy: float, goal: tuple
) -> np.ndarray:
    pts = []
    while node is not None:
        pts.append(
            (goal[0], goal[1]) if node == ("goal",) else (sx + node[0] * lateral, sy + node[1] * dy)
        )
        node = parent[node]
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
        if self.collision not in _COLLISION_MODELS:
            models = ", ".join(_COLLISION_MODELS)
            return f"collision must be one of {models} (got {self.collision!r})"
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

    def _settings(self, problem: Problem) -> _Search:
        # P_T is a reading of the paper: it comes from the scenario's [field].
        p = self.params
        return _Search(b=p.b, k=p.k, risk_heuristic=True, P_T=problem.scene.field.P_T)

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

    def _settings(self, problem: Problem) -> _Search:
        return _Search(b=self.params.b, k=0.0, risk_heuristic=False, P_T=math.inf)
