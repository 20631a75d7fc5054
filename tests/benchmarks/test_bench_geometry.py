"""Throughput of the collision models, measured with pytest-benchmark.

`pytest --benchmark-only tests/benchmarks -k geometry` runs them; plain pytest
skips them. The issue "Real tunnels" asks the predictor to beat exact FCL by 10x per
pose on the mine scenarios, whatever the outline's vertex density: the benchmarks
measure the ratio (reports/pytest-benchmark/geometry.md and the closing note give
it), and test_geometry_predictor_is_tenfold_faster_than_fcl_in_mines asserts it on
the mine scenarios, the long drift, and two densely drawn scenes: a 45 deg bend
whose centre-line has a point every metre (no bend_radius), and the same bend as a
576-vertex DXF outline (a vertex every 0.5 m per wall), each with a parked car.

Every model builds something on first use: the predictor its tiles (and, in
paper mode, the blocks of its grid), FCL its objects near the poses. A warm-up
round on the same poses builds them outside the timing, for all three alike.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from tunnelbench.bench.study import sample_near_poses

N_POSES = 100_000


MINE = ["mine-curve", "mine-parked", "mine-junction", "mine-network", "long-drift"]
DENSE = ["dense-bend", "dense-outline"]
_LOADED: dict[str, tuple] = {}


def _scene_and_poses(which: str, request) -> tuple:
    """The scenario and its N_POSES poses within 0.2 W_b of contact, made once."""
    if which not in _LOADED:
        from helpers import SCENARIOS, dense_bend_scenario, write_dense_outline_scenario

        from tunnelbench.bench.scenario import load_scenario, load_scenario_variants

        if which in MINE:
            sc = load_scenario_variants(SCENARIOS / f"{which}.toml")[0]
        elif which == "dense-bend":
            path = request.getfixturevalue("tmp_path_factory").mktemp("dense") / "bend.toml"
            path.write_text(dense_bend_scenario())
            sc = load_scenario(path)
        elif which == "dense-outline":
            folder = request.getfixturevalue("tmp_path_factory").mktemp("dense")
            sc = load_scenario(write_dense_outline_scenario(folder))
        else:
            sc = request.getfixturevalue(which)
        poses = sample_near_poses(sc, N_POSES, band=0.2 * sc.scene.footprint.W_b, seed=0)
        assert len(poses) == N_POSES
        _LOADED[which] = (sc, poses)
    return _LOADED[which]


@pytest.fixture(scope="module", params=["roadheader", "lab", *MINE, *DENSE])
def near_poses(request):
    sc, poses = _scene_and_poses(request.param, request)
    return request.param, sc, poses


def _info(benchmark, which, model, n):
    benchmark.extra_info.update({"scenario": which, "model": model, "poses": n})


def _record(benchmark, rows, which, model, n):
    """One row of reports/pytest-benchmark/geometry.md: the best round per pose."""
    rows.append(
        {"scenario": which, "model": model, "us_per_pose": benchmark.stats.stats.min / n * 1e6}
    )


def test_geometry_predictor_exact(benchmark, near_poses, geometry_rows):
    which, sc, poses = near_poses
    _info(benchmark, which, "predictor-exact", len(poses))
    risk = benchmark.pedantic(sc.scene.risk, args=(poses,), rounds=5, iterations=1, warmup_rounds=1)
    assert risk.shape == (len(poses),)
    _record(benchmark, geometry_rows, which, "predictor-exact", len(poses))


def test_geometry_predictor_paper(benchmark, near_poses, geometry_rows):
    which, sc, poses = near_poses
    _info(benchmark, which, "predictor-paper", len(poses))
    risk = benchmark.pedantic(
        sc.scene.risk, args=(poses,), kwargs={"mode": "paper"}, rounds=5, iterations=1,
        warmup_rounds=1,
    )  # fmt: skip
    assert risk.shape == (len(poses),)
    _record(benchmark, geometry_rows, which, "predictor-paper", len(poses))


def test_geometry_fcl_collides(benchmark, near_poses, geometry_rows):
    which, sc, poses = near_poses
    _info(benchmark, which, "fcl-collides", len(poses))
    hit = benchmark.pedantic(
        sc.scene.collides, args=(poses,), rounds=2, iterations=1, warmup_rounds=1
    )
    assert hit.any() and not hit.all()
    _record(benchmark, geometry_rows, which, "fcl-collides", len(poses))


def test_geometry_fcl_clearance(benchmark, near_poses, geometry_rows):
    which, sc, poses = near_poses
    _info(benchmark, which, "fcl-clearance", len(poses))
    d = benchmark.pedantic(sc.scene.clearance, args=(poses[:20_000],), rounds=1, iterations=1)
    assert np.isfinite(d).all()
    _record(benchmark, geometry_rows, which, "fcl-clearance", 20_000)


@pytest.mark.parametrize("which", [*MINE, *DENSE])
def test_geometry_predictor_is_tenfold_faster_than_fcl_in_mines(benchmark, which, request):
    """The issue's target: both predictor modes at least 10x faster per pose
    than exact FCL collides() on the mine scenarios and the densely drawn
    scenes, on the same 100 000 poses within 0.2 W_b of contact (best of 3
    rounds each, after a warm-up round)."""
    sc, poses = _scene_and_poses(which, request)
    scene = sc.scene
    models = {
        "exact": lambda: scene.risk(poses, mode="exact"),
        "paper": lambda: scene.risk(poses, mode="paper"),
        "fcl": lambda: scene.collides(poses),
    }
    best = dict.fromkeys(models, float("inf"))

    def one_round():
        for name, fn in models.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)

    benchmark.pedantic(one_round, rounds=3, iterations=1, warmup_rounds=1)
    us = {name: best[name] / N_POSES * 1e6 for name in models}
    speedup = {mode: us["fcl"] / us[mode] for mode in ("exact", "paper")}
    benchmark.extra_info.update(
        {"scenario": which, "poses": N_POSES, **{f"{k}_us_per_pose": v for k, v in us.items()}}
        | {f"{k}_vs_fcl": v for k, v in speedup.items()}
    )
    assert min(speedup.values()) >= 10.0, (which, us, speedup)


def _min_time(fn, rounds: int) -> float:
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


@pytest.mark.parametrize("query", ["risk", "collides", "clearance"])
def test_geometry_tunnel_length(benchmark, roadheader, query):
    """A 3 km tunnel costs no more per pose than a 30 m one, and answers the same.

    pytest-benchmark times the 3 km tunnel; the 30 m tunnel is timed on the
    same poses beside it (best of the same number of rounds), and the best
    3 km round must stay within 1.5x of it.
    """
    base = roadheader.scene
    short, long = (
        dataclasses.replace(base, tunnel=dataclasses.replace(base.tunnel, length=length))
        for length in (30.0, 3000.0)
    )
    rng = np.random.default_rng(1)
    y0, y1 = base.tunnel.y_range
    n = 20_000 if query != "clearance" else 5_000
    poses = np.column_stack(
        [rng.uniform(-1, 1, n), rng.uniform(y0, y1, n), rng.uniform(-0.3, 0.3, n)]
    )
    getattr(short, query)(poses[:1])  # build the cached models outside the timing
    getattr(long, query)(poses[:1])
    rounds = 3
    short_s = _min_time(lambda: getattr(short, query)(poses), rounds)
    benchmark.extra_info.update({"model": query, "poses": n, "short_tunnel_s": short_s})
    answer = benchmark.pedantic(getattr(long, query), args=(poses,), rounds=rounds, iterations=1)
    expected = getattr(short, query)(poses)
    if query == "collides":
        assert np.array_equal(answer, expected)
    else:
        assert np.allclose(answer, expected, atol=1e-9)
    assert benchmark.stats.stats.min <= 1.5 * short_s, (benchmark.stats.stats.min, short_s)
