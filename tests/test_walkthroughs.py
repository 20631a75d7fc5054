"""The README's walk-throughs, run exactly as written.

Every ```bash block under a walk-through heading is run line by line in a fresh
directory that holds a copy of the bundled scenarios; every code block whose first
line is "# <path>" is written to that path first.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT

from tunnelbench.bench.records import read_runs


def walkthrough(title: str) -> tuple[dict[str, str], list[str]]:
    text = (ROOT / "README.md").read_text()
    section = text.split(f"## Walk-through: {title}", 1)[1].split("\n## ", 1)[0]
    files, commands = {}, []
    for lang, body in re.findall(r"```(\w+)\n(.*?)```", section, flags=re.S):
        first, _, rest = body.partition("\n")
        if first.startswith("# ") and lang != "bash":
            files[first[2:].strip()] = rest
        elif lang == "bash":
            commands += [ln for ln in body.splitlines() if ln.strip()]
    return files, commands


def run_in(where: Path, files: dict[str, str], commands: list[str]) -> list[str]:
    for name, body in files.items():
        (where / name).parent.mkdir(parents=True, exist_ok=True)
        (where / name).write_text(body)
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    outputs = []
    for cmd in commands:
        res = subprocess.run(
            shlex.split(cmd), cwd=where, env=env, capture_output=True, text=True, timeout=600
        )
        assert res.returncode == 0, f"{cmd}\n{res.stdout}\n{res.stderr}"
        outputs.append(res.stdout)
    return outputs


@pytest.fixture
def workdir(tmp_path):
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios")
    return tmp_path


def test_add_a_scenario(workdir):
    files, commands = walkthrough("add a scenario")
    out = run_in(workdir, files, commands)
    check = next(o for c, o in zip(commands, out, strict=True) if "tunnelbench check" in c)
    assert "my-scenario.toml: ok" in check
    text = (workdir / "my-scenario.toml").read_text()
    assert "width = 0.7\n" in text and "x = 0.25\n" in text
    _, runs = read_runs(workdir / "reports" / "my-scenario")
    assert {r["scenario"] for r in runs} == {"my-scenario"}
    # --planners runs exactly the two planners named, not the file's [[variants]] of them
    # (the ladder rungs on pf-astar): --with-variants would add those.
    assert {r["variant"] for r in runs} == {"pf-astar", "grid-astar"}
    assert {r["planner"] for r in runs} == {"pf-astar", "grid-astar"}
    assert len(runs) == 2 * 2 * 2  # queries x planners x repeats
    assert (workdir / "reports" / "my-scenario" / "report.md").exists()


def test_add_a_planner(workdir):
    files, commands = walkthrough("add a planner")
    try:
        out = run_in(workdir, files, commands)
        listing = next(o for c, o in zip(commands, out, strict=True) if c.endswith("list"))
        assert "straight-shot" in listing and "Turn in place, drive straight" in listing
        _, runs = read_runs(workdir / "reports" / "my-planner")
        mine = [r for r in runs if r["planner"] == "straight-shot"]
        assert len(mine) == 6  # six queries, one repeat
        assert {r["variant"] for r in runs} == {"straight-shot", "pf-astar"}  # nothing else
        assert {r["status"] for r in mine} <= {"solved", "failed"}
        assert any(r["status"] == "solved" and r["valid"] for r in mine)
        assert all(r["valid"] for r in mine if r["status"] == "solved")
        report = (workdir / "reports" / "my-planner" / "report.md").read_text()
        assert "straight-shot" in report
    finally:
        subprocess.run(
            [sys.executable, "-m", "pip", "uninstall", "-y", "my-planner"],
            capture_output=True,
            timeout=120,
        )
    res = subprocess.run(
        [sys.executable, "-m", "tunnelbench.bench.cli", "list"], capture_output=True, text=True
    )
    assert "straight-shot" not in res.stdout


def test_add_a_real_tunnel_from_an_outline_file(workdir):
    files, commands = walkthrough("add a real tunnel from an outline file")
    assert set(files) == {"panel.wkt", "panel.toml"}
    out = run_in(workdir, files, commands)
    check = next(o for c, o in zip(commands, out, strict=True) if "tunnelbench check" in c)
    assert "panel.toml: ok (2 queries)" in check
    _, runs = read_runs(workdir / "reports" / "panel")
    assert {r["scenario"] for r in runs} == {"my-panel"}
    mine = [r for r in runs if r["variant"] in {"pf-astar", "hybrid-astar", "ompl-rrtconnect"}]
    assert len(mine) == len(runs) == 6  # two queries, three planners, one repeat
    # the outline is a real tunnel to every planner: each drives both ways, validly
    assert all(r["status"] == "solved" and r["valid"] for r in mine), [
        (r["variant"], r["query"], r["message"]) for r in mine if not r["valid"]
    ]
    assert (workdir / "reports" / "panel" / "figures" / "paths_my-panel_through.png").exists()
