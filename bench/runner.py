"""`tunnelbench run`: the benchmark matrix, its seeds, its workers, its records.

The matrix is scenarios (sweeps expanded) x queries x planner variants x
repeats. Every run is a Task: a plain dict that names the scenario by file and
name and carries the planner, its parameters, its budget and its seed, so that
a worker on this machine or on a Dask cluster can execute it, and so that one
recorded run can be replayed alone. A task holds the file twice: scenario_path,
where workers load it, and scenario_file, how the record names it
(records.portable_path: relative to the working directory, or by name); the
record keeps only records.TASK_FIELDS, so no absolute path reaches it.

Seeds. One master seed feeds numpy's SeedSequence; a run's seed is drawn from
SeedSequence(master, spawn_key=words of its key), the key being (scenario,
query, variant, repeat) and the words the first 8 bytes of the sha256 of each
name (never Python's salted hash()). A run's seed therefore does not depend on
the rest of the matrix, on the order of the runs, on --resume or on --jobs.

Workers. Local runs go to one worker process per job slot (bench/worker.py),
pinned to a core, BLAS threads set to 1, its output in DIR/worker-logs/. A
worker loads every scenario once and plans one unrecorded warm-up run.
Deterministic planners run inside the worker; any other planner runs in a
child that the worker forks for that run alone (OMPL's generator takes a seed
once per process). The clock of the hard deadline (2 x budget + 5 s) starts
when the worker says the run has started, so start-up never counts against
a run. A run past its deadline is killed (status 'timeout'); a planner that
raises becomes 'crashed' with the exception's repr; a process that dies
becomes 'crashed' with 'worker died with signal N'. The worker is replaced and
the sweep goes on.

Order. Repeat-major, then scenario and query, with the order of the planner
variants rotated from one (query, repeat) to the next, so that slow drift of
the machine hits every planner alike.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from tunnelbench.bench import records
from tunnelbench.bench.errors import UserError, suggest
from tunnelbench.bench.worker import (
    BLAS_VARS,
    HARD_SLACK_S,
    hard_deadline_s,
    one_line,
    outcome,
    timeout_outcome,
)
from tunnelbench.planners.status import Status

DEFAULT_REPEATS = 10
DEFAULT_JOBS = 2
DEFAULT_MEMORY_MB = 4096.0  # address-space cap of each worker process (RLIMIT_AS)
DEFAULT_OUT = Path("reports") / "latest"
LOG_DIR = "worker-logs"
STARTUP_TIMEOUT_S = 180.0  # import, scenario loading and warm-up of one worker
BACKSTOP_S = 10.0  # extra time the driver gives a worker that polices a forked run
WARMUP_BUDGET_S = 1.0
DASK_CONNECT_TIMEOUT_S = 20
Task = dict[str, Any]
Outcome = dict[str, Any]
OnResult = Callable[[Task, Outcome, str], None]


# ----- seeds ------------------------------------------------------------------
def _word(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "big")


def run_seed(master_seed: int, key: Sequence[Any]) -> int:
    """The seed of the run with this key: an int in [0, 2**31), stable across processes."""
    import numpy as np

    scenario, query, variant, repeat = key
    spawn_key = (_word(scenario), _word(query), _word(variant), int(repeat))
    state = np.random.SeedSequence(int(master_seed), spawn_key=spawn_key).generate_state(
        1, dtype=np.uint32
    )
    return int(state[0] >> 1)


# ----- the matrix -------------------------------------------------------------
@dataclass(frozen=True)
class Variant:
    """A planner under a label with its parameters; its budget is per query.

    overrides: the variant's own params as declared (budget keys included), for
    execute.planner_budget; budget_s: --budget-s, which beats every rule.
    """

    label: str
    planner: str
    params: dict[str, Any]
    overrides: dict[str, Any] = field(default_factory=dict)
    budget_s: float | None = None

    def budget(self, sc: Any, query: Any) -> Any:
        """execute.Budget of this variant on one query of sc."""
        from tunnelbench.bench.execute import Budget, planner_budget

        if self.budget_s is not None:
            return Budget(float(self.budget_s), f"{self.budget_s:g} s (--budget-s)")
        return planner_budget(sc, self.planner, self.overrides, query)


@dataclass
class Matrix:
    tasks: list[Task]
    scenario_files: list[Path]
    sha256: dict[str, str]  # scenario file -> sha256
    warmup: Task | None
    plugins: list[str] = field(default_factory=list)
    memory_mb: float = 0.0


def scenario_files(names: Sequence[str]) -> list[Path]:
    """Paths of the scenarios given (a path or a bundled name); all bundled ones by default."""
    from tunnelbench.bench.scenario import bundled_scenarios

    bundled = bundled_scenarios()
    if not names:
        return bundled
    by_stem = {p.stem: p for p in bundled}
    out: list[Path] = []
    for name in names:
        path = Path(name)
        if path.is_file():
            path = path.resolve()
        elif name.removesuffix(".toml") in by_stem:
            path = by_stem[name.removesuffix(".toml")]
        else:
            raise UserError(f"{name}: no such scenario file{suggest(name, by_stem)}")
        if path not in out:
            out.append(path)
    return out


def parse_planners(text: str | None) -> list[str] | None:
    """--planners a,b,c as a list of names (planners or variant labels, checked by
    build_matrix against the registry and the scenarios); None means the default set."""
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UserError("--planners: give at least one planner name")
    return list(dict.fromkeys(names))


def check_planner_names(names: Sequence[str], scenarios: Sequence[Any]) -> None:
    """Every name of --planners is a registered planner or a variant label of a scenario."""
    from tunnelbench.planners.base import available

    known = available()
    labels = sorted({v.label for sc in scenarios for v in sc.spec.variants})
    for name in names:
        if name not in known and name not in labels:
            raise UserError(
                f"--planners: unknown planner or variant {name!r}{suggest(name, [*known, *labels])}"
            )


def _variant(
    sc: Any, label: str, planner: str, overrides: dict[str, Any], budget_s: float | None
) -> Variant:
    from tunnelbench.bench.execute import make_planner, planner_params

    params = planner_params(sc, planner, overrides)
    try:
        make_planner(planner, params)  # rejects unknown or bad parameters before any run
    except UserError as exc:
        raise UserError(f"{sc.path.name}: {label}: {exc}") from None
    return Variant(label, planner, params, dict(overrides), budget_s)


def scenario_variants(
    sc: Any,
    planners: list[str] | None,
    budget_s: float | None,
    with_variants: bool = False,
) -> list[Variant]:
    """The planner variants of one scenario.

    planners None (the default run): the scenario's run.planners (else every
    registered planner) and every [[variants]] entry of those planners. Names
    given: exactly the planners and variant labels named; with_variants adds
    the [[variants]] of the planners named.
    """
    from tunnelbench.planners.base import available

    known = available()
    if planners is None:
        chosen = sc.spec.run.planners
        if chosen is None:
            chosen = known
        for name in chosen:
            if name not in known:
                raise UserError(
                    f"{sc.path.name}: run.planners: unknown planner {name!r}{suggest(name, known)}"
                )
        labels: set[str] = set()
    else:
        chosen = [n for n in planners if n in known]
        labels = set(planners) - set(chosen)
    out = [_variant(sc, name, name, {}, budget_s) for name in chosen]
    for i, v in enumerate(sc.spec.variants):
        where = f"{sc.path.name}: variants[{i}]"
        if v.planner not in known:
            raise UserError(
                f"{where}.planner: unknown planner {v.planner!r}{suggest(v.planner, known)}"
            )
        if v.label in known:
            raise UserError(f"{where}.label: {v.label!r} is a planner's name; choose another label")
        of_chosen = v.planner in chosen and (planners is None or with_variants)
        if of_chosen or v.label in labels:
            out.append(_variant(sc, v.label, v.planner, dict(v.params), budget_s))
    return out


def _builtin_deterministic(planner: str) -> bool:
    from tunnelbench.planners.base import planner_class

    cls = planner_class(planner)
    return cls.deterministic and cls.__module__.startswith("tunnelbench.planners.")


def build_matrix(
    files: Sequence[Path],
    planners: list[str] | None = None,
    repeats: int | None = None,
    master_seed: int = 0,
    budget_s: float | None = None,
    plugins: Sequence[str] = (),
    with_variants: bool = False,
) -> Matrix:
    """Every run of the sweep, interleaved, each with its seed.

    planners: the names of --planners (see scenario_variants), None for the default set.
    """
    from tunnelbench.bench.scenario import load_scenario_variants
    from tunnelbench.planners.base import available, planner_class

    loaded = []
    sha: dict[str, str] = {}
    names: dict[str, Path] = {}
    for path in files:
        for sc in load_scenario_variants(path):
            if sc.name in names and names[sc.name] != path:
                raise UserError(
                    f"{path.name}: scenario name {sc.name!r} is also used by {names[sc.name].name}"
                )
            names[sc.name] = path
            sha[str(path)] = sc.sha256
            loaded.append(sc)
    if planners is not None:
        check_planner_names(planners, loaded)
    cells = []  # (scenario, query, variants, repeats)
    for sc in loaded:
        variants = scenario_variants(sc, planners, budget_s, with_variants)
        n = repeats if repeats is not None else (sc.spec.run.repeats or DEFAULT_REPEATS)
        if variants:
            cells.extend((sc, q, variants, n) for q in sc.queries)
    budgets = {}  # (scenario, query, variant) -> execute.Budget, computed once
    for sc, q, variants, _ in cells:
        for v in variants:
            budgets[sc.name, q.name, v.label] = b = v.budget(sc, q)
            if b.straight_line:
                print(
                    f"{sc.path.name}: {sc.name}, query {q.name}: no chain of drift axes joins "
                    f"start and goal; {v.label}'s budget uses the straight line ({b.rule})",
                    file=sys.stderr,
                )
    tasks: list[Task] = []
    for r in range(max((c[3] for c in cells), default=0)):
        for i, (sc, q, variants, n) in enumerate(cells):
            if r >= n:
                continue
            shift = (r + i) % len(variants)
            for v in variants[shift:] + variants[:shift]:
                key = (sc.name, q.name, v.label, r)
                tasks.append(
                    {
                        "key": list(key),
                        "scenario": sc.name,
                        "scenario_file": records.portable_path(sc.path),
                        "scenario_path": str(sc.path),  # where workers load it; not recorded
                        "scenario_sha256": sc.sha256,
                        "sweep": dict(sc.sweep),
                        "query": q.name,
                        "planner": v.planner,
                        "variant": v.label,
                        "params": dict(v.params),
                        "budget_s": budgets[sc.name, q.name, v.label].seconds,
                        "repeat": r,
                        "seed": run_seed(master_seed, key),
                        "fresh": not planner_class(v.planner).deterministic,
                    }
                )
    warmup = _warmup_task(tasks, cells, available())
    return Matrix(tasks, list(files), sha, warmup, list(plugins))


def _warmup_task(tasks: list[Task], cells: list, known: list[str]) -> Task | None:
    """An unrecorded quick plan for each worker: a deterministic built-in planner."""
    from tunnelbench.bench.execute import planner_settings

    for task in tasks:
        if _builtin_deterministic(task["planner"]):
            return {**task, "budget_s": min(task["budget_s"], WARMUP_BUDGET_S), "fresh": False}
    if not cells:
        return None
    sc, q = cells[0][0], cells[0][1]
    for name in known:
        if _builtin_deterministic(name):
            params, budget = planner_settings(sc, name, query=q)
            return {
                "key": ["warm-up"],
                "scenario": sc.name,
                "scenario_file": records.portable_path(sc.path),
                "scenario_path": str(sc.path),
                "scenario_sha256": sc.sha256,
                "query": q.name,
                "planner": name,
                "params": params,
                "budget_s": min(budget, WARMUP_BUDGET_S),
                "seed": 0,
                "fresh": False,
            }
    return None


def task_key(task: Task) -> tuple:
    return tuple(task[k] for k in records.KEY_FIELDS)


def make_record(task: Task, result: Outcome, worker: str) -> dict[str, Any]:
    """The run record of a task and its outcome, in the order of records.RUN_KEYS."""
    return {
        "type": "run",
        **{k: task[k] for k in records.TASK_FIELDS},
        **{k: result.get(k) for k in records.OUTCOME_FIELDS},
        "worker": worker,
        "finished": records.now(),
    }


# ----- one worker process -----------------------------------------------------
def worker_env() -> dict[str, str]:
    env = dict(os.environ)
    for var in BLAS_VARS:
        env[var] = "1"
    return env


def _exit_message(returncode: int | None) -> str:
    if returncode is not None and returncode < 0:
        return f"worker died with signal {-returncode}"
    return f"worker exited with status {returncode}"


class WorkerStartError(UserError):
    """A worker that cannot start: its plugins or scenarios do not load."""


class Slot:
    """One job slot: a worker process and the run it is executing.

    States: 'down' (no process), 'starting' (init sent), 'idle', 'busy'.
    deadline is a time.monotonic() by which the slot must have answered.
    """

    def __init__(self, name: str, core: int | None, log_path: Path, init: dict[str, Any]):
        self.name = name
        self.core = core
        self.log_path = log_path
        self.init = init
        self.state = "down"
        self.proc: subprocess.Popen | None = None
        self.conn: Connection | None = None
        self.task: Task | None = None
        self.deadline = float("inf")
        self.submitted = 0.0
        self.started: float | None = None
        self.planning_pid: int | None = None

    # --- process life -----------------------------------------------------------
    def spawn(self) -> None:
        ours, theirs = socket.socketpair()
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("ab") as log:
            log.write(f"--- {records.now()} worker {self.name} starting\n".encode())
            log.flush()
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "tunnelbench.bench.worker",
                    str(theirs.fileno()),
                    "-" if self.core is None else str(self.core),
                ],
                pass_fds=[theirs.fileno()],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=worker_env(),
                start_new_session=True,  # its own process group: one killpg ends it and its child
            )
        theirs.close()
        self.conn = Connection(ours.detach())
        self.conn.send(("init", self.init))
        self.state = "starting"
        self.deadline = time.monotonic() + STARTUP_TIMEOUT_S

    def kill(self) -> None:
        """End the worker and any child it forked, now."""
        if self.proc is not None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()
        self._drop()

    def stop(self) -> None:
        """Ask an idle worker to leave; kill one that is busy or does not."""
        if self.proc is not None and self.state == "idle" and self.conn is not None:
            try:
                self.conn.send(("stop",))
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self.kill()

    def _drop(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.conn = None
        self.proc = None
        self.state = "down"
        self.deadline = float("inf")

    def _dead(self) -> str:
        assert self.proc is not None
        try:
            code = self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.kill()
            return "worker stopped answering"
        message = _exit_message(code)
        self.kill()
        return message

    @property
    def worker(self) -> str:
        pid = self.planning_pid or (self.proc.pid if self.proc else 0)
        core = "any" if self.core is None else self.core
        return f"{self.name}:core{core}:pid{pid}"

    # --- runs -------------------------------------------------------------------
    def submit(self, task: Task) -> None:
        assert self.state == "idle" and self.conn is not None
        self.conn.send(("run", task))
        self.task = task
        self.state = "busy"
        self.submitted = time.monotonic()
        self.started = None
        self.planning_pid = None
        self.deadline = time.monotonic() + hard_deadline_s(task["budget_s"]) + BACKSTOP_S

    def receive(self) -> tuple[Task, Outcome, str] | None:
        """Handle one message; a finished run comes back as (task, outcome, worker)."""
        assert self.conn is not None
        try:
            msg = self.conn.recv()
        except (EOFError, OSError):
            message = self._dead()
            if self.task is None:
                raise WorkerStartError(
                    f"worker {self.name} failed to start ({message}); see {self.log_path}"
                ) from None
            return self._finish(outcome(Status.CRASHED, message))
        kind, body = msg
        if kind == "ready":
            self.state = "idle"
            self.deadline = float("inf")
            return None
        if kind == "error":
            self.kill()
            raise WorkerStartError(f"worker {self.name}: {body}; see {self.log_path}")
        if kind == "started":
            self.started = time.monotonic()
            self.planning_pid = body["pid"]
            assert self.task is not None
            slack = BACKSTOP_S if body["fresh"] else 0.0
            self.deadline = self.started + hard_deadline_s(self.task["budget_s"]) + slack
            return None
        if kind == "done":
            return self._finish(body)
        raise RuntimeError(f"worker {self.name} sent {kind!r}")

    def expire(self) -> tuple[Task, Outcome, str]:
        """The slot missed its deadline: kill the worker; a busy one's run timed out."""
        if self.task is None:
            self.kill()
            raise WorkerStartError(
                f"worker {self.name} did not start within {STARTUP_TIMEOUT_S:g} s; "
                f"see {self.log_path}"
            )
        elapsed = time.monotonic() - (self.started or self.submitted)
        self.kill()
        return self._finish(timeout_outcome(self.task["budget_s"], max(elapsed, 0.0)))

    def _finish(self, result: Outcome) -> tuple[Task, Outcome, str]:
        task, worker = self.task, self.worker
        assert task is not None
        self.task = None
        self.started = None
        self.planning_pid = None
        if self.state == "busy":
            self.state = "idle"
            self.deadline = float("inf")
        return task, result, worker

    def run_blocking(self, task: Task) -> tuple[Outcome, str]:
        """Run one task on this slot and wait for it (replay and Dask)."""
        while self.state != "idle":
            if self.state == "down":
                self.spawn()
            self._wait_one()
        self.submit(task)
        while True:
            done = self._wait_one()
            if done is not None:
                return done[1], done[2]

    def _wait_one(self) -> tuple[Task, Outcome, str] | None:
        assert self.conn is not None
        if self.conn.poll(max(0.0, self.deadline - time.monotonic())):
            return self.receive()
        return self.expire()


def worker_cores(jobs: int) -> list[int | None]:
    """One core per job slot, in turn over the cores this process may use."""
    if not hasattr(os, "sched_getaffinity"):
        return [None] * jobs
    cores = sorted(os.sched_getaffinity(0))
    return [cores[k % len(cores)] for k in range(jobs)]


# ----- executors --------------------------------------------------------------
def run_local(
    tasks: Iterable[Task], matrix: Matrix, jobs: int, log_dir: Path, on_result: OnResult
) -> None:
    """Execute tasks on `jobs` worker slots of this machine; on_result as each finishes."""
    pending = deque(tasks)
    init = {
        "plugins": matrix.plugins,
        "scenarios": [str(p) for p in matrix.scenario_files],
        "warmup": matrix.warmup,
        "memory_mb": matrix.memory_mb,
    }
    n = min(jobs, len(pending))
    slots = [
        Slot(f"local-{k}", core, log_dir / f"worker-{k}.log", init)
        for k, core in enumerate(worker_cores(n))
    ]
    try:
        for slot in slots:
            slot.spawn()

        def feed(slot: Slot) -> None:
            if slot.state == "down" and pending:
                slot.spawn()
            if slot.state == "idle" and pending:
                try:
                    slot.submit(pending[0])
                except OSError:  # died while idle: start another
                    slot.kill()
                    return
                pending.popleft()

        while pending or any(s.task is not None for s in slots):
            for slot in slots:
                feed(slot)
            live = [s for s in slots if s.state in ("starting", "busy")]
            if not live:
                continue
            timeout = max(0.0, min(s.deadline for s in live) - time.monotonic())
            for conn in wait([s.conn for s in live], timeout):
                slot = next(s for s in live if s.conn is conn)
                done = slot.receive()
                if done is not None:
                    feed(slot)  # the next run starts before this one is recorded
                    on_result(*done)
            now = time.monotonic()
            for slot in live:
                if slot.state in ("starting", "busy") and now > slot.deadline:
                    on_result(*slot.expire())
    finally:
        for slot in slots:
            slot.stop()


_DASK_LOCAL = threading.local()


def dask_run(task: Task, init: dict[str, Any], log_dir: str) -> tuple[Outcome, str]:
    """One run on a Dask worker, through a worker slot of that machine.

    The slot gives a Dask worker the same isolation as a local run: a forked
    child per seeded run, the hard deadline, crashes as records.
    """
    slot = getattr(_DASK_LOCAL, "slot", None)
    if slot is None or slot.init != init:
        if slot is not None:
            slot.stop()
        base = Path(log_dir)
        try:
            base.mkdir(parents=True, exist_ok=True)
        except OSError:
            import tempfile

            base = Path(tempfile.gettempdir()) / "tunnelbench-worker-logs"
        name = f"dask-{os.getpid()}-{threading.get_ident() % 10000}"
        slot = Slot(name, None, base / f"{name}.log", init)
        _DASK_LOCAL.slot = slot
    result, worker = slot.run_blocking(task)
    try:
        from distributed import get_worker

        worker = f"{get_worker().address}/{worker}"
    except (ImportError, ValueError):
        pass
    return result, worker


def run_dask(
    tasks: Sequence[Task], matrix: Matrix, scheduler: str, log_dir: Path, on_result: OnResult
) -> None:
    """Execute tasks on the Dask cluster at scheduler; records are written here."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UserError(
            "--executor dask needs dask.distributed: pip install -e '.[dask]'"
        ) from None
    init = {
        "plugins": matrix.plugins,
        "scenarios": [],
        "warmup": matrix.warmup,
        "memory_mb": matrix.memory_mb,
    }
    try:
        client = Client(scheduler, timeout=f"{DASK_CONNECT_TIMEOUT_S}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {scheduler}: cannot connect ({one_line(exc)})") from None
    try:
        futures = {
            client.submit(dask_run, task, init, str(log_dir), pure=False): task for task in tasks
        }
        for future in as_completed(futures):
            task = futures[future]
            try:
                result, worker = future.result()
            except Exception as exc:  # a lost worker: a record, not the end
                result, worker = outcome(Status.CRASHED, f"dask: {one_line(exc)}"), "dask"
            on_result(task, result, worker)
    finally:
        client.close()


# ----- the command ------------------------------------------------------------
@dataclass
class RunOptions:
    scenarios: list[str] = field(default_factory=list)
    planners: str | None = None
    with_variants: bool = False
    repeats: int | None = None
    jobs: int = DEFAULT_JOBS
    seed: int = 0
    budget_s: float | None = None
    memory_mb: float = DEFAULT_MEMORY_MB
    out: Path = DEFAULT_OUT
    resume: bool = False
    executor: str = "local"
    scheduler: str | None = None
    plugins: list[str] = field(default_factory=list)
    argv: list[str] = field(default_factory=list)
    progress: bool = True
    report: bool = True


@dataclass
class RunSummary:
    out: Path
    matrix_size: int
    skipped: int
    counts: dict[str, int]
    wall_s: float
    report: str


def _check_options(opts: RunOptions) -> None:
    if opts.with_variants and opts.planners is None:
        raise UserError("--with-variants goes with --planners (the default run has them all)")
    if opts.repeats is not None and opts.repeats < 1:
        raise UserError(f"--repeats must be at least 1 (got {opts.repeats})")
    if opts.jobs < 1:
        raise UserError(f"--jobs must be at least 1 (got {opts.jobs})")
    if opts.seed < 0:
        raise UserError(f"--seed must be >= 0 (got {opts.seed})")
    if opts.budget_s is not None and not opts.budget_s > 0:
        raise UserError(f"--budget-s must be > 0 (got {opts.budget_s})")
    if opts.memory_mb < 0:
        raise UserError(f"--memory-mb must be >= 0 (0: no limit; got {opts.memory_mb:g})")
    if opts.executor not in ("local", "dask"):
        raise UserError(f"--executor must be local or dask (got {opts.executor!r})")
    if opts.executor == "dask" and not opts.scheduler:
        raise UserError("--executor dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
    if opts.executor == "dask":
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            raise UserError("--executor dask needs dask.distributed: pip install -e '.[dask]'")


def import_plugins(names: Sequence[str]) -> None:
    import importlib

    for name in names:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise UserError(f"--plugin {name}: cannot import ({one_line(exc)})") from None


def _comparable(value: Any) -> str:
    return json.dumps(records._clean(value), sort_keys=True)


def _recorded_keys(out: Path, matrix: Matrix) -> set[tuple]:
    """Keys already in DIR/runs.jsonl; a recorded run must match its planned twin."""
    _, runs = records.read_runs(out)
    planned = {task_key(t): t for t in matrix.tasks}
    done = set()
    for rec in runs:
        key = records.run_key(rec)
        task = planned.get(key)
        if task is None:
            continue
        differ = [
            k
            for k in ("seed", "planner", "params", "budget_s", "scenario_sha256")
            if _comparable(rec.get(k)) != _comparable(task[k])
        ]
        if differ:
            raise UserError(
                f"{out / records.RUNS_FILE}: the recorded run {list(key)} differs in "
                f"{', '.join(differ)}; resume with the options and files of the first run, "
                "or choose another --out"
            )
        done.add(key)
    return done


def _header(opts: RunOptions, matrix: Matrix, pending: int) -> dict[str, Any]:
    return {
        "type": "header",
        "format": records.FORMAT,
        "time": records.now(),
        "argv": records.portable_argv(list(opts.argv)),
        "machine": records.machine_info(),
        "git": records.git_info(),
        "master_seed": opts.seed,
        "scenario_sha256": {records.portable_path(f): s for f, s in matrix.sha256.items()},
        "options": {
            "scenarios": [records.portable_path(p) for p in matrix.scenario_files],
            "planners": opts.planners,
            "with_variants": opts.with_variants,
            "repeats": opts.repeats,
            "jobs": opts.jobs,
            "budget_s": opts.budget_s,
            "memory_limit_mb": opts.memory_mb,
            "resume": opts.resume,
            "executor": opts.executor,
            "scheduler": opts.scheduler,
            "plugins": list(opts.plugins),
        },
        "matrix_size": len(matrix.tasks),
        "pending": pending,
    }


def _render_report(out: Path, files: Sequence[Path] = ()) -> str:
    """Render DIR's report: the running half's one call into the publishing half.

    files: the run's scenario files, where the report finds them first (the
    records name files outside the working directory by name only).
    """
    from tunnelbench.bench.report import render_report

    render_report(out, list(files) or None)
    return f"report: {out / 'report.md'}"


def run(opts: RunOptions) -> RunSummary:
    """The whole sweep: matrix, header, runs (resumable), records, report."""
    _check_options(opts)
    import_plugins(opts.plugins)
    files = scenario_files(opts.scenarios)
    matrix = build_matrix(
        files,
        planners=parse_planners(opts.planners),
        repeats=opts.repeats,
        master_seed=opts.seed,
        budget_s=opts.budget_s,
        plugins=opts.plugins,
        with_variants=opts.with_variants,
    )
    matrix.memory_mb = float(opts.memory_mb)
    out = Path(opts.out)
    runs_file = out / records.RUNS_FILE
    if not opts.resume and runs_file.exists() and runs_file.stat().st_size > 0:
        raise UserError(
            f"{runs_file} already holds runs; add --resume to continue them, "
            "or choose another --out"
        )
    done = _recorded_keys(out, matrix) if opts.resume else set()
    pending = [t for t in matrix.tasks if task_key(t) not in done]
    log_dir = out / LOG_DIR
    counts = {"solved": 0, "failed": 0, "crashed": 0}
    t0 = time.perf_counter()
    from tqdm import tqdm

    with records.RecordWriter(out) as writer:
        writer.write(_header(opts, matrix, len(pending)))
        bar = tqdm(
            total=len(matrix.tasks),
            initial=len(matrix.tasks) - len(pending),
            file=sys.stderr,
            unit="run",
            dynamic_ncols=True,
            disable=not opts.progress,
        )
        bar.set_postfix(counts)

        def on_result(task: Task, result: Outcome, worker: str) -> None:
            writer.write(make_record(task, result, worker))
            if result["status"] == Status.SOLVED and result.get("valid"):
                counts["solved"] += 1
            elif result["status"] == Status.CRASHED:
                counts["crashed"] += 1
            else:
                counts["failed"] += 1
            bar.set_postfix(counts, refresh=False)
            bar.update(1)

        try:
            if not pending:
                pass
            elif opts.executor == "dask":
                assert opts.scheduler is not None
                run_dask(pending, matrix, opts.scheduler, log_dir, on_result)
            else:
                run_local(pending, matrix, opts.jobs, log_dir, on_result)
        finally:
            bar.close()
    wall = time.perf_counter() - t0
    note = _render_report(out, files) if opts.report else "report: not requested"
    return RunSummary(out, len(matrix.tasks), len(matrix.tasks) - len(pending), counts, wall, note)


# ----- replay -----------------------------------------------------------------
def task_from_record(record: dict[str, Any], scenario_files: Sequence[Path] = ()) -> Task:
    """The task that produced a run record; its scenario file is looked for with
    locate_scenario_file (scenario_files: where else to look)."""
    from tunnelbench.planners.base import PlannerError, planner_class

    if record.get("type") != "run":
        raise UserError("not a run record")
    try:
        fresh = not planner_class(record["planner"]).deterministic
    except PlannerError as exc:
        raise UserError(str(exc)) from None
    missing = [k for k in records.TASK_FIELDS if k not in record]
    if missing:
        raise UserError(f"the run record lacks {', '.join(missing)}")
    task = {k: record[k] for k in records.TASK_FIELDS}
    task["key"] = list(records.run_key(record))
    task["fresh"] = fresh
    task["scenario_path"] = locate_scenario_file(
        str(record["scenario_file"]), record.get("scenario_sha256"), scenario_files
    )
    return task


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def locate_scenario_file(
    recorded: str, sha256: str | None = None, scenario_files: Sequence[Path] = ()
) -> str:
    """The file a record names (records.portable_path: relative to the working
    directory of the run, or by name). Candidates: the recorded path here, the
    files given, the bundled scenarios of that name; the first with the recorded
    sha256 wins, else the first that exists (the worker then reports the change)."""
    from tunnelbench.bench.scenario import bundled_scenarios

    name = Path(recorded).name
    given = [Path(f) for f in scenario_files]
    candidates = [Path(recorded), *given, *[b for b in bundled_scenarios() if b.name == name]]
    found = [c.resolve() for c in dict.fromkeys(candidates) if c.is_file()]
    for path in found:
        if sha256 is None or _sha256(path) == sha256:
            return str(path)
    if found:
        return str(found[0])
    raise UserError(
        f"{recorded}: no such scenario file here; replay from the run's working "
        "directory, or name the file: tunnelbench run FILE --replay DIR/runs.jsonl --index K"
    )


def replay(
    record: dict[str, Any], plugins: Sequence[str] = (), scenario_files: Sequence[Path] = ()
) -> Outcome:
    """Run one recorded run again, alone, in a fresh worker process.

    The scenario file must be the one recorded (same sha256; see
    locate_scenario_file); the seed, parameters and budget are the record's.
    Returns run_once's result.
    """
    import_plugins(plugins)
    task = task_from_record(record, scenario_files)
    import tempfile

    init = {"plugins": list(plugins), "scenarios": [], "warmup": None}
    with tempfile.TemporaryDirectory(prefix="tunnelbench-replay-") as tmp:
        slot = Slot("replay", None, Path(tmp) / "worker.log", init)
        try:
            result, _ = slot.run_blocking(task)
        finally:
            slot.stop()
    if result["status"] == Status.CRASHED and "changed since" in (result.get("message") or ""):
        raise UserError(f"{record['scenario_file']}: {result['message']}")
    return result


def read_run_record(path: Path, index: int) -> dict[str, Any]:
    """The run record number index (from 0, headers not counted) of a runs.jsonl."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    directory = path.parent
    if path.name != records.RUNS_FILE:
        raise UserError(f"{path}: --replay takes a {records.RUNS_FILE} file")
    runs = [r for r in records.iter_records(directory) if r["type"] == "run"]
    if not 0 <= index < len(runs):
        raise UserError(f"{path}: --index must be in 0..{len(runs) - 1} (got {index})")
    return runs[index]


__all__ = [
    "HARD_SLACK_S",
    "Matrix",
    "RunOptions",
    "RunSummary",
    "build_matrix",
    "replay",
    "run",
    "run_seed",
]
