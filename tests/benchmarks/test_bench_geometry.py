"""Throughput of the collision models, measured with pytest-benchmark.

`pytest --benchmark-only tests/benchmarks -k geometry` runs them; plain pytest
skips them. The predictor must beat exact FCL by at least 10x per pose.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tunnelbench.bench.study import sample_near_poses

N_POSES = 100_000


@pytest.fixture(scope="module", params=["roadheader", "lab"])
def near_poses(request):
    sc = request.getfixturevalue(request.param)
    poses = sample_near_poses(sc, N_POSES, band=0.2 * sc.scene.footprint.W_b, seed=0)
    assert len(poses) == N_POSES
    return request.param, sc, poses


def _info(benchmark, which, model, n):
    benchmark.extra_info.update({"scenario": which, "model": model, "poses": n})


def test_geometry_predictor_exact(benchmark, near_poses):
    which, sc, poses = near_poses
    _info(benchmark, which, "predictor-exact", len(poses))
    risk = benchmark.pedantic(sc.scene.risk, args=(poses,), rounds=5, iterations=1)
    assert risk.shape == (len(poses),)


def test_geometry_predictor_paper(benchmark, near_poses):
    which, sc, poses = near_poses
    _info(benchmark, which, "predictor-paper", len(poses))
    risk = benchmark.pedantic(
        sc.scene.risk, args=(poses,), kwargs={"mode": "paper"}, rounds=1, iterations=1
    )
    assert risk.shape == (len(poses),)


def test_geometry_fcl_collides(benchmark, near_poses):
    which, sc, poses = near_poses
    _info(benchmark, which, "fcl-collides", len(poses))
    hit = benchmark.pedantic(sc.scene.collides, args=(poses,), rounds=2, iterations=1)
    assert hit.any() and not hit.all()


def test_geometry_fcl_clearance(benchmark, near_poses):
    which, sc, poses = near_poses
    _info(benchmark, which, "fcl-clearance", len(poses))
    d = benchmark.pedantic(sc.scene.clearance, args=(poses[:20_000],), rounds=1, iterations=1)
    assert np.isfinite(d).all()


@pytest.mark.parametrize("length", [30.0, 3000.0])
@pytest.mark.parametrize("query", ["risk", "collides"])
def test_geometry_tunnel_length(benchmark, roadheader, length, query):
    """Time per pose for a 30 m and a 3 km tunnel: compare the two rows."""
    scene = dataclasses.replace(
        roadheader.scene, tunnel=dataclasses.replace(roadheader.scene.tunnel, length=length)
    )
    rng = np.random.default_rng(1)
    y0, y1 = scene.tunnel.y_range
    poses = np.column_stack(
        [rng.uniform(-1, 1, 20_000), rng.uniform(y0, y1, 20_000), rng.uniform(-0.3, 0.3, 20_000)]
    )
    benchmark.extra_info.update({"tunnel_length_m": length, "model": query, "poses": len(poses)})
    benchmark.pedantic(getattr(scene, query), args=(poses,), rounds=3, iterations=1)
