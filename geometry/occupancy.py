"""Grid-occupancy model: the classical collision test of grid planners.

Cells that touch rock (any point of the cell's square outside the tunnel's
free region) or an obstacle are occupied; the footprint, at one fixed
heading, is rasterized into the cells it touches relative to the cell of the
pose. A pose collides when one of its footprint cells is occupied.

The grid is unbounded and lazy: its cells are computed by square tiles of
`tile` x `tile` cells, each the first time a query touches it, so nothing is
sized by the tunnel, the network or the planning range; what a query costs
depends on the tiles near its poses only. Every tile looks the walls and the
obstacles up in spatial indexes (the tunnel's wall STRtree, one over the
obstacles' shapely geometries).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import shapely

from tunnelbench.geometry.footprint import as_poses, body_to_world
from tunnelbench.geometry.shapes import Circle, Obstacle

if TYPE_CHECKING:
    from tunnelbench.geometry.scene import Scene
    from tunnelbench.geometry.tunnel import TunnelMap

# Cells per side of a tile: 64 x 64 cells are 11.2 m at the roadheader's 17.5 cm.
TILE = 64
# A lookup whose cells span at most this many tiles' area reads one block.
_BLOCK_CELLS = 16
# Poses per batch of collides_cells: consecutive poses of a path lie close
# together, and their footprint cells are read from one block.
_CHUNK = 64


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Occupied cells of size resolution; cell (i, j) is centred at origin + (i, j) res,
    origin = origin_cells x res.

    offsets: the footprint's cells (K, 2) relative to the pose's cell, for the
    fixed heading. A pose at a cell centre that the grid calls free is free in
    truth (both shapes would share a touched cell otherwise); between cell
    centres the grid is an approximation, which exact validation catches.
    window: for a version-1 corridor, the (nx, ny) cells from origin that
    cover the planning range plus the footprint's reach (the grid's extent
    before it became lazy, kept for inspection: `shape` and `occupied`).
    """

    resolution: float
    origin_cells: tuple[int, int]
    offsets: np.ndarray
    heading: float
    tunnel: TunnelMap
    obstacles: tuple[Obstacle, ...]
    window: tuple[int, int] | None = None
    tile: int = TILE
    _tiles: dict[tuple[int, int], np.ndarray] = field(default_factory=dict, repr=False)

    @cached_property
    def origin(self) -> np.ndarray:
        """The world centre of cell (0, 0): origin_cells x resolution."""
        return np.array(self.origin_cells, dtype=float) * self.resolution

    @classmethod
    def build(cls, scene: Scene, resolution: float, heading: float = 0.0) -> OccupancyGrid:
        if resolution <= 0:
            raise ValueError("resolution must be > 0")
        fp = scene.footprint
        h = resolution / 2
        polygon = shapely.Polygon(body_to_world(np.array([0.0, 0.0, heading]), fp.key_points)[0])
        k = int(np.ceil(fp.reach / resolution)) + 1
        gi, gj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
        gi, gj = gi.ravel(), gj.ravel()
        cells = shapely.box(
            gi * resolution - h, gj * resolution - h, gi * resolution + h, gj * resolution + h
        )
        touched = shapely.intersects(polygon, cells)
        offsets = np.column_stack([gi[touched], gj[touched]])
        origin, window = (0, 0), None
        if scene.map.kind == "corridor":
            # The cells of the version-1 grid: one cell beyond each wall, and rows
            # over the planning range plus the footprint's reach.
            y0, y1 = scene.tunnel.y_range
            pad = fp.reach + resolution
            nx = int(np.ceil(scene.tunnel.width / 2 / resolution)) + 1
            j0 = int(np.floor((y0 - pad) / resolution))
            j1 = int(np.ceil((y1 + pad) / resolution))
            origin, window = (-nx, j0), (2 * nx + 1, j1 - j0 + 1)
        return cls(resolution, origin, offsets, heading, scene.map, tuple(scene.obstacles), window)

    # ----- the lazy tiles --------------------------------------------------------------
    @property
    def tiles_built(self) -> int:
        """How many tiles have been computed so far."""
        return len(self._tiles)

    @property
    def cells_built(self) -> int:
        return len(self._tiles) * self.tile * self.tile

    @cached_property
    def _obstacle_tree(self) -> shapely.STRtree:
        return shapely.STRtree([o.geometry for o in self.obstacles])

    def _compute_tile(self, ti: int, tj: int) -> np.ndarray:
        """Occupied cells (tile, tile) of tile (ti, tj)."""
        n, res = self.tile, self.resolution
        h = res / 2
        # Centres as (integer cell) x res, the products of the version-1 grid.
        i = self.origin_cells[0] + ti * n + np.arange(n)
        j = self.origin_cells[1] + tj * n + np.arange(n)
        cx, cy = np.meshgrid(i * res, j * res, indexing="ij")
        tile_box = shapely.box(cx[0, 0] - h, cy[0, 0] - h, cx[-1, -1] + h, cy[-1, -1] + h)
        region = self.tunnel.region
        # Rock: a square with a point outside the free region. A square that no
        # wall segment crosses lies wholly on one side, and its centre decides;
        # the squares within h sqrt 2 of a wall segment are tested exactly (a
        # square whose edge lies on a wall is free).
        occupied = ~shapely.contains_xy(region, cx, cy)
        walls = self.tunnel.walls[self.tunnel.wall_tree.query(tile_box)]
        near = _near_segments(cx, cy, walls, h * math.sqrt(2) * (1 + 1e-9))
        if near.any():
            boxes = shapely.box(cx[near] - h, cy[near] - h, cx[near] + h, cy[near] + h)
            occupied[near] = ~shapely.within(boxes, region)
        for k in self._obstacle_tree.query(tile_box) if self.obstacles else ():
            occupied |= _touches(self.obstacles[int(k)], cx, cy, h)
        return occupied

    def _tile_of(self, ti: int, tj: int) -> np.ndarray:
        key = (ti, tj)
        if key not in self._tiles:
            self._tiles[key] = self._compute_tile(ti, tj)
        return self._tiles[key]

    def occupied_block(self, i0: int, j0: int, i1: int, j1: int) -> np.ndarray:
        """Occupied cells (i1 - i0, j1 - j0) of the cells i0 <= i < i1, j0 <= j < j1."""
        n = self.tile
        out = np.empty((i1 - i0, j1 - j0), dtype=bool)
        for ti in range(i0 // n, (i1 - 1) // n + 1):
            a0, a1 = max(i0, ti * n), min(i1, (ti + 1) * n)
            for tj in range(j0 // n, (j1 - 1) // n + 1):
                b0, b1 = max(j0, tj * n), min(j1, (tj + 1) * n)
                t = self._tile_of(ti, tj)
                out[a0 - i0 : a1 - i0, b0 - j0 : b1 - j0] = t[
                    a0 - ti * n : a1 - ti * n, b0 - tj * n : b1 - tj * n
                ]
        return out

    def occupied_cells(self, cells: np.ndarray) -> np.ndarray:
        """Whether each cell (N, 2) is occupied, computing the tiles it needs."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        if not len(cells):
            return np.zeros(0, dtype=bool)
        lo, hi = cells.min(axis=0), cells.max(axis=0) + 1
        if np.prod(hi - lo) <= _BLOCK_CELLS * self.tile**2:
            # Cells close together (a path, a footprint): one block lookup.
            block = self.occupied_block(int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1]))
            return block[cells[:, 0] - lo[0], cells[:, 1] - lo[1]]
        n = self.tile
        tiles = cells // n
        key = (tiles[:, 0] - tiles[:, 0].min()) * (int(np.ptp(tiles[:, 1])) + 1) + (
            tiles[:, 1] - tiles[:, 1].min()
        )
        out = np.empty(len(cells), dtype=bool)
        order = np.argsort(key, kind="stable")
        bounds = np.flatnonzero(np.diff(key[order])) + 1
        for group in np.split(order, bounds):
            ti, tj = (int(v) for v in tiles[group[0]])
            local = cells[group] - np.array([ti * n, tj * n])
            out[group] = self._tile_of(ti, tj)[local[:, 0], local[:, 1]]
        return out

    # ----- the version-1 window ---------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """(nx, ny) of a version-1 corridor's window (the planning range plus reach)."""
        if self.window is None:
            raise ValueError("only a version-1 corridor's grid has a window; the grid is tiled")
        return self.window

    @property
    def occupied(self) -> np.ndarray:
        """Occupied cells of the window (computed on demand; planners use tiles)."""
        nx, ny = self.shape
        return self.occupied_block(0, 0, nx, ny)

    # ----- queries ------------------------------------------------------------------------
    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """Integer cell indices (N, 2) of the nearest cell centres."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.rint((points - self.origin) / self.resolution).astype(np.int64)

    def centre_of(self, cells: np.ndarray) -> np.ndarray:
        return self.origin + np.asarray(cells, dtype=float) * self.resolution

    def collides_cells(self, cells: np.ndarray) -> np.ndarray:
        """Collision of the footprint placed at cells (N, 2)."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        out = np.empty(len(cells), dtype=bool)
        for start in range(0, len(cells), _CHUNK):
            block = cells[start : start + _CHUNK]
            touched = (block[:, None, :] + self.offsets[None, :, :]).reshape(-1, 2)
            hit = self.occupied_cells(touched).reshape(len(block), -1)
            out[start : start + len(block)] = hit.any(axis=1)
        return out

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """Grid collision at each pose's nearest cell; the pose's heading is ignored."""
        poses = as_poses(poses)
        return self.collides_cells(self.cell_of(poses[:, :2]))


def _touches(obstacle: Obstacle, cx: np.ndarray, cy: np.ndarray, h: float) -> np.ndarray:
    """Which cell squares (centres cx, cy, half side h) touch the obstacle (boundary
    contact counts): a circle by the exact distance from its centre to each
    square; a box or polygon by shapely, for the squares in its bounding box."""
    if isinstance(obstacle, Circle):
        dx = np.maximum(np.abs(cx - obstacle.x) - h, 0.0)
        dy = np.maximum(np.abs(cy - obstacle.y) - h, 0.0)
        return np.hypot(dx, dy) <= obstacle.r
    x0, y0, x1, y1 = obstacle.geometry.bounds
    near = (cx + h >= x0) & (cx - h <= x1) & (cy + h >= y0) & (cy - h <= y1)
    out = np.zeros(cx.shape, dtype=bool)
    boxes = shapely.box(cx[near] - h, cy[near] - h, cx[near] + h, cy[near] + h)
    out[near] = shapely.intersects(boxes, obstacle.geometry)
    return out


def _near_segments(cx: np.ndarray, cy: np.ndarray, segs: np.ndarray, d: float) -> np.ndarray:
    """Where points (cx, cy) lie within d of one of the segments (S, 4)."""
    near = np.zeros(cx.shape, dtype=bool)
    for x0, y0, x1, y1 in segs:
        ux, uy = x1 - x0, y1 - y0
        t = np.clip(((cx - x0) * ux + (cy - y0) * uy) / max(ux * ux + uy * uy, 1e-300), 0, 1)
        near |= np.hypot(cx - x0 - t * ux, cy - y0 - t * uy) <= d
    return near
