"""The generated-instances section, on synthetic run records.

The records name generated scenario files (written by the generator into a
temporary folder) or scenarios whose files are not found; nothing is planned.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import pandas as pd
import pytest

from tunnelbench.bench.cli import main
from tunnelbench.bench.report import render_report
from tunnelbench.bench.report.instances import (
    generator_runs,
    instance_summary,
    instance_table,
    instances_section,
    problem_ranks,
    wilson_interval,
)
from tunnelbench.bench.report.sections import ReportContext, draw_deferred
from tunnelbench.bench.report.sources import find_scenarios
from tunnelbench.bench.report.tables import run_frame, summary_table
from tunnelbench.planners.status import Status


def run(scenario, query, variant, valid, time_s=0.1, repeat=0, status=None, **top):
    status = status or (Status.SOLVED if valid else Status.FAILED)
    rec = {
        "type": "run",
        "scenario": scenario,
        "sweep": {},
        "query": query,
        "planner": variant,
        "variant": variant,
        "repeat": repeat,
        "seed": repeat,
        "status": str(status),
        "valid": bool(valid),
        "motion_class": "machine",
        "time_s": time_s,
        "budget_s": 5.0,
        "message": "" if valid else "no path",
        "stats": {},
        "metrics": {},
        "path": None,
    }
    rec.update(top)
    return rec


# P1: A 0.1 s, B 0.2 s, C invalid. P2: A and B tie at 0.3 s, C fails.
# P3: only C (solved alone). P4: nobody.
DESIGN = {
    ("gen-drift-s7-0000", "along-1"): {"A": 0.1, "B": 0.2, "C": None},
    ("gen-drift-s7-0000", "along-2"): {"A": 0.3, "B": 0.3, "C": None},
    ("gen-drift-s7-0001", "along-1"): {"A": None, "B": None, "C": 0.5},
    ("gen-drift-s7-0001", "along-2"): {"A": None, "B": None, "C": None},
}


def design_records(**top):
    out = []
    for (scen, query), times in DESIGN.items():
        for variant, t in times.items():
            status = (
                Status.INVALID if (variant == "C" and t is None and query == "along-1") else None
            )
            out.append(run(scen, query, variant, t is not None, t or 1.0, status=status, **top))
    return out


# ----- the Wilson interval -------------------------------------------------------------
@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        # Newcombe (1998), Stat. Med. 17:857, Table I, method 3 (score, no correction).
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
        # By hand: p = 1/2 is the interval's centre; 0.5 +- 0.35.
        (2, 4, 0.1500, 0.8500),
    ],
)
def test_wilson_interval_against_published_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-5) and hi == pytest.approx(high, abs=5e-5)


def test_wilson_interval_is_symmetric_and_stays_in_0_1():
    for n in (1, 5, 30):
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            lo2, hi2 = wilson_interval(n - k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0
            assert lo == pytest.approx(1 - hi2) and hi == pytest.approx(1 - lo2)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


# ----- ranks, solved alone, success -----------------------------------------------------
def test_ranks_share_ties_and_put_failures_last_together():
    assert problem_ranks([0.1, 0.2, None]) == [1.0, 2.0, 3.0]
    assert problem_ranks([0.3, 0.3, None]) == [1.5, 1.5, 3.0]
    assert problem_ranks([None, None, 0.5]) == [2.5, 2.5, 1.0]
    assert problem_ranks([None, None, None, None]) == [2.5] * 4


def test_instance_statistics_on_designed_records():
    table = instance_table(run_frame(design_records()), "g")
    ranks = table.pivot_table(index=["scenario", "query"], columns="variant", values="rank")
    assert ranks.to_numpy().tolist() == [
        [1.0, 2.0, 3.0],
        [1.5, 1.5, 3.0],
        [2.5, 2.5, 1.0],
        [2.0] * 3,
    ]
    alone = table[table["solved_alone"]]
    assert list(zip(alone["scenario"], alone["query"], alone["variant"], strict=True)) == [
        ("gen-drift-s7-0001", "along-1", "C")
    ]
    summary = instance_summary(table).set_index("variant")
    assert summary["problems"].to_dict() == {"A": 4, "B": 4, "C": 4}
    assert summary["solved"].to_dict() == {"A": 2, "B": 2, "C": 1}
    assert summary["solved_alone_share"].to_dict() == {"A": 0.0, "B": 0.0, "C": 0.25}
    assert summary["mean_rank"].to_dict() == pytest.approx({"A": 1.75, "B": 2.0, "C": 2.25})
    for v, k in (("A", 2), ("C", 1)):
        assert (summary.loc[v, "success_ci_low"], summary.loc[v, "success_ci_high"]) == (
            pytest.approx(wilson_interval(k, 4))
        )
    assert summary.loc["C", "success_ci_low"] == pytest.approx(0.0456, abs=5e-5)
    assert summary.loc["C", "success_ci_high"] == pytest.approx(0.6994, abs=5e-5)
    # Ordered by mean rank; the median time is over the problems a variant solves.
    assert list(summary.index) == ["A", "B", "C"]
    assert summary.loc["A", "time_s_median"] == pytest.approx(0.2)


def test_a_variant_solves_a_problem_with_at_least_half_of_its_runs_valid():
    recs = [
        run("gen-drift-s1-0000", "q", "A", True, 0.2, repeat=0),
        run("gen-drift-s1-0000", "q", "A", False, repeat=1),
        run("gen-drift-s1-0000", "q", "B", True, 0.1, repeat=0),
        run("gen-drift-s1-0000", "q", "B", False, repeat=1),
        run("gen-drift-s1-0000", "q", "B", False, repeat=2),
    ]
    table = instance_table(run_frame(recs)).set_index("variant")
    assert table.loc["A", "solved"] and not table.loc["B", "solved"]
    assert table.loc["A", "solved_alone"] and table.loc["A", "rank"] == 1.0
    assert table.loc["B", "rank"] == 2.0 and table.loc["B", "valid_runs"] == 1


# ----- which scenarios are generated ------------------------------------------------------
def source_of(text):
    return SimpleNamespace(
        scenario=SimpleNamespace(spec=SimpleNamespace(metadata=SimpleNamespace(source=text)))
    )


def test_generated_scenarios_are_grouped_by_generator_run():
    recs = [
        run("a", "q", "A", True),
        run("b", "q", "A", True),
        run("gen-drift-s3-0000", "q", "A", True),  # no file: by its name
        run("gen-drift-s3-0001", "q", "A", True),
        run("gen-network-s3-1a2b3c-0000", "q", "A", True),
        run("handmade", "q", "A", True),
        run("gen-drift-s3-0002", "q", "A", True, sweep={"tunnel.width": 5.0}),
    ]
    src = "tunnelbench generate drift, version 1, seed 9, params 0123456789ab"
    sources = {
        "a": source_of(f"{src}, instance 0"),
        "b": source_of(f"{src}, instance 1"),
        "handmade": source_of("my mine plan"),
    }
    runs = generator_runs(run_frame(recs), sources)
    assert runs == {
        src: ["a", "b"],
        "gen-drift-s3": ["gen-drift-s3-0000", "gen-drift-s3-0001"],
        "gen-network-s3-1a2b3c": ["gen-network-s3-1a2b3c-0000"],
    }


# ----- the section and the report -----------------------------------------------------
@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen")
    assert main(["generate", "drift", "--count", "2", "--seed", "7", "--out", str(out)]) == 0
    return sorted(out.glob("*.toml"))


def records_for(files):
    recs = []
    for rec in design_records():
        path = next(f for f in files if f.stem == rec["scenario"])
        rec["scenario_file"] = str(path)
        recs.append(rec)
    return recs


def test_instances_section_writes_its_table_and_csv(generated, tmp_path):
    runs = records_for(generated)
    sources = find_scenarios(runs, [], generated)
    frame = run_frame(runs)
    ctx = ReportContext(tmp_path, [], runs, frame, summary_table(frame), sources)
    lines = instances_section(ctx)
    assert not list((tmp_path / "figures").glob("paths_*.png"))  # deferred, not yet drawn
    draw_deferred(ctx)()
    text = "\n".join(lines)
    assert lines[0] == "## Generated instances"
    assert "### tunnelbench generate drift, version 2, seed 7, params" in text
    assert "2 generated files, 4 problems; solved by no variant: 1 (25%)." in text
    assert "| C | 4 | 25% (1/4) [5%, 70%] | 25% (1) | 2.25 | 0.5 |" in text
    csv = pd.read_csv(tmp_path / "instances.csv")
    assert len(csv) == 12 and csv["solved_alone"].sum() == 1
    # Three path figures: a problem solved alone, one solved by none, the first.
    assert len(list((tmp_path / "figures").glob("paths_*.png"))) == 3
    assert "instances.csv" in ctx.written


def test_no_generated_instance_no_section(tmp_path):
    frame = run_frame([run("handmade", "q", "A", True)])
    ctx = ReportContext(tmp_path, [], [], frame, summary_table(frame), {})
    assert instances_section(ctx) == []


def test_render_report_aggregates_generated_instances(generated, tmp_path):
    with (tmp_path / "runs.jsonl").open("w") as f:
        for rec in records_for(generated):
            f.write(json.dumps(rec) + "\n")
    written = render_report(tmp_path, predictor_poses=50)
    md = (tmp_path / "report.md").read_text()
    assert "## Generated instances" in md and "instances.csv" in written
    # No scenario section and no predictor study for each generated file.
    assert "## Scenario gen-drift" not in md
    assert "#### gen-drift" not in md
