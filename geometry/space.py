"""The one planning space: world SE2 near a query's candidate routes.

Every planner plans in it and nothing else: pf-astar's lattice, the grid and
Hybrid A* searches, the OMPL planners' state spaces and the reference
lattice. It is built from the scene and one query and has no notion of a
particular planner (OMPL's SpaceInformation plays the same part there):

- **states** are world poses (x, y, theta), theta wrapped to [-pi, pi);
- **the planning region** is the free tunnel near the query's candidate
  routes: every stretch of drift axis that lies on some way through the
  drift graph from start to goal no longer than
  `detour` x the shortest + `slack_m`, widened to its drift's half-width
  plus `margin_m`, with discs round the start and the goal, cut from the
  tunnel's free region (and, in a version-1 corridor, from its planning
  range). So its size follows the query's routes, never the mine's. Where
  no chain of axes joins the two, the region is the tunnel inside the
  ellipse of points whose distances to start and goal sum to at most
  `detour` x their distance + `slack_m`: the space never refuses a query;
- **queries** over (N, 3) pose arrays: inside the region, the heading rule
  (within theta_max of the local drift axis, either way along a two-way
  axis, lifted in junctions), and the scene's collision models (exact
  python-fcl, the predictor's risk > T);
- **sampling** uniform over the region, or guided by the shortest route;
- **motions**: the motion model's primitives (pivot in place, straight
  forwards and backwards, arcs of radius >= min_turn_radius) and the
  tracked machine's turn-drive-turn between two poses, checked along the
  whole motion: the region and the heading rule at the densified poses,
  collisions by the one certifier (geometry.certify) or the predictor;
- **routes** guide heuristics and samplers and never confine a planner:
  the shortest way along the axes, and a 2-D Dijkstra of the region eroded
  by the footprint's inradius (geometry.distance), a lower bound on length.

A straight version-1 corridor is one case of it: its axis is the corridor's
centre-line, its region the corridor between the walls within its range.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np
import shapely
import shapely.affinity
import shapely.ops

from tunnelbench.geometry.certify import Certificate, certify
from tunnelbench.geometry.distance import DistanceField, inradius
from tunnelbench.geometry.footprint import as_poses
from tunnelbench.geometry.metrics import densify
from tunnelbench.geometry.motion import motion_heading, wrap
from tunnelbench.geometry.tunnel import axis_offset

if TYPE_CHECKING:
    from tunnelbench.geometry.scene import Scene
    from tunnelbench.geometry.tunnel import Route

SpaceModel = Literal["exact", "predictor"]

_HEADING_EPS = 1e-9  # rad of slack on the heading limit, as the validator's
_AXIS_SAMPLE_M = 0.5  # spacing of the samples along an axis that decide its candidate stretches
_SAME_HEADING = 1e-12  # rad: a smaller heading change needs no pivot
# A translation below this share of the machine's length is a pivot only; 10x below
# geometry.motion's "still" tolerance, so what is a pivot here is one for the validator.
_STILL_FRACTION = 1e-7
# First spacing of a motion's clearance samples, as a share of the body width (a cost
# choice; the certifier halves stretches as needed), as the validator's.
_FIRST_SPACING_WB = 0.25


@dataclass(frozen=True)
class PlanningSettings:
    """How far the planning region reaches (the scenario's [planning] table).

    detour: candidate routes are the ways through the drift graph up to
        detour x the shortest one's length, plus slack_m.
    slack_m: the extra length (m) a candidate route may have: room to back
        into a side drift, or to pass a junction and turn round.
    margin_m: how far (m) the region reaches beyond a candidate stretch's
        drift half-width (chamfered corners and junctions bulge out of the
        drift bands), and beyond the machine's length round start and goal.
    heading_step_m: the most an outline point moves between two poses at
        which a motion's heading rule and region are checked, when the
        planner does not give a step (m).
    """

    detour: float = 1.5
    slack_m: float = 40.0
    margin_m: float = 6.0
    heading_step_m: float = 0.1

    def problems(self) -> list[tuple[str, str]]:
        out = []
        if not self.detour >= 1.0:
            out.append(("detour", f"must be >= 1 (got {self.detour:g})"))
        for name in ("slack_m", "margin_m"):
            if not getattr(self, name) >= 0:
                out.append((name, f"must be >= 0 (got {getattr(self, name):g})"))
        if not self.heading_step_m > 0:
            out.append(("heading_step_m", f"must be > 0 (got {self.heading_step_m:g})"))
        return out


class SpaceChecker:
    """A counting blocked-or-free test over poses under one collision model.

    predictor: risk > T (the paper's test); exact: python-fcl. `checks`
    counts the poses it has judged.
    """

    def __init__(self, scene: Scene, model: str) -> None:
        self.scene = scene
        self.model = model
        self.checks = 0
        if model == "predictor":
            threshold = scene.field.T
            self._blocked: Callable[[np.ndarray], np.ndarray] = lambda poses: (
                scene.risk(poses) > threshold
            )
        elif model == "exact":
            self._blocked = scene.collides
        else:
            raise ValueError(f"unknown collision model {model!r}")

    def blocked(self, poses: np.ndarray) -> np.ndarray:
        poses = as_poses(poses)
        self.checks += len(poses)
        return np.asarray(self._blocked(poses), dtype=bool)


class AxisFrame(NamedTuple):
    """The local axis at N points (PlanningSpace.axis_frame): axis index, arc length
    along it (m), signed lateral offset to the right of its direction (m), its
    heading (rad), whether the heading rule holds either way along it, and whether
    the point lies in a junction (rule lifted)."""

    axis: np.ndarray
    s: np.ndarray
    l: np.ndarray
    heading: np.ndarray
    two_way: np.ndarray
    junction: np.ndarray

    def heading_offset(self, theta: np.ndarray) -> np.ndarray:
        """The offset of headings theta (one per point, or (N, K) for K headings at
        each point) off these points' local axes: TunnelMap.heading_offset's rule for
        poses whose axis is known (rad; 0 in a junction)."""
        theta = np.asarray(theta, dtype=float)
        shape = (-1,) + (1,) * (theta.ndim - 1)
        return axis_offset(
            theta,
            self.heading.reshape(shape),
            self.two_way.reshape(shape),
            self.junction.reshape(shape),
        )


@dataclass(frozen=True)
class _WallsOnly:
    """What DistanceField.build reads of a scene, without its obstacles."""

    map: object
    footprint: object
    obstacles: tuple = ()


@dataclass(frozen=True, eq=False)
class PlanningSpace:
    """World SE2 near one query's candidate routes (see the module docstring).

    Build it with PlanningSpace.build(); region is prepared, route is the
    shortest way along the axes (None where no chain of axes joins start and
    goal), route_limit_m the length up to which a way is a candidate.
    """

    scene: Scene
    start: np.ndarray
    goal: np.ndarray
    theta_max: float
    settings: PlanningSettings
    region: shapely.Geometry
    route: Route | None
    route_limit_m: float
    _cache: dict = field(default_factory=dict, repr=False)

    # ----- construction --------------------------------------------------------
    @classmethod
    def build(
        cls,
        scene: Scene,
        start: np.ndarray,
        goal: np.ndarray,
        theta_max: float,
        settings: PlanningSettings | None = None,
    ) -> PlanningSpace:
        settings = settings or getattr(scene, "planning", None) or PlanningSettings()
        start = np.asarray(start, dtype=float).reshape(3)
        goal = np.asarray(goal, dtype=float).reshape(3)
        region, route, limit = _planning_region(scene, start[:2], goal[:2], settings)
        shapely.prepare(region)
        return cls(scene, start, goal, float(theta_max), settings, region, route, limit)

    # ----- the region ------------------------------------------------------------
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """The region's bounding box (xmin, ymin, xmax, ymax)."""
        x0, y0, x1, y1 = self.region.bounds
        return float(x0), float(y0), float(x1), float(y1)

    @property
    def area_m2(self) -> float:
        return float(self.region.area)

    @property
    def reach(self) -> float:
        """The footprint's largest vertex radius: a pose's outline moves at most
        |dp| + reach |dtheta| along a linear motion."""
        return self.scene.footprint.reach

    @property
    def still(self) -> float:
        """A translation up to this (m) is a pivot in place."""
        return _STILL_FRACTION * self.scene.footprint.length

    def inside(self, xy: np.ndarray) -> np.ndarray:
        """True where points (N, 2), or the origins of poses (N, 3), lie in the region."""
        xy = np.asarray(xy, dtype=float)
        xy = xy.reshape(-1, xy.shape[-1])[:, :2]
        return shapely.contains_xy(self.region, xy[:, 0], xy[:, 1])

    # ----- the heading rule ----------------------------------------------------------
    def heading_offset(self, poses: np.ndarray) -> np.ndarray:
        """Each pose's heading off its local drift axis (rad; 0 in a junction)."""
        return self.scene.heading_offset(poses)

    def heading_ok(self, poses: np.ndarray) -> np.ndarray:
        """True where a pose keeps the heading rule (the validator's test)."""
        return self.heading_offset(poses) <= self.theta_max + _HEADING_EPS

    def local_axis(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The local axis at points (N, 2): its heading (rad), whether the rule holds
        either way along it, and whether the point lies in a junction (rule lifted)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        heading, _, two_way = self.scene.map.axis_at(xy)
        return heading, two_way, self.scene.map.in_junction(xy)

    def rule_at(
        self, theta: np.ndarray, axis: np.ndarray, two_way: np.ndarray, junction: np.ndarray
    ) -> np.ndarray:
        """The heading rule for headings theta about axes already looked up with
        local_axis() (broadcast: one lookup serves many headings)."""
        return axis_offset(theta, axis, two_way, junction) <= self.theta_max + _HEADING_EPS

    def heading_ok_in(self, frame: AxisFrame, theta: np.ndarray) -> np.ndarray:
        """heading_ok() for headings theta at points whose axis_frame() is known (no
        lookup): one heading per point, or (N, K) for K headings at each point."""
        return frame.heading_offset(theta) <= self.theta_max + _HEADING_EPS

    def axis_frame(self, xy: np.ndarray) -> AxisFrame:
        """The local axis at points (N, 2) with curvilinear coordinates along it: the
        nearest axis segment's axis index, the arc length s of the point's foot on that
        segment along its axis, the signed offset l to the right of the axis's
        direction (m), and the local_axis() values. One nearest-segment query for all."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        tmap = self.scene.map
        seg = tmap.nearest_axis(xy)
        segs, heading, _, two_way = tmap._axis_segments
        a, b = segs[seg, :2], segs[seg, 2:]
        d = b - a
        length = np.hypot(d[:, 0], d[:, 1])
        u = d / length[:, None]
        rel = xy - a
        along = np.clip(rel[:, 0] * u[:, 0] + rel[:, 1] * u[:, 1], 0.0, length)
        s = self._segment_arc_start[seg] + along
        lateral = rel[:, 0] * u[:, 1] - rel[:, 1] * u[:, 0]
        return AxisFrame(
            tmap._axis_owner[seg], s, lateral, heading[seg], two_way[seg], tmap.in_junction(xy)
        )

    def axis_point(self, axis: int, s: np.ndarray, l: np.ndarray) -> np.ndarray:
        """The inverse of axis_frame() on one axis: the points (N, 2) at arc lengths s
        along it and offsets l to the right of it (on the segment that holds s; the
        first or last segment, extended, beyond the axis's ends)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        l = np.asarray(l, dtype=float).reshape(-1)
        segs = self.scene.map._axis_segments[0]
        mine = np.flatnonzero(self.scene.map._axis_owner == axis)
        starts = self._segment_arc_start[mine]
        k = mine[np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(mine) - 1)]
        a, b = segs[k, :2], segs[k, 2:]
        d = b - a
        u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        along = (s - self._segment_arc_start[k])[:, None]
        return a + along * u + l[:, None] * np.column_stack([u[:, 1], -u[:, 0]])

    @cached_property
    def _segment_arc_start(self) -> np.ndarray:
        """The arc length along its axis at which each axis segment starts."""
        segs, _, _, _ = self.scene.map._axis_segments
        owner = self.scene.map._axis_owner
        length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
        end = np.cumsum(length)
        first = np.searchsorted(owner, owner, side="left")  # owner is sorted by axis
        return end - length - (end[first] - length[first])

    def allowed_headings(self, xy: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The heading nearest to theta that keeps the rule at each point (N,):
        theta itself where it does, else the nearer limit of the nearer way."""
        heading, two_way, junction = self.local_axis(xy)
        theta = np.asarray(theta, dtype=float).reshape(-1)
        fwd = wrap(theta - heading)
        back = wrap(theta - heading - math.pi)
        use_back = two_way & (np.abs(back) < np.abs(fwd))
        off = np.where(use_back, back, fwd)
        base = np.where(use_back, heading + math.pi, heading)
        clipped = wrap(base + np.clip(off, -self.theta_max, self.theta_max))
        return np.where(junction, theta, clipped)

    # ----- collision queries -----------------------------------------------------------
    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """Exact signed clearance (m): > 0 free, <= 0 on contact."""
        return self.scene.clearance(poses)

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """Exact collision of the footprint (python-fcl)."""
        return self.scene.collides(poses)

    def risk(self, poses: np.ndarray, mode: str | None = None) -> np.ndarray:
        """The predictor's P_U (Eqs. 6-9)."""
        return self.scene.risk(poses, mode)

    def checker(self, model: str) -> SpaceChecker:
        """A counting collision test under model ("exact" or "predictor")."""
        return SpaceChecker(self.scene, model)

    def valid(self, poses: np.ndarray, checker: SpaceChecker) -> np.ndarray:
        """True where a pose lies in the region, keeps the heading rule and is free."""
        poses = as_poses(poses)
        ok = self.inside(poses) & self.heading_ok(poses)
        if ok.any():
            ok[ok] = ~checker.blocked(poses[ok])
        return ok

    # ----- sampling ---------------------------------------------------------------------
    @cached_property
    def _triangles(self) -> tuple[np.ndarray, np.ndarray]:
        """The region's triangles (T, 3, 2) and their cumulative area share."""
        tri = shapely.get_parts(shapely.constrained_delaunay_triangles(self.region))
        coords = np.stack([np.asarray(t.exterior.coords)[:3] for t in tri])
        a, b, c = coords[:, 0], coords[:, 1], coords[:, 2]
        area = 0.5 * np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
        cum = np.cumsum(area)
        return coords, cum / cum[-1]

    def sample_points(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n points (n, 2) uniform over the region."""
        coords, cum = self._triangles
        k = np.minimum(np.searchsorted(cum, rng.random(n)), len(cum) - 1)
        u, v = rng.random(n), rng.random(n)
        flip = u + v > 1
        u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
        t = coords[k]
        return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])

    def sample_route_points(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n points near the shortest route: uniform in arc length along it, the
        lateral offset uniform within the local drift's half-width; points that
        fall outside the region are drawn again over the region."""
        if self.route is None or len(self.route.line) < 2:
            return self.sample_points(n, rng)
        line = shapely.LineString(self.route.line)
        s = rng.random(n) * line.length
        base = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
        ahead = shapely.get_coordinates(
            shapely.line_interpolate_point(line, np.minimum(s + 0.1, line.length))
        )
        behind = shapely.get_coordinates(
            shapely.line_interpolate_point(line, np.maximum(s - 0.1, 0))
        )
        d = ahead - behind
        norm = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
        normal = np.column_stack([-d[:, 1], d[:, 0]]) / norm[:, None]
        _, width, _ = self.scene.map.axis_at(base)
        pts = base + normal * ((rng.random(n) - 0.5) * width)[:, None]
        out = ~self.inside(pts)
        if out.any():
            pts[out] = self.sample_points(int(out.sum()), rng)
        return pts

    def sample(self, n: int, rng: np.random.Generator, route_share: float = 0.0) -> np.ndarray:
        """n poses (n, 3): points uniform over the region (a share route_share of them
        near the shortest route instead), headings uniform within the heading rule
        about the local axis (either way along a two-way axis; any heading in a
        junction). The poses keep the rule; collisions are not checked."""
        k = round(route_share * n)
        pts = np.vstack([self.sample_route_points(k, rng), self.sample_points(n - k, rng)])
        heading, two_way, junction = self.local_axis(pts)
        flip = two_way & (rng.random(n) < 0.5)
        theta = heading + np.where(flip, math.pi, 0.0)
        theta = theta + (2 * rng.random(n) - 1) * self.theta_max
        theta = np.where(junction, (2 * rng.random(n) - 1) * math.pi, theta)
        return np.column_stack([pts, wrap(theta)])

    # ----- motions ------------------------------------------------------------------------
    def forward(self, theta: np.ndarray) -> np.ndarray:
        """Unit vectors (..., 2) the machine faces at headings theta."""
        theta = np.asarray(theta, dtype=float)
        return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)

    def straight(self, pose: np.ndarray, distance: float) -> np.ndarray:
        """Drive straight `distance` metres (< 0: backwards): [pose, end]."""
        pose = np.asarray(pose, dtype=float)
        end = pose.copy()
        end[:2] += distance * self.forward(pose[2])
        return np.stack([pose, end])

    def pivot(self, pose: np.ndarray, turn: float, max_turn: float = math.pi / 2) -> np.ndarray:
        """Turn in place by `turn` rad: poses no more than max_turn apart (a path
        interpolates headings the short way, so a half turn needs a pose between)."""
        pose = np.asarray(pose, dtype=float)
        n = max(1, math.ceil(abs(turn) / max_turn - 1e-12))
        out = np.repeat(pose[None], n + 1, axis=0)
        out[:, 2] = wrap(pose[2] + np.linspace(0.0, turn, n + 1))
        out[-1, 2] = wrap(pose[2] + turn)
        return out

    def arc(
        self, pose: np.ndarray, radius: float, turn: float, direction: int, max_turn: float
    ) -> np.ndarray:
        """Drive an arc of `radius` that turns the heading by `turn` rad, forwards
        (direction +1) or backwards (-1): poses whose headings are at most
        max_turn apart (the chords between them slip by half their turn).

        The machine rotates about a centre `radius` to its left (a left turn
        forwards, a right turn backwards) or to its right."""
        pose = np.asarray(pose, dtype=float)
        n = max(1, math.ceil(abs(turn) / max_turn - 1e-12))
        phi = np.linspace(0.0, turn, n + 1)
        side = math.copysign(1.0, turn) * direction
        left = np.array([-math.cos(pose[2]), -math.sin(pose[2])])
        centre = pose[:2] + side * radius * left
        rel = pose[:2] - centre
        c, s = np.cos(phi), np.sin(phi)
        xy = centre + np.column_stack([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])
        return np.column_stack([xy, wrap(pose[2] + phi)])

    def drive_heading(self, a: np.ndarray, b: np.ndarray) -> tuple[float, int]:
        """The heading and direction (+1 forwards, -1 backwards) of the straight drive
        a -> b that needs the smaller of the two pivots (backwards only where the
        motion model allows reversing)."""
        phi = float(motion_heading(np.asarray(b[:2], float) - np.asarray(a[:2], float)))
        motion = self.scene.motion
        options = [(phi, 1)]
        if motion.reverse:
            options.append((float(wrap(phi + math.pi)), -1))
        best = min(
            options,
            key=lambda o: max(abs(float(wrap(o[0] - a[2]))), abs(float(wrap(b[2] - o[0])))),
        )
        return best

    def turn_drive_turn(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The tracked machine's motion a -> b: pivot at a to the drive heading, drive
        straight (forwards, or backwards where allowed, whichever needs smaller
        pivots), pivot to b's heading. None when it needs a pivot and the motion
        model forbids pivots. Only the geometry: check it with motion_ok()."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        if math.hypot(b[0] - a[0], b[1] - a[1]) <= self.still:
            return None if not self.scene.motion.pivot else np.stack([a, b])
        psi, _ = self.drive_heading(a, b)
        out = [a]
        if abs(float(wrap(a[2] - psi))) > _SAME_HEADING:
            out.append(np.array([a[0], a[1], psi]))
        if abs(float(wrap(b[2] - psi))) > _SAME_HEADING:
            out.append(np.array([b[0], b[1], psi]))
        out.append(b)
        if len(out) > 2 and not self.scene.motion.pivot:
            return None
        return np.stack(out)

    def dense(self, poses: np.ndarray, step: float | None = None) -> np.ndarray:
        """The poses of a motion densified so that no outline point moves more than
        step between two of them (default: settings.heading_step_m)."""
        return densify(as_poses(poses), self.reach, step or self.settings.heading_step_m)

    def rule_ok(self, poses: np.ndarray, step: float | None = None) -> bool:
        """Whether a motion (linear interpolation between poses) stays in the region
        and keeps the heading rule at its densified poses."""
        dense = self.dense(poses, step)
        return bool(self.inside(dense).all() and self.heading_ok(dense).all())

    def certify(
        self, poses: np.ndarray, margin: float = 0.0, tolerance: float = 0.01
    ) -> Certificate:
        """The one certifier's verdict on a motion (geometry.certify), with every pose
        kept more than margin (m) from contact when margin > 0."""
        fp = self.scene.footprint
        return certify(
            as_poses(poses),
            self.scene.clearance,
            self.scene.collides,
            reach=fp.reach,
            machine_length=fp.length,
            first_spacing=_FIRST_SPACING_WB * fp.W_b,
            tolerance=tolerance,
            margin=margin,
            measure=self.scene.measure,
        )

    def wall_solids(self, near: shapely.Geometry) -> shapely.Geometry:
        """The exact checker's wall slabs that meet `near`, each as the convex hull of
        its vertices (as python-fcl takes a convex piece), in one geometry: rock as the
        certifier sees it. A slab may reach into the tunnel's free region where a wall
        turns sharply; a planner that rasterises rock must count it too."""
        solids = self.scene._solids
        tree = solids._tree
        idx = np.sort(tree.query(near))
        hulls = [
            shapely.convex_hull(tree.geometries[k]) for k in idx if solids._solids[k].kind == "slab"
        ]
        return shapely.union_all(hulls) if hulls else shapely.Polygon()

    def collision_free(
        self, poses: np.ndarray, checker: SpaceChecker, step: float, margin: float = 0.0
    ) -> bool:
        """Whether a motion is free under the checker's model: certified by the one
        certifier for "exact" (margin kept), risk <= T at poses densified to step
        for "predictor"."""
        poses = as_poses(poses)
        if checker.model == "exact":
            cert = self.certify(poses, margin)
            checker.checks += cert.samples
            return cert.collision_free
        return not bool(checker.blocked(self.dense(poses, step)).any())

    def motion_ok(
        self,
        poses: np.ndarray,
        checker: SpaceChecker,
        step: float | None = None,
        margin: float = 0.0,
    ) -> bool:
        """Whether the machine may make a motion: region and heading rule at its
        densified poses first (cheap), then free under the checker's model."""
        step = step or self.settings.heading_step_m
        return self.rule_ok(poses, step) and self.collision_free(poses, checker, step, margin)

    # ----- heuristics and bounds ---------------------------------------------------------
    def distance_field(self, cell: float, hop: int = 4) -> DistanceField:
        """The 2-D Dijkstra from the goal over the region eroded by the footprint's
        inradius (a lower bound on the length of any path from a point to the goal
        whose origin stays in the region), built once per cell and hop."""
        key = ("distance", float(cell), int(hop))
        if key not in self._cache:
            self._cache[key] = DistanceField.build(
                self.scene, self.region, self.goal[:2], cell, hop
            )
        return self._cache[key]

    def drift_distance_field(self, cell: float, hop: int = 4) -> DistanceField:
        """distance_field() over the walls alone, the obstacles left out: a lower bound
        on the length along the drifts (in a straight corridor it never exceeds the
        Euclidean distance from a point whose origin is free)."""
        key = ("drift-distance", float(cell), int(hop))
        if key not in self._cache:
            walls_only = _WallsOnly(self.scene.map, self.scene.footprint)
            self._cache[key] = DistanceField.build(
                walls_only, self.region, self.goal[:2], cell, hop
            )
        return self._cache[key]

    @property
    def inradius(self) -> float:
        """The footprint's inscribed radius about the pose's origin (m)."""
        return inradius(self.scene)

    @property
    def route_length_m(self) -> float:
        """The shortest way along the axes (the straight distance where there is none)."""
        if self.route is not None:
            return self.route.length
        return float(np.hypot(*(self.goal[:2] - self.start[:2])))


# ----- the planning region ---------------------------------------------------------------
def _planning_region(
    scene: Scene, start: np.ndarray, goal: np.ndarray, settings: PlanningSettings
) -> tuple[shapely.Geometry, Route | None, float]:
    """The region, the shortest route (or None) and the candidate limit (m)."""
    tmap = scene.map
    fp = scene.footprint
    around = fp.length + settings.margin_m
    discs = [shapely.Point(*start).buffer(around), shapely.Point(*goal).buffer(around)]
    try:
        route = tmap.route(start, goal)
    except ValueError:
        route = None
    pieces = _candidate_stretches(tmap, start, goal, settings) if route is not None else None
    if pieces:
        limit, parts = pieces
        near = shapely.union_all([*parts, *discs])
    else:
        direct = float(np.hypot(*(goal - start)))
        limit = settings.detour * direct + settings.slack_m + 2 * around
        near = shapely.union_all([ellipse(start, goal, limit), *discs])
    region = shapely.intersection(tmap.region, near)
    planning_range = getattr(scene.tunnel, "y_range", None)
    if planning_range is not None:  # a version-1 corridor's range
        x0, _, x1, _ = tmap.region.bounds
        region = shapely.intersection(
            region, shapely.box(x0, planning_range[0], x1, planning_range[1])
        )
    parts = [p for p in shapely.get_parts(shapely.make_valid(region)) if p.area > 0]
    polygonal = shapely.union_all([shapely.make_valid(p) for p in parts]) if parts else region
    return polygonal, route, float(limit)


def ellipse(a: np.ndarray, b: np.ndarray, total: float) -> shapely.Geometry:
    """Points whose distances to a and b sum to at most total."""
    c = (a + b) / 2
    d = float(np.hypot(*(b - a)))
    major = max(total, d + 1e-9) / 2
    minor = math.sqrt(max(major**2 - (d / 2) ** 2, 0.0))
    angle = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])) if d > 0 else 0.0
    circle = shapely.Point(0.0, 0.0).buffer(1.0, quad_segs=32)
    shape = shapely.affinity.scale(circle, major, max(minor, 1e-6), origin=(0, 0))
    shape = shapely.affinity.rotate(shape, angle, origin=(0, 0))
    return shapely.affinity.translate(shape, c[0], c[1])


def _candidate_stretches(
    tmap, start: np.ndarray, goal: np.ndarray, settings: PlanningSettings
) -> tuple[float, list[shapely.Geometry]] | None:
    """The limit and the widened stretches of axis that lie on a candidate route.

    Distances from the start's and the goal's projections on their axes are
    found over the axis graph (TunnelMap's nodes where axes meet); along an
    axis the distance to a point is the best over the axis's nodes of their
    distance plus the way along the axis. A point x is on a candidate route
    when d_start(x) + d_goal(x) <= limit. None when the graph gives no route.
    """
    nodes, edges = tmap._axis_graph
    a = tmap._attach(np.asarray(start, dtype=float))
    b = tmap._attach(np.asarray(goal, dtype=float))
    n0, n1 = len(nodes), len(nodes) + 1
    all_nodes = [*nodes, (a[0], a[1]), (b[0], b[1])]
    adj: dict[int, list[tuple[int, float]]] = {k: list(v) for k, v in edges.items()}
    adj[n0], adj[n1] = [], []
    for extra in (n0, n1):
        axis, at = all_nodes[extra]
        for k, (ax_k, pos) in enumerate(all_nodes):
            if ax_k == axis and k != extra:
                adj[extra].append((k, abs(pos - at)))
                adj.setdefault(k, []).append((extra, abs(pos - at)))
    off_a = float(np.hypot(*(np.asarray(start) - a[2])))
    off_b = float(np.hypot(*(np.asarray(goal) - b[2])))
    ds = _distances(adj, n0, off_a)
    shortest = ds.get(n1, math.inf) + off_b
    if not math.isfinite(shortest):
        return None
    limit = settings.detour * shortest + settings.slack_m
    dg = _distances(adj, n1, off_b, cutoff=limit)
    ds = _distances(adj, n0, off_a, cutoff=limit)
    parts = []
    for axis_index, axis in enumerate(tmap.axes):
        mine = [k for k, (ax, _) in enumerate(all_nodes) if ax == axis_index]
        pos = np.array([all_nodes[k][1] for k in mine])
        s_val = np.array([ds.get(k, math.inf) for k in mine])
        g_val = np.array([dg.get(k, math.inf) for k in mine])
        if not (np.isfinite(s_val).any() and np.isfinite(g_val).any()):
            continue
        line = axis.line
        n = max(2, math.ceil(line.length / _AXIS_SAMPLE_M) + 1)
        x = np.linspace(0.0, line.length, n)
        d_s = (s_val[None, :] + np.abs(x[:, None] - pos[None, :])).min(axis=1)
        d_g = (g_val[None, :] + np.abs(x[:, None] - pos[None, :])).min(axis=1)
        on = d_s + d_g <= limit + _AXIS_SAMPLE_M
        if not on.any():
            continue
        reach = axis.width / 2 + settings.margin_m
        for lo, hi in _runs(on):
            x0 = x[max(lo - 1, 0)]
            x1 = x[min(hi, len(x) - 1)]
            piece = shapely.ops.substring(line, x0, x1)
            parts.append(piece.buffer(reach, cap_style="flat" if x1 > x0 else "round"))
            parts.extend(
                shapely.Point(*line.interpolate(e).coords[0]).buffer(reach) for e in (x0, x1)
            )
    return limit, parts


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges of the runs of True."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _distances(
    adj: dict[int, list[tuple[int, float]]], source: int, offset: float, cutoff: float = math.inf
) -> dict[int, float]:
    """Dijkstra distances from source (starting at offset) up to cutoff."""
    dist = {source: offset}
    heap = [(offset, source)]
    done = set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        if d > cutoff:
            break
        for v, w in adj.get(u, ()):
            nd = d + w
            if nd < dist.get(v, math.inf):
                dist[v] = nd
                heapq.heappush(heap, (nd, v))
    return dist
