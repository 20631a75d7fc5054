"""Shared fixtures: the bundled scenarios, loaded once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from tunnelbench.bench.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="session")
def roadheader():
    return load_scenario(SCENARIOS / "paper-obstacle-free.toml")


@pytest.fixture(scope="session")
def lab():
    return load_scenario(SCENARIOS / "paper-obstacles.toml")
