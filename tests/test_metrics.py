"""Path metrics on paths whose figures are known by hand."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from tunnelbench.geometry import densify, path_length
from tunnelbench.geometry.metrics import curvature_metrics, heading_metrics, turning_metrics

L = 9.375  # the roadheader's length: the tolerance scale of "no translation"


def turning(p, step):
    return turning_metrics(p, step, L)


def heading(p):
    return heading_metrics(p, L)


def poses(*rows):
    return np.array(rows, dtype=float)


def test_straight_line():
    p = np.column_stack([np.zeros(11), np.linspace(0, 10, 11), np.zeros(11)])
    t = turning(p, 0.5)
    h = heading(p)
    assert t == {"max_turn_rad": 0.0, "max_turn_raw_rad": 0.0, "cusps": 0}
    assert h == {
        "max_heading_deg": 0.0,
        "rotation_rad": 0.0,
        "max_slip_deg": 0.0,
        "pivots": 0,
        "max_pivot_rad": 0.0,
        "max_heading_change_rad": 0.0,
        "aol_rad_per_m": 0.0,
        "reverse_m": 0.0,
    }
    assert curvature_metrics(p, 0.1, 0.5, L) == {
        "max_curvature_per_m": 0.0,
        "mean_curvature_per_m": 0.0,
    }


def test_l_shape():
    # Up 5 m, then 5 m towards -x, the machine's axis staying at theta = 0.
    p = poses((0, 0, 0), (0, 5, 0), (-5, 5, 0))
    t = turning(p, 0.5)
    assert t["max_turn_rad"] == pytest.approx(math.pi / 2)
    assert t["max_turn_raw_rad"] == pytest.approx(math.pi / 2)
    assert t["cusps"] == 0
    # The Menger estimate over a 1 m chord reads a right angle as 2 sin(45 deg) / 0.5.
    k = curvature_metrics(p, 0.1, 1.0, L)
    assert k["max_curvature_per_m"] == pytest.approx(2 * math.sin(math.pi / 4) / 0.5)
    assert heading(p)["max_slip_deg"] == pytest.approx(90.0)


def test_gentle_corner_resampled():
    # Two straight legs meeting at 0.1 rad: resampling keeps one turn of 0.1.
    a = 0.1
    p = poses((0, 0, 0), (0, 4, 0), (-4 * math.sin(a), 4 + 4 * math.cos(a), a))
    t = turning(p, 0.1)
    assert t["max_turn_raw_rad"] == pytest.approx(a)
    assert t["max_turn_rad"] <= a + 1e-12


def test_reversal_is_a_cusp_not_a_turn():
    p = poses((0, 0, 0), (0, 5, 0), (0, 2, 0))
    t = turning(p, 0.1)
    assert t["cusps"] == 1
    assert t["max_turn_rad"] == 0.0 and t["max_turn_raw_rad"] == 0.0
    h = heading(p)
    assert h["max_slip_deg"] == pytest.approx(0.0)  # backwards along the axis
    assert path_length(p) == pytest.approx(8.0)


def test_sideways_slide():
    p = poses((0, 0, 0), (1, 0, 0))
    h = heading(p)
    assert h["max_slip_deg"] == pytest.approx(90.0)
    assert h["max_heading_deg"] == 0.0 and h["rotation_rad"] == 0.0


def test_turn_in_place_counts_as_rotation_only():
    p = poses((0, 0, 0), (0, 0, 0.3), (0, 0, -0.1))
    t = turning(p, 0.1)
    h = heading(p)
    assert t["max_turn_rad"] == 0.0
    assert h["rotation_rad"] == pytest.approx(0.7)
    assert h["max_heading_deg"] == pytest.approx(math.degrees(0.3))
    # One pivot (two consecutive turning segments), counted whole.
    assert h["pivots"] == 1 and h["max_pivot_rad"] == pytest.approx(0.7)
    assert h["max_heading_change_rad"] == pytest.approx(0.7)
    assert h["max_slip_deg"] == 0.0


def test_slip_of_a_diagonal_step_with_lagging_heading():
    # A step towards -x and +y at 45 degrees while the axis stays at 0: 45 deg slip.
    p = poses((0, 0, 0), (-1, 1, 0))
    assert heading(p)["max_slip_deg"] == pytest.approx(45.0)
    # Heading along the motion: no slip.
    q = poses((0, 0, math.pi / 4), (-1, 1, math.pi / 4))
    assert heading(q)["max_slip_deg"] == pytest.approx(0.0, abs=1e-9)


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


def test_pivots_are_counted_and_seen_by_the_heading_change_not_by_max_turn():
    # Turn-drive-turn along a diagonal: the xy track is one straight line, so
    # the paper's max turn is 0, but the machine pivots twice by 0.1 rad.
    a = 0.1
    d = np.array([-math.sin(a), math.cos(a)]) * 3
    p = poses((0, 0, 0), (0, 0, a), (*d, a), (*d, 0))
    t, h = turning(p, 0.1), heading(p)
    assert t["max_turn_rad"] == pytest.approx(0.0, abs=1e-12)
    assert h["pivots"] == 2 and h["max_pivot_rad"] == pytest.approx(a)
    assert h["max_heading_change_rad"] == pytest.approx(a)
    assert h["aol_rad_per_m"] == pytest.approx(2 * a / 3)
    assert h["max_slip_deg"] == pytest.approx(0.0, abs=1e-9)


def test_slip_peaks_inside_a_segment_that_turns_through_sideways():
    # Moving along +y while the axis sweeps from -60 to +60 degrees... stays under 90;
    # sweeping from 0 to 120 degrees passes sideways (90) in the middle.
    p = poses((0, 0, 0), (0, 1, math.radians(120)))
    assert heading(p)["max_slip_deg"] == pytest.approx(90.0)
    q = poses((0, 0, math.radians(-60)), (0, 1, math.radians(60)))
    assert heading(q)["max_slip_deg"] == pytest.approx(60.0)


def test_reverse_length_and_cusp_share_one_definition():
    from tunnelbench.geometry import count_cusps

    # Forward 5 m, a pivot, backward 3 m: the pivot between them hides no cusp.
    p = poses((0, 0, 0), (0, 5, 0), (0, 5, 0.1), (0, 2, 0.1))
    assert heading(p)["reverse_m"] == pytest.approx(3.0, rel=1e-3)
    assert turning(p, 0.1)["cusps"] == count_cusps(p, L) == 1


def circle(radius, n, turn=math.pi / 2):
    a = np.linspace(0.0, turn, n + 1)
    xy = np.column_stack([radius * (1 - np.cos(a)), radius * np.sin(a)])
    heading_ = -a  # turning towards +x: the nose swings right
    return np.column_stack([-xy[:, 0], xy[:, 1], -heading_])


def test_menger_curvature_converges_on_a_circle_and_ignores_the_step():
    r = 5.0
    errors = []
    for n in (8, 32, 128, 512):
        k = curvature_metrics(circle(r, n), 0.05, 0.5, L)
        errors.append(abs(k["max_curvature_per_m"] - 1 / r))
        assert k["mean_curvature_per_m"] <= k["max_curvature_per_m"] + 1e-12
    # The error shrinks as the polyline is refined, and ends within 0.1 %.
    assert all(b < a for a, b in itertools.pairwise(errors))
    assert errors[-1] < 1e-3 / r
    # The resampling step does not change the estimate on a finely drawn circle.
    fine = circle(r, 2000)
    values = [curvature_metrics(fine, s, 0.5, L)["max_curvature_per_m"] for s in (0.01, 0.05, 0.2)]
    assert max(values) - min(values) < 1e-4
    assert values[0] == pytest.approx(1 / r, rel=1e-4)


def test_the_old_turn_over_step_curvature_depended_on_the_step():
    # Why curvature is no longer max_turn / step: on the same circle that
    # figure changes with the step while the Menger estimate does not.
    p = circle(5.0, 2000)
    by_step = [turning(p, s)["max_turn_rad"] / s for s in (0.01, 0.2)]
    menger = [curvature_metrics(p, s, 0.5, L)["max_curvature_per_m"] for s in (0.01, 0.2)]
    assert abs(by_step[0] - by_step[1]) > 10 * abs(menger[0] - menger[1])
