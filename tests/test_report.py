"""The report: runs.csv, summary.csv, report.md, figures, OMPL logs, the CLI.

Inputs are hand-made run records in the shape the runner writes, with
crashed, timeout, invalid and invalid_query runs among them, on the real
bundled roadheader scenario (for the paper's Table 3 values).
"""

from __future__ import annotations

import csv
import math
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import SCENARIOS

from tunnelbench.bench import load_runs, load_scenario
from tunnelbench.bench.cli import main
from tunnelbench.bench.records import RecordWriter, git_info, machine_info
from tunnelbench.bench.report import BELOW_BOUND, render_benchmark_report, render_report
from tunnelbench.bench.report.paper import PAPER_HEADERS, PIVOT_NOTE

FREE = SCENARIOS / "paper-obstacle-free.toml"
QUERIES = ("D1->O1", "O1->M")
VARIANTS = ("grid-astar", "pf-astar", "weighted-astar", "astar-conventional")
REPEATS = 3
SWEEP = (5.5, 7.0)

RUNS_CSV_COLUMNS = [
    "scenario",
    "query",
    "planner",
    "variant",
    "motion_class",
    "repeat",
    "seed",
    "status",
    "valid",
    "verdict",
    "best_known_m",
    "lower_bound_m",
    "suboptimality",
    "collision_free",
    "certified",
    "drivable",
    "goal_reached",
    "collides",
    "not_drivable",
    "goal_missed",
    "budget_s",
    "time_s",
    "cpu_s",
    "max_rss_mb",
    "length_m",
    "straight_m",
    "max_turn_rad",
    "max_turn_raw_rad",
    "max_heading_change_rad",
    "pivots",
    "max_pivot_rad",
    "aol_rad_per_m",
    "max_curvature_per_m",
    "mean_curvature_per_m",
    "rotation_rad",
    "cusps",
    "reverse_m",
    "certified_margin_m",
    "min_clearance_m",
    "mean_clearance_m",
    "max_heading_deg",
    "max_slip_deg",
    "max_risk",
    "goal_error_m",
    "expansions",
    "collision_checks",
]

# Medians by design: pf-astar (the paper's "after") is shorter and smoother than
# astar-conventional (its "before") and slower, but expands fewer nodes, so the claims
# check must say "yes", "yes", "no" (by max heading change), "no" and "yes".
LENGTH = {
    "pf-astar": 1.001,
    "weighted-astar": 1.004,
    "grid-astar": 1.05,
    "astar-conventional": 1.004,
}
TURN = {"pf-astar": 0.02, "weighted-astar": 0.10, "grid-astar": 0.78, "astar-conventional": 0.10}
TIME = {"pf-astar": 0.04, "weighted-astar": 0.01, "grid-astar": 0.03, "astar-conventional": 0.01}
# pf-astar's small max turn hides its pivots: by max heading change it is not smoother.
HEADING = {"pf-astar": 0.08, "weighted-astar": 0.07, "grid-astar": 0.78, "astar-conventional": 0.07}
MOTION = {
    "pf-astar": "machine",
    "weighted-astar": "machine",
    "grid-astar": "holonomic",
    "astar-conventional": "machine",
}
# Hardware-free costs per run (+ the repeat): pf-astar expands fewer nodes.
EXPANSIONS = {"pf-astar": 40, "weighted-astar": 30, "grid-astar": 100, "astar-conventional": 90}


def _path(start, goal, wiggle: float) -> list[list[float]]:
    s = np.linspace(0.0, 1.0, 25)
    x = start[0] + (goal[0] - start[0]) * s + wiggle * np.sin(np.pi * s)
    y = start[1] + (goal[1] - start[1]) * s
    return np.column_stack([x, y, np.zeros_like(s)]).tolist()


def _metrics(straight: float, variant: str, repeat: int) -> dict:
    return {
        "n_poses": 25,
        "n_checked": 900,
        "length_m": straight * LENGTH[variant],
        "straight_m": straight,
        "max_turn_rad": TURN[variant] * (1 + 0.1 * repeat),
        "max_turn_raw_rad": TURN[variant] * 1.5,
        "max_heading_change_rad": HEADING[variant],
        "pivots": 2,
        "max_pivot_rad": HEADING[variant],
        "aol_rad_per_m": 0.1 / straight,
        "reverse_m": 0.0,
        "max_curvature_per_m": 0.1,
        "mean_curvature_per_m": 0.01,
        "cusps": 0,
        "max_heading_deg": 3.0,
        "rotation_rad": 0.1,
        "max_slip_deg": 1.0 + repeat,
        "collision_free": True,
        "certified": True,
        "certified_margin_m": 0.3 + 0.01 * repeat,
        "drivable": True,
        "goal_reached": True,
        "n_certified_samples": 60,
        "min_clearance_m": 0.4 + 0.01 * repeat,
        "mean_clearance_m": 0.6,
        "max_risk": 0.5,
        "start_error_m": 0.0,
        "goal_error_m": 0.001,
        "goal_heading_error_deg": 0.0,
    }


def _run(sc, q, variant, repeat, status="solved", scenario=None, sweep=None) -> dict:
    straight = math.hypot(q.goal[0] - q.start[0], q.goal[1] - q.start[1])
    rec = {
        "type": "run",
        "scenario": scenario or sc.name,
        "scenario_file": str(sc.path),
        "scenario_sha256": sc.sha256,
        "sweep": sweep or {},
        "query": q.name,
        "planner": variant,
        "variant": variant,
        "params": {"resolution_m": 0.1} if variant == "grid-astar" else {},
        "budget_s": 10.0,
        "repeat": repeat,
        "seed": 1000 + repeat,
        "status": status,
        "valid": status == "solved",
        "motion_class": MOTION[variant],
        "collides": False,
        "not_drivable": False,
        "goal_missed": False,
        "time_s": TIME[variant] * (1 + 0.1 * repeat),
        "max_rss_mb": 120.0 + repeat,
        "cpu_s": TIME[variant],
        "message": "",
        "stats": {
            "expansions": EXPANSIONS[variant] + repeat,
            "collision_checks": 50 * EXPANSIONS[variant] + repeat,
        },
        "metrics": _metrics(straight, variant, repeat),
        "path": _path(q.start, q.goal, 0.05 * VARIANTS.index(variant)),
        "worker": "testhost:slot0",
        "finished": "2026-01-01T00:00:00+00:00",
    }
    if status == "crashed":
        rec.update(time_s=None, cpu_s=None, stats={}, metrics={}, path=None, motion_class=None)
        rec["message"] = "worker died with signal 9"
    elif status == "timeout":
        rec.update(time_s=10.0, metrics={}, path=None, message="budget of 10 s spent")
    elif status == "invalid_query":
        rec.update(time_s=0.001, metrics={}, path=None, stats={}, message="start is blocked")
    elif status == "invalid":
        rec["metrics"] = {**rec["metrics"], "collision_free": False, "min_clearance_m": -0.02}
        rec["collides"] = True
        rec["message"] = "collides between poses 3 and 4 (clearance -0.0200 m)"
    return rec


def _header(sc) -> dict:
    return {
        "type": "header",
        "format": 1,
        "time": "2026-01-01T00:00:00+00:00",
        "argv": ["tunnelbench", "run", "--seed", "7"],
        "machine": machine_info(),
        "git": git_info(),
        "master_seed": 7,
        "options": {"memory_limit_mb": 4096},
        "scenarios": {sc.name: {"file": str(sc.path), "sha256": sc.sha256}},
    }


def _records() -> list[dict]:
    sc = load_scenario(FREE)
    recs = [_header(sc)]
    for qname in QUERIES:
        q = sc.query(qname)
        for variant in VARIANTS:
            for r in range(REPEATS):
                status = "solved"
                if (qname, variant, r) == ("D1->O1", "grid-astar", 1):
                    status = "crashed"
                elif (qname, variant, r) == ("O1->M", "pf-astar", 2):
                    status = "timeout"
                elif (qname, variant, r) == ("O1->M", "weighted-astar", 0):
                    status = "invalid"
                recs.append(_run(sc, q, variant, r, status))
        # A variant that never produces a valid run still gets its rows.
        for r in range(2):
            rec = _run(sc, q, "grid-astar", r, "invalid_query")
            rec.update(planner="grid-astar", variant="grid-coarse")
            recs.append(rec)
    q = sc.query("D1->O1")
    for width in SWEEP:
        name = f"{sc.name}[width={width:g}]"
        for variant in ("pf-astar", "weighted-astar"):
            status = "failed" if (width, variant) == (5.5, "weighted-astar") else "solved"
            recs.append(_run(sc, q, variant, 0, status, name, {"tunnel.width": width}))
    return recs


def _write(directory: Path, records: list[dict]) -> Path:
    with RecordWriter(directory) as w:
        for rec in records:
            w.write(rec)
    return directory


@pytest.fixture(scope="module")
def records() -> list[dict]:
    return _records()


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, records):
    out = _write(tmp_path_factory.mktemp("report"), records)
    written = render_report(out, predictor_poses=100)
    return out, written


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_runs_csv_has_exactly_the_columns_and_one_row_per_run(rendered, records):
    out, written = rendered
    with (out / "runs.csv").open(newline="") as f:
        header = next(csv.reader(f))
    assert header == RUNS_CSV_COLUMNS
    rows = _csv(out / "runs.csv")
    assert len(rows) == sum(r["type"] == "run" for r in records)
    crashed = [r for r in rows if r["status"] == "crashed"]
    assert len(crashed) == 1
    assert crashed[0]["length_m"] == "" and crashed[0]["time_s"] == ""
    assert crashed[0]["expansions"] == ""
    solved = next(r for r in rows if r["variant"] == "pf-astar" and r["status"] == "solved")
    assert float(solved["length_m"]) > float(solved["straight_m"])
    assert solved["expansions"] in ("40", "41", "42")  # integers stay integers
    assert written["runs.csv"] == out / "runs.csv"


def test_summary_counts_every_failure(rendered):
    out, _ = rendered
    rows = _csv(out / "summary.csv")

    def row(query, variant, scenario="paper-obstacle-free"):
        [r] = [
            r
            for r in rows
            if (r["scenario"], r["query"], r["variant"]) == (scenario, query, variant)
        ]
        return r

    crashed = row("D1->O1", "grid-astar")
    assert (crashed["runs"], crashed["valid_runs"], crashed["n_crashed"]) == ("3", "2", "1")
    assert float(crashed["success_rate"]) == pytest.approx(2 / 3)
    invalid = row("O1->M", "weighted-astar")
    assert (invalid["n_invalid"], invalid["valid_runs"]) == ("1", "2")
    assert float(invalid["success_rate"]) == pytest.approx(2 / 3)
    timeout = row("O1->M", "pf-astar")
    assert (timeout["n_timeout"], timeout["n_solved"]) == ("1", "2")
    # Medians are over valid runs only: repeats 0 and 1 of pf-astar on O1->M.
    assert float(timeout["time_s_median"]) == pytest.approx(TIME["pf-astar"] * 1.05)
    never = row("D1->O1", "grid-coarse")
    assert (never["runs"], never["valid_runs"], never["n_invalid_query"]) == ("2", "0", "2")
    assert float(never["success_rate"]) == 0.0
    assert never["length_m_median"] == "" and never["time_s_q25"] == ""
    sweep = row("D1->O1", "weighted-astar", "paper-obstacle-free[width=5.5]")
    assert (sweep["sweep_key"], float(sweep["sweep_value"]), sweep["n_failed"]) == (
        "tunnel.width",
        5.5,
        "1",
    )
    md = (out / "report.md").read_text()
    line = next(x for x in md.splitlines() if x.startswith("| D1->O1 | grid-coarse |"))
    assert "0% (0/2)" in line and "2 invalid_query" in line
    assert line.rstrip(" |").endswith("| - | - | - | - | -")


def _paper_rows(md: str, scenario: str) -> list[list[str]]:
    section = md.split(f"### {scenario}: paper vs ours", 1)[1].split("\n### ", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) > 3 and cells[1] in ("before", "after"):
            rows.append(cells)
    return rows


def test_paper_vs_ours_flags_exactly_the_three_table_3_rows(rendered):
    out, _ = rendered
    md = (out / "report.md").read_text()
    rows = _paper_rows(md, "paper-obstacle-free")
    sc = load_scenario(FREE)
    assert len(rows) == 2 * len(sc.queries)
    for q in sc.queries:
        for role in ("before", "after"):
            pv = getattr(q.paper, role)
            [cells] = [c for c in rows if c[0] == q.name and c[1] == role]
            assert f"{pv.time_s:g}" in cells and f"{pv.length_m:g}" in cells
            assert f"{pv.max_turn_rad:g}" in cells
    flagged = {(c[0], c[1]) for c in rows if c[-1] == BELOW_BOUND}
    assert flagged == {("O1->M", "before"), ("O1->M", "after"), ("O2->M", "after")}
    assert md.count(BELOW_BOUND) == 3 + 1  # the three rows and the legend above the table
    # Ours for the same roles: the median over valid runs, and ratio ours/paper.
    [d1_after] = [c for c in rows if c[:2] == ["D1->O1", "after"]]
    ours_time = TIME["pf-astar"] * 1.1  # repeats 0, 1, 2: median is repeat 1
    assert d1_after[2].startswith("pf-astar (3/3 valid)")
    # max turn (the paper's figure) and max heading change side by side.
    turn_col = PAPER_HEADERS.index("ours max turn rad")
    heading_col = PAPER_HEADERS.index("ours max heading change rad")
    assert heading_col == turn_col + 2  # after the ratio of max turn
    assert float(d1_after[turn_col]) == pytest.approx(TURN["pf-astar"] * 1.1, abs=1e-4)
    assert float(d1_after[heading_col]) == pytest.approx(HEADING["pf-astar"], abs=1e-4)
    section = md.split("### paper-obstacle-free: paper vs ours", 1)[1].split("\n### ", 1)[0]
    assert PIVOT_NOTE in section and "cannot see turns in place (pivots)" in PIVOT_NOTE
    assert float(d1_after[4]) == pytest.approx(ours_time, rel=1e-2)
    assert float(d1_after[5]) == pytest.approx(ours_time / 0.14178, rel=1e-2)


def test_claims_are_checked_from_the_data(rendered):
    out, _ = rendered
    md = (out / "report.md").read_text()
    section = md.split("## The paper's claims over all scenarios", 1)[1].split("\n## ", 1)[0]
    lines = [x for x in section.splitlines() if x.startswith("- ")]
    length, turn, heading, timing, expansions = lines
    before = "astar-conventional"
    assert f"yes: pf-astar is shorter than {before} in each of the 2 queries" in length
    assert "negligible" in length  # 1.001 / 1.004 is 0.3% shorter
    assert f"{LENGTH['pf-astar'] / LENGTH[before]:.4f}" in length
    assert "yes: pf-astar is smoother" in turn
    # The paper's max turn misses the pivots; max heading change sees them.
    assert (
        "no: pf-astar is not smoother by max heading change (pivots included) than "
        f"{before} in any of the 2 queries" in heading
    )
    assert f"{HEADING['pf-astar'] / HEADING[before]:.4f}" in heading
    assert "the paper gives no such figure" in heading
    assert f"no: pf-astar is not faster than {before} in any of the 2 queries" in timing
    assert "times as high" in timing
    assert expansions.startswith("- all scenarios, expansions:")
    assert "L0 of the ladder, the paper's own baseline" in section


def test_paper_vs_ours_shows_costs_that_do_not_depend_on_the_hardware(rendered):
    out, _ = rendered
    md = (out / "report.md").read_text()
    rows = _paper_rows(md, "paper-obstacle-free")
    col = {h: PAPER_HEADERS.index(h) for h in PAPER_HEADERS}
    assert col["ours time s"] < col["ours expansions"] < col["paper length m"]
    for cells in rows:
        variant = "pf-astar" if cells[1] == "after" else "astar-conventional"
        assert cells[2].startswith(variant)
        assert cells[col["paper expansions"]] == "not given"
    section = md.split("### paper-obstacle-free: paper vs ours", 1)[1].split("\n### ", 1)[0]
    assert "compares machines" in section and "compare algorithms" in section
    assert "The paper gives no expansions and no collision checks" in section


def test_paper_vs_ours_costs_are_medians_per_valid_run(rendered):
    out, _ = rendered
    md = (out / "report.md").read_text()
    col = {h: PAPER_HEADERS.index(h) for h in PAPER_HEADERS}
    rows = [c for c in _paper_rows(md, "paper-obstacle-free") if "(no runs)" not in c[2]]
    assert len(rows) >= 4
    for cells in rows:
        variant = "pf-astar" if cells[1] == "after" else "astar-conventional"
        valid = [EXPANSIONS[variant] + r for r in range(REPEATS)]
        assert float(cells[col["ours expansions"]]) in {float(np.median(valid)), *valid}
        assert float(cells[col["ours collision checks"]]) > float(cells[col["ours expansions"]])
    section = md.split("## The paper's claims over all scenarios", 1)[1].split("\n## ", 1)[0]
    assert "yes: pf-astar is cheaper (fewer expansions, hardware-free) than astar-conventional" in (
        section
    )


def test_report_md_names_machine_commit_seed_and_hashes(rendered):
    out, _ = rendered
    md = (out / "report.md").read_text()
    sc = load_scenario(FREE)
    assert sc.sha256 in md and "matches the runs" in md
    assert "| master seed | 7 |" in md
    assert f"| python | {machine_info()['python']} |" in md
    assert "| commit |" in md
    assert "#### Predictor vs exact collision: paper-obstacle-free" in md
    for link in [x for x in md.split("(") if x.startswith("figures/")]:
        assert (out / link.split(")", 1)[0]).is_file()


def test_figures_exist_and_are_not_blank(rendered):
    from matplotlib.image import imread

    out, written = rendered
    expected = {
        "figures/box_paper-obstacle-free.png",
        "figures/paths_paper-obstacle-free_D1-to-O1.png",
        "figures/paths_paper-obstacle-free_O1-to-M.png",
        "figures/sweep_paper-obstacle-free_tunnel.width.png",
        "figures/paths_paper-obstacle-free_width_5.5_D1-to-O1.png",
    }
    assert expected <= set(written)
    for key in expected:
        png = out / key
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size > 20_000
        img = imread(png)
        assert img.shape[0] > 300 and img.shape[1] > 800
        assert float(img[..., :3].std()) > 0.05  # not a blank canvas
        # Several distinct colours: the variants, the field, the walls.
        q = (img[..., :3] * 15).round().astype(int).reshape(-1, 3)
        assert len(np.unique(q[:, 0] * 256 + q[:, 1] * 16 + q[:, 2])) > 30


def _ompl_statistics() -> list[str]:
    script = Path(sys.executable).with_name("ompl_benchmark_statistics")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", "ompl.ompl_benchmark_statistics"]


def test_ompl_log_round_trips_through_ompl_benchmark_statistics(rendered, records, tmp_path):
    out, written = rendered
    log = out / "ompl" / "paper-obstacle-free_O1-to-M.log"
    assert written["ompl/paper-obstacle-free_O1-to-M.log"] == log
    db = tmp_path / "bench.db"
    # The parser loops forever on a malformed block: the timeout is the test.
    proc = subprocess.run(
        [*_ompl_statistics(), "-d", str(db), str(log)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    con = sqlite3.connect(db)
    counts = dict(
        con.execute(
            "SELECT p.name, COUNT(*) FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid "
            "GROUP BY p.name"
        ).fetchall()
    )
    mine = [
        r
        for r in records
        if r["type"] == "run" and r["scenario"] == "paper-obstacle-free" and r["query"] == "O1->M"
    ]
    assert counts == {v: sum(r["variant"] == v for r in mine) for v in {r["variant"] for r in mine}}
    got = con.execute(
        "SELECT p.name, r.repeat_index, r.max_turning_angle, r.solved, r.valid, r.status, "
        "r.time, r.path_length, r.min_clearance, r.max_slip, r.collision_checks "
        "FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid"
    ).fetchall()
    by_key = {(name, rep): rest for name, rep, *rest in got}
    for rec in mine:
        turn, solved, valid, status, t, length, clear, slip, checks = by_key[
            (rec["variant"], rec["repeat"])
        ]
        m = rec["metrics"]
        assert turn == (pytest.approx(m["max_turn_rad"]) if m else None)
        assert length == (pytest.approx(m["length_m"]) if m else None)
        assert clear == (pytest.approx(m["min_clearance_m"]) if m else None)
        assert slip == (pytest.approx(m["max_slip_deg"]) if m else None)
        assert solved == int(rec["status"] == "solved" and rec["valid"])
        assert valid == int(rec["valid"])
        assert t == pytest.approx(rec["time_s"])
        assert checks == rec["stats"].get("collision_checks")
        assert (
            status == {"solved": 6, "timeout": 4, "invalid": 10, "invalid_query": 11}[rec["status"]]
        )
    got = con.execute(
        "SELECT p.name, r.repeat_index, r.drivable, r.collision_free, r.certified, "
        "r.goal_reached, r.collides, r.time_limit, r.memory, r.max_heading_change, r.pivots "
        "FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid"
    ).fetchall()
    by_key = {(name, rep): rest for name, rep, *rest in got}
    for rec in mine:
        drivable, free, certified, reached, collides, limit, memory, heading, pivots = by_key[
            (rec["variant"], rec["repeat"])
        ]
        m = rec["metrics"]
        for got_value, key in ((drivable, "drivable"), (free, "collision_free")):
            assert got_value == (int(m[key]) if m else None)
        assert certified == (int(m["certified"]) if m else None)
        assert reached == (int(m["goal_reached"]) if m else None)
        assert collides == int(rec["collides"])
        assert limit == rec["budget_s"]
        assert memory == (pytest.approx(rec["max_rss_mb"]) if rec["max_rss_mb"] else None)
        assert heading == (pytest.approx(m["max_heading_change_rad"]) if m else None)
        assert pivots == (m["pivots"] if m else None)
    exp = con.execute(
        "SELECT name, timelimit, memorylimit, seed, hostname FROM experiments"
    ).fetchall()
    assert exp == [("paper-obstacle-free:O1->M", 10.0, 4096.0, "7", "testhost")]
    enum = dict(con.execute("SELECT value, description FROM enums WHERE name = 'status'"))
    assert enum[6] == "Exact solution" and enum[10] == "Invalid path"
    # Planner Arena's views need time and solved.
    assert con.execute("SELECT COUNT(*) FROM bestPlannerConfigs").fetchone()[0] >= 1


def test_rerendering_gives_identical_csvs_and_logs(rendered):
    out, first = rendered
    before = {k: p.read_bytes() for k, p in first.items() if p.suffix in (".csv", ".log")}
    again = render_report(out, predictor_poses=0)
    assert set(again) == set(first)
    after = {k: p.read_bytes() for k, p in again.items() if p.suffix in (".csv", ".log")}
    assert after == before


def test_report_cli_on_a_dir_without_runs_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "runs.jsonl" in err[0]


def test_report_cli_prints_the_files_written(tmp_path, capsys):
    sc = load_scenario(FREE)
    q = sc.query("D1->O1")
    _write(tmp_path, [_header(sc), _run(sc, q, "pf-astar", 0), _run(sc, q, "grid-astar", 0)])
    assert main(["report", str(tmp_path), "--predictor-poses", "0"]) == 0
    printed = capsys.readouterr().out.split()
    assert str(tmp_path / "report.md") in printed and str(tmp_path / "runs.csv") in printed
    assert all(Path(p).is_file() for p in printed)


def test_changed_scenario_file_is_named(tmp_path):
    copy = tmp_path / "free.toml"
    shutil.copy(FREE, copy)
    sc = load_scenario(copy)
    _write(tmp_path / "out", [_run(sc, sc.query("D1->O1"), "pf-astar", 0)])
    copy.write_text(copy.read_text() + "\n# edited after the runs\n")
    render_report(tmp_path / "out", predictor_poses=0)
    md = (tmp_path / "out" / "report.md").read_text()
    assert f"CHANGED since the runs (recorded {sc.sha256[:12]}" in md
    assert "No header record" in md


def test_load_runs_is_exported(rendered, records):
    out, _ = rendered
    frame = load_runs(out)
    assert len(frame) == sum(r["type"] == "run" for r in records)
    assert {"length_m", "expansions", "status"} <= set(frame.columns)


def test_benchmark_report_reuses_the_tables(tmp_path, records):
    # Flat rows, as the pytest-benchmark session collects them.
    rows = []
    for rec in records:
        if rec["type"] == "run" and rec["repeat"] == 0 and not rec["sweep"]:
            keys = ("scenario", "query", "planner", "variant", "status", "motion_class")
            flat = {k: rec[k] for k in keys}
            flat.update(valid=rec["valid"], time_s=rec["time_s"], rounds=5, **rec["metrics"])
            rows.append(flat)  # the verdicts, but not the flags
    out = render_benchmark_report(rows, tmp_path / "pytest-benchmark")
    table = _csv(out["report.csv"])
    assert len(table) == len(rows)
    assert list(table[0])[: len(RUNS_CSV_COLUMNS)] == RUNS_CSV_COLUMNS
    assert list(table[0])[-1] == "rounds"
    [invalid] = [r for r in table if r["status"] == "invalid"]
    assert (invalid["collision_free"], invalid["collides"], invalid["not_drivable"]) == (
        "False",
        "True",
        "False",
    )
    md = out["report.md"].read_text()
    section = md.split("## paper-obstacle-free", 1)[1].split("\n### ", 1)[0]
    machine, holonomic = (
        section.index("**Drives like the machine**"),
        section.index("**Holonomic reference**"),
    )
    assert machine < section.index("| D1->O1 | pf-astar |") < holonomic
    assert holonomic < section.index("| D1->O1 | grid-astar |")
    assert "collision-free only" in section
    flagged = {(c[0], c[1]) for c in _paper_rows(md, "paper-obstacle-free") if c[-1] == BELOW_BOUND}
    assert flagged == {("O1->M", "before"), ("O1->M", "after"), ("O2->M", "after")}
    assert "pf-astar is smoother" in md


def test_failures_csv_lists_every_run_that_is_not_valid(rendered, records):
    out, written = rendered
    assert written["failures.csv"] == out / "failures.csv"
    rows = _csv(out / "failures.csv")
    runs = [r for r in records if r["type"] == "run"]
    bad = [r for r in runs if not (r["valid"] and r["status"] == "solved")]
    key = ("scenario", "query", "variant", "repeat")
    assert sorted(tuple(str(r[k]) for k in key) for r in rows) == sorted(
        tuple(str(r[k]) for k in key) for r in bad
    )
    invalid = next(r for r in rows if r["status"] == "invalid")
    assert (invalid["reason"], invalid["flags"]) == ("invalid: collides", "collides")
    md = (out / "report.md").read_text()
    section = md.split("## Failed and invalid runs", 1)[1].split("\n## ", 1)[0]
    assert f"{len(bad)} of {len(runs)} runs are not valid" in section
    assert "| crashed: worker died with signal 9 | 1 | grid-astar 1 |" in section
