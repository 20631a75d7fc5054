"""ompl-control-kpiece: a kinodynamic baseline, OMPL's control-based KPIECE1.

The machine is a tracked vehicle (a unicycle): the controls are the speed v
in [-v_max, v_max] (v >= 0 when the motion model forbids reversing) and the
turn rate w in [-w_max, w_max] (|w| <= |v| / min_turn_radius when it forbids
pivots). A control held for a time t moves the pose along an arc of
curvature w / v in closed form, or turns it in place when v = 0. KPIECE1
picks the controls at random and grows a tree of such arcs; it never steers
to a pose, so it lands near the goal, not on it.

The state space is a RealVectorStateSpace(3) over (x, y, reach * theta),
x and y bounded by the box of the planning region (problem.space, the one
planning space of every planner), theta within a turn either way of the
start's heading (KPIECE integrates the heading without wrapping it). A
state is valid when its origin lies in the region and its heading keeps
the rule about the local axis (lifted in junctions), as the geometric
planners' states. The goal is the ball of radius goal_tol around the
query's goal in that distance, so a state inside it meets both the
position tolerance and the heading tolerance; the goal's heading is taken
on the branch nearest the start's. KPIECE searches until it reaches that
ball, the work budget (max_propagations) or the time budget, and its
closest approach is the path it found. That path is returned when it ends
within approach_m of the goal, with its goal error in stats (goal_error_m,
goal_heading_error_deg); the runner counts it solved only when it meets
the scenario's tolerance. KPIECE's grid is a projection on (x, y), 20
cells across each extent of the box.

Collisions. Each propagation step is checked under the collision model
(OmplRun.path_free, as in the geometric planners: certified by
geometry.certify, or sampled); the returned path, one pose per propagation
step, is checked over its continuous motion (linear interpolation between
the poses, as the validator reads it) the same way. A path that fails it is not
returned. Between two poses the heading changes by at most w_max * step_s,
so a chord of an arc slips by at most half that against the machine's axis
(0.5 degrees by default).

Seeding, start and goal checks, the deadline and the stats are those of
planners/ompl_planners.py (OmplRun). The work budget makes a seed
reproducible on any machine: KPIECE stops after max_propagations
propagation steps (each one state propagated and checked) unless the time
budget stops it first.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from tunnelbench.geometry import wrap
from tunnelbench.geometry.space import PlanningSpace
from tunnelbench.planners.base import Planner, PlanResult, Problem, Status, register
from tunnelbench.planners.ompl_planners import OmplRun, check_collision_params, post_s, timed_out

_CELLS = 20  # KPIECE grid cells across each extent of the (x, y) projection
_CERTIFY_FRACTION = 0.1  # share of the budget kept for checking the returned path


@dataclass(frozen=True)
class KpieceParams:
    """Parameters of ompl-control-kpiece (the defaults in brackets).

    The defaults scale with the machine: at full speed and turn rate one
    propagation step moves the pose by 5% of the machine's length and turns
    it by 1 degree (0.47 m for the 9.4 m roadheader, 1.8 cm for the 0.37 m
    lab robot), and a control is held for up to one machine length. Time
    here parametrizes the motion; it is not a schedule. The heading change
    per step bounds the slip of the returned path's chords (half of it),
    the distance per step only how far KPIECE reaches with its work budget:
    at 1% of the length per step it did not get past the lab's obstacles in
    16000 steps.

    collision ["exact"], motion_check ["auto"]: as for the geometric OMPL
        planners; motion_check applies to the returned path.
    v_max_m_s [0]: top speed; 0 means half the machine's length per second.
    w_max_deg_s [10]: top turn rate (degrees per second).
    step_s [0.1]: propagation step (s).
    min_steps [1], max_steps [20]: how long KPIECE holds a control, in steps.
    max_propagations [6000]: work budget, in propagation steps; 0 means only
        the time budget (then a seed does not reproduce across machines).
    approach_m [0]: the path is returned only if it ends this close to the
        goal; 0 means a quarter of the machine's length.
    """

    collision: str = "exact"
    motion_check: str = "auto"
    v_max_m_s: float = 0.0
    w_max_deg_s: float = 10.0
    step_s: float = 0.1
    min_steps: int = 1
    max_steps: int = 20
    max_propagations: int = 6000
    approach_m: float = 0.0

    def check(self) -> str:
        problem = check_collision_params(self.collision, self.motion_check)
        if problem:
            return problem
        for name in ("v_max_m_s", "approach_m", "max_propagations"):
            if getattr(self, name) < 0:
                return f"{name} must be >= 0 (got {getattr(self, name)})"
        for name in ("w_max_deg_s", "step_s"):
            if not getattr(self, name) > 0:
                return f"{name} must be > 0 (got {getattr(self, name)})"
        if not 1 <= self.min_steps <= self.max_steps:
            return f"need 1 <= min_steps <= max_steps (got {self.min_steps}, {self.max_steps})"
        return ""


@dataclass(frozen=True)
class Unicycle:
    """The tracked machine's controls and their closed-form motion."""

    v_max: float  # m/s
    w_max: float  # rad/s
    reverse: bool
    pivot: bool
    min_turn_radius: float

    def move(self, pose: tuple[float, float, float], v: float, w: float, t: float) -> tuple:
        """The pose after holding speed v and turn rate w for t seconds.

        The pose moves along the chord of its arc: length v t sinc(w t / 2),
        at the mean heading theta + w t / 2 (exact for every curvature, a
        pivot when v = 0). Without pivots |w| is held to |v| / min_turn_radius.
        """
        x, y, theta = pose
        if not self.pivot:
            bound = abs(v) / self.min_turn_radius
            w = min(max(w, -bound), bound)
        turn = w * t
        half = turn / 2
        chord = v * t * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        mid = theta + half
        return (x - chord * math.sin(mid), y + chord * math.cos(mid), theta + turn)


@register("ompl-control-kpiece")
class OmplControlKPIECE(Planner):
    """OMPL control-based KPIECE1 with a tracked-vehicle model (kinodynamic; lands near the goal).

    Defaults: budget 5 s, 6000 propagation steps (1.4 s on a quiet machine
    here, up to 2.6 s at a load of 3 on 2 cores: the budget leaves room for
    the work budget to stop the search, so that a seed reproduces); the
    other parameters are those of KpieceParams.
    """

    deterministic: ClassVar[bool] = False
    default_budget_s: ClassVar[float] = 5.0
    Params = KpieceParams

    def plan(self, problem: Problem) -> PlanResult:
        p = self.params
        run = OmplRun.open(problem, p.collision, p.motion_check)
        refused = run.refusal()
        if refused:
            return run.result(refused.status, None, refused.message)
        region = _Region.of(problem.space)
        fp = problem.scene.footprint
        motion = problem.motion
        model = Unicycle(
            v_max=p.v_max_m_s or 0.5 * fp.length,
            w_max=math.radians(p.w_max_deg_s),
            reverse=motion.reverse,
            pivot=motion.pivot,
            min_turn_radius=motion.min_turn_radius,
        )
        status, path, message = self._solve(problem, model, region, run)
        return run.result(status, path, message)

    def _solve(
        self, problem: Problem, model: Unicycle, region: _Region, run: OmplRun
    ) -> tuple[Status, np.ndarray | None, str]:
        """Everything that touches OMPL objects; they all die when this returns."""
        run.stats["propagations"] = 0
        si, to_pose = _control_space(problem, model, self.params, region, run)
        pdef = _goal_region(si, problem, region, run)
        reserve = post_s(problem.time_budget_s) + _CERTIFY_FRACTION * problem.time_budget_s
        t0 = time.perf_counter()
        status_text = self._search(si, pdef, reserve, run)
        run.stats["search_time_s"] = time.perf_counter() - t0
        run.stats["planner_status"] = status_text
        if not pdef.hasSolution():
            late = timed_out(status_text, run.deadline, reserve)
            return Status.TIMEOUT if late else Status.FAILED, None, f"OMPL: {status_text}"
        path = pdef.getSolutionPath()
        run.stats["controls"] = path.getControlCount()
        run.stats["duration_s"] = float(sum(path.getControlDurations()))
        path.interpolate()  # one state per propagation step (propagated again)
        run.stats["propagations"] = run.stats["expansions"]
        poses = np.array([to_pose(s) for s in path.getStates()], dtype=float)
        return _finish(poses, problem, self.params, region, run)

    def _search(self, si: Any, pdef: Any, reserve: float, run: OmplRun) -> str:
        """Run KPIECE1 until the goal ball, the work budget or the deadline; its status."""
        from ompl import base as ob
        from ompl import control as oc

        planner = oc.KPIECE1(si)
        planner.setProblemDefinition(pdef)
        planner.setup()
        solve_s = run.deadline.remaining() - reserve
        if solve_s <= 0:
            return "no time left to solve"
        ptc = ob.timedPlannerTerminationCondition(solve_s)
        cap = self.params.max_propagations
        if cap > 0:
            stats = run.stats

            def worked() -> bool:
                return stats["propagations"] >= cap

            ptc = ob.plannerOrTerminationCondition(ptc, ob.PlannerTerminationCondition(worked))
        result = planner.solve(ptc)
        del ptc
        run.stats["expansions"] = run.stats["propagations"]
        return result.asString()


def _control_space(
    problem: Problem, model: Unicycle, p: KpieceParams, box: _Region, run: OmplRun
) -> tuple:
    """The control SpaceInformation (bounds, projection, propagator, validity) and to_pose."""
    from ompl import base as ob
    from ompl import control as oc

    scale = problem.scene.footprint.reach
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    yaw_lo, yaw_hi = box.theta_lo * scale, box.theta_hi * scale
    for i, (low, high) in enumerate(((box.x_lo, box.x_hi), (box.y_lo, box.y_hi), (yaw_lo, yaw_hi))):
        bounds.setLow(i, low)
        bounds.setHigh(i, high)
    space.setBounds(bounds)
    cells = [(box.x_hi - box.x_lo) / _CELLS, (box.y_hi - box.y_lo) / _CELLS]
    projection = ob.RealVectorOrthogonalProjectionEvaluator(space, cells, [0, 1])
    space.registerDefaultProjection(projection)
    controls = oc.RealVectorControlSpace(space, 2)
    cbounds = ob.RealVectorBounds(2)
    cbounds.setLow(0, -model.v_max if model.reverse else 0.0)
    cbounds.setHigh(0, model.v_max)
    cbounds.setLow(1, -model.w_max)
    cbounds.setHigh(1, model.w_max)
    controls.setBounds(cbounds)
    si = oc.SpaceInformation(space, controls)

    def to_pose(s: Any) -> tuple[float, float, float]:
        return (s[0], s[1], s[2] / scale)

    si.setStatePropagator(_propagator(model, box, scale, run))
    si.setStateValidityChecker(lambda s: box.holds(to_pose(s)))
    si.setPropagationStepSize(p.step_s)
    si.setMinMaxControlDuration(p.min_steps, p.max_steps)
    si.setup()
    return si, to_pose


@dataclass(frozen=True, eq=False)
class _Region:
    """The states: origin in the planning region, heading within the rule about the
    local axis (space.heading_ok) and within a turn either way of the start's heading;
    x, y and theta bounded by the region's box and those headings."""

    x_lo: float
    x_hi: float
    y_lo: float
    y_hi: float
    theta_lo: float
    theta_hi: float
    space: PlanningSpace

    @classmethod
    def of(cls, space: PlanningSpace) -> _Region:
        x0, y0, x1, y1 = space.bounds
        theta = float(space.start[2])
        return cls(x0, x1, y0, y1, theta - 2 * math.pi, theta + 2 * math.pi, space)

    @property
    def blocked_theta(self) -> float:
        """A heading that holds() rejects (a propagation step that collided)."""
        return self.theta_hi + 1.0

    def holds(self, pose: tuple[float, float, float]) -> bool:
        poses = np.asarray(pose, dtype=float).reshape(1, 3)
        return (
            self.theta_lo <= pose[2] <= self.theta_hi
            and bool(self.space.inside(poses)[0])
            and bool(self.space.heading_ok(poses)[0])
        )

    def goal_heading(self, theta: float) -> float:
        """theta on the branch nearest the start's heading."""
        start = float(self.space.start[2])
        return start + float(wrap(theta - start))


def _propagator(model: Unicycle, box: _Region, scale: float, run: OmplRun) -> Any:
    """OMPL's state propagator: one step of the unicycle, and the step's collision check.

    OMPL's control planners check only the states at the step ends; the
    motion between them (the chord that the returned path's linear
    interpolation drives) is checked here, by the plan's certified or sampled
    motion check. A blocked step returns a state beyond the heading limit,
    which the validity checker rejects, so the propagation stops before it.
    """
    stats = run.stats
    blocked = box.blocked_theta * scale

    def propagate(start: Any, control: Any, duration: float, result: Any) -> None:
        stats["propagations"] += 1
        a = (start[0], start[1], start[2] / scale)
        x, y, theta = model.move(a, control[0], control[1], duration)
        result[0], result[1], result[2] = x, y, theta * scale
        b = (result[0], result[1], result[2] / scale)  # as the next step and the path read it
        if not (box.holds(b) and run.path_free(np.array([a, b]))):
            result[2] = blocked

    return propagate


def _goal_region(si: Any, problem: Problem, box: _Region, run: OmplRun) -> Any:
    """The ProblemDefinition: the start, and the goal ball of radius goal_tol.

    In the distance sqrt(dx^2 + dy^2 + (reach dtheta)^2) the ball's radius is
    at most goal_tol and at most reach x goal_heading_tol, so a state inside
    it meets both tolerances. The goal's heading is taken on the branch that
    the start's heading continues (the same angle up to turns).
    """
    from ompl import base as ob

    scale = problem.scene.footprint.reach
    start, goal = si.allocState(), si.allocState()
    goal_pose = (*problem.goal[:2], box.goal_heading(problem.goal[2]))
    for state, pose in ((start, problem.start), (goal, goal_pose)):
        state[0], state[1], state[2] = float(pose[0]), float(pose[1]), float(pose[2]) * scale
    radius = min(problem.goal_tol, scale * problem.goal_heading_tol)
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal, radius)
    run.stats["goal_region_m"] = radius
    return pdef


def _finish(
    poses: np.ndarray, problem: Problem, p: KpieceParams, box: _Region, run: OmplRun
) -> tuple[Status, np.ndarray | None, str]:
    """The found path with its goal error, if it ends near the goal and is free."""
    stats = run.stats
    end, goal = poses[-1], problem.goal_pose
    error = float(np.hypot(*(end[:2] - goal[:2])))
    heading_error = float(abs(wrap(end[2] - goal[2])))
    stats["goal_error_m"] = error
    stats["goal_heading_error_deg"] = math.degrees(heading_error)
    reached = error <= problem.goal_tol and heading_error <= problem.goal_heading_tol
    stats["approximate"] = not reached
    poses[0] = problem.start
    approach = p.approach_m or 0.25 * problem.scene.footprint.length
    where = f"ends {error:.4f} m and {math.degrees(heading_error):.2f} deg from the goal"
    if error > approach:  # KPIECE spent its time or work budget farther away
        return Status.TIMEOUT, None, f"closest approach {where} (farther than {approach:g} m)"
    if not run.path_free(poses):
        return Status.FAILED, None, f"the path found ({where}) collides between its poses"
    if not all(box.holds(tuple(pose)) for pose in poses[1:].tolist()):
        return Status.FAILED, None, f"the path found ({where}) leaves its states' region"
    return Status.SOLVED, poses, "" if reached else f"approximate: {where}"
