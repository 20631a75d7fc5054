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
- Local sets in CSR form: the segments near the points of group u are
  idx[off[u]:off[u + 1]], and group[n] is the group of point or pose n.
- obstacles: kind (O,) int8 (CIRCLE, POLYGON or BOX), circle (O, 3) as
  (x, y, r), frame (O, 6) of a box as (x, y, sin, cos, half length, half
  width) about its axis, and each polygon's or box's closed ring as
  ring_xy[ring_off[o]:ring_off[o + 1]].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

CIRCLE = 0
POLYGON = 1
BOX = 2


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
def _signed_wall_distance(px, py, walls, corner, idx, lo, hi):
    """Distance of a point to the walls idx[lo:hi], negative past them (np.inf: none).

    The sign comes from the nearest segment: the side of its line when the
    foot is inside it, the kind of corner when the foot is an end (points
    nearest a convex corner lie in the rock, nearest a reflex one in the free
    region). Segments as near as the nearest (to 1e-9) that disagree
    are the two sides of a zero-width crack of rock: the point is free."""
    best = np.inf  # squared
    sign = 1.0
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
        best = min(best, d)
    return sign * math.sqrt(best)


@njit(cache=True)
def signed_wall_distance(points, group, walls, corner, off, idx):
    """Signed distance of points (P, 2) to their group's walls (np.inf: no wall)."""
    out = np.empty(len(points))
    for n in range(len(points)):
        u = group[n]
        out[n] = _signed_wall_distance(
            points[n, 0], points[n, 1], walls, corner, idx, off[u], off[u + 1]
        )
    return out


@njit(cache=True, inline="always")
def _place(pose, body, out):
    """Body points (V, 2), (forward, left), at a pose (x, y, theta): into out (V, 2)."""
    s, c = math.sin(pose[2]), math.cos(pose[2])
    for v in range(len(body)):
        a, b = body[v, 0], body[v, 1]
        out[v, 0] = pose[0] - a * s - b * c
        out[v, 1] = pose[1] + a * c - b * s


@njit(cache=True)
def outline_wall_gap(poses, body, group, walls, corner, off, idx):
    """Per pose, the outline's distance to its group's walls, or minus the depth
    of the deepest vertex past them when the outline meets a wall or the origin
    lies in the rock.

    poses: (N, 3); body: (V, 2) outline vertices in the body frame (the ring
    closes from the last to the first). Returns (N,), np.inf where no wall is near.
    """
    n_vert = len(body)
    ring = np.empty((n_vert, 2))
    out = np.empty(len(poses))
    for n in range(len(poses)):
        _place(poses[n], body, ring)
        u = group[n]
        lo, hi = off[u], off[u + 1]
        # Vertices to segments: distance, and how deep the deepest one is.
        best = np.inf
        depth = 0.0
        for v in range(n_vert):
            d = _signed_wall_distance(ring[v, 0], ring[v, 1], walls, corner, idx, lo, hi)
            best = min(best, abs(d))
            depth = max(depth, -d)
        deep = depth > 0.0 or best == 0.0
        if not deep:
            origin = _signed_wall_distance(poses[n, 0], poses[n, 1], walls, corner, idx, lo, hi)
            deep = origin < 0.0
        best2 = best * best  # squared, in the segment pass
        if not deep:
            # Segment ends to edges, and crossings, for segments near the outline's box.
            x0, y0 = ring[:, 0].min(), ring[:, 1].min()
            x1, y1 = ring[:, 0].max(), ring[:, 1].max()
            for k in range(lo, hi):
                s = idx[k]
                ax, ay, bx, by = walls[s, 0], walls[s, 1], walls[s, 2], walls[s, 3]
                gx = max(min(ax, bx) - x1, x0 - max(ax, bx), 0.0)
                gy = max(min(ay, by) - y1, y0 - max(ay, by), 0.0)
                if gx * gx + gy * gy >= best2:
                    continue
                for v in range(n_vert):
                    w = v + 1 if v + 1 < n_vert else 0
                    cx, cy, dx, dy = ring[v, 0], ring[v, 1], ring[w, 0], ring[w, 1]
                    if _segments_meet(ax, ay, bx, by, cx, cy, dx, dy):
                        deep = True
                        break
                    best2 = min(best2, _point_segment(ax, ay, cx, cy, dx, dy)[0])
                    best2 = min(best2, _point_segment(bx, by, cx, cy, dx, dy)[0])
                if deep:
                    break
        out[n] = -depth if deep else min(best, math.sqrt(best2))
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
    poses, body, group, off, idx, kind, circle, frame, ring_xy, ring_off, cap
):  # fmt: skip
    """Per pose, the smallest distance of its outline (a curve, not an area) to
    its group's obstacles' rims: r - R for a circle's centre at distance r, 0
    when it meets or lies inside a polygon or box. Exact where it is at most
    cap; an obstacle whose box is farther than cap from the outline's box is
    skipped (np.inf where none is left)."""
    n_vert = len(body)
    ring = np.empty((n_vert, 2))
    out = np.full(len(poses), np.inf)
    for n in range(len(poses)):
        u = group[n]
        if off[u] == off[u + 1]:
            continue
        _place(poses[n], body, ring)
        x0, y0 = ring[:, 0].min(), ring[:, 1].min()
        x1, y1 = ring[:, 0].max(), ring[:, 1].max()
        best = np.inf
        for k in range(off[u], off[u + 1]):
            o = idx[k]
            lo, hi = ring_off[o], ring_off[o + 1]
            if kind[o] == CIRCLE:
                cx, cy, r = circle[o, 0], circle[o, 1], circle[o, 2]
                ox0, oy0, ox1, oy1 = cx - r, cy - r, cx + r, cy + r
            else:
                ox0, oy0 = ring_xy[lo:hi, 0].min(), ring_xy[lo:hi, 1].min()
                ox1, oy1 = ring_xy[lo:hi, 0].max(), ring_xy[lo:hi, 1].max()
            gx = max(ox0 - x1, x0 - ox1, 0.0)
            gy = max(oy0 - y1, y0 - oy1, 0.0)
            if math.sqrt(gx * gx + gy * gy) > min(cap, best):
                continue
            if kind[o] == CIRCLE:
                d2 = np.inf
                for v in range(n_vert):
                    w = v + 1 if v + 1 < n_vert else 0
                    d = _point_segment(cx, cy, ring[v, 0], ring[v, 1], ring[w, 0], ring[w, 1])[0]
                    d2 = min(d2, d)
                best = min(best, math.sqrt(d2) - r)
                continue
            if _in_ring(ring[0, 0], ring[0, 1], ring_xy, lo, hi):
                best = min(best, 0.0)
                continue
            d2 = np.inf
            for v in range(n_vert):
                w = v + 1 if v + 1 < n_vert else 0
                cx, cy, dx, dy = ring[v, 0], ring[v, 1], ring[w, 0], ring[w, 1]
                for j in range(lo, hi - 1):
                    ax, ay = ring_xy[j, 0], ring_xy[j, 1]
                    bx, by = ring_xy[j + 1, 0], ring_xy[j + 1, 1]
                    if _segments_meet(ax, ay, bx, by, cx, cy, dx, dy):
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
        _place(poses[pose[t]], body[lo:hi], ring[:k])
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
        return math.sqrt(dx * dx + dy * dy) - circle[o, 2]
    if kind[o] == BOX:
        x, y, s, c = frame[o, 0], frame[o, 1], frame[o, 2], frame[o, 3]
        dx, dy = px - x, py - y
        along = abs(-dx * s + dy * c) - frame[o, 4]
        across = abs(-dx * c - dy * s) - frame[o, 5]
        if along <= 0.0 and across <= 0.0:
            return max(along, across)
        along, across = max(along, 0.0), max(across, 0.0)
        return math.sqrt(along * along + across * across)
    lo, hi = ring_off[o], ring_off[o + 1]
    d = _ring_distance(px, py, ring_xy, lo, hi)
    return -d if _in_ring(px, py, ring_xy, lo, hi) else d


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


@njit(cache=True, inline="always")
def _edge_steps(pose, edges, counts, g, x0, y0, pad, steps):
    """Fixed-point node coordinates of each edge's first sample and their step
    per sample: steps (E, 4) as (u0, v0, du, dv), int64 with _FIXED fraction
    bits, node (i, j) of sample k being ((u0 + k du) >> _FIXED, ...) + pad.
    False when a sample's node would lie below the index (u or v < 0)."""
    s, c = math.sin(pose[2]), math.cos(pose[2])
    for e in range(len(edges)):
        a0, b0, a1, b1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        u0 = (pose[0] - a0 * s - b0 * c - x0) / g + 0.5 + pad
        v0 = (pose[1] + a0 * c - b0 * s - y0) / g + 0.5 + pad
        u1 = (pose[0] - a1 * s - b1 * c - x0) / g + 0.5 + pad
        v1 = (pose[1] + a1 * c - b1 * s - y0) / g + 0.5 + pad
        if min(u0, v0, u1, v1) < 0.0:
            return False
        m = counts[e]
        steps[e, 0] = np.int64(u0 * _ONE)
        steps[e, 1] = np.int64(v0 * _ONE)
        steps[e, 2] = np.int64(round((u1 - u0) / m * _ONE))
        steps[e, 3] = np.int64(round((v1 - v0) / m * _ONE))
    return True


@njit(cache=True)
def grid_max(poses, order, edges, counts, g, x0, y0, pad, shift, index, values):
    """Algorithm 1's lookup: per pose, the largest grid value at the nodes
    nearest to its outline samples.

    edges: (E, 4) body-frame edges (a0, b0, a1, b1) around the outline;
    counts: (E,) samples per edge, at t = k / counts[e] from its start (as
    Footprint.sample_outline places them). Node (i, j) of a grid of spacing
    g and origin (x0, y0), shifted by pad, lies in block (i >> shift, j >>
    shift), whose slot in values (S, 2**shift, 2**shift) is index[bi, bj].
    np.nan where a block is missing or off the index. Poses are visited in
    the given order (poses that lie close together one after another keep
    the blocks they share in the cache).

    Samples are stepped along each edge in fixed point, which equals placing
    each one from the body frame except within ~1e-9 m of a node midpoint.
    """
    mask = (1 << shift) - 1
    ni, nj = index.shape
    flat = values.reshape(-1)
    size = 1 << (2 * shift)
    steps = np.empty((len(edges), 4), dtype=np.int64)
    out = np.empty(len(poses))
    for n in order:
        best = -np.inf
        if not _edge_steps(poses[n], edges, counts, g, x0, y0, pad, steps):
            out[n] = np.nan
            continue
        for e in range(len(edges)):
            u, v, du, dv = steps[e, 0], steps[e, 1], steps[e, 2], steps[e, 3]
            block = -1
            base = 0
            for _ in range(counts[e]):
                i, j = u >> _FIXED, v >> _FIXED
                u += du
                v += dv
                bi, bj = i >> shift, j >> shift
                key = bi * nj + bj
                if key != block:
                    if bi >= ni or bj >= nj or index[bi, bj] < 0:
                        best = np.nan
                        break
                    block = key
                    base = index[bi, bj] * size
                best = max(best, flat[base + ((i & mask) << shift) + (j & mask)])
            if np.isnan(best):
                break
        out[n] = best
    return out
