"""Lower bounds on path length: the Euclidean geodesic of the eroded free region."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from test_space import WITNESSED, WITNESSES

from tunnelbench.bench.scenario import load_scenario
from tunnelbench.geometry.distance import eroded_free_region, geodesic_length
from tunnelbench.geometry.metrics import path_length


def test_geodesic_of_an_l_shaped_corridor_bends_at_the_inner_corner():
    region = shapely.Polygon([(0, 0), (10, 0), (10, 10), (8, 10), (8, 2), (0, 2)])
    a, b = np.array([1.0, 1.0]), np.array([9.0, 9.0])
    # the shortest way bends once, at the reflex corner (8, 2)
    expected = math.hypot(7.0, 1.0) + math.hypot(1.0, 7.0)
    assert geodesic_length(region, a, b) == pytest.approx(expected, rel=1e-9)
    # in sight: the straight distance; beyond upper: inf
    assert geodesic_length(region, a, np.array([7.0, 1.5])) == pytest.approx(math.hypot(6, 0.5))
    assert geodesic_length(region, a, b, upper=10.0) == math.inf


def test_geodesic_around_a_hole_and_between_parts():
    region = shapely.box(0, 0, 10, 10).difference(shapely.box(4, 2, 6, 10))
    a, b = np.array([2.0, 8.0]), np.array([8.0, 8.0])
    expected = 2 * math.hypot(2.0, 6.0) + 2.0
    assert geodesic_length(region, a, b) == pytest.approx(expected, rel=1e-9)
    two = shapely.union(shapely.box(0, 0, 1, 1), shapely.box(2, 0, 3, 1))
    assert geodesic_length(two, np.array([0.5, 0.5]), np.array([2.5, 0.5])) == math.inf


def test_a_straight_corridor_bound_is_the_straight_distance(roadheader):
    for q in roadheader.queries:
        region = eroded_free_region(roadheader.scene)
        bound = geodesic_length(region, q.start_pose, q.goal_pose)
        straight = float(np.hypot(*(q.goal_pose[:2] - q.start_pose[:2])))
        assert bound == pytest.approx(straight, rel=1e-12)


@pytest.mark.parametrize("scenario, query, witness", WITNESSED)
def test_every_witness_is_at_least_its_lower_bound(scenario, query, witness):
    sc = load_scenario(WITNESSES / f"{scenario}.toml")
    q = next(q for q in sc.queries if q.name == query)
    path = np.loadtxt(WITNESSES / f"{witness}.csv", delimiter=",", skiprows=1)
    region = eroded_free_region(sc.scene)
    bound = geodesic_length(region, q.start_pose, q.goal_pose)
    straight = float(np.hypot(*(q.goal_pose[:2] - q.start_pose[:2])))
    assert straight < bound <= path_length(path)
    # the witness's own origin stays in the eroded region: the bound is its geodesic
    assert shapely.covers(region.buffer(1e-6), shapely.LineString(path[:, :2]))
