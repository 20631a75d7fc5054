"""Reports: tables, the paper comparison, figures and OMPL logs, from runs.jsonl only.

`tunnelbench report DIR` calls render_report(DIR): it reads DIR/runs.jsonl
and writes runs.csv, summary.csv, report.md, figures/ and ompl/ into DIR.
Nothing is planned again. Scenario files are re-loaded (from the paths in the
records, then the files given, then the bundled ones) only to draw the scene
and to read the paper's values; a file whose sha256 differs from the recorded
one is named in the report.

Every statistic is computed here. Failures are counted, never dropped: the
success rate is valid solved runs over all runs, and a variant without a
valid run keeps its row with "-" for the medians.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tunnelbench.bench import ompl_log
from tunnelbench.bench.errors import UserError
from tunnelbench.bench.records import RUNS_FILE, read_runs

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

STATUSES = ("solved", "failed", "timeout", "invalid_query", "invalid", "crashed")
SUMMARY_METRICS = ("time_s", "length_m", "max_turn_rad", "min_clearance_m", "max_slip_deg")

# The paper's two methods and the variants that play them here.
ROLES = {"before": "weighted-astar", "after": "pf-astar"}
BELOW_BOUND = "below straight-line bound"

# How each metric is printed in Markdown: format spec and column title.
_SPEC = {
    "time_s": (".3g", "time s"),
    "length_m": (".4f", "length m"),
    "max_turn_rad": (".4f", "max turn rad"),
    "min_clearance_m": (".4f", "min clearance m"),
    "max_slip_deg": (".2f", "max slip deg"),
}
PREDICTOR_POSES = 2000
PREDICTOR_SEED = 0
_MAX_FAILURE_ROWS = 60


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


def _base_name(name: str, sweep: Mapping[str, Any]) -> str:
    return name.split("[", 1)[0] if sweep else name


def _sweep_of(value: Any) -> dict[str, Any]:
    return dict(value) if isinstance(value, Mapping) else {}


def _scenario_key(name: str, sweep: Mapping[str, Any]) -> tuple:
    items = []
    for k, v in sorted(sweep.items()):
        try:
            items.append((k, float(v), ""))
        except (TypeError, ValueError):
            items.append((k, math.inf, str(v)))
    return (_base_name(name, sweep), tuple(items), name)


def _num(value: Any) -> float:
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
        row["sweep"] = _sweep_of(row["sweep"])
        row["valid"] = bool(row["valid"])
        for col in ("scenario", "query", "planner", "variant", "status"):
            row[col] = "" if row[col] is None else str(row[col])
        if not row["variant"]:
            row["variant"] = row["planner"]

    def key(row: dict[str, Any]) -> tuple:
        skey = _scenario_key(row["scenario"], row["sweep"])
        order = list(query_order.get(skey[0], ()))
        rank = order.index(row["query"]) if row["query"] in order else len(order)
        rep, seed = _num(row["repeat"]), _num(row["seed"])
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


def _valid(g: pd.DataFrame) -> pd.DataFrame:
    return g[g["valid"] & (g["status"] == "solved")]


def summary_table(frame: pd.DataFrame) -> pd.DataFrame:
    """summary.csv: per scenario x query x variant, counts and medians over valid runs.

    success_rate = valid solved runs / runs; crashed, timeout, invalid and
    every other outcome count as failures. Medians and quartiles (q25, q75)
    are taken over the valid runs and are empty when there is none.
    """
    rows = []
    keys = ["scenario", "query", "planner", "variant"]
    for (scen, query, planner, variant), g in frame.groupby(keys, sort=False):
        ok = _valid(g)
        sweep = g["sweep"].iloc[0]
        row: dict[str, Any] = {
            "scenario": scen,
            "query": query,
            "planner": planner,
            "variant": variant,
            "sweep_key": ",".join(sweep) if sweep else "",
            "sweep_value": _num(next(iter(sweep.values()))) if len(sweep) == 1 else math.nan,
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
def _missing(x: Any) -> bool:
    return x is None or x is pd.NA or (isinstance(x, float) and math.isnan(x))


def fmt(x: Any, spec: str = ".4g") -> str:
    """x formatted with spec, "-" when missing."""
    return "-" if _missing(x) else format(float(x), spec)


def md_table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A pipe table; cells are str()-ed and their pipes escaped."""

    def cell(x: Any) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in headers) + " |"]
    lines.append("|" + "|".join("---" for _ in headers) + "|")
    lines += ["| " + " | ".join(cell(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def _med_iqr(row: Mapping[str, Any], m: str) -> str:
    spec = _SPEC[m][0]
    med = row[f"{m}_median"]
    if _missing(med):
        return "-"
    if row[f"{m}_q25"] == row[f"{m}_q75"]:
        return fmt(med, spec)  # one run, or identical runs
    return f"{fmt(med, spec)} [{fmt(row[f'{m}_q25'], spec)}, {fmt(row[f'{m}_q75'], spec)}]"


def _failures(row: Mapping[str, Any]) -> str:
    parts = [f"{int(row[f'n_{s}'])} {s}" for s in STATUSES if s != "solved" and row[f"n_{s}"]]
    if row["n_other"]:
        parts.append(f"{int(row['n_other'])} other")
    return ", ".join(parts) or "-"


def _success(row: Mapping[str, Any]) -> str:
    return f"{row['success_rate']:.0%} ({int(row['valid_runs'])}/{int(row['runs'])})"


METRIC_HEADERS = (
    "runs",
    "success",
    "failures",
    *(f"{_SPEC[m][1]} median [q25, q75]" for m in SUMMARY_METRICS),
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


# ----- scenario files ---------------------------------------------------------
@dataclass
class ScenarioSource:
    """A scenario file found again for a recorded scenario, and how it matches."""

    name: str
    recorded_files: list[str]
    recorded_sha256: list[str]
    file: Path | None = None
    current_sha256: str | None = None
    scenario: Any = None  # tunnelbench.bench.scenario.Scenario (unswept)
    data: dict[str, Any] | None = None
    problem: str = ""
    changed: list[str] = field(default_factory=list)  # recorded files edited since
    _scenes: dict[tuple, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        if self.scenario is None:
            return f"not found ({self.problem})" if self.problem else "not found"
        if len(self.recorded_sha256) > 1:
            return (
                f"runs were recorded against {len(self.recorded_sha256)} versions of the file; "
                f"{self.file} ({str(self.current_sha256)[:12]}) is used"
            )
        if not self.recorded_sha256:
            return "no sha256 recorded"
        recorded = self.recorded_sha256[0][:12]
        if self.current_sha256 != self.recorded_sha256[0]:
            return (
                f"CHANGED since the runs (recorded {recorded}, now "
                f"{str(self.current_sha256)[:12]}): scenes and paper values come from the "
                "current file"
            )
        if self.changed:
            edited = ", ".join(dict.fromkeys(self.changed))
            return (
                f"CHANGED since the runs (recorded {recorded}): {edited} "
                f"differs now; {self.file}, which has the recorded sha256, is used"
            )
        return "matches the runs"

    def scene(self, sweep: Mapping[str, Any]) -> Any:
        """The scene of this scenario with the swept keys set (None if unavailable)."""
        if self.scenario is None:
            return None
        if not sweep:
            return self.scenario.scene
        key = tuple(sorted(sweep.items()))
        if key not in self._scenes:
            from tunnelbench.bench.scenario import ScenarioSpec, build_scene

            data = copy.deepcopy(self.data)
            try:
                for dotted, value in sweep.items():
                    _set_dotted(data, dotted, value)
                data.pop("sweep", None)
                self._scenes[key] = build_scene(ScenarioSpec.model_validate(data))
            except Exception:  # a swept key the current file no longer has
                self._scenes[key] = None
        return self._scenes[key]


def _set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    node = data
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node[part]
    if parts[-1] not in node:
        raise KeyError(dotted)
    node[parts[-1]] = value


def _tables(
    runs: list[dict[str, Any]], sources: dict[str, Any]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The run frame (queries in file order) and its summary."""
    order = {
        n: [q.name for q in s.scenario.queries]
        for n, s in sources.items()
        if s.scenario is not None
    }
    frame = run_frame(runs, order)
    return frame, summary_table(frame)


def find_scenarios(
    runs: Sequence[Mapping[str, Any]],
    headers: Sequence[Mapping[str, Any]],
    scenario_files: Sequence[Path] | None = None,
    base: Path | None = None,
) -> dict[str, ScenarioSource]:
    """Re-load the scenario file of every recorded base scenario.

    Candidates in order: the recorded paths (as given, then relative to base),
    scenario_files, the bundled scenarios. A candidate counts if its
    metadata.name is the scenario's name; one with the recorded sha256 wins.
    """
    from tunnelbench.bench.scenario import bundled_scenarios, load_scenario, read_toml

    found: dict[str, ScenarioSource] = {}
    for rec in runs:
        sweep = _sweep_of(rec.get("sweep"))
        name = _base_name(str(rec.get("scenario")), sweep)
        src = found.setdefault(name, ScenarioSource(name, [], []))
        f, sha = rec.get("scenario_file"), rec.get("scenario_sha256")
        if f and f not in src.recorded_files:
            src.recorded_files.append(str(f))
        if sha and sha not in src.recorded_sha256:
            src.recorded_sha256.append(str(sha))
    header_files: list[Path] = []
    for header in headers:
        # {name: {"file", "sha256"}} or the runner's {file: sha256}.
        for info in (header.get("scenarios") or {}).values():
            if isinstance(info, Mapping) and info.get("file"):
                header_files.append(Path(str(info["file"])))
        header_files += [Path(str(f)) for f in (header.get("scenario_sha256") or {})]
    cache: dict[Path, Any] = {}

    def load(path: Path) -> Any:
        path = path.resolve()
        if path not in cache:
            try:
                cache[path] = load_scenario(path)
            except Exception as exc:  # a broken or changed file is reported, not fatal
                cache[path] = exc
        return cache[path]

    extra = [Path(p) for p in (scenario_files or [])]
    try:
        bundled = bundled_scenarios()
    except Exception:
        bundled = []
    for src in found.values():
        cands: list[Path] = []
        for f in src.recorded_files:
            cands.append(Path(f))
            if base is not None and not Path(f).is_absolute():
                cands.append(base / f)
        cands += header_files + extra + bundled
        matches, problems = [], []
        recorded = {Path(f).resolve() for f in src.recorded_files}
        for c in dict.fromkeys(cands):
            if not c.is_file():
                continue
            sc = load(c)
            if isinstance(sc, Exception):
                problems.append(f"{c.name}: {str(sc).splitlines()[0] if str(sc) else sc}")
                if c.resolve() in recorded:
                    src.changed.append(f"{c} (no longer loads)")
                continue
            if sc.base_name == src.name:
                matches.append(sc)
                if c.resolve() in recorded and sc.sha256 not in src.recorded_sha256:
                    src.changed.append(str(c))
        if not matches:
            src.problem = "; ".join(problems) or "no file with this scenario name"
            continue
        best = next((m for m in matches if m.sha256 in src.recorded_sha256), matches[0])
        src.scenario, src.file, src.current_sha256 = best, best.path, best.sha256
        src.data = read_toml(best.path)[0]
    return found


# ----- the paper comparison ---------------------------------------------------
def _summary_row(summary: pd.DataFrame, scenario: str, query: str, variant: str) -> Any:
    sel = summary[
        (summary["scenario"] == scenario)
        & (summary["query"] == query)
        & (summary["variant"] == variant)
    ]
    return None if sel.empty else sel.iloc[0]


def _ratio(ours: Any, paper: Any) -> float:
    if _missing(ours) or _missing(paper) or not paper:
        return math.nan
    return float(ours) / float(paper)


def straight_line(query: Any) -> float:
    """Distance between the query's start and goal positions (m)."""
    return float(math.hypot(query.goal[0] - query.start[0], query.goal[1] - query.start[1]))


def paper_rows(summary: pd.DataFrame, scenario: str, queries: Sequence[Any]) -> list[list[str]]:
    """One row per query x paper role: paper value, ours (median), ratio ours/paper."""
    out = []
    for q in queries:
        if q.paper is None:
            continue
        straight = straight_line(q)
        for role, variant in ROLES.items():
            pv = getattr(q.paper, role)
            if pv is None:
                continue
            r = _summary_row(summary, scenario, q.name, variant)
            ours_label = variant if r is not None else f"{variant} (no runs)"
            if r is not None:
                ours_label += f" ({int(r['valid_runs'])}/{int(r['runs'])} valid)"
            cells = [q.name, role, ours_label]
            for m, paper_value in (
                ("time_s", pv.time_s),
                ("length_m", pv.length_m),
                ("max_turn_rad", pv.max_turn_rad),
            ):
                ours = r[f"{m}_median"] if r is not None else math.nan
                spec = _SPEC[m][0]
                cells += [
                    fmt(paper_value, "g"),
                    fmt(ours, spec),
                    fmt(_ratio(ours, paper_value), ".3f"),
                ]
                if m == "length_m":
                    cells.append(f"{straight:.4f}")
            below = pv.length_m is not None and pv.length_m < straight - 1e-9
            cells.append(BELOW_BOUND if below else "")
            out.append(cells)
    return out


PAPER_HEADERS = (
    "query",
    "paper role",
    "ours",
    "paper time s",
    "ours time s",
    "time ours/paper",
    "paper length m",
    "ours length m",
    "length ours/paper",
    "straight line m",
    "paper max turn rad",
    "ours max turn rad",
    "max turn ours/paper",
    "check",
)


@dataclass(frozen=True)
class _Ratios:
    query: str
    ours: dict[str, float]
    paper: dict[str, float]


_CLAIMS = (
    ("length_m", "shorter", "length"),
    ("max_turn_rad", "smoother (smaller max turn)", "max turn"),
    ("time_s", "faster", "planning time"),
)


def role_ratios(summary: pd.DataFrame, scenario: str, queries: Sequence[Any]) -> list[_Ratios]:
    """pf-astar / weighted-astar ratios of medians per query where both have valid runs."""
    out = []
    for q in queries:
        after = _summary_row(summary, scenario, q.name, ROLES["after"])
        before = _summary_row(summary, scenario, q.name, ROLES["before"])
        if after is None or before is None or not after["valid_runs"] or not before["valid_runs"]:
            continue
        ours = {m: _ratio(after[f"{m}_median"], before[f"{m}_median"]) for m, _, _ in _CLAIMS}
        paper = {}
        for m, _, _ in _CLAIMS:
            pa = getattr(q.paper.after, m, None) if q.paper and q.paper.after else None
            pb = getattr(q.paper.before, m, None) if q.paper and q.paper.before else None
            paper[m] = _ratio(pa, pb)
        out.append(_Ratios(q.name, ours, paper))
    return out


def _gmean(values: Sequence[float]) -> float:
    vals = [v for v in values if not _missing(v) and v > 0]
    return float(np.exp(np.mean(np.log(vals)))) if vals else math.nan


NEGLIGIBLE = 0.01  # a ratio of medians within 1% of 1 is called negligible


def _magnitude(gm: float) -> str:
    if _missing(gm):
        return "n/a"
    if gm < 1:
        return f"{(1 - gm) * 100:.3g}% lower"
    if gm < 2:
        return f"{(gm - 1) * 100:.3g}% higher"
    return f"{gm:.3g} times as high"


def claims_markdown(ratios: Sequence[_Ratios], where: str, missing: str = "") -> str:
    """Whether pf-astar is shorter, smoother and faster than weighted-astar, from the data.

    Per claim: in how many queries the ratio of medians pf-astar/weighted-astar
    is below 1, its geometric mean over the queries and range, and the
    paper's own after/before ratio on the same queries.
    """
    a, b = ROLES["after"], ROLES["before"]
    if not ratios:
        reason = missing or f"no query has valid runs of both {a} and {b}"
        return f"- {where}: cannot be checked: {reason}."
    lines = []
    for m, adjective, noun in _CLAIMS:
        vals = [r.ours[m] for r in ratios if not _missing(r.ours[m])]
        if not vals:
            lines.append(f"- {where}, {noun}: no comparable medians.")
            continue
        n, wins, gm = len(vals), sum(v < 1 for v in vals), _gmean(vals)
        if wins == n:
            verdict = f"yes: {a} is {adjective} than {b} in each of the {n} queries"
        elif wins == 0:
            verdict = f"no: {a} is not {adjective} than {b} in any of the {n} queries"
        else:
            verdict = f"only partly: {a} is {adjective} than {b} in {wins} of {n} queries"
        if not _missing(gm) and abs(1 - gm) < NEGLIGIBLE:
            verdict += ", but the difference is negligible (under 1%)"
        paper_gm = _gmean([r.paper[m] for r in ratios])
        paper = (
            f"; the paper's after/before ratio on the same queries: {fmt(paper_gm, '.3f')} "
            f"({_magnitude(paper_gm)})"
            if not _missing(paper_gm)
            else ""
        )
        lines.append(
            f"- {where}, {noun}: {verdict}. Ratio of medians {a}/{b}: geometric mean "
            f"{fmt(gm, '.4f')} ({_magnitude(gm)}), range {fmt(min(vals), '.4f')} to "
            f"{fmt(max(vals), '.4f')}{paper}."
        )
    lines.append(f"  ({len(ratios)} queries with valid runs of both variants.)")
    return "\n".join(lines)


def _ratio_table(ratios: Sequence[_Ratios]) -> str:
    headers = ["query"]
    for _, _, noun in _CLAIMS:
        headers += [f"{noun}: ours", f"{noun}: paper"]
    rows = []
    for r in ratios:
        cells = [r.query]
        for m, _, _ in _CLAIMS:
            cells += [fmt(r.ours[m], ".4f"), fmt(r.paper[m], ".4f")]
        rows.append(cells)
    return md_table(headers, rows)


# ----- the predictor study ------------------------------------------------------
def predictor_section(out_dir: Path, sources: Mapping[str, ScenarioSource], n_poses: int) -> str:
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
    from tunnelbench.bench.study import predictor_markdown, predictor_study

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
        parts.append(predictor_markdown(study).replace("### ", "#### ", 1))
    return "\n".join(parts)


# ----- provenance --------------------------------------------------------------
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
            ["command", " ".join(map(str, h.get("argv") or [])) or "-"],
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
    rows = []
    for name, src in sources.items():
        rows.append(
            [
                name,
                ", ".join(src.recorded_files) or "-",
                ", ".join(src.recorded_sha256) or "-",
                src.current_sha256 or "-",
                src.status,
            ]
        )
    return md_table(
        ["scenario", "recorded file", "recorded sha256", "current sha256", "file check"], rows
    )


# ----- the whole report ---------------------------------------------------------
def _slug(text: str) -> str:
    import re

    text = text.replace("->", "-to-")
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"


def _queries_of(src: ScenarioSource | None, frame: pd.DataFrame, scenario: str) -> list[Any]:
    if src is not None and src.scenario is not None:
        return list(src.scenario.queries)
    return []


def _scenario_order(frame: pd.DataFrame) -> list[tuple[str, dict[str, Any]]]:
    seen: dict[str, dict[str, Any]] = {}
    for name, sweep in zip(frame["scenario"], frame["sweep"], strict=True):
        seen.setdefault(name, sweep)
    return list(seen.items())


def _failure_markdown(frame: pd.DataFrame) -> str:
    bad = frame[~frame["valid"]]
    if bad.empty:
        return "Every run is valid.\n"
    rows = []
    for _, r in bad.head(_MAX_FAILURE_ROWS).iterrows():
        msg = str(r["message"] or "")
        rows.append(
            [
                r["scenario"],
                r["query"],
                r["variant"],
                "-" if _missing(r["repeat"]) else int(r["repeat"]),
                r["status"],
                msg if len(msg) <= 140 else msg[:137] + "...",
            ]
        )
    text = md_table(["scenario", "query", "variant", "repeat", "status", "message"], rows)
    if len(bad) > _MAX_FAILURE_ROWS:
        text += f"\n\n... and {len(bad) - _MAX_FAILURE_ROWS} more (see runs.jsonl)."
    return text + "\n"


def _clear(directory: Path, pattern: str) -> None:
    """Remove outputs of an earlier render so that every file is a function of the runs."""
    if directory.is_dir():
        for p in directory.glob(pattern):
            if p.is_file():
                p.unlink()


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
    from tunnelbench.bench import figures

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    if not (out_dir / RUNS_FILE).is_file():
        raise UserError(f"{out_dir}: no {RUNS_FILE} (nothing to report)")
    headers, runs = read_runs(out_dir)
    if not runs:
        raise UserError(f"{out_dir / RUNS_FILE}: no run records (nothing to report)")
    sources = find_scenarios(runs, headers, scenario_files, base=out_dir)
    frame, summary = _tables(runs, sources)
    written: dict[str, Path] = {}

    def keep(path: Path) -> None:
        written[str(path.relative_to(out_dir))] = path

    keep(write_csv(runs_table(frame), out_dir / "runs.csv"))
    keep(write_csv(summary, out_dir / "summary.csv"))

    fig_dir = out_dir / "figures"
    _clear(fig_dir, "*.png")
    colours = figures.variant_colours(sorted(frame["variant"].unique()))
    scen_list = _scenario_order(frame)
    plain = [(n, s) for n, s in scen_list if not s]
    swept = [(n, s) for n, s in scen_list if s]

    md: list[str] = [
        "# tunnelbench report",
        "",
        f"Rendered from `{RUNS_FILE}` only ({len(runs)} runs, {len(headers)} header "
        "record(s)); nothing was planned again. `tunnelbench report DIR` re-renders it.",
        "Success rate = valid solved runs / all runs: failed, timeout, invalid_query, "
        "invalid (path fails exact validation) and crashed runs count as failures. "
        "Medians and quartiles [q25, q75] are over valid runs; '-' means no valid run.",
        "",
        "## Provenance",
        "",
        provenance_markdown(headers),
        "### Scenario files",
        "",
        scenarios_markdown(sources),
        "",
        "## Outcomes",
        "",
        md_table(
            ["status", "runs"],
            [[s, int((frame["status"] == s).sum())] for s in STATUSES]
            + [["other", int((~frame["status"].isin(STATUSES)).sum())]],
        ),
        "",
    ]
    all_ratios: list[_Ratios] = []
    for name, _ in plain:
        src = sources.get(name)
        sub = summary[summary["scenario"] == name]
        runs_here = frame[frame["scenario"] == name]
        queries = _queries_of(src, frame, name)
        md += [f"## Scenario {name}", ""]
        if src is not None and src.file is not None:
            md += [f"File `{src.file.name}`: {src.status}.", ""]
        elif src is not None:
            md += [f"Scenario file {src.status}: no scene figures or paper values.", ""]
        md += [metrics_markdown(sub), ""]
        box = figures.box_figure(runs_here, colours, fig_dir / f"box_{_slug(name)}.png", name)
        keep(box)
        md += [f"![time and clearance per variant, {name}](figures/{box.name})", ""]
        scene = src.scene({}) if src is not None else None
        for qname in sub["query"].unique():
            q = next((q for q in queries if q.name == qname), None)
            md += [f"### {name}: {qname}", ""]
            if q is not None and q.note:
                md += [f"Query note: {q.note}", ""]
            if scene is not None and q is not None:
                png = figures.path_figure(
                    scene,
                    q,
                    runs_here[runs_here["query"] == qname],
                    colours,
                    fig_dir / f"paths_{_slug(name)}_{_slug(qname)}.png",
                    f"{name}: {qname}",
                )
                keep(png)
                md += [f"![paths of every variant, {name} {qname}](figures/{png.name})", ""]
            else:
                md += ["(No path figure: the scenario file was not found.)", ""]
        rows = paper_rows(sub, name, queries)
        if rows:
            md += [
                f"### {name}: paper vs ours",
                "",
                f"Paper 'before' = our `{ROLES['before']}`, paper 'after' = our "
                f"`{ROLES['after']}`. Ours = median over valid runs; ratio = ours / paper. "
                f"'{BELOW_BOUND}': the paper's length is shorter than the straight line "
                "from start to goal, which no path can be.",
                "",
                md_table(PAPER_HEADERS, rows),
                "",
            ]
            notes = [f"- {q.name}: {q.paper.note}" for q in queries if q.paper and q.paper.note]
            if notes:
                md += ["Notes in the scenario file:", "", *notes, ""]
            ratios = role_ratios(sub, name, queries)
            all_ratios += ratios
            md += [f"### {name}: the paper's claims, checked", ""]
            if ratios:
                md += [
                    f"Ratios of medians `{ROLES['after']}` / `{ROLES['before']}` per query "
                    "(< 1: pf-astar lower), ours and the paper's:",
                    "",
                    _ratio_table(ratios),
                    "",
                ]
            md += [claims_markdown(ratios, name, _missing_roles(sub)), ""]
    if plain:
        md += [
            "## The paper's claims over all scenarios",
            "",
            claims_markdown(all_ratios, "all scenarios", _missing_roles(summary)),
            "",
        ]
    if swept:
        md += ["## Sweeps", ""]
        groups: dict[tuple[str, str], list[str]] = {}
        for name, sweep in swept:
            groups.setdefault((_base_name(name, sweep), ",".join(sweep)), []).append(name)
        for (base, key), names in groups.items():
            sub_runs = frame[frame["scenario"].isin(names)]
            md += [f"### {base}: sweep over {key}", ""]
            md += [_sweep_markdown(sub_runs), ""]
            png = figures.sweep_figure(
                sub_runs, key, colours, fig_dir / f"sweep_{_slug(base)}_{_slug(key)}.png", base
            )
            keep(png)
            md += [f"![success and time against {key}](figures/{png.name})", ""]
            src = sources.get(base)
            links = []
            for name, qname in _sweep_picks(sub_runs, names):
                here = sub_runs[sub_runs["scenario"] == name]
                scene = src.scene(here["sweep"].iloc[0]) if src else None
                q = next((q for q in _queries_of(src, frame, name) if q.name == qname), None)
                if scene is None or q is None:
                    continue
                png = figures.path_figure(
                    scene,
                    q,
                    here[here["query"] == qname],
                    colours,
                    fig_dir / f"paths_{_slug(name)}_{_slug(qname)}.png",
                    f"{name}: {qname}",
                )
                keep(png)
                links.append(f"[{name} {qname}](figures/{png.name})")
            if links:
                md += [
                    "Path figures at the smallest and largest value and wherever the set of "
                    "variants with a valid run changes: " + ", ".join(links),
                    "",
                ]
    md += ["## Failed and invalid runs", "", _failure_markdown(frame)]
    md += ["## Predictor vs exact collision", ""]
    md += [
        predictor_section(out_dir, sources, predictor_poses),
        "",
    ]

    ompl_dir = out_dir / "ompl"
    _clear(ompl_dir, "*.log")
    header = headers[-1] if headers else {}
    logs = []
    for (scen, query), g in frame.groupby(["scenario", "query"], sort=False):
        recs = [r for r in runs if r.get("scenario") == scen and r.get("query") == query]
        recs.sort(key=lambda r: (str(r.get("variant")), _num(r.get("repeat"))))
        src = sources.get(_base_name(scen, g["sweep"].iloc[0]))
        setup = _ompl_setup(scen, query, src, g["sweep"].iloc[0])
        path = ompl_log.write_log(
            ompl_dir / f"{_slug(scen)}_{_slug(query)}.log",
            recs,
            experiment=f"{scen}:{query}",
            header=header,
            setup=setup,
            variants=list(g["variant"].unique()),
        )
        keep(path)
        logs.append(path)
    md += [
        "## OMPL benchmark logs",
        "",
        "One log per scenario x query in the format of ompl::tools::Benchmark. Load them "
        "into a Planner Arena database with `ompl_benchmark_statistics -d bench.db ompl/*.log` "
        "(the script ships with the ompl wheel). Units are listed in each log's setup text.",
        "",
        *[f"- [{p.name}](ompl/{p.name})" for p in logs],
        "",
        "## Figures",
        "",
        *[f"- [{k}]({k})" for k in written if k.startswith("figures/")],
        "",
        f"_Rendered in {time.perf_counter() - t0:.1f} s._",
        "",
    ]
    report = out_dir / "report.md"
    report.write_text("\n".join(md), encoding="utf-8")
    keep(report)
    return dict(sorted(written.items()))


def _missing_roles(summary: pd.DataFrame) -> str:
    parts = []
    for variant in (ROLES["before"], ROLES["after"]):
        sel = summary[summary["variant"] == variant]
        if sel.empty:
            parts.append(f"no runs of {variant} were recorded")
        elif not sel["valid_runs"].sum():
            parts.append(f"{variant} has no valid run ({int(sel['runs'].sum())} runs)")
    return "; ".join(parts)


def _sweep_picks(frame: pd.DataFrame, names: Sequence[str]) -> list[tuple[str, str]]:
    """(scenario, query) pairs of a sweep worth a path figure.

    Per query: the first and last swept value (in sweep order) and every value
    where the set of variants with a valid run differs from the previous
    value's. This bounds the figures (and the time) of long sweeps.
    """
    picks = []
    for qname in frame["query"].unique():
        prev, chosen = None, []
        here = [n for n in names if ((frame["scenario"] == n) & (frame["query"] == qname)).any()]
        for k, name in enumerate(here):
            runs = frame[(frame["scenario"] == name) & (frame["query"] == qname)]
            ok = frozenset(_valid(runs)["variant"])
            if k in (0, len(here) - 1) or ok != prev:
                chosen.append(name)
            prev = ok
        picks += [(name, qname) for name in chosen]
    return picks


def _sweep_markdown(frame: pd.DataFrame) -> str:
    """Per swept value x variant, pooled over queries: success, median time, clearance."""
    rows = []
    for (_scen, variant), g in frame.groupby(["scenario", "variant"], sort=False):
        ok = _valid(g)
        sweep = g["sweep"].iloc[0]
        rows.append(
            [
                ", ".join(
                    f"{k} = {v:g}" if isinstance(v, (int, float)) else f"{k} = {v}"
                    for k, v in sweep.items()
                ),
                variant,
                len(g),
                f"{len(ok) / len(g):.0%} ({len(ok)}/{len(g)})",
                ", ".join(
                    f"{int((g['status'] == s).sum())} {s}"
                    for s in STATUSES
                    if s != "solved" and (g["status"] == s).any()
                )
                or "-",
                fmt(ok["time_s"].median() if len(ok) else math.nan, ".3g"),
                fmt(ok["min_clearance_m"].median() if len(ok) else math.nan, ".4f"),
            ]
        )
    return (
        md_table(
            [
                "value",
                "variant",
                "runs",
                "success",
                "failures",
                "time s median",
                "min clearance m median",
            ],
            rows,
        )
        + "\n\nPooled over the queries of each value; per query see summary.csv."
    )


def _ompl_setup(scen: str, query: str, src: ScenarioSource | None, sweep: Mapping[str, Any]) -> str:
    lines = [f"tunnelbench scenario {scen}, query {query}"]
    if sweep:
        lines.append("sweep: " + ", ".join(f"{k} = {v}" for k, v in sweep.items()))
    if src is not None:
        lines.append(f"scenario file: {src.file or '-'} ({src.status})")
        lines.append(f"recorded sha256: {', '.join(src.recorded_sha256) or '-'}")
        if src.scenario is not None:
            q = next((q for q in src.scenario.queries if q.name == query), None)
            if q is not None:
                lines.append(f"start (x, y, theta rad): {q.start}; goal: {q.goal}")
    return "\n".join(lines)


# ----- pytest-benchmark ---------------------------------------------------------
def render_benchmark_report(rows: list[dict[str, Any]], out_dir: Path) -> dict[str, Path]:
    """report.md and report.csv for the pytest-benchmark session, from run-shaped rows.

    rows look like run records (scenario, query, planner, variant, status,
    valid, time_s, metrics nested or flat, ...); the session hook passes
    reports/pytest-benchmark as out_dir. report.csv has the columns of
    runs.csv (plus time_min_s and rounds when the rows carry them); report.md
    has the same tables as report.md of a run directory. Paper values come
    from the bundled scenario files of the same name.
    """
    from tunnelbench.bench.records import git_info, machine_info

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = [dict(r) for r in rows]
    sources = find_scenarios(runs, [], None)
    frame, summary = _tables(runs, sources)
    extra = [c for c in ("time_min_s", "rounds") if c in frame.columns]
    table = frame.loc[:, [*RUN_COLUMNS, *extra]]
    csv = write_csv(table, out_dir / "report.csv")
    header = {"machine": machine_info(), "git": git_info(), "time": _now()}
    md = [
        "# pytest-benchmark: tunnelbench planners",
        "",
        f"{len(frame)} benchmarks; time_s is pytest-benchmark's median over its rounds. "
        "Success = valid solved / benchmarks (the path of the last round is validated).",
        "",
        provenance_markdown([header]),
    ]
    all_ratios: list[_Ratios] = []
    plain = False
    for name, sweep in _scenario_order(frame):
        sub = summary[summary["scenario"] == name]
        md += [f"## {name}", "", metrics_markdown(sub), ""]
        src = sources.get(_base_name(name, sweep))
        if sweep or src is None or src.scenario is None:
            continue
        queries = list(src.scenario.queries)
        paper = paper_rows(sub, name, queries)
        if paper:
            plain = True
            ratios = role_ratios(sub, name, queries)
            all_ratios += ratios
            md += [f"### {name}: paper vs ours", "", md_table(PAPER_HEADERS, paper), ""]
            md += [claims_markdown(ratios, name, _missing_roles(sub)), ""]
    if plain:
        md += [
            "## The paper's claims over all scenarios",
            "",
            claims_markdown(all_ratios, "all scenarios", _missing_roles(summary)),
            "",
        ]
    report = out_dir / "report.md"
    report.write_text("\n".join(md), encoding="utf-8")
    return {"report.csv": csv, "report.md": report}


def _now() -> str:
    from tunnelbench.bench.records import now

    return now()
