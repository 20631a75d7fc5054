"""The predictor's compiled distance kernels against shapely, through the public API.

The oracle computes every distance with shapely (GEOS) from the tunnel's free
region and the obstacles' polygons, and applies the same field functions; the
predictor must agree to rounding, in both modes, in a bend with a box, a rock
pile and a prop, at the convex and reflex corners of a chamfered junction, and
in densely drawn tunnels (a bend whose centre-line has a point every metre, and
a 576-vertex DXF outline with digitising noise), where the kernels skip most
walls by their chunks' boxes and most points by their tiles' cells.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from helpers import SCENARIOS, dense_bend_scenario, write_dense_outline_scenario
from test_tunnels import curved_scene, poses_along, write

from tunnelbench.bench.scenario import load_scenario, load_scenario_variants
from tunnelbench.bench.study import sample_near_poses
from tunnelbench.geometry import Circle, body_to_world
from tunnelbench.geometry.field import obstacle_gap_field, wall_field


@pytest.fixture(scope="module")
def bend(tmp_path_factory):
    return load_scenario(write(tmp_path_factory.mktemp("bend"), curved_scene())).scene


@pytest.fixture(scope="module")
def junction():
    variants = load_scenario_variants(SCENARIOS / "mine-junction.toml")
    return next(v for v in variants if v.scene.map.wall_corners.min() < 0).scene  # chamfered


@pytest.fixture(scope="module")
def dense_bend(tmp_path_factory):
    path = tmp_path_factory.mktemp("dense") / "bend.toml"
    path.write_text(dense_bend_scenario())
    return load_scenario(path).scene


@pytest.fixture(scope="module")
def dense_outline(tmp_path_factory):
    scene = load_scenario(write_dense_outline_scenario(tmp_path_factory.mktemp("dense"))).scene
    assert scene.map.kind == "outline" and len(scene.map.walls) >= 500
    return scene


def _width(scene) -> float:
    widths = {a.width for a in scene.map.axes}
    assert len(widths) == 1  # the oracle's field needs one width: true of both scenes
    return widths.pop()


def wall_oracle(scene, points: np.ndarray) -> np.ndarray:
    """Signed distance of points to the walls: shapely's distance to the
    region's boundary, negative outside the region."""
    region = scene.map.region
    d = shapely.distance(shapely.points(points), region.boundary)
    return np.where(shapely.contains_xy(region, points[:, 0], points[:, 1]), d, -d)


def obstacle_oracle(scene, geoms: np.ndarray, signed: bool) -> np.ndarray:
    """Smallest gap of each geometry to any obstacle's rim: a circle's centre
    distance less its radius, else shapely's distance (negative inside, for
    points, when signed)."""
    out = np.full(len(geoms), np.inf)
    for o in scene.obstacles:
        if isinstance(o, Circle):
            gap = shapely.distance(geoms, shapely.Point(o.x, o.y)) - o.r
        else:
            gap = shapely.distance(geoms, o.geometry)
            if signed:
                gap = np.where(shapely.contains(o.geometry, geoms), -shapely.distance(
                    geoms, o.geometry.exterior), gap)  # fmt: skip
        out = np.minimum(out, gap)
    return out


def field_oracle(scene, wall_d: np.ndarray, obstacle_gap: np.ndarray) -> np.ndarray:
    f = scene.field
    u = wall_field(wall_d, _width(scene), f, far="centre")
    return np.maximum(u, obstacle_gap_field(np.minimum(obstacle_gap, 2 * f.R_de), f))


def near_poses(scene_or_sc, n, seed):
    return sample_near_poses(scene_or_sc, n, 0.2 * scene_or_sc.scene.footprint.W_b, seed)


@pytest.mark.parametrize("which", ["bend", "junction", "dense_bend", "dense_outline"])
def test_potential_agrees_with_shapely(which, request):
    scene = request.getfixturevalue(which)
    rng = np.random.default_rng(4)
    x0, y0, x1, y1 = scene.map.region.bounds
    pts = rng.uniform((x0 - 2, y0 - 2), (x1 + 2, y1 + 2), (20000, 2))
    pts = pts[shapely.distance(shapely.points(pts), scene.map.region) < 1.5]  # near the tunnel
    assert len(pts) > 2000
    expected = field_oracle(
        scene, wall_oracle(scene, pts), obstacle_oracle(scene, shapely.points(pts), signed=True)
    )
    assert scene.potential(pts) == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_exact_risk_agrees_with_shapely_in_a_bend_with_obstacles(bend):
    poses = poses_along(bend, 3000, seed=8, spread=1.6)
    _exact_agrees(bend, poses)


def test_exact_risk_agrees_with_shapely_at_junction_corners(junction):
    poses = near_poses(SimpleNamespace(scene=junction), 3000, 3)  # it reads .scene only
    _exact_agrees(junction, poses)


@pytest.mark.parametrize("which", ["dense_bend", "dense_outline"])
def test_exact_risk_agrees_with_shapely_on_densely_drawn_walls(which, request):
    """Many short wall segments near each pose: the chunks and cells that let
    the kernel skip most of them must not change the answer."""
    scene = request.getfixturevalue(which)
    near = near_poses(SimpleNamespace(scene=scene), 1500, 6)  # half around the car
    _exact_agrees(scene, np.concatenate([poses_along(scene, 1500, seed=9, spread=1.6), near]))


@pytest.mark.parametrize("which", ["bend", "dense_outline"])
def test_tile_cells_lie_wholly_on_their_side(which, request):
    """A cell that the exact kernel trusts to be free (or rock) holds no wall."""
    scene = request.getfixturevalue(which)
    pred = scene._predictor
    pred.risk(poses_along(scene, 300, seed=1, spread=1.6), mode="exact")  # build tiles
    t = pred._tiles
    flag = t.cell_flag.view.reshape(t.count, t.side, t.side)
    tile, i, j = np.nonzero(flag)
    pick = np.random.default_rng(2).choice(len(tile), 3000)
    tile, i, j = tile[pick], i[pick], j[pick]
    corner = t.cell_xy.view[tile] + np.column_stack([i, j]) * t.cell
    pts = corner + np.random.default_rng(3).uniform(0, t.cell, (len(tile), 2))
    inside = shapely.contains_xy(scene.map.region, pts[:, 0], pts[:, 1])
    assert (flag[tile, i, j] > 0).any() and (flag[tile, i, j] < 0).any()
    assert np.array_equal(inside, flag[tile, i, j] > 0)


def _exact_agrees(scene, poses):
    outlines = scene.outline(poses)
    rings = shapely.linearrings(outlines)
    region = scene.map.region
    walls = region.boundary
    gap = shapely.distance(rings, walls)
    deep = ~shapely.contains_xy(region, poses[:, 0], poses[:, 1]) | (gap <= 0)
    flat = outlines.reshape(-1, 2)
    past = np.maximum(-wall_oracle(scene, flat), 0.0).reshape(outlines.shape[:2]).max(axis=1)
    wall_d = np.where(deep, -past, gap)
    assert deep.any() and (~deep).any()
    expected = field_oracle(scene, wall_d, obstacle_oracle(scene, rings, signed=False))
    got = scene.risk(poses, mode="exact") * scene.field.U_f
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("which", ["bend", "junction", "dense_bend", "dense_outline"])
def test_paper_risk_is_algorithm_1_with_shapely_distances(which, request):
    """Algorithm 1 written out: sample the outline, snap each sample to the
    nearest grid node, read the composite field there (shapely distances),
    take the maximum. The kernel steps samples in fixed point and reads a
    stored grid of the composite field; neither may change the answer."""
    scene = request.getfixturevalue(which)
    f = scene.field
    # Half of them around the obstacles (sample_near_poses reads .scene only).
    near = near_poses(SimpleNamespace(scene=scene), 1500, 5)
    poses = np.concatenate([poses_along(scene, 300, seed=21, spread=1.6), near])
    pts = body_to_world(poses, scene.footprint.sample_outline(f.paper_spacing))
    x0, y0 = scene.map.bounds[:2]
    g = f.paper_grid
    nodes = np.stack(
        [
            x0 + np.floor((pts[..., 0] - x0) / g + 0.5) * g,
            y0 + np.floor((pts[..., 1] - y0) / g + 0.5) * g,
        ],
        axis=-1,
    ).reshape(-1, 2)
    u = field_oracle(
        scene, wall_oracle(scene, nodes), obstacle_oracle(scene, shapely.points(nodes), signed=True)
    )
    literal = u.reshape(pts.shape[:2]).max(axis=1) / f.U_f
    assert scene.risk(poses, mode="paper") == pytest.approx(literal, rel=1e-9, abs=1e-12)


def test_signed_wall_distance_agrees_with_shapely_in_generated_networks(tmp_path, capsys):
    """Generated networks have zero-width cracks of rock where a cross-cut's wall
    meets a drift's: free on both sides, with corners that turn back along
    themselves. The sign must still be shapely's (it was wrong beside them, and
    the planners refused free goals in 21 of 100 generated network problems)."""
    from tunnelbench.bench.cli import main
    from tunnelbench.geometry import kernels

    assert main(["generate", "network", "--count", "6", "--seed", "1", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    cracks = 0
    for path in sorted(tmp_path.glob("*.toml")):
        scene = load_scenario(path).scene
        m = scene.map
        cracks += int((m.wall_corners < 0).any())
        rng = np.random.default_rng(0)
        x0, y0, x1, y1 = m.region.bounds
        pts = rng.uniform((x0 - 2, y0 - 2), (x1 + 2, y1 + 2), (20000, 2))
        pts = np.ascontiguousarray(pts[shapely.distance(shapely.points(pts), m.region) < 1.5])
        groups = scene._predictor._groups(pts)
        d = kernels.signed_wall_distance(
            pts, groups.group, m.walls, m.wall_corners, groups.chunks, groups.cseg, groups.cbox,
            groups.seg, np.empty(len(pts), dtype=np.int64),
        )  # fmt: skip
        assert d == pytest.approx(wall_oracle(scene, pts), abs=1e-9), path.name
    assert cracks
