"""Path figures of any tunnel and the time-against-length figure.

What a figure draws is tested through the functions that extract it (walls,
rock, obstacles, the field grid, the profiles), not through pixels; the
PNGs are only checked to be written.
"""

from __future__ import annotations

import dataclasses
import math
import time
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import shapely
from helpers import SCENARIOS

from tunnelbench.bench.report import figures
from tunnelbench.bench.report.sections import is_length_sweep
from tunnelbench.bench.report.tables import run_frame
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.geometry import Drift, DriftNetwork, Outline

HEAD = (SCENARIOS / "paper-obstacle-free.toml").read_text()
ROBOT_ON = HEAD[HEAD.index("[robot]") : HEAD.index("[[queries]]")]

BEND = (
    """schema_version = 2
[metadata]
name = "bend"

[tunnel]
[[tunnel.drifts]]
name = "main"
centreline = [[0.0, 0.0], [0.0, 60.0], [-51.9615, 90.0]]
width = 6.0
bend_radius = 30.0

"""
    + ROBOT_ON.replace(
        "[field]",
        """[[obstacles]]
kind = "box"
name = "loader"
x = 2.2
y = 20.0
length = 8.0
width = 1.4

[[obstacles]]
kind = "polygon"
name = "pile"
points = [[-3.05, 34.0], [-1.9, 35.0], [-2.3, 36.5], [-3.05, 36.0]]

[[obstacles]]
kind = "circle"
name = "prop"
x = -38.2
y = 83.8
r = 0.3

[field]""",
    )
    + """
[[queries]]
name = "through"
start = [0.0, 10.0, 0.0]
goal = [-30.0, 77.32, 60.0]
"""
)


@pytest.fixture(scope="module")
def bend(tmp_path_factory):
    path = tmp_path_factory.mktemp("bend") / "bend.toml"
    path.write_text(BEND)
    return load_scenario(path)


def along_axis(scene, s0, s1, n, lateral=0.0):
    """Poses along the first drift's axis from station s0 to s1, facing along it."""
    line = scene.map.axes[0].line
    s = np.linspace(s0, s1, n)
    p = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
    q = shapely.get_coordinates(shapely.line_interpolate_point(line, s + 0.01))
    d = q - p
    heading = np.arctan2(-d[:, 0], d[:, 1])
    left = np.column_stack([-np.cos(heading), -np.sin(heading)])
    return np.column_stack([p + left * lateral, heading])


def runs_of(name, query, paths):
    runs = [
        {
            "scenario": name,
            "query": query,
            "planner": variant,
            "variant": variant,
            "motion_class": "machine",
            "repeat": 0,
            "seed": 0,
            "status": "solved",
            "valid": True,
            "time_s": 0.1 * (i + 1),
            "metrics": {},
            "path": path.tolist(),
        }
        for i, (variant, path) in enumerate(paths.items())
    ]
    return run_frame(runs)


def union_length(lines):
    return shapely.union_all([shapely.LineString(w) for w in lines]).length


# ----- what is drawn ------------------------------------------------------------------
def test_the_walls_drawn_are_the_region_boundary_inside_the_window(bend):
    scene = bend.scene
    bounds = (-40.0, 20.0, 5.0, 85.0)
    layers = figures.scene_layers(scene, bounds)
    truth = shapely.intersection(scene.map.region.boundary, shapely.box(*bounds))
    drawn = shapely.union_all([shapely.LineString(w) for w in layers.walls])
    assert drawn.length == pytest.approx(truth.length, rel=1e-9)
    assert shapely.symmetric_difference(drawn, truth).length < 1e-6
    # Both walls of the bend are curved: far more vertices than a straight corridor's.
    assert sum(len(w) for w in layers.walls) > 50
    # Rock is the window outside the free region, and never covers it.
    assert layers.rock.area == pytest.approx(
        shapely.box(*bounds).area
        - shapely.intersection(scene.map.region, shapely.box(*bounds)).area
    )
    assert shapely.intersection(layers.rock, scene.map.region).area < 1e-6


def test_obstacles_are_drawn_from_their_geometry(bend):
    layers = figures.scene_layers(bend.scene, (-40.0, 0.0, 5.0, 95.0))
    kinds = {o.kind: g for o, g in layers.obstacles}
    assert set(kinds) == {"box", "polygon", "circle"}
    for kind in ("box", "polygon"):
        patch = figures._polygon_patch(kinds[kind], facecolor="0.8")
        drawn = shapely.Polygon(patch.get_path().vertices)  # the map is world (x, y)
        assert drawn.symmetric_difference(kinds[kind]).area < 1e-9
    # An obstacle outside the window is left out.
    far = figures.scene_layers(bend.scene, (-40.0, 45.0, 5.0, 70.0))
    assert [o.name for o, _ in far.obstacles] == []


def test_pillar_holes_are_walls_and_rock(bend):
    region = shapely.box(-3, 0, 9, 60).difference(shapely.box(2, 20, 5, 30))
    axes = (("main", ((0.0, 0.0), (0.0, 60.0))), ("side", ((6.0, 0.0), (6.0, 60.0))))
    scene = dataclasses.replace(bend.scene, tunnel=Outline(region, axes), obstacles=())
    bounds = (-5.0, 10.0, 11.0, 40.0)
    layers = figures.scene_layers(scene, bounds)
    pillar = shapely.box(2, 20, 5, 30)
    drawn = shapely.union_all([shapely.LineString(w) for w in layers.walls])
    assert shapely.covers(drawn.buffer(1e-9), pillar.exterior)
    assert layers.rock.contains(pillar.centroid)
    assert shapely.intersection(layers.rock, pillar).area == pytest.approx(pillar.area)


def test_a_corridor_draws_its_two_straight_walls(roadheader):
    view = figures.figure_view(
        roadheader.scene, np.array([roadheader.queries[0].start, roadheader.queries[0].goal]), []
    )
    assert view.corridor and not view.wide  # 7.4 m across, its window along y is longer
    layers = figures.scene_layers(roadheader.scene, view.bounds)
    xs = sorted({round(float(x), 9) for w in layers.walls for x in w[:, 0]})
    assert xs == [-3.0, 3.0]
    assert union_length(layers.walls) == pytest.approx(2 * (view.bounds[3] - view.bounds[1]))


def test_the_field_is_sampled_inside_the_region_only(bend):
    view = figures.View((-40.0, 20.0, 5.0, 85.0), corridor=False)
    xx, yy, u = figures.field_grid(bend.scene, view)
    assert u.size <= 1.1 * figures.FIELD_NODES
    inside = bend.scene.map.contains(np.column_stack([xx.ravel(), yy.ravel()])).reshape(u.shape)
    assert np.isnan(u[~inside]).all() and np.isfinite(u[inside]).all()
    assert inside.mean() > 0.05


def test_the_window_holds_every_footprint_and_turns_with_the_tunnel(bend):
    scene = bend.scene
    q = bend.queries[0]
    path = along_axis(scene, 10.0, 95.0, 400)
    ends = np.array([q.start, q.goal])
    view = figures.figure_view(scene, ends, [path])
    box = view.box
    assert shapely.covers(box, shapely.multipoints(scene.outline(path).reshape(-1, 2)))
    assert view.wide == ((view.bounds[2] - view.bounds[0]) >= (view.bounds[3] - view.bounds[1]))


def test_profiles_measure_from_the_local_axis(bend):
    scene = bend.scene
    path = along_axis(scene, 5.0, 100.0, 500, lateral=0.5)
    along, lateral, heading, junction = figures.path_profile(scene, path)
    assert along[-1] == pytest.approx(
        float(np.hypot(*np.diff(path[:, :2], axis=0).T).sum()), rel=1e-9
    )
    assert np.abs(lateral - 0.5).max() < 0.02  # the arcs are chords of 1 cm tolerance
    assert np.abs(heading).max() < 3.0  # degrees: one chord of the fillet at most
    assert not junction.any()
    # Driving backwards along the axis keeps the offsets (two-way axes), mirrored laterally.
    back = path[::-1].copy()
    back[:, 2] = np.angle(np.exp(1j * (back[:, 2] + math.pi)))
    _, lat_b, head_b, _ = figures.path_profile(scene, back)
    assert np.abs(lat_b + 0.5).max() < 0.02 and np.abs(head_b).max() < 3.0


def test_a_corridor_profile_is_y_x_and_theta(roadheader):
    path = np.array([[0.1, 5.0, 0.05], [0.2, 6.0, -0.02]])
    along, lateral, heading, junction = figures.path_profile(roadheader.scene, path)
    assert along.tolist() == [5.0, 6.0] and lateral.tolist() == [0.1, 0.2]
    assert heading == pytest.approx(np.degrees([0.05, -0.02])) and not junction.any()


def test_subsample_bounds_the_poses_and_keeps_the_ends():
    path = np.column_stack([np.zeros(100_001), np.linspace(0, 1000, 100_001), np.zeros(100_001)])
    sub = figures.subsample(path)
    assert len(sub) <= figures.MAX_DRAWN_POSES
    assert (sub[0] == path[0]).all() and (sub[-1] == path[-1]).all()
    assert figures.subsample(path[:10]).shape == (10, 3)


# ----- maps: x to the right, y up, the figure shaped by the window ----------------------
def _map_checks(fig, path):
    """The map axis shows world x across and y up, increasing, at equal aspect."""
    ax = fig.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 < x1 and y0 < y1  # x grows to the right, y upwards: nothing inverted
    assert ax.get_aspect() == 1.0
    assert x0 <= path[:, 0].min() and path[:, 0].max() <= x1
    assert y0 <= path[:, 1].min() and path[:, 1].max() <= y1
    # the path is drawn as world (x, y): its line's data are the poses' x and y
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == len(path)]
    assert any(
        np.allclose(ln.get_xdata(), path[:, 0]) and np.allclose(ln.get_ydata(), path[:, 1])
        for ln in lines
    )
    assert ax.get_xlabel().startswith("x") and ax.get_ylabel().startswith("y")
    fig.canvas.draw()  # lays the figure out and applies the aspect
    w_in, h_in = fig.get_size_inches()
    box = ax.get_position()
    return box.width * w_in / (box.height * h_in), (w_in, h_in)


def test_a_tall_window_is_a_tall_map_beside_the_profiles(bend):
    path = along_axis(bend.scene, 10.0, 95.0, 300)
    frame = runs_of("bend", "through", {"pf-astar": path})
    fig = figures.draw_path_figure(bend.scene, bend.queries[0], frame, {}, "bend")
    map_ratio, _ = _map_checks(fig, path)
    q = bend.queries[0]
    view = figures.figure_view(bend.scene, np.array([q.start, q.goal]), [path])
    x0, y0, x1, y1 = view.bounds
    assert not view.wide and map_ratio == pytest.approx((x1 - x0) / (y1 - y0), rel=0.02)
    map_box, profile_box = fig.axes[0].get_position(), fig.axes[1].get_position()
    assert map_box.x1 <= profile_box.x0  # the profiles stand beside the map


def test_a_wide_window_is_a_wide_map_above_the_profiles(bend):
    # a drift along x: the window is wide, so the figure is too
    line = ((0.0, 0.0), (300.0, 0.0))
    scene = dataclasses.replace(
        bend.scene, tunnel=DriftNetwork((Drift("main", line, 6.0, 0.0),)), obstacles=()
    )
    path = along_axis(scene, 10.0, 290.0, 300)
    query = SimpleNamespace(start=tuple(path[0]), goal=tuple(path[-1]))
    fig = figures.draw_path_figure(scene, query, runs_of("x", "q", {"pf-astar": path}), {}, "x")
    map_ratio, (w_in, h_in) = _map_checks(fig, path)
    assert map_ratio > 3 and w_in > h_in
    assert fig.axes[0].get_position().y0 >= fig.axes[1].get_position().y1  # map on top


def test_a_corridor_is_drawn_upright(roadheader):
    q = roadheader.queries[0]
    path = np.linspace(q.start, q.goal, 50)
    frame = runs_of(roadheader.name, q.name, {"pf-astar": path})
    fig = figures.draw_path_figure(roadheader.scene, q, frame, {}, "corridor")
    _map_checks(fig, path)
    x0, x1 = fig.axes[0].get_xlim()
    assert x0 < -3.0 and 3.0 < x1  # both walls, left to right


# ----- the figures are written ----------------------------------------------------------
def test_path_figure_of_a_bend_with_a_box_and_a_polygon(bend, tmp_path):
    scene = bend.scene
    paths = {
        "pf-astar": along_axis(scene, 10.0, 95.0, 2000),
        "hybrid-astar": along_axis(scene, 10.0, 95.0, 2000, lateral=-0.3),
    }
    frame = runs_of("bend", "through", paths)
    colours = figures.variant_colours(sorted(paths))
    out = figures.path_figure(
        scene, bend.queries[0], frame, colours, tmp_path / "bend.png", "bend: through"
    )
    assert out.stat().st_size > 20_000


def test_a_1_km_path_renders_in_a_few_seconds(bend, tmp_path):
    line = ((0.0, 0.0), (0.0, 600.0), (-519.615, 900.0))
    drift = DriftNetwork((Drift("main", line, 6.0, 30.0),))
    scene = dataclasses.replace(bend.scene, tunnel=drift, obstacles=bend.scene.obstacles[:2])
    poses = along_axis(scene, 5.0, 1005.0, 100_000)  # 1 cm steps
    query = SimpleNamespace(start=tuple(poses[0]), goal=tuple(poses[-1]))
    frame = runs_of("long", "through", {"pf-astar": poses})
    t0 = time.perf_counter()
    figures.path_figure(scene, query, frame, {}, tmp_path / "long.png", "long")
    assert time.perf_counter() - t0 < 10.0  # about 1 s alone on the machine; 2 cores shared
    assert (tmp_path / "long.png").stat().st_size > 10_000


# ----- time against a length ------------------------------------------------------------
def scaling_frame():
    rows = []
    for length in (50, 100, 200, 500, 1000):
        for variant, per_m in (("pf-astar", 0.001), ("grid-astar", 0.0001)):
            for repeat in range(3):
                valid = not (variant == "grid-astar" and length == 1000)
                rows.append(
                    {
                        "scenario": f"long[length={length}]",
                        "query": "q",
                        "planner": variant,
                        "variant": variant,
                        "motion_class": "machine",
                        "repeat": repeat,
                        "seed": repeat,
                        "status": "solved" if valid else "timeout",
                        "valid": valid,
                        "time_s": per_m * length * (1 + 0.1 * repeat),
                        "sweep": {"queries.0.length": float(length)},
                        "metrics": {"straight_m": float(length)},
                    }
                )
    return run_frame(rows)


def test_scaling_table_takes_medians_over_valid_runs():
    table = figures.scaling_table(scaling_frame(), "queries.0.length")
    assert len(table) == 10 and set(table["runs"]) == {3}
    pf = table[table["variant"] == "pf-astar"]
    assert pf["time_s_median"].to_numpy() == pytest.approx(
        0.001 * 1.1 * np.array([50, 100, 200, 500, 1000])
    )
    grid = table[table["variant"] == "grid-astar"].set_index("x")
    assert math.isnan(grid.loc[1000.0, "time_s_median"]) and grid.loc[1000.0, "valid_runs"] == 0
    # A numeric column works the same way.
    by_column = figures.scaling_table(scaling_frame(), "straight_m")
    assert by_column[["variant", "x", "time_s_median"]].equals(
        table[["variant", "x", "time_s_median"]]
    )


def test_scaling_figure_is_written(tmp_path):
    out = figures.scaling_figure(
        scaling_frame(), "queries.0.length", {}, tmp_path / "scaling.png", "long"
    )
    assert out.stat().st_size > 10_000


def test_the_log_log_figure_goes_with_length_sweeps():
    def frame(values):
        return pd.DataFrame({"sweep": [{"k": v} for v in values]})

    assert is_length_sweep("queries.0.length", frame([1.0, 2.0]))
    assert is_length_sweep("tunnel.drifts.0.Length_m", frame([1.0, 2.0]))
    assert is_length_sweep(
        "queries.0.goal.1",
        frame([]).assign(sweep=[{"queries.0.goal.1": 55.0}, {"queries.0.goal.1": 1005.0}]),
    )
    assert not is_length_sweep(
        "tunnel.width", frame([]).assign(sweep=[{"tunnel.width": 5.0}, {"tunnel.width": 7.0}])
    )
    assert not is_length_sweep("x", pd.DataFrame({"sweep": [{"x": -1.0}, {"x": 100.0}]}))


def test_a_length_sweep_section_draws_the_log_log_figure(tmp_path):
    from tunnelbench.bench.report.sections import ReportContext, draw_deferred, sweeps_section
    from tunnelbench.bench.report.tables import summary_table

    frame = scaling_frame()
    ctx = ReportContext(tmp_path, [], [], frame, summary_table(frame), {})
    lines = sweeps_section(ctx)
    draw_deferred(ctx, processes=2)()  # the figures are drawn by two forked workers
    png = tmp_path / "figures" / "scaling_long_queries.0.length.png"
    assert png.is_file() and f"(figures/{png.name})" in "\n".join(lines)
