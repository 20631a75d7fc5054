"""The scene: tunnel, footprint, obstacles and field, with batched queries.

Every query takes poses as an (N, 3) array and returns an (N,) array:
risk() is the paper's collision predictor P_U (Eqs. 6-9), collides() and
clearance() are exact (python-fcl), and occupancy() builds the grid model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from tunnelbench.geometry.exact import ExactModel
from tunnelbench.geometry.field import (
    FieldParams,
    obstacle_field,
    tunnel_field,
    tunnel_field_peaks,
    wall_field,
)
from tunnelbench.geometry.footprint import Footprint, as_poses, body_to_world
from tunnelbench.geometry.motion import MotionModel
from tunnelbench.geometry.occupancy import OccupancyGrid

_CHUNK = 8192  # poses per vectorized block; bounds memory for any N


@dataclass(frozen=True)
class Tunnel:
    """Side walls at x = -width/2 and +width/2 from y = 0 to y = length.

    y_range is the stretch where poses may lie (the planning range). The
    tunnel's ends are open.
    """

    width: float
    length: float
    y_range: tuple[float, float]


@dataclass(frozen=True)
class Circle:
    name: str
    x: float
    y: float
    r: float


@dataclass(frozen=True, eq=False)
class Scene:
    tunnel: Tunnel
    footprint: Footprint
    field: FieldParams
    obstacles: tuple[Circle, ...] = field(default_factory=tuple)
    motion: MotionModel = field(default_factory=MotionModel)

    # ----- derived, built once -------------------------------------------------
    @cached_property
    def _circles(self) -> np.ndarray:
        """Obstacles as an (M, 3) array [x, y, r], sorted by y."""
        arr = np.array([(c.x, c.y, c.r) for c in self.obstacles], dtype=float).reshape(-1, 3)
        return arr[np.argsort(arr[:, 1], kind="stable")]

    @cached_property
    def _exact(self) -> ExactModel:
        return ExactModel(self.footprint, self.tunnel.width, self.tunnel.length, self._circles)

    @cached_property
    def _paper_samples(self) -> np.ndarray:
        return self.footprint.sample_outline(self.field.paper_spacing)

    # ----- the composite field ------------------------------------------------
    def potential(self, points: np.ndarray) -> np.ndarray:
        """U_complex (Eq. 7) at world points (..., 2): max of tunnel and obstacles."""
        points = np.asarray(points, dtype=float)
        u = tunnel_field(points[..., 0], self.tunnel.width, self.field)
        c = self._circles
        if len(c):
            r = np.hypot(points[..., None, 0] - c[:, 0], points[..., None, 1] - c[:, 1])
            u = np.maximum(u, obstacle_field(r, c[:, 2], self.field).max(axis=-1))
        return u

    # ----- the predictor ------------------------------------------------------
    def risk(self, poses: np.ndarray, mode: str | None = None) -> np.ndarray:
        """P_U of each pose as a fraction: 1.0 means U_complex = U_f somewhere.

        "exact" takes the true maximum of the composite field over the
        continuous outline; "paper" follows Algorithm 1 (sampled outline, field
        read at the nearest grid node). mode defaults to the scene's field.
        """
        poses = as_poses(poses)
        mode = mode or self.field.predictor
        if mode not in ("exact", "paper"):
            raise ValueError(f"unknown predictor mode {mode!r}")
        kernel = self._risk_exact if mode == "exact" else self._risk_paper
        out = np.empty(len(poses))
        for start in range(0, len(poses), _CHUNK):
            block = poses[start : start + _CHUNK]
            out[start : start + len(block)] = kernel(block)
        return out / self.field.U_f

    def _candidates(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Obstacles whose field can reach a footprint at pose y: (N, K) indices, mask.

        A window in y over the sorted obstacles, padded to the largest count;
        the cost depends on the local density, not on the tunnel's length.
        """
        c = self._circles
        half = self.footprint.reach + self.field.R_de + float(c[:, 2].max())
        lo = np.searchsorted(c[:, 1], y - half, side="left")
        hi = np.searchsorted(c[:, 1], y + half, side="right")
        k = int((hi - lo).max(initial=0))
        idx = lo[:, None] + np.arange(k)[None, :]
        mask = idx < hi[:, None]
        return np.minimum(idx, len(c) - 1), mask

    def _risk_exact(self, poses: np.ndarray) -> np.ndarray:
        fp = self.footprint
        half = self.tunnel.width / 2
        x, y = poses[:, 0, None], poses[:, 1, None]
        sin, cos = np.sin(poses[:, 2, None]), np.cos(poses[:, 2, None])
        ka, kb = fp.key_points[:, 0], fp.key_points[:, 1]
        vx = x - sin * ka - cos * kb  # (N, 9) lateral position of K1..K9
        peaks = tunnel_field_peaks(self.tunnel.width, self.field)
        if not peaks:
            # The field only grows towards a wall, so the vertex nearest to a
            # wall holds the maximum: one evaluation per pose.
            gap = np.minimum(vx.min(axis=1) + half, half - vx.max(axis=1))
            u = wall_field(gap, self.tunnel.width, self.field)
        else:
            # Monotone along an edge between peaks: vertices and peak crossings.
            u = tunnel_field(vx, self.tunnel.width, self.field).max(axis=1)
            nx = np.roll(vx, -1, axis=1)
            for xp in peaks:
                with np.errstate(divide="ignore", invalid="ignore"):
                    s = (xp - vx) / (nx - vx)
                crossing = ((s > 0) & (s < 1)).any(axis=1)
                peak = float(tunnel_field(np.array(xp), self.tunnel.width, self.field))
                u = np.where(crossing, np.maximum(u, peak), u)
        c = self._circles
        if len(c):
            idx, mask = self._candidates(poses[:, 1])
            if idx.shape[1]:
                # Obstacle centres in the body frame; distance to each edge.
                wx, wy = c[idx, 0] - x, c[idx, 1] - y  # (N, K)
                a = (-wx * sin + wy * cos)[..., None]
                b = (-wx * cos - wy * sin)[..., None]
                ea, eb = fp.edges
                da, db = eb[:, 0] - ea[:, 0], eb[:, 1] - ea[:, 1]
                ra, rb = a - ea[:, 0], b - ea[:, 1]  # (N, K, 9)
                s = np.clip((ra * da + rb * db) / (da * da + db * db), 0.0, 1.0)
                ra -= s * da
                rb -= s * db
                r = np.sqrt((ra * ra + rb * rb).min(axis=2))  # (N, K)
                val = obstacle_field(r, c[idx, 2], self.field)
                u = np.maximum(u, np.where(mask, val, 0.0).max(axis=1))
        return u

    def _risk_paper(self, poses: np.ndarray) -> np.ndarray:
        g = self.field.paper_grid
        half = self.tunnel.width / 2
        origin = np.array([-half, 0.0])

        def snap(pts: np.ndarray) -> np.ndarray:
            # Nearest node of a grid anchored at the left wall and y = 0; the
            # node's value is the closed form there, so no grid is stored.
            return origin + np.floor((pts - origin) / g + 0.5) * g if g > 0 else pts

        c = self._circles
        idx, mask = self._candidates(poses[:, 1]) if len(c) else (None, None)
        near = mask.any(axis=1) if mask is not None else np.zeros(len(poses), dtype=bool)
        if tunnel_field_peaks(self.tunnel.width, self.field):
            pts = snap(body_to_world(poses, self._paper_samples))  # (N, M, 2)
            u = tunnel_field(pts[..., 0], self.tunnel.width, self.field).max(axis=1)
        else:
            # The samples include the key points and snapping is monotone in x,
            # so the sample nearest to a wall is a snapped key point.
            vx = body_to_world(poses, self.footprint.key_points)[..., 0]
            lo = snap(np.column_stack([vx.min(axis=1), np.zeros(len(vx))]))[:, 0]
            hi = snap(np.column_stack([vx.max(axis=1), np.zeros(len(vx))]))[:, 0]
            gap = np.minimum(lo + half, half - hi)
            u = wall_field(gap, self.tunnel.width, self.field)
            pts = snap(body_to_world(poses[near], self._paper_samples)) if near.any() else None
        if near.any():
            rows = np.flatnonzero(near)
            if pts.shape[0] != len(rows):
                pts = pts[rows]
            for k in range(idx.shape[1]):  # candidate slots, a handful at most
                ck = c[idx[rows, k]]
                d2 = (pts[..., 0] - ck[:, None, 0]) ** 2 + (pts[..., 1] - ck[:, None, 1]) ** 2
                val = obstacle_field(np.sqrt(d2.min(axis=1)), ck[:, 2], self.field)
                u[rows] = np.maximum(u[rows], np.where(mask[rows, k], val, 0.0))
        return u

    # ----- exact geometry -----------------------------------------------------
    def collides(self, poses: np.ndarray) -> np.ndarray:
        """Exact collision of the footprint with walls and obstacles (python-fcl)."""
        return self._exact.collides(poses)

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """Exact signed clearance in metres: > 0 free, <= 0 on contact."""
        return self._exact.clearance(poses)

    def outline(self, poses: np.ndarray) -> np.ndarray:
        """World K1..K9 of each pose, (N, 9, 2), for plotting."""
        return self.footprint.outline(poses)

    def occupancy(self, resolution: float, heading: float = 0.0) -> OccupancyGrid:
        """Grid-occupancy model of the planning range at a fixed heading."""
        return OccupancyGrid.build(self, resolution, heading)
