"""`tunnelbench check` never hangs: numbers beyond the sane ranges and tunnels too large
to build quickly are rejected before anything grows with them (bench/limits.py)."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from helpers import ROOT, SCENARIOS

from tunnelbench.bench.cli import main

JUNCTION = (SCENARIOS / "mine-junction.toml").read_text()
FREE = (SCENARIOS / "paper-obstacle-free.toml").read_text()
MAIN = "centreline = [[0.0, 0.0], [0.0, 100.0]]"
# The timeout only guards the suite: a check must answer within 5 s, and the times
# measured here are a second or two (printed with -s). Tests must not depend on the
# machine's speed, hence the generous bound.
TIMEOUT_S = 30


def check_subprocess(path):
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-m", "tunnelbench.bench.cli", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        cwd=path.parent,
    )
    elapsed = time.perf_counter() - t0
    print(f"check {path.name}: exit {res.returncode} in {elapsed:.2f} s")
    return res


def check(capsys, path):
    code = main(["check", str(path)])
    out, err = capsys.readouterr()
    return code, out, err.strip()


@pytest.mark.parametrize(
    ("new", "expected"),
    [
        (
            "centreline = [[0.0, 0.0], [-1e9, 100.0]]",
            "tunnel.drifts[0].centreline[1]: |x| must be <= 1e6 m (got -1e+09)",
        ),
        (
            "centreline = [[0.0, 0.0], [1e9, 100.0]]",
            "tunnel.drifts[0].centreline[1]: |x| must be <= 1e6 m (got 1e+09)",
        ),
        (
            "centreline = [[0.0, 0.0], [0.0, 1e300]]",
            "tunnel.drifts[0].centreline[1]: |y| must be <= 1e6 m (got 1e+300)",
        ),
        (
            f"{MAIN}\nwidth = 1e6\nbend_radius = 0.0",
            "tunnel.drifts[0].width: must be <= 100 m (got 1e+06)",
        ),
        (
            "centreline = [[0.0, 0.0], [inf, 100.0]]",
            "tunnel.drifts[0].centreline[1][0]: must be a finite number (got inf)",
        ),
        (
            "centreline = [[0.0, nan], [0.0, 100.0]]",
            "tunnel.drifts[0].centreline[0][1]: must be a finite number (got nan)",
        ),
    ],
    ids=["x=-1e9", "x=+1e9", "y=1e300", "width=1e6", "inf", "nan"],
)
def test_huge_numbers_answer_exit_2_within_seconds(tmp_path, new, expected):
    old = f"{MAIN}\nwidth = 6.0" if "width" in new else MAIN
    assert old in JUNCTION
    text = JUNCTION.replace(old, new, 1)
    path = tmp_path / "mine-junction.toml"
    path.write_text(text)
    res = check_subprocess(path)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.strip() == f"mine-junction.toml: {expected}"


@pytest.mark.parametrize(
    ("text", "old", "new", "expected"),
    [
        (FREE, "start = [-0.5, 5.0, 0.0]", "start = [-2e6, 5.0, 0.0]", "queries[0].start: |x|"),
        (FREE, "start = [-0.5, 5.0, 0.0]", "start = [0, 5.0, 720.0]", "theta must be within"),
        (FREE, "length = 3000.0", "length = 2e6", "tunnel.length: must be <= 1e6 m (got 2e+06)"),
        (FREE, "width = 6.0", "width = 1e300", "tunnel.width: must be <= 100 m (got 1e+300)"),
        (JUNCTION, "corner = [3.0, 47.0]", "corner = [3.0, -4.7e7]", "chamfers[0].corner: |y|"),
        (JUNCTION, "legs = 0.0", "legs = 1e300", "tunnel.chamfers[0].legs: must be <= 1e6 m"),
        (
            JUNCTION,
            "junction_margin = 3.0",
            "junction_margin = 3.0\narc_tolerance = 1e-300",
            "tunnel.arc_tolerance: must be >= 1e-4 m (got 1e-300)",
        ),
        (FREE, "paper_grid = 0.1", "paper_grid = 1e-9", "field.paper_grid: must be 0 or >= 1e-4"),
        (
            FREE,
            'preset = "roadheader-table2"',
            'preset = "roadheader-table2"\nL_a = 1e300',
            "robot.L_a: must be <= 1e6 m",
        ),
    ],
)
def test_every_kind_of_number_has_a_range(tmp_path, capsys, text, old, new, expected):
    assert old in text
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new, 1))
    code, out, err = check(capsys, path)
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("s.toml: ")
    assert expected in err, err


def test_obstacle_coordinates_have_a_range(tmp_path, capsys):
    parked = (SCENARIOS / "mine-parked.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(parked.replace("y = 50.0", "y = -3e9", 1))
    code, _, err = check(capsys, path)
    assert code == 2 and err == "p.toml: obstacles[0].box.y: |y| must be <= 1e6 m (got -3e+09)"


def test_outline_vertices_have_a_range(tmp_path, capsys):
    (tmp_path / "far.wkt").write_text("POLYGON ((-3 0, 3 0, 3 2e7, -3 100, -3 0))")
    path = tmp_path / "far.toml"
    path.write_text(outline_scenario("far.wkt"))
    code, _, err = check(capsys, path)
    assert code == 2
    assert err == "far.toml: tunnel.outline: far.wkt: vertex 2: |y| must be <= 1e6 m (got 2e+07)"


def outline_scenario(outline, axes=""):
    """The README's panel walk-through on another outline file."""
    readme = (ROOT / "README.md").read_text()
    toml = readme[readme.index("# panel.toml\n") :]
    toml = toml[len("# panel.toml\n") : toml.index("```")]
    return toml.replace('outline = "panel.wkt"', f'outline = "{outline}"\n{axes}')


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        (MAIN, "centreline = [[0.0, 0.0], [0.0, 900000.0]]", "tunnel.drifts: too large"),
        (
            MAIN,
            "centreline = [[0.0, 0.0], [0.0, 60.0], [400000.0, 60.0], [400000.0, 900000.0]]"
            "\nbend_radius = 100000.0",
            "tunnel.drifts: too large",
        ),
    ],
    ids=["900 km drift", "arcs of 100 km radius"],
)
def test_tunnels_too_large_to_build_are_rejected(tmp_path, capsys, old, new, key):
    path = tmp_path / "big.toml"
    path.write_text(JUNCTION.replace(old, new, 1).replace("junction_margin = 3.0", "", 1))
    t0 = time.perf_counter()
    code, _, err = check(capsys, path)
    assert code == 2 and time.perf_counter() - t0 < TIMEOUT_S
    assert err.startswith(f"big.toml: {key} to build quickly"), err
    assert "pieces for exact collision" in err


def test_long_corridor_is_rejected_before_it_is_built(tmp_path, capsys):
    path = tmp_path / "corridor.toml"
    path.write_text(FREE.replace("length = 3000.0", "length = 1e6", 1))
    code, _, err = check(capsys, path)
    assert code == 2 and err.startswith("corridor.toml: tunnel.length: too large to build")


def test_many_chamfers_on_a_large_tunnel_are_rejected(tmp_path, capsys):
    chamfers = "".join(
        f"[[tunnel.chamfers]]\ncorner = [3.0, {100.0 + k}]\nlegs = 1.0\n\n" for k in range(20)
    )
    text = JUNCTION.replace(MAIN, "centreline = [[0.0, 0.0], [0.0, 150000.0]]", 1)
    text = text.replace("[robot]", chamfers + "[robot]", 1)
    path = tmp_path / "cuts.toml"
    path.write_text(text)
    code, _, err = check(capsys, path)
    assert code == 2 and err.startswith("cuts.toml: tunnel.chamfers: too many"), err


def test_outline_without_axes_needs_axes_when_its_medial_axis_is_costly(tmp_path, capsys):
    (tmp_path / "long.wkt").write_text("POLYGON ((-3 0, 3 0, 3 5000, -3 5000, -3 0))")
    path = tmp_path / "long.toml"
    path.write_text(outline_scenario("long.wkt"))
    code, _, err = check(capsys, path)
    assert code == 2 and err.startswith("long.toml: tunnel.axes: needed"), err
    axes = '[[tunnel.axes]]\nname = "main"\ncentreline = [[0.0, 0.0], [0.0, 5000.0]]\n'
    text = outline_scenario("long.wkt").replace("[robot]", axes + "\n[robot]", 1)
    path.write_text(text)
    code, out, err = check(capsys, path)
    assert code == 0 and out.strip() == "long.toml: ok (2 queries)", err


def test_the_largest_tunnel_allowed_is_checked_within_seconds(tmp_path):
    """Just below the cap of wall pieces: a 155 km drift for the roadheader."""
    path = tmp_path / "largest.toml"
    path.write_text(JUNCTION.replace(MAIN, "centreline = [[0.0, 0.0], [0.0, 155000.0]]", 1))
    res = check_subprocess(path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "largest.toml: ok (2 queries)"


def test_generate_refuses_parameters_beyond_the_ranges(tmp_path, capsys):
    sets = ["--set", "straight_min=1e9", "--set", "straight_max=1e9"]
    code = main(["generate", "drift", "--count", "1", "--seed", "1", "--out", str(tmp_path), *sets])
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "check rejects" in err and "|y| must be <= 1e6 m" in err


def test_files_too_large_or_too_long_are_rejected(tmp_path, capsys):
    big = tmp_path / "big.toml"
    big.write_text(JUNCTION + "#" * 1_000_001 + "\n")
    code, _, err = check(capsys, big)
    size = big.stat().st_size
    assert code == 2 and err == (
        f"big.toml: {size} bytes is too large for a scenario file (at most 1000000)"
    )
    queries = "".join(
        f'[[queries]]\nname = "q{k}"\nstart = [0.0, 10.0, 0.0]\ngoal = [0.0, 20.0, 0.0]\n\n'
        for k in range(1001)
    )
    many = tmp_path / "many.toml"
    many.write_text(JUNCTION[: JUNCTION.index("[[queries]]")] + queries)
    code, _, err = check(capsys, many)
    assert code == 2 and err == "many.toml: queries: needs at most 1000 item(s) (got 1001)"
    drifts = "".join(
        f'[[tunnel.drifts]]\nname = "d{k}"\ncentreline = [[{k}, 0], [{k}, 9]]\nwidth = 3.0\n'
        for k in range(201)
    )
    text = JUNCTION.replace("[[tunnel.drifts]]", drifts + "[[tunnel.drifts]]", 1)
    wide = tmp_path / "wide.toml"
    wide.write_text(text)
    code, _, err = check(capsys, wide)
    assert code == 2 and err == "wide.toml: tunnel.drifts: needs at most 200 item(s) (got 203)"
