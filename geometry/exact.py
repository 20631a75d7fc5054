"""Exact footprint collision and clearance with python-fcl.

The 2D scene is extruded into prisms: the T's two convex pieces become fcl
Convex prisms, each side wall a Box and each circular obstacle a Cylinder.
The robot's prisms are shorter than the walls and cylinders, so every
distance that FCL reports is the planar one.

python-fcl has no batched query, so the loop over poses calls FCL once per
pose and candidate pair; the candidates are narrowed first (walls always, and
only the obstacles whose y range can matter), which keeps the cost per pose
independent of the tunnel's length.
"""

from __future__ import annotations

import math

import fcl
import numpy as np

from tunnelbench.geometry.footprint import Footprint, as_poses

_ROBOT_HALF_HEIGHT = 0.5
_ENV_HALF_HEIGHT = 1.0


def _prism(polygon: np.ndarray, half_height: float) -> fcl.Convex:
    """Extrude a counter-clockwise convex polygon (K, 2) into an fcl Convex."""
    k = len(polygon)
    bottom = np.column_stack([polygon, np.full(k, -half_height)])
    top = np.column_stack([polygon, np.full(k, half_height)])
    vertices = np.vstack([bottom, top])
    faces = [k, *range(k - 1, -1, -1), k, *range(k, 2 * k)]
    for i in range(k):
        j = (i + 1) % k
        faces += [4, i, j, k + j, k + i]
    return fcl.Convex(vertices, k + 2, np.asarray(faces, dtype=np.int32))


def _yaw_rotation(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class ExactModel:
    """FCL model of one scene: the footprint's pieces against walls and circles."""

    def __init__(
        self,
        footprint: Footprint,
        width: float,
        length: float,
        circles: np.ndarray,
    ) -> None:
        self.footprint = footprint
        self.width = width
        # Pieces are placed with a yaw of theta + pi/2: body forward -> world +y.
        self._pieces = [
            fcl.CollisionObject(_prism(piece, _ROBOT_HALF_HEIGHT))
            for piece in footprint.convex_pieces
        ]
        # The walls are boxes of a local length that follow the poses along y:
        # FCL loses millimetres on a 3 km box near its corners, and a local box
        # keeps the cost per pose independent of the tunnel's length. Every
        # wall point within reach + width of a pose is inside the box.
        self.length = length
        near = footprint.reach + width
        self._wall_step = near / 2
        half = near + self._wall_step
        if 2 * half >= length:
            half = length / 2
        self._wall_half = half
        self._thickness = 2 * footprint.reach + width
        box = fcl.Box(self._thickness, 2 * half, 2 * _ENV_HALF_HEIGHT)
        self._walls = [fcl.CollisionObject(box) for _ in range(2)]
        self._wall_centre = math.nan
        self._move_walls(length / 2)
        order = np.argsort(circles[:, 1], kind="stable") if len(circles) else np.arange(0)
        self._circles = circles[order]
        self._circle_y = self._circles[:, 1].copy()
        self._circle_objs = [
            fcl.CollisionObject(
                fcl.Cylinder(float(r), 2 * _ENV_HALF_HEIGHT),
                fcl.Transform(np.array([float(x), float(y), 0.0])),
            )
            for x, y, r in self._circles
        ]
        self._max_r = float(self._circles[:, 2].max()) if len(self._circles) else 0.0

    def _move_walls(self, y: float) -> None:
        """Centre the wall boxes near y (snapped, and kept inside 0..length)."""
        half = self._wall_half
        centre = min(max(round(y / self._wall_step) * self._wall_step, half), self.length - half)
        if centre == self._wall_centre:
            return
        self._wall_centre = centre
        for side, wall in zip((-1.0, 1.0), self._walls, strict=True):
            x = side * (self.width / 2 + self._thickness / 2)
            wall.setTransform(fcl.Transform(np.array([x, centre, 0.0])))

    def _place(self, pose: np.ndarray) -> None:
        self._move_walls(float(pose[1]))
        transform = fcl.Transform(
            _yaw_rotation(float(pose[2]) + math.pi / 2),
            np.array([float(pose[0]), float(pose[1]), 0.0]),
        )
        for piece in self._pieces:
            piece.setTransform(transform)

    def _windows(self, poses: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """Index range [lo, hi) of the circles within reach + margin in y."""
        half = self.footprint.reach + margin + self._max_r
        lo = np.searchsorted(self._circle_y, poses[:, 1] - half, side="left")
        hi = np.searchsorted(self._circle_y, poses[:, 1] + half, side="right")
        return lo, hi

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """True where the footprint touches a wall or an obstacle, (N,)."""
        poses = as_poses(poses)
        out = np.zeros(len(poses), dtype=bool)
        lo, hi = self._windows(poses, 0.0)
        for i, pose in enumerate(poses):
            self._place(pose)
            others = self._walls + self._circle_objs[lo[i] : hi[i]]
            out[i] = any(
                fcl.collide(piece, other, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
                for piece in self._pieces
                for other in others
            )
        return out

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """Signed distance (m) from the footprint to the nearest wall or obstacle.

        Positive when free, <= 0 on contact, and minus the penetration depth
        when FCL's signed distance reports one (convex pairs).
        """
        poses = as_poses(poses)
        out = np.empty(len(poses))
        # The nearest wall is at most W/2 from the origin, so an obstacle
        # farther than that from every footprint point cannot be nearer.
        lo, hi = self._windows(poses, self.width / 2)
        for i, pose in enumerate(poses):
            self._place(pose)
            others = self._walls + self._circle_objs[lo[i] : hi[i]]
            out[i] = min(
                fcl.distance(
                    piece,
                    other,
                    fcl.DistanceRequest(enable_signed_distance=True),
                    fcl.DistanceResult(),
                )
                for piece in self._pieces
                for other in others
            )
        return out
