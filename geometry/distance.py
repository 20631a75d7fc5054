"""A lower bound on path length to the goal: shortest chains of cells (a 2-D Dijkstra).

Cells of size `cell` cover a region only (the planning space's, near the
query's candidate routes), so nothing is sized by the mine. Cells are kept
sparse (the region's cells only) and the chains are solved by
delta-stepping in vectorized buckets, so the cost is linear in the area.
Used as a heuristic by the search planners and as the lower bound and
infeasibility proof of the ground truth.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely
import shapely.geometry

from tunnelbench.geometry.shapes import Circle

if TYPE_CHECKING:
    from tunnelbench.geometry.scene import Scene


def inradius(scene: Scene) -> float:
    """Radius of the largest disc about the pose's origin inside the footprint.

    Any pose whose origin lies within this distance of a wall or an obstacle
    overlaps it, at every heading: the basis of the holonomic bound.
    """
    outline = shapely.Polygon(scene.footprint.key_points)
    origin = shapely.Point(0.0, 0.0)
    return float(outline.exterior.distance(origin)) if outline.contains(origin) else 0.0


@dataclass(frozen=True, eq=False)
class DistanceField:
    """Lower bound, in metres, on the length of any collision-free path to the goal.

    A cell is blocked when its whole square lies within the footprint's
    inradius of rock or of an obstacle: no free pose has its origin there.
    The cells are those that may meet a region (the planning space's), so
    the field is the 2-D Dijkstra of the free region eroded by the inradius.

    Why it is admissible: follow a free path of the origin from its point p
    in cell a until it first leaves the block of cells within `hop`
    (Chebyshev) of a. It leaves through the outer side of a free ring cell b
    at offset (di, dj), max(|di|, |dj|) = hop, after at least
    cell * hypot(hop, max(min(|di|, |dj|) - 1, 0)) metres: the weight of
    edge a -> b. Restart from there in b; the last piece reaches the goal
    inside the block of its cell, at least the distance from that square
    to the goal point. So every free path yields a chain of edges whose
    weights sum to at most its length, and the shortest chain (computed
    here) is a lower bound, for every path whose origin stays in the
    region's cells. It is exact on straight runs along the grid's axes,
    within hypot(hop, hop - 1) / (hop sqrt 2) on diagonals, it sees detours
    around obstacles thicker than hop cells, and it is inf, a proof that no
    free path within the region exists, where no chain reaches the goal.

    values: the finite bounds by cell (i, j), cell (i, j) covering
    [x0 + i cell, x0 + (i + 1) cell) x [y0 + j cell, ...); cells: how many
    cells the region has (blocked ones included).
    """

    cell: float
    x0: float
    y0: float
    values: dict[tuple[int, int], float]
    cells: int

    @classmethod
    def build(
        cls,
        scene: Scene,
        region: shapely.Geometry,
        goal: np.ndarray,
        cell: float,
        hop: int,
    ) -> DistanceField:
        """The field from goal (x, y) over the cells that may meet region."""
        x0 = math.floor(region.bounds[0] / cell) * cell
        y0 = math.floor(region.bounds[1] / cell) * cell
        h = cell / 2
        ii, jj = region_cells(region, cell, x0, y0)
        cx = x0 + (ii + 0.5) * cell
        cy = y0 + (jj + 0.5) * cell
        rho = inradius(scene)
        slack = h * math.sqrt(2)  # the farthest a square's point lies from its centre
        inside = shapely.contains_xy(scene.map.region, cx, cy)
        points = shapely.points(cx, cy)
        (at, _), dist = scene.map.wall_tree.query_nearest(
            points, return_distance=True, all_matches=False
        )
        d_wall = np.full(len(cx), np.inf)
        d_wall[at] = dist
        blocked = ~inside & (slack < rho)
        blocked |= inside & (d_wall + slack < rho)
        blocked |= _blocked_by_obstacles(scene, cx, cy, h, rho)
        gi = int((goal[0] - x0) // cell)
        gj = int((goal[1] - y0) // cell)
        init = _goal_start(ii, jj, cx, cy, (gi, gj), goal, h, hop)
        dist = _chains(ii, jj, ~blocked, init, cell, hop)
        return cls(cell, x0, y0, _finite(ii, jj, dist), len(ii))

    @property
    def free_cells(self) -> int:
        """Cells with a finite bound."""
        return len(self.values)

    def __call__(self, x: float, y: float) -> float:
        i = int((x - self.x0) // self.cell)
        j = int((y - self.y0) // self.cell)
        return self.values.get((i, j), math.inf)

    def at(self, xy: np.ndarray) -> np.ndarray:
        """The bound at points (N, 2); inf outside the reached cells."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        i = np.floor((xy[:, 0] - self.x0) / self.cell).astype(np.int64)
        j = np.floor((xy[:, 1] - self.y0) / self.cell).astype(np.int64)
        get = self.values.get
        return np.array([get(k, math.inf) for k in zip(i.tolist(), j.tolist(), strict=True)])


def _blocked_by_obstacles(
    scene: Scene, cx: np.ndarray, cy: np.ndarray, h: float, rho: float
) -> np.ndarray:
    """Cells whose whole square lies within rho of one obstacle.

    A circle by the square's farthest corner from its centre (exact); a box
    or polygon by shapely's distance from the cell's centre plus the half
    diagonal (a square within rho of the shape for sure).
    """
    blocked = np.zeros(len(cx), dtype=bool)
    others = []
    for c in scene.obstacles:
        if isinstance(c, Circle):
            far = np.hypot(np.abs(cx - c.x) + h, np.abs(cy - c.y) + h)
            blocked |= far < c.r + rho
        else:
            others.append(c.geometry)
    if others:
        slack = h * math.sqrt(2)
        tree = shapely.STRtree(others)
        points = shapely.points(cx, cy)
        (idx, _), dist = tree.query_nearest(
            points, max_distance=rho, return_distance=True, all_matches=False
        )
        near = np.zeros(len(cx), dtype=bool)
        near[idx] = dist + slack < rho
        blocked |= near
    return blocked


def _goal_start(
    ii: np.ndarray,
    jj: np.ndarray,
    cx: np.ndarray,
    cy: np.ndarray,
    goal_cell: tuple[int, int],
    goal: np.ndarray,
    h: float,
    hop: int,
) -> np.ndarray:
    """The chains' start values: the distance from each square within hop of the
    goal's cell to the goal point; inf elsewhere."""
    init = np.full(len(ii), np.inf)
    near = (np.abs(ii - goal_cell[0]) <= hop) & (np.abs(jj - goal_cell[1]) <= hop)
    ddx = np.maximum(np.abs(cx[near] - goal[0]) - h, 0.0)
    ddy = np.maximum(np.abs(cy[near] - goal[1]) - h, 0.0)
    init[near] = np.hypot(ddx, ddy)
    return init


def _ring(cell: float, hop: int) -> tuple[list[tuple[int, int]], list[float]]:
    """The ring edges (offsets of Chebyshev length hop) and their weights in metres.

    Ring edges only: the chain argument needs nothing else, and more edges
    could only lower (weaken) the bound.
    """
    ring = [
        (di, dj)
        for di in range(-hop, hop + 1)
        for dj in range(-hop, hop + 1)
        if max(abs(di), abs(dj)) == hop
    ]
    weights = [cell * math.hypot(hop, max(min(abs(a), abs(b)) - 1, 0)) for a, b in ring]
    return ring, weights


def _chains(
    ii: np.ndarray, jj: np.ndarray, free: np.ndarray, init: np.ndarray, cell: float, hop: int
) -> np.ndarray:
    """Shortest-chain values over the free cells (inf where blocked or unreached).

    Delta-stepping with buckets of width cell x hop, the lightest edge: the
    cells of one bucket cannot improve one another, so each bucket is final
    once relaxed, in one vectorized step over all its cells and ring edges.
    A cell that rounding puts back into the current bucket is relaxed again,
    so the result is the least fixpoint d(v) = min(init(v), d(u) + w(u, v)),
    the same as any label-correcting order.
    """
    dist = np.full(len(ii), np.inf)
    idx = np.flatnonzero(free)
    if not len(idx):
        return dist
    ring, weights = _ring(cell, hop)
    i0, j0 = ii[idx].min() - hop - 1, jj[idx].min() - hop - 1
    width = int(jj[idx].max() - j0) + hop + 2
    key = (ii[idx] - i0) * width + (jj[idx] - j0)
    order = np.argsort(key)
    sorted_key = key[order]
    shift = np.array([di * width + dj for di, dj in ring], dtype=np.int64)
    w = np.array(weights)
    d = init[idx].astype(float)
    delta = cell * hop
    buckets: dict[int, list[np.ndarray]] = {}
    _file(buckets, np.flatnonzero(np.isfinite(d)), d, delta)
    while buckets:
        b = min(buckets)
        nodes = np.unique(np.concatenate(buckets.pop(b)))
        nodes = nodes[np.floor(d[nodes] / delta) <= b]
        if not len(nodes):
            continue
        want = (key[nodes][:, None] + shift[None, :]).ravel()
        pos = np.minimum(np.searchsorted(sorted_key, want), len(sorted_key) - 1)
        hit = sorted_key[pos] == want
        target = order[pos[hit]]
        cand = (d[nodes][:, None] + w[None, :]).ravel()[hit]
        better = cand < d[target]
        if better.any():
            target = target[better]
            np.minimum.at(d, target, cand[better])
            _file(buckets, np.unique(target), d, delta)
    dist[idx] = d
    return dist


def _file(buckets: dict[int, list[np.ndarray]], nodes: np.ndarray, d: np.ndarray, delta: float):
    """Put nodes into the buckets of their current values."""
    if not len(nodes):
        return
    b = np.floor(d[nodes] / delta).astype(np.int64)
    order = np.argsort(b, kind="stable")
    b, nodes = b[order], nodes[order]
    cuts = np.flatnonzero(np.diff(b)) + 1
    for part, k in zip(np.split(nodes, cuts), b[np.concatenate([[0], cuts])], strict=True):
        buckets.setdefault(int(k), []).append(part)


def _finite(ii: np.ndarray, jj: np.ndarray, dist: np.ndarray) -> dict[tuple[int, int], float]:
    ok = np.isfinite(dist)
    return dict(
        zip(zip(ii[ok].tolist(), jj[ok].tolist(), strict=True), dist[ok].tolist(), strict=True)
    )


def region_cells(
    region: shapely.Geometry, cell: float, x0: float, y0: float
) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j) of the cells whose squares may meet region (their centres lie
    within half a diagonal of it).

    The region's bounding box is cut into tiles of _TILE_M; only the tiles
    that meet the region are enumerated, so the work is linear in the
    region's area, not its bounding box's.
    """
    h = cell / 2
    grown = region.buffer(h * math.sqrt(2) * (1 + 1e-9))
    shapely.prepare(grown)
    bx0, by0, bx1, by1 = grown.bounds
    tx = np.arange(math.floor(bx0 / _TILE_M), math.floor(bx1 / _TILE_M) + 1)
    ty = np.arange(math.floor(by0 / _TILE_M), math.floor(by1 / _TILE_M) + 1)
    gx, gy = np.meshgrid(tx, ty, indexing="ij")
    tiles = shapely.box(gx * _TILE_M, gy * _TILE_M, (gx + 1) * _TILE_M, (gy + 1) * _TILE_M)
    hit = shapely.intersects(grown, tiles.ravel())
    keys = []
    for ti, tj in zip(gx.ravel()[hit].tolist(), gy.ravel()[hit].tolist(), strict=True):
        lo_x, lo_y = ti * _TILE_M, tj * _TILE_M
        i = np.arange(math.floor((lo_x - x0) / cell), math.ceil((lo_x + _TILE_M - x0) / cell))
        j = np.arange(math.floor((lo_y - y0) / cell), math.ceil((lo_y + _TILE_M - y0) / cell))
        ci, cj = np.meshgrid(i, j, indexing="ij")
        ci, cj = ci.ravel(), cj.ravel()
        cx, cy = x0 + (ci + 0.5) * cell, y0 + (cj + 0.5) * cell
        mine = (cx >= lo_x) & (cx < lo_x + _TILE_M) & (cy >= lo_y) & (cy < lo_y + _TILE_M)
        keep = mine & shapely.contains_xy(grown, cx, cy)
        keys.append(np.column_stack([ci[keep], cj[keep]]))
    if not keys:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    cells = np.unique(np.concatenate(keys), axis=0)
    return cells[:, 0], cells[:, 1]


# The region's bounding box is cut into square tiles of this side (m) to find its cells.
_TILE_M = 20.0


# ----- the Euclidean geodesic: a lower bound on length for the ground truth --------------
def eroded_free_region(scene: Scene, clip: shapely.Geometry | None = None) -> shapely.Geometry:
    """Where a free pose's origin may lie: the tunnel's free region (within clip),
    without the obstacles, eroded by the footprint's inradius.

    Every free pose has its origin at least the inradius from rock and from
    every obstacle (the footprint holds that disc about its origin). The
    shapes are polygons whose arcs are inscribed in the true circles, so the
    region computed here contains the true one: bounds derived from it stay
    lower bounds.
    """
    region = scene.map.region if clip is None else shapely.intersection(scene.map.region, clip)
    if scene.obstacles:
        region = shapely.difference(
            region, shapely.union_all([o.geometry for o in scene.obstacles])
        )
    return shapely.make_valid(region.buffer(-inradius(scene), quad_segs=4))


def _reflex_vertices(region: shapely.Geometry) -> np.ndarray:
    """The vertices (K, 2) where the region's boundary turns away from the region
    (its interior angle exceeds 180 degrees): the only points where a shortest
    path inside it can bend."""
    out = []
    for poly in shapely.get_parts(region):
        if not isinstance(poly, shapely.Polygon) or poly.is_empty:
            continue
        poly = shapely.geometry.polygon.orient(poly, sign=1.0)
        for ring in (poly.exterior, *poly.interiors):
            p = np.asarray(ring.coords)[:-1]
            if len(p) < 3:
                continue
            a, b = p - np.roll(p, 1, axis=0), np.roll(p, -1, axis=0) - p
            turn = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            out.append(p[turn < 0])  # the region lies left of the ring: a right turn
    return np.concatenate(out) if out else np.zeros((0, 2))


def geodesic_length(
    region: shapely.Geometry, a: np.ndarray, b: np.ndarray, upper: float = math.inf
) -> float:
    """The length of the shortest path from point a to point b inside region (closed);
    inf when none exists, or when every path is longer than upper.

    A shortest path in a polygon is straight between reflex vertices, so it is
    found by A* over the visibility graph of those vertices, expanding lazily
    (a vertex's sight lines are tested, in one batched shapely call, only when
    it is popped). Sight lines are tested against the region grown by 1e-6 m,
    so a rounding error can only shorten the result: it stays a lower bound on
    the length of any path inside region.
    """
    a, b = np.asarray(a, dtype=float)[:2], np.asarray(b, dtype=float)[:2]
    grown = region.buffer(_SIGHT_SLACK_M)
    shapely.prepare(grown)
    if not (shapely.covers(grown, shapely.Point(a)) and shapely.covers(grown, shapely.Point(b))):
        return math.inf
    if shapely.covers(grown, shapely.LineString([a, b])):
        return float(np.hypot(*(b - a)))
    verts = _reflex_vertices(region)
    keep = np.hypot(*(verts - a).T) + np.hypot(*(verts - b).T) <= upper
    nodes = np.vstack([verts[keep], b[None, :]])
    target = len(nodes) - 1
    h = np.hypot(*(nodes - b).T)
    g = np.full(len(nodes), math.inf)
    done = np.zeros(len(nodes), dtype=bool)
    heap: list[tuple[float, int]] = []

    def relax(origin: np.ndarray, g0: float) -> None:
        todo = np.flatnonzero(~done)
        if not len(todo):
            return
        d = np.hypot(*(nodes[todo] - origin).T)
        better = g0 + d < g[todo]
        todo, d = todo[better], d[better]
        if not len(todo):
            return
        lines = shapely.linestrings(
            np.stack([np.repeat(origin[None, :], len(todo), axis=0), nodes[todo]], axis=1)
        )
        seen = shapely.covers(grown, lines)
        for k, dk in zip(todo[seen].tolist(), d[seen].tolist(), strict=True):
            if g0 + dk < g[k]:
                g[k] = g0 + dk
                heapq.heappush(heap, (g[k] + h[k], k))

    relax(a, 0.0)
    while heap:
        f, k = heapq.heappop(heap)
        if done[k] or f > g[k] + h[k] + 1e-12:
            continue
        if f > upper:
            return math.inf
        if k == target:
            return float(g[k])
        done[k] = True
        relax(nodes[k], float(g[k]))
    return math.inf


# Sight lines are tested against the region grown by this much (m).
_SIGHT_SLACK_M = 1e-6
