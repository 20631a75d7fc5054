"""The worker process of `tunnelbench run`: scenarios loaded once, runs executed.

The runner starts one worker per job slot as ``python -m tunnelbench.bench.worker
FD CORE``, pinned to CORE, with BLAS threads set to 1 in its environment and
its stdout and stderr in a log file (OMPL's console output lands there too).
It speaks over the socket FD in pickled tuples:

    driver -> worker   ("init", {"plugins": [...], "scenarios": [file, ...],
                                  "warmup": task or None})
                       ("run", task)
                       ("stop",)
    worker -> driver   ("ready", {"pid": ..., "scenarios": {name: sha256}})
                       ("error", message)           (init failed)
                       ("started", {"pid": ..., "fresh": bool})
                       ("done", outcome)

A task is a plain dict (see runner.Task); an outcome has the keys of
execute.run_once's result. A run of a deterministic planner executes in this
process. Any other run executes in a child forked for it alone, after every
module is imported and every scenario is loaded, so that OMPL's process-wide
random generator takes that run's seed and start-up costs the run nothing.
This process kills such a child at the hard deadline (HARD_FACTOR x budget +
HARD_SLACK_S, counted from the fork) and reports a child that dies as a crash;
the driver does the same for this process itself.

Nothing heavy is imported at module level, so that the environment set by the
runner is in force before numpy loads.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable
from multiprocessing import Pipe
from multiprocessing.connection import Connection
from typing import Any

from tunnelbench.bench.records import OUTCOME_FIELDS
from tunnelbench.planners.status import Status

BLAS_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
HARD_FACTOR = 2.0
HARD_SLACK_S = 5.0


def hard_deadline_s(budget_s: float) -> float:
    """Seconds after which a run is killed: 2 x budget + 5 s."""
    return HARD_FACTOR * float(budget_s) + HARD_SLACK_S


def outcome(status: str, message: str, time_s: float | None = None) -> dict[str, Any]:
    """An outcome without a plan: a crash or a kill (every field of records.OUTCOME_FIELDS)."""
    result: dict[str, Any] = dict.fromkeys(OUTCOME_FIELDS)
    result |= {
        "status": str(status),
        "valid": False,
        "collides": False,
        "not_drivable": False,
        "goal_missed": False,
        "time_s": time_s,
        "message": message,
        "stats": {},
        "metrics": {},
    }
    return result


def one_line(exc: BaseException) -> str:
    return " ".join(repr(exc).split())


def death_message(wait_status: int) -> str:
    """'worker died with signal N' or 'worker exited with status N'."""
    if os.WIFSIGNALED(wait_status):
        return f"worker died with signal {os.WTERMSIG(wait_status)}"
    return f"worker exited with status {os.waitstatus_to_exitcode(wait_status)}"


def timeout_outcome(budget_s: float, elapsed_s: float) -> dict[str, Any]:
    return outcome(
        Status.TIMEOUT,
        f"killed at the hard deadline of {hard_deadline_s(budget_s):g} s "
        f"(2 x budget {budget_s:g} s + {HARD_SLACK_S:g} s)",
        time_s=elapsed_s,
    )


class Scenarios:
    """Scenario variants by file and name; each file is loaded once."""

    def __init__(self) -> None:
        self._files: dict[str, dict[str, Any]] = {}

    def load(self, file: str) -> dict[str, Any]:
        variants = self._files.get(file)
        if variants is None:
            from tunnelbench.bench.scenario import load_scenario_variants

            variants = {sc.name: sc for sc in load_scenario_variants(file)}
            self._files[file] = variants
        return variants

    def get(self, file: str, name: str, sha256: str | None = None) -> Any:
        variants = self.load(file)
        if name not in variants:
            raise LookupError(f"{file}: no scenario {name!r} (have {sorted(variants)})")
        sc = variants[name]
        if sha256 and sc.sha256 != sha256:
            raise LookupError(f"{file}: changed since the run was planned (sha256 differs)")
        return sc

    def all(self) -> list[Any]:
        return [sc for variants in self._files.values() for sc in variants.values()]


def import_plugins(names: list[str]) -> None:
    """Import the modules that register extra planners (--plugin)."""
    for name in names:
        importlib.import_module(name)


def reset_peak_memory() -> None:
    """Start a new peak-RSS measurement for this process (Linux: clear_refs 5)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def peak_memory_mb() -> float | None:
    """Peak resident memory of this process since the last reset, in MB (VmHWM)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def limit_memory(megabytes: float) -> None:
    """Cap this process's address space (RLIMIT_AS); 0 leaves it unlimited.

    A planner that needs more gets a MemoryError, recorded as a crash.
    """
    if megabytes <= 0:
        return
    import resource

    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    soft = int(megabytes * 2**20)
    if hard != resource.RLIM_INFINITY:
        soft = min(soft, hard)
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def execute_here(scenarios: Scenarios, task: dict[str, Any]) -> dict[str, Any]:
    """run_once in this process; an exception becomes a 'crashed' outcome.

    The outcome carries max_rss_mb: the process's peak resident memory over
    the run (the scenarios and modules loaded before it are part of it).
    """
    from tunnelbench.bench.execute import run_once

    reset_peak_memory()
    try:
        file = task.get("scenario_path") or task["scenario_file"]
        sc = scenarios.get(file, task["scenario"], task.get("scenario_sha256"))
        query = sc.query(task["query"])
        result = run_once(
            sc, query, task["planner"], task["params"], task["budget_s"], task["seed"]
        )
    except Exception as exc:  # a planner's bug is a record, not the end of the sweep
        print(f"run {task.get('key')} raised:", file=sys.stderr)
        traceback.print_exc()
        sys.stderr.flush()
        result = outcome(Status.CRASHED, one_line(exc))
    result["max_rss_mb"] = peak_memory_mb()
    return result


def execute_forked(
    scenarios: Scenarios,
    task: dict[str, Any],
    notify: Callable[[int], None] = lambda pid: None,
) -> dict[str, Any]:
    """The task in a child forked for it; killed at the hard deadline.

    notify(pid) is called once the child exists (the driver's clock starts).
    """
    reader, writer = Pipe(duplex=False)
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # the child: plan, send, and leave without running any cleanup
        code = 0
        try:
            reader.close()
            writer.send(execute_here(scenarios, task))
        except BaseException:
            traceback.print_exc()
            code = 70
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    writer.close()
    start = time.monotonic()
    try:
        notify(pid)
    except BaseException:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        raise
    limit = hard_deadline_s(task["budget_s"])
    result = None
    try:
        if reader.poll(limit):
            result = reader.recv()
        else:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return timeout_outcome(task["budget_s"], time.monotonic() - start)
    except (EOFError, OSError):
        result = None  # the child died before sending
    finally:
        reader.close()
    _, status = os.waitpid(pid, 0)
    if result is None:
        return outcome(Status.CRASHED, death_message(status), time_s=None)
    return result


def warm_up(scenarios: Scenarios, task: dict[str, Any] | None) -> None:
    """Touch every scene's queries once and plan one task unrecorded.

    The warm-up task is always a deterministic built-in planner (the runner
    picks it), so that OMPL's generator stays untouched for forked runs.
    """
    from tunnelbench.bench.execute import warm_up as warm_scene

    for sc in scenarios.all():
        warm_scene(sc)
    if task is not None:
        execute_here(scenarios, task)


def _init(scenarios: Scenarios, spec: dict[str, Any]) -> dict[str, Any]:
    limit_memory(float(spec.get("memory_mb") or 0))
    import_plugins(list(spec.get("plugins", ())))
    for file in spec.get("scenarios", ()):
        scenarios.load(file)
    warm_up(scenarios, spec.get("warmup"))
    return {"pid": os.getpid(), "scenarios": {sc.name: sc.sha256 for sc in scenarios.all()}}


def serve(conn: Connection) -> int:
    """Answer the driver until it says stop or goes away."""
    scenarios = Scenarios()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return 0  # the driver is gone
        op = msg[0]
        if op == "stop":
            return 0
        if op == "init":
            try:
                reply: tuple = ("ready", _init(scenarios, msg[1]))
            except Exception as exc:
                traceback.print_exc()
                reply = ("error", one_line(exc))
        elif op == "run":
            task = msg[1]
            if task.get("fresh"):

                def notify(pid: int) -> None:
                    conn.send(("started", {"pid": pid, "fresh": True}))

                try:
                    result = execute_forked(scenarios, task, notify)
                except OSError:
                    return 0  # notify failed: the driver is gone
            else:
                try:
                    conn.send(("started", {"pid": os.getpid(), "fresh": False}))
                except OSError:
                    return 0
                result = execute_here(scenarios, task)
            reply = ("done", result)
        else:
            reply = ("error", f"unknown request {op!r}")
        try:
            conn.send(reply)
        except OSError:
            return 0
        sys.stdout.flush()
        sys.stderr.flush()


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    fd = int(args[0])
    core = args[1] if len(args) > 1 else "-"
    if core != "-" and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {int(core)})
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver decides when workers stop
    return serve(Connection(fd))


if __name__ == "__main__":
    sys.exit(main())
