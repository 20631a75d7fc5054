"""Obstacles: circles, boxes (parked equipment) and polygons (rock piles).

Each obstacle is a plane shape with a shapely geometry (for indexes, plots
and distances), convex pieces for python-fcl, and its name. Angles follow
the pose frame: counter-clockwise from +y, like theta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely

# Circles are drawn and indexed as polygons with this many segments per
# quarter; their distances are computed from the centre and radius exactly.
_QUAD_SEGS = 16


@dataclass(frozen=True)
class Circle:
    """A round obstacle (a prop, a post): centre (x, y) and radius r."""

    name: str
    x: float
    y: float
    r: float

    kind = "circle"

    @cached_property
    def geometry(self) -> shapely.Polygon:
        return shapely.Point(self.x, self.y).buffer(self.r, quad_segs=_QUAD_SEGS)

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class Box:
    """A rectangle: centre (x, y); `length` along its axis, `width` across it;
    its axis at angle (rad) counter-clockwise from +y, like theta."""

    name: str
    x: float
    y: float
    length: float
    width: float
    angle: float

    kind = "box"

    @cached_property
    def corners(self) -> np.ndarray:
        """The four corners, counter-clockwise, (4, 2)."""
        s, c = math.sin(self.angle), math.cos(self.angle)
        along = np.array([-s, c]) * self.length / 2
        across = np.array([-c, -s]) * self.width / 2
        centre = np.array([self.x, self.y])
        return np.array(
            [
                centre - along - across,
                centre - along + across,
                centre + along + across,
                centre + along - across,
            ]
        )

    @cached_property
    def geometry(self) -> shapely.Polygon:
        return shapely.Polygon(self.corners).normalize()


@dataclass(frozen=True)
class PolygonObstacle:
    """Any simple polygon given by its vertices (a rock pile, a broken support)."""

    name: str
    points: tuple[tuple[float, float], ...]

    kind = "polygon"

    @cached_property
    def geometry(self) -> shapely.Polygon:
        return shapely.Polygon(self.points).normalize()


Obstacle = Circle | Box | PolygonObstacle


def convex_pieces(obstacle: Obstacle) -> list[np.ndarray]:
    """Counter-clockwise convex polygons (K, 2) whose union is the obstacle.

    A box is one piece; a convex polygon is itself; any other polygon is cut
    into triangles by a constrained Delaunay triangulation. (Circles become
    fcl Cylinders and have no pieces.)
    """
    if isinstance(obstacle, Circle):
        return []
    geom = obstacle.geometry
    if isinstance(obstacle, Box) or geom.equals(geom.convex_hull):
        return [_ccw(np.asarray(geom.exterior.coords)[:-1])]
    triangles = shapely.constrained_delaunay_triangles(geom)
    return [_ccw(np.asarray(t.exterior.coords)[:-1]) for t in triangles.geoms]


def _ccw(points: np.ndarray) -> np.ndarray:
    x, y = points[:, 0], points[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return points if area > 0 else points[::-1]


def polygon_problems(points: list[list[float]]) -> str:
    """Why a list of vertices is not a usable obstacle polygon, or ''."""
    if len(points) < 3:
        return f"needs at least 3 points (got {len(points)})"
    geom = shapely.Polygon(points)
    if not geom.is_valid:
        return f"is not a simple polygon ({shapely.is_valid_reason(geom)})"
    if geom.area <= 0:
        return "has no area"
    return ""
