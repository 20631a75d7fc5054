"""Version-1 scenario files with witness paths: the geometry changes of generator
version 2 (exact chamfer cuts, slabs cut to the rock, straight-on vertices) must
keep every witness valid on the files that version 1 wrote.

tests/data/witnesses-v1/ holds four files of `tunnelbench generate network
--count 50 --seed 1` (version 1) and mine-junction at a 2 m chamfer, each with a
path that `tunnelbench evaluate` called valid, certified, drivable and at the
goal for a query that every planner failed (README.md there).
"""

from __future__ import annotations

import pytest
from helpers import ROOT, region_problems

from tunnelbench.bench.pathio import read_path_csv
from tunnelbench.bench.scenario import load_scenario
from tunnelbench.geometry import validate_path

DATA = ROOT / "tests" / "data" / "witnesses-v1"
WITNESSES = [
    ("gen-network-s1-0046.toml", "turn-2", "w-0046-turn-2.csv"),
    ("gen-network-s1-0020.toml", "turn-2", "w-0020-turn-2.csv"),
    ("gen-network-s1-0026.toml", "turn-1", "w-0026-turn-1.csv"),
    ("gen-network-s1-0042.toml", "turn-1", "w-0042-turn-1.csv"),
    ("mine-junction-chamfer-2.toml", "back-out", "w-mine-junction-chamfer-2-back-out.csv"),
]


@pytest.mark.parametrize(("scenario", "query", "witness"), WITNESSES)
def test_every_witness_path_is_valid_certified_drivable_and_at_the_goal(scenario, query, witness):
    sc = load_scenario(DATA / scenario)
    q = sc.query(query)
    report = validate_path(
        sc.scene, read_path_csv(DATA / witness), sc.metrics, start=q.start_pose, goal=q.goal_pose
    )
    assert report.valid, report.problems
    assert report.metrics["certified"] and report.metrics["drivable"]
    assert report.goal_reached


@pytest.mark.parametrize("scenario", sorted({w[0] for w in WITNESSES}))
def test_version_1_files_now_load_as_one_clean_polygon(scenario):
    # Version 1's union left zero-width spikes of rock in 0026, 0042 and 0046,
    # and in 0046 a chamfer apart from the region too.
    assert region_problems(load_scenario(DATA / scenario).scene.map.region) == []


def test_the_generator_files_are_version_1():
    for scenario, _, _ in WITNESSES[:4]:
        assert "generate network, version 1, seed 1" in (DATA / scenario).read_text()
