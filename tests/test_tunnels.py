"""Real tunnels: drifts, bends, junctions, chamfers, outline files, new obstacles (schema 2)."""

from __future__ import annotations

import dataclasses
import json
import math
import tracemalloc

import numpy as np
import pytest
import shapely
from helpers import SCENARIOS, poses_near_walls, region_problems, shapely_collides, turn_backs

from tunnelbench.bench.cli import main
from tunnelbench.bench.scenario import ScenarioError, load_scenario, load_scenario_variants
from tunnelbench.geometry import (
    PRESETS,
    Box,
    Circle,
    Drift,
    FieldParams,
    Footprint,
    Outline,
    PolygonObstacle,
    Scene,
    TunnelMap,
)
from tunnelbench.geometry.tunnel import ChamferError, fillet, medial_axis, wall_slabs

HEAD = (SCENARIOS / "paper-obstacle-free.toml").read_text()
ROBOT_ON = HEAD[HEAD.index("[robot]") : HEAD.index("[[queries]]")]


def v2(tunnel: str, queries: str, obstacles: str = "", extra: str = "") -> str:
    """A schema-2 scenario with the roadheader, its field and metrics."""
    return (
        'schema_version = 2\n[metadata]\nname = "t"\n'
        + tunnel
        + "\n"
        + ROBOT_ON
        + obstacles
        + "\n"
        + queries
        + extra
    )


BEND = """
[tunnel]
[[tunnel.drifts]]
name = "main"
centreline = [[0.0, 0.0], [0.0, 100.0], [-86.6025, 150.0]]
width = 6.0
bend_radius = 30.0
"""
BEND_QUERY = """
[[queries]]
name = "in"
start = [0.0, 10.0, 0.0]
goal = [0.0, 60.0, 0.0]
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def check_lines(capsys, path):
    code = main(["check", str(path)])
    return code, capsys.readouterr().err.strip().splitlines()


# ----- geometry -------------------------------------------------------------------
def test_fillet_puts_an_arc_of_the_radius_at_each_corner():
    pts = np.array([[0.0, 0.0], [0.0, 100.0], [100.0, 100.0]])
    out = fillet(pts, 30.0, 0.001)
    line = shapely.LineString(out)
    # The arc's centre is 30 m inside the corner; every arc point lies on its circle.
    centre = np.array([30.0, 70.0])
    arc = out[(out[:, 1] > 70) & (out[:, 0] < 30)]
    assert len(arc) > 10
    assert np.allclose(np.hypot(*(arc - centre).T), 30.0)
    assert line.length == pytest.approx(70 + 70 + math.pi * 30 / 2, rel=1e-5)
    with pytest.raises(ValueError, match="does not fit the corner at point 1"):
        fillet(np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0]]), 30.0, 0.001)


def test_a_vertex_that_goes_straight_on_survives_filleting():
    # A junction point 25 m past a 60 degree bend (its arc takes 17.3 m), 0.05 mm
    # off the straight as the generator's rounding leaves it: kept exactly.
    d = np.array([-math.sin(math.radians(60)), math.cos(math.radians(60))])
    junction = np.array([0.0, 100.0]) + 25 * d + [5e-5, 0.0]
    pts = np.array([[0.0, 0.0], [0.0, 100.0], junction, [0.0, 100.0] + 100 * d])
    drift = Drift("main", tuple(map(tuple, pts)), 6.0, 30.0)
    out = drift.filleted(0.01)
    assert (out == junction).all(axis=1).sum() == 1
    plain = fillet(np.delete(pts, 2, axis=0), 30.0, 0.01)
    assert len(out) == len(plain) + 1 and np.abs(np.delete(out, -2, axis=0) - plain).max() < 1e-3
    # Without straight_through the junction ends a segment that the arc does not fit.
    with pytest.raises(ValueError, match="does not fit the corner at point 1"):
        fillet(pts, 30.0, 0.01)
    # A junction on the arc cannot stay on the centre-line.
    on_arc = pts.copy()
    on_arc[2] = [0.0, 100.0] + 10 * d
    with pytest.raises(ValueError, match="does not fit the corner at point 1 of drift 'main'"):
        Drift("main", tuple(map(tuple, on_arc)), 6.0, 30.0).filleted(0.01)


def test_heading_limit_follows_the_bend_and_is_lifted_in_a_junction():
    pts = fillet(np.array([[0.0, 0.0], [0.0, 100.0], [-86.6025, 150.0]]), 30.0, 0.001)
    bend = TunnelMap.from_drifts([("main", pts, 6.0)])
    # After the bend the axis points 60 degrees left of +y (theta = +60 deg).
    after = np.array([[-60.0, 115.35, math.radians(60)], [0.0, 50.0, math.radians(60)]])
    off = bend.heading_offset(after)
    assert off[0] == pytest.approx(0.0, abs=1e-3) and off[1] == pytest.approx(math.radians(60))
    # Either way along the axis: facing back down the drift is on the axis too.
    assert bend.heading_offset(np.array([[0.0, 50.0, math.pi]]))[0] == pytest.approx(0.0)
    tee = TunnelMap.from_drifts(
        [
            ("main", np.array([[0.0, 0.0], [0.0, 100.0]]), 6.0),
            ("cross", np.array([[0.0, 50.0], [60.0, 50.0]]), 6.0),
        ]
    )
    assert tee.junctions.area == pytest.approx(18.0)  # the 3 x 6 m overlap
    assert tee.heading_offset(np.array([[1.5, 50.0, 1.2]]))[0] == 0.0
    assert tee.heading_offset(np.array([[0.0, 20.0, 1.2]]))[0] == pytest.approx(1.2)


def test_a_chamfer_cuts_the_rock_corner_of_a_junction():
    tee = [
        ("main", np.array([[0.0, 0.0], [0.0, 100.0]]), 6.0),
        ("cross", np.array([[0.0, 50.0], [60.0, 50.0]]), 6.0),
    ]
    plain = TunnelMap.from_drifts(tee)
    cut = TunnelMap.from_drifts(tee, chamfers=[(np.array([3.0, 47.0]), 4.0)])
    assert cut.region.area - plain.region.area == pytest.approx(8.0)  # a 4 x 4 / 2 triangle
    assert (
        cut.contains(np.array([[4.0, 45.5]]))[0] and not plain.contains(np.array([[4.0, 45.5]]))[0]
    )
    with pytest.raises(ValueError, match="not a rock corner"):
        TunnelMap.from_drifts(tee, chamfers=[(np.array([-3.0, 0.5]), 2.0)])  # a drift end


def skewed_tee(rotation: float, angle: float, legs: float = 2.0):
    """A 6 m main drift at `rotation` (rad from +y), a 5.5 m cross-cut leaving its
    axis at `angle` to the left, and chamfers of `legs` at its two rock corners."""
    d = np.array([-math.sin(rotation), math.cos(rotation)])
    e = np.array([-math.sin(rotation + angle), math.cos(rotation + angle)])
    main, cross = np.array([[0.0, 0.0], 100 * d]), np.array([50 * d, 50 * d + 40 * e])
    wall = shapely.LineString(main).offset_curve(3.0)
    corners = [
        shapely.get_coordinates(
            shapely.intersection(shapely.LineString(cross).offset_curve(k * 2.75), wall)
        )[0]
        for k in (-1.0, 1.0)
    ]
    return [("main", main, 6.0), ("cross", cross, 5.5)], [(c, legs) for c in corners]


def test_chamfers_of_skewed_junctions_are_exact_cuts():
    # A union with the triangle left its legs as zero-width spikes of rock, or the
    # triangle apart from the region, in 39 of these 40 junctions.
    rng = np.random.default_rng(0)
    for _ in range(40):
        rotation, angle = rng.uniform(0, math.pi), rng.uniform(0.9, 2.3)
        drifts, chamfers = skewed_tee(rotation, angle)
        plain = TunnelMap.from_drifts(drifts)
        cut = TunnelMap.from_drifts(drifts, chamfers=chamfers)
        assert region_problems(cut.region) == [], (rotation, angle)
        # Each corner is cut by a triangle with 2 m legs: sin(angle) x 2 for both.
        added = 2 * 0.5 * 2.0**2 * math.sin(angle)
        assert cut.region.area - plain.region.area == pytest.approx(added, rel=1e-9)
        assert len(turn_backs(cut.region)) == 0


def test_a_chamfer_that_cannot_be_cut_is_an_error_naming_it(tmp_path, capsys):
    tee = [
        ("main", np.array([[0.0, 0.0], [0.0, 100.0]]), 6.0),
        ("cross", np.array([[0.0, 50.0], [60.0, 50.0]]), 6.0),
        ("niche", np.array([[5.5, 44.0], [6.5, 44.0]]), 1.0),  # a room in the rock
    ]
    with pytest.raises(ChamferError, match=r"chamfers\[1\]: the cut at \(3, 47\)") as exc:
        TunnelMap.from_drifts(tee, chamfers=[(np.array([3.0, 53.0]), 2.0), ([3.0, 47.0], 10.0)])
    assert exc.value.index == 1
    # Cut into the niche, the region would be one polygon overlapping another.
    drifts = "".join(
        f'[[tunnel.drifts]]\nname = "{n}"\ncentreline = {p.tolist()}\nwidth = {w}\n'
        for n, p, w in tee
    )
    chamfers = "[[tunnel.chamfers]]\ncorner = [3.0, 53.0]\nlegs = 2.0\n"
    chamfers += "[[tunnel.chamfers]]\ncorner = [3.0, 47.0]\nlegs = 10.0\n"
    query = BEND_QUERY
    code, err = check_lines(capsys, write(tmp_path, v2("[tunnel]\n" + drifts + chamfers, query)))
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("s.toml: tunnel.chamfers[1]: the cut at (3, 47) with legs 10 m"), err
    chamfers = chamfers.replace("legs = 10.0", "legs = 70.0")
    code, err = check_lines(capsys, write(tmp_path, v2("[tunnel]\n" + drifts + chamfers, query)))
    assert code == 2 and err == [
        "s.toml: tunnel.chamfers[1]: legs 70 m exceed the wall beside the corner (47 m)"
    ]


def crack_and_wedge() -> shapely.Polygon:
    """A 40 m x 20 m room with a crack of rock 1 nm wide reaching 8 m into it
    from the floor, and a sharp wedge of rock (5 degrees) 16 m from its right wall."""
    t = math.tan(math.radians(5))
    return shapely.Polygon(
        [
            (0, 0), (16, 0), (16, 8), (16 + 1e-9, 0), (40, 0), (40, 10), (24, 10 + 8 * t),
            (40, 10 + 16 * t), (40, 20), (0, 20),
        ]
    )  # fmt: skip


def test_wall_slabs_stay_in_the_rock_at_a_crack_and_a_sharp_rock_corner():
    region = crack_and_wedge()
    assert region.is_valid and len(turn_backs(region)) == 1
    slabs = [shapely.Polygon(s) for s in wall_slabs(region, 0.07, 12.0)]
    assert all(shapely.area(shapely.intersection(region, g)) < 1e-12 for g in slabs)
    assert all(g.area > 0 and g.equals(shapely.convex_hull(g)) for g in slabs)
    # The wedge's rock is covered up to its tip and the walls are the slabs' edges.
    rock = shapely.union_all(slabs)
    t = math.tan(math.radians(5))
    assert rock.contains(shapely.Point(24.5, 10 + 8 * t))
    assert rock.buffer(1e-9).covers(region.boundary)


def test_fcl_agrees_with_shapely_at_a_crack_and_a_sharp_rock_corner():
    # Slabs mitred at the crack's tip and the wedge's reached into the free region.
    fp = Footprint.from_params(PRESETS["roadheader-table2"])
    room = Outline(crack_and_wedge(), (("a", ((4.0, 4.0), (36.0, 16.0))),))
    scene = Scene(tunnel=room, footprint=fp, field=FieldParams())
    poses = poses_near_walls(scene, 600, np.random.default_rng(3), spread=math.pi)
    hit, decided = shapely_collides(scene, poses)
    assert hit.sum() > 100 and (~hit).sum() > 100 and decided.mean() > 0.99
    assert (scene.collides(poses)[decided] == hit[decided]).all()
    # Beside the crack on either side, and along either wall of the wedge past its
    # tip, 3 cm off: free.
    t = math.tan(math.radians(5))
    tip = np.array([24.0, 10 + 8 * t])
    beside = [[16 - 0.03 - fp.W_b / 2, 2.0, 0.0], [16 + 0.03 + fp.W_b / 2, 2.0, 0.0]]
    for end, side in (((40.0, 10.0), -1.0), ((40.0, 10 + 16 * t), 1.0)):
        along = (np.asarray(end) - tip) / math.hypot(*(np.asarray(end) - tip))
        normal = side * np.array([-along[1], along[0]])  # away from the wedge
        origin = tip + (fp.W_b / 2 + 0.03) * normal + 1.0 * along
        beside.append([*origin, math.atan2(along[0], -along[1])])  # facing the tip
    beside = np.array(beside)
    feet = shapely.polygons(scene.outline(beside))
    rock = shapely.box(-10, -10, 50, 30).difference(scene.map.region)
    assert np.allclose(shapely.distance(feet, rock), 0.03)
    assert not scene.collides(beside).any()


def test_an_outline_with_a_zero_width_crack_is_one_polygon():
    # make_valid keeps the crack as a line beside the polygon; the region drops it.
    cracked = shapely.Polygon([(0, 0), (16, 0), (16, 8), (16, 0), (40, 0), (40, 20), (0, 20)])
    assert not cracked.is_valid
    tm = TunnelMap.from_outline(cracked, [("a", np.array([[4.0, 4.0], [36.0, 16.0]]))])
    assert isinstance(tm.region, shapely.Polygon) and region_problems(tm.region) == []
    assert tm.region.area == pytest.approx(800.0)


def test_medial_axis_of_an_l_shaped_outline():
    region = shapely.LineString([(0, 0), (0, 60), (60, 60)]).buffer(
        3.0, cap_style="flat", join_style="mitre"
    )
    lines = medial_axis(region)
    total = sum(shapely.LineString(p).length for p in lines)
    assert 100 < total < 125
    tm = TunnelMap.from_outline(region, None)
    assert all(a.width == pytest.approx(6.0, rel=0.02) for a in tm.axes)
    assert tm.heading_offset(
        np.array([[0.0, 20.0, 0.0], [30.0, 60.0, math.pi / 2]])
    ) == pytest.approx([0.0, 0.0], abs=1e-2)


def curved_scene():
    text = v2(
        BEND,
        BEND_QUERY,
        obstacles="""
[[obstacles]]
kind = "box"
name = "loader"
x = 2.2
y = 40.0
length = 8.0
width = 1.4
angle_deg = 0.0

[[obstacles]]
kind = "polygon"
name = "pile"
points = [[-2.9, 70.0], [-1.6, 71.0], [-2.2, 72.5], [-2.9, 72.0]]

[[obstacles]]
kind = "circle"
name = "prop"
x = 1.5
y = 85.0
r = 0.3
""",
    )
    return text


def oracle_free(scene):
    free = scene.map.region
    for o in scene.obstacles:
        free = free.difference(o.geometry)
    return free


def poses_along(scene, n, seed, spread=1.6):
    axis = scene.map.axes[0].line
    rng = np.random.default_rng(seed)
    s = rng.uniform(5, axis.length - 5, n)
    p = shapely.get_coordinates(shapely.line_interpolate_point(axis, s))
    q = shapely.get_coordinates(shapely.line_interpolate_point(axis, s + 0.1))
    heading = np.arctan2(-(q - p)[:, 0], (q - p)[:, 1])
    left = np.column_stack([-np.cos(heading), -np.sin(heading)])
    lateral = rng.uniform(-spread, spread, n)
    return np.column_stack([p + left * lateral[:, None], heading + rng.uniform(-0.25, 0.25, n)])


def test_fcl_agrees_with_shapely_in_a_bend_with_boxes_and_polygons(tmp_path):
    sc = load_scenario(write(tmp_path, curved_scene()))
    scene = sc.scene
    assert [type(o) for o in scene.obstacles] == [Box, PolygonObstacle, Circle]
    poses = poses_along(scene, 1500, seed=2)
    polys = shapely.polygons(scene.outline(poses))
    free = oracle_free(scene)
    truth = ~shapely.within(polys, free)
    hit = scene.collides(poses)
    assert truth.any() and (~truth).any()
    assert (hit == truth).all()
    d = scene.clearance(poses)
    expected = np.minimum(shapely.distance(polys, free.boundary), scene.footprint.W_b)
    # The circle's oracle is a 64-gon: allow its chord error.
    assert np.abs(d[~truth] - expected[~truth]).max() < 2e-3
    assert (d[truth] <= 1e-9).all()


def test_exact_predictor_is_the_maximum_over_a_dense_outline(tmp_path):
    sc = load_scenario(write(tmp_path, curved_scene()))
    scene = sc.scene
    poses = poses_along(scene, 300, seed=5, spread=1.0)
    risk = scene.risk(poses, mode="exact")
    dense = scene.footprint.sample_outline(0.005)
    from tunnelbench.geometry import body_to_world

    sampled = scene.potential(body_to_world(poses, dense)).max(axis=1) / scene.field.U_f
    # Never below a dense sampling of the outline, and converging to it.
    assert (risk >= sampled - 1e-9).all()
    assert np.abs(risk - sampled).max() < 0.02
    paper = scene.risk(poses, mode="paper")
    assert np.corrcoef(paper, risk)[0, 1] > 0.95


def test_5km_network_costs_no_more_per_pose_than_a_short_one():
    base = TunnelMap.corridor(6.0, 100.0)  # only to borrow nothing: networks below
    del base
    short_line = np.array([[0.0, 0.0], [0.0, 200.0]])
    long_line = np.array([[0.0, 0.0], [0.0, 200.0], [0.0, 2500.0], [2500.0, 2500.0]])
    from tunnelbench.geometry import Drift, DriftNetwork

    sc = load_scenario(SCENARIOS / "paper-obstacle-free.toml")
    scenes = []
    for line in (short_line, long_line):
        net = DriftNetwork((Drift("d", tuple(map(tuple, line)), 6.0, 40.0),))
        scenes.append(dataclasses.replace(sc.scene, tunnel=net))
    short, long = scenes
    assert long.map.length > 4900
    rng = np.random.default_rng(0)
    poses = np.column_stack(
        [rng.uniform(-1, 1, 2000), rng.uniform(20, 180, 2000), rng.uniform(-0.3, 0.3, 2000)]
    )
    for query in ("risk", "collides", "clearance", "heading_offset"):
        getattr(short, query)(poses[:5])
        getattr(long, query)(poses[:5])
        a, peak_a = _peak(lambda q=query: getattr(short, q)(poses))
        b, peak_b = _peak(lambda q=query: getattr(long, q)(poses))
        assert np.allclose(a, b, atol=1e-9), query
        assert peak_b <= 1.05 * peak_a + 65536, (query, peak_a, peak_b)


def _peak(fn):
    tracemalloc.start()
    tracemalloc.reset_peak()
    before = tracemalloc.get_traced_memory()[0]
    out = fn()
    peak = tracemalloc.get_traced_memory()[1] - before
    tracemalloc.stop()
    return out, peak


# ----- scenario files -------------------------------------------------------------
def test_a_bend_scenario_loads_and_its_queries_are_checked(tmp_path, capsys):
    p = write(tmp_path, v2(BEND, BEND_QUERY))
    assert main(["check", str(p)]) == 0
    assert "ok (1 queries)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("tunnel", "query", "expected"),
    [
        (
            BEND.replace("[0.0, 0.0], [0.0, 100.0], [-86.6025, 150.0]", "[0.0, 0.0]"),
            BEND_QUERY,
            "tunnel.drifts[0].centreline: needs at least 2 item(s) (got 1)",
        ),
        (
            BEND.replace("width = 6.0", "width = 0.0"),
            BEND_QUERY,
            "tunnel.drifts[0].width: must be > 0 (got 0)",
        ),
        (
            BEND.replace("width = 6.0", "width = -6.0"),
            BEND_QUERY,
            "tunnel.drifts[0].width: must be > 0 (got -6)",
        ),
        (
            BEND.replace("bend_radius = 30.0", "bend_radius = 90.0"),
            BEND_QUERY,
            "tunnel: bend_radius 90 does not fit the corner at point 1",
        ),
        (
            BEND,
            BEND_QUERY.replace("[0.0, 10.0, 0.0]", "[20.0, 10.0, 0.0]"),
            "queries[0].start (in): (20, 10) lies off the tunnel",
        ),
        (
            BEND,
            BEND_QUERY.replace("[0.0, 60.0, 0.0]", "[0.0, 60.0, 30.0]"),
            "queries[0].goal (in): heading 30 deg is 30 deg off the drift axis",
        ),
    ],
)
def test_check_rejects_bad_drifts_and_queries(tmp_path, capsys, tunnel, query, expected):
    code, err = check_lines(capsys, write(tmp_path, v2(tunnel, query)))
    assert code == 2
    assert len(err) == 1 and err[0].startswith("s.toml: ") and expected in err[0], err


def test_check_rejects_an_obstacle_outside_the_tunnel(tmp_path, capsys):
    ob = '[[obstacles]]\nkind = "circle"\nname = "lost"\nx = 30.0\ny = 20.0\nr = 0.5\n'
    code, err = check_lines(capsys, write(tmp_path, v2(BEND, BEND_QUERY, obstacles=ob)))
    assert code == 2 and err == ["s.toml: obstacles[0] (lost): lies outside the tunnel"]


def test_check_rejects_a_self_intersecting_polygon_obstacle(tmp_path, capsys):
    bowtie = "[[0.0, 20.0], [1.0, 21.0], [1.0, 20.0], [0.0, 21.0]]"
    ob = f'[[obstacles]]\nkind = "polygon"\npoints = {bowtie}\n'
    code, err = check_lines(capsys, write(tmp_path, v2(BEND, BEND_QUERY, obstacles=ob)))
    assert code == 2 and len(err) == 1
    assert "obstacles[0].polygon.points: is not a simple polygon (Self-intersection" in err[0]


def test_version_1_files_cannot_use_drifts(tmp_path, capsys):
    text = v2(BEND, BEND_QUERY).replace("schema_version = 2", "schema_version = 1")
    code, err = check_lines(capsys, write(tmp_path, text))
    assert code == 2 and err == ["s.toml: tunnel: drifts need schema_version = 2"]


OUTLINE_QUERY = """
[[queries]]
name = "q"
start = [0.0, 10.0, 0.0]
goal = [0.0, 40.0, 0.0]
"""


def outline_tunnel(name: str) -> str:
    return f'[tunnel]\noutline = "{name}"\n'


def t_outline():
    """A 6 m drift with a 3 x 4 m pillar in a widened part, and a cross-cut."""
    main_ = shapely.box(-3, 0, 3, 100)
    wide = shapely.box(-3, 50, 9, 60)
    cross = shapely.box(3, 70, 60, 76)
    region = shapely.union_all([main_, wide, cross]).difference(shapely.box(4, 53, 7, 57))
    return region


def test_outline_files_in_wkt_geojson_and_dxf(tmp_path, capsys):
    import ezdxf

    region = t_outline()
    (tmp_path / "o.wkt").write_text(region.wkt)
    (tmp_path / "o.geojson").write_text(
        json.dumps({"type": "Feature", "geometry": shapely.geometry.mapping(region)})
    )
    doc = ezdxf.new()
    msp = doc.modelspace()
    msp.add_lwpolyline(list(region.exterior.coords)[:-1], close=True)
    for hole in region.interiors:
        msp.add_lwpolyline(list(hole.coords)[:-1], close=True)
    doc.saveas(tmp_path / "o.dxf")
    areas = []
    for name in ("o.wkt", "o.geojson", "o.dxf"):
        sc = load_scenario(write(tmp_path, v2(outline_tunnel(name), OUTLINE_QUERY), f"{name}.toml"))
        assert sc.scene.map.kind == "outline"
        areas.append(sc.scene.map.region.area)
        # The pillar is rock: a pose on it collides.
        assert sc.scene.collides(np.array([[5.5, 55.0, 0.0]]))[0]
        # Axes from the medial axis: along the main drift the limit is about +y.
        assert sc.scene.heading_offset(np.array([[0.0, 20.0, 0.1]]))[0] == pytest.approx(
            0.1, abs=0.02
        )
    assert areas == pytest.approx([region.area] * 3)


def test_outline_with_given_axes(tmp_path):
    (tmp_path / "o.wkt").write_text(t_outline().wkt)
    axes = (
        '[[tunnel.axes]]\nname = "main"\ncentreline = [[0.0, 0.0], [0.0, 100.0]]\n'
        '[[tunnel.axes]]\nname = "cross"\ncentreline = [[0.0, 73.0], [60.0, 73.0]]\n'
    )
    sc = load_scenario(write(tmp_path, v2(outline_tunnel("o.wkt") + axes, OUTLINE_QUERY)))
    assert [a.name for a in sc.scene.map.axes] == ["main", "cross"]
    assert sc.scene.map.axes[1].width == pytest.approx(6.0, rel=0.05)
    assert not sc.scene.map.junctions.is_empty


def test_check_rejects_bad_outline_files(tmp_path, capsys):
    import ezdxf

    cases = {}
    cases["missing"] = ("none.wkt", "tunnel.outline: no such file")
    (tmp_path / "bow.wkt").write_text("POLYGON ((0 0, 10 100, 10 0, 0 100, 0 0))")
    cases["bowtie"] = (
        "bow.wkt",
        "tunnel.outline: bow.wkt: the outline is not a simple polygon (Self-intersection",
    )
    (tmp_path / "junk.wkt").write_text("POLYGON ((0 0, 1")
    cases["junk"] = ("junk.wkt", "tunnel.outline: cannot parse junk.wkt")
    (tmp_path / "bin.dxf").write_bytes(b"\x00\xff\x00 not a dxf")
    cases["binary"] = ("bin.dxf", "tunnel.outline: cannot read bin.dxf")
    doc = ezdxf.new()
    doc.modelspace().add_lwpolyline([(-3, 0), (3, 0), (3, 100), (-3, 100)], close=False)
    doc.saveas(tmp_path / "open.dxf")
    cases["open"] = ("open.dxf", "tunnel.outline: open.dxf: LWPOLYLINE")
    for name, (file, expected) in cases.items():
        p = write(tmp_path, v2(outline_tunnel(file), OUTLINE_QUERY), f"{name}.toml")
        code, err = check_lines(capsys, p)
        assert code == 2, name
        assert len(err) == 1 and err[0].startswith(f"{name}.toml: ") and expected in err[0], (
            name,
            err,
        )


def test_sweeps_reach_into_lists(tmp_path):
    ob = '[[obstacles]]\nkind = "box"\nname = "car"\nx = 2.0\ny = 40.0\nlength = 6.0\nwidth = 1.0\n'
    sweep = '\n[sweep]\nkey = "obstacles.0.width"\nvalues = [1.0, 1.5, 2.0]\n'
    variants = load_scenario_variants(
        write(tmp_path, v2(BEND, BEND_QUERY, obstacles=ob, extra=sweep))
    )
    assert [v.scene.obstacles[0].width for v in variants] == [1.0, 1.5, 2.0]
    assert [v.name for v in variants] == ["t[width=1]", "t[width=1.5]", "t[width=2]"]
    # A key that follows the swept one, and a label for the variants' names.
    follow = (
        sweep + 'label = "w"\n[[sweep.follow]]\nkey = "obstacles.0.x"\nvalues = [2.5, 2.25, 2.0]\n'
    )
    variants = load_scenario_variants(
        write(tmp_path, v2(BEND, BEND_QUERY, obstacles=ob, extra=follow), "f.toml")
    )
    assert [(o.width, o.x) for o in (v.scene.obstacles[0] for v in variants)] == [
        (1.0, 2.5),
        (1.5, 2.25),
        (2.0, 2.0),
    ]
    assert [v.name for v in variants] == ["t[w=1]", "t[w=1.5]", "t[w=2]"]
    bad = v2(BEND, BEND_QUERY, obstacles=ob, extra=sweep.replace("obstacles.0", "obstacles.3"))
    with pytest.raises(ScenarioError, match=r"sweep: no key 'obstacles\.3\.width'"):
        load_scenario_variants(write(tmp_path, bad, "b.toml"))


def test_routes_follow_the_axes_through_junctions():
    tm = TunnelMap.from_drifts(
        [
            ("main", np.array([[0.0, 0.0], [0.0, 100.0]]), 6.0),
            ("x", np.array([[0.0, 50.0], [60.0, 50.0]]), 6.0),
            ("y", np.array([[3.0, 80.0], [60.0, 80.0]]), 6.0),  # starts at the main's wall
        ]
    )
    r = tm.route(np.array([0.5, 10.0]), np.array([40.0, 50.5]))
    assert r.axes == (0, 1) and r.length == pytest.approx(80.0)
    r = tm.route(np.array([40.0, 80.0]), np.array([40.0, 50.5]))
    assert r.axes == (2, 0, 1) and r.length == pytest.approx(37 + 3 + 30 + 40)
    assert r.corridor(1.0).contains(shapely.Point(0.0, 65.0))
    assert not r.corridor(1.0).contains(shapely.Point(0.0, 20.0))
    lone = TunnelMap.from_drifts(
        [
            ("a", np.array([[0.0, 0.0], [0.0, 10.0]]), 6.0),
            ("b", np.array([[50.0, 0.0], [50.0, 10.0]]), 6.0),
        ]
    )
    with pytest.raises(ValueError, match="no chain of drift axes"):
        lone.route(np.array([0.0, 5.0]), np.array([50.0, 5.0]))
