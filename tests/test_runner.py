"""The runner: matrix, seeds, records, crashes and kills, resume, replay.

Small matrices only (one query, fast planners, few repeats). Planners that
raise, abort, segfault or hang are registered by a throwaway plugin module
that only the `tunnelbench run` subprocesses import (--plugin), so that this
test session's registry never sees them.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from tunnelbench.bench import records, runner
from tunnelbench.bench.cli import main
from tunnelbench.bench.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
TUNNELBENCH = [sys.executable, "-m", "tunnelbench.bench.cli"]


def one_query(tmp_path: Path, source: str, extra: str = "", name: str | None = None) -> Path:
    """A copy of a bundled scenario that keeps its first query only, plus extra TOML."""
    text = (SCENARIOS / source).read_text()
    first = text.index("\n[[queries]]")
    second = text.find("\n[[queries]]", first + 1)
    body = text if second < 0 else text[:second]
    out = tmp_path / (name or source)
    out.write_text(body + "\n" + textwrap.dedent(extra))
    return out


def run_lines(directory: Path) -> list[dict]:
    return [r for r in records.iter_records(directory) if r["type"] == "run"]


def options(files: list[Path], out: Path, **kw) -> runner.RunOptions:
    return runner.RunOptions(
        scenarios=[str(f) for f in files], out=out, progress=False, report=False, **kw
    )


# ----- seeds and the matrix -----------------------------------------------------
def test_run_seed_is_stable_and_in_range():
    key = ("paper-obstacles", "S1->G", "grid-astar", 3)
    seed = runner.run_seed(0, key)
    assert seed == runner.run_seed(0, list(key))
    assert 0 <= seed < 2**31
    others = {
        runner.run_seed(1, key),
        runner.run_seed(0, (*key[:3], 4)),
        runner.run_seed(0, ("paper-obstacles", "S1->G", "hybrid-astar", 3)),
        runner.run_seed(0, ("paper-obstacles", "S2->G", "grid-astar", 3)),
    }
    assert seed not in others and len(others) == 4
    # the same in a fresh interpreter: no salted hash() anywhere
    code = (
        "from tunnelbench.bench.runner import run_seed; "
        "print(run_seed(0, ('paper-obstacles', 'S1->G', 'grid-astar', 3)))"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert int(out.stdout) == seed


VARIANTS = """
[run]
repeats = 3

[[variants]]
label = "grid-coarse"
planner = "grid-astar"
params = { budget_s = 4.0 }

[[variants]]
label = "hybrid-variant"
planner = "hybrid-astar"
"""


def test_matrix_variants_repeats_order_and_seeds(tmp_path):
    path = one_query(tmp_path, "paper-obstacle-free.toml", VARIANTS)
    # --planners runs exactly what it names: planners, or variants by their label
    exact = runner.build_matrix([path], planners=["grid-astar", "hybrid-variant"], repeats=1)
    assert [t["variant"] for t in exact.tasks] == ["grid-astar", "hybrid-variant"]
    assert exact.tasks[1]["planner"] == "hybrid-astar"
    m = runner.build_matrix(
        [path], planners=["grid-astar", "ompl-rrtconnect"], master_seed=7, with_variants=True
    )
    # with_variants: planners under their own names, then declared variants of theirs
    labels = ["grid-astar", "ompl-rrtconnect", "grid-coarse"]
    assert len(m.tasks) == 3 * len(labels)  # [run].repeats = 3, one query
    assert Counter(t["variant"] for t in m.tasks) == dict.fromkeys(labels, 3)
    # repeat-major, every variant once per repeat, order rotated between repeats
    blocks = [m.tasks[i : i + 3] for i in range(0, 9, 3)]
    for r, block in enumerate(blocks):
        assert {t["repeat"] for t in block} == {r}
        assert sorted(t["variant"] for t in block) == sorted(labels)
    assert len({tuple(t["variant"] for t in b) for b in blocks}) == 3
    coarse = next(t for t in m.tasks if t["variant"] == "grid-coarse")
    assert coarse["budget_s"] == 4.0 and coarse["params"] == {}
    assert all(t["fresh"] == (t["planner"] == "ompl-rrtconnect") for t in m.tasks)
    for t in m.tasks:
        assert t["seed"] == runner.run_seed(7, t["key"])
    # a run's seed does not depend on the rest of the matrix
    sub = runner.build_matrix([path], planners=["grid-astar"], repeats=1, master_seed=7)
    assert sub.tasks[0]["seed"] == next(
        t["seed"] for t in m.tasks if t["variant"] == "grid-astar" and t["repeat"] == 0
    )
    # --repeats beats [run].repeats; --budget-s beats every budget
    m2 = runner.build_matrix([path], planners=["grid-astar"], repeats=2, budget_s=0.5)
    assert len(m2.tasks) == 2 and {t["budget_s"] for t in m2.tasks} == {0.5}
    assert m.warmup is not None and m.warmup["planner"] == "grid-astar"
    assert not m.warmup["fresh"]


def test_matrix_default_planners_and_errors(tmp_path):
    path = one_query(tmp_path, "paper-obstacle-free.toml", '[run]\nplanners = ["grid-astar"]\n')
    m = runner.build_matrix([path], repeats=1)
    assert [t["variant"] for t in m.tasks] == ["grid-astar"]
    bad = one_query(
        tmp_path, "paper-obstacle-free.toml", '[run]\nplanners = ["grid-astr"]\n', "b.toml"
    )
    with pytest.raises(runner.UserError, match=r"run\.planners: unknown planner 'grid-astr'"):
        runner.build_matrix([bad])
    with pytest.raises(
        runner.UserError, match=r"unknown planner or variant 'grid-astr'.*did you mean 'grid-astar'"
    ):
        runner.build_matrix([path], planners=runner.parse_planners("grid-astar,grid-astr"))
    with pytest.raises(runner.UserError, match="did you mean 'grid-coarse'"):
        runner.build_matrix(
            [one_query(tmp_path, "paper-obstacle-free.toml", VARIANTS, "v.toml")],
            planners=["grid-corse"],
        )
    with pytest.raises(runner.UserError, match="--with-variants goes with --planners"):
        runner.run(options([path], tmp_path / "o", with_variants=True))


# ----- a real sweep, its records and resume ----------------------------------------
def test_run_records_header_resume_and_refusal(tmp_path, capsys):
    path = one_query(tmp_path, "paper-obstacle-free.toml")
    out = tmp_path / "out"
    opts = options([path], out, planners="weighted-astar,hybrid-astar", repeats=2, seed=3)
    summary = runner.run(opts)
    assert summary.matrix_size == 4 and summary.skipped == 0
    assert summary.counts == {"solved": 4, "failed": 0, "crashed": 0}
    headers, runs = records.read_runs(out)
    assert len(headers) == 1 and len(runs) == 4
    h = headers[0]
    assert h["master_seed"] == 3 and h["machine"]["cores"] == os.cpu_count()
    assert "commit" in h["git"] and h["format"] == records.FORMAT
    # named portably: tmp_path lies outside the working directory, so by name
    assert h["scenario_sha256"] == {records.portable_path(path): load_scenario(path).sha256}
    assert h["scenario_sha256"] == {path.name: load_scenario(path).sha256}
    for rec in runs:
        assert list(rec) == list(records.RUN_KEYS)
        assert rec["status"] == "solved" and rec["valid"] is True
        assert rec["seed"] == runner.run_seed(3, records.run_key(rec))
        assert rec["metrics"]["length_m"] > 0 and "expansions" in rec["stats"]
        assert np.asarray(rec["path"]).shape[1] == 3
        assert rec["worker"].startswith("local-") and rec["time_s"] > 0
    # deterministic planners: the repeats agree
    by_variant = {}
    for rec in runs:
        by_variant.setdefault(rec["variant"], []).append(rec["path"])
    assert all(a == b for a, b in by_variant.values())

    # without --resume an existing runs.jsonl is refused: one line, exit 2
    argv = ["run", str(path), "--planners", "weighted-astar", "--repeats", "2", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume" in err[0]

    # --resume with one more repeat runs only the new ones
    more = options(
        [path], out, planners="weighted-astar,hybrid-astar", repeats=3, seed=3, resume=True
    )
    summary = runner.run(more)
    assert summary.skipped == 4 and sum(summary.counts.values()) == 2
    keys = [records.run_key(r) for r in run_lines(out)]
    assert len(keys) == 6 == len(set(keys))
    assert len(records.read_runs(out)[0]) == 2  # a header per invocation

    # resuming with another master seed would mix seeds: refused
    other = options([path], out, planners="weighted-astar", repeats=3, seed=4, resume=True)
    with pytest.raises(runner.UserError, match="differs in seed"):
        runner.run(other)


# ----- crashes, aborts, segfaults, hangs; pinning and BLAS threads ----------------
PLUGIN = '''
import ctypes
import json
import os
import time

from tunnelbench.planners.base import Planner, PlanResult, Status, register


class _Test(Planner):
    """A throwaway planner of the runner's tests."""

    default_budget_s = 0.5


class Raise(_Test):
    def plan(self, problem):
        raise RuntimeError("planner bug\\non two lines")


class Abort(_Test):
    def plan(self, problem):
        os.abort()


class Segv(_Test):
    def plan(self, problem):
        ctypes.string_at(0)


class Hang(_Test):
    def plan(self, problem):
        while True:
            time.sleep(0.05)


class Hog(_Test):
    def plan(self, problem):
        block = bytearray(600 * 2**20)  # 600 MB, above the test's --memory-mb 500
        return PlanResult(Status.FAILED, None, {"held": len(block)}, "allocated")


class Probe(_Test):
    def plan(self, problem):
        stats = {
            "cores": sorted(os.sched_getaffinity(0)),
            "blas": [os.environ.get(v) for v in
                     ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")],
            "pid": os.getpid(),
        }
        return PlanResult(Status.FAILED, None, stats, "probe")


for cls in (Raise, Abort, Segv, Hang, Hog, Probe):
    name = "test-" + cls.__name__.lower()
    register(name)(cls)
    fresh = type(cls.__name__ + "Fresh", (cls,), {"deterministic": False})
    register(name + "-fresh")(fresh)
'''


def _plugin_env(tmp_path: Path) -> dict[str, str]:
    (tmp_path / "tb_runner_test_planners.py").write_text(PLUGIN)
    paths = [str(tmp_path), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


def test_crashes_and_hangs_become_records(tmp_path):
    path = one_query(tmp_path, "paper-obstacle-free.toml")
    out = tmp_path / "out"
    names = ["raise", "abort", "segv", "hang", "hog", "probe"]
    planners = [f"test-{n}{s}" for n in names for s in ("", "-fresh")] + ["weighted-astar"]
    cmd = [*TUNNELBENCH, "run", str(path), "--planners", ",".join(planners), "--repeats", "1"]
    cmd += ["--out", str(out), "--plugin", "tb_runner_test_planners", "--memory-mb", "500"]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_plugin_env(tmp_path))
    wall = time.monotonic() - t0
    assert proc.returncode == 0, proc.stderr
    runs = {r["variant"]: r for r in run_lines(out)}
    assert sorted(runs) == sorted(planners)
    for s in ("", "-fresh"):
        rec = runs[f"test-raise{s}"]
        assert rec["status"] == "crashed" and rec["valid"] is False
        assert rec["message"] == "RuntimeError('planner bug\\non two lines')"
        assert runs[f"test-abort{s}"]["status"] == "crashed"
        assert runs[f"test-abort{s}"]["message"] == f"worker died with signal {signal.SIGABRT}"
        assert runs[f"test-segv{s}"]["status"] == "crashed"
        assert runs[f"test-segv{s}"]["message"] == f"worker died with signal {signal.SIGSEGV}"
        hang = runs[f"test-hang{s}"]
        assert hang["status"] == "timeout" and "hard deadline of 6 s" in hang["message"]
        assert 6.0 <= hang["time_s"] < 6.0 + runner.BACKSTOP_S + 1
        # the memory limit holds: the 600 MB allocation fails and is a crash record
        hog = runs[f"test-hog{s}"]
        assert hog["status"] == "crashed" and hog["message"].startswith("MemoryError")
        probe = runs[f"test-probe{s}"]
        assert probe["status"] == "failed"
        assert 10 < probe["max_rss_mb"] < 500  # the peak of the process that ran it
        assert len(probe["stats"]["cores"]) == 1  # pinned to one core
        assert probe["stats"]["blas"] == ["1", "1", "1"]
    # a seeded (fresh) run plans in its own process, a deterministic one in the worker
    assert runs["test-probe-fresh"]["stats"]["pid"] == int(
        runs["test-probe-fresh"]["worker"].rsplit("pid", 1)[1]
    )
    assert runs["weighted-astar"]["status"] == "solved"  # the sweep went on to the end
    assert "solved=1" in proc.stderr and "crashed=8" in proc.stderr  # the progress bar
    header = json.loads((out / "runs.jsonl").read_text().splitlines()[0])
    assert header["options"]["memory_limit_mb"] == 500
    assert wall < 60
    logs = sorted((out / runner.LOG_DIR).glob("*.log"))
    assert logs and "RuntimeError: planner bug" in "".join(p.read_text() for p in logs)


# ----- kill -9 of the driver, then --resume ----------------------------------------
def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state != "Z"


def test_kill_driver_then_resume_loses_and_duplicates_nothing(tmp_path):
    path = one_query(tmp_path, "paper-obstacle-free.toml")
    out = tmp_path / "out"
    cmd = [*TUNNELBENCH, "run", str(path), "--planners", "weighted-astar,hybrid-astar"]
    cmd += ["--repeats", "15", "--jobs", "2", "--out", str(out)]
    total = 30
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len(run_lines(out)) < 5:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    before = run_lines(out)
    assert 5 <= len(before) < total
    # the orphaned workers leave by themselves
    pids = {int(r["worker"].rsplit("pid", 1)[1]) for r in before}
    t0 = time.monotonic()
    while any(_alive(p) for p in pids) and time.monotonic() - t0 < 20:
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids)

    resume = subprocess.run([*cmd, "--resume"], capture_output=True, text=True)
    assert resume.returncode == 0, resume.stderr
    keys = Counter(records.run_key(r) for r in run_lines(out))
    assert len(keys) == total  # nothing lost
    assert set(keys.values()) == {1}  # nothing duplicated
    matrix = runner.build_matrix([path], ["weighted-astar", "hybrid-astar"], repeats=15)
    assert set(keys) == {runner.task_key(t) for t in matrix.tasks}
    assert all(r["status"] == "solved" for r in run_lines(out))


# ----- replay -----------------------------------------------------------------------
RAW_RRTC = """
[[variants]]
label = "rrtconnect-raw"
planner = "ompl-rrtconnect"
params = { simplify = false }
"""


def test_replay_gives_the_same_path(tmp_path, capsys):
    path = one_query(tmp_path, "paper-obstacles.toml", RAW_RRTC)
    out = tmp_path / "out"
    # the variant is named by its label: it runs alone, without ompl-rrtconnect itself
    opts = options([path], out, planners="weighted-astar,rrtconnect-raw", repeats=2)
    runner.run(opts)
    runs = run_lines(out)
    raw = [r for r in runs if r["variant"] == "rrtconnect-raw"]
    wa = [r for r in runs if r["variant"] == "weighted-astar"]
    assert len(raw) == 2 and len(wa) == 2 and len(runs) == 4
    assert all(r["status"] == "solved" for r in raw + wa)
    # every seeded run took its own seed, and different seeds gave different paths
    assert all(r["stats"]["seeded"] is True for r in runs if r["planner"] == "ompl-rrtconnect")
    assert raw[0]["seed"] != raw[1]["seed"] and raw[0]["path"] != raw[1]["path"]
    # the records name the file by name only (it lies outside the working directory),
    # and the bundled file of that name differs: replay needs to be told where it is
    assert {r["scenario_file"] for r in runs} == {path.name}
    with pytest.raises(runner.UserError, match="changed since"):
        runner.replay(raw[0])
    for rec in [*raw, wa[0]]:
        again = runner.replay(rec, scenario_files=[path])
        assert again["status"] == rec["status"]
        assert again["path"] == rec["path"]  # exactly, float for float
        assert again["metrics"]["length_m"] == rec["metrics"]["length_m"]
    # the CLI form
    index = runs.index(raw[1])
    replay_argv = ["run", str(path), "--replay", str(out / "runs.jsonl")]
    assert main([*replay_argv, "--index", str(index)]) == 0
    assert "same path: yes" in capsys.readouterr().out
    assert main([*replay_argv, "--index", "99"]) == 2


def test_dask_executor_without_dask_is_one_line(tmp_path, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "distributed" else real(name, *a),
    )
    argv = ["run", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:8786"]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install" in err[0]
    assert not (tmp_path / "out").exists()  # nothing written
