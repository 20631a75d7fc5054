"""A third-party planner for the entry-point tests: drive straight to the goal.

It lives outside tunnelbench and reaches the registry only through the entry-point
group `tunnelbench.planners`, exactly as a user's own package would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tunnelbench.geometry.metrics import motion_heading
from tunnelbench.planners.base import (
    CollisionChecker,
    Planner,
    PlanResult,
    Problem,
    Status,
    check_start_goal,
)


class StraightLine(Planner):
    """Turn in place, drive straight to the goal, turn in place (a third-party example).

    Parameters (defaults): collision ("exact"), reverse (true: drive backwards
    when the goal lies behind, keeping the machine facing +y).
    """

    @dataclass(frozen=True)
    class Params:
        collision: str = "exact"
        reverse: bool = True

    def plan(self, problem: Problem) -> PlanResult:
        checker = CollisionChecker(problem.scene, self.params.collision)
        refused = check_start_goal(problem, checker)
        stats = {"expansions": 0, "search_time_s": 0.0, "smoothing_time_s": 0.0}
        if refused:
            stats["collision_checks"] = checker.checks
            return PlanResult(refused.status, None, stats, refused.message)
        s, g = problem.start_pose, problem.goal_pose
        d = g[:2] - s[:2]
        backwards = self.params.reverse and d[1] < 0
        heading = float(motion_heading(-d if backwards else d))
        path = np.array([s, [*s[:2], heading], [*g[:2], heading], g])
        ok = abs(heading) <= problem.theta_max and checker.motion_free(path, problem.validate_step)
        stats["collision_checks"] = checker.checks
        if not ok:
            return PlanResult(Status.FAILED, None, stats, "the straight line is blocked")
        return PlanResult(Status.SOLVED, path, stats)
