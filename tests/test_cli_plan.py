"""`tunnelbench plan` and `tunnelbench list`."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import DEMO_PLANNER, SCENARIOS

from tunnelbench.bench.cli import main
from tunnelbench.bench.pathio import read_path_csv

FREE = SCENARIOS / "paper-obstacle-free.toml"
METRICS = (
    "length_m",
    "straight_m",
    "max_turn_rad",
    "max_turn_raw_rad",
    "max_curvature_per_m",
    "mean_curvature_per_m",
    "rotation_rad",
    "cusps",
    "max_heading_deg",
    "max_slip_deg",
    "collision_free",
    "certified",
    "certified_margin_m",
    "drivable",
    "goal_reached",
    "pivots",
    "max_pivot_rad",
    "max_heading_change_rad",
    "aol_rad_per_m",
    "min_clearance_m",
    "mean_clearance_m",
    "max_risk",
    "goal_error_m",
)


def test_plan_json_and_csv(tmp_path, capsys):
    out = tmp_path / "p.csv"
    code = main(
        [
            "plan",
            str(FREE),
            "--query",
            "D1->O1",
            "--planner",
            "pf-astar",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["status"] == "solved" and rec["valid"] is True
    assert rec["time_s"] > 0 and rec["cpu_s"] >= 0
    for key in (*METRICS, "expansions", "collision_checks"):
        assert key in rec, key
    path = read_path_csv(out)
    assert np.allclose(path[0], [-0.5, 5.0, 0.0]) and np.allclose(path[-1], [-0.67, 11.2, 0.0])
    assert rec["length_m"] == pytest.approx(np.hypot(*np.diff(path[:, :2], axis=0).T).sum())


def test_plan_table_and_set(capsys):
    code = main(
        ["plan", str(FREE), "--query", "O1->M", "--planner", "pf-astar", "--set", "smooth=false"]
    )
    out = capsys.readouterr().out
    assert code == 0 and "status" in out and "solved" in out and "time_s" in out
    assert "corners" in out


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--query", "D1->O1", "--planner", "pf-astr"], "did you mean 'pf-astar'"),
        (["--query", "D1-O1", "--planner", "pf-astar"], "did you mean 'D1->O1'"),
        (
            ["--query", "D1->O1", "--planner", "pf-astar", "--set", "stepm=1"],
            "unknown parameter 'stepm'",
        ),
        (["--query", "D1->O1", "--planner", "pf-astar", "--set", "k=fast"], "k must be a number"),
        (["--query", "D1->O1", "--planner", "pf-astar", "--set", "oops"], "expected key=value"),
        (
            ["--query", "D1->O1", "--planner", "pf-astar", "--budget-s", "0"],
            "--budget-s must be > 0",
        ),
    ],
)
def test_plan_user_errors(capsys, args, expected):
    code = main(["plan", str(FREE), *args])
    err = capsys.readouterr().err
    assert code == 2 and expected in err and len(err.strip().splitlines()) == 1


def test_list_shows_planners_and_scenarios(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("pf-astar", "weighted-astar", "grid-astar", "hybrid-astar", "ompl-rrtconnect"):
        assert name in out
    assert "paper-obstacle-free.toml" in out and "D1->O1" in out and "S2->G" in out


def test_list_finds_an_entry_point_planner_without_code_changes(tmp_path):
    """A planner from a distribution on the path appears in `tunnelbench list`."""
    env = dict(os.environ)  # conftest put the throwaway dist-info on PYTHONPATH
    res = subprocess.run(
        [sys.executable, "-m", "tunnelbench.bench.cli", "list"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    line = next(ln for ln in res.stdout.splitlines() if DEMO_PLANNER in ln)
    assert "third-party example" in line
    clean = {k: v for k, v in env.items() if k != "PYTHONPATH"}
    res = subprocess.run(
        [sys.executable, "-m", "tunnelbench.bench.cli", "list"],
        capture_output=True,
        text=True,
        env=clean,
        timeout=120,
    )
    assert DEMO_PLANNER not in res.stdout


@pytest.mark.parametrize("planner", ["pf-astar", "ompl-rrtconnect", "ompl-control-kpiece"])
def test_list_describes_one_planner(capsys, planner):
    """`tunnelbench list PLANNER`: its documentation and every parameter with its default."""
    import dataclasses

    from tunnelbench.planners.base import make, planner_class

    assert main(["list", planner]) == 0
    out = capsys.readouterr().out
    defaults = make(planner).params
    for field in dataclasses.fields(planner_class(planner).Params):
        assert f"  {field.name} = {getattr(defaults, field.name)!r}\n" in out
    assert planner_class(planner).summary() in out
    if planner.startswith("ompl-rrt"):
        assert "Parameters common to every OMPL planner" in out  # the shared Params' doc


def test_list_of_an_unknown_planner_is_one_line(capsys):
    assert main(["list", "pf-astr"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["list: unknown planner 'pf-astr'; did you mean 'pf-astar'?"]
