"""Exact footprint collision and clearance with python-fcl.

The 2D scene is extruded into prisms: the T's two convex pieces become fcl
Convex prisms, each side wall a Box and each circular obstacle a Cylinder.
The robot's prisms are shorter than the walls and cylinders, so every
distance that FCL reports is the planar one.

python-fcl has no batched query, so FCL is called per pose and candidate
pair. A vectorized broad phase comes first: obstacles are windowed in y
(which keeps the cost per pose independent of the tunnel's length) and each
pair gets a lower bound on its distance from axis-aligned boxes; FCL only
decides the pairs that the bound cannot settle.
"""

from __future__ import annotations

import math

import fcl
import numpy as np

from tunnelbench.geometry.footprint import Footprint, as_poses, body_to_world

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
        self._piece_index = footprint.convex_piece_index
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

    def _bounds(self, poses: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """Broad phase: a lower bound on the distance of each piece to each candidate.

        Returns bounds (N, pieces, 2 + K) for the left wall, the right wall and
        K candidate circles (inf where a circle slot is unused), and the circle
        indices (N, K). The bound is the gap between the piece's axis-aligned
        box and the wall, or from the circle's rim to the box; FCL decides
        every pair whose bound does not already settle it.
        """
        verts = body_to_world(poses, self.footprint.key_points)  # (N, 9, 2)
        lo_xy = np.stack([verts[:, ix].min(axis=1) for ix in self._piece_index], axis=1)
        hi_xy = np.stack([verts[:, ix].max(axis=1) for ix in self._piece_index], axis=1)
        half = self.width / 2
        left = np.maximum(lo_xy[..., 0] + half, 0.0)
        right = np.maximum(half - hi_xy[..., 0], 0.0)
        lo, hi = self._windows(poses, margin)
        k = int((hi - lo).max(initial=0))
        idx = lo[:, None] + np.arange(k)[None, :]
        used = idx < hi[:, None]
        idx = np.minimum(idx, max(len(self._circles) - 1, 0))
        if k:
            c = self._circles[idx]  # (N, K, 3)
            gx = np.maximum(
                np.maximum(
                    lo_xy[:, :, None, 0] - c[:, None, :, 0], c[:, None, :, 0] - hi_xy[:, :, None, 0]
                ),
                0,
            )
            gy = np.maximum(
                np.maximum(
                    lo_xy[:, :, None, 1] - c[:, None, :, 1], c[:, None, :, 1] - hi_xy[:, :, None, 1]
                ),
                0,
            )
            rim = np.maximum(np.hypot(gx, gy) - c[:, None, :, 2], 0.0)
            rim = np.where(used[:, None, :], rim, np.inf)
        else:
            rim = np.zeros((len(poses), len(self._pieces), 0))
        return np.concatenate([left[..., None], right[..., None], rim], axis=2), idx

    def _other(self, slot: int, idx_row: np.ndarray) -> fcl.CollisionObject:
        return self._walls[slot] if slot < 2 else self._circle_objs[int(idx_row[slot - 2])]

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """True where the footprint touches a wall or an obstacle, (N,)."""
        poses = as_poses(poses)
        out = np.zeros(len(poses), dtype=bool)
        bounds, idx = self._bounds(poses, 0.0)
        touching = bounds <= 1e-9  # the pairs the broad phase cannot clear
        for i in np.flatnonzero(touching.any(axis=(1, 2))):
            self._place(poses[i])
            for piece, slot in zip(*np.nonzero(touching[i]), strict=True):
                other = self._other(slot, idx[i])
                hit = fcl.collide(
                    self._pieces[piece], other, fcl.CollisionRequest(), fcl.CollisionResult()
                )
                if hit > 0:
                    out[i] = True
                    break
        return out

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """Signed distance (m) from the footprint to the nearest wall or obstacle.

        Positive when free, <= 0 on contact, and minus the penetration depth
        when FCL's signed distance reports one (convex pairs). Pairs are
        measured nearest bound first; a pair whose bound exceeds the best
        distance so far cannot be nearer and is not measured.
        """
        poses = as_poses(poses)
        out = np.empty(len(poses))
        # The nearest wall is at most W/2 from the origin, so an obstacle
        # farther than that from every footprint point cannot be nearer.
        bounds, idx = self._bounds(poses, self.width / 2)
        n_slots = bounds.shape[2]
        flat = bounds.reshape(len(poses), -1)
        order = np.argsort(flat, axis=1, kind="stable")
        for i in range(len(poses)):
            self._place(poses[i])
            best = math.inf
            for pair in order[i]:
                if flat[i, pair] >= best:
                    break
                piece, slot = divmod(int(pair), n_slots)
                d = fcl.distance(
                    self._pieces[piece],
                    self._other(slot, idx[i]),
                    fcl.DistanceRequest(enable_signed_distance=True),
                    fcl.DistanceResult(),
                )
                best = min(best, d)
            out[i] = best
        return out
