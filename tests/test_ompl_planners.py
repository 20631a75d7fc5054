"""The six OMPL planners: exact validity, options, seeding, exit hygiene, failures, budgets."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from tunnelbench.bench.execute import build_problem, run_once
from tunnelbench.geometry import Circle
from tunnelbench.planners.base import PlannerError, Status, available, make, planner_class

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
OMPL = (
    "ompl-rrtstar",
    "ompl-rrtconnect",
    "ompl-bitstar",
    "ompl-prmstar",
    "ompl-informedrrtstar",
    "ompl-aorrtc",
)
OPTIMIZING = tuple(n for n in OMPL if n != "ompl-rrtconnect")
SLACK_S = 0.3  # what a plan may run past its budget (OMPL checks its deadline between steps)


def _run(scenario, query, planner, params=None, budget=None, seed=0):
    cls = planner_class(planner)
    return run_once(
        scenario, scenario.query(query), planner, params or {}, budget or cls.default_budget_s, seed
    )


def _python(code: str, timeout: float = 60) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (OMPL's seed and leak report are per process)."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def test_registered_with_summaries():
    for name in OMPL:
        assert name in available()
        cls = planner_class(name)
        assert cls.summary().startswith("OMPL ")
        assert cls.deterministic is False
        assert 0 < cls.default_budget_s <= 3


@pytest.mark.parametrize("planner", OMPL)
@pytest.mark.parametrize(("scenario", "query"), [("roadheader", "O2->M"), ("lab", "S2->G")])
def test_solves_bundled_query_with_exactly_valid_path(planner, scenario, query, request):
    sc = request.getfixturevalue(scenario)
    rec = _run(sc, query, planner)
    assert rec["status"] == "solved", rec["message"]
    assert rec["valid"], rec["message"]
    path = np.array(rec["path"])
    q = sc.query(query)
    assert np.allclose(path[0], q.start) and np.allclose(path[-1], q.goal)
    # consecutive poses are close: at most interpolate_step (1% of the length) of outline motion
    step = np.hypot(*np.diff(path[:, :2], axis=0).T)
    assert step.max() <= 0.011 * sc.scene.footprint.length
    stats = rec["stats"]
    assert stats["collision_checks"] > 0
    assert stats["search_time_s"] >= 0 and stats["smoothing_time_s"] >= 0
    assert "expansions" in stats and stats["approximate"] is False
    assert rec["metrics"]["max_heading_deg"] <= 20 + 1e-6


def test_aorrtc_takes_the_free_straight_line(roadheader):
    rec = _run(roadheader, "D1->O1", "ompl-aorrtc")
    assert rec["valid"] and rec["stats"]["shortcut"] == "straight-line"
    assert rec["metrics"]["length_m"] == pytest.approx(rec["metrics"]["straight_m"])


@pytest.mark.parametrize(("scenario", "query"), [("roadheader", "O1->M"), ("lab", "S1->G")])
def test_reeds_shepp_space(scenario, query, request):
    sc = request.getfixturevalue(scenario)
    rec = _run(sc, query, "ompl-rrtconnect", {"space": "reeds-shepp"}, budget=4.0)
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    # Reeds-Shepp curves drive along the machine's axis (forwards or backwards):
    # no sideways slip, unlike the linear motions of the bounded-se2 space.
    assert rec["metrics"]["max_slip_deg"] < 1.0
    assert rec["metrics"]["max_heading_deg"] <= 20 + 1e-6


def test_predictor_collision_model(lab):
    rec = _run(lab, "S1->G", "ompl-rrtconnect", {"collision": "predictor"})
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    # sampled at validate_step under the predictor, so the densified path stays below T
    assert rec["metrics"]["max_risk"] <= lab.scene.field.T + 1e-9


def test_sampled_exact_motion_check(roadheader):
    rec = _run(roadheader, "M->O1", "ompl-rrtstar", {"motion_check": "sampled"})
    assert rec["status"] == "solved" and rec["valid"], rec["message"]
    assert rec["stats"]["clearance_queries"] == 0


def _blocked_lab(lab):
    """The lab passage with a row of circles right across it at y = 1.25."""
    row = tuple(Circle(f"w{i}", x, 1.25, 0.05) for i, x in enumerate(np.arange(-0.3, 0.31, 0.06)))
    return dataclasses.replace(lab.scene, obstacles=(*lab.scene.obstacles, *row))


@pytest.mark.parametrize("planner", OMPL)
def test_infeasible_problem_fails_within_budget(planner, lab):
    scene = _blocked_lab(lab)
    problem = dataclasses.replace(build_problem(lab, lab.query("S1->G"), 0.5, 0), scene=scene)
    t0 = time.perf_counter()
    result = make(planner).plan(problem)
    wall = time.perf_counter() - t0
    assert result.status in (Status.FAILED, Status.TIMEOUT), result.message
    assert result.path is None
    assert wall <= 0.5 + SLACK_S


@pytest.mark.parametrize("planner", OPTIMIZING)
def test_full_budget_is_respected(planner, lab):
    """cost_threshold_factor = 0 runs the whole budget, and no longer."""
    budget = 1.5
    rec = _run(lab, "S1->G", planner, {"cost_threshold_factor": 0.0}, budget=budget)
    assert rec["time_s"] <= budget + SLACK_S
    assert rec["status"] in ("solved", "timeout"), rec["message"]
    assert rec["valid"] == (rec["status"] == "solved"), rec["message"]
    if planner != "ompl-aorrtc":  # AORRTC may also stop when it proves its path optimal
        assert rec["stats"]["search_time_s"] > 0.5 * budget


def test_invalid_query(lab):
    problem = dataclasses.replace(
        build_problem(lab, lab.query("S1->G"), 0.5, 0), start=(-0.15, 0.3, 0.0)
    )
    result = make("ompl-rrtconnect").plan(problem)
    assert result.status == Status.INVALID_QUERY and result.path is None
    assert "start" in result.message


def test_problem_is_not_mutated(roadheader):
    problem = build_problem(roadheader, roadheader.query("D1->O1"), 1.0, 3)
    before = dataclasses.astuple(problem)
    make("ompl-rrtstar").plan(problem)
    assert dataclasses.astuple(problem) == before


@pytest.mark.parametrize(
    ("planner", "params", "fragment"),
    [
        ("ompl-rrtstar", {"space": "se3"}, "space"),
        ("ompl-rrtstar", {"collision": "grid"}, "collision"),
        ("ompl-prmstar", {"cost_threshold_factor": 0.5}, "cost_threshold_factor"),
        ("ompl-aorrtc", {"collision": "predictor", "motion_check": "certified"}, "certified"),
        ("ompl-rrtconnect", {"cost_threshold_factor": 1.1}, "unknown parameter"),
        ("ompl-bitstar", {"range_m": 1.0}, "unknown parameter"),
        ("ompl-informedrrtstar", {"interpolate_step": -1.0}, "interpolate_step"),
    ],
)
def test_bad_parameters_are_rejected(planner, params, fragment):
    with pytest.raises(PlannerError, match=fragment):
        make(planner, **params)


def _plan_cli(seed: int, out: Path) -> subprocess.CompletedProcess:
    # simplify=false: the simplifier runs under a wall-clock cap, so only the
    # planner's own sampling is reproducible under any machine load.
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "tunnelbench.bench.cli",
            "plan",
            str(SCENARIOS / "paper-obstacles.toml"),
            "--query",
            "S1->G",
            "--planner",
            "ompl-rrtconnect",
            "--seed",
            str(seed),
            "--set",
            "simplify=false",
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )


def test_same_seed_same_path_in_fresh_processes(tmp_path):
    runs = [_plan_cli(seed, tmp_path / f"{i}.csv") for i, seed in enumerate((7, 7, 8))]
    for proc in runs:
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr == ""  # no OMPL log lines, no nanobind leak report
        record = json.loads(proc.stdout)
        assert record["valid"] and record["seeded"] is True
    first, second, other = (
        np.loadtxt(tmp_path / f"{i}.csv", delimiter=",", skiprows=1) for i in range(3)
    )
    assert np.array_equal(first, second)
    assert first.shape != other.shape or not np.array_equal(first, other)


def test_quiet_exit_and_seed_bookkeeping_in_one_process():
    """Every planner and option in one process: nothing on stdout or stderr
    from OMPL or nanobind, and only the first plan counts as seeded."""
    proc = _python(
        """
        import json
        from tunnelbench.bench.scenario import load_scenario
        from tunnelbench.bench.execute import run_once
        lab = load_scenario("scenarios/paper-obstacles.toml")
        free = load_scenario("scenarios/paper-obstacle-free.toml")
        runs = [(free, "M->O2", name, {}) for name in (
            "ompl-rrtstar", "ompl-rrtconnect", "ompl-bitstar", "ompl-prmstar",
            "ompl-informedrrtstar", "ompl-aorrtc")]
        runs += [(lab, "S2->G", "ompl-bitstar", {}), (lab, "S2->G", "ompl-aorrtc", {}),
                 (free, "O1->M", "ompl-rrtconnect", {"space": "reeds-shepp"})]
        out = []
        for sc, q, name, params in runs:
            rec = run_once(sc, sc.query(q), name, params, 3.0, 5)
            out.append((rec["valid"], rec["stats"]["seeded"], rec["message"]))
        print("RESULT " + json.dumps(out))
        """,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stderr
    assert "leaked" not in proc.stderr
    assert proc.stderr == ""
    lines = proc.stdout.splitlines()
    assert len(lines) == 1 and lines[0].startswith("RESULT ")
    results = json.loads(lines[0][len("RESULT ") :])
    assert all(valid for valid, _, _ in results)
    assert [seeded for _, seeded, _ in results] == [True] + [False] * (len(results) - 1)
    assert "earlier plan in this process" in results[1][2]
