"""The report's ground truth: verdict columns, success over feasible problems, profiles."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest
from helpers import SCENARIOS

from tunnelbench.bench import runner
from tunnelbench.bench.certify import CertifyOptions, certify


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("truth")
    files = []
    for name in ("paper-obstacle-free.toml", "narrowing.toml"):
        shutil.copy(SCENARIOS / name, tmp / name)
        files.append(tmp / name)
    certify(
        CertifyOptions(
            files=[str(f) for f in files], planner="pf-astar", budget_s=30, jobs=1, progress=False
        )
    )
    out = tmp / "run"
    runner.run(
        runner.RunOptions(
            scenarios=[str(f) for f in files],
            planners="weighted-astar,pf-astar",
            repeats=1,
            jobs=2,
            out=out,
            progress=False,
        )
    )
    return out


def test_runs_carry_verdicts_bounds_and_suboptimality(rendered):
    runs = pd.read_csv(rendered / "runs.csv")
    assert set(runs["verdict"].dropna()) <= {"feasible", "infeasible", "unknown"}
    feasible = runs[runs["verdict"] == "feasible"]
    assert len(feasible) >= 12
    assert (feasible["best_known_m"] >= feasible["lower_bound_m"] - 1e-9).all()
    valid = feasible[feasible["valid"]]
    ratio = valid["length_m"] / valid["best_known_m"]
    assert valid["suboptimality"].to_numpy() == pytest.approx(ratio.to_numpy())
    assert runs.loc[~runs["valid"], "suboptimality"].isna().all()
    infeasible = runs[runs["verdict"] == "infeasible"]
    assert len(infeasible) and infeasible["best_known_m"].isna().all()
    summary = pd.read_csv(rendered / "summary.csv")
    assert {"verdict", "best_known_m", "lower_bound_m", "suboptimality_median"} <= set(summary)


def test_the_ground_truth_section(rendered):
    md = (rendered / "report.md").read_text()
    section = md[md.index("## Ground truth") :]
    assert "### bundled and hand-made files" in section
    assert "runs on feasible" in section and "median suboptimality" in section
    assert "Feasible but solved by no variant:" in section
    assert "Performance profiles, rho(tau) at tau = 1, 2 and 10:" in section
    assert (rendered / "figures" / "truth_bundled_and_hand-made_files.png").is_file()
    # the narrowing sweep's 3.9 and 4.0 m tunnels are infeasible: two problems
    assert "2 infeasible" in section
