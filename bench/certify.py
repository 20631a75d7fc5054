"""`tunnelbench certify`: a verdict, a witness and bounds for every query.

A benchmark's success rate means something only against problems known to be
solvable. certify gives every query of every file (every swept value) one
verdict:

- **feasible**: a witness path that the validator passes (valid, certified,
  drivable, at the goal), found by the reference planner (lattice-tracked by
  default) and stored beside the file as NAME.ref/QUERY.csv (NAME.ref/
  LABEL=VALUE/QUERY.csv for a sweep); its length is the best-known cost;
- **infeasible**: only with a proof that certify checks itself: the start or
  goal pose collides (exact) or breaks the heading rule, or the free region
  eroded by the footprint's inradius does not connect start and goal (every
  free pose has its origin in that region, so no path exists);
- **unknown**: no proof, and the reference found no path within its budget;
  the reason says which lattice and how long. Where the reference's search
  runs out (status failed: no path on its lattice, not a timeout), certify
  tries it again in refinement rounds (REFINE: lattice-tracked at a third of
  its cell and 72 headings; `--refine`, `--no-refine`), and the entry records
  the round that decided it.

Every query also gets a lower bound on its length: the Euclidean geodesic of
a point from start to goal in the eroded free region (geometry.distance), and
the ratio of the best-known cost to it. Where the best-known cost U is known,
the geodesic is taken inside the ellipse of points whose distances to start
and goal sum to at most U (no shorter path leaves it), so the bound stays
local to the query.

Verdicts live in NAME.ref/certificate.json, keyed by the scenario's name (its
sweep value included) and the query's, each with the sha256 of what defines the
problem (Scenario.problem_sha256: tunnel, robot, obstacles, tolerances, planning
settings, the query's poses; not planner tables, variants or comments): a
changed problem makes its entry stale (`tunnelbench check` says so) and certify
computes it again. The reference runs on the executors of `tunnelbench run`
(local worker processes, or a Dask cluster), and certify resumes: an entry
that is fresh for the same reference settings is kept. The certificate is
rewritten after every finished query, so an interrupted certify loses only
the queries in flight.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from tunnelbench.bench.errors import UserError

FORMAT = 1
REFERENCE = "lattice-tracked"
DEFAULT_BUDGET_S = 60.0
CERTIFICATE = "certificate.json"
# lattice-tracked's finer lattice: a third of its cell (0.035 W_b) and 72 headings.
# Measured on narrowing's 4.1 m and 4.2 m drifts, whose default lattice holds no
# path: solved in 20.5 s and 1.5 s.
REFINE = ({"cell_wb": 0.035, "headings": 72},)
VERDICTS = ("feasible", "infeasible", "unknown")
_SAFE = re.compile(r"[^A-Za-z0-9._=+-]+")


# ----- where certificates live -----------------------------------------------------
def sidecar(path: Path, out: Path | None = None) -> Path:
    """The directory NAME.ref beside the scenario file (or under out)."""
    return (Path(out) if out is not None else Path(path).parent) / f"{Path(path).stem}.ref"


def slug(text: str) -> str:
    """A file name for a query or a sweep value (anything but [A-Za-z0-9._=+-] -> _)."""
    return _SAFE.sub("_", text).strip("_") or "_"


def entry_key(scenario: str, query: str) -> str:
    return f"{scenario}::{query}"


def read_certificate(directory: Path) -> dict[str, Any]:
    """The certificate in directory ({} when there is none or it is unreadable)."""
    file = Path(directory) / CERTIFICATE
    try:
        data = json.loads(file.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) and data.get("format") == FORMAT else {}


def write_certificate(directory: Path, data: dict[str, Any]) -> None:
    """Write the certificate atomically (a temporary file renamed over it)."""
    directory.mkdir(parents=True, exist_ok=True)
    tmp = directory / f".{CERTIFICATE}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    tmp.replace(directory / CERTIFICATE)


def problem_hashes(path: Path) -> dict[str, str]:
    """entry key -> the problem sha256 of every query of every variant of a file."""
    from tunnelbench.bench.scenario import load_scenario_variants

    return {
        entry_key(sc.name, q.name): sc.problem_sha256(q.name)
        for sc in load_scenario_variants(path)
        for q in sc.queries
    }


def ground_truth(path: Path, out: Path | None = None) -> dict[tuple[str, str], dict]:
    """The fresh entries of a scenario file's certificate by (scenario name, query):
    those made for the problem the file states now (Scenario.problem_sha256)."""
    cert = read_certificate(sidecar(path, out))
    if not cert:
        return {}
    hashes = problem_hashes(path)
    return {
        (e["scenario"], e["query"]): e
        for k, e in cert.get("entries", {}).items()
        if hashes.get(k) is not None and e.get("problem_sha256") == hashes[k]
    }


def stale_entries(path: Path, out: Path | None = None) -> int:
    """How many entries of the file's certificate were made for another problem than
    the file states now (or for a query it no longer has)."""
    cert = read_certificate(sidecar(path, out))
    if not cert:
        return 0
    hashes = problem_hashes(path)
    return sum(
        1 for k, e in cert.get("entries", {}).items() if e.get("problem_sha256") != hashes.get(k)
    )


# ----- proofs and bounds -----------------------------------------------------------
def infeasibility_proof(scene: Any, start: np.ndarray, goal: np.ndarray, theta_max: float) -> str:
    """A proof that no valid path joins start and goal, or '' when none is found.

    Each proof is checked here: the exact collision of the end poses, the
    heading rule at them, and the connectivity of the eroded free region
    (geometry.distance: every free pose has its origin in it).
    """
    from tunnelbench.geometry.distance import eroded_free_region, geodesic_length, inradius

    poses = np.array([start, goal], dtype=float)
    clearance = scene.clearance(poses)
    hit = scene.collides(poses)
    lines = [
        f"the {name} pose collides (exact clearance {c:.4f} m)"
        for name, c, h in zip(("start", "goal"), clearance, hit, strict=True)
        if h or c <= 0
    ]
    offset = scene.heading_offset(poses)
    lines += [
        f"the {name} pose breaks the heading rule ({math.degrees(o):.2f} deg off the drift "
        f"axis > {math.degrees(theta_max):g})"
        for name, o in zip(("start", "goal"), offset, strict=True)
        if o > theta_max + 1e-9
    ]
    if lines:
        return "; ".join(lines)
    region = eroded_free_region(scene)
    if math.isinf(geodesic_length(region, start, goal)):
        return (
            f"the free region eroded by the footprint's inradius ({inradius(scene):.4g} m) "
            "does not connect start and goal"
        )
    return ""


def lower_bound(scene: Any, start: np.ndarray, goal: np.ndarray, best_known: float | None) -> float:
    """The geodesic of a point from start to goal in the eroded free region (m); with a
    best-known cost U, inside the ellipse of paths no longer than U, and at most U."""
    from tunnelbench.geometry.distance import eroded_free_region, geodesic_length
    from tunnelbench.geometry.space import ellipse

    if best_known is not None and math.isfinite(best_known):
        clip = ellipse(np.asarray(start)[:2], np.asarray(goal)[:2], best_known * (1 + 1e-9))
        region = eroded_free_region(scene, clip)
        return min(best_known, geodesic_length(region, start, goal, best_known * (1 + 1e-9)))
    return geodesic_length(eroded_free_region(scene), start, goal)


# ----- the command -----------------------------------------------------------------
@dataclass
class CertifyOptions:
    files: list[str] = field(default_factory=list)
    budget_s: float = DEFAULT_BUDGET_S
    out: Path | None = None
    jobs: int = 2
    executor: str = "local"
    scheduler: str | None = None
    planner: str = REFERENCE
    params: dict[str, Any] = field(default_factory=dict)
    # Rounds after the first: parameter overrides tried, in turn, on the queries whose
    # reference search ran out of lattice (status failed, not a timeout). None means
    # REFINE for lattice-tracked and no further round for another reference.
    refine: list[dict[str, Any]] | None = None
    force: bool = False
    from_runs: list[Path] = field(default_factory=list)
    memory_mb: float = 4096.0
    progress: bool = True


@dataclass
class CertifySummary:
    counts: dict[str, int]
    skipped: int
    written: list[Path]
    wall_s: float
    improved: int = 0  # entries whose best-known cost a recorded run lowered (--from-runs)


@dataclass
class _Job:
    """One query to certify: where its entry goes and what is known before any search."""

    path: Path
    directory: Path
    scenario: Any
    query: Any
    key: str
    entry: dict[str, Any]


def _check(opts: CertifyOptions) -> None:
    if not opts.budget_s > 0:
        raise UserError(f"--budget-s must be > 0 (got {opts.budget_s})")
    if opts.jobs < 1:
        raise UserError(f"--jobs must be at least 1 (got {opts.jobs})")
    if opts.executor not in ("local", "dask"):
        raise UserError(f"--executor must be local or dask (got {opts.executor!r})")
    if opts.executor == "dask" and not opts.scheduler:
        raise UserError("--executor dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")


def _refine(opts: CertifyOptions) -> list[dict[str, Any]]:
    if opts.refine is not None:
        return [dict(r) for r in opts.refine]
    return [dict(r) for r in REFINE] if opts.planner == REFERENCE else []


def _reference(opts: CertifyOptions) -> dict[str, Any]:
    return {
        "planner": opts.planner,
        "params": dict(opts.params),
        "budget_s": float(opts.budget_s),
        "refine": _refine(opts),
    }


def _base_entry(sc: Any, q: Any, reference: dict[str, Any]) -> dict[str, Any]:
    return {
        "scenario": sc.name,
        "query": q.name,
        "sweep": dict(sc.sweep),
        "scenario_sha256": sc.sha256,
        "problem_sha256": sc.problem_sha256(q.name),
        "reference": reference,
        "verdict": "unknown",
        "reason": "",
        "witness": None,
        "best_known_m": None,
        "lower_bound_m": None,
        "best_to_bound": None,
        "time_s": None,
    }


def _witness_file(job: _Job) -> Path:
    sc = job.scenario
    sub = ",".join(f"{sc.sweep_label or k}={v:g}" for k, v in sc.sweep.items())
    folder = job.directory / slug(sub) if sub else job.directory
    return folder / f"{slug(job.query.name)}.csv"


def _finish(job: _Job, result: dict[str, Any] | None) -> dict[str, Any]:
    """The entry of a job from the reference's outcome (None: proven infeasible)."""
    from tunnelbench.bench.pathio import write_path_csv

    entry = job.entry
    sc, q = job.scenario, job.query
    if result is not None:
        entry["time_s"] = result.get("time_s")
        if result.get("valid") and result.get("path") is not None:
            path = np.asarray(result["path"], dtype=float)
            file = _witness_file(job)
            file.parent.mkdir(parents=True, exist_ok=True)
            write_path_csv(file, path)
            length = float(result["metrics"]["length_m"])
            entry.update(
                verdict="feasible",
                reason=f"{job.entry['reference']['planner']} found a valid path",
                witness=file.relative_to(job.directory).as_posix(),
                best_known_m=length,
            )
        else:
            status, message = result.get("status"), result.get("message") or ""
            entry["reason"] = (
                f"{entry['reference']['planner']} ({status}) within "
                f"{entry['reference']['budget_s']:g} s: {message}"
            ).rstrip(": ")
    if entry["verdict"] != "infeasible":
        bound = lower_bound(sc.scene, q.start_pose, q.goal_pose, entry["best_known_m"])
        entry["lower_bound_m"] = bound if math.isfinite(bound) else None
        if entry["best_known_m"] is not None and bound > 0:
            entry["best_to_bound"] = entry["best_known_m"] / bound
    entry["certified"] = _now()
    return entry


def _now() -> str:
    from tunnelbench.bench.records import now

    return now()


def certify(opts: CertifyOptions) -> CertifySummary:
    """Certify every query of opts.files (every swept value); see the module docstring."""
    from tunnelbench.bench import runner
    from tunnelbench.bench.scenario import load_scenario_variants
    from tunnelbench.planners.base import PlannerError, planner_class

    _check(opts)
    try:
        cls = planner_class(opts.planner)
    except PlannerError as exc:
        raise UserError(f"--planner: {exc}") from None
    files = runner.scenario_files(opts.files)
    reference = _reference(opts)
    certificates: dict[Path, dict[str, Any]] = {}
    jobs: list[_Job] = []
    skipped = 0
    counts = dict.fromkeys(VERDICTS, 0)
    for path in files:
        directory = sidecar(path, opts.out)
        cert = read_certificate(directory) or {"format": FORMAT, "entries": {}}
        cert["file"] = path.name
        certificates[directory] = cert
        variants = load_scenario_variants(path)
        current = {entry_key(sc.name, q.name) for sc in variants for q in sc.queries}
        for gone in set(cert["entries"]) - current:  # a query no longer in the file
            del cert["entries"][gone]
        for sc in variants:
            for q in sc.queries:
                key = entry_key(sc.name, q.name)
                old = cert["entries"].get(key)
                fresh = old is not None and old.get("problem_sha256") == sc.problem_sha256(q.name)
                if fresh and not opts.force and old.get("reference") == reference:
                    skipped += 1
                    counts[old["verdict"]] += 1
                    continue
                jobs.append(_Job(path, directory, sc, q, key, _base_entry(sc, q, reference)))
    t0 = time.perf_counter()
    written: set[Path] = set()

    def record(job: _Job, entry: dict[str, Any]) -> None:
        cert = certificates[job.directory]
        cert["entries"][job.key] = entry
        cert["updated"] = _now()
        write_certificate(job.directory, cert)
        written.add(job.directory / CERTIFICATE)
        counts[entry["verdict"]] += 1

    searches: list[_Job] = []
    theta = {}
    for job in jobs:
        sc, q = job.scenario, job.query
        theta[job.key] = sc.scene.footprint.theta_max
        proof = infeasibility_proof(sc.scene, q.start_pose, q.goal_pose, theta[job.key])
        if proof:
            job.entry.update(verdict="infeasible", reason=proof)
            record(job, _finish(job, None))
        else:
            searches.append(job)

    def done(job: _Job, result: dict[str, Any], level: int, retry: list[_Job] | None) -> None:
        if retry is not None and not result.get("valid") and result.get("status") == "failed":
            retry.append(job)  # the lattice ran out: a finer one may hold a path
            return
        job.entry["reference_round"] = level
        record(job, _finish(job, result))

    rounds = [dict(opts.params)] + [dict(opts.params) | r for r in _refine(opts)]
    for level, params in enumerate(rounds):
        if not searches:
            break
        retry: list[_Job] | None = [] if level < len(rounds) - 1 else None
        _search(opts, cls, files, searches, params, level, partial(done, level=level, retry=retry))
        searches = retry or []
    improved = 0
    if opts.from_runs:
        for path in files:
            directory = sidecar(path, opts.out)
            for entry in _improve(path, directory, certificates[directory], opts.from_runs):
                counts[entry.pop("_was")] -= 1
                counts[entry["verdict"]] += 1
                improved += 1
                written.add(directory / CERTIFICATE)
            write_certificate(directory, certificates[directory])
    return CertifySummary(counts, skipped, sorted(written), time.perf_counter() - t0, improved)


def _search(
    opts: CertifyOptions,
    cls: Any,
    files: list[Path],
    jobs: list[_Job],
    params: dict[str, Any],
    level: int,
    done: Any,
) -> None:
    """Run the reference with params on every job (one round); done(job, result) gets
    each outcome as it arrives."""
    from tqdm import tqdm

    from tunnelbench.bench import runner

    tasks = []
    for k, job in enumerate(jobs):
        key = [job.scenario.name, job.query.name, f"certify:{opts.planner}", level]
        tasks.append(
            {
                "key": key,
                "scenario": job.scenario.name,
                "scenario_file": str(job.path),
                "scenario_sha256": job.scenario.sha256,
                "sweep": dict(job.scenario.sweep),
                "query": job.query.name,
                "planner": opts.planner,
                "variant": f"certify:{opts.planner}",
                "params": dict(params),
                "budget_s": float(opts.budget_s),
                "repeat": level,
                "seed": runner.run_seed(0, key),
                "fresh": not cls.deterministic,
                "index": k,
            }
        )
    matrix = runner.Matrix(tasks, list(files), {}, None, [], float(opts.memory_mb))
    by_index = {t["index"]: job for t, job in zip(tasks, jobs, strict=True)}
    desc = "certify" if level == 0 else f"refine {level}"
    bar = tqdm(
        total=len(tasks), file=sys.stderr, unit="query", desc=desc, disable=not opts.progress
    )

    def on_result(task: dict[str, Any], result: dict[str, Any], worker: str) -> None:
        done(by_index[task["index"]], result)
        bar.update(1)

    import tempfile

    log_dir = Path(opts.out) / "certify-logs" if opts.out else Path(tempfile.mkdtemp())
    try:
        if opts.executor == "dask":
            assert opts.scheduler is not None
            runner.run_dask(tasks, matrix, opts.scheduler, log_dir, on_result)
        else:
            runner.run_local(tasks, matrix, opts.jobs, log_dir, on_result)
    finally:
        bar.close()


def _improve(
    path: Path, directory: Path, cert: dict[str, Any], run_dirs: list[Path]
) -> list[dict[str, Any]]:
    """Entries of the file made better by the shortest valid recorded path of each
    query (runs.jsonl of run_dirs, recorded against this version of the file): a
    feasible entry gets a shorter witness, an unknown one becomes feasible. Each
    path is validated again here; a valid path for an 'infeasible' query is a
    contradiction of its proof and an error."""
    from tunnelbench.bench.records import iter_records
    from tunnelbench.bench.scenario import load_scenario_variants
    from tunnelbench.geometry import validate_path

    variants = {sc.name: sc for sc in load_scenario_variants(path)}
    best: dict[str, tuple[float, dict[str, Any], Path]] = {}
    for run_dir in run_dirs:
        for rec in iter_records(Path(run_dir)):
            sc = variants.get(str(rec.get("scenario")))
            if rec.get("type") != "run" or sc is None or not rec.get("valid"):
                continue
            if rec.get("path") is None or str(rec.get("query")) not in {q.name for q in sc.queries}:
                continue
            if rec.get("scenario_sha256") != sc.sha256 and rec.get("problem_sha256") != (
                sc.problem_sha256(str(rec["query"]))
            ):
                continue
            key = entry_key(sc.name, str(rec["query"]))
            length = float((rec.get("metrics") or {}).get("length_m", math.inf))
            if length < best.get(key, (math.inf,))[0]:
                best[key] = (length, rec, Path(run_dir))
    changed = []
    for key, (length, rec, run_dir) in sorted(best.items()):
        entry = cert["entries"].get(key)
        if entry is None:
            continue
        sc = variants[entry["scenario"]]
        if entry["verdict"] == "infeasible":
            raise UserError(
                f"{path.name}: {entry['scenario']} {entry['query']}: certified infeasible "
                f"({entry['reason']}) but {rec['variant']} in {run_dir} recorded a valid path"
            )
        known = entry.get("best_known_m")
        if known is not None and length >= known - 1e-9:
            continue
        q = sc.query(entry["query"])
        poses = np.asarray(rec["path"], dtype=float)
        report = validate_path(sc.scene, poses, sc.metrics, q.start_pose, q.goal_pose)
        if not report.valid:
            continue
        job = _Job(path, directory, sc, q, key, entry)
        was = entry["verdict"]
        _finish(
            job,
            {"valid": True, "path": poses, "metrics": report.metrics, "time_s": rec.get("time_s")},
        )
        entry["reason"] = (
            f"the shortest valid path recorded, by {rec['variant']} "
            f"(run {rec.get('repeat')}, seed {rec.get('seed')}); "
            f"before: {was}" + (f", {known:.4f} m" if known is not None else "")
        )
        entry["_was"] = was
        changed.append(entry)
    return changed


def summary_lines(summary: CertifySummary) -> list[str]:
    c = summary.counts
    better = f"; {summary.improved} improved from recorded runs" if summary.improved else ""
    return [
        f"certify: {c['feasible']} feasible, {c['infeasible']} infeasible, {c['unknown']} unknown "
        f"({summary.skipped} kept from fresh certificates{better}) in {summary.wall_s:.1f} s",
        *(str(p) for p in summary.written),
    ]
