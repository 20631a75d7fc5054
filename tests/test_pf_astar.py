"""pf-astar (the paper's planner), weighted-astar (ladder step 1), the ladder's switches, and
the smoothing."""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np
import pytest
import shapely

from tunnelbench.bench.execute import assess, build_problem, make_planner
from tunnelbench.bench.scenario import load_scenario_variants
from tunnelbench.geometry.metrics import motion_heading
from tunnelbench.planners.base import PlannerError, Status, make
from tunnelbench.planners.smoothing import bezier, bezier_tangent, plan_corners, sample_corner

FREE_QUERIES = ["D1->O1", "O1->M", "M->O2", "O2->M", "M->O1", "O1->D2"]
# Results asserted here do not depend on the machine's speed: the clock's budget never
# binds, an expansion budget stops a search that runs away.
BUDGET_S = 600.0
WORK = {"max_expansions": 20_000}


def solve(scenario, query, planner, **params):
    q = scenario.query(query)
    problem = build_problem(scenario, q, BUDGET_S, 0)
    result = make_planner(planner, {**WORK, **params}).plan(problem)
    verdict = assess(scenario, q, result)
    assert verdict.valid, verdict.message
    return result, verdict.metrics


@pytest.fixture(scope="module")
def free_results(roadheader):
    return {
        (planner, q): solve(roadheader, q, planner)
        for planner in ("pf-astar", "weighted-astar")
        for q in FREE_QUERIES
    }


# ----- what the issue asks of the paper's planner on the bundled scenarios -------
@pytest.mark.parametrize("query", FREE_QUERIES)
def test_pf_astar_obstacle_free_segment(free_results, query):
    _, m = free_results[("pf-astar", query)]
    _, before = free_results[("weighted-astar", query)]
    assert m["length_m"] <= 1.002 * m["straight_m"]
    assert m["max_turn_rad"] <= 0.0632  # the paper's worst "after" figure
    assert m["max_turn_rad"] < before["max_turn_rad"]


@pytest.mark.parametrize("query", ["S1->G", "S2->G"])
def test_pf_astar_obstacle_queries(lab, query):
    _, m = solve(lab, query, "pf-astar")
    assert m["length_m"] <= 1.01 * m["straight_m"]


# ----- behaviour ----------------------------------------------------------------
def test_reversing_segments_keep_facing_forward(free_results):
    result, m = free_results[("pf-astar", "O1->M")]
    path = result.path
    d = np.diff(path[:, :2], axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    assert (d[moving, 1] < 0).all()  # y only decreases
    # The axis points against the motion: facing +y while driving backwards.
    forward = np.column_stack([-np.sin(path[:-1, 2]), np.cos(path[:-1, 2])])[moving]
    assert ((forward * d[moving]).sum(axis=1) < 0).all()
    assert m["cusps"] == 0


def test_raw_lattice_path_turns_in_place(roadheader):
    result, m = solve(roadheader, "M->O2", "pf-astar", smooth=False)
    path = result.path
    d = np.hypot(*np.diff(path[:, :2], axis=0).T)
    dth = np.abs(np.diff(path[:, 2]))
    # Every pose either moves (at a fixed heading) or turns in place.
    assert ((d < 1e-12) | (dth < 1e-12)).all()
    assert m["max_slip_deg"] == pytest.approx(0.0, abs=1e-6)
    assert result.stats["corners"] == 0


def test_smoothing_lowers_the_turn_and_keeps_the_length(roadheader):
    _, m_raw = solve(roadheader, "M->O2", "pf-astar", smooth=False)
    smooth, m = solve(roadheader, "M->O2", "pf-astar")
    assert smooth.stats["corners"] > 0
    assert m["max_turn_rad"] < m_raw["max_turn_rad"]
    assert m["length_m"] <= m_raw["length_m"] + 1e-9  # curves cut the corners


def test_weighted_astar_is_an_ablation(roadheader):
    result, _ = solve(roadheader, "D1->O1", "weighted-astar")
    assert result.stats["corners"] == 0 and result.stats["smoothing_time_s"] == 0.0
    with pytest.raises(PlannerError, match="unknown parameter 'smooth'"):
        make_planner_raw("weighted-astar", smooth=True)


def make_planner_raw(name, **params):
    from tunnelbench.planners.base import make

    return make(name, **params)


def test_bad_parameters_are_rejected():
    with pytest.raises(PlannerError, match="did you mean 'step_m'"):
        make_planner_raw("pf-astar", stepm=1.0)
    with pytest.raises(PlannerError, match="collision must be one of"):
        make_planner_raw("pf-astar", collision="magic")
    with pytest.raises(PlannerError, match="corner_reach"):
        make_planner_raw("pf-astar", corner_reach=0.9)


def test_exact_collision_model(roadheader):
    result, m = solve(roadheader, "D1->O1", "pf-astar", collision="exact")
    assert result.status == Status.SOLVED and m["collision_free"]
    # The lattice plans through the planning space, whose checker knows the predictor and
    # python-fcl; the occupancy grid is grid-astar's.
    with pytest.raises(PlannerError, match="collision must be one of predictor, exact"):
        make_planner_raw("pf-astar", collision="grid")


def test_an_expansion_budget_stops_the_search(lab):
    """max_expansions stops the search after that many expansions, whatever the clock."""
    problem = build_problem(lab, lab.query("S1->G"), 600.0, 0)
    result = make_planner_raw("pf-astar", max_expansions=5).plan(problem)
    assert result.status == Status.TIMEOUT and result.path is None
    assert result.message == "expansion budget spent after 5 expansions"
    assert result.stats["expansions"] == 5


def test_every_bundled_scenario_runs_pf_astar_manoeuvres():
    from helpers import SCENARIOS

    for path in sorted(SCENARIOS.glob("*.toml")):
        sc = load_scenario_variants(path)[0]
        variants = {v.label: v for v in sc.spec.variants}
        assert "pf-astar-manoeuvres" in variants, path.name
        v = variants["pf-astar-manoeuvres"]
        assert v.planner == "pf-astar" and v.params == {"manoeuvres": True}, path.name


def test_manoeuvres_keep_the_paper_queries(request):
    """In the straight corridor no manoeuvre pays: pf-astar-manoeuvres finds paths of
    the same length as pf-astar on the paper's queries, without a cusp (with
    cusp_cost_m = 0 it drives past M->O2's off-lattice goal and backs into it)."""
    for fixture, query in LADDER_QUERIES:
        sc = request.getfixturevalue(fixture)
        _, paper = solve(sc, query, "pf-astar")
        _, m = solve(sc, query, "pf-astar", manoeuvres=True)
        assert m["length_m"] == pytest.approx(paper["length_m"], abs=1e-6), query
        assert m["cusps"] == 0, query


def test_timeout_is_reported(lab):
    q = lab.query("S1->G")
    problem = build_problem(lab, q, 1e-6, 0)
    result = make_planner_raw("pf-astar").plan(problem)
    assert result.status == Status.TIMEOUT and result.path is None


# ----- Bezier smoothing (Sec. 3.4) ------------------------------------------------
def test_bezier_end_points_and_tangents():
    c = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.0], [4.0, 0.0]])
    assert bezier(c, np.array([0.0, 1.0])) == pytest.approx(c[[0, -1]])
    t = bezier_tangent(c, np.array([0.0, 1.0]))
    assert t[0] == pytest.approx(3 * (c[1] - c[0]))
    assert t[1] == pytest.approx(3 * (c[3] - c[2]))
    # Eq. 14 against de Casteljau at t = 0.3
    pts = c.copy()
    for _ in range(3):
        pts = (1 - 0.3) * pts[:-1] + 0.3 * pts[1:]
    assert bezier(c, np.array([0.3]))[0] == pytest.approx(pts[0])


def polyline(offsets):
    """Waypoints one unit apart in y with the given lateral positions."""
    return np.column_stack([offsets, np.arange(len(offsets), dtype=float)])


@pytest.mark.parametrize(
    ("xs", "orders"),
    [
        ([0, 0, 0, 0.3, 0.6, 0.9], [3]),  # one isolated turning point (2)
        ([0, 0, 0.2, 0.4, 0.6, 0.6, 0.6], [3, 3]),  # turning points 1 and 4: far apart
        ([0, 0, 0.2, 0.2, 0.2, 0.2], [4]),  # turning points 1 and 2: adjacent
        ([0, 0, 0.2, 0.4, 0.4, 0.4], [5]),  # turning points 1 and 3: one waypoint between
        ([0, 0, 0, 0.2, 0.2, 0.2, 0.2, 0.0, 0.0, 0.0], [4, 4]),  # (2, 3) and (6, 7)
    ],
)
def test_curve_order_follows_the_spacing_of_turning_points(xs, orders):
    xy = polyline(xs)
    corners = plan_corners(xy, 1e-6, 0.5)
    assert [c.order for c in corners] == orders


def test_cubic_stays_inside_its_corner_and_is_tangent():
    xy = polyline([0.0, 0.0, 0.0, 0.3, 0.6, 0.9, 1.2])
    corners = plan_corners(xy, 1e-6, 0.5)
    for c in corners:
        pts, tan = sample_corner(c, 0.01)
        hull = shapely.MultiPoint(c.control).convex_hull.buffer(1e-9)
        assert all(hull.contains(shapely.Point(p)) for p in pts)
        # Tangent at the ends along the legs it joins.
        leg_in = xy[c.first] - xy[c.first - 1]
        leg_out = xy[c.last + 1] - xy[c.last]
        assert math.isclose(motion_heading(tan[0]), motion_heading(leg_in), abs_tol=1e-9)
        assert math.isclose(motion_heading(tan[-1]), motion_heading(leg_out), abs_tol=1e-9)


def test_failed_curves_fall_back_to_raw_corners(roadheader):
    """A curve the collision model rejects is replaced by the unsmoothed corner."""
    from tunnelbench.planners.pf_astar import PFAStar

    class RejectAll:
        def motions_free(self, starts, stops, max_move):
            return np.zeros(len(starts), dtype=bool)

    planner = PFAStar()
    q = roadheader.query("M->O2")
    problem = build_problem(roadheader, q, 5.0, 0)
    waypoints = polyline([0.0, 0.0, 0.1, 0.2, 0.2, 0.2]) + np.array([0.0, 6.0])
    kept, fallbacks = planner._smooth_corners(problem, RejectAll(), waypoints, 1.0)
    assert kept == [] and fallbacks == len(plan_corners(waypoints, 1e-6, 0.5)) > 0


# ----- what the planner refuses, and how --------------------------------------------
@pytest.fixture(scope="module")
def narrowing():
    """The narrowing study's variants by tunnel width."""
    from helpers import SCENARIOS

    from tunnelbench.bench.scenario import load_scenario_variants

    variants = load_scenario_variants(SCENARIOS / "narrowing.toml")
    return {sc.sweep["tunnel.width"]: sc for sc in variants}


@pytest.mark.parametrize("planner", ["pf-astar", "weighted-astar"])
def test_start_inside_the_margin_is_failed_not_invalid(narrowing, planner):
    """At 4.1 m the start is free in truth but its risk exceeds T: the planner's own
    limitation (failed), not a bad query (invalid_query, kept for exact rejections)."""
    sc = narrowing[4.1]
    q = sc.query("shift-0.5")
    start = q.start_pose[None, :]
    assert not sc.scene.collides(start).any()
    risk = float(sc.scene.risk(start)[0])
    T = sc.scene.field.T
    assert risk > T
    result = make_planner(planner, WORK).plan(build_problem(sc, q, BUDGET_S, 0))
    assert result.status is Status.FAILED and result.path is None
    assert f"start inside the planner's safety margin (risk {risk:.2f} > T {T:g})" in (
        result.message
    )
    # Under the exact model the same query is searched (and found blocked later).
    exact = make_planner(planner, {**WORK, "collision": "exact"})
    exact = exact.plan(build_problem(sc, q, BUDGET_S, 0))
    assert exact.status is Status.FAILED
    assert exact.message.startswith("no lattice path: search exhausted after")
    assert exact.stats["expansions"] > 0
    # One step narrower the start touches the wall: that query is invalid.
    narrower = narrowing[4.0]
    assert narrower.scene.collides(start).all()
    bad = make_planner(planner, WORK).plan(build_problem(narrower, q, BUDGET_S, 0))
    assert bad.status is Status.INVALID_QUERY and "start collides" in bad.message


@pytest.mark.parametrize("planner", ["pf-astar", "weighted-astar"])
def test_goal_behind_without_reversing_fails_at_once(roadheader, planner):
    import dataclasses

    scene = dataclasses.replace(
        roadheader.scene, motion=dataclasses.replace(roadheader.scene.motion, reverse=False)
    )
    problem = build_problem(roadheader, roadheader.query("O1->M"), BUDGET_S, 0)
    result = make_planner(planner, WORK).plan(dataclasses.replace(problem, scene=scene))
    assert result.status is Status.FAILED and result.path is None
    assert "forbids reversing" in result.message and result.stats["expansions"] == 0
    # A forward query is planned as before.
    forward = build_problem(roadheader, roadheader.query("M->O2"), BUDGET_S, 0)
    result = make_planner(planner, WORK).plan(dataclasses.replace(forward, scene=scene))
    assert result.status is Status.SOLVED


# ----- version-1 corridors: the paths of before the ladder ---------------------------
# sha256 over every query of the file (each sweep variant in order): the status, then the
# path, planned with b = 1.0, the default until the b sweep set 2.0. Recorded from the
# code before astar-conventional and the ladder switches landed, as a pair: the float64
# bytes on the machine that recorded them, and the bytes of the path rounded to 1e-6
# (m, rad) on a second one. The smoothed paths' last bits differ between the two CPUs
# (numpy's vectorised sin/cos and sums), the rounded paths do not; the raw lattice paths
# are bitwise equal on both.
BEFORE_THE_LADDER = {
    ("paper-obstacle-free", "pf-astar", False): (
        "198f42d8711c106292bca00d92d2fd98f0b0708b22ac2136fddf19805c222cdf",
        "f4c028af328f369c9e3bdda881c7e60f858e391354b78c31e744001d287af3f7",
    ),
    ("paper-obstacle-free", "weighted-astar", False): (
        "78e0c01d7684a2ed6490354807abf7c9036cb5fe7a3c9792c716ce453330f304",
        "23f96655669e43ec4345928ee97165bfd51c4422c38704a2e61bf2ec76559bdc",
    ),
    ("paper-obstacle-free", "pf-astar", True): (
        "d6025a7eee1abfad1e38caadcf6609cda911f7375025b8247b7dff188411260c",
        "b6cc57e880fe47aeb25800501f973c050482f0f4c980faba4db18bd143641e59",
    ),
    ("paper-obstacles", "pf-astar", False): (
        "49f352dd1c6404b95c96e953a385a69dde74ec4bef81800f91a6c3af18a4308a",
        "cda2b628ed753bf557f4c59a0e746b2eb94ad3c9e79c572397168d6b9d2e1483",
    ),
    ("paper-obstacles", "weighted-astar", False): (
        "456dd051071638faa192ed24a697474f8bb700750193917d3780f36fec201d4b",
        "ca6a5f8b401b34f4a20fb3c49f71b19703cef23b424a06b74bfccb8ffe7a4583",
    ),
    ("paper-obstacles", "pf-astar", True): (
        "bde5ce2b122139d32fe9a1ecd3b867d3c6772731cd0cb17d37c4d6134e9fcee5",
        "c9f8c00868d812d15e1d5add4740a191691f5a3932e870cc3bdc95a93e3cc792",
    ),
    ("narrowing", "pf-astar", False): (
        "e8147924e0bed54760ab1b418015923620b6b5165cd7c131e099e7ccaac978ed",
        "d33f691fefac843105b08bf2fee2fbb6ec9ab355603235bd3357edeb7af7ff54",
    ),
    ("narrowing", "weighted-astar", False): (
        "16a53a10b942bbf143a928d888d8ce1d7366adeb53bb19dd3814dbd2c4e702ea",
        "b334cbb0a7cd4af9bcd97e51da9f7543d0e50d9eb1a742b6b19c24060bb960bc",
    ),
    ("narrowing", "pf-astar", True): (
        "0b62a9a1c5b301b89153c6d0b0199358412475957705b627a84bc1f88effc612",
        "f459998a6bf2916eff8d9a2b06af66d026b518d3e4669413cdc1c689c06da36c",
    ),
}


@pytest.mark.parametrize(("scenario", "planner", "raw"), list(BEFORE_THE_LADDER))
def test_version_1_paths_are_those_of_before_the_ladder(scenario, planner, raw):
    from helpers import SCENARIOS

    params = {"b": 1.0, **({"smooth": False} if raw else {})}
    bitwise, rounded = hashlib.sha256(), hashlib.sha256()
    for sc in load_scenario_variants(SCENARIOS / f"{scenario}.toml"):
        for q in sc.queries:
            result = make(planner, **WORK, **params).plan(build_problem(sc, q, BUDGET_S, 0))
            for digest in (bitwise, rounded):
                digest.update(str(result.status).encode())
            if result.path is not None:
                path = np.ascontiguousarray(result.path, dtype=float)
                bitwise.update(path.tobytes())
                rounded.update((np.round(path, 6) + 0.0).tobytes())  # + 0.0: no -0.0
    expected = BEFORE_THE_LADDER[(scenario, planner, raw)]
    assert bitwise.hexdigest() == expected[0] or rounded.hexdigest() == expected[1]


# ----- the ladder's switches: each takes away one thing and nothing else -------------
LADDER_QUERIES = [("roadheader", q) for q in FREE_QUERIES] + [("lab", "S1->G"), ("lab", "S2->G")]


def _plan_all(request, params_by_name, scene_change=None):
    out = {}
    for fixture, query in LADDER_QUERIES:
        sc = request.getfixturevalue(fixture)
        problem = build_problem(sc, sc.query(query), BUDGET_S, 0)
        if scene_change is not None:
            problem = dataclasses.replace(problem, scene=scene_change(sc.scene))
        for name, (planner, params) in params_by_name.items():
            out[(query, name)] = make(planner, **WORK, **params).plan(problem)
    return out


def test_ladder_1_is_pf_astar_without_its_three_additions(request):
    """pf-astar with k = 0, exp_risk = false and smooth = false is weighted-astar: the
    same paths, expansions and collision checks on every paper query."""
    runs = _plan_all(
        request,
        {
            "L1": ("weighted-astar", {}),
            "stripped": ("pf-astar", {"k": 0.0, "exp_risk": False, "smooth": False}),
        },
    )
    for _, query in LADDER_QUERIES:
        a, b = runs[(query, "L1")], runs[(query, "stripped")]
        assert np.array_equal(a.path, b.path), query
        for key in ("expansions", "collision_checks", "waypoints"):
            assert a.stats[key] == b.stats[key], (query, key)


def test_the_posture_and_exp_risk_switches_change_the_search(request):
    """k and the exp(P_U) segment each change the search somewhere (more expansions
    on M->O2 and the lab queries here), and exp_risk changes nothing where no queued
    node's P_U can exceed P_T: with P_T = T every node that passes the hard test has
    P_U <= T."""
    runs = _plan_all(
        request,
        {
            "L1": ("weighted-astar", {}),
            "L2": ("pf-astar", {"exp_risk": False, "smooth": False}),
            "L3": ("pf-astar", {"smooth": False}),
        },
    )
    for lower, upper in (("L1", "L2"), ("L2", "L3")):
        changed = [
            q
            for _, q in LADDER_QUERIES
            if runs[(q, upper)].stats["expansions"] != runs[(q, lower)].stats["expansions"]
        ]
        assert {"M->O2", "S1->G"} <= set(changed), (lower, upper, changed)

    def no_segment(scene):
        return dataclasses.replace(scene, field=dataclasses.replace(scene.field, P_T=scene.field.T))

    flat = _plan_all(
        request,
        {
            "L2": ("pf-astar", {"exp_risk": False, "smooth": False}),
            "L3": ("pf-astar", {"smooth": False}),
        },
        no_segment,
    )
    for _, query in LADDER_QUERIES:
        a, b = flat[(query, "L2")], flat[(query, "L3")]
        assert np.array_equal(a.path, b.path), query
        assert _untimed(a.stats) == _untimed(b.stats), query


def _untimed(stats):
    return {k: v for k, v in stats.items() if not k.endswith("_time_s")}


def test_ladder_3_is_pf_astar_without_smoothing(request):
    """smooth = false returns pf-astar's raw lattice path: the same search (expansions,
    waypoints), the path turning in place at exactly its waypoints, and the smoothed
    path leaves it only at the corners it kept."""
    runs = _plan_all(request, {"L3": ("pf-astar", {"smooth": False}), "L4": ("pf-astar", {})})
    kept = 0
    for _, query in LADDER_QUERIES:
        raw, smooth = runs[(query, "L3")], runs[(query, "L4")]
        assert raw.stats["expansions"] == smooth.stats["expansions"], query
        assert raw.stats["waypoints"] == smooth.stats["waypoints"], query
        assert raw.stats["corners"] == 0 and raw.stats["smoothing_time_s"] == 0.0
        places = np.unique(np.round(raw.path[:, :2], 12), axis=0)
        assert len(places) == raw.stats["waypoints"], query
        assert np.array_equal(raw.path[[0, -1]], smooth.path[[0, -1]])
        kept += smooth.stats["corners"]
        if smooth.stats["corners"] == 0:
            assert np.array_equal(raw.path, smooth.path), query
    assert kept > 0
