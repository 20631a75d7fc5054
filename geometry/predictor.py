"""The paper's collision predictor P_U (Eqs. 3-9, Algorithm 1), in any tunnel.

P_U of a pose is the composite field (Eq. 7: the larger of the tunnel's and
the obstacles' fields) at the footprint's outline, maximised over it and
divided by U_f (Eqs. 6-9). Two modes:

- "exact": the true maximum over the continuous outline. Both fields only
  grow towards what they guard, so the maximum is the field at the outline's
  smallest distance to a wall, and to each obstacle: one exact distance
  (shapely) per pose and nearby shape.
- "paper": Algorithm 1. The outline is sampled every paper_spacing metres
  and the field is read at the nearest node of a grid of spacing paper_grid
  (0 reads the closed form at the sample itself).

The tunnel field. In a version-1 corridor it is Eq. 3 of the lateral
position, both readings of its left piece included. In any other tunnel it
is Eq. 3 (symmetric reading) as a function of the distance to the nearest
wall, with the local width (the nearest drift axis's width) in place of W,
and held at 0 beyond half that width (the centre-line's value; only a
junction or a chamber is that wide). The obstacle field is Eq. 4 of the
distance to the obstacle's rim: r - R for a circle, the distance to a box or
polygon for the others (U_in inside).

The outline-only predictor cannot see a shape that lies wholly inside the
footprint (no continuous motion gets there without crossing the outline);
start and goal poses are always checked exactly.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import shapely

from tunnelbench.geometry.field import (
    FieldParams,
    obstacle_gap_field,
    tunnel_field,
    tunnel_field_peaks,
    wall_field,
)
from tunnelbench.geometry.footprint import Footprint, body_to_world
from tunnelbench.geometry.shapes import Box, Circle, Obstacle
from tunnelbench.geometry.tunnel import TunnelMap

_CHUNK = 8192  # poses per vectorized block; bounds memory for any N
_TILES = 4096  # cached local wall sets (LRU-free: bounded by clearing)
_SHIFT = 6
_BLOCK = 1 << _SHIFT  # grid nodes per side of one cached block of the paper grid
_MASK = _BLOCK - 1
_BLOCKS = 1024  # cached blocks of the paper grid (32 MB)


class Predictor:
    """P_U of poses in one scene; see the module docstring."""

    def __init__(
        self,
        footprint: Footprint,
        tunnel: TunnelMap,
        obstacles: tuple[Obstacle, ...],
        field: FieldParams,
    ) -> None:
        self.footprint = footprint
        self.tunnel = tunnel
        self.obstacles = obstacles
        self.field = field
        self._tiles: dict[tuple[int, int], tuple[shapely.Geometry, float]] = {}
        self._block_values = np.empty((0, _BLOCK, _BLOCK))
        self._tile = max(footprint.W_b, 1e-3)
        self._reach_walls = footprint.reach + tunnel.max_width / 2 + self._tile

    # ----- shared pieces -------------------------------------------------------------
    @cached_property
    def _obstacle_tree(self) -> shapely.STRtree | None:
        if not self.obstacles:
            return None
        return shapely.STRtree([o.geometry for o in self.obstacles])

    @cached_property
    def _circles(self) -> tuple[np.ndarray, np.ndarray]:
        """Per obstacle: is it a circle, and its (x, y, r) (zeros for the others)."""
        is_circle = np.array([isinstance(o, Circle) for o in self.obstacles], dtype=bool)
        xyr = np.array(
            [(o.x, o.y, o.r) if isinstance(o, Circle) else (0.0, 0.0, 0.0) for o in self.obstacles]
        ).reshape(-1, 3)
        return is_circle, xyr

    @cached_property
    def _boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """Per obstacle: is it a box, and its frame (x, y, sin, cos, half length, half width)."""
        is_box = np.array([isinstance(o, Box) for o in self.obstacles], dtype=bool)
        frame = np.array(
            [
                (o.x, o.y, np.sin(o.angle), np.cos(o.angle), o.length / 2, o.width / 2)
                if isinstance(o, Box)
                else (0.0,) * 6
                for o in self.obstacles
            ]
        ).reshape(-1, 6)
        return is_box, frame

    @cached_property
    def _shapes(self) -> np.ndarray:
        return np.array([o.geometry for o in self.obstacles], dtype=object)

    @cached_property
    def _samples(self) -> np.ndarray:
        return self.footprint.sample_outline(self.field.paper_spacing)

    @property
    def _corridor(self) -> bool:
        return self.tunnel.kind == "corridor"

    def _local_walls(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The walls near each point (its tile's MultiLineString) and the local width."""
        keys = np.floor(xy / self._tile).astype(np.int64)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        geoms = np.empty(len(uniq), dtype=object)
        widths = np.empty(len(uniq))
        for u, (i, j) in enumerate(uniq.tolist()):
            geoms[u], widths[u] = self._tile_walls(i, j)
        inverse = inverse.reshape(-1)
        return geoms[inverse], widths[inverse]

    def _tile_walls(self, i: int, j: int) -> tuple[shapely.Geometry, float]:
        key = (i, j)
        hit = self._tiles.get(key)
        if hit is None:
            if len(self._tiles) >= _TILES:
                self._tiles.clear()
            t, r = self._tile, self._reach_walls
            x0, y0 = i * t, j * t
            idx = self.tunnel.walls_in((x0 - r, y0 - r, x0 + t + r, y0 + t + r))
            segs = self.tunnel.walls[idx].reshape(-1, 2, 2)
            geom = shapely.multilinestrings(segs) if len(segs) else shapely.MultiLineString()
            _, width, _ = self.tunnel.axis_at(np.array([[x0 + t / 2, y0 + t / 2]]))
            hit = (geom, float(width[0]))
            self._tiles[key] = hit
        return hit

    # ----- the predictor ----------------------------------------------------------------
    def risk(self, poses: np.ndarray, mode: str) -> np.ndarray:
        """P_U of each pose (N,) as a fraction; 1.0 means U_complex = U_f somewhere."""
        if mode not in ("exact", "paper"):
            raise ValueError(f"unknown predictor mode {mode!r}")
        out = np.empty(len(poses))
        for start in range(0, len(poses), _CHUNK):
            block = poses[start : start + _CHUNK]
            if mode == "exact":
                u = np.maximum(self._walls_exact(block), self._obstacles_exact(block))
            else:
                u = self._paper(block)
            out[start : start + len(block)] = u
        return out / self.field.U_f

    # ----- the tunnel field, exact -------------------------------------------------------
    def _walls_exact(self, poses: np.ndarray) -> np.ndarray:
        if self._corridor:
            return self._corridor_exact(poses)
        rings = shapely.linearrings(self.footprint.outline(poses))
        walls, width = self._local_walls(poses[:, :2])
        gap = shapely.distance(rings, walls)
        gap = np.where(np.isnan(gap), np.inf, gap)
        inside = self.tunnel.contains(poses[:, :2])
        deep = ~inside | (gap <= 0)
        if deep.any():
            gap[deep] = -self._penetration(poses[deep], walls[deep])
        return wall_field(gap, width, self.field, far="centre")

    def _penetration(self, poses: np.ndarray, walls: np.ndarray) -> np.ndarray:
        """The deepest outline vertex's distance past the walls (0 if none is past)."""
        verts = self.footprint.outline(poses)  # (N, 9, 2)
        flat = verts.reshape(-1, 2)
        outside = ~self.tunnel.contains(flat)
        depth = np.zeros(len(flat))
        if outside.any():
            owner = np.repeat(walls, verts.shape[1])[outside]
            depth[outside] = shapely.distance(shapely.points(flat[outside]), owner)
        return depth.reshape(verts.shape[:2]).max(axis=1)

    def _corridor_exact(self, poses: np.ndarray) -> np.ndarray:
        """Eq. 3 of the lateral position: the maximum over the outline in closed form."""
        fp = self.footprint
        width = self.tunnel.width
        half = width / 2
        vx = body_to_world(poses, fp.key_points)[..., 0]  # (N, 9) lateral positions
        peaks = tunnel_field_peaks(width, self.field)
        if not peaks:
            # The field only grows towards a wall: the vertex nearest a wall decides.
            gap = np.minimum(vx.min(axis=1) + half, half - vx.max(axis=1))
            return wall_field(gap, width, self.field)
        # Monotone along an edge between peaks: vertices and peak crossings.
        u = tunnel_field(vx, width, self.field).max(axis=1)
        nx = np.roll(vx, -1, axis=1)
        for xp in peaks:
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (xp - vx) / (nx - vx)
            crossing = ((s > 0) & (s < 1)).any(axis=1)
            peak = float(tunnel_field(np.array(xp), width, self.field))
            u = np.where(crossing, np.maximum(u, peak), u)
        return u

    # ----- the tunnel field, Algorithm 1 --------------------------------------------------
    def _paper(self, poses: np.ndarray) -> np.ndarray:
        """Algorithm 1: the composite field at the snapped outline samples, maximised."""
        if self._corridor and not tunnel_field_peaks(self.tunnel.width, self.field):
            # The samples include the key points and snapping is monotone in x,
            # so the sample nearest to a wall is a snapped key point.
            half = self.tunnel.width / 2
            vx = body_to_world(poses, self.footprint.key_points)[..., 0]
            lo = self._snap(vx.min(axis=1), 0)
            hi = self._snap(vx.max(axis=1), 0)
            u = wall_field(np.minimum(lo + half, half - hi), self.tunnel.width, self.field)
            pts = None
        else:
            pts = self._snapped_samples(poses)
            if self._corridor:
                u = tunnel_field(pts[..., 0], self.tunnel.width, self.field).max(axis=1)
            elif self.field.paper_grid > 0:
                u = self._grid_lookup(pts).max(axis=1)
            else:
                u = self._wall_field_at(pts.reshape(-1, 2)).reshape(pts.shape[:2]).max(axis=1)
        return np.maximum(u, self._obstacles_paper(poses, pts))

    def _snapped_samples(self, poses: np.ndarray) -> np.ndarray:
        pts = body_to_world(poses, self._samples)  # (N, M, 2)
        if self.field.paper_grid <= 0:
            return pts
        return np.stack([self._snap(pts[..., 0], 0), self._snap(pts[..., 1], 1)], axis=-1)

    def _snap(self, v: np.ndarray, axis: int) -> np.ndarray:
        """Coordinates v (along x or y) moved to the nearest node of the paper's grid."""
        g = self.field.paper_grid
        v0 = self.tunnel.bounds[axis]
        return v0 + np.floor((v - v0) / g + 0.5) * g if g > 0 else v

    def _wall_field_at(self, xy: np.ndarray) -> np.ndarray:
        """The tunnel field at world points (K, 2), from the closed form."""
        if self._corridor:
            return tunnel_field(xy[:, 0], self.tunnel.width, self.field)
        walls, width = self._local_walls(xy)
        pts = shapely.points(xy)
        d = shapely.distance(pts, walls)
        d = np.where(np.isnan(d), np.inf, d)
        d = np.where(self.tunnel.contains(xy), d, -d)
        return wall_field(d, width, self.field, far="centre")

    def _grid_lookup(self, pts: np.ndarray) -> np.ndarray:
        """The tunnel field at the grid node nearest to each point (..., 2).

        Nodes come in blocks of _BLOCK x _BLOCK, each computed from the closed
        form when a point first falls in it; a dense index over the tunnel's
        bounding box (grown by the footprint's reach) finds a point's block
        without sorting.
        """
        g = self.field.paper_grid
        x0, y0 = self.tunnel.bounds[:2]
        node = np.floor((pts.reshape(-1, 2) - (x0, y0)) / g + 0.5).astype(np.int64)
        node += self._node_pad
        index = self._block_index
        ni, nj = index.shape
        bi, bj = node[:, 0] >> _SHIFT, node[:, 1] >> _SHIFT
        inside = (bi >= 0) & (bi < ni) & (bj >= 0) & (bj < nj)
        if not inside.all():  # far off the tunnel (a bad pose): the closed form at the node
            out = np.empty(len(node))
            off = ~inside
            out[off] = self._wall_field_at((node[off] - self._node_pad) * g + (x0, y0))
            out[inside] = self._lookup(node[inside], bi[inside], bj[inside])
            return out.reshape(pts.shape[:-1])
        return self._lookup(node, bi, bj).reshape(pts.shape[:-1])

    def _lookup(self, node: np.ndarray, bi: np.ndarray, bj: np.ndarray) -> np.ndarray:
        index = self._block_index
        slot = index[bi, bj]
        missing = slot < 0
        if missing.any():
            nj = index.shape[1]
            for k in np.unique(bi[missing] * nj + bj[missing]).tolist():
                self._add_block(*divmod(k, nj))
            slot = index[bi, bj]
        flat = (slot.astype(np.int64) << (2 * _SHIFT)) | ((node[:, 0] & _MASK) << _SHIFT)
        flat |= node[:, 1] & _MASK
        return self._block_values.reshape(-1)[flat]

    @cached_property
    def _node_pad(self) -> int:
        """Nodes added below the tunnel's box so that footprints near it index from 0."""
        return _BLOCK * (int(self.footprint.reach / (_BLOCK * self.field.paper_grid)) + 1)

    @cached_property
    def _block_index(self) -> np.ndarray:
        """Slot of each grid block in _block_values (-1: not computed yet)."""
        x0, y0, x1, y1 = self.tunnel.bounds
        span = _BLOCK * self.field.paper_grid
        pad = 2 * self._node_pad // _BLOCK
        ni = int(np.ceil((x1 - x0) / span)) + pad + 1
        nj = int(np.ceil((y1 - y0) / span)) + pad + 1
        self._block_values = np.empty((0, _BLOCK, _BLOCK))
        return np.full((ni, nj), -1, dtype=np.int32)

    def _add_block(self, bi: int, bj: int) -> None:
        index = self._block_index
        if len(self._block_values) >= _BLOCKS:  # bound the memory: start again
            index[:] = -1
            self._block_values = np.empty((0, _BLOCK, _BLOCK))
        g = self.field.paper_grid
        x0, y0 = self.tunnel.bounds[:2]
        i = np.arange(_BLOCK) + bi * _BLOCK - self._node_pad
        j = np.arange(_BLOCK) + bj * _BLOCK - self._node_pad
        gx, gy = np.meshgrid(x0 + i * g, y0 + j * g, indexing="ij")
        values = self._wall_field_at(np.column_stack([gx.ravel(), gy.ravel()]))
        index[bi, bj] = len(self._block_values)
        self._block_values = np.concatenate([self._block_values, values.reshape(1, _BLOCK, _BLOCK)])

    # ----- the obstacle field ----------------------------------------------------------------
    def _candidates(self, poses: np.ndarray, snap: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(pose, obstacle) pairs whose field can reach the footprint (its samples
        moved up to `snap` by the paper's grid)."""
        if self._obstacle_tree is None:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        verts = self.footprint.outline(poses)
        lo, hi = verts.min(axis=1), verts.max(axis=1)
        m = self.field.R_de + snap
        boxes = shapely.box(lo[:, 0] - m, lo[:, 1] - m, hi[:, 0] + m, hi[:, 1] + m)
        pose, ob = self._obstacle_tree.query(boxes)
        return pose, ob

    def _gap(self, geoms: np.ndarray, ob: np.ndarray) -> np.ndarray:
        """Distance from geometries to obstacles' rims (<= 0 inside), pairwise."""
        out = np.empty(len(ob))
        is_circle, xyr = self._circles
        circle = is_circle[ob]
        if circle.any():
            c = xyr[ob[circle]]
            out[circle] = shapely.distance(geoms[circle], shapely.points(c[:, :2])) - c[:, 2]
        if (~circle).any():
            out[~circle] = shapely.distance(geoms[~circle], self._shapes[ob[~circle]])
        return out

    def _obstacles_exact(self, poses: np.ndarray) -> np.ndarray:
        u = np.zeros(len(poses))
        pose, ob = self._candidates(poses)
        if len(pose):
            rings = shapely.linearrings(self.footprint.outline(poses[pose]))
            val = obstacle_gap_field(self._gap(rings, ob), self.field)
            np.maximum.at(u, pose, val)
        return u

    def _obstacles_paper(self, poses: np.ndarray, pts: np.ndarray | None) -> np.ndarray:
        u = np.zeros(len(poses))
        g = self.field.paper_grid
        pose, ob = self._candidates(poses, snap=g * 0.71)
        if not len(pose):
            return u
        pts = self._snapped_samples(poses[pose]) if pts is None else pts[pose]  # (P, M, 2)
        m = pts.shape[1]
        flat = pts.reshape(-1, 2)
        owner = np.repeat(ob, m)
        gap = self._signed_point_gap(flat, owner).reshape(-1, m).min(axis=1)
        np.maximum.at(u, pose, obstacle_gap_field(gap, self.field))
        return u

    def _signed_point_gap(self, xy: np.ndarray, ob: np.ndarray) -> np.ndarray:
        """Distance of points to obstacles' rims, negative inside, pairwise."""
        out = np.empty(len(xy))
        is_circle, xyr = self._circles
        circle = is_circle[ob]
        if circle.any():
            c = xyr[ob[circle]]
            out[circle] = np.hypot(xy[circle, 0] - c[:, 0], xy[circle, 1] - c[:, 1]) - c[:, 2]
        box = self._boxes[0][ob]
        if box.any():
            frame = self._boxes[1][ob[box]]  # x, y, sin, cos, half length, half width
            dx, dy = xy[box, 0] - frame[:, 0], xy[box, 1] - frame[:, 1]
            along = np.abs(-dx * frame[:, 2] + dy * frame[:, 3]) - frame[:, 4]
            across = np.abs(-dx * frame[:, 3] - dy * frame[:, 2]) - frame[:, 5]
            outside = np.hypot(np.maximum(along, 0.0), np.maximum(across, 0.0))
            out[box] = np.where((along <= 0) & (across <= 0), np.maximum(along, across), outside)
        other = ~circle & ~box
        if other.any():
            shapes = self._shapes[ob[other]]
            pts = shapely.points(xy[other])
            d = shapely.distance(pts, shapes)
            out[other] = np.where(shapely.contains(shapes, pts), -d, d)
        return out

    # ----- the field itself ----------------------------------------------------------------------
    def potential(self, points: np.ndarray) -> np.ndarray:
        """U_complex (Eq. 7) at world points (..., 2)."""
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, 2)
        u = self._wall_field_at(flat)
        if self.obstacles:
            n = len(self.obstacles)
            for k in range(n):
                gap = self._signed_point_gap(flat, np.full(len(flat), k))
                u = np.maximum(u, obstacle_gap_field(gap, self.field))
        return u.reshape(points.shape[:-1])
