"""hybrid-astar: Hybrid A* for heading-limited tracked machines.

After Dolgov, Thrun, Montemerlo and Diebel, "Practical search techniques in
path planning for autonomous driving" (2008), adapted to a machine whose
heading must stay within +-theta_max of the local drift axis everywhere
outside junctions.

A* over world (x, y, theta) cells whose nodes keep continuous poses. Nodes
grow by forward and (where the motion model allows it) reverse arcs whose
heading never leaves the limit about the local axis; the heuristic is the larger of the
obstacle-free Reeds-Shepp length (OMPL; Dubins where reversing is not
allowed) and a grid lower bound on the holonomic distance around obstacles;
an "analytic shot" along that curve to the goal ends the search once it is
free. The turning radius is the motion model's min_turn_radius. Every
successor of one expansion is checked in one batched call.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import shapely

from tunnelbench.geometry import Scene, count_cusps, driving_directions, wrap
from tunnelbench.geometry.distance import DistanceField, inradius
from tunnelbench.geometry.motion import motion_problems
from tunnelbench.planners.base import (
    CollisionChecker,
    CollisionModel,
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

__all__ = ["DistanceField", "HybridAStar", "Primitives", "inradius"]


# ----- motion primitives ------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Primitives:
    """The steering set: one row per primitive, all of arc length `length`.

    direction is +1 (forward) or -1 (reverse); curvature is dtheta/ds of the
    forward motion in 1/m (positive turns counter-clockwise). `samples` is the
    number of poses each primitive yields after its start.
    """

    direction: np.ndarray
    curvature: np.ndarray
    length: float
    samples: int

    @classmethod
    def build(
        cls, radius: float, levels: int, length: float, spacing: float, reverse: bool = True
    ) -> Primitives:
        """Curvatures k / (levels radius), k = -levels .. levels, forward and, where
        reverse is allowed, reverse."""
        kappa = np.arange(-levels, levels + 1) / (levels * radius) if levels else np.zeros(1)
        ways = [1.0, -1.0] if reverse else [1.0]
        direction = np.repeat(ways, len(kappa))
        samples = max(1, math.ceil(length / spacing))
        return cls(direction, np.tile(kappa, len(ways)), length, samples)

    def expand(
        self, pose: np.ndarray, theta_max: float, axis: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Poses along every primitive from pose: (poses, arc_len, direction, curvature).

        poses is (P, samples, 3), the start excluded. An arc that would carry
        the heading past axis +- theta_max turns only up to the limit and goes
        straight for the rest of its length (saturation), so every pose keeps
        |theta - axis| <= theta_max (axis: the local drift axis's heading, the
        way the machine faces; theta_max = inf where the limit is lifted); a
        primitive that saturates at once would repeat the straight one and is
        dropped. Consecutive poses are close enough
        that linear interpolation between them is the arc up to its chord
        error. arc_len is the turning part of each kept primitive, direction
        and curvature its row of the steering set.
        """
        x0, y0, th0 = (float(v) for v in pose)
        d, kappa = self.direction, self.curvature
        rate = kappa * d  # dtheta per metre travelled along the primitive
        with np.errstate(divide="ignore", invalid="ignore"):
            sat = np.where(rate != 0, (axis + np.sign(rate) * theta_max - th0) / rate, np.inf)
        sat = np.maximum(sat, 0.0)
        keep = (rate == 0) | (sat > 1e-9 * self.length)
        d, kappa, sat = d[keep], kappa[keep], sat[keep]
        sig = np.linspace(0.0, self.length, self.samples + 1)[1:]
        sig_arc = np.minimum(sig[None, :], sat[:, None])
        sig_line = sig[None, :] - sig_arc
        s_arc = d[:, None] * sig_arc  # signed arc length
        dth = kappa[:, None] * s_arc
        half = dth / 2
        chord = s_arc * np.sinc(half / np.pi)  # chord of the arc, exact as kappa -> 0
        mid = th0 + half
        th1 = th0 + dth
        out = np.empty((len(d), self.samples, 3))
        out[..., 0] = x0 - chord * np.sin(mid) - d[:, None] * sig_line * np.sin(th1)
        out[..., 1] = y0 + chord * np.cos(mid) + d[:, None] * sig_line * np.cos(th1)
        out[..., 2] = np.clip(th1, axis - theta_max, axis + theta_max)
        arc_len = np.minimum(sat, self.length)
        return out, arc_len, d, kappa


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
        self._set(self._a, pose)
        out = np.empty((n + 1, 3))
        o = self._out
        for k in range(n + 1):
            self.space.interpolate(self._a, self._goal, k / n, o)
            out[k] = (-o.getY(), o.getX(), o.getYaw())
        out[0] = pose
        out[-1] = self.goal
        out[:, 2] = np.unwrap(out[:, 2])
        return out

    def pieces(self, pose: np.ndarray, n: int, size: int) -> Iterator[np.ndarray]:
        """The poses of curve(pose, n) in consecutive pieces of up to size + 1 poses,
        each beginning with the last pose of the one before: a caller that stops
        at the first blocked piece pays for the curve up to there only."""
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
            out[:, 2] = np.unwrap(out[:, 2])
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


# Samples per piece of an analytic shot's curve (90 m of coarse samples for the
# roadheader, 9 m of dense ones).
_SHOT_PIECE = 256


# ----- search bookkeeping -----------------------------------------------------
@dataclass
class _Node:
    pose: np.ndarray
    g: float
    parent: int
    direction: float  # +1 forward, -1 reverse, 0 for the start
    samples: np.ndarray  # poses from the parent's pose (excluded) to this pose
    rs: float = 0.0


@dataclass
class _Stats:
    expansions: int = 0
    nodes: int = 1
    analytic_shots: int = 0
    analytic_shots_checked: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


@register("hybrid-astar")
class HybridAStar(Planner):
    """Hybrid A* (Dolgov 2008): heading-limited arcs, Reeds-Shepp heuristic and shots.

    Search: A* over cells (x, y, heading bin, driving direction) that keep the
    continuous pose of their best node. R is the scene's motion model
    min_turn_radius (3.5 m for the roadheader, 0.2 m for the lab robot: W_b).
    Each expansion applies 2 * (2 * steer_levels + 1) arcs of length step
    (forward and reverse, curvatures k / (steer_levels * R) for k =
    -steer_levels .. steer_levels; forward only where the motion model
    forbids reversing) and checks
    all of them in one batched call under the chosen collision model, each
    as straight motions between poses path_spacing apart, densified to the
    problem's validate_step. An arc that would break the heading limit about
    the local drift axis (the nearest axis, the way the machine faces; the
    +y axis of a version-1 corridor) turns to the limit and goes straight;
    in a junction the limit is lifted and arcs turn freely, and a primitive
    any of whose poses breaks the limit (scene.heading_offset: the axis
    turns in a bend, a junction ends) is refused, so the limit holds at
    every pose of every primitive. Origins must stay in the planning area:
    in a version-1 corridor the planning range (cut to window_wb before and
    after the query, widened to include start and goal), elsewhere the
    corridor around the route from start to goal (TunnelMap.route,
    corridor_margin_wb beyond its drifts). The holonomic bound covers that
    area only (planners/holonomic.py), so nothing is sized by the network.

    Cost: length (times reverse_penalty when reversing) + steer_penalty x
    length of arc x |curvature| R + switch_penalty_wb x W_b per change of
    direction. Every motion has curvature <= 1 / R and costs at least the
    length driven, so the heuristic max(Reeds-Shepp length at radius R
    (OMPL), holonomic grid bound, both in metres) is admissible; without
    reversing every motion is forward, and the Dubins length at R replaces
    the Reeds-Shepp one;
    heuristic_weight > 1 inflates it (weighted A*: faster, bounded
    suboptimality instead of admissibility). Outside version-1 corridors it
    is inflated by route_heuristic_weight too (default 1.5): over a bend's
    diagonal runs the holonomic bound loses up to ~7% per metre (its chain
    edges lose a cell sideways per hop), and the admissible search floods the
    drift's lateral, heading and reverse cells on the way (mine-curve:
    10975 expansions and 117 s at 1.0; 125 expansions and 0.9 s at 1.5).

    Outcomes: invalid_query when start or goal breaks the heading limit or
    collides (exact check); failed at once when either is blocked only under
    the planner's model (the predictor's margin), when the goal lies behind
    the start and the motion model forbids reversing, or when the holonomic
    bound proves that no free corridor joins them; failed when the open list
    empties; timeout when the budget runs out. Stats
    add nodes, analytic_shots (tried), analytic_shots_checked (past the
    coarse screen), direction_switches (cusps of the returned path),
    path_cost and holonomic_free_cells.

    Analytic expansion: from every shot_every-th expanded node, and from
    every node whose Reeds-Shepp (or Dubins) distance is below shot_near_wb
    x W_b, the shortest such curve to the goal is sampled, rejected if a pose
    breaks the heading limit or leaves the range, screened on coarse samples,
    checked densely like a primitive, and dropped if its samples break the
    motion model (a cusp hidden between two samples turns faster than 1 / R,
    which counts where pivots are not allowed); the first free shot ends the
    search exactly at the goal. A node within goal_tol and goal_heading_tol
    also ends it. Hybrid A* is resolution-complete only up to its cells and
    not optimal (cells keep one pose; the first free shot wins).

    Deterministic: no randomness, the seed is unused.

    Parameters (lengths in units of the footprint width W_b, so the same
    defaults fit the 3.5 m roadheader and the 0.2 m lab robot):
        collision: "predictor" (default: the paper's risk > T, fast, and
            its margin to contact made every bundled query's path exactly
            valid), "exact" (python-fcl, about 20x slower per pose) or "grid"
            (occupancy grid, heading ignored: approximate).
        cell_size_wb: xy cell size (default 0.1: 35 cm / 2 cm), also the
            holonomic grid's cell.
        heading_bin_deg: heading bin width in degrees (default 2.5).
        step_wb: arc length of a primitive (default 0.2: 70 cm / 4 cm).
        steer_levels: curvature levels per side (default 2, i.e. curvatures
            0, +-1/(2R), +-1/R).
        reverse_penalty: factor on the length of reverse motion (default 1.5).
        switch_penalty_wb: cost of one change of direction (default 1.0).
        steer_penalty: extra cost per metre at full curvature (default 0.2).
        shot_every: analytic shot every this many expansions (default 5).
        shot_near_wb: shot at every expansion within this Reeds-Shepp
            distance of the goal (default 3.0).
        heuristic_weight: factor on the heuristic (default 1.0; 1.05 cuts
            the lab queries' expansions about fivefold for paths <= 1 %
            longer).
        route_heuristic_weight: a further factor outside version-1
            corridors (default 1.5; 1.0 keeps the search admissible there).
        holonomic: use the holonomic bound in the heuristic (default true).
        holonomic_hop: edge span in cells of the holonomic bound (default 6).
        path_spacing_wb: spacing of the returned poses along an arc (default
            0.01: a chord deviates from the arc by under 0.3 degrees of slip
            at radius R = W_b, the presets' min_turn_radius).
        grid_resolution_wb: cell of the "grid" model (default 0.05).
        shot_max_wb: no analytic shot from a node whose steering-curve
            distance exceeds this (default 0: no limit; shots are checked
            piece by piece and stop at the first blocked piece, so a long
            free shot costs its length and a blocked one what lies before
            the block).
        window_wb: in a version-1 corridor, the planning range is cut to
            this far before and after the query (default 10: 35 m for the
            roadheader, 2 m for the lab robot; the bundled ranges are
            shorter), so a long range costs nothing.
        corridor_margin_wb: outside a version-1 corridor, how far beyond
            the route's drifts origins may go (default 1.0).
    """

    default_budget_s = 10.0

    @dataclass(frozen=True)
    class Params:
        collision: str = "predictor"
        cell_size_wb: float = 0.1
        heading_bin_deg: float = 2.5
        step_wb: float = 0.2
        steer_levels: int = 2
        reverse_penalty: float = 1.5
        switch_penalty_wb: float = 1.0
        steer_penalty: float = 0.2
        shot_every: int = 5
        shot_near_wb: float = 3.0
        heuristic_weight: float = 1.0
        route_heuristic_weight: float = 1.5
        holonomic: bool = True
        holonomic_hop: int = 6
        path_spacing_wb: float = 0.01
        grid_resolution_wb: float = 0.05
        shot_max_wb: float = 0.0
        window_wb: float = 10.0
        corridor_margin_wb: float = 1.0

        def check(self) -> str:
            bad = collision_model_problem(self.collision)
            if bad:
                return bad
            positive = (
                "cell_size_wb",
                "heading_bin_deg",
                "step_wb",
                "path_spacing_wb",
                "grid_resolution_wb",
                "window_wb",
            )
            for name in positive:
                if not getattr(self, name) > 0:
                    return f"{name} must be > 0 (got {getattr(self, name)})"
            if self.steer_levels < 0:
                return f"steer_levels must be >= 0 (got {self.steer_levels})"
            if self.reverse_penalty < 1:
                return f"reverse_penalty must be >= 1 (got {self.reverse_penalty})"
            names = (
                "switch_penalty_wb",
                "steer_penalty",
                "shot_near_wb",
                "shot_max_wb",
                "corridor_margin_wb",
            )
            for name in names:
                if getattr(self, name) < 0:
                    return f"{name} must be >= 0 (got {getattr(self, name)})"
            if self.shot_every < 1:
                return f"shot_every must be >= 1 (got {self.shot_every})"
            for name in ("heuristic_weight", "route_heuristic_weight"):
                if getattr(self, name) < 1:
                    return f"{name} must be >= 1 (got {getattr(self, name)})"
            if self.holonomic_hop < 2:
                return f"holonomic_hop must be >= 2 (got {self.holonomic_hop})"
            if self.path_spacing_wb > self.step_wb:
                return "path_spacing_wb must not exceed step_wb"
            return ""

    # ----- plan ---------------------------------------------------------------
    def plan(self, problem: Problem) -> PlanResult:
        t0 = time.perf_counter()
        deadline = Deadline(problem.time_budget_s)
        p = self.params
        scene = problem.scene
        wb = scene.footprint.W_b
        model = cast(CollisionModel, p.collision)
        checker = CollisionChecker(scene, model, p.grid_resolution_wb * wb)
        st = _Stats()

        def done(status: Status, path: np.ndarray | None, message: str) -> PlanResult:
            return _result(t0, checker, st, status, path, message, scene.footprint.length)

        refused = check_start_goal(problem, checker) or reverse_refusal(problem)
        if refused:
            return done(refused.status, None, refused.message)
        try:
            area = _planning_area(problem, p)
        except ValueError as exc:
            return done(Status.FAILED, None, str(exc))
        start, goal = problem.start_pose, problem.goal_pose
        holo = None
        if p.holonomic:
            holo = area.holonomic(scene, goal, p.cell_size_wb * wb, p.holonomic_hop)
            st.extra["holonomic_free_cells"] = holo.free_cells
            st.extra["holonomic_cells"] = holo.cells
            if not math.isfinite(holo(*start[:2])):
                return done(
                    Status.FAILED,
                    None,
                    "no free corridor joins start and goal (the holonomic bound is infinite)",
                )
        search = _HybridSearch(p, problem, checker, st, holo, area)
        return done(*search.run(deadline))


# ----- where origins may go ----------------------------------------------------
class _CorridorArea:
    """A version-1 corridor: origins within the rows y_lo..y_hi, |theta| <= theta_max
    (the corridor's axis is +y). Cells are counted from (-width / 2, y_lo)."""

    def __init__(self, scene: Scene, y_lo: float, y_hi: float, theta_max: float) -> None:
        self.y_lo, self.y_hi, self.theta_max = y_lo, y_hi, theta_max
        self.x0, self.y0 = -scene.tunnel.width / 2, y_lo
        self.extent = 2 * max(abs(y_lo), abs(y_hi), scene.tunnel.width) + 1.0

    def holonomic(self, scene: Scene, goal: np.ndarray, cell: float, hop: int) -> DistanceField:
        half = scene.tunnel.width / 2
        area = shapely.box(-half, self.y_lo, half, self.y_hi)
        return DistanceField.build(scene, area, goal, cell, hop)

    def axis(self, pose: np.ndarray) -> tuple[float, float]:
        """(axis heading, limit) that the primitives from pose saturate against."""
        return 0.0, self.theta_max

    def primitives_ok(self, poses: np.ndarray) -> np.ndarray:
        """Which primitives (P, S, 3) keep their origins in the rows (their headings
        saturate within the limit)."""
        return (poses[..., 1] >= self.y_lo).all(axis=1) & (poses[..., 1] <= self.y_hi).all(axis=1)

    def curve_ok(self, poses: np.ndarray) -> bool:
        """Every pose keeps the heading limit and the rows."""
        return bool(
            (np.abs(poses[:, 2]) <= self.theta_max + 1e-9).all()
            and (poses[:, 1] >= self.y_lo).all()
            and (poses[:, 1] <= self.y_hi).all()
        )


class _RouteArea:
    """Any other tunnel: origins inside the corridor around the route from start to
    goal (route.corridor), headings within the limit about the local drift axis
    (scene.heading_offset; lifted in junctions). Cells are counted from the
    corridor's lower-left corner, rounded down to a whole cell."""

    def __init__(self, problem: Problem, params: HybridAStar.Params) -> None:
        scene = problem.scene
        self.scene, self.theta_max = scene, problem.theta_max
        self.route = scene.map.route(problem.start_pose[:2], problem.goal_pose[:2])
        margin = params.corridor_margin_wb * scene.footprint.W_b
        self.reach = max(scene.map.axes[a].width for a in self.route.axes) / 2 + margin
        self.polygon = self.route.corridor(margin)
        shapely.prepare(self.polygon)
        cell = params.cell_size_wb * scene.footprint.W_b
        x0, y0, x1, y1 = self.polygon.bounds
        self.x0, self.y0 = math.floor(x0 / cell) * cell, math.floor(y0 / cell) * cell
        self.extent = 2 * max(abs(x0), abs(y0), abs(x1), abs(y1)) + 1.0

    def holonomic(self, scene: Scene, goal: np.ndarray, cell: float, hop: int) -> DistanceField:
        return DistanceField.build(scene, self.polygon, goal, cell, hop)

    def axis(self, pose: np.ndarray) -> tuple[float, float]:
        xy = pose[None, :2]
        if self.scene.map.in_junction(xy)[0]:
            return 0.0, math.inf
        heading, _, two_way = self.scene.map.axis_at(xy)
        rel = float(wrap(pose[2] - heading[0]))
        if two_way[0] and abs(rel) > math.pi / 2:
            rel = float(wrap(rel - math.pi))
        return float(pose[2]) - rel, self.theta_max

    def _keeps(self, poses: np.ndarray) -> np.ndarray:
        """Per pose (N, 3): origin inside the corridor and heading within the limit."""
        inside = shapely.contains_xy(self.polygon, poses[:, 0], poses[:, 1])
        return inside & (self.scene.heading_offset(poses) <= self.theta_max + 1e-9)

    def primitives_ok(self, poses: np.ndarray) -> np.ndarray:
        return self._keeps(poses.reshape(-1, 3)).reshape(poses.shape[:2]).all(axis=1)

    def curve_ok(self, poses: np.ndarray) -> bool:
        return bool(self._keeps(poses).all())


def _planning_area(problem: Problem, params: HybridAStar.Params) -> _CorridorArea | _RouteArea:
    """Where the search may go. In a version-1 corridor: the planning range, cut to
    window_wb body widths before and after the query (and widened to hold start
    and goal); elsewhere the route's corridor. Raises ValueError without a route."""
    scene = problem.scene
    if scene.map.kind != "corridor":
        return _RouteArea(problem, params)
    lo, hi = scene.tunnel.y_range
    sy, gy = problem.start[1], problem.goal[1]
    window = params.window_wb * scene.footprint.W_b
    y_lo = min(max(lo, min(sy, gy) - window), sy, gy)
    y_hi = max(min(hi, max(sy, gy) + window), sy, gy)
    return _CorridorArea(scene, y_lo, y_hi, problem.theta_max)


def _result(
    t0: float,
    checker: CollisionChecker,
    st: _Stats,
    status: Status,
    path: np.ndarray | None,
    message: str,
    machine_length: float,
) -> PlanResult:
    stats = {
        "expansions": st.expansions,
        "collision_checks": checker.checks,
        "search_time_s": time.perf_counter() - t0,
        "smoothing_time_s": 0.0,
        "nodes": st.nodes,
        "analytic_shots": st.analytic_shots,
        "analytic_shots_checked": st.analytic_shots_checked,
        "direction_switches": 0 if path is None else count_cusps(path, machine_length),
        **st.extra,
    }
    return PlanResult(status, path, stats, message)


_Outcome = tuple[Status, np.ndarray | None, str]


class _HybridSearch:
    """One Hybrid A* search for one plan(): its nodes, open list and steering set.

    The motion model decides the steering: its min_turn_radius is R for the
    primitives and for the Reeds-Shepp heuristic and shots alike; where it
    forbids reversing there are no reverse primitives, and the heuristic and
    the shots use forward-only Dubins curves at the same radius.
    """

    def __init__(
        self,
        params: HybridAStar.Params,
        problem: Problem,
        checker: CollisionChecker,
        st: _Stats,
        holo: DistanceField | None,
        area: _CorridorArea | _RouteArea,
    ) -> None:
        p = self.p = params
        self.problem, self.checker, self.st, self.holo = problem, checker, st, holo
        scene = problem.scene
        motion = problem.motion
        wb = scene.footprint.W_b
        self.wb = wb
        self.start, self.goal = problem.start_pose, problem.goal_pose
        self.theta_max = problem.theta_max
        self.area = area
        self.cell = p.cell_size_wb * wb
        self.radius = motion.min_turn_radius
        self.spacing = p.path_spacing_wb * wb
        self.step = p.step_wb * wb
        self.bin_rad = math.radians(p.heading_bin_deg)
        self.vstep = problem.validate_step
        self.machine_length = scene.footprint.length
        self.switch_cost = p.switch_penalty_wb * wb
        self.shot_max = p.shot_max_wb * wb if p.shot_max_wb > 0 else math.inf
        self.weight = p.heuristic_weight * (
            1.0 if isinstance(area, _CorridorArea) else p.route_heuristic_weight
        )
        self.rs = steering_curves(self.radius, self.goal, area.extent, motion.reverse)
        self.prims = Primitives.build(
            self.radius, p.steer_levels, self.step, self.spacing, reverse=motion.reverse
        )
        self.nodes: list[_Node] = []
        self.best_g: dict[tuple[int, int, int, int], float] = {}
        self.closed: set[tuple[int, int, int, int]] = set()
        self.heap: list[tuple[float, float, int, int]] = []
        self.seq = 1

    # ----- cells, heuristic, goal ------------------------------------------------
    def heuristic(self, pose: np.ndarray) -> tuple[float, float]:
        """(steering-curve length, heuristic) from pose to the goal."""
        d_rs = self.rs.distance(pose)
        h = d_rs if self.holo is None else max(d_rs, self.holo(pose[0], pose[1]))
        return d_rs, h

    def key(self, pose: np.ndarray, direction: float) -> tuple[int, int, int, int]:
        return (
            int((pose[0] - self.area.x0) // self.cell),
            int((pose[1] - self.area.y0) // self.cell),
            round(pose[2] / self.bin_rad),
            int(direction),
        )

    def at_goal(self, poses: np.ndarray) -> np.ndarray:
        """Which poses (N, 3) lie within goal_tol and goal_heading_tol of the goal."""
        goal, problem = self.goal, self.problem
        dxy = np.hypot(poses[:, 0] - goal[0], poses[:, 1] - goal[1])
        dth = np.abs(wrap(poses[:, 2] - goal[2]))
        return (dxy <= problem.goal_tol) & (dth <= problem.goal_heading_tol)

    def path_to(self, index: int) -> np.ndarray:
        chunks = []
        while index > 0:
            chunks.append(self.nodes[index].samples)
            index = self.nodes[index].parent
        chunks.append(self.start[None, :])
        return np.concatenate(chunks[::-1])

    def cost_of(self, poses: np.ndarray, direction: float) -> float:
        """The cost of driving along poses after arriving in direction."""
        p = self.p
        d = np.diff(poses, axis=0)
        length = np.hypot(d[:, 0], d[:, 1])
        sign = driving_directions(poses, self.machine_length)
        moving = sign[sign != 0]
        switches = count_cusps(poses, self.machine_length)
        if direction and len(moving) and moving[0] != direction:
            switches += 1
        return float(
            (length * np.where(sign < 0, p.reverse_penalty, 1.0)).sum()
            + p.steer_penalty * self.radius * np.abs(d[:, 2]).sum()
            + self.switch_cost * switches
        )

    def shot(self, node: _Node) -> np.ndarray | None:
        """Poses of a free steering curve from node to the goal, or None.

        The curve is screened on coarse samples, then checked densely, both
        piece by piece from the node, stopping at the first piece that leaves
        the planning area, breaks the heading limit or is blocked.
        """
        st, rs = self.st, self.rs
        st.analytic_shots += 1
        if node.rs <= 1e-12:
            return np.zeros((0, 3))
        n = max(2, math.ceil(node.rs / (self.step / 2)))
        for k, piece in enumerate(rs.pieces(node.pose, n, _SHOT_PIECE)):
            if not self.area.curve_ok(piece):
                return None
            # The node's pose and the goal themselves are not screened.
            inner = piece[1:-1] if (k + 1) * _SHOT_PIECE >= n else piece[1:]
            if self.checker.blocked(inner).any():
                return None
        st.analytic_shots_checked += 1
        dense = [node.pose[None, :]]
        n = max(1, math.ceil(node.rs / self.spacing))
        for piece in rs.pieces(node.pose, n, _SHOT_PIECE):
            if not self.area.curve_ok(piece):
                return None
            if not self.checker.motions_free(piece[:-1], piece[1:], self.vstep).all():
                return None
            dense.append(piece[1:])
        dense = np.concatenate(dense)
        # The samples are chords of the curve: a cusp between two of them
        # hides a short reverse stretch, and its chord turns faster than 1 / R.
        # Keep only shots that the motion model accepts as sampled.
        offset = self.problem.scene.heading_offset(dense)
        if motion_problems(dense, self.problem.motion, offset, self.theta_max, self.machine_length):
            return None
        return dense[1:]

    # ----- the search --------------------------------------------------------------
    def run(self, deadline: Deadline) -> _Outcome:
        """(status, path, message) of the search from the start."""
        p, st = self.p, self.st
        d_rs, h0 = self.heuristic(self.start)
        self.nodes = [_Node(self.start, 0.0, -1, 0.0, np.zeros((0, 3)), d_rs)]
        self.best_g = {self.key(self.start, 0.0): 0.0}
        self.heap = [(self.weight * h0, h0, 0, 0)]
        while self.heap:
            if deadline.expired():
                return Status.TIMEOUT, None, f"time budget spent after {st.expansions} expansions"
            _, _, _, index = heapq.heappop(self.heap)
            node = self.nodes[index]
            k = self.key(node.pose, node.direction)
            if k in self.closed or node.g > self.best_g.get(k, math.inf):
                continue
            self.closed.add(k)
            near = node.rs <= p.shot_near_wb * self.wb
            if (st.expansions % p.shot_every == 0 or near) and node.rs <= self.shot_max:
                tail = self.shot(node)
                if tail is not None:
                    path = np.concatenate([self.path_to(index), tail])
                    ends = np.concatenate([node.pose[None, :], tail])
                    st.extra["path_cost"] = node.g + self.cost_of(ends, node.direction)
                    return Status.SOLVED, path, "analytic shot reached the goal"
            st.expansions += 1
            reached = self.expand(index)
            if reached is not None:
                return Status.SOLVED, self.path_to(reached), "reached the goal region"
        return Status.FAILED, None, f"open list empty after {st.expansions} expansions"

    def expand(self, index: int) -> int | None:
        """Queue the free successors of node index; the index of one in the goal
        region ends the search."""
        p, node = self.p, self.nodes[index]
        axis, limit = self.area.axis(node.pose)
        poses, arc_len, direction, kappa = self.prims.expand(node.pose, limit, axis)
        ok = self.area.primitives_ok(poses)
        starts = np.concatenate([np.broadcast_to(node.pose, (len(poses), 1, 3)), poses], 1)
        free = ok & self.checker.polylines_free(starts, self.vstep)
        length = self.prims.length
        for i in np.flatnonzero(free):
            end = poses[i, -1]
            d = float(direction[i])
            g = node.g + length * (p.reverse_penalty if d < 0 else 1.0)
            g += p.steer_penalty * arc_len[i] * abs(kappa[i]) * self.radius
            if node.direction and node.direction != d:
                g += self.switch_cost
            kk = self.key(end, d)
            if kk in self.closed or g >= self.best_g.get(kk, math.inf):
                continue
            d_rs, h = self.heuristic(end)
            if not math.isfinite(h):
                continue
            self.best_g[kk] = g
            self.nodes.append(_Node(end.copy(), g, index, d, poses[i], d_rs))
            self.st.nodes += 1
            if self.at_goal(end[None, :])[0]:
                self.st.extra["path_cost"] = g
                return len(self.nodes) - 1
            heapq.heappush(self.heap, (g + self.weight * h, h, self.seq, len(self.nodes) - 1))
            self.seq += 1
        return None
