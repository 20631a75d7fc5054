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

import numpy as np
import pandas as pd

from tunnelbench.planners.base import HOLONOMIC, MACHINE
from tunnelbench.planners.status import STATUSES, Status

IDENTITY_COLUMNS = (
    "scenario",
    "query",
    "planner",
    "variant",
    "motion_class",
    "repeat",
    "seed",
    "status",
    "valid",
)
# The validator's three verdicts (and whether freedom was proven); empty without a path.
VERDICT_COLUMNS = ("collision_free", "certified", "drivable", "goal_reached")
# Why a returned path is invalid; all false when no path was returned.
FLAG_COLUMNS = ("collides", "not_drivable", "goal_missed")
TIME_COLUMNS = ("budget_s", "time_s", "cpu_s", "max_rss_mb")  # budget_s: the one the run got
SHAPE_COLUMNS = (
    "length_m",
    "straight_m",
    "max_turn_rad",
    "max_turn_raw_rad",
    "max_heading_change_rad",
    "pivots",
    "max_pivot_rad",
    "aol_rad_per_m",
    "max_curvature_per_m",
    "mean_curvature_per_m",
    "rotation_rad",
    "cusps",
    "reverse_m",
)
SAFETY_COLUMNS = (
    "certified_margin_m",
    "min_clearance_m",
    "mean_clearance_m",
    "max_heading_deg",
    "max_slip_deg",
    "max_risk",
)
GOAL_COLUMNS = ("goal_error_m",)
SEARCH_COLUMNS = ("expansions", "collision_checks")
# The query's ground truth (tunnelbench certify; bench/report/truth.py fills them).
TRUTH_COLUMNS = ("verdict", "best_known_m", "lower_bound_m", "suboptimality")
RUN_COLUMNS = (
    IDENTITY_COLUMNS
    + TRUTH_COLUMNS
    + VERDICT_COLUMNS
    + FLAG_COLUMNS
    + TIME_COLUMNS
    + SHAPE_COLUMNS
    + SAFETY_COLUMNS
    + GOAL_COLUMNS
    + SEARCH_COLUMNS
)
_INT_COLUMNS = ("repeat", "seed", "cusps", "pivots", "expansions", "collision_checks")
_BOOL_COLUMNS = VERDICT_COLUMNS + FLAG_COLUMNS
_TEXT_COLUMNS = ("scenario", "query", "planner", "variant", "status", "verdict")
_FLOAT_COLUMNS = tuple(
    c
    for c in RUN_COLUMNS
    if c not in IDENTITY_COLUMNS
    and c not in _INT_COLUMNS
    and c not in _BOOL_COLUMNS
    and c not in _TEXT_COLUMNS
)

# Medians (and quartiles) over valid runs in summary.csv.
SUMMARY_METRICS = (
    "time_s",
    "suboptimality",
    "expansions",
    "collision_checks",
    "length_m",
    "max_turn_rad",
    "max_heading_change_rad",
    "pivots",
    "max_pivot_rad",
    "aol_rad_per_m",
    "reverse_m",
    "certified_margin_m",
    "min_clearance_m",
    "max_slip_deg",
    "goal_error_m",
    "max_rss_mb",
)
# The medians that report.md's tables show.
TABLE_METRICS = (
    "time_s",
    "length_m",
    "max_turn_rad",
    "max_heading_change_rad",
    "pivots",
    "min_clearance_m",
    "max_slip_deg",
)

# How each metric is printed in Markdown: format spec and column title.
SPEC = {
    "time_s": (".3g", "time s"),
    "length_m": (".4f", "length m"),
    "max_turn_rad": (".4f", "max turn rad"),
    "max_heading_change_rad": (".4f", "max heading change rad"),
    "pivots": ("g", "pivots"),
    "min_clearance_m": (".4f", "min clearance m"),
    "max_slip_deg": (".2f", "max slip deg"),
    "goal_error_m": (".4g", "goal error m"),
}

# How tables name the motion classes, in the order they list them.
UNKNOWN_CLASS = ""
CLASS_LABELS = {
    MACHINE: "Drives like the machine",
    HOLONOMIC: "Holonomic reference",
    UNKNOWN_CLASS: "Motion class not recorded",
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
    frame keeps sweep, budget_s, message and path for the figures. Verdicts
    and flags are nullable booleans; a flag a row does not carry is derived
    from its verdict (rows of the pytest-benchmark session carry verdicts only).
    """
    query_order = query_order or {}
    rows = [flat_row(r) for r in runs]
    extra = ("sweep", "budget_s", "message", "path", "params", "worker")
    for row in rows:
        _normalise(row, RUN_COLUMNS + extra)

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
    for col in _BOOL_COLUMNS:
        frame[col] = frame[col].astype("boolean")
    frame["valid"] = frame["valid"].astype(bool)
    return frame.reset_index(drop=True)


# A flag and the verdict it is the negation of.
_FLAG_OF = {"collides": "collision_free", "not_drivable": "drivable", "goal_missed": "goal_reached"}


def _normalise(row: dict[str, Any], columns: Sequence[str]) -> None:
    """Fill a flat row in place: every column present, text as str, flags derived."""
    for col in columns:
        row.setdefault(col, None)
    row["sweep"] = sweep_of(row["sweep"])
    row["valid"] = bool(row["valid"])
    for col in _TEXT_COLUMNS:
        row[col] = "" if row[col] is None else str(row[col])
    if not row["variant"]:
        row["variant"] = row["planner"]
    for col in _BOOL_COLUMNS:
        value = row[col]
        row[col] = bool(value) if isinstance(value, (bool, np.bool_)) else None
    for flag, verdict in _FLAG_OF.items():
        if row[flag] is None and row[verdict] is not None:
            row[flag] = not row[verdict]


def _all_keys(rows: list[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(k for row in rows for k in row))


def scenario_order(frame: pd.DataFrame) -> list[tuple[str, dict[str, Any]]]:
    """(scenario, sweep) in the frame's order, each once."""
    seen: dict[str, dict[str, Any]] = {}
    for name, sweep in zip(frame["scenario"], frame["sweep"], strict=True):
        seen.setdefault(name, sweep)
    return list(seen.items())


def runs_table(frame: pd.DataFrame) -> pd.DataFrame:
    """runs.csv: exactly RUN_COLUMNS, one row per run; empty cells where no path."""
    return frame.loc[:, list(RUN_COLUMNS)].copy()


def valid_runs(g: pd.DataFrame) -> pd.DataFrame:
    """The valid solved runs of a frame."""
    return g[g["valid"] & (g["status"] == Status.SOLVED)]


def has_path(g: pd.DataFrame) -> pd.Series:
    """Runs that returned a path the validator judged (or that is recorded)."""
    return g["collision_free"].notna() | g["path"].notna()


def collision_free_only(g: pd.DataFrame) -> pd.Series:
    """Runs whose path is certified collision-free and at the goal, drivable or not."""
    ok = g["collision_free"].fillna(False) & g["certified"].fillna(False)
    return (ok & g["goal_reached"].fillna(False)).astype(bool)


def motion_classes(frame: pd.DataFrame) -> dict[str, str]:
    """variant -> its motion class: the most frequent one its records name.

    Crash records carry none; a variant none of whose records names one gets
    UNKNOWN_CLASS.
    """
    out = {}
    for variant, g in frame.groupby("variant", sort=False):
        named = g["motion_class"].dropna().astype(str)
        named = named[named != ""]
        out[str(variant)] = str(named.mode().iloc[0]) if len(named) else UNKNOWN_CLASS
    return out


def class_rank(motion_class: str) -> int:
    """Tables list drives-like-the-machine first, then holonomic, then the rest."""
    order = {MACHINE: 0, HOLONOMIC: 1}
    return order.get(motion_class, 2)


def class_label(motion_class: str) -> str:
    """The name of a motion class in report.md."""
    return CLASS_LABELS.get(
        motion_class, CLASS_LABELS[UNKNOWN_CLASS] if not motion_class else motion_class
    )


def motion_groups(table: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """A table with a motion_class column split by class, in class order.

    Returns (class, rows) pairs; the rows keep their order.
    """
    if table.empty:
        return []
    classes = table["motion_class"].fillna(UNKNOWN_CLASS).astype(str)
    found = sorted(dict.fromkeys(classes), key=lambda c: (class_rank(c), c))
    return [(c, table[classes == c]) for c in found]


def summary_table(frame: pd.DataFrame) -> pd.DataFrame:
    """summary.csv: per scenario x query x variant, counts and medians over valid runs.

    success_rate = valid solved runs / runs; crashed, timeout, invalid and
    every other outcome count as failures. collision_free_rate ("collision-
    free only") = runs whose path is certified collision-free and at the goal,
    drivable or not, / runs. n_collision_free, n_certified, n_drivable and
    n_goal_reached count the runs with each verdict; n_collides,
    n_not_drivable and n_goal_missed count the flags of invalid runs.
    Medians and quartiles (q25, q75) are taken over the valid runs and are
    empty when there is none; path_goal_error_m_median is over every run
    with a path.
    """
    rows = []
    classes = motion_classes(frame)
    keys = ["scenario", "query", "planner", "variant"]
    quartiles = _valid_quartiles(frame, keys)
    for (scen, query, planner, variant), g in frame.groupby(keys, sort=False):
        ok = valid_runs(g)
        sweep = g["sweep"].iloc[0]
        free = int(collision_free_only(g).sum())
        row: dict[str, Any] = {
            "scenario": scen,
            "query": query,
            "planner": planner,
            "variant": variant,
            "motion_class": classes.get(variant, UNKNOWN_CLASS),
            "verdict": g["verdict"].iloc[0],
            "best_known_m": float(g["best_known_m"].iloc[0]),
            "lower_bound_m": float(g["lower_bound_m"].iloc[0]),
            "sweep_key": ",".join(sweep) if sweep else "",
            "sweep_value": num(next(iter(sweep.values()))) if len(sweep) == 1 else math.nan,
            "runs": len(g),
            "valid_runs": len(ok),
            "success_rate": len(ok) / len(g),
            "collision_free_runs": free,
            "collision_free_rate": free / len(g),
            "path_runs": int(has_path(g).sum()),
        }
        for status in STATUSES:
            row[f"n_{status}"] = int((g["status"] == status).sum())
        row["n_other"] = int((~g["status"].isin(STATUSES)).sum())
        for col in VERDICT_COLUMNS + FLAG_COLUMNS:
            row[f"n_{col}"] = int(g[col].fillna(False).sum())
        row.update(quartiles.get((scen, query, planner, variant), {}))
        errors = g.loc[has_path(g), "goal_error_m"].dropna()
        row["path_goal_error_m_median"] = float(errors.median()) if len(errors) else math.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def _valid_quartiles(frame: pd.DataFrame, keys: list[str]) -> dict[tuple, dict[str, float]]:
    """{group key: {metric_median, metric_q25, metric_q75}} over each group's valid
    runs (missing values skipped; a metric with no value is absent, so NaN)."""
    ok = valid_runs(frame)
    if ok.empty:
        return {}
    values = ok[list(SUMMARY_METRICS)].astype(float)
    grouped = values.groupby([ok[k] for k in keys], sort=False)
    parts = {
        "median": grouped.median(),
        "q25": grouped.quantile(0.25),
        "q75": grouped.quantile(0.75),
    }
    out: dict[tuple, dict[str, float]] = {}
    for q, table in parts.items():
        for key, rec in zip(table.index, table.to_dict("records"), strict=True):
            row = out.setdefault(tuple(key), {})
            row.update({f"{m}_{q}": float(v) for m, v in rec.items()})
    return out


SUMMARY_COLUMNS = (
    "scenario",
    "query",
    "planner",
    "variant",
    "motion_class",
    "verdict",
    "best_known_m",
    "lower_bound_m",
    "sweep_key",
    "sweep_value",
    "runs",
    "valid_runs",
    "success_rate",
    "collision_free_runs",
    "collision_free_rate",
    "path_runs",
    *(f"n_{s}" for s in STATUSES),
    "n_other",
    *(f"n_{c}" for c in VERDICT_COLUMNS + FLAG_COLUMNS),
    *(f"{m}_{q}" for m in SUMMARY_METRICS for q in ("median", "q25", "q75")),
    "path_goal_error_m_median",
)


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
    parts = []
    for s in STATUSES:
        if s == Status.SOLVED or not row[f"n_{s}"]:
            continue
        part = f"{int(row[f'n_{s}'])} {s}"
        if s == Status.INVALID:
            why = [f"{int(row[f'n_{f}'])} {FLAG_TEXT[f]}" for f in FLAG_COLUMNS if row[f"n_{f}"]]
            part += f" ({', '.join(why)})" if why else ""
        parts.append(part)
    if row["n_other"]:
        parts.append(f"{int(row['n_other'])} other")
    return ", ".join(parts) or "-"


FLAG_TEXT = {"collides": "collides", "not_drivable": "not drivable", "goal_missed": "goal missed"}


def share(count: int, total: int) -> str:
    """ "67% (2/3)"."""
    return f"{count / total:.0%} ({count}/{total})" if total else "-"


def _success(row: Mapping[str, Any]) -> str:
    return share(int(row["valid_runs"]), int(row["runs"]))


def _collision_free(row: Mapping[str, Any]) -> str:
    return share(int(row["collision_free_runs"]), int(row["runs"]))


METRIC_HEADERS = (
    "runs",
    "success",
    "collision-free only",
    "failures",
    *(f"{SPEC[m][1]} median [q25, q75]" for m in TABLE_METRICS),
)

SUCCESS_NOTE = (
    "success = valid runs / runs (valid: certified collision-free over the continuous "
    "motion, drivable under the machine's motion model, and at the goal within the "
    "tolerance). collision-free only = runs whose path is certified collision-free and "
    "at the goal, drivable or not, / runs: the figure a holonomic reference is judged by."
)


def metrics_markdown(summary: pd.DataFrame, with_query: bool = True) -> str:
    """The variant x metrics table of a summary (one scenario, or any rows)."""
    headers = (["query"] if with_query else []) + ["variant", *METRIC_HEADERS]
    rows = []
    for _, r in summary.iterrows():
        cells = [r["query"]] if with_query else []
        cells += [r["variant"], int(r["runs"]), _success(r), _collision_free(r), _failures(r)]
        cells += [_med_iqr(r, m) for m in TABLE_METRICS]
        rows.append(cells)
    return md_table(headers, rows)


def grouped(table: pd.DataFrame, render: Any) -> str:
    """render(rows) per motion class, each under its class's name, in class order."""
    parts = []
    for motion_class, rows in motion_groups(table):
        parts += [f"**{class_label(motion_class)}**", "", render(rows), ""]
    return "\n".join(parts).rstrip("\n")


def grouped_metrics_markdown(summary: pd.DataFrame, with_query: bool = True) -> str:
    """metrics_markdown per motion class: drives like the machine first."""
    return grouped(summary, lambda rows: metrics_markdown(rows, with_query))
