"""Shared fixtures: the bundled scenarios, loaded once per session."""

from __future__ import annotations

import pytest
from helpers import SCENARIOS, demo_site

from tunnelbench.bench.scenario import load_scenario


@pytest.fixture(scope="session")
def roadheader():
    return load_scenario(SCENARIOS / "paper-obstacle-free.toml")


@pytest.fixture(scope="session")
def lab():
    return load_scenario(SCENARIOS / "paper-obstacles.toml")


def pytest_configure(config):
    import os
    import sys

    from tunnelbench.planners.base import refresh

    site = str(demo_site())
    sys.path.insert(0, site)
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [site, *filter(None, [os.environ.get("PYTHONPATH")])]
    )
    refresh()


def pytest_unconfigure(config):
    import shutil

    shutil.rmtree(demo_site(), ignore_errors=True)
