"""Path metrics, defined once for the whole suite.

A path is an (N, 3) array of poses; between two poses the machine moves by
linear interpolation of x, y and theta. The figures here describe a path's
shape and how it is driven; geometry.validation turns them, with the exact
collision certificate, into a verdict.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from tunnelbench.geometry.footprint import as_poses
from tunnelbench.geometry.motion import (
    cusp_indices,
    motion_heading,
    segments,
    wrap,
)

_EPS = 1e-12

__all__ = [
    "MetricSettings",
    "curvature_metrics",
    "densify",
    "densify_polylines",
    "densify_segments",
    "heading_metrics",
    "menger_curvature",
    "motion_heading",
    "path_length",
    "resample",
    "turning_metrics",
    "wrap",
]


@dataclass(frozen=True)
class MetricSettings:
    """step: arc-length resampling step for the turn figures (m).
    validate_step: the most any outline vertex may move between two poses
    that a planner checks (m), and the accuracy of the reported minimum
    clearance. goal_tol / goal_heading_tol_deg: how close the path's last
    pose must come to the goal; the first pose must be as close to the
    start. curvature_chord_m: the chord of the Menger curvature estimate;
    0 means 5 x step.
    """

    step: float = 0.1
    validate_step: float = 0.01
    goal_tol: float = 0.01
    goal_heading_tol_deg: float = 1.0
    curvature_chord_m: float = 0.0

    @property
    def chord(self) -> float:
        return self.curvature_chord_m if self.curvature_chord_m > 0 else 5 * self.step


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


def _arc_length(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative arc length of a polyline and the mask of its non-degenerate points."""
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > _EPS])  # np.interp needs increasing s
    return s, keep


def _at(xy: np.ndarray, s: np.ndarray, keep: np.ndarray, targets: np.ndarray) -> np.ndarray:
    return np.column_stack(
        [np.interp(targets, s[keep], xy[keep, 0]), np.interp(targets, s[keep], xy[keep, 1])]
    )


def resample(xy: np.ndarray, step: float) -> np.ndarray:
    """Points at arc length 0, step, 2 step, ... and the end of a polyline (M, 2)."""
    s, keep = _arc_length(xy)
    if s[-1] <= _EPS:
        return xy[:1]
    targets = np.arange(0.0, s[-1], step)
    if s[-1] - targets[-1] > _EPS * max(1.0, s[-1]):
        targets = np.append(targets, s[-1])
    return _at(xy, s, keep, targets)


def _pieces(path: np.ndarray, machine_length: float) -> list[np.ndarray]:
    """The path's xy split at its cusps (changes of driving direction)."""
    cuts = [0, *cusp_indices(path, machine_length).tolist(), len(path) - 1]
    return [path[a : b + 1, :2] for a, b in itertools.pairwise(cuts) if b > a]


def turning_metrics(path: np.ndarray, step: float, machine_length: float) -> dict[str, float]:
    """The paper's turn figures, from the path resampled at arc-length step.

    The path is split at its cusps and each piece is resampled; max_turn_rad
    is the largest change of the direction of motion between consecutive
    resampled segments (the paper's "max turn"). It sees only the xy track:
    a turn in place leaves no trace in it. max_turn_raw_rad is the same over
    the given waypoints.
    """
    path = as_poses(path)
    turns, raw = [np.zeros(0)], [np.zeros(0)]
    for piece in _pieces(path, machine_length):
        turns.append(_turns(_segment_headings(resample(piece, step))))
        raw.append(_turns(_segment_headings(piece)))
    t, r = np.concatenate(turns), np.concatenate(raw)
    return {
        "max_turn_rad": float(t.max(initial=0.0)),
        "max_turn_raw_rad": float(r.max(initial=0.0)),
        "cusps": len(cusp_indices(path, machine_length)),
    }


def menger_curvature(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Curvature of the circle through three points (..., 2): 4 area / product of sides."""
    ab, bc, ca = b - a, c - b, a - c
    cross = ab[..., 0] * (-ca[..., 1]) - ab[..., 1] * (-ca[..., 0])
    sides = np.hypot(*np.moveaxis(ab, -1, 0)) * np.hypot(*np.moveaxis(bc, -1, 0))
    sides = sides * np.hypot(*np.moveaxis(ca, -1, 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 2.0 * np.abs(cross) / sides
    return np.where(sides > 0, k, 0.0)


def curvature_metrics(
    path: np.ndarray, step: float, chord: float, machine_length: float
) -> dict[str, float]:
    """Curvature of the xy track, by the Menger estimate over a fixed chord.

    Between cusps, at every arc length s (step apart) with s - chord/2 and
    s + chord/2 on the piece, the curvature of the circle through the track
    points at s - chord/2, s and s + chord/2. Three points of a circle give
    its curvature exactly, so on a smooth track the estimate converges to
    the true curvature as the polyline is refined, and it does not depend on
    step; a corner of angle a reads 2 sin(a / 2) / (chord / 2). Pieces
    shorter than the chord give no estimate.
    """
    path = as_poses(path)
    h = chord / 2
    kappa = [np.zeros(0)]
    for piece in _pieces(path, machine_length):
        s, keep = _arc_length(piece)
        if s[-1] < chord - _EPS:
            continue
        centre = np.arange(h, s[-1] - h + _EPS, step)
        if not len(centre):
            continue
        k = menger_curvature(
            _at(piece, s, keep, centre - h),
            _at(piece, s, keep, centre),
            _at(piece, s, keep, centre + h),
        )
        kappa.append(k)
    k = np.concatenate(kappa)
    return {
        "max_curvature_per_m": float(k.max(initial=0.0)),
        "mean_curvature_per_m": float(k.mean()) if len(k) else 0.0,
    }


def heading_metrics(path: np.ndarray, machine_length: float) -> dict[str, float]:
    """How the machine's axis moves along a path: limits, rotation, slip and pivots.

    Slip is the largest angle between a segment's direction of motion and the
    machine's axis along it, modulo 180 degrees (0: along the axis, forwards
    or backwards; 90: sideways). A pivot is a run of consecutive segments
    that turn without translating; max_pivot_rad is the largest rotation of
    one run. max_heading_change_rad is the largest heading change of one
    moving segment or one pivot (a pivot split into several poses counts
    whole). aol_rad_per_m is the total rotation over the length (Bench-MR's
    angle over length).
    """
    path = as_poses(path)
    theta = path[:, 2]
    length = path_length(path)
    rotation = float(np.abs(wrap(np.diff(theta))).sum())
    out = {
        "max_heading_deg": float(np.degrees(np.abs(wrap(theta)).max())),
        "rotation_rad": rotation,
        "max_slip_deg": 0.0,
        "pivots": 0,
        "max_pivot_rad": 0.0,
        "max_heading_change_rad": 0.0,
        "aol_rad_per_m": rotation / length if length > _EPS else 0.0,
        "reverse_m": 0.0,
    }
    if len(path) < 2:
        return out
    seg = segments(path, machine_length)
    runs = _runs(seg.pivot)
    pivot_turns = [float(np.abs(seg.dtheta[a:b]).sum()) for a, b in runs]
    moving_turns = np.abs(seg.dtheta[~seg.still])
    out |= {
        "max_slip_deg": float(seg.slip_deg.max(initial=0.0)),
        "pivots": len(runs),
        "max_pivot_rad": max(pivot_turns, default=0.0),
        "max_heading_change_rad": max(
            max(pivot_turns, default=0.0), float(moving_turns.max(initial=0.0))
        ),
        "reverse_m": float(seg.translation[seg.reverse].sum()),
    }
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges of the runs of True in a boolean array."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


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
