"""`tunnelbench run --executor dask`: the same records as a local run.

A scheduler and two worker processes on loopback (distributed.LocalCluster);
the deterministic planners must give the same statuses, paths and metrics
(times aside) as the local executor, and --resume must work the same way.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from tunnelbench.bench import records, runner

distributed = pytest.importorskip(
    "distributed", reason="dask.distributed is not installed (pip install -e '.[dask]')"
)

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
TIME_METRICS = ("time_s", "cpu_s")


def one_query(tmp_path: Path) -> Path:
    text = (SCENARIOS / "paper-obstacle-free.toml").read_text()
    first = text.index("\n[[queries]]")
    out = tmp_path / "one-query.toml"
    out.write_text(text[: text.find("\n[[queries]]", first + 1)])
    return out


def runs_by_key(directory: Path) -> dict[tuple, dict]:
    return {records.run_key(r): r for r in records.iter_records(directory) if r["type"] == "run"}


def comparable(rec: dict) -> dict:
    stats = {k: v for k, v in rec["stats"].items() if not k.endswith("time_s")}
    return {
        "status": rec["status"],
        "valid": rec["valid"],
        "seed": rec["seed"],
        "path": rec["path"],
        "metrics": rec["metrics"],
        "stats": stats,
    }


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as c:
        yield c


def test_dask_matches_local(tmp_path, cluster):
    path = one_query(tmp_path)
    common = dict(
        scenarios=[str(path)],
        planners="weighted-astar,hybrid-astar",
        repeats=2,
        seed=5,
        progress=False,
        report=False,
    )
    local = runner.run(runner.RunOptions(out=tmp_path / "local", **common))
    dask = runner.run(
        runner.RunOptions(
            out=tmp_path / "dask",
            executor="dask",
            scheduler=cluster.scheduler_address,
            **common,
        )
    )
    assert local.counts == dask.counts == {"solved": 4, "failed": 0, "crashed": 0}
    a, b = runs_by_key(tmp_path / "local"), runs_by_key(tmp_path / "dask")
    assert sorted(a) == sorted(b) and len(a) == 4
    for key in a:
        assert comparable(a[key]) == comparable(b[key]), key
        assert list(b[key]) == list(records.RUN_KEYS)
    assert all(r["worker"].startswith("tcp://127.0.0.1:") for r in b.values())
    assert len({r["worker"].split("/")[0] for r in b.values()}) >= 1
    headers, _ = records.read_runs(tmp_path / "dask")
    assert headers[0]["options"]["executor"] == "dask"

    # --resume on the cluster: only the new repeat runs, nothing twice
    more = runner.RunOptions(
        out=tmp_path / "dask",
        executor="dask",
        scheduler=cluster.scheduler_address,
        resume=True,
        **{**common, "repeats": 3},
    )
    summary = runner.run(more)
    assert summary.skipped == 4 and sum(summary.counts.values()) == 2
    keys = Counter(
        records.run_key(r) for r in records.iter_records(tmp_path / "dask") if r["type"] == "run"
    )
    assert len(keys) == 6 and set(keys.values()) == {1}


def test_dask_scheduler_unreachable_is_a_user_error(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "DASK_CONNECT_TIMEOUT_S", 2)
    opts = runner.RunOptions(
        scenarios=[str(one_query(tmp_path))],
        planners="weighted-astar",
        repeats=1,
        out=tmp_path / "out",
        executor="dask",
        scheduler="tcp://127.0.0.1:9",
        progress=False,
        report=False,
    )
    with pytest.raises(runner.UserError, match="cannot connect"):
        runner.run(opts)


def test_dask_needs_a_scheduler(tmp_path):
    opts = runner.RunOptions(executor="dask", out=tmp_path, progress=False, report=False)
    with pytest.raises(runner.UserError, match="--scheduler"):
        runner.run(opts)


def test_certify_on_dask_gives_the_local_verdicts(tmp_path, cluster):
    """tunnelbench certify --executor dask: the same verdicts and witnesses as local."""
    from tunnelbench.bench.certify import CertifyOptions, certify, read_certificate, sidecar

    path = one_query(tmp_path)
    entries = {}
    for executor in ("local", "dask"):
        out = tmp_path / executor
        opts = CertifyOptions(
            files=[str(path)],
            out=out,
            planner="weighted-astar",
            budget_s=30.0,
            jobs=1,
            executor=executor,
            scheduler=cluster.scheduler_address if executor == "dask" else None,
            progress=False,
        )
        summary = certify(opts)
        assert summary.counts["feasible"] == 1
        cert = read_certificate(sidecar(path, out))
        entries[executor] = {
            k: {f: e[f] for f in ("verdict", "best_known_m", "lower_bound_m", "witness")}
            for k, e in cert["entries"].items()
        }
    assert entries["local"] == entries["dask"]
