"""Exact collision and clearance (python-fcl) against shapely as the oracle."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import oracle, random_poses
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st


@pytest.mark.parametrize("which", ["roadheader", "lab"])
def test_fcl_matches_shapely_on_random_poses(which, request):
    scene = request.getfixturevalue(which).scene
    poses = random_poses(scene, 1500, seed=3)
    d_true, c_true = oracle(scene, poses)
    d = scene.clearance(poses)
    c = scene.collides(poses)
    assert c_true.any() and (~c_true).any()  # both outcomes are exercised
    assert (c == c_true).all()
    free = ~c_true
    # Convex pieces against slabs and boxes: FCL's GJK, within 1e-6 here; circles
    # are measured exactly in the plane (FCL's cylinder distance was 1.2 mm off).
    assert np.abs(d[free] - d_true[free]).max() < 1e-5
    assert (d[c_true] <= 1e-9).all()


@pytest.mark.parametrize("which", ["roadheader", "lab"])
def test_measure_is_clearance_with_contact_from_one_broad_phase(which, request):
    """The certifier's measure() is clearance() forced <= 0 where collides() says so,
    pose by pose, though it runs the broad phase once for both."""
    scene = request.getfixturevalue(which).scene
    poses = random_poses(scene, 600, seed=5, spread=1.3)  # some origins in the rock
    c = scene.clearance(poses)
    hit = scene.collides(poses)
    assert hit.any() and (~hit).any()
    expected = np.where(hit, np.minimum(c, 0.0), c)
    np.testing.assert_array_equal(scene.measure(poses), expected)
    for k in range(0, 600, 97):  # one pose at a time, as the certifier's halvings ask
        assert scene.measure(poses[k : k + 1])[0] == expected[k]


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    u=st.floats(-1, 1),
    v=st.floats(0, 1),
    w=st.floats(-1, 1),
)
@example(u=0.0, v=0.8146533816138974, w=0.81640625)  # FCL's cylinder distance: 1.2 mm too far
@example(u=-1.192092896e-07, v=0.140625, w=-1.192092896e-07)  # a touch of obstacle A: -3.8e-8 m
def test_fcl_matches_shapely_hypothesis(lab, u, v, w):
    scene = lab.scene
    y0, y1 = scene.tunnel.y_range
    pose = np.array(
        [[u * scene.tunnel.width / 2, y0 + v * (y1 - y0), w * scene.footprint.theta_max]]
    )
    d_true, c_true = oracle(scene, pose)
    d, c = scene.clearance(pose)[0], scene.collides(pose)[0]
    if c_true[0]:
        assert d <= 1e-9
        # FCL may call an exact touch (which hypothesis finds) free, within its
        # precision: hypothesis found "free" poses 1.5e-9 m and 3.8e-8 m into an
        # obstacle. The certifier counts clearance under 1e-7 of the machine's
        # length as contact, so such poses never pass validation: that is the
        # property, and the clearance of such a touch stays within 1e-6 m of zero.
        assert c or d <= 1e-7 * scene.footprint.length
        assert c or d > -1e-6
    else:
        assert not c
        assert d == pytest.approx(d_true[0], abs=1e-5)


def test_penetration_depth_is_negative(roadheader):
    scene = roadheader.scene
    # Centre line: 1.25 m to each wall; pushed 1.35 m left the body is 0.1 m into it.
    assert scene.clearance(np.array([0.0, 8.0, 0.0]))[0] == pytest.approx(1.25)
    assert scene.clearance(np.array([-1.35, 8.0, 0.0]))[0] == pytest.approx(-0.1, abs=1e-6)
    assert scene.collides(np.array([-1.35, 8.0, 0.0]))[0]


def test_obstacle_penetration(lab):
    scene = lab.scene
    a = next(c for c in scene.obstacles if c.name == "A")
    # Body's left edge (x - 0.1) overlapping A's rim by 1 cm at A's height.
    pose = np.array([a.x + a.r + 0.1 - 0.01, a.y, 0.0])
    assert scene.collides(pose)[0]
    assert scene.clearance(pose)[0] == pytest.approx(-0.01, abs=1e-5)
