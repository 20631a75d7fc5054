"""The collision predictor (Eqs. 6-9): exact maximum and the paper's Algorithm 1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import random_poses


def with_field(scene, **changes):
    return dataclasses.replace(scene, field=dataclasses.replace(scene.field, **changes))


def test_risk_at_quarter_metre_from_the_wall(roadheader):
    # Pose (-1, 10, 0): the body's left edge is 0.25 m from the left wall.
    r = roadheader.scene.risk(np.array([-1.0, 10.0, 0.0]))[0]
    assert r == pytest.approx(10 * (np.exp(2 * (0.8 - 0.25)) + 1) / 55)
    assert r == pytest.approx(0.728, abs=5e-4)


def test_risk_is_a_fraction_of_uf(roadheader):
    scene = roadheader.scene
    # On the centre line the body's edges are 1.25 m from the walls: middle piece.
    x = 1.25  # the left edge, measured from the left wall
    expected = 20 * (np.sin(np.pi * (x / 4.4 + 1 - 0.8 / 4.4)) + 1) / 55
    assert scene.risk(np.array([0.0, 8.0, 0.0]))[0] == pytest.approx(expected)


@pytest.mark.parametrize("which", ["roadheader", "lab"])
def test_exact_is_the_maximum_over_the_outline(which, request):
    scene = request.getfixturevalue(which).scene
    poses = random_poses(scene, 3000, seed=11, spread=0.9)
    exact = scene.risk(poses, mode="exact")
    spacing = scene.footprint.W_b * 2e-4
    dense = with_field(scene, paper_grid=0.0, paper_spacing=spacing).risk(poses, mode="paper")
    # Sampled points lie on the outline: never above the true maximum...
    assert (exact >= dense - 1e-12).all()
    # ...and dense sampling converges to it.
    assert np.abs(exact - dense).max() < 1e-3


@pytest.mark.parametrize("which", ["roadheader", "lab"])
def test_exact_bounds_the_paper_predictor_without_grid(which, request):
    scene = request.getfixturevalue(which).scene
    poses = random_poses(scene, 3000, seed=5, spread=0.9)
    exact = scene.risk(poses, mode="exact")
    paper = with_field(scene, paper_grid=0.0).risk(poses, mode="paper")
    assert (exact >= paper - 1e-12).all()
    if scene.obstacles:  # samples include the vertices, so only circles fall between
        assert (exact > paper + 1e-6).any()


def test_paper_grid_error_is_a_half_cell_shift(roadheader):
    """Snapping to the nearest grid node moves each point by up to half a cell
    in x, so without obstacles Algorithm 1 is bounded by the exact risk of the
    pose shifted half a cell towards a wall; it can exceed the unshifted one."""
    scene = roadheader.scene
    g = scene.field.paper_grid
    poses = random_poses(scene, 3000, seed=9, spread=0.9)
    paper = scene.risk(poses, mode="paper")
    shift = np.array([g / 2, 0.0, 0.0])
    bound = np.maximum(scene.risk(poses - shift), scene.risk(poses + shift))
    assert (paper <= bound + 1e-12).all()
    assert (paper > scene.risk(poses) + 1e-6).any()


def test_predictor_sees_obstacles(lab):
    scene = lab.scene
    a = next(c for c in scene.obstacles if c.name == "A")
    touching = np.array([a.x + a.r + 0.1, a.y, 0.0])  # body's left edge on A's rim
    assert scene.risk(touching)[0] == pytest.approx(scene.field.U_in / scene.field.U_f)
    far = np.array([0.1, 1.25, 0.0])
    assert scene.risk(far)[0] < scene.field.T


def test_as_printed_reading_misses_the_left_wall(roadheader):
    """The paper's printed Eq. 3 falls towards the left wall, so a pose touching
    it reads as safe: the reason the symmetric reading is the default."""
    scene = roadheader.scene
    printed = with_field(scene, left_piece="as-printed")
    touching_left = np.array([-1.25 + 0.001, 8.0, 0.0])
    touching_right = np.array([1.25 - 0.001, 8.0, 0.0])
    assert scene.risk(touching_left)[0] > 1.0
    assert printed.risk(touching_left)[0] < scene.field.T
    assert printed.risk(touching_right)[0] > 1.0
    poses = random_poses(scene, 500, seed=2, spread=0.9)
    dense = with_field(printed, paper_grid=0.0, paper_spacing=1e-3).risk(poses, mode="paper")
    assert (printed.risk(poses) >= dense - 1e-12).all()


@pytest.mark.parametrize("which", ["roadheader", "lab"])
def test_paper_mode_is_algorithm_1(which, request):
    """Against a literal Algorithm 1: sample the outline, snap every sample to
    the nearest grid node, read the composite field there, take the maximum."""
    scene = request.getfixturevalue(which).scene
    f = scene.field
    poses = random_poses(scene, 400, seed=13, spread=0.9)
    samples = scene.footprint.sample_outline(f.paper_spacing)
    s, c = np.sin(poses[:, 2])[:, None], np.cos(poses[:, 2])[:, None]
    x = poses[:, :1] - s * samples[:, 0] - c * samples[:, 1]
    y = poses[:, 1:2] + c * samples[:, 0] - s * samples[:, 1]
    g, x0 = f.paper_grid, -scene.tunnel.width / 2
    nodes = np.stack([x0 + np.floor((x - x0) / g + 0.5) * g, np.floor(y / g + 0.5) * g], axis=-1)
    literal = scene.potential(nodes).max(axis=1) / f.U_f
    assert scene.risk(poses, mode="paper") == pytest.approx(literal, abs=1e-12)
