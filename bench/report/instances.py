"""Generated instances: success with confidence intervals, a ranking per instance,
and the instances each variant solves alone.

Which scenarios are generated: those whose scenario file (found again by
report.sources) has a metadata.source written by `tunnelbench generate`
(bench.generate.parse_source: "tunnelbench generate drift, version 1, seed 7,
params ..., instance 3"); a scenario whose file is not found counts when its
name has the generator's form, gen-{kind}-s{seed}[-{digest}]-{instance}.
Instances are grouped by generator run: the source without its ", instance
K" (or the name without its instance number), so two generator runs in one
record file are aggregated apart.

The statistical unit is a problem: one query of one generated file. A
variant solves a problem when at least half of its runs on it are valid
(with `[run] repeats = 1`, the generator's default: when its run is valid).

- success rate: problems solved / problems run, with the 95 % Wilson score
  interval (wilson_interval). It treats problems as independent; the
  queries of one file share its tunnel, so the interval is a little narrow
  when planners fail on whole tunnels.
- rank per problem: the variants that solve it are ranked by their median
  time over valid runs, fastest first; equal medians share the mean of their
  places. The variants that ran the problem but do not solve it all share the
  remaining places' mean (they tie for last): with 4 variants of which 2
  solve, the other two get rank 3.5. mean rank: over the problems a variant ran.
- solved alone: problems the variant solves and no other variant that ran
  them does, as a share of the problems it ran.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from tunnelbench.bench.generate import parse_source
from tunnelbench.bench.report.tables import fmt, grouped, md_table, motion_classes, valid_runs

# The 0.975 quantile of the standard normal distribution: a 95 % two-sided interval.
Z95 = 1.959963984540054
INSTANCES_FILE = "instances.csv"
# Path figures drawn per generator run (bounds the report's time).
FIGURES_PER_RUN = 3
_NAME = re.compile(r"^(?P<run>gen-(?:drift|network)-s\d+(?:-[0-9a-f]{6})?)-(?P<k>\d+)$")

INSTANCE_COLUMNS = (
    "generator_run",
    "scenario",
    "query",
    "variant",
    "motion_class",
    "runs",
    "valid_runs",
    "solved",
    "time_s_median",
    "rank",
    "solved_alone",
    "solvers",
)
SUMMARY_COLUMNS = (
    "generator_run",
    "variant",
    "motion_class",
    "problems",
    "solved",
    "success_rate",
    "success_ci_low",
    "success_ci_high",
    "solved_alone",
    "solved_alone_share",
    "mean_rank",
    "time_s_median",
)


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default).

    With p = k / n: centre = (p + z^2 / 2n) / (1 + z^2 / n), half width =
    z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2). Unlike p +- z se it
    stays inside [0, 1] and is not empty at k = 0 or k = n. (NaN, NaN) for n = 0.
    """
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= n:
        raise ValueError(f"successes must lie in [0, {n}] (got {successes})")
    p = successes / n
    z2 = z * z
    denom = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # At k = 0 and k = n the bound is exactly 0 or 1; rounding would miss it.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return (low, high)


def generator_runs(frame: pd.DataFrame, sources: Mapping[str, Any]) -> dict[str, list[str]]:
    """generator run -> its generated scenarios' names, in frame order.

    A scenario is generated when its file's metadata.source parses
    (bench.generate.parse_source), or, without a file, when its name has the
    generator's form. Sweep variants are never generated instances.
    """
    runs: dict[str, list[str]] = {}
    for name, sweep in zip(frame["scenario"], frame["sweep"], strict=True):
        if sweep or any(name in names for names in runs.values()):
            continue
        run = _generator_run(name, sources.get(name))
        if run is not None:
            runs.setdefault(run, []).append(name)
    return runs


def _generator_run(name: str, src: Any) -> str | None:
    scenario = getattr(src, "scenario", None)
    if scenario is not None:
        parsed = parse_source(scenario.spec.metadata.source)
        return parsed[0] if parsed else None
    m = _NAME.match(name)
    return m["run"] if m else None


def instance_table(frame: pd.DataFrame, run: str = "") -> pd.DataFrame:
    """One row per problem (scenario x query) x variant: its runs, whether it
    solves the problem, its median time over valid runs, its rank there and
    whether it solves it alone. frame: the runs of generated scenarios only."""
    classes = motion_classes(frame)
    rows = []
    for (scen, query), g in frame.groupby(["scenario", "query"], sort=False):
        per = []
        for variant, v in g.groupby("variant", sort=False):
            ok = valid_runs(v)
            per.append(
                {
                    "generator_run": run,
                    "scenario": scen,
                    "query": query,
                    "variant": variant,
                    "motion_class": classes.get(str(variant), ""),
                    "runs": len(v),
                    "valid_runs": len(ok),
                    "solved": 2 * len(ok) >= len(v) and len(ok) > 0,
                    "time_s_median": float(ok["time_s"].median()) if len(ok) else math.nan,
                }
            )
        solvers = [r for r in per if r["solved"]]
        ranks = problem_ranks([r["time_s_median"] if r["solved"] else None for r in per])
        for r, rank in zip(per, ranks, strict=True):
            r["rank"] = rank
            r["solved_alone"] = r["solved"] and len(solvers) == 1
            r["solvers"] = len(solvers)
        rows += per
    return pd.DataFrame(rows, columns=INSTANCE_COLUMNS)


def problem_ranks(times: Sequence[float | None]) -> list[float]:
    """Ranks of the variants on one problem: None for a variant that did not solve it.

    Solvers: 1 = fastest median time, equal times share the mean of their
    places; non-solvers share the mean of the places after the solvers'.
    """
    solved = [(t, i) for i, t in enumerate(times) if t is not None]
    out = [math.nan] * len(times)
    if solved:
        ranked = pd.Series([t for t, _ in solved]).rank(method="average").to_numpy(float)
        for (_, i), r in zip(solved, ranked, strict=True):
            out[i] = float(r)
    last = (len(solved) + 1 + len(times)) / 2
    return [last if t is None else out[i] for i, t in enumerate(times)]


def instance_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per generator run x variant: problems, solved, success and its Wilson
    interval, solved alone, mean rank, median of the per-problem median times."""
    rows = []
    for (run, variant), g in table.groupby(["generator_run", "variant"], sort=False):
        n, k = len(g), int(g["solved"].sum())
        lo, hi = wilson_interval(k, n)
        alone = int(g["solved_alone"].sum())
        times = g.loc[g["solved"], "time_s_median"].dropna()
        rows.append(
            {
                "generator_run": run,
                "variant": variant,
                "motion_class": g["motion_class"].iloc[0],
                "problems": n,
                "solved": k,
                "success_rate": k / n,
                "success_ci_low": lo,
                "success_ci_high": hi,
                "solved_alone": alone,
                "solved_alone_share": alone / n,
                "mean_rank": float(g["rank"].mean()),
                "time_s_median": float(times.median()) if len(times) else math.nan,
            }
        )
    out = pd.DataFrame(rows, columns=SUMMARY_COLUMNS)
    return out.sort_values(["generator_run", "mean_rank", "variant"], kind="stable").reset_index(
        drop=True
    )


def instances_markdown(summary: pd.DataFrame) -> str:
    """The per-variant table of one generator run, one table per motion class."""
    headers = [
        "variant",
        "problems",
        "success [95% Wilson CI]",
        "solved alone",
        "mean rank",
        "time s median",
    ]

    def render(rows: pd.DataFrame) -> str:
        cells = []
        for _, r in rows.iterrows():
            cells.append(
                [
                    r["variant"],
                    int(r["problems"]),
                    f"{r['success_rate']:.0%} ({int(r['solved'])}/{int(r['problems'])}) "
                    f"[{r['success_ci_low']:.0%}, {r['success_ci_high']:.0%}]",
                    f"{r['solved_alone_share']:.0%} ({int(r['solved_alone'])})",
                    fmt(r["mean_rank"], ".2f"),
                    fmt(r["time_s_median"], ".3g"),
                ]
            )
        return md_table(headers, cells)

    return grouped(summary, render)


def figure_picks(table: pd.DataFrame, limit: int = FIGURES_PER_RUN) -> list[tuple[str, str]]:
    """(scenario, query) worth a path figure: the first problem solved alone, the
    first solved by none, then the first problems; at most limit."""
    problems = table.drop_duplicates(["scenario", "query"])
    alone = table[table["solved_alone"]].drop_duplicates(["scenario", "query"])
    picks: list[tuple[str, str]] = []
    for rows in (alone.head(1), problems[problems["solvers"] == 0].head(1), problems):
        for key in zip(rows["scenario"], rows["query"], strict=True):
            if len(picks) < limit and key not in picks:
                picks.append(key)
    return picks


def instances_section(ctx: Any) -> list[str]:
    """## Generated instances: per generator run, success with its Wilson interval,
    solved alone and mean rank per variant; instances.csv; a few path figures.
    [] when the run holds no generated instance."""
    from tunnelbench.bench.report.sections import draw_paths
    from tunnelbench.bench.report.tables import write_csv

    groups = generator_runs(ctx.frame, ctx.sources)
    if not groups:
        return []
    tables = []
    lines = [
        "## Generated instances",
        "",
        "Scenarios written by `tunnelbench generate` (their metadata.source), aggregated "
        "per generator run. A problem is one query of one generated file; a variant solves "
        "it when at least half of its runs on it are valid. Success: problems solved / "
        "problems run, with the 95 % Wilson score interval (problems taken as independent; "
        "the queries of one file share its tunnel). Rank per problem: the solvers by median "
        "time over valid runs (1 = fastest; equal times share their places' mean), every "
        "variant that does not solve it tied for last (the mean of the remaining places). "
        "Solved alone: the problems no other variant solves. Time: the median, over the "
        "problems a variant solves, of its median time there (variants solve different "
        "problems: the ranks compare them on the same ones). The per-problem rows are in "
        f"[{INSTANCES_FILE}]({INSTANCES_FILE}).",
        "",
    ]
    for run, names in groups.items():
        sub = ctx.frame[ctx.frame["scenario"].isin(names)]
        table = instance_table(sub, run)
        tables.append(table)
        summary = instance_summary(table)
        problems = table.drop_duplicates(["scenario", "query"])
        none = int((problems["solvers"] == 0).sum())
        lines += [
            f"### {run}",
            "",
            f"{len(names)} generated files, {len(problems)} problems; solved by no variant: "
            f"{none} ({none / len(problems):.0%}).",
            "",
            instances_markdown(summary),
            "",
        ]
        links = []
        for scen, qname in figure_picks(table):
            src = ctx.sources.get(scen)
            queries = list(src.scenario.queries) if src is not None and src.scenario else []
            q = next((q for q in queries if q.name == qname), None)
            png = draw_paths(ctx, scen, q, {})
            if png is not None:
                links.append(f"[{scen} {qname}](figures/{png.name})")
        if links:
            lines += [
                "Path figures (the first problem solved alone, the first solved by none, "
                "then the first problems): " + ", ".join(links),
                "",
            ]
    ctx.keep(write_csv(pd.concat(tables, ignore_index=True), ctx.out_dir / INSTANCES_FILE))
    return lines


def generated_scenarios(frame: pd.DataFrame, sources: Mapping[str, Any]) -> set[str]:
    """The names of every generated scenario of a run (see generator_runs)."""
    return {n for names in generator_runs(frame, sources).values() for n in names}


__all__ = [
    "INSTANCES_FILE",
    "Z95",
    "generated_scenarios",
    "generator_runs",
    "instance_summary",
    "instance_table",
    "instances_markdown",
    "instances_section",
    "problem_ranks",
    "wilson_interval",
]
