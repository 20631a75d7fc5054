"""A third-party planner for the entry-point tests: drive straight to the goal.

It lives outside tunnelbench and reaches the registry only through the entry-point
group `tunnelbench.planners`, exactly as a user's own package would.
"""

from __future__ import annotations

from dataclasses import dataclass

from tunnelbench.planners.base import Planner, PlanResult, Problem, Status, check_start_goal


class StraightLine(Planner):
    """Turn in place, drive straight to the goal, turn in place (a third-party example).

    Parameters (defaults): collision ("exact" or "predictor").
    """

    @dataclass(frozen=True)
    class Params:
        collision: str = "exact"

    def plan(self, problem: Problem) -> PlanResult:
        space = problem.space  # the one planning space: region, heading rule, motions
        checker = space.checker(self.params.collision)
        stats = {"expansions": 0, "search_time_s": 0.0, "smoothing_time_s": 0.0}
        refused = check_start_goal(problem, checker)
        if refused:
            stats["collision_checks"] = checker.checks
            return PlanResult(refused.status, None, stats, refused.message)
        path = space.turn_drive_turn(problem.start_pose, problem.goal_pose)
        free = path is not None and space.motion_ok(path, checker, problem.validate_step)
        stats["collision_checks"] = checker.checks
        if not free:
            return PlanResult(Status.FAILED, None, stats, "the straight line is blocked")
        return PlanResult(Status.SOLVED, path, stats)
