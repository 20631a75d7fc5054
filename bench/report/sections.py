"""The sections of report.md, one function each, every one a function of the runs.

Each section function returns its Markdown lines; a section that writes
files (figures, OMPL logs) writes them through a ReportContext, which keeps
the list of files written. render_report() in bench/report/render.py only puts the
sections in order, so that a new section lands as one function and can be
tested alone.
"""

from __future__ import annotations

import multiprocessing
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from tunnelbench.bench.records import RUNS_FILE, portable_argv, portable_path
from tunnelbench.bench.report import ompl_log
from tunnelbench.bench.report.failures import (
    failures_table,
    never_reached_lines,
    reason_counts_markdown,
)
from tunnelbench.bench.report.paper import (
    BELOW_BOUND,
    PAPER_HEADERS,
    PIVOT_NOTE,
    ROLES,
    RoleRatios,
    claims_markdown,
    missing_roles,
    paper_rows,
    ratio_table,
    role_ratios,
)
from tunnelbench.bench.report.sources import ScenarioSource
from tunnelbench.bench.report.sweeps import (
    PICKS_PER_QUERY,
    sweep_groups,
    sweep_markdown,
    sweep_picks,
    thresholds_markdown,
)
from tunnelbench.bench.report.tables import (
    SUCCESS_NOTE,
    base_name,
    grouped_metrics_markdown,
    md_table,
    motion_classes,
    num,
    scenario_order,
    write_csv,
)
from tunnelbench.bench.scenario import SweepSpec
from tunnelbench.planners.status import STATUSES

PREDICTOR_POSES = 2000
PREDICTOR_SEED = 0


@dataclass
class ReportContext:
    """What the sections of one report share: the data, the scene files, the outputs."""

    out_dir: Path
    headers: list[dict[str, Any]]
    runs: list[dict[str, Any]]
    frame: pd.DataFrame
    summary: pd.DataFrame
    sources: dict[str, ScenarioSource]
    colours: dict[str, Any] = field(default_factory=dict)
    written: dict[str, Path] = field(default_factory=dict)
    deferred: list[tuple[Callable[..., Any], tuple[Any, ...]]] = field(default_factory=list)

    @property
    def fig_dir(self) -> Path:
        return self.out_dir / "figures"

    def keep(self, path: Path) -> Path:
        """Note a file written, keyed by its path relative to out_dir."""
        self.written[str(path.relative_to(self.out_dir))] = path
        return path

    def defer(self, draw: Callable[..., Path], *args: Any) -> None:
        """A figure to draw later, with the others (draw_deferred): draw(*args)."""
        self.deferred.append((draw, args))


# The deferred figures of the report being drawn: forked workers inherit the list
# and draw their share by index, so that nothing (scenes with FCL objects) is pickled.
_DEFERRED: list[tuple[Callable[..., Any], tuple[Any, ...]]] = []


def _draw_one(index: int) -> None:
    draw, args = _DEFERRED[index]
    draw(*args)


def draw_deferred(ctx: ReportContext, processes: int | None = None) -> Callable[[], None]:
    """Start drawing ctx's deferred figures; returns the function that waits for them.

    The figures are independent, and each path figure takes 1-3 s of
    matplotlib, so they are drawn by up to `processes` forked workers (default:
    the cores this process may use, at most 4) while the caller writes the
    sections that need no figure. Where fork is unavailable, or for a single
    figure, they are drawn here, at once. A figure that fails raises from the
    returned function, as it would have from the section.
    """
    global _DEFERRED
    jobs, ctx.deferred = ctx.deferred, []
    if processes is None:
        processes = min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    try:
        forking = multiprocessing.get_context("fork") if processes > 1 and len(jobs) > 1 else None
    except ValueError:
        forking = None
    if forking is None:
        for draw, args in jobs:
            draw(*args)
        return lambda: None
    _DEFERRED = jobs
    pool = forking.Pool(min(processes, len(jobs)))
    pending = pool.map_async(_draw_one, range(len(jobs)), chunksize=1)

    def wait() -> None:
        global _DEFERRED
        try:
            pending.get()
        finally:
            pool.close()
            pool.join()
            _DEFERRED = []

    return wait


# ----- small helpers ------------------------------------------------------------
def slug(text: str) -> str:
    """A file-name-safe form of a scenario or query name ("->" becomes "-to-")."""
    text = text.replace("->", "-to-")
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"


def queries_of(src: ScenarioSource | None) -> list[Any]:
    """The queries of a found scenario file, in file order ([] when not found)."""
    if src is not None and src.scenario is not None:
        return list(src.scenario.queries)
    return []


def clear(directory: Path, pattern: str) -> None:
    """Remove outputs of an earlier render so that every file is a function of the runs."""
    if directory.is_dir():
        for p in directory.glob(pattern):
            if p.is_file():
                p.unlink()


# ----- introduction, provenance, outcomes ------------------------------------------
def intro_section(n_runs: int, n_headers: int) -> list[str]:
    """The title and what the success rate and the medians mean."""
    return [
        "# tunnelbench report",
        "",
        f"Rendered from `{RUNS_FILE}` only ({n_runs} runs, {n_headers} header "
        "record(s)); nothing was planned again. `tunnelbench report DIR` re-renders it.",
        "",
        SUCCESS_NOTE,
        "Failed, timeout, invalid_query, invalid (a path that fails validation) and "
        "crashed runs all count against success. Medians and quartiles [q25, q75] are "
        "over valid runs; '-' means no valid run.",
        "",
        "Every table lists the variants that drive like the machine's motion model first, "
        "then the holonomic references, which ignore it (a variant's class is the "
        "motion_class its runs record).",
        "",
    ]


_MACHINE_KEYS = (
    "cpu",
    "cores",
    "platform",
    "python",
    "numpy",
    "ompl",
    "python-fcl",
    "shapely",
    "tunnelbench",
)


def provenance_markdown(headers: Sequence[Mapping[str, Any]]) -> str:
    """Per invocation: command, commit, master seed, record format and machine."""
    if not headers:
        return "No header record in runs.jsonl: machine, versions, commit and seed are unknown.\n"
    lines = []
    for i, h in enumerate(headers, 1):
        machine = h.get("machine") or h.get("machine_info") or {}
        git = h.get("git") or h.get("git_info") or {}
        commit = git.get("commit") or h.get("commit") or "unknown"
        dirty = git.get("dirty")
        lines.append(f"**Invocation {i}** ({h.get('time', 'time unknown')})")
        lines.append("")
        rows = [
            ["command", " ".join(portable_argv(h.get("argv") or [])) or "-"],
            ["commit", f"{commit}{' (dirty working tree)' if dirty else ''}"],
            ["master seed", h.get("master_seed", "unknown")],
            ["record format", h.get("format", "unknown")],
        ]
        rows += [[k, machine.get(k, "-")] for k in _MACHINE_KEYS if k in machine]
        rows += [[k, v] for k, v in machine.items() if k not in _MACHINE_KEYS]
        lines.append(md_table(["", ""], rows))
        lines.append("")
    return "\n".join(lines)


def scenarios_markdown(sources: Mapping[str, ScenarioSource]) -> str:
    """Per scenario: the recorded file and sha256, the current sha256, the check."""
    rows = []
    for name, src in sources.items():
        rows.append(
            [
                name,
                ", ".join(dict.fromkeys(map(portable_path, src.recorded_files))) or "-",
                ", ".join(src.recorded_sha256) or "-",
                src.current_sha256 or "-",
                src.status,
            ]
        )
    return md_table(
        ["scenario", "recorded file", "recorded sha256", "current sha256", "file check"], rows
    )


def provenance_section(
    headers: Sequence[Mapping[str, Any]], sources: Mapping[str, ScenarioSource]
) -> list[str]:
    """## Provenance: the invocations, then the scenario files and their check."""
    return [
        "## Provenance",
        "",
        provenance_markdown(headers),
        "### Scenario files",
        "",
        scenarios_markdown(sources),
        "",
    ]


def outcomes_section(frame: pd.DataFrame) -> list[str]:
    """## Outcomes: the number of runs of each status."""
    rows = [[s, int((frame["status"] == s).sum())] for s in STATUSES]
    rows.append(["other", int((~frame["status"].isin(STATUSES)).sum())])
    return ["## Outcomes", "", md_table(["status", "runs"], rows), ""]


# ----- one scenario -----------------------------------------------------------------
def scenario_table_section(ctx: ReportContext, name: str) -> list[str]:
    """The scenario's heading, its file check, its metrics table and its box figure."""
    from tunnelbench.bench.report import figures

    src = ctx.sources.get(name)
    lines = [f"## Scenario {name}", ""]
    if src is not None and src.file is not None:
        lines += [f"File `{src.file.name}`: {src.status}.", ""]
    elif src is not None:
        lines += [f"Scenario file {src.status}: no scene figures or paper values.", ""]
    lines += [grouped_metrics_markdown(ctx.summary[ctx.summary["scenario"] == name]), ""]
    runs_here = ctx.frame[ctx.frame["scenario"] == name]
    lines += goal_section(runs_here, goal_tolerances(ctx))
    box = ctx.keep(ctx.fig_dir / f"box_{slug(name)}.png")
    ctx.defer(figures.box_figure, runs_here, ctx.colours, box, name, motion_classes(ctx.frame))
    lines += [f"![time and clearance per variant, {name}](figures/{box.name})", ""]
    return lines


def goal_tolerances(ctx: ReportContext) -> dict[str, float | None]:
    """scenario name -> its goal tolerance (a swept metrics.goal_tol counts), None if unknown."""
    out: dict[str, float | None] = {}
    for name, sweep in scenario_order(ctx.frame):
        src = ctx.sources.get(base_name(name, sweep))
        tol = None if src is None or src.scenario is None else src.scenario.metrics.goal_tol
        out[name] = num(sweep["metrics.goal_tol"]) if "metrics.goal_tol" in sweep else tol
    return out


def goal_section(frame: pd.DataFrame, goal_tol: Mapping[str, float | None]) -> list[str]:
    """The variants that never reach the goal within its tolerance ([] when none)."""
    lines = never_reached_lines(frame, goal_tol)
    return [*lines, ""] if lines else []


def draw_paths(ctx: ReportContext, name: str, query: Any, sweep: Mapping[str, Any]) -> Path | None:
    """The path figure of one scenario x query (None when the scene is unavailable),
    deferred: draw_deferred() draws it."""
    from tunnelbench.bench.report import figures

    src = ctx.sources.get(base_name(name, sweep))
    scene = src.scene(sweep) if src is not None else None
    if scene is None or query is None:
        return None
    here = ctx.frame[(ctx.frame["scenario"] == name) & (ctx.frame["query"] == query.name)]
    png = ctx.fig_dir / f"paths_{slug(name)}_{slug(query.name)}.png"
    ctx.defer(figures.path_figure, scene, query, here, ctx.colours, png, f"{name}: {query.name}")
    return ctx.keep(png)


def path_figures_section(ctx: ReportContext, name: str) -> list[str]:
    """Per query of a scenario: its heading, its note and its path figure."""
    src = ctx.sources.get(name)
    queries = queries_of(src)
    sub = ctx.summary[ctx.summary["scenario"] == name]
    lines: list[str] = []
    for qname in sub["query"].unique():
        q = next((q for q in queries if q.name == qname), None)
        lines += [f"### {name}: {qname}", ""]
        if q is not None and q.note:
            lines += [f"Query note: {q.note}", ""]
        png = draw_paths(ctx, name, q, {})
        if png is not None:
            lines += [f"![paths of every variant, {name} {qname}](figures/{png.name})", ""]
        else:
            lines += ["(No path figure: the scenario file was not found.)", ""]
    return lines


def paper_section(summary: pd.DataFrame, name: str, queries: Sequence[Any]) -> list[str]:
    """### paper vs ours: the paper's values beside our medians ([] without paper values)."""
    rows = paper_rows(summary, name, queries)
    if not rows:
        return []
    lines = [
        f"### {name}: paper vs ours",
        "",
        f"Paper 'before' = our `{ROLES['before']}`, paper 'after' = our "
        f"`{ROLES['after']}`. Ours = median over valid runs; ratio = ours / paper. "
        f"'{BELOW_BOUND}': the paper's length is shorter than the straight line "
        "from start to goal, which no path can be.",
        "",
        PIVOT_NOTE,
        "",
        md_table(PAPER_HEADERS, rows),
        "",
    ]
    notes = [f"- {q.name}: {q.paper.note}" for q in queries if q.paper and q.paper.note]
    if notes:
        lines += ["Notes in the scenario file:", "", *notes, ""]
    return lines


def claims_section(ratios: Sequence[RoleRatios], summary: pd.DataFrame, name: str) -> list[str]:
    """### the paper's claims, checked: the per-query ratios and the verdicts."""
    lines = [f"### {name}: the paper's claims, checked", ""]
    if ratios:
        lines += [
            f"Ratios of medians `{ROLES['after']}` / `{ROLES['before']}` per query "
            "(< 1: pf-astar lower), ours and the paper's. Smoother is checked on max "
            "turn, the paper's figure, and on max heading change, because max turn "
            "cannot see turns in place (pivots).",
            "",
            ratio_table(ratios),
            "",
        ]
    return [*lines, claims_markdown(ratios, name, missing_roles(summary)), ""]


def scenario_section(ctx: ReportContext, name: str) -> tuple[list[str], list[RoleRatios]]:
    """## Scenario: table, path figures, paper vs ours and claims; and its role ratios."""
    sub = ctx.summary[ctx.summary["scenario"] == name]
    queries = queries_of(ctx.sources.get(name))
    lines = scenario_table_section(ctx, name) + path_figures_section(ctx, name)
    paper = paper_section(sub, name, queries)
    if not paper:
        return lines, []
    ratios = role_ratios(sub, name, queries)
    return lines + paper + claims_section(ratios, sub, name), ratios


def all_claims_section(ratios: Sequence[RoleRatios], summary: pd.DataFrame) -> list[str]:
    """## The paper's claims over all scenarios."""
    return [
        "## The paper's claims over all scenarios",
        "",
        claims_markdown(ratios, "all scenarios", missing_roles(summary)),
        "",
    ]


# ----- sweeps -------------------------------------------------------------------------
def sweep_section(ctx: ReportContext, base: str, key: str, names: Sequence[str]) -> list[str]:
    """### one sweep: its table, its sweep figure and links to chosen path figures."""
    from tunnelbench.bench.report import figures

    sub_runs = ctx.frame[ctx.frame["scenario"].isin(names)]
    harder = sweep_direction(ctx.sources.get(base))
    lines = [f"### {base}: sweep over {key}", "", sweep_markdown(sub_runs), ""]
    lines += [
        f"Where each variant stops finding a valid path, per query ({harder} values are harder):",
        "",
        thresholds_markdown(sub_runs, key, harder),
        "",
    ]
    lines += goal_section(sub_runs, goal_tolerances(ctx))
    png = ctx.keep(ctx.fig_dir / f"sweep_{slug(base)}_{slug(key)}.png")
    ctx.defer(figures.sweep_figure, sub_runs, key, ctx.colours, png, base)
    lines += [f"![success and time against {key}](figures/{png.name})", ""]
    if is_length_sweep(key, sub_runs):
        png = ctx.keep(ctx.fig_dir / f"scaling_{slug(base)}_{slug(key)}.png")
        ctx.defer(figures.scaling_figure, sub_runs, key.split(",")[0], ctx.colours, png, base)
        lines += [
            f"Time against {key}, log-log (a length sweep: {LENGTH_SWEEP_RULE}):",
            "",
            f"![time against {key}, log-log](figures/{png.name})",
            "",
        ]
    queries = queries_of(ctx.sources.get(base))
    links = []
    for name, qname in sweep_picks(sub_runs, names):
        sweep = sub_runs[sub_runs["scenario"] == name]["sweep"].iloc[0]
        q = next((q for q in queries if q.name == qname), None)
        png = draw_paths(ctx, name, q, sweep)
        if png is not None:
            links.append(f"[{name} {qname}](figures/{png.name})")
    if links:
        lines += [
            "Path figures at the smallest and largest value and where the set of "
            "variants with a valid run changes most (at most "
            f"{PICKS_PER_QUERY} per query): " + ", ".join(links),
            "",
        ]
    return lines


def sweep_direction(source: ScenarioSource | None) -> str:
    """The scenario file's [sweep] harder, from its checked spec (the schema's
    default when the file is not found)."""
    scenario = source.scenario if source is not None else None
    sweep = scenario.spec.sweep if scenario is not None else None
    return sweep.harder if sweep is not None else SweepSpec.model_fields["harder"].default


LENGTH_SWEEP_RULE = (
    "the swept key's last part contains 'length', or its values are all positive and "
    "span more than a factor 10"
)


def is_length_sweep(key: str, frame: pd.DataFrame) -> bool:
    """Whether a sweep gets the log-log time figure (LENGTH_SWEEP_RULE); the first
    key of a multi-key sweep decides."""
    first = key.split(",")[0]
    if "length" in first.rsplit(".", 1)[-1].lower():
        return True
    values = pd.to_numeric(
        pd.Series([s.get(first) for s in frame["sweep"]], dtype=object), errors="coerce"
    ).dropna()
    return bool(len(values)) and bool((values > 0).all()) and values.max() > 10 * values.min()


def sweeps_section(ctx: ReportContext) -> list[str]:
    """## Sweeps: one subsection per swept base scenario and key ([] without sweeps)."""
    groups = sweep_groups(ctx.frame)
    if not groups:
        return []
    lines = ["## Sweeps", ""]
    for (base, key), names in groups.items():
        lines += sweep_section(ctx, base, key, names)
    return lines


# ----- failures, the predictor study ---------------------------------------------------
def failures_section(ctx: ReportContext) -> list[str]:
    """## Failed and invalid runs: writes failures.csv, shows the counts by reason."""
    table = failures_table(ctx.frame)
    csv = ctx.keep(write_csv(table, ctx.out_dir / "failures.csv"))
    lines = ["## Failed and invalid runs", ""]
    if not table.empty:
        lines += [
            f"{len(table)} of {len(ctx.frame)} runs are not valid; [{csv.name}]({csv.name}) "
            "lists every one (scenario, query, variant, repeat, seed, status, reason, flags, "
            "message). Counts by reason: the status and, for an invalid path, the kind of "
            "the validator's first problem (the flags name every problem kind).",
            "",
        ]
    return [*lines, reason_counts_markdown(table), ""]


def predictor_markdown(out_dir: Path, sources: Mapping[str, ScenarioSource], n_poses: int) -> str:
    """The predictor-vs-exact table per scenario: the runner's, or computed now."""
    written = (
        sorted((out_dir / "predictor").glob("**/*.md")) if (out_dir / "predictor").is_dir() else []
    )
    if written:
        parts = [
            "Read from the predictor study the runner wrote "
            f"({', '.join(str(p.relative_to(out_dir)) for p in written)}).",
            "",
        ]
        parts += [p.read_text(encoding="utf-8").strip() + "\n" for p in written]
        return "\n".join(parts)
    if n_poses <= 0:
        return "Not computed (predictor_poses=0)."
    from tunnelbench.bench.study import predictor_markdown as study_markdown
    from tunnelbench.bench.study import predictor_study

    parts = [
        f"Computed at report time (DIR/predictor/ holds no study): {n_poses} poses per "
        f"scenario, seed {PREDICTOR_SEED}, so that `report` stays fast; "
        "`tunnelbench study predictor` runs the full study. The confusion counts are "
        "reproducible; the throughput figures are timings of this machine now and vary. "
        "Each scenario is studied as its file stands (swept values are not studied apart).",
        "",
    ]
    for name, src in sources.items():
        if src.scenario is None:
            parts.append(f"{name}: scenario file not found; no study.\n")
            continue
        study = predictor_study(src.scenario, n_poses=n_poses, seed=PREDICTOR_SEED)
        parts.append(study_markdown(study).replace("### ", "#### ", 1))
    return "\n".join(parts)


def predictor_section(
    out_dir: Path, sources: Mapping[str, ScenarioSource], n_poses: int
) -> list[str]:
    """## Predictor vs exact collision."""
    text = predictor_markdown(out_dir, sources, n_poses)
    return ["## Predictor vs exact collision", "", text, ""]


# ----- OMPL logs, the list of figures ---------------------------------------------------
def ompl_setup(scen: str, query: str, src: ScenarioSource | None, sweep: Mapping[str, Any]) -> str:
    """The setup text of an OMPL log: scenario, sweep, file check, start and goal."""
    lines = [f"tunnelbench scenario {scen}, query {query}"]
    if sweep:
        lines.append("sweep: " + ", ".join(f"{k} = {v}" for k, v in sweep.items()))
    if src is not None:
        where = portable_path(src.file) if src.file else "-"
        lines.append(f"scenario file: {where} ({src.status})")
        lines.append(f"recorded sha256: {', '.join(src.recorded_sha256) or '-'}")
        if src.scenario is not None:
            q = next((q for q in src.scenario.queries if q.name == query), None)
            if q is not None:
                lines.append(f"start (x, y, theta rad): {q.start}; goal: {q.goal}")
    return "\n".join(lines)


def write_ompl_logs(ctx: ReportContext) -> list[Path]:
    """One OMPL benchmark log per scenario x query under DIR/ompl/."""
    ompl_dir = ctx.out_dir / "ompl"
    clear(ompl_dir, "*.log")
    header = ctx.headers[-1] if ctx.headers else {}
    logs = []
    for (scen, query), g in ctx.frame.groupby(["scenario", "query"], sort=False):
        recs = [r for r in ctx.runs if r.get("scenario") == scen and r.get("query") == query]
        recs.sort(key=lambda r: (str(r.get("variant")), num(r.get("repeat"))))
        sweep = g["sweep"].iloc[0]
        src = ctx.sources.get(base_name(scen, sweep))
        path = ompl_log.write_log(
            ompl_dir / f"{slug(scen)}_{slug(query)}.log",
            recs,
            experiment=f"{scen}:{query}",
            header=header,
            setup=ompl_setup(scen, query, src, sweep),
            variants=list(g["variant"].unique()),
        )
        logs.append(ctx.keep(path))
    return logs


def ompl_logs_section(ctx: ReportContext) -> list[str]:
    """## OMPL benchmark logs: writes them and links each."""
    logs = write_ompl_logs(ctx)
    return [
        "## OMPL benchmark logs",
        "",
        "One log per scenario x query in the format of ompl::tools::Benchmark. Load them "
        "into a Planner Arena database with `ompl_benchmark_statistics -d bench.db ompl/*.log` "
        "(the script ships with the ompl wheel). Units are listed in each log's setup text.",
        "",
        *[f"- [{p.name}](ompl/{p.name})" for p in logs],
        "",
    ]


def figures_list_section(written: Mapping[str, Path]) -> list[str]:
    """## Figures: a link to every figure written."""
    return ["## Figures", "", *[f"- [{k}]({k})" for k in written if k.startswith("figures/")], ""]
