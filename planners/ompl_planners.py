"""Six OMPL planners behind the tunnelbench planner contract.

ompl-rrtstar, ompl-rrtconnect, ompl-bitstar, ompl-prmstar,
ompl-informedrrtstar and ompl-aorrtc share one implementation
(OmplPlanner); each subclass only names its OMPL class and its defaults.
The run frame (seeding, start and goal checks, collision checks, stats) is
shared with the kinodynamic planner of planners/ompl_control.py.

The configuration space, parameter `space`:

* "tracked" (the default): the machine's own motion. A motion a -> b is
  turn-drive-turn: pivot at a to the heading of travel, drive straight
  (forwards when the direction of travel lies within +-theta_max; backwards,
  facing against the motion, when the motion model allows reversing and the
  opposite direction lies within the limit), pivot to b's heading. A Python
  MotionValidator accepts a motion only in that form, and the solution path
  is returned as exactly those poses. The space is a RealVectorStateSpace(3)
  over (x, y, yaw_scale_m * theta), not SE2: OMPL's SE2 samples headings
  over the whole circle (nine in ten samples would break the heading limit),
  a Python StateSpace's distance and interpolation are ignored by OMPL, and
  with theta scaled by a length (by default the footprint's reach) the
  Euclidean distance measures how far the outline moves. x is scaled too
  (lateral_scale, see OmplParams), so that lateral steps, which the machine
  can only make slowly, count as long. That distance is what the
  path-length objective minimizes; it counts a pivot only through the
  heading difference of the two states, not the pivots' full sweep.
* "reeds-shepp": ReedsSheppStateSpace with the motion model's
  min_turn_radius, the heading limit enforced by the validity checks. Needs
  reversing (OMPL's Dubins space cannot reverse and breaks RRT-Connect).
* "se2": the same RealVectorStateSpace(3) with linear motions in x, y and
  theta: holonomic, the machine would slide. A reference only; its
  motion_class() is HOLONOMIC.

Where states live. In a version-1 corridor the space's bounds are the
corridor's: x where the footprint fits between the walls (x_bounds), y the
scenario's planning range, theta within +-theta_max. In a drift network or
an outline nothing is sized by the network: the space is a chart along the
route from start to goal (TunnelMap.route; RouteChart, route_chart), with
coordinates (u, s, v): s the arc length along the route's centre-line
(planners/frames.py, corners rounded by arcs of 0.6 x the widest drift's
width), from a machine length before the start to a machine length past the
goal; u the offset to the right of the machine's facing, bounded as x in a
corridor of the widest drift's width; v the heading off the route's tangent,
within +-theta_max. Over a junction (where the centre-line lies in the zone
where the heading limit is lifted) u widens to the whole half-width and v to
theta_max plus the route's turn there, so that the machine can turn into a
cross-cut. Uniform sampling covers the route's drifts only; every state maps
to a world pose (the start and goal states to the query's poses exactly), and
everything that is checked is checked in world coordinates: collisions, the
heading limit about the local axis (scene.heading_offset, lifted in
junctions) and the motions between the two states' world poses. In the
tracked space a motion is turn-drive-turn between the world poses, driving
forwards or backwards whichever needs the smaller pivots, and the heading
limit is checked at every pose of the returned path (the motion densified to
interpolate_step, as the path is). The chart's own distance (the space's)
is what the planners minimize: it measures lateral steps and heading
changes against the route as the corridor's space does against +y. The
se2 reference moves linearly between the world poses; reeds-shepp is
refused in real tunnels (its curves and heading limit are world SE2's). A
query whose route has no chart (no chain of drifts, a corner too tight to
round, a start or goal facing the other way along the route) fails with
the reason. AORRTC's in-solve simplifier can leave waypoints on chart
segments whose world motions fail; when dropping waypoints does not mend
the path, the shortest chain of the motions the strict check accepted
during the search (its trees) is returned instead (tree_path).

Collision checking. States are tested by CollisionChecker(scene, collision)
one at a time (a Python callback per state). Motions go through a Python
MotionValidator that checks a whole edge in one go:

* "certified" (the default with collision = "exact"): exact clearances
  (python-fcl) at poses along the edge, in batched queries. A pose with
  clearance c frees every pose whose outline moves less than c from it (a
  point at distance r <= reach from the origin moves at most
  |dp| + r |dtheta|), so the motion is accepted once the samples' clearance
  bubbles cover it, with a margin m (the problem's validate_step / 2, smaller
  if the start or goal is closer): every pose of an accepted motion keeps a
  clearance above m, which is what makes the validation of the returned
  path pass wherever its poses are placed.
* "sampled": the edge's poses spaced so that no outline point moves more than
  problem.validate_step, checked in one batched call. The default with
  collision = "predictor", whose batched risk is cheap.

Every motion of the returned path is checked again after the search. OMPL's
path simplifier takes the parts of an accepted motion as valid (it inserts
states on a path's straight segments without asking), which turn-drive-turn
motions do not satisfy (the machine would pivot at the inserted state), and
its checkAndRepair() can leave unchecked states behind. The simplified path
is therefore returned only if every motion passes the validator, else the
raw one; AORRTC, which simplifies inside solve(), runs with a lenient
validator there (EdgeChecks.sub_motion) and its path is repaired by dropping
waypoints if needed (_repair).

Randomness. OMPL has one random generator per process that accepts its seed
only before the first planner or sampler exists. The first plan() in a
process seeds it with the problem's seed; later plans continue that stream
and report stats["seeded"] = False (run seeded OMPL plans in fresh
processes). OMPL's console output is switched off for every plan.

Importing this module does not import OMPL: every OMPL object (the
MotionValidator subclass included) is made inside a function, so that
listing the planners stays cheap and no OMPL object outlives a plan (nanobind
reports such objects as leaked at exit).
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np

from tunnelbench.geometry import Scene, Tunnel, densify, motion_heading, wrap
from tunnelbench.planners.base import (
    COLLISION_MODELS,
    HOLONOMIC,
    MACHINE,
    CollisionChecker,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Refusal,
    Status,
    check_start_goal,
    collision_model_problem,
    register,
)
from tunnelbench.planners.frames import FrameError, RouteFrame

SPACES = ("tracked", "reeds-shepp", "se2")
# The grid model has no clearances for the certified walk and ignores headings.
OMPL_COLLISION_MODELS = tuple(m for m in COLLISION_MODELS if m != "grid")
MOTION_CHECKS = ("auto", "certified", "sampled")

_QUARTER = math.pi / 2
_BUBBLE = 0.95  # share of two clearance bubbles that may be needed to cover their gap
_MAX_ROUNDS = 40  # halvings of an uncovered stretch before a motion counts as blocked
_RS_HEADING_STEP = math.radians(0.5)  # heading change between heading samples on an RS curve
_POST_FRACTION = 0.05  # share of the budget kept for re-checks and interpolation at the end
_POST_S = 0.02  # and a fixed part of that
_SIMPLIFY_ROUNDS = 3  # rounds of shortcut / smooth / reduce in _simplify
_MAX_CACHE = 200_000  # motion results remembered per plan
_MAX_STRICT = 50_000  # strictly accepted motions remembered for tree_path (AORRTC)
_SPACING = 0.25  # first clearance samples along a motion, as a share of the body width
# A motion whose translation is below this share of the machine length is a
# pivot only; it is 10x below geometry.motion's "still" tolerance, so that
# what is a pivot here is a turn in place for the validator too.
_STILL_FRACTION = 1e-7
_SAME_HEADING = 1e-12  # rad: a smaller heading change needs no pivot
_RAY_TOL = 1e-9  # relative tolerance of "on a shortest start-goal path" (AORRTC)
_LATERAL = 10.0  # default lateral_scale x tan(theta_max)
_MAX_REPEATS = 1000  # the same motion asked this often in a row is refused (AORRTC's loop)
_ON_SEGMENT = 1e-9  # relative tolerance of "lies on an accepted motion's segment"
_FIRST_CHUNK = 64  # first clearance samples of a long motion measured this many at a time
_COARSE_LIMIT_M = 1.0  # spacing (outline motion, m) of the heading limit's first test


# ----- the process-wide OMPL seed ---------------------------------------------
# OMPL's RNG seed generator is global to the process and can be seeded only
# once, before any planner or sampler exists; a later setSeed() is ignored.
# This list records the problem seed that the first plan() seeded it with, so
# that later plans in the same process can report that they did not run on
# their own seed. It is the module's only state, and it mirrors state that
# OMPL itself holds per process.
_PROCESS_SEED: list[int] = []


def ompl_seed(seed: int) -> int:
    """OMPL's seed for a problem seed: nonzero (OMPL replaces 0 by 1) and 32-bit."""
    return seed % 0xFFFF_FFFF + 1


def seed_process(seed: int) -> tuple[bool, str]:
    """Seed OMPL on the first call in a process; (seeded, note) for the stats.

    seeded is True only for the first plan of a process whose seed OMPL took.
    """
    from ompl import util as ou

    wanted = ompl_seed(seed)
    if _PROCESS_SEED:
        return False, (
            f"OMPL's generator was seeded (seed {_PROCESS_SEED[0]}) by an earlier plan in "
            f"this process; this run continues that stream and does not reproduce seed {seed}"
        )
    ou.RNG.setSeed(wanted)
    _PROCESS_SEED.append(seed)
    if ou.RNG.getSeed() != wanted:
        return False, "OMPL's generator was already in use; the seed was not applied"
    return True, ""


# ----- parameters -------------------------------------------------------------
def check_collision_params(collision: str, motion_check: str) -> str:
    """'' when the collision model and motion check go together, else the message."""
    problem = collision_model_problem(collision, OMPL_COLLISION_MODELS)
    if problem:
        return problem
    if motion_check not in MOTION_CHECKS:
        choices = ", ".join(MOTION_CHECKS)
        return f"motion_check must be one of {choices} (got {motion_check!r})"
    if motion_check == "certified" and collision != "exact":
        return "motion_check = 'certified' needs collision = 'exact' (it uses clearances)"
    return ""


@dataclass(frozen=True)
class OmplParams:
    """Parameters common to every OMPL planner (the defaults in brackets).

    space ["tracked"]: "tracked" (turn-drive-turn motions of the tracked
        machine), "reeds-shepp" (Reeds-Shepp curves of the motion model's
        min_turn_radius) or "se2" (linear motions: holonomic, a reference).
    collision ["exact"]: "exact" (python-fcl) or "predictor" (risk > T).
    motion_check ["auto"]: "certified" (clearance walk, exact only), "sampled"
        (batched poses at validate_step) or "auto" (certified for exact,
        sampled for predictor).
    yaw_scale_m [0]: metres per radian of heading in the distance of the
        tracked and se2 spaces; 0 means the footprint's reach.
    lateral_scale [0]: factor on lateral (x) displacement in the distance of
        the tracked space; 0 means 10 / tan(theta_max) (27.5 at 20 degrees).
        The machine drives only within theta_max of the tunnel axis, so a
        sideways step costs it pivots and 1 / tan(theta_max) metres of travel
        per metre. With x scaled by k the drivable directions fill a double
        cone of half-angle atan(k tan(theta_max)) (84 degrees by default, 20
        unscaled), so the nearest tree node to a sample, or to the goal, is
        mostly one the machine can drive to (a tree whose nearest node lies
        beside the goal tries that node again at every goal sample). Measured
        with RRT* and Informed RRT*, the single-tree planners (the other four
        solved every paper run at 3 / tan and at 10 / tan): on the eight paper
        queries, 3 seeds, 28 of 48 runs solved unscaled, 41 at 1 / tan, 47 at
        3 / tan, 48 at 10 / tan, 43 at 30 / tan (lab runs lost); in the
        narrowing sweep (3 seeds) RRT* solved every run down to 4.6 m at
        3 / tan and down to 4.2 m at 10 / tan, Informed RRT* missed runs from
        5.5 m down at 3 / tan and none down to 4.2 m at 10 / tan.
    simplify [true]: run OMPL's PathSimplifier on the solution.
    simplify_time_s [0.5]: most time the simplifier may take (it also stays
        within the budget).
    interpolate_step [0]: most an outline point moves between consecutive
        poses of the returned path (m); 0 means 1% of the machine's length.
    """

    space: str = "tracked"
    collision: str = "exact"
    motion_check: str = "auto"
    yaw_scale_m: float = 0.0
    lateral_scale: float = 0.0
    simplify: bool = True
    simplify_time_s: float = 0.5
    interpolate_step: float = 0.0

    def check(self) -> str:
        if self.space not in SPACES:
            return f"space must be one of {', '.join(SPACES)} (got {self.space!r})"
        problem = check_collision_params(self.collision, self.motion_check)
        if problem:
            return problem
        for name in ("yaw_scale_m", "lateral_scale", "simplify_time_s", "interpolate_step"):
            if getattr(self, name) < 0:
                return f"{name} must be >= 0 (got {getattr(self, name)})"
        return ""


@dataclass(frozen=True)
class OmplTreeParams(OmplParams):
    """range_m [0]: longest edge a tree extension adds, in space units; 0 means
    OMPL's default (a fifth of the space's extent)."""

    range_m: float = 0.0

    def check(self) -> str:
        if self.range_m < 0:
            return f"range_m must be >= 0 (got {self.range_m})"
        return super().check()


def _check_factor(factor: float) -> str:
    if factor != 0 and factor < 1:
        return f"cost_threshold_factor must be 0 or >= 1 (got {factor})"
    return ""


@dataclass(frozen=True)
class OmplOptimizingParams(OmplParams):
    """cost_threshold_factor [1.1]: stop once a path costs at most this factor
    times the start-goal distance in the space; 0 runs the whole budget."""

    cost_threshold_factor: float = 1.1

    def check(self) -> str:
        return _check_factor(self.cost_threshold_factor) or super().check()


@dataclass(frozen=True)
class OmplOptimizingTreeParams(OmplTreeParams):
    """range_m as in OmplTreeParams; cost_threshold_factor as in
    OmplOptimizingParams."""

    cost_threshold_factor: float = 1.1

    def check(self) -> str:
        return _check_factor(self.cost_threshold_factor) or super().check()


# ----- the tracked machine's motions (plain Python) -------------------------------
def drive_heading(
    a: np.ndarray, b: np.ndarray, theta_max: float, reverse: bool
) -> tuple[float, int] | None:
    """The heading the machine drives a -> b with, and +1 (forwards) or -1 (backwards).

    Forwards when the direction of travel lies within +-theta_max; backwards
    (facing against the motion) when reverse is allowed and the opposite
    direction does; None when neither (at most one of them can hold while
    theta_max < 90 degrees).
    """
    phi = float(motion_heading(np.asarray(b[:2], float) - np.asarray(a[:2], float)))
    if abs(phi) <= theta_max:
        return phi, 1
    back = float(wrap(phi + math.pi))
    if reverse and abs(back) <= theta_max:
        return back, -1
    return None


def turn_drive_turn(
    a: np.ndarray, b: np.ndarray, theta_max: float, reverse: bool, still: float
) -> np.ndarray | None:
    """The poses of the motion a -> b as the tracked machine drives it, or None.

    [a, (a.xy, psi), (b.xy, psi), b]: pivot at a to the drive heading psi,
    drive straight, pivot to b's heading. A pivot smaller than 1e-12 rad is
    left out; when the translation is at most `still` (m) the motion is the
    pivot [a, b]. None when the drive heading would break the heading limit
    or needs reversing that is not allowed. Linear interpolation between
    these poses is the motion: the drive has no slip, the pivots no
    translation.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if math.hypot(b[0] - a[0], b[1] - a[1]) <= still:
        return np.stack([a, b])
    drive = drive_heading(a, b, theta_max, reverse)
    if drive is None:
        return None
    psi = drive[0]
    return _pivot_drive_pivot(a, b, psi)


def _pivot_drive_pivot(a: np.ndarray, b: np.ndarray, psi: float) -> np.ndarray:
    """a, a turned in place to heading psi, b at psi, b: the pivots that turn by
    nothing are left out."""
    out = [a]
    if abs(a[2] - psi) > _SAME_HEADING:
        out.append(np.array([a[0], a[1], psi]))
    if abs(b[2] - psi) > _SAME_HEADING:
        out.append(np.array([b[0], b[1], psi]))
    out.append(b)
    return np.stack(out)


def turn_drive_turn_free(
    a: np.ndarray, b: np.ndarray, reverse: bool, still: float
) -> np.ndarray | None:
    """turn_drive_turn() for a heading limit about a local axis (real tunnels).

    The drive heading is the direction of travel (forwards) or, when
    reversing is allowed, its opposite (backwards), whichever needs the
    smaller of the two pivots; the pivots turn the short way. The caller
    checks the heading limit along the poses (EdgeChecks.keeps_limit). None
    when a pivot would turn by more than half a turn.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if math.hypot(b[0] - a[0], b[1] - a[1]) <= still:
        return np.stack([a, b])
    phi = float(motion_heading(b[:2] - a[:2]))
    best = None
    for psi in (phi, phi + math.pi) if reverse else (phi,):
        psi = a[2] + float(wrap(psi - a[2]))  # unwrapped next to a's heading
        worst = max(abs(psi - a[2]), abs(b[2] - psi))
        if best is None or worst < best[0]:
            best = (worst, psi)
    worst, psi = best
    if worst >= math.pi:
        return None
    return _pivot_drive_pivot(a, b, psi)


def tracked_path(
    waypoints: np.ndarray,
    theta_max: float,
    reverse: bool,
    still: float,
    drive: Callable[[np.ndarray, np.ndarray], np.ndarray | None] | None = None,
) -> np.ndarray:
    """The turn-drive-turn poses through every waypoint, shared ends kept once.

    drive(a, b) gives a motion's poses (EdgeChecks.motion_poses); by default
    turn_drive_turn() about +y. Raises ValueError if a motion is not
    turn-drive-turn drivable (the validator never accepts one).
    """
    waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 3)
    out = [waypoints[:1]]
    for i, (a, b) in enumerate(itertools.pairwise(waypoints)):
        if drive is None:
            poses = turn_drive_turn(a, b, theta_max, reverse, still)
        else:
            poses = drive(a, b)
        if poses is None:
            raise ValueError(f"motion {i} -> {i + 1} is not turn-drive-turn drivable")
        out.append(poses[1:])
    return np.concatenate(out)


def _polyline_at(
    poses: np.ndarray, reach: float
) -> tuple[Callable[[np.ndarray], np.ndarray], float]:
    """poses_at(u) along a polyline parametrized by the outline's motion bound, and its total.

    u grows by |dp| + reach |dtheta| per segment, so no outline point moves
    more than |u1 - u2| between the poses at u1 and u2. The vertices come out
    exactly (so that their clearances are measured once).
    """
    delta = np.diff(poses, axis=0)
    wrapped = np.abs(delta[:, 2]) >= math.pi  # turn the short way round
    delta[wrapped, 2] = wrap(delta[wrapped, 2])
    bound = np.hypot(delta[:, 0], delta[:, 1]) + reach * np.abs(delta[:, 2])
    u = np.concatenate([[0.0], np.cumsum(bound)])
    ends = poses[1:].copy()  # each segment's end, its heading unwrapped from the start's
    ends[wrapped, 2] = poses[:-1][wrapped, 2] + delta[wrapped, 2]

    def poses_at(s: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(u, s, side="right") - 1, 0, len(bound) - 1)
        span = bound[j]
        t = np.where(span > 0, (s - u[j]) / np.where(span > 0, span, 1.0), 0.0)
        t = np.clip(t, 0.0, 1.0)[:, None]
        return (1.0 - t) * poses[j] + t * ends[j]

    return poses_at, float(u[-1])


def _on_segment(p: np.ndarray, u: np.ndarray, v: np.ndarray) -> bool:
    """Whether p lies on the straight segment u -> v (up to a relative 1e-9)."""
    d, w = v - u, p - u
    dd = float(d @ d)
    if dd == 0.0:
        return bool(np.abs(w).max() == 0.0)
    t = float(w @ d) / dd
    tol = _ON_SEGMENT * (1.0 + math.sqrt(dd))
    return -1e-12 <= t <= 1.0 + 1e-12 and float(np.linalg.norm(w - t * d)) <= tol


# ----- real tunnels: a chart along the route ------------------------------------------
_CORNER_RADIUS = 0.6  # route corners are rounded with this x the widest drift's width
_SHARP_TURN = math.radians(10.0)  # route corners that turn by more are rounded
_KNOT_SPACING = 0.25  # m between the knots of the junction gains
_INVERSE_STEPS = 12  # refinements of the arc length of a pose's foot point


class ChartError(ValueError):
    """The query has no chart: no chain of drifts, or a route the frame cannot follow."""


@dataclass(frozen=True, eq=False)
class RouteChart:
    """Chart coordinates c = (u, s, v) along the route from start to goal.

    s is the arc length along the route's centre-line (planners/frames.py:
    corners sharper than 10 degrees rounded by arcs of 0.6 x the widest
    drift's width), l = u * lat_gain(s) the offset to the right of the
    machine's facing, and the heading theta = facing_heading(s) + v *
    head_gain(s). Both gains are 1 along plain drift, so there u and v are
    the lateral offset and the heading off the route's tangent; over a
    junction stretch (where the centre-line lies in the junction zone, with
    a ramp of half a width on either side) they widen the chart to the
    whole width and to theta_max plus the route's turn there, because the
    heading limit is lifted in a junction. lower and upper bound c (they
    hold the start's and the goal's coordinates).
    """

    frame: RouteFrame
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]
    knots: np.ndarray
    lat_gain: np.ndarray
    head_gain: np.ndarray
    start: tuple[float, float, float]  # chart coordinates of the start and the goal
    goal: tuple[float, float, float]

    def world(self, c: tuple[float, float, float]) -> tuple[float, float, float]:
        """The world pose at chart coordinates c."""
        u, s, v = c
        at = np.array([s])
        lat = u * float(np.interp(s, self.knots, self.lat_gain))
        xy = self.frame.point(at, np.array([lat]))[0]
        theta = float(self.frame.facing_heading(at)[0]) + v * float(
            np.interp(s, self.knots, self.head_gain)
        )
        return (float(xy[0]), float(xy[1]), theta)

    def coordinates(self, pose: np.ndarray, near_s: float) -> tuple[float, float, float]:
        """Chart coordinates of a world pose whose foot point lies near arc length near_s."""
        pose = np.asarray(pose, dtype=float)
        s = near_s
        for _ in range(_INVERSE_STEPS):
            s_next, lat = self.frame.coordinates(pose[:2], s)
            if abs(s_next - s) <= 1e-12 * max(1.0, abs(s)):
                break
            s = s_next
        s, lat = s_next, self.frame.coordinates(pose[:2], s_next)[1]
        rel = float(self.frame.relative_heading(np.array([pose[2]]), np.array([s]))[0])
        u = lat / float(np.interp(s, self.knots, self.lat_gain))
        return (u, s, rel / float(np.interp(s, self.knots, self.head_gain)))


def route_chart(problem: Problem) -> RouteChart:
    """The chart of a query in a drift network or outline; raises ChartError."""
    scene, start, goal = problem.scene, problem.start_pose, problem.goal_pose
    tmap, fp = scene.map, scene.footprint
    try:
        route = tmap.route(start[:2], goal[:2])
    except ValueError as exc:
        raise ChartError(f"no route: {exc}") from None
    width = max(tmap.axes[a].width for a in route.axes)
    half = width / 2
    line = _route_line(route.line, start, tmap, fp.length)
    first = line[1] - line[0]
    facing = 1.0 if abs(float(wrap(start[2] - motion_heading(first)))) <= _QUARTER else -1.0
    try:
        frame = RouteFrame.build(
            line, facing, _CORNER_RADIUS * width, _SHARP_TURN, half, 0.02 * width
        )
    except FrameError as exc:
        raise ChartError(f"no chart along the route: {exc}") from None
    turns = round((start[2] - float(frame.facing_heading(np.array([0.0]))[0])) / math.tau)
    if turns:
        frame = dataclasses.replace(frame, psi=frame.psi + turns * math.tau)
    ext = fp.length
    n = max(2, math.ceil((frame.length + 2 * ext) / _KNOT_SPACING) + 1)
    knots = np.linspace(-ext, frame.length + ext, n)
    band = lateral_band(fp, problem.theta_max, half)
    lat_gain, head_gain = _junction_gains(
        frame, knots, tmap, half / max(-band[0], band[1]), problem.theta_max, half
    )
    chart = RouteChart(
        frame,
        (band[0], -ext, -problem.theta_max),
        (band[1], frame.length + ext, problem.theta_max),
        knots,
        lat_gain,
        head_gain,
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
    )
    c_start = chart.coordinates(start, 0.0)
    c_goal = chart.coordinates(goal, frame.length)
    _check_chart_ends(chart, c_start, c_goal)
    lower = tuple(min(b, p, q) for b, p, q in zip(chart.lower, c_start, c_goal, strict=True))
    upper = tuple(max(b, p, q) for b, p, q in zip(chart.upper, c_start, c_goal, strict=True))
    return dataclasses.replace(chart, lower=lower, upper=upper, start=c_start, goal=c_goal)


def _route_line(line: np.ndarray, start: np.ndarray, tmap: Any, length: float) -> np.ndarray:
    """The route's centre-line; for a start and goal on one point of an axis, a
    piece of that axis of the machine's length through it."""
    if len(line) >= 2 and float(np.hypot(*(line[-1] - line[0]))) > 1e-9:
        return line
    heading = float(tmap.axis_at(start[None, :2])[0][0])
    along = np.array([-math.sin(heading), math.cos(heading)]) * length / 2
    return np.array([line[0] - along, line[0] + along])


def _junction_gains(
    frame: RouteFrame, knots: np.ndarray, tmap: Any, lat_max: float, theta_max: float, ramp: float
) -> tuple[np.ndarray, np.ndarray]:
    """lat_gain and head_gain at the knots: 1 off junctions; over each stretch where
    the centre-line lies in a junction zone, lat_max and 1 + turn / theta_max (turn:
    how far the route's tangent turns there), ramped down over `ramp` metres."""
    inside = tmap.in_junction(frame.point(knots, np.zeros_like(knots)))
    lat_gain, head_gain = np.ones_like(knots), np.ones_like(knots)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
    for i0, i1 in zip(edges[::2], edges[1::2] - 1, strict=True):
        s0, s1 = knots[i0], knots[i1]
        psi = frame.facing_heading(np.array([s0, s1]))
        turn = abs(float(psi[1] - psi[0]))
        gap = np.maximum(np.maximum(s0 - knots, knots - s1), 0.0)
        weight = np.clip(1.0 - gap / ramp, 0.0, 1.0)
        lat_gain = np.maximum(lat_gain, 1.0 + (max(lat_max, 1.0) - 1.0) * weight)
        head_gain = np.maximum(head_gain, 1.0 + turn / theta_max * weight)
    return lat_gain, head_gain


def _check_chart_ends(
    chart: RouteChart, c_start: tuple[float, ...], c_goal: tuple[float, ...]
) -> None:
    """ChartError when the start or goal faces the other way along the route (more
    than 90 degrees off the chart's facing direction at its place)."""
    for name, c in (("start", c_start), ("goal", c_goal)):
        gain = float(np.interp(c[1], chart.knots, chart.head_gain))
        if abs(c[2]) * gain > _QUARTER:
            raise ChartError(
                f"the {name} faces the other way along the route ({math.degrees(c[2] * gain):.0f}"
                " deg off the facing direction at its place); a chart keeps the machine's facing"
            )


# ----- edge checks in Python (no OMPL objects) ----------------------------------
@dataclass
class EdgeChecks:
    """The collision checks of one plan, in plain Python, and their counters.

    Shared by the geometric planners (motions between two states) and the
    kinodynamic one (its propagated states and its final path).
    """

    scene: Scene
    checker: CollisionChecker
    certified: bool
    reach: float
    theta_max: float
    step: float  # validate_step: most an outline point moves between sampled poses
    margin: float  # certified motions keep every pose's clearance above this
    spacing: float  # first spacing of clearance samples along a certified motion (m)
    reverse: bool = True  # the motion model allows driving backwards
    still: float = 0.0  # a translation up to this (m) is a pivot
    # Real tunnels: scene.heading_offset, checked at the poses of the returned
    # path (motions densified to dense_step); None in a corridor (|theta| about +y).
    offsets: Callable[[np.ndarray], np.ndarray] | None = None
    dense_step: float = 0.0
    clearance_queries: int = 0
    motion_checks: int = 0
    state_checks: int = 0
    heading_refusals: int = 0  # tracked motions whose drive heading breaks the limit
    refuse_after: float = math.inf  # perf_counter() time after which motions are refused
    refused: int = 0
    goal_ray: Callable[[np.ndarray, np.ndarray], bool] | None = None  # see OmplAORRTC
    ray_refusals: int = 0
    repeat_refusals: int = 0
    _last: tuple[tuple[float, ...], int] = ((), 0)  # the last motion asked, and its repeats
    lenient: bool = False  # accept sub-motions of accepted motions (see sub_motion)
    lenient_accepts: int = 0
    _parents: dict[tuple[float, ...], list[tuple[np.ndarray, np.ndarray]]] = field(
        default_factory=dict
    )
    # Motions the strict check accepted in lenient mode: (chart a, chart b, pose a, pose b).
    strict: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=list
    )
    _motions: dict[tuple[tuple[float, ...], tuple[float, ...]], bool] = field(default_factory=dict)
    _clearance: dict[tuple[float, ...], float] = field(default_factory=dict)

    def clearances(self, poses: np.ndarray) -> np.ndarray:
        """Exact clearances, each pose measured once per plan (motions share their ends)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        keys = [tuple(p) for p in poses.tolist()]
        known = self._clearance
        out = np.array([known.get(k, math.nan) for k in keys])
        todo = np.flatnonzero(np.isnan(out))
        if len(todo):
            self.clearance_queries += len(todo)
            out[todo] = self.scene.clearance(poses[todo])
            if len(known) + len(todo) > _MAX_CACHE:
                known.clear()
            known.update(
                (keys[i], c) for i, c in zip(todo.tolist(), out[todo].tolist(), strict=True)
            )
        return out

    def state_free(self, pose: tuple[float, float, float]) -> bool:
        self.state_checks += 1
        return not bool(self.checker.blocked(np.array(pose))[0])

    def refusing(self) -> bool:
        """True past refuse_after: the motion is then reported blocked, unchecked."""
        if self.refuse_after < math.inf and time.perf_counter() > self.refuse_after:
            self.refused += 1
            return True
        return False

    def spinning(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True (and counted) once the same motion is asked _MAX_REPEATS times in a row.

        OMPL 2.0.1's AORRTC can loop in its connect step, which never looks at
        the termination condition: once its best cost equals the start-goal
        distance, it extends from the tree's root to the same state again and
        again (measured on D1->O1: 8 of 24 seeds hung past a 1 s budget).
        Refusing the repeated motion traps that connect and ends the loop; no
        planner asks one motion a thousand times in a row otherwise.
        """
        key = (*a.tolist(), *b.tolist())
        last, repeats = self._last
        repeats = repeats + 1 if key == last else 0
        self._last = (key, repeats)
        if repeats < _MAX_REPEATS:
            return False
        self.repeat_refusals += 1
        return True

    def accepted(
        self,
        a: np.ndarray,
        b: np.ndarray,
        parent: tuple | None = None,
        poses: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Remember that a -> b was accepted, as a part of the segment parent (or itself);
        poses: the world poses of a strictly accepted motion (kept for tree_path)."""
        if poses is not None and len(self.strict) < _MAX_STRICT:
            self.strict.append((a, b, *poses))
        parent = parent or (a, b)
        for end in (a, b):
            self._parents.setdefault(tuple(end.tolist()), []).append(parent)

    def sub_motion(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether a and b both lie on the straight segment of an accepted motion.

        OMPL's path simplifier (subdivision, partial shortcuts) inserts states
        on a path's segments and takes the motions between them as valid
        without asking, which holds for straight-line motions but not for
        turn-drive-turn (the machine would pivot at the new state). When it
        then re-checks them and a check fails, checkAndRepair() overwrites
        states with unchecked samples. In lenient mode (AORRTC, which
        simplifies inside solve()) such sub-motions are accepted and counted;
        the path that comes back is re-checked strictly and repaired.
        """
        for end in (a, b):
            for u, v in self._parents.get(tuple(end.tolist()), ()):
                if _on_segment(a, u, v) and _on_segment(b, u, v):
                    self.lenient_accepts += 1
                    self.accepted(a, b, (u, v))
                    return True
        return False

    def on_goal_ray(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True (and counted) when goal_ray is set and refuses the motion a -> b."""
        if self.goal_ray is None or not self.goal_ray(a, b):
            return False
        self.ray_refusals += 1
        return True

    def certify(
        self, poses_at: Callable[[np.ndarray], np.ndarray], length: float, k: float
    ) -> bool:
        """Whether every pose of a motion keeps a clearance above the margin.

        poses_at(s) gives the poses at parameters s in [0, length]; no outline
        point moves more than k * |s1 - s2| between s1 and s2. A pose with
        clearance c frees every pose whose outline moves less than c - m from it
        (a point at distance r <= reach from the origin moves at most |dp| +
        r |dtheta|), so two samples with clearances c1, c2 cover the stretch
        between them if k * gap < c1 + c2 - 2 m. Samples start `spacing` apart
        and uncovered stretches are halved, each round in one batched query.
        """
        n = max(1, math.ceil(k * length / self.spacing))
        s = np.linspace(0.0, length, n + 1)
        c = self._first_clearances(poses_at, s)
        if c is None:
            return False
        for _ in range(_MAX_ROUNDS):
            if (c < 2 * self.margin).any():
                return False
            open_ = k * np.diff(s) >= _BUBBLE * (c[:-1] + c[1:] - 2 * self.margin)
            if not open_.any():
                return True
            mid = (s[:-1][open_] + s[1:][open_]) / 2
            cm = self.clearances(poses_at(mid))
            order = np.argsort(np.concatenate([s, mid]), kind="stable")
            s = np.concatenate([s, mid])[order]
            c = np.concatenate([c, cm])[order]
        return False

    def _first_clearances(
        self, poses_at: Callable[[np.ndarray], np.ndarray], s: np.ndarray
    ) -> np.ndarray | None:
        """Clearances at the first samples s of a motion, or None as soon as one is
        below twice the margin (the motion is then blocked whatever the rest reads).

        A long motion (a real tunnel's chart spans hundreds of metres) is measured
        in chunks from its start, so that a blocked one stops at its first
        blocked chunk; a short one in one batched query, as before.
        """
        if len(s) <= _FIRST_CHUNK:
            return self.clearances(poses_at(s))
        out = []
        for i in range(0, len(s), _FIRST_CHUNK):
            c = self.clearances(poses_at(s[i : i + _FIRST_CHUNK]))
            if (c < 2 * self.margin).any():
                return None
            out.append(c)
        return np.concatenate(out)

    def polyline_free(self, poses: np.ndarray) -> bool:
        """Whether the motion along poses (linear interpolation) is free.

        Certified: the clearance walk with the margin. Sampled: the poses that
        the checker's densification at validate_step places, in one call.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        if len(poses) < 2:
            return self.state_free(tuple(poses[0]))
        if self.certified:
            poses_at, total = _polyline_at(poses, self.reach)
            return self.certify(poses_at, total, 1.0)
        return bool(self.checker.polylines_free(poses[None], self.step)[0])

    def _cached(self, a: np.ndarray, b: np.ndarray, check: Callable[[], bool]) -> bool:
        """check() for the motion a -> b, remembered for both directions.

        The motion b -> a sweeps the same poses in reverse order, so its
        collision verdict is the same.
        """
        ka, kb = tuple(a.tolist()), tuple(b.tolist())
        key = (ka, kb) if ka <= kb else (kb, ka)
        known = self._motions.get(key)
        if known is not None:
            return known
        if self.refusing():
            return False
        free = check()
        if len(self._motions) >= _MAX_CACHE:
            self._motions.clear()
        self._motions[key] = free
        return free

    def keeps_limit(self, poses: np.ndarray, coarse: bool = False) -> bool:
        """Whether the motion along poses keeps the heading limit about the local axis
        at every pose of the returned path (the poses densified to dense_step, as
        _returned_poses does; the validator reads the limit at those poses).

        coarse: at the poses and every _COARSE_LIMIT_M along the motion only, a
        cheap first test before the collision check (the full one follows for
        the motions that pass it)."""
        offsets = self.offsets
        if offsets is None:
            return True
        if (offsets(poses) > self.theta_max).any():
            return False
        step = _COARSE_LIMIT_M if coarse else self.dense_step
        return not bool((offsets(densify(poses, self.reach, step)) > self.theta_max).any())

    def line_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight (linearly interpolated) motion a -> b is free."""
        self.motion_checks += 1
        poses = np.stack([a, b])
        if not self.keeps_limit(poses, coarse=True):
            self.heading_refusals += 1
            return False
        return self._limited(a, b, poses)

    def motion_poses(self, a: np.ndarray, b: np.ndarray, coarse: bool = False) -> np.ndarray | None:
        """The turn-drive-turn poses of a -> b, or None when they break the heading
        limit (coarse: its first test only, see keeps_limit)."""
        if self.offsets is None:
            return turn_drive_turn(a, b, self.theta_max, self.reverse, self.still)
        poses = turn_drive_turn_free(a, b, self.reverse, self.still)
        if poses is None or not self.keeps_limit(poses, coarse=True):
            return None
        return poses if coarse or self.keeps_limit(poses) else None

    def tracked_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the machine can drive a -> b as turn-drive-turn, free of collision."""
        self.motion_checks += 1
        poses = self.motion_poses(a, b, coarse=True)
        if poses is None:
            self.heading_refusals += 1
            return False
        return self._limited(a, b, poses)

    def _limited(self, a: np.ndarray, b: np.ndarray, poses: np.ndarray) -> bool:
        """The collision check of the motion along poses (which passed the first
        test of the heading limit), then in a real tunnel the limit at every pose
        of the returned path: the dense test runs for free motions only."""
        if not self._cached(a, b, lambda: self.polyline_free(poses)):
            return False
        if self.offsets is not None and not self.keeps_limit(poses):
            self.heading_refusals += 1
            return False
        return True

    def curve_free(self, length: float, radius: float, poses_at: Callable) -> bool:
        """Whether a curve of arc length `length` is free and within the heading limit.

        poses_at(s) gives the poses at arc lengths s; along a curve of radius R
        the outline moves at most 1 + reach / R per metre of arc. Headings are
        sampled every radius * _RS_HEADING_STEP and must stay
        _RS_HEADING_STEP / 2 inside the limit, so the curve between samples
        cannot cross it.
        """
        self.motion_checks += 1
        if self.refusing():
            return False
        if length <= 0:
            return True
        k = 1.0 + self.reach / radius
        n = max(1, math.ceil(length / (radius * _RS_HEADING_STEP)))
        heading = poses_at(np.linspace(0.0, length, n + 1))[1:-1, 2]
        if (np.abs(heading) > self.theta_max - _RS_HEADING_STEP / 2).any():
            return False
        if self.certified:
            return self.certify(poses_at, length, k)
        n = max(1, math.ceil(k * length / self.step))
        return not bool(self.checker.blocked(poses_at(np.linspace(0.0, length, n + 1))).any())


# ----- the run frame shared by every OMPL planner -----------------------------------
@dataclass
class OmplRun:
    """One plan's bookkeeping: deadline, checks, stats and notes.

    open() builds it, refusal() runs the start/goal checks and seeds OMPL,
    result() packs the PlanResult with the counters in the stats.
    """

    problem: Problem
    deadline: Deadline
    checker: CollisionChecker
    edges: EdgeChecks
    stats: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    @classmethod
    def open(cls, problem: Problem, collision: str, motion_check: str) -> OmplRun:
        """Start the clock, switch OMPL's console output off, set up the checks."""
        from ompl import util as ou

        deadline = Deadline(problem.time_budget_s)
        ou.setLogLevel(ou.LOG_NONE)
        scene = problem.scene
        fp = scene.footprint
        checker = CollisionChecker(scene, collision)
        certified = motion_check == "certified" or (motion_check == "auto" and collision == "exact")
        edges = EdgeChecks(
            scene=scene,
            checker=checker,
            certified=certified,
            reach=fp.reach,
            theta_max=problem.theta_max,
            step=problem.validate_step,
            margin=problem.validate_step / 2,
            spacing=_SPACING * fp.W_b,
            reverse=problem.motion.reverse,
            still=_STILL_FRACTION * fp.length,
        )
        stats: dict[str, Any] = {
            "expansions": 0,
            "collision_checks": 0,
            "search_time_s": 0.0,
            "smoothing_time_s": 0.0,
            "seeded": False,
            "ompl_seed": ompl_seed(problem.seed),
        }
        return cls(problem, deadline, checker, edges, stats)

    def refusal(
        self,
        planner_refusal: Refusal | None = None,
        prepare: Callable[[], Refusal | None] | None = None,
    ) -> Refusal | None:
        """Why the query is not planned, or None; then OMPL is seeded and the margin set.

        A query the exact checks reject is refused as such before any
        planner_refusal (what the planner cannot do with this motion model),
        and that before prepare() (which builds what the plan needs, such as
        the route chart of a real tunnel, and says why it cannot). Seeded
        here, after those checks and before any OMPL planner exists.
        """
        problem = self.problem
        refused = check_start_goal(problem, self.checker)
        if refused:
            return refused
        outside = _outside(problem) if isinstance(problem.scene.tunnel, Tunnel) else ""
        if outside:
            return Refusal(Status.INVALID_QUERY, outside)
        if planner_refusal:
            return planner_refusal
        refused = prepare() if prepare is not None else None
        if refused:
            return refused
        self.stats["seeded"], note = seed_process(problem.seed)
        if note:
            self.notes.append(note)
        edges = self.edges
        if edges.certified:
            ends = edges.clearances(np.array([problem.start, problem.goal]))
            edges.margin = min(edges.margin, float(ends.min()) / 2.5)
        self.stats["margin_m"] = edges.margin if edges.certified else 0.0
        return None

    def result(self, status: Status, path: np.ndarray | None, message: str = "") -> PlanResult:
        edges = self.edges
        self.stats["collision_checks"] = self.checker.checks + edges.clearance_queries
        self.stats["clearance_queries"] = edges.clearance_queries
        self.stats["motion_checks"] = edges.motion_checks
        self.stats["state_checks"] = edges.state_checks
        text = "; ".join([m for m in (message, *self.notes) if m])
        return PlanResult(status, path, dict(self.stats), text)


def post_s(budget_s: float) -> float:
    """Time kept for the final re-check and interpolation of a path."""
    return min(0.25 * budget_s, _POST_S + _POST_FRACTION * budget_s)


def timed_out(status_text: str, deadline: Deadline, reserve: float) -> bool:
    """Whether a search without an exact solution ran out of time (else it failed)."""
    return status_text in ("Timeout", "Approximate solution") or (
        deadline.remaining() <= reserve + 1e-3
    )


def _outside(problem: Problem) -> str:
    """Why the start or goal lies outside the planning bounds, or ''."""
    half = problem.scene.tunnel.width / 2
    lo, hi = problem.scene.tunnel.y_range
    out = []
    for name, pose in (("start", problem.start), ("goal", problem.goal)):
        if not (abs(pose[0]) < half and lo <= pose[1] <= hi):
            out.append(f"{name} lies outside the planning range")
    return "; ".join(out)


def _model_refusal(space: str, problem: Problem) -> Refusal | None:
    """A failed Refusal when the space needs a motion the model forbids."""
    motion = problem.motion
    if space == "tracked" and not motion.pivot:
        return Refusal(
            Status.FAILED,
            "space 'tracked' turns in place and the motion model forbids pivots "
            "(use space = 'reeds-shepp')",
        )
    if space == "reeds-shepp" and not motion.reverse:
        return Refusal(
            Status.FAILED,
            "space 'reeds-shepp' drives backwards and the motion model forbids reversing "
            "(OMPL's Dubins space breaks RRT-Connect, so it is not offered)",
        )
    return None


def _chart_refusal(space: str, problem: Problem, out: list[RouteChart]) -> Refusal | None:
    """In a real tunnel: append the route chart to out, or a failed Refusal saying why
    there is none (a version-1 corridor needs none)."""
    if isinstance(problem.scene.tunnel, Tunnel):
        return None
    if space == "reeds-shepp":
        return Refusal(
            Status.FAILED,
            "space 'reeds-shepp' plans in world SE2 with the heading limit about +y, a "
            "straight corridor's; in drift networks and outlines use space 'tracked'",
        )
    try:
        out.append(route_chart(problem))
    except ChartError as exc:
        return Refusal(Status.FAILED, str(exc))
    return None


# ----- the shared implementation ------------------------------------------------
@dataclass(frozen=True)
class _Setup:
    """Per-problem constants derived from the parameters."""

    space: str
    yaw_scale: float
    lateral_scale: float  # 1 except in the tracked space
    radius: float
    interpolate_step: float
    budget_s: float
    chart: RouteChart | None = None  # real tunnels: the chart along the route


class _Space(NamedTuple):
    """The OMPL objects of one plan and the converters between states and poses.

    to_pose gives a state's world pose, to_chart its chart coordinates (the
    space's coordinates unscaled: the world pose itself in a corridor).
    """

    si: Any
    to_pose: Callable[[Any], tuple[float, float, float]]
    set_state: Callable[[Any, tuple[float, float, float]], None]
    motion: Callable[[Any, Any], bool]  # the validator's test of a -> b
    rs_helper: Any  # _RSHelper for Reeds-Shepp interpolation and distances, else None
    to_chart: Callable[[Any], tuple[float, float, float]] | None = None


class OmplPlanner(Planner):
    """Base of the six OMPL planners (not registered itself).

    A subclass names ompl_class (the og planner), its Params and its
    default_budget_s; the hooks configure(), cost_factor() and expansions()
    cover what differs between OMPL's planners.
    """

    deterministic: ClassVar[bool] = False
    default_budget_s: ClassVar[float] = 2.0
    ompl_class: ClassVar[str] = ""
    # Share of the budget kept back from solve() for work the OMPL planner does
    # after its termination condition has fired.
    overrun_fraction: ClassVar[float] = 0.0
    # Refuse, during solve(), motions into the goal from a state on a shortest
    # start-goal path (AORRTC, see OmplAORRTC).
    refuse_goal_ray: ClassVar[bool] = False
    # The planner runs OMPL's path simplifier inside solve() (AORRTC): the
    # tracked validator is lenient there (EdgeChecks.sub_motion).
    simplifies_in_solve: ClassVar[bool] = False

    Params = OmplParams

    def motion_class(self) -> str:
        """HOLONOMIC for the se2 reference (it slides), MACHINE otherwise."""
        return HOLONOMIC if self.params.space == "se2" else MACHINE

    # --- hooks ---------------------------------------------------------------
    def configure(self, planner: Any) -> None:
        """Apply planner-specific parameters to the OMPL planner object."""
        range_m = getattr(self.params, "range_m", 0.0)
        if range_m > 0:
            planner.setRange(range_m)

    def cost_factor(self) -> float:
        return getattr(self.params, "cost_threshold_factor", 0.0)

    def expansions(self, planner: Any, si: Any, edges: EdgeChecks) -> int:
        """Vertices (tree nodes or milestones) in the planner's data."""
        from ompl import base as ob

        data = ob.PlannerData(si)
        planner.getPlannerData(data)
        return int(data.numVertices())

    # --- plan ------------------------------------------------------------------
    def plan(self, problem: Problem) -> PlanResult:
        p = self.params
        run = OmplRun.open(problem, p.collision, p.motion_check)
        charts: list[RouteChart] = []
        refused = run.refusal(
            _model_refusal(p.space, problem), lambda: _chart_refusal(p.space, problem, charts)
        )
        if refused:
            return run.result(refused.status, None, refused.message)
        fp = problem.scene.footprint
        setup = _Setup(
            space=p.space,
            yaw_scale=p.yaw_scale_m or fp.reach,
            lateral_scale=(p.lateral_scale or _LATERAL / math.tan(problem.theta_max))
            if p.space == "tracked"
            else 1.0,
            radius=problem.motion.min_turn_radius,
            interpolate_step=p.interpolate_step or 0.01 * fp.length,
            budget_s=problem.time_budget_s,
            chart=charts[0] if charts else None,
        )
        if setup.chart is not None:
            run.edges.offsets = problem.scene.heading_offset
            run.edges.dense_step = setup.interpolate_step
            run.stats["chart_length_m"] = setup.chart.frame.length
        status, path, message = self._solve(problem, setup, run)
        return run.result(status, path, message)

    def _reserve(self, budget_s: float) -> float:
        """Time kept back from solve(): the simplification of an optimizing
        planner's path (RRT-Connect stops at its first path, so it may search
        on and leave the simplifier whatever remains), or (when longer) what
        the OMPL planner itself may run past its termination condition."""
        p = self.params
        optimizing = hasattr(p, "cost_threshold_factor")
        simplify_s = min(p.simplify_time_s, 0.25 * budget_s) if p.simplify and optimizing else 0.0
        return max(simplify_s, self.overrun_fraction * budget_s) + post_s(budget_s)

    def _solve(
        self, problem: Problem, setup: _Setup, run: OmplRun
    ) -> tuple[Status, np.ndarray | None, str]:
        """Everything that touches OMPL objects; they all die when this returns."""
        sp = _space_information(problem, setup, run.edges)
        pdef, threshold = _problem_definition(sp, problem, self.cost_factor(), run.stats)
        reserve = self._reserve(setup.budget_s)
        t0 = time.perf_counter()
        status_text, exact = self._search(sp, pdef, threshold, reserve, setup, run)
        run.stats["search_time_s"] = time.perf_counter() - t0
        run.stats["planner_status"] = status_text
        run.stats["approximate"] = bool(not exact and pdef.hasApproximateSolution())
        if not exact:
            status = (
                Status.TIMEOUT if timed_out(status_text, run.deadline, reserve) else Status.FAILED
            )
            return status, None, f"OMPL: {status_text} (no exact solution)"
        chosen = self._checked_solution(sp, pdef, setup, run)
        if chosen is None:
            return Status.FAILED, None, "the solution path failed its re-check"
        return _finish(_returned_poses(chosen, sp, problem, setup, run), run.edges)

    def _search(
        self, sp: _Space, pdef: Any, threshold: float, reserve: float, setup: _Setup, run: OmplRun
    ) -> tuple[str, bool]:
        """Run the OMPL planner; (its status text, whether it found an exact solution)."""
        from ompl import base as ob
        from ompl import geometric as og

        planner = getattr(og, self.ompl_class)(sp.si)
        self.configure(planner)
        planner.setProblemDefinition(pdef)
        planner.setup()
        solve_s = run.deadline.remaining() - reserve
        if solve_s <= 0:
            return "no time left to solve", False
        ptc = ob.timedPlannerTerminationCondition(solve_s)
        if self.ompl_class == "AORRTC" and threshold > 0:
            # AORRTC overwrites the objective's threshold with its own best
            # cost, so stop it from outside.
            def good_enough() -> bool:
                return pdef.hasExactSolution() and pdef.getSolutionPath().length() <= threshold

            ptc = ob.plannerOrTerminationCondition(ptc, ob.PlannerTerminationCondition(good_enough))
        edges = run.edges
        if self.refuse_goal_ray:
            edges.goal_ray = _goal_ray_test(run.problem, setup, sp.rs_helper)
        edges.lenient = self.simplifies_in_solve and setup.space == "tracked"
        try:
            result = planner.solve(ptc)
        finally:
            edges.goal_ray = None
            edges.lenient = False
        del ptc
        run.stats["repeat_refusals"] = edges.repeat_refusals
        if self.simplifies_in_solve:
            run.stats["lenient_accepts"] = edges.lenient_accepts
        if self.refuse_goal_ray:
            run.stats["goal_ray_refusals"] = edges.ray_refusals
        run.stats["expansions"] = self.expansions(planner, sp.si, edges)
        if hasattr(planner, "numIterations"):
            run.stats["iterations"] = planner.numIterations()
        status_text = result.asString()
        exact = result == ob.PlannerStatus.EXACT_SOLUTION and pdef.hasExactSolution()
        return status_text, bool(exact)

    def _checked_solution(
        self, sp: _Space, pdef: Any, setup: _Setup, run: OmplRun
    ) -> _Chosen | None:
        """The simplified solution, else the raw one, whichever passes a re-check of
        every motion with the validator; in the tracked space the raw one repaired
        (_repair) when neither does; None if nothing passes."""
        from ompl import geometric as og

        p, stats = self.params, run.stats
        raw_path = og.PathGeometric(pdef.getSolutionPath())
        stats["solution_cost"] = raw_path.length()
        stats["raw_waypoints"] = raw_path.getStateCount()
        candidates = [("raw", raw_path)]
        t1 = time.perf_counter()
        if p.simplify and raw_path.getStateCount() > 2:
            cap = min(p.simplify_time_s, run.deadline.remaining() - post_s(setup.budget_s))
            if cap > 0:
                path = og.PathGeometric(raw_path)
                _simplify(path, sp.si, run.edges, cap)
                candidates.insert(0, ("simplified", path))
        stats["smoothing_time_s"] = time.perf_counter() - t1
        stats["refused_motions"] = run.edges.refused
        for label, path in candidates:
            if all(sp.motion(a, b) for a, b in itertools.pairwise(path.getStates())):
                stats["returned"] = label
                stats["simplified_cost"] = path.length()
                return _Chosen(path, _waypoints(path, sp))
        if setup.space != "tracked":
            return None
        repaired = _repair(_waypoints(raw_path, sp), run.edges)
        stats["returned"] = "repaired"
        if repaired is None and run.edges.strict:
            ends = raw_path.getStates()
            repaired = tree_path(run.edges, sp.to_chart(ends[0]), sp.to_chart(ends[-1]))
            stats["returned"] = "tree"
        if repaired is None:
            stats["returned"] = "none"
            return None
        return _Chosen(None, repaired)


class _Chosen(NamedTuple):
    """The returned solution: the OMPL path (None when repaired) and its waypoints."""

    path: Any
    waypoints: np.ndarray


def _waypoints(path: Any, sp: _Space) -> np.ndarray:
    return np.array([sp.to_pose(s) for s in path.getStates()], dtype=float).reshape(-1, 3)


def _repair(waypoints: np.ndarray, edges: EdgeChecks) -> np.ndarray | None:
    """The waypoints with those removed that the strict validator refuses, or None.

    A waypoint left behind by OMPL's simplifier on an accepted motion's
    segment (see EdgeChecks.sub_motion) can need a pivot that collides. The
    first refused motion is bridged by dropping the waypoint after it, else
    the one before it, each bridge checked by the validator (tracked_free);
    None when neither bridge is free.
    """
    points = list(waypoints)
    i = 0
    while i < len(points) - 1:
        if edges.tracked_free(points[i], points[i + 1]):
            i += 1
            continue
        if i + 2 < len(points) and edges.tracked_free(points[i], points[i + 2]):
            del points[i + 1]
        elif i >= 1 and edges.tracked_free(points[i - 1], points[i + 1]):
            del points[i]
            i -= 1
        else:
            return None
    return np.array(points)


def tree_path(
    edges: EdgeChecks, start: tuple[float, ...], goal: tuple[float, ...]
) -> np.ndarray | None:
    """World waypoints of the shortest chain of strictly accepted motions from start
    to goal (chart coordinates), each re-checked; None when there is none.

    In a real tunnel AORRTC's in-solve simplifier can leave a path whose
    waypoints lie on chart segments of accepted motions but whose world
    motions between them fail (a chart segment is not a world segment), and
    dropping waypoints (_repair) may not mend it. The motions the strict
    check accepted during solve() include the planner's trees, so they chain
    the start to the goal; the chain's length counts how far the outline
    moves (|dp| + reach |dtheta|).
    """
    index: dict[tuple[float, ...], int] = {}
    poses: list[np.ndarray] = []
    adjacency: dict[int, list[tuple[int, float]]] = {}
    for ca, cb, pa, pb in edges.strict:
        ends = []
        for c, pose in ((ca, pa), (cb, pb)):
            key = tuple(c.tolist())
            if key not in index:
                index[key] = len(poses)
                poses.append(pose)
            ends.append(index[key])
        d = pb - pa
        weight = math.hypot(d[0], d[1]) + edges.reach * abs(float(wrap(d[2])))
        adjacency.setdefault(ends[0], []).append((ends[1], weight))
        adjacency.setdefault(ends[1], []).append((ends[0], weight))
    source, target = index.get(tuple(start)), index.get(tuple(goal))
    if source is None or target is None:
        return None
    chain = _shortest_chain(adjacency, source, target)
    if chain is None:
        return None
    waypoints = np.array([poses[k] for k in chain])
    if not all(edges.tracked_free(a, b) for a, b in itertools.pairwise(waypoints)):
        return None
    return waypoints


def _shortest_chain(
    adjacency: dict[int, list[tuple[int, float]]], source: int, target: int
) -> list[int] | None:
    """Dijkstra's shortest chain of nodes from source to target, or None."""
    dist, prev, heap, done = {source: 0.0}, {}, [(0.0, source)], set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        if u == target:
            chain = [u]
            while chain[-1] != source:
                chain.append(prev[chain[-1]])
            return chain[::-1]
        done.add(u)
        for v, w in adjacency.get(u, ()):
            if d + w < dist.get(v, math.inf):
                dist[v], prev[v] = d + w, u
                heapq.heappush(heap, (d + w, v))
    return None


# ----- OMPL space helpers ---------------------------------------------------------
def _validator_class() -> type:
    """The Python MotionValidator: checkMotion delegates to a function of two states.

    Made here, not at import, so that importing this module does not import
    OMPL. It must not hold the SpaceInformation: that would make a reference
    cycle through C++ that Python cannot collect (nanobind reports it at exit).
    """
    from ompl import base as ob

    class _MotionValidator(ob.MotionValidator):
        def __init__(self, si: Any, fn: Callable[[Any, Any], bool]) -> None:
            super().__init__(si)
            self._fn = fn

        def checkMotion(self, a: Any, b: Any) -> bool:
            return bool(self._fn(a, b))

    return _MotionValidator


def _space_information(problem: Problem, setup: _Setup, edges: EdgeChecks) -> _Space:
    """The SpaceInformation with its validity checker and motion validator."""
    from ompl import base as ob

    if setup.chart is None:
        space, to_pose, set_state = _make_space(problem, setup)
        to_chart = to_pose

        def valid(state: Any) -> bool:
            pose = to_pose(state)
            if abs(pose[2]) > edges.theta_max:
                return False
            return edges.state_free(pose)
    else:
        space, to_pose, set_state, to_chart = _chart_space(problem, setup)
        offset = problem.scene.heading_offset

        def valid(state: Any) -> bool:
            pose = to_pose(state)
            if offset(np.array(pose))[0] > edges.theta_max:
                return False
            return edges.state_free(pose)

    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(valid)
    rs_helper = None
    if setup.space == "reeds-shepp":
        # A second Reeds-Shepp space for interpolation and distances in the
        # validator: one that the validator may hold without holding si.
        helper_space = ob.ReedsSheppStateSpace(setup.radius)
        helper_si = ob.SpaceInformation(helper_space)
        rs_helper = _RSHelper(helper_space, *(helper_si.allocState() for _ in range(3)))
        motion = _rs_motion(rs_helper, to_pose, setup.radius, edges)
    else:
        free = edges.tracked_free if setup.space == "tracked" else edges.line_free

        identity = to_chart is to_pose

        def motion(a: Any, b: Any) -> bool:
            # The repeat guard, the goal ray and the lenient sub-motions live in
            # the space's (chart) coordinates, the collision and heading checks
            # in the world poses of the two states.
            ca, cb = np.array(to_chart(a)), np.array(to_chart(b))
            if edges.spinning(ca, cb) or edges.on_goal_ray(ca, cb):
                return False
            pa, pb = (ca, cb) if identity else (np.array(to_pose(a)), np.array(to_pose(b)))
            if free(pa, pb):
                if edges.lenient:
                    edges.accepted(ca, cb, poses=None if identity else (pa, pb))
                return True
            return edges.lenient and edges.sub_motion(ca, cb)

    si.setMotionValidator(_validator_class()(si, motion))
    extent = space.getMaximumExtent()
    si.setStateValidityCheckingResolution(min(0.01, problem.validate_step / extent))
    si.setup()
    return _Space(si, to_pose, set_state, motion, rs_helper, to_chart)


class _RSHelper(NamedTuple):
    """A Reeds-Shepp space apart from the plan's SpaceInformation, and scratch states."""

    space: Any
    scratch: Any
    p: Any
    q: Any


def _rs_motion(
    rs: _RSHelper, to_pose: Callable, radius: float, edges: EdgeChecks
) -> Callable[[Any, Any], bool]:
    """The validator's test of a Reeds-Shepp curve between two states."""
    helper_space, scratch = rs.space, rs.scratch

    def motion(a: Any, b: Any) -> bool:
        pa, pb = np.array(to_pose(a)), np.array(to_pose(b))
        if edges.spinning(pa, pb) or edges.on_goal_ray(pa, pb):
            return False
        length = helper_space.distance(a, b)

        def poses_at(s: np.ndarray) -> np.ndarray:
            out = np.empty((len(s), 3))
            for i, arc in enumerate(s.tolist()):
                helper_space.interpolate(a, b, min(1.0, arc / length), scratch)
                out[i] = to_pose(scratch)
            return out

        return edges.curve_free(length, radius, poses_at)

    return motion


def _goal_ray_test(
    problem: Problem, setup: _Setup, rs: _RSHelper | None
) -> Callable[[np.ndarray, np.ndarray], bool]:
    """Whether a motion a -> b runs into the goal from a state on a shortest start-goal path.

    In the space's own distance d: b is the goal and d(g, a) + d(a, s) =
    d(g, s), up to a relative 1e-9. The straight (or Reeds-Shepp) connection
    from the goal towards the start makes such motions; see OmplAORRTC.
    """
    start, goal = np.asarray(problem.start, float), np.asarray(problem.goal, float)
    if setup.chart is not None:  # the space's distance is the chart's
        start, goal = np.asarray(setup.chart.start), np.asarray(setup.chart.goal)
    if rs is None:
        weight = np.array([setup.lateral_scale, 1.0, setup.yaw_scale])

        def dist(p: np.ndarray, q: np.ndarray) -> float:
            return float(np.linalg.norm((q - p) * weight))
    else:

        def dist(p: np.ndarray, q: np.ndarray) -> float:
            for state, pose in ((rs.p, p), (rs.q, q)):
                state.setX(float(pose[0]))
                state.setY(float(pose[1]))
                state.setYaw(float(wrap(pose[2] + _QUARTER)))
            return float(rs.space.distance(rs.p, rs.q))

    whole = dist(goal, start)
    tol = _RAY_TOL * max(whole, 1.0)

    def on_ray(a: np.ndarray, b: np.ndarray) -> bool:
        if dist(b, goal) > tol:
            return False
        return dist(goal, a) + dist(a, start) <= whole + tol

    return on_ray


def _problem_definition(
    sp: _Space, problem: Problem, factor: float, stats: dict[str, Any]
) -> tuple[Any, float]:
    """The ProblemDefinition (start, goal, path-length objective) and its cost threshold."""
    from ompl import base as ob

    si = sp.si
    start, goal = si.allocState(), si.allocState()
    sp.set_state(start, problem.start)
    sp.set_state(goal, problem.goal)
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal, 1e-9 * si.getMaximumExtent())
    objective = ob.PathLengthOptimizationObjective(si)
    straight = si.distance(start, goal)
    threshold = factor * straight if factor > 0 else 0.0
    if threshold > 0:
        objective.setCostThreshold(ob.Cost(threshold))
    pdef.setOptimizationObjective(objective)
    stats["cost_threshold"] = threshold
    stats["straight_cost"] = straight
    return pdef, threshold


def x_bounds(problem: Problem) -> tuple[float, float]:
    """The lateral range of poses whose footprint fits between the walls at some heading.

    At heading theta the outline reaches L(theta) towards the left wall and
    R(theta) towards the right one; a free pose has -W/2 + L < x < W/2 - R, so
    x lies in [-W/2 + min L, W/2 - min R] over |theta| <= theta_max. The
    minima come from a fine grid of headings, widened by the most the extents
    can change between grid points (reach x grid step), so no free pose is
    left out. Samples outside this band would all be invalid.
    """
    return lateral_band(problem.scene.footprint, problem.theta_max, problem.scene.tunnel.width / 2)


def lateral_band(fp: Any, theta_max: float, half: float) -> tuple[float, float]:
    """x_bounds() for walls at -half and +half and headings within +-theta_max of the axis.

    x is the offset to the right of the machine's facing (the world x of a
    corridor facing +y).
    """
    theta = np.linspace(-theta_max, theta_max, 721)
    fwd, left = fp.key_points[:, 0], fp.key_points[:, 1]
    x_off = -np.sin(theta)[:, None] * fwd - np.cos(theta)[:, None] * left  # (T, 9)
    slack = fp.reach * (theta[1] - theta[0])
    lo = -half + float((-x_off).max(axis=1).min()) - slack
    hi = half - float(x_off.max(axis=1).min()) + slack
    if lo >= hi:  # the machine does not fit: the start check refuses the query
        return -half, half
    return max(lo, -half), min(hi, half)


def _make_space(problem: Problem, setup: _Setup) -> tuple[Any, Callable, Callable]:
    """The OMPL state space of a version-1 corridor with its bounds, and state <-> pose
    converters (real tunnels: _chart_space).

    x is bounded by x_bounds() (where the footprint fits between the walls),
    y by the scenario's planning range, theta by the heading limit.
    """
    from ompl import base as ob

    x_lo, x_hi = x_bounds(problem)
    lo, hi = problem.scene.tunnel.y_range
    if setup.space == "reeds-shepp":
        space = ob.ReedsSheppStateSpace(setup.radius)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, x_lo)
        bounds.setHigh(0, x_hi)
        bounds.setLow(1, lo)
        bounds.setHigh(1, hi)
        space.setBounds(bounds)

        # OMPL's yaw is the heading from +x; ours is from +y (forward = -sin, cos).
        def to_pose(s: Any) -> tuple[float, float, float]:
            return (s.getX(), s.getY(), float(wrap(s.getYaw() - _QUARTER)))

        def set_state(s: Any, pose: tuple[float, float, float]) -> None:
            s.setX(float(pose[0]))
            s.setY(float(pose[1]))
            s.setYaw(float(wrap(pose[2] + _QUARTER)))

        return space, to_pose, set_state
    k, scale = setup.lateral_scale, setup.yaw_scale
    yaw = problem.theta_max * scale
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i, (low, high) in enumerate(((k * x_lo, k * x_hi), (lo, hi), (-yaw, yaw))):
        bounds.setLow(i, low)
        bounds.setHigh(i, high)
    space.setBounds(bounds)

    def to_pose_rv(s: Any) -> tuple[float, float, float]:
        return (s[0] / k, s[1], s[2] / scale)

    def set_state_rv(s: Any, pose: tuple[float, float, float]) -> None:
        s[0] = float(pose[0]) * k
        s[1] = float(pose[1])
        s[2] = float(pose[2]) * scale

    return space, to_pose_rv, set_state_rv


def _chart_space(problem: Problem, setup: _Setup) -> tuple[Any, Callable, Callable, Callable]:
    """The RealVectorStateSpace(3) over the route chart, and its converters.

    A state holds (lateral_scale u, s, yaw_scale v) of chart coordinates (u,
    s, v), so that the space's distance measures lateral steps and heading
    changes as the corridor's space does. The start and goal states map to
    the query's poses exactly (pinned), every other state through
    RouteChart.world().
    """
    from ompl import base as ob

    chart = setup.chart
    k, scale = setup.lateral_scale, setup.yaw_scale
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i, f in enumerate((k, 1.0, scale)):
        bounds.setLow(i, chart.lower[i] * f)
        bounds.setHigh(i, chart.upper[i] * f)
    space.setBounds(bounds)
    pinned: dict[tuple[float, ...], tuple[float, float, float]] = {}
    raw_of: dict[tuple[float, ...], tuple[float, float, float]] = {}
    for c, pose in ((chart.start, problem.start), (chart.goal, problem.goal)):
        raw = (float(c[0]) * k, float(c[1]), float(c[2]) * scale)
        pose = tuple(float(x) for x in pose)
        pinned[raw], raw_of[pose] = pose, raw

    def to_chart(s: Any) -> tuple[float, float, float]:
        return (s[0] / k, s[1], s[2] / scale)

    def to_pose(s: Any) -> tuple[float, float, float]:
        pose = pinned.get((s[0], s[1], s[2]))
        return pose if pose is not None else chart.world(to_chart(s))

    def set_state(s: Any, pose: tuple[float, float, float]) -> None:
        raw = raw_of.get(tuple(float(x) for x in pose))
        if raw is None:
            centre = chart.frame.point(chart.knots, np.zeros_like(chart.knots))
            near = float(chart.knots[np.argmin(np.hypot(*(centre - pose[:2]).T))])
            c = chart.coordinates(np.asarray(pose, dtype=float), near)
            raw = (c[0] * k, c[1], c[2] * scale)
        s[0], s[1], s[2] = raw

    return space, to_pose, set_state, to_chart


def _simplify(path: Any, si: Any, edges: EdgeChecks, seconds: float) -> None:
    """Shorten and smooth path in place with OMPL's PathSimplifier, for at most seconds.

    The steps of PathSimplifier.simplify (shortcuts, B-spline smoothing, vertex
    reduction and collapsing), called from here so that the deadline can stop a
    step midway: past it every motion is refused, which each step takes as
    "leave the path as it is". simplify() itself looks at its deadline only
    between steps (one step can take longer than the whole cap), and its final
    checkAndRepair() would overwrite states with unchecked samples if a check
    were refused.
    """
    from ompl import geometric as og

    simplifier = og.PathSimplifier(si)
    edges.refuse_after = time.perf_counter() + seconds
    try:
        for _ in range(_SIMPLIFY_ROUNDS):
            for _ in range(6):
                if not simplifier.partialShortcutPath(path) or edges.refusing():
                    break
            simplifier.smoothBSpline(path, 3, path.length() / 100.0)
            more = simplifier.reduceVertices(path)
            simplifier.collapseCloseVertices(path)
            for _ in range(5):
                if not more:
                    break
                more = simplifier.reduceVertices(path)
            if not more or edges.refusing():
                break
    finally:
        edges.refuse_after = math.inf


class _Returned(NamedTuple):
    dense: np.ndarray  # the returned path
    corners: np.ndarray  # the poses the validator checked (before subdivision)
    subdivided: bool  # dense subdivides corners linearly (the same motion)


def _returned_poses(
    chosen: _Chosen, sp: _Space, problem: Problem, setup: _Setup, run: OmplRun
) -> _Returned:
    """The poses of the checked solution, as the validator accepted its motions.

    tracked: the turn-drive-turn poses of every motion; se2: the waypoints;
    both subdivided linearly (the same motion) to interpolate_step.
    reeds-shepp: poses along the curves.
    """
    edges = run.edges
    waypoints = chosen.waypoints
    run.stats["waypoints"] = len(waypoints)
    if setup.space == "reeds-shepp":
        run.stats["turn_radius_m"] = setup.radius
        dense = _rs_interpolate(chosen.path, sp.rs_helper, sp.to_pose, setup, edges)
        dense[0], dense[-1] = problem.start, problem.goal
        return _Returned(dense, waypoints, False)
    corners = waypoints
    if setup.space == "tracked" and edges.offsets is not None:
        corners = tracked_path(
            waypoints, edges.theta_max, edges.reverse, edges.still, edges.motion_poses
        )
        run.stats["turn_drive_turn_poses"] = len(corners)
    elif setup.space == "tracked":
        corners = tracked_path(waypoints, edges.theta_max, edges.reverse, edges.still)
        run.stats["turn_drive_turn_poses"] = len(corners)
    corners[0], corners[-1] = problem.start, problem.goal
    dense = densify(corners, edges.reach, setup.interpolate_step)
    return _Returned(dense, corners, True)


def _finish(returned: _Returned, edges: EdgeChecks) -> tuple[Status, np.ndarray | None, str]:
    """The returned path, checked where its construction does not prove it valid.

    The motions have just been checked. Certified motions keep a margin of
    clearance that covers the linear subdivision and the chords of
    Reeds-Shepp curves; sampled ones were checked at the very poses the
    validator densifies the corners to, so a subdivided path is re-checked
    and the corners themselves are the fallback.
    """
    dense = returned.dense
    if edges.certified:
        return Status.SOLVED, dense, ""
    if bool(edges.checker.motions_free(dense[:-1], dense[1:], edges.step).all()):
        return Status.SOLVED, dense, ""
    if returned.subdivided:
        return Status.SOLVED, returned.corners, "subdivided path failed its check; the corners"
    return Status.FAILED, None, "the interpolated Reeds-Shepp path failed its check"


def _rs_interpolate(
    path: Any, rs_helper: Any, to_pose: Callable, setup: _Setup, edges: EdgeChecks
) -> np.ndarray:
    """Poses along the path's Reeds-Shepp curves, close enough for their chords.

    Between two poses ds apart on a curve of radius R, a chord pose differs from
    the curve pose by at most ds^2 / (8 R) in position and ds / (2 R) in heading,
    so the outline moves at most ds^2 / (8 R) + reach ds / (2 R); the spacing
    keeps that below the margin that certified motions keep free around the
    curve, and the outline's step below interpolate_step. A chord slips by
    ds / (2 R) against the machine's axis, under a degree at this spacing.
    """
    space, scratch = rs_helper.space, rs_helper.scratch
    r = setup.radius
    ds = setup.interpolate_step / (1.0 + edges.reach / r)
    if edges.certified:
        ds = min(ds, edges.margin * r / (edges.reach + 0.25 * edges.margin))
    states = path.getStates()
    out = [to_pose(states[0])]
    for a, b in itertools.pairwise(states):
        n = max(1, math.ceil(space.distance(a, b) / ds))
        for i in range(1, n + 1):
            space.interpolate(a, b, i / n, scratch)
            out.append(to_pose(scratch))
    return np.array(out, dtype=float)


# ----- the six registered planners ------------------------------------------------
@register("ompl-rrtstar")
class OmplRRTstar(OmplPlanner):
    """OMPL RRT* (asymptotically optimal tree), stops at a cost threshold.

    Defaults: budget 2.5 s (a single tree reaches the lab's goal slowest of
    the six: 1 of 10 lab runs missed it at 1.5 s on a loaded machine),
    cost_threshold_factor 1.1, range_m 0 (OMPL's); the other parameters are
    those of OmplParams.
    """

    ompl_class = "RRTstar"
    default_budget_s = 2.5

    @dataclass(frozen=True)
    class Params(OmplOptimizingTreeParams):
        cost_threshold_factor: float = 1.1


@register("ompl-rrtconnect")
class OmplRRTConnect(OmplPlanner):
    """OMPL RRT-Connect (bidirectional tree), stops at its first solution.

    Defaults: budget 2 s, range_m 0 (OMPL's); the other parameters are those of
    OmplParams. Not optimizing: cost_threshold_factor does not apply.
    """

    ompl_class = "RRTConnect"
    default_budget_s = 2.0

    @dataclass(frozen=True)
    class Params(OmplTreeParams):
        pass


@register("ompl-bitstar")
class OmplBITstar(OmplPlanner):
    """OMPL BIT* (batch informed trees), stops at a cost threshold.

    Defaults: budget 2 s, cost_threshold_factor 1.1; OMPL's batch settings;
    the other parameters are those of OmplParams.
    """

    ompl_class = "BITstar"
    default_budget_s = 2.0

    def expansions(self, planner: Any, si: Any, edges: EdgeChecks) -> int:
        """BIT*'s iterations: its getPlannerData leaks the SpaceInformation in OMPL
        2.0.1 (a C++ reference cycle that nanobind reports at exit)."""
        return int(planner.numIterations())

    @dataclass(frozen=True)
    class Params(OmplOptimizingParams):
        cost_threshold_factor: float = 1.1


@register("ompl-prmstar")
class OmplPRMstar(OmplPlanner):
    """OMPL PRM* (asymptotically optimal roadmap), stops at a cost threshold.

    Defaults: budget 3 s (it is the slowest of the six to a first solution
    among obstacles), cost_threshold_factor 1.1; the other parameters are
    those of OmplParams. The roadmap is undirected: it assumes that a motion
    can be driven both ways, which holds while the motion model allows
    reversing (without it, the re-check of the solution in its own direction
    rejects a path that needs a motion backwards).
    """

    ompl_class = "PRMstar"
    default_budget_s = 3.0

    @dataclass(frozen=True)
    class Params(OmplOptimizingParams):
        cost_threshold_factor: float = 1.1


@register("ompl-informedrrtstar")
class OmplInformedRRTstar(OmplPlanner):
    """OMPL Informed RRT* (RRT* with informed sampling), stops at a cost threshold.

    Defaults: budget 2.5 s (as RRT*), cost_threshold_factor 1.1, range_m 0
    (OMPL's); the other parameters are those of OmplParams.
    """

    ompl_class = "InformedRRTstar"
    default_budget_s = 2.5

    @dataclass(frozen=True)
    class Params(OmplOptimizingTreeParams):
        cost_threshold_factor: float = 1.1


@register("ompl-aorrtc")
class OmplAORRTC(OmplPlanner):
    """OMPL AORRTC (asymptotically optimal RRT-Connect), stops at a cost threshold.

    Defaults: budget 1.5 s (a quarter of it kept back, because AORRTC
    simplifies each new solution at least once even past its deadline),
    cost_threshold_factor 1.1 (applied by a termination condition: AORRTC
    overwrites the objective's threshold), range_m 0 (OMPL's); the other
    parameters are those of OmplParams. expansions counts the states it
    checked: AORRTC exposes no planner data.

    AORRTC always runs. OMPL 2.0.1's AORRTC opens every search with a
    connect from the goal tree towards the start, and when that connect
    reaches the start it builds the path from the goal to itself (zero
    length, INVALID_GOAL). During solve() the validator therefore refuses
    motions into the goal from a state on a shortest start-goal path (the
    straight line, or the Reeds-Shepp curve): that connect is trapped at its
    first step and the search goes on as usual (stats["goal_ray_refusals"]
    counts them). A sampled state lies on that path with probability zero,
    so no other motion is refused; the straight start-goal motion itself
    can still be reached by the simplification after solve(), where the
    refusal is off. Its connect step can also loop forever once its best cost
    equals the start-goal distance; EdgeChecks.spinning() ends that loop
    (stats["repeat_refusals"]).
    """

    ompl_class = "AORRTC"
    default_budget_s = 1.5
    # AORRTC simplifies every new solution with atLeastOnce = true, so one full
    # simplification can run after its deadline.
    overrun_fraction = 0.25
    refuse_goal_ray = True
    simplifies_in_solve = True

    def expansions(self, planner: Any, si: Any, edges: EdgeChecks) -> int:
        """States AORRTC generated and checked: it exposes no planner data."""
        return edges.state_checks

    @dataclass(frozen=True)
    class Params(OmplOptimizingTreeParams):
        cost_threshold_factor: float = 1.1
