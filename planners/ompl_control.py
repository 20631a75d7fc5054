"""ompl-control-kpiece and ompl-control-rrt: kinodynamic baselines, OMPL's control-based
KPIECE1 and RRT with the tracked machine's controls.

The machine is a tracked vehicle (a unicycle): the controls are the speed v
in [-v_max, v_max] (v >= 0 when the motion model forbids reversing) and the
turn rate w in [-w_max, w_max] (|w| <= |v| / min_turn_radius when it forbids
pivots). A control held for a time t moves the pose along an arc of
curvature w / v in closed form, or turns it in place when v = 0. Both
planners pick controls at random and grow a tree of such arcs; neither
steers to a pose, so the tree reaches a goal region, and an exact
turn-drive-turn (pivot, straight drive, pivot: space.turn_drive_turn) joins
the reached state to the goal.

The state space is a RealVectorStateSpace(3) over (u, v, yaw_scale_m *
theta): (u, v) the pose's origin in a frame aligned with the smallest
rectangle round the planning region (problem.space, the one planning space
of every planner), bounded by that rectangle, and theta within a turn either
way of the start's heading (the planners integrate the heading without
wrapping it). A
state is valid when its origin lies in the region and its heading keeps the
rule about the local axis (lifted in junctions), as the geometric planners'
states.

The goal region (a GoalSampleableRegion): the states whose origin lies within
goal_reach_m of the goal's and from which the turn-drive-turn to the goal, or
two of them through a pose on the goal's axis line (half or one machine
length before or behind the goal), or an arc (radius two machine lengths,
half the heading limit of turn, either way) and then the turn-drive-turn, is
a motion the machine may make
(run.motion_ok: the region and the heading rule along it, collisions by the
one certifier). Its distance to a state is the
origin's distance to the goal's, held at the threshold for a state inside the
ball that cannot be joined, so that the search goes on. RRT samples the goal
state with probability goal_bias; KPIECE1 extends from its states nearest the
goal 5% of the time (OMPL's default; the bindings do not reach its
parameters). The returned path is the tree's path to the reached state (one
pose per propagation step) and the joining motion, so it ends on the goal.

What the bindings (OMPL 2.0.1's nanobind module) do not allow, tried here:
a DirectedControlSampler cannot be subclassed from Python ("no constructor
defined") and SimpleDirectedControlSampler has no constructor, so RRT
extends with OMPL's default directed sampler, one random control (k = 1)
held for min_steps to max_steps steps (10 and 10 by default); KPIECE1's goal
bias and border fraction cannot be set (its ParamSet does not convert). Nor can
RRT's state sampler be replaced: StateSpace has no setStateSamplerAllocator,
and a Python subclass's allocDefaultStateSampler is never called, so RRT
samples the region's box uniformly, mostly rock in a bend. Syclop
(oc.SyclopRRT), which would lead the tree along a decomposition of the
tunnel, is bound, but a Python GridDecomposition's project() gets a copy of
the coordinate vector, so what it writes is lost (on a 100 m corridor its
tree got 6 m). The tree reaches the goal region by the planners' own bias;
the exact connection closes the gap.

KPIECE's grid is a projection on (u, v) with square cells of cell_m (a tenth
of the machine's length by default: 0.94 m for the roadheader).

Collisions. Each propagation step is checked as a motion (run.motion_ok, as
in the geometric planners: the region and the heading rule at its densified
poses, collisions certified by geometry.certify, or sampled); the returned
path is checked again the same way, over its continuous motion (linear
interpolation between the poses, as the validator reads it).
A path that fails it is not returned. Between two poses the heading changes
by at most w_max * step_s, so a chord of an arc slips by at most half that
against the machine's axis (1 degree by default).

Seeding, start and goal checks, the deadline and the stats are those of
planners/ompl_planners.py (OmplRun). The work budget makes a seed
reproducible on any machine: the search stops after max_propagations
propagation steps (each one state propagated and checked; by default a
number that grows with the route's length in machine lengths) unless the
goal region is reached or the time budget stops it first.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import shapely

from tunnelbench.geometry import wrap
from tunnelbench.geometry.space import PlanningSpace
from tunnelbench.planners.base import Planner, PlanResult, Problem, Refusal, Status
from tunnelbench.planners.ompl_planners import OmplRun, check_collision_params, post_s, timed_out

_CERTIFY_FRACTION = 0.1  # share of the budget kept for checking the returned path
_ARC_STEP = math.radians(1.0)  # heading change between the poses of a join's arc


@dataclass(frozen=True)
class ControlParams:
    """Parameters of the OMPL control planners (the defaults in brackets).

    The defaults scale with the machine: at full speed and turn rate one
    propagation step moves the pose by 5% of the machine's length and turns
    it by 2 degrees (0.47 m for the 9.4 m roadheader, 1.8 cm for the 0.37 m
    lab robot), and a control is held for up to one machine length (RRT: half
    of one). Time here parametrizes the motion; it is not a schedule. The
    heading change per step bounds the slip of the returned path's chords (half
    of it: 1 degree, the motion model allows 2 by default).

    collision ["exact"], motion_check ["auto"]: as for the geometric OMPL
        planners; motion_check applies to each propagation step and to the
        returned path.
    v_max_m_s [0]: top speed; 0 means half the machine's length per second.
    w_max_deg_s [20]: top turn rate (degrees per second). At full speed the
        roadheader then turns on a 13.5 m radius; at 10 deg/s (27 m) only the
        slower controls followed mine-curve's 30 m bend, and RRT's tree backing
        through it was 70 m from the goal after 8000 steps (22 m at 20 deg/s).
    step_s [0.1]: propagation step (s).
    min_steps [1], max_steps [20]: how long a control is held, in steps (RRT:
        10 and 10, see RrtParams).
    max_propagations [0]: work budget, in propagation steps; 0 means
        propagations_per_length x (1 + the route's length in machine lengths).
    propagations_per_length [2000]: the work budget per machine length of
        route when max_propagations is 0 (3100 steps for the roadheader's 5.2 m
        paper queries, 30000 for mine-curve's 134 m, 12500 for the lab's 2 m).
    goal_reach_m [0]: radius of the goal region about the goal's origin, from
        which the exact turn-drive-turn joins the goal; 0 means half the
        machine's length (4.7 m for the roadheader, 18 cm for the lab robot).
        Within the heading limit the join drives at most theta_max off the
        axis, so it reaches only a cone about the axis: at a quarter of the
        length, RRT's trees came within 1.2 m of goals 1.1 m to the side of
        them and never joined (mine-junction's 34 m drift, mine-curve).
    yaw_scale_m [0]: metres per radian of the heading coordinate, which weighs
        the heading in the state space's distance (RRT's nearest state to a
        sample); 0 means a tenth of the machine's length (0.94 m for the
        roadheader: 20 degrees weigh 0.33 m). The states' headings span two
        turns, so a heavier weight lets the headings of RRT's samples, not
        their positions, pick the state to extend.
    aligned_box [true]: state coordinates in a frame aligned with the planning
        region's smallest enclosing rectangle (a rigid rotation; RRT samples that
        box uniformly, and in a bend it holds less rock than the axis-parallel
        one); false: world x and y over the region's bounding box.
    """

    collision: str = "exact"
    motion_check: str = "auto"
    v_max_m_s: float = 0.0
    w_max_deg_s: float = 20.0
    step_s: float = 0.1
    min_steps: int = 1
    max_steps: int = 20
    max_propagations: int = 0
    propagations_per_length: int = 2000
    goal_reach_m: float = 0.0
    yaw_scale_m: float = 0.0
    aligned_box: bool = True

    def check(self) -> str:
        problem = check_collision_params(self.collision, self.motion_check)
        if problem:
            return problem
        for name in ("v_max_m_s", "goal_reach_m", "max_propagations", "yaw_scale_m"):
            if getattr(self, name) < 0:
                return f"{name} must be >= 0 (got {getattr(self, name)})"
        for name in ("w_max_deg_s", "step_s", "propagations_per_length"):
            if not getattr(self, name) > 0:
                return f"{name} must be > 0 (got {getattr(self, name)})"
        if not 1 <= self.min_steps <= self.max_steps:
            return f"need 1 <= min_steps <= max_steps (got {self.min_steps}, {self.max_steps})"
        return ""


@dataclass(frozen=True)
class KpieceParams(ControlParams):
    """cell_m [0]: side of KPIECE's projection cells on (u, v), in metres; 0 means a
    tenth of the machine's length (0.94 m for the roadheader, 3.7 cm for the lab
    robot)."""

    cell_m: float = 0.0

    def check(self) -> str:
        if self.cell_m < 0:
            return f"cell_m must be >= 0 (got {self.cell_m})"
        return super().check()


@dataclass(frozen=True)
class RrtParams(ControlParams):
    """goal_bias [0.1]: share of RRT's extensions aimed at the goal state (0.05-0.2
    is the usual range; OMPL's default is 0.05). 0.2 was no better on
    mine-junction's 34 m backwards drive (3 seeds).
    intermediate_states [false]: RRT adds every propagation step's state to its
    tree, not only each control's last; on mine-curve's backwards query it got
    no nearer the goal (65-73 m off after 25000 steps, 2 seeds).
    min_steps [10], max_steps [10]: each control is held for ten steps (half a
    machine length at full speed). OMPL adds a motion to the tree only when it
    lasts min_steps, so a control that a collision cuts short is dropped. With
    1 and 20 RRT kept the cut motions: its states piled up against the walls
    (1 cm clear, where the machine can neither pivot nor steer off), and
    backing through mine-curve it ended 4.5 m from the goal after 150000 steps
    (seed 940585806). With 10 and 10 it solved that query in 9 of 9 seeds, in
    4200-29300 steps (13200 median; 17000-53000 and one failure before), and
    forwards in 2400-3400 (3000-8000 before). KPIECE1 keeps 1 and 20: its
    1 km relocation took 135700 steps with 10 and 10, 59000 with 1 and 20."""

    goal_bias: float = 0.1
    intermediate_states: bool = False
    min_steps: int = 10
    max_steps: int = 10

    def check(self) -> str:
        if not 0 <= self.goal_bias <= 1:
            return f"goal_bias must be in [0, 1] (got {self.goal_bias})"
        return super().check()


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


class _OmplControlPlanner(Planner):
    """The shared plan() of the control planners; subclasses make the OMPL planner."""

    deterministic: ClassVar[bool] = False
    default_budget_s: ClassVar[float] = 10.0
    Params = ControlParams

    def make_planner(self, si: Any) -> Any:
        raise NotImplementedError

    def projection_cell(self, problem: Problem) -> float:
        """Side of the projection cells (m) when the planner uses a projection, else 0."""
        return 0.0

    def plan(self, problem: Problem) -> PlanResult:
        p = self.params
        run = OmplRun.open(problem, p.collision, p.motion_check)
        refused = run.refusal(_pivot_refusal(problem))
        if refused:
            return run.result(refused.status, None, refused.message)
        region = _Region.of(problem.space, yaw_scale(problem, p), p.aligned_box)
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

    def work_budget(self, problem: Problem) -> int:
        """max_propagations, or the default that grows with the route's length."""
        p = self.params
        if p.max_propagations:
            return p.max_propagations
        lengths = problem.space.route_length_m / problem.scene.footprint.length
        return math.ceil(p.propagations_per_length * (1.0 + lengths))

    def _solve(
        self, problem: Problem, model: Unicycle, region: _Region, run: OmplRun
    ) -> tuple[Status, np.ndarray | None, str]:
        """Everything that touches OMPL objects; they all die when this returns."""
        stats = run.stats
        stats["propagations"] = 0
        cap = self.work_budget(problem)
        stats["max_propagations"] = cap
        si, to_pose = _control_space(
            problem, model, self.params, region, run, self.projection_cell(problem)
        )
        reach = self.params.goal_reach_m or 0.5 * problem.scene.footprint.length
        joins = _Joins(problem, run, reach)
        pdef = _problem_definition(si, problem, region, joins, to_pose)
        reserve = post_s(problem.time_budget_s) + _CERTIFY_FRACTION * problem.time_budget_s
        t0 = time.perf_counter()
        status_text = self._search(si, pdef, reserve, run, cap)
        stats["search_time_s"] = time.perf_counter() - t0
        stats["planner_status"] = status_text
        stats["goal_region_m"] = reach
        stats["join_checks"] = joins.checks
        if not pdef.hasExactSolution():
            return self._closest(pdef, status_text, reserve, run, cap, to_pose)
        path = pdef.getSolutionPath()
        stats["controls"] = path.getControlCount()
        stats["duration_s"] = float(sum(path.getControlDurations()))
        path.interpolate()  # one state per propagation step (propagated again)
        stats["propagations"] = stats["expansions"]
        poses = np.array([to_pose(s) for s in path.getStates()], dtype=float)
        return _finish(poses, problem, region, joins, run)

    def _closest(
        self,
        pdef: Any,
        status_text: str,
        reserve: float,
        run: OmplRun,
        cap: int,
        to_pose: Callable[[Any], tuple],
    ) -> tuple[Status, None, str]:
        """No state joined the goal: the closest approach, failed on the work budget,
        timeout on the clock."""
        stats = run.stats
        where = ""
        if pdef.hasSolution():
            end = to_pose(pdef.getSolutionPath().getStates()[-1])
            stats["goal_error_m"] = float(
                np.hypot(*(np.asarray(end[:2]) - run.problem.goal_pose[:2]))
            )
            where = f"; its closest approach ends {stats['goal_error_m']:.3g} m from the goal"
        if stats["propagations"] >= cap:
            return Status.FAILED, None, f"work budget spent ({cap} propagation steps){where}"
        late = timed_out(status_text, run.deadline, reserve)
        return (Status.TIMEOUT if late else Status.FAILED), None, f"OMPL: {status_text}{where}"

    def _search(self, si: Any, pdef: Any, reserve: float, run: OmplRun, cap: int) -> str:
        """Run the planner until the goal region, the work budget or the deadline; its status."""
        from ompl import base as ob

        planner = self.make_planner(si)
        planner.setProblemDefinition(pdef)
        planner.setup()
        solve_s = run.deadline.remaining() - reserve
        if solve_s <= 0:
            return "no time left to solve"
        stats = run.stats

        def worked() -> bool:
            return stats["propagations"] >= cap

        ptc = ob.plannerOrTerminationCondition(
            ob.timedPlannerTerminationCondition(solve_s), ob.PlannerTerminationCondition(worked)
        )
        result = planner.solve(ptc)
        del ptc
        stats["expansions"] = stats["propagations"]
        return result.asString()


class OmplControlKPIECE(_OmplControlPlanner):
    """OMPL control-based KPIECE1 with a tracked-vehicle model (kinodynamic), joined to
    the goal by an exact pivot-drive-pivot.

    Defaults: budget 10 s; the work budget and the other parameters are those
    of KpieceParams.
    """

    Params = KpieceParams

    def projection_cell(self, problem: Problem) -> float:
        return self.params.cell_m or 0.1 * problem.scene.footprint.length

    def make_planner(self, si: Any) -> Any:
        from ompl import control as oc

        return oc.KPIECE1(si)


class OmplControlRRT(_OmplControlPlanner):
    """OMPL control-based RRT with a tracked-vehicle model (kinodynamic), joined to the
    goal by an exact pivot-drive-pivot.

    Defaults: budget 10 s; the work budget and the other parameters are those
    of RrtParams.
    """

    Params = RrtParams

    def make_planner(self, si: Any) -> Any:
        from ompl import control as oc

        planner = oc.RRT(si)
        planner.setGoalBias(self.params.goal_bias)
        planner.setIntermediateStates(self.params.intermediate_states)
        return planner


def _pivot_refusal(problem: Problem) -> Refusal | None:
    """failed when the motion model forbids pivots: the exact join to the goal pivots."""
    if problem.motion.pivot:
        return None
    return Refusal(
        Status.FAILED,
        "the join from the goal region to the goal pivots (turn-drive-turn) and the motion "
        "model forbids pivots",
    )


def yaw_scale(problem: Problem, p: ControlParams) -> float:
    """Metres per radian of the states' heading coordinate (yaw_scale_m or its default)."""
    return p.yaw_scale_m or 0.1 * problem.scene.footprint.length


def _control_space(
    problem: Problem, model: Unicycle, p: ControlParams, box: _Region, run: OmplRun, cell: float
) -> tuple:
    """The control SpaceInformation (bounds, projection, propagator, validity) and to_pose."""
    from ompl import base as ob
    from ompl import control as oc

    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    yaw_lo, yaw_hi = box.theta_lo * box.scale, box.theta_hi * box.scale
    for i, (low, high) in enumerate(((box.u_lo, box.u_hi), (box.v_lo, box.v_hi), (yaw_lo, yaw_hi))):
        bounds.setLow(i, low)
        bounds.setHigh(i, high)
    space.setBounds(bounds)
    if cell > 0:
        projection = ob.RealVectorOrthogonalProjectionEvaluator(space, [cell, cell], [0, 1])
        space.registerDefaultProjection(projection)
    controls = oc.RealVectorControlSpace(space, 2)
    cbounds = ob.RealVectorBounds(2)
    cbounds.setLow(0, -model.v_max if model.reverse else 0.0)
    cbounds.setHigh(0, model.v_max)
    cbounds.setLow(1, -model.w_max)
    cbounds.setHigh(1, model.w_max)
    controls.setBounds(cbounds)
    si = oc.SpaceInformation(space, controls)

    to_pose = box.pose
    propagate, valid = _propagator(model, box, run)
    si.setStatePropagator(propagate)
    si.setStateValidityChecker(valid)
    si.setPropagationStepSize(p.step_s)
    si.setMinMaxControlDuration(p.min_steps, p.max_steps)
    si.setup()
    return si, to_pose


@dataclass(frozen=True, eq=False)
class _Region:
    """The states: origin in the planning region, heading within the rule about the
    local axis (space.heading_ok) and within a turn either way of the start's heading.

    A state's coordinates are (u, v, scale x theta): (u, v) the origin in a frame
    rotated by angle about the centre (cx, cy), so that the region's smallest
    enclosing rectangle (shapely.minimum_rotated_rectangle) is the box of u and v
    (the world frame and the region's bounding box when aligned is false). The
    rotation is rigid: it moves no pose, and only shrinks the box that RRT samples
    (in a bend the axis-parallel box is mostly rock).
    """

    u_lo: float
    u_hi: float
    v_lo: float
    v_hi: float
    theta_lo: float
    theta_hi: float
    cx: float
    cy: float
    cos: float
    sin: float
    scale: float  # metres of state coordinate per radian of heading
    space: PlanningSpace

    @classmethod
    def of(cls, space: PlanningSpace, scale: float, aligned: bool) -> _Region:
        x0, y0, x1, y1 = space.bounds
        cx, cy, angle = (x0 + x1) / 2, (y0 + y1) / 2, 0.0
        if aligned:
            ring = shapely.get_coordinates(shapely.minimum_rotated_rectangle(space.region))
            edge = ring[1] - ring[0]
            if float(np.hypot(*edge)) > 0:
                angle = math.atan2(edge[1], edge[0])
            cx, cy = (float(v) for v in ring[:4].mean(axis=0))
        c, s = math.cos(angle), math.sin(angle)
        pts = shapely.get_coordinates(space.region) - (cx, cy)
        u, v = pts[:, 0] * c + pts[:, 1] * s, -pts[:, 0] * s + pts[:, 1] * c
        theta = float(space.start[2])
        return cls(
            float(u.min()),
            float(u.max()),
            float(v.min()),
            float(v.max()),
            theta - 2 * math.pi,
            theta + 2 * math.pi,
            cx,
            cy,
            c,
            s,
            scale,
            space,
        )

    def pose(self, state: Any) -> tuple[float, float, float]:
        """The world pose of a state."""
        u, v = state[0], state[1]
        x = self.cx + u * self.cos - v * self.sin
        y = self.cy + u * self.sin + v * self.cos
        return (x, y, state[2] / self.scale)

    def write(self, state: Any, pose: tuple[float, float, float]) -> None:
        """Set a state to a world pose (its heading as given, unwrapped)."""
        dx, dy = float(pose[0]) - self.cx, float(pose[1]) - self.cy
        state[0] = dx * self.cos + dy * self.sin
        state[1] = -dx * self.sin + dy * self.cos
        state[2] = float(pose[2]) * self.scale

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


def _propagator(model: Unicycle, box: _Region, run: OmplRun) -> tuple[Any, Any]:
    """OMPL's state propagator (one step of the unicycle, and the step's check) and
    its validity checker, which takes the state a step just reached as checked.

    OMPL's control planners check only the states at the step ends; the
    motion between them (the chord that the returned path's linear
    interpolation drives) is checked here as the returned path is
    (run.motion_ok: the region and the heading rule at its densified poses,
    since a chord's middle may lie on another segment of a polyline axis than
    its ends, and collisions by the plan's certified or sampled check). A
    blocked step returns a state beyond the heading limit, which the validity
    checker rejects, so the propagation stops before it.
    """
    stats = run.stats
    blocked = box.blocked_theta * box.scale
    last = [None]  # the state of the last step allowed, which OMPL checks next

    def propagate(start: Any, control: Any, duration: float, result: Any) -> None:
        stats["propagations"] += 1
        a = box.pose(start)
        box.write(result, model.move(a, control[0], control[1], duration))
        b = box.pose(result)  # as the next step and the path read it
        # run.motion_ok tests the region and the heading rule at both ends too
        if box.theta_lo <= b[2] <= box.theta_hi and run.motion_ok(np.array([a, b])):
            last[0] = (result[0], result[1], result[2])
        else:
            result[2] = blocked

    def valid(state: Any) -> bool:
        if last[0] == (state[0], state[1], state[2]):
            return True  # a step just allowed ends here: checked already
        return box.holds(box.pose(state))

    return propagate, valid


class _Joins:
    """The exact join from a reached state to the goal, allowed when run.motion_ok
    accepts it (region, heading rule, one certifier): space.turn_drive_turn straight
    to the goal, else two of them through a pose on the goal's axis line (the goal's
    heading, half or one machine length before or behind it). Within the heading
    limit one turn-drive-turn reaches only a cone about the goal's axis; the way
    point turns a state beside the goal into one behind it. Cached by pose; counts
    the joins it checked."""

    def __init__(self, problem: Problem, run: OmplRun, reach: float) -> None:
        self.space = problem.space
        self.goal = problem.goal_pose
        self.run = run
        self.reach = reach
        self.checks = 0
        self._known: dict[tuple[float, float, float], np.ndarray | None] = {}
        length = problem.scene.footprint.length
        ahead = self.space.forward(self.goal[2])
        self._via = [
            np.array([*(self.goal[:2] + d * ahead), self.goal[2]])
            for d in (-0.5 * length, 0.5 * length, -length, length)
        ]
        self._arc_radius = max(2.0 * length, problem.motion.min_turn_radius)
        turn = problem.theta_max / 2
        directions = (1, -1) if problem.motion.reverse else (1,)
        self._arcs = [(d, t) for d in directions for t in (turn, -turn)]

    def distance(self, pose: tuple[float, float, float]) -> float:
        """The origin's distance to the goal's (m)."""
        return math.hypot(pose[0] - self.goal[0], pose[1] - self.goal[1])

    def way(self, pose: tuple[float, float, float]) -> np.ndarray | None:
        """The joining motion's poses from pose to the goal, or None when none is allowed."""
        key = (float(pose[0]), float(pose[1]), float(pose[2]))
        if key in self._known:
            return self._known[key]
        self.checks += 1
        start = np.array([key[0], key[1], float(wrap(key[2]))])
        found = None
        for poses in self._candidates(start):
            if poses is not None and self.run.motion_ok(poses):
                found = poses
                break
        self._known[key] = found
        return found

    def _candidates(self, start: np.ndarray):
        """The direct turn-drive-turn, the two-leg ones through the way points, then an
        arc away from where the state stands (a state beside a wall cannot pivot) and
        the direct turn-drive-turn from its end."""
        tdt = self.space.turn_drive_turn
        yield tdt(start, self.goal)
        for via in self._via:
            first = tdt(start, via)
            if first is None or not self.space.inside(via[None])[0]:
                continue
            second = tdt(via, self.goal)
            yield None if second is None else np.vstack([first, second[1:]])
        for direction, turn in self._arcs:
            arc = self.space.arc(start, self._arc_radius, turn, direction, _ARC_STEP)
            rest = tdt(arc[-1], self.goal)
            yield None if rest is None else np.vstack([arc, rest[1:]])


def _goal_class() -> type:
    """The Python GoalSampleableRegion: the goal ball of radius reach, the joinable part.

    Made here, not at import, so that importing this module does not import OMPL.
    """
    from ompl import base as ob

    class _JoinableGoal(ob.GoalSampleableRegion):
        def __init__(
            self,
            si: Any,
            joins: _Joins,
            to_pose: Callable[[Any], tuple],
            set_goal: Callable[[Any], None],
        ) -> None:
            super().__init__(si)
            self.setThreshold(joins.reach)
            self._joins, self._to_pose, self._set_goal = joins, to_pose, set_goal

        def distanceGoal(self, state: Any) -> float:
            pose = self._to_pose(state)
            d = self._joins.distance(pose)
            if d >= self._joins.reach:
                return d
            return d if self._joins.way(pose) is not None else self._joins.reach

        def sampleGoal(self, state: Any) -> None:
            self._set_goal(state)

        def maxSampleCount(self) -> int:
            return 1

    return _JoinableGoal


def _problem_definition(
    si: Any,
    problem: Problem,
    box: _Region,
    joins: _Joins,
    to_pose: Callable[[Any], tuple],
) -> Any:
    """The ProblemDefinition: the start, and the joinable goal region."""
    from ompl import base as ob

    goal_pose = (*problem.goal[:2], box.goal_heading(problem.goal[2]))
    start = si.allocState()
    box.write(start, problem.start)
    pdef = ob.ProblemDefinition(si)
    pdef.addStartState(start)
    pdef.setGoal(_goal_class()(si, joins, to_pose, lambda s: box.write(s, goal_pose)))
    return pdef


def _finish(
    poses: np.ndarray, problem: Problem, box: _Region, joins: _Joins, run: OmplRun
) -> tuple[Status, np.ndarray | None, str]:
    """The tree's path joined to the goal, if a state on it joins and the whole is free.

    The planner stops at the first state it finds in the goal region; the path
    is cut at the last of its poses that joins (that state, or one before it).
    """
    stats = run.stats
    poses[0] = problem.start
    for k in range(len(poses) - 1, -1, -1):
        if joins.distance(poses[k]) < joins.reach:
            way = joins.way(tuple(poses[k]))
            if way is not None:
                break
    else:
        end, goal = poses[-1], problem.goal_pose
        error = float(np.hypot(*(end[:2] - goal[:2])))
        stats["goal_error_m"] = error
        return Status.FAILED, None, f"no pose of the path found joins the goal ({error:.3g} m off)"
    path = np.vstack([poses[:k], way])
    path[:, 2] = wrap(path[:, 2])
    stats["joined_from_m"] = joins.distance(poses[k])
    stats["join_poses"] = len(way)
    stats["goal_error_m"] = float(np.hypot(*(path[-1, :2] - problem.goal_pose[:2])))
    if not run.motion_ok(path):
        return Status.FAILED, None, "the path found fails its check over its continuous motion"
    return Status.SOLVED, path, ""
