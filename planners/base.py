"""The planner contract: Problem in, PlanResult out, and the registry.

A planner holds only its hyperparameters (a frozen Params dataclass) and
implements plan(problem) -> PlanResult. It does no per-problem work in its
constructor and no timing beyond the stats it reports; the caller times it.
Planners see the scene through its batched queries only.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar, Literal, NamedTuple, get_args

import numpy as np
import shapely

from tunnelbench.geometry import MotionModel, Scene, densify, densify_polylines
from tunnelbench.geometry.space import PlanningSpace
from tunnelbench.planners.status import Status

CollisionModel = Literal["predictor", "exact", "grid"]
COLLISION_MODELS: tuple[str, ...] = get_args(CollisionModel)


def collision_model_problem(name: str, allowed: tuple[str, ...] = COLLISION_MODELS) -> str:
    """'' when name is an allowed collision model, else the message for Params.check()."""
    if name in allowed:
        return ""
    return f"collision must be one of {', '.join(allowed)} (got {name!r})"


@dataclass(frozen=True, eq=False)
class Problem:
    """One planning problem. Poses are (x, y, theta) in metres and radians.

    goal_tol and goal_heading_tol say how close the last pose must come to
    the goal; validate_step is the most any outline point may move between
    two poses that a planner checks along a motion.
    """

    scene: Scene
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    theta_max: float
    time_budget_s: float
    seed: int = 0
    goal_tol: float = 0.01
    goal_heading_tol: float = math.radians(1.0)
    validate_step: float = 0.01

    @property
    def motion(self) -> MotionModel:
        """The machine's motion model (the scene's)."""
        return self.scene.motion

    @cached_property
    def space(self) -> PlanningSpace:
        """The one planning space of this query (geometry.space), built on first use."""
        return PlanningSpace.build(self.scene, self.start_pose, self.goal_pose, self.theta_max)

    @property
    def start_pose(self) -> np.ndarray:
        return np.array(self.start, dtype=float)

    @property
    def goal_pose(self) -> np.ndarray:
        return np.array(self.goal, dtype=float)


@dataclass(frozen=True)
class PlanResult:
    """What a planner returns. stats holds at least expansions, collision_checks,
    search_time_s and smoothing_time_s, plus anything planner-specific."""

    status: Status
    path: np.ndarray | None
    stats: Mapping[str, Any] = field(default_factory=dict)
    message: str = ""


class Deadline:
    """The problem's time budget as seen from inside plan()."""

    def __init__(self, seconds: float) -> None:
        self._end = time.perf_counter() + seconds

    def remaining(self) -> float:
        return self._end - time.perf_counter()

    def expired(self) -> bool:
        return time.perf_counter() >= self._end


class CollisionChecker:
    """A batched blocked-or-free test over poses under one collision model.

    predictor: risk > T (the paper's test); exact: python-fcl; grid: the
    occupancy grid at grid_resolution (heading ignored). Counts the poses it
    has checked.
    """

    def __init__(
        self, scene: Scene, model: CollisionModel, grid_resolution: float | None = None
    ) -> None:
        self.scene = scene
        self.model = model
        self.checks = 0
        if model == "predictor":
            threshold = scene.field.T
            self._blocked = lambda poses: scene.risk(poses) > threshold
        elif model == "exact":
            self._blocked = scene.collides
        elif model == "grid":
            res = grid_resolution if grid_resolution is not None else 0.05 * scene.footprint.W_b
            grid = scene.occupancy(res)
            self.grid = grid
            self._blocked = grid.collides
        else:
            raise ValueError(f"unknown collision model {model!r}")

    def blocked(self, poses: np.ndarray) -> np.ndarray:
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        self.checks += len(poses)
        return self._blocked(poses)

    def blocked_and_risk(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Blocked-or-free under the model and the predictor's P_U, for the same poses.

        Under the predictor model both come from one risk() call.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        self.checks += len(poses)
        risk = self.scene.risk(poses)
        if self.model == "predictor":
            return risk > self.scene.field.T, risk
        return self._blocked(poses), risk

    def motion_free(self, path: np.ndarray, max_move: float) -> bool:
        """Whether the motion along path (linear interpolation) stays free."""
        dense = densify(path, self.scene.footprint.reach, max_move)
        return not bool(self.blocked(dense).any())

    def polylines_free(self, polylines: np.ndarray, max_move: float) -> np.ndarray:
        """Free-or-not of P polylines (P, S + 1, 3) in one batched call."""
        polylines = np.asarray(polylines, dtype=float)
        if not len(polylines):
            return np.zeros(0, dtype=bool)
        poses, owner = densify_polylines(polylines, self.scene.footprint.reach, max_move)
        hit = self.blocked(poses)
        return ~np.bincount(owner, weights=hit, minlength=len(polylines)).astype(bool)

    def motions_free(self, starts: np.ndarray, ends: np.ndarray, max_move: float) -> np.ndarray:
        """Free-or-not of many straight motions at once (one batched call)."""
        starts = np.asarray(starts, dtype=float).reshape(-1, 3)
        ends = np.asarray(ends, dtype=float).reshape(-1, 3)
        return self.polylines_free(np.stack([starts, ends], axis=1), max_move)


class Refusal(NamedTuple):
    """Why a planner does not plan a query: its status and message."""

    status: Status
    message: str


def check_start_goal(problem: Problem, checker: CollisionChecker) -> Refusal | None:
    """A Refusal when the query cannot be planned, None when it is fine.

    invalid_query: the start or goal breaks the heading limit (about its
    local drift axis, scene.heading_offset, as the validator judges it) or
    collides in truth (exact check). failed: it is free in truth but blocked
    under the planner's own model (the predictor's safety margin, or the
    grid); that is the planner's limitation, not the query's. The predictor
    only reads the outline, so it would pass a footprint that swallows a
    small obstacle: the exact check always runs.
    """
    poses = np.array([problem.start, problem.goal])
    names = ("start", "goal")
    offset = problem.scene.heading_offset(poses)
    invalid = [
        f"{n} breaks the heading limit ({math.degrees(o):.1f} deg off the drift axis)"
        for n, o in zip(names, offset, strict=True)
        if o > problem.theta_max + 1e-9
    ]
    truth = problem.scene.collides(poses)
    invalid += [f"{n} collides" for n, t in zip(names, truth, strict=True) if t]
    if invalid:
        return Refusal(Status.INVALID_QUERY, "; ".join(invalid))
    if checker.model == "exact":
        return None
    blocked = checker.blocked(poses)
    if not blocked.any():
        return None
    if checker.model == "predictor":
        risk = problem.scene.risk(poses)
        t = problem.scene.field.T
        why = [
            f"{n} inside the planner's safety margin (risk {r:.2f} > T {t:g})"
            for n, r, b in zip(names, risk, blocked, strict=True)
            if b
        ]
    else:
        fixed = f" (its footprint is fixed at heading {math.degrees(checker.grid.heading):g} deg)"
        why = [
            f"{n} blocked under the {checker.model} model{fixed}"
            for n, b in zip(names, blocked, strict=True)
            if b
        ]
    return Refusal(Status.FAILED, "; ".join(why))


def reverse_refusal(problem: Problem) -> Refusal | None:
    """failed when the goal lies behind the start and the motion model forbids reversing.

    Within the heading limit (theta_max < 90 degrees) the machine's axis
    points along its drift, the way it faces, so driving forwards never goes
    back along the drift; only in a junction, where the limit is lifted, can
    it turn round. So when the route from start to goal (scene.map.route)
    stays on one drift, the machine faces against its direction of travel,
    and the planning region (problem.space) holds no junction, no path within
    the region exists: every planner plans in it. Elsewhere nothing is
    claimed and the planner searches.
    """
    if problem.motion.reverse or problem.theta_max >= math.pi / 2:
        return None
    behind = _behind_along_route(problem)
    if behind <= problem.goal_tol:
        return None
    return Refusal(
        Status.FAILED,
        f"the goal lies {behind:.3g} m behind the start along its drift, the motion model "
        "forbids reversing and the planning region holds no junction to turn round in "
        "(driving forwards within the heading limit never goes back along the drift)",
    )


def _behind_along_route(problem: Problem) -> float:
    """How far the goal lies behind the start along a one-drift route in a planning
    region without junctions (m); 0 when it lies ahead or the rule cannot be applied."""
    tunnel = problem.scene.map
    try:
        route = tunnel.route(problem.start_pose[:2], problem.goal_pose[:2])
    except ValueError:
        return 0.0
    line = route.line
    if len(route.axes) != 1 or len(line) < 2 or route.length <= 0:
        return 0.0
    if not tunnel.junctions.is_empty and shapely.intersects(tunnel.junctions, problem.space.region):
        return 0.0
    travel = line[1] - line[0]
    theta = problem.start[2]
    facing = np.array([-math.sin(theta), math.cos(theta)])
    return route.length if float(facing @ travel) < 0 else 0.0


# ----- planners and their registry ------------------------------------------
MACHINE = "machine"  # drives like the machine's motion model
HOLONOMIC = "holonomic"  # a reference that ignores the motion model
MOTION_CLASSES = (MACHINE, HOLONOMIC)


class Planner:
    """Base of every planner: Params holds the hyperparameters and defaults.

    Subclasses set Params (a frozen dataclass), deterministic (same problem,
    same path, whatever the seed) and default_budget_s.
    """

    name: ClassVar[str] = ""
    deterministic: ClassVar[bool] = True
    default_budget_s: ClassVar[float] = 5.0

    @dataclass(frozen=True)
    class Params:
        pass

    def __init__(self, **params: Any) -> None:
        self.params = make_params(self.Params, params, self.name)

    def plan(self, problem: Problem) -> PlanResult:
        raise NotImplementedError

    def motion_class(self) -> str:
        """MACHINE when the planner means to drive like the machine's motion model,
        HOLONOMIC when it ignores it (a reference that may slide). Reports group
        planners by it; validity is judged the same way for both."""
        return MACHINE

    @classmethod
    def summary(cls) -> str:
        doc = (cls.__doc__ or "").strip()
        return doc.splitlines()[0] if doc else ""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params})"


class PlannerError(ValueError):
    """An unknown planner, an unknown parameter or a bad value."""


def suggest(name: str, choices: Iterable[str]) -> str:
    """'; did you mean X?' for the closest choice, or the list of choices."""
    choices = sorted(choices)
    close = difflib.get_close_matches(name, choices, n=1, cutoff=0.5)
    if close:
        return f"; did you mean {close[0]!r}?"
    return f"; choose from {', '.join(choices)}" if choices else ""


def make_params(cls: type, given: Mapping[str, Any], owner: str) -> Any:
    """Build a Params dataclass from given values, rejecting unknown names."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in given:
        if key not in fields:
            raise PlannerError(f"{owner}: unknown parameter {key!r}{suggest(key, fields)}")
    values = {}
    for key, value in given.items():
        default = fields[key].default
        if isinstance(default, bool) and not isinstance(value, bool):
            raise PlannerError(f"{owner}: {key} must be true or false (got {value!r})")
        if isinstance(default, (int, float)) and not isinstance(default, bool):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise PlannerError(f"{owner}: {key} must be a number (got {value!r})")
            if not math.isfinite(value):
                raise PlannerError(f"{owner}: {key} must be finite (got {value!r})")
            value = type(default)(value) if isinstance(default, float) else value
        if isinstance(default, str) and not isinstance(value, str):
            raise PlannerError(f"{owner}: {key} must be a string (got {value!r})")
        values[key] = value
    try:
        params = cls(**values)
    except (TypeError, ValueError) as exc:
        raise PlannerError(f"{owner}: {exc}") from None
    check = getattr(params, "check", None)
    if check is not None:
        problem = check()
        if problem:
            raise PlannerError(f"{owner}: {problem}")
    return params


# Every planner is reached by name. Built-in and third-party planners alike are
# "module:Class" entry points in the group below (the built-in ones are declared
# in tunnelbench's pyproject.toml), so naming them imports nothing: a module is
# imported when its planner is first asked for. Planners registered in code
# (@register in a module the caller imported, as the runner's --plugin does)
# sit beside them.
ENTRY_POINT_GROUP = "tunnelbench.planners"
_DISTRIBUTION = "tunnelbench"
_REGISTRY: dict[str, type[Planner]] = {}
_ENTRY_POINTS: dict[str, Any] = {}
_loaded = False


def register(name: str) -> Callable[[type[Planner]], type[Planner]]:
    """Class decorator: make a planner available under name."""

    def deco(cls: type[Planner]) -> type[Planner]:
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise PlannerError(f"planner name {name!r} is already registered")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def _entry_point_owner(ep: Any) -> str:
    dist = getattr(ep, "dist", None)
    return dist.name if dist is not None else ""


def _load() -> None:
    """Read the entry points of the group (names and targets only; nothing is imported).

    Where two distributions declare one name, tunnelbench's own entry wins,
    so a plugin cannot replace a built-in planner by accident.
    """
    global _loaded
    if _loaded:
        return
    _loaded = True
    from importlib.metadata import entry_points

    found = sorted(
        entry_points(group=ENTRY_POINT_GROUP),
        key=lambda ep: _entry_point_owner(ep) != _DISTRIBUTION,
    )
    if not any(_entry_point_owner(ep) == _DISTRIBUTION for ep in found):
        _loaded = False
        raise PlannerError(
            f"tunnelbench's built-in planners are entry points of {ENTRY_POINT_GROUP!r}, "
            "and the installed metadata has none: reinstall tunnelbench (pip install -e .)"
        )
    for ep in found:
        if ep.name not in _REGISTRY:
            _ENTRY_POINTS.setdefault(ep.name, ep)


def refresh() -> None:
    """Look for entry points again (after a distribution was installed at run time)."""
    global _loaded
    import importlib

    importlib.invalidate_caches()
    _ENTRY_POINTS.clear()
    _loaded = False
    _load()


def available() -> list[str]:
    """Names of every planner: built in, registered, or from entry points.

    Imports no planner module: the names come from the entry points' metadata.
    """
    _load()
    return sorted({*_REGISTRY, *_ENTRY_POINTS})


def planner_class(name: str) -> type[Planner]:
    """The class of planner name, importing its module on first use."""
    _load()
    if name not in _REGISTRY and name in _ENTRY_POINTS:
        ep = _ENTRY_POINTS[name]
        cls = ep.load()
        if not (isinstance(cls, type) and issubclass(cls, Planner)):
            raise PlannerError(f"entry point {name!r} ({ep.value}) is not a tunnelbench Planner")
        register(name)(cls)
        del _ENTRY_POINTS[name]
    if name not in _REGISTRY:
        raise PlannerError(f"unknown planner {name!r}{suggest(name, available())}")
    return _REGISTRY[name]


def make(name: str, **params: Any) -> Planner:
    """An instance of planner name with the given hyperparameters."""
    return planner_class(name)(**params)
