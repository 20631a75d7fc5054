"""The tunnel as a plane region: where the machine may be, its walls, and its axes.

A tunnel is one of:

- the straight corridor of schema version 1: side walls at x = +-width/2
  from y = 0 to y = length, the ends open (`TunnelMap.corridor`);
- a network of drifts, each the region within width/2 of its centre-line
  (corners filleted with arcs of bend_radius), with flat ends; the tunnel is
  their union (`TunnelMap.from_drifts`);
- an outline from a mine plan, a polygon with holes for pillars, with its
  drift axes given or computed from its medial axis (`TunnelMap.from_outline`).

Every query is local: the walls are short segments in a shapely STRtree and
the axes too, so a query's cost depends on what lies near the poses, not on
the size of the network.

The heading limit is relative to the local drift axis: the direction of the
nearest axis segment, either way along it (one way only for a version-1
corridor, whose axis points along +y). Inside a junction, the area where two
drift bands overlap grown by junction_margin, the limit is lifted so that
the machine can turn from one drift into another.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import shapely
import shapely.ops

from tunnelbench.geometry.motion import motion_heading, wrap

# Walls are cut into segments of at most this length (m): python-fcl loses
# precision on very long boxes, and short segments keep every query local.
MAX_WALL_SEGMENT = 25.0
# A version-1 corridor's open ends: the free space goes on this far (m) past
# each end and beside it, so that nothing near the tunnel sees the edge.
CORRIDOR_MARGIN = 100.0
# Round joins of drift buffers: segments per quarter circle.
_QUAD_SEGS = 16
# Mitred slab corners stay within this many slab thicknesses of the wall corner.
MITRE_LIMIT = 10.0
# A drift's centre-line vertex that turns by at most this (rad) goes straight on:
# it is kept as it is, not filleted (its arc would lie within 1.25e-9 x the
# radius of it). A cross-cut can start on such a vertex of another drift's
# centre-line, and the two axes then share that point exactly.
STRAIGHT_TURN = 1e-4


@dataclass(frozen=True)
class Axis:
    """A drift's centre-line (after filleting) and width; two_way: the heading
    limit holds about the axis either way along it."""

    name: str
    points: np.ndarray
    width: float
    two_way: bool = True

    @property
    def line(self) -> shapely.LineString:
        return shapely.LineString(self.points)

    @property
    def length(self) -> float:
        return float(self.line.length)


@dataclass(frozen=True, eq=False)
class TunnelMap:
    """The free region of a tunnel (obstacles aside), its walls and its axes.

    region: shapely (Multi)Polygon of the free space; walls: (K, 4) segments
    [x0, y0, x1, y1] of its boundary, none longer than MAX_WALL_SEGMENT;
    axes: the drift axes; junctions: where the heading limit is lifted.
    kind: "corridor", "drifts" or "outline".
    """

    kind: str
    region: shapely.Geometry
    walls: np.ndarray
    axes: tuple[Axis, ...]
    junctions: shapely.Geometry
    _cache: dict = field(default_factory=dict, repr=False)

    # ----- construction -------------------------------------------------------
    @classmethod
    def corridor(cls, width: float, length: float) -> TunnelMap:
        """Version 1: walls at x = +-width/2 for 0 <= y <= length, open ends."""
        m = CORRIDOR_MARGIN
        h = width / 2
        outer = shapely.box(-h - m, -m, h + m, length + m)
        rock = shapely.union(shapely.box(-h - m, 0, -h, length), shapely.box(h, 0, h + m, length))
        region = outer.difference(rock)
        axis = Axis("tunnel", np.array([[0.0, -m], [0.0, length + m]]), width, two_way=False)
        return cls.build("corridor", region, (axis,), shapely.Polygon())

    @classmethod
    def from_drifts(
        cls,
        drifts: list[tuple[str, np.ndarray, float]],
        junction_margin: float = 0.0,
        chamfers: list[tuple[np.ndarray, float]] = (),
    ) -> TunnelMap:
        """The union of drifts (name, filleted centre-line (M, 2), width), with
        rock corners cut by chamfers (corner, legs)."""
        axes = tuple(Axis(name, np.asarray(pts, dtype=float), float(w)) for name, pts, w in drifts)
        bands = [drift_polygon(a.points, a.width) for a in axes]
        region = cut_chamfers(shapely.union_all(bands), chamfers)
        return cls.build("drifts", region, axes, _junctions(bands, region, junction_margin))

    @classmethod
    def from_outline(
        cls,
        region: shapely.Geometry,
        axes: list[tuple[str, np.ndarray]] | None,
        junction_margin: float = 0.0,
        chamfers: list[tuple[np.ndarray, float]] = (),
    ) -> TunnelMap:
        """An outline polygon; axes given as (name, centre-line), else its medial axis.

        Each axis's width is twice the median distance from its points to the
        outline's boundary.
        """
        region = cut_chamfers(_polygonal(shapely.make_valid(region)), chamfers)
        lines = [np.asarray(p, dtype=float) for _, p in axes] if axes else medial_axis(region)
        names = [n for n, _ in axes] if axes else [f"axis-{i}" for i in range(len(lines))]
        boundary = region.boundary
        out = []
        for name, pts in zip(names, lines, strict=True):
            probe = shapely.points(
                shapely.get_coordinates(shapely.segmentize(shapely.LineString(pts), 1.0))
            )
            width = 2 * float(np.median(shapely.distance(probe, boundary)))
            out.append(Axis(name, pts, width))
        bands = [region.intersection(drift_polygon(a.points, a.width)) for a in out]
        return cls.build("outline", region, tuple(out), _junctions(bands, region, junction_margin))

    @classmethod
    def build(
        cls,
        kind: str,
        region: shapely.Geometry,
        axes: tuple[Axis, ...],
        junctions: shapely.Geometry,
    ) -> TunnelMap:
        walls = _wall_segments(region, MAX_WALL_SEGMENT)
        shapely.prepare(region)
        shapely.prepare(junctions)
        return cls(kind, region, walls, axes, junctions)

    # ----- indexes -------------------------------------------------------------
    @cached_property
    def wall_corners(self) -> np.ndarray:
        """(K, 2) int8: the corner at each wall segment's start and end, +1 where
        the wall turns left (a convex corner of the free region), -1 right or back
        along itself (the tip of a zero-width crack of rock), 0 straight."""
        return _wall_corners(self.walls)

    @cached_property
    def wall_tree(self) -> shapely.STRtree:
        return shapely.STRtree(shapely.linestrings(self.walls.reshape(-1, 2, 2)))

    @cached_property
    def _axis_segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every axis segment: (K, 4) coordinates, heading, width, two_way."""
        segs, heading, width, two_way = [], [], [], []
        for a in self.axes:
            p = a.points
            d = np.diff(p, axis=0)
            keep = np.hypot(d[:, 0], d[:, 1]) > 0
            segs.append(np.column_stack([p[:-1], p[1:]])[keep])
            heading.append(motion_heading(d[keep]))
            width.append(np.full(int(keep.sum()), a.width))
            two_way.append(np.full(int(keep.sum()), a.two_way))
        return (
            np.concatenate(segs),
            np.concatenate(heading),
            np.concatenate(width),
            np.concatenate(two_way),
        )

    @cached_property
    def axis_tree(self) -> shapely.STRtree:
        return shapely.STRtree(shapely.linestrings(self._axis_segments[0].reshape(-1, 2, 2)))

    # ----- queries ---------------------------------------------------------------
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """The region's bounding box (for a corridor: the walls' extent)."""
        if self.kind == "corridor":
            return (-self.width / 2, 0.0, self.width / 2, self.length)
        x0, y0, x1, y1 = self.region.bounds
        return (float(x0), float(y0), float(x1), float(y1))

    @property
    def width(self) -> float:
        """The narrowest drift's width."""
        return min(a.width for a in self.axes)

    @property
    def max_width(self) -> float:
        return max(a.width for a in self.axes)

    @property
    def length(self) -> float:
        """Total length of the axes (for a corridor: the walls' length)."""
        if self.kind == "corridor":
            return self.axes[0].length - 2 * CORRIDOR_MARGIN
        return sum(a.length for a in self.axes)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """True where points (N, 2) lie in the free region (boundary excluded)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return shapely.contains_xy(self.region, xy[:, 0], xy[:, 1])

    def walls_in(self, bounds: tuple[float, float, float, float]) -> np.ndarray:
        """Indices of the wall segments whose boxes meet bounds (xmin, ymin, xmax, ymax)."""
        return self.wall_tree.query(shapely.box(*bounds))

    def nearest_axis(self, xy: np.ndarray) -> np.ndarray:
        """Index of the nearest axis segment of each point (N, 2)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        pts = shapely.points(xy)
        idx = self.axis_tree.query_nearest(pts, all_matches=False)
        out = np.empty(len(xy), dtype=np.int64)
        out[idx[0]] = idx[1]
        return out

    def axis_at(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Heading (rad), width and two_way of the axis nearest to each point."""
        k = self.nearest_axis(xy)
        _, heading, width, two_way = self._axis_segments
        return heading[k], width[k], two_way[k]

    def in_junction(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if self.junctions.is_empty:
            return np.zeros(len(xy), dtype=bool)
        return shapely.intersects_xy(self.junctions, xy[:, 0], xy[:, 1])

    def heading_offset(self, poses: np.ndarray) -> np.ndarray:
        """How far each pose's heading is from its local axis (rad), 0 in a junction."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        heading, _, two_way = self.axis_at(poses[:, :2])
        return axis_offset(poses[:, 2], heading, two_way, self.in_junction(poses[:, :2]))

    # ----- routes --------------------------------------------------------------------
    def route(self, start: np.ndarray, goal: np.ndarray) -> Route:
        """The shortest way along the drift axes from start to goal (points (2,)).

        Both points are projected onto their nearest axis; axes connect where
        they cross, or where they come within half their widths of each other
        (a short link joins them there). Raises ValueError when no chain of
        axes joins the two.
        """
        graph = self._axis_graph
        a = self._attach(np.asarray(start, dtype=float))
        b = self._attach(np.asarray(goal, dtype=float))
        if a[0] == b[0]:  # one axis: the piece between the two projections
            ax = self.axes[a[0]].line
            lo, hi = sorted((a[1], b[1]))
            piece = shapely.ops.substring(ax, lo, hi)
            pts = np.asarray(piece.coords) if piece.length > 0 else np.array([a[2], a[2]])
            if a[1] > b[1]:
                pts = pts[::-1]
            return Route(pts, (a[0],), self)
        nodes, edges = graph
        n0, n1 = len(nodes), len(nodes) + 1
        extra = {n0: [], n1: []}
        for node, (axis, at, _) in ((n0, a), (n1, b)):
            for k, (ax_k, pos) in enumerate(nodes):
                if ax_k == axis:
                    extra[node].append((k, abs(pos - at)))
        path = _dijkstra(edges, extra, n0, n1)
        if path is None:
            raise ValueError("no chain of drift axes joins the start and the goal")
        stops = [(a[0], a[1])] + [nodes[k] for k in path[1:-1]] + [(b[0], b[1])]
        pts: list[np.ndarray] = []
        used: list[int] = []
        for (ax0, pos0), (ax1, pos1) in itertools.pairwise(stops):
            if ax0 == ax1:
                piece = shapely.ops.substring(self.axes[ax0].line, pos0, pos1)
                seg = np.asarray(piece.coords) if piece.length > 0 else np.zeros((0, 2))
                if len(seg):
                    pts.append(seg)
                if not used or used[-1] != ax0:
                    used.append(ax0)
            else:  # a link between two axes
                p0 = np.asarray(self.axes[ax0].line.interpolate(pos0).coords)
                p1 = np.asarray(self.axes[ax1].line.interpolate(pos1).coords)
                pts.append(np.vstack([p0, p1]))
        line = np.vstack(pts)
        keep = np.concatenate([[True], np.hypot(*np.diff(line, axis=0).T) > 1e-9])
        return Route(line[keep], tuple(used), self)

    def _attach(self, xy: np.ndarray) -> tuple[int, float, np.ndarray]:
        """(axis, distance along it, point) of a point's projection on its nearest axis."""
        seg = int(self.nearest_axis(xy[None, :])[0])
        axis = int(self._axis_owner[seg])
        line = self.axes[axis].line
        at = float(line.project(shapely.Point(xy)))
        return axis, at, np.asarray(line.interpolate(at).coords)[0]

    @cached_property
    def _axis_owner(self) -> np.ndarray:
        owner = []
        for k, a in enumerate(self.axes):
            d = np.diff(a.points, axis=0)
            owner.append(np.full(int((np.hypot(d[:, 0], d[:, 1]) > 0).sum()), k))
        return np.concatenate(owner)

    @cached_property
    def _axis_graph(self) -> tuple[list[tuple[int, float]], dict[int, list[tuple[int, float]]]]:
        """Nodes (axis, distance along it) where axes meet, and weighted edges."""
        lines = [a.line for a in self.axes]
        nodes: list[tuple[int, float]] = []
        links: list[tuple[int, int, float]] = []
        for i, j in itertools.combinations(range(len(lines)), 2):
            hit = shapely.intersection(lines[i], lines[j])
            if not hit.is_empty:
                for p in shapely.get_parts(hit):
                    q = p if isinstance(p, shapely.Point) else p.representative_point()
                    nodes += [(i, float(lines[i].project(q))), (j, float(lines[j].project(q)))]
                    links.append((len(nodes) - 2, len(nodes) - 1, 0.0))
                continue
            gap = float(lines[i].distance(lines[j]))
            if gap <= (self.axes[i].width + self.axes[j].width) / 2:
                pi, pj = shapely.ops.nearest_points(lines[i], lines[j])
                nodes += [(i, float(lines[i].project(pi))), (j, float(lines[j].project(pj)))]
                links.append((len(nodes) - 2, len(nodes) - 1, gap))
        edges: dict[int, list[tuple[int, float]]] = {k: [] for k in range(len(nodes))}
        for u, v, w in links:
            edges[u].append((v, w))
            edges[v].append((u, w))
        for axis in range(len(lines)):  # consecutive nodes along each axis
            mine = sorted((pos, k) for k, (ax, pos) in enumerate(nodes) if ax == axis)
            for (p0, k0), (p1, k1) in itertools.pairwise(mine):
                edges[k0].append((k1, p1 - p0))
                edges[k1].append((k0, p1 - p0))
        return nodes, edges


def axis_offset(
    theta: np.ndarray, axis: np.ndarray, two_way: np.ndarray, junction: np.ndarray
) -> np.ndarray:
    """The heading rule's one formula: how far headings theta lie from their local
    axis's heading (rad), either way along a two-way axis, 0 in a junction
    (broadcast; one axis lookup can serve many headings)."""
    off = np.abs(wrap(theta - axis))
    back = np.abs(wrap(theta - axis - math.pi))
    off = np.where(two_way, np.minimum(off, back), off)
    return np.where(junction, 0.0, off)


@dataclass(frozen=True, eq=False)
class Route:
    """A way along the drift axes: its centre-line (M, 2), the axes it follows,
    and the tunnel it lies in."""

    line: np.ndarray
    axes: tuple[int, ...]
    tunnel: TunnelMap

    @property
    def length(self) -> float:
        return float(np.hypot(*np.diff(self.line, axis=0).T).sum())

    def corridor(self, margin: float) -> shapely.Geometry:
        """The free region within the route's drift widths (plus margin) of its centre-line."""
        reach = max(self.tunnel.axes[a].width for a in self.axes) / 2 + margin
        line = shapely.LineString(self.line) if len(self.line) > 1 else shapely.Point(self.line[0])
        return shapely.intersection(line.buffer(reach), self.tunnel.region)


def _dijkstra(
    edges: dict[int, list[tuple[int, float]]],
    extra: dict[int, list[tuple[int, float]]],
    source: int,
    target: int,
) -> list[int] | None:
    """Shortest path in a small weighted graph (edges plus the two extra nodes' edges)."""
    adj: dict[int, list[tuple[int, float]]] = {k: list(v) for k, v in edges.items()}
    for node, out in extra.items():
        adj.setdefault(node, [])
        for k, w in out:
            adj[node].append((k, w))
            adj.setdefault(k, []).append((node, w))
    dist = {source: 0.0}
    prev: dict[int, int] = {}
    heap = [(0.0, source)]
    done = set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        if u == target:
            path = [u]
            while path[-1] != source:
                path.append(prev[path[-1]])
            return path[::-1]
        for v, w in adj.get(u, ()):
            nd = d + w
            if nd < dist.get(v, math.inf):
                dist[v] = nd
                prev[v] = u
                heapq.heappush(heap, (nd, v))
    return None


# ----- geometry helpers ------------------------------------------------------------
def drift_polygon(centreline: np.ndarray, width: float) -> shapely.Polygon:
    """The region within width/2 of a centre-line, with flat ends."""
    return shapely.LineString(centreline).buffer(
        width / 2, cap_style="flat", join_style="round", quad_segs=_QUAD_SEGS
    )


class ChamferError(ValueError):
    """A chamfer that cannot be cut: `index` is its place in the list of chamfers."""

    def __init__(self, index: int, reason: str):
        super().__init__(f"chamfers[{index}]: {reason}")
        self.index, self.reason = index, reason


def cut_chamfers(
    region: shapely.Geometry, chamfers: list[tuple[np.ndarray, float]]
) -> shapely.Geometry:
    """The region with the rock corner nearest to each `corner` cut by a triangle
    whose legs run `legs` metres along the two walls that meet there.

    The cut is exact: the corner's vertex is replaced in its ring by the two
    ends of the legs, which lie on the walls. A union with the triangle would
    leave the legs as zero-width spikes of rock (the triangle's legs and the
    walls are not quite the same lines in floating point) or, where the two
    touch at the corner only, a triangle apart from the region. Raises
    ChamferError when the nearest boundary vertex is not a rock corner (the
    walls turn away from the free space there), a leg is longer than its
    wall, or the triangle reaches into free space or another wall.
    """
    for k, (corner, legs) in enumerate(chamfers):
        if legs > 0:
            region = _cut_chamfer(region, np.asarray(corner, dtype=float), float(legs), k)
    return region


def _cut_chamfer(
    region: shapely.Geometry, corner: np.ndarray, legs: float, k: int
) -> shapely.Geometry:
    """One chamfer of cut_chamfers (k: its index, for the errors)."""
    polys = [
        shapely.geometry.polygon.orient(g, sign=1.0)  # exterior CCW, holes CW: region on the left
        for g in shapely.get_parts(region)
        if isinstance(g, shapely.Polygon) and not g.is_empty
    ]
    rings = [[_open_ring(r) for r in (g.exterior, *g.interiors)] for g in polys]
    best = (np.inf, -1, -1, -1)
    for gi, poly_rings in enumerate(rings):
        for ri, ring in enumerate(poly_rings):
            d = np.hypot(*(ring - corner).T)
            i = int(np.argmin(d))
            if d[i] < best[0]:
                best = (float(d[i]), gi, ri, i)
    _, gi, ri, i = best
    if gi < 0:
        raise ChamferError(k, "the tunnel has no walls to cut")
    ring = rings[gi][ri]
    p = ring[i]
    prev, nxt = ring[i - 1], ring[(i + 1) % len(ring)]
    a, b = prev - p, nxt - p
    la, lb = float(np.hypot(*a)), float(np.hypot(*b))
    # The region lies left of the ring: a rock corner turns right.
    if a[0] * b[1] - a[1] * b[0] <= 0:
        raise ChamferError(k, f"the boundary at ({p[0]:.6g}, {p[1]:.6g}) is not a rock corner")
    if legs > min(la, lb) + 1e-9:
        raise ChamferError(
            k, f"legs {legs:g} m exceed the wall beside the corner ({min(la, lb):.3g} m)"
        )
    # A leg as long as its wall ends on the wall's other vertex (no sliver of wall).
    q1 = prev if legs >= la - 1e-9 else p + a / la * legs
    q2 = nxt if legs >= lb - 1e-9 else p + b / lb * legs
    ends = [q for q, v in ((q1, prev), (q2, nxt)) if q is not v]
    rings[gi][ri] = np.vstack([ring[:i], *([q] for q in ends), ring[i + 1 :]])
    polys[gi] = shapely.Polygon(rings[gi][0], rings[gi][1:])
    out = polys[0] if len(polys) == 1 else shapely.MultiPolygon(polys)
    if not out.is_valid:  # the new wall crosses another, or the triangle meets another part
        raise ChamferError(
            k,
            f"the cut at ({p[0]:.6g}, {p[1]:.6g}) with legs {legs:g} m reaches into "
            "free space or across another wall",
        )
    return out


def _open_ring(ring: shapely.LinearRing) -> np.ndarray:
    """A ring's vertices (M, 2) without the closing one and without repeated points."""
    pts = np.asarray(ring.coords)[:-1]
    keep = np.hypot(*(pts - np.roll(pts, 1, axis=0)).T) > 0
    return pts[keep]


def _polygonal(geom: shapely.Geometry) -> shapely.Geometry:
    """The areas of a geometry: make_valid turns a zero-width crack or spike of an
    outline into a line beside the polygon, which reads as free like any crack."""
    if isinstance(geom, (shapely.Polygon, shapely.MultiPolygon)):
        return geom
    parts = [
        g for g in shapely.get_parts(geom) if isinstance(g, (shapely.Polygon, shapely.MultiPolygon))
    ]
    return shapely.union_all(parts) if parts else shapely.Polygon()


def _junctions(bands: list, region: shapely.Geometry, margin: float) -> shapely.Geometry:
    """Where two drift bands overlap, grown by margin and kept inside the region."""
    parts = []
    tree = shapely.STRtree(bands)
    for i, j in zip(*tree.query(bands, predicate="intersects"), strict=True):
        if i < j:
            overlap = shapely.intersection(bands[i], bands[j])
            if overlap.area > 0:
                parts.append(overlap)
    if not parts:
        return shapely.Polygon()
    zone = shapely.union_all(parts)
    if margin > 0:
        zone = zone.buffer(margin)
    return zone.intersection(region)


def _oriented_rings(region: shapely.Geometry, max_len: float) -> list[np.ndarray]:
    """The region's boundary rings (M + 1, 2), closed, the region on their left,
    segmentized so no segment exceeds max_len."""
    rings = []
    for poly in shapely.get_parts(region):
        if not isinstance(poly, shapely.Polygon) or poly.is_empty:
            continue
        poly = shapely.geometry.polygon.orient(poly, sign=1.0)  # exterior CCW, holes CW
        for ring in (poly.exterior, *poly.interiors):
            pts = np.asarray(shapely.segmentize(ring, max_len).coords)
            keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 0])
            rings.append(pts[keep])
    return rings


def _wall_segments(region: shapely.Geometry, max_len: float) -> np.ndarray:
    """The region's boundary as segments (K, 4), the region on their left."""
    out = [np.column_stack([r[:-1], r[1:]]) for r in _oriented_rings(region, max_len)]
    return np.concatenate(out) if out else np.zeros((0, 4))


def _wall_corners(walls: np.ndarray) -> np.ndarray:
    """Corner kinds of consecutive wall segments (the rings of _wall_segments: a
    segment's successor starts where it ends, a ring's last closes on its first)."""
    corners = np.zeros((len(walls), 2), dtype=np.int8)
    if not len(walls):
        return corners
    start = 0
    for k in range(len(walls)):
        ring_ends = k + 1 == len(walls) or not np.array_equal(walls[k, 2:], walls[k + 1, :2])
        nxt = start if ring_ends else k + 1
        a, b = walls[k, 2:] - walls[k, :2], walls[nxt, 2:] - walls[nxt, :2]
        cross = a[0] * b[1] - a[1] * b[0]
        tol = 1e-12 * math.hypot(*a) * math.hypot(*b)
        if not np.array_equal(walls[k, 2:], walls[nxt, :2]):
            kind = 0
        elif abs(cross) > tol:
            kind = 1 if cross > 0 else -1
        else:  # straight on, or back along itself: a crack of rock, free on both sides
            kind = -1 if a @ b < 0 else 0
        corners[k, 1] = corners[nxt, 0] = kind
        if ring_ends:
            start = k + 1
    return corners


def wall_slabs(region: shapely.Geometry, thickness: float, max_len: float) -> list[np.ndarray]:
    """Convex polygons (K, 2) of rock behind the walls: one quadrilateral per wall
    segment, or the triangles of what is left of it in the rock.

    A slab's inner edge is its segment; its outer corners lie on the bisectors
    of the rock's corners, `thickness` from both adjacent walls (mitred, at
    most MITRE_LIMIT x thickness from the corner), so neighbouring slabs meet
    without a gap. Where the rock is thinner than that (a sharp rock corner, a
    zero-width crack of rock, two walls closer than `thickness`), or a
    quadrilateral would not be convex, the slab is cut to the rock (the
    region is taken out) and split into triangles: no slab reaches into the
    free region, so the exact collision check agrees with the region.
    """
    slabs = []
    for ring in _oriented_rings(region, max_len):
        p = ring[:-1]
        d = np.roll(p, -1, axis=0) - p
        d /= np.hypot(d[:, 0], d[:, 1])[:, None]
        rock = np.column_stack([d[:, 1], -d[:, 0]])  # right of the ring: the rock side
        before = np.roll(rock, 1, axis=0)  # the segment ending at each vertex
        s = before + rock
        denom = 1.0 + np.einsum("ij,ij->i", before, rock)
        with np.errstate(divide="ignore", invalid="ignore"):
            offset = thickness * s / denom[:, None]
        length = np.hypot(offset[:, 0], offset[:, 1])
        limit = MITRE_LIMIT * thickness
        too_far = ~np.isfinite(length) | (length > limit)
        if too_far.any():
            unit = s / np.maximum(np.hypot(s[:, 0], s[:, 1]), 1e-300)[:, None]
            unit[np.hypot(s[:, 0], s[:, 1]) < 1e-12] = rock[np.hypot(s[:, 0], s[:, 1]) < 1e-12]
            offset[too_far] = limit * unit[too_far]
        outer = p + offset
        nxt = np.roll(np.arange(len(p)), -1)
        slabs.append(np.stack([p, outer, outer[nxt], p[nxt]], axis=1))
    if not slabs:
        return []
    quads = np.concatenate(slabs)
    bad = ~_convex(quads)
    polys = shapely.polygons(quads)
    # Shrunk a little, a slab that lies in the rock does not meet the region
    # (its inner edge is the wall, up to rounding); one that reaches into it does.
    shrunk = shapely.buffer(polys, -1e-9 * max(1.0, thickness), join_style="mitre")
    shapely.prepare(region)
    bad |= shapely.intersects(region, shrunk)
    out: list[np.ndarray] = []
    for k in range(len(quads)):
        if not bad[k]:
            out.append(quads[k])
            continue
        piece = shapely.difference(shapely.make_valid(polys[k]), region)
        polygonal = [g for g in shapely.get_parts(piece) if isinstance(g, shapely.Polygon)]
        for g in polygonal:
            for tri in shapely.get_parts(shapely.constrained_delaunay_triangles(g)):
                if tri.area > 1e-12 * thickness**2:
                    out.append(np.asarray(tri.exterior.coords)[:3])
    return out


def _convex(quads: np.ndarray) -> np.ndarray:
    """Whether each quadrilateral (N, 4, 2) of wall_slabs is convex: its corners
    (the wall's start, behind it, behind its end, its end) turn left at each."""
    e = np.roll(quads, -1, axis=1) - quads
    f = np.roll(e, -1, axis=1)
    cross = e[..., 0] * f[..., 1] - e[..., 1] * f[..., 0]
    scale = np.hypot(e[..., 0], e[..., 1]) * np.hypot(f[..., 0], f[..., 1])
    return (cross > -1e-9 * scale).all(axis=1)


class CornerError(ValueError):
    """A corner that an arc of the radius does not fit: its index, point, turn
    (rad), the length beside it (the shorter adjacent segment) and the length the
    arc's two tangents need."""

    def __init__(self, index: int, point: np.ndarray, turn: float, beside: float, needs: float):
        super().__init__(
            f"an arc does not fit the corner at point {index}: it needs {needs / 2:.3g} m of "
            f"each adjacent segment, has {beside / 2:.3g}"
        )
        self.index, self.point, self.turn, self.beside, self.needs = (
            index,
            point,
            turn,
            beside,
            needs,
        )


def fillet(
    points: np.ndarray,
    radius: float,
    tolerance: float | None = None,
    *,
    spacing: float | None = None,
    min_turn: float = 1e-12,
    straight_through: bool = False,
) -> np.ndarray:
    """A polyline with every corner that turns by more than min_turn rounded by an
    arc of radius, tangent to both segments; the other vertices are kept as they are.

    The arc's points are `spacing` metres apart along it, or close enough for a
    chord error of at most `tolerance`. Raises CornerError when an arc does not
    fit: its tangent length R tan(turn / 2) must not exceed half of either
    adjacent segment. With straight_through, a vertex that is kept does not end
    a segment for that rule: an arc may take half the way to the next corner
    (or end), but must not reach past a kept vertex, so that a point where
    another drift starts stays on the centre-line exactly.
    """
    p = np.asarray(points, dtype=float)
    if radius <= 0 or len(p) < 3:
        return p
    if spacing is not None:
        step = spacing / radius
    elif tolerance is not None and tolerance < radius:
        step = 2 * math.acos(max(-1.0, 1 - tolerance / radius))
    else:
        step = math.pi / 8
    seg = np.hypot(*np.diff(p, axis=0).T)
    turns = [0.0]
    for i in range(1, len(p) - 1):
        u, v = (p[i] - p[i - 1]) / seg[i - 1], (p[i + 1] - p[i]) / seg[i]
        turns.append(math.atan2(u[0] * v[1] - u[1] * v[0], float(u @ v)))
    turns.append(0.0)
    corner = np.abs(turns) > min_turn
    corner[[0, -1]] = True  # the ends bound the way beside the first and last arc
    out = [p[0]]
    for i in range(1, len(p) - 1):
        b, turn = p[i], turns[i]
        if not corner[i]:
            out.append(b)
            continue
        lu, lv = float(seg[i - 1]), float(seg[i])
        beside = min(lu, lv)
        if straight_through:
            back = seg[_previous(corner, i) : i].sum()
            ahead = seg[i : _next(corner, i)].sum()
            beside = min(2 * lu, back, 2 * lv, ahead)
        tangent = radius * math.tan(abs(turn) / 2)
        if tangent > beside / 2 + 1e-9:
            raise CornerError(i, b, turn, beside, 2 * tangent)
        u = (b - p[i - 1]) / lu
        start = b - u * tangent
        centre = start + np.array([-u[1], u[0]]) * math.copysign(radius, turn)
        n = max(2, math.ceil(abs(turn) / step) + 1)
        a0 = math.atan2(*(start - centre)[::-1])
        angles = a0 + np.linspace(0.0, turn, n)
        out.extend(centre + radius * np.column_stack([np.cos(angles), np.sin(angles)]))
    out.append(p[-1])
    arr = np.array(out)
    keep = np.concatenate([[True], np.hypot(*np.diff(arr, axis=0).T) > 1e-12])
    return arr[keep]


def _previous(flags: np.ndarray, i: int) -> int:
    """The last index before i where flags is true."""
    return int(np.flatnonzero(flags[:i])[-1])


def _next(flags: np.ndarray, i: int) -> int:
    """The first index after i where flags is true."""
    return i + 1 + int(np.flatnonzero(flags[i + 1 :])[0])


def medial_axis(region: shapely.Geometry, spacing: float | None = None) -> list[np.ndarray]:
    """Centre-lines of a tunnel outline from its medial axis (shapely's Voronoi edges).

    The boundary is sampled every `spacing` metres (default: an eighth of the
    typical passage width, the area over half the perimeter), the Voronoi
    edges that lie inside the region and away from the boundary are merged
    into lines, and spurs (lines with a free end, shorter than the passage
    width) are dropped until none is left.
    """
    width = 2 * region.area / region.boundary.length
    spacing = spacing or width / 8
    pts = shapely.get_coordinates(shapely.segmentize(region.boundary, spacing))
    edges = shapely.get_parts(shapely.voronoi_polygons(shapely.multipoints(pts), only_edges=True))
    inside = edges[shapely.contains(region, edges)]
    keep = inside[shapely.distance(region.boundary, inside) > width / 8]
    parts = _merged(list(keep), spacing)
    while len(parts) > 1:
        ends = np.array([c for g in parts for c in np.asarray(g.coords)[[0, -1]]])
        spurs = []
        for g in parts:
            a, b = np.asarray(g.coords)[[0, -1]]
            free = [int((np.hypot(*(ends - e).T) < 1e-6).sum()) == 1 for e in (a, b)]
            if any(free) and g.length < width:
                spurs.append(g)
        if not spurs:
            break
        parts = _merged([g for g in parts if all(g is not s for s in spurs)], spacing)
    return [np.asarray(shapely.simplify(g, spacing / 4).coords) for g in parts]


def _merged(lines: list, min_length: float) -> list:
    """Lines merged at their degree-2 nodes; pieces shorter than min_length dropped."""
    if not lines:
        return []
    merged = shapely.line_merge(shapely.union_all(lines))
    return [g for g in shapely.get_parts(merged) if g.length > min_length]
