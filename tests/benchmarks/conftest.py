"""Benchmark session: collect one row per planner benchmark and, at the end, write
reports/pytest-benchmark/report.md and report.csv with the same report code as
`tunnelbench run`."""

from __future__ import annotations

from pathlib import Path

import pytest

_ROWS: list[dict] = []
OUT = Path(__file__).resolve().parents[2] / "reports" / "pytest-benchmark"


@pytest.fixture(scope="session")
def bench_rows():
    return _ROWS


def pytest_sessionfinish(session, exitstatus):
    if not _ROWS:
        return
    from tunnelbench.bench.report import render_benchmark_report

    render_benchmark_report(_ROWS, OUT)
