"""The run table, the summary table and their Markdown forms, from run records.

run_frame() flattens run records into one row per run in a fixed order;
runs_table() is runs.csv, summary_table() is summary.csv. Every statistic is
computed here, when reporting, never when recording. Failures are counted,
never dropped: a variant without a valid run keeps its row with empty
medians.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from tunnelbench.planners.status import STATUSES, Status

IDENTITY_COLUMNS = ("scenario", "query", "planner", "variant", "repeat", "seed", "status", "valid")
TIME_COLUMNS = ("time_s", "cpu_s")
SHAPE_COLUMNS = (
    "length_m",
    "straight_m",
    "max_turn_rad",
    "max_turn_raw_rad",
    "max_curvature_per_m",
    "mean_curvature_per_m",
    "rotation_rad",
    "cusps",
)
SAFETY_COLUMNS = (
    "min_clearance_m",
    "mean_clearance_m",
    "max_heading_deg",
    "max_slip_deg",
    "max_risk",
)
GOAL_COLUMNS = ("goal_error_m",)
SEARCH_COLUMNS = ("expansions", "collision_checks")
RUN_COLUMNS = (
    IDENTITY_COLUMNS + TIME_COLUMNS + SHAPE_COLUMNS + SAFETY_COLUMNS + GOAL_COLUMNS + SEARCH_COLUMNS
)
_INT_COLUMNS = ("repeat", "seed", "cusps", "expansions", "collision_checks")
_FLOAT_COLUMNS = tuple(
    c for c in RUN_COLUMNS if c not in IDENTITY_COLUMNS and c not in _INT_COLUMNS
)

SUMMARY_METRICS = ("time_s", "length_m", "max_turn_rad", "min_clearance_m", "max_slip_deg")

# How each metric is printed in Markdown: format spec and column title.
SPEC = {
    "time_s": (".3g", "time s"),
    "length_m": (".4f", "length m"),
    "max_turn_rad": (".4f", "max turn rad"),
    "min_clearance_m": (".4f", "min clearance m"),
    "max_slip_deg": (".2f", "max slip deg"),
}


# ----- the run table ----------------------------------------------------------
def flat_row(record: Mapping[str, Any]) -> dict[str, Any]:
    """A run record with its metrics and stats lifted to the top level.

    The same flattening as records.load_runs: a stat whose name clashes with
    a metric or a record key gets the prefix "stat_". Flat rows pass through.
    """
    row = {k: v for k, v in record.items() if k not in ("metrics", "stats", "type")}
    row.update(record.get("metrics") or {})
    for k, v in (record.get("stats") or {}).items():
        row[k if k not in row else f"stat_{k}"] = v
    return row


def base_name(name: str, sweep: Mapping[str, Any]) -> str:
    """The scenario name without its "[key=value]" sweep suffix."""
    return name.split("[", 1)[0] if sweep else name


def sweep_of(value: Any) -> dict[str, Any]:
    """A record's sweep as a dict ({} when it has none)."""
    return dict(value) if isinstance(value, Mapping) else {}


def _scenario_key(name: str, sweep: Mapping[str, Any]) -> tuple:
    items = []
    for k, v in sorted(sweep.items()):
        try:
            items.append((k, float(v), ""))
        except (TypeError, ValueError):
            items.append((k, math.inf, str(v)))
    return (base_name(name, sweep), tuple(items), name)


def num(value: Any) -> float:
    """value as a float, NaN when it is not a number."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        return math.nan
    return out


def run_frame(
    runs: Iterable[Mapping[str, Any]],
    query_order: Mapping[str, Sequence[str]] | None = None,
) -> pd.DataFrame:
    """Every run as one row, in a fixed order: scenario, query, variant, repeat.

    query_order maps a base scenario name to its queries in file order;
    queries it does not list follow alphabetically. Besides RUN_COLUMNS the
    frame keeps sweep, budget_s, message and path for the figures.
    """
    query_order = query_order or {}
    rows = [flat_row(r) for r in runs]
    extra = ("sweep", "budget_s", "message", "path", "params", "worker")
    for row in rows:
        for col in RUN_COLUMNS + extra:
            row.setdefault(col, None)
        row["sweep"] = sweep_of(row["sweep"])
        row["valid"] = bool(row["valid"])
        for col in ("scenario", "query", "planner", "variant", "status"):
            row[col] = "" if row[col] is None else str(row[col])
        if not row["variant"]:
            row["variant"] = row["planner"]

    def key(row: dict[str, Any]) -> tuple:
        skey = _scenario_key(row["scenario"], row["sweep"])
        order = list(query_order.get(skey[0], ()))
        rank = order.index(row["query"]) if row["query"] in order else len(order)
        rep, seed = num(row["repeat"]), num(row["seed"])
        return (
            skey,
            rank,
            row["query"],
            row["variant"],
            -1 if math.isnan(rep) else rep,
            -1 if math.isnan(seed) else seed,
            str(row.get("finished") or ""),
        )

    rows.sort(key=key)
    frame = pd.DataFrame(
        rows, columns=list(dict.fromkeys([*RUN_COLUMNS, *extra, *_all_keys(rows)]))
    )
    for col in _FLOAT_COLUMNS:
        frame[col] = pd.to_numeric(frame[col], errors="coerce").astype(float)
    for col in _INT_COLUMNS:
        frame[col] = pd.to_numeric(frame[col], errors="coerce").round().astype("Int64")
    frame["valid"] = frame["valid"].astype(bool)
    return frame.reset_index(drop=True)


def _all_keys(rows: list[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(k for row in rows for k in row))


def runs_table(frame: pd.DataFrame) -> pd.DataFrame:
    """runs.csv: exactly RUN_COLUMNS, one row per run; empty cells where no path."""
    return frame.loc[:, list(RUN_COLUMNS)].copy()


def valid_runs(g: pd.DataFrame) -> pd.DataFrame:
    """The valid solved runs of a frame."""
    return g[g["valid"] & (g["status"] == Status.SOLVED)]


def summary_table(frame: pd.DataFrame) -> pd.DataFrame:
    """summary.csv: per scenario x query x variant, counts and medians over valid runs.

    success_rate = valid solved runs / runs; crashed, timeout, invalid and
    every other outcome count as failures. Medians and quartiles (q25, q75)
    are taken over the valid runs and are empty when there is none.
    """
    rows = []
    keys = ["scenario", "query", "planner", "variant"]
    for (scen, query, planner, variant), g in frame.groupby(keys, sort=False):
        ok = valid_runs(g)
        sweep = g["sweep"].iloc[0]
        row: dict[str, Any] = {
            "scenario": scen,
            "query": query,
            "planner": planner,
            "variant": variant,
            "sweep_key": ",".join(sweep) if sweep else "",
            "sweep_value": num(next(iter(sweep.values()))) if len(sweep) == 1 else math.nan,
            "runs": len(g),
            "valid_runs": len(ok),
            "success_rate": len(ok) / len(g),
        }
        for status in STATUSES:
            row[f"n_{status}"] = int((g["status"] == status).sum())
        row["n_other"] = int((~g["status"].isin(STATUSES)).sum())
        for m in SUMMARY_METRICS:
            vals = ok[m].dropna()
            has = len(vals) > 0
            row[f"{m}_median"] = float(vals.median()) if has else math.nan
            row[f"{m}_q25"] = float(vals.quantile(0.25)) if has else math.nan
            row[f"{m}_q75"] = float(vals.quantile(0.75)) if has else math.nan
        rows.append(row)
    cols = [
        "scenario",
        "query",
        "planner",
        "variant",
        "sweep_key",
        "sweep_value",
        "runs",
        "valid_runs",
        "success_rate",
        *(f"n_{s}" for s in STATUSES),
        "n_other",
        *(f"{m}_{q}" for m in SUMMARY_METRICS for q in ("median", "q25", "q75")),
    ]
    return pd.DataFrame(rows, columns=cols)


def write_csv(table: pd.DataFrame, path: Path) -> Path:
    """CSV with full-precision floats, empty cells for missing values, LF endings."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False, lineterminator="\n")
    return path


# ----- Markdown helpers -------------------------------------------------------
def missing(x: Any) -> bool:
    """True for None, pandas' NA and NaN."""
    return x is None or x is pd.NA or (isinstance(x, float) and math.isnan(x))


def fmt(x: Any, spec: str = ".4g") -> str:
    """x formatted with spec, "-" when missing."""
    return "-" if missing(x) else format(float(x), spec)


def md_table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A pipe table; cells are str()-ed and their pipes escaped."""

    def cell(x: Any) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in headers) + " |"]
    lines.append("|" + "|".join("---" for _ in headers) + "|")
    lines += ["| " + " | ".join(cell(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def _med_iqr(row: Mapping[str, Any], m: str) -> str:
    spec = SPEC[m][0]
    med = row[f"{m}_median"]
    if missing(med):
        return "-"
    if row[f"{m}_q25"] == row[f"{m}_q75"]:
        return fmt(med, spec)  # one run, or identical runs
    return f"{fmt(med, spec)} [{fmt(row[f'{m}_q25'], spec)}, {fmt(row[f'{m}_q75'], spec)}]"


def _failures(row: Mapping[str, Any]) -> str:
    parts = [f"{int(row[f'n_{s}'])} {s}" for s in STATUSES if s != Status.SOLVED and row[f"n_{s}"]]
    if row["n_other"]:
        parts.append(f"{int(row['n_other'])} other")
    return ", ".join(parts) or "-"


def _success(row: Mapping[str, Any]) -> str:
    return f"{row['success_rate']:.0%} ({int(row['valid_runs'])}/{int(row['runs'])})"


METRIC_HEADERS = (
    "runs",
    "success",
    "failures",
    *(f"{SPEC[m][1]} median [q25, q75]" for m in SUMMARY_METRICS),
)


def metrics_markdown(summary: pd.DataFrame, with_query: bool = True) -> str:
    """The variant x metrics table of a summary (one scenario, or any rows)."""
    headers = (["query"] if with_query else []) + ["variant", *METRIC_HEADERS]
    rows = []
    for _, r in summary.iterrows():
        cells = [r["query"]] if with_query else []
        cells += [r["variant"], int(r["runs"]), _success(r), _failures(r)]
        cells += [_med_iqr(r, m) for m in SUMMARY_METRICS]
        rows.append(cells)
    return md_table(headers, rows)
