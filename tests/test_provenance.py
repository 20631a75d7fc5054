"""Portable provenance: records and reports name files relative to the working
directory (or by name and sha256 when outside it), and the command line without
this machine's absolute paths."""

from __future__ import annotations

from pathlib import Path

from helpers import SCENARIOS

from tunnelbench.bench import records, runner
from tunnelbench.bench.report import render_report


def test_portable_path(tmp_path):
    inside = tmp_path / "work" / "scenarios" / "x.toml"
    assert records.portable_path(inside, cwd=tmp_path / "work") == "scenarios/x.toml"
    assert records.portable_path(inside, cwd=tmp_path / "elsewhere") == "x.toml"
    assert records.portable_path("scenarios/x.toml", cwd="/anywhere") == "scenarios/x.toml"


def test_portable_argv(tmp_path):
    work = tmp_path / "work"
    argv = [
        "/opt/venv/bin/tunnelbench",
        "run",
        str(work / "scenarios" / "a.toml"),
        "/tmp/gen/drift/b.toml",
        f"--out={work / 'reports' / 'x'}",
        "--out",
        "/tmp/elsewhere/reports",
        "--planners",
        "pf-astar",
    ]
    assert records.portable_argv(argv, cwd=work) == [
        "tunnelbench",
        "run",
        "scenarios/a.toml",
        "b.toml",
        "--out=reports/x",
        "--out",
        "reports",
        "--planners",
        "pf-astar",
    ]


def _one_query(source: str, out: Path) -> Path:
    text = (SCENARIOS / source).read_text()
    first = text.index("\n[[queries]]")
    second = text.find("\n[[queries]]", first + 1)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text((text if second < 0 else text[:second]) + "\n[run]\nrepeats = 1\n")
    return out


def test_records_and_report_carry_no_absolute_paths(tmp_path, monkeypatch):
    work = tmp_path / "work"
    inside = _one_query("paper-obstacle-free.toml", work / "scenarios" / "free.toml")
    outside = _one_query("paper-obstacles.toml", tmp_path / "elsewhere" / "lab.toml")
    out = work / "reports" / "p"
    monkeypatch.chdir(work)
    argv = ["/opt/venv/bin/tunnelbench", "run", str(inside), str(outside), "--out", str(out)]
    opts = runner.RunOptions(
        scenarios=[str(inside), str(outside)],
        planners="weighted-astar",
        out=out,
        argv=argv,
        progress=False,
        report=False,
    )
    runner.run(opts)
    headers, runs = records.read_runs(out)
    assert headers[0]["argv"] == [
        "tunnelbench",
        "run",
        "scenarios/free.toml",
        "lab.toml",
        "--out",
        "reports/p",
    ]
    assert {r["scenario_file"] for r in runs} == {"scenarios/free.toml", "lab.toml"}
    assert set(headers[0]["scenario_sha256"]) == {"scenarios/free.toml", "lab.toml"}
    # the file outside is found again by name and sha256 among the files given
    render_report(out, [outside], predictor_poses=0)
    md = (out / "report.md").read_text()
    assert "| command | tunnelbench run scenarios/free.toml lab.toml --out reports/p |" in md
    assert (
        "| paper-obstacles | lab.toml |" in md
        and "| paper-obstacle-free | scenarios/free.toml |" in md
    )
    roots = (str(tmp_path), "/opt/venv", str(Path.home()))
    for f in out.rglob("*"):
        if (
            f.is_file()
            and f.suffix in (".md", ".csv", ".log", ".jsonl")
            and "worker-logs" not in f.parts
        ):
            text = f.read_text(errors="replace")
            assert not [r for r in roots if r in text], f


def test_committed_reports_carry_no_absolute_paths():
    import re

    from helpers import ROOT

    absolute = re.compile(r"(?<![\w.])/(work|root|tmp|home|Users)/")
    offenders = []
    for f in sorted((ROOT / "reports").rglob("*")):
        if f.is_file() and f.suffix in (".md", ".csv", ".log", ".json", ".txt"):
            for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
                if absolute.search(line):
                    offenders.append(f"{f.relative_to(ROOT)}:{n}")
    assert offenders == []
