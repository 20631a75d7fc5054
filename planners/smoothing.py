"""Bezier corner smoothing of a polyline path (Sec. 3.4, Eq. 14).

The turning points of a waypoint path are grouped: an isolated turning point
gets a cubic curve; two turning points one waypoint apart (adjacent) get a
quartic; two turning points with one straight waypoint between them get a
quintic. Each curve starts and ends on the path's straight legs, tangent to
them, and its control polygon lies inside the corners it replaces, so by the
convex hull property the curve stays inside the corners too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tunnelbench.geometry import wrap


def bezier(control: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points of the Bezier curve with control points (n + 1, 2) at parameters t (Eq. 14)."""
    n = len(control) - 1
    t = np.asarray(t, dtype=float)[:, None]
    coeff = np.array([math.comb(n, i) for i in range(n + 1)], dtype=float)
    i = np.arange(n + 1)
    basis = coeff * t**i * (1 - t) ** (n - i)
    return basis @ control


def bezier_tangent(control: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Derivative of the curve at t: n times the curve of the control differences."""
    n = len(control) - 1
    return n * bezier(np.diff(control, axis=0), t)


@dataclass(frozen=True)
class Corner:
    """One curve replacing waypoints first..last (the turning points of a group).

    start / end: where the curve leaves and rejoins the polyline, on the legs
    before `first` and after `last`; control: the Bezier control points.
    """

    first: int
    last: int
    control: np.ndarray

    @property
    def order(self) -> int:
        return len(self.control) - 1


def turning_points(xy: np.ndarray, min_turn: float) -> np.ndarray:
    """Interior waypoint indices where the direction changes by more than min_turn."""
    d = np.diff(xy, axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs(wrap(np.diff(ang)))
    return np.flatnonzero(turn > min_turn) + 1


def _point_along(a: np.ndarray, b: np.ndarray, dist: float) -> np.ndarray:
    return a + (b - a) * (dist / max(np.hypot(*(b - a)), 1e-300))


def plan_corners(xy: np.ndarray, min_turn: float, reach: float) -> list[Corner]:
    """Bezier corners for the turning points of a polyline (K, 2).

    reach in (0, 0.5]: how far along each leg a curve may start, as a
    fraction of the leg's length; curves on either side of a leg then never
    overlap. Turning points closer than three waypoints form one group: gap 1
    gives a quartic, gap 2 a quintic; farther apart each gets a cubic.
    """
    tp = list(turning_points(xy, min_turn))
    groups: list[list[int]] = []
    for i in tp:
        if groups and i - groups[-1][-1] <= 2 and len(groups[-1]) < 2:
            groups[-1].append(i)
        else:
            groups.append([i])
    corners = []
    for g in groups:
        first, last = g[0], g[-1]
        prev_leg = np.hypot(*(xy[first] - xy[first - 1]))
        next_leg = np.hypot(*(xy[last + 1] - xy[last]))
        start = _point_along(xy[first], xy[first - 1], reach * prev_leg)
        end = _point_along(xy[last], xy[last + 1], reach * next_leg)
        p, q = xy[first], xy[last]
        if first == last:  # cubic: two inner points on the legs, towards the corner
            control = np.array([start, (start + p) / 2, (end + p) / 2, end])
        elif last - first == 1:  # quartic through the middle of the short leg
            control = np.array([start, p, (p + q) / 2, q, end])
        else:  # quintic over the straight waypoint between the two turns
            control = np.array([start, p, p + (q - p) / 3, p + 2 * (q - p) / 3, q, end])
        corners.append(Corner(first, last, control))
    return corners


_REFINEMENTS = 4
_MAX_SAMPLES = 20_000  # a curve that needs more (a cusp) is left unrefined; callers check


def max_sample_turn(tangents: np.ndarray) -> float:
    """The largest turn (rad) between consecutive tangents (M, 2)."""
    ang = np.arctan2(tangents[:, 1], tangents[:, 0])
    return float(np.abs(wrap(np.diff(ang))).max(initial=0.0))


def sample_corner(
    corner: Corner, spacing: float, max_turn: float = math.inf
) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 2) and unit tangents (M, 2) along a corner at about spacing apart.

    Where the tangent turns by more than max_turn (rad) between two samples,
    the samples are refined until it does not: a machine that drives the
    chords between them at the tangents' headings slips by about half the turn.
    """
    chord = float(np.hypot(*np.diff(corner.control, axis=0).T).sum())
    n = max(2, math.ceil(chord / spacing) + 1)
    for _ in range(_REFINEMENTS):
        t = np.linspace(0.0, 1.0, n)
        pts = bezier(corner.control, t)
        tan = bezier_tangent(corner.control, t)
        worst = max_sample_turn(tan)
        if worst <= max_turn or n >= _MAX_SAMPLES:
            break
        n = min(_MAX_SAMPLES, (n - 1) * math.ceil(1.5 * worst / max_turn) + 1)
    tan /= np.maximum(np.hypot(tan[:, 0], tan[:, 1]), 1e-300)[:, None]
    return pts, tan
