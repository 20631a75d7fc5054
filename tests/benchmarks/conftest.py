"""Benchmark session: collect one row per planner benchmark and, at the end, write
reports/pytest-benchmark/report.md and report.csv with the same report code as
`tunnelbench run`; and one row per geometry benchmark, written to
reports/pytest-benchmark/geometry.md (the collision models' time per pose)."""

from __future__ import annotations

from pathlib import Path

import pytest

_ROWS: list[dict] = []
_GEOMETRY: list[dict] = []
OUT = Path(__file__).resolve().parents[2] / "reports" / "pytest-benchmark"


@pytest.fixture(scope="session")
def bench_rows():
    return _ROWS


@pytest.fixture(scope="session")
def geometry_rows():
    return _GEOMETRY


def pytest_sessionfinish(session, exitstatus):
    if _GEOMETRY:
        _write_geometry(_GEOMETRY, OUT / "geometry.md")
    if not _ROWS:
        return
    from tunnelbench.bench.report import render_benchmark_report

    render_benchmark_report(_ROWS, OUT)


def _write_geometry(rows: list[dict], path: Path) -> None:
    import pandas as pd

    table = pd.DataFrame(rows).pivot_table(
        index="scenario", columns="model", values="us_per_pose", aggfunc="min", sort=False
    )
    for mode in ("exact", "paper"):
        if {f"predictor-{mode}", "fcl-collides"} <= set(table.columns):
            table[f"{mode} vs FCL collides"] = table["fcl-collides"] / table[f"predictor-{mode}"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        "# Collision models: time per pose (us, best round)\n\n"
        "`pytest --benchmark-only tests/benchmarks -k geometry`: 100 000 poses within "
        "0.2 W_b of contact per scene (fcl-clearance: 20 000), after a warm-up round. "
        "The last two columns are speed-ups over exact FCL collides(); the issue 'Real "
        "tunnels' asks for at least 10x on the mine scenarios whatever the outline's "
        "vertex density, which test_geometry_predictor_is_tenfold_faster_than_fcl_in_mines "
        "asserts on the mine scenarios, long-drift, dense-bend (a 45 deg bend whose "
        "centre-line has a point every metre, no bend_radius, a parked car) and "
        "dense-outline (the same bend as a 576-vertex DXF outline, a vertex every 0.5 m "
        "per wall with 1 cm of digitising noise).\n\n" + table.to_markdown(floatfmt=".2f") + "\n"
    )
