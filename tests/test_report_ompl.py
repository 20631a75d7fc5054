"""OMPL benchmark logs alone: per-planner time limits, the memory limit, the verdicts.

Each log goes through OMPL's own ompl_benchmark_statistics, so what is
checked is what Planner Arena would read.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from tunnelbench.bench.report.ompl_log import write_log


def _statistics() -> list[str]:
    script = Path(sys.executable).with_name("ompl_benchmark_statistics")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", "ompl.ompl_benchmark_statistics"]


def _record(variant, repeat, budget, *, drivable=True, metrics=True, stats=None, **top):
    m = {
        "collision_free": True,
        "certified": True,
        "drivable": drivable,
        "goal_reached": True,
        "certified_margin_m": 0.25,
        "length_m": 5.0,
        "max_turn_rad": 0.01,
        "max_heading_change_rad": 0.073,
        "pivots": 2,
        "max_pivot_rad": 0.073,
        "aol_rad_per_m": 0.03,
        "reverse_m": 0.0,
        "goal_error_m": 0.001,
    }
    rec = {
        "type": "run",
        "scenario": "s",
        "query": "q",
        "planner": variant,
        "variant": variant,
        "motion_class": "holonomic" if variant == "holo" else "machine",
        "repeat": repeat,
        "seed": repeat,
        "budget_s": budget,
        "status": "solved" if drivable else "invalid",
        "valid": drivable,
        "collides": False,
        "not_drivable": not drivable,
        "goal_missed": False,
        "time_s": 0.5,
        "max_rss_mb": 150.0 + repeat,
        "stats": stats or {},
        "metrics": m if metrics else {},
    }
    rec.update(top)
    return rec


def _load(tmp_path: Path, log: Path) -> sqlite3.Connection:
    db = tmp_path / "bench.db"
    # The parser loops forever on a malformed block: the timeout is the test.
    proc = subprocess.run(
        [*_statistics(), "-d", str(db), str(log)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    return sqlite3.connect(db)


def test_log_carries_each_planners_time_limit_the_memory_limit_and_drivable(tmp_path):
    runs = [_record("machine", r, 2.0) for r in range(2)]
    runs += [_record("holo", r, 10.0, drivable=False) for r in range(3)]
    # A kinodynamic planner that returned no path: its goal error is its own.
    runs.append(
        _record(
            "kpiece",
            0,
            4.0,
            metrics=False,
            stats={"goal_error_m": 0.31},
            status="failed",
            valid=False,
            max_rss_mb=None,
        )
    )
    header = {"master_seed": 3, "options": {"memory_limit_mb": 2048}}
    log = write_log(tmp_path / "x.log", runs, experiment="s:q", header=header)
    con = _load(tmp_path, log)
    [(timelimit, memorylimit, setup)] = con.execute(
        "SELECT timelimit, memorylimit, setup FROM experiments"
    ).fetchall()
    assert (timelimit, memorylimit) == (10.0, 2048.0)  # OMPL's one limit: the largest
    assert "time limit per planner: holo 10 s, kpiece 4 s, machine 2 s" in setup
    assert "memory limit: 2048 MB per run" in setup
    settings = dict(con.execute("SELECT name, settings FROM plannerConfigs"))
    assert "budget_s = 2.0" in settings["machine"] and "budget_s = 10.0" in settings["holo"]
    assert "motion_class = holonomic" in settings["holo"]
    assert "memory_limit_mb = 2048.0" in settings["kpiece"]
    rows = con.execute(
        "SELECT p.name, r.repeat_index, r.time_limit, r.drivable, r.not_drivable, "
        "r.collision_free, r.certified, r.memory, r.goal_error, r.solved "
        "FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid"
    ).fetchall()
    got = {(name, rep): rest for name, rep, *rest in rows}
    assert got[("machine", 1)] == [2.0, 1, 0, 1, 1, 151.0, pytest.approx(0.001), 1]
    assert got[("holo", 0)] == [10.0, 0, 1, 1, 1, 150.0, pytest.approx(0.001), 0]
    # No path: no verdicts (NULL), the planner's own goal error, no memory figure.
    assert got[("kpiece", 0)] == [4.0, None, 0, None, None, None, pytest.approx(0.31), 0]


def test_log_without_a_recorded_memory_limit_says_so(tmp_path):
    log = write_log(tmp_path / "x.log", [_record("machine", 0, 5.0)], experiment="s:q")
    text = log.read_text()
    assert "0.0 MB per run" in text
    assert "memory limit: none recorded" in text
    con = _load(tmp_path, log)
    assert con.execute("SELECT memorylimit FROM experiments").fetchone() == (0.0,)
    [settings] = con.execute("SELECT settings FROM plannerConfigs").fetchone()
    assert "memory_limit_mb" not in settings
