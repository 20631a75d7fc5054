"""Six OMPL planners behind the tunnelbench planner contract.

ompl-rrtstar, ompl-rrtconnect, ompl-bitstar, ompl-prmstar,
ompl-informedrrtstar and ompl-aorrtc share one implementation
(OmplPlanner); each subclass only names its OMPL class and its defaults.

The configuration space. By default ("bounded-se2") a RealVectorStateSpace(3)
over (x, y, yaw_scale_m * theta): x between the walls, y in the planning
range, theta in [-theta_max, theta_max]. Scaling theta by a length (by
default the footprint's reach) makes the space's Euclidean distance a
measure of how far the outline moves, so OMPL's path-length objective trades
metres against rotation the way the machine's outline does. Linear
interpolation in this space is the motion the validator assumes between two
poses. Option "reeds-shepp": ReedsSheppStateSpace(turning_radius_m), the
heading limit enforced by the validity checks.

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
  clearance above m, which is what makes the densified validation of the
  interpolated path pass wherever its poses are placed.
* "sampled": the edge's poses spaced so that no outline point moves more than
  problem.validate_step, checked in one batched call; the same poses that
  the validator checks along each raw segment. The default with
  collision = "predictor", whose batched risk is cheap.

Randomness. OMPL has one random generator per process that accepts its seed
only before the first planner or sampler exists. The first plan() in a
process seeds it with the problem's seed; later plans continue that stream
and report stats["seeded"] = False (run seeded OMPL plans in fresh
processes). OMPL's console output is switched off for every plan.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from tunnelbench.geometry import Scene, densify, wrap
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

SPACES = ("bounded-se2", "reeds-shepp")
COLLISION_MODELS = ("exact", "predictor")
MOTION_CHECKS = ("auto", "certified", "sampled")

_QUARTER = math.pi / 2
_BUBBLE = 0.95  # share of two clearance bubbles that may be needed to cover their gap
_MAX_ROUNDS = 40  # halvings of an uncovered stretch before a motion counts as blocked
_RS_HEADING_STEP = math.radians(0.5)  # heading change between heading samples on an RS curve
_POST_FRACTION = 0.05  # share of the budget kept for re-checks and interpolation at the end
_POST_S = 0.02  # and a fixed part of that
_SIMPLIFY_ROUNDS = 3  # rounds of shortcut / smooth / reduce in _simplify
_MAX_CACHE = 200_000  # motion results remembered per plan
_SPACING = 0.05  # first clearance samples along a motion, as a share of the machine length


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
@dataclass(frozen=True)
class OmplParams:
    """Parameters common to every OMPL planner (the defaults in brackets).

    space ["bounded-se2"]: "bounded-se2" (x, y, scaled theta, linear motions) or
        "reeds-shepp" (Reeds-Shepp curves, heading limit in the checks).
    collision ["exact"]: "exact" (python-fcl) or "predictor" (risk > T).
    motion_check ["auto"]: "certified" (clearance walk, exact only), "sampled"
        (batched poses at validate_step) or "auto" (certified for exact,
        sampled for predictor).
    yaw_scale_m [0]: metres per radian of heading in the bounded-se2 distance;
        0 means the footprint's reach.
    turning_radius_m [0]: Reeds-Shepp turning radius; 0 means half the
        machine's length.
    simplify [true]: run OMPL's PathSimplifier on the solution.
    simplify_time_s [0.5]: most time the simplifier may take (it also stays
        within the budget).
    interpolate_step [0]: most an outline point moves between consecutive
        poses of the returned path (m); 0 means 1% of the machine's length.
    """

    space: str = "bounded-se2"
    collision: str = "exact"
    motion_check: str = "auto"
    yaw_scale_m: float = 0.0
    turning_radius_m: float = 0.0
    simplify: bool = True
    simplify_time_s: float = 0.5
    interpolate_step: float = 0.0

    def check(self) -> str:
        if self.space not in SPACES:
            return f"space must be one of {', '.join(SPACES)} (got {self.space!r})"
        if self.collision not in COLLISION_MODELS:
            return (
                f"collision must be one of {', '.join(COLLISION_MODELS)} (got {self.collision!r})"
            )
        if self.motion_check not in MOTION_CHECKS:
            choices = ", ".join(MOTION_CHECKS)
            return f"motion_check must be one of {choices} (got {self.motion_check!r})"
        if self.motion_check == "certified" and self.collision != "exact":
            return "motion_check = 'certified' needs collision = 'exact' (it uses clearances)"
        for name in ("yaw_scale_m", "turning_radius_m", "simplify_time_s", "interpolate_step"):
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


# ----- edge checks in Python (no OMPL objects) ----------------------------------
@dataclass
class _Geometry:
    """What the checks need to know about one problem, in plain Python."""

    scene: Scene
    checker: CollisionChecker
    certified: bool
    reach: float
    theta_max: float
    step: float  # validate_step: most an outline point moves between sampled poses
    margin: float  # certified motions keep every pose's clearance above this
    spacing: float  # first spacing of clearance samples along a certified motion (m)
    clearance_queries: int = 0
    motion_checks: int = 0
    state_checks: int = 0
    refuse_after: float = math.inf  # perf_counter() time after which motions are refused
    refused: int = 0
    _motions: dict[tuple[tuple[float, ...], tuple[float, ...]], bool] = field(default_factory=dict)

    def clearances(self, poses: np.ndarray) -> np.ndarray:
        self.clearance_queries += len(poses)
        return self.scene.clearance(poses)

    def state_free(self, pose: tuple[float, float, float]) -> bool:
        self.state_checks += 1
        return not bool(self.checker.blocked(np.array(pose))[0])

    def refusing(self) -> bool:
        """True past refuse_after: the motion is then reported blocked, unchecked."""
        if self.refuse_after < math.inf and time.perf_counter() > self.refuse_after:
            self.refused += 1
            return True
        return False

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
        c = self.clearances(poses_at(s))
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

    def line_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight (linearly interpolated) motion a -> b is free."""
        self.motion_checks += 1
        ka, kb = tuple(a.tolist()), tuple(b.tolist())
        key = (ka, kb) if ka <= kb else (kb, ka)
        known = self._motions.get(key)
        if known is not None:
            return known
        if self.refusing():
            return False
        if self.certified:
            d = b - a
            d[2] = wrap(d[2])
            move = math.hypot(d[0], d[1]) + self.reach * abs(d[2])
            scale = 1.0 / move if move > 0 else 0.0
            free = self.certify(lambda s: a + (s * scale)[:, None] * d, move, 1.0)
        else:
            free = bool(self.checker.motions_free(a, b, self.step)[0])
        if len(self._motions) >= _MAX_CACHE:
            self._motions.clear()
        self._motions[key] = free
        return free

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


class _MotionValidator(ob.MotionValidator):
    """Delegates checkMotion to a Python function of two OMPL states.

    It must not hold the SpaceInformation: that would make a reference cycle
    through C++ that Python cannot collect (nanobind reports it at exit).
    """

    def __init__(self, si: ob.SpaceInformation, fn: Callable[[Any, Any], bool]) -> None:
        super().__init__(si)
        self._fn = fn

    def checkMotion(self, a: Any, b: Any) -> bool:
        return bool(self._fn(a, b))


# ----- the shared implementation ------------------------------------------------
@dataclass(frozen=True)
class _Setup:
    """Per-problem constants derived from the parameters."""

    space: str
    yaw_scale: float
    radius: float
    interpolate_step: float
    budget_s: float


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

    Params = OmplParams

    # --- hooks ---------------------------------------------------------------
    def configure(self, planner: Any) -> None:
        """Apply planner-specific parameters to the OMPL planner object."""
        range_m = getattr(self.params, "range_m", 0.0)
        if range_m > 0:
            planner.setRange(range_m)

    def cost_factor(self) -> float:
        return getattr(self.params, "cost_threshold_factor", 0.0)

    def expansions(self, planner: Any, si: Any, geo: _Geometry) -> int:
        """Vertices (tree nodes or milestones) in the planner's data."""
        data = ob.PlannerData(si)
        planner.getPlannerData(data)
        return int(data.numVertices())

    # --- plan ------------------------------------------------------------------
    def plan(self, problem: Problem) -> PlanResult:
        deadline = Deadline(problem.time_budget_s)
        ou.setLogLevel(ou.LOG_NONE)
        p = self.params
        scene = problem.scene
        fp = scene.footprint
        checker = CollisionChecker(scene, p.collision)
        stats: dict[str, Any] = {
            "expansions": 0,
            "collision_checks": 0,
            "search_time_s": 0.0,
            "smoothing_time_s": 0.0,
            "seeded": False,
            "ompl_seed": ompl_seed(problem.seed),
        }
        notes: list[str] = []
        certified = p.motion_check == "certified" or (
            p.motion_check == "auto" and p.collision == "exact"
        )
        geo = _Geometry(
            scene=scene,
            checker=checker,
            certified=certified,
            reach=fp.reach,
            theta_max=problem.theta_max,
            step=problem.validate_step,
            margin=problem.validate_step / 2,
            spacing=_SPACING * fp.length,
        )

        def done(status: Status, path: np.ndarray | None, message: str = "") -> PlanResult:
            stats["collision_checks"] = checker.checks + geo.clearance_queries
            stats["clearance_queries"] = geo.clearance_queries
            stats["motion_checks"] = geo.motion_checks
            stats["state_checks"] = geo.state_checks
            text = "; ".join([m for m in (message, *notes) if m])
            return PlanResult(status, path, dict(stats), text)

        refused = check_start_goal(problem, checker)
        if refused:
            return done(refused.status, None, refused.message)
        outside = _outside(problem)
        if outside:
            return done(Status.INVALID_QUERY, None, outside)
        # Seeded here, after the cheap checks and before any OMPL planner exists.
        stats["seeded"], note = seed_process(problem.seed)
        if note:
            notes.append(note)
        if certified:
            ends = geo.clearances(np.array([problem.start, problem.goal]))
            geo.margin = min(geo.margin, float(ends.min()) / 2.5)
        setup = _Setup(
            space=p.space,
            yaw_scale=p.yaw_scale_m or fp.reach,
            radius=p.turning_radius_m or fp.length / 2,
            interpolate_step=p.interpolate_step or 0.01 * fp.length,
            budget_s=problem.time_budget_s,
        )
        stats["margin_m"] = geo.margin if certified else 0.0
        status, path, message = self._solve(problem, setup, geo, deadline, stats)
        return done(status, path, message)

    def _solve(
        self,
        problem: Problem,
        setup: _Setup,
        geo: _Geometry,
        deadline: Deadline,
        stats: dict[str, Any],
    ) -> tuple[Status, np.ndarray | None, str]:
        """Everything that touches OMPL objects; they all die when this returns."""
        p = self.params
        rs = setup.space == "reeds-shepp"
        space, to_pose, set_state = _make_space(problem, setup)
        si = ob.SpaceInformation(space)

        def valid(state: Any) -> bool:
            pose = to_pose(state)
            if abs(pose[2]) > geo.theta_max:
                return False
            return geo.state_free(pose)

        si.setStateValidityChecker(valid)
        if rs:
            helper_space = ob.ReedsSheppStateSpace(setup.radius)
            helper_si = ob.SpaceInformation(helper_space)
            scratch = helper_si.allocState()

            def motion(a: Any, b: Any) -> bool:
                length = helper_space.distance(a, b)

                def poses_at(s: np.ndarray) -> np.ndarray:
                    out = np.empty((len(s), 3))
                    for i, arc in enumerate(s.tolist()):
                        helper_space.interpolate(a, b, min(1.0, arc / length), scratch)
                        out[i] = to_pose(scratch)
                    return out

                return geo.curve_free(length, setup.radius, poses_at)
        else:

            def motion(a: Any, b: Any) -> bool:
                return geo.line_free(np.array(to_pose(a)), np.array(to_pose(b)))

        si.setMotionValidator(_MotionValidator(si, motion))
        extent = space.getMaximumExtent()
        si.setStateValidityCheckingResolution(min(0.01, problem.validate_step / extent))
        si.setup()

        start, goal = si.allocState(), si.allocState()
        set_state(start, problem.start)
        set_state(goal, problem.goal)
        pdef = ob.ProblemDefinition(si)
        pdef.setStartAndGoalStates(start, goal, 1e-9 * extent)
        objective = ob.PathLengthOptimizationObjective(si)
        straight = si.distance(start, goal)
        factor = self.cost_factor()
        threshold = factor * straight if factor > 0 else 0.0
        if threshold > 0:
            objective.setCostThreshold(ob.Cost(threshold))
        pdef.setOptimizationObjective(objective)
        stats["cost_threshold"] = threshold
        stats["straight_cost"] = straight

        # Kept back from solve(): the simplification of an optimizing planner's
        # path (RRT-Connect stops at its first path, so it may search on and
        # leave the simplifier whatever remains), or (when longer) what the OMPL
        # planner itself may run past its termination condition.
        optimizing = hasattr(p, "cost_threshold_factor")
        simplify_s = min(p.simplify_time_s, 0.25 * setup.budget_s) if p.simplify else 0.0
        simplify_s = simplify_s if optimizing else 0.0
        reserve = max(simplify_s, self.overrun_fraction * setup.budget_s) + _post_s(setup.budget_s)
        t0 = time.perf_counter()
        planner = None
        if self.ompl_class == "AORRTC" and si.checkMotion(start, goal):
            # AORRTC 2.0.1 returns INVALID_GOAL with a zero-length path whenever
            # the straight start-goal motion is free (its first connect joins the
            # goal tree to itself); that motion is then the optimum, so take it.
            pdef.addSolutionPath(og.PathGeometric(si, start, goal), False, 0.0, "straight-line")
            stats["shortcut"] = "straight-line"
            status_text, exact = "Exact solution", True
        else:
            planner = getattr(og, self.ompl_class)(si)
            self.configure(planner)
            planner.setProblemDefinition(pdef)
            planner.setup()
            solve_s = deadline.remaining() - reserve
            if solve_s <= 0:
                status_text, exact = "no time left to solve", False
            else:
                ptc = ob.timedPlannerTerminationCondition(solve_s)
                if self.ompl_class == "AORRTC" and threshold > 0:
                    # AORRTC overwrites the objective's threshold with its own
                    # best cost, so stop it from outside.
                    def good_enough() -> bool:
                        return (
                            pdef.hasExactSolution() and pdef.getSolutionPath().length() <= threshold
                        )

                    ptc = ob.plannerOrTerminationCondition(
                        ptc, ob.PlannerTerminationCondition(good_enough)
                    )
                result = planner.solve(ptc)
                del ptc
                status_text = result.asString()
                exact = result == ob.PlannerStatus.EXACT_SOLUTION and pdef.hasExactSolution()
            stats["expansions"] = self.expansions(planner, si, geo)
            if hasattr(planner, "numIterations"):
                stats["iterations"] = planner.numIterations()
        stats["search_time_s"] = time.perf_counter() - t0
        stats["planner_status"] = status_text
        stats["approximate"] = bool(not exact and pdef.hasApproximateSolution())
        if not exact:
            timed_out = status_text in ("Timeout", "Approximate solution") or (
                deadline.remaining() <= reserve + 1e-3
            )
            status = Status.TIMEOUT if timed_out else Status.FAILED
            return status, None, f"OMPL: {status_text} (no exact solution)"

        raw_path = og.PathGeometric(pdef.getSolutionPath())
        stats["solution_cost"] = raw_path.length()
        stats["raw_waypoints"] = raw_path.getStateCount()
        candidates = [("raw", raw_path)]
        t1 = time.perf_counter()
        if p.simplify and raw_path.getStateCount() > 2:
            cap = min(p.simplify_time_s, deadline.remaining() - _post_s(setup.budget_s))
            if cap > 0:
                path = og.PathGeometric(raw_path)
                _simplify(path, si, geo, cap)
                candidates.insert(0, ("simplified", path))
        stats["smoothing_time_s"] = time.perf_counter() - t1
        stats["refused_motions"] = geo.refused
        # Re-check the chosen path's motions: OMPL's checkAndRepair (inside the
        # simplifiers) overwrites states with unchecked samples when a repair
        # fails, so a path is trusted only after this.
        checked = (
            (label, path)
            for label, path in candidates
            if all(motion(a, b) for a, b in itertools.pairwise(path.getStates()))
        )
        chosen = next(checked, None)
        if chosen is None:
            return Status.FAILED, None, "the solution path failed its re-check"
        label, path = chosen
        stats["returned"] = label
        stats["simplified_cost"] = path.length()
        waypoints = _waypoints(path, to_pose)
        stats["waypoints"] = len(waypoints)
        if rs:
            dense = _rs_interpolate(path, helper_space, scratch, to_pose, setup, geo)
        else:
            dense = densify(waypoints, geo.reach, setup.interpolate_step)
        dense[0] = problem.start
        dense[-1] = problem.goal
        return self._finish(dense, waypoints, rs, geo)

    def _finish(
        self, dense: np.ndarray, waypoints: np.ndarray, rs: bool, geo: _Geometry
    ) -> tuple[Status, np.ndarray | None, str]:
        """The returned path, checked where its construction does not prove it valid.

        The waypoints' motions have just been checked. Certified motions keep a
        margin of clearance that covers the linear subdivision and the chords of
        Reeds-Shepp curves; sampled ones were checked at the very poses the
        validator densifies the waypoints to, so a subdivided path is re-checked
        and the waypoints themselves are the fallback.
        """
        if geo.certified:
            return Status.SOLVED, dense, ""
        if bool(geo.checker.motions_free(dense[:-1], dense[1:], geo.step).all()):
            return Status.SOLVED, dense, ""
        if not rs:
            return Status.SOLVED, waypoints, "interpolated path failed its check; raw waypoints"
        return Status.FAILED, None, "the interpolated Reeds-Shepp path failed its check"


# ----- OMPL space helpers ---------------------------------------------------------
def _post_s(budget_s: float) -> float:
    """Time kept for the final re-check and interpolation of a path."""
    return min(0.25 * budget_s, _POST_S + _POST_FRACTION * budget_s)


def _outside(problem: Problem) -> str:
    """Why the start or goal lies outside the planning bounds, or ''."""
    half = problem.scene.tunnel.width / 2
    lo, hi = problem.scene.tunnel.y_range
    out = []
    for name, pose in (("start", problem.start), ("goal", problem.goal)):
        if not (abs(pose[0]) < half and lo <= pose[1] <= hi):
            out.append(f"{name} lies outside the planning range")
    return "; ".join(out)


def _make_space(problem: Problem, setup: _Setup) -> tuple[Any, Callable, Callable]:
    """The OMPL state space with its bounds, and state <-> pose converters."""
    tunnel = problem.scene.tunnel
    half = tunnel.width / 2
    lo, hi = tunnel.y_range
    if setup.space == "reeds-shepp":
        space = ob.ReedsSheppStateSpace(setup.radius)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, -half)
        bounds.setHigh(0, half)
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
    scale = setup.yaw_scale
    yaw = problem.theta_max * scale
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i, (low, high) in enumerate(((-half, half), (lo, hi), (-yaw, yaw))):
        bounds.setLow(i, low)
        bounds.setHigh(i, high)
    space.setBounds(bounds)

    def to_pose_rv(s: Any) -> tuple[float, float, float]:
        return (s[0], s[1], s[2] / scale)

    def set_state_rv(s: Any, pose: tuple[float, float, float]) -> None:
        s[0] = float(pose[0])
        s[1] = float(pose[1])
        s[2] = float(pose[2]) * scale

    return space, to_pose_rv, set_state_rv


def _simplify(path: Any, si: Any, geo: _Geometry, seconds: float) -> None:
    """Shorten and smooth path in place with OMPL's PathSimplifier, for at most seconds.

    The steps of PathSimplifier.simplify (shortcuts, B-spline smoothing, vertex
    reduction and collapsing), called from here so that the deadline can stop a
    step midway: past it every motion is refused, which each step takes as
    "leave the path as it is". simplify() itself looks at its deadline only
    between steps (one step can take longer than the whole cap), and its final
    checkAndRepair() would overwrite states with unchecked samples if a check
    were refused.
    """
    simplifier = og.PathSimplifier(si)
    geo.refuse_after = time.perf_counter() + seconds
    try:
        for _ in range(_SIMPLIFY_ROUNDS):
            for _ in range(6):
                if not simplifier.partialShortcutPath(path) or geo.refusing():
                    break
            simplifier.smoothBSpline(path, 3, path.length() / 100.0)
            more = simplifier.reduceVertices(path)
            simplifier.collapseCloseVertices(path)
            for _ in range(5):
                if not more:
                    break
                more = simplifier.reduceVertices(path)
            if not more or geo.refusing():
                break
    finally:
        geo.refuse_after = math.inf


def _waypoints(path: Any, to_pose: Callable) -> np.ndarray:
    return np.array([to_pose(s) for s in path.getStates()], dtype=float).reshape(-1, 3)


def _rs_interpolate(
    path: Any, space: Any, scratch: Any, to_pose: Callable, setup: _Setup, geo: _Geometry
) -> np.ndarray:
    """Poses along the path's Reeds-Shepp curves, close enough for their chords.

    Between two poses ds apart on a curve of radius R, a chord pose differs from
    the curve pose by at most ds^2 / (8 R) in position and ds / (2 R) in heading,
    so the outline moves at most ds^2 / (8 R) + reach ds / (2 R); the spacing
    keeps that below the margin that certified motions keep free around the
    curve, and the outline's step below interpolate_step.
    """
    r = setup.radius
    ds = setup.interpolate_step / (1.0 + geo.reach / r)
    if geo.certified:
        ds = min(ds, geo.margin * r / (geo.reach + 0.25 * geo.margin))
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

    Defaults: budget 1.5 s, cost_threshold_factor 1.1, range_m 0 (OMPL's);
    the other parameters are those of OmplParams.
    """

    ompl_class = "RRTstar"
    default_budget_s = 1.5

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

    def expansions(self, planner: Any, si: Any, geo: _Geometry) -> int:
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
    those of OmplParams.
    """

    ompl_class = "PRMstar"
    default_budget_s = 3.0

    @dataclass(frozen=True)
    class Params(OmplOptimizingParams):
        cost_threshold_factor: float = 1.1


@register("ompl-informedrrtstar")
class OmplInformedRRTstar(OmplPlanner):
    """OMPL Informed RRT* (RRT* with informed sampling), stops at a cost threshold.

    Defaults: budget 1.5 s, cost_threshold_factor 1.1, range_m 0 (OMPL's);
    the other parameters are those of OmplParams.
    """

    ompl_class = "InformedRRTstar"
    default_budget_s = 1.5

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
    parameters are those of OmplParams. When the straight start-goal motion is
    free it is returned without running AORRTC (stats["shortcut"]), working
    around OMPL 2.0.1 returning an invalid goal in that case. expansions counts
    the states it checked: AORRTC exposes no planner data.
    """

    ompl_class = "AORRTC"
    default_budget_s = 1.5
    # AORRTC simplifies every new solution with atLeastOnce = true, so one full
    # simplification can run after its deadline.
    overrun_fraction = 0.25

    def expansions(self, planner: Any, si: Any, geo: _Geometry) -> int:
        """States AORRTC generated and checked: it exposes no planner data."""
        return geo.state_checks

    @dataclass(frozen=True)
    class Params(OmplOptimizingTreeParams):
        cost_threshold_factor: float = 1.1
