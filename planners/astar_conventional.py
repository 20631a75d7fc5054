"""astar-conventional: the paper's "before" method as printed (L0 of the ladder).

Sec. 3.3 and Fig. 15 name the baseline the improved A* is measured against: a
weighted A* (f = g + b h, Eq. 11) on the conventional neighbourhood of Fig. 8
(left), steps of one unit in x, in y or in both, whose grid-occupancy test was
replaced by the collision predictor (Algorithm 2, line 12: a step whose risk
exceeds T is ignored). It has none of the four things the paper adds: the
heading-limited neighbourhood, the posture term k |theta_c - theta_e|, the
exp(P_U) segment of the heuristic and Bezier smoothing.

The paper leaves three things open; each is a parameter, and
docs/paper-readings.md (section 6.1) says which reading the defaults take:

- heading: which heading a node's pose takes. "fixed" (default): the heading
  the machine had, the drift's axis (0 in a version-1 corridor), whatever the
  step; the search "does not account for the posture" (Sec. 3.3.2) and the
  machine slides sideways on every diagonal or lateral step. "motion": the
  direction of the step (reversed when the machine drives backwards, keeping
  its facing), turned in place at every node; a step that breaks the heading
  limit is refused, which on this grid leaves only the steps along the axis.
- step_m / step_frac: the unit step (Fig. 8 left: 1 m x 1 m for tunnels of
  about 5 m; by default one sixth of the narrowest drift width, as the
  lattice's step).
- b: the weight of Eq. 11.

Where the grid lies: in a version-1 corridor the grid is the paper's, in world
x and y, anchored at the start. Elsewhere it lies in the frame along the route
from start to goal that the lattice planners use (planners/frames.py; arc
length s and lateral offset l): node (i, j) at s = s0 + j step, l = l0 + i step,
every step a straight motion between the nodes' world poses, collisions, the
predictor and the heading limit (about the local drift axis) evaluated in
world coordinates. The goal is one more node, joined to the grid nodes within
connect_steps units of it along and across (its 8-neighbourhood by default).
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tunnelbench.geometry import motion_heading, wrap
from tunnelbench.planners.base import (
    HOLONOMIC,
    MACHINE,
    CollisionChecker,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Status,
    check_start_goal,
    register,
    reverse_refusal,
)
from tunnelbench.planners.frames import RouteFrame
from tunnelbench.planners.pf_astar import NoLattice, route_setup, search_params_problem

HEADING_MODES = ("fixed", "motion")
# The 8-connected neighbourhood of Fig. 8 (left), as (di lateral, dj along) units.
NEIGHBOURS = tuple((di, dj) for dj in (1, 0, -1) for di in (-1, 0, 1) if (di, dj) != (0, 0))
_GOAL = ("goal",)


@dataclass
class _Refusals:
    """Why steps out of expanded nodes were not queued (for the failure message)."""

    heading: int = 0
    reverse: int = 0
    blocked: int = 0


@dataclass
class _Outcome:
    poses: np.ndarray | None
    expansions: int
    timed_out: bool
    refusals: _Refusals = field(default_factory=_Refusals)


class _Grid:
    """Where the grid's nodes lie: a frame (a corridor's axis, or the route's),
    the start's and goal's coordinates in it, the unit step and the bounds."""

    def __init__(self, problem: Problem, params: AStarConventional.Params) -> None:
        scene = problem.scene
        self.scene, self.theta_max = scene, problem.theta_max
        self.start, self.goal = problem.start_pose, problem.goal_pose
        if scene.map.kind == "corridor":
            y_lo, y_hi = scene.tunnel.y_range
            width = scene.tunnel.width
            line = np.array([[0.0, y_lo], [0.0, y_hi]])
            self.frame = RouteFrame.build(line, 1.0, width, math.pi / 2, width / 2, width)
            self.s0, self.l0 = self.start[1] - y_lo, self.start[0]
            self.sg, self.lg = self.goal[1] - y_lo, self.goal[0]
            self.s_lo, self.s_hi = 0.0, y_hi - y_lo
        else:
            reverse = problem.motion.reverse or params.heading == "fixed"
            setup = route_setup(
                problem, params.corner_radius_frac, params.sharp_turn_deg, "grid", reverse
            )
            self.frame, width = setup.frame, setup.width
            self.s0, self.l0, self.sg, self.lg = setup.s0, setup.l0, setup.sg, setup.lg
            margin = scene.footprint.length
            self.s_lo = min(self.s0, self.sg) - margin
            self.s_hi = max(self.s0, self.sg) + margin
        self.half = width / 2
        self.step = params.step_m or params.step_frac * width
        self.xy: dict[tuple[int, int], tuple[float, float]] = {(0, 0): tuple(self.start[:2])}

    def s_l(self, node: tuple[int, int]) -> tuple[float, float]:
        return self.s0 + node[1] * self.step, self.l0 + node[0] * self.step

    def inside(self, node: tuple[int, int]) -> bool:
        s, l = self.s_l(node)
        return abs(l) < self.half and self.s_lo - 1e-9 <= s <= self.s_hi + 1e-9

    def points(self, nodes: list[tuple[int, int]]) -> np.ndarray:
        """World (x, y) of nodes (N, 2), computed once per node."""
        todo = [n for n in nodes if n not in self.xy]
        if todo:
            sl = np.array([self.s_l(n) for n in todo])
            pts = self.frame.point(sl[:, 0], sl[:, 1])
            self.xy.update(zip(todo, map(tuple, pts.tolist()), strict=True))
        return np.array([self.xy[n] for n in nodes], dtype=float).reshape(-1, 2)

    def axis_heading(self, s: np.ndarray) -> np.ndarray:
        """The heading of a machine that faces its way along the frame at s."""
        return self.frame.facing_heading(np.asarray(s, dtype=float))

    def h(self, node: tuple[int, int]) -> float:
        """The heuristic: the distance to the goal in the frame (Euclidean in a corridor)."""
        s, l = self.s_l(node)
        return math.hypot(self.sg - s, self.lg - l)

    def near_goal(self, node: tuple[int, int], reach: float) -> bool:
        s, l = self.s_l(node)
        return abs(self.sg - s) <= reach + 1e-9 and abs(self.lg - l) <= reach + 1e-9

    def step_headings(self, a: np.ndarray, b: np.ndarray, s_mid: np.ndarray) -> tuple:
        """The machine's heading on straight steps a -> b (N, 2) when it drives along
        its axis: the direction of motion, or against it when that keeps the facing
        (reversing); and whether each step reverses."""
        ref = self.axis_heading(s_mid)
        rel = wrap(motion_heading(b - a) - ref)
        back = np.abs(rel) > math.pi / 2
        rel = np.where(back, wrap(rel + math.pi), rel)
        return ref + rel, back

    def keeps_limit(self, poses: np.ndarray) -> np.ndarray:
        return self.scene.heading_offset(poses) <= self.theta_max + 1e-9


class _GridSearch:
    """One weighted A* over the grid (Algorithm 2 with Eq. 11) for one plan().

    A state is a node (i, j). Expanding a node checks the motions to all of its
    8 neighbours in one batched call (Algorithm 2 checks n' when it updates it)
    and queues the free ones with f = g + b h; g adds the Euclidean length of
    each step. With heading "motion" a motion turns in place at the node onto
    the step's heading and then drives; with "fixed" it moves straight between
    the two nodes' poses (at the drift's axis), sliding where the step is not
    along the axis.
    """

    def __init__(
        self,
        grid: _Grid,
        params: AStarConventional.Params,
        problem: Problem,
        checker: CollisionChecker,
        check_step: float,
    ) -> None:
        self.grid, self.p, self.checker, self.check = grid, params, checker, check_step
        self.motion = params.heading == "motion"
        self.reverse_ok = problem.motion.reverse
        self.reach = params.connect_steps * grid.step
        self.parent: dict[Any, Any] = {}
        self.pose: dict[Any, tuple[float, float, float]] = {}
        self.closed: set[Any] = set()
        self.best_g: dict[Any, float] = {}
        self.heap: list[tuple] = []
        self.counter = 0
        self.expansions = 0
        self.refusals = _Refusals()

    def run(self, deadline: Deadline) -> _Outcome:
        start = (0, 0)
        pose0 = tuple(float(v) for v in self.grid.start)
        self.heap = [(self.p.b * self.grid.h(start), 0, start, None, 0.0, pose0, None)]
        while self.heap:
            if deadline.expired():
                return _Outcome(None, self.expansions, True, self.refusals)
            _, _, node, via, g, pose, turn = heapq.heappop(self.heap)
            if node in self.closed:
                continue
            self.closed.add(node)
            self.parent[node], self.pose[node] = via, pose
            if turn is not None:
                self.pose[(node, "turn")] = turn
            if node == _GOAL:
                return _Outcome(self.trace(), self.expansions, False, self.refusals)
            self.expansions += 1
            self.expand(node, g, pose)
        return _Outcome(None, self.expansions, False, self.refusals)

    def expand(self, node: tuple[int, int], g: float, pose: tuple) -> None:
        """Queue the free steps out of node, and the goal when it is in reach."""
        kids = [(node[0] + di, node[1] + dj) for di, dj in NEIGHBOURS]
        kids = [k for k in kids if k not in self.closed and self.grid.inside(k)]
        if kids:
            poses, lines = self.motions(node, pose, kids)
            if len(lines):
                free = self.checker.polylines_free(lines, self.check)
                self.refusals.blocked += int((~free).sum())
                a = np.asarray(pose[:2])
                for k, ok, arrive in zip(poses["kids"], free, poses["arrive"], strict=True):
                    if ok:
                        self.push(k, node, g + math.dist(a, arrive[:2]), tuple(arrive))
        if self.grid.near_goal(node, self.reach):
            self.push_goal(node, g, pose)

    def motions(self, node: tuple[int, int], pose: tuple, kids: list) -> tuple[dict, np.ndarray]:
        """The motions (P, S + 1, 3) from node to the kids that keep the heading
        limit (and reverse only where the motion model allows it), and their
        arrival poses."""
        grid = self.grid
        b = grid.points(kids)
        s_kids = np.array([grid.s_l(k)[0] for k in kids])
        a = np.broadcast_to(np.asarray(pose[:2]), b.shape)
        if self.motion:
            s_mid = (s_kids + grid.s_l(node)[0]) / 2
            theta, back = grid.step_headings(a, b, s_mid)
            depart = np.column_stack([a, theta])
            arrive = np.column_stack([b, theta])
            ok = grid.keeps_limit(depart) & grid.keeps_limit(arrive)
            self.refusals.heading += int((~ok).sum())
            if not self.reverse_ok:
                self.refusals.reverse += int((ok & back).sum())
                ok &= ~back
            here = np.column_stack([a, np.full(len(b), pose[2])])
            lines = np.stack([here, depart, arrive], axis=1)[ok]
        else:
            arrive = np.column_stack([b, grid.axis_heading(s_kids)])
            ok = grid.keeps_limit(arrive)
            self.refusals.heading += int((~ok).sum())
            lines = np.stack([np.broadcast_to(np.asarray(pose), arrive.shape), arrive], axis=1)
            lines = lines[ok]
        chosen = [k for k, keep in zip(kids, ok, strict=True) if keep]
        return {"kids": chosen, "arrive": arrive[ok].tolist()}, lines

    def push(self, key: Any, via: Any, g: float, pose: tuple, turn: tuple | None = None) -> None:
        if g >= self.best_g.get(key, math.inf):
            return
        self.best_g[key] = g
        h = 0.0 if key == _GOAL else self.grid.h(key)
        self.counter += 1
        heapq.heappush(self.heap, (g + self.p.b * h, self.counter, key, via, g, pose, turn))

    def push_goal(self, node: tuple[int, int], g: float, pose: tuple) -> None:
        """Queue the final connection from node to the goal when it is free."""
        grid = self.grid
        gx, gy, gth = (float(v) for v in grid.goal)
        d = math.hypot(gx - pose[0], gy - pose[1])
        turn = None
        if not self.motion:
            line = np.array([pose, (gx, gy, gth)])
        elif d < 1e-12:
            line = np.array([pose, (gx, gy, gth)])
        else:
            a, b = np.array([pose[:2]]), np.array([[gx, gy]])
            theta, back = grid.step_headings(a, b, np.array([(grid.s_l(node)[0] + grid.sg) / 2]))
            th = float(theta[0])
            ends = np.array([[pose[0], pose[1], th], [gx, gy, th]])
            if not grid.keeps_limit(ends).all():
                self.refusals.heading += 1
                return
            if bool(back[0]) and not self.reverse_ok:
                self.refusals.reverse += 1
                return
            turn = (gx, gy, th)
            line = np.array([pose, (pose[0], pose[1], th), turn, (gx, gy, gth)])
        if not self.checker.motion_free(line, self.check):
            self.refusals.blocked += 1
            return
        self.push(_GOAL, node, g + d, (gx, gy, gth), turn)

    def trace(self) -> np.ndarray:
        """The path's poses: in "motion" mode each step turns in place, then drives."""
        chain = []
        node = _GOAL
        while node is not None:
            chain.append(node)
            node = self.parent[node]
        chain.reverse()
        out: list[tuple[float, float, float]] = [self.pose[chain[0]]]
        for node in chain[1:]:
            arrive = self.pose[node]
            if node == _GOAL and (node, "turn") in self.pose:
                arrive, last = self.pose[(node, "turn")], arrive
            else:
                last = None
            if self.motion:
                out.append((out[-1][0], out[-1][1], arrive[2]))
            out.append(arrive)
            if last is not None:
                out.append(last)
        path = np.array(out)
        keep = np.concatenate([[True], np.abs(np.diff(path, axis=0)).max(axis=1) > 1e-12])
        path = path[keep]
        path[:, 2] = np.unwrap(path[:, 2])
        return path


@register("astar-conventional")
class AStarConventional(Planner):
    """The paper's "before": weighted A* (Eq. 11) on the 8-connected grid of Fig. 8 (left).

    L0 of the ablation ladder: the predictor as the hard test (risk > T
    rejects a step), f = g + b h with g the Euclidean length and h the
    Euclidean distance to the goal (in the route's frame outside version-1
    corridors), no heading limit in the neighbourhood, no posture term, no
    exp(P_U) segment, no smoothing. See the module docstring for where the
    grid lies and how the goal joins it.

    motion_class(): with heading "fixed" (the default) the machine keeps the
    drift's heading and slides sideways on every diagonal or lateral step, so
    the planner is a HOLONOMIC reference (its paths are judged like all others
    and are not drivable wherever they slide); with heading "motion" it turns
    in place onto every step and drives along its axis, as the machine does, so
    it is MACHINE, and every step that points more than theta_max off the axis
    (all diagonal and lateral steps of this grid) is refused: it cannot move
    sideways, and a goal to the side of the start is reached only if the final
    connection keeps the limit.

    Parameters (defaults): heading ("fixed"; or "motion"), step_m (0:
    step_frac x the route's narrowest drift width), step_frac (1/6: the 1 m
    grid of Fig. 8 in the 6 m tunnel, 0.1 m in the 0.6 m passage), b (1.0),
    collision ("predictor"; or "exact", "grid"), check_step_m (0: check_frac x
    W_b), check_frac (0.05), connect_steps (1.0: the goal joins the nodes
    within one unit along and across, its 8-neighbourhood), corner_radius_frac
    (0.6) and sharp_turn_deg (10): the route frame's, as for pf-astar.
    """

    default_budget_s = 5.0

    @dataclass(frozen=True)
    class Params:
        heading: str = "fixed"
        step_m: float = 0.0
        step_frac: float = 1 / 6
        b: float = 2.0
        collision: str = "predictor"
        check_step_m: float = 0.0
        check_frac: float = 0.05
        connect_steps: float = 1.0
        corner_radius_frac: float = 0.6
        sharp_turn_deg: float = 10.0

        def check(self) -> str:
            if self.heading not in HEADING_MODES:
                return f"heading must be one of {', '.join(HEADING_MODES)} (got {self.heading!r})"
            return search_params_problem(self)

    def motion_class(self) -> str:
        return MACHINE if self.params.heading == "motion" else HOLONOMIC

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
        }
        refused = check_start_goal(problem, checker)
        if refused is None and p.heading == "motion":
            refused = reverse_refusal(problem)
        if refused:
            stats["collision_checks"] = checker.checks
            return PlanResult(refused.status, None, stats, refused.message)
        motion = problem.motion
        if p.heading == "motion" and motion.kind == "tracked" and not motion.pivot:
            message = "heading 'motion' turns in place at every node and the model forbids pivots"
            return PlanResult(Status.FAILED, None, stats, message)
        try:
            grid = _Grid(problem, p)
        except NoLattice as exc:
            return PlanResult(Status.FAILED, None, stats, str(exc))
        check = p.check_step_m or p.check_frac * problem.scene.footprint.W_b
        outcome = _GridSearch(grid, p, problem, checker, check).run(deadline)
        stats.update(
            expansions=outcome.expansions,
            collision_checks=checker.checks,
            search_time_s=time.perf_counter() - t0,
            step_m=grid.step,
            refused_heading=outcome.refusals.heading,
            refused_reverse=outcome.refusals.reverse,
            blocked_steps=outcome.refusals.blocked,
        )
        if outcome.poses is not None:
            return PlanResult(Status.SOLVED, outcome.poses, stats)
        if outcome.timed_out:
            message = f"time budget spent after {outcome.expansions} expansions"
            return PlanResult(Status.TIMEOUT, None, stats, message)
        return PlanResult(Status.FAILED, None, stats, _no_path(grid, p, problem, outcome))


def _no_path(grid: _Grid, p: AStarConventional.Params, problem: Problem, outcome: _Outcome) -> str:
    """Why the grid holds no path: how many steps each test refused."""
    r = outcome.refusals
    parts = []
    if r.heading:
        parts.append(
            f"{r.heading} broke the heading limit ({math.degrees(problem.theta_max):.3g} deg "
            "off the drift axis; a diagonal step of this grid points 45 deg off it, a lateral "
            "one 90 deg)"
        )
    if r.reverse:
        parts.append(f"{r.reverse} drove backwards, which the motion model forbids")
    if r.blocked:
        were = "was" if r.blocked == 1 else "were"
        parts.append(f"{r.blocked} {were} blocked under the {p.collision} model")
    why = "; ".join(parts) if parts else "no step out of the start was possible"
    message = f"no grid path after {outcome.expansions} expansions: of the steps tried, {why}"
    side = abs(grid.lg - grid.l0)
    if p.heading == "motion" and r.heading and side > 1e-9:
        message += (
            f". With heading 'motion' only steps along the axis keep the limit, and the goal "
            f"lies {side:.3g} m to the side of the start"
        )
    return message
