"""Compiled loops behind the predictor's distance queries (numba).

The predictor asks, per pose, for the smallest distance between the
footprint's outline and the walls or obstacles near it, and (Algorithm 1) for
the largest grid value over a few hundred outline samples. numpy would have
to build (poses x edges x segments) arrays for the first and cannot stop
early; a compiled loop over each pose's own few segments can. The exact
clearance uses one of them too: a convex piece's distance to a disc, which
FCL's GJK can overestimate. Every distance here is exact in floating point
(no sampling) and is checked against shapely in tests/test_kernels.py and
tests/test_exact.py.

Data layout, shared by the functions:
- walls: (K, 4) segments (x0, y0, x1, y1), the free region on their left, and
  corner: (K, 2) int8, the kind of corner at each segment's start and end
  (+1 convex: the wall turns left there, -1 reflex, 0 straight or open).
- Local sets, per tile of the plane (group[n] is the tile of point or pose
  n), in CSR form. Walls come in chunks of consecutive segments, each with
  its bounding box: tile u holds chunks tile_chunks[u]:tile_chunks[u + 1],
  chunk c the segments idx[cseg[c]:cseg[c + 1]] and the box cbox[c] (x0, y0,
  x1, y1). A chunk whose box lies farther than the best answer so far is
  skipped, so a tile of a densely drawn outline (many short segments) costs
  what its segments near the query cost. Obstacles: idx[off[u]:off[u + 1]].
- obstacles: kind (O,) int8 (CIRCLE, POLYGON or BOX), circle (O, 3) as
  (x, y, r), frame (O, 6) of a box as (x, y, sin, cos, half length, half
  width) about its axis, and each polygon's or box's closed ring as
  ring_xy[ring_off[o]:ring_off[o + 1]], with its bounding box obox (O, 4).

A note on numba: an inlined helper that takes arrays and leaves a loop by
`break` or an early `return` makes numba count references to those arrays
on every call (two atomic operations per array, which cost more than the
geometry here). The helpers below therefore take scalars, or leave their
loops through the loop condition; the kernels' inner loops do the same.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

CIRCLE = 0
POLYGON = 1
BOX = 2
EMPTY_KEY = np.iinfo(np.int64).min  # a free slot of the tile table


@njit(cache=True, inline="always")
def _slot(key, bits):
    """Home slot of a key in a table of 2**bits slots (Fibonacci hashing)."""
    h = np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)
    return np.int64(h >> np.uint64(64 - bits))


@njit(cache=True)
def tile_ids(xy, tile, keys, ids, bits, key_out, id_out):
    """The tile (i, j) = floor(xy / tile) of each point, packed as
    key = (i << 32) + j into key_out, and its id from the open-addressing
    table (keys, ids) of 2**bits slots into id_out (-1: not built yet)."""
    mask = (1 << bits) - 1
    for n in range(len(xy)):
        key = (np.int64(math.floor(xy[n, 0] / tile)) << 32) + np.int64(math.floor(xy[n, 1] / tile))
        key_out[n] = key
        s = _slot(key, bits)
        found = -1
        while keys[s] != EMPTY_KEY:
            if keys[s] == key:
                found = ids[s]
                break
            s = (s + 1) & mask
        id_out[n] = found


@njit(cache=True)
def tile_insert(keys, ids, bits, new_keys, new_ids):
    """Add keys (not yet present) and their ids to the table (keys, ids)."""
    mask = (1 << bits) - 1
    for n in range(len(new_keys)):
        s = _slot(new_keys[n], bits)
        while keys[s] != EMPTY_KEY:
            s = (s + 1) & mask
        keys[s] = new_keys[n]
        ids[s] = new_ids[n]


@njit(cache=True, inline="always")
def _point_segment(px, py, ax, ay, bx, by):
    """Squared distance of a point to a segment, and the foot's parameter t in [0, 1]."""
    dx, dy = bx - ax, by - ay
    ll = dx * dx + dy * dy
    t = 0.0
    if ll > 0.0:
        t = ((px - ax) * dx + (py - ay) * dy) / ll
        t = min(max(t, 0.0), 1.0)
    ex, ey = px - (ax + t * dx), py - (ay + t * dy)
    return ex * ex + ey * ey, t


@njit(cache=True, inline="always")
def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True, inline="always")
def _segments_meet(ax, ay, bx, by, cx, cy, dx, dy):
    """True when segments ab and cd cross properly. (Touching is found by the
    endpoint distances, which are then 0.)"""
    d1 = _orient(ax, ay, bx, by, cx, cy)
    d2 = _orient(ax, ay, bx, by, dx, dy)
    d3 = _orient(cx, cy, dx, dy, ax, ay)
    d4 = _orient(cx, cy, dx, dy, bx, by)
    return ((d1 > 0.0 and d2 < 0.0) or (d1 < 0.0 and d2 > 0.0)) and (
        (d3 > 0.0 and d4 < 0.0) or (d3 < 0.0 and d4 > 0.0)
    )


@njit(cache=True, inline="always")
def _box_gap2(ax0, ay0, ax1, ay1, bx0, by0, bx1, by1):
    """Squared gap between two axis-aligned boxes (0 when they overlap)."""
    gx = max(bx0 - ax1, ax0 - bx1, 0.0)
    gy = max(by0 - ay1, ay0 - by1, 0.0)
    return gx * gx + gy * gy


@njit(cache=True, inline="always")
def _nearest_box(qx, qy, cbox, clo, chi):
    """The chunk of clo..chi-1 whose box is nearest (qx, qy) (-1: none)."""
    first = -1
    near = np.inf
    for c in range(clo, chi):
        g2 = _box_gap2(qx, qy, qx, qy, cbox[c, 0], cbox[c, 1], cbox[c, 2], cbox[c, 3])
        if g2 < near:
            first, near = c, g2
    return first


@njit(cache=True, inline="always")
def _place(x, y, theta, body, out):
    """Body points (V, 2), (forward, left), at the pose (x, y, theta): into out (V, 2)."""
    s, c = math.sin(theta), math.cos(theta)
    for v in range(len(body)):
        a, b = body[v, 0], body[v, 1]
        out[v, 0] = x - a * s - b * c
        out[v, 1] = y + a * c - b * s


@njit(cache=True)
def piece_boxes(poses, body, ptr, idx, out):
    """Axis-aligned boxes of the footprint's convex pieces at each pose: piece p owns
    the body points (forward, left) body[idx[ptr[p]:ptr[p + 1]]]; out (N, P, 4) gets
    (x0, y0, x1, y1). The exact checker's broad phase."""
    for n in range(len(poses)):
        x, y, theta = poses[n, 0], poses[n, 1], poses[n, 2]
        s, c = math.sin(theta), math.cos(theta)
        for p in range(len(ptr) - 1):
            x0, y0, x1, y1 = math.inf, math.inf, -math.inf, -math.inf
            for m in range(ptr[p], ptr[p + 1]):
                a, b = body[idx[m], 0], body[idx[m], 1]
                wx = x - a * s - b * c
                wy = y + a * c - b * s
                x0, x1 = min(x0, wx), max(x1, wx)
                y0, y1 = min(y0, wy), max(y1, wy)
            out[n, p, 0], out[n, p, 1], out[n, p, 2], out[n, p, 3] = x0, y0, x1, y1


@njit(cache=True, inline="always")
def _scan_signed(px, py, walls, corner, idx, lo, hi, best, sign, nearest):
    """Fold the walls idx[lo:hi] into the nearest squared distance best, its
    sign and the nearest segment.

    The sign comes from the nearest segment: the side of its line when the
    foot is inside it, the kind of corner when the foot is an end (points
    nearest a convex corner lie in the rock, nearest a reflex one in the free
    region). Segments as near as the nearest (to 1e-9) that disagree
    are the two sides of a zero-width crack of rock: the point is free."""
    for k in range(lo, hi):
        s = idx[k]
        ax, ay, bx, by = walls[s, 0], walls[s, 1], walls[s, 2], walls[s, 3]
        d, t = _point_segment(px, py, ax, ay, bx, by)
        if d > best * (1.0 + 1e-9):
            continue
        kind = 0
        if t <= 0.0:
            kind = corner[s, 0]
        elif t >= 1.0:
            kind = corner[s, 1]
        if kind == 0:
            side = 1.0 if _orient(ax, ay, bx, by, px, py) > 0.0 else -1.0
        else:
            side = -1.0 if kind > 0 else 1.0
        if d < best * (1.0 - 1e-9):
            sign = side
        else:  # as near as the best: only a crack of rock, free on both sides, disagrees
            sign = max(sign, side)
        if d < best:
            nearest = s
        best = min(best, d)
    return best, sign, nearest


@njit(cache=True)
def signed_wall_distance(points, group, walls, corner, tile_chunks, cseg, cbox, idx, nearest_out):
    """Signed distance of points (P, 2) to their tile's walls, negative past
    them (np.inf: no wall), and the nearest segment of each into nearest_out
    (P,) (-1: none). The chunk whose box is nearest is scanned first;
    a chunk whose box is farther than the nearest segment so far cannot hold
    a nearer one."""
    out = np.empty(len(points))
    for n in range(len(points)):
        qx, qy = points[n, 0], points[n, 1]
        u = group[n]
        clo, chi = tile_chunks[u], tile_chunks[u + 1]
        first = _nearest_box(qx, qy, cbox, clo, chi)
        best, sign, nearest = np.inf, 1.0, -1
        for r in range(chi - clo):  # first, then the others in order
            c = first if r == 0 else clo + r - (1 if clo + r <= first else 0)
            g2 = _box_gap2(qx, qy, qx, qy, cbox[c, 0], cbox[c, 1], cbox[c, 2], cbox[c, 3])
            if g2 <= best * (1.0 + 1e-9):
                best, sign, nearest = _scan_signed(
                    qx, qy, walls, corner, idx, cseg[c], cseg[c + 1], best, sign, nearest
                )
        out[n] = sign * math.sqrt(best)
        nearest_out[n] = nearest
    return out


@njit(cache=True)
def outline_wall_gap(
    poses, order, body, group, walls, corner, tile_chunks, cseg, cbox, idx, cap, cell_xy, cell_size,
    cell_side, cell_flag, inner, cell_near,
):  # fmt: skip
    """Per pose, the outline's distance to its tile's walls, held at cap[tile]
    when it is farther; or minus the depth of the deepest vertex past the
    walls when the outline meets a wall or the origin lies in the rock.

    poses: (N, 3), visited in the given order; body: (V, 2) outline vertices
    in the body frame (the ring closes from the last to the first). Returns (N,).

    Each tile carries a grid of cell_side x cell_side square cells of side
    cell_size, lower corner cell_xy[u], that covers every point its poses'
    outlines can reach: cell_flag[u * cell_side**2 + i * cell_side + j] says
    whether cell (i, j) lies wholly in the free region (+1) or in the rock
    (-1), or neither (0). The tile itself is the inner x inner cells from
    (cell_side - inner) / 2 on, and cell_near[(u * inner + i) * inner + j]
    names a wall near its cell (i, j) (-1: none). Then:
    1. the origin's side is its cell's, else its signed distance (the
       nearest chunk by box first, chunks farther than the best so far
       skipped), which also names a wall near it; a vertex in a rock cell
       puts the outline past a wall;
    2. the gap, from every pair of a wall segment and an outline edge whose
       boxes lie nearer than the best pair so far (first bounded by the
       vertices' distance to the wall near the origin; a chunk is skipped
       when its box is that far from every edge's box, and a segment is
       tested only against the edges near its chunk), or the first crossing;
    3. past a wall, the signed distance of each vertex not in a free cell.
    So the cost follows the walls near the outline, not every wall of the tile.
    """
    n_vert = len(body)
    ring = np.empty((n_vert, 2))
    ebox = np.empty((n_vert, 4))
    flag = np.empty(n_vert, dtype=np.int64)
    near_edges = np.empty(n_vert, dtype=np.int64)
    out = np.empty(len(poses))
    area = cell_side * cell_side
    rim = (cell_side - inner) // 2
    for n in order:
        px, py = poses[n, 0], poses[n, 1]
        u = group[n]
        clo, chi = tile_chunks[u], tile_chunks[u + 1]
        gx, gy = cell_xy[u, 0], cell_xy[u, 1]
        sn, cs = math.sin(poses[n, 2]), math.cos(poses[n, 2])
        x0, y0, x1, y1 = px, py, px, py
        deep = False
        for v in range(n_vert):
            a, b = body[v, 0], body[v, 1]
            ax, ay = px - a * sn - b * cs, py + a * cs - b * sn
            ring[v, 0], ring[v, 1] = ax, ay
            x0, x1 = min(x0, ax), max(x1, ax)
            y0, y1 = min(y0, ay), max(y1, ay)
            i, j = math.floor((ax - gx) / cell_size), math.floor((ay - gy) / cell_size)
            flag[v] = 0
            if 0 <= i < cell_side and 0 <= j < cell_side:
                flag[v] = cell_flag[u * area + i * cell_side + j]
            deep = deep or flag[v] < 0
        for v in range(n_vert):
            w = v + 1 if v + 1 < n_vert else 0
            ebox[v, 0], ebox[v, 1] = min(ring[v, 0], ring[w, 0]), min(ring[v, 1], ring[w, 1])
            ebox[v, 2], ebox[v, 3] = max(ring[v, 0], ring[w, 0]), max(ring[v, 1], ring[w, 1])
        cap2 = cap[u] * cap[u]
        best2 = cap2
        depth = 0.0
        # Point q = 0 is the origin, q = v + 1 the vertex v (measured past a wall only).
        for q in range(n_vert + 1):
            qx, qy = (px, py) if q == 0 else (ring[q - 1, 0], ring[q - 1, 1])
            d = np.inf
            nearest = -1
            side = 0
            if q == 0:
                i = min(max(int((qx - gx) / cell_size) - rim, 0), inner - 1)
                j = min(max(int((qy - gy) / cell_size) - rim, 0), inner - 1)
                side = cell_flag[u * area + (i + rim) * cell_side + j + rim]
                nearest = cell_near[(u * inner + i) * inner + j]
                d = float(side)  # only its side is needed
            if (q == 0 and side == 0) or (q > 0 and deep and flag[q - 1] <= 0):
                # The signed distance of point q: the nearest chunk by box first.
                first = _nearest_box(qx, qy, cbox, clo, chi)
                best, sign = np.inf, 1.0
                for r in range(chi - clo):  # first, then the others in order
                    c = first if r == 0 else clo + r - (1 if clo + r <= first else 0)
                    g2 = _box_gap2(qx, qy, qx, qy, cbox[c, 0], cbox[c, 1], cbox[c, 2], cbox[c, 3])
                    if g2 > best * (1.0 + 1e-9):
                        continue
                    best, sign, nearest = _scan_signed(
                        qx, qy, walls, corner, idx, cseg[c], cseg[c + 1], best, sign, nearest
                    )
                d = sign * math.sqrt(best)
            if q > 0:
                depth = max(depth, -d)
                continue
            deep = deep or d < 0.0
            if not deep and nearest >= 0:
                # A first bound: the vertices' distance to a wall near the origin.
                ax, ay = walls[nearest, 0], walls[nearest, 1]
                bx, by = walls[nearest, 2], walls[nearest, 3]
                for v in range(n_vert):
                    best2 = min(best2, _point_segment(ring[v, 0], ring[v, 1], ax, ay, bx, by)[0])
                c = clo
                while c < chi and not deep:
                    cx0, cy0, cx1, cy1 = cbox[c, 0], cbox[c, 1], cbox[c, 2], cbox[c, 3]
                    c += 1
                    if _box_gap2(x0, y0, x1, y1, cx0, cy0, cx1, cy1) >= best2:
                        continue
                    m = 0  # the edges near this chunk
                    for v in range(n_vert):
                        g2 = _box_gap2(
                            cx0, cy0, cx1, cy1, ebox[v, 0], ebox[v, 1], ebox[v, 2], ebox[v, 3]
                        )
                        if g2 < best2:
                            near_edges[m] = v
                            m += 1
                    k = cseg[c - 1] if m > 0 else cseg[c]
                    while k < cseg[c] and not deep:
                        s = idx[k]
                        k += 1
                        ax, ay, bx, by = walls[s, 0], walls[s, 1], walls[s, 2], walls[s, 3]
                        sx0, sy0, sx1, sy1 = min(ax, bx), min(ay, by), max(ax, bx), max(ay, by)
                        if _box_gap2(sx0, sy0, sx1, sy1, x0, y0, x1, y1) >= best2:
                            continue
                        e = 0
                        while e < m and not deep:
                            v = near_edges[e]
                            e += 1
                            g2 = _box_gap2(
                                sx0, sy0, sx1, sy1, ebox[v, 0], ebox[v, 1], ebox[v, 2], ebox[v, 3]
                            )
                            if g2 < best2:
                                w = v + 1 if v + 1 < n_vert else 0
                                cx, cy, dx, dy = ring[v, 0], ring[v, 1], ring[w, 0], ring[w, 1]
                                if g2 == 0.0 and _segments_meet(ax, ay, bx, by, cx, cy, dx, dy):
                                    best2 = 0.0
                                else:  # the segment's end is the next one's start
                                    best2 = min(best2, _point_segment(ax, ay, cx, cy, dx, dy)[0])
                                    best2 = min(best2, _point_segment(cx, cy, ax, ay, bx, by)[0])
                                    if k == cseg[c]:  # the chunk's last segment
                                        best2 = min(
                                            best2, _point_segment(bx, by, cx, cy, dx, dy)[0]
                                        )
                                deep = best2 == 0.0
            if not deep:
                break
        if deep:
            out[n] = -depth
        else:
            out[n] = math.sqrt(best2) if best2 < cap2 else cap[u]
    return out


@njit(cache=True, inline="always")
def _in_ring(px, py, ring, lo, hi):
    """Even-odd test of a point against the closed ring ring[lo:hi]."""
    inside = False
    for k in range(lo, hi - 1):
        ax, ay, bx, by = ring[k, 0], ring[k, 1], ring[k + 1, 0], ring[k + 1, 1]
        if (ay > py) != (by > py):
            x = ax + (py - ay) * (bx - ax) / (by - ay)
            if px < x:
                inside = not inside
    return inside


@njit(cache=True, inline="always")
def _ring_distance(px, py, ring, lo, hi):
    best = np.inf
    for k in range(lo, hi - 1):
        d = _point_segment(px, py, ring[k, 0], ring[k, 1], ring[k + 1, 0], ring[k + 1, 1])[0]
        best = min(best, d)
    return math.sqrt(best)


@njit(cache=True)
def outline_obstacle_gap(
    poses, order, body, group, off, idx, kind, circle, frame, ring_xy, ring_off, obox, cap
):  # fmt: skip
    """Per pose, the smallest distance of its outline (a curve, not an area) to
    its group's obstacles' rims: r - R for a circle's centre at distance r, 0
    when it meets or lies inside a polygon or box. Exact where it is at most
    cap; an obstacle whose box is farther than that from the outline's box,
    or a pair of a rim side and an outline edge whose boxes are, is skipped
    (np.inf where none is left). Poses are visited in the given order."""
    n_vert = len(body)
    ring = np.empty((n_vert, 2))
    ebox = np.empty((n_vert, 4))
    out = np.full(len(poses), np.inf)
    for n in order:
        u = group[n]
        if off[u] == off[u + 1]:
            continue
        _place(poses[n, 0], poses[n, 1], poses[n, 2], body, ring)
        x0, y0, x1, y1 = ring[0, 0], ring[0, 1], ring[0, 0], ring[0, 1]
        for v in range(n_vert):
            w = v + 1 if v + 1 < n_vert else 0
            ebox[v, 0], ebox[v, 1] = min(ring[v, 0], ring[w, 0]), min(ring[v, 1], ring[w, 1])
            ebox[v, 2], ebox[v, 3] = max(ring[v, 0], ring[w, 0]), max(ring[v, 1], ring[w, 1])
            x0, x1 = min(x0, ring[v, 0]), max(x1, ring[v, 0])
            y0, y1 = min(y0, ring[v, 1]), max(y1, ring[v, 1])
        best = np.inf
        for k in range(off[u], off[u + 1]):
            o = idx[k]
            lo, hi = ring_off[o], ring_off[o + 1]
            bound = min(cap, best)
            bound2 = bound * bound
            if _box_gap2(x0, y0, x1, y1, obox[o, 0], obox[o, 1], obox[o, 2], obox[o, 3]) > bound2:
                continue
            if kind[o] == CIRCLE:
                cx, cy, r = circle[o, 0], circle[o, 1], circle[o, 2]
                d2 = np.inf
                for v in range(n_vert):
                    w = v + 1 if v + 1 < n_vert else 0
                    d = _point_segment(cx, cy, ring[v, 0], ring[v, 1], ring[w, 0], ring[w, 1])[0]
                    d2 = min(d2, d)
                best = min(best, math.sqrt(d2) - r)
            elif _in_ring(ring[0, 0], ring[0, 1], ring_xy, lo, hi):
                best = 0.0
            else:
                # Pairs of a rim side and an edge whose boxes lie within the
                # bound (a side just past it still counts, so that a gap at
                # the bound itself is found), or a crossing.
                d2 = (bound * (1.0 + 1e-9)) ** 2 if bound < np.inf else np.inf
                for j in range(lo, hi - 1):
                    ax, ay = ring_xy[j, 0], ring_xy[j, 1]
                    bx, by = ring_xy[j + 1, 0], ring_xy[j + 1, 1]
                    sx0, sy0, sx1, sy1 = min(ax, bx), min(ay, by), max(ax, bx), max(ay, by)
                    if _box_gap2(sx0, sy0, sx1, sy1, x0, y0, x1, y1) > d2:
                        continue
                    for v in range(n_vert):
                        g2 = _box_gap2(
                            sx0, sy0, sx1, sy1, ebox[v, 0], ebox[v, 1], ebox[v, 2], ebox[v, 3]
                        )
                        if g2 > d2:
                            continue
                        w = v + 1 if v + 1 < n_vert else 0
                        cx, cy, dx, dy = ring[v, 0], ring[v, 1], ring[w, 0], ring[w, 1]
                        if g2 == 0.0 and _segments_meet(ax, ay, bx, by, cx, cy, dx, dy):
                            d2 = 0.0
                        d2 = min(d2, _point_segment(ax, ay, cx, cy, dx, dy)[0])
                        d2 = min(d2, _point_segment(cx, cy, ax, ay, bx, by)[0])
                best = min(best, math.sqrt(d2))
        out[n] = best
    return out


@njit(cache=True)
def convex_disc_gap(poses, pose, piece, disc, body, body_off, xyr):
    """Per (pose, piece, disc) triple, the signed distance from a convex piece
    of the footprint to a disc: the centre's distance to the piece less the
    radius, the centre's depth inside the piece counting as negative.

    body[body_off[k]:body_off[k + 1]] are piece k's vertices in the body frame
    (either orientation); xyr (D, 3) the discs."""
    out = np.empty(len(pose))
    ring = np.empty((body.shape[0], 2))
    for t in range(len(pose)):
        lo, hi = body_off[piece[t]], body_off[piece[t] + 1]
        k = hi - lo
        p = pose[t]
        sn, cs = math.sin(poses[p, 2]), math.cos(poses[p, 2])
        for v in range(k):
            a, b = body[lo + v, 0], body[lo + v, 1]
            ring[v, 0] = poses[p, 0] - a * sn - b * cs
            ring[v, 1] = poses[p, 1] + a * cs - b * sn
        cx, cy, r = xyr[disc[t], 0], xyr[disc[t], 1], xyr[disc[t], 2]
        best = np.inf
        left = right = 0
        for v in range(k):
            w = v + 1 if v + 1 < k else 0
            ax, ay, bx, by = ring[v, 0], ring[v, 1], ring[w, 0], ring[w, 1]
            best = min(best, _point_segment(cx, cy, ax, ay, bx, by)[0])
            side = _orient(ax, ay, bx, by, cx, cy)
            left += side > 0.0
            right += side < 0.0
        d = math.sqrt(best)
        out[t] = (-d if left == k or right == k else d) - r
    return out


@njit(cache=True, inline="always")
def _point_obstacle_gap(px, py, o, kind, circle, frame, ring_xy, ring_off):
    """Distance of a point to an obstacle's rim, negative inside. (math.hypot
    would cost ~30 ns here, more than the rest: sqrt of the squares instead.)"""
    if kind[o] == CIRCLE:
        dx, dy = px - circle[o, 0], py - circle[o, 1]
        gap = math.sqrt(dx * dx + dy * dy) - circle[o, 2]
    elif kind[o] == BOX:
        x, y, s, c = frame[o, 0], frame[o, 1], frame[o, 2], frame[o, 3]
        dx, dy = px - x, py - y
        along = abs(-dx * s + dy * c) - frame[o, 4]
        across = abs(-dx * c - dy * s) - frame[o, 5]
        if along <= 0.0 and across <= 0.0:
            gap = max(along, across)
        else:
            along, across = max(along, 0.0), max(across, 0.0)
            gap = math.sqrt(along * along + across * across)
    else:
        lo, hi = ring_off[o], ring_off[o + 1]
        gap = _ring_distance(px, py, ring_xy, lo, hi)
        if _in_ring(px, py, ring_xy, lo, hi):
            gap = -gap
    return gap


@njit(cache=True)
def points_obstacle_gap(points, group, off, idx, kind, circle, frame, ring_xy, ring_off):
    """Per point (P, 2), the smallest signed gap to its group's obstacles' rims
    (np.inf: none near)."""
    out = np.full(len(points), np.inf)
    for n in range(len(points)):
        u = group[n]
        for k in range(off[u], off[u + 1]):
            gap = _point_obstacle_gap(
                points[n, 0], points[n, 1], idx[k], kind, circle, frame, ring_xy, ring_off
            )
            out[n] = min(out[n], gap)
    return out


_FIXED = 32  # fraction bits of the fixed-point node coordinates
_ONE = float(1 << _FIXED)


@njit(cache=True)
def grid_max(poses, order, edges, counts, g, x0, y0, pad, shift, index, values, radius, bound):
    """Algorithm 1's lookup: per pose, the largest grid value at the nodes
    nearest to its outline samples.

    edges: (E, 4) body-frame edges (a0, b0, a1, b1) round the outline, each
    ending where the next begins; counts: (E,) samples per edge, at t = k /
    counts[e] from its start (as Footprint.sample_outline places them). Node
    (i, j) of a grid of spacing g and origin (x0, y0), shifted by pad, lies in
    block (i >> shift, j >> shift), whose slot in values (S, 4**shift) is
    index[bi, bj] (row-major in the block); bound (S, 4**shift) holds at each
    node at least the largest value within radius nodes of it along both axes.
    np.nan where a block is missing or off the index. Poses are visited in the
    given order (poses that lie close together one after another keep the
    blocks they share in the cache).

    The vertices (each edge's first sample) are read first; then each edge is
    stepped in runs of samples that lie within radius nodes of the run's
    middle sample along both axes: a run whose middle node's bound cannot beat
    the largest value so far is skipped. Samples are stepped in fixed point
    (_FIXED fraction bits), which equals placing each one from the body frame
    except within ~1e-9 m of a node midpoint.
    """
    mask = (1 << shift) - 1
    ni, nj = index.shape
    n_edge = len(edges)
    inv_g = 1.0 / g
    us = np.empty(n_edge, dtype=np.int64)  # each edge's first sample, in fixed point
    vs = np.empty(n_edge, dtype=np.int64)
    uf = np.empty(n_edge)  # and in node units
    vf = np.empty(n_edge)
    out = np.empty(len(poses))
    for n in order:
        px, py = poses[n, 0], poses[n, 1]
        sn, cs = math.sin(poses[n, 2]), math.cos(poses[n, 2])
        ok = True
        best = -np.inf
        block = -1  # the last block read, and its slot
        slot = 0
        for e in range(n_edge):  # the vertices
            a, b = edges[e, 0], edges[e, 1]
            uf[e] = (px - a * sn - b * cs - x0) * inv_g + 0.5 + pad
            vf[e] = (py + a * cs - b * sn - y0) * inv_g + 0.5 + pad
            ok = ok and uf[e] >= 0.0 and vf[e] >= 0.0
            us[e] = np.int64(uf[e] * _ONE) if ok else 0
            vs[e] = np.int64(vf[e] * _ONE) if ok else 0
            i, j = us[e] >> _FIXED, vs[e] >> _FIXED
            bi, bj = i >> shift, j >> shift
            ok = ok and bi < ni and bj < nj and index[bi, bj] >= 0
            if ok:
                best = max(best, values[index[bi, bj], ((i & mask) << shift) + (j & mask)])
        e = 0
        while ok and e < n_edge:
            f = e + 1 if e + 1 < n_edge else 0
            m = counts[e]
            u, v = us[e], vs[e]
            du = np.int64(round((uf[f] - uf[e]) / m * _ONE))
            dv = np.int64(round((vf[f] - vf[e]) / m * _ONE))
            # Samples h steps either side of the middle one lie within radius nodes of it.
            half = ((radius - 1) << _FIXED) // max(abs(du), abs(dv), 1)
            e += 1
            k = 0
            while ok and k < m:
                r = min(2 * half + 1, m - k)
                k += r
                mid = (r - 1) // 2
                i, j = (u + mid * du) >> _FIXED, (v + mid * dv) >> _FIXED
                bi, bj = i >> shift, j >> shift
                if bi * nj + bj != block:
                    ok = bi < ni and bj < nj and index[bi, bj] >= 0
                    block = bi * nj + bj
                    slot = index[bi, bj] if ok else 0
                if not ok or bound[slot, ((i & mask) << shift) + (j & mask)] <= best:
                    u += r * du
                    v += r * dv
                    continue
                t = 0
                while ok and t < r:
                    i, j = u >> _FIXED, v >> _FIXED
                    u += du
                    v += dv
                    t += 1
                    bi, bj = i >> shift, j >> shift
                    if bi * nj + bj != block:
                        ok = bi < ni and bj < nj and index[bi, bj] >= 0
                        block = bi * nj + bj
                        slot = index[bi, bj] if ok else 0
                    if ok:
                        best = max(best, values[slot, ((i & mask) << shift) + (j & mask)])
        out[n] = best if ok else np.nan
    return out
