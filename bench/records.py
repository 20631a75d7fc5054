"""Run records: one JSON object per line in DIR/runs.jsonl, append-only.

Two record types share the file:

- ``{"type": "header", ...}`` once per `tunnelbench run` invocation: format
  version, time, argv, machine info, git commit, master seed, and the sha256
  of every scenario file.

Files are named portably (portable_path, portable_argv): relative to the working
directory, or by name when outside it, never by this machine's absolute path.
- ``{"type": "run", ...}`` once per finished run (see RUN_KEYS): identity
  (scenario, query, planner, variant, repeat), its seed and parameters, the
  status, validity, times, planner stats, every metric of the core, and the
  path itself.

Each line is written whole and flushed (and fsynced) as the run finishes, so
an interrupted sweep loses at most the line being written; a partial last
line is ignored when reading. Statistics are computed when reporting.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

FORMAT = 1
RUNS_FILE = "runs.jsonl"

# Identity of a run; --resume skips a run whose key is already recorded.
KEY_FIELDS = ("scenario", "query", "variant", "repeat")

# The fields of a run record, defined here once. A task (runner.Task) carries
# TASK_FIELDS (what to run); an outcome (execute.run_once, worker.outcome) carries
# OUTCOME_FIELDS (what happened); the record is both, between its type and the worker.
TASK_FIELDS = (
    "scenario",  # scenario name (sweep variants: name[key=value])
    "scenario_file",  # relative to the working directory, or the file's name (see portable_path)
    "scenario_sha256",
    "sweep",  # {dotted key: value} or {}
    "query",
    "planner",  # registered planner name
    "variant",  # label: the planner name, or a declared variant's label
    "params",  # the hyperparameters actually passed
    "budget_s",  # the time budget actually given to the run
    "repeat",
    "seed",
)
OUTCOME_FIELDS = (
    "status",  # solved | failed | timeout | invalid_query | invalid | crashed
    "valid",  # collision-free (certified), drivable and at the goal
    "motion_class",  # machine (drives like the motion model) | holonomic (a reference)
    "collides",  # invalid: the certificate found contact (or could not prove freedom)
    "not_drivable",  # invalid: the path breaks the motion model
    "goal_missed",  # invalid: the path misses the start or the goal
    "max_rss_mb",  # peak resident memory of the process that ran it (MB)
    "time_s",
    "cpu_s",
    "message",
    "stats",
    "metrics",
    "path",
)
RUN_KEYS = ("type", *TASK_FIELDS, *OUTCOME_FIELDS, "worker", "finished")


def portable_path(path: str | Path, cwd: str | Path | None = None) -> str:
    """A file as records and reports name it: relative to the working directory
    (cwd) when it lies inside, else by its name alone (its sha256, recorded beside
    it, says which file it was). Never this machine's absolute path."""
    p = Path(path)
    if not p.is_absolute():
        return p.as_posix()
    base = Path(cwd if cwd is not None else os.getcwd()).resolve()
    try:
        return p.resolve().relative_to(base).as_posix()
    except ValueError:
        return p.name


def portable_argv(argv: list[str], cwd: str | Path | None = None) -> list[str]:
    """A command line without this machine's absolute paths: the program as
    `tunnelbench`, every absolute path (also in --key=PATH) as portable_path."""
    out = []
    for i, arg in enumerate(map(str, argv)):
        key, eq, value = arg.partition("=")
        if i == 0:
            out.append("tunnelbench")
        elif eq and key.startswith("--") and os.path.isabs(value):
            out.append(f"{key}={portable_path(value, cwd)}")
        elif os.path.isabs(arg):
            out.append(portable_path(arg, cwd))
        else:
            out.append(arg)
    return out


def run_key(record: dict[str, Any]) -> tuple:
    return tuple(record[k] for k in KEY_FIELDS)


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(module: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(module)
    except PackageNotFoundError:
        return "not installed"


def machine_info() -> dict[str, Any]:
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": _version("numpy"),
        "ompl": _version("ompl"),
        "python-fcl": _version("python-fcl"),
        "shapely": _version("shapely"),
        "tunnelbench": _version("tunnelbench"),
    }


def git_info(cwd: Path | None = None) -> dict[str, Any]:
    """The commit of the checkout tunnelbench runs from, and whether it is dirty."""
    where = cwd or Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=5
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    if commit.returncode != 0:
        return {"commit": None, "dirty": None}
    return {"commit": commit.stdout.strip(), "dirty": bool(dirty.stdout.strip())}


def _clean(value: Any) -> Any:
    """JSON has no NaN or infinity: they become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return _clean(value.item())
    return value


class RecordWriter:
    """Appends records to DIR/runs.jsonl, one flushed and fsynced line each."""

    def __init__(self, directory: Path) -> None:
        directory.mkdir(parents=True, exist_ok=True)
        self.path = directory / RUNS_FILE
        self._repair_tail()
        self._file = self.path.open("a", encoding="utf-8")

    def _repair_tail(self) -> None:
        """End a partial last line (a killed writer) so new lines start clean."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            return
        with self.path.open("rb+") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                f.write(b"\n")

    def write(self, record: dict[str, Any]) -> None:
        line = json.dumps(_clean(record), separators=(",", ":"), allow_nan=False)
        self._file.write(line + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def iter_records(directory: Path) -> Iterator[dict[str, Any]]:
    """Every whole record in DIR/runs.jsonl; lines that do not parse are skipped."""
    path = Path(directory) / RUNS_FILE
    if not path.exists():
        return
    with path.open(encoding="utf-8", errors="replace") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # a partial line from a killed run
            if isinstance(rec, dict) and rec.get("type") in ("header", "run"):
                yield rec


def read_runs(directory: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Headers and runs; a run recorded twice (it should not be) keeps the last."""
    headers, runs = [], {}
    for rec in iter_records(directory):
        if rec["type"] == "header":
            headers.append(rec)
        else:
            runs[run_key(rec)] = rec
    return headers, list(runs.values())


def load_runs(directory: str | Path) -> pd.DataFrame:
    """The runs of DIR as a DataFrame: one row per run, metrics and stats as columns.

    Metrics keep their names (length_m, max_turn_rad, ...); planner stats are
    prefixed by nothing when they do not clash with a metric (expansions,
    collision_checks, ...) and by "stat_" when they do. The path stays a list.
    """
    import pandas as pd

    _, runs = read_runs(Path(directory))
    rows = []
    for rec in runs:
        row = {k: v for k, v in rec.items() if k not in ("metrics", "stats", "type")}
        metrics = rec.get("metrics") or {}
        row.update(metrics)
        for k, v in (rec.get("stats") or {}).items():
            row[k if k not in row else f"stat_{k}"] = v
        rows.append(row)
    return pd.DataFrame(rows)
