"""The tunnelbench command line.

Every user error becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tunnelbench.bench.errors import UserError


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UserError(f"{self.prog}: {message}")


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _print_table(metrics: dict[str, Any]) -> None:
    from tabulate import tabulate

    print(tabulate([(k, _fmt(v)) for k, v in metrics.items()], headers=["metric", "value"]))


# ----- check ------------------------------------------------------------------
def cmd_check(args: argparse.Namespace) -> int:
    from tunnelbench.bench.scenario import ScenarioError, load_scenario

    status = 0
    for name in args.files:
        try:
            sc = load_scenario(name)
        except ScenarioError as exc:
            for line in exc.problems:
                print(line, file=sys.stderr)
            status = 2
        else:
            print(f"{Path(name).name}: ok ({len(sc.queries)} queries){_certificate_note(sc)}")
    return status


def _certificate_note(sc: object) -> str:
    """'; certificate stale (N entries)' when the file's NAME.ref/ certificate was made
    for another version of it (tunnelbench certify makes it again)."""
    from tunnelbench.bench.certify import stale_entries

    stale = stale_entries(sc.path)
    if not stale:
        return ""
    entries = "entry" if stale == 1 else "entries"
    return f"; certificate stale ({stale} {entries}: run tunnelbench certify)"


# ----- evaluate ---------------------------------------------------------------
def cmd_evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    from tunnelbench.bench.pathio import read_path_csv
    from tunnelbench.bench.scenario import load_scenario
    from tunnelbench.geometry import validate_path

    sc = load_scenario(args.scenario)
    path = read_path_csv(args.path)
    query = sc.query(args.query) if args.query else None
    report = validate_path(
        sc.scene,
        path,
        sc.metrics,
        start=query.start_pose if query else None,
        goal=query.goal_pose if query else None,
    )
    verdicts = ("collision_free", "certified", "drivable", "goal_reached")
    metrics = {"valid": report.valid, **{k: report.metrics[k] for k in verdicts}}
    metrics["goal_reached"] = "n/a (no --query)" if query is None else report.goal_reached
    metrics["problems"] = "; ".join(report.problems)
    metrics |= {k: v for k, v in report.metrics.items() if k not in metrics}
    if args.per_pose:
        import csv

        risk = sc.scene.risk(path)
        collides = sc.scene.collides(path)
        clearance = sc.scene.clearance(path)
        out = Path(args.per_pose)
        out.parent.mkdir(parents=True, exist_ok=True)
        with out.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["x", "y", "theta", "risk", "collides", "clearance_m"])
            for p, r, c, d in zip(path, risk, collides, clearance, strict=True):
                w.writerow([*(repr(float(v)) for v in p), repr(float(r)), bool(c), repr(float(d))])
    if args.json:
        print(
            json.dumps(
                {k: (v.item() if isinstance(v, np.generic) else v) for k, v in metrics.items()}
            )
        )
    else:
        _print_table(metrics)
    return 0


# ----- study ------------------------------------------------------------------
def cmd_study_predictor(args: argparse.Namespace) -> int:
    from tunnelbench.bench.scenario import load_scenario
    from tunnelbench.bench.study import predictor_study, write_predictor_study

    sc = load_scenario(args.scenario)
    if args.poses < 10:
        raise UserError(f"--poses must be at least 10 (got {args.poses})")
    result = predictor_study(sc, n_poses=args.poses, seed=args.seed)
    out = Path(args.out) if args.out else Path("reports") / "predictor" / sc.name
    md = write_predictor_study(result, out)
    print(md.read_text())
    return 0


# ----- plan and list ----------------------------------------------------------
def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """--set key=value pairs; values are read as TOML literals, else as strings."""
    import tomllib

    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UserError(f"--set: expected key=value (got {item!r})")
        try:
            out[key] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = text
    return out


def cmd_plan(args: argparse.Namespace) -> int:
    from tunnelbench.bench.execute import planner_budget, planner_settings, run_once, warm_up
    from tunnelbench.bench.pathio import write_path_csv
    from tunnelbench.bench.scenario import load_scenario

    sc = load_scenario(args.scenario)
    query = sc.query(args.query)
    overrides = parse_set(args.set)
    params, budget = planner_settings(sc, args.planner, overrides, query)
    rule = planner_budget(sc, args.planner, overrides, query).rule
    if args.budget_s is not None:
        if not args.budget_s > 0:
            raise UserError(f"--budget-s must be > 0 (got {args.budget_s})")
        budget, rule = args.budget_s, f"{args.budget_s:g} s (--budget-s)"
    warm_up(sc)  # the run's time is the planner's, not the first use of the models
    rec = run_once(sc, query, args.planner, params, budget, args.seed)
    if args.out and rec["path"] is not None:
        write_path_csv(args.out, rec["path"])
    flat = {
        "scenario": sc.name,
        "query": query.name,
        "planner": args.planner,
        "seed": args.seed,
        "budget_s": budget,
        "budget_rule": rule,
        "status": rec["status"],
        "valid": rec["valid"],
        "motion_class": rec["motion_class"],
        **{k: rec[k] for k in ("collides", "not_drivable", "goal_missed")},
        "time_s": rec["time_s"],
        "cpu_s": rec["cpu_s"],
        **rec["metrics"],
        **{k: v for k, v in rec["stats"].items() if k not in rec["metrics"]},
        "message": rec["message"],
    }
    if args.json:
        print(json.dumps(flat))
    else:
        _print_table(flat)
    return 0


def describe_planner(name: str) -> str:
    """A planner's documentation, its parameters with their defaults, its budget."""
    import dataclasses
    import inspect

    from tunnelbench.planners.base import available, make, planner_class, suggest

    known = available()
    if name not in known:
        raise UserError(f"list: unknown planner {name!r}{suggest(name, known)}")
    cls = planner_class(name)
    planner = make(name)
    lines = [f"{name} ({cls.__module__}.{cls.__name__})", ""]
    lines += [inspect.cleandoc(cls.__doc__ or "(no docstring)"), ""]
    for base in cls.Params.__mro__[:-1]:  # the written docstrings, not the generated ones
        params_doc = inspect.cleandoc(base.__doc__ or "")
        if params_doc and not params_doc.startswith(f"{base.__name__}("):
            lines += [params_doc, ""]
    lines.append("Parameters (--set key=value, or [planners.NAME] in a scenario):")
    for field in dataclasses.fields(cls.Params):
        lines.append(f"  {field.name} = {getattr(planner.params, field.name)!r}")
    lines.append(f"default budget: {cls.default_budget_s:g} s per run")
    lines.append(
        "  a scenario's [planners.NAME] table may set budget_s (seconds), or budget_s_min and "
        "budget_s_per_m:"
    )
    lines.append(
        "  budget = budget_s_min + budget_s_per_m x route length (m), the query's route along "
        "the drift axes"
    )
    lines.append("  (the straight line when no chain of axes joins start and goal)")
    lines.append(f"motion class (default parameters): {planner.motion_class()}")
    lines.append(f"deterministic: {'yes' if cls.deterministic else 'no (seeded)'}")
    return "\n".join(lines)


def cmd_list(args: argparse.Namespace) -> int:
    from tunnelbench.bench.scenario import ScenarioError, bundled_scenarios, load_scenario
    from tunnelbench.planners.base import available, planner_class

    if args.planner:
        print(describe_planner(args.planner))
        return 0
    print("Planners:")
    for name in available():
        print(f"  {name:<22} {planner_class(name).summary()}")
    print("Scenarios:")
    for path in bundled_scenarios():
        try:
            sc = load_scenario(path)
        except ScenarioError as exc:
            print(f"  {path.name}: cannot load ({exc.problems[0]})")
            continue
        print(f"  {path.name:<28} {', '.join(q.name for q in sc.queries)}")
    return 0


# ----- run --------------------------------------------------------------------
def cmd_run(args: argparse.Namespace) -> int:
    from tunnelbench.bench import runner

    if args.replay is not None:
        return _replay(args)
    if args.index is not None:
        raise UserError("--index goes with --replay DIR/runs.jsonl")
    opts = runner.RunOptions(
        scenarios=list(args.scenarios),
        planners=args.planners,
        with_variants=args.with_variants,
        repeats=args.repeats,
        jobs=args.jobs,
        seed=args.seed,
        budget_s=args.budget_s,
        memory_mb=args.memory_mb,
        out=Path(args.out),
        resume=args.resume,
        executor=args.executor,
        scheduler=args.scheduler,
        plugins=list(args.plugin),
        argv=list(sys.argv),
    )
    summary = runner.run(opts)
    c = summary.counts
    new = sum(c.values())
    print(
        f"{new} runs in {summary.wall_s:.1f} s (solved {c['solved']}, failed {c['failed']}, "
        f"crashed {c['crashed']}); {summary.skipped} of {summary.matrix_size} were recorded "
        "already"
    )
    print(f"records: {summary.out / 'runs.jsonl'}")
    print(f"worker logs: {summary.out / runner.LOG_DIR}")
    print(summary.report)
    return 0


def _replay(args: argparse.Namespace) -> int:
    import numpy as np

    from tunnelbench.bench import runner

    if args.index is None:
        raise UserError("--replay needs --index K (the K-th run record, from 0)")
    runner.import_plugins(args.plugin)
    record = runner.read_run_record(Path(args.replay), args.index)
    given = [Path(f) for f in args.scenarios]  # where else to look for the recorded file
    result = runner.replay(record, plugins=args.plugin, scenario_files=given)
    old, new = record.get("path"), result["path"]
    if old is None or new is None:
        same = old is None and new is None
        diff = 0.0 if same else float("inf")
    else:
        a, b = np.asarray(old, dtype=float), np.asarray(new, dtype=float)
        same = a.shape == b.shape and bool(np.array_equal(a, b))
        diff = float(np.abs(a - b).max()) if a.shape == b.shape else float("inf")
    key = ", ".join(str(record[k]) for k in ("scenario", "query", "variant", "repeat"))
    print(f"replayed run {args.index} ({key}; seed {record['seed']})")
    print(f"  recorded: {record['status']}, {_fmt(record.get('time_s'))} s")
    print(f"  replayed: {result['status']}, {_fmt(result.get('time_s'))} s")
    print(f"  same path: {'yes' if same else f'no (max difference {diff:.6g})'}")
    return 0


# ----- generate ---------------------------------------------------------------
def cmd_generate(args: argparse.Namespace) -> int:
    import time

    from tunnelbench.bench.generate import generate

    t0 = time.perf_counter()
    certify_with = None
    if args.certify or args.feasible_only:
        from tunnelbench.bench.certify import CertifyOptions

        certify_with = CertifyOptions(
            budget_s=args.budget_s,
            jobs=args.jobs,
            executor=args.executor,
            scheduler=args.scheduler,
            planner=args.planner,
        )
    summary = generate(
        args.kind,
        args.count,
        args.seed,
        Path(args.out),
        parse_set(args.set),
        certify_with=certify_with,
        feasible_only=args.feasible_only,
        tries=args.tries,
    )
    for line in summary.skipped:
        print(f"generate: {line}", file=sys.stderr)
    print(
        f"wrote {len(summary.files)} of {args.count} {args.kind} scenario files "
        f"({summary.queries} queries) to {args.out} in {time.perf_counter() - t0:.1f} s"
    )
    if summary.verdicts:
        counts = ", ".join(f"{n} {v}" for v, n in sorted(summary.verdicts.items()))
        print(f"certified: {counts}")
    if args.feasible_only:
        print(
            f"--feasible-only: {summary.redrawn} queries drawn again, "
            f"{len(summary.dropped)} dropped after {args.tries} tries"
        )
        for line in summary.dropped:
            print(f"generate: dropped {line}", file=sys.stderr)
    return 0


# ----- report -----------------------------------------------------------------
def cmd_report(args: argparse.Namespace) -> int:
    from tunnelbench.bench.report import render_report

    files = [Path(f) for f in args.scenario]
    written = render_report(Path(args.dir), files or None, predictor_poses=args.predictor_poses)
    for path in written.values():
        print(path)
    return 0


# ----- certify -----------------------------------------------------------------
def cmd_certify(args: argparse.Namespace) -> int:
    from tunnelbench.bench.certify import CertifyOptions, certify, summary_lines

    opts = CertifyOptions(
        files=list(args.files),
        budget_s=args.budget_s,
        out=Path(args.out) if args.out else None,
        jobs=args.jobs,
        executor=args.executor,
        scheduler=args.scheduler,
        planner=args.planner,
        params=parse_set(args.set),
        force=args.force,
        from_runs=[Path(d) for d in args.from_runs],
    )
    for line in summary_lines(certify(opts)):
        print(line)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="tunnelbench", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    c = sub.add_parser("check", help="validate scenario files without running anything")
    c.add_argument("files", nargs="+", metavar="FILE")
    c.set_defaults(func=cmd_check)

    e = sub.add_parser("evaluate", help="metrics and exact validation of a path CSV")
    e.add_argument("scenario", metavar="SCENARIO")
    e.add_argument("path", metavar="PATH.csv")
    e.add_argument("--query", help="query whose start and goal the path should join")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.add_argument("--per-pose", metavar="OUT.csv", help="write risk/collision/clearance per pose")
    e.set_defaults(func=cmd_evaluate)

    pl = sub.add_parser("plan", help="plan one query with one planner")
    pl.add_argument("scenario", metavar="SCENARIO")
    pl.add_argument("--query", required=True)
    pl.add_argument("--planner", required=True)
    pl.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--budget-s", type=float, default=None, help="time budget (s)")
    pl.add_argument("--out", metavar="PATH.csv", help="write the path as x,y,theta")
    pl.add_argument("--json", action="store_true", help="print one JSON object")
    pl.set_defaults(func=cmd_plan)

    ls = sub.add_parser("list", help="registered planners and bundled scenarios")
    ls.add_argument(
        "planner", nargs="?", metavar="PLANNER", help="describe one planner: its parameters"
    )
    ls.set_defaults(func=cmd_list)

    r = sub.add_parser("run", help="run the benchmark matrix and record every run")
    r.add_argument(
        "scenarios",
        nargs="*",
        metavar="SCENARIO",
        help="default: all bundled; with --replay: where to look for the recorded file",
    )
    r.add_argument(
        "--planners",
        metavar="A,B,...",
        help="exactly these planners and variant labels (default: every planner and variant)",
    )
    r.add_argument(
        "--with-variants",
        action="store_true",
        help="with --planners: add the scenarios' [[variants]] of the planners named",
    )
    r.add_argument("--repeats", type=int, help="default: the scenario's run.repeats, else 10")
    r.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    r.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    r.add_argument("--budget-s", type=float, default=None, help="time budget of every run")
    r.add_argument(
        "--memory-mb",
        type=float,
        default=4096.0,
        help="address-space limit of each worker process in MB (default 4096; 0: none)",
    )
    r.add_argument("--out", default="reports/latest", metavar="DIR")
    r.add_argument("--resume", action="store_true", help="skip the runs DIR already holds")
    r.add_argument("--executor", choices=["local", "dask"], default="local")
    r.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (--executor dask)")
    r.add_argument(
        "--plugin", action="append", default=[], metavar="MODULE", help="module with planners"
    )
    r.add_argument("--replay", metavar="DIR/runs.jsonl", help="run one recorded run again")
    r.add_argument("--index", type=int, help="with --replay: the run record number, from 0")
    r.set_defaults(func=cmd_run)

    rp = sub.add_parser("report", help="re-render DIR's tables, figures and logs from its runs")
    rp.add_argument("dir", metavar="DIR", help="a directory holding runs.jsonl")
    rp.add_argument(
        "--scenario", action="append", default=[], metavar="FILE", help="where to look for files"
    )
    rp.add_argument("--predictor-poses", type=int, default=2000, help="0 skips the study")
    rp.set_defaults(func=cmd_report)

    from tunnelbench.bench.generate import KINDS

    g = sub.add_parser("generate", help="write random scenario files (drifts or networks)")
    g.add_argument("kind", choices=KINDS)
    g.add_argument("--count", type=int, required=True, metavar="N", help="files to write")
    g.add_argument("--seed", type=int, required=True, metavar="S", help="master seed (>= 0)")
    g.add_argument("--out", required=True, metavar="DIR")
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a distribution parameter (docs/generator.md)",
    )
    g.add_argument("--certify", action="store_true", help="certify every query (DIR/NAME.ref/)")
    g.add_argument(
        "--feasible-only",
        action="store_true",
        help="draw a query again until it is certified feasible (implies --certify)",
    )
    g.add_argument("--tries", type=int, default=3, help="redraws per query (--feasible-only)")
    g.add_argument("--budget-s", type=float, default=60.0, help="the reference's time per query")
    g.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    g.add_argument("--executor", choices=["local", "dask"], default="local")
    g.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (--executor dask)")
    g.add_argument("--planner", default="lattice-tracked", help="the reference planner")
    g.set_defaults(func=cmd_generate)

    ce = sub.add_parser(
        "certify", help="a verdict, a witness and a lower bound for every query of FILE..."
    )
    ce.add_argument("files", nargs="*", metavar="FILE", help="default: all bundled")
    ce.add_argument(
        "--budget-s", type=float, default=60.0, help="the reference's time per query (default 60)"
    )
    ce.add_argument("--out", metavar="DIR", help="where NAME.ref/ goes (default: beside FILE)")
    ce.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ce.add_argument("--executor", choices=["local", "dask"], default="local")
    ce.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (--executor dask)")
    ce.add_argument("--planner", default="lattice-tracked", help="the reference planner")
    ce.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ce.add_argument("--force", action="store_true", help="certify fresh entries again too")
    ce.add_argument(
        "--from-runs",
        action="append",
        default=[],
        metavar="DIR",
        help="lower best-known costs with the shortest valid paths of DIR/runs.jsonl",
    )
    ce.set_defaults(func=cmd_certify)

    s = sub.add_parser("study", help="studies of the collision models")
    ss = s.add_subparsers(dest="study", required=True, parser_class=_Parser)
    sp = ss.add_parser("predictor", help="the predictor (risk > T) against exact collision")
    sp.add_argument("scenario", metavar="SCENARIO")
    sp.add_argument("--poses", type=int, default=20000, help="poses near walls and obstacles")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--out", metavar="DIR", help="default reports/predictor/<scenario>")
    sp.set_defaults(func=cmd_study_predictor)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except UserError as exc:
        for line in str(exc).splitlines() or ["error"]:
            print(line, file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tunnelbench: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `tunnelbench list pf-astar | head`: the reader has gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
