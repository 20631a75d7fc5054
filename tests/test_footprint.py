"""The reconstructed T footprint: key points by hand, pieces, frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from tunnelbench.geometry import PRESETS, Footprint

RH = Footprint.from_params(PRESETS["roadheader-table2"])


def test_key_points_by_hand():
    expected = [
        (-1.325, 1.75),
        (-1.325, -1.75),
        (3.25, -1.75),
        (3.25, -0.5),
        (7.25, -0.5),
        (8.05, 0.0),
        (7.25, 0.5),
        (3.25, 0.5),
        (3.25, 1.75),
    ]
    assert RH.key_points == pytest.approx(np.array(expected))
    assert RH.length == pytest.approx(9.375)
    assert RH.reach == pytest.approx(8.05)
    assert RH.theta_max == pytest.approx(math.radians(20))


def test_world_frame_at_zero_and_quarter_turn():
    # theta = 0 faces +y; left is -x.
    k = RH.outline(np.array([0.0, 10.0, 0.0]))[0]
    assert k[0] == pytest.approx([-1.75, 8.675])  # K1 rear-left
    assert k[5] == pytest.approx([0.0, 18.05])  # K6 tip
    # theta = +90 deg (counter-clockwise): the nose points to -x.
    k = RH.outline(np.array([0.0, 10.0, math.pi / 2]))[0]
    assert k[5] == pytest.approx([-8.05, 10.0])
    assert k[0] == pytest.approx([1.325, 8.25])


def test_outline_is_a_valid_ccw_t_and_pieces_tile_it():
    poly = shapely.Polygon(RH.key_points)
    assert poly.is_valid and poly.exterior.is_ccw
    assert not poly.equals(poly.convex_hull)  # non-convex
    # body 4.575 x 3.5, arm 4 x 1, head triangle 0.8 x 1 / 2
    assert poly.area == pytest.approx(4.575 * 3.5 + 4.0 + 0.4)
    pieces = [shapely.Polygon(p) for p in RH.convex_pieces]
    assert all(p.equals(p.convex_hull) and p.exterior.is_ccw for p in pieces)
    assert shapely.union_all(pieces).equals(poly)
    assert pieces[0].intersection(pieces[1]).area == pytest.approx(0.0)


def test_sampled_outline_has_key_points_and_spacing():
    pts = RH.sample_outline(0.1)
    for k in RH.key_points:
        assert np.min(np.hypot(*(pts - k).T)) < 1e-12
    ring = np.vstack([pts, pts[:1]])
    assert np.max(np.hypot(*np.diff(ring, axis=0).T)) <= 0.1 + 1e-12


def test_bad_dimensions_are_reported():
    bad = Footprint(W_b=1.0, L_c=0.1, L_a=1.0, L_b1=1.0, L_b2=-1.0, W_bc=2.0, theta_max=0.3)
    fields = {f for f, _ in bad.validate()}
    assert fields == {"L_b2", "W_bc"}
