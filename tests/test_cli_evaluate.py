"""`tunnelbench evaluate`: metrics of a path CSV, per-pose output, bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from tunnelbench.bench.cli import main
from tunnelbench.bench.pathio import read_path_csv, write_path_csv

ROOT = Path(__file__).resolve().parents[1]
FREE = ROOT / "scenarios" / "paper-obstacle-free.toml"


def straight(tmp_path, n=11):
    # D1 -> O1 as a straight line with the axis kept at theta = 0.
    p = np.column_stack([np.linspace(-0.5, -0.67, n), np.linspace(5, 11.2, n), np.zeros(n)])
    f = tmp_path / "p.csv"
    write_path_csv(f, p)
    return f, p


def test_json_metrics_of_a_straight_segment(tmp_path, capsys):
    f, _ = straight(tmp_path)
    code = main(["evaluate", str(FREE), str(f), "--query", "D1->O1", "--json"])
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    m = json.loads(out)
    assert m["length_m"] == pytest.approx(np.hypot(0.17, 6.2))
    assert m["straight_m"] == pytest.approx(6.2023, abs=1e-4)
    assert m["goal_error_m"] == pytest.approx(0.0, abs=1e-9)
    assert m["collision_free"] is True and m["certified"] is True and m["valid"] is True
    assert m["drivable"] is True and m["goal_reached"] is True
    # The axis stays at 0 while the motion runs at atan(0.17 / 6.2): that is slip.
    assert m["max_slip_deg"] == pytest.approx(np.degrees(np.arctan2(0.17, 6.2)))
    for key in (
        "max_turn_rad",
        "max_turn_raw_rad",
        "max_curvature_per_m",
        "mean_curvature_per_m",
        "rotation_rad",
        "cusps",
        "max_heading_deg",
        "min_clearance_m",
        "mean_clearance_m",
        "max_risk",
        "goal_heading_error_deg",
    ):
        assert key in m


def test_table_output_and_per_pose(tmp_path, capsys):
    f, p = straight(tmp_path)
    per = tmp_path / "out" / "per.csv"
    code = main(["evaluate", str(FREE), str(f), "--per-pose", str(per)])
    out, _ = capsys.readouterr()
    assert code == 0 and "length_m" in out and "min_clearance_m" in out
    rows = list(csv.DictReader(per.open()))
    assert list(rows[0]) == ["x", "y", "theta", "risk", "collides", "clearance_m"]
    assert len(rows) == len(p)
    assert float(rows[0]["clearance_m"]) == pytest.approx(0.75)  # 3 - 0.5 - 1.75
    assert rows[0]["collides"] == "False"


def test_colliding_path_is_reported_invalid(tmp_path, capsys):
    p = np.array([[-0.5, 5, 0], [-1.4, 8, 0], [-0.67, 11.2, 0]])
    f = tmp_path / "c.csv"
    write_path_csv(f, p)
    assert main(["evaluate", str(FREE), str(f), "--query", "D1->O1", "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["collision_free"] is False and m["valid"] is False and "collides" in m["problems"]


def test_a_sideways_slide_is_not_drivable_and_turn_drive_turn_is(tmp_path, capsys):
    """The issue's example: 1 m sideways at y = 6 slides; a zig-zag across the same metre drives."""
    side = tmp_path / "side.csv"
    side.write_text("x,y,theta\n0,6,0\n1,6,0\n")
    assert main(["evaluate", str(FREE), str(side), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["valid"] is False and m["drivable"] is False and m["collision_free"] is True
    assert m["problems"].startswith("slip 90.0 deg > 2 at pose 0")
    t = np.radians(8.0)
    run = 0.5 / np.tan(t)
    zig = np.array(
        [[0, 6, 0], [0, 6, -t], [0.5, 6 + run, -t], [0.5, 6 + run, t], [1, 6, t], [1, 6, 0]]
    )
    f = tmp_path / "zig.csv"
    write_path_csv(f, zig)
    assert main(["evaluate", str(FREE), str(f), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["valid"] is True and m["drivable"] is True and m["problems"] == ""
    assert m["pivots"] == 3 and m["cusps"] == 1


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", "empty file"),
        ("a,b,c\n1,2,3\n", "line 1: header must be x,y,theta"),
        ("x,y,theta\n1,2\n", "line 2: expected 3 columns (got 2)"),
        ("x,y,theta\n0,5,0\n1,2,3,4\n", "line 3: expected 3 columns (got 4)"),
        ("x,y,theta\n0,5,nan\n", "line 2: non-finite value"),
        ("x,y,theta\n0,5,inf\n", "line 2: non-finite value"),
        ("x,y,theta\n0,five,0\n", "line 2: not a number"),
        ("x,y,theta\n", "no poses after the header"),
    ],
)
def test_malformed_csv(tmp_path, capsys, text, expected):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    code = main(["evaluate", str(FREE), str(f)])
    _, err = capsys.readouterr()
    assert code == 2
    assert err.strip().startswith("bad.csv: ") and expected in err
    assert len(err.strip().splitlines()) == 1


def test_binary_missing_and_directory(tmp_path, capsys):
    b = tmp_path / "b.csv"
    b.write_bytes(b"\xff\xfe\x00")
    for target, expected in [
        (b, "not UTF-8"),
        (tmp_path / "no.csv", "no such file"),
        (tmp_path, "is a directory"),
    ]:
        assert main(["evaluate", str(FREE), str(target)]) == 2
        err = capsys.readouterr().err
        assert expected in err and len(err.strip().splitlines()) == 1


def test_unknown_query_suggests(tmp_path, capsys):
    f, _ = straight(tmp_path)
    assert main(["evaluate", str(FREE), str(f), "--query", "D1->01"]) == 2
    assert "did you mean 'D1->O1'" in capsys.readouterr().err


def test_bad_scenario_is_reported_not_raised(tmp_path, capsys):
    f, _ = straight(tmp_path)
    assert main(["evaluate", str(tmp_path / "none.toml"), str(f)]) == 2
    assert "no such file" in capsys.readouterr().err


def test_csv_round_trip(tmp_path):
    p = np.random.default_rng(0).normal(size=(20, 3))
    write_path_csv(tmp_path / "r.csv", p)
    assert np.array_equal(read_path_csv(tmp_path / "r.csv"), p)
