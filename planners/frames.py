"""Frames of the world lattices.

The lattice planners (pf-astar, weighted-astar, astar-conventional) plan in
world coordinates in the planning space (geometry/space.py). At each node a
step is laid out in a StepFrame: along the local drift axis (or, in a
junction where the heading rule is lifted, along the machine's own heading)
and across it. Nodes laid out in one frame are counted from one Anchor in
whole steps and lateral units, so that a straight drift carries an exact
lattice (a version-1 corridor: the paper's nodes, bit for bit); nodes are
merged by LatticeHash, a grid of one step along and one lateral unit across
the nearest drift axis (arc length and offset, PlanningSpace.axis_frame).
astar-conventional's 8-connected grid lies on AxisGrid: unit cells along the
drift axes, whose rows follow a bend.

No planner plans in a route frame: the route-frame code went with the last
planner that used it (the OMPL adapters, now in the planning space too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tunnelbench.geometry import motion_heading, wrap
from tunnelbench.geometry.space import AxisFrame, PlanningSpace


@dataclass(frozen=True)
class StepFrame:
    """The directions a step is laid out in: t along (the way the machine's axis
    points when it faces along the frame), n to its right. key names the frame
    (its kind and angle), so that nodes laid out in one frame share an anchor."""

    key: tuple[str, float]
    t: tuple[float, float]
    n: tuple[float, float]

    @classmethod
    def at(cls, kind: str, angle: float) -> StepFrame:
        """The frame of heading angle (our convention: 0 = +y, counter-clockwise)."""
        return cls(
            (kind, angle), (-math.sin(angle), math.cos(angle)), (math.cos(angle), math.sin(angle))
        )


@dataclass(frozen=True)
class Anchor:
    """The origin from which the nodes of one frame are counted: node (a, b) lies a
    lateral units to the right and b steps along the frame from (x, y)."""

    x: float
    y: float
    frame: StepFrame

    def point(self, a: int, b: int, lateral: float, step: float) -> tuple[float, float]:
        across, along = a * lateral, b * step
        n, t = self.frame.n, self.frame.t
        return self.x + across * n[0] + along * t[0], self.y + across * n[1] + along * t[1]


class LatticeHash:
    """Keys that merge nodes: the nearest axis, the arc length and lateral offset along
    it in whole steps and lateral units (counted from the start on its own axis), and
    the machine's heading: in bins of junction_bin rad in a junction, where the
    heading rule is lifted and one place may be reached facing any way; elsewhere in
    bins of heading_bin rad, or not at all when heading_bin is 0 (within theta_max of
    a one-way axis every heading at a place is one state, as in Algorithm 2)."""

    _NONE = -1  # the heading part of a key where headings are not told apart
    _JUNCTION = 1_000_000  # junction bins are counted from here, apart from the others

    def __init__(
        self,
        start: AxisFrame,
        step: float,
        lateral: float,
        heading_bin: float = 0.0,
        junction_bin: float = 0.0,
    ) -> None:
        self.step, self.lateral = step, lateral
        self.ref = (int(start.axis[0]), float(start.s[0]), float(start.l[0]))
        self.heading_bin, self.junction_bin = heading_bin, junction_bin

    def heading_keys(self, theta: np.ndarray, junction: np.ndarray) -> np.ndarray:
        """The heading part of the keys of headings theta at places in a junction or not."""
        junction = np.asarray(junction, dtype=bool)
        out = np.full(junction.shape, self._NONE, dtype=np.int64)
        if self.heading_bin <= 0 and (self.junction_bin <= 0 or not junction.any()):
            return out  # positions only here
        theta = wrap(np.asarray(theta, dtype=float))
        for size, where, base in (
            (self.heading_bin, ~junction, 0),
            (self.junction_bin, junction, self._JUNCTION),
        ):
            if size > 0 and where.any():
                bins = round(2 * math.pi / size)
                out[where] = base + np.round(theta[where] / size).astype(np.int64) % bins
        return out

    def keys(self, frame: AxisFrame, theta: np.ndarray) -> list[tuple]:
        """The keys of headings theta at the points of frame."""
        axis0, s0, l0 = self.ref
        on_start = frame.axis == axis0
        s = np.round((frame.s - np.where(on_start, s0, 0.0)) / self.step).astype(np.int64)
        l = np.round((frame.l - np.where(on_start, l0, 0.0)) / self.lateral).astype(np.int64)
        h = self.heading_keys(theta, frame.junction)
        return list(zip(frame.axis.tolist(), s.tolist(), l.tolist(), h.tolist(), strict=True))


class AxisGrid:
    """A grid of unit cells along the drift axes: node (axis, i, j) lies j units along
    the axis and i units to its right, counted from the start's projection on the
    start's axis (from the axis's origin on the others); a point belongs to the node
    of the nearest axis whose cell holds it (PlanningSpace.axis_frame). Along a
    straight axis it is a square grid; around a bend its rows follow the bend."""

    def __init__(self, space: PlanningSpace, unit: float, start: np.ndarray) -> None:
        self.space, self.unit = space, unit
        frame = space.axis_frame(np.asarray(start, dtype=float)[None, :2])
        self.axis0 = int(frame.axis[0])
        self.ref0 = (float(frame.s[0]), float(frame.l[0]))

    def _ref(self, axis: int) -> tuple[float, float]:
        return self.ref0 if axis == self.axis0 else (0.0, 0.0)

    def points(self, axis: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """World points (N, 2) of nodes (axis, i, j)."""
        s0, l0 = self._ref(axis)
        j, i = np.asarray(j, dtype=float), np.asarray(i, dtype=float)
        return self.space.axis_point(axis, s0 + j * self.unit, l0 + i * self.unit)

    def tangents(self, axis: int, j: np.ndarray) -> np.ndarray:
        """The axis's heading at nodes (axis, ., j): the direction of its chord over one
        unit centred on them, which follows a bend across the vertices of its polyline
        (the heading of a straight axis)."""
        s0, _ = self._ref(axis)
        s = s0 + np.asarray(j, dtype=float) * self.unit
        zero = np.zeros(len(s))
        ahead = self.space.axis_point(axis, s + self.unit / 2, zero)
        behind = self.space.axis_point(axis, s - self.unit / 2, zero)
        return motion_heading(ahead - behind)

    def nodes(self, xy: np.ndarray) -> list[tuple[int, int, int]]:
        """The nodes whose cells hold points (N, 2)."""
        frame = self.space.axis_frame(xy)
        out = []
        for axis, s, l in zip(frame.axis.tolist(), frame.s.tolist(), frame.l.tolist(), strict=True):
            s0, l0 = self._ref(axis)
            out.append((axis, round((l - l0) / self.unit), round((s - s0) / self.unit)))
        return out
