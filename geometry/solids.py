"""Exact footprint collision and clearance with python-fcl, in any tunnel.

The scene's solids, extruded into prisms:

- the rock along the walls: one thin slab (fcl Convex) behind each wall
  segment, wholly in the rock (cut to it and split into triangles where the
  rock is thinner than the slab: tunnel.wall_slabs), so the slabs' inner
  edges are the walls and no slab reaches into the free region;
- the obstacles: circles as fcl Cylinders, boxes as fcl Boxes, polygons as
  their convex pieces (fcl Convex);
- the footprint: its two convex pieces (fcl Convex), shorter than the rest,
  so every distance FCL reports is the planar one.

A footprint deeper in the rock than the slabs meets no solid; it is caught by
its origin, which then lies outside the free region. Every solid sits in a
shapely STRtree and gets its fcl object only when a pose comes near it, so
the cost per pose depends on what lies near the pose, not on the size of the
mine. A broad phase of axis-aligned boxes comes first; FCL decides only the
pairs that the boxes cannot.
"""

from __future__ import annotations

import math
from functools import cached_property

import fcl
import numpy as np
import shapely

from tunnelbench.geometry import kernels
from tunnelbench.geometry.footprint import Footprint, as_poses, body_to_world
from tunnelbench.geometry.shapes import Box, Circle, Obstacle, convex_pieces
from tunnelbench.geometry.tunnel import MAX_WALL_SEGMENT, TunnelMap, wall_slabs

_ROBOT_HALF_HEIGHT = 0.5
_ENV_HALF_HEIGHT = 1.0
_TOUCH = 1e-9  # a box gap (m) at which the broad phase counts two boxes as touching
_BAND_WB = 0.02  # thickness of the rock slabs behind the walls, as a share of the body width


def prism(polygon: np.ndarray, half_height: float) -> fcl.Convex:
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


def _ccw(points: np.ndarray) -> np.ndarray:
    x, y = points[:, 0], points[:, 1]
    area = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return points if area > 0 else points[::-1]


class _Solid:
    """One solid: its fcl object is made on first use."""

    __slots__ = ("_obj", "data", "kind")

    def __init__(self, kind: str, data: object) -> None:
        self.kind = kind
        self.data = data
        self._obj: fcl.CollisionObject | None = None

    @property
    def obj(self) -> fcl.CollisionObject:
        if self._obj is None:
            self._obj = _make(self.kind, self.data)
        return self._obj


def _make(kind: str, data: object) -> fcl.CollisionObject:
    if kind == "cylinder":
        c = data
        return fcl.CollisionObject(
            fcl.Cylinder(float(c.r), 2 * _ENV_HALF_HEIGHT),
            fcl.Transform(np.array([float(c.x), float(c.y), 0.0])),
        )
    if kind == "box":
        b = data
        geom = fcl.Box(float(b.width), float(b.length), 2 * _ENV_HALF_HEIGHT)
        tf = fcl.Transform(_yaw_rotation(float(b.angle)), np.array([float(b.x), float(b.y), 0.0]))
        return fcl.CollisionObject(geom, tf)
    return fcl.CollisionObject(prism(np.asarray(data), _ENV_HALF_HEIGHT))


class SolidModel:
    """FCL model of one scene: the footprint's pieces against rock and obstacles.

    clearance() is exact up to `cap` metres and reports `cap` beyond it (a
    lower bound), which is all the validator's certificate needs.
    """

    def __init__(
        self,
        footprint: Footprint,
        tunnel: TunnelMap,
        obstacles: tuple[Obstacle, ...],
        cap: float | None = None,
    ) -> None:
        self.footprint = footprint
        self.tunnel = tunnel
        self.cap = float(cap if cap is not None else footprint.W_b)
        self._pieces = [
            fcl.CollisionObject(prism(piece, _ROBOT_HALF_HEIGHT))
            for piece in footprint.convex_pieces
        ]
        self._piece_index = footprint.convex_piece_index
        solids: list[_Solid] = []
        shapes: list[shapely.Geometry] = []
        # Slabs no longer than twice the reach: FCL's distances lose precision
        # on long, thin convex pieces.
        slab_len = min(MAX_WALL_SEGMENT, 2 * footprint.reach)
        for slab in wall_slabs(tunnel.region, _BAND_WB * footprint.W_b, slab_len):
            solids.append(_Solid("slab", _ccw(slab)))
            shapes.append(shapely.Polygon(slab))
        for ob in obstacles:
            if isinstance(ob, Circle):
                solids.append(_Solid("cylinder", ob))
                shapes.append(ob.geometry)
            elif isinstance(ob, Box):
                solids.append(_Solid("box", ob))
                shapes.append(ob.geometry)
            else:
                for piece in convex_pieces(ob):
                    solids.append(_Solid("convex", piece))
                    shapes.append(shapely.Polygon(piece))
        self._solids = solids
        self._bounds = shapely.bounds(np.array(shapes, dtype=object)).reshape(-1, 4)
        self._tree = shapely.STRtree(shapes)

    # ----- the broad phase -------------------------------------------------------------
    @cached_property
    def _piece_csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The footprint's key points (K, 2) and each convex piece's indices into them
        (CSR: piece p owns idx[ptr[p]:ptr[p + 1]])."""
        idx = [np.asarray(ix, dtype=np.int64) for ix in self._piece_index]
        ptr = np.cumsum([0, *(len(ix) for ix in idx)]).astype(np.int64)
        body = np.ascontiguousarray(self.footprint.key_points, dtype=float)
        return body, ptr, np.concatenate(idx)

    def _piece_boxes(self, poses: np.ndarray) -> np.ndarray:
        """Axis-aligned boxes (N, pieces, 4) of the footprint's convex pieces."""
        body, ptr, idx = self._piece_csr
        out = np.empty((len(poses), len(ptr) - 1, 4))
        kernels.piece_boxes(np.ascontiguousarray(poses, dtype=float), body, ptr, idx, out)
        return out

    def _pairs(
        self, boxes: np.ndarray, margin: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Candidate (pose, piece, solid) triples whose boxes lie within margin, and
        the gap between their boxes (a lower bound on their distance)."""
        k = boxes.shape[1]
        flat = boxes.reshape(-1, 4)
        grown = shapely.box(
            flat[:, 0] - margin, flat[:, 1] - margin, flat[:, 2] + margin, flat[:, 3] + margin
        )
        which, solid = self._tree.query(grown)
        pose, piece = np.divmod(which, k)
        a, b = flat[which], self._bounds[solid]
        gx = np.maximum(np.maximum(a[:, 0] - b[:, 2], b[:, 0] - a[:, 2]), 0.0)
        gy = np.maximum(np.maximum(a[:, 1] - b[:, 3], b[:, 1] - a[:, 3]), 0.0)
        return pose, piece, solid, np.hypot(gx, gy)

    def _place(self, pose: np.ndarray) -> None:
        transform = fcl.Transform(
            _yaw_rotation(float(pose[2]) + math.pi / 2),
            np.array([float(pose[0]), float(pose[1]), 0.0]),
        )
        for piece in self._pieces:
            piece.setTransform(transform)

    # ----- queries ----------------------------------------------------------------------
    def collides(self, poses: np.ndarray) -> np.ndarray:
        """True where the footprint touches rock or an obstacle, (N,)."""
        poses = as_poses(poses)
        out = ~self.tunnel.contains(poses[:, :2])
        return self._collides(poses, out, *self._pairs(self._piece_boxes(poses), 0.0))

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """Signed distance (m) from the footprint to the nearest solid, capped at `cap`.

        Positive when free, <= 0 on contact. Into an obstacle, minus FCL's
        penetration depth (a circle is measured exactly in the plane: FCL's
        GJK distance to a cylinder can come out too large); into the rock (the
        slabs are thin, so FCL's depth would be the slab's), minus the depth of
        the footprint's deepest vertex past the walls. Pairs are measured
        nearest box first; a pair whose box gap exceeds the best distance so
        far cannot be nearer.
        """
        poses = as_poses(poses)
        wall_contact = ~self.tunnel.contains(poses[:, :2])
        pairs = self._pairs(self._piece_boxes(poses), self.cap)
        return self._clearance(poses, wall_contact, *pairs)

    def measure(self, poses: np.ndarray) -> np.ndarray:
        """clearance(), forced <= 0 wherever collides() reports contact: both from one
        broad phase (the pairs of collides() are those of clearance() whose boxes
        touch), as the certifier asks for them."""
        poses = as_poses(poses)
        outside = ~self.tunnel.contains(poses[:, :2])
        pose, piece, solid, gap = self._pairs(self._piece_boxes(poses), self.cap)
        c = self._clearance(poses, outside.copy(), pose, piece, solid, gap)
        near = gap <= _TOUCH
        hit = self._collides(poses, outside, pose[near], piece[near], solid[near], gap[near])
        return np.where(hit, np.minimum(c, 0.0), c)

    def _collides(
        self,
        poses: np.ndarray,
        out: np.ndarray,
        pose: np.ndarray,
        piece: np.ndarray,
        solid: np.ndarray,
        gap: np.ndarray,
    ) -> np.ndarray:
        """collides() from the broad phase's pairs; out holds the poses already known
        to touch (their origin outside the free region) and is filled in."""
        touching = gap <= _TOUCH
        pose, piece, solid = pose[touching], piece[touching], solid[touching]
        order = np.lexsort((piece, pose))
        last = -1
        for i, k, j in zip(
            pose[order].tolist(), piece[order].tolist(), solid[order].tolist(), strict=True
        ):
            if out[i]:
                continue
            if i != last:
                self._place(poses[i])
                last = i
            hit = fcl.collide(
                self._pieces[k], self._solids[j].obj, fcl.CollisionRequest(), fcl.CollisionResult()
            )
            if hit > 0:
                out[i] = True
        return out

    def _clearance(
        self,
        poses: np.ndarray,
        wall_contact: np.ndarray,
        pose: np.ndarray,
        piece: np.ndarray,
        solid: np.ndarray,
        gap: np.ndarray,
    ) -> np.ndarray:
        """clearance() from the broad phase's pairs within cap; wall_contact holds the
        poses whose origin lies outside the free region and is filled in."""
        out = np.full(len(poses), self.cap)
        order = np.lexsort((gap, pose))
        pose, piece, solid, gap = pose[order], piece[order], solid[order], gap[order]
        starts = np.searchsorted(pose, np.arange(len(poses)))
        ends = np.searchsorted(pose, np.arange(len(poses)), side="right")
        # FCL's GJK distance to a cylinder can come out too large (1.2 mm at 4.2 mm
        # from a 5 cm prop, found by hypothesis), which is unsafe for the
        # certificate: the circles are measured exactly in the plane, all at once.
        disc = self._discs[0][solid]
        disc_best = np.full(len(poses), np.inf)
        if disc.any():
            d = self._disc_gaps(poses, pose[disc], piece[disc], solid[disc])
            np.minimum.at(disc_best, pose[disc], d)
        for i in np.flatnonzero(starts < ends).tolist():
            self._place(poses[i])
            best = min(self.cap, disc_best[i])
            for t in range(starts[i], ends[i]):
                # No pair left can be nearer; pairs whose boxes overlap are all
                # measured, since any of them may be the deepest contact.
                if gap[t] > 0 and gap[t] >= best - 1e-9:
                    break
                s = self._solids[int(solid[t])]
                if s.kind == "cylinder":
                    continue
                d = fcl.distance(
                    self._pieces[int(piece[t])],
                    s.obj,
                    fcl.DistanceRequest(enable_signed_distance=True),
                    fcl.DistanceResult(),
                )
                if s.kind == "slab" and d <= 0:
                    wall_contact[i] = True
                    continue
                best = min(best, d)
            out[i] = best
        if wall_contact.any():
            out[wall_contact] = np.minimum(
                out[wall_contact], -self._wall_depth(poses[wall_contact])
            )
        return out

    @cached_property
    def _piece_rings(self) -> tuple[np.ndarray, np.ndarray]:
        """The footprint's convex pieces in the body frame, joined, and their offsets."""
        pieces = self.footprint.convex_pieces
        body = np.ascontiguousarray(np.concatenate(pieces), dtype=float)
        return body, np.cumsum([0, *(len(p) for p in pieces)]).astype(np.int64)

    @cached_property
    def _discs(self) -> tuple[np.ndarray, np.ndarray]:
        """Per solid: is it a circle, and its (x, y, r) (zeros for the others)."""
        is_disc = np.array([sd.kind == "cylinder" for sd in self._solids], dtype=bool)
        xyr = np.zeros((len(self._solids), 3))
        for k in np.flatnonzero(is_disc):
            c = self._solids[k].data
            xyr[k] = (c.x, c.y, c.r)
        return is_disc, xyr

    def _disc_gaps(
        self, poses: np.ndarray, pose: np.ndarray, piece: np.ndarray, solid: np.ndarray
    ) -> np.ndarray:
        """Signed distance of each (pose, piece, circle) pair (kernels.convex_disc_gap)."""
        body, body_off = self._piece_rings
        return kernels.convex_disc_gap(
            np.ascontiguousarray(poses, dtype=float),
            pose.astype(np.int64),
            piece.astype(np.int64),
            solid.astype(np.int64),
            body,
            body_off,
            self._discs[1],
        )

    def _wall_depth(self, poses: np.ndarray) -> np.ndarray:
        """How far the deepest footprint vertex lies past the walls (>= 1e-12)."""
        verts = body_to_world(poses, self.footprint.key_points).reshape(-1, 2)
        depth = np.zeros(len(verts))
        outside = ~self.tunnel.contains(verts)
        if outside.any():
            pts = shapely.points(verts[outside])
            _, d = self.tunnel.wall_tree.query_nearest(pts, return_distance=True, all_matches=False)
            depth[outside] = d
        return np.maximum(depth.reshape(len(poses), -1).max(axis=1), 1e-12)
