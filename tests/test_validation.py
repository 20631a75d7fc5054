"""The validator: certified collision-freedom, drivability, and the goal."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from helpers import oracle

from tunnelbench.geometry import (
    Circle,
    MetricSettings,
    MotionModel,
    Scene,
    densify,
    validate_path,
)

SETTINGS = MetricSettings(step=0.1, validate_step=0.01, goal_tol=0.01)


def poses(*rows):
    return np.array(rows, dtype=float)


def with_motion(scene, **changes):
    return dataclasses.replace(scene, motion=dataclasses.replace(scene.motion, **changes))


# ----- the certificate ------------------------------------------------------------
def thin_contact_scene(roadheader, depth):
    """A 5 cm post that the head tip grazes, `depth` deep, at theta = 0 of a pivot."""
    fp = roadheader.scene.footprint
    tip = fp.key_points[5, 0]  # K6, the head tip, on the axis
    post = Circle("post", 0.0, 8.0 + tip + 0.05 - depth, 0.05)
    return dataclasses.replace(roadheader.scene, obstacles=(post,))


def test_certificate_catches_a_contact_that_the_sampled_check_misses(roadheader):
    scene = thin_contact_scene(roadheader, depth=1e-4)
    # A pivot at (0, 8) from -0.01 to +0.01 rad: the tip touches the post only
    # near theta = 0, which falls halfway between two poses of the fixed-step check.
    path = poses((0, 8, -0.01), (0, 8, 0.01))
    dense = densify(path, scene.footprint.reach, SETTINGS.validate_step)
    assert np.abs(dense[:, 2]).min() > 5e-4  # theta = 0 is not among the sampled poses
    assert not scene.collides(dense).any()  # so the fixed-step check passes the motion
    assert scene.collides(poses((0, 8, 0.0)))[0]  # although the pose between them collides

    report = validate_path(scene, path, SETTINGS)
    assert not report.collision_free and report.certified  # a witnessed contact
    assert not report.valid
    assert any(p.startswith("collides between poses 0 and 1") for p in report.problems)


def test_certificate_proves_a_clear_motion_with_a_margin_below_the_true_clearance(roadheader):
    scene = thin_contact_scene(roadheader, depth=-0.02)  # the post stays 2 cm away
    path = poses((0, 8, -0.01), (0, 8, 0.01), (0.2, 6.5, 0.01))
    report = validate_path(scene, path, SETTINGS)
    assert report.collision_free and report.certified
    margin = report.metrics["certified_margin_m"]
    truth, hit = oracle(scene, densify(path, scene.footprint.reach, 0.001))
    assert not hit.any()
    assert 0 < margin <= truth.min() + 1e-9
    # The sampled minimum is an upper bound, within validate_step of the truth.
    assert truth.min() - 1e-9 <= report.metrics["min_clearance_m"]
    assert report.metrics["min_clearance_m"] <= truth.min() + SETTINGS.validate_step


def test_a_grazing_motion_is_contact_not_free(roadheader):
    # Parallel to the left wall, 1e-9 m away: touching counts as contact.
    scene = roadheader.scene
    x = -scene.tunnel.width / 2 + scene.footprint.W_b / 2 + 1e-9
    report = validate_path(scene, poses((x, 6, 0), (x, 9, 0)), SETTINGS)
    assert not report.collision_free and not report.valid


def test_certificate_agrees_with_the_shapely_oracle_on_random_short_motions(lab):
    scene = lab.scene
    rng = np.random.default_rng(7)
    settings = MetricSettings(step=0.01, validate_step=0.001, goal_tol=0.001)
    for _ in range(40):
        a = np.array([rng.uniform(-0.1, 0.1), rng.uniform(0.2, 2.3), rng.uniform(-0.3, 0.3)])
        b = a + np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)])
        path = np.array([a, b])
        report = validate_path(scene, path, settings)
        _, hit = oracle(scene, densify(path, scene.footprint.reach, 1e-4))
        if report.collision_free:
            assert not hit.any()  # a certified motion is free at every fine pose
        elif report.certified:
            # A witnessed contact: the oracle agrees there is one, unless it sits
            # between the oracle's own poses.
            assert hit.any() or report.metrics["min_clearance_m"] < 1e-4


# ----- drivability ----------------------------------------------------------------
def test_a_sideways_slide_is_collision_free_but_not_drivable(roadheader):
    report = validate_path(roadheader.scene, poses((0, 6, 0), (1, 6, 0)), SETTINGS)
    assert report.collision_free and not report.drivable and not report.valid
    assert report.metrics["max_slip_deg"] == pytest.approx(90.0)
    assert any(p.startswith("slip 90.0 deg > 2") for p in report.problems)
    assert report.flags == {"collides": False, "not_drivable": True, "goal_missed": False}


def zigzag(shift, deg):
    """Across `shift` metres at y = 6: pivot, forward, pivot, backward, pivot."""
    t = math.radians(deg)
    run = shift / 2 / math.tan(t)
    return poses(
        (0, 6, 0),
        (0, 6, -t),
        (shift / 2, 6 + run, -t),
        (shift / 2, 6 + run, t),
        (shift, 6, t),
        (shift, 6, 0),
    )


def test_a_turn_drive_turn_path_across_the_same_metre_is_valid(roadheader):
    report = validate_path(
        roadheader.scene,
        zigzag(1.0, 8),
        SETTINGS,
        start=poses((0, 6, 0))[0],
        goal=poses((1, 6, 0))[0],
    )
    assert report.valid, report.problems
    assert report.metrics["pivots"] == 3 and report.metrics["cusps"] == 1


def test_the_motion_model_decides_pivots_and_reversing(roadheader):
    path = zigzag(1.0, 8)
    no_pivot = validate_path(with_motion(roadheader.scene, pivot=False), path, SETTINGS)
    assert not no_pivot.drivable
    assert any("turn in place" in p for p in no_pivot.problems)
    no_reverse = validate_path(with_motion(roadheader.scene, reverse=False), path, SETTINGS)
    assert not no_reverse.drivable
    assert any("drives backwards at pose 3" in p for p in no_reverse.problems)
    holonomic = validate_path(
        with_motion(roadheader.scene, kind="holonomic"), poses((0, 6, 0), (1, 6, 0)), SETTINGS
    )
    assert holonomic.valid


def test_curvature_bound_holds_only_without_pivots(roadheader):
    # An arc of radius 2 m drawn by fine chords, on a machine whose radius is 3.5 m.
    a = np.linspace(0.0, 0.3, 61)
    arc = np.column_stack([-2 * (1 - np.cos(a)), 6 + 2 * np.sin(a), a])
    scene = roadheader.scene
    assert validate_path(scene, arc, SETTINGS).drivable  # pivots allowed: no bound
    tight = validate_path(with_motion(scene, pivot=False), arc, SETTINGS)
    assert not tight.drivable
    assert any(p.startswith("curvature 0.500") for p in tight.problems)
    loose = validate_path(with_motion(scene, pivot=False, min_turn_radius=1.9), arc, SETTINGS)
    assert loose.drivable


def test_the_heading_limit_holds_for_every_model(roadheader):
    path = poses((0, 6, 0), (0, 6, 0.5))
    for kind in ("tracked", "holonomic"):
        report = validate_path(with_motion(roadheader.scene, kind=kind), path, SETTINGS)
        assert not report.drivable
        assert any(
            p.startswith("heading 28.65 deg off the drift axis > 20 at pose 1")
            for p in report.problems
        )


def test_motion_model_values_are_checked():
    bad = MotionModel(kind="hover", max_slip_deg=95.0, min_turn_radius=0.0)
    assert {k for k, _ in bad.problems()} == {"motion", "max_slip_deg", "min_turn_radius"}
    assert MotionModel().problems() == []


# ----- the goal -------------------------------------------------------------------
def test_goal_and_start_are_judged_only_with_a_query(roadheader):
    path = poses((0, 5, 0), (0, 10.5, 0))
    free = validate_path(roadheader.scene, path, SETTINGS)
    assert free.goal_reached is None and free.valid
    short = validate_path(
        roadheader.scene, path, SETTINGS, start=path[0], goal=poses((0, 11, 0))[0]
    )
    assert short.goal_reached is False and not short.valid
    assert short.flags["goal_missed"]
    assert any("0.5000 m from the goal" in p for p in short.problems)


def test_every_failure_is_named(roadheader):
    # Slides into the left wall, turns past the limit and stops short of the goal.
    p = poses((0, 5, 0), (-1.5, 6, 0.0), (-1.0, 7, 0.5))
    report = validate_path(roadheader.scene, p, SETTINGS, start=p[0], goal=poses((0, 11, 0))[0])
    assert report.flags == {"collides": True, "not_drivable": True, "goal_missed": True}
    text = " | ".join(report.problems)
    for part in ("collides between poses", "slip", "heading", "from the goal"):
        assert part in text


def test_centre_line_figures(roadheader):
    p = np.column_stack([np.zeros(7), np.linspace(5, 11, 7), np.zeros(7)])
    report = validate_path(roadheader.scene, p, SETTINGS, start=p[0], goal=p[-1])
    m = report.metrics
    assert report.valid and report.problems == ()
    assert m["min_clearance_m"] == pytest.approx(1.25)
    assert m["mean_clearance_m"] == pytest.approx(1.25)
    assert m["certified_margin_m"] == pytest.approx(1.25, abs=SETTINGS.validate_step)
    assert m["length_m"] == pytest.approx(6.0) and m["straight_m"] == pytest.approx(6.0)
    assert m["goal_error_m"] == pytest.approx(0.0, abs=1e-12)


def test_oracle_walls_match_the_scene(roadheader):
    # The oracle used above is independent of FCL: check it on one pose by hand.
    fp = roadheader.scene.footprint
    d, hit = oracle(roadheader.scene, poses((0, 8, 0)))
    body = shapely.Polygon(fp.outline(poses((0, 8, 0)))[0])
    assert d[0] == pytest.approx(3.0 - body.bounds[2]) and not hit[0]


def test_scene_default_motion_is_tracked():
    assert Scene.__dataclass_fields__["motion"].default_factory().kind == "tracked"
