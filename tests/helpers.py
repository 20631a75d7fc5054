"""Helpers shared by the tests: random poses and the shapely oracle."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def oracle(scene, poses):
    """Shapely clearance and collision of each pose: the independent truth."""
    w, length = scene.tunnel.width, scene.tunnel.length
    walls = [
        shapely.box(-w / 2 - 100, 0, -w / 2, length),
        shapely.box(w / 2, 0, w / 2 + 100, length),
    ]
    out_d, out_c = [], []
    for k in scene.outline(poses):
        poly = shapely.Polygon(k)
        d = [poly.distance(wall) for wall in walls]
        hit = any(poly.intersects(wall) for wall in walls)
        for c in scene.obstacles:
            centre = shapely.Point(c.x, c.y)
            d.append(poly.distance(centre) - c.r)
            hit |= poly.distance(centre) <= c.r
        out_d.append(min(d))
        out_c.append(hit)
    return np.array(out_d), np.array(out_c)


def random_poses(scene, n, seed, spread=1.0):
    rng = np.random.default_rng(seed)
    half = scene.tunnel.width / 2
    y0, y1 = scene.tunnel.y_range
    th = scene.footprint.theta_max
    return np.column_stack(
        [
            rng.uniform(-half * spread, half * spread, n),
            rng.uniform(y0, y1, n),
            rng.uniform(-th, th, n),
        ]
    )


# ----- clean tunnel geometry: shapely oracles ----------------------------------------
def turn_backs(region) -> np.ndarray:
    """Ring vertices (K, 2) where the boundary turns back on itself: the tip of a
    zero-width spike or crack (of rock or of free space)."""
    out = []
    for poly in shapely.get_parts(region):
        for ring in (poly.exterior, *poly.interiors):
            p = np.asarray(ring.coords)[:-1]
            a = p - np.roll(p, 1, axis=0)
            b = np.roll(p, -1, axis=0) - p
            cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            scale = np.hypot(*a.T) * np.hypot(*b.T)
            back = (np.einsum("ij,ij->i", a, b) < 0) & (np.abs(cross) <= 1e-6 * scale)
            out.append(p[back])
    return np.concatenate(out) if out else np.zeros((0, 2))


def region_problems(region) -> list[str]:
    """Why a tunnel's free region is not one clean polygon: not a valid Polygon,
    spikes or cracks (turn-backs, or area that an opening of 1 micron changes)."""
    problems = []
    if not isinstance(region, shapely.Polygon) or not region.is_valid:
        kind = region.geom_type + ("" if region.is_valid else " (invalid)")
        problems.append(f"a {kind}, not one valid Polygon")
    tips = turn_backs(region)
    if len(tips):
        problems.append(f"{len(tips)} turn-backs, e.g. at {tips[0].round(4).tolist()}")
    # A zero-width crack of rock does not survive shrinking and growing the free
    # region (nor a zero-width spike of free space): the boundary changes length.
    opened = region.buffer(-1e-6, join_style="mitre").buffer(1e-6, join_style="mitre")
    if abs(opened.area - region.area) > 1e-6 * max(1.0, region.length):
        problems.append(f"opening changes the area by {opened.area - region.area:.3g}")
    if abs(opened.length - region.length) > 1e-3:
        problems.append(f"opening changes the boundary by {opened.length - region.length:.3g} m")
    return problems


def poses_near_walls(scene, n, rng, spread=0.35):
    """n poses (N, 3) whose origins lie within the footprint's reach of a wall,
    half of them near a corner of the walls; headings along the local axis,
    off it by U[-spread, spread] (rad)."""
    region = scene.map.region
    reach = scene.footprint.reach
    corners = []
    for poly in shapely.get_parts(region):
        for ring in (poly.exterior, *poly.interiors):
            p = np.asarray(ring.coords)[:-1]
            a = p - np.roll(p, 1, axis=0)
            b = np.roll(p, -1, axis=0) - p
            turn = np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(1)))
            corners.append(p[turn > math.radians(10)])
    corners = np.concatenate(corners)
    out = []
    while len(out) < n:
        if len(corners) and rng.random() < 0.5:
            base = corners[rng.integers(len(corners))]
        else:
            base = np.asarray(
                region.boundary.interpolate(rng.uniform(0, region.boundary.length)).coords[0]
            )
        r, phi = reach * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
        xy = base + r * np.array([math.cos(phi), math.sin(phi)])
        if not scene.map.contains(xy)[0]:
            continue
        heading = float(scene.map.axis_at(xy[None])[0][0])
        if rng.random() < 0.5:
            heading += math.pi
        out.append([xy[0], xy[1], heading + rng.uniform(-spread, spread)])
    return np.array(out)


def shapely_collides(scene, poses, eps=1e-6):
    """(collides, decided) of each pose by shapely: the footprint polygon meets
    the rock (outside the free region) or an obstacle. decided is False where
    the footprint is within eps of touching, where the two may differ."""
    region = scene.map.region
    box = shapely.box(*region.buffer(2 * scene.footprint.reach).bounds)
    solid = shapely.union_all([box.difference(region), *(o.geometry for o in scene.obstacles)])
    shapely.prepare(solid)
    feet = shapely.polygons(scene.footprint.outline(poses))
    hit = shapely.intersects(solid, feet)
    deep = shapely.area(shapely.intersection(feet, solid)) > eps**2
    gap = shapely.distance(feet, solid)
    decided = np.where(hit, deep, gap > eps)
    return hit, decided


def chamfer_triangles(scene) -> list:
    """The triangle of each chamfer of a drift network, found on the union of its
    drift bands: at the band corner nearest to `corner`, legs along its walls."""
    from tunnelbench.geometry.tunnel import drift_polygon

    bands = shapely.union_all([drift_polygon(a.points, a.width) for a in scene.map.axes])
    rings = [
        np.asarray(r.coords)[:-1]
        for g in shapely.get_parts(bands)
        for r in (g.exterior, *g.interiors)
    ]
    out = []
    for corner, legs in scene.tunnel.chamfers:
        d, ring, i = min(
            (float(np.hypot(*(r - corner).T).min()), r, int(np.hypot(*(r - corner).T).argmin()))
            for r in rings
        )
        p, a, b = ring[i], ring[i - 1] - ring[i], ring[(i + 1) % len(ring)] - ring[i]
        tri = [p, p + a / np.hypot(*a) * legs, p + b / np.hypot(*b) * legs]
        out.append((shapely.Polygon(tri), d))
    return out, bands


def generated_tunnel_problems(sc, rng, n_poses=24) -> list[str]:
    """What is wrong with a generated scenario's geometry (generator version 2):
    the free region is not one clean polygon; a cross-cut does not start on a
    vertex of the main drift's axis, or the axis graph links two axes by a gap;
    a chamfer is not cut; exact collision (FCL) and shapely disagree at poses
    near the walls and corners."""
    scene, name = sc.scene, sc.path.name
    tm = scene.map
    out = [f"{name}: region: {p}" for p in region_problems(tm.region)]
    main = tm.axes[0]
    for ax in tm.axes[1:]:
        if not (main.points == ax.points[0]).all(axis=1).any():
            out.append(f"{name}: {ax.name} does not start on a vertex of {main.name}")
    nodes, edges = tm._axis_graph
    gaps = [w for u, e in edges.items() for v, w in e if nodes[u][0] != nodes[v][0] and w != 0]
    if gaps:
        out.append(f"{name}: the axis graph links axes by gaps of {min(gaps):.2g} m and more")
    if getattr(scene.tunnel, "chamfers", ()):
        triangles, bands = chamfer_triangles(scene)
        for k, (tri, d) in enumerate(triangles):
            if d > 1e-3 or shapely.difference(tri, tm.region).area > 1e-9 * tri.area:
                out.append(f"{name}: tunnel.chamfers[{k}] is not cut")
        added = tm.region.area - bands.area
        expected = sum(t.area for t, _ in triangles)
        if abs(added - expected) > 1e-6 * max(1.0, expected):
            out.append(f"{name}: the chamfers add {added:.6g} m2, their triangles {expected:.6g}")
    poses = poses_near_walls(scene, n_poses, rng)
    hit, decided = shapely_collides(scene, poses)
    fcl = scene.collides(poses)
    word = {True: "collides", False: "free"}
    for i in np.flatnonzero(decided & (fcl != hit)):
        out.append(
            f"{name}: pose {poses[i].round(4).tolist()}: FCL {word[bool(fcl[i])]}, "
            f"shapely {word[bool(hit[i])]}"
        )
    if decided.mean() < 0.95:
        out.append(f"{name}: shapely cannot decide {(~decided).sum()} of {len(poses)} poses")
    return out


# ----- a throwaway third-party distribution ---------------------------------------
# A dist-info with entry_points.txt on a temporary path, as `pip install` of a
# user's planner package would leave it. It is put on sys.path before collection,
# so the conformance suite sees its planner like any other.
DEMO_PLANNER = "demo-straight"
_DEMO_SITE = None


def demo_site() -> Path:
    """The temporary site directory that holds the demo distribution."""
    global _DEMO_SITE
    if _DEMO_SITE is None:
        import shutil
        import tempfile

        site = Path(tempfile.mkdtemp(prefix="tb-demo-site-"))
        shutil.copy(Path(__file__).parent / "demo_plugin" / "tb_demo_straight.py", site)
        info = site / "tb_demo_straight-0.1.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(
            "Metadata-Version: 2.1\nName: tb-demo-straight\nVersion: 0.1\n"
        )
        (info / "entry_points.txt").write_text(
            f"[tunnelbench.planners]\n{DEMO_PLANNER} = tb_demo_straight:StraightLine\n"
        )
        _DEMO_SITE = site
    return _DEMO_SITE


def goal_missed_only(flags) -> bool:
    """An invalid run's flags (a record or Assessment.flags) say it missed the goal and
    nothing else: no collision, nothing the motion model forbids."""
    return bool(flags["goal_missed"]) and not (flags["collides"] or flags["not_drivable"])
