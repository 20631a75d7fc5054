"""Six OMPL planners behind the tunnelbench planner contract, in the one planning space.

ompl-rrtstar, ompl-rrtconnect, ompl-bitstar, ompl-prmstar,
ompl-informedrrtstar and ompl-aorrtc share one implementation
(OmplPlanner); each subclass only names its OMPL class and its defaults.
The run frame (OmplRun: seeding, start and goal checks, the state and
motion checks through the planning space with their reasons, the work
budget, stats) is shared with the kinodynamic planner of
planners/ompl_control.py.

Where states live. Every planner plans in problem.space
(geometry.space.PlanningSpace): world SE2, x and y bounded by the planning
region's bounding box, the heading on the whole circle (OMPL's SO2: its
distance and interpolation turn the short way across +-180 degrees). A
state is valid when its pose lies in the region, keeps the heading rule
about the local drift axis (either way along a two-way axis, lifted in
junctions) and is free under the collision model (space.valid; "exact":
python-fcl, "predictor": risk > T). Nothing is sized by a route or a
corridor: a straight corridor is one case of the region.

The configuration space, parameter `space`:

* "tracked" (the default): the machine's own motion. A motion a -> b is
  turn-drive-turn (space.turn_drive_turn): pivot at a to the heading of
  travel, drive straight forwards or, where the motion model allows
  reversing, backwards (whichever needs the smaller pivots, so the machine
  may face either way along a drift), pivot to b's heading. The state space
  is OMPL's ReedsSheppStateSpace with a turning radius of yaw_scale_m (by
  default the footprint's reach), used only for its distance and its
  interpolation: that distance costs a turn in place of dtheta
  yaw_scale_m |dtheta| and a step sideways to the heading far more than the
  same step along it, so the nearest tree node to a sample, or to the goal,
  is mostly one the machine can drive to (a plain SE2 distance counts a
  sideways step as cheap as a step ahead, and a tree whose nearest node
  lies beside the goal tries it again at every goal sample); an extension
  towards a sample follows the Reeds-Shepp curve, so the new state faces
  along its way. The Python MotionValidator accepts a motion only as
  turn-drive-turn, and the solution path is returned as exactly the poses
  it checked.
* "reeds-shepp": ReedsSheppStateSpace with the motion model's
  min_turn_radius; a motion is the Reeds-Shepp curve, checked (and returned)
  as its poses every interpolate_step of outline motion. Needs reversing
  (OMPL's Dubins space cannot reverse and breaks RRT-Connect).
* "se2": SE2StateSpace (distance |dxy| + yaw_scale_m |dtheta|) with linear
  motions in x, y and theta: holonomic, the machine would slide. A reference
  only; its motion_class() is HOLONOMIC.

The path-length objective minimizes the space's distance between
consecutive states (for "tracked" the Reeds-Shepp distance, which counts
the pivots inside a turn-drive-turn motion only through it).

Checks. A motion with an end outside the region is refused at once. A
motion's poses go through OmplRun.motion_ok: the region and the heading
rule first at poses every machine length of outline motion, then every
tenth of it, then every space.settings.heading_step_m (cheap tests first:
a long motion between far states mostly fails early), then collisions,
then the rule at the poses densified to the problem's validate_step (the
validator's own densification of the same vertices). Collisions: "exact" by the one
certifier (geometry.certify, with a margin of clearance of validate_step /
2, smaller if the start or goal is closer), "predictor" at the densified
poses. Rejected states and motions are counted by reason (region, heading,
collision) in the stats. Verdicts are remembered per ordered pair of poses,
so the returned path, built from the remembered poses, is exactly what was
checked; its heading rule is checked once more over the whole path.

OMPL's path simplifier takes the parts of an accepted motion as valid (it
inserts states on a path's segments without asking), which turn-drive-turn
motions do not satisfy (the machine would pivot at the inserted state), and
its checkAndRepair() can leave unchecked states behind. Every motion of the
simplified path is therefore checked again, and the raw path is the
fallback. AORRTC, which simplifies inside solve(), runs with a lenient
validator there (Motions.sub_motion); its path is repaired by dropping
waypoints if needed (_repair), or replaced by the shortest chain of motions
that the strict check accepted (tree_path).

Sampling. OMPL 2.0.1's Python bindings cannot set a StateSpace's state
sampler (setStateSamplerAllocator is not bound), so RRT*, RRT-Connect,
Informed RRT*, AORRTC and BIT* sample SE2 uniformly over the box, whole
circle of headings, and the validity checker rejects what lies outside the
region (tested on the state's x and y first) or breaks the heading rule
before any collision check; BIT* draws its batches larger by the inverse of
the share of valid samples (region area over box area, times the share of
headings the rule leaves), so that a batch holds about OMPL's default
number of valid ones, or one per (2 theta_max yaw_scale_m)^2 of region
where that is more (a long mine). A
ValidStateSampler can be set, and PRM* (the one planner here that draws
from it) samples a quarter with space.sample() (points in the region,
headings within the rule) and three quarters near the shortest route facing
along it (sample_poses).

Budgets. The time budget stops every search; max_motion_checks, a work
budget, stops it after that many motion checks (then the seed decides
where a search stops, not the machine's speed; OMPL's
IterationTerminationCondition is not in the bindings, and a termination
condition written in Python deadlocks PRM*, whose solution thread asks it,
so the motion validator ends the search through a condition of OMPL's own).

Randomness. Every plan() reseeds OMPL's seed generator with the problem's
seed before it creates any OMPL object (seed_process), so a seed gives the
same search in a fresh process or after other plans in the same one (not
PRM*, whose roadmap grows by the clock). PRM*'s sampler draws from a numpy
generator seeded with the same seed. OMPL's console output is switched off
for every plan.

Importing this module does not import OMPL: every OMPL object (the
MotionValidator subclass included) is made inside a function, so that
listing the planners stays cheap and no OMPL object outlives a plan (nanobind
reports such objects as leaked at exit).
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np
import shapely

from tunnelbench.geometry.motion import motion_heading, wrap
from tunnelbench.geometry.space import PlanningSpace, SpaceChecker
from tunnelbench.planners.base import (
    COLLISION_MODELS,
    HOLONOMIC,
    MACHINE,
    Deadline,
    Planner,
    PlanResult,
    Problem,
    Refusal,
    Status,
    check_start_goal,
    collision_model_problem,
)

SPACES = ("tracked", "reeds-shepp", "se2")
# The grid model has no clearances for the certifier and ignores headings.
OMPL_COLLISION_MODELS = tuple(m for m in COLLISION_MODELS if m != "grid")
MOTION_CHECKS = ("auto", "certified", "sampled")  # the run frame's; KPIECE offers them
REASONS = ("region", "heading", "collision")  # why a state or motion is rejected

_QUARTER = math.pi / 2
_TAU = 2 * math.pi
_FIRST_SHARE = 1.0  # machine lengths of outline motion between a first rule test's poses
_COARSE_SHARE = 0.1  # and between a second test's
_POST_FRACTION = 0.05  # share of the budget kept for re-checks at the end
_POST_S = 0.02  # and a fixed part of that
_SIMPLIFY_ROUNDS = 3  # rounds of shortcut / smooth / reduce in _simplify
_MAX_CACHE = 200_000  # motion verdicts remembered per plan
_MAX_STRICT = 50_000  # strictly accepted motions remembered for tree_path (AORRTC)
_GEODESIC_TOL = 1e-9  # relative tolerance of "on a shortest path" in the space's distance
_MAX_REPEATS = 1000  # the same motion asked this often in a row is refused (AORRTC's loop)
_BITSTAR_BATCH = 100  # OMPL's default samples per batch of BIT*
_MAX_BATCH = 200_000  # the most samples per batch that BIT* is given
_SAMPLER_CHUNK = 256  # poses drawn from the space at a time by PRM*'s sampler
_SAMPLER_TRIES = 100  # draws per valid sample before PRM*'s sampler gives up once
_CURVE_TURN = math.radians(1.0)  # about the most a pivot turns along a followed curve
_CUSP_SLIP = 3.0  # a chord slipping by more than this x _CURVE_TURN crosses a cusp
_CUSP_ROUNDS = 30  # ternary-search rounds that place a cusp (to 1e-5 of its chord)
_SAME_FRACTION = 1e-12  # curve fractions closer than this are one pose
_SAME_HEADING = 1e-12  # rad: a smaller heading change is none (space.turn_drive_turn's)
_COLLINEAR = 1e-9  # relative cross product below which two drives continue one line


# ----- the OMPL seed ---------------------------------------------------------------
# OMPL draws the seed of every random generator it creates (a planner's, a
# sampler's, the simplifier's) from one seed generator per process. RNG.setSeed()
# reseeds that generator; OMPL then logs that generation "already started", but
# every generator created after it draws from the new seed. Each plan creates its
# generators after seed_process() and lets them die with its OMPL objects, so a plan
# repeats a fresh process's plan of the same seed (measured: RRT*, RRT-Connect,
# BIT*, Informed RRT* and AORRTC, after other plans in the same process).


def ompl_seed(seed: int) -> int:
    """OMPL's seed for a problem seed: nonzero (OMPL replaces 0 by 1) and 32-bit."""
    return seed % 0xFFFF_FFFF + 1


def seed_process(seed: int) -> tuple[bool, str]:
    """Seed OMPL's seed generator for the plan about to start; (seeded, note) for the
    stats. Call it before the plan creates any OMPL planner or sampler."""
    from ompl import util as ou

    ou.RNG.setSeed(ompl_seed(seed))
    return True, ""


# ----- parameters -------------------------------------------------------------
def check_collision_params(collision: str, motion_check: str = "auto") -> str:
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
    collision ["exact"]: "exact" (python-fcl; motions certified by
        geometry.certify) or "predictor" (risk > T at poses every
        validate_step).
    yaw_scale_m [0]: metres per radian of heading in the space's distance;
        0 means the footprint's reach. tracked: the turning radius of the
        Reeds-Shepp distance and interpolation the space measures with (a
        turn in place of dtheta costs yaw_scale_m |dtheta|, a sideways step
        costs more than the same step ahead: 7.9 m for 1 m at the
        roadheader's 8.0 m); se2: the weight of the heading in |dxy| +
        yaw_scale_m |dtheta|; reeds-shepp: unused (its radius is the motion
        model's min_turn_radius).
    follow_curves [true]: tracked: a motion that the direct turn-drive-turn
        cannot make may follow the Reeds-Shepp curve of radius yaw_scale_m
        between the two states (forwards only, the Dubins curve, where the
        model forbids reversing): the machine drives the polyline through
        points along it, pivoting at each (about 1 degree a pivot; a point at
        each cusp), as a tracked machine follows a curve; false:
        turn-drive-turn only.
    simplify [true]: run OMPL's PathSimplifier on the solution.
    simplify_time_s [0.5]: most time the simplifier may take (it also stays
        within the budget).
    interpolate_step [0]: reeds-shepp only: most an outline point moves
        between consecutive poses of a curve, as checked and returned (m); 0
        means 1% of the machine's length. The tracked and se2 paths are their
        motions' own vertices.
    max_motion_checks [0]: work budget: stop the search after this many
        motion checks (0: only the time budget). A seed then stops at the same
        place on any machine, except PRM*, which alternates growing and
        expanding its roadmap by the clock.
    """

    space: str = "tracked"
    collision: str = "exact"
    yaw_scale_m: float = 0.0
    follow_curves: bool = True
    simplify: bool = True
    simplify_time_s: float = 0.5
    interpolate_step: float = 0.0
    max_motion_checks: int = 0

    def check(self) -> str:
        if self.space not in SPACES:
            return f"space must be one of {', '.join(SPACES)} (got {self.space!r})"
        problem = check_collision_params(self.collision)
        if problem:
            return problem
        for name in ("yaw_scale_m", "simplify_time_s", "interpolate_step", "max_motion_checks"):
            if getattr(self, name) < 0:
                return f"{name} must be >= 0 (got {getattr(self, name)})"
        if not isinstance(self.max_motion_checks, int):
            return f"max_motion_checks must be a whole number (got {self.max_motion_checks})"
        return ""


@dataclass(frozen=True)
class OmplTreeParams(OmplParams):
    """range_m [0]: longest edge a tree extension adds, in the space's distance;
    0 means 2 theta_max yaw_scale_m (5.6 m for the roadheader, 0.16 m for the lab
    robot): the length of the space's curve that turns by twice the heading limit,
    so that an extension towards a sample can keep within the rule. OMPL's own
    default, a fifth of the space's extent, grows with the region's box (17 m
    for a 60 degree bend), and then most extensions leave the region."""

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
    """cost_threshold_factor [1.1]: stop once a path costs at most this factor
    times the start-goal distance in the space; 0 runs the whole budget."""

    cost_threshold_factor: float = 1.1

    def check(self) -> str:
        return _check_factor(self.cost_threshold_factor) or super().check()


# ----- the run frame shared by every OMPL planner -----------------------------------
@dataclass
class OmplRun:
    """One plan's bookkeeping and its checks through the planning space.

    open() builds it, refusal() runs the start/goal checks and seeds OMPL,
    state_ok() / motion_ok() / path_free() check poses (counted, with the
    reason of each rejection), termination() gives the OMPL termination
    condition of the time and work budgets, result() packs the PlanResult
    with the counters in the stats. It holds no OMPL object beyond the
    termination condition of the search in progress.
    """

    problem: Problem
    space: PlanningSpace
    checker: SpaceChecker
    deadline: Deadline
    certified: bool  # exact collisions by the certifier (else at densified poses)
    stats: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    margin: float = 0.0  # certified motions keep every pose's clearance above this
    first_m: float = 10.0  # outline motion between the poses of a first rule test (m)
    coarse_m: float = 1.0  # and of a second (m)
    state_checks: int = 0
    motion_checks: int = 0
    rejected: Counter = field(default_factory=Counter)  # ("state" | "motion", reason)
    work_limit: int = 0  # motion checks after which the search stops (0: none)
    refuse_after: float = math.inf  # perf_counter() time after which motions are refused
    _stop: Any = None  # the OMPL termination condition that the work budget ends

    @classmethod
    def open(cls, problem: Problem, collision: str, motion_check: str = "auto") -> OmplRun:
        """Start the clock, switch OMPL's console output off, set up the checks."""
        from ompl import util as ou

        deadline = Deadline(problem.time_budget_s)
        ou.setLogLevel(ou.LOG_NONE)
        space = problem.space
        certified = motion_check == "certified" or (motion_check == "auto" and collision == "exact")
        stats: dict[str, Any] = {
            "expansions": 0,
            "collision_checks": 0,
            "search_time_s": 0.0,
            "smoothing_time_s": 0.0,
            "seeded": False,
            "ompl_seed": ompl_seed(problem.seed),
        }
        checker = space.checker(collision)
        return cls(
            problem,
            space,
            checker,
            deadline,
            certified,
            stats,
            margin=problem.validate_step / 2,
            first_m=_FIRST_SHARE * problem.scene.footprint.length,
            coarse_m=_COARSE_SHARE * problem.scene.footprint.length,
        )

    def refusal(
        self,
        planner_refusal: Refusal | None = None,
        prepare: Callable[[], Refusal | None] | None = None,
    ) -> Refusal | None:
        """Why the query is not planned, or None; then OMPL is seeded and the margin set.

        A query the exact checks reject is refused as such, then one whose
        start or goal lies outside the planning region, before any
        planner_refusal (what the planner cannot do with this motion model),
        and that before prepare() (what the plan needs beyond the space, and
        why it cannot have it). Seeded here, after those checks and before
        any OMPL planner exists.
        """
        problem = self.problem
        refused = check_start_goal(problem, self.checker)
        if refused:
            return refused
        ends = np.array([problem.start, problem.goal])
        inside = self.space.inside(ends)
        outside = [n for n, i in zip(("start", "goal"), inside, strict=True) if not i]
        if outside:
            where = " and ".join(outside)
            return Refusal(Status.INVALID_QUERY, f"the {where} lies outside the planning region")
        if planner_refusal:
            return planner_refusal
        refused = prepare() if prepare is not None else None
        if refused:
            return refused
        self.stats["seeded"], note = seed_process(problem.seed)
        if note:
            self.notes.append(note)
        if self.certified:
            clearance = self.space.clearance(ends)
            self.margin = min(self.margin, float(clearance.min()) / 2.5)
        self.stats["margin_m"] = self.margin if self.certified else 0.0
        return None

    # --- checks -------------------------------------------------------------------
    def reject(self, what: str, reason: str) -> bool:
        """Count a rejection of a state or motion by reason; False."""
        self.rejected[(what, reason)] += 1
        return False

    def state_ok(self, pose: np.ndarray) -> bool:
        """Whether a pose is a valid state: in the region, within the heading rule, free
        (space.valid, with the reason of a rejection counted)."""
        self.state_checks += 1
        poses = np.asarray(pose, dtype=float).reshape(1, 3)
        space = self.space
        if not space.inside(poses)[0]:
            return self.reject("state", "region")
        if not space.heading_ok(poses)[0]:
            return self.reject("state", "heading")
        if self.checker.blocked(poses)[0]:
            return self.reject("state", "collision")
        return True

    def state_ok_xy(self, x: float, y: float, state: Any, to_pose: Callable) -> bool:
        """state_ok() of an OMPL state whose origin is (x, y), the region tested first on
        the two numbers: the samplers of RRT*, BIT* and the others draw over the
        region's box, and in a long mine most of it lies outside the region (99.5% for
        a 1 km relocation), so most states end here at half the cost."""
        if not shapely.contains_xy(self.space.region, x, y):
            self.state_checks += 1
            return self.reject("state", "region")
        if self.refuse_after < math.inf and time.perf_counter() > self.refuse_after:
            return self.reject("state", "time cap")  # BIT* draws a whole batch past it
        return self.state_ok(to_pose(state))

    def rule_problem(self, poses: np.ndarray, step: float) -> str:
        """'' when a motion (linear interpolation between poses) stays in the region and
        keeps the heading rule at its poses densified to step (space.rule_ok), else
        "region" or "heading"."""
        dense = self.space.dense(poses, step)
        if not self.space.inside(dense).all():
            return "region"
        if not self.space.heading_ok(dense).all():
            return "heading"
        return ""

    def path_free(self, poses: np.ndarray) -> bool:
        """Whether the motion along poses is free under the collision model: certified
        with the margin by the one certifier (exact; the verdict only: no refinement
        for the accuracy of the minimum clearance, which the validator reports), or
        at the poses densified to validate_step."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        step = self.problem.validate_step
        if self.certified:
            cert = self.space.certify(poses, self.margin, tolerance=math.inf)
            self.checker.checks += cert.samples
            return cert.collision_free
        if self.checker.model == "predictor":
            return self.space.collision_free(poses, self.checker, step)
        return not bool(self.checker.blocked(self.space.dense(poses, step)).any())

    def refusing(self) -> bool:
        """True (and counted) when motions are refused unchecked: past refuse_after
        (the search's time budget, the simplifier's cap) or once the work budget is
        spent (which ends the search)."""
        if self.work_limit and self.motion_checks >= self.work_limit:
            if self._stop is not None:
                self._stop.terminate()
            self.rejected[("motion", "work budget")] += 1
            return True
        if self.refuse_after < math.inf and time.perf_counter() > self.refuse_after:
            self.rejected[("motion", "time cap")] += 1
            return True
        return False

    def motion_ok(self, poses: np.ndarray) -> bool:
        """Whether the machine may make the motion along poses (space.motion_ok, its
        cheap tests first): the region and the heading rule every first_m of outline
        motion (a long motion between far states, as a roadmap tries, mostly fails
        there), every coarse_m and every space.settings.heading_step_m, then free
        under the collision model, then the rule at the validator's own
        densification (validate_step) of the same poses, which only the motions free
        of collision need."""
        self.motion_checks += 1
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        fine = self.problem.validate_step
        steps = (self.first_m, self.coarse_m, max(self.space.settings.heading_step_m, fine))
        # A step size that cuts each segment into as many poses as the last one tested
        # gives the same poses (a short motion: its two ends, twice): not tested again.
        delta = np.diff(poses, axis=0)
        move = np.hypot(delta[:, 0], delta[:, 1]) + self.space.reach * np.abs(wrap(delta[:, 2]))
        tested = None
        for step in steps:
            counts = np.maximum(1, np.ceil(move / step))
            if tested is not None and np.array_equal(counts, tested):
                continue
            tested = counts
            reason = self.rule_problem(poses, step)
            if reason:
                return self.reject("motion", reason)
        if not self.path_free(poses):
            return self.reject("motion", "collision")
        if fine < self.space.settings.heading_step_m and not np.array_equal(
            np.maximum(1, np.ceil(move / fine)), tested
        ):
            reason = self.rule_problem(poses, fine)
            if reason:
                return self.reject("motion", reason)
        return True

    # --- budgets and results --------------------------------------------------------
    def termination(self, seconds: float, work_limit: int = 0) -> Any:
        """OMPL's termination condition of the search: the time budget, which the work
        budget (motion checks) ends early through refusing(). Past the time budget
        motions are refused unchecked too, so that a planner that looks at the
        condition only between long steps (BIT* between batches) stops soon."""
        from ompl import base as ob

        ptc = ob.timedPlannerTerminationCondition(seconds)
        self.work_limit = work_limit + self.motion_checks if work_limit else 0
        self._stop = ptc if work_limit else None
        self.refuse_after = time.perf_counter() + seconds
        return ptc

    def end_search(self) -> bool:
        """Release the search's termination condition; True if the work budget ended it."""
        spent = bool(self.work_limit) and self.motion_checks >= self.work_limit
        self._stop, self.work_limit, self.refuse_after = None, 0, math.inf
        return spent

    def result(self, status: Status, path: np.ndarray | None, message: str = "") -> PlanResult:
        stats = self.stats
        stats["collision_checks"] = self.checker.checks
        stats["motion_checks"] = self.motion_checks
        stats["state_checks"] = self.state_checks
        for what in ("state", "motion"):
            for reason in (*REASONS, "work budget", "time cap"):
                count = self.rejected.get((what, reason), 0)
                if count or reason in REASONS:
                    stats[f"{what}s_rejected_{reason.replace(' ', '_')}"] = count
        text = "; ".join([m for m in (message, *self.notes) if m])
        return PlanResult(status, path, dict(stats), text)


def post_s(budget_s: float) -> float:
    """Time kept for the final re-check of a path."""
    return min(0.25 * budget_s, _POST_S + _POST_FRACTION * budget_s)


def timed_out(status_text: str, deadline: Deadline, reserve: float) -> bool:
    """Whether a search without an exact solution ran out of time (else it failed)."""
    return status_text in ("Timeout", "Approximate solution") or (
        deadline.remaining() <= reserve + 1e-3
    )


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


# ----- the motions of one plan (plain Python) --------------------------------------
Key = tuple[float, float, float]


def _key(pose: np.ndarray) -> Key:
    return (float(pose[0]), float(pose[1]), float(pose[2]))


# One way to make a motion a -> b: its poses, or why not (a reason of REASONS, from a
# cheap first test of a long curve, say).
Way = Callable[[np.ndarray, np.ndarray], "np.ndarray | str"]


@dataclass
class Motions:
    """The motions of one plan: their poses, their remembered verdicts, and the guards
    that AORRTC needs (see OmplAORRTC).

    ways are tried in order for a motion a -> b (tracked: the direct
    turn-drive-turn, then the curve driven in turn-drive-turn steps; se2: the
    line; reeds-shepp: the curve's poses); the first whose poses pass
    OmplRun.motion_ok is the motion. check(a, b) is the validator's verdict,
    remembered per ordered pair with the poses, so that path() builds the
    returned path from exactly the checked poses. distance is the space's own
    distance (for the geodesic tests of the guards).
    """

    run: OmplRun
    ways: tuple[Way, ...]
    distance: Callable[[np.ndarray, np.ndarray], float]
    symmetric: bool = False  # b -> a is a -> b backwards (the machine may reverse)
    _known: dict[tuple[Key, Key], np.ndarray | None] = field(default_factory=dict)
    # AORRTC's guards
    goal_ray: bool = False  # refuse motions into the goal from a shortest start-goal path
    ray_refusals: int = 0
    repeat_refusals: int = 0
    _last: tuple[tuple[Key, Key] | None, int] = (None, 0)
    lenient: bool = False  # accept sub-motions of accepted motions (see sub_motion)
    lenient_accepts: int = 0
    _parents: dict[Key, list[tuple[np.ndarray, np.ndarray]]] = field(default_factory=dict)
    strict: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    accepted_by: Counter = field(default_factory=Counter)  # motions accepted per way

    def check(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the machine may make the motion a -> b (remembered).

        Where the motions are symmetric (the machine may reverse), b -> a once
        known gives a -> b: its poses reversed, which sweep the same poses (the
        certificate holds), with the heading rule checked again at the validator's
        densification of the reversed poses. A roadmap (PRM*) checks an edge one
        way and drives it either way.
        """
        known = self._known
        key = (_key(a), _key(b))
        if key in known:
            return known[key] is not None
        back = (key[1], key[0])
        if self.symmetric and back in known:
            poses = known[back]
            if poses is not None:
                poses = poses[::-1].copy()
                if self.run.rule_problem(poses, self.run.problem.validate_step):
                    poses = None
        elif self.run.refusing():
            return False
        else:
            poses = self._checked_poses(a, b)
        if len(known) >= _MAX_CACHE:
            known.clear()
        known[key] = poses
        return poses is not None

    def _checked_poses(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The poses of the first way that passes the checks, or None. A motion with an
        end outside the region is refused before any way is tried (PRM*'s expansion
        bounces towards states drawn over the region's whole box)."""
        run = self.run
        if not run.space.inside(np.stack([a, b])).all():
            run.motion_checks += 1
            run.reject("motion", "region")
            return None
        for k, way in enumerate(self.ways):
            poses = way(a, b)
            if isinstance(poses, str):
                run.motion_checks += 1
                run.reject("motion", poses)
            elif run.motion_ok(poses):
                self.accepted_by[k] += 1
                return poses
        return None

    def poses(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The checked poses of an accepted motion a -> b."""
        key = (_key(a), _key(b))
        poses = self._known.get(key)
        if poses is None and not self.check(a, b):
            raise ValueError("the motion was not accepted")
        return self._known[key]

    def path(self, waypoints: np.ndarray) -> np.ndarray:
        """The poses of every motion between the waypoints, shared ends kept once."""
        out = [np.asarray(waypoints[:1], dtype=float)]
        for a, b in itertools.pairwise(np.asarray(waypoints, dtype=float)):
            out.append(self.poses(a, b)[1:])
        return np.concatenate(out)

    # --- the validator's test during solve(), with AORRTC's guards -----------------
    def validate(self, a: np.ndarray, b: np.ndarray, start: np.ndarray, goal: np.ndarray) -> bool:
        """checkMotion(a, b) as the planner sees it: the guards, then check()."""
        if self.spinning(a, b) or (self.goal_ray and self.on_goal_ray(a, b, start, goal)):
            return False
        if self.check(a, b):
            if self.lenient:
                self.accepted(a, b, strict=True)
            return True
        return self.lenient and self.sub_motion(a, b)

    def spinning(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True (and counted) once the same motion is asked _MAX_REPEATS times in a row.

        OMPL 2.0.1's AORRTC can loop in its connect step, which never looks at
        the termination condition: once its best cost equals the start-goal
        distance, it extends from the tree's root to the same state again and
        again (measured on D1->O1: 8 of 24 seeds hung past a 1 s budget).
        Refusing the repeated motion traps that connect and ends the loop; no
        planner asks one motion a thousand times in a row otherwise.
        """
        key = (_key(a), _key(b))
        last, repeats = self._last
        repeats = repeats + 1 if key == last else 0
        self._last = (key, repeats)
        if repeats < _MAX_REPEATS:
            return False
        self.repeat_refusals += 1
        return True

    def on_geodesic(self, p: np.ndarray, u: np.ndarray, v: np.ndarray) -> bool:
        """Whether p lies on a shortest way from u to v in the space's distance."""
        whole = self.distance(u, v)
        tol = _GEODESIC_TOL * (1.0 + whole)
        return self.distance(u, p) + self.distance(p, v) <= whole + tol

    def on_goal_ray(
        self, a: np.ndarray, b: np.ndarray, start: np.ndarray, goal: np.ndarray
    ) -> bool:
        """True (and counted) when b is the goal and a lies on a shortest way from the
        goal to the start (see OmplAORRTC)."""
        if self.distance(b, goal) > _GEODESIC_TOL * (1.0 + self.distance(start, goal)):
            return False
        if not self.on_geodesic(a, goal, start):
            return False
        self.ray_refusals += 1
        return True

    def accepted(self, a: np.ndarray, b: np.ndarray, strict: bool, parent=None) -> None:
        """Remember that a -> b was accepted, as a part of the motion parent (or itself);
        strictly accepted motions are kept for tree_path."""
        if strict and len(self.strict) < _MAX_STRICT:
            self.strict.append((a, b))
        parent = parent or (a, b)
        for end in (a, b):
            self._parents.setdefault(_key(end), []).append(parent)

    def sub_motion(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether a and b both lie on the way (the space's interpolation) of an
        accepted motion that one of them ends or was inserted on.

        OMPL's path simplifier (subdivision, partial shortcuts) inserts states
        on a path's motions and takes the motions between them as valid
        without asking, which holds for the space's own interpolation but not
        for turn-drive-turn (the machine would pivot at the new state). When it
        then re-checks them and a check fails, checkAndRepair() overwrites
        states with unchecked samples. In lenient mode (AORRTC, which
        simplifies inside solve()) such sub-motions are accepted and counted;
        the path that comes back is re-checked strictly and repaired.
        """
        for end in (a, b):
            for u, v in self._parents.get(_key(end), ()):
                if self.on_geodesic(a, u, v) and self.on_geodesic(b, u, v):
                    self.lenient_accepts += 1
                    self.accepted(a, b, strict=False, parent=(u, v))
                    return True
        return False


def _repair(waypoints: np.ndarray, motions: Motions) -> np.ndarray | None:
    """The waypoints with those removed that the strict validator refuses, or None.

    A waypoint left behind by OMPL's simplifier on an accepted motion (see
    Motions.sub_motion) can need a pivot that collides. The first refused
    motion is bridged by dropping the waypoint after it, else the one before
    it, each bridge checked; None when neither bridge is accepted.
    """
    points = list(np.asarray(waypoints, dtype=float))
    i = 0
    while i < len(points) - 1:
        if motions.check(points[i], points[i + 1]):
            i += 1
            continue
        if i + 2 < len(points) and motions.check(points[i], points[i + 2]):
            del points[i + 1]
        elif i >= 1 and motions.check(points[i - 1], points[i + 1]):
            del points[i]
            i -= 1
        else:
            return None
    return np.array(points)


def tree_path(motions: Motions, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """Waypoints of the shortest chain (in the space's distance) of strictly accepted
    motions from start to goal; None when there is none.

    AORRTC's in-solve simplifier can leave a path whose waypoints lie on
    accepted motions but whose own motions fail, and dropping waypoints
    (_repair) may not mend it. The motions the strict check accepted during
    solve() include the planner's trees, so they chain the start to the goal.
    """
    index: dict[Key, int] = {}
    poses: list[np.ndarray] = []
    adjacency: dict[int, list[tuple[int, float]]] = {}
    for a, b in motions.strict:
        ends = []
        for pose in (a, b):
            key = _key(pose)
            if key not in index:
                index[key] = len(poses)
                poses.append(pose)
            ends.append(index[key])
        adjacency.setdefault(ends[0], []).append((ends[1], motions.distance(a, b)))
    source, target = index.get(_key(start)), index.get(_key(goal))
    if source is None or target is None:
        return None
    chain = _shortest_chain(adjacency, source, target)
    return None if chain is None else np.array([poses[k] for k in chain])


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


# ----- the shared implementation ------------------------------------------------
@dataclass(frozen=True)
class _Setup:
    """Per-problem constants derived from the parameters."""

    space: str
    radius: float  # the Reeds-Shepp radius of the space (tracked: yaw_scale; reeds-shepp)
    yaw_scale: float
    curve_step: float  # reeds-shepp: arc length between a curve's checked poses (m)
    follow_curves: bool  # tracked: also the curve driven in turn-drive-turn steps
    curve_radius: float  # tracked: the radius of the curves followed
    range_m: float  # tree planners: the longest extension (0: not a tree planner)
    budget_s: float
    work_limit: int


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
    # tracked validator is lenient there (Motions.sub_motion).
    simplifies_in_solve: ClassVar[bool] = False
    # The planner draws its samples from the ValidStateSampler (PRM*).
    valid_sampler: ClassVar[bool] = False
    # stats["first_solution_s"] from the planner's bestCost(), asked by a Python
    # termination condition: not for PRM* (a Python condition deadlocks it), AORRTC
    # (it keeps the condition, and the condition would keep the planner: a reference
    # cycle through C++) or RRT-Connect (its first solution ends the search).
    watch_first_solution: ClassVar[bool] = False

    Params = OmplParams

    def motion_class(self) -> str:
        """HOLONOMIC for the se2 reference (it slides), MACHINE otherwise."""
        return HOLONOMIC if self.params.space == "se2" else MACHINE

    # --- hooks ---------------------------------------------------------------
    def configure(self, planner: Any, sp: _Space, setup: _Setup) -> None:
        """Apply planner-specific parameters to the OMPL planner object."""
        if setup.range_m > 0:
            planner.setRange(setup.range_m)

    def cost_factor(self) -> float:
        return getattr(self.params, "cost_threshold_factor", 0.0)

    def expansions(self, planner: Any, si: Any, run: OmplRun) -> int:
        """Vertices (tree nodes or milestones) in the planner's data."""
        from ompl import base as ob

        data = ob.PlannerData(si)
        planner.getPlannerData(data)
        return int(data.numVertices())

    # --- plan ------------------------------------------------------------------
    def plan(self, problem: Problem) -> PlanResult:
        p = self.params
        run = OmplRun.open(problem, p.collision)
        refused = run.refusal(_model_refusal(p.space, problem))
        if refused:
            return run.result(refused.status, None, refused.message)
        status, path, message = self._solve(problem, self.setup(problem), run)
        return run.result(status, path, message)

    def setup(self, problem: Problem) -> _Setup:
        """The per-problem constants of the parameters."""
        p = self.params
        fp = problem.scene.footprint
        yaw_scale = p.yaw_scale_m or fp.reach
        radius = problem.motion.min_turn_radius if p.space == "reeds-shepp" else yaw_scale
        step = p.interpolate_step or 0.01 * fp.length
        slip = math.radians(problem.motion.max_slip_deg)  # a chord slips by half its turn
        return _Setup(
            space=p.space,
            radius=radius,
            yaw_scale=yaw_scale,
            curve_step=min(step / (1.0 + fp.reach / radius), radius * slip),
            follow_curves=p.follow_curves,
            curve_radius=radius,
            range_m=(p.range_m or 2 * problem.theta_max * yaw_scale)
            if hasattr(p, "range_m")
            else 0.0,
            budget_s=problem.time_budget_s,
            work_limit=p.max_motion_checks,
        )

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
        sp = _space_information(problem, setup, run, self.valid_sampler)
        pdef, threshold = _problem_definition(sp, problem, self.cost_factor(), run.stats)
        reserve = self._reserve(setup.budget_s)
        t0 = time.perf_counter()
        status_text, exact, spent = self._search(sp, pdef, threshold, reserve, setup, run)
        run.stats["search_time_s"] = time.perf_counter() - t0
        run.stats["planner_status"] = status_text
        run.stats["approximate"] = bool(not exact and pdef.hasApproximateSolution())
        if not exact:
            if spent:
                why = f"no exact solution within {setup.work_limit} motion checks"
            elif timed_out(status_text, run.deadline, reserve):
                why = "no exact solution within the time budget"
            else:
                return Status.FAILED, None, f"no exact solution (OMPL: {status_text})"
            return Status.TIMEOUT, None, f"{why} (OMPL: {status_text})"
        waypoints = self._checked_solution(sp, pdef, run)
        if waypoints is None:
            return Status.FAILED, None, "the solution path failed its re-check"
        path = sp.motions.path(waypoints)
        run.stats["waypoints"] = len(waypoints)
        run.stats["path_poses"] = len(path)
        if setup.space == "reeds-shepp":
            run.stats["turn_radius_m"] = setup.radius
        if run.rule_problem(path, problem.validate_step):  # built from checked motions
            return Status.FAILED, None, "the returned path breaks the heading rule between poses"
        return Status.SOLVED, path, ""

    def _search(
        self, sp: _Space, pdef: Any, threshold: float, reserve: float, setup: _Setup, run: OmplRun
    ) -> tuple[str, bool, bool]:
        """Run the OMPL planner; (its status text, whether it found an exact solution,
        whether the work budget ended it)."""
        from ompl import base as ob
        from ompl import geometric as og

        planner = getattr(og, self.ompl_class)(sp.si)
        self.configure(planner, sp, setup)
        planner.setProblemDefinition(pdef)
        planner.setup()
        solve_s = run.deadline.remaining() - reserve
        if solve_s <= 0:
            return "no time left to solve", False, False
        ptc = run.termination(solve_s, setup.work_limit)
        if self.ompl_class == "AORRTC" and threshold > 0:
            # AORRTC overwrites the objective's threshold with its own best
            # cost, so stop it from outside.
            def good_enough() -> bool:
                return pdef.hasExactSolution() and pdef.getSolutionPath().length() <= threshold

            ptc = ob.plannerOrTerminationCondition(ptc, ob.PlannerTerminationCondition(good_enough))
        motions = sp.motions
        motions.goal_ray = self.refuse_goal_ray
        motions.lenient = self.simplifies_in_solve and setup.space == "tracked"
        stats = run.stats
        if self.watch_first_solution:
            ptc = ob.plannerOrTerminationCondition(ptc, _first_solution_watch(planner, stats))
        try:
            result = planner.solve(ptc)
        finally:
            motions.goal_ray = motions.lenient = False
            spent = run.end_search()
        del ptc
        stats["search_motion_checks"] = run.motion_checks  # the re-checks come after
        if self.simplifies_in_solve:
            stats["lenient_accepts"] = motions.lenient_accepts
            stats["repeat_refusals"] = motions.repeat_refusals
        if self.refuse_goal_ray:
            stats["goal_ray_refusals"] = motions.ray_refusals
        stats["expansions"] = self.expansions(planner, sp.si, run)
        if hasattr(planner, "numIterations"):
            stats["iterations"] = planner.numIterations()
        status_text = result.asString()
        exact = result == ob.PlannerStatus.EXACT_SOLUTION and pdef.hasExactSolution()
        return status_text, bool(exact), spent

    def _checked_solution(self, sp: _Space, pdef: Any, run: OmplRun) -> np.ndarray | None:
        """The waypoints of the simplified solution, else the raw one, whichever passes a
        re-check of every motion; in the tracked space the raw one repaired (_repair),
        or the chain of the strictly accepted motions (tree_path), when neither does;
        None if nothing passes."""
        from ompl import geometric as og

        p, stats = self.params, run.stats
        raw_path = og.PathGeometric(pdef.getSolutionPath())
        stats["solution_cost"] = raw_path.length()
        stats["raw_waypoints"] = raw_path.getStateCount()
        candidates = [("raw", raw_path)]
        t1 = time.perf_counter()
        if p.simplify and raw_path.getStateCount() > 2:
            cap = min(
                p.simplify_time_s, run.deadline.remaining() - post_s(run.problem.time_budget_s)
            )
            if cap > 0:
                path = og.PathGeometric(raw_path)
                _simplify(path, sp.si, run, cap, smooth=p.space == "se2")
                candidates.insert(0, ("simplified", path))
        stats["smoothing_time_s"] = time.perf_counter() - t1
        motions = sp.motions
        for label, path in candidates:
            waypoints = sp.waypoints(path)
            if all(motions.check(a, b) for a, b in itertools.pairwise(waypoints)):
                stats["returned"] = label
                stats["simplified_cost"] = path.length()
                return waypoints
        if self.params.space != "tracked":
            return None
        raw = sp.waypoints(raw_path)
        repaired = _repair(raw, motions)
        stats["returned"] = "repaired"
        if repaired is None and motions.strict:
            repaired = tree_path(motions, raw[0], raw[-1])
            stats["returned"] = "tree"
        if repaired is None:
            stats["returned"] = "none"
        return repaired


# ----- OMPL space helpers ---------------------------------------------------------
class _Space(NamedTuple):
    """The OMPL objects of one plan and the converters between states and poses."""

    si: Any
    to_pose: Callable[[Any], np.ndarray]
    set_state: Callable[[Any, np.ndarray], None]
    motions: Motions
    helpers: Any  # the _Curves of the validator (kept alive with the plan)

    def waypoints(self, path: Any) -> np.ndarray:
        return np.array([self.to_pose(s) for s in path.getStates()], dtype=float).reshape(-1, 3)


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


def _sampler_class() -> type:
    """The Python ValidStateSampler of PRM*: poses from space.sample(), valid ones only."""
    from ompl import base as ob

    class _SpaceSampler(ob.ValidStateSampler):
        def __init__(
            self,
            si: Any,
            draw: Callable[[], np.ndarray],
            valid: Callable[[np.ndarray], bool],
            set_state: Callable,
        ) -> None:
            super().__init__(si)
            self._draw, self._valid, self._set = draw, valid, set_state
            self._queue: list[np.ndarray] = []

        def sample(self, state: Any) -> bool:
            for _ in range(_SAMPLER_TRIES):
                if not self._queue:
                    self._queue = list(self._draw())
                pose = self._queue.pop()
                if self._valid(pose):
                    self._set(state, pose)
                    return True
            return False

        def sampleNear(self, state: Any, near: Any, distance: float) -> bool:
            return self.sample(state)

    return _SpaceSampler


def _state_space(kind: str, radius: float, yaw_scale: float, bounds=None) -> Any:
    """An OMPL state space: "rs" Reeds-Shepp or "dubins" of radius, "se2" with the
    heading weighed by yaw_scale; x and y bounded by bounds (xmin, ymin, xmax, ymax)."""
    from ompl import base as ob

    if kind == "se2":
        space = ob.SE2StateSpace()
        space.setSubspaceWeight(1, yaw_scale)
    elif kind == "dubins":
        space = ob.DubinsStateSpace(radius)
    else:
        space = ob.ReedsSheppStateSpace(radius)
    if bounds is not None:
        box = ob.RealVectorBounds(2)
        box.setLow(0, bounds[0])
        box.setHigh(0, bounds[2])
        box.setLow(1, bounds[1])
        box.setHigh(1, bounds[3])
        space.setBounds(box)
    return space


def _set_yaw(state: Any, pose: np.ndarray) -> None:
    """OMPL's yaw is the heading from +x; ours is from +y (forward = -sin, cos)."""
    state.setX(float(pose[0]))
    state.setY(float(pose[1]))
    state.setYaw((float(pose[2]) + _QUARTER + math.pi) % _TAU - math.pi)


def _pose_of(state: Any) -> np.ndarray:
    return np.array(
        [state.getX(), state.getY(), (state.getYaw() - _QUARTER + math.pi) % _TAU - math.pi]
    )


class _Curves:
    """Distances and curves of one OMPL space kept apart from the plan's
    SpaceInformation (the validator may hold it without holding si)."""

    def __init__(self, kind: str, radius: float, yaw_scale: float) -> None:
        from ompl import base as ob

        self.space = _state_space(kind, radius, yaw_scale)
        self._si = ob.SpaceInformation(self.space)
        self._p, self._q, self._scratch = (self._si.allocState() for _ in range(3))

    def distance(self, a: np.ndarray, b: np.ndarray) -> float:
        _set_yaw(self._p, a)
        _set_yaw(self._q, b)
        return float(self.space.distance(self._p, self._q))

    def poses(self, a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
        """Poses along the space's curve a -> b (its interpolation) at most `step` of
        curve apart, a and b exactly at the ends."""
        return self.sampled(a, b, step)[1]

    def sampled(self, a: np.ndarray, b: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
        """The fractions of the curve a -> b at most `step` of curve apart, and the poses
        there (a and b exactly)."""
        _set_yaw(self._p, a)
        _set_yaw(self._q, b)
        n = max(1, math.ceil(self.space.distance(self._p, self._q) / step))
        t = np.linspace(0.0, 1.0, n + 1)
        return t, self._at(a, b, t)

    def refined(
        self, a: np.ndarray, b: np.ndarray, t: np.ndarray, out: np.ndarray, turn: float
    ) -> np.ndarray:
        """The poses out at fractions t of the curve a -> b (from sampled()), with more
        where needed for consecutive headings to differ by at most about turn (rad)
        and a pose at each cusp (where the curve turns from forwards to backwards or
        back)."""
        _set_yaw(self._p, a)
        _set_yaw(self._q, b)
        k = np.ceil(np.abs(_wrap(np.diff(out[:, 2]))) / turn).astype(int)
        more = [t[i] + (t[i + 1] - t[i]) * np.arange(1, k[i]) / k[i] for i in np.flatnonzero(k > 1)]
        if more:
            t, out = self._with(a, b, t, out, np.concatenate(more))
        cusps = [
            self._cusp(t[i], t[i + 1], out[i])
            for i in np.flatnonzero(chord_slip(out) > _CUSP_SLIP * turn)
        ]
        if cusps:
            t, out = self._with(a, b, t, out, np.array(cusps))
        return out

    def _at(self, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Poses at fractions t of the curve between the states p and q (a, b at 0, 1)."""
        out = np.empty((len(t), 3))
        for i, ti in enumerate(t.tolist()):
            if ti <= 0.0:
                out[i] = a
            elif ti >= 1.0:
                out[i] = b
            else:
                self.space.interpolate(self._p, self._q, ti, self._scratch)
                out[i] = _pose_of(self._scratch)
        return out

    def _with(self, a, b, t: np.ndarray, out: np.ndarray, extra: np.ndarray):
        """t and out with the poses at the fractions extra merged in, in order."""
        extra = extra[(extra > 0.0) & (extra < 1.0)]
        t_all = np.concatenate([t, extra])
        order = np.argsort(t_all, kind="stable")
        t_all, out_all = t_all[order], np.concatenate([out, self._at(a, b, extra)])[order]
        keep = np.concatenate([[True], np.diff(t_all) > _SAME_FRACTION])
        return t_all[keep], out_all[keep]

    def _cusp(self, t0: float, t1: float, start: np.ndarray) -> float:
        """The fraction in [t0, t1] where the curve gets farthest from start along
        start's axis: its cusp, where it turns from forwards to backwards or back."""
        axis = np.array([-math.sin(start[2]), math.cos(start[2])])

        def reach(t: float) -> float:
            self.space.interpolate(self._p, self._q, t, self._scratch)
            return abs(float((_pose_of(self._scratch)[:2] - start[:2]) @ axis))

        lo, hi = t0, t1
        for _ in range(_CUSP_ROUNDS):
            m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
            if reach(m1) < reach(m2):
                lo = m1
            else:
                hi = m2
        return (lo + hi) / 2


def chord_slip(poses: np.ndarray) -> np.ndarray:
    """Each chord's angle between its direction and its mean heading, modulo pi (rad):
    about half its turn along a curve, more across a cusp; 0 for a chord of no length."""
    d = np.diff(poses[:, :2], axis=0)
    mid = poses[:-1, 2] + _wrap(np.diff(poses[:, 2])) / 2
    off = np.abs(_wrap(2 * (motion_heading(d) - mid))) / 2
    return np.where(np.hypot(d[:, 0], d[:, 1]) > 0, off, 0.0)


def drive_polyline(samples: np.ndarray, reverse: bool, still: float) -> np.ndarray:
    """The tracked machine along the polyline through the samples' points (poses along
    a curve): from the first sample, a pivot at each vertex to the next chord's heading
    of travel, each chord driven straight (backwards where the curve backs along it and
    reversing is allowed), a pivot to the last sample's heading. Pivots that turn by
    nothing are left out and drives that continue one line are one drive; a curve of
    no length is the pivot [first, last]."""
    xy = samples[:, :2]
    d = np.diff(xy, axis=0)
    if float(np.hypot(*d.T).sum()) <= still:
        return samples[[0, -1]]
    psi = motion_heading(d)
    if reverse:
        theta = samples[:, 2]
        mid = theta[:-1] + _wrap(theta[1:] - theta[:-1]) / 2
        back = _wrap(psi + math.pi)
        psi = np.where(np.abs(_wrap(back - mid)) < np.abs(_wrap(psi - mid)), back, psi)
    n = len(d)
    out = np.empty((2 * n + 2, 3))
    out[0], out[-1] = samples[0], samples[-1]
    out[1:-1:2, :2], out[2:-1:2, :2] = xy[:-1], xy[1:]
    out[1:-1:2, 2] = out[2:-1:2, 2] = psi
    return _merge_drives(out)


def _merge_drives(poses: np.ndarray) -> np.ndarray:
    """poses without the pivots that turn by nothing and with the drives that continue
    one line taken as one (the first and last pose kept exactly)."""
    same_xy = (np.diff(poses[:, :2], axis=0) == 0).all(axis=1)
    same_heading = np.abs(_wrap(np.diff(poses[:, 2]))) <= _SAME_HEADING
    idle = np.concatenate([[False], same_xy & same_heading])
    if idle[-1]:  # keep the last pose itself, drop the one before it
        idle[-1] = False
        idle[np.flatnonzero(~idle[:-1])[-1]] = True
    poses = poses[~idle]
    if len(poses) < 3:
        return poses
    d1, d2 = np.diff(poses[:-1, :2], axis=0), np.diff(poses[1:, :2], axis=0)
    level = np.abs(_wrap(poses[1:-1, 2] - poses[:-2, 2])) <= _SAME_HEADING
    level &= np.abs(_wrap(poses[2:, 2] - poses[1:-1, 2])) <= _SAME_HEADING
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    scale = np.hypot(*d1.T) * np.hypot(*d2.T)
    through = level & ((d1 * d2).sum(axis=1) > 0) & (np.abs(cross) <= _COLLINEAR * scale)
    return poses[np.concatenate([[True], ~(through & (scale > 0)), [True]])]


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (np.asarray(angle) + math.pi) % _TAU - math.pi


def _followed(curves: _Curves, run: OmplRun, reverse: bool) -> Way:
    """The Way that follows the curves' curve a -> b (tracked): rule tests on its poses
    every first_m, then every coarse_m of curve, then drive_polyline() through its
    poses refined to _CURVE_TURN of heading between them."""
    still = run.space.still

    def way(a: np.ndarray, b: np.ndarray) -> np.ndarray | str:
        reason = run.rule_problem(curves.poses(a, b, run.first_m), run.first_m)
        if reason:
            return reason
        t, coarse = curves.sampled(a, b, run.coarse_m)
        reason = run.rule_problem(coarse, run.coarse_m)
        if reason:
            return reason
        return drive_polyline(curves.refined(a, b, t, coarse, _CURVE_TURN), reverse, still)

    return way


def _curve_way(curves: _Curves, run: OmplRun, step: float) -> Way:
    """The Way of the Reeds-Shepp space: rule tests on the curve's poses every first_m,
    then every coarse_m of curve, then its poses every `step` of curve (the chords
    driven)."""

    def way(a: np.ndarray, b: np.ndarray) -> np.ndarray | str:
        reason = run.rule_problem(curves.poses(a, b, run.first_m), run.first_m)
        reason = reason or run.rule_problem(curves.poses(a, b, run.coarse_m), run.coarse_m)
        return reason or _merge_drives(curves.poses(a, b, step))

    return way


def _space_information(
    problem: Problem, setup: _Setup, run: OmplRun, valid_sampler: bool
) -> _Space:
    """The SpaceInformation with its validity checker, motion validator and sampler."""
    from ompl import base as ob

    kind = "se2" if setup.space == "se2" else "rs"
    si = ob.SpaceInformation(_state_space(kind, setup.radius, setup.yaw_scale, run.space.bounds))
    metric = _Curves(kind, setup.radius, setup.yaw_scale)
    region, curves = run.space, metric
    if setup.space == "tracked":
        ways: list[Way] = [region.turn_drive_turn]
        if setup.follow_curves:
            reverse = problem.motion.reverse
            if not reverse or setup.curve_radius != setup.radius:  # forwards only: Dubins
                kind_c = "rs" if reverse else "dubins"
                curves = _Curves(kind_c, setup.curve_radius, setup.yaw_scale)

            ways.append(_followed(curves, run, reverse))
    elif setup.space == "se2":
        ways = [lambda a, b: np.stack([a, b])]
    else:
        ways = [_curve_way(metric, run, setup.curve_step)]
    symmetric = setup.space == "se2" or problem.motion.reverse
    motions = Motions(run, tuple(ways), metric.distance, symmetric)

    # The start and goal states map to the query's poses exactly.
    pinned: dict[Key, np.ndarray] = {}
    probe = si.allocState()
    for pose in (problem.start_pose, problem.goal_pose):
        _set_yaw(probe, pose)
        pinned[(probe.getX(), probe.getY(), probe.getYaw())] = pose

    def to_pose(state: Any) -> np.ndarray:
        exact = pinned.get((state.getX(), state.getY(), state.getYaw()))
        return exact.copy() if exact is not None else _pose_of(state)

    start, goal = problem.start_pose, problem.goal_pose

    def motion(a: Any, b: Any) -> bool:
        return motions.validate(to_pose(a), to_pose(b), start, goal)

    si.setStateValidityChecker(
        lambda state: run.state_ok_xy(state.getX(), state.getY(), state, to_pose)
    )
    si.setMotionValidator(_validator_class()(si, motion))
    if valid_sampler:
        rng = np.random.default_rng(ompl_seed(problem.seed))

        def draw() -> np.ndarray:
            return sample_poses(region, _SAMPLER_CHUNK, rng)

        sampler = _sampler_class()
        si.setValidStateSamplerAllocator(lambda si_: sampler(si_, draw, run.state_ok, _set_yaw))
    si.setup()
    return _Space(si, to_pose, _set_yaw, motions, (metric, curves))


def sample_poses(space: PlanningSpace, n: int, rng: np.random.Generator) -> np.ndarray:
    """n poses for PRM*'s roadmap, shuffled: a quarter space.sample() over the region
    (headings within the rule about the local axis, any heading in a junction: the
    manoeuvres), three quarters route_poses() (near the route, facing along it, so
    that they turn round its corners as a path along it does). Measured on the 1 km
    relocation of mine-network.toml (seed 0, 10.5 s): thirds of region, near the
    route and facing along it timed out with 56 milestones; this mix solved in 7.8 s."""
    k = n // 4
    poses = np.vstack([space.sample(k, rng), route_poses(space, n - k, rng)])
    return poses[rng.permutation(len(poses))]


def route_poses(space: PlanningSpace, n: int, rng: np.random.Generator) -> np.ndarray:
    """n poses near the shortest route (space.sample_route_points), each heading along
    the route's chord over a machine length about the point's projection on it,
    within theta_max of that, either way where the local axis is two-way or in a
    junction. Where there is no route, space.sample()."""
    route = space.route
    if route is None or len(route.line) < 2 or route.length <= 0:
        return space.sample(n, rng)
    points = space.sample_route_points(n, rng)
    line = shapely.LineString(route.line)
    s = shapely.line_locate_point(line, shapely.points(points))
    half = space.scene.footprint.length / 2
    ends = [
        shapely.get_coordinates(
            shapely.line_interpolate_point(line, np.clip(s + d, 0, line.length))
        )
        for d in (-half, half)
    ]
    along = motion_heading(ends[1] - ends[0])
    _, two_way, junction = space.local_axis(points)
    flip = (two_way | junction) & (rng.random(n) < 0.5)
    theta = along + np.where(flip, math.pi, 0.0) + (2 * rng.random(n) - 1) * space.theta_max
    return np.column_stack([points, _wrap(theta)])


def _first_solution_watch(planner: Any, stats: dict[str, Any]) -> Any:
    """A termination condition that never fires and records in stats when the
    planner's best cost first became finite (first_solution_s, first_solution_cost);
    OMPL's intermediate-solution callback cannot be set from Python."""
    from ompl import base as ob

    t0 = time.perf_counter()

    def watch() -> bool:
        if "first_solution_s" not in stats:
            cost = planner.bestCost().value()
            if math.isfinite(cost):
                stats["first_solution_s"] = time.perf_counter() - t0
                stats["first_solution_cost"] = cost
        return False

    return ob.PlannerTerminationCondition(watch)


def _problem_definition(
    sp: _Space, problem: Problem, factor: float, stats: dict[str, Any]
) -> tuple[Any, float]:
    """The ProblemDefinition (start, goal, path-length objective) and its cost threshold."""
    from ompl import base as ob

    si = sp.si
    start, goal = si.allocState(), si.allocState()
    sp.set_state(start, problem.start_pose)
    sp.set_state(goal, problem.goal_pose)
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


def _simplify(path: Any, si: Any, run: OmplRun, seconds: float, smooth: bool) -> None:
    """Shorten (and smooth) path in place with OMPL's PathSimplifier, for at most seconds.

    The steps of PathSimplifier.simplify (shortcuts, B-spline smoothing, vertex
    reduction and collapsing), called from here so that the deadline can stop a
    step midway: past it every motion is refused, which each step takes as
    "leave the path as it is". simplify() itself looks at its deadline only
    between steps (one step can take longer than the whole cap), and its final
    checkAndRepair() would overwrite states with unchecked samples if a check
    were refused. smooth: the B-spline step, which subdivides the path's
    motions as straight lines in the state space; only se2's motions are, and
    for turn-drive-turn every new waypoint is two more pivots.
    """
    from ompl import geometric as og

    simplifier = og.PathSimplifier(si)
    run.refuse_after = time.perf_counter() + seconds
    try:
        for _ in range(_SIMPLIFY_ROUNDS):
            for _ in range(6):
                if not simplifier.partialShortcutPath(path) or run.refusing():
                    break
            if smooth:
                simplifier.smoothBSpline(path, 3, path.length() / 100.0)
            more = simplifier.reduceVertices(path)
            simplifier.collapseCloseVertices(path)
            for _ in range(5):
                if not more:
                    break
                more = simplifier.reduceVertices(path)
            if not more or run.refusing():
                break
    finally:
        run.refuse_after = math.inf


def valid_share(space: PlanningSpace) -> float:
    """The share of uniform SE2 samples over the region's box that lie in the region
    and keep the heading rule (estimated: area share times the rule's heading share)."""
    x0, y0, x1, y1 = space.bounds
    box = max((x1 - x0) * (y1 - y0), 1e-12)
    heading = min(1.0, 2 * space.theta_max / _TAU * (2 if _two_way(space) else 1))
    return max(space.area_m2 / box, 1e-6) * heading


def _two_way(space: PlanningSpace) -> bool:
    """Whether the axes near the start are two-way (the heading rule holds either way)."""
    _, two_way, _ = space.local_axis(space.start[None, :2])
    return bool(two_way[0])


# ----- the six registered planners ------------------------------------------------
class OmplRRTstar(OmplPlanner):
    """OMPL RRT* (asymptotically optimal tree), stops at a cost threshold.

    Defaults: budget 2.5 s, cost_threshold_factor 1.1, range_m 0 (OMPL's);
    the other parameters are those of OmplParams.
    """

    ompl_class = "RRTstar"
    watch_first_solution = True
    default_budget_s = 2.5

    @dataclass(frozen=True)
    class Params(OmplOptimizingTreeParams):
        cost_threshold_factor: float = 1.1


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


class OmplBITstar(OmplPlanner):
    """OMPL BIT* (batch informed trees), stops at a cost threshold.

    Defaults: budget 2 s, cost_threshold_factor 1.1; batches of OMPL's 100
    samples divided by the share of uniform samples that can be valid
    (valid_share: the region's share of its box, times the heading rule's
    share of the circle), or one valid sample per (2 theta_max yaw_scale_m)^2
    of region where that is more, at most 200000 (stats["samples_per_batch"]);
    the other parameters are those of OmplParams.
    """

    ompl_class = "BITstar"
    watch_first_solution = True
    default_budget_s = 2.0

    def configure(self, planner: Any, sp: _Space, setup: _Setup) -> None:
        space = sp.motions.run.space
        spacing = 2 * space.theta_max * setup.yaw_scale  # the tree planners' default range
        valid = max(_BITSTAR_BATCH, math.ceil(space.area_m2 / spacing**2))
        batch = min(_MAX_BATCH, math.ceil(valid / valid_share(space)))
        sp.motions.run.stats["samples_per_batch"] = batch
        planner.setSamplesPerBatch(int(batch))

    def expansions(self, planner: Any, si: Any, run: OmplRun) -> int:
        """BIT*'s iterations: its getPlannerData leaks the SpaceInformation in OMPL
        2.0.1 (a C++ reference cycle that nanobind reports at exit)."""
        return int(planner.numIterations())

    @dataclass(frozen=True)
    class Params(OmplOptimizingParams):
        cost_threshold_factor: float = 1.1


class OmplPRMstar(OmplPlanner):
    """OMPL PRM* (asymptotically optimal roadmap), stops at a cost threshold.

    Defaults: budget 3 s, cost_threshold_factor 1.1; its samples come from
    space.sample() and near the route facing along it (sample_poses); the other
    parameters are those of OmplParams. The roadmap is undirected: it
    assumes that a motion can be driven both ways, which holds while the
    motion model allows reversing (without it, the re-check of the solution
    in its own direction rejects a path that needs a motion backwards).
    """

    ompl_class = "PRMstar"
    default_budget_s = 3.0
    valid_sampler = True

    @dataclass(frozen=True)
    class Params(OmplOptimizingParams):
        cost_threshold_factor: float = 1.1


class OmplInformedRRTstar(OmplPlanner):
    """OMPL Informed RRT* (RRT* with informed sampling), stops at a cost threshold.

    Defaults: budget 2.5 s (as RRT*), cost_threshold_factor 1.1, range_m 0
    (OMPL's); the other parameters are those of OmplParams.
    """

    ompl_class = "InformedRRTstar"
    watch_first_solution = True
    default_budget_s = 2.5

    @dataclass(frozen=True)
    class Params(OmplOptimizingTreeParams):
        cost_threshold_factor: float = 1.1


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
    motions into the goal from a state on a shortest start-goal way in the
    space's distance (Motions.on_goal_ray): that connect is trapped at its
    first step and the search goes on as usual (stats["goal_ray_refusals"]
    counts them). A sampled state lies on that way with probability zero,
    so no other motion is refused; the direct start-goal motion itself can
    still be reached by the simplification after solve(), where the refusal
    is off. Its connect step can also loop forever once its best cost equals
    the start-goal distance; Motions.spinning() ends that loop
    (stats["repeat_refusals"]).
    """

    ompl_class = "AORRTC"
    default_budget_s = 1.5
    # AORRTC simplifies every new solution with atLeastOnce = true, so one full
    # simplification can run after its deadline.
    overrun_fraction = 0.25
    refuse_goal_ray = True
    simplifies_in_solve = True

    def expansions(self, planner: Any, si: Any, run: OmplRun) -> int:
        """States AORRTC generated and checked: it exposes no planner data."""
        return run.state_checks

    @dataclass(frozen=True)
    class Params(OmplOptimizingTreeParams):
        cost_threshold_factor: float = 1.1
