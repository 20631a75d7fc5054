"""Path metrics on paths whose figures are known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tunnelbench.geometry import MetricSettings, densify, evaluate_path, path_length, validate
from tunnelbench.geometry.metrics import heading_metrics, turning_metrics


def poses(*rows):
    return np.array(rows, dtype=float)


def test_straight_line():
    p = np.column_stack([np.zeros(11), np.linspace(0, 10, 11), np.zeros(11)])
    t = turning_metrics(p, 0.5)
    h = heading_metrics(p)
    assert t == {
        "max_turn_rad": 0.0,
        "max_turn_raw_rad": 0.0,
        "max_curvature_per_m": 0.0,
        "mean_curvature_per_m": 0.0,
        "cusps": 0,
    }
    assert h == {"max_heading_deg": 0.0, "rotation_rad": 0.0, "max_slip_deg": 0.0}


def test_l_shape():
    # Up 5 m, then 5 m towards -x, the machine's axis staying at theta = 0.
    p = poses((0, 0, 0), (0, 5, 0), (-5, 5, 0))
    t = turning_metrics(p, 0.5)
    assert t["max_turn_rad"] == pytest.approx(math.pi / 2)
    assert t["max_turn_raw_rad"] == pytest.approx(math.pi / 2)
    assert t["max_curvature_per_m"] == pytest.approx(math.pi / 2 / 0.5)
    assert t["mean_curvature_per_m"] == pytest.approx(math.pi / 2 / 10)
    assert t["cusps"] == 0
    assert heading_metrics(p)["max_slip_deg"] == pytest.approx(90.0)


def test_gentle_corner_resampled():
    # Two straight legs meeting at 0.1 rad: resampling keeps one turn of 0.1.
    a = 0.1
    p = poses((0, 0, 0), (0, 4, 0), (-4 * math.sin(a), 4 + 4 * math.cos(a), a))
    t = turning_metrics(p, 0.1)
    assert t["max_turn_raw_rad"] == pytest.approx(a)
    assert t["max_turn_rad"] <= a + 1e-12
    assert t["mean_curvature_per_m"] * 8 == pytest.approx(a, rel=1e-9)


def test_reversal_is_a_cusp_not_a_turn():
    p = poses((0, 0, 0), (0, 5, 0), (0, 2, 0))
    t = turning_metrics(p, 0.1)
    assert t["cusps"] == 1
    assert t["max_turn_rad"] == 0.0 and t["max_turn_raw_rad"] == 0.0
    h = heading_metrics(p)
    assert h["max_slip_deg"] == pytest.approx(0.0)  # backwards along the axis
    assert path_length(p) == pytest.approx(8.0)


def test_sideways_slide():
    p = poses((0, 0, 0), (1, 0, 0))
    h = heading_metrics(p)
    assert h["max_slip_deg"] == pytest.approx(90.0)
    assert h["max_heading_deg"] == 0.0 and h["rotation_rad"] == 0.0


def test_turn_in_place_counts_as_rotation_only():
    p = poses((0, 0, 0), (0, 0, 0.3), (0, 0, -0.1))
    t = turning_metrics(p, 0.1)
    h = heading_metrics(p)
    assert t["max_turn_rad"] == 0.0
    assert h["rotation_rad"] == pytest.approx(0.7)
    assert h["max_heading_deg"] == pytest.approx(math.degrees(0.3))


def test_slip_of_a_diagonal_step_with_lagging_heading():
    # A step towards -x and +y at 45 degrees while the axis stays at 0: 45 deg slip.
    p = poses((0, 0, 0), (-1, 1, 0))
    assert heading_metrics(p)["max_slip_deg"] == pytest.approx(45.0)
    # Heading along the motion: no slip.
    q = poses((0, 0, math.pi / 4), (-1, 1, math.pi / 4))
    assert heading_metrics(q)["max_slip_deg"] == pytest.approx(0.0, abs=1e-9)


def test_densify_bounds_every_outline_point(roadheader):
    fp = roadheader.scene.footprint
    p = poses((0, 5, 0), (-0.3, 6, 0.2), (0.2, 8, -0.1), (0.2, 8, 0.1))
    dense = densify(p, fp.reach, 0.01)
    k = fp.outline(dense)
    moves = np.hypot(*np.moveaxis(np.diff(k, axis=0), -1, 0))
    assert moves.max() <= 0.01 + 1e-12
    # Original poses are kept, in order.
    for pose in p:
        assert np.min(np.abs(dense - pose).sum(axis=1)) < 1e-12


SETTINGS = MetricSettings(step=0.1, validate_step=0.01, goal_tol=0.01)


def test_evaluate_on_the_centre_line(roadheader):
    sc = roadheader
    p = np.column_stack([np.zeros(7), np.linspace(5, 11, 7), np.zeros(7)])
    m = evaluate_path(sc.scene, p, SETTINGS, start=p[0], goal=np.array([0.0, 11.0, 0.0]))
    assert m["collides"] is False
    assert m["min_clearance_m"] == pytest.approx(1.25)
    assert m["mean_clearance_m"] == pytest.approx(1.25)
    assert m["length_m"] == pytest.approx(6.0) and m["straight_m"] == pytest.approx(6.0)
    assert m["goal_error_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["n_checked"] == 601
    assert validate(m, sc.scene, SETTINGS) == []


def test_validate_reports_each_failure(roadheader):
    sc = roadheader
    # Slides into the left wall, turns past the limit and stops short of the goal.
    p = poses((0, 5, 0), (-1.5, 6, 0.0), (-1.0, 7, 0.5))
    m = evaluate_path(sc.scene, p, SETTINGS, start=p[0], goal=np.array([0.0, 11.0, 0.0]))
    reasons = validate(m, sc.scene, SETTINGS)
    assert m["collides"] and m["min_clearance_m"] < 0
    assert any(r.startswith("collides") for r in reasons)
    assert any("heading" in r for r in reasons)
    assert any("from the goal" in r for r in reasons)
