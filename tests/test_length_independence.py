"""Cost per pose does not grow with the tunnel's length (Table 1: 3000 m).

Time is measured in the benchmarks (tests/benchmarks); here the results and
the Python memory peak of each batched query must be the same for a 20 m
and a 3 km tunnel.
"""

from __future__ import annotations

import dataclasses
import tracemalloc

import numpy as np
import pytest
from helpers import random_poses


def peak_bytes(fn):
    tracemalloc.start()
    tracemalloc.reset_peak()
    before = tracemalloc.get_traced_memory()[0]
    result = fn()
    peak = tracemalloc.get_traced_memory()[1] - before
    tracemalloc.stop()
    return result, peak


@pytest.mark.parametrize("which", ["roadheader", "lab"])
def test_same_answers_and_memory_for_3km(which, request):
    base = request.getfixturevalue(which).scene
    # A short tunnel whose walls cover every footprint in the range, and whose
    # rock reaches past them as deep as a footprint can (a vertex in the rock
    # near the walls' end would otherwise be nearer to the open end than to the
    # wall, and its penetration depth would differ).
    enough = base.tunnel.y_range[1] + 2 * base.footprint.reach
    short = dataclasses.replace(base, tunnel=dataclasses.replace(base.tunnel, length=enough))
    long = dataclasses.replace(base, tunnel=dataclasses.replace(base.tunnel, length=3000.0))
    poses = random_poses(base, 2000, seed=4)
    for query in ("risk", "collides", "clearance"):
        # Warm the cached models first so only the query itself is measured.
        getattr(short, query)(poses[:1])
        getattr(long, query)(poses[:1])
        a, peak_a = peak_bytes(lambda q=query: getattr(short, q)(poses))
        b, peak_b = peak_bytes(lambda q=query: getattr(long, q)(poses))
        assert np.array_equal(a, b) if query == "collides" else np.allclose(a, b, atol=1e-9)
        assert peak_b <= 1.05 * peak_a + 4096, (query, peak_a, peak_b)


def test_occupancy_grid_covers_the_range_not_the_tunnel(roadheader):
    base = roadheader.scene
    long = dataclasses.replace(base, tunnel=dataclasses.replace(base.tunnel, length=3000.0))
    short = dataclasses.replace(base, tunnel=dataclasses.replace(base.tunnel, length=20.0))
    assert long.occupancy(0.1).shape == short.occupancy(0.1).shape
