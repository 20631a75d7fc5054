"""lattice-tracked: a resolution-complete x-y-theta state lattice for tracked machines.

The classic planner of tracked and differential-drive machines (SBPL's
x-y-theta lattice, as in ROS navigation), used here as the suite's measuring
stick: on its lattice it finds the cheapest path, or proves that there is
none.

- **States** are world poses on a lattice of the planning space
  (problem.space): points i, j of a square grid of `cell` metres anchored at
  the start's position, and `headings` directions. The directions are those
  of short integer vectors (the 8-fold symmetric set nearest to uniform), so
  a straight drive along a heading ends on a lattice point without slip.
- **Motion primitives** come from the scenario's motion model and are data,
  one set per start heading (SBPL keeps them in a file per robot): straight
  drives forwards (doubling lengths up to `long_straight_wb`), backwards where
  `reverse` allows; arcs of radius >= min_turn_radius that turn by one or a
  few heading steps and end on a lattice state (a straight piece and an arc,
  solved so that the end lies on the lattice, after SBPL's genmprim_unicycle);
  pivots in place by 1, 2, 4 ... heading steps where `pivot` allows. Each
  costs its length, plus `pivot_weight_wb` x W_b metres per radian pivoted,
  plus `reverse_weight` per metre driven backwards. The search is generic.
- **Motion checks.** A primitive's swept outline is rasterised once per
  heading: the lattice-sized cells it may meet, each with a 64-bit mask of the
  fine cells (cell / `fine`) it may meet and of those it surely meets. Rock as
  the certifier sees it (outside the tunnel's region, the wall slabs of
  space.wall_solids, the obstacles) is read the same way: per lattice-sized
  cell, masks of its fine cells that are not surely free and that are surely
  rock. A primitive whose sweep meets only free fine cells is free (the
  footprint at the start state is free, and an outline that never meets rock
  keeps it free); one whose outline surely enters rock is blocked; any other is
  certified by the one certifier (space.certify, exact), lazily, when it
  reaches the top of the open list. Each lattice state's own verdicts (in the
  region, in a junction, its local axis) are the space's, read at the lattice
  point; along a primitive the heading rule and the region come from a raster
  of lattice cells (whole cell inside the region, whole cell in a junction, or
  the heading interval of every axis segment that can be nearest to a point of
  the cell), falling back to space.rule_ok where it cannot tell. The returned
  path is certified once more as a whole; a motion the certifier rejects there
  (a raster that disagreed with it) is banned and the search runs again.
- **Start and goal** are joined exactly: the lattice is anchored at the start,
  which pivots onto a lattice heading; lattice states near the goal join it by
  a pivot-drive-pivot (space.turn_drive_turn) or a straight piece and an arc
  (the only joins where pivots are not allowed), each certified exactly.
- **Heuristic:** the largest of space.distance_field (a 2-D lower bound on
  length), a lattice bound (the shortest chain of primitive displacements,
  weighted by their chords, through lattice points with room for the
  footprint's inscribed disc, to the goal's joins: admissible and consistent
  on this lattice, and far tighter than the distance field on diagonal runs)
  and the heading change still needed times the cheapest cost of turning a
  radian. It is admissible, so with weight 1 the search is optimal on the
  lattice.
- **Search:** ARA*: weighted A* at `weight`, then lower by `weight_step` down
  to 1, reusing the search; with weight 1 states are reopened, so the last
  iteration is A* with an admissible heuristic. Each improvement of the
  solution is recorded (stats["improvements"]: (seconds since plan() began,
  cost)). An empty open list is a proof that no path exists on the lattice:
  status failed; a spent time or expansion budget without a path: timeout.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numba import njit

from tunnelbench.geometry.footprint import Footprint
from tunnelbench.geometry.kernels import _point_segment
from tunnelbench.geometry.metrics import densify
from tunnelbench.geometry.motion import MotionModel, count_cusps, motion_problems, segments, wrap
from tunnelbench.geometry.shapes import Circle
from tunnelbench.planners.base import (
    Deadline,
    Planner,
    PlanResult,
    Problem,
    check_start_goal,
)
from tunnelbench.planners.status import Status

__all__ = ["LatticeTracked", "PrimitiveSet", "lattice_headings"]

# Collision raster values of a fine cell, and masks of a cell's fine cells.
FREE, UNSURE, ROCK = 0, 1, 2
_ALL, _NONE = np.uint64(0xFFFFFFFFFFFFFFFF), np.uint64(0)
# Rule raster flags.
_INSIDE, _JUNCTION, _TWO_WAY, _AXIS = 1, 2, 4, 8
# ... and of its centre, a lattice point: in the region, in a junction, two-way axis
_C_INSIDE, _C_JUNCTION, _C_TWO_WAY = 16, 32, 64
_C_ROOM = 128  # ... and the footprint's inscribed disc about it may be clear of rock
# What the expansion kernel says of a primitive.
_OK, _CHECK, _BLOCKED, _RULE = 0, 1, 2, 4
_TILE_SHIFT = 6  # tiles of 64 x 64 cells
_BLOCK = 4  # swept cells are skipped in blocks of 4 x 4 clear of rock
_TILE = 1 << _TILE_SHIFT
# A state is one int: ((i + _OFF) * _SPAN + (j + _OFF)) * _KMAX + k.
_OFF, _SPAN, _KMAX = 1 << 20, 1 << 21, 128
_MARGIN_WB = 0.0005  # a free raster cell keeps this share of W_b from rock
_ARC_STEP_SLIP = 0.75  # arcs are sampled with heading steps of 2 x this x max_slip
_MAX_ARC_STEP = math.radians(3.0)


# ----- the lattice's headings -------------------------------------------------------------
def lattice_headings(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The n headings of the lattice: integer direction vectors (n, 2) and their
    headings theta (n,) in [0, 2 pi), theta = 0 along +y, counter-clockwise.

    n is a multiple of 8: in each octant the vectors (p, q), p <= p_max, whose
    angles come nearest to uniform steps; the set is symmetric under quarter
    turns and mirroring, so a straight drive along a heading ends on the lattice.
    """
    per = n // 8
    steps = [j * (math.pi / 4) / per for j in range(per + 1)]
    p_max = max(2, math.ceil(1.0 / math.tan(steps[1])) + 1)
    cands = [(p, q) for p in range(1, p_max + 1) for q in range(p + 1) if math.gcd(p, q) == 1]
    octant = []
    for target in steps:
        best = min(cands, key=lambda pq: (abs(math.atan2(pq[1], pq[0]) - target), pq[0]))
        octant.append(best)
    if len(set(octant)) != len(octant):
        raise ValueError(f"{n} headings: the octant's directions coincide")
    vecs = set()
    for p, q in octant:
        for a, b in ((p, q), (q, p)):
            for sx in (1, -1):
                for sy in (1, -1):
                    vecs.add((sx * a, sy * b))
    arr = np.array(sorted(vecs), dtype=np.int64)
    theta = np.mod(np.arctan2(-arr[:, 0], arr[:, 1]), 2 * math.pi)
    order = np.argsort(theta)
    arr, theta = arr[order], theta[order]
    if len(arr) != n:
        raise ValueError(f"{n} headings: the symmetric set has {len(arr)} directions")
    return arr, theta


def _fwd(theta: float) -> np.ndarray:
    return np.array([-math.sin(theta), math.cos(theta)])


def _left(theta: float) -> np.ndarray:
    return np.array([-math.cos(theta), -math.sin(theta)])


def arc_poses(pose: np.ndarray, signed_radius: float, turn: float, max_step: float) -> np.ndarray:
    """Poses along an arc from pose that turns the heading by `turn` (rad) about the
    centre signed_radius to the machine's left (negative: to its right); chords of at
    most max_step of heading. Forwards when signed_radius and turn share a sign."""
    n = max(1, math.ceil(abs(turn) / max_step - 1e-12))
    phi = np.linspace(0.0, turn, n + 1)
    centre = pose[:2] + signed_radius * _left(pose[2])
    th = pose[2] + phi
    xy = centre[None, :] - signed_radius * np.column_stack([-np.cos(th), -np.sin(th)])
    return np.column_stack([xy, th])


def solve_turn(
    start: np.ndarray, theta_end: float, ends: np.ndarray, line_first: bool
) -> tuple[np.ndarray, np.ndarray, float]:
    """A straight piece and an arc from start (x, y, theta) to each end point (M, 2)
    with heading theta_end: (signed line length l, signed radius s) per end, and the
    signed turn. The end is start + l f + s (left(theta) - left(theta_end)), with f the
    forward unit vector of the line's heading (start's when line_first, else the
    end's). Forwards: l >= 0 and s turn > 0; backwards: l <= 0 and s turn < 0."""
    turn = float(wrap(theta_end - start[2]))
    f = _fwd(start[2] if line_first else theta_end)
    d = _left(start[2]) - _left(theta_end)
    m = np.column_stack([f, d])
    rel = np.asarray(ends, dtype=float) - start[None, :2]
    sol = np.linalg.solve(m, rel.T).T
    return sol[:, 0], sol[:, 1], turn


def turn_poses(
    start: np.ndarray,
    theta_end: float,
    line: float,
    signed_radius: float,
    line_first: bool,
    max_step: float,
) -> np.ndarray:
    """The poses of a straight-and-arc motion found by solve_turn."""
    turn = float(wrap(theta_end - start[2]))
    out = [start[None, :]]
    pose = start
    if line_first and abs(line) > 1e-12:
        pose = np.array([*(pose[:2] + line * _fwd(pose[2])), pose[2]])
        out.append(pose[None, :])
    arc = arc_poses(pose, signed_radius, turn, max_step)
    out.append(arc[1:])
    pose = arc[-1]
    if not line_first and abs(line) > 1e-12:
        out.append(np.array([[*(pose[:2] + line * _fwd(pose[2])), pose[2]]]))
    return np.concatenate(out)


# ----- compiled rasterisation -------------------------------------------------------------
@njit(cache=True, inline="always")
def _in_triangle(px, py, ax, ay, bx, by, cx, cy):
    d1 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
    d2 = (cx - bx) * (py - by) - (cy - by) * (px - bx)
    d3 = (ax - cx) * (py - cy) - (ay - cy) * (px - cx)
    neg = d1 < 0.0 or d2 < 0.0 or d3 < 0.0
    pos = d1 > 0.0 or d2 > 0.0 or d3 > 0.0
    return not (neg and pos)


@njit(cache=True)
def _sweep_mask(dense, pad, ring, rho, piece, u0, v0, nu, nv):
    """Cells (u, v) of size rho, mask[u - u0, v - v0], that the outline ring (V, 2)
    may meet while the pose moves from dense[p] to dense[p + 1] (linear interpolation):
    bit 1 where the cell's centre lies within pad[p] of the convex hull of the four
    end positions of a piece of an edge (pieces at most `piece` long; a piece sweeps
    inside that hull, up to half the step's movement where the pose turns); bit 2
    where an outline sample (every rho) of a dense pose lies in the cell."""
    mask = np.zeros((nu, nv), dtype=np.uint8)
    nring = ring.shape[0]
    qx = np.empty(4)
    qy = np.empty(4)
    for p in range(dense.shape[0]):
        x, y, th = dense[p, 0], dense[p, 1], dense[p, 2]
        s, c = math.sin(th), math.cos(th)
        for e in range(nring):
            a0, b0 = ring[e, 0], ring[e, 1]
            a1, b1 = ring[(e + 1) % nring, 0], ring[(e + 1) % nring, 1]
            px0, py0 = x - a0 * s - b0 * c, y + a0 * c - b0 * s
            px1, py1 = x - a1 * s - b1 * c, y + a1 * c - b1 * s
            n = max(1, math.ceil(math.hypot(px1 - px0, py1 - py0) / rho))
            for q in range(n + 1):
                fx = px0 + (px1 - px0) * q / n
                fy = py0 + (py1 - py0) * q / n
                mu, mv = math.floor(fx / rho) - u0, math.floor(fy / rho) - v0
                if 0 <= mu < nu and 0 <= mv < nv:
                    mask[mu, mv] |= 2
    for p in range(dense.shape[0] - 1):
        xa, ya, ta = dense[p, 0], dense[p, 1], dense[p, 2]
        xb, yb, tb = dense[p + 1, 0], dense[p + 1, 1], dense[p + 1, 2]
        sa, ca, sb, cb = math.sin(ta), math.cos(ta), math.sin(tb), math.cos(tb)
        r = pad[p]
        r2 = r * r
        for e in range(nring):
            ea, eb = ring[e], ring[(e + 1) % nring]
            m = max(1, math.ceil(math.hypot(eb[0] - ea[0], eb[1] - ea[1]) / piece))
            for w in range(m):
                a0 = ea[0] + (eb[0] - ea[0]) * w / m
                b0 = ea[1] + (eb[1] - ea[1]) * w / m
                a1 = ea[0] + (eb[0] - ea[0]) * (w + 1) / m
                b1 = ea[1] + (eb[1] - ea[1]) * (w + 1) / m
                qx[0], qy[0] = xa - a0 * sa - b0 * ca, ya + a0 * ca - b0 * sa
                qx[1], qy[1] = xa - a1 * sa - b1 * ca, ya + a1 * ca - b1 * sa
                qx[2], qy[2] = xb - a1 * sb - b1 * cb, yb + a1 * cb - b1 * sb
                qx[3], qy[3] = xb - a0 * sb - b0 * cb, yb + a0 * cb - b0 * sb
                _mark_hull(mask, qx, qy, r, r2, rho, u0, v0, nu, nv)
    return mask


@njit(cache=True)
def _mark_hull(mask, qx, qy, r, r2, rho, u0, v0, nu, nv):
    """Set bit 1 of the cells whose centres lie within r of the hull of four points."""
    ulo = math.floor((qx.min() - r) / rho) - u0
    uhi = math.floor((qx.max() + r) / rho) - u0
    vlo = math.floor((qy.min() - r) / rho) - v0
    vhi = math.floor((qy.max() + r) / rho) - v0
    for mu in range(max(ulo, 0), min(uhi, nu - 1) + 1):
        cx = (mu + u0 + 0.5) * rho
        for mv in range(max(vlo, 0), min(vhi, nv - 1) + 1):
            if mask[mu, mv] & 1:
                continue
            cy = (mv + v0 + 0.5) * rho
            hit = False
            for t in range(4):
                if _in_triangle(
                    cx, cy, qx[(t + 1) % 4], qy[(t + 1) % 4], qx[(t + 2) % 4],
                    qy[(t + 2) % 4], qx[(t + 3) % 4], qy[(t + 3) % 4],
                ):  # fmt: skip
                    hit = True
                    break
            if not hit:
                for t in range(4):
                    for w in range(t + 1, 4):
                        if _point_segment(cx, cy, qx[t], qy[t], qx[w], qy[w])[0] <= r2:
                            hit = True
                            break
                    if hit:
                        break
            if hit:
                mask[mu, mv] |= 1


@njit(cache=True)
def _fill_inside(edges, x0, y0, rho, nx, ny, out):
    """Set out[u, v] = 1 where the centre (x0 + (u + .5) rho, y0 + (v + .5) rho) lies
    inside the rings edges (E, 4) by the even-odd rule (a scanline fill)."""
    ylo = y0 + 0.5 * rho
    yhi = y0 + (ny - 0.5) * rho
    sel = np.empty(edges.shape[0], dtype=np.int64)
    m = 0
    for e in range(edges.shape[0]):
        a, b = edges[e, 1], edges[e, 3]
        if max(a, b) >= ylo and min(a, b) <= yhi:
            sel[m] = e
            m += 1
    xs = np.empty(max(m, 1))
    for v in range(ny):
        yc = y0 + (v + 0.5) * rho
        n = 0
        for q in range(m):
            e = sel[q]
            ya, yb = edges[e, 1], edges[e, 3]
            if (ya <= yc) != (yb <= yc):
                t = (yc - ya) / (yb - ya)
                xs[n] = edges[e, 0] + t * (edges[e, 2] - edges[e, 0])
                n += 1
        xs[:n].sort()
        for p in range(0, n - 1, 2):
            ua = math.ceil((xs[p] - x0) / rho - 0.5)
            ub = math.ceil((xs[p + 1] - x0) / rho - 0.5)
            ua, ub = max(ua, 0), min(ub, nx)
            for u in range(ua, ub):
                out[u, v] = 1


@njit(cache=True)
def _axis_intervals(cx, cy, segs, heading, two_way, slack, axis, spread, flags):
    """Per cell centre: the heading interval (centre, half-width) of every axis segment
    within slack of the nearest one, reduced modulo pi where all are two-way; flags get
    _TWO_WAY and _AXIS set where an interval was found."""
    dist = np.empty(segs.shape[0])
    for n in range(cx.shape[0]):
        px, py = cx[n], cy[n]
        best = np.inf
        for s in range(segs.shape[0]):
            dist[s] = math.sqrt(
                _point_segment(px, py, segs[s, 0], segs[s, 1], segs[s, 2], segs[s, 3])[0]
            )
            best = min(best, dist[s])
        if segs.shape[0] == 0:
            continue
        both = True
        for s in range(segs.shape[0]):
            if dist[s] <= best + slack and not two_way[s]:
                both = False
        period = math.pi if both else 2 * math.pi
        ref = np.nan
        lo, hi = 0.0, 0.0
        for s in range(segs.shape[0]):
            if dist[s] > best + slack:
                continue
            if ref != ref:
                ref = heading[s]
                continue
            off = (heading[s] - ref + period / 2) % period - period / 2
            lo, hi = min(lo, off), max(hi, off)
        axis[n] = ref + (lo + hi) / 2
        spread[n] = (hi - lo) / 2
        flags[n] |= _AXIS | (_TWO_WAY if both else 0)


@njit(cache=True, inline="always")
def _slot(dirs, meta, gi, gj):
    """The slot of the tile holding cell (gi, gj) of a raster, -1 if it has none."""
    ti = (gi >> meta[2]) - meta[0]
    tj = (gj >> meta[2]) - meta[1]
    if ti < 0 or tj < 0 or ti >= dirs.shape[0] or tj >= dirs.shape[1]:
        return -1
    return dirs[ti, tj]


@njit(cache=True)
def _block_tile(dirs, notfree, meta, gi0, gj0, out):
    """out[u, v] = 1 where any cell of the _BLOCK x _BLOCK block from cell
    (gi0 + u, gj0 + v) is not clear of rock (or has no tile)."""
    m = meta[3]
    for u in range(out.shape[0]):
        for v in range(out.shape[1]):
            hit = 0
            for a in range(_BLOCK):
                for b in range(_BLOCK):
                    gi, gj = gi0 + u + a, gj0 + v + b
                    slot = _slot(dirs, meta, gi, gj)
                    if slot < 0 or notfree[slot, gi & m, gj & m] != _NONE:
                        hit = 1
            out[u, v] = hit


@njit(cache=True)
def _successors(
    i, j, k, lo, hi, pint, pflt, head, ublocks, ucells, pblocks, entry, swept, must, origin,
    fdir, fnotfree, frock, fmeta, bdir, fblock,
    rdir, rflags, raxis, rspread, rcentre, rbound, rmeta,
    hdir, hdata, hmeta, hgeo, headings, goal_theta, turn_cost, theta_max,
    s_notfree, s_rock, s_clear,
    out_state, out_cost, out_h, out_status, out_prim,
):  # fmt: skip
    """Classify the primitives lo..hi of heading k from lattice point (i, j): each
    successor's state, cost, heuristic, status (_OK; _CHECK: for the exact certifier;
    | _RULE where the rule raster cannot tell) and primitive; blocked and unreachable
    ones are left out. A swept cell is clear where none of the fine cells the sweep
    touches is unsure or rock; the motion is blocked where an outline point surely
    lies in rock. The heading's swept cells are read once, into the scratch arrays
    s_*; blocks clear of rock are not read at all. Returns the number written."""
    fm = fmeta[3]
    for b in range(head[k], head[k + 1]):
        slot = _slot(bdir, fmeta, i + _BLOCK * ublocks[b, 0], j + _BLOCK * ublocks[b, 1])
        bi, bj = (i + _BLOCK * ublocks[b, 0]) & fm, (j + _BLOCK * ublocks[b, 1]) & fm
        if slot >= 0 and fblock[slot, bi, bj] == 0:
            s_clear[b] = 1
            continue
        s_clear[b] = 0
        for c in range(ublocks[b, 2], ublocks[b, 3]):
            gi, gj = i + ucells[c, 0], j + ucells[c, 1]
            slot = _slot(fdir, fmeta, gi, gj)
            if slot < 0:
                s_notfree[c] = _ALL
                s_rock[c] = _NONE
            else:
                s_notfree[c] = fnotfree[slot, gi & fm, gj & fm]
                s_rock[c] = frock[slot, gi & fm, gj & fm]
    rm, hm = rmeta[3], hmeta[3]
    n = 0
    for p in range(lo, hi):
        ti, tj, tk = i + pint[p, 1], j + pint[p, 2], pint[p, 0]
        # the heuristic first: an unreachable successor needs nothing else
        hi_ = math.floor((hgeo[3] + ti * hgeo[5] - hgeo[0]) / hgeo[2])
        hj_ = math.floor((hgeo[4] + tj * hgeo[5] - hgeo[1]) / hgeo[2])
        slot = _slot(hdir, hmeta, hi_, hj_)
        if slot < 0:
            continue
        h = float(hdata[slot, hi_ & hm, hj_ & hm])
        if not h < np.inf:
            continue
        dth = abs((goal_theta - headings[tk] + math.pi) % (2 * math.pi) - math.pi)
        h = max(h, turn_cost * dth)
        # the successor itself must lie in the region and keep the heading rule
        slot = _slot(rdir, rmeta, ti, tj)
        if slot < 0:
            continue
        fl = rflags[slot, ti & rm, tj & rm]
        if not fl & _C_INSIDE:
            continue
        bound = rbound[slot, ti & rm, tj & rm]
        if not bound < np.inf:
            continue
        h = max(h, bound)
        if not fl & _C_JUNCTION:
            a = rcentre[slot, ti & rm, tj & rm]
            off = abs((headings[tk] - a + math.pi) % (2 * math.pi) - math.pi)
            if fl & _C_TWO_WAY:
                back = abs((headings[tk] - a) % (2 * math.pi) - math.pi)
                off = min(off, back)
            if off > theta_max + 1e-9:
                continue
        status = _OK
        for q in range(pint[p, 3], pint[p, 4]):
            if s_clear[pblocks[q, 0]]:
                continue
            for e in range(pblocks[q, 1], pblocks[q, 2]):
                c = entry[e]
                if s_notfree[c] & swept[e] == _NONE:
                    continue
                if s_rock[c] & must[e] != _NONE:
                    status = _BLOCKED
                    break
                status = _CHECK
            if status == _BLOCKED:
                break
        if status == _BLOCKED:
            continue
        mid, half = pflt[p, 1], pflt[p, 2]
        for o in range(pint[p, 5], pint[p, 6]):
            gi, gj = i + origin[o, 0], j + origin[o, 1]
            slot = _slot(rdir, rmeta, gi, gj)
            fl = rflags[slot, gi & rm, gj & rm] if slot >= 0 else 0
            if not fl & _INSIDE:
                status |= _RULE
                break
            if fl & _JUNCTION:
                continue
            if not fl & _AXIS:
                status |= _RULE
                break
            a = raxis[slot, gi & rm, gj & rm]
            w = rspread[slot, gi & rm, gj & rm]
            period = math.pi if fl & _TWO_WAY else 2 * math.pi
            off = abs((mid - a + period / 2) % period - period / 2)
            if off + half + w > theta_max - 1e-6:
                status |= _RULE
                break
        out_state[n] = ((ti + _OFF) * _SPAN + (tj + _OFF)) * _KMAX + tk
        out_cost[n] = pflt[p, 0]
        out_h[n] = h
        out_status[n] = status
        out_prim[n] = p
        n += 1
    return n


# ----- the motion primitives: data per start heading ---------------------------------------
@dataclass(frozen=True, eq=False)
class PrimitiveSet:
    """The lattice's motion primitives, one set per start heading (SBPL's primitive file).

    Per primitive p (sorted by start heading; heading k's are lo[k]..lo[k + 1]):
    pint[p] = (end heading, di, dj, swept cells lo/hi, origin cells lo/hi);
    pflt[p] = (cost, mid heading, half heading spread); kind[p] = 0 straight,
    1 arc, 2 pivot; direction[p] = +1, -1 or 0; length_m, reverse_m, pivot_rad;
    poses[pose_lo[p]:pose_lo[p + 1]], the motion's poses from the lattice point
    (x, y relative, theta absolute), linear interpolation between them.
    Swept cells are of the lattice's size, cell (u, v) covering [u cell, (u + 1)
    cell) x [v cell, (v + 1) cell) from the start point. Those of heading k's
    primitives are pooled: ucells, grouped in blocks of _BLOCK x _BLOCK cells,
    ublocks[head[k]:head[k + 1]] = (block u, block v, ucells lo, hi). Primitive
    p's are pblocks[pint[p, 3]:pint[p, 4]] = (ublock, entries lo, hi), each entry
    a ucell with swept / must: 64-bit masks of its nf x nf fine cells (bit
    a nf + b for fine cell (a, b)) that the outline may meet / surely meets (an
    outline point lies in it). origin: the cells of the rule raster (centred on
    lattice points) that the origin passes through.
    """

    cell: float
    nf: int
    vectors: np.ndarray
    headings: np.ndarray
    lo: np.ndarray
    pint: np.ndarray
    pflt: np.ndarray
    kind: np.ndarray
    direction: np.ndarray
    length_m: np.ndarray
    reverse_m: np.ndarray
    pivot_rad: np.ndarray
    pose_lo: np.ndarray
    poses: np.ndarray
    head: np.ndarray
    ublocks: np.ndarray
    ucells: np.ndarray
    pblocks: np.ndarray
    entry: np.ndarray
    swept: np.ndarray
    must: np.ndarray
    origin: np.ndarray
    extent_m: float  # the farthest a swept cell lies from the start point

    @property
    def count(self) -> int:
        return len(self.pint)

    def motion(self, p: int) -> np.ndarray:
        return self.poses[self.pose_lo[p] : self.pose_lo[p + 1]]

    def displacement(self, p: int) -> tuple[int, int, int]:
        return int(self.pint[p, 1]), int(self.pint[p, 2]), int(self.pint[p, 0])


@dataclass(frozen=True)
class _Spec:
    """What a primitive set depends on (its cache key)."""

    cell: float
    headings: int
    nf: int
    long_straight: float
    arc_steps: int
    pivot_steps: int
    pivot_cost: float  # per radian
    reverse_cost: float  # extra, per metre
    footprint: Footprint
    pivot: bool
    reverse: bool
    radius: float
    max_slip_deg: float


_CACHE: OrderedDict[_Spec, PrimitiveSet] = OrderedDict()
_CACHE_SIZE = 4


class _OutOfTime(Exception):
    """The time budget ran out before the search could begin."""


class _NoWay(Exception):
    """The distance field proves that no path leaves the start."""


_SWEEPS: OrderedDict[tuple[_Spec, int], list] = OrderedDict()


def primitive_set(spec: _Spec, deadline: Deadline | None = None) -> PrimitiveSet:
    """The primitive set of spec, built once per process (the last few are kept).
    Raises _OutOfTime when the deadline passes first; what was built is kept, so a
    later call goes on from there."""
    if spec in _CACHE:
        _CACHE.move_to_end(spec)
        return _CACHE[spec]
    out = _build_primitives(spec, deadline)
    _CACHE[spec] = out
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return out


def _arc_step(spec: _Spec) -> float:
    return min(_MAX_ARC_STEP, 2 * _ARC_STEP_SLIP * math.radians(spec.max_slip_deg))


def _octant_motions(spec: _Spec, vectors: np.ndarray, headings: np.ndarray, k: int) -> list:
    """Forward drives, forward arcs and pivots from heading k as (kind, end heading,
    (di, dj), poses); backward drives and arcs are these reversed."""
    n, c = len(headings), spec.cell
    th = headings[k]
    origin = np.array([0.0, 0.0, th])
    out = []
    v = vectors[k]
    vlen = float(np.hypot(*v)) * c
    m = 1
    while True:
        end = np.array([m * v[0] * c, m * v[1] * c, th])
        out.append((0, k, (int(m * v[0]), int(m * v[1])), np.stack([origin, end])))
        m *= 2
        if m * vlen > spec.long_straight + 1e-9:
            break
    step = _arc_step(spec)
    if spec.max_slip_deg > 0.05:
        for d in range(1, spec.arc_steps + 1):
            for sign in (1, -1):
                k2 = (k + sign * d) % n
                best = _best_turn(spec, origin, headings[k2], vectors[k], vectors[k2])
                for line_first, (a, b, line, s) in best.items():
                    poses = turn_poses(origin, headings[k2], line, s, line_first, step)
                    poses[-1] = (a * c, b * c, headings[k2])
                    out.append((1, k2, (a, b), poses))
    if spec.pivot:
        d = 1
        while d <= spec.pivot_steps:
            for sign in (1, -1):
                k2 = (k + sign * d) % n
                out.append((2, k2, (0, 0), np.stack([origin, [0.0, 0.0, headings[k2]]])))
            d *= 2
    return out


def _best_turn(spec: _Spec, origin: np.ndarray, theta_end: float, v0, v1) -> dict:
    """The shortest forward straight-and-arc to a lattice point with heading theta_end,
    radius >= the motion model's, for the line first and for the arc first:
    {line_first: (di, dj, line, signed radius)}."""
    c, radius = spec.cell, spec.radius
    turn = abs(float(wrap(theta_end - origin[2])))
    span = math.ceil(radius * 2 * math.sin(turn / 2) / c + 2 * max(np.hypot(*v0), np.hypot(*v1)))
    span = span + 3
    ii, jj = np.meshgrid(np.arange(-span, span + 1), np.arange(-span, span + 1), indexing="ij")
    pts = np.column_stack([ii.ravel(), jj.ravel()])
    out = {}
    for line_first in (True, False):
        line, s, signed_turn = solve_turn(origin, theta_end, pts * c, line_first)
        ok = (line >= -1e-9) & (s * signed_turn > 0) & (np.abs(s) >= radius * (1 - 1e-9))
        if not ok.any():
            continue
        total = np.where(ok, np.maximum(line, 0.0) + np.abs(s) * turn, np.inf)
        q = int(np.argmin(total))
        out[line_first] = (int(pts[q, 0]), int(pts[q, 1]), max(float(line[q]), 0.0), float(s[q]))
    return out


# The eight symmetries of the square lattice: quarter turns r and the mirror x -> -x.
def _map_pose(poses: np.ndarray, r: int, mirror: bool) -> np.ndarray:
    out = poses.copy()
    if mirror:
        out[:, 0], out[:, 2] = -out[:, 0], -out[:, 2]
    for _ in range(r):
        out[:, 0], out[:, 1], out[:, 2] = (
            -out[:, 1].copy(),
            out[:, 0].copy(),
            out[:, 2] + math.pi / 2,
        )
    out[:, 2] = np.mod(out[:, 2], 2 * math.pi)
    return out


def _map_cells(cells: np.ndarray, r: int, mirror: bool, centred: bool) -> np.ndarray:
    """Cells (M, 2) under the symmetry: cells [u, u + 1) from the lattice point, or
    centred on lattice points."""
    u, v = cells[:, 0].copy(), cells[:, 1].copy()
    one = 0 if centred else 1
    if mirror:
        u = -u - one
    for _ in range(r):
        u, v = -v - one, u
    return np.column_stack([u, v])


def _map_heading(k: int, n: int, r: int, mirror: bool) -> int:
    if mirror:
        k = (-k) % n
    return (k + r * n // 4) % n


def _build_primitives(spec: _Spec, deadline: Deadline | None = None) -> PrimitiveSet:
    """Every primitive of every start heading, with its swept cells: the octant's
    headings are built and rasterised, the others are their images under the
    lattice's symmetries (the footprint is symmetric about its axis)."""
    vectors, headings = lattice_headings(spec.headings)
    n, c, nf = spec.headings, spec.cell, spec.nf
    fp = spec.footprint
    ring = np.ascontiguousarray(fp.key_points, dtype=float)
    base: dict[int, list] = {}
    for k in range(n // 8 + 1):
        if (spec, k) not in _SWEEPS:
            if deadline is not None and deadline.expired():
                raise _OutOfTime
            _SWEEPS[spec, k] = [
                (kind, k2, ab, poses, _swept_bits(poses, ring, fp.reach, c / nf, nf),
                 _origin_cells(poses, c))
                for kind, k2, ab, poses in _octant_motions(spec, vectors, headings, k)
            ]  # fmt: skip
            while len(_SWEEPS) > _CACHE_SIZE * (n // 8 + 1):
                _SWEEPS.popitem(last=False)
        base[k] = _SWEEPS[spec, k]
    # every heading as the image of an octant heading
    forward: dict[int, list] = {}
    for kk in range(n):
        for r, mirror in itertools.product(range(4), (False, True)):
            k = next((b for b in base if _map_heading(b, n, r, mirror) == kk), None)
            if k is None or kk in forward:
                continue
            forward[kk] = [
                (
                    kind,
                    _map_heading(k2, n, r, mirror),
                    tuple(_map_cells(np.array([ab]), r, mirror, True)[0].tolist()),
                    _map_pose(poses, r, mirror),
                    _map_bits(sweep, r, mirror, nf),
                    _map_cells(orig, r, mirror, True),
                )
                for kind, k2, ab, poses, sweep, orig in base[k]
            ]
    rows: dict[int, list] = {kk: [] for kk in range(n)}
    for kk in range(n):
        for kind, k2, ab, poses, sweep, orig in forward[kk]:
            rows[kk].append((kind, k2, ab, poses, sweep, orig, 0 if kind == 2 else 1))
            if spec.reverse and kind != 2:
                # driven backwards: the same motion reversed, from its end state
                back = poses[::-1] - np.array([ab[0] * c, ab[1] * c, 0.0])
                cells, swept, must = sweep
                shifted = (cells - np.array(ab), swept, must)
                rows[k2].append(
                    (kind, kk, (-ab[0], -ab[1]), back, shifted, orig - np.array(ab), -1)
                )
    return _pack(spec, vectors, headings, rows)


def _swept_bits(
    poses: np.ndarray, ring: np.ndarray, reach: float, rho: float, nf: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The lattice-sized cells (M, 2) that the outline may meet along the motion, and
    per cell the masks of its fine cells (rho = cell / nf) that it may meet and that
    it surely meets. Straight pieces are swept as they are (a translation sweeps each
    edge's parallelogram), turning ones densified so that no outline point moves more
    than rho a step."""
    piece = 4 * rho
    dense, pad = [poses[:1]], []
    for a, b in itertools.pairwise(poses):
        if abs(float(wrap(b[2] - a[2]))) < 1e-12:
            m = max(1, math.ceil(math.hypot(*(b[:2] - a[:2])) / piece))
            dense.append(a + np.linspace(0.0, 1.0, m + 1)[1:, None] * (b - a))
            pad += [rho / math.sqrt(2)] * m
        else:
            step = densify(np.stack([a, b]), reach, rho)
            dense.append(step[1:])
            pad += [rho / 2 + rho / math.sqrt(2)] * (len(step) - 1)
    dense = np.concatenate(dense)
    extent = np.abs(dense[:, :2]).max() + reach + 2 * rho
    n0 = math.floor(-extent / (rho * nf)) - 1
    size = -2 * n0 * nf
    mask = _sweep_mask(
        np.ascontiguousarray(dense), np.array(pad), ring, rho, piece, n0 * nf, n0 * nf, size, size
    )
    big = size // nf
    weights = np.left_shift(np.uint64(1), np.arange(nf * nf, dtype=np.uint64))

    def bits(m: np.ndarray) -> np.ndarray:
        blocks = m.reshape(big, nf, big, nf).transpose(0, 2, 1, 3).reshape(big, big, nf * nf)
        return (blocks.astype(np.uint64) * weights).sum(axis=2, dtype=np.uint64)

    must = bits((mask & 2) > 0)
    swept = bits((mask & 1) > 0) | must
    u, v = np.nonzero(swept)
    return np.column_stack([u + n0, v + n0]).astype(np.int64), swept[u, v], must[u, v]


def _bit_permutation(nf: int, r: int, mirror: bool) -> np.ndarray:
    """Where the bit a nf + b of fine cell (a, b) goes under the symmetry."""
    a, b = np.divmod(np.arange(nf * nf), nf)
    if mirror:
        a = nf - 1 - a
    for _ in range(r):
        a, b = nf - 1 - b, a
    return a * nf + b


def _map_bits(sweep, r: int, mirror: bool, nf: int):
    """Swept cells and their fine masks under the symmetry (bytes through tables)."""
    cells, swept, must = sweep
    perm = _bit_permutation(nf, r, mirror)
    byte = np.arange(256, dtype=np.uint64)
    tables = np.zeros((8, 256), dtype=np.uint64)
    for src, dst in enumerate(perm.tolist()):
        q, bit = divmod(src, 8)
        tables[q] |= ((byte >> np.uint64(bit)) & np.uint64(1)) << np.uint64(dst)
    out = []
    for mask in (swept, must):
        new = np.zeros_like(mask)
        for q in range(8):
            new |= tables[q][((mask >> np.uint64(8 * q)) & np.uint64(255)).astype(np.int64)]
        out.append(new)
    return _map_cells(cells, r, mirror, False), out[0], out[1]


def _origin_cells(poses: np.ndarray, cell: float) -> np.ndarray:
    """Cells centred on lattice points (u, v) whose squares the origin's polyline may
    cross: samples every cell / 4, each marking the cells within 5/8 cell (L-inf)."""
    xy = poses[:, :2] / cell
    pts = [xy[:1]]
    for a, b in itertools.pairwise(xy):
        m = max(1, math.ceil(np.hypot(*(b - a)) * 4))
        t = np.linspace(0.0, 1.0, m + 1)[1:, None]
        pts.append(a + t * (b - a))
    pts = np.concatenate(pts)
    cells = set()
    for du in (-1, 0, 1):
        for dv in (-1, 0, 1):
            cu = np.round(pts[:, 0]) + du
            cv = np.round(pts[:, 1]) + dv
            near = (np.abs(pts[:, 0] - cu) <= 0.625) & (np.abs(pts[:, 1] - cv) <= 0.625)
            cells.update(
                zip(cu[near].astype(int).tolist(), cv[near].astype(int).tolist(), strict=True)
            )
    return np.array(sorted(cells), dtype=np.int64).reshape(-1, 2)


def _pack(spec: _Spec, vectors, headings, rows: dict[int, list]) -> PrimitiveSet:
    """The rows of every heading as one PrimitiveSet (with costs), the swept cells
    of each heading's primitives pooled (each is read once per expansion) and
    grouped in blocks of _BLOCK x _BLOCK cells (a block clear of rock is skipped)."""
    n, c = spec.headings, spec.cell
    pint, pflt, kinds, dirs, lengths, revs, pivs = [], [], [], [], [], [], []
    pose_chunks, origin_rows = [], []
    ublocks, ucells, pblocks, entries, swepts, musts = [], [], [], [], [], []
    lo, pose_lo, head = [0], [0], [0]
    n_ucell = n_ublock = n_pblock = n_entry = n_origin = n_pose = 0
    extent = 0.0
    for kk in range(n):
        mine = rows[kk]
        cells = np.concatenate([sweep[0] for *_, sweep, _, _ in mine])
        key = (cells[:, 0] + _OFF) * _SPAN + (cells[:, 1] + _OFF)
        block = np.floor_divide(cells, _BLOCK)
        bkey = (block[:, 0] + _OFF) * _SPAN + (block[:, 1] + _OFF)
        # the heading's cells, sorted by block, then cell
        uniq, first, inverse = np.unique(
            np.column_stack([bkey, key]), axis=0, return_index=True, return_inverse=True
        )
        inverse = inverse.ravel()
        u_cells = cells[first]
        u_block = block[first]
        bstart = np.flatnonzero(np.concatenate([[True], uniq[1:, 0] != uniq[:-1, 0]]))
        bounds = np.append(bstart, len(uniq))
        ublocks.append(
            np.column_stack([u_block[bstart], bounds[:-1] + n_ucell, bounds[1:] + n_ucell])
        )
        ucells.append(u_cells)
        block_of_ucell = np.repeat(np.arange(len(bstart)), np.diff(bounds))
        at = 0
        for kind, k2, ab, poses, sweep, orig, direction in mine:
            m = len(sweep[0])
            idx = inverse[at : at + m]
            at += m
            order = np.argsort(idx, kind="stable")
            idx, sw, mu = idx[order], sweep[1][order], sweep[2][order]
            blk = block_of_ucell[idx]
            cut = np.flatnonzero(np.concatenate([[True], blk[1:] != blk[:-1]]))
            ends = np.append(cut, m)
            pblocks.append(
                np.column_stack([blk[cut] + n_ublock, ends[:-1] + n_entry, ends[1:] + n_entry])
            )
            entries.append(idx + n_ucell)
            swepts.append(sw)
            musts.append(mu)
            th0 = headings[kk]
            rel = wrap(poses[:, 2] - th0)
            mid, half = th0 + (rel.max() + rel.min()) / 2, (rel.max() - rel.min()) / 2
            length = float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())
            pivot = abs(float(wrap(headings[k2] - th0))) if kind == 2 else 0.0
            reverse = length if direction < 0 else 0.0
            cost = length + spec.pivot_cost * pivot + spec.reverse_cost * reverse
            pint.append(
                (k2, ab[0], ab[1], n_pblock, n_pblock + len(cut), n_origin, n_origin + len(orig))
            )
            n_pblock += len(cut)
            n_entry += m
            origin_rows.append(orig)
            n_origin += len(orig)
            extent = max(extent, float(np.abs(sweep[0]).max() + 1) * c)
            pflt.append((cost, mid, half))
            kinds.append(kind)
            dirs.append(direction)
            lengths.append(length)
            revs.append(reverse)
            pivs.append(pivot)
            pose_chunks.append(poses)
            n_pose += len(poses)
            pose_lo.append(n_pose)
        n_ucell += len(u_cells)
        n_ublock += len(bstart)
        head.append(n_ublock)
        lo.append(len(pint))
    return PrimitiveSet(
        cell=c,
        nf=spec.nf,
        vectors=vectors,
        headings=headings,
        lo=np.array(lo, dtype=np.int64),
        pint=np.array(pint, dtype=np.int64),
        pflt=np.array(pflt, dtype=float),
        kind=np.array(kinds, dtype=np.int8),
        direction=np.array(dirs, dtype=np.int8),
        length_m=np.array(lengths),
        reverse_m=np.array(revs),
        pivot_rad=np.array(pivs),
        pose_lo=np.array(pose_lo, dtype=np.int64),
        poses=np.concatenate(pose_chunks),
        head=np.array(head, dtype=np.int64),
        ublocks=np.concatenate(ublocks).astype(np.int64),
        ucells=np.concatenate(ucells).astype(np.int64),
        pblocks=np.concatenate(pblocks).astype(np.int64),
        entry=np.concatenate(entries).astype(np.int64),
        swept=np.concatenate(swepts),
        must=np.concatenate(musts),
        origin=np.concatenate(origin_rows).astype(np.int64),
        extent_m=extent,
    )


# ----- sparse rasters ---------------------------------------------------------------------
class _Raster:
    """A raster of square tiles of _TILE cells over a box of cell indices, as the
    compiled kernels read it: dirs[ti, tj] -> slot of data (-1: the default)."""

    def __init__(self, box: tuple[int, int, int, int], dtype, fills: tuple = ()) -> None:
        i0, j0, i1, j1 = box
        ti0, tj0 = i0 >> _TILE_SHIFT, j0 >> _TILE_SHIFT
        ti1, tj1 = i1 >> _TILE_SHIFT, j1 >> _TILE_SHIFT
        self.meta = np.array([ti0, tj0, _TILE_SHIFT, _TILE - 1], dtype=np.int64)
        self.dirs = np.full((ti1 - ti0 + 1, tj1 - tj0 + 1), -1, dtype=np.int32)
        self.dtype = dtype
        self.tiles: list[np.ndarray] = [np.full((_TILE, _TILE), v, dtype=dtype) for v in fills]
        self.data = np.zeros((0, _TILE, _TILE), dtype=dtype)

    def tile_index(self) -> tuple[np.ndarray, np.ndarray]:
        """Every tile (ti, tj) of the box, flattened."""
        ti, tj = np.meshgrid(
            np.arange(self.dirs.shape[0]) + self.meta[0],
            np.arange(self.dirs.shape[1]) + self.meta[1],
            indexing="ij",
        )
        return ti.ravel(), tj.ravel()

    def put(self, ti: int, tj: int, tile: np.ndarray | int) -> None:
        """Store a tile (an array, or the slot of a shared fill)."""
        if isinstance(tile, (int, np.integer)):
            slot = int(tile)
        else:
            self.tiles.append(tile.astype(self.dtype, copy=False))
            slot = len(self.tiles) - 1
        self.dirs[ti - self.meta[0], tj - self.meta[1]] = slot

    def seal(self) -> None:
        self.data = np.stack(self.tiles) if self.tiles else np.zeros((1, _TILE, _TILE), self.dtype)
        self.tiles = []

    @property
    def nbytes(self) -> int:
        return int(self.data.nbytes + self.dirs.nbytes)


def _rings(geom: shapely.Geometry) -> np.ndarray:
    """The edges (E, 4) of every ring of a (multi)polygon."""
    out = []
    for poly in shapely.get_parts(geom):
        if poly.is_empty or poly.geom_type != "Polygon":
            continue
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords)
            out.append(np.column_stack([xy[:-1], xy[1:]]))
    return np.concatenate(out) if out else np.zeros((0, 4))


def _free_space(space, domain: shapely.Geometry, grow: float, margin: float):
    """(sure, maybe): the free space near domain with every point at least grow +
    margin from rock, and grown by grow with the obstacles' cores cut out (a point
    outside maybe is more than grow inside rock). Rock is what the certifier sees:
    outside the tunnel's region, its wall slabs, the obstacles. Polygonal buffers
    are inscribed in their round joins; the distances carry slack for it."""
    scene = space.scene
    free = shapely.difference(
        shapely.intersection(scene.map.region, domain), space.wall_solids(domain)
    )
    near = [ob for ob in scene.obstacles if shapely.intersects(ob.geometry, domain)]
    e_in = (grow + margin) * 1.01
    e_out = grow * 1.01
    cos = math.cos(math.pi / 64)
    grown, cores = [], []
    for ob in near:
        if isinstance(ob, Circle):
            grown.append(shapely.Point(ob.x, ob.y).buffer((ob.r + e_in) / cos, quad_segs=16))
            if ob.r > e_out:
                cores.append(shapely.Point(ob.x, ob.y).buffer(ob.r - e_out, quad_segs=16))
        else:
            grown.append(ob.geometry.buffer(e_in))
            core = ob.geometry.buffer(-e_out)
            if not core.is_empty:
                cores.append(core)
    sure = free.buffer(-e_in)
    maybe = free.buffer(e_out)
    if grown:
        sure = shapely.difference(sure, shapely.union_all(grown))
    if cores:
        maybe = shapely.difference(maybe, shapely.union_all(cores))
    return sure, maybe


class _RockRaster:
    """The scene's rock near a domain, read per lattice-sized cell [origin + u cell, ...):
    notfree / rock, 64-bit masks of its nf x nf fine cells that are not surely free
    (every point at least margin from rock) / surely rock (every point in rock).
    Uniform tiles share one slot; outside the domain every fine cell reads unsure."""

    def __init__(self, space, domain, origin: np.ndarray, cell: float, nf: int, margin: float):
        rho = cell / nf
        sure, maybe = _free_space(space, domain, rho / math.sqrt(2), margin)
        shapely.prepare(sure)
        shapely.prepare(maybe)
        x0, y0, x1, y1 = domain.bounds
        box = (
            math.floor((x0 - origin[0]) / cell),
            math.floor((y0 - origin[1]) / cell),
            math.ceil((x1 - origin[0]) / cell),
            math.ceil((y1 - origin[1]) / cell),
        )
        full = _ALL if nf == 8 else np.uint64((1 << (nf * nf)) - 1)
        # slots 0, 1, 2: free, rock, unsure
        self.notfree = _Raster(box, np.uint64, fills=(_NONE, full, full))
        self.rock = _Raster(box, np.uint64, fills=(_NONE, full, _NONE))
        ti, tj = self.notfree.tile_index()
        side = _TILE * cell
        bx, by = origin[0] + ti * side, origin[1] + tj * side
        boxes = shapely.box(bx, by, bx + side, by + side)
        use = shapely.intersects(domain, boxes)
        touch = shapely.intersects(maybe, boxes) & use
        inner = shapely.contains(sure, boxes) & use
        e_sure, e_maybe = _rings(sure), _rings(maybe)
        fine = _TILE * nf
        weights = np.left_shift(np.uint64(1), np.arange(nf * nf, dtype=np.uint64))

        def bits(m: np.ndarray) -> np.ndarray:
            blocks = m.reshape(_TILE, nf, _TILE, nf).transpose(0, 2, 1, 3)
            blocks = blocks.reshape(_TILE, _TILE, nf * nf).astype(np.uint64)
            return (blocks * weights).sum(axis=2, dtype=np.uint64)

        self.mixed = 0
        for t in np.flatnonzero(use).tolist():
            a, b = int(ti[t]), int(tj[t])
            if not touch[t] or inner[t]:
                slot = 1 if not touch[t] else 0
                self.notfree.put(a, b, slot)
                self.rock.put(a, b, slot)
                continue
            free = np.zeros((fine, fine), np.uint8)
            near = np.zeros((fine, fine), np.uint8)
            _fill_inside(e_sure, bx[t], by[t], rho, fine, fine, free)
            _fill_inside(e_maybe, bx[t], by[t], rho, fine, fine, near)
            self.notfree.put(a, b, bits(free == 0))
            self.rock.put(a, b, bits(near == 0))
            self.mixed += 1
        self.notfree.seal()
        self.rock.seal()
        self.dirs, self.meta = self.notfree.dirs, self.notfree.meta
        # blocks: the same tiles; a tile and its three upper neighbours all clear of
        # rock make a clear tile of blocks
        self.block = _Raster(box, np.uint8, fills=(0, 1))
        slot = self.dirs
        clear = np.zeros((slot.shape[0] + 1, slot.shape[1] + 1), dtype=bool)
        clear[:-1, :-1] = slot == 0
        for t in np.flatnonzero(use).tolist():
            u, v = int(ti[t] - self.meta[0]), int(tj[t] - self.meta[1])
            if clear[u, v] and clear[u + 1, v] and clear[u, v + 1] and clear[u + 1, v + 1]:
                self.block.put(int(ti[t]), int(tj[t]), 0)
                continue
            out = np.zeros((_TILE, _TILE), np.uint8)
            _block_tile(
                self.dirs, self.notfree.data, self.meta, int(ti[t]) * _TILE, int(tj[t]) * _TILE,
                out,
            )  # fmt: skip
            self.block.put(int(ti[t]), int(tj[t]), out)
        self.block.seal()

    @property
    def nbytes(self) -> int:
        return self.notfree.nbytes + self.rock.nbytes + self.block.nbytes


def _axis_segments(tmap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every segment of the drift axes (K, 4), its heading and whether the heading
    rule holds either way along it (the tunnel's nearest-axis rule works on these)."""
    segs, heading, two = [], [], []
    for axis in tmap.axes:
        p = np.asarray(axis.points, dtype=float)
        d = np.diff(p, axis=0)
        keep = np.hypot(d[:, 0], d[:, 1]) > 0
        segs.append(np.column_stack([p[:-1], p[1:]])[keep])
        heading.append(np.arctan2(-d[keep, 0], d[keep, 1]))
        two.append(np.full(int(keep.sum()), bool(axis.two_way)))
    return np.concatenate(segs), np.concatenate(heading), np.concatenate(two)


class _RuleRaster:
    """Lattice cells centred on lattice points: _INSIDE where the whole cell lies in
    the planning region, _JUNCTION where it lies in a junction (heading rule lifted),
    else the interval of headings of every axis segment that may be nearest to one
    of its points (axis, spread; _TWO_WAY where the rule holds either way). At the
    centre itself, the space's own verdicts: _C_INSIDE, _C_JUNCTION, and the local
    axis (centre, _C_TWO_WAY), so a lattice state keeps the rule exactly when the
    space's heading_ok says so; _C_ROOM unless the footprint's inscribed disc about
    the centre surely meets rock (then every pose there collides)."""

    def __init__(self, space, origin: np.ndarray, cell: float, domain) -> None:
        tmap = space.scene.map
        hd = cell / math.sqrt(2) * 1.01
        inside = space.region.buffer(-hd)
        junctions = shapely.intersection(tmap.junctions, domain)
        junction = junctions.buffer(-hd) if not junctions.is_empty else shapely.Polygon()
        x0, y0, x1, y1 = space.region.bounds
        box = (
            math.floor((x0 - origin[0]) / cell) - 1,
            math.floor((y0 - origin[1]) / cell) - 1,
            math.ceil((x1 - origin[0]) / cell) + 1,
            math.ceil((y1 - origin[1]) / cell) + 1,
        )
        self.flags = _Raster(box, np.uint8, fills=(0,))
        self.axis = _Raster(box, np.float32, fills=(0.0,))
        self.spread = _Raster(box, np.float32, fills=(np.inf,))
        self.centre = _Raster(box, np.float64, fills=(0.0,))
        segs, heading, two = _axis_segments(tmap)
        tree = shapely.STRtree(shapely.linestrings(segs.reshape(-1, 2, 2)))
        ti, tj = self.flags.tile_index()
        side = _TILE * cell
        bx = origin[0] + ti * side - cell / 2
        by = origin[1] + tj * side - cell / 2
        boxes = shapely.box(bx, by, bx + side, by + side)
        use = np.flatnonzero(shapely.intersects(space.region, boxes))
        e_in, e_j = _rings(inside), _rings(junction)
        e_room = _rings(_room(space, domain))
        centre = shapely.points(bx[use] + side / 2, by[use] + side / 2)
        _, d0 = tree.query_nearest(centre, return_distance=True, all_matches=False)
        u = np.arange(_TILE)
        for n, t in enumerate(use.tolist()):
            f = np.zeros((_TILE, _TILE), np.uint8)
            jn = np.zeros((_TILE, _TILE), np.uint8)
            _fill_inside(e_in, bx[t], by[t], cell, _TILE, _TILE, f)
            if len(e_j):
                _fill_inside(e_j, bx[t], by[t], cell, _TILE, _TILE, jn)
            room = np.zeros((_TILE, _TILE), np.uint8)
            _fill_inside(e_room, bx[t], by[t], cell, _TILE, _TILE, room)
            f = f * _INSIDE | jn * _JUNCTION | room * _C_ROOM
            reach = float(d0[n]) + side / math.sqrt(2) + 2 * hd + 1e-6
            near = tree.query(
                shapely.box(
                    bx[t] - reach, by[t] - reach, bx[t] + side + reach, by[t] + side + reach
                )
            )
            cx, cy = np.meshgrid(bx[t] + (u + 0.5) * cell, by[t] + (u + 0.5) * cell, indexing="ij")
            ax = np.zeros(_TILE * _TILE)
            sp = np.full(_TILE * _TILE, np.inf)
            fl = f.ravel().copy()
            xy = np.column_stack([cx.ravel(), cy.ravel()])
            # the space's own verdicts at the centres in the region (no state lies elsewhere)
            c_in = space.inside(xy)
            c_axis = np.zeros(len(xy))
            if c_in.any():
                heading_in, two_in, junction_in = space.local_axis(xy[c_in])
                c_axis[c_in] = heading_in
                fl[c_in] |= (_C_INSIDE + junction_in * _C_JUNCTION + two_in * _C_TWO_WAY).astype(
                    np.uint8
                )
            self.centre.put(int(ti[t]), int(tj[t]), c_axis.reshape(_TILE, _TILE))
            _axis_intervals(
                cx.ravel(), cy.ravel(), np.ascontiguousarray(segs[near]), heading[near],
                two[near], 2 * hd, ax, sp, fl,
            )  # fmt: skip
            self.flags.put(int(ti[t]), int(tj[t]), fl.reshape(_TILE, _TILE))
            self.axis.put(int(ti[t]), int(tj[t]), ax.reshape(_TILE, _TILE))
            self.spread.put(int(ti[t]), int(tj[t]), sp.reshape(_TILE, _TILE))
        for r in (self.flags, self.axis, self.spread, self.centre):
            r.seal()


def _room(space, domain) -> shapely.Geometry:
    """Points whose distance to rock may reach the footprint's inradius: a polygon
    that holds every such point (it is grown a little past the true set), so a
    point outside it has no collision-free heading."""
    r = space.inradius * 0.99
    scene = space.scene
    free = shapely.difference(
        shapely.intersection(scene.map.region, domain), space.wall_solids(domain)
    )
    out = free.buffer(-r)
    near = [ob for ob in scene.obstacles if shapely.intersects(ob.geometry, domain)]
    if near:
        cores = [
            shapely.Point(ob.x, ob.y).buffer(ob.r + r, quad_segs=16)
            if isinstance(ob, Circle)
            else ob.geometry.buffer(r)
            for ob in near
        ]
        out = shapely.difference(out, shapely.union_all(cores))
    return out


@njit(cache=True)
def _lattice_bound(dirs, flags, meta, disp, weight, seeds, seed_value, out):
    """Shortest chains of primitive displacements (disp (D, 2), chords weight (D,))
    from the seeds to every lattice point whose flags have _C_INSIDE and _C_ROOM:
    out[slot, u, v] (inf: none), a Dijkstra over the rule raster's tiles."""
    m = meta[3]
    heap = [(0.0, 0, 0)]
    heap.pop()
    for n in range(seeds.shape[0]):
        gi, gj = seeds[n, 0], seeds[n, 1]
        slot = _slot(dirs, meta, gi, gj)
        if slot < 0:
            continue
        if flags[slot, gi & m, gj & m] & (_C_INSIDE | _C_ROOM) != (_C_INSIDE | _C_ROOM):
            continue
        if seed_value[n] < out[slot, gi & m, gj & m]:
            out[slot, gi & m, gj & m] = seed_value[n]
            heapq.heappush(heap, (seed_value[n], gi, gj))
    while heap:
        d, gi, gj = heapq.heappop(heap)
        slot = _slot(dirs, meta, gi, gj)
        if d > out[slot, gi & m, gj & m]:
            continue
        for e in range(disp.shape[0]):
            ai, aj = gi - disp[e, 0], gj - disp[e, 1]
            sa = _slot(dirs, meta, ai, aj)
            if sa < 0:
                continue
            if flags[sa, ai & m, aj & m] & (_C_INSIDE | _C_ROOM) != (_C_INSIDE | _C_ROOM):
                continue
            nd = d + weight[e]
            if nd < out[sa, ai & m, aj & m]:
                out[sa, ai & m, aj & m] = nd
                heapq.heappush(heap, (nd, ai, aj))


def _heuristic_raster(field) -> tuple[_Raster, np.ndarray]:
    """The distance field's bounds as a raster of its own cells (inf elsewhere)."""
    keys = np.array(list(field.values.keys()), dtype=np.int64).reshape(-1, 2)
    vals = np.array(list(field.values.values()), dtype=np.float32)
    if not len(keys):
        keys = np.zeros((1, 2), np.int64)
        vals = np.array([np.inf], np.float32)
    box = (*keys.min(axis=0).tolist(), *keys.max(axis=0).tolist())
    raster = _Raster(box, np.float32, fills=(np.inf,))
    tile = keys >> _TILE_SHIFT
    order = np.lexsort((tile[:, 1], tile[:, 0]))
    keys, vals, tile = keys[order], vals[order], tile[order]
    uniq, first = np.unique(tile, axis=0, return_index=True)
    bounds = np.append(first, len(keys))
    for n, (a, b) in enumerate(uniq.tolist()):
        block = np.full((_TILE, _TILE), np.inf, np.float32)
        part = slice(bounds[n], bounds[n + 1])
        block[keys[part, 0] & (_TILE - 1), keys[part, 1] & (_TILE - 1)] = vals[part]
        raster.put(a, b, block)
    raster.seal()
    return raster, np.array([field.x0, field.y0, field.cell], dtype=float)


# ----- the planner -------------------------------------------------------------------------
_READY = False


def _ready() -> None:
    """Compile the kernels for the types plan() gives them, or load them from numba's
    cache, once per process: compiling is the installation's cost, not a query's, so
    plan() does it before its clock starts."""
    global _READY
    if _READY:
        return
    from numba import types as t

    i8, f8, f4 = t.int64, t.float64, t.float32
    i1, u1, i4, u8 = t.int8[::1], t.uint8, t.int32[:, ::1], t.uint64
    f8v, f8m, f8c, i8v, i8m = f8[::1], f8[:, ::1], f8[:, :, ::1], i8[::1], i8[:, ::1]
    u1m, u1c, u8v, u8c, f4c = u1[:, ::1], u1[:, :, ::1], u8[::1], u8[:, :, ::1], f4[:, :, ::1]
    _sweep_mask.compile((f8m, f8v, f8m, f8, f8, i8, i8, i8, i8))
    _fill_inside.compile((f8m, f8, f8, f8, i8, i8, u1m))
    _axis_intervals.compile((f8v, f8v, f8m, f8v, t.boolean[::1], f8, f8v, f8v, u1[::1]))
    _block_tile.compile((i4, u8c, i8v, i8, i8, u1m))
    _lattice_bound.compile((i4, u1c, i8v, i8m, f8v, i8m, f8v, f8c))
    _successors.compile(
        (i8, i8, i8, i8, i8, i8m, f8m, i8v, i8m, i8m, i8m, i8v, u8v, u8v, i8m,
         i4, u8c, u8c, i8v, i4, u1c, i4, u1c, f4c, f4c, f8c, f8c, i8v,
         i4, f4c, i8v, f8v, f8v, f8, f8, f8, u8v, u8v, u1[::1], i8v, f8v, f8v, i1, i8v)
    )  # fmt: skip
    _READY = True


def _decode(state: int) -> tuple[int, int, int]:
    k = state % _KMAX
    ij = state // _KMAX
    return ij // _SPAN - _OFF, ij % _SPAN - _OFF, k


def _encode(i: int, j: int, k: int) -> int:
    return ((i + _OFF) * _SPAN + (j + _OFF)) * _KMAX + k


class LatticeTracked(Planner):
    """Resolution-complete tracked x-y-theta state lattice (SBPL-style primitives, ARA*)."""

    deterministic = True
    default_budget_s = 30.0

    @dataclass(frozen=True)
    class Params:
        """cell_wb / cell_m: the lattice's cell as a share of the body width, or in metres
        (cell_m > 0 wins). headings: directions of the lattice (a multiple of 8, 16-72).
        long_straight_wb: the longest straight primitive (doubling lengths up to it), in
        W_b. arc_steps: arcs turn by 1..arc_steps heading steps. pivot_steps: pivots turn
        by 1, 2, 4 ... up to pivot_steps heading steps. pivot_weight_wb: cost of pivoting
        a radian, in W_b metres. reverse_weight: extra cost per metre driven backwards.
        weight, weight_step: ARA*'s first heuristic weight and its decrement (to 1).
        max_expansions: expansion budget (0 = none; the time budget always holds).
        fine: collision raster cells per lattice cell. heuristic_cell: the distance
        field's cell in lattice cells; hop: its ring (geometry.distance)."""

        cell_wb: float = 0.07
        cell_m: float = 0.0
        headings: int = 48
        long_straight_wb: float = 2.0
        arc_steps: int = 2
        pivot_steps: int = 4
        pivot_weight_wb: float = 0.5
        reverse_weight: float = 1.0
        weight: float = 3.0
        weight_step: float = 0.5
        max_expansions: int = 0
        fine: int = 8
        heuristic_cell: float = 4.0
        hop: int = 4

        def check(self) -> str:
            if not (16 <= self.headings <= 72 and self.headings % 8 == 0):
                return f"headings must be a multiple of 8 in 16-72 (got {self.headings})"
            for name in ("cell_wb", "long_straight_wb", "heuristic_cell"):
                if not getattr(self, name) > 0:
                    return f"{name} must be > 0 (got {getattr(self, name)})"
            for name in ("cell_m", "pivot_weight_wb", "reverse_weight", "max_expansions"):
                if getattr(self, name) < 0:
                    return f"{name} must be >= 0 (got {getattr(self, name)})"
            if self.weight < 1 or self.weight_step <= 0:
                return "weight must be >= 1 and weight_step > 0"
            if self.arc_steps < 0 or self.pivot_steps < 1 or self.hop < 1:
                return "arc_steps must be >= 0, pivot_steps and hop >= 1"
            if not 1 <= self.fine <= 8:
                return f"fine must be in 1-8 (got {self.fine})"
            return ""

    def plan(self, problem: Problem) -> PlanResult:
        _ready()
        t0 = time.perf_counter()
        deadline = Deadline(problem.time_budget_s)
        search = _LatticeSearch(problem, self.params, t0, deadline)
        return search.run()


class _LatticeSearch:
    """One plan(): the lattice, its rasters, connectors, and the ARA* search."""

    def __init__(self, problem: Problem, params: LatticeTracked.Params, t0: float, deadline):
        self.problem, self.p, self.t0, self.deadline = problem, params, t0, deadline
        scene = problem.scene
        self.fp: Footprint = scene.footprint
        self.motion: MotionModel = problem.motion
        self.cell = params.cell_m if params.cell_m > 0 else params.cell_wb * self.fp.W_b
        self.pivot_cost = params.pivot_weight_wb * self.fp.W_b
        self.reverse_cost = params.reverse_weight
        self.stats: dict[str, Any] = {
            "expansions": 0,
            "collision_checks": 0,
            "search_time_s": 0.0,
            "smoothing_time_s": 0.0,
            "improvements": [],
            "exact_checks": 0,
            "exact_rejected": 0,
            "rule_checks": 0,
            "cell_m": self.cell,
            "headings": params.headings,
        }

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    # ----- set-up -----------------------------------------------------------------------
    def spec(self) -> _Spec:
        m = self.motion
        return _Spec(
            cell=self.cell,
            headings=self.p.headings,
            nf=self.p.fine,
            long_straight=self.p.long_straight_wb * self.fp.W_b,
            arc_steps=self.p.arc_steps,
            pivot_steps=self.p.pivot_steps,
            pivot_cost=self.pivot_cost,
            reverse_cost=self.reverse_cost,
            footprint=self.fp,
            pivot=m.pivot,
            reverse=m.reverse,
            radius=m.min_turn_radius,
            max_slip_deg=m.max_slip_deg,
        )

    def setup(self) -> None:
        """The heuristic, the primitives and the rasters; _OutOfTime if the budget
        ends first."""
        problem, p = self.problem, self.p
        self.space = space = problem.space
        self.checker = space.checker("exact")
        self.origin = problem.start_pose[:2].copy()
        self.goal = problem.goal_pose
        self.field = space.distance_field(p.heuristic_cell * self.cell, p.hop)
        if not math.isfinite(self.field(*problem.start_pose[:2])):
            raise _NoWay
        self.on_time()
        self.prims = prims = primitive_set(self.spec(), self.deadline)
        self.headings = prims.headings
        self.on_time()
        domain = space.region.buffer(prims.extent_m + self.fp.reach + 4 * self.cell)
        margin = _MARGIN_WB * self.fp.W_b
        self.rock = _RockRaster(space, domain, self.origin, self.cell, prims.nf, margin)
        self.on_time()
        self.rule = _RuleRaster(space, self.origin, self.cell, domain)
        self.hraster, hg = _heuristic_raster(self.field)
        self.hgeo = np.array([hg[0], hg[1], hg[2], self.origin[0], self.origin[1], self.cell])
        radius = self.motion.min_turn_radius * 0.999
        self.turn_cost = min(self.pivot_cost, radius) if self.motion.pivot else radius
        self.scratch = (
            np.zeros(len(prims.ucells), np.uint64),
            np.zeros(len(prims.ucells), np.uint64),
            np.zeros(len(prims.ublocks), np.uint8),
        )
        n = prims.count
        self.out = (
            np.empty(n, np.int64),
            np.empty(n),
            np.empty(n),
            np.empty(n, np.int8),
            np.empty(n, np.int64),
        )
        self.on_time()
        self.goals = self.goal_connectors()
        self.stats["goal_connectors"] = len(self.goals)
        self.on_time()
        self.bound = self.lattice_bound()
        self.starts = self.start_connectors()
        self.stats["primitives"] = n
        self.stats["raster_mb"] = (
            self.rock.nbytes + 9 * self.rule.flags.nbytes + self.hraster.nbytes
        ) / 1e6
        self.stats["rock_tiles_mixed"] = self.rock.mixed

    def lattice_bound(self) -> np.ndarray:
        """A lower bound on the cost from each lattice point to the goal (rule raster's
        tiles): shortest chains, through points in the region with room for the
        footprint's inscribed disc, of the primitives' displacements weighted by their
        chords, from the points of the goal connectors at their distance to the goal.
        Every lattice path is such a chain and costs at least its chords, and every
        primitive is one link: the bound is admissible and consistent. (A straight
        drive of several steps passes through free lattice points, so one step of each
        direction stands for all its lengths.)"""
        pr = self.prims
        d = pr.pint[:, 1:3]
        step = (pr.kind == 1) | ((pr.kind == 0) & (np.gcd(d[:, 0], d[:, 1]) == 1))
        disp = np.unique(d[step], axis=0)
        weight = np.hypot(disp[:, 0], disp[:, 1]) * self.cell
        seeds = np.array([_decode(s)[:2] for s in self.goals], dtype=np.int64).reshape(-1, 2)
        seeds = np.unique(seeds, axis=0)
        xy = self.origin + seeds * self.cell
        value = np.hypot(xy[:, 0] - self.goal[0], xy[:, 1] - self.goal[1])
        rr = self.rule.flags
        out = np.full(rr.data.shape, np.inf)
        _lattice_bound(rr.dirs, rr.data, rr.meta, disp, weight, seeds, value, out)
        self.stats["bound_links"] = len(disp)
        return out

    def on_time(self) -> None:
        if self.deadline.expired():
            raise _OutOfTime

    def h(self, state: int) -> float:
        i, j, k = _decode(state)
        x, y = self.origin[0] + i * self.cell, self.origin[1] + j * self.cell
        d = self.field(x, y)
        rr = self.rule.flags
        slot = _slot(rr.dirs, rr.meta, i, j)
        d = max(d, self.bound[slot, i & (_TILE - 1), j & (_TILE - 1)] if slot >= 0 else math.inf)
        turn = abs(float(wrap(self.goal[2] - self.headings[k])))
        return max(d, self.turn_cost * turn)

    def pose(self, state: int) -> np.ndarray:
        i, j, k = _decode(state)
        return np.array(
            [self.origin[0] + i * self.cell, self.origin[1] + j * self.cell, self.headings[k]]
        )

    def successors(self, state: int) -> int:
        i, j, k = _decode(state)
        pr, rk, rr, hr = self.prims, self.rock, self.rule, self.hraster
        return _successors(
            i, j, k, pr.lo[k], pr.lo[k + 1], pr.pint, pr.pflt, pr.head, pr.ublocks, pr.ucells,
            pr.pblocks, pr.entry, pr.swept, pr.must, pr.origin,
            rk.dirs, rk.notfree.data, rk.rock.data, rk.meta, rk.block.dirs, rk.block.data,
            rr.flags.dirs, rr.flags.data, rr.axis.data, rr.spread.data, rr.centre.data,
            self.bound, rr.flags.meta,
            hr.dirs, hr.data, hr.meta, self.hgeo, self.headings, float(self.goal[2]),
            self.turn_cost, float(self.problem.theta_max), *self.scratch, *self.out,
        )  # fmt: skip

    def motion_of(self, parent: int, prim: int) -> np.ndarray:
        i, j, _ = _decode(parent)
        poses = self.prims.motion(prim).copy()
        poses[:, 0] += self.origin[0] + i * self.cell
        poses[:, 1] += self.origin[1] + j * self.cell
        return poses

    # ----- exact checks ---------------------------------------------------------------------
    def rule_ok(self, poses: np.ndarray) -> bool:
        self.stats["rule_checks"] += 1
        return self.space.rule_ok(poses, self.problem.validate_step)

    def free(self, poses: np.ndarray, target: int | None = None) -> bool:
        """The one certifier's verdict on a motion (exact clearances), after a quick
        look for contact at the lattice state it reaches (once per state) and at its
        middle pose."""
        self.stats["exact_checks"] += 1
        if target is not None:
            ok = self.state_free.get(target)
            if ok is None:
                self.checker.checks += 1
                ok = self.state_free[target] = not bool(self.space.collides(poses[-1:])[0])
            if not ok:
                self.stats["exact_rejected"] += 1
                return False
        self.checker.checks += 1
        if self.space.collides(poses[len(poses) // 2 : len(poses) // 2 + 1])[0]:
            self.stats["exact_rejected"] += 1
            return False
        # the verdict only: no refinement for the accuracy of the smallest clearance
        cert = self.space.certify(poses, tolerance=math.inf)
        self.checker.checks += cert.samples
        ok = cert.collision_free
        if not ok:
            self.stats["exact_rejected"] += 1
        return ok

    def motion_cost(self, poses: np.ndarray) -> float:
        """Length, plus the pivots' and the reversing's weights, of a motion."""
        seg = segments(poses, self.fp.length)
        reverse = float(seg.translation[seg.reverse].sum())
        pivot = float(np.abs(seg.dtheta[seg.pivot]).sum())
        return float(seg.translation.sum()) + self.pivot_cost * pivot + self.reverse_cost * reverse

    # ----- start and goal -------------------------------------------------------------------
    def start_connectors(self) -> list[tuple[int, float, np.ndarray]]:
        """(lattice state, cost, poses) from the start: pivots onto the nearest lattice
        headings where pivots are allowed, else a straight piece and an arc."""
        start = self.problem.start_pose
        n = len(self.headings)
        rel = wrap(self.headings - start[2])
        order = np.argsort(np.abs(rel))
        out = []
        if abs(rel[order[0]]) < 1e-12:
            out.append((_encode(0, 0, int(order[0])), 0.0, start[None, :].copy()))
        if self.motion.pivot:
            for k in order[:4].tolist():
                if abs(rel[k]) < 1e-12:
                    continue
                poses = self.space.pivot(start, float(rel[k]))
                poses[-1, :2] = start[:2]
                out.append((_encode(0, 0, k), self.pivot_cost * abs(float(rel[k])), poses))
            return out
        for k in order[: min(n, 6)].tolist():
            for state, cost, poses in self.arc_joins(start, int(k), towards_lattice=True):
                out.append((state, cost, poses))
        return out

    def arc_joins(self, pose: np.ndarray, k: int, towards_lattice: bool):
        """Straight-and-arc motions (radius >= the motion model's, forwards, or
        backwards where allowed) between pose and the lattice states of heading k
        nearby: from pose to them, or from them to pose. (cost-sorted; 12 at most)"""
        c, radius = self.cell, self.motion.min_turn_radius
        theta_k = float(self.headings[k])
        th_from, th_to = (pose[2], theta_k) if towards_lattice else (theta_k, pose[2])
        turn = float(wrap(th_to - th_from))
        if abs(turn) < 1e-9:
            return []
        reach = 2 * radius * abs(math.sin(turn / 2)) + self.p.long_straight_wb * self.fp.W_b
        span = math.ceil(reach / c) + 2
        i0 = round((pose[0] - self.origin[0]) / c)
        j0 = round((pose[1] - self.origin[1]) / c)
        ii, jj = np.meshgrid(
            np.arange(i0 - span, i0 + span + 1), np.arange(j0 - span, j0 + span + 1), indexing="ij"
        )
        ij = np.column_stack([ii.ravel(), jj.ravel()])
        pts = self.origin + ij * c
        rel = pts - pose[:2] if towards_lattice else pose[:2] - pts
        step = _arc_step(self.spec())
        found = []
        for line_first in (True, False):
            line, s, sturn = solve_turn(np.array([0.0, 0.0, th_from]), th_to, rel, line_first)
            fwd = (line >= -1e-9) & (s * sturn > 0)
            back = (line <= 1e-9) & (s * sturn < 0) & self.motion.reverse
            ok = (fwd | back) & (np.abs(s) >= radius * (1 - 1e-9))
            for q in np.flatnonzero(ok).tolist():
                lattice = np.array([*pts[q], theta_k])
                start, end = (pose, lattice) if towards_lattice else (lattice, pose)
                poses = turn_poses(start, th_to, float(line[q]), float(s[q]), line_first, step)
                poses[-1] = end
                state = _encode(int(ij[q, 0]), int(ij[q, 1]), k)
                found.append((state, self.motion_cost(poses), poses))
        found.sort(key=lambda t: t[1])
        return found[:12]

    def goal_connectors(self) -> dict[int, tuple[float, np.ndarray]]:
        """Lattice states near the goal and the cheapest motion from each to the goal:
        pivot-drive-pivot (where pivots are allowed) or a straight piece and an arc."""
        goal, c = self.goal, self.cell
        rel = wrap(self.headings - goal[2])
        order = np.argsort(np.abs(rel))
        along = self.p.long_straight_wb * self.fp.W_b
        across = 2.5 * c
        span = math.ceil(along / c) + 3
        i0 = round((goal[0] - self.origin[0]) / c)
        j0 = round((goal[1] - self.origin[1]) / c)
        ii, jj = np.meshgrid(
            np.arange(i0 - span, i0 + span + 1), np.arange(j0 - span, j0 + span + 1), indexing="ij"
        )
        pts = self.origin + np.column_stack([ii.ravel(), jj.ravel()]) * c
        f = np.array([-math.sin(goal[2]), math.cos(goal[2])])
        d = pts - goal[:2]
        a = d @ f
        b = d @ np.array([-f[1], f[0]])
        near = np.flatnonzero((np.abs(a) <= along) & (np.abs(b) <= across))
        out: dict[int, tuple[float, np.ndarray]] = {}
        for k in order[:4].tolist():
            if self.motion.pivot:
                for q in near.tolist():
                    pose = np.array([*pts[q], self.headings[k]])
                    poses = self.space.turn_drive_turn(pose, goal)
                    if poses is None:
                        continue
                    state = _encode(int(ii.ravel()[q]), int(jj.ravel()[q]), k)
                    cost = self.motion_cost(poses)
                    if state not in out or cost < out[state][0]:
                        out[state] = (cost, poses)
            for state, cost, poses in self.arc_joins(goal, k, towards_lattice=False):
                if state not in out or cost < out[state][0]:
                    out[state] = (cost, poses)
        return out

    # ----- the search -----------------------------------------------------------------------
    def run(self) -> PlanResult:
        problem = self.problem
        refused = check_start_goal(problem, problem.space.checker("exact"))
        if refused:
            return self.result(refused.status, None, refused.message)
        try:
            self.setup()
        except _OutOfTime:
            return self.result(Status.TIMEOUT, None, "time budget spent building the lattice")
        except _NoWay:
            return self.result(
                Status.FAILED, None, "no path: the distance field reaches no free way to the goal"
            )
        self.stats["setup_time_s"] = self.elapsed()
        self.checked: dict[int, bool] = {}
        self.state_free: dict[int, bool] = {}
        self.banned: dict[str, set[int]] = {"edge": set(), "start": set(), "goal": set()}
        self.stats["repairs"] = 0
        while True:
            status, message = self.search()
            self.stats["collision_checks"] = self.checker.checks
            if self.best_goal is None:
                return self.result(status, None, message)
            motions = self.solution()
            path = self.join(motions)
            problems = self.final_check(path)
            if not problems:
                break
            # the rasters called a motion free that the certifier does not: never
            # again, and search anew
            bad = [
                (kind, key)
                for kind, key, poses in motions
                if not (self.space.rule_ok(poses, problem.validate_step)
                        and self.space.certify(poses).collision_free)
            ]  # fmt: skip
            if not bad or self.deadline.remaining() < self.reserve():
                return self.result(
                    Status.FAILED, None, "the lattice path failed its final check: "
                    + "; ".join(problems),
                )  # fmt: skip
            for kind, key in bad:
                self.banned[kind].add(key)
            self.stats["repairs"] += 1
            self.stats["improvements"] = []
        self.stats["cost_m"] = self.g_goal
        self.stats["length_m"] = float(np.hypot(*np.diff(path[:, :2], axis=0).T).sum())
        self.stats["cusps"] = count_cusps(path, self.fp.length)
        return self.result(Status.SOLVED, path, message)

    def result(self, status: Status, path, message: str) -> PlanResult:
        self.stats["search_time_s"] = self.elapsed()
        return PlanResult(status, path, dict(self.stats), message)

    def search(self) -> tuple[Status, str]:
        p = self.p
        self.g: dict[int, float] = {}
        self.parent: dict[int, int] = {}  # >= 0: primitive; < 0: start connector -(n + 1)
        self.pending: list[tuple[int, float, int, int]] = []  # (kind, g, a, b)
        self.g_goal = math.inf
        self.best_goal: tuple[int, int] | None = None  # (lattice state or -1, connector)
        self.goal_list: list[np.ndarray] = []
        eps = p.weight
        heap: list = []
        self.closed: set[int] = set()
        self.incons: set[int] = set()
        for n, (state, cost, _) in enumerate(self.starts):
            h = self.h(state)
            self.push_pending(heap, 1, cost, n, 0, h, eps)
        direct = self.space.turn_drive_turn(self.problem.start_pose, self.goal)
        if direct is not None and -1 not in self.banned["goal"]:
            self.goal_list.append(direct)
            cost = self.motion_cost(direct)
            self.push_pending(heap, 2, cost, -1, len(self.goal_list) - 1, 0.0, eps)
        n_prim = self.prims.count
        expansions = 0
        budget = p.max_expansions
        while True:
            final = eps <= 1.0
            while heap and heap[0][0] < self.g_goal:
                if expansions % 64 == 0 and self.deadline.remaining() < self.reserve():
                    return self.stop("time budget spent", expansions, eps)
                if budget and expansions >= budget:
                    return self.stop("expansion budget spent", expansions, eps)
                _, negg, _, code = heapq.heappop(heap)
                g0 = -negg
                if code >= 0:
                    state = code
                    if g0 > self.g.get(state, math.inf) or (not final and state in self.closed):
                        continue
                else:
                    state = self.validate(-code - 1, eps)
                    if state is None:
                        continue
                    if not final and state in self.closed:
                        self.incons.add(state)
                        continue
                expansions += 1
                self.expand(state, heap, eps, final, n_prim)
            self.stats["expansions"] = expansions
            if final:
                break
            eps = max(1.0, eps - p.weight_step)
            for state in self.incons:
                heapq.heappush(heap, (0.0, -self.g[state], self.h(state), state))
            self.incons.clear()
            self.closed.clear()
            # re-key for the new weight, leaving out entries a better g has made stale
            g = self.g
            heap = [
                (-ng + eps * h, ng, h, code)
                for _, ng, h, code in heap
                if code < 0 or -ng <= g.get(code, math.inf)
            ]
            heapq.heapify(heap)
        self.stats["expansions"] = expansions
        self.stats["states"] = len(self.g)
        self.stats["weight"] = eps
        if self.best_goal is None:
            return Status.FAILED, (
                f"no path on a {self.cell:.3g} m x {len(self.headings)}-heading lattice "
                f"({expansions} states expanded)"
            )
        self.stats["optimal"] = True
        return Status.SOLVED, "optimal on the lattice"

    def reserve(self) -> float:
        """Time kept back for the final check of the path."""
        return 0.05 * self.problem.time_budget_s

    def stop(self, why: str, expansions: int, eps: float) -> tuple[Status, str]:
        self.stats["expansions"] = expansions
        self.stats["states"] = len(self.g)
        self.stats["weight"] = eps
        self.stats["optimal"] = False
        if self.best_goal is None:
            return Status.TIMEOUT, f"{why} after {expansions} expansions"
        return Status.SOLVED, f"{why} at weight {eps:g}: the cost is within that factor"

    def push_pending(self, heap, kind, g, a, b, h, eps) -> None:
        self.pending.append((kind, g, a, b))
        heapq.heappush(heap, (g + eps * h, -g, h, -len(self.pending)))

    def validate(self, index: int, eps: float) -> int | None:
        """Check a pending entry exactly; the state it reaches when it holds (goal
        entries update the solution and return None)."""
        kind, g, a, b = self.pending[index]
        if kind == 0:  # an edge: a = parent state, b = primitive
            di, dj, dk = self.prims.displacement(b)
            i, j, _ = _decode(a)
            target = _encode(i + di, j + dj, dk)
            if g >= self.g.get(target, math.inf):
                return None
            if g > self.g.get(a, math.inf) + self.prims.pflt[b, 0] + 1e-9:
                return None  # the parent has improved: a newer entry carries it
            key = a * self.prims.count + b
            if key in self.banned["edge"]:
                return None
            ok = self.checked.get(key)
            if ok is None:
                ok = self.checked[key] = self.free(self.motion_of(a, b), target)
            if not ok:
                return None
            self.g[target] = g
            self.parent[target] = b
            return target
        if kind == 1:  # a start connector
            state, _, poses = self.starts[a]
            if g >= self.g.get(state, math.inf) or a in self.banned["start"]:
                return None
            if not (self.space.rule_ok(poses, self.problem.validate_step) and self.free(poses)):
                return None
            self.g[state] = g
            self.parent[state] = -(a + 1)
            return state
        # a goal connector: a = lattice state (-1: the start), b = its motion
        if g >= self.g_goal or a in self.banned["goal"]:
            return None
        poses = self.goal_list[b]
        if not (self.space.rule_ok(poses, self.problem.validate_step) and self.free(poses)):
            return None
        self.g_goal = g
        self.best_goal = (a, b)
        self.stats["improvements"].append((round(self.elapsed(), 6), g))
        return None

    def expand(self, state: int, heap: list, eps: float, final: bool, n_prim: int) -> None:
        g_s = self.g[state]
        if not final:
            self.closed.add(state)
        join = self.goals.get(state)
        if join is not None and g_s + join[0] < self.g_goal and state not in self.banned["goal"]:
            self.goal_list.append(join[1])
            self.push_pending(heap, 2, g_s + join[0], state, len(self.goal_list) - 1, 0.0, eps)
        count = self.successors(state)
        g, parent, closed, incons = self.g, self.parent, self.closed, self.incons
        g_goal, banned, inf, push = self.g_goal, self.banned["edge"], math.inf, heapq.heappush
        for t, cost, h, st, prim in zip(*(a[:count].tolist() for a in self.out), strict=True):
            g_t = g_s + cost
            if g_t >= g.get(t, inf) or g_t + h >= g_goal:
                continue
            key = state * n_prim + prim
            if banned and key in banned:
                continue
            if st & _RULE:
                ok = self.checked.get(-key - 1)
                if ok is None:
                    ok = self.checked[-key - 1] = self.rule_ok(self.motion_of(state, prim))
                if not ok:
                    continue
            if st & _CHECK:
                ok = self.checked.get(key)
                if ok is None:
                    self.push_pending(heap, 0, g_t, state, prim, h, eps)
                    continue
                if not ok:
                    continue
            g[t] = g_t
            parent[t] = prim
            if not final and t in closed:
                incons.add(t)
            else:
                push(heap, (g_t + eps * h, -g_t, h, t))

    # ----- the path ---------------------------------------------------------------------------
    def solution(self) -> list[tuple[str, int, np.ndarray]]:
        """The motions of the best solution, start to goal: (kind, key, poses), kind
        "start", "edge" or "goal" with the key that bans it."""
        last, b = self.best_goal
        out = [("goal", last, self.goal_list[b])]
        state = last
        while state >= 0:
            code = self.parent[state]
            if code < 0:
                out.append(("start", -code - 1, self.starts[-code - 1][2]))
                break
            di, dj, _ = self.prims.displacement(code)
            i, j, _ = _decode(state)
            prev = _encode(i - di, j - dj, self._start_k(code))
            out.append(("edge", prev * self.prims.count + code, self.motion_of(prev, code)))
            state = prev
        return out[::-1]

    def join(self, motions: list[tuple[str, int, np.ndarray]]) -> np.ndarray:
        """One path of the motions' poses, headings wrapped, exactly from start to goal."""
        path = np.concatenate([motions[0][2]] + [poses[1:] for _, _, poses in motions[1:]])
        keep = np.concatenate([[True], np.any(np.abs(np.diff(path, axis=0)) > 0, axis=1)])
        path = path[keep]
        path[:, 2] = wrap(path[:, 2])
        path[0] = self.problem.start_pose
        path[-1] = self.goal
        return path

    def _start_k(self, prim: int) -> int:
        return int(np.searchsorted(self.prims.lo, prim, side="right") - 1)

    def final_check(self, path: np.ndarray) -> list[str]:
        space = self.space
        out = []
        if not space.rule_ok(path, self.problem.validate_step):
            out.append("leaves the region or breaks the heading rule")
        cert = space.certify(path)
        if not cert.collision_free:
            out.append(f"not certified free near segment {cert.contact_segment}")
        offset = space.heading_offset(path)
        out += motion_problems(path, self.motion, offset, self.problem.theta_max, self.fp.length)
        return out
