"""astar-conventional: the paper's "before" (weighted A* on the 8-connected grid of Fig. 8 left)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import SCENARIOS

from tunnelbench.bench.execute import assess, build_problem, make_planner, run_once
from tunnelbench.bench.scenario import load_scenario, load_scenario_variants
from tunnelbench.planners.astar_conventional import NEIGHBOURS
from tunnelbench.planners.base import HOLONOMIC, MACHINE, PlannerError, Status, make


def plan(scenario, query, budget=600.0, scene=None, **params):
    """Plan with a clock budget that never binds (unless a test sets one) and an
    expansion budget: the results do not depend on the machine's speed."""
    problem = build_problem(scenario, scenario.query(query), budget, 0)
    if scene is not None:
        problem = dataclasses.replace(problem, scene=scene)
    return make("astar-conventional", **{"max_expansions": 20_000, **params}).plan(problem)


def without(scenario, **motion):
    """The scenario's scene with a changed motion model."""
    scene = scenario.scene
    return dataclasses.replace(scene, motion=dataclasses.replace(scene.motion, **motion))


# ----- the neighbourhood (Fig. 8 left) ------------------------------------------------
def test_the_neighbourhood_is_the_8_connected_unit_grid():
    assert len(NEIGHBOURS) == len(set(NEIGHBOURS)) == 8
    assert {(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)} - set(NEIGHBOURS) == {(0, 0)}


def test_fixed_heading_steps_are_unit_grid_moves(roadheader):
    """Every move but the final connection is one of the 8 unit steps of 1 m (one sixth
    of the 6 m tunnel), diagonal ones included, and the heading never leaves 0."""
    result = plan(roadheader, "M->O2")
    assert result.status is Status.SOLVED
    step = result.stats["step_m"]
    assert step == pytest.approx(1.0)
    moves = np.diff(result.path[:, :2], axis=0)[:-1] / step
    assert np.allclose(moves, np.round(moves), atol=1e-9)
    assert {tuple(m) for m in np.round(moves).astype(int)} <= set(NEIGHBOURS)
    assert (np.abs(moves).sum(axis=1) == 2).any()  # a diagonal step
    assert np.abs(result.path[:, 2]).max() == 0.0


# ----- the two readings of the node heading --------------------------------------------
def test_fixed_heading_slides_and_the_runner_records_it_not_drivable(roadheader):
    q = roadheader.query("M->O2")
    rec = run_once(roadheader, q, "astar-conventional", {}, 10.0, 0)
    assert rec["motion_class"] == HOLONOMIC
    assert rec["status"] == "invalid" and not rec["valid"]
    assert rec["not_drivable"] and not rec["collides"] and not rec["goal_missed"]
    m = rec["metrics"]
    assert m["collision_free"] and m["certified"] and m["goal_reached"]
    assert not m["drivable"] and m["max_slip_deg"] > 40  # a diagonal slide is 45 deg off
    assert "slip" in rec["message"]


def test_motion_heading_cannot_reach_a_lateral_goal(roadheader):
    """With the heading along the motion only the steps along the axis keep 20 deg, so
    a goal 0.67 m to the side, farther than the goal's 8-neighbourhood allows within
    the limit, is unreachable: a failure with a message, no path."""
    assert make("astar-conventional", heading="motion").motion_class() == MACHINE
    result = plan(roadheader, "M->O2", heading="motion")
    assert result.status is Status.FAILED and result.path is None
    assert "broke the heading limit" in result.message
    assert "0.67 m to the side of the start" in result.message
    assert result.stats["refused_heading"] > 0 and result.stats["expansions"] > 0


def test_motion_heading_drives_along_its_axis(roadheader):
    """D1->O1's goal lies 0.17 m to the side: the grid drives past it along the axis and
    backs into it (a cusp) within the limit, turning in place; the path is drivable."""
    q = roadheader.query("D1->O1")
    result = plan(roadheader, "D1->O1", heading="motion")
    verdict = assess(roadheader, q, result)
    assert verdict.valid, verdict.message
    m = verdict.metrics
    assert m["max_slip_deg"] == pytest.approx(0.0, abs=1e-6)
    assert m["cusps"] == 1 and m["reverse_m"] > 0
    assert np.abs(result.path[:, 2]).max() <= roadheader.scene.footprint.theta_max + 1e-9
    # Without reversing the same query has no path, and the message says why.
    refused = plan(roadheader, "D1->O1", heading="motion", scene=without(roadheader, reverse=False))
    assert refused.status is Status.FAILED
    assert "drove backwards, which the motion model forbids" in refused.message


def test_motion_heading_needs_pivots(roadheader):
    result = plan(roadheader, "D1->O1", heading="motion", scene=without(roadheader, pivot=False))
    assert result.status is Status.FAILED and "forbids pivots" in result.message
    # The fixed heading is a holonomic reference: it plans regardless.
    assert plan(roadheader, "D1->O1", scene=without(roadheader, pivot=False)).path is not None


# ----- b (Eq. 11) ---------------------------------------------------------------------
def test_b_weights_the_heuristic(lab, roadheader):
    """b = 1 is plain A*: the shortest grid path; a larger b expands fewer nodes and
    may lengthen the path, never the reverse."""
    for sc, query in ((lab, "S2->G"), (roadheader, "M->O2")):
        runs = {b: plan(sc, query, b=b) for b in (1.0, 2.0, 5.0)}
        lengths = {b: assess(sc, sc.query(query), r).metrics["length_m"] for b, r in runs.items()}
        expansions = {b: r.stats["expansions"] for b, r in runs.items()}
        assert expansions[1.0] > expansions[2.0] >= expansions[5.0]
        assert lengths[1.0] < lengths[2.0] <= lengths[5.0] + 1e-12


def test_parameters_are_checked():
    with pytest.raises(PlannerError, match="heading must be one of fixed, motion"):
        make("astar-conventional", heading="sideways")
    with pytest.raises(PlannerError, match="b must be > 0"):
        make("astar-conventional", b=0.0)
    with pytest.raises(PlannerError, match="connect_steps must be >= 1"):
        make("astar-conventional", connect_steps=0.5)


def test_timeout_says_how_far_it_got(lab):
    result = plan(lab, "S2->G", budget=1e-6)
    assert result.status is Status.TIMEOUT and result.path is None
    assert result.message.startswith("timeout after")


def test_an_expansion_budget_stops_the_search(lab):
    """max_expansions: the search stops after that many expansions, whatever the clock."""
    result = plan(lab, "S2->G", budget=60.0, max_expansions=3)
    assert result.status is Status.TIMEOUT and result.path is None
    assert result.message == "expansion budget spent after 3 expansions"
    assert result.stats["expansions"] == 3


# ----- real tunnels: the grid in the route frame ---------------------------------------
@pytest.fixture(scope="module")
def curve():
    return load_scenario(SCENARIOS / "mine-curve.toml")


def test_the_grid_follows_a_bend(curve):
    """In the 60 degree bend the grid lies along the route: with heading "motion" it
    drives the bend step by step within the limit about the local axis (valid); with
    "fixed" every node takes the frame's axis heading, whose tangent is blended across
    the polyline's vertices: it stays within 2 deg of the drift's nearest segment."""
    q = curve.query("through")
    motion = plan(curve, "through", heading="motion")
    verdict = assess(curve, q, motion)
    assert verdict.valid, verdict.message
    assert (
        verdict.metrics["length_m"]
        < 1.01 * curve.scene.map.route(q.start_pose[:2], q.goal_pose[:2]).length
    )
    fixed = plan(curve, "through")
    assert fixed.status is Status.SOLVED
    offset = curve.scene.heading_offset(fixed.path[1:-1])
    assert offset.max() < math.radians(2.0)
    assert assess(curve, q, fixed).metrics["collision_free"]


def test_a_junction_without_chamfers_fails_with_a_message():
    variants = load_scenario_variants(SCENARIOS / "mine-junction.toml")
    sc = next(v for v in variants if v.sweep and next(iter(v.sweep.values())) == 0)
    for heading in ("fixed", "motion"):
        result = make_planner(
            "astar-conventional", {"heading": heading, "max_expansions": 20_000}
        ).plan(build_problem(sc, sc.query("turn-right"), 600.0, 0))
        assert result.status is Status.FAILED and result.path is None
        assert result.message.startswith("no grid path: search exhausted after")
