"""Grid-occupancy model: the classical collision test of grid planners.

Cells that touch a wall or an obstacle are occupied; the footprint, at one
fixed heading, is rasterized into the cells it touches relative to the cell
of the pose. A pose collides when one of its footprint cells is occupied.
The grid covers the planning range only, so its size does not depend on the
tunnel's length.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely

from tunnelbench.geometry.footprint import as_poses, body_to_world

if TYPE_CHECKING:
    from tunnelbench.geometry.scene import Scene


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Occupied cells (nx, ny) of size resolution, cell (0, 0) centred at origin.

    offsets: the footprint's cells (K, 2) relative to the pose's cell, for the
    fixed heading. A pose at a cell centre that the grid calls free is free in
    truth (both shapes would share a touched cell otherwise); between cell
    centres the grid is an approximation, which exact validation catches.
    """

    resolution: float
    origin: np.ndarray
    occupied: np.ndarray
    offsets: np.ndarray
    heading: float

    @classmethod
    def build(cls, scene: Scene, resolution: float, heading: float = 0.0) -> OccupancyGrid:
        if resolution <= 0:
            raise ValueError("resolution must be > 0")
        fp = scene.footprint
        half_w = scene.tunnel.width / 2
        y0, y1 = scene.tunnel.y_range
        pad = fp.reach + resolution
        # Cell centres from one cell beyond each wall; rows cover the range
        # plus the footprint's reach.
        nx = int(np.ceil(half_w / resolution)) + 1
        xs = np.arange(-nx, nx + 1) * resolution
        ys = np.arange(np.floor((y0 - pad) / resolution), np.ceil((y1 + pad) / resolution) + 1)
        ys = ys * resolution
        origin = np.array([xs[0], ys[0]])
        cx, cy = np.meshgrid(xs, ys, indexing="ij")
        h = resolution / 2
        occupied = (cx + h > half_w) | (cx - h < -half_w)
        for c in scene.obstacles:
            # Distance from the circle's centre to each cell's square.
            dx = np.maximum(np.abs(cx - c.x) - h, 0.0)
            dy = np.maximum(np.abs(cy - c.y) - h, 0.0)
            occupied |= np.hypot(dx, dy) <= c.r
        polygon = shapely.Polygon(body_to_world(np.array([0.0, 0.0, heading]), fp.key_points)[0])
        k = int(np.ceil(fp.reach / resolution)) + 1
        gi, gj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
        gi, gj = gi.ravel(), gj.ravel()
        cells = shapely.box(
            gi * resolution - h, gj * resolution - h, gi * resolution + h, gj * resolution + h
        )
        touched = shapely.intersects(polygon, cells)
        offsets = np.column_stack([gi[touched], gj[touched]])
        return cls(resolution, origin, occupied, offsets, heading)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """Integer cell indices (N, 2) of the nearest cell centres."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.rint((points - self.origin) / self.resolution).astype(np.int64)

    def centre_of(self, cells: np.ndarray) -> np.ndarray:
        return self.origin + np.asarray(cells, dtype=float) * self.resolution

    def collides_cells(self, cells: np.ndarray) -> np.ndarray:
        """Collision of the footprint placed at cells (N, 2); off-grid cells collide."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        out = np.empty(len(cells), dtype=bool)
        nx, ny = self.shape
        for start in range(0, len(cells), 1024):
            block = cells[start : start + 1024]
            i = block[:, None, 0] + self.offsets[None, :, 0]
            j = block[:, None, 1] + self.offsets[None, :, 1]
            off = (i < 0) | (i >= nx) | (j < 0) | (j >= ny)
            hit = self.occupied[np.clip(i, 0, nx - 1), np.clip(j, 0, ny - 1)]
            out[start : start + len(block)] = (hit | off).any(axis=1)
        return out

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """Grid collision at each pose's nearest cell; the pose's heading is ignored."""
        poses = as_poses(poses)
        return self.collides_cells(self.cell_of(poses[:, :2]))
