"""The one planning space: region, heading rule, sampling, primitives and motions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from helpers import SCENARIOS

from tunnelbench.bench.scenario import load_scenario, load_scenario_variants
from tunnelbench.geometry import validate_path, wrap
from tunnelbench.geometry.motion import segments
from tunnelbench.geometry.space import PlanningSpace

WITNESSES = Path(__file__).parent / "data" / "witnesses-v1"
WITNESSED = [
    ("gen-network-s1-0046", "turn-2", "w-0046-turn-2"),
    ("gen-network-s1-0020", "turn-2", "w-0020-turn-2"),
    ("gen-network-s1-0026", "turn-1", "w-0026-turn-1"),
    ("gen-network-s1-0042", "turn-1", "w-0042-turn-1"),
    ("mine-junction-chamfer-2", "back-out", "w-mine-junction-chamfer-2-back-out"),
]


def space_of(sc, name=None):
    q = next(q for q in sc.queries if name is None or q.name == name)
    return PlanningSpace.build(sc.scene, q.start_pose, q.goal_pose, sc.scene.footprint.theta_max)


@pytest.fixture(scope="module")
def junction():
    return load_scenario(WITNESSES / "mine-junction-chamfer-2.toml")


def test_corridor_region_is_the_corridor_within_its_range(roadheader):
    sp = space_of(roadheader)
    half = roadheader.scene.tunnel.width / 2
    lo, hi = roadheader.scene.tunnel.y_range
    x0, y0, x1, y1 = sp.bounds
    assert x0 == pytest.approx(-half) and x1 == pytest.approx(half)
    assert y0 == pytest.approx(lo) and y1 == pytest.approx(hi)
    assert sp.area_m2 == pytest.approx(2 * half * (hi - lo))


@pytest.mark.parametrize("scenario, query, witness", WITNESSED)
def test_region_holds_the_witness_paths(scenario, query, witness):
    """The five problems that every planner failed: their witness paths lie in the
    region and keep the heading rule, so the space cannot be what stops a planner."""
    sc = load_scenario(WITNESSES / f"{scenario}.toml")
    sp = space_of(sc, query)
    path = np.loadtxt(WITNESSES / f"{witness}.csv", delimiter=",", skiprows=1)
    dense = sp.dense(path, 0.05)
    assert sp.inside(dense).all()
    assert sp.heading_ok(dense).all()
    assert sp.region.geom_type == "Polygon"


def test_region_grows_with_the_route_not_the_mine():
    """long-drift: 50 m to 1 km of drift, the query along it; the region's area
    per metre of route stays within 2x."""
    variants = load_scenario_variants(SCENARIOS / "long-drift.toml")
    assert len(variants) >= 3
    spaces = [space_of(v) for v in variants]
    per_m = [sp.area_m2 / sp.route_length_m for sp in spaces]
    lengths = [sp.route_length_m for sp in spaces]
    assert max(lengths) > 10 * min(lengths)
    assert max(per_m) < 2 * min(per_m)


def test_candidate_routes_reach_beyond_the_shortest(junction):
    """The turn into the cross-cut: the region holds the cross-cut and the main drift
    past the junction (a candidate way backs past it and turns), not only the
    shortest way's bands."""
    sp = space_of(junction, "turn-right")
    assert sp.route is not None
    corridor = sp.route.corridor(0.0)
    assert sp.area_m2 > 1.2 * corridor.area


def test_sampled_poses_lie_in_the_region_and_keep_the_rule(junction):
    sp = space_of(junction, "back-out")
    poses = sp.sample(4000, np.random.default_rng(1), route_share=0.3)
    assert sp.inside(poses).all()
    assert sp.heading_ok(poses).all()
    # both ways along the two-way axes
    heading, two_way, junction_zone = sp.local_axis(poses[:, :2])
    off = np.abs(wrap(poses[:, 2] - heading))
    away = ~junction_zone & two_way
    assert (off[away] > math.pi / 2).mean() == pytest.approx(0.5, abs=0.05)
    # uniform over the region: the share in the cross-cut's half matches its area share
    xcut = shapely.box(3.0, -1e3, 1e3, 1e3)
    share = float(shapely.intersection(sp.region, xcut).area / sp.area_m2)
    inside = shapely.contains_xy(xcut, poses[:, 0], poses[:, 1])
    uniform = sp.sample(4000, np.random.default_rng(2))
    inside = shapely.contains_xy(xcut, uniform[:, 0], uniform[:, 1])
    assert inside.mean() == pytest.approx(share, abs=0.03)


def test_arcs_are_circles_of_their_radius(roadheader):
    sp = space_of(roadheader)
    pose = np.array([0.0, 5.0, 0.3])
    for turn in (0.4, -0.4):
        for direction in (1, -1):
            poses = sp.arc(pose, 10.0, turn, direction, math.radians(3))
            # the heading turns by `turn`, each chord at most 3 degrees
            assert wrap(poses[-1, 2] - pose[2]) == pytest.approx(turn)
            assert np.abs(np.diff(poses[:, 2])).max() <= math.radians(3) + 1e-12
            # every pose is 10 m from one centre
            a, b, c = poses[0, :2], poses[len(poses) // 2, :2], poses[-1, :2]
            centre = _circumcentre(a, b, c)
            assert np.hypot(*(poses[:, :2] - centre).T) == pytest.approx(10.0)
            # the machine drives along its axis (forwards or backwards as asked)
            seg = segments(poses, roadheader.scene.footprint.length)
            assert seg.slip_deg.max() <= 1.5 + 1e-9
            assert seg.reverse.all() == (direction < 0)
            assert (~seg.reverse).all() == (direction > 0)


def _circumcentre(a, b, c):
    d = 2 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    ux = (a @ a) * (b[1] - c[1]) + (b @ b) * (c[1] - a[1]) + (c @ c) * (a[1] - b[1])
    uy = (a @ a) * (c[0] - b[0]) + (b @ b) * (a[0] - c[0]) + (c @ c) * (b[0] - a[0])
    return np.array([ux / d, uy / d])


def test_turn_drive_turn_pivots_the_short_way_across_pi(junction):
    """Headings either side of +-180 degrees: the pivot is 4 degrees, not 356."""
    sp = space_of(junction, "back-out")
    a = np.array([0.0, 20.0, math.radians(178.0)])
    b = np.array([0.0, 10.0, math.radians(-178.0)])
    poses = sp.turn_drive_turn(a, b)
    turns = np.abs(wrap(np.diff(poses[:, 2])))
    assert turns.sum() == pytest.approx(math.radians(4.0))
    # driving towards -y while facing about 180 degrees is forwards
    seg = segments(poses, junction.scene.footprint.length)
    assert not seg.reverse.any()


def test_turn_drive_turn_reverses_where_the_model_allows(junction):
    sp = space_of(junction, "back-out")
    a = np.array([0.0, 20.0, 0.05])
    b = np.array([0.0, 10.0, -0.05])
    poses = sp.turn_drive_turn(a, b)
    seg = segments(poses, junction.scene.footprint.length)
    assert seg.reverse.any()
    assert seg.slip_deg.max() == pytest.approx(0.0, abs=1e-9)


def test_motion_checks_agree_with_the_validator(junction):
    """Turn-drive-turn motions from free poses a few metres along or across the local
    axis: the space's exact motion check accepts a motion only if the validator calls
    it collision-free and drivable, and both agree on most."""
    sp = space_of(junction, "turn-right")
    rng = np.random.default_rng(4)
    checker = sp.checker("exact")
    poses = sp.sample(400, rng)
    starts = poses[sp.valid(poses, checker)][:80]
    agree = accepted = rejected = 0
    for a in starts:
        heading, _, _ = sp.local_axis(a[None, :2])
        ahead = sp.forward(a[2]) * rng.uniform(-8.0, 8.0)
        side = sp.forward(heading[0] + math.pi / 2) * rng.uniform(-1.5, 1.5)
        b = np.array([*(a[:2] + ahead + side), a[2] + rng.uniform(-0.2, 0.2)])
        b[2] = sp.allowed_headings(b[None, :2], b[2:])[0]
        motion = sp.turn_drive_turn(a, b)
        ok = sp.motion_ok(motion, checker, step=0.01, margin=0.0)
        report = validate_path(junction.scene, motion, junction.metrics)
        if ok:
            accepted += 1
            assert report.valid, report.problems
        else:
            rejected += 1
        agree += ok == report.valid
    assert accepted >= 10 and rejected >= 5
    assert agree >= 0.9 * len(starts)


def test_distance_field_is_a_lower_bound_and_exact_in_a_corridor(roadheader):
    sp = space_of(roadheader, "D1->O1")
    field = sp.distance_field(0.1, hop=6)
    start, goal = sp.start[:2], sp.goal[:2]
    straight = float(np.hypot(*(goal - start)))
    bound = field(*start)
    assert bound <= straight + 1e-9
    assert bound >= straight - 2 * 0.1  # within two cells of the straight distance


@pytest.mark.parametrize("scenario, query, witness", WITNESSED)
def test_distance_field_is_below_each_witness(scenario, query, witness):
    sc = load_scenario(WITNESSES / f"{scenario}.toml")
    sp = space_of(sc, query)
    path = np.loadtxt(WITNESSES / f"{witness}.csv", delimiter=",", skiprows=1)
    rest = np.concatenate([np.cumsum(np.hypot(*np.diff(path[::-1, :2], axis=0).T))[::-1], [0.0]])
    field = sp.distance_field(0.25, hop=4)
    values = field.at(path[:, :2])
    assert np.isfinite(values).all()
    assert (values <= rest + 1e-9).all()


def test_the_planning_table_sets_the_space(tmp_path):
    text = (SCENARIOS / "mine-junction.toml").read_text()
    narrow = text + "\n[planning]\ndetour = 1.0\nslack_m = 0.0\nmargin_m = 1.0\n"
    f = tmp_path / "j.toml"
    f.write_text(narrow)
    wide, tight = load_scenario(SCENARIOS / "mine-junction.toml"), load_scenario(f)
    assert tight.scene.planning.detour == 1.0 and tight.scene.planning.margin_m == 1.0
    assert space_of(tight).area_m2 < 0.8 * space_of(wide).area_m2
    f.write_text(text + "\n[planning]\ndetour = 0.5\n")
    from tunnelbench.bench.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r"j\.toml: planning\.detour"):
        load_scenario(f)
