"""Path metrics and exact path validation, defined once for the whole suite.

A path is an (N, 3) array of poses; between two poses the machine moves by
linear interpolation of x, y and theta. evaluate_path() gives every figure
that the CLI, the runner and the reports use; validate() turns them into a
verdict.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tunnelbench.geometry.footprint import as_poses

if TYPE_CHECKING:
    from tunnelbench.geometry.scene import Scene

_EPS = 1e-12


@dataclass(frozen=True)
class MetricSettings:
    """step: arc-length resampling step for the turn figures (m).
    validate_step: the most any outline vertex may move between two checked
    poses (m). goal_tol / goal_heading_tol_deg: how close the path's last pose
    must come to the goal; the first pose must be as close to the start.
    """

    step: float = 0.1
    validate_step: float = 0.01
    goal_tol: float = 0.01
    goal_heading_tol_deg: float = 1.0


def wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def motion_heading(d: np.ndarray) -> np.ndarray:
    """Heading theta (our convention, 0 = +y, CCW) of displacement vectors (..., 2)."""
    return np.arctan2(-d[..., 0], d[..., 1])


def path_length(path: np.ndarray) -> float:
    """Sum of the Euclidean (x, y) steps."""
    path = as_poses(path)
    return float(np.hypot(*np.diff(path[:, :2], axis=0).T).sum())


def _turns(directions: np.ndarray) -> np.ndarray:
    return np.abs(wrap(np.diff(directions)))


def _segment_headings(xy: np.ndarray) -> np.ndarray:
    """Headings of the non-degenerate segments of a polyline (M, 2)."""
    d = np.diff(xy, axis=0)
    keep = np.hypot(d[:, 0], d[:, 1]) > _EPS
    return motion_heading(d[keep])


def resample(xy: np.ndarray, step: float) -> np.ndarray:
    """Points at arc length 0, step, 2 step, ... and the end of a polyline (M, 2)."""
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= _EPS:
        return xy[:1]
    targets = np.arange(0.0, s[-1], step)
    if s[-1] - targets[-1] > _EPS * max(1.0, s[-1]):
        targets = np.append(targets, s[-1])
    keep = np.concatenate([[True], seg > _EPS])  # np.interp needs increasing s
    return np.column_stack(
        [np.interp(targets, s[keep], xy[keep, 0]), np.interp(targets, s[keep], xy[keep, 1])]
    )


def turning_metrics(path: np.ndarray, step: float) -> dict[str, float]:
    """Turn figures from the path resampled at arc-length step.

    The path is split where the direction of motion reverses (a turn of more
    than pi/2 between the given waypoints), each piece is resampled, and turns
    of more than pi/2 count as cusps and stay out of the turn figures.
    """
    path = as_poses(path)
    xy = path[:, :2]
    length = path_length(path)
    d = np.diff(xy, axis=0)
    moving = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) > _EPS)
    raw = _turns(motion_heading(d[moving]))
    raw_cusps = np.flatnonzero(raw > math.pi / 2)
    # Waypoint index where each reversal happens: the start of the later segment.
    cuts = [0, *(int(moving[i + 1]) for i in raw_cusps), len(xy) - 1]
    turns: list[np.ndarray] = []
    cusps = len(raw_cusps)
    for a, b in itertools.pairwise(cuts):
        piece = resample(xy[a : b + 1], step)
        t = _turns(_segment_headings(piece))
        cusps += int((t > math.pi / 2).sum())
        turns.append(t[t <= math.pi / 2])
    t = np.concatenate(turns) if turns else np.zeros(0)
    raw_ok = raw[raw <= math.pi / 2]
    return {
        "max_turn_rad": float(t.max(initial=0.0)),
        "max_turn_raw_rad": float(raw_ok.max(initial=0.0)),
        "max_curvature_per_m": float(t.max(initial=0.0) / step),
        "mean_curvature_per_m": float(t.sum() / length) if length > _EPS else 0.0,
        "cusps": cusps,
    }


def heading_metrics(path: np.ndarray) -> dict[str, float]:
    """Heading limit, total rotation and sideways slip of a path.

    Slip is the angle between a segment's direction of motion and the
    machine's axis at either end of it, modulo 180 degrees: 0 is driving
    straight forward or backward, 90 is sliding sideways.
    """
    path = as_poses(path)
    theta = path[:, 2]
    d = np.diff(path[:, :2], axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > _EPS
    slip = 0.0
    if moving.any():
        heading = motion_heading(d[moving])
        ends = np.stack([theta[:-1][moving], theta[1:][moving]])
        off = np.abs(wrap(heading[None, :] - ends))
        off = np.minimum(off, math.pi - off)  # modulo 180 degrees
        slip = float(np.degrees(off.max()))
    return {
        "max_heading_deg": float(np.degrees(np.abs(wrap(theta)).max())),
        "rotation_rad": float(np.abs(wrap(np.diff(theta))).sum()),
        "max_slip_deg": slip,
    }


def densify_segments(
    starts: np.ndarray, deltas: np.ndarray, reach: float, max_move: float
) -> tuple[np.ndarray, np.ndarray]:
    """Poses along straight motions start -> start + delta, each end excluded.

    A point at distance r <= reach from the origin moves at most
    |dp| + r |dtheta| along a motion, so each one gets
    ceil((|dp| + reach |dtheta|) / max_move) sub-steps. Returns the poses and
    the index of the motion each belongs to.
    """
    starts = np.asarray(starts, dtype=float).reshape(-1, 3)
    deltas = np.asarray(deltas, dtype=float).reshape(-1, 3).copy()
    deltas[:, 2] = wrap(deltas[:, 2])
    move = np.hypot(deltas[:, 0], deltas[:, 1]) + reach * np.abs(deltas[:, 2])
    n = np.maximum(1, np.ceil(move / max_move).astype(np.int64))
    owner = np.repeat(np.arange(len(n)), n)
    t = (np.arange(owner.size) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    return starts[owner] + t[:, None] * deltas[owner], owner


def densify(path: np.ndarray, reach: float, max_move: float) -> np.ndarray:
    """Interpolated poses of a path such that no outline point moves more than max_move."""
    path = as_poses(path)
    if len(path) < 2:
        return path.copy()
    poses, _ = densify_segments(path[:-1], np.diff(path, axis=0), reach, max_move)
    return np.vstack([poses, path[-1:]])


def densify_polylines(
    polylines: np.ndarray, reach: float, max_move: float
) -> tuple[np.ndarray, np.ndarray]:
    """Densified poses of P polylines (P, S + 1, 3) and the polyline of each pose.

    Shared segment ends are kept once; every polyline's last pose is included.
    """
    polylines = np.asarray(polylines, dtype=float)
    n_poly, n_pts = polylines.shape[:2]
    a = polylines[:, :-1].reshape(-1, 3)
    d = (polylines[:, 1:] - polylines[:, :-1]).reshape(-1, 3)
    poses, seg = densify_segments(a, d, reach, max_move)
    owner = np.concatenate([seg // (n_pts - 1), np.arange(n_poly)])
    return np.concatenate([poses, polylines[:, -1]]), owner


def evaluate_path(
    scene: Scene,
    path: np.ndarray,
    settings: MetricSettings,
    start: np.ndarray | None = None,
    goal: np.ndarray | None = None,
) -> dict[str, Any]:
    """Every metric of a path, with exact checks on the densified motion.

    The exact figures (collides, clearances) come from python-fcl on poses
    densified to settings.validate_step; max_risk is the scene's predictor on
    the same poses.
    """
    path = as_poses(path)
    if len(path) == 0:
        raise ValueError("a path needs at least one pose")
    if not np.isfinite(path).all():
        raise ValueError("a path must hold finite numbers only")
    checked = densify(path, scene.footprint.reach, settings.validate_step)
    clearance = scene.clearance(checked)
    collides = scene.collides(checked)
    out: dict[str, Any] = {
        "n_poses": len(path),
        "n_checked": len(checked),
        "length_m": path_length(path),
        "straight_m": float(np.hypot(*(path[-1, :2] - path[0, :2]))),
    }
    out |= turning_metrics(path, settings.step)
    out |= heading_metrics(path)
    out |= {
        "collides": bool(collides.any()),
        "min_clearance_m": float(clearance.min()),
        "mean_clearance_m": float(clearance.mean()),
        "max_risk": float(scene.risk(checked).max()),
    }
    if start is not None:
        start = np.asarray(start, dtype=float)
        out["straight_m"] = float(np.hypot(*(np.asarray(goal)[:2] - start[:2])))
        out["start_error_m"] = float(np.hypot(*(path[0, :2] - start[:2])))
    if goal is not None:
        goal = np.asarray(goal, dtype=float)
        out["goal_error_m"] = float(np.hypot(*(path[-1, :2] - goal[:2])))
        out["goal_heading_error_deg"] = float(np.degrees(abs(wrap(path[-1, 2] - goal[2]))))
    return out


def validate(metrics: dict[str, Any], scene: Scene, settings: MetricSettings) -> list[str]:
    """Reasons why a path is not a valid solution; empty when it is valid."""
    reasons = []
    if metrics["collides"]:
        reasons.append(f"collides (min clearance {metrics['min_clearance_m']:.4f} m)")
    limit = math.degrees(scene.footprint.theta_max)
    if metrics["max_heading_deg"] > limit + 1e-6:
        reasons.append(f"heading {metrics['max_heading_deg']:.3f} deg exceeds {limit:g}")
    if metrics.get("start_error_m", 0.0) > settings.goal_tol:
        reasons.append(f"starts {metrics['start_error_m']:.4f} m from the start")
    if metrics.get("goal_error_m", 0.0) > settings.goal_tol:
        reasons.append(f"ends {metrics['goal_error_m']:.4f} m from the goal")
    if metrics.get("goal_heading_error_deg", 0.0) > settings.goal_heading_tol_deg:
        reasons.append(f"ends {metrics['goal_heading_error_deg']:.3f} deg off the goal heading")
    return reasons
