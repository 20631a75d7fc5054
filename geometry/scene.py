"""The scene: tunnel, footprint, obstacles, field and motion model, with batched queries.

Every query takes poses as an (N, 3) array and returns an (N,) array:
risk() is the paper's collision predictor P_U (Eqs. 6-9), collides() and
clearance() are exact (python-fcl), heading_offset() measures the heading
limit against the local drift axis, and occupancy() builds the grid model.
The tunnel is described by a spec (a version-1 Corridor, a DriftNetwork or
an Outline); its plane geometry (geometry.tunnel.TunnelMap) is built once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import shapely

from tunnelbench.geometry.field import FieldParams
from tunnelbench.geometry.footprint import Footprint, as_poses
from tunnelbench.geometry.motion import MotionModel
from tunnelbench.geometry.occupancy import OccupancyGrid
from tunnelbench.geometry.predictor import Predictor
from tunnelbench.geometry.shapes import Obstacle
from tunnelbench.geometry.solids import SolidModel
from tunnelbench.geometry.space import PlanningSettings
from tunnelbench.geometry.tunnel import STRAIGHT_TURN, CornerError, TunnelMap, fillet


@dataclass(frozen=True)
class Tunnel:
    """Version 1: side walls at x = -width/2 and +width/2 from y = 0 to y = length.

    y_range is the stretch where poses may lie (the planning range). The
    tunnel's ends are open.
    """

    width: float
    length: float
    y_range: tuple[float, float]

    def build_map(self) -> TunnelMap:
        return TunnelMap.corridor(self.width, self.length)


@dataclass(frozen=True)
class Drift:
    """One drift: a centre-line (M, 2) as given, its width, and the radius
    (0: none) that fillets its corners. A vertex that turns by at most
    STRAIGHT_TURN is no corner: it stays on the filleted centre-line exactly,
    so that a drift starting there meets this one in a shared point."""

    name: str
    centreline: tuple[tuple[float, float], ...]
    width: float
    bend_radius: float = 0.0

    def filleted(self, tolerance: float) -> np.ndarray:
        try:
            return fillet(
                np.asarray(self.centreline, dtype=float),
                self.bend_radius,
                tolerance,
                min_turn=STRAIGHT_TURN,
                straight_through=True,
            )
        except CornerError as exc:
            raise ValueError(
                f"bend_radius {self.bend_radius:g} does not fit the corner at point "
                f"{exc.index} of drift {self.name!r} (needs {exc.needs / 2:.3g} m of each "
                f"adjacent segment, has {exc.beside / 2:.3g})"
            ) from None


@dataclass(frozen=True)
class DriftNetwork:
    """A tunnel made of drifts: their union. arc_tolerance: the chord error (m)
    of the fillets' arcs; junction_margin: how far (m) the junction zone, where
    the heading limit is lifted, reaches beyond the drifts' overlap."""

    drifts: tuple[Drift, ...]
    junction_margin: float = 0.0
    arc_tolerance: float = 0.01
    chamfers: tuple[tuple[tuple[float, float], float], ...] = ()

    def build_map(self) -> TunnelMap:
        return TunnelMap.from_drifts(
            [(d.name, d.filleted(self.arc_tolerance), d.width) for d in self.drifts],
            self.junction_margin,
            [(np.asarray(c), legs) for c, legs in self.chamfers],
        )

    @property
    def width(self) -> float:
        return min(d.width for d in self.drifts)


@dataclass(frozen=True, eq=False)
class Outline:
    """A tunnel outline from a mine plan: a polygon with holes for pillars, and
    the drift axes given beside it (empty: computed from its medial axis)."""

    polygon: shapely.Geometry
    axes: tuple[tuple[str, tuple[tuple[float, float], ...]], ...] = ()
    junction_margin: float = 0.0
    chamfers: tuple[tuple[tuple[float, float], float], ...] = ()
    source: str = ""

    def build_map(self) -> TunnelMap:
        axes = [(n, np.asarray(p, dtype=float)) for n, p in self.axes] or None
        return TunnelMap.from_outline(
            self.polygon,
            axes,
            self.junction_margin,
            [(np.asarray(c), legs) for c, legs in self.chamfers],
        )


TunnelSpec = Tunnel | DriftNetwork | Outline


@dataclass(frozen=True, eq=False)
class Scene:
    tunnel: TunnelSpec
    footprint: Footprint
    field: FieldParams
    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)
    motion: MotionModel = field(default_factory=MotionModel)
    planning: PlanningSettings = field(default_factory=PlanningSettings)

    # ----- derived, built once -------------------------------------------------
    @cached_property
    def map(self) -> TunnelMap:
        """The tunnel's plane geometry: free region, walls, axes, junctions."""
        return self.tunnel.build_map()

    @cached_property
    def _solids(self) -> SolidModel:
        return SolidModel(self.footprint, self.map, self.obstacles)

    @cached_property
    def _predictor(self) -> Predictor:
        return Predictor(self.footprint, self.map, self.obstacles, self.field)

    # ----- the composite field and the predictor ---------------------------------
    def potential(self, points: np.ndarray) -> np.ndarray:
        """U_complex (Eq. 7) at world points (..., 2): max of tunnel and obstacles."""
        return self._predictor.potential(points)

    def risk(self, poses: np.ndarray, mode: str | None = None) -> np.ndarray:
        """P_U of each pose as a fraction: 1.0 means U_complex = U_f somewhere.

        "exact" takes the true maximum of the composite field over the
        continuous outline; "paper" follows Algorithm 1 (sampled outline, field
        read at the nearest grid node). mode defaults to the scene's field.
        """
        return self._predictor.risk(as_poses(poses), mode or self.field.predictor)

    # ----- exact geometry -----------------------------------------------------
    def collides(self, poses: np.ndarray) -> np.ndarray:
        """Exact collision of the footprint with rock and obstacles (python-fcl)."""
        return self._solids.collides(poses)

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """Exact signed clearance in metres: > 0 free, <= 0 on contact.

        Exact up to W_b; beyond, W_b is reported (a lower bound).
        """
        return self._solids.clearance(poses)

    def measure(self, poses: np.ndarray) -> np.ndarray:
        """clearance(), forced <= 0 wherever collides() reports contact (one broad
        phase for both): what the certifier measures at each pose."""
        return self._solids.measure(poses)

    def heading_offset(self, poses: np.ndarray) -> np.ndarray:
        """Each pose's heading off its local drift axis (rad; 0 in a junction).

        The heading limit is heading_offset <= theta_max.
        """
        return self.map.heading_offset(as_poses(poses))

    def outline(self, poses: np.ndarray) -> np.ndarray:
        """World K1..K9 of each pose, (N, 9, 2), for plotting."""
        return self.footprint.outline(poses)

    def occupancy(self, resolution: float, heading: float = 0.0) -> OccupancyGrid:
        """Grid-occupancy model of the planning range at a fixed heading."""
        return OccupancyGrid.build(self, resolution, heading)
