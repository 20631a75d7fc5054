"""lattice-tracked: its headings, primitives, rasters and search.

Nothing here depends on the machine's speed: every plan() gets a budget far above
what it needs, and what is asserted (paths, costs, expansions, statuses) follows
from the search alone, which is deterministic once it runs to its end.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from pathlib import Path

import numpy as np
import pytest
import shapely
from helpers import SCENARIOS

from tunnelbench.bench.execute import build_problem
from tunnelbench.bench.scenario import load_scenario, load_scenario_variants
from tunnelbench.geometry import body_to_world, densify, validate_path, wrap
from tunnelbench.geometry.motion import motion_problems, segments
from tunnelbench.planners import lattice_tracked as lt
from tunnelbench.planners.base import Deadline, Status, available, make

WITNESSES = Path(__file__).parent / "data" / "witnesses-v1"
WEAVE = Path(__file__).parent / "data" / "lattice-tracked" / "weave-drift.toml"
GENEROUS_S = 900.0  # a budget no test comes near: the outcome is the search's own

# (scenario, query, witness length in m: tests/data/witnesses-v1/README.md)
WITNESSED = [
    ("gen-network-s1-0046", "turn-2", 38.8),
    ("gen-network-s1-0020", "turn-2", 53.0),
    ("gen-network-s1-0026", "turn-1", 41.7),
    ("gen-network-s1-0042", "turn-1", 61.1),
    ("mine-junction-chamfer-2", "back-out", 46.3),
]


def plan(scenario, query: str, budget: float = GENEROUS_S, **params):
    q = scenario.query(query)
    problem = build_problem(scenario, q, budget, seed=0)
    result = make("lattice-tracked", **params).plan(problem)
    return result, q, problem


def assert_valid(scenario, q, result) -> dict:
    assert result.status == Status.SOLVED, result.message
    report = validate_path(
        scenario.scene, result.path, scenario.metrics, start=q.start_pose, goal=q.goal_pose
    )
    assert report.valid, report.problems
    return report.metrics


def searcher(scenario, query: str, **params) -> lt._LatticeSearch:
    """A search with its lattice, rasters and connectors built, not yet run."""
    problem = build_problem(scenario, scenario.query(query), GENEROUS_S, seed=0)
    search = lt._LatticeSearch(
        problem, lt.LatticeTracked(**params).params, time.perf_counter(), Deadline(GENEROUS_S)
    )
    search.setup()
    return search


@pytest.fixture(scope="module")
def junction():
    return load_scenario(WITNESSES / "mine-junction-chamfer-2.toml")


@pytest.fixture(scope="module")
def junction_search(junction):
    return searcher(junction, "back-out")


# ----- the lattice ------------------------------------------------------------------------
def test_registered_by_name_and_entry_point():
    assert "lattice-tracked" in available()
    assert isinstance(make("lattice-tracked"), lt.LatticeTracked)


@pytest.mark.parametrize("n", [16, 24, 32, 48, 72])
def test_headings_are_symmetric_lattice_directions(n):
    vectors, theta = lt.lattice_headings(n)
    assert len(vectors) == n and theta[0] == 0.0 and (np.diff(theta) > 0).all()
    pairs = set(map(tuple, vectors.tolist()))
    assert {(-b, a) for a, b in pairs} == pairs  # quarter turns
    assert {(-a, b) for a, b in pairs} == pairs  # the mirror
    # a straight drive along a heading ends on a lattice point without slip
    assert np.allclose(wrap(np.arctan2(-vectors[:, 0], vectors[:, 1]) - theta), 0.0)
    gaps = np.diff(np.append(theta, 2 * math.pi))
    assert gaps.max() < 1.6 * 2 * math.pi / n


def test_bad_parameters_are_refused():
    from tunnelbench.planners.base import PlannerError

    for params in ({"headings": 50}, {"headings": 8}, {"fine": 9}, {"weight": 0.5}):
        with pytest.raises(PlannerError):
            make("lattice-tracked", **params)


# ----- the primitives ---------------------------------------------------------------------
def test_primitives_end_on_the_lattice_and_are_drivable(junction_search):
    s = junction_search
    prims, motion, c = s.prims, s.motion, s.cell
    radius = motion.min_turn_radius
    assert prims.count == len(prims.pint) and (np.diff(prims.lo) > 0).all()
    for p in range(prims.count):
        k = int(np.searchsorted(prims.lo, p, side="right") - 1)
        poses = prims.motion(p)
        di, dj, k2 = prims.displacement(p)
        assert np.allclose(poses[0], [0.0, 0.0, prims.headings[k]])
        assert np.allclose(poses[-1], [di * c, dj * c, prims.headings[k2]], atol=1e-9)
        problems = motion_problems(poses, motion, np.zeros(len(poses)), math.pi, s.fp.length)
        assert not problems, (p, problems)
        seg = segments(poses, s.fp.length)
        moving = ~seg.still
        # arcs no tighter than the motion model's radius (their chords a hair tighter)
        kappa = np.abs(seg.dtheta[moving]) / seg.translation[moving]
        assert (kappa <= 1.001 / radius).all(), p
        kind = int(prims.kind[p])
        assert (kind == 2) == bool(seg.pivot.any())
        assert bool(seg.reverse.any()) == (prims.direction[p] < 0)
        assert (kind == 0) == (abs(float(wrap(prims.headings[k2] - prims.headings[k]))) == 0)
        cost = (
            prims.length_m[p]
            + s.pivot_cost * prims.pivot_rad[p]
            + s.reverse_cost * prims.reverse_m[p]
        )
        assert prims.pflt[p, 0] == pytest.approx(cost)


def test_primitives_are_symmetric(junction_search):
    """A quarter turn maps heading k's primitives onto heading k + n/4's."""
    prims = junction_search.prims
    n = len(prims.headings)
    for k in range(n):
        turned = {
            (-int(dj), int(di), (int(k2) + n // 4) % n)
            for k2, di, dj in prims.pint[prims.lo[k] : prims.lo[k + 1], :3]
        }
        k4 = (k + n // 4) % n
        theirs = {
            (int(di), int(dj), int(k2))
            for k2, di, dj in prims.pint[prims.lo[k4] : prims.lo[k4 + 1], :3]
        }
        assert turned == theirs, k


def test_motion_model_switches_primitives_off(junction):
    base = junction.scene
    for pivot, reverse in ((False, True), (True, False)):
        motion = dataclasses.replace(base.motion, pivot=pivot, reverse=reverse)
        sc = dataclasses.replace(junction, scene=dataclasses.replace(base, motion=motion))
        s = searcher(sc, "back-out")
        assert (s.prims.kind == 2).any() == pivot
        assert (s.prims.direction < 0).any() == reverse


def test_swept_cells_cover_the_outline_everywhere_along_each_motion(junction_search):
    """Every point of the outline, at every pose of the motion (far denser than the
    rasteriser's), lies in a swept fine cell of its primitive."""
    s = junction_search
    prims, nf, c = s.prims, s.prims.nf, s.cell
    rho = c / nf
    ring = s.fp.key_points
    rng = np.random.default_rng(3)
    for p in rng.choice(prims.count, 60, replace=False).tolist():
        cells, bits = {}, {}
        for q in range(prims.pint[p, 3], prims.pint[p, 4]):
            for e in range(prims.pblocks[q, 1], prims.pblocks[q, 2]):
                u, v = prims.ucells[prims.entry[e]]
                cells[int(u), int(v)] = int(prims.swept[e])
                bits[int(u), int(v)] = int(prims.must[e])
                assert int(prims.must[e]) & ~int(prims.swept[e]) == 0
        dense = densify(prims.motion(p), s.fp.reach, rho / 5)
        start, end = ring, np.roll(ring, -1, axis=0)
        t = np.linspace(0.0, 1.0, 60)[:, None, None]
        body = (start[None] + t * (end - start)[None]).reshape(-1, 2)
        pts = body_to_world(dense, body).reshape(-1, 2)
        fu = np.floor(pts[:, 0] / rho).astype(int)
        fv = np.floor(pts[:, 1] / rho).astype(int)
        for u, v in set(zip(fu.tolist(), fv.tolist(), strict=True)):
            cu, cv = u // nf, v // nf
            bit = (u - cu * nf) * nf + (v - cv * nf)
            assert (cu, cv) in cells and cells[cu, cv] >> bit & 1, (p, u, v)


# ----- the rasters ------------------------------------------------------------------------
def test_rock_raster_is_conservative(junction_search):
    """A fine cell read free lies in the free region at every point, one read rock
    lies outside it; sampled over the junction's cells."""
    s = junction_search
    rk, nf, c = s.rock, s.prims.nf, s.cell
    rho = c / nf
    rng = np.random.default_rng(5)
    x0, y0, x1, y1 = s.space.region.bounds
    pts = np.column_stack([rng.uniform(x0 - 3, x1 + 3, 40000), rng.uniform(y0 - 3, y1 + 3, 40000)])
    gi = np.floor((pts[:, 0] - s.origin[0]) / c).astype(int)
    gj = np.floor((pts[:, 1] - s.origin[1]) / c).astype(int)
    fu = np.floor((pts[:, 0] - s.origin[0]) / rho).astype(int) - gi * nf
    fv = np.floor((pts[:, 1] - s.origin[1]) / rho).astype(int) - gj * nf
    bit = (fu * nf + fv).astype(np.uint64)
    notfree = np.empty(len(pts), dtype=bool)
    rock = np.empty(len(pts), dtype=bool)
    for n in range(len(pts)):
        slot = lt._slot(rk.dirs, rk.meta, gi[n], gj[n])
        if slot < 0:
            notfree[n], rock[n] = True, False
            continue
        m = rk.meta[3]
        notfree[n] = bool(rk.notfree.data[slot, gi[n] & m, gj[n] & m] >> bit[n] & np.uint64(1))
        rock[n] = bool(rk.rock.data[slot, gi[n] & m, gj[n] & m] >> bit[n] & np.uint64(1))
    free_region = shapely.difference(s.space.scene.map.region, s.space.wall_solids(s.space.region))
    inside = shapely.contains_xy(free_region, pts[:, 0], pts[:, 1])
    assert inside[~notfree].all()
    assert not inside[rock].any()
    assert (~notfree).sum() > 1000 and rock.sum() > 1000


def test_kernel_verdicts_agree_with_the_space(junction_search):
    """From free lattice states near the junction's walls, every successor the kernel
    keeps lies in the region and keeps the heading rule (space.heading_ok), and every
    one it calls free the one certifier calls free too."""
    s = junction_search
    rng = np.random.default_rng(7)
    poses = s.space.sample(3000, rng)
    checked = 0
    for pose in poses:
        i = round((pose[0] - s.origin[0]) / s.cell)
        j = round((pose[1] - s.origin[1]) / s.cell)
        k = int(np.argmin(np.abs(wrap(s.headings - pose[2]))))
        state = lt._encode(i, j, k)
        here = s.pose(state)
        if not (s.space.valid(here[None], s.checker).all()):
            continue
        count = s.successors(state)
        states, _, _, status, prims = (a[:count].copy() for a in s.out)
        for t, st, p in zip(states.tolist(), status.tolist(), prims.tolist(), strict=True):
            end = s.pose(t)
            assert s.space.inside(end[None])[0] and s.space.heading_ok(end[None])[0]
            motion = s.motion_of(state, p)
            if not st & lt._RULE:
                assert s.space.rule_ok(motion, 0.01), (state, p)
            if st == lt._OK and checked < 150 and rng.random() < 0.3:
                assert s.space.certify(motion).collision_free, (state, p)
                checked += 1
        if checked >= 150:
            break
    assert checked >= 100


# ----- the search: paper, witnesses, failures, budgets -------------------------------------
@pytest.mark.parametrize(
    "file, query",
    [("paper-obstacle-free.toml", q) for q in ("D1->O1", "O1->M", "M->O2")]
    + [("paper-obstacles.toml", "S1->G")],
)
def test_paper_queries_are_solved_optimally(file, query):
    sc = load_scenario(SCENARIOS / file)
    result, q, _ = plan(sc, query)
    metrics = assert_valid(sc, q, result)
    assert result.stats["optimal"] and result.message == "optimal on the lattice"
    # the straight-line distance bounds the length from below
    assert metrics["length_m"] >= np.hypot(*(q.goal_pose[:2] - q.start_pose[:2])) - 1e-9
    imp = result.stats["improvements"]
    assert imp and imp[-1][1] == pytest.approx(result.stats["cost_m"])
    assert all(b[1] <= a[1] and b[0] >= a[0] for a, b in itertools.pairwise(imp))


def test_a_machine_that_cannot_pivot_joins_start_and_goal_by_arcs(roadheader):
    """Without pivots the start's and the goal's joins are straight-and-arc motions of
    radius >= min_turn_radius, and the path turns in place nowhere."""
    scene = roadheader.scene
    motion = dataclasses.replace(scene.motion, pivot=False)
    sc = dataclasses.replace(roadheader, scene=dataclasses.replace(scene, motion=motion))
    result, q, _ = plan(sc, "D1->O1")
    assert_valid(sc, q, result)
    assert not segments(result.path, scene.footprint.length).pivot.any()


def test_same_problem_same_path():
    sc = load_scenario(SCENARIOS / "paper-obstacle-free.toml")
    a, *_ = plan(sc, "O1->M")
    b, *_ = plan(sc, "O1->M")
    assert np.array_equal(a.path, b.path)


@pytest.mark.slow
@pytest.mark.parametrize("name, query, witness_m", WITNESSED)
def test_witnessed_problems_are_solved(name, query, witness_m):
    """The five problems every planner failed (tests/data/witnesses-v1): solved,
    valid, and no longer than the witness (which is not optimal) by more than a cell
    or two of the lattice."""
    sc = load_scenario(WITNESSES / f"{name}.toml")
    result, q, _ = plan(sc, query)
    metrics = assert_valid(sc, q, result)
    assert result.stats["optimal"]
    assert metrics["length_m"] <= witness_m + 1.0


def test_expansion_budget_gives_timeout_not_failure():
    sc = load_scenario(WITNESSES / "mine-junction-chamfer-2.toml")
    result, *_ = plan(sc, "back-out", max_expansions=20)
    assert result.status == Status.TIMEOUT and result.path is None
    assert result.message == "expansion budget spent after 20 expansions"


def test_expansion_budget_keeps_the_best_path_found():
    sc = load_scenario(SCENARIOS / "paper-obstacle-free.toml")
    full, q, _ = plan(sc, "O1->M")
    first = full.stats["improvements"][0]
    # the weight-3 iteration finds a path quickly; stop well before the proof
    result, *_ = plan(sc, "O1->M", max_expansions=full.stats["expansions"] - 1)
    assert_valid(sc, q, result)
    assert not result.stats["optimal"]
    assert full.stats["cost_m"] <= result.stats["cost_m"] <= first[1]


def test_an_exhausted_lattice_is_a_proof_of_no_path():
    """A 6 m turn with square corners on a coarse lattice: the 2-D bound sees a way,
    the machine has none; the search says so once the lattice is exhausted."""
    sc = load_scenario_variants(SCENARIOS / "mine-junction.toml")[0]  # chamfer 0
    result, *_ = plan(sc, "turn-right", headings=16, cell_wb=0.2)
    assert result.status == Status.FAILED and result.path is None
    assert result.message.startswith("no path on a 0.7 m x 16-heading lattice (")
    assert result.message.endswith(" states expanded)")


def test_blocked_passage_is_proven_by_the_distance_field(lab):
    from tunnelbench.geometry import Circle

    scene = lab.scene
    gate = tuple(Circle(f"g{i}", x, 1.25, 0.05) for i, x in enumerate(np.arange(-0.3, 0.31, 0.06)))
    sc = dataclasses.replace(
        lab, scene=dataclasses.replace(scene, obstacles=scene.obstacles + gate)
    )
    result, *_ = plan(sc, "S1->G")
    assert result.status == Status.FAILED and "distance field" in result.message


# ----- cost that grows with the path ------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("file", [SCENARIOS / "long-drift.toml", WEAVE])
def test_work_per_metre_stays_flat(file):
    """Expansions per metre (the search's own work, not the clock) at 1 km stay
    within 2x of those at 100 m, in the props' drift and in the weaving one."""
    per_m = {}
    for sc in load_scenario_variants(file):
        length = sc.query("run").goal[1] - sc.query("run").start[1]
        if length not in (100.0, 1000.0):
            continue
        result, q, _ = plan(sc, "run")
        assert_valid(sc, q, result)
        per_m[length] = result.stats["expansions"] / length
    assert per_m[1000.0] <= 2 * per_m[100.0], per_m
