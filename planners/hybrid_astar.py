"""hybrid-astar: Hybrid A* for heading-limited tracked machines, in the planning space.

After Dolgov, Thrun, Montemerlo and Diebel, "Practical search techniques in
path planning for autonomous driving" (2008), adapted to a tracked machine
that may turn in place and whose heading must stay within +-theta_max of the
local drift axis everywhere outside junctions.

The search works in world coordinates through the query's planning space
(problem.space, geometry.space.PlanningSpace) and nothing else: its region
bounds where origins may go, its heading rule where headings may point, its
collision queries and its certifier what is free. It never reads the
tunnel's width or a corridor's range, and a straight corridor is one case
of the mine.

A* over world (x, y, heading, driving direction) cells whose nodes keep
continuous poses. Nodes grow by the motion model's primitives (straights and
arcs of radius >= min_turn_radius, forwards and, where allowed, backwards;
pivots in place where allowed), built once per plan from the space's own
motions and placed at each node by a rigid transform. The heuristic is the
larger of the obstacle-free Reeds-Shepp length (OMPL; Dubins where the
machine neither reverses nor pivots) and the 2-D Dijkstra lower bound of the
space (space.distance_field); analytic shots (a Reeds-Shepp or Dubins curve,
and a turn-drive-turn where pivots are allowed) end the search at the goal
once they are free.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tunnelbench.geometry import count_cusps, densify, wrap
from tunnelbench.geometry.distance import DistanceField, inradius
from tunnelbench.geometry.motion import motion_problems, segments
from tunnelbench.planners.base import (
    CollisionChecker,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Status,
    check_start_goal,
    collision_model_problem,
    reverse_refusal,
)

if TYPE_CHECKING:
    from tunnelbench.geometry.motion import MotionModel
    from tunnelbench.geometry.space import PlanningSpace, SpaceChecker

__all__ = ["DistanceField", "Dubins", "HybridAStar", "Primitives", "ReedsShepp", "inradius"]

COLLISION_MODELS = ("predictor", "exact")
STRAIGHT, ARC, PIVOT = "straight", "arc", "pivot"


# ----- poses placed at a node -------------------------------------------------
def place(pose: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """Poses rel (N, 3), given relative to the pose (0, 0, 0), moved rigidly so that
    (0, 0, 0) lands on pose: the same motion started from pose."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = np.empty_like(rel)
    out[:, 0] = pose[0] + c * rel[:, 0] - s * rel[:, 1]
    out[:, 1] = pose[1] + s * rel[:, 0] + c * rel[:, 1]
    out[:, 2] = wrap(pose[2] + rel[:, 2])
    return out


@dataclass(frozen=True, eq=False)
class _Flat:
    """Poses of many primitives in one array (relative to (0, 0, 0)) and the
    primitive each belongs to."""

    poses: np.ndarray
    owner: np.ndarray

    @classmethod
    def join(cls, parts: list[np.ndarray]) -> _Flat:
        owner = np.repeat(np.arange(len(parts)), [len(p) for p in parts])
        poses = np.concatenate(parts) if parts else np.zeros((0, 3))
        return cls(poses, owner)


# ----- motion primitives ------------------------------------------------------
def heading_slack(poses: np.ndarray) -> np.ndarray:
    """Per pose of a motion's coarse samples (N, 3): how far below the heading limit
    its offset must stay for the rule to hold up to its neighbours (rad).

    Where the local axis is constant the offset between two samples exceeds the
    larger of theirs by at most the heading change between them, and it jumps
    only where the axis does (a junction's edge, the switch from one drift's axis
    to the next), where the sample beyond the jump reads the new axis. A pivot
    keeps its origin, and with it the axis, so its samples need no slack; a
    drive's get the turn to each neighbour plus _AXIS_SLACK for the axis's own
    turn along a bend.
    """
    d = np.diff(poses, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 0
    turn = np.where(moving, np.abs(wrap(d[:, 2])) + _AXIS_SLACK, 0.0)
    return np.maximum(np.append(turn, 0.0), np.append(0.0, turn))


def rule_reach(step: float) -> float:
    """The reach that densifies a motion for the region and heading-rule checks: the
    origin moves at most step between two poses, the heading at most 10 degrees (a
    pivot cannot pass from one way of an axis to the other unseen)."""
    return step / math.radians(10.0)


@dataclass(frozen=True, eq=False)
class Primitives:
    """The steering set of one motion model, in data, relative to the pose (0, 0, 0).

    One row per primitive: kind (straight, arc or pivot), direction (+1
    forwards, -1 backwards, 0 for a pivot), length driven (m), turn (rad,
    counter-clockwise positive) and cost without the cusp penalty. poses[i]
    are its poses from (0, 0, 0) (included) to its end, as the returned path
    will hold them (the space's straight, arc and pivot motions): arcs are
    chords that slip by at most _CHORD_SLIP_SHARE of max_slip_deg. rule holds
    the poses at which the region and the heading rule are checked (the
    origin moves at most rule_step, the heading at most 10 degrees between
    two of them), rule_slack how far below the limit each must stay
    (heading_slack); screen the poses at which the collision screen is read
    (no outline point moves more than screen_step between two of them). The
    first pose, the node's own, is in neither.
    """

    kinds: tuple[str, ...]
    direction: np.ndarray
    length: np.ndarray
    turn: np.ndarray
    cost: np.ndarray
    poses: tuple[np.ndarray, ...]
    rule: _Flat
    rule_slack: np.ndarray
    screen: _Flat

    @classmethod
    def build(
        cls,
        space: PlanningSpace,
        motion: MotionModel,
        step: float,
        levels: int = 1,
        pivot_step: float = 0.0,
        costs: _Costs | None = None,
        rule_step: float = 0.1,
        screen_step: float = 0.1,
        long_step: float = 0.0,
    ) -> Primitives:
        """Straights of length step (and long_step, where longer) and arcs of length
        step at radii levels R / k (k = 1 .. levels), forwards and (where allowed)
        backwards, and pivots of +-pivot_step (rad; where allowed and pivot_step >
        0). costs: the cost of each (default: metres driven, R per radian pivoted)."""
        origin = np.zeros(3)
        radius = motion.min_turn_radius
        costs = costs or _Costs(radius, 1.0, 0.0, radius, 0.0)
        # A chord of an arc turning by t slips by t / 2: chords turn by at most
        # _CHORD_SLIP_SHARE x 2 x max_slip_deg.
        max_turn = 2 * _CHORD_SLIP_SHARE * math.radians(motion.max_slip_deg)
        rows: list[tuple[str, int, float, float, np.ndarray]] = []
        for d in (1, -1) if motion.reverse else (1,):
            rows.append((STRAIGHT, d, step, 0.0, space.straight(origin, d * step)))
            if long_step > step:
                rows.append((STRAIGHT, d, long_step, 0.0, space.straight(origin, d * long_step)))
            if max_turn > 0:  # without slip tolerance no chord follows an arc
                for k in range(1, levels + 1):
                    r = radius * levels / k
                    for side in (1, -1):
                        turn = side * step / r
                        rows.append((ARC, d, step, turn, space.arc(origin, r, turn, d, max_turn)))
        if motion.pivot and pivot_step > 0:
            for side in (1, -1):
                rows.append(
                    (PIVOT, 0, 0.0, side * pivot_step, space.pivot(origin, side * pivot_step))
                )
        kinds = tuple(r[0] for r in rows)
        direction = np.array([r[1] for r in rows], dtype=float)
        length = np.array([r[2] for r in rows])
        turn = np.array([r[3] for r in rows])
        poses = tuple(r[4] for r in rows)
        cost = np.array([costs.drive(k, d, s, t) for k, d, s, t, _ in rows])
        rule = [densify(p, rule_reach(rule_step), rule_step) for p in poses]
        slack = np.concatenate([heading_slack(r)[1:] for r in rule]) if rule else np.zeros(0)
        screen = [densify(p, space.reach, screen_step)[1:] for p in poses]
        return cls(
            kinds,
            direction,
            length,
            turn,
            cost,
            poses,
            _Flat.join([r[1:] for r in rule]),
            slack,
            _Flat.join(screen),
        )

    def __len__(self) -> int:
        return len(self.kinds)

    @property
    def turns(self) -> np.ndarray:
        """Which primitives turn the heading (arcs and pivots)."""
        return self.turn != 0


@dataclass(frozen=True)
class _Costs:
    """The cost of motions: metres driven (times reverse_penalty backwards), plus
    steer_penalty x R per radian turned on an arc, pivot_cost per radian turned in
    place, and cusp per change of driving direction (all in metres)."""

    radius: float
    reverse_penalty: float
    steer_penalty: float
    pivot_cost: float
    cusp: float

    def drive(self, kind: str, direction: int, length: float, turn: float) -> float:
        if kind == PIVOT:
            return self.pivot_cost * abs(turn)
        factor = self.reverse_penalty if direction < 0 else 1.0
        steer = self.steer_penalty * self.radius * abs(turn) if kind == ARC else 0.0
        return length * factor + steer

    def of_path(self, poses: np.ndarray, machine_length: float, direction: float) -> float:
        """The cost of driving along poses (linear interpolation) after arriving in
        direction (0: none yet)."""
        seg = segments(poses, machine_length)
        factor = np.where(seg.reverse, self.reverse_penalty, 1.0)
        moving = ~seg.still
        steer = np.where(moving, self.steer_penalty * self.radius, self.pivot_cost)
        sign = np.where(seg.still, 0, np.where(seg.reverse, -1, 1))
        ways = sign[sign != 0]
        cusps = int(np.count_nonzero(ways[1:] != ways[:-1]))
        if direction and len(ways) and ways[0] != direction:
            cusps += 1
        return float(
            (seg.translation * factor).sum()
            + (steer * np.abs(seg.dtheta)).sum()
            + self.cusp * cusps
        )


# ----- Reeds-Shepp through OMPL ----------------------------------------------
class ReedsShepp:
    """OMPL's Reeds-Shepp space in our frame: distance and curve to one goal.

    Our pose (x, y, theta) maps to OMPL's (X, Y, yaw) = (y, -x, theta), a
    rotation that takes our forward vector (-sin theta, cos theta) to OMPL's
    (cos yaw, sin yaw). Build it inside plan(): OMPL objects must not outlive
    the call (nanobind reports leaked instances otherwise), and nothing here
    touches OMPL's random generator.
    """

    def __init__(self, radius: float, goal: np.ndarray, extent: float) -> None:
        from ompl import base as ob

        self.radius = radius
        self.space = self._space(ob, radius)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(-extent)
        bounds.setHigh(extent)
        self.space.setBounds(bounds)
        self._si = ob.SpaceInformation(self.space)
        self._a = self._si.allocState()
        self._out = self._si.allocState()
        self._goal = self._si.allocState()
        self._set(self._goal, goal)
        self.goal = np.array(goal, dtype=float)

    @staticmethod
    def _space(ob: Any, radius: float) -> Any:
        return ob.ReedsSheppStateSpace(radius)

    @staticmethod
    def _set(state: Any, pose: np.ndarray) -> None:
        state.setX(float(pose[1]))
        state.setY(-float(pose[0]))
        state.setYaw(float(pose[2]))

    def distance(self, pose: np.ndarray) -> float:
        """Length in metres of the shortest Reeds-Shepp path from pose to the goal."""
        self._set(self._a, pose)
        return float(self.space.distance(self._a, self._goal))

    def curve(self, pose: np.ndarray, n: int) -> np.ndarray:
        """n + 1 poses equally spaced in arc length from pose to the goal (exact ends)."""
        return np.concatenate(
            [p if k == 0 else p[1:] for k, p in enumerate(self.pieces(pose, n, n))]
        )

    def pieces(self, pose: np.ndarray, n: int, size: int) -> Iterator[np.ndarray]:
        """The poses of curve(pose, n) in consecutive pieces of up to size + 1 poses,
        each beginning with the last pose of the one before: a caller that stops
        at the first blocked piece pays for the curve up to there only. Headings
        are wrapped to [-pi, pi)."""
        self._set(self._a, pose)
        o = self._out
        last = None
        for k0 in range(0, n, size):
            k1 = min(n, k0 + size)
            out = np.empty((k1 - k0 + 1, 3))
            for m, k in enumerate(range(k0, k1 + 1)):
                self.space.interpolate(self._a, self._goal, k / n, o)
                out[m] = (-o.getY(), o.getX(), o.getYaw())
            out[0] = pose if last is None else last
            if k1 == n:
                out[-1] = self.goal
            out[:, 2] = wrap(out[:, 2])
            last = out[-1].copy()
            yield out


class Dubins(ReedsShepp):
    """The forward-only counterpart (OMPL's Dubins space), where reversing is not
    allowed: distance is the length of the shortest forward curve from pose to
    the goal (not symmetric), curve samples it."""

    @staticmethod
    def _space(ob: Any, radius: float) -> Any:
        return ob.DubinsStateSpace(radius)


def steering_curves(radius: float, goal: np.ndarray, extent: float, reverse: bool) -> ReedsShepp:
    """Reeds-Shepp curves at radius, or Dubins curves where reverse is not allowed."""
    return (ReedsShepp if reverse else Dubins)(radius, goal, extent)


# Samples per piece of an analytic shot's curve: a blocked shot costs what lies
# before its first blocked piece.
_SHOT_PIECE = 128


# ----- search bookkeeping -----------------------------------------------------
@dataclass
class _Node:
    pose: np.ndarray
    g: float
    parent: int
    direction: float  # the last driving direction: +1 forwards, -1 backwards, 0 none yet
    edge: np.ndarray  # poses from the parent's pose (included) to this pose
    level: int  # 0: coarse cells and primitives; 1: fine (a tight place)
    rs: float  # Reeds-Shepp length to the goal
    certified: bool = False  # its edge is certified (and its heading checked finely)
    near_limit: bool = False  # its edge comes near the heading limit: check it finely


@dataclass
class _Stats:
    expansions: int = 0
    nodes: int = 1
    fine_expansions: int = 0
    rejected: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(("region", "heading", "screen", "certify"), 0)
    )
    shots: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("tried", "drivable", "region", "heading", "screen", "certify"), 0
        )
    )
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"nodes": self.nodes, "fine_expansions": self.fine_expansions}
        out |= {f"rejected_{k}": v for k, v in self.rejected.items()}
        out["analytic_shots"] = self.shots["tried"]
        out |= {f"shots_failed_{k}": v for k, v in self.shots.items() if k != "tried"}
        return out | self.extra


class HybridAStar(Planner):
    """Hybrid A* (Dolgov 2008) in the planning space: arcs, straights and pivots.

    Search: A* over world cells (x, y, heading bin, last driving direction)
    that keep the continuous pose of their best node; x and y are counted
    from the planning region's corner, headings in bins round the circle (a
    heading either side of +-180 degrees falls in one bin). R is the motion
    model's min_turn_radius (3.5 m for the roadheader, 0.2 m for the lab
    robot). Each expansion places a steering set at the node: straights
    (step_wb, and long_step_wb in open places) and arcs of length step_wb at
    radii steer_levels R / k (k = 1 .. steer_levels), forwards and, where
    the motion model allows it, backwards; pivots of +-pivot_step_deg where
    it allows pivots. Arcs are chords that slip by at most 0.9 max_slip_deg.
    Where the screen blocks every coarse primitive that turns (the arcs and
    the pivots), the fine set is placed as well (fine_step_wb,
    fine_pivot_step_deg, no long straights), and a node reached by a fine
    primitive, or by a motion that reads a risk above tight_risk (0.8 reads
    about 0.2 m from a wall), keys a cell half as wide in x, y and heading:
    the search can thread a junction's corner where the coarse cells would
    merge the few poses that fit, and floods no drift at the fine scale.

    Checks, all through the space: the primitives of one expansion are
    checked together, the region and the heading rule at their densified
    poses (space.inside, space.heading_offset), then the collision screen
    (space.risk) in one call. Where a coarse sample comes within its
    neighbours' turn of the heading limit, the rule is read again at the very
    poses at which the validator reads it. A node's own motion is certified
    exactly by the space's certifier (space.certify, keeping
    clearance_margin_wb) when it is taken from the open list, before it is
    expanded: only the motions the search builds on pay for the certificate,
    and the returned path consists of certified motions only.

    Collision models: "exact" (the default) screens with risk > screen_risk
    only (P_U = 1 lies about 4 cm from a wall of a 6 m drift: a cheap test
    that drops nearly every colliding pose), so that exact clearance
    decides; "predictor" screens with the paper's test, risk > the field's
    T (a margin of about 0.11 m to the walls), and certifies the same way.

    Cost: metres driven (times reverse_penalty backwards) + steer_penalty x
    R per radian turned on an arc + pivot_weight x R per radian turned in
    place + cusp_penalty_wb x W_b per change of driving direction (a pivot
    between two drives of opposite directions does not hide a cusp). The
    heuristic is max(2-D bound, s x Reeds-Shepp length at R): the 2-D bound
    (space.distance_field over the region eroded by the footprint's
    inradius) is at most the metres the origin still has to drive; a
    Reeds-Shepp curve turns in place by phi in R phi metres, so any drive
    with pivots is matched by a Reeds-Shepp curve no longer than its metres
    plus R per radian pivoted, and s = min(1, pivot_weight) keeps the term
    below the cost (where the machine neither reverses nor pivots, the
    Dubins length replaces it). The heuristic is admissible;
    heuristic_weight inflates it (weighted A*: the path found costs at most
    that factor more than the best over the cells, and the search floods far
    fewer lateral and heading cells along a drift).

    Analytic expansion: from every shot_every-th expanded node, and from
    every node whose Reeds-Shepp distance is below shot_near_wb x W_b, a
    turn-drive-turn to the goal (pivot, straight, pivot; where pivots are
    allowed) and the Reeds-Shepp (or, without reversing, Dubins) curve to
    the goal are tried. A shot is checked piece by piece through the space
    like a primitive (region, heading rule, screen), must be drivable under
    the motion model as sampled, and is certified before it ends the search
    exactly at the goal. A node within goal_tol and goal_heading_tol ends it
    too. Hybrid A* is resolution-complete only up to its cells and not
    optimal (cells keep one pose; the first free shot wins).

    Outcomes: invalid_query when start or goal breaks the heading limit or
    collides (exact check); failed at once when either is blocked under the
    predictor model, when the goal lies behind the start and the motion
    model forbids reversing, or when the 2-D bound proves that no free way
    joins them in the planning region; failed when the search is exhausted
    or max_expansions is spent; timeout when the time budget runs out. The
    messages say after how many expansions, and how many primitives the
    region, the heading rule, the screen and the certificate rejected.
    Stats add nodes, fine_expansions (those that placed the fine set too),
    rejected_* (primitives by reason), analytic_shots, shots_failed_* (by
    reason), direction_switches (cusps of the returned path), path_cost and
    holonomic_free_cells.

    Deterministic: no randomness, the seed is unused. Tests stop it on
    max_expansions, never on the clock.

    Parameters (lengths in units of the footprint width W_b, so the same
    defaults fit the 3.5 m roadheader and the 0.2 m lab robot):
        collision: "exact" (default: exact certificates decide; see
            screen_risk) or "predictor" (the paper's risk > T screens).
        cell_size_wb: xy cell size (default 0.1: 35 cm / 2 cm), also the
            2-D bound's cell; tight cells are half as wide.
        heading_bin_deg: heading bin width in degrees (default 5; rounded
            so that whole bins fill the circle); tight bins are half as wide.
        step_wb: length of a straight or an arc (default 0.2: 70 cm / 4 cm).
        long_step_wb: length of the long straights, in open places only
            (default 0.8: 2.8 m / 16 cm; 0: none).
        steer_levels: arc radii per side (default 1: R only; 2 adds 2 R).
        pivot_step_deg: the turn of one pivot in place (default 15; 0: no
            pivots).
        fine_step_wb: step_wb of the fine set (default 0.1).
        fine_pivot_step_deg: pivot_step_deg of the fine set (default 5).
        tight_risk: a node reached by a motion that reads a risk above
            this keys a fine cell (default 0.8; above 1 none does).
        pivot_weight: cost per radian pivoted, in units of R metres
            (default 1.0: what a Reeds-Shepp curve pays for the same turn).
        reverse_penalty: factor on the metres driven backwards (default
            1.0; the heuristic cannot tell which way the rest will be
            driven, so a factor above 1 floods a reversing manoeuvre).
        cusp_penalty_wb: cost of one change of driving direction (default
            1.0).
        steer_penalty: extra cost per radian turned on an arc, in R metres
            (default 0.2).
        shot_every: analytic shots every this many expansions (default 5).
        shot_near_wb: shots at every expansion within this Reeds-Shepp
            distance of the goal (default 3.0).
        shot_max_wb: no analytic shot from a node whose Reeds-Shepp
            distance exceeds this (default 0: no limit; a shot is checked
            piece by piece and stops at its first blocked piece).
        heuristic_weight: factor on the heuristic (default 2.0; 1.0 keeps
            the search admissible).
        holonomic: use the 2-D bound in the heuristic (default true).
        holonomic_hop: edge span in cells of the 2-D bound (default 4).
        check_step_wb: the most an outline point moves between two poses
            at which the screen is read, and the origin between two poses at
            which the region and the heading rule are checked (default 0.03:
            10.5 cm / 6 mm).
        screen_risk: under "exact", poses whose risk exceeds this are
            dropped before the certificate (default 1.0; 0 screens nothing).
        clearance_margin_wb: the clearance every certified motion keeps
            (default 0.005: 1.75 cm / 1 mm).
        max_expansions: stop after this many expansions (default 0: no
            limit); deterministic where the clock is not.
    """

    default_budget_s = 10.0

    @dataclass(frozen=True)
    class Params:
        collision: str = "exact"
        cell_size_wb: float = 0.1
        heading_bin_deg: float = 5.0
        step_wb: float = 0.2
        long_step_wb: float = 0.8
        steer_levels: int = 1
        pivot_step_deg: float = 15.0
        fine_step_wb: float = 0.1
        fine_pivot_step_deg: float = 5.0
        tight_risk: float = 0.8
        pivot_weight: float = 1.0
        reverse_penalty: float = 1.0
        cusp_penalty_wb: float = 1.0
        steer_penalty: float = 0.2
        shot_every: int = 5
        shot_near_wb: float = 3.0
        shot_max_wb: float = 0.0
        heuristic_weight: float = 2.0
        holonomic: bool = True
        holonomic_hop: int = 4
        check_step_wb: float = 0.03
        screen_risk: float = 1.0
        clearance_margin_wb: float = 0.005
        max_expansions: int = 0

        def check(self) -> str:
            bad = collision_model_problem(self.collision, COLLISION_MODELS)
            if bad:
                return bad
            for name in (
                "cell_size_wb",
                "heading_bin_deg",
                "step_wb",
                "fine_step_wb",
                "check_step_wb",
            ):
                if not getattr(self, name) > 0:
                    return f"{name} must be > 0 (got {getattr(self, name)})"
            if self.heading_bin_deg > 90:
                return f"heading_bin_deg must be <= 90 (got {self.heading_bin_deg})"
            for name in ("pivot_step_deg", "fine_pivot_step_deg"):
                if not 0 <= getattr(self, name) <= 90:
                    return f"{name} must be in [0, 90] (got {getattr(self, name)})"
            if self.steer_levels < 0:
                return f"steer_levels must be >= 0 (got {self.steer_levels})"
            if self.reverse_penalty < 1:
                return f"reverse_penalty must be >= 1 (got {self.reverse_penalty})"
            names = (
                "pivot_weight",
                "cusp_penalty_wb",
                "steer_penalty",
                "shot_near_wb",
                "shot_max_wb",
                "screen_risk",
                "clearance_margin_wb",
                "tight_risk",
                "long_step_wb",
            )
            for name in names:
                if getattr(self, name) < 0:
                    return f"{name} must be >= 0 (got {getattr(self, name)})"
            if self.shot_every < 1:
                return f"shot_every must be >= 1 (got {self.shot_every})"
            if self.heuristic_weight < 1:
                return f"heuristic_weight must be >= 1 (got {self.heuristic_weight})"
            if self.holonomic_hop < 2:
                return f"holonomic_hop must be >= 2 (got {self.holonomic_hop})"
            if self.max_expansions < 0:
                return f"max_expansions must be >= 0 (got {self.max_expansions})"
            return ""

    # ----- plan ---------------------------------------------------------------
    def plan(self, problem: Problem) -> PlanResult:
        t0 = time.perf_counter()
        deadline = Deadline(problem.time_budget_s)
        p = self.params
        scene = problem.scene
        # The base's refusal test reads the start and goal under the planner's model.
        refusal_checker = CollisionChecker(scene, p.collision)  # type: ignore[arg-type]
        st = _Stats()
        space = problem.space
        checker = space.checker(p.collision)

        def done(status: Status, path: np.ndarray | None, message: str) -> PlanResult:
            stats = {
                "expansions": st.expansions,
                "collision_checks": checker.checks + refusal_checker.checks,
                "search_time_s": time.perf_counter() - t0,
                "smoothing_time_s": 0.0,
                "direction_switches": 0
                if path is None
                else count_cusps(path, scene.footprint.length),
                **st.as_dict(),
            }
            return PlanResult(status, path, stats, message)

        refused = check_start_goal(problem, refusal_checker) or reverse_refusal(problem)
        if refused:
            return done(refused.status, None, refused.message)
        search = _HybridSearch(p, problem, space, checker, st)
        if search.bound is not None and not math.isfinite(search.bound(*problem.start[:2])):
            return done(
                Status.FAILED,
                None,
                "no free way joins start and goal in the planning region "
                "(the 2-D bound from the goal does not reach the start)",
            )
        return done(*search.run(deadline))


_Outcome = tuple[Status, np.ndarray | None, str]


class _HybridSearch:
    """One Hybrid A* search for one plan(): its space, nodes, open list and steering sets.

    The motion model decides the steering: its min_turn_radius is R for the
    arcs and for the Reeds-Shepp heuristic and shots alike; where it forbids
    reversing there are no backward primitives and the shots use
    forward-only Dubins curves; where it forbids pivots there are no pivots
    and no turn-drive-turn shots.
    """

    def __init__(
        self,
        params: HybridAStar.Params,
        problem: Problem,
        space: PlanningSpace,
        checker: SpaceChecker,
        st: _Stats,
    ) -> None:
        p = self.p = params
        self.problem, self.space, self.checker, self.st = problem, space, checker, st
        scene = problem.scene
        motion = self.motion = problem.motion
        wb = scene.footprint.W_b
        self.wb = wb
        self.machine_length = scene.footprint.length
        self.start, self.goal = problem.start_pose, problem.goal_pose
        self.theta_max = problem.theta_max
        self.cell = p.cell_size_wb * wb
        x0, y0, x1, y1 = space.bounds
        self.x0 = math.floor(x0 / self.cell) * self.cell
        self.y0 = math.floor(y0 / self.cell) * self.cell
        self.n_bins = max(4, round(360.0 / p.heading_bin_deg))
        self.radius = motion.min_turn_radius
        self.check_step = p.check_step_wb * wb
        self.margin = p.clearance_margin_wb * wb
        self.threshold = scene.field.T if p.collision == "predictor" else p.screen_risk
        self.tight_risk = p.tight_risk
        self.pivots = motion.pivot and p.pivot_step_deg > 0
        self.costs = _Costs(
            radius=self.radius,
            reverse_penalty=p.reverse_penalty,
            steer_penalty=p.steer_penalty,
            pivot_cost=p.pivot_weight * self.radius,
            cusp=p.cusp_penalty_wb * wb,
        )
        sets = [
            (p.step_wb, p.pivot_step_deg, p.long_step_wb),
            (p.fine_step_wb, p.fine_pivot_step_deg, 0.0),
        ]
        self.prims = [
            Primitives.build(
                space,
                motion,
                step_wb * wb,
                p.steer_levels,
                math.radians(pivot_deg) if self.pivots else 0.0,
                self.costs,
                rule_step=self.check_step,
                screen_step=self.check_step,
                long_step=long_wb * wb,
            )
            for step_wb, pivot_deg, long_wb in sets
        ]
        extent = 2 * max(abs(x0), abs(y0), abs(x1), abs(y1)) + 1.0
        # The heuristic's curves: Reeds-Shepp bounds any drive that reverses or
        # pivots (a pivot of phi is matched by R phi metres of curve); Dubins only
        # where the machine does neither. The shots must be drivable: Dubins
        # whenever reversing is not allowed.
        self.h_curves = steering_curves(
            self.radius, self.goal, extent, motion.reverse or self.pivots
        )
        self.shot_curves = (
            self.h_curves
            if motion.reverse or not self.pivots
            else steering_curves(self.radius, self.goal, extent, False)
        )
        self.rs_scale = min(1.0, p.pivot_weight) if self.pivots else 1.0
        self.weight = p.heuristic_weight
        self.shot_max = p.shot_max_wb * wb if p.shot_max_wb > 0 else math.inf
        # Arc-length spacing of shot samples: chords that turn by at most max_slip
        # (half of it is the slip), and no longer than a fine step.
        slip = math.radians(motion.max_slip_deg)
        self.shot_spacing = (
            min(p.fine_step_wb * wb, 2 * _CHORD_SLIP_SHARE * self.radius * slip)
            if slip
            else math.inf
        )
        self.bound: DistanceField | None = None
        if p.holonomic:
            self.bound = space.distance_field(self.cell, p.holonomic_hop)
            st.extra["holonomic_free_cells"] = self.bound.free_cells
            st.extra["holonomic_cells"] = self.bound.cells
        self.nodes: list[_Node] = []
        self.best_g: dict[tuple[int, ...], float] = {}
        self.closed: set[tuple[int, ...]] = set()
        self.heap: list[tuple[float, float, int, int]] = []
        self.seq = 1

    # ----- cells, heuristic, goal ------------------------------------------------
    def key(self, pose: np.ndarray, direction: float, level: int) -> tuple[int, ...]:
        """The node's cell: level 1 (reached by a fine motion, or tight) halves the cell
        and the bin."""
        split = 1 + level
        cell = self.cell / split
        n_bins = self.n_bins * split
        return (
            level,
            int((pose[0] - self.x0) // cell),
            int((pose[1] - self.y0) // cell),
            round(pose[2] * n_bins / (2 * math.pi)) % n_bins,
            int(direction),
        )

    def heuristics(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Reeds-Shepp length, heuristic) of each pose (N, 3)."""
        rs = np.array([self.h_curves.distance(q) for q in poses])
        h = self.rs_scale * rs
        if self.bound is not None:
            h = np.maximum(h, self.bound.at(poses[:, :2]))
        return rs, h

    def at_goal(self, pose: np.ndarray) -> bool:
        """Whether a pose lies within goal_tol and goal_heading_tol of the goal."""
        dxy = math.hypot(pose[0] - self.goal[0], pose[1] - self.goal[1])
        dth = abs(float(wrap(pose[2] - self.goal[2])))
        return dxy <= self.problem.goal_tol and dth <= self.problem.goal_heading_tol

    def path_to(self, index: int) -> np.ndarray:
        chunks = []
        while index > 0:
            chunks.append(self.nodes[index].edge[1:])
            index = self.nodes[index].parent
        chunks.append(self.start[None, :])
        return np.concatenate(chunks[::-1])

    # ----- checks through the space -------------------------------------------------
    def _offsets(
        self, poses: np.ndarray, all_or_none: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per pose: inside the region, and the heading's offset off the local axis
        (inf where outside; everywhere, when all_or_none and some pose is outside)."""
        inside = self.space.inside(poses)
        offset = np.full(len(poses), np.inf)
        if inside.all() or (inside.any() and not all_or_none):
            offset[inside] = self.space.heading_offset(poses[inside])
        return inside, offset

    def _risk(self, poses: np.ndarray) -> np.ndarray:
        self.checker.checks += len(poses)
        return self.space.risk(poses)

    def _blocked(self, risk: np.ndarray) -> np.ndarray:
        """Per pose: fails the collision screen (risk above the threshold)."""
        if self.threshold <= 0 and self.p.collision == "exact":
            return np.zeros(len(risk), dtype=bool)
        return risk > self.threshold

    def _certified(self, poses: np.ndarray) -> bool:
        """Whether the one certifier proves the motion along poses free (margin kept)."""
        cert = self.space.certify(poses, margin=self.margin, tolerance=math.inf)
        self.checker.checks += cert.samples
        return cert.collision_free

    def _heading_exact(self, poses: np.ndarray) -> bool:
        """The heading rule at the very poses at which the validator reads it: the
        motion densified to validate_step of outline travel."""
        dense = densify(poses, self.space.reach, self.problem.validate_step)
        return bool((self.space.heading_offset(dense) <= self.theta_max + _HEADING_EPS).all())

    def _near_limit(self, poses: np.ndarray, offset: np.ndarray) -> bool:
        """Whether the heading rule, read at poses (a motion's coarse samples, its
        first pose included) with offsets offset, might break between two of them
        (heading_slack)."""
        return bool((offset > self.theta_max - heading_slack(poses)).any())

    def motion_free(self, poses: np.ndarray, reasons: dict[str, int]) -> bool:
        """A motion (poses from its first, which is known to be valid) checked in full:
        region, heading rule, screen, certificate; counts the first failing reason."""
        if len(poses) < 2:
            return True
        rule = densify(poses, rule_reach(self.check_step), self.check_step)
        inside, offset = self._offsets(rule, all_or_none=True)
        if not inside.all():
            reasons["region"] += 1
            return False
        if (offset > self.theta_max + _HEADING_EPS).any() or (
            self._near_limit(rule, offset) and not self._heading_exact(poses)
        ):
            reasons["heading"] += 1
            return False
        if self._blocked(self._risk(densify(poses, self.space.reach, self.check_step))).any():
            reasons["screen"] += 1
            return False
        if not self._certified(poses):
            reasons["certify"] += 1
            return False
        return True

    # ----- analytic shots ------------------------------------------------------------
    def shots(self, node: _Node) -> np.ndarray | None:
        """Poses of a free motion from node to the goal (node's pose excluded), or None."""
        if self.pivots:
            tdt = self.space.turn_drive_turn(node.pose, self.goal)
            if tdt is not None:
                self.st.shots["tried"] += 1
                if self.motion_free(tdt, self.st.shots):
                    return tdt[1:]
        if math.isfinite(self.shot_spacing):
            return self.curve_shot(node)
        return None

    def curve_shot(self, node: _Node) -> np.ndarray | None:
        """The steering curve from node to the goal, checked piece by piece (region,
        heading rule, screen) up to its first failure, then as a whole (drivable as
        sampled, heading rule, certified)."""
        shots = self.st.shots
        length = self.shot_curves.distance(node.pose)
        if length <= 1e-12:
            return np.zeros((0, 3))
        shots["tried"] += 1
        n = max(2, math.ceil(length / self.shot_spacing))
        parts = [node.pose[None, :]]
        near = False
        for piece in self.shot_curves.pieces(node.pose, n, _SHOT_PIECE):
            rule = densify(piece, rule_reach(self.check_step), self.check_step)
            inside, offset = self._offsets(rule, all_or_none=True)
            if not inside.all():
                shots["region"] += 1
                return None
            if (offset > self.theta_max + _HEADING_EPS).any():
                shots["heading"] += 1
                return None
            near = near or self._near_limit(rule, offset)
            if self._blocked(self._risk(densify(piece, self.space.reach, self.check_step))).any():
                shots["screen"] += 1
                return None
            parts.append(piece[1:])
        dense = np.concatenate(parts)
        # The samples are chords of the curve: a cusp between two of them hides a
        # short stretch of the other direction, whose chord slips. Keep only shots
        # that the motion model accepts as sampled.
        offset = self.space.heading_offset(dense)
        if motion_problems(dense, self.motion, offset, self.theta_max, self.machine_length):
            shots["drivable"] += 1
            return None
        if near and not self._heading_exact(dense):
            shots["heading"] += 1
            return None
        if not self._certified(dense):
            shots["certify"] += 1
            return None
        return dense[1:]

    # ----- the search --------------------------------------------------------------
    def run(self, deadline: Deadline) -> _Outcome:
        """(status, path, message) of the search from the start."""
        p, st = self.p, self.st
        rs0, h0 = self.heuristics(self.start[None, :])
        level = int(self._risk(self.start[None, :])[0] > self.tight_risk)
        root = _Node(self.start, 0.0, -1, 0.0, self.start[None, :], level, float(rs0[0]), True)
        self.nodes = [root]
        self.best_g = {self.key(self.start, 0.0, level): 0.0}
        self.heap = [(self.weight * float(h0[0]), float(h0[0]), 0, 0)]
        while self.heap:
            if deadline.expired():
                return Status.TIMEOUT, None, f"time budget spent after {self._summary()}"
            if p.max_expansions and st.expansions >= p.max_expansions:
                return Status.FAILED, None, f"expansion budget spent after {self._summary()}"
            _, _, _, index = heapq.heappop(self.heap)
            node = self.nodes[index]
            k = self.key(node.pose, node.direction, node.level)
            if k in self.closed or node.g > self.best_g.get(k, math.inf):
                continue
            if not node.certified:
                if node.near_limit and not self._heading_exact(node.edge):
                    st.rejected["heading"] += 1
                    self._reopen(k, node)
                    continue
                if not self._certified(node.edge):
                    st.rejected["certify"] += 1
                    self._reopen(k, node)
                    continue
                node.certified = True
            self.closed.add(k)
            if self.at_goal(node.pose):
                st.extra["path_cost"] = node.g
                return Status.SOLVED, self.path_to(index), "reached the goal region"
            near = node.rs <= p.shot_near_wb * self.wb
            if (st.expansions % p.shot_every == 0 or near) and node.rs <= self.shot_max:
                tail = self.shots(node)
                if tail is not None:
                    path = np.concatenate([self.path_to(index), tail])
                    ends = np.concatenate([node.pose[None, :], tail])
                    cost = self.costs.of_path(ends, self.machine_length, node.direction)
                    st.extra["path_cost"] = node.g + cost
                    return Status.SOLVED, path, "analytic shot reached the goal"
            st.expansions += 1
            self.expand(index)
        return Status.FAILED, None, f"search exhausted after {self._summary()}"

    def _reopen(self, k: tuple[int, ...], node: _Node) -> None:
        """A node's motion failed its late check: its cell is open to another node."""
        if self.best_g.get(k) == node.g:
            del self.best_g[k]

    def _summary(self) -> str:
        r = self.st.rejected
        return (
            f"{self.st.expansions} expansions (primitives rejected: region {r['region']}, "
            f"heading rule {r['heading']}, screen {r['screen']}, certificate {r['certify']})"
        )

    def expand(self, index: int) -> None:
        """Queue the successors of node index that keep the region, the heading rule
        and the screen (their certificates wait until they are taken): the coarse
        set, and where the screen leaves none of its primitives that turn (an arc
        or a pivot), the fine set as well."""
        if self._expand_with(index, 0):
            self.st.fine_expansions += 1
            self._expand_with(index, 1)

    def _expand_with(self, index: int, level: int) -> bool:
        """Queue the successors of node index under the steering set of level;
        whether the screen blocked every primitive of it that turns and keeps the
        region and the heading rule (and at least one)."""
        node, st = self.nodes[index], self.st
        prims = self.prims[level]
        n = len(prims)
        rule = place(node.pose, prims.rule.poses)
        inside, offset = self._offsets(rule)
        owner = prims.rule.owner
        out = np.zeros(n, dtype=bool)
        np.logical_or.at(out, owner, ~inside)
        off = np.zeros(n, dtype=bool)
        np.logical_or.at(off, owner, inside & (offset > self.theta_max + _HEADING_EPS))
        near = np.zeros(n, dtype=bool)
        np.logical_or.at(near, owner, offset > self.theta_max - prims.rule_slack[owner])
        st.rejected["region"] += int(out.sum())
        st.rejected["heading"] += int((off & ~out).sum())
        ok = ~out & ~off
        if not ok.any():
            return False
        take = ok[prims.screen.owner]
        risk = self._risk(place(node.pose, prims.screen.poses[take]))
        worst = np.zeros(n)
        np.maximum.at(worst, prims.screen.owner[take], risk)
        blocked = ok & self._blocked(worst)
        st.rejected["screen"] += int(blocked.sum())
        idx = np.flatnonzero(ok & ~blocked)
        if len(idx):
            self._push(index, prims, idx, worst, near, fine=level == 1)
        turning = ok & prims.turns
        return bool(turning.any() and blocked[turning].all())

    def _push(
        self,
        index: int,
        prims: Primitives,
        idx: np.ndarray,
        worst: np.ndarray,
        near: np.ndarray,
        fine: bool,
    ) -> None:
        """Queue the successors of node index along primitives idx (worst: the
        largest risk each read; near: whether each comes near the heading limit).
        A successor is tight (fine cells, fine set) when it was reached by the fine
        set or read a risk above tight_risk."""
        node, st = self.nodes[index], self.st
        edges = [place(node.pose, prims.poses[i]) for i in idx]
        ends = np.array([e[-1] for e in edges])
        rs, h = self.heuristics(ends)
        cusp = self.costs.cusp
        for j, i in enumerate(idx):
            if not math.isfinite(h[j]):
                continue
            way = prims.direction[i]
            d = float(way) or node.direction
            g = node.g + float(prims.cost[i])
            if node.direction and way and way != node.direction:
                g += cusp
            end = ends[j]
            level = int(fine or worst[i] > self.tight_risk)
            kk = self.key(end, d, level)
            if kk in self.closed or g >= self.best_g.get(kk, math.inf):
                continue
            self.best_g[kk] = g
            edge = edges[j]
            edge[0] = node.pose
            child = _Node(end, g, index, d, edge, level, float(rs[j]), near_limit=bool(near[i]))
            self.nodes.append(child)
            st.nodes += 1
            heapq.heappush(self.heap, (g + self.weight * h[j], h[j], self.seq, len(self.nodes) - 1))
            self.seq += 1


# Arcs are drawn as chords that slip by at most this share of max_slip_deg.
_CHORD_SLIP_SHARE = 0.9
# Slack (rad) on the heading limit at coarse samples for the axis's own turn between two
# of them (a bend of 30 m radius turns 0.2 degrees over 10 cm).
_AXIS_SLACK = math.radians(0.5)
_HEADING_EPS = 1e-9  # rad of slack on the heading limit, as the validator's
