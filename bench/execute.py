"""One run: build the problem, time plan(), validate the path exactly, measure it.

Used by `tunnelbench plan`, the runner's workers and the pytest benchmarks,
so that every number in the suite comes from the same code.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tunnelbench.bench.errors import UserError
from tunnelbench.bench.scenario import (
    BUDGET_KEY,
    BUDGET_KEYS,
    BUDGET_MIN_KEY,
    BUDGET_PER_M_KEY,
    MAX_BUDGET_S,
    Query,
    Scenario,
    budget_problems,
)
from tunnelbench.geometry import validate_path
from tunnelbench.planners.base import (
    Planner,
    PlannerError,
    PlanResult,
    Problem,
    Status,
    planner_class,
)


@dataclass(frozen=True)
class Budget:
    """The time budget of one run and how it was reached.

    seconds: the budget. rule: how, for people ("5 s (the planner's default)",
    "2 + 0.005 s/m x 1012 m of route"). straight_line: a per-metre budget found
    no chain of drift axes between the start and the goal and used the straight
    line instead.
    """

    seconds: float
    rule: str
    straight_line: bool = False


def route_length(scenario: Scenario, query: Query) -> tuple[float, bool]:
    """(metres, True) of the query's route along the drift axes; (the straight-line
    distance, False) when no chain of axes joins its start and goal."""
    start, goal = query.start_pose[:2], query.goal_pose[:2]
    try:
        return float(scenario.scene.map.route(start, goal).length), True
    except ValueError:
        return float(np.hypot(*(goal - start))), False


def _split(
    scenario: Scenario, planner: str, overrides: Mapping[str, Any] | None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(hyperparameters, budget keys) of planner in scenario; the overrides' budget
    keys, if any, replace the file's rule whole."""
    table = dict(scenario.planners.get(planner, {}))
    over = dict(overrides or {})
    rule = {k: table.pop(k) for k in BUDGET_KEYS if k in table}
    given = {k: over.pop(k) for k in BUDGET_KEYS if k in over}
    problems = budget_problems(given)
    if problems:
        key, message = problems[0]
        raise UserError(f"{scenario.path.name}: {planner}: {key}: {message}")
    return {**table, **over}, (given or rule)


def planner_budget(
    scenario: Scenario,
    planner: str,
    overrides: Mapping[str, Any] | None = None,
    query: Query | None = None,
) -> Budget:
    """The time budget of planner on query in scenario.

    From the scenario's [planners.<name>] table (or the overrides): budget_s, or
    BUDGET_FORMULA with the query's route length (route_length); else the
    planner's default_budget_s. A per-metre rule needs the query.
    """
    try:
        cls = planner_class(planner)
    except PlannerError as exc:
        raise UserError(str(exc)) from None
    _, rule = _split(scenario, planner, overrides)
    if BUDGET_PER_M_KEY in rule:
        if query is None:
            raise ValueError(f"{planner}: a budget per metre needs the query")
        low, per_m = float(rule[BUDGET_MIN_KEY]), float(rule[BUDGET_PER_M_KEY])
        length, routed = route_length(scenario, query)
        seconds = round(low + per_m * length, 3)  # to the millisecond: no float noise
        where = "of route" if routed else "in a straight line (no chain of drift axes joins them)"
        if seconds > MAX_BUDGET_S:
            raise UserError(
                f"{scenario.path.name}: planners.{planner}.budget_s_per_m: query {query.name} "
                f"gets {seconds:.3g} s ({length:.4g} m); at most {MAX_BUDGET_S:g} s"
            )
        return Budget(seconds, f"{low:g} + {per_m:g} s/m x {length:.4g} m {where}", not routed)
    if BUDGET_KEY in rule:
        return Budget(float(rule[BUDGET_KEY]), f"{float(rule[BUDGET_KEY]):g} s (budget_s)")
    return Budget(float(cls.default_budget_s), f"{cls.default_budget_s:g} s (the default)")


def planner_settings(
    scenario: Scenario,
    planner: str,
    overrides: Mapping[str, Any] | None = None,
    query: Query | None = None,
) -> tuple[dict[str, Any], float]:
    """Parameters and time budget (s) of planner on query in scenario, overrides on top.

    The scenario's [planners.<name>] table holds hyperparameters and the reserved
    budget keys (planner_budget); the budget may follow the query's route, so it
    needs the query then.
    """
    params, _ = _split(scenario, planner, overrides)
    return params, planner_budget(scenario, planner, overrides, query).seconds


def planner_params(
    scenario: Scenario, planner: str, overrides: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The hyperparameters of planner in scenario, overrides on top (no budget keys)."""
    try:
        planner_class(planner)
    except PlannerError as exc:
        raise UserError(str(exc)) from None
    return _split(scenario, planner, overrides)[0]


def build_problem(scenario: Scenario, query: Query, budget_s: float, seed: int) -> Problem:
    m = scenario.metrics
    return Problem(
        scene=scenario.scene,
        start=query.start,
        goal=query.goal,
        theta_max=scenario.scene.footprint.theta_max,
        time_budget_s=budget_s,
        seed=int(seed),
        goal_tol=m.goal_tol,
        goal_heading_tol=float(np.radians(m.goal_heading_tol_deg)),
        validate_step=m.validate_step,
    )


def make_planner(name: str, params: Mapping[str, Any]) -> Planner:
    try:
        return planner_class(name)(**params)
    except PlannerError as exc:
        raise UserError(str(exc)) from None


def timed_plan(planner: Planner, problem: Problem) -> tuple[PlanResult, float, float]:
    """plan() with its wall and CPU time, measured here and nowhere else."""
    cpu0, wall0 = time.process_time(), time.perf_counter()
    result = planner.plan(problem)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return result, wall, cpu


@dataclass(frozen=True)
class Assessment:
    """The runner's verdict on a planner's result.

    status: solved only when the path is valid (collision-free over the
    continuous motion, drivable under the motion model, at the goal);
    a returned path that is not becomes invalid, with its problems as the
    message. flags: collides, not_drivable, goal_missed (all false when no
    path was returned).
    """

    status: str
    valid: bool
    metrics: dict[str, Any]
    message: str
    flags: dict[str, bool]


_NO_FLAGS = {"collides": False, "not_drivable": False, "goal_missed": False}


def assess(scenario: Scenario, query: Query, result: PlanResult) -> Assessment:
    """Final status, validity, metrics, message and flags of a planner's result."""
    status = Status(result.status).value if result.status in Status else str(result.status)
    if status != Status.SOLVED.value or result.path is None:
        return Assessment(status, False, {}, result.message, dict(_NO_FLAGS))
    path = np.asarray(result.path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3 or not len(path) or not np.isfinite(path).all():
        return Assessment(
            Status.INVALID.value,
            False,
            {},
            f"malformed path of shape {path.shape}",
            dict(_NO_FLAGS),
        )
    report = validate_path(
        scenario.scene, path, scenario.metrics, start=query.start_pose, goal=query.goal_pose
    )
    if not report.valid:
        message = "; ".join(report.problems)
        return Assessment(Status.INVALID.value, False, report.metrics, message, report.flags)
    return Assessment(status, True, report.metrics, result.message, report.flags)


def warm_up(scenario: Scenario) -> None:
    """Build what the scene's models build on first use, at the queries' poses:
    FCL objects, the predictor's tiles and grid blocks, and the compiled
    kernels (numba: compiled or loaded from its cache on first call), so that
    no timed run pays for them."""
    scene = scenario.scene
    poses = np.array([p for q in scenario.queries for p in (q.start, q.goal)], dtype=float)
    scene.collides(poses)
    scene.clearance(poses)
    for mode in ("exact", "paper"):
        scene.risk(poses, mode=mode)
    scene.potential(poses[:, :2])


def run_once(
    scenario: Scenario,
    query: Query,
    planner_name: str,
    params: Mapping[str, Any],
    budget_s: float,
    seed: int,
) -> dict[str, Any]:
    """Plan one query and return a flat record: status, times, stats, metrics, path."""
    planner = make_planner(planner_name, params)
    problem = build_problem(scenario, query, budget_s, seed)
    result, wall, cpu = timed_plan(planner, problem)
    verdict = assess(scenario, query, result)
    path = None if result.path is None else np.asarray(result.path, dtype=float)
    return {
        "status": verdict.status,
        "valid": verdict.valid,
        "motion_class": planner.motion_class(),
        **verdict.flags,
        "time_s": wall,
        "cpu_s": cpu,
        "message": verdict.message,
        "stats": {k: _plain(v) for k, v in dict(result.stats).items()},
        "metrics": {k: _plain(v) for k, v in verdict.metrics.items()},
        "path": None if path is None else path.tolist(),
    }


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return value
