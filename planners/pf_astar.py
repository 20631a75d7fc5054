"""pf-astar (the paper's improved A*) and weighted-astar (step 1 of the ablation ladder).

Both search the same heading-limited lattice (Sec. 3.3.1, Fig. 8 right) in
world coordinates through the query's planning space (problem.space,
geometry/space.py), and reject every motion on which the collision model
says blocked (the predictor at T by default: Algorithm 2, line 12). They
differ in what the paper changed:

- pf-astar: f = g + b h + k |theta_c - theta_e|, with b exp(P_U) h in place
  of b h where P_U > P_T (Eq. 13); Bezier smoothing of the corners (Sec. 3.4).
  Its switches k = 0, exp_risk = false and smooth = false take each of the
  three away, which gives the ladder's rungs L2 and L3 (bench/report_ladder.py).
- weighted-astar: f = g + b h (Eq. 11) on the same lattice, no smoothing:
  the ladder's L1. The paper's own "before" method, weighted A* on the
  8-connected grid of Fig. 8 (left), is astar-conventional (L0).

The lattice. From a node, a step of one unit runs along the local drift axis
(space.axis_frame: the nearest axis segment) the way the machine travels,
its lateral offset split into `subdivisions` parts on either side up to
step tan(theta_max) (Fig. 8). In a junction, where the heading rule is
lifted, the step is laid out about the machine's own heading instead, so
that it can turn from one drift into another by up to theta_max a step.
The machine's heading is the direction of its motion, reversed when it
drives backwards, and it turns in place at the nodes. Every motion (the
turn in place, then the straight drive) must stay in the space's region and
keep the heading rule at its densified poses (space.inside, space.heading_ok)
and be free under the collision model. In a version-1 corridor the axis is
the corridor's, and the nodes and paths are those of the paper's lattice.

By default (the paper's planner) the machine keeps its facing: it drives
forwards, or backwards all the way (O1 -> M), whichever leads towards the
goal from the start. With manoeuvres = true (the bundled variant
pf-astar-manoeuvres) every node also steps the other way along the axis
(driving backwards while facing forwards, or the reverse) and, in a
junction, turns in place by pivot_step_deg at a time: what the paper's
planner would gain from the manoeuvres its machine has (three-point turns,
backing into a cross-cut, turning round in a junction).

b defaults to 2.0 for both (the b sweep of docs/paper-readings.md section 6:
the fewest expansions whose median lengths stay within 0.5 % of b = 1's), so
that the ladder's rungs share it and each adds one thing.
"""

from __future__ import annotations

import functools
import heapq
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tunnelbench.geometry import densify_polylines, densify_segments, motion_heading, wrap
from tunnelbench.geometry.motion import segments
from tunnelbench.geometry.space import AxisFrame, PlanningSpace, SpaceChecker
from tunnelbench.planners.base import (
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Status,
    check_start_goal,
    collision_model_problem,
)
from tunnelbench.planners.frames import Anchor, LatticeHash, StepFrame
from tunnelbench.planners.smoothing import Corner, max_sample_turn, plan_corners, sample_corner

LATTICE_COLLISION_MODELS = ("predictor", "exact")
HEURISTICS = ("drifts", "euclidean")
# Below this slip tolerance (deg) curves are sampled as if it were this one; the
# validator then judges the chords.
_MIN_SLIP_DEG = 0.5
# A turn in place is checked against the heading rule at headings at most this far
# apart. At a fixed point the rule allows one or two arcs of 2 theta_max (all headings
# in a junction), separated by gaps of at least pi - 2 theta_max (140 deg at 20 deg):
# finer samples than the gaps find every turn that leaves the allowed arcs.
_PIVOT_SAMPLE = math.radians(15.0)
_ALONG_EPS = 1e-9  # m: a node at most this far short of the goal's cross-section is on it


# ----- what the planners share with astar-conventional -----------------------------------
class Collisions:
    """The planner's collision model over the space's counting checker.

    Poses are tested with checker.blocked (the predictor at T, or python-fcl);
    motions are densified to check_step under the predictor and certified by
    the one certifier under "exact" (space.collision_free).
    """

    def __init__(self, space: PlanningSpace, model: str, check_step: float) -> None:
        self.space, self.model, self.step = space, model, check_step
        self.checker: SpaceChecker = space.checker(model)
        self.threshold = space.scene.field.T

    @property
    def checks(self) -> int:
        return self.checker.checks

    def blocked_and_risk(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Blocked-or-free under the model and the predictor's P_U (one risk call
        under the predictor model)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        risk = self.space.risk(poses)
        if self.model == "predictor":
            self.checker.checks += len(poses)
            return risk > self.threshold, risk
        return self.checker.blocked(poses), risk

    def dense(self, poses: np.ndarray) -> np.ndarray:
        """The poses of one motion densified to the check step."""
        lines = np.asarray(poses, dtype=float)[None]
        return densify_polylines(lines, self.space.reach, self.step)[0]

    def motion_free(self, poses: np.ndarray) -> bool:
        """Whether the motion along poses (linear interpolation) is free."""
        if self.model == "exact":
            return self.space.collision_free(poses, self.checker, self.step)
        return not bool(self.checker.blocked(self.dense(poses)).any())

    def motions_free_lines(self, lines: np.ndarray, max_move: float | None = None) -> np.ndarray:
        """Free-or-not of P polylines (P, S + 1, 3), densified to max_move (default: the
        check step); one batched call under the predictor."""
        lines = np.asarray(lines, dtype=float)
        step = max_move or self.step
        if not len(lines):
            return np.zeros(0, dtype=bool)
        if self.model == "exact":
            return np.array(
                [self.space.collision_free(line, self.checker, step) for line in lines],
                dtype=bool,
            )
        poses, owner = densify_polylines(lines, self.space.reach, step)
        hit = self.checker.blocked(poses)
        return ~np.bincount(owner, weights=hit, minlength=len(lines)).astype(bool)

    def motions_free(self, starts: np.ndarray, ends: np.ndarray, max_move: float) -> np.ndarray:
        """Free-or-not of many straight motions starts -> ends."""
        starts = np.asarray(starts, dtype=float).reshape(-1, 3)
        ends = np.asarray(ends, dtype=float).reshape(-1, 3)
        return self.motions_free_lines(np.stack([starts, ends], axis=1), max_move)


class Heuristic:
    """h: the Euclidean distance to the goal, or its maximum with the distance along
    the drifts (space.drift_distance_field: a 2-D Dijkstra over the region eroded by
    the footprint's inradius, walls only). Both are lower bounds on the remaining
    length, so their maximum is too. In a straight corridor the second never exceeds
    the first, and h is the paper's Euclidean distance; around bends and through
    junctions it follows the drifts instead of the rock. inf where no chain of cells
    reaches the goal."""

    def __init__(self, space: PlanningSpace, kind: str, cell: float) -> None:
        self.gx, self.gy = float(space.goal[0]), float(space.goal[1])
        self.field = space.drift_distance_field(cell) if kind == "drifts" else None

    def __call__(self, x: float, y: float) -> float:
        e = math.hypot(self.gx - x, self.gy - y)
        if self.field is None:
            return e
        f = self.field(x, y)
        return f if f > e else e


@dataclass
class Refusals:
    """Why steps out of expanded nodes were not queued (for the failure message)."""

    heading: int = 0
    region: int = 0
    reverse: int = 0
    blocked: int = 0
    unreachable: int = 0

    def why(self, model: str, heading: str = "broke the heading rule about the local axis") -> str:
        """What refused the steps, for a failure message (heading: how a step that broke
        the heading rule is described)."""
        parts = []
        if self.heading:
            parts.append(f"{self.heading} {heading}")
        if self.region:
            parts.append(f"{self.region} left the planning region")
        if self.reverse:
            parts.append(f"{self.reverse} drove backwards, which the motion model forbids")
        if self.blocked:
            were = "was" if self.blocked == 1 else "were"
            parts.append(f"{self.blocked} {were} blocked under the {model} model")
        if self.unreachable:
            parts.append(f"{self.unreachable} ended where the goal is out of reach")
        return "; ".join(parts) if parts else "none"


class Rechecks:
    """The exact re-check's bookkeeping over the searches of one plan(): the motions it
    banned (transitions (parent key, node key)), and the collision model, which turns
    exact after recheck_exact_after bans."""

    def __init__(self, params: Any, space: PlanningSpace, col: Collisions) -> None:
        self.p, self.space, self.col = params, space, col
        self.banned: set[tuple] = set()

    def ban(self, move: tuple, what: str) -> str:
        """Ban move and say why no further search runs ('' when one does)."""
        if len(self.banned) >= self.p.recheck_rounds:
            return (
                f"no {what} path: the exact re-check rejected {len(self.banned) + 1} paths "
                f"found under the {self.col.model} model (recheck_rounds = "
                f"{self.p.recheck_rounds})"
            )
        self.banned.add(move)
        after = self.p.recheck_exact_after
        if self.col.model != "exact" and after and len(self.banned) >= after:
            # The model keeps passing motions that the exact re-check rejects here (rock
            # it cannot see): search on under the exact model.
            checks = self.col.checks
            self.col = Collisions(self.space, "exact", self.col.step)
            self.col.checker.checks = checks
        return ""


def rule_ok(
    space: PlanningSpace,
    at: np.ndarray,
    theta_from: np.ndarray,
    theta_to: np.ndarray,
    to: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Whether each motion "turn in place at `at` from theta_from to theta_to, then drive
    straight to `to`" keeps the heading rule at its densified poses (turns sampled at
    most _PIVOT_SAMPLE apart, drives at space.settings.heading_step_m) and keeps its
    origin in the region: (heading ok, region ok), one batched query for all."""
    at = np.asarray(at, dtype=float).reshape(-1, 2)
    to = np.asarray(to, dtype=float).reshape(-1, 2)
    th0 = np.asarray(theta_from, dtype=float).reshape(-1)
    th1 = np.asarray(theta_to, dtype=float).reshape(-1)
    m = len(at)
    turn = wrap(th1 - th0)
    n_turn = np.maximum(1, np.ceil(np.abs(turn) / _PIVOT_SAMPLE - 1e-12).astype(np.int64))
    dist = np.hypot(*(to - at).T)
    n_drive = np.ceil(dist / space.settings.heading_step_m - 1e-12).astype(np.int64)
    # the turn: n_turn + 1 headings at `at` (both ends); the drive: n_drive points after it
    own_t = np.repeat(np.arange(m), n_turn + 1)
    k_t = np.arange(own_t.size) - np.repeat(np.cumsum(n_turn + 1) - (n_turn + 1), n_turn + 1)
    frac_t = k_t / np.repeat(n_turn, n_turn + 1)
    turn_poses = np.column_stack([at[own_t], th0[own_t] + frac_t * turn[own_t]])
    own_d = np.repeat(np.arange(m), n_drive)
    k_d = np.arange(own_d.size) - np.repeat(np.cumsum(n_drive) - n_drive, n_drive) + 1
    frac_d = k_d / np.maximum(np.repeat(n_drive, n_drive), 1)
    drive_xy = at[own_d] + frac_d[:, None] * (to - at)[own_d]
    drive_poses = np.column_stack([drive_xy, th1[own_d]])
    poses = np.vstack([turn_poses, drive_poses])
    owner = np.concatenate([own_t, own_d])
    bad_heading = ~space.heading_ok(poses)
    heading = np.bincount(owner, weights=bad_heading, minlength=m) == 0
    region = np.ones(m, dtype=bool)
    if len(drive_xy):
        outside = ~space.inside(drive_xy)
        region = np.bincount(own_d, weights=outside, minlength=m) == 0
    return heading, region


def lines_rule_ok(space: PlanningSpace, lines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(heading ok, region ok) of P polylines (P, S + 1, 3) densified so that no outline
    point moves more than space.settings.heading_step_m between checked poses."""
    lines = np.asarray(lines, dtype=float)
    poses, owner = densify_polylines(lines, space.reach, space.settings.heading_step_m)
    m = len(lines)
    heading = np.bincount(owner, weights=~space.heading_ok(poses), minlength=m) == 0
    region = np.bincount(owner, weights=~space.inside(poses), minlength=m) == 0
    return heading, region


def open_plan(
    problem: Problem,
    collision: str,
    check_step: float,
    pivots: bool,
    who: str,
    stats: dict[str, Any],
) -> tuple[Collisions, PlanResult | None]:
    """The collision model of one plan(), and its refusal when the query cannot be
    planned: a start or goal that breaks the heading rule or collides (invalid_query),
    or is blocked under the model, or, for a search that turns in place at its nodes
    (pivots), a motion model without pivots. Fills stats with the counters every
    planner reports."""
    for key in ("expansions", "collision_checks", "rechecks"):
        stats.setdefault(key, 0)
    for key in ("search_time_s", "smoothing_time_s"):
        stats.setdefault(key, 0.0)
    col = Collisions(problem.space, collision, check_step)
    refused = check_start_goal(problem, col.checker)
    stats["collision_checks"] = col.checks
    if refused:
        return col, PlanResult(refused.status, None, stats, refused.message)
    if pivots and problem.motion.kind == "tracked" and not problem.motion.pivot:
        message = f"{who} in place at its nodes and the motion model forbids pivots"
        return col, PlanResult(Status.FAILED, None, stats, message)
    return col, None


def step_length(problem: Problem, step_m: float, step_frac: float) -> float:
    """The unit step: step_m, or step_frac x the narrowest drift on the shortest route
    (the start's local drift where no route joins start and goal)."""
    if step_m:
        return step_m
    space = problem.space
    tmap = problem.scene.map
    if space.route is not None and space.route.axes:
        width = min(tmap.axes[a].width for a in space.route.axes)
    else:
        width = float(tmap.axis_at(problem.start_pose[None, :2])[1][0])
    return step_frac * width


def failure_message(
    what: str, expansions: int, timed_out: bool, budget_spent: bool, refusals: Refusals, model: str
) -> tuple[Status, str]:
    """The status and message of a search that returned no path: its own reason."""
    if timed_out:
        return Status.TIMEOUT, f"timeout after {expansions} expansions"
    if budget_spent:
        return Status.TIMEOUT, f"expansion budget spent after {expansions} expansions"
    return Status.FAILED, (
        f"no {what} path: search exhausted after {expansions} expansions "
        f"(of the steps tried: {refusals.why(model)})"
    )


def continuous_headings(path: np.ndarray) -> np.ndarray:
    """The path with its headings unwrapped where they jump across +-pi."""
    if len(path) > 1 and np.abs(np.diff(path[:, 2])).max() > math.pi:
        path = path.copy()
        path[:, 2] = np.unwrap(path[:, 2])
    return path


# ----- the lattice -----------------------------------------------------------------------
@dataclass(frozen=True)
class _Evaluation:
    """How the search ranks its states (Eq. 11, or Eq. 13 with risk_heuristic), fixed
    for one plan()."""

    b: float
    k: float
    risk_heuristic: bool
    P_T: float


@dataclass(slots=True)
class _Node:
    """A lattice state: where it lies (x, y: the node; its parent plus (vx, vy) is
    where the motion into it arrives, equal up to rounding), the machine's heading,
    how it was entered (kind "start", "drive" with sign +1 forwards / -1 backwards,
    "pivot" by turn rad, "goal"), its anchor and lattice counts, and its local axis
    (heading psi, two_way, junction)."""

    key: Any
    x: float
    y: float
    vx: float
    vy: float
    theta: float
    kind: str
    sign: float
    turn: float
    parent: Any
    g: float
    anchor: Anchor | None
    a: int
    b: int
    psi: float
    two_way: bool
    junction: bool

    def frame(self) -> AxisFrame:
        """Its local axis as a one-point AxisFrame (for PlanningSpace.heading_ok_in)."""
        one = np.zeros(1)
        return AxisFrame(
            one.astype(np.int64),
            one,
            one,
            np.array([self.psi]),
            np.array([self.two_way]),
            np.array([self.junction]),
        )


@dataclass
class _Outcome:
    nodes: list[_Node] | None
    expansions: int
    timed_out: bool = False
    budget_spent: bool = False
    refusals: Refusals = field(default_factory=Refusals)


@dataclass(frozen=True)
class _Steps:
    """The steps out of a node in one frame, relative to the node: displacement,
    heading, lateral offset (units), way along the frame (+-1), driving sign, length,
    and the drive samples (relative points, and the step each belongs to) at which
    the region and, where the axis changes, the heading rule are checked."""

    vx: np.ndarray
    vy: np.ndarray
    heading: np.ndarray
    offs: np.ndarray
    along: np.ndarray
    sign: np.ndarray
    length: list[float]
    own: np.ndarray
    samples: np.ndarray

    @staticmethod
    def join(tables: list[_Steps]) -> _Steps:
        shift = np.cumsum([0] + [len(t.vx) for t in tables[:-1]])
        return _Steps(
            *(
                np.concatenate([getattr(t, f) for t in tables])
                for f in ("vx", "vy", "heading", "offs", "along", "sign")
            ),
            [x for t in tables for x in t.length],
            np.concatenate([t.own + k for t, k in zip(tables, shift, strict=True)]),
            np.vstack([t.samples for t in tables]),
        )


@functools.lru_cache(maxsize=4096)
def _step_frame(kind: str, angle: float) -> StepFrame:
    return StepFrame.at(kind, angle)


_MOTION_CACHE = 4096  # relative motions kept per search (a straight drift repeats a few)


class _LatticeSearch:
    """One weighted A* over the world lattice (Algorithm 2) for one plan().

    A state is a lattice node (its LatticeHash key: positions only by default, as
    in Algorithm 2; with heading bins when manoeuvres or heading_states are on).
    Motions are checked lazily: a child is queued once its arrival pose and its
    departure pose (the end of the turn in place) are free, and the whole motion
    into it (turn in place, then drive) is checked when it is popped, in the same
    collision call as the poses of its own children. A node's first arrival is
    the node (the first one popped).
    """

    def __init__(
        self,
        params: LatticeParams,
        evaluation: _Evaluation,
        problem: Problem,
        collisions: Collisions,
        heuristic: Heuristic,
        banned: set[tuple] | frozenset = frozenset(),
    ) -> None:
        self.p, self.s, self.col, self.h = params, evaluation, collisions, heuristic
        self.banned = banned
        self.problem = problem
        self.space = space = problem.space
        self.start = problem.start_pose
        self.goal = problem.goal_pose
        self.gx, self.gy, self.gth = (float(v) for v in self.goal)
        self.reverse_ok = problem.motion.reverse
        self.manoeuvres = params.manoeuvres
        n = int(params.subdivisions)
        self.offsets = np.arange(-n, n + 1)
        self.offsets_l = self.offsets.tolist()
        step = step_length(problem, params.step_m, params.step_frac)
        self.frame0 = frame0 = space.axis_frame(self.start[None, :2])
        junction0 = bool(frame0.junction[0])
        start_frame = _step_frame(
            "heading" if junction0 else "axis",
            float(self.start[2]) if junction0 else float(frame0.heading[0]),
        )
        self.direction = self._start_direction(start_frame, step)
        if params.fit_rows:
            span = self._straight_span(frame0)
            if span is not None and span > 1e-9:
                # Shorten the step so that the goal lies on a row (Sec. 6 of the readings).
                step = span / max(1, math.ceil(span / step - 1e-9))
        self.step = step
        self.lateral = step * math.tan(problem.theta_max) / n
        self.connect = params.connect_steps * step
        self.end_slope = min(math.tan(problem.theta_max), params.end_units * self.lateral / step)
        self.first_ok = np.abs(self.offsets * self.lateral) <= self.end_slope * step + 1e-12
        binned = self.manoeuvres or params.heading_states
        heading_bin = math.radians(params.heading_bin_deg) if binned else 0.0
        self.hash = LatticeHash(
            frame0, step, self.lateral, heading_bin, math.radians(params.junction_bin_deg)
        )
        self.goal_half_width = float(problem.scene.map.axis_at(self.goal[None, :2])[1][0]) / 2
        self.pivot_step = math.radians(params.pivot_step_deg)
        self.pivot_anywhere = 2 * problem.theta_max >= self.pivot_step  # else in junctions only
        self.rule_step = space.settings.heading_step_m
        self.closed: dict[Any, _Node] = {}
        self.heap: list[tuple] = []
        self.cands: list[tuple[_Node, float]] = []
        self.motions: dict[tuple, np.ndarray] = {}
        self.tables: dict[tuple, _Steps] = {}
        self.theta_max = problem.theta_max
        # Beyond this distance from the goal no step reaches its cross-section.
        self.near_goal = 2 * self.step + self.goal_half_width
        self.counter = 0
        self.expansions = 0
        self.refusals = Refusals()

    # ----- set-up ---------------------------------------------------------------------
    def _start_direction(self, frame: StepFrame, step: float) -> float:
        """+1 (forwards) or -1 (backwards): how the machine, keeping its facing, drives
        along the axis way whose first step leads closer to the goal."""
        sx, sy, sth = (float(v) for v in self.start)
        ahead = self.h(sx + step * frame.t[0], sy + step * frame.t[1])
        behind = self.h(sx - step * frame.t[0], sy - step * frame.t[1])
        way = 1.0 if ahead <= behind else -1.0
        facing = -math.sin(sth) * frame.t[0] + math.cos(sth) * frame.t[1]
        return 1.0 if way * facing >= 0 else -1.0

    def _straight_span(self, frame0: AxisFrame) -> float | None:
        """The distance along the axis from the start to the goal when both lie on one
        straight stretch of it (then the goal can lie on a row); None otherwise."""
        route = self.space.route
        if route is None or len(route.axes) != 1:
            return None
        d = np.diff(route.line, axis=0)
        heads = motion_heading(d[np.hypot(d[:, 0], d[:, 1]) > 1e-9])
        if len(heads) > 1 and np.abs(wrap(heads - heads[0])).max() > 1e-9:
            return None
        t = StepFrame.at("axis", float(frame0.heading[0])).t
        return abs((self.gx - self.start[0]) * t[0] + (self.gy - self.start[1]) * t[1])

    # ----- evaluation (Eqs. 11 and 13) --------------------------------------------------
    def evaluate(self, g: float, hh: float, theta: float, risk: float) -> float:
        s = self.s
        weight = s.b * math.exp(risk) if (s.risk_heuristic and risk > s.P_T) else s.b
        dth = theta - self.gth
        if dth > math.pi or dth < -math.pi:
            dth = float(wrap(dth))
        return g + weight * hh + s.k * abs(dth)

    def push(self, f: float, hh: float, node: _Node) -> None:
        self.counter += 1
        self.cands.append((node, hh))
        heapq.heappush(self.heap, (f, hh, self.counter, len(self.cands) - 1))

    # ----- the search -------------------------------------------------------------------
    def run(self, deadline: Deadline) -> _Outcome:
        sx, sy, sth = (float(v) for v in self.start)
        f0 = self.frame0
        key = self.hash.keys(f0, np.array([sth]))[0]
        start = _Node(
            key,
            sx,
            sy,
            0.0,
            0.0,
            sth,
            "start",
            self.direction,
            0.0,
            None,
            0.0,
            None,
            0,
            0,
            float(f0.heading[0]),
            bool(f0.two_way[0]),
            bool(f0.junction[0]),
        )
        h0 = self.h(sx, sy)
        if not math.isfinite(h0):
            self.refusals.unreachable += 1
            return _Outcome(None, 0, refusals=self.refusals)
        self.push(self.evaluate(0.0, h0, sth, 0.0), h0, start)
        budget = self.p.max_expansions
        while self.heap:
            if deadline.expired():
                return _Outcome(None, self.expansions, timed_out=True, refusals=self.refusals)
            if budget and self.expansions >= budget:
                return _Outcome(None, self.expansions, budget_spent=True, refusals=self.refusals)
            _, _, _, idx = heapq.heappop(self.heap)
            node, hh = self.cands[idx]
            if node.kind == "goal":
                if (node.parent, node.key) not in self.banned and self.col.motion_free(
                    self.goal_motion(node)
                ):
                    return _Outcome(self.trace(node), self.expansions, refusals=self.refusals)
                self.refusals.blocked += 1
                continue
            if node.key in self.closed:
                continue
            self.expand(node, hh)
        return _Outcome(None, self.expansions, refusals=self.refusals)

    def motion_into(self, node: _Node) -> np.ndarray:
        """Poses of the motion into node: turn in place at its parent, then drive (the
        densified motion relative to the parent, kept for reuse: a straight drift
        repeats a few)."""
        if node.parent is None:
            return np.zeros((0, 3))
        par = self.closed[node.parent]
        key = (par.theta, node.theta, node.vx, node.vy, node.turn)
        rel = self.motions.get(key)
        if rel is None:
            if node.kind == "pivot":
                n = max(1, math.ceil(abs(node.turn) / (math.pi / 2) - 1e-12))
                th = par.theta + np.linspace(0.0, node.turn, n + 1)
                line = np.column_stack([np.zeros(n + 1), np.zeros(n + 1), th])
            else:
                line = np.array(
                    [[0.0, 0.0, par.theta], [0.0, 0.0, node.theta], [node.vx, node.vy, node.theta]]
                )
            rel = self.col.dense(line)
            if len(self.motions) >= _MOTION_CACHE:
                self.motions.clear()
            self.motions[key] = rel
        return rel + np.array([par.x, par.y, 0.0])

    def goal_motion(self, node: _Node) -> np.ndarray:
        par = self.closed[node.parent]
        return np.array(
            [
                [par.x, par.y, par.theta],
                [par.x, par.y, node.theta],
                [self.gx, self.gy, node.theta],
                [self.gx, self.gy, self.gth],
            ]
        )

    def expand(self, node: _Node, hh: float) -> None:
        """Close node if the motion into it is free, and queue its children."""
        if (node.parent, node.key) in self.banned:
            return
        kids = self.children(node) + self.pivots(node, hh)
        motion = self.motion_into(node)
        # Each child's arrival pose, and its departure pose (the end of the turn in
        # place at node, part of the motion checked when the child is popped): a child
        # that would be rejected then for that pose is not queued.
        n_kids = len(kids)
        poses = np.empty((len(motion) + 2 * n_kids, 3))
        poses[: len(motion)] = motion
        m = len(motion)
        for c, (kid, _, _) in enumerate(kids):
            poses[m + c] = (node.x + kid.vx, node.y + kid.vy, kid.theta)
            poses[m + n_kids + c] = (node.x, node.y, kid.theta)
        blocked, risk = self.col.blocked_and_risk(poses)
        if blocked[:m].any():
            return
        self.closed[node.key] = node
        self.expansions += 1
        blocked_l = (blocked[m : m + n_kids] | blocked[m + n_kids :]).tolist()
        risk_l = risk[m : m + n_kids].tolist()
        for c, (kid, length, hk) in enumerate(kids):
            if blocked_l[c]:
                self.refusals.blocked += 1
                continue
            kid.g = node.g + length
            if kid.kind == "drive" and node.kind == "drive" and kid.sign != node.sign:
                kid.g += self.p.cusp_cost_m  # a manoeuvre's change of direction
            self.push(self.evaluate(kid.g, hk, kid.theta, risk_l[c]), hk, kid)
        self.push_goal(node)

    def ways(self, node: _Node) -> tuple[StepFrame, list[tuple[float, float]]]:
        """The node's step frame and the ways it may travel: (along +-1, driving sign)."""
        frame = _step_frame(
            "heading" if node.junction else "axis", node.theta if node.junction else node.psi
        )
        facing = -math.sin(node.theta) * frame.t[0] + math.cos(node.theta) * frame.t[1]
        ways = []
        for along in (1.0, -1.0):
            sign = 1.0 if along * facing >= 0 else -1.0
            if not self.manoeuvres and sign != self.direction:
                continue
            ways.append((along, sign))
        return frame, ways

    def steps(self, frame: StepFrame, along: float, sign: float, first: bool) -> _Steps:
        """The steps of one way in one frame (relative to the node), computed once."""
        key = (frame.key, along, sign, first)
        table = self.tables.get(key)
        if table is None:
            n, t = frame.n, frame.t
            lat, step = self.lateral, self.step
            vx = (self.offsets * lat) * n[0] + step * (along * t[0])
            vy = (self.offsets * lat) * n[1] + step * (along * t[1])
            heading = motion_heading(sign * np.column_stack([vx, vy]))
            keep = self.first_ok if first else np.ones(len(vx), dtype=bool)
            vx, vy, heading, offs = vx[keep], vy[keep], heading[keep], self.offsets[keep]
            length = np.hypot(vx, vy)
            k = np.maximum(1, np.ceil(length / self.rule_step - 1e-12).astype(np.int64))
            own = np.repeat(np.arange(len(vx)), k)
            frac = (np.arange(own.size) - np.repeat(np.cumsum(k) - k, k) + 1) / np.repeat(k, k)
            table = _Steps(
                vx,
                vy,
                heading,
                offs,
                np.full(len(vx), along),
                np.full(len(vx), sign),
                [math.hypot(a, b) for a, b in zip(vx.tolist(), vy.tolist(), strict=True)],
                own,
                np.column_stack([frac * vx[own], frac * vy[own]]),
            )
            if len(self.tables) >= _MOTION_CACHE:
                self.tables.clear()
            self.tables[key] = table
        return table

    def children(self, node: _Node) -> list[tuple[_Node, float, float]]:
        """The steps out of node that keep the rule and the region and lead somewhere:
        (child, step length, h at its arrival), in offset order per way."""
        frame, ways = self.ways(node)
        tables = []
        for along, sign in ways:
            if sign < 0 and not self.reverse_ok:
                self.refusals.reverse += len(self.offsets_l)
                continue
            tables.append(self.steps(frame, along, sign, node.kind == "start"))
        if not tables:
            return []
        st = tables[0] if len(tables) == 1 else _Steps.join(tables)
        ax, ay = node.x + st.vx, node.y + st.vy
        live = np.ones(len(ax), dtype=bool)
        if not self.manoeuvres and math.hypot(self.gx - node.x, self.gy - node.y) <= self.near_goal:
            # Not onto or across the goal's cross-section within its drift: a node there
            # cannot reach the goal by a final connection forwards.
            dx, dy = st.along * frame.t[0], st.along * frame.t[1]
            ahead = (self.gx - ax) * dx + (self.gy - ay) * dy
            before = (self.gx - node.x) * dx + (self.gy - node.y) * dy
            side = np.abs((self.gx - ax) * frame.n[0] + (self.gy - ay) * frame.n[1])
            live &= ~(
                (ahead <= _ALONG_EPS * self.step) & (before > 0) & (side <= self.goal_half_width)
            )
        fr = self.space.axis_frame(np.column_stack([ax, ay]))
        keys = self.hash.keys(fr, st.heading)
        for i, key in enumerate(keys):
            if key in self.closed:
                live[i] = False
        if not live.any():
            return []
        heading_ok, region_ok = self.rule(node, st, fr, live)
        same_anchor = node.anchor is not None and node.anchor.frame.key == frame.key
        anchor = node.anchor if same_anchor else Anchor(node.x, node.y, frame)
        a0, b0 = (node.a, node.b) if same_anchor else (0, 0)
        lat, step = self.lateral, self.step
        ax_l, ay_l, th_l = ax.tolist(), ay.tolist(), st.heading.tolist()
        vx_l, vy_l = st.vx.tolist(), st.vy.tolist()
        psi_l, tw_l, j_l = fr.heading.tolist(), fr.two_way.tolist(), fr.junction.tolist()
        offs_l, along_l, sign_l = st.offs.tolist(), st.along.tolist(), st.sign.tolist()
        out: list[tuple[_Node, float, float]] = []
        for i in np.flatnonzero(live).tolist():
            if not heading_ok[i]:
                self.refusals.heading += 1
                continue
            if not region_ok[i]:
                self.refusals.region += 1
                continue
            hk = self.h(ax_l[i], ay_l[i])
            if hk == math.inf:
                self.refusals.unreachable += 1
                continue
            a, b = a0 + offs_l[i], b0 + int(along_l[i])
            px, py = anchor.point(a, b, lat, step)
            kid = _Node(
                keys[i],
                px,
                py,
                vx_l[i],
                vy_l[i],
                th_l[i],
                "drive",
                sign_l[i],
                0.0,
                node.key,
                0.0,
                anchor,
                a,
                b,
                psi_l[i],
                tw_l[i],
                j_l[i],
            )
            out.append((kid, st.length[i], hk))
        return out

    def rule(
        self, node: _Node, st: _Steps, fr: AxisFrame, live: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(heading rule kept, region kept) of the steps out of node.

        The turn in place at node: the end heading against the node's axis and, below
        theta_max = 45 deg, a turn of at most 2 theta_max (both ends then lie in one
        arc of allowed headings, the arcs being separated by more than 2 theta_max),
        else headings _PIVOT_SAMPLE apart. The arrival against its own axis. The drive
        between: sampled every heading_step_m where the axis or the junction changes
        between its ends (elsewhere the heading and the axis are the same all along).
        The region at every drive sample."""
        space = self.space
        th = st.heading
        turn = wrap(th - node.theta)
        frame = node.frame()
        if self.theta_max < math.pi / 4:
            ok = (np.abs(turn) <= 2 * self.theta_max + 1e-12) & space.heading_ok_in(
                frame, th[None]
            )[0]
        else:
            k = max(1, math.ceil(float(np.abs(turn).max(initial=0.0)) / _PIVOT_SAMPLE - 1e-12))
            samples = node.theta + np.linspace(0.0, 1.0, k + 1)[None, :] * turn[:, None]
            ok = space.heading_ok_in(frame, samples.reshape(1, -1)).reshape(len(th), -1).all(axis=1)
        ok &= space.heading_ok_in(fr, th)
        xy = st.samples + np.array([node.x, node.y])
        own = st.own
        use = live[own]
        outside = np.zeros(len(own), dtype=bool)
        outside[use] = ~space.inside(xy[use])
        region = np.bincount(own, weights=outside, minlength=len(th)) == 0
        changes = live & ((fr.heading != node.psi) | (fr.junction != node.junction))
        if changes.any():
            along = changes[own]
            poses = np.column_stack([xy[along], th[own][along]])
            bad = ~space.heading_ok(poses)
            ok &= np.bincount(own[along], weights=bad, minlength=len(th)) == 0
        return ok, region

    def pivots(self, node: _Node, hh: float) -> list[tuple[_Node, float, float]]:
        """With manoeuvres: turns in place by +-pivot_step where the rule allows them."""
        if not self.manoeuvres or not self.problem.motion.pivot:
            return []
        if not (node.junction or self.pivot_anywhere):
            return []
        turns = np.array([self.pivot_step, -self.pivot_step])
        th = node.theta + turns
        frame = node.frame()
        hkeys = self.hash.heading_keys(th, np.full(len(th), node.junction)).tolist()
        keys = [(*node.key[:3], k) for k in hkeys]
        k = max(1, math.ceil(self.pivot_step / _PIVOT_SAMPLE - 1e-12))
        samples = node.theta + np.linspace(0.0, 1.0, k + 1)[None, :] * turns[:, None]
        ok = self.space.heading_ok_in(frame, samples.reshape(1, -1)).reshape(len(turns), -1)
        ok = ok.all(axis=1)
        cost = self.p.pivot_cost_m_per_rad * self.pivot_step
        out = []
        for i, turn in enumerate(turns.tolist()):
            if keys[i] in self.closed:
                continue
            if not ok[i]:
                self.refusals.heading += 1
                continue
            kid = _Node(
                keys[i],
                node.x,
                node.y,
                0.0,
                0.0,
                float(wrap(th[i])),
                "pivot",
                node.sign,
                turn,
                node.key,
                0.0,
                node.anchor,
                node.a,
                node.b,
                node.psi,
                node.two_way,
                node.junction,
            )
            out.append((kid, cost, hh))
        return out

    def push_goal(self, node: _Node) -> None:
        """Queue the final connection from node when the goal is in its reach."""
        frame, ways = self.ways(node)
        rx, ry = self.gx - node.x, self.gy - node.y
        dist = math.hypot(rx, ry)
        for along, sign in ways:
            d = (along * frame.t[0], along * frame.t[1])
            ahead = rx * d[0] + ry * d[1]
            side = rx * frame.n[0] + ry * frame.n[1]
            if not (1e-12 < ahead <= self.connect + 1e-9):
                continue
            if abs(side) > self.end_slope * ahead + 1e-12:
                continue
            if sign < 0 and not self.reverse_ok:
                self.refusals.reverse += 1
                continue
            theta = float(motion_heading(sign * np.array([rx, ry])))
            at = np.array([[node.x, node.y], [self.gx, self.gy]])
            heading_ok, region_ok = rule_ok(
                self.space,
                at,
                np.array([node.theta, theta]),
                np.array([theta, self.gth]),
                at[[1, 1]],
            )
            if not heading_ok.all():
                self.refusals.heading += 1
                continue
            if not region_ok.all():
                self.refusals.region += 1
                continue
            g = node.g + dist
            if node.kind == "drive" and sign != node.sign:
                g += self.p.cusp_cost_m
            goal = _Node(
                ("goal",),
                self.gx,
                self.gy,
                rx,
                ry,
                theta,
                "goal",
                sign,
                0.0,
                node.key,
                g,
                None,
                0,
                0,
                0.0,
                False,
                False,
            )
            self.push(self.evaluate(g, 0.0, theta, 0.0), 0.0, goal)

    def trace(self, goal: _Node) -> list[_Node]:
        """The nodes from the start to the goal."""
        chain = [goal]
        key = goal.parent
        while key is not None:
            chain.append(self.closed[key])
            key = chain[-1].parent
        return chain[::-1]


# ----- from nodes to a path -----------------------------------------------------------
@dataclass
class _Run:
    """Waypoints driven in one direction (sign +1 forwards, -1 backwards), and for each
    the transition (parent key, node key) whose motion arrives there."""

    sign: float
    waypoints: list[tuple[float, float]]
    moves: list[tuple]


@dataclass
class _Turn:
    """A manoeuvre's turn in place to heading theta, and its transition."""

    x: float
    y: float
    theta: float
    move: tuple


def _move(node: _Node) -> tuple:
    return (node.parent, node.key)


def _pieces(nodes: list[_Node]) -> list[_Run | _Turn]:
    """The path's pieces: runs of drives in one direction, and explicit turns in
    place from the manoeuvres' pivots."""
    out: list[_Run | _Turn] = []
    run: _Run | None = None
    prev = nodes[0]
    for node in nodes[1:]:
        if node.kind == "pivot":
            out.append(_Turn(node.x, node.y, node.theta, _move(node)))
            run = None
        else:
            if run is None or run.sign != node.sign:
                run = _Run(node.sign, [(prev.x, prev.y)], [_move(prev)])
                out.append(run)
            run.waypoints.append((node.x, node.y))
            run.moves.append(_move(node))
        prev = node
    return out


def _heading(d: np.ndarray, direction: float) -> np.ndarray:
    """Machine heading for motion vectors d: along them, or against when reversing."""
    return motion_heading(direction * np.asarray(d, dtype=float))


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
    pieces: list[_Run | _Turn],
    corners: list[list[Corner]],
    problem: Problem,
    spacing: float,
) -> tuple[np.ndarray, list]:
    """Poses along the pieces (turn in place at raw corners, follow kept curves), and
    for each pose what produced the motion that ends there: a transition (parent key,
    node key), or ("corner", run index, corner) for a kept curve."""
    out: list[tuple[float, float, float]] = [tuple(problem.start)]
    tags: list = [None]

    def turn(x: float, y: float, theta: float, drive: Any, pivot: Any) -> None:
        last = out[-1]
        if abs(last[0] - x) > 1e-12 or abs(last[1] - y) > 1e-12:
            out.append((x, y, out[-1][2]))  # drive straight to (x, y) first
            tags.append(drive)
        if abs(wrap(theta - out[-1][2])) > 1e-12:
            out.append((x, y, theta))
            tags.append(pivot)

    r = -1
    last_move = None
    for piece in pieces:
        if isinstance(piece, _Turn):
            turn(piece.x, piece.y, piece.theta, piece.move, piece.move)
            last_move = piece.move
            continue
        r += 1
        waypoints = np.array(piece.waypoints)
        moves = piece.moves
        th_leg = _heading(np.diff(waypoints, axis=0), piece.sign)
        by_first = {c.first: c for c in corners[r]}
        turn(*waypoints[0], float(th_leg[0]), moves[0], moves[1])
        i = 1
        last_wp = len(waypoints) - 1
        while i < last_wp:
            c = by_first.get(i)
            if c is not None:
                pts, tan = sample_corner(c, spacing, _max_sample_turn(problem))
                theta = _heading(tan, piece.sign)
                turn(*pts[0], float(theta[0]), moves[i], ("corner", r, c.first))
                out.extend(
                    (float(a), float(b), float(t))
                    for (a, b), t in zip(pts[1:], theta[1:], strict=True)
                )
                tags.extend([("corner", r, c.first)] * (len(pts) - 1))
                i = c.last + 1
            else:
                turn(*waypoints[i], float(th_leg[i]), moves[i], moves[i + 1])
                i += 1
        turn(*waypoints[-1], out[-1][2], moves[-1], moves[-1])
        last_move = moves[-1]
    turn(*problem.goal[:2], float(problem.goal[2]), last_move, last_move)
    return np.array(out), tags


def first_rejected(problem: Problem, path: np.ndarray) -> int | None:
    """The first segment of path that the validator would reject for its motion (not
    certified collision-free, or breaking the heading rule between its poses), or
    None: the same certifier and the same density as validate_path. The heading rule
    is checked densely on the segments whose two poses lie at different local axes
    (or one in a junction): on the others the heading and the axis stay as they are
    at both ends, which the poses' own check covers."""
    space = problem.space
    cert = space.certify(path, tolerance=problem.validate_step)
    bad = None if cert.collision_free else int(cert.contact_segment)
    if len(path) > 1:
        frame = space.axis_frame(path[:, :2])
        wrong = np.flatnonzero(~space.heading_ok_in(frame, path[:, 2]))
        if len(wrong):
            k = max(int(wrong[0]) - 1, 0)
            bad = k if bad is None else min(bad, k)
        change = (np.diff(frame.heading) != 0) | (np.diff(frame.junction.astype(int)) != 0)
        segs = np.flatnonzero(change)
        if len(segs):
            poses, owner = densify_segments(
                path[segs], path[segs + 1] - path[segs], space.reach, problem.validate_step
            )
            wrong = np.flatnonzero(~space.heading_ok(poses))
            if len(wrong):
                k = int(segs[owner[wrong[0]]])
                bad = k if bad is None else min(bad, k)
    return bad


# ----- the planners ------------------------------------------------------------------------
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
        stats: dict[str, Any] = {"smoothing_fallbacks": 0, "corners": 0, "exact_fallback": False}
        space = problem.space
        check = self._check_step(problem)
        col, refused = open_plan(problem, p.collision, check, True, "the lattice turns", stats)
        if refused is not None:
            return refused
        step = step_length(problem, p.step_m, p.step_frac)
        heuristic = Heuristic(space, p.heuristic, p.heuristic_cell_frac * step)
        evaluation = self._settings(problem)
        rechecks = Rechecks(p, space, col)
        banned = rechecks.banned
        expansions = 0
        while True:
            search = _LatticeSearch(p, evaluation, problem, col, heuristic, banned)
            stats["step_m"] = search.step
            if not p.manoeuvres and search.direction < 0 and not problem.motion.reverse:
                stats["collision_checks"] = col.checks
                message = (
                    "no lattice path: the lattice keeps the machine's facing (manoeuvres = "
                    "false) and towards the goal it would drive backwards; the motion model "
                    "forbids reversing"
                )
                return PlanResult(Status.FAILED, None, stats, message)
            outcome = search.run(deadline)
            expansions += outcome.expansions
            stats["expansions"] = expansions
            stats["rechecks"] = len(banned)
            stats["search_time_s"] = time.perf_counter() - t0
            if outcome.nodes is None:
                stats["collision_checks"] = col.checks
                status, message = failure_message(
                    "lattice",
                    expansions,
                    outcome.timed_out,
                    outcome.budget_spent,
                    outcome.refusals,
                    p.collision,
                )
                if banned and status is Status.FAILED:
                    message += (
                        f"; {len(banned)} motions of earlier paths were blocked by the exact "
                        "re-check"
                    )
                return PlanResult(status, None, stats, message)
            path, refused = self._path(problem, col, outcome.nodes, stats)
            if refused is None:
                break
            message = rechecks.ban(refused, "lattice")
            col = rechecks.col
            stats["exact_fallback"] = col.model != p.collision
            if message:
                stats["collision_checks"] = col.checks
                return PlanResult(Status.FAILED, None, stats, message)
        stats["waypoints"] = sum(node.kind != "pivot" for node in outcome.nodes)
        stats["manoeuvre_pivots"] = sum(node.kind == "pivot" for node in outcome.nodes)
        stats["collision_checks"] = col.checks
        return PlanResult(Status.SOLVED, path, stats)

    def _path(
        self, problem: Problem, col: Collisions, nodes: list[_Node], stats: dict[str, Any]
    ) -> tuple[np.ndarray, tuple | None]:
        """The path along the nodes, smoothed (Sec. 3.4), and the lattice motion the exact
        re-check rejects (None when it passes, or without recheck). A kept curve that
        the re-check rejects falls back to its raw corner."""
        p = self.params
        check = self._check_step(problem)
        pieces = _pieces(nodes)
        runs = [piece for piece in pieces if isinstance(piece, _Run)]
        corners: list[list[Corner]] = [[] for _ in runs]
        fallbacks = 0
        t0 = time.perf_counter()
        if self._smooth():
            for r, run in enumerate(runs):
                corners[r], lost = self._smooth_corners(
                    problem, col, np.array(run.waypoints), run.sign
                )
                fallbacks += lost
            stats["smoothing_time_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        while True:
            path, tags = _assemble(pieces, corners, problem, check)
            path = continuous_headings(path)
            k = first_rejected(problem, path) if p.recheck else None
            tag = None if k is None else tags[k + 1]
            if tag is None or tag[0] != "corner":
                break
            _, r, first = tag
            corners[r] = [c for c in corners[r] if c.first != first]
            fallbacks += 1
        stats["recheck_time_s"] = stats.get("recheck_time_s", 0.0) + time.perf_counter() - t1
        stats["smoothing_fallbacks"] = fallbacks
        stats["corners"] = sum(len(c) for c in corners)
        return path, tag

    # ----- smoothing (Sec. 3.4) -------------------------------------------------
    def _smooth_corners(
        self,
        problem: Problem,
        col: Collisions,
        waypoints: np.ndarray,
        direction: float,
    ) -> tuple[list[Corner], int]:
        """Corners of one run that pass the collision model and the heading rule.

        Every candidate curve is checked in one batched call; a curve that
        collides, breaks the rule or slips falls back to the unsmoothed corner.
        """
        p = self.params
        corners = plan_corners(waypoints, p.min_turn_rad, p.corner_reach)
        if not corners:
            return [], 0
        space = problem.space
        spacing = self._check_step(problem)
        max_turn = _max_sample_turn(problem)
        poses, owner = [], []
        limit_ok = []
        for idx, c in enumerate(corners):
            pts, tan = sample_corner(c, spacing, max_turn)
            pose = np.column_stack([pts, _heading(tan, direction)])
            limit_ok.append(
                space.rule_ok(pose)
                and max_sample_turn(tan) <= max_turn
                and _drivable_curve(pose, problem)
            )
            poses.append(pose)
            owner.append(np.full(len(pose) - 1, idx))
        starts = np.vstack([q[:-1] for q in poses])
        stops = np.vstack([q[1:] for q in poses])
        free = col.motions_free(starts, stops, spacing)
        owner_a = np.concatenate(owner)
        blocked = np.bincount(owner_a, weights=~free, minlength=len(corners)) > 0
        kept = [c for c, b, ok in zip(corners, blocked, limit_ok, strict=True) if ok and not b]
        return kept, len(corners) - len(kept)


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
    heading_bin_deg: float = 45.0
    junction_bin_deg: float = 20.0
    heuristic: str = "drifts"
    heuristic_cell_frac: float = 1.0
    manoeuvres: bool = False
    pivot_step_deg: float = 45.0
    pivot_cost_m_per_rad: float = 0.5
    cusp_cost_m: float = 2.0
    max_expansions: int = 0
    recheck: bool = True
    recheck_rounds: int = 20
    recheck_exact_after: int = 3

    def check(self) -> str:
        bad = search_params_problem(self)
        if bad:
            return bad
        if self.subdivisions < 1:
            return f"subdivisions must be >= 1 (got {self.subdivisions})"
        if self.end_units <= 0:
            return f"end_units must be > 0 (got {self.end_units})"
        if not 0 < self.heading_bin_deg <= 180:
            return f"heading_bin_deg must be in (0, 180] (got {self.heading_bin_deg})"
        if not 0 <= self.junction_bin_deg <= 180:
            return f"junction_bin_deg must be in [0, 180] (got {self.junction_bin_deg})"
        if not 0 < self.pivot_step_deg < 180:
            return f"pivot_step_deg must be in (0, 180) (got {self.pivot_step_deg})"
        if self.recheck_rounds < 0 or self.recheck_exact_after < 0:
            return "recheck_rounds and recheck_exact_after must be >= 0"
        if self.pivot_cost_m_per_rad < 0 or self.cusp_cost_m < 0:
            return "pivot_cost_m_per_rad and cusp_cost_m must be >= 0"
        return ""


def search_params_problem(p: Any) -> str:
    """'' when the parameters that the lattice planners and astar-conventional share
    (collision, step_m, step_frac, check_step_m, check_frac, b, connect_steps,
    heuristic, heuristic_cell_frac, max_expansions) are fine, else the message for
    Params.check()."""
    bad = collision_model_problem(p.collision, LATTICE_COLLISION_MODELS)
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
    if p.heuristic not in HEURISTICS:
        return f"heuristic must be one of {', '.join(HEURISTICS)} (got {p.heuristic!r})"
    if p.heuristic_cell_frac <= 0:
        return f"heuristic_cell_frac must be > 0 (got {p.heuristic_cell_frac})"
    if p.max_expansions < 0:
        return f"max_expansions must be >= 0 (got {p.max_expansions})"
    return ""


class PFAStar(_LatticePlanner):
    """The paper's improved A*: heading-limited lattice, exp(P_U) heuristic, Bezier smoothing.

    Sec. 3.3-3.4, Eq. 13, Algorithm 2, in world coordinates through the query's
    planning space (the module docstring says how the lattice generalises the
    paper's corridor lattice to bends and junctions). One step of step_m along
    the local drift axis (in a junction: along the machine's heading), with
    the lateral offset split into `subdivisions` parts on each side, up to
    step_m tan(theta_max) (Fig. 8); the heading of a step is its direction of
    motion, reversed when driving backwards. A motion whose densified poses
    leave the planning region, break the heading rule about the local axis or
    are blocked under the collision model (the predictor at T) is rejected.
    f = g + b h + k |theta_c - theta_e| (theta_e: the goal's heading), with b
    exp(P_U) h instead of b h where P_U > P_T; g is the Euclidean length and h
    the distance to the goal (heuristic). Off-lattice goals are reached by a
    final connection within the heading rule. The corners are then smoothed
    with cubic, quartic or quintic Bezier curves, sampled so that the heading
    turns by at most 1.5 x max_slip between poses; each curve is re-checked
    and falls back to the raw corner when it collides, breaks the rule or
    slips. The lattice turns in place at its nodes: a motion model without
    pivots is refused.

    The ladder (bench/report_ladder.py) takes the paper's additions away one
    at a time: exp_risk = false and smooth = false is ladder-2-posture (L2),
    smooth = false alone is ladder-3-exp-risk (L3: pf-astar's raw lattice
    path), pf-astar itself is L4; with k = 0 as well it is weighted-astar
    (L1). All share b. manoeuvres = true is the bundled variant
    pf-astar-manoeuvres: not a rung, the paper's planner with the manoeuvres
    its machine has.

    Parameters (defaults): step_m (0: step_frac x the narrowest drift width
    on the shortest route), step_frac (1/6: 1 m in the 6 m tunnel, 0.1 m in
    the 0.6 m passage), subdivisions (5), b (2.0: the b sweep,
    docs/paper-readings.md section 6), k (0.1; 0 drops the posture term),
    exp_risk (true; false drops the exp(P_U) segment of Eq. 13), collision
    ("predictor"; or "exact": python-fcl poses, certified motions),
    check_step_m (0: check_frac x W_b; the most any outline point moves
    between two checked poses), check_frac (0.05: under the predictor's
    margin at T = 0.9 in both bundled scenarios, so the motions between
    checked poses are exactly free too), connect_steps (1.5: how far the
    final connection may reach), end_units (1.0: the first and the final
    step shift by at most this many lateral units, keeping the turns in
    place at the start and goal gentle), fit_rows (true: shorten the step so
    the goal lies on a row, where start and goal share a straight stretch of
    axis), heading_states (false: states are positions as in Algorithm 2;
    true: also the heading, in bins of heading_bin_deg), heading_bin_deg (45:
    the heading bins of the states when heading_states or manoeuvres are
    on), junction_bin_deg (20: in a junction, where the heading rule is
    lifted, states always carry the heading in bins this wide; 0: not),
    heuristic ("drifts": the larger of the Euclidean distance and the
    distance along the drifts, space.drift_distance_field, which in a
    straight corridor is the paper's Euclidean distance; or "euclidean"),
    heuristic_cell_frac (1.0: the distance field's cell as a share of the
    step), manoeuvres (false: the machine keeps its facing and its direction
    of travel; true: steps both ways along the axis and turns in place in
    junctions), pivot_step_deg (45: the turn of one manoeuvre pivot),
    pivot_cost_m_per_rad (0.5: what a manoeuvre pivot adds to g, per rad),
    cusp_cost_m (2.0: what a change between driving forwards and backwards
    adds to g; without it the manoeuvres drive past an off-lattice goal and
    back into it rather than reach it sideways),
    max_expansions (0: no limit; else the search stops with a timeout after
    this many expansions), recheck (true: the returned path is certified by
    the one certifier and its heading rule checked at the validator's
    density; a curve that fails falls back to its corner, a lattice motion
    that fails is banned and the search runs again), recheck_rounds (20: at
    most this many searches again), recheck_exact_after (3: after this many
    bans the search runs on under the exact model; 0: never), smooth (true),
    min_turn_rad (1e-6: smaller direction changes are not corners),
    corner_reach (0.5: a curve may use this fraction of each leg).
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

    Parameters (defaults): step_m (0), step_frac (1/6), subdivisions (5), b
    (2.0), collision ("predictor"; or "exact"), check_step_m (0: check_frac x
    W_b), check_frac (0.05), connect_steps (1.5), end_units (1.0), fit_rows
    (true), heading_states (false), heading_bin_deg (45), junction_bin_deg
    (20), heuristic ("drifts"), heuristic_cell_frac (1.0), manoeuvres
    (false), pivot_step_deg (45), pivot_cost_m_per_rad (0.5), cusp_cost_m
    (2.0), max_expansions
    (0), recheck (true), recheck_rounds (20), recheck_exact_after (3): the
    same meaning as for pf-astar.
    """

    Params = LatticeParams

    def _settings(self, problem: Problem) -> _Evaluation:
        return _Evaluation(b=self.params.b, k=0.0, risk_heuristic=False, P_T=math.inf)
