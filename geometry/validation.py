"""The one validator of the suite: is a path a solution the machine can drive?

validate_path() gives three verdicts and every metric of a path:

- collision_free: the footprint never touches a wall or an obstacle over the
  continuous motion, proven by a clearance certificate (geometry.certify);
- drivable: the path obeys the scene's motion model (geometry.motion);
- goal_reached: it starts at the start and ends at the goal, within the
  tolerances.

valid = all three. `tunnelbench evaluate`, the runner and the tests all call
this function, so a figure in a report means the same everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tunnelbench.geometry.certify import certify
from tunnelbench.geometry.footprint import as_poses
from tunnelbench.geometry.metrics import (
    MetricSettings,
    curvature_metrics,
    densify_segments,
    heading_metrics,
    path_length,
    turning_metrics,
)
from tunnelbench.geometry.motion import motion_problems, wrap

if TYPE_CHECKING:
    from tunnelbench.geometry.scene import Scene

# First spacing of the certificate's samples, as a share of the body width:
# a cost choice (stretches are halved as needed), not part of the verdict.
_FIRST_SPACING_WB = 0.25
_HEADING_EPS = 1e-9  # rad of slack on the heading limit (geometry.motion's)


@dataclass(frozen=True)
class PathReport:
    """The verdicts and metrics of one path; problems names each violation."""

    collision_free: bool
    certified: bool
    drivable: bool
    goal_reached: bool | None  # None when no query was given
    problems: tuple[str, ...]
    metrics: dict[str, Any] = field(default_factory=dict)

    @property
    def valid(self) -> bool:
        return self.collision_free and self.drivable and self.goal_reached is not False

    @property
    def flags(self) -> dict[str, bool]:
        """The record's failure flags: collides, not_drivable, goal_missed."""
        return {
            "collides": not self.collision_free,
            "not_drivable": not self.drivable,
            "goal_missed": self.goal_reached is False,
        }


def validate_path(
    scene: Scene,
    path: np.ndarray,
    settings: MetricSettings,
    start: np.ndarray | None = None,
    goal: np.ndarray | None = None,
) -> PathReport:
    """Validate a path exactly and measure it.

    start and goal (poses in radians) make goal_reached a verdict; without
    them it is None and does not count against validity. Raises ValueError
    on an empty or non-finite path.
    """
    path = as_poses(path)
    if len(path) == 0:
        raise ValueError("a path needs at least one pose")
    if not np.isfinite(path).all():
        raise ValueError("a path must hold finite numbers only")
    fp = scene.footprint
    cert = certify(
        path,
        scene.clearance,
        scene.collides,
        reach=fp.reach,
        machine_length=fp.length,
        first_spacing=_FIRST_SPACING_WB * fp.W_b,
        tolerance=settings.validate_step,
        measure=scene.measure,
    )
    problems = []
    if not cert.collision_free:
        where = f"between poses {cert.contact_segment} and {cert.contact_segment + 1}"
        if cert.certified:
            problems.append(f"collides {where} (clearance {cert.contact_clearance_m:.4f} m)")
        else:
            problems.append(
                f"not certified free {where} (clearance down to {cert.contact_clearance_m:.2e} m)"
            )
    motion = motion_problems(
        path, scene.motion, scene.heading_offset(path), fp.theta_max, fp.length
    )
    dense, owner = _dense(path, fp.reach, settings.validate_step)
    if not motion:  # the heading rule holds over the whole motion, not only at the poses
        motion = _heading_between(scene.heading_offset(dense), owner, fp.theta_max)
    problems += motion
    goal_reached, goal_metrics, goal_problems = _endpoints(path, settings, start, goal)
    problems += goal_problems

    metrics: dict[str, Any] = {
        "n_poses": len(path),
        "n_certified_samples": cert.samples,
        "length_m": path_length(path),
        "straight_m": float(np.hypot(*(path[-1, :2] - path[0, :2]))),
    }
    metrics |= turning_metrics(path, settings.step, fp.length)
    metrics |= curvature_metrics(path, settings.step, settings.chord, fp.length)
    metrics |= heading_metrics(path, fp.length)
    metrics |= {
        "collision_free": cert.collision_free,
        "certified": cert.certified,
        "certified_margin_m": cert.margin_m,
        "drivable": not motion,
        "goal_reached": goal_reached,
        "min_clearance_m": cert.min_clearance_m,
        "mean_clearance_m": cert.mean_clearance_m,
        "max_risk": float(scene.risk(dense).max()),
    }
    metrics |= goal_metrics
    return PathReport(
        collision_free=cert.collision_free,
        certified=cert.certified,
        drivable=not motion,
        goal_reached=goal_reached,
        problems=tuple(problems),
        metrics=metrics,
    )


def _dense(path: np.ndarray, reach: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The path densified as the certificate's and the metrics' poses, and the segment
    each dense pose lies on (the last pose: the last segment)."""
    if len(path) < 2:
        return path.copy(), np.zeros(len(path), dtype=np.int64)
    poses, owner = densify_segments(path[:-1], np.diff(path, axis=0), reach, step)
    return np.vstack([poses, path[-1:]]), np.append(owner, len(path) - 2)


def _heading_between(offset: np.ndarray, owner: np.ndarray, theta_max: float) -> list[str]:
    """The heading rule between the poses: the first dense pose that breaks it."""
    over = np.flatnonzero(offset > theta_max + _HEADING_EPS)
    if not len(over):
        return []
    k = int(over[0])
    seg = int(owner[k])
    more = len(np.unique(owner[over])) - 1
    tail = f" (and {more} more segments)" if more else ""
    return [
        f"heading {math.degrees(offset[k]):.2f} deg off the drift axis > "
        f"{math.degrees(theta_max):g} between poses {seg} and {seg + 1}{tail}"
    ]


def _endpoints(
    path: np.ndarray,
    settings: MetricSettings,
    start: np.ndarray | None,
    goal: np.ndarray | None,
) -> tuple[bool | None, dict[str, float], list[str]]:
    """goal_reached, the start and goal errors, and the problems with them."""
    metrics: dict[str, float] = {}
    problems = []
    heading_tol = math.radians(settings.goal_heading_tol_deg)
    for role, pose, index in (("start", start, 0), ("goal", goal, -1)):
        if pose is None:
            continue
        pose = np.asarray(pose, dtype=float)
        err = float(np.hypot(*(path[index, :2] - pose[:2])))
        err_th = float(abs(wrap(path[index, 2] - pose[2])))
        metrics[f"{role}_error_m"] = err
        metrics[f"{role}_heading_error_deg"] = math.degrees(err_th)
        verb = "starts" if role == "start" else "ends"
        if err > settings.goal_tol:
            problems.append(f"{verb} {err:.4f} m from the {role} (tolerance {settings.goal_tol:g})")
        if err_th > heading_tol + 1e-12:
            problems.append(
                f"{verb} {math.degrees(err_th):.3f} deg off the {role} heading "
                f"(tolerance {settings.goal_heading_tol_deg:g})"
            )
    if start is not None and goal is not None:
        metrics["straight_m"] = float(np.hypot(*(np.asarray(goal)[:2] - np.asarray(start)[:2])))
    reached = None if start is None and goal is None else not problems
    return reached, metrics, problems
