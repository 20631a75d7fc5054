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
  (0 reads the closed form at the sample itself). As in the paper, the grid
  holds the composite field (walls and obstacles) at its nodes; it is built
  block by block (64 x 64 nodes) where footprints first reach, from the
  closed form, with a bound at each node (the largest value within 8 nodes),
  so that a run of samples that cannot raise a pose's maximum is skipped
  unread.

The distances come from compiled loops (geometry/kernels.py) over the walls
and obstacles of each pose's tile (an STRtree query per tile, built once and
found through a hash table), so the cost per pose depends on what lies near
it, not on the size of the mine. A tile's walls come in chunks of consecutive
segments with bounding boxes, and its cells (a quarter of its side, out to the
footprint's reach) know whether they lie wholly free or in the rock, so that
the cost does not grow with the number of vertices an outline is drawn with:
what lies far from the outline is skipped by its box, and a point in a known
cell needs no search. Poses are visited in order of place (by tile or grid
block), so that the tiles and blocks of a chunk of poses stay in the cache.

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

import itertools
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely

from tunnelbench.geometry import kernels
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
_TILES = 32768  # tiles kept (LRU-free: bounded by clearing; some 2 kB each)
_CHUNK_WALLS = 8  # consecutive wall segments per chunk (one bounding box) of a tile
_CELLS = 4  # cells per side of a tile; each known to lie wholly free or in the rock, or not
_SHIFT = 6
_BLOCK = 1 << _SHIFT  # grid nodes per side of one cached block of the paper grid
_RADIUS = 8  # nodes: each node's bound is the largest value within this many along both axes
_BLOCKS = 2730  # cached blocks of the paper grid (128 MB with their bounds: ~13 km of drifts)


class _Buffer:
    """A numpy array that grows by appending rows (capacity doubles); .view is
    the filled part, valid until the next append."""

    def __init__(self, dtype: type, width: int | None = None, first: list | None = None) -> None:
        self._data = np.empty((64,) if width is None else (64, width), dtype=dtype)
        self.size = 0
        if first is not None:
            self.append(np.asarray(first, dtype=dtype))

    def append(self, rows: np.ndarray) -> None:
        n = len(rows)
        if self.size + n > len(self._data):
            grown = np.empty((max(2 * len(self._data), self.size + n), *self._data.shape[1:]),
                             dtype=self._data.dtype)  # fmt: skip
            grown[: self.size] = self._data[: self.size]
            self._data = grown
        self._data[self.size : self.size + n] = rows
        self.size += n

    @property
    def view(self) -> np.ndarray:
        return self._data[: self.size]


def wall_chunks(walls: np.ndarray, idx: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Split sorted wall indices into chunks of at most size consecutive,
    connected segments: the chunks' start offsets into idx (C + 1,) and their
    bounding boxes (C, 4) as (x0, y0, x1, y1)."""
    n = len(idx)
    if n == 0:
        return np.zeros(1, dtype=np.int64), np.zeros((0, 4))
    seg = walls[idx]
    joined = (np.diff(idx) == 1) & np.all(seg[:-1, 2:] == seg[1:, :2], axis=1)
    runs = np.concatenate([[0], np.flatnonzero(~joined) + 1, [n]])
    starts = np.concatenate(
        [np.arange(lo, hi, size) for lo, hi in itertools.pairwise(runs.tolist())] + [[n]]
    ).astype(np.int64)
    lo = np.minimum(seg[:, :2], seg[:, 2:])
    hi = np.maximum(seg[:, :2], seg[:, 2:])
    box = np.column_stack(
        [np.minimum.reduceat(lo, starts[:-1]), np.maximum.reduceat(hi, starts[:-1])]
    )
    return starts, box


class _Tiles:
    """The walls and obstacles near each square tile of the plane, its local
    width, and its cells, built when a point first lands in it (by
    `build(i, j)`), held in flat arrays for the kernels (their layout is in
    geometry/kernels.py) and found through a hash table, so that the lookup
    costs the same however many tiles a mine has."""

    def __init__(
        self, size: float, reach: float, walls: np.ndarray, corners: np.ndarray, build
    ) -> None:
        self.size = size
        self.cell = size / _CELLS
        self.rim = math.ceil(reach / self.cell)  # cells round the tile, out to the reach
        self.side = _CELLS + 2 * self.rim
        self._walls = walls
        self._corners = corners
        self._build = build
        self.clear()

    def clear(self) -> None:
        self.bits = 10
        self.keys = np.full(1 << self.bits, kernels.EMPTY_KEY, dtype=np.int64)
        self.ids = np.full(1 << self.bits, -1, dtype=np.int64)
        self._added = _Buffer(np.int64)
        self.half_width = _Buffer(float)
        self.width = _Buffer(float)
        self.chunks = _Buffer(np.int64, first=[0])  # per tile: its chunks
        self.cseg = _Buffer(np.int64, first=[0])  # per chunk: its segments in seg
        self.cbox = _Buffer(float, 4)
        self.seg = _Buffer(np.int64)
        self.ob_off = _Buffer(np.int64, first=[0])
        self.ob = _Buffer(np.int64)
        self.cell_xy = _Buffer(float, 2)  # per tile: its cells' lower corner
        self.cell_flag = _Buffer(np.int8)  # per cell: +1 wholly free, -1 wholly rock, 0 neither
        self.cell_near = _Buffer(np.int64)  # per cell of the tile itself: a wall near it

    @property
    def count(self) -> int:
        return self.width.size

    def of(self, xy: np.ndarray) -> np.ndarray:
        """The tile id of each point (K, 2), building the tiles not seen yet."""
        key = np.empty(len(xy), dtype=np.int64)
        tid = np.empty(len(xy), dtype=np.int64)
        kernels.tile_ids(xy, self.size, self.keys, self.ids, self.bits, key, tid)
        missing = tid < 0
        if missing.any():
            new = np.unique(key[missing])
            if self.count and self.count + len(new) > _TILES:  # bound the memory: start again
                self.clear()
                return self.of(xy)
            first = self.count
            for k in new.tolist():
                self._add(k)
            self._index(new, first + np.arange(len(new)))
            tid[missing] = first + np.searchsorted(new, key[missing])
        return tid

    def _index(self, keys: np.ndarray, ids: np.ndarray) -> None:
        self._added.append(keys)
        if 2 * self._added.size > len(self.keys):  # keep the table at most half full
            while 2 * self._added.size > (1 << self.bits):
                self.bits += 1
            self.keys = np.full(1 << self.bits, kernels.EMPTY_KEY, dtype=np.int64)
            self.ids = np.full(1 << self.bits, -1, dtype=np.int64)
            keys, ids = self._added.view, np.arange(self._added.size, dtype=np.int64)
        kernels.tile_insert(self.keys, self.ids, self.bits, keys, ids)

    def _add(self, key: int) -> None:
        i = (key + (1 << 31)) >> 32  # key = (i << 32) + j, |j| < 2**31
        j = key - (i << 32)
        walls, width, obs = self._build(i, j)
        starts, box = wall_chunks(self._walls, walls, _CHUNK_WALLS)
        self.cseg.append(self.seg.size + starts[1:])
        self.cbox.append(box)
        self.seg.append(walls)
        self.chunks.append([self.cbox.size])
        self.width.append([width])
        self.half_width.append([width / 2])
        self.ob.append(obs)
        self.ob_off.append([self.ob.size])
        self._add_cells(self.count - 1, i * self.size, j * self.size)

    def _add_cells(self, tile: int, x0: float, y0: float) -> None:
        """The cells round a tile, out to the footprint's reach from it: a cell
        whose centre lies farther from every wall than its half diagonal holds
        no wall (the distance is 1-Lipschitz), so it lies wholly on its
        centre's side. And for the tile's own cells, the wall nearest each
        centre. (With no wall near, the side reads free, as a search's would.)"""
        h, rim = self.cell, self.rim
        k = (np.arange(self.side) - rim + 0.5) * h
        centres = np.stack(np.meshgrid(x0 + k, y0 + k, indexing="ij"), -1).reshape(-1, 2)
        nearest = np.empty(len(centres), dtype=np.int64)
        d = kernels.signed_wall_distance(
            np.ascontiguousarray(centres),
            np.full(len(centres), tile, dtype=np.int64),
            self._walls,
            self._corners,
            self.chunks.view,
            self.cseg.view,
            self.cbox.view,
            self.seg.view,
            nearest,
        )
        flag = np.where(np.abs(d) > h * math.sqrt(0.5) * (1 + 1e-9), np.sign(d), 0)
        self.cell_xy.append([(x0 - rim * h, y0 - rim * h)])
        self.cell_flag.append(flag.astype(np.int8))
        inner = nearest.reshape(self.side, self.side)[rim : rim + _CELLS, rim : rim + _CELLS]
        self.cell_near.append(inner.ravel())


def _place_key(xy: np.ndarray, size: float) -> np.ndarray:
    """A key per point (K, 2) that sorts points square by square (of side size)."""
    ij = np.floor(xy / size)
    ij = np.clip(ij, -(2.0**30), 2.0**30).astype(np.int64)  # any pose, however far
    return (ij[:, 0] << 32) + ij[:, 1]


@dataclass(frozen=True)
class _Groups:
    """Points' tiles, group (N,), with every tile's width, walls in chunks,
    obstacles in CSR form and cells (the kernels' layout)."""

    group: np.ndarray
    width: np.ndarray
    half_width: np.ndarray
    chunks: np.ndarray
    cseg: np.ndarray
    cbox: np.ndarray
    seg: np.ndarray
    ob_off: np.ndarray
    ob_idx: np.ndarray
    cell_xy: np.ndarray
    cell_flag: np.ndarray
    cell_near: np.ndarray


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
        self._tile = max(footprint.W_b, 1e-3)
        self._tiles = _Tiles(
            self._tile, footprint.reach, tunnel.walls, tunnel.wall_corners, self._build_tile
        )
        self._reach_walls = footprint.reach + tunnel.max_width / 2 + self._tile
        # Obstacles whose field can reach a footprint, its samples snapped by the grid.
        self._reach_obstacles = footprint.reach + field.R_de + field.paper_grid + self._tile

    # ----- shared pieces -------------------------------------------------------------
    @cached_property
    def _obstacle_tree(self) -> shapely.STRtree | None:
        if not self.obstacles:
            return None
        return shapely.STRtree([o.geometry for o in self.obstacles])

    @cached_property
    def _samples(self) -> np.ndarray:
        return self.footprint.sample_outline(self.field.paper_spacing)

    @property
    def _corridor(self) -> bool:
        return self.tunnel.kind == "corridor"

    @cached_property
    def _obstacle_boxes(self) -> np.ndarray:
        """Each obstacle's bounding box (O, 4) as (x0, y0, x1, y1)."""
        kind, circle, _, ring_xy, off = self._obstacle_arrays
        box = np.zeros((len(kind), 4))
        for o in range(len(kind)):
            if kind[o] == kernels.CIRCLE:
                x, y, r = circle[o]
                box[o] = (x - r, y - r, x + r, y + r)
            else:
                ring = ring_xy[off[o] : off[o + 1]]
                box[o] = (*ring.min(axis=0), *ring.max(axis=0))
        return box

    @cached_property
    def _obstacle_arrays(self) -> tuple[np.ndarray, ...]:
        """The obstacles for the kernels: kind, circles, box frames, closed rings, offsets."""
        n = len(self.obstacles)
        kind = np.full(n, kernels.POLYGON, dtype=np.int8)
        circle, frame = np.zeros((n, 3)), np.zeros((n, 6))
        rings, off = [], [0]
        for k, o in enumerate(self.obstacles):
            ring = np.zeros((0, 2))
            if isinstance(o, Circle):
                kind[k], circle[k] = kernels.CIRCLE, (o.x, o.y, o.r)
            else:
                ring = np.asarray(o.geometry.exterior.coords, dtype=float)
            if isinstance(o, Box):
                kind[k] = kernels.BOX
                frame[k] = (o.x, o.y, np.sin(o.angle), np.cos(o.angle), o.length / 2, o.width / 2)
            rings.append(ring)
            off.append(off[-1] + len(ring))
        ring_xy = np.ascontiguousarray(np.concatenate(rings)) if rings else np.zeros((0, 2))
        return kind, circle, frame, ring_xy, np.array(off, dtype=np.int64)

    def _groups(self, xy: np.ndarray) -> _Groups:
        """The tile of each point, with its tile's walls, width and obstacles."""
        group = self._tiles.of(np.ascontiguousarray(xy, dtype=float))
        t = self._tiles
        return _Groups(
            group=group,
            width=t.width.view,
            half_width=t.half_width.view,
            chunks=t.chunks.view,
            cseg=t.cseg.view,
            cbox=t.cbox.view,
            seg=t.seg.view,
            ob_off=t.ob_off.view,
            ob_idx=t.ob.view,
            cell_xy=t.cell_xy.view,
            cell_flag=t.cell_flag.view,
            cell_near=t.cell_near.view,
        )

    def _build_tile(self, i: int, j: int) -> tuple[np.ndarray, float, np.ndarray]:
        """The wall segments (sorted) and obstacles near tile (i, j), and its local width."""
        t = self._tile
        x0, y0 = i * t, j * t
        walls = np.zeros(0, dtype=np.int64)
        width = self.tunnel.max_width
        if not self._corridor:
            r = self._reach_walls
            walls = np.sort(self.tunnel.walls_in((x0 - r, y0 - r, x0 + t + r, y0 + t + r)))
            width = float(self.tunnel.axis_at(np.array([[x0 + t / 2, y0 + t / 2]]))[1][0])
        obs = np.zeros(0, dtype=np.int64)
        if self._obstacle_tree is not None:
            r = self._reach_obstacles
            box = shapely.box(x0 - r, y0 - r, x0 + t + r, y0 + t + r)
            obs = np.sort(self._obstacle_tree.query(box))
        return walls.astype(np.int64), width, obs.astype(np.int64)

    # ----- the predictor ----------------------------------------------------------------
    def risk(self, poses: np.ndarray, mode: str) -> np.ndarray:
        """P_U of each pose (N,) as a fraction; 1.0 means U_complex = U_f somewhere.

        The compiled loops visit the poses in order of place (tile by tile, or
        grid block by grid block), so that the tiles and blocks that poses
        close together share stay in the cache, however the poses come."""
        if mode not in ("exact", "paper"):
            raise ValueError(f"unknown predictor mode {mode!r}")
        poses = np.ascontiguousarray(poses, dtype=float)
        u = self._exact(poses) if mode == "exact" else self._paper(poses)
        return u / self.field.U_f

    @staticmethod
    def _order(xy: np.ndarray, size: float) -> np.ndarray:
        """Indices of points (K, 2) square by square (of side size)."""
        return np.argsort(_place_key(xy, size)).astype(np.int64)

    @staticmethod
    def _chunked(fn, poses: np.ndarray) -> np.ndarray:
        """fn over the poses in chunks: bounds the memory of numpy's (N, M) arrays."""
        out = np.empty(len(poses))
        for start in range(0, len(poses), _CHUNK):
            out[start : start + _CHUNK] = fn(poses[start : start + _CHUNK])
        return out

    # ----- the tunnel field, exact -------------------------------------------------------
    def _exact(self, poses: np.ndarray) -> np.ndarray:
        if self._corridor and not self.obstacles:
            return self._chunked(self._corridor_exact, poses)
        groups = self._groups(poses[:, :2])
        order = self._order(poses[:, :2], self._tile)
        if self._corridor:
            walls = self._chunked(self._corridor_exact, poses)
        else:
            walls = self._walls_exact(poses, order, groups)
        return np.maximum(walls, self._obstacles_exact(poses, order, groups))

    def _walls_exact(self, poses: np.ndarray, order: np.ndarray, groups: _Groups) -> np.ndarray:
        gap = kernels.outline_wall_gap(
            poses,
            order,
            self._body,
            groups.group,
            self.tunnel.walls,
            self.tunnel.wall_corners,
            groups.chunks,
            groups.cseg,
            groups.cbox,
            groups.seg,
            groups.half_width,
            groups.cell_xy,
            self._tiles.cell,
            self._tiles.side,
            groups.cell_flag,
            _CELLS,
            groups.cell_near,
        )
        return wall_field(gap, groups.width[groups.group], self.field, far="centre")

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
        """Algorithm 1: the composite field at the snapped outline samples, maximised.

        The field is read from a grid of U_complex at the nodes (walls and
        obstacles, as the paper's precomputed map), except in a corridor
        without obstacles, where it has a closed form in x.
        """
        if self.field.paper_grid <= 0:  # the closed form at the samples themselves
            return self._chunked(
                lambda p: self.potential(body_to_world(p, self._samples)).max(axis=1), poses
            )
        if self._corridor and not self.obstacles:
            return self._chunked(self._corridor_paper, poses)
        return self._grid_max(poses)

    def _corridor_paper(self, poses: np.ndarray) -> np.ndarray:
        """Algorithm 1 in a corridor without obstacles: the closed form in x."""
        if not tunnel_field_peaks(self.tunnel.width, self.field):
            # The samples include the key points and snapping is monotone in
            # x, so the sample nearest to a wall is a snapped key point.
            half = self.tunnel.width / 2
            vx = body_to_world(poses, self.footprint.key_points)[..., 0]
            lo = self._snap(vx.min(axis=1), 0)
            hi = self._snap(vx.max(axis=1), 0)
            return wall_field(np.minimum(lo + half, half - hi), self.tunnel.width, self.field)
        pts = self._snapped_samples(poses)
        return tunnel_field(pts[..., 0], self.tunnel.width, self.field).max(axis=1)

    def _grid_max(self, poses: np.ndarray) -> np.ndarray:
        """The grid's largest value at each pose's snapped samples. A block is
        computed when a pose first needs it; a pose far off the tunnel (beyond
        the grid's index) reads the closed form at its snapped samples."""
        index = self._block_index
        edges, counts = self._edges
        g = self.field.paper_grid
        x0, y0 = self.tunnel.bounds[:2]

        def lookup(p: np.ndarray) -> np.ndarray:
            return kernels.grid_max(
                p, self._order(p[:, :2], g * _BLOCK), edges, counts, g, x0, y0, self._node_pad,
                _SHIFT, index, self._blocks.view, _RADIUS, self._bounds.view,
            )  # fmt: skip

        u = lookup(poses)
        missing = np.isnan(u)
        if missing.any():
            self._ensure_blocks(poses[missing])
            u[missing] = lookup(poses[missing])
            off = np.isnan(u)
            if off.any():
                u[off] = self._chunked(
                    lambda p: self.potential(self._snapped_samples(p)).max(axis=1), poses[off]
                )
        return u

    @cached_property
    def _body(self) -> np.ndarray:
        return np.ascontiguousarray(self.footprint.key_points, dtype=float)

    @cached_property
    def _edges(self) -> tuple[np.ndarray, np.ndarray]:
        """The outline's edges (E, 4) in the body frame and samples per edge,
        as footprint.sample_outline places them."""
        start, end = self.footprint.edges
        counts = self.footprint.sample_counts(self.field.paper_spacing)
        return np.ascontiguousarray(np.column_stack([start, end]), dtype=float), counts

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

    def _wall_field_at(self, xy: np.ndarray, groups: _Groups) -> np.ndarray:
        """The tunnel field at world points (K, 2) grouped by tile, from the closed form."""
        if self._corridor:
            return tunnel_field(xy[:, 0], self.tunnel.width, self.field)
        d = kernels.signed_wall_distance(
            xy,
            groups.group,
            self.tunnel.walls,
            self.tunnel.wall_corners,
            groups.chunks,
            groups.cseg,
            groups.cbox,
            groups.seg,
            np.empty(len(xy), dtype=np.int64),
        )
        far = np.isinf(d)  # no wall within reach: the region decides the side,
        if far.any():  # and the depth saturates at the reach
            d[far] = np.where(self.tunnel.contains(xy[far]), 1.0, -1.0) * self._reach_walls
        return wall_field(d, groups.width[groups.group], self.field, far="centre")

    def _ensure_blocks(self, poses: np.ndarray) -> None:
        """Compute every missing grid block that the poses' outline boxes reach
        (their samples, and so their nodes, lie in those boxes)."""
        g = self.field.paper_grid
        x0, y0 = self.tunnel.bounds[:2]
        index = self._block_index
        verts = self.footprint.outline(poses)
        blo, bhi = (
            (np.floor((f(axis=1) - (x0, y0)) / g + 0.5).astype(np.int64) + self._node_pad) >> _SHIFT
            for f in (verts.min, verts.max)
        )
        ni, nj = index.shape
        blo = np.clip(blo, 0, (ni - 1, nj - 1))
        bhi = np.clip(bhi, 0, (ni - 1, nj - 1))
        span = bhi - blo + 1
        need = []
        for di in range(int(span[:, 0].max(initial=0))):
            for dj in range(int(span[:, 1].max(initial=0))):
                ok = (di < span[:, 0]) & (dj < span[:, 1])
                cell = blo[ok] + (di, dj)
                need.append(cell[:, 0] * nj + cell[:, 1])
        if not need:
            return
        cells = np.unique(np.concatenate(need))
        missing = cells[index.reshape(-1)[cells] < 0]
        if self._blocks.size + len(missing) > _BLOCKS:  # bound the memory: start again
            index[:] = -1
            self._clear_blocks()
            missing = cells
        if len(missing):
            self._add_blocks(np.column_stack(np.divmod(missing, nj)))

    @cached_property
    def _node_pad(self) -> int:
        """Nodes added below the tunnel's box so that footprints near it index from 0."""
        return _BLOCK * (int(self.footprint.reach / (_BLOCK * self.field.paper_grid)) + 1)

    @cached_property
    def _block_index(self) -> np.ndarray:
        """Slot of each grid block in _blocks (-1: not computed yet)."""
        x0, y0, x1, y1 = self.tunnel.bounds
        span = _BLOCK * self.field.paper_grid
        pad = 2 * self._node_pad // _BLOCK
        ni = int(np.ceil((x1 - x0) / span)) + pad + 1
        nj = int(np.ceil((y1 - y0) / span)) + pad + 1
        self._clear_blocks()
        return np.full((ni, nj), -1, dtype=np.int32)

    def _clear_blocks(self) -> None:
        self._blocks = _Buffer(float, _BLOCK * _BLOCK)  # per block: its nodes, row-major
        self._bounds = _Buffer(np.float32, _BLOCK * _BLOCK)  # and their bounds

    def _add_blocks(self, cells: np.ndarray) -> None:
        """Compute the blocks (B, 2) of block indices and give them slots.

        Each block is computed with a rim of _RADIUS nodes of the next blocks,
        for each node's bound: the largest value within _RADIUS nodes of it
        along both axes (a running maximum along each axis in turn), rounded
        up to float32, which grid_max skips runs of samples by."""
        index = self._block_index
        g = self.field.paper_grid
        x0, y0 = self.tunnel.bounds[:2]
        side = _BLOCK + 2 * _RADIUS
        step = np.arange(side) - _RADIUS
        i = cells[:, 0, None] * _BLOCK + step[None, :] - self._node_pad  # (B, side)
        j = cells[:, 1, None] * _BLOCK + step[None, :] - self._node_pad
        gx = np.broadcast_to((x0 + i * g)[:, :, None], (len(cells), side, side))
        gy = np.broadcast_to((y0 + j * g)[:, None, :], (len(cells), side, side))
        values = self.potential(np.column_stack([gx.ravel(), gy.ravel()]))
        values = values.reshape(len(cells), side, side)
        along = values[:, :, :_BLOCK]
        for k in range(1, 2 * _RADIUS + 1):
            along = np.maximum(along, values[:, :, k : k + _BLOCK])
        peak = along[:, :_BLOCK, :]
        for k in range(1, 2 * _RADIUS + 1):
            peak = np.maximum(peak, along[:, k : k + _BLOCK, :])
        bound = peak.astype(np.float32)
        low = bound < peak
        bound[low] = np.nextafter(bound[low], np.float32(np.inf))
        inner = values[:, _RADIUS : _RADIUS + _BLOCK, _RADIUS : _RADIUS + _BLOCK]
        index[cells[:, 0], cells[:, 1]] = self._blocks.size + np.arange(len(cells))
        self._blocks.append(inner.reshape(len(cells), -1))
        self._bounds.append(bound.reshape(len(cells), -1))

    # ----- the obstacle field ----------------------------------------------------------------
    def _obstacles_exact(self, poses: np.ndarray, order: np.ndarray, groups: _Groups) -> np.ndarray:
        if not self.obstacles:
            return np.zeros(len(poses))
        gap = kernels.outline_obstacle_gap(
            poses,
            order,
            self._body,
            groups.group,
            groups.ob_off,
            groups.ob_idx,
            *self._obstacle_arrays,
            self._obstacle_boxes,
            self.field.R_de,
        )
        return obstacle_gap_field(np.minimum(gap, 2 * self.field.R_de), self.field)

    # ----- the field itself ----------------------------------------------------------------------
    def potential(self, points: np.ndarray) -> np.ndarray:
        """U_complex (Eq. 7) at world points (..., 2)."""
        points = np.asarray(points, dtype=float)
        flat = np.ascontiguousarray(points.reshape(-1, 2))
        u = np.empty(len(flat))
        for start in range(0, len(flat), _CHUNK):
            u[start : start + _CHUNK] = self._potential_at(flat[start : start + _CHUNK])
        return u.reshape(points.shape[:-1])

    def _potential_at(self, xy: np.ndarray) -> np.ndarray:
        """U_complex at points (K, 2): the tunnel's and the nearby obstacles' fields."""
        groups = self._groups(xy)
        u = self._wall_field_at(xy, groups)
        if self.obstacles:
            gap = kernels.points_obstacle_gap(
                xy, groups.group, groups.ob_off, groups.ob_idx, *self._obstacle_arrays
            )
            u = np.maximum(u, obstacle_gap_field(np.minimum(gap, 2 * self.field.R_de), self.field))
        return u
