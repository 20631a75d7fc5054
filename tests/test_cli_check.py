"""`tunnelbench check`: every error path gives exit 2 and one line per problem."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tunnelbench.bench.cli import main

ROOT = Path(__file__).resolve().parents[1]
FREE = (ROOT / "scenarios" / "paper-obstacle-free.toml").read_text()


def run(capsys, *args):
    code = main(["check", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text) if isinstance(text, str) else p.write_bytes(text)
    return p


def test_bundled_scenarios_are_ok(capsys):
    code, out, err = run(capsys, *sorted((ROOT / "scenarios").glob("*.toml")))
    assert code == 0 and err == ""
    assert "paper-obstacle-free.toml: ok" in out and "paper-obstacles.toml: ok" in out


def test_negative_width_names_file_and_key(tmp_path, capsys):
    p = write(tmp_path, "paper-x.toml", FREE.replace("width = 6.0", "width = -1"))
    code, out, err = run(capsys, p)
    assert code == 2 and out == ""
    assert err.strip() == "paper-x.toml: tunnel.width: must be > 0 (got -1)"


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("eta_road1 = 10.0", "eta_road1 = nan", "field.eta_road1: must be a finite number"),
        ("eta_road1 = 10.0", "eta_road1 = inf", "field.eta_road1: must be a finite number"),
        ("width = 6.0", 'width = "6"', "tunnel.width: must be a number"),
        ("psi = 1.0", "psi = 1.0\npsy = 2.0", "field.psy: unknown key"),
        ("[metrics]", "[metrix]", "metrix: unknown key"),
        ("schema_version = 1", "schema_version = 3", "schema_version: must be 1 or 2"),
        (
            'predictor = "exact"',
            'predictor = "fast"',
            "field.predictor: must be 'exact' or 'paper'",
        ),
        (
            'preset = "roadheader-table2"',
            'preset = "roadheader-table2"\nmotion = "flying"',
            "robot.motion: must be 'tracked' or 'holonomic' (got 'flying')",
        ),
        (
            'preset = "roadheader-table2"',
            'preset = "roadheader-table2"\nmax_slip_deg = 95.0',
            "robot.max_slip_deg: must be < 90 (got 95)",
        ),
        (
            'preset = "roadheader-table2"',
            'preset = "roadheader-table2"\npivot = "yes"',
            "robot.pivot: must be true or false (got 'yes')",
        ),
        (
            'preset = "roadheader-table2"',
            'preset = "roadheader-table2"\nmin_turn_radius = 0.0',
            "robot.min_turn_radius: must be > 0 (got 0)",
        ),
        (
            'preset = "roadheader-table2"',
            "W_b = 3.5\nL_c = 0.8\nL_a = 4.0\nL_b1 = 3.25\nL_b2 = 1.325\nW_bc = 1.0\n"
            "theta_max_deg = 20.0",
            "robot: needs a preset or all of",
        ),
        (
            "range = [2.0, 14.0]",
            "range = [14.0, 2.0]",
            "tunnel: range: must satisfy 0 <= start < end",
        ),
        ("t = 0.8 ", "t = 3.5 ", "field.t: must be below half the tunnel width"),
        ("U_in = 60.0", "U_in = 50.0", "field.U_in: must exceed U_f"),
        ("start = [-0.5, 5.0, 0.0]", "start = [-0.5, 5.0]", "queries[0].start: needs at least 3"),
        ('name = "O1->M"', 'name = "D1->O1"', "query names must be unique"),
    ],
)
def test_schema_errors(tmp_path, capsys, old, new, expected):
    assert old in FREE
    p = write(tmp_path, "s.toml", FREE.replace(old, new, 1))
    code, out, err = run(capsys, p)
    assert code == 2 and out == ""
    assert expected in err, err
    assert all(line.startswith("s.toml: ") for line in err.strip().splitlines())


def test_missing_section(tmp_path, capsys):
    start = FREE.index("[field]")
    end = FREE.index("[metrics]")
    p = write(tmp_path, "s.toml", FREE[:start] + FREE[end:])
    code, _, err = run(capsys, p)
    assert code == 2 and err.strip() == "s.toml: field: missing"


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            "start = [-0.5, 5.0, 0.0]",
            "start = [-2.5, 5.0, 0.0]",
            "queries[0].start (D1->O1): collides with the scene (clearance -1.2500 m)",
        ),
        (
            "goal = [-0.67, 11.2, 0.0]",
            "goal = [-0.67, 11.2, 25.0]",
            "queries[0].goal (D1->O1): heading 25 deg breaks the limit of +-20 deg",
        ),
        (
            "start = [-0.5, 5.0, 0.0]",
            "start = [-0.5, 15.0, 0.0]",
            "queries[0].start (D1->O1): (-0.5, 15) lies outside the tunnel",
        ),
        (
            "start = [-0.5, 5.0, 0.0]",
            "start = [-3.5, 5.0, 0.0]",
            "queries[0].start (D1->O1): (-3.5, 5) lies outside the tunnel",
        ),
    ],
)
def test_query_poses_are_checked(tmp_path, capsys, old, new, expected):
    p = write(tmp_path, "q.toml", FREE.replace(old, new, 1))
    code, _, err = run(capsys, p)
    assert code == 2
    assert expected in err, err
    assert "clearance" in err


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("", "e.toml: schema_version: missing"),
        (b"\xff\xfe\x00binary\x9c", "e.toml: not UTF-8 text"),
        ("schema_version = 1\n[tunnel\nwidth = 1\n", "TOML syntax error"),
        ("schema_version = 1\nmetadata = 3\n", "e.toml: metadata: must be a table"),
    ],
)
def test_unreadable_files(tmp_path, capsys, content, expected):
    p = write(tmp_path, "e.toml", content)
    code, _, err = run(capsys, p)
    assert code == 2 and expected in err
    if expected == "TOML syntax error":
        assert "line 2" in err


def test_directory_and_missing_file(tmp_path, capsys):
    code, _, err = run(capsys, tmp_path, tmp_path / "nope.toml")
    assert code == 2
    lines = err.strip().splitlines()
    assert lines == [
        f"{tmp_path}: is a directory, not a scenario file",
        f"{tmp_path / 'nope.toml'}: no such file",
    ]


def test_mixed_files_report_each(tmp_path, capsys):
    bad = write(tmp_path, "bad.toml", FREE.replace("width = 6.0", "width = 0"))
    code, out, err = run(capsys, ROOT / "scenarios" / "paper-obstacles.toml", bad)
    assert code == 2
    assert "paper-obstacles.toml: ok" in out and "bad.toml: tunnel.width" in err


def test_console_script_never_prints_a_traceback(tmp_path):
    junk = write(tmp_path, "junk.toml", b"\x00\x01\x02" * 50)
    res = subprocess.run(
        [sys.executable, "-m", "tunnelbench.bench.cli", "check", str(junk), str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 2


def test_usage_error_is_one_line(capsys):
    code = main(["check"])
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_preset_keys_can_be_overridden(tmp_path):
    from tunnelbench.bench.scenario import load_scenario

    text = FREE.replace(
        'preset = "roadheader-table2"',
        'preset = "roadheader-table2"\nW_b = 3.0\nreverse = false\nmin_turn_radius = 6.0',
        1,
    )
    sc = load_scenario(write(tmp_path, "s.toml", text))
    assert sc.scene.footprint.W_b == 3.0 and sc.scene.footprint.L_a == 4.0
    m = sc.scene.motion
    assert (m.kind, m.reverse, m.pivot, m.min_turn_radius, m.max_slip_deg) == (
        "tracked",
        False,
        True,
        6.0,
        2.0,
    )
