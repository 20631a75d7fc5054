"""tunnelbench certify: verdicts with witnesses or proofs, lower bounds, resume, staleness."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from helpers import SCENARIOS

from tunnelbench.bench.certify import (
    CERTIFICATE,
    CertifyOptions,
    certify,
    ground_truth,
    infeasibility_proof,
    read_certificate,
    sidecar,
)
from tunnelbench.bench.cli import main
from tunnelbench.bench.pathio import read_path_csv
from tunnelbench.bench.scenario import load_scenario, load_scenario_variants
from tunnelbench.geometry import validate_path

# A deterministic reference stands in for lattice-tracked where only the
# bookkeeping is under test; it stops on the lattice it has (no clock involved).
REFERENCE = "pf-astar"


def _copy(tmp_path, name):
    shutil.copy(SCENARIOS / name, tmp_path / name)
    return tmp_path / name


def _opts(files, **kw):
    return CertifyOptions(
        files=[str(f) for f in files],
        planner=REFERENCE,
        budget_s=30.0,
        jobs=1,
        progress=False,
        **kw,
    )


@pytest.fixture(scope="module")
def certified(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("certify")
    files = [_copy(tmp, "paper-obstacle-free.toml"), _copy(tmp, "narrowing.toml")]
    summary = certify(_opts(files))
    return tmp, files, summary


def test_every_query_gets_a_verdict(certified):
    _, files, summary = certified
    n = sum(len(sc.queries) for f in files for sc in load_scenario_variants(f))
    assert sum(summary.counts.values()) == n
    for f in files:
        cert = read_certificate(sidecar(f))
        verdicts = [e["verdict"] for e in cert["entries"].values()]
        assert set(verdicts) <= {"feasible", "infeasible", "unknown"}
    assert summary.counts["feasible"] >= 6  # the six paper queries at least


def test_feasible_verdicts_carry_a_valid_witness_and_bounds(certified):
    _, files, _ = certified
    for f in files:
        for sc in load_scenario_variants(f):
            truth = ground_truth(f)
            for q in sc.queries:
                entry = truth[(sc.name, q.name)]
                if entry["verdict"] != "feasible":
                    continue
                path = read_path_csv(sidecar(f) / entry["witness"])
                report = validate_path(sc.scene, path, sc.metrics, q.start_pose, q.goal_pose)
                assert report.valid, report.problems
                assert entry["best_known_m"] == pytest.approx(report.metrics["length_m"])
                straight = float(np.hypot(*(q.goal_pose[:2] - q.start_pose[:2])))
                assert straight - 1e-9 <= entry["lower_bound_m"] <= entry["best_known_m"]
                assert entry["best_to_bound"] >= 1.0


def test_infeasible_verdicts_carry_a_checked_proof(certified):
    """The narrowing sweep's 3.9 m and 4.0 m tunnels: the start collides."""
    _, files, _ = certified
    f = files[1]
    for sc in load_scenario_variants(f):
        truth = ground_truth(f)
        width = sc.sweep["tunnel.width"]
        for q in sc.queries:
            entry = truth[(sc.name, q.name)]
            if width <= 4.0:
                assert entry["verdict"] == "infeasible"
                assert "start pose collides" in entry["reason"]
                assert sc.scene.collides(q.start_pose[None])[0]
            if entry["verdict"] == "infeasible":
                proof = infeasibility_proof(
                    sc.scene, q.start_pose, q.goal_pose, sc.scene.footprint.theta_max
                )
                assert proof == entry["reason"]
            else:
                assert entry["verdict"] in ("feasible", "unknown") and width > 4.0


def test_a_disconnected_tunnel_is_proven_infeasible(tmp_path):
    """A post wider than the passage between start and goal: both poses are free, the
    eroded free region does not connect them."""
    text = (SCENARIOS / "paper-obstacles.toml").read_text()
    text = text.replace(
        'name = "C"\nx = -0.15\ny = 1.0\nr = 0.05', 'name = "C"\nx = 0.0\ny = 1.0\nr = 0.2'
    )
    f = tmp_path / "blocked.toml"
    f.write_text(text.replace('name = "paper-obstacles"', 'name = "blocked"'))
    sc = load_scenario(f)
    q = sc.queries[0]
    assert not sc.scene.collides(np.array([q.start_pose, q.goal_pose])).any()
    proof = infeasibility_proof(sc.scene, q.start_pose, q.goal_pose, sc.scene.footprint.theta_max)
    assert "does not connect start and goal" in proof


def test_resume_keeps_fresh_entries_and_a_changed_file_is_stale(certified, tmp_path, capsys):
    _, files, _ = certified
    f = _copy(tmp_path, "paper-obstacle-free.toml")
    shutil.copytree(sidecar(files[0]), sidecar(f))
    again = certify(_opts([f]))
    assert again.skipped == 6 and sum(again.counts.values()) == 6
    assert again.written == []
    # a planner table or a comment does not change a problem: the entries stay fresh
    f.write_text(f.read_text() + "\n# a comment\n[planners.pf-astar]\nbudget_s = 7.0\n")
    assert main(["check", str(f)]) == 0
    assert "stale" not in capsys.readouterr().out
    assert certify(_opts([f])).skipped == 6
    # a moved goal does: check says one entry is stale, certify makes that one anew
    f.write_text(f.read_text().replace("goal = [-0.67, 11.2, 0.0]", "goal = [-0.6, 11.2, 0.0]", 1))
    assert main(["check", str(f)]) == 0
    assert "certificate stale (1 entry" in capsys.readouterr().out
    redo = certify(_opts([f]))
    assert redo.skipped == 5 and sum(redo.counts.values()) == 6
    cert = json.loads((sidecar(f) / CERTIFICATE).read_text())
    sc = load_scenario(f)
    assert all(
        e["problem_sha256"] == sc.problem_sha256(e["query"]) for e in cert["entries"].values()
    )


def test_unknown_says_what_the_reference_did(tmp_path):
    """A reference that cannot solve the query (pf-astar refuses a start inside its
    predictor's margin) leaves an unknown verdict with its reason, and a bound."""
    f = _copy(tmp_path, "narrowing.toml")
    summary = certify(_opts([f]))
    assert summary.counts["unknown"] >= 1
    cert = read_certificate(sidecar(f))
    unknown = [e for e in cert["entries"].values() if e["verdict"] == "unknown"]
    for e in unknown:
        assert e["reason"].startswith(f"{REFERENCE} (")
        assert e["lower_bound_m"] is not None and math.isfinite(e["lower_bound_m"])


def test_generate_feasible_only_redraws_and_drops(tmp_path):
    """generate --feasible-only: every query left is certified feasible; the files'
    first draws are those of a plain generate where they were feasible."""
    from tunnelbench.bench.generate import generate

    plain = generate("drift", 3, 7, tmp_path / "plain")
    opts = CertifyOptions(planner="weighted-astar", budget_s=30.0, jobs=1, progress=False)
    summary = generate("drift", 3, 7, tmp_path / "checked", certify_with=opts, feasible_only=True)
    assert summary.verdicts.get("feasible", 0) == summary.queries > 0
    assert set(summary.verdicts) == {"feasible"}
    for path in summary.files:
        sc = load_scenario(path)
        truth = ground_truth(path)
        assert all(truth[(sc.name, q.name)]["verdict"] == "feasible" for q in sc.queries)
        first = load_scenario(tmp_path / "plain" / path.name)
        redrawn = "--feasible-only" in path.read_text()
        if not redrawn:
            assert [q.start for q in sc.queries] == [q.start for q in first.queries]
    assert len(plain.files) >= len(summary.files)
    assert summary.redrawn >= len(summary.dropped)


def test_recorded_runs_lower_best_known_costs_and_prove_unknowns_feasible(tmp_path):
    """certify --from-runs: an unknown query that a recorded run solved validly becomes
    feasible with that path as its witness (validated again); nothing gets longer."""
    from tunnelbench.bench import runner

    f = _copy(tmp_path, "narrowing.toml")
    certify(_opts([f]))
    before = read_certificate(sidecar(f))["entries"]
    unknown = {k for k, e in before.items() if e["verdict"] == "unknown"}
    assert unknown
    out = tmp_path / "runs"
    runner.run(
        runner.RunOptions(
            scenarios=[str(f)],
            planners="grid-astar",
            repeats=1,
            jobs=1,
            out=out,
            progress=False,
            report=False,
        )
    )
    summary = certify(_opts([f], from_runs=[out]))
    after = read_certificate(sidecar(f))["entries"]
    assert summary.improved >= 1
    proved = [k for k in unknown if after[k]["verdict"] == "feasible"]
    assert proved
    for k, e in after.items():
        if before[k]["best_known_m"] is not None:
            assert e["best_known_m"] <= before[k]["best_known_m"] + 1e-12
        assert e["verdict"] != "infeasible" or before[k]["verdict"] == "infeasible"
    for k in proved:
        sc = next(v for v in load_scenario_variants(f) if v.name == after[k]["scenario"])
        q = sc.query(after[k]["query"])
        path = read_path_csv(sidecar(f) / after[k]["witness"])
        assert validate_path(sc.scene, path, sc.metrics, q.start_pose, q.goal_pose).valid
        assert "grid-astar" in after[k]["reason"]
