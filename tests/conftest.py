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


# ----- a throwaway third-party distribution ---------------------------------------
# A dist-info with entry_points.txt on a temporary path, as `pip install` of a
# user's planner package would leave it. It is put on sys.path before collection,
# so the conformance suite sees its planner like any other.
DEMO_PLANNER = "demo-straight"
_DEMO_SITE = None


def demo_site() -> Path:
    """The temporary site directory that holds the demo distribution."""
    global _DEMO_SITE
    if _DEMO_SITE is None:
        import shutil
        import tempfile

        site = Path(tempfile.mkdtemp(prefix="tb-demo-site-"))
        shutil.copy(Path(__file__).parent / "demo_plugin" / "tb_demo_straight.py", site)
        info = site / "tb_demo_straight-0.1.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(
            "Metadata-Version: 2.1\nName: tb-demo-straight\nVersion: 0.1\n"
        )
        (info / "entry_points.txt").write_text(
            f"[tunnelbench.planners]\n{DEMO_PLANNER} = tb_demo_straight:StraightLine\n"
        )
        _DEMO_SITE = site
    return _DEMO_SITE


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

    if _DEMO_SITE is not None:
        shutil.rmtree(_DEMO_SITE, ignore_errors=True)
