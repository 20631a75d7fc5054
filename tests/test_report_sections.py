"""Report sections one at a time, on small synthetic run records.

Each test builds the records it needs (no planning, no figures), puts them
through run_frame / summary_table as render_report does, and calls one
section function. Validator messages come from the real validator, so that
the failure reasons follow what it writes.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import SCENARIOS

from tunnelbench.bench import load_scenario
from tunnelbench.bench.report.failures import (
    FAILURE_COLUMNS,
    failure_reason,
    failures_table,
    never_reached_lines,
    reason_counts,
)
from tunnelbench.bench.report.sections import (
    ReportContext,
    failures_section,
    goal_section,
    goal_tolerances,
)
from tunnelbench.bench.report.sources import find_scenarios
from tunnelbench.bench.report.sweeps import sweep_markdown, sweep_thresholds, thresholds_markdown
from tunnelbench.bench.report.tables import (
    CLASS_LABELS,
    grouped_metrics_markdown,
    motion_classes,
    run_frame,
    runs_table,
    summary_table,
)
from tunnelbench.geometry.validation import validate_path
from tunnelbench.planners.status import Status

FREE = SCENARIOS / "paper-obstacle-free.toml"
MACHINE_LABEL = CLASS_LABELS["machine"]
HOLONOMIC_LABEL = CLASS_LABELS["holonomic"]
UNKNOWN_LABEL = CLASS_LABELS[""]


def _metrics(free=True, drivable=True, reached=True, goal_error=0.001, certified=True) -> dict:
    return {
        "collision_free": free,
        "certified": certified,
        "drivable": drivable,
        "goal_reached": reached,
        "certified_margin_m": 0.2,
        "length_m": 5.0,
        "max_turn_rad": 0.01,
        "max_heading_change_rad": 0.07,
        "pivots": 2,
        "min_clearance_m": 0.3,
        "max_slip_deg": 0.5 if drivable else 30.0,
        "goal_error_m": goal_error,
        "time_s": 0.01,
    }


def run(
    variant: str,
    repeat: int = 0,
    status: str = Status.SOLVED,
    motion_class: str | None = "machine",
    metrics: dict | None = None,
    message: str = "",
    scenario: str = "s",
    query: str = "q",
    sweep: dict | None = None,
    **top,
) -> dict:
    """A run record in the runner's shape; a path iff metrics are given."""
    m = metrics if metrics is not None else (_metrics() if status == Status.SOLVED else {})
    flags = {
        "collides": m.get("collision_free") is False,
        "not_drivable": m.get("drivable") is False,
        "goal_missed": m.get("goal_reached") is False,
    }
    rec = {
        "type": "run",
        "scenario": scenario,
        "sweep": sweep or {},
        "query": query,
        "planner": variant,
        "variant": variant,
        "repeat": repeat,
        "seed": 100 + repeat,
        "status": str(status),
        "valid": status == Status.SOLVED,
        "motion_class": motion_class,
        **flags,
        "time_s": 0.01,
        "budget_s": 5.0,
        "message": message,
        "stats": {},
        "metrics": m,
        "path": [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]] if m else None,
    }
    rec.update(top)
    return rec


def frame_of(records: list[dict]) -> pd.DataFrame:
    return run_frame(records)


# ----- grouping by motion class --------------------------------------------------
def test_variant_class_comes_from_its_records_and_groups_every_table():
    records = [
        run("a-holonomic", 0, motion_class="holonomic"),
        # A crash record carries no class: the variant keeps the one its other runs name.
        run("a-holonomic", 1, Status.CRASHED, motion_class=None, message="worker died"),
        run("b-machine", 0),
        run("b-machine", 1, Status.FAILED, message="no lattice path"),
        run("c-old", 0, motion_class=None),  # a record from before motion classes
    ]
    frame = frame_of(records)
    classes = {"a-holonomic": "holonomic", "b-machine": "machine", "c-old": ""}
    assert motion_classes(frame) == classes
    summary = summary_table(frame)
    assert dict(zip(summary["variant"], summary["motion_class"], strict=True)) == {
        "a-holonomic": "holonomic",
        "b-machine": "machine",
        "c-old": "",
    }
    # runs.csv keeps what each record says (the crash record names no class).
    table = runs_table(frame)
    crash = table[table["status"] == Status.CRASHED].iloc[0]
    assert crash["motion_class"] is None or pd.isna(crash["motion_class"])

    md = grouped_metrics_markdown(summary)
    order = [md.index(x) for x in (MACHINE_LABEL, "| b-machine |", HOLONOMIC_LABEL)]
    order += [md.index("| a-holonomic |"), md.index(UNKNOWN_LABEL), md.index("| c-old |")]
    assert order == sorted(order)  # machine first, then holonomic, then unrecorded

    failures = failures_table(frame)
    counts = reason_counts(failures)
    assert list(counts["motion_class"]) == ["machine", "holonomic"]

    sweep = [
        run(v, 0, motion_class=c, scenario=f"s[w={w}]", sweep={"w": w})
        for w in (1.0, 2.0)
        for v, c in (("a-holonomic", "holonomic"), ("b-machine", "machine"))
    ]
    text = sweep_markdown(frame_of(sweep))
    assert text.index(MACHINE_LABEL) < text.index("| w = 1 | b-machine |")
    assert text.index("| w = 2 | b-machine |") < text.index(HOLONOMIC_LABEL)
    assert text.index(HOLONOMIC_LABEL) < text.index("| w = 1 | a-holonomic |")
    thresholds = thresholds_markdown(frame_of(sweep), "w")
    assert thresholds.index("| b-machine |") < thresholds.index(HOLONOMIC_LABEL)


# ----- collision-free only -------------------------------------------------------
def test_collision_free_only_counts_certified_free_paths_at_the_goal_drivable_or_not():
    slides = _metrics(drivable=False)
    records = [
        run("grid", 0, Status.INVALID, "holonomic", slides, "slip 45.0 deg > 2 at pose 0"),
        run("grid", 1, Status.INVALID, "holonomic", slides, "slip 45.0 deg > 2 at pose 0"),
        run("grid", 2, Status.SOLVED, "holonomic"),
        # Not counted: it collides; it misses the goal; it returned no path.
        run("grid", 3, Status.INVALID, "holonomic", _metrics(free=False), "collides"),
        run("grid", 4, Status.INVALID, "holonomic", _metrics(reached=False), "ends 1 m"),
        run("grid", 5, Status.TIMEOUT, "holonomic"),
    ]
    row = summary_table(frame_of(records)).iloc[0]
    assert (row["runs"], row["valid_runs"], row["collision_free_runs"]) == (6, 1, 3)
    assert row["success_rate"] == pytest.approx(1 / 6)
    assert row["collision_free_rate"] == pytest.approx(3 / 6)
    assert (row["n_collides"], row["n_not_drivable"], row["n_goal_missed"]) == (1, 2, 1)
    assert (row["n_collision_free"], row["n_drivable"], row["n_goal_reached"]) == (4, 3, 4)
    assert row["n_certified"] == 5
    assert row["path_runs"] == 5
    md = grouped_metrics_markdown(summary_table(frame_of(records)))
    line = next(x for x in md.splitlines() if x.startswith("| q | grid |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[3:5] == ["17% (1/6)", "50% (3/6)"]  # success, collision-free only
    assert cells[5] == "1 timeout, 4 invalid (1 collides, 2 not drivable, 1 goal missed)"


def test_flags_are_derived_from_verdicts_when_rows_carry_only_verdicts():
    # pytest-benchmark rows are flat and carry the verdicts but not the flags.
    rows = [
        {"scenario": "s", "query": "q", "planner": "p", "variant": "p", "status": "invalid"}
        | {"valid": False, "collision_free": np.bool_(False), "drivable": True}
        | {"goal_reached": True}
    ]
    table = runs_table(frame_of(rows))
    assert table.loc[0, ["collides", "not_drivable", "goal_missed"]].tolist() == [
        True,
        False,
        False,
    ]
    assert table.loc[0, "collision_free"] is np.False_ or table.loc[0, "collision_free"] is False
    # Without a message, the reason of an invalid run is its first flag.
    [reason] = failures_table(frame_of(rows))["reason"]
    assert reason == "invalid: collides"


# ----- failures ---------------------------------------------------------------------
def _validator_problems() -> dict[str, str]:
    """Messages of the real validator for a slide, a contact and a goal miss."""
    sc = load_scenario(FREE)
    q = sc.query("D1->O1")
    start = np.asarray(q.start_pose, dtype=float)
    goal = np.asarray(q.goal_pose, dtype=float)
    slide = np.array([start, start + np.array([1.0, 0.0, 0.0])])
    short = np.array([start, goal - np.array([0.0, 0.5, 0.0])])
    wall = sc.scene.tunnel.width / 2
    crash = np.array([start, [wall, start[1] + 1.0, 0.0]])
    out = {}
    for name, path in (("slide", slide), ("short", short), ("crash", crash)):
        report = validate_path(sc.scene, path, sc.metrics, start=start, goal=goal)
        assert not report.valid
        out[name] = "; ".join(report.problems)
    return out


def test_failure_reason_is_the_status_and_the_kind_of_the_first_problem():
    problems = _validator_problems()
    assert failure_reason(Status.INVALID, problems["slide"]) == "invalid: slip"
    assert failure_reason(Status.INVALID, problems["short"]) == "invalid: goal missed"
    assert failure_reason(Status.INVALID, problems["crash"]) == "invalid: collides"
    margin = "start inside the planner's safety margin (risk 0.97 > T 0.9); goal inside it"
    assert failure_reason(Status.FAILED, margin) == (
        "failed: start inside the planner's safety margin"
    )
    assert failure_reason(Status.TIMEOUT, "budget of 10 s spent") == "timeout"
    assert failure_reason(Status.CRASHED, "ValueError: bad pose at 0x7f3a") == "crashed: ValueError"
    assert failure_reason(Status.CRASHED, "worker died with signal 9") == (
        "crashed: worker died with signal 9"
    )
    assert failure_reason(Status.FAILED, None) == "failed"
    # Counts vary from run to run: one reason for all of them.
    assert failure_reason(Status.FAILED, "open list empty after 33 expansions") == (
        "failed: open list empty after N expansions"
    )
    assert failure_reason(Status.CRASHED, "worker exited with status 3") == (
        "crashed: worker exited with status 3"
    )


def test_failures_csv_holds_every_failure_and_report_counts_them_by_reason(tmp_path):
    problems = _validator_problems()
    records = [run("pf", r) for r in range(3)]
    # More failures than the old table showed (60), so nothing may be cut.
    records += [
        run("grid", r, Status.INVALID, "holonomic", _metrics(drivable=False), problems["slide"])
        for r in range(70)
    ]
    records += [run("pf", 3 + r, Status.TIMEOUT) for r in range(4)]
    records += [
        run("pf", 10, Status.FAILED, message="start inside the planner's safety margin (risk 1)"),
        run("kp", 0, Status.INVALID, "machine", _metrics(reached=False), problems["short"]),
    ]
    frame = frame_of(records)
    ctx = ReportContext(tmp_path, [], records, frame, summary_table(frame), {})
    lines = failures_section(ctx)
    with (tmp_path / "failures.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(FAILURE_COLUMNS)
    expected = {(r["variant"], str(r["repeat"])) for r in records if r["status"] != "solved"}
    assert {(r["variant"], r["repeat"]) for r in rows} == expected
    assert len(rows) == 70 + 4 + 1 + 1
    slide = next(r for r in rows if r["variant"] == "grid")
    assert (slide["reason"], slide["flags"], slide["motion_class"]) == (
        "invalid: slip",
        "not_drivable",
        "holonomic",
    )
    assert slide["message"] == problems["slide"]
    assert ctx.written == {"failures.csv": tmp_path / "failures.csv"}

    md = "\n".join(lines)
    assert "more" not in md
    counts = {
        c[0]: int(c[1])
        for c in (
            [x.strip() for x in line.strip("|").split("|")]
            for line in md.splitlines()
            if line.startswith("| ") and not line.startswith("| reason")
        )
    }
    assert counts == {
        "timeout": 4,
        "failed: start inside the planner's safety margin": 1,
        "invalid: goal missed": 1,
        "invalid: slip": 70,
    }
    assert md.index(MACHINE_LABEL) < md.index("| timeout |") < md.index(HOLONOMIC_LABEL)
    assert md.index(HOLONOMIC_LABEL) < md.index("| invalid: slip | 70 | grid 70 |")


def test_every_valid_run_gives_an_empty_failures_csv(tmp_path):
    records = [run("pf", r) for r in range(2)]
    frame = frame_of(records)
    lines = failures_section(ReportContext(tmp_path, [], records, frame, summary_table(frame), {}))
    assert "Every run is valid." in lines
    with (tmp_path / "failures.csv").open(newline="") as f:
        assert list(csv.reader(f)) == [list(FAILURE_COLUMNS)]


# ----- goals never reached ---------------------------------------------------------------
def test_a_variant_that_never_reaches_the_goal_gets_a_line_with_its_median_error():
    errors = (0.2, 0.3, 0.5)
    records = [
        run(
            "kpiece",
            i,
            Status.INVALID,
            metrics=_metrics(reached=False, goal_error=e),
            message=f"ends {e:.4f} m from the goal (tolerance 0.05)",
        )
        for i, e in enumerate(errors)
    ]
    records.append(run("kpiece", 3, Status.FAILED, message="no solution"))  # no path
    # One run at the goal is enough not to get the line.
    records += [
        run("near", 0, Status.INVALID, metrics=_metrics(reached=False, goal_error=0.4)),
        run("near", 1),
    ]
    # No path at all, but the planner's own goal error in its stats.
    records += [
        run("approx", i, Status.FAILED, stats={"goal_error_m": e}) for i, e in enumerate(errors)
    ]
    frame = frame_of(records)
    lines = {x.split("`")[1]: x for x in never_reached_lines(frame, {"s": 0.05})}
    assert set(lines) == {"kpiece", "approx"}
    kp, approx = lines["kpiece"], lines["approx"]
    assert kp.startswith("- `kpiece` never reaches the goal: none of its 3 runs with a path")
    assert f"median goal error {np.median(errors):.4g} m" in kp
    assert "goal_tol = 0.05 m" in kp and "not loosened" in kp
    assert approx.startswith("- `approx` never reaches the goal: none of its 3 runs returned")
    assert f"median goal error of {np.median(errors):.4g} m" in approx
    # Without the scenario file, the tolerance the validator named is used.
    [kp_only] = never_reached_lines(frame[frame["variant"] == "kpiece"], {"s": None})
    assert "goal_tol = 0.05 m" in kp_only
    assert never_reached_lines(frame[frame["variant"] == "near"], {"s": 0.05}) == []


# ----- sweep thresholds -------------------------------------------------------------------
WIDTHS = (4.0, 4.4, 4.6, 5.0, 5.5, 6.0)


def _sweep_records(valid_at: dict[str, set[float]], slides_at=frozenset()) -> list[dict]:
    """Valid runs where valid_at says (query q1 only), else failed; slides_at: invalid
    runs with a collision-free path that is not drivable."""
    records = []
    for variant, good in valid_at.items():
        for w in WIDTHS:
            for query in ("q1", "q2"):
                ok = w in good and query == "q1"  # q2 never succeeds
                status = Status.SOLVED if ok else Status.FAILED
                metrics = None
                if not ok and w in slides_at and query == "q1":
                    status, metrics = Status.INVALID, _metrics(drivable=False)
                records.append(
                    run(
                        variant,
                        0,
                        status,
                        metrics=metrics,
                        scenario=f"n[width={w:g}]",
                        sweep={"tunnel.width": w},
                        query=query,
                    )
                )
    return records


def test_sweep_thresholds_give_the_narrowest_valid_and_widest_failing_value():
    valid_at = {
        "narrowing": {5.0, 5.5, 6.0},
        "always": set(WIDTHS),
        "never": set(),
        "patchy": {4.4, 6.0},  # fails at 5.0 and 5.5 between two successes
    }
    frame = frame_of(_sweep_records(valid_at, slides_at={4.0, 4.4}))
    table = sweep_thresholds(frame, "tunnel.width")
    got = {
        (r["query"], r["variant"]): (r["hardest_valid"], r["easiest_without_valid"], r["monotone"])
        for _, r in table.iterrows()
    }
    assert got[("q1", "narrowing")] == (5.0, 4.6, True)
    smallest, largest, monotone = got[("q1", "always")]
    assert smallest == 4.0 and math.isnan(largest) and monotone
    smallest, largest, monotone = got[("q1", "never")]
    assert math.isnan(smallest) and largest == 6.0 and monotone
    assert got[("q1", "patchy")] == (4.4, 5.5, False)
    assert all(math.isnan(v[0]) for k, v in got.items() if k[0] == "q2")
    assert set(table["values"]) == {len(WIDTHS)}
    free = {(r["query"], r["variant"]): r["hardest_collision_free"] for _, r in table.iterrows()}
    # Sliding paths at 4.0 and 4.4 are collision-free only: below the valid threshold.
    assert free[("q1", "narrowing")] == 4.0 and free[("q1", "never")] == 4.0
    assert math.isnan(free[("q2", "narrowing")])
    md = thresholds_markdown(frame, "tunnel.width")
    assert "| q1 | narrowing | 5 | 4.6 | 4 |  |" in md
    assert "| q1 | patchy | 4.4 | 5.5 | 4 | not monotone" in md
    assert "smallest tunnel.width with a valid run" in md


def test_sweep_thresholds_when_larger_values_are_harder():
    """An obstacle's size: the threshold is the largest value with a valid run."""
    valid_at = {
        "narrowing": {4.0, 4.4, 4.6},  # read as sizes: valid up to 4.6, fails from 5.0
        "patchy": {4.0, 5.5},  # fails at 4.4-5.0 between two successes
        "never": set(),
    }
    frame = frame_of(_sweep_records(valid_at, slides_at={5.5, 6.0}))
    table = sweep_thresholds(frame, "tunnel.width", harder="larger")
    got = {
        (r["query"], r["variant"]): (r["hardest_valid"], r["easiest_without_valid"], r["monotone"])
        for _, r in table.iterrows()
    }
    assert got[("q1", "narrowing")] == (4.6, 5.0, True)
    assert got[("q1", "patchy")] == (5.5, 4.4, False)
    limit, fails, monotone = got[("q1", "never")]
    assert math.isnan(limit) and fails == 4.0 and monotone
    free = {(r["query"], r["variant"]): r["hardest_collision_free"] for _, r in table.iterrows()}
    assert free[("q1", "narrowing")] == 6.0  # the sliding paths at 5.5 and 6.0
    md = thresholds_markdown(frame, "tunnel.width", harder="larger")
    assert "largest tunnel.width with a valid run" in md
    assert "smallest tunnel.width without one" in md
    assert "| q1 | patchy | 5.5 | 4.4 | 6 | not monotone: no valid run at a smaller value |" in md
    with pytest.raises(ValueError, match="harder"):
        sweep_thresholds(frame, "tunnel.width", harder="wider")


def test_a_sweep_over_several_keys_has_no_thresholds():
    records = [run("p", 0, scenario="n[a=1,b=2]", sweep={"a": 1, "b": 2})]
    assert "several keys" in thresholds_markdown(frame_of(records), "a,b")


def test_goal_tolerance_comes_from_the_scenario_file_as_it_is():
    sc = load_scenario(FREE)
    records = [
        run(
            "kpiece",
            i,
            Status.INVALID,
            metrics=_metrics(reached=False, goal_error=0.2 + 0.1 * i),
            scenario=sc.name,
            scenario_file=str(sc.path),
            scenario_sha256=sc.sha256,
        )
        for i in range(3)
    ]
    frame = frame_of(records)
    sources = find_scenarios(records, [])
    ctx = ReportContext(Path("."), [], records, frame, summary_table(frame), sources)
    assert goal_tolerances(ctx) == {sc.name: sc.metrics.goal_tol}
    [line, blank] = goal_section(frame, goal_tolerances(ctx))
    assert f"goal_tol = {sc.metrics.goal_tol:g} m" in line and blank == ""
    assert "median goal error 0.3 m" in line


def test_sweep_picks_keep_the_ends_and_the_biggest_changes():
    """At most PICKS_PER_QUERY figures per query: both ends, then the values where the
    set of variants with a valid run changes most."""
    from tunnelbench.bench.report.sweeps import sweep_picks

    valid_at = {
        "a": {5.0, 5.5, 6.0},  # lost at 4.6
        "b": {5.5, 6.0},  # lost at 5.0
        "c": {4.4, 5.0, 5.5, 6.0},  # lost at 4.0, back at 4.4, lost at 4.6
    }
    frame = frame_of(_sweep_records(valid_at))
    names = [f"n[width={w:g}]" for w in sorted(WIDTHS, reverse=True)]  # 6.0 first
    picks = [n for n, q in sweep_picks(frame, names, most=3) if q == "q1"]
    # 6.0 and 4.0 are the ends; 4.6 loses a and c (two changes), more than any other
    assert picks == ["n[width=6]", "n[width=4.6]", "n[width=4]"]
    every = [n for n, q in sweep_picks(frame, names, most=10) if q == "q1"]
    assert every == ["n[width=6]", "n[width=5]", "n[width=4.6]", "n[width=4.4]", "n[width=4]"]
    assert len(sweep_picks(frame, names, most=3)) == 5  # and q2 (never valid): its two ends


def _fail_to_draw(out: Path) -> None:
    raise RuntimeError(f"cannot draw {out.name}")


def _draw_a_file(out: Path) -> Path:
    out.write_text("drawn")
    return out


@pytest.mark.parametrize("processes", [1, 2])
def test_deferred_figures_are_drawn_by_the_waiter_and_their_errors_raise(tmp_path, processes):
    from tunnelbench.bench.report.sections import ReportContext, draw_deferred

    ctx = ReportContext(tmp_path, [], [], pd.DataFrame(), pd.DataFrame(), {})
    for k in range(3):
        ctx.defer(_draw_a_file, tmp_path / f"f{k}.txt")
    draw_deferred(ctx, processes=processes)()
    assert sorted(p.name for p in tmp_path.glob("f*.txt")) == ["f0.txt", "f1.txt", "f2.txt"]
    assert ctx.deferred == []
    ctx.defer(_draw_a_file, tmp_path / "g.txt")
    ctx.defer(_fail_to_draw, tmp_path / "h.png")
    with pytest.raises(RuntimeError, match=r"cannot draw h\.png"):
        draw_deferred(ctx, processes=processes)()


def test_the_sweep_direction_comes_from_the_checked_scenario_file():
    from helpers import SCENARIOS

    from tunnelbench.bench.report.sections import sweep_direction
    from tunnelbench.bench.report.sources import ScenarioSource
    from tunnelbench.bench.scenario import load_scenario

    parked = ScenarioSource("mine-parked", [], [])
    assert sweep_direction(parked) == "smaller"  # the file was not found: the default
    parked.scenario = load_scenario(SCENARIOS / "mine-parked.toml")
    assert sweep_direction(parked) == "larger"
    narrowing = ScenarioSource(
        "narrowing", [], [], scenario=load_scenario(SCENARIOS / "narrowing.toml")
    )
    assert sweep_direction(narrowing) == "smaller"
