"""Benchmark logs in the text format of ompl::tools::Benchmark, from run records.

`ompl_benchmark_statistics` (shipped with the ompl wheel) reads these logs
into the SQLite database that Planner Arena plots. One log holds one
experiment: one scenario x query, one planner block per variant, one line per
run. The parser matches tokens by position, so the writer keeps to what it
accepts:

- the experiment name is its last whitespace token, so it has no spaces;
- run property names become SQL column names with spaces turned into "_":
  plain words only (no units in parentheses; units are listed in the setup
  text instead);
- every run value, the last one included, is followed by "; "; an empty
  value becomes NULL;
- a "<<<|" block must be closed by "|>>>" or the parser never returns, so no
  line of the free text may start with either marker;
- the summary views need the `time` and `solved` columns.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tunnelbench.planners.status import Status

# OMPL's PlannerStatus descriptions (codes 0-9), then the outcomes that OMPL has
# no word for. Planner Arena shows the descriptions from the enums table.
STATUS_ENUM = (
    "Unknown status",
    "Invalid start",
    "Invalid goal",
    "Unrecognized goal type",
    "Timeout",
    "Approximate solution",
    "Exact solution",
    "Crash",
    "Abort",
    "Infeasible",
    "Invalid path",  # solved, but the path fails exact validation
    "Invalid query",  # start or goal in collision or out of range
    "Failed",  # the planner gave up within its budget
)
STATUS_CODE = {
    Status.SOLVED: 6,
    Status.TIMEOUT: 4,
    Status.CRASHED: 7,
    Status.INVALID: 10,
    Status.INVALID_QUERY: 11,
    Status.FAILED: 12,
}

# (property as written in the log, its type, where the value comes from).
# The source is a run-record key, "metrics.<key>" or "stats.<key>".
RUN_PROPERTIES: tuple[tuple[str, str, str], ...] = (
    ("time", "REAL", "time_s"),
    ("solved", "BOOLEAN", "_solved"),
    ("status", "ENUM", "_status"),
    ("valid", "BOOLEAN", "valid"),
    ("collision free", "BOOLEAN", "metrics.collision_free"),
    ("certified", "BOOLEAN", "metrics.certified"),
    ("drivable", "BOOLEAN", "metrics.drivable"),
    ("goal reached", "BOOLEAN", "metrics.goal_reached"),
    ("collides", "BOOLEAN", "collides"),
    ("not drivable", "BOOLEAN", "not_drivable"),
    ("goal missed", "BOOLEAN", "goal_missed"),
    ("time limit", "REAL", "budget_s"),
    ("memory", "REAL", "max_rss_mb"),
    ("cpu time", "REAL", "cpu_s"),
    ("path length", "REAL", "metrics.length_m"),
    ("straight line", "REAL", "metrics.straight_m"),
    ("max turning angle", "REAL", "metrics.max_turn_rad"),
    ("max raw turning angle", "REAL", "metrics.max_turn_raw_rad"),
    ("max heading change", "REAL", "metrics.max_heading_change_rad"),
    ("pivots", "INTEGER", "metrics.pivots"),
    ("max pivot", "REAL", "metrics.max_pivot_rad"),
    ("angle over length", "REAL", "metrics.aol_rad_per_m"),
    ("reverse distance", "REAL", "metrics.reverse_m"),
    ("max curvature", "REAL", "metrics.max_curvature_per_m"),
    ("mean curvature", "REAL", "metrics.mean_curvature_per_m"),
    ("rotation", "REAL", "metrics.rotation_rad"),
    ("cusps", "INTEGER", "metrics.cusps"),
    ("certified margin", "REAL", "metrics.certified_margin_m"),
    ("min clearance", "REAL", "metrics.min_clearance_m"),
    ("mean clearance", "REAL", "metrics.mean_clearance_m"),
    ("max heading", "REAL", "metrics.max_heading_deg"),
    ("max slip", "REAL", "metrics.max_slip_deg"),
    ("max risk", "REAL", "metrics.max_risk"),
    ("goal error", "REAL", "_goal_error"),
    ("expansions", "INTEGER", "stats.expansions"),
    ("collision checks", "INTEGER", "stats.collision_checks"),
    ("search time", "REAL", "stats.search_time_s"),
    ("smoothing time", "REAL", "stats.smoothing_time_s"),
    ("repeat index", "INTEGER", "repeat"),
    ("seed", "INTEGER", "seed"),
)

UNITS = (
    "Units of the run properties: time, time limit, cpu time, search time, smoothing time "
    "in s; memory (the run's peak resident memory) in MB; path length, straight line, "
    "reverse distance, certified margin, min/mean clearance, goal error in m; max turning "
    "angle, max raw turning angle, max heading change, max pivot, rotation in rad; angle "
    "over length in rad/m; max/mean curvature in 1/m; max heading and max slip in deg; "
    "max risk is P_U (1 = U_f reached). solved = status solved and the path valid: "
    "collision free (certified over the continuous motion), drivable under the motion "
    "model and at the goal. collides, not drivable, goal missed: why a path is invalid. "
    "goal error comes from the planner's stats when no path was validated."
)


def _source(record: Mapping[str, Any], source: str) -> Any:
    if source == "_solved":
        return record.get("status") == Status.SOLVED and bool(record.get("valid"))
    if source == "_status":
        return STATUS_CODE.get(str(record.get("status")), 0)
    if source == "_goal_error":
        value = (record.get("metrics") or {}).get("goal_error_m")
        return value if value is not None else (record.get("stats") or {}).get("goal_error_m")
    if "." in source:
        table, key = source.split(".", 1)
        return (record.get(table) or {}).get(key)
    return record.get(source)


def _value(value: Any, kind: str) -> str:
    if value is None:
        return ""
    if kind == "BOOLEAN":
        return "1" if value else "0"
    if kind in ("INTEGER", "ENUM"):
        return str(int(value))
    value = float(value)
    return repr(value) if math.isfinite(value) else ""


def _free_text(text: str) -> str:
    """Text safe inside a <<<| ... |>>> block: no line may start with a marker."""
    lines = []
    for line in str(text).splitlines():
        if line.lstrip().startswith(("<<<|", "|>>>")):
            line = "  " + line.replace("<<<|", "<<< |").replace("|>>>", "| >>>")
        lines.append(line)
    return "\n".join(lines)


def _token(text: Any) -> str:
    return "_".join(str(text).split()) or "unknown"


def _one_line(text: Any) -> str:
    return " ".join(str(text).replace(" = ", "=").split())


def memory_limit_mb(header: Mapping[str, Any]) -> float | None:
    """The per-run memory limit the runner applied (header options.memory_limit_mb)."""
    value = (header.get("options") or {}).get("memory_limit_mb")
    return None if value is None else float(value)


def format_log(
    runs: Sequence[Mapping[str, Any]],
    *,
    experiment: str,
    header: Mapping[str, Any] | None = None,
    setup: str = "",
    variants: Sequence[str] | None = None,
) -> str:
    """One OMPL benchmark log of runs (run records of one scenario x query).

    variants fixes the order of the planner blocks (default: sorted labels).
    OMPL has one time limit per experiment: it reads the largest budget of
    the runs, and each planner block carries its own (common property
    budget_s, and the run property "time limit"). The memory limit is the
    header's options.memory_limit_mb; without one the log reads 0 MB and the
    setup text says that no limit was recorded. "memory" per run is its
    peak resident memory (max_rss_mb) where recorded.
    """
    header = header or {}
    labels = list(variants) if variants is not None else sorted({r["variant"] for r in runs})
    by_variant = {v: [r for r in runs if r["variant"] == v] for v in labels}
    out = _experiment_lines(runs, header, experiment, setup, by_variant)
    out.append("1 enum type")
    out.append("status|" + "|".join(STATUS_ENUM))
    out.append(f"{len(labels)} planners")
    limit = memory_limit_mb(header)
    for label in labels:
        out += _planner_lines(label, by_variant[label], limit)
    return "\n".join(out) + "\n"


def _budgets(runs: Sequence[Mapping[str, Any]]) -> list[float]:
    return sorted({float(r["budget_s"]) for r in runs if r.get("budget_s") is not None})


def _limits_text(by_variant: Mapping[str, Sequence[Mapping[str, Any]]], limit: Any) -> str:
    """The limits in words, for the setup text."""
    parts = []
    for label, group in by_variant.items():
        budgets = _budgets(group)
        if budgets:
            parts.append(f"{label} {'/'.join(f'{b:g}' for b in budgets)} s")
    text = "time limit per planner: " + (", ".join(parts) or "not recorded")
    if limit is None:
        return text + "; memory limit: none recorded (the log's 0 MB means not recorded)"
    return text + f"; memory limit: {limit:g} MB per run (the runner's, per worker process)"


def _experiment_lines(
    runs: Sequence[Mapping[str, Any]],
    header: Mapping[str, Any],
    experiment: str,
    setup: str,
    by_variant: Mapping[str, Sequence[Mapping[str, Any]]],
) -> list[str]:
    """The log's experiment part: name, properties, host, setup, machine and limits."""
    machine = header.get("machine") or header.get("machine_info") or {}
    git = header.get("git") or header.get("git_info") or {}
    total = sum(float(r["time_s"]) for r in runs if r.get("time_s") is not None)
    host = machine.get("hostname") or next(
        (str(r["worker"]).split(":")[0] for r in runs if r.get("worker")), "unknown"
    )
    out = [
        f"tunnelbench version {_token(machine.get('tunnelbench', '0.0.0'))}",
        f"Experiment {_token(experiment)}",
    ]
    # Experiment property names lose their spaces and become columns of the
    # experiments table: none may be an SQL keyword (commit, query, ...).
    props = [("tunnelbench commit", "STRING", git.get("commit"))]
    if header.get("master_seed") is not None:
        props.append(("master seed", "INTEGER", int(header["master_seed"])))
    first = runs[0] if runs else {}
    for key, name in (
        ("scenario", "scenario name"),
        ("query", "query name"),
        ("scenario_sha256", "scenario sha256"),
    ):
        if first.get(key) is not None:
            props.append((name, "STRING", first[key]))
    props = [(n, t, v) for n, t, v in props if v is not None]
    out.append(f"{len(props)} experiment properties")
    out += [f"{n} {t} = {_one_line(v)}" for n, t, v in props]
    out.append(f"Running on {_token(host)}")
    out.append(f"Starting at {header.get('time') or first.get('finished') or 'unknown'}")
    limit = memory_limit_mb(header)
    text = f"{setup}\n{_limits_text(by_variant, limit)}\n{UNITS}".strip()
    out += ["<<<|", _free_text(text), "|>>>"]
    cpu = "\n".join(f"{k}: {v}" for k, v in machine.items())
    out += ["<<<|", _free_text(cpu or "unknown"), "|>>>"]
    out.append(f"{int(header.get('master_seed') or 0)} is the random seed")
    out.append(f"{max(_budgets(runs), default=0.0)!r} seconds per run")
    out.append(f"{0.0 if limit is None else limit!r} MB per run")
    out.append(f"{max((len(v) for v in by_variant.values()), default=0)} runs per planner")
    out.append(f"{total!r} seconds spent to collect the data")
    return out


def _motion_class(group: Sequence[Mapping[str, Any]]) -> str | None:
    named = [str(r["motion_class"]) for r in group if r.get("motion_class")]
    return max(sorted(set(named)), key=named.count) if named else None


def _planner_lines(
    label: str, group: Sequence[Mapping[str, Any]], memory_limit: float | None
) -> list[str]:
    """One planner block: name, common properties (limits, parameters), one line per run."""
    out = [_one_line(label) or "unnamed"]
    common: dict[str, Any] = {"planner": group[0].get("planner", label) if group else label}
    motion_class = _motion_class(group)
    if motion_class is not None:
        common["motion_class"] = motion_class
    budgets = _budgets(group)
    if budgets:
        common["budget_s"] = budgets[0] if len(budgets) == 1 else "/".join(map(repr, budgets))
    if memory_limit is not None:
        common["memory_limit_mb"] = memory_limit
    if group:
        for k, v in sorted((group[0].get("params") or {}).items()):
            common[f"param.{k}"] = v
    out.append(f"{len(common)} common properties")
    out += [f"{_one_line(k)} = {_one_line(v)}" for k, v in common.items()]
    out.append(f"{len(RUN_PROPERTIES)} properties for each run")
    out += [f"{name} {kind}" for name, kind, _ in RUN_PROPERTIES]
    out.append(f"{len(group)} runs")
    for rec in group:
        values = [_value(_source(rec, src), kind) for _, kind, src in RUN_PROPERTIES]
        out.append("".join(f"{v}; " for v in values))
    out.append(".")
    return out


def write_log(path: Path, runs: Sequence[Mapping[str, Any]], **kwargs: Any) -> Path:
    """Write format_log(runs, **kwargs) to path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(format_log(runs, **kwargs), encoding="utf-8")
    return path
