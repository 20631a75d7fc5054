"""Rendering a run directory: tables, paper comparison, figures, OMPL logs, from runs.jsonl.

`tunnelbench report DIR` calls render_report(DIR): it reads DIR/runs.jsonl
and writes runs.csv, summary.csv, failures.csv, report.md, figures/ and ompl/
into DIR.
Nothing is planned again. Scenario files are re-loaded (from the paths in the
records, then the files given, then the bundled ones) only to draw the scene
and to read the paper's values; a file whose sha256 differs from the recorded
one is named in the report.

Every statistic is computed here. Failures are counted, never dropped: the
success rate is valid solved runs over all runs, and a variant without a
valid run keeps its row with "-" for the medians.

The parts are the modules of this package: tables (runs.csv, summary.csv,
their Markdown, the grouping by motion class), sources (scenario files found
again), paper (the paper comparison and its claims), ladder (what each of the
paper's contributions buys), failures (failures.csv, counts by reason, goals
never reached), sweeps (sweep tables and thresholds), instances (generated
instances: success with Wilson intervals, ranks, solved alone), figures,
ompl_log (OMPL benchmark logs) and sections (one function per section of
report.md). This module puts the sections in order.

Generated instances (scenario files written by `tunnelbench generate`) get
no scenario section and no predictor study each: the "Generated instances"
section aggregates them, with a few path figures.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pandas as pd

from tunnelbench.bench.errors import UserError
from tunnelbench.bench.records import RUNS_FILE, read_runs
from tunnelbench.bench.report.failures import failures_table, reason_counts_markdown
from tunnelbench.bench.report.instances import generated_scenarios, instances_section
from tunnelbench.bench.report.ladder import ladder_section
from tunnelbench.bench.report.paper import RoleRatios, role_ratios
from tunnelbench.bench.report.sections import (
    PREDICTOR_POSES,
    ReportContext,
    all_claims_section,
    claims_section,
    clear,
    draw_deferred,
    failures_section,
    figures_list_section,
    goal_section,
    goal_tolerances,
    intro_section,
    ompl_logs_section,
    outcomes_section,
    paper_section,
    predictor_section,
    provenance_markdown,
    provenance_section,
    scenario_section,
    sweeps_section,
)
from tunnelbench.bench.report.sources import ScenarioSource, find_scenarios
from tunnelbench.bench.report.tables import (
    RUN_COLUMNS,
    SUCCESS_NOTE,
    base_name,
    grouped_metrics_markdown,
    run_frame,
    runs_table,
    scenario_order,
    summary_table,
    write_csv,
)
from tunnelbench.bench.report.truth import attach_ground_truth, truth_section


def tables(
    runs: list[dict[str, Any]], sources: dict[str, ScenarioSource]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The run frame (queries in file order) and its summary."""
    order = {
        n: [q.name for q in s.scenario.queries]
        for n, s in sources.items()
        if s.scenario is not None
    }
    frame = attach_ground_truth(run_frame(runs, order), sources)
    return frame, summary_table(frame)


def render_report(
    out_dir: Path,
    scenario_files: list[Path] | None = None,
    *,
    predictor_poses: int = PREDICTOR_POSES,
) -> dict[str, Path]:
    """Render runs.csv, summary.csv, report.md, figures/ and ompl/ from DIR/runs.jsonl.

    Returns the files written, keyed by their path relative to out_dir.
    Raises UserError when DIR holds no runs.jsonl or no run record.
    """
    from tunnelbench.bench.report import figures

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    if not (out_dir / RUNS_FILE).is_file():
        raise UserError(f"{out_dir}: no {RUNS_FILE} (nothing to report)")
    headers, runs = read_runs(out_dir)
    if not runs:
        raise UserError(f"{out_dir / RUNS_FILE}: no run records (nothing to report)")
    sources = find_scenarios(runs, headers, scenario_files, base=out_dir)
    frame, summary = tables(runs, sources)
    ctx = ReportContext(out_dir, headers, runs, frame, summary, sources)
    ctx.keep(write_csv(runs_table(frame), out_dir / "runs.csv"))
    ctx.keep(write_csv(summary, out_dir / "summary.csv"))
    clear(ctx.fig_dir, "*.png")
    ctx.colours = figures.variant_colours(sorted(frame["variant"].unique()))

    md = intro_section(len(runs), len(headers))
    md += provenance_section(headers, sources)
    md += outcomes_section(frame)
    # Generated instances are aggregated in their own section, not one section each.
    generated = generated_scenarios(frame, sources)
    plain = [n for n, sweep in scenario_order(frame) if not sweep and n not in generated]
    all_ratios: list[RoleRatios] = []
    for name in plain:
        lines, ratios = scenario_section(ctx, name)
        md += lines
        all_ratios += ratios
    if plain:
        md += all_claims_section(all_ratios, summary)
    md += ladder_section(frame[frame["scenario"].isin(plain)])
    md += sweeps_section(ctx)
    md += instances_section(ctx)
    md += truth_section(ctx)
    md += failures_section(ctx)
    # The predictor study times the predictor and FCL: it runs before the figures are
    # drawn in parallel, on an otherwise idle machine.
    studied = {n: s for n, s in sources.items() if n not in generated}
    md += predictor_section(out_dir, studied, predictor_poses)
    figures_drawn = draw_deferred(ctx)
    md += ompl_logs_section(ctx)
    figures_drawn()
    md += figures_list_section(ctx.written)
    md += [f"_Rendered in {time.perf_counter() - t0:.1f} s._", ""]
    report = out_dir / "report.md"
    report.write_text("\n".join(md), encoding="utf-8")
    ctx.keep(report)
    return dict(sorted(ctx.written.items()))


# ----- pytest-benchmark ---------------------------------------------------------
def render_benchmark_report(rows: list[dict[str, Any]], out_dir: Path) -> dict[str, Path]:
    """report.md and report.csv for the pytest-benchmark session, from run-shaped rows.

    rows look like run records (scenario, query, planner, variant, status,
    valid, time_s, metrics nested or flat, ...); the session hook passes
    reports/pytest-benchmark as out_dir. report.csv has the columns of
    runs.csv (plus time_min_s and rounds when the rows carry them); report.md
    has the tables of report.md of a run directory, grouped by motion class
    the same way. Paper values come from the bundled scenario files of the
    same name.
    """
    from tunnelbench.bench.records import git_info, machine_info, now

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = [dict(r) for r in rows]
    sources = find_scenarios(runs, [], None)
    frame, summary = tables(runs, sources)
    extra = [c for c in ("time_min_s", "rounds") if c in frame.columns]
    csv = write_csv(frame.loc[:, [*RUN_COLUMNS, *extra]], out_dir / "report.csv")
    ctx = ReportContext(out_dir, [], runs, frame, summary, sources)
    header = {"machine": machine_info(), "git": git_info(), "time": now()}
    md = [
        "# pytest-benchmark: tunnelbench planners",
        "",
        f"{len(frame)} benchmarks; time_s is pytest-benchmark's median over its rounds. "
        "The path of the last round is validated.",
        "",
        SUCCESS_NOTE,
        "",
        provenance_markdown([header]),
    ]
    all_ratios: list[RoleRatios] = []
    plain = False
    for name, sweep in scenario_order(frame):
        sub = summary[summary["scenario"] == name]
        md += [f"## {name}", "", grouped_metrics_markdown(sub), ""]
        md += goal_section(frame[frame["scenario"] == name], goal_tolerances(ctx))
        src = sources.get(base_name(name, sweep))
        if sweep or src is None or src.scenario is None:
            continue
        paper = paper_section(sub, name, list(src.scenario.queries))
        if paper:
            plain = True
            ratios = role_ratios(sub, name, list(src.scenario.queries))
            all_ratios += ratios
            md += paper + claims_section(ratios, sub, name)
    if plain:
        md += all_claims_section(all_ratios, summary)
    md += ["## Benchmarks that are not valid", "", reason_counts_markdown(failures_table(frame))]
    report = out_dir / "report.md"
    report.write_text("\n".join(md), encoding="utf-8")
    return {"report.csv": csv, "report.md": report}
