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

Where the grid lies: in world coordinates, in the query's planning space
(problem.space, geometry/space.py), on unit cells along the drift axes
(planners/frames.py, AxisGrid): node (i, j) lies j units along the axis and i
units to its right of the start, so that in a version-1 corridor it is the
paper's grid in world x and y and around a bend its rows follow the bend. A
neighbour that lies nearer another axis (in a junction) is that axis's node.
The node's heading under "fixed" is the axis's (its chord over one unit).
Every step is a straight motion between the nodes' poses that must stay in
the space's region, keep the heading rule at its densified poses and be free
under the collision model. The goal is one more node, joined to the grid nodes
within connect_steps units of it along and across the local axis (its
8-neighbourhood by default).
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tunnelbench.geometry import motion_heading, wrap
from tunnelbench.geometry.space import AxisFrame
from tunnelbench.planners.base import (
    HOLONOMIC,
    MACHINE,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Status,
)
from tunnelbench.planners.frames import AxisGrid, StepFrame
from tunnelbench.planners.pf_astar import (
    Collisions,
    Heuristic,
    Rechecks,
    Refusals,
    continuous_headings,
    first_rejected,
    lines_rule_ok,
    open_plan,
    rule_ok,
    search_params_problem,
    step_length,
)

HEADING_MODES = ("fixed", "motion")
# The 8-connected neighbourhood of Fig. 8 (left), as (di lateral, dj along) units.
NEIGHBOURS = tuple((di, dj) for dj in (1, 0, -1) for di in (-1, 0, 1) if (di, dj) != (0, 0))
_GOAL = ("goal",)


@dataclass
class _Outcome:
    poses: np.ndarray | None
    tags: list | None
    expansions: int
    timed_out: bool = False
    budget_spent: bool = False
    refusals: Refusals = field(default_factory=Refusals)


@dataclass(slots=True)
class _GridNode:
    """A grid node (axis, i, j) of the AxisGrid, or the goal: its pose (where the step
    into it arrives; for the goal in "motion" mode also the turn onto the final
    drive), the local axis heading there, its parent's key and g."""

    key: Any
    pose: tuple[float, float, float]
    psi: float
    parent: Any
    g: float
    turn: tuple[float, float, float] | None = None


def _facing(psi: float, theta: float) -> float:
    """The local axis heading (psi or psi + pi) nearer the machine's heading theta."""
    return psi if abs(float(wrap(theta - psi))) <= math.pi / 2 else float(wrap(psi + math.pi))


class _GridSearch:
    """One weighted A* over the grid (Algorithm 2 with Eq. 11) for one plan().

    A state is a grid node. Expanding a node checks the motions to all of its 8
    neighbours in one batched call (Algorithm 2 checks n' when it updates it)
    and queues the free ones with f = g + b h; g adds the Euclidean length of
    each step. With heading "motion" a motion turns in place at the node onto
    the step's heading and then drives; with "fixed" it moves straight between
    the two nodes' poses (at the local drift axis), sliding where the step is
    not along the axis.
    """

    def __init__(
        self,
        params: AStarConventional.Params,
        problem: Problem,
        collisions: Collisions,
        heuristic: Heuristic,
        step: float,
        banned: set[tuple] | frozenset = frozenset(),
    ) -> None:
        self.p, self.col, self.world_h, self.step = params, collisions, heuristic, step
        self.banned = banned
        self.space = problem.space
        self.problem = problem
        self.motion = params.heading == "motion"
        self.reverse_ok = problem.motion.reverse
        self.reach = params.connect_steps * step
        self.goal = tuple(float(v) for v in problem.goal_pose)
        self.frame0 = self.space.axis_frame(problem.start_pose[None, :2])
        self.grid = AxisGrid(self.space, step, problem.start_pose)
        goal = self.space.axis_frame(problem.goal_pose[None, :2])
        self.goal_axis, self.goal_s, self.goal_l = (
            int(goal.axis[0]),
            float(goal.s[0]),
            float(goal.l[0]),
        )
        self.closed: dict[Any, _GridNode] = {}
        self.best_g: dict[Any, float] = {}
        self.heap: list[tuple] = []
        self.counter = 0
        self.expansions = 0
        self.refusals = Refusals()

    def run(self, deadline: Deadline) -> _Outcome:
        sx, sy, sth = (float(v) for v in self.problem.start_pose)
        psi = float(self.grid.tangents(self.grid.axis0, np.zeros(1))[0])
        start = _GridNode((self.grid.axis0, 0, 0), (sx, sy, sth), psi, None, 0.0)
        f0 = self.frame0
        h0 = self.h(sx, sy, int(f0.axis[0]), float(f0.s[0]), float(f0.l[0]))
        if not math.isfinite(h0):
            self.refusals.unreachable += 1
            return _Outcome(None, None, 0, refusals=self.refusals)
        self.heap = [(self.p.b * h0, 0, start)]
        budget = self.p.max_expansions
        while self.heap:
            if deadline.expired():
                return _Outcome(None, None, self.expansions, timed_out=True, refusals=self.refusals)
            if budget and self.expansions >= budget:
                return _Outcome(
                    None, None, self.expansions, budget_spent=True, refusals=self.refusals
                )
            _, _, node = heapq.heappop(self.heap)
            if node.key in self.closed:
                continue
            self.closed[node.key] = node
            if node.key == _GOAL:
                path, tags = self.trace(node)
                return _Outcome(path, tags, self.expansions, refusals=self.refusals)
            self.expansions += 1
            self.expand(node)
        return _Outcome(None, None, self.expansions, refusals=self.refusals)

    def expand(self, node: _GridNode) -> None:
        """Queue the free steps out of node, and the goal when it is in reach."""
        x, y, _ = node.pose
        keys, pts, fr = self.neighbours(node)
        psi = fr.heading
        fresh = [
            i
            for i, k in enumerate(keys)
            if k not in self.closed and (node.key, k) not in self.banned
        ]
        if fresh:
            lines, arrive, ok = self.motions(node, pts[fresh], psi[fresh])
            chosen = [i for i, keep in zip(fresh, ok, strict=True) if keep]
            if chosen:
                free = self.col.motions_free_lines(lines[ok])
                self.refusals.blocked += int((~free).sum())
                for i, pose, is_free in zip(chosen, arrive[ok].tolist(), free, strict=True):
                    if not is_free:
                        continue
                    hk = self.h(pose[0], pose[1], int(fr.axis[i]), float(fr.s[i]), float(fr.l[i]))
                    if not math.isfinite(hk):
                        self.refusals.unreachable += 1
                        continue
                    g = node.g + math.dist((x, y), pose[:2])
                    self.push(_GridNode(keys[i], tuple(pose), float(psi[i]), node.key, g), hk)
        self.push_goal(node, StepFrame.at("axis", node.psi))

    def neighbours(self, node: _GridNode) -> tuple[list, np.ndarray, AxisFrame]:
        """The 8 neighbours of node on its axis's grid (Fig. 8 left): their keys, points
        and local axes. A neighbour nearer another axis is the node of that axis's grid
        whose cell holds it (in a junction)."""
        axis, i, j = node.key
        di = np.array([d[0] for d in NEIGHBOURS])
        dj = np.array([d[1] for d in NEIGHBOURS])
        pts = self.grid.points(axis, i + di, j + dj)
        fr = self.space.axis_frame(pts)
        keys = [(axis, i + a, j + b) for a, b in NEIGHBOURS]
        other = np.flatnonzero(fr.axis != axis)
        if len(other):
            moved = self.grid.nodes(pts[other])
            for k, key in zip(other.tolist(), moved, strict=True):
                keys[k] = key
                pts[k] = self.grid.points(key[0], np.array([key[1]]), np.array([key[2]]))[0]
            again = self.space.axis_frame(pts[other])
            fr = AxisFrame(*(a.copy() for a in fr))
            for mine, theirs in zip(fr, again, strict=True):
                mine[other] = theirs
        # The axis heading at each node: its chord over one unit (smooth round a bend).
        heading = fr.heading.copy()
        for a in {k[0] for k in keys}:
            mine = [n for n, k in enumerate(keys) if k[0] == a]
            heading[mine] = self.grid.tangents(a, np.array([keys[n][2] for n in mine]))
        return keys, pts, fr._replace(heading=heading)

    def h(self, x: float, y: float, axis: int, s: float, l: float) -> float:
        """The heuristic at a node: on the goal's axis the distance in the axis's
        coordinates (arc length and offset; the Euclidean distance along a straight
        axis, as the paper's grid has it, and along a bend its rows rather than a chord
        through the inside, which a grid that slides would cut), elsewhere the lattice
        planners' heuristic."""
        if self.p.heuristic == "drifts" and axis == self.goal_axis:
            return math.hypot(self.goal_s - s, self.goal_l - l)
        return self.world_h(x, y)

    def motions(
        self, node: _GridNode, b: np.ndarray, psi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The motions (P, S + 1, 3) from node to the kids at b (P, 2), their arrival
        poses, and which keep the heading rule and the region (and reverse only where
        the motion model allows it)."""
        x, y, theta = node.pose
        a = np.broadcast_to(np.array([x, y]), b.shape)
        if self.motion:
            ref = _facing(node.psi, theta)
            rel = wrap(motion_heading(b - a) - ref)
            back = np.abs(rel) > math.pi / 2
            heading = ref + np.where(back, wrap(rel + math.pi), rel)
            heading_ok, region_ok = rule_ok(self.space, a, np.full(len(b), theta), heading, b)
            ok = heading_ok & region_ok
            self.refusals.heading += int((~heading_ok).sum())
            self.refusals.region += int((heading_ok & ~region_ok).sum())
            if not self.reverse_ok:
                self.refusals.reverse += int((ok & back).sum())
                ok &= ~back
            here = np.column_stack([a, np.full(len(b), theta)])
            depart = np.column_stack([a, heading])
            arrive = np.column_stack([b, heading])
            lines = np.stack([here, depart, arrive], axis=1)
        else:
            heading = np.array([_facing(float(p), theta) for p in psi])
            arrive = np.column_stack([b, heading])
            here = np.broadcast_to(np.asarray(node.pose), arrive.shape)
            lines = np.stack([here, arrive], axis=1)
            heading_ok, region_ok = lines_rule_ok(self.space, lines)
            ok = heading_ok & region_ok
            self.refusals.heading += int((~heading_ok).sum())
            self.refusals.region += int((heading_ok & ~region_ok).sum())
        return lines, arrive, ok

    def push(self, node: _GridNode, hh: float) -> None:
        if node.g >= self.best_g.get(node.key, math.inf):
            return
        self.best_g[node.key] = node.g
        self.counter += 1
        heapq.heappush(self.heap, (node.g + self.p.b * hh, self.counter, node))

    def push_goal(self, node: _GridNode, frame: StepFrame) -> None:
        """Queue the final connection from node to the goal when it is in reach and free."""
        x, y, theta = node.pose
        gx, gy, gth = self.goal
        if (node.key, _GOAL) in self.banned:
            return
        rx, ry = gx - x, gy - y
        along = rx * frame.t[0] + ry * frame.t[1]
        across = rx * frame.n[0] + ry * frame.n[1]
        if abs(along) > self.reach + 1e-9 or abs(across) > self.reach + 1e-9:
            return
        d = math.hypot(rx, ry)
        turn = None
        if not self.motion or d < 1e-12:
            line = np.array([node.pose, (gx, gy, gth)])
            heading_ok, region_ok = lines_rule_ok(self.space, line[None])
        else:
            ref = _facing(node.psi, theta)
            rel = float(wrap(motion_heading(np.array([rx, ry])) - ref))
            back = abs(rel) > math.pi / 2
            th = ref + (float(wrap(rel + math.pi)) if back else rel)
            if back and not self.reverse_ok:
                self.refusals.reverse += 1
                return
            at = np.array([[x, y], [gx, gy]])
            heading_ok, region_ok = rule_ok(
                self.space, at, np.array([theta, th]), np.array([th, gth]), at[[1, 1]]
            )
            turn = (gx, gy, th)
            line = np.array([node.pose, (x, y, th), turn, (gx, gy, gth)])
        if not heading_ok.all():
            self.refusals.heading += 1
            return
        if not region_ok.all():
            self.refusals.region += 1
            return
        if not self.col.motion_free(line):
            self.refusals.blocked += 1
            return
        goal = _GridNode(_GOAL, (gx, gy, gth), node.psi, node.key, node.g + d, turn)
        self.push(goal, 0.0)

    def trace(self, goal: _GridNode) -> tuple[np.ndarray, list]:
        """The path's poses (in "motion" mode each step turns in place, then drives), and
        for each pose the step (parent key, node key) whose motion ends there."""
        chain = [goal]
        while chain[-1].parent is not None:
            chain.append(self.closed[chain[-1].parent])
        chain.reverse()
        out: list[tuple[float, float, float]] = [chain[0].pose]
        tags: list = [None]
        for node in chain[1:]:
            move = (node.parent, node.key)
            arrive, last = node.pose, None
            if node.turn is not None:
                arrive, last = node.turn, node.pose
            if self.motion:
                out.append((out[-1][0], out[-1][1], arrive[2]))
                tags.append(move)
            out.append(arrive)
            tags.append(move)
            if last is not None:
                out.append(last)
                tags.append(move)
        path = np.array(out)
        keep = np.concatenate([[True], np.abs(np.diff(path, axis=0)).max(axis=1) > 1e-12])
        return continuous_headings(path[keep]), [t for t, k in zip(tags, keep, strict=True) if k]


class AStarConventional(Planner):
    """The paper's "before": weighted A* (Eq. 11) on the 8-connected grid of Fig. 8 (left).

    L0 of the ablation ladder: the predictor as the hard test (risk > T
    rejects a step), f = g + b h with g the Euclidean length and h the
    distance to the goal (the Euclidean distance in a corridor; on the goal's
    axis the distance in its arc length and offset, elsewhere the lattice
    planners' distance along the drifts), no heading limit in the
    neighbourhood, no posture term, no exp(P_U) segment, no smoothing. See
    the module docstring for where the grid lies and how the goal joins it.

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
    step_frac x the narrowest drift width on the shortest route), step_frac
    (1/6: the 1 m grid of Fig. 8 in the 6 m tunnel, 0.1 m in the 0.6 m
    passage), b (2.0), collision ("predictor"; or "exact"), check_step_m (0:
    check_frac x W_b), check_frac (0.05), connect_steps (1.0: the goal joins
    the nodes within one unit along and across, its 8-neighbourhood),
    heuristic ("drifts": on the goal's axis the distance in its arc length and
    offset, elsewhere pf-astar's; the Euclidean distance in a corridor; or
    "euclidean"), heuristic_cell_frac (1.0), max_expansions (0:
    no limit; else a timeout after this many expansions), recheck (true),
    recheck_rounds (20), recheck_exact_after (3): the exact re-check of the
    returned path, as for pf-astar.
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
        heuristic: str = "drifts"
        heuristic_cell_frac: float = 1.0
        max_expansions: int = 0
        recheck: bool = True
        recheck_rounds: int = 20
        recheck_exact_after: int = 3

        def check(self) -> str:
            if self.recheck_rounds < 0 or self.recheck_exact_after < 0:
                return "recheck_rounds and recheck_exact_after must be >= 0"
            if self.heading not in HEADING_MODES:
                return f"heading must be one of {', '.join(HEADING_MODES)} (got {self.heading!r})"
            return search_params_problem(self)

    def motion_class(self) -> str:
        return MACHINE if self.params.heading == "motion" else HOLONOMIC

    def plan(self, problem: Problem) -> PlanResult:
        p = self.params
        deadline = Deadline(problem.time_budget_s)
        t0 = time.perf_counter()
        stats: dict[str, Any] = {}
        space = problem.space
        check = p.check_step_m or p.check_frac * problem.scene.footprint.W_b
        turns = p.heading == "motion"
        col, refused = open_plan(
            problem, p.collision, check, turns, "heading 'motion' turns", stats
        )
        if refused is not None:
            return refused
        step = step_length(problem, p.step_m, p.step_frac)
        heuristic = Heuristic(space, p.heuristic, p.heuristic_cell_frac * step)
        rechecks = Rechecks(p, space, col)
        banned = rechecks.banned
        expansions = 0
        while True:
            search = _GridSearch(p, problem, col, heuristic, step, banned)
            outcome = search.run(deadline)
            expansions += outcome.expansions
            r = outcome.refusals
            stats.update(
                expansions=expansions,
                collision_checks=col.checks,
                search_time_s=time.perf_counter() - t0,
                step_m=step,
                refused_heading=r.heading,
                refused_reverse=r.reverse,
                blocked_steps=r.blocked,
                rechecks=len(banned),
            )
            if outcome.poses is None:
                break
            k = first_rejected(problem, outcome.poses) if p.recheck else None
            if k is None:
                return PlanResult(Status.SOLVED, outcome.poses, stats)
            message = rechecks.ban(outcome.tags[k + 1], "grid")
            col = rechecks.col
            if message:
                return PlanResult(Status.FAILED, None, stats, message)
        if outcome.timed_out:
            message = f"timeout after {expansions} expansions"
            return PlanResult(Status.TIMEOUT, None, stats, message)
        if outcome.budget_spent:
            message = f"expansion budget spent after {expansions} expansions"
            return PlanResult(Status.TIMEOUT, None, stats, message)
        return PlanResult(Status.FAILED, None, stats, _no_path(search, p, problem, outcome))


def _no_path(
    search: _GridSearch, p: AStarConventional.Params, problem: Problem, outcome: _Outcome
) -> str:
    """Why the grid holds no path: how many steps each test refused."""
    heading = (
        f"broke the heading limit ({math.degrees(problem.theta_max):.3g} deg off the drift "
        "axis; a diagonal step of this grid points 45 deg off it, a lateral one 90 deg)"
    )
    why = outcome.refusals.why(p.collision, heading)
    if why == "none":
        why = "no step out of the start was possible"
    message = (
        f"no grid path: search exhausted after {outcome.expansions} expansions "
        f"(of the steps tried: {why})"
    )
    start, goal = problem.start_pose, problem.goal_pose
    n = StepFrame.at("axis", float(search.frame0.heading[0])).n
    side = abs((goal[0] - start[0]) * n[0] + (goal[1] - start[1]) * n[1])
    if p.heading == "motion" and outcome.refusals.heading and side > 1e-9:
        message += (
            f". With heading 'motion' only steps along the axis keep the limit, and the goal "
            f"lies {side:.3g} m to the side of the start"
        )
    return message
