"""The scenario generator: determinism, files that pass check, exactly valid queries, --set."""

from __future__ import annotations

import math
import random
import tomllib

import numpy as np
import pytest
import shapely
from helpers import SCENARIOS, generated_tunnel_problems

from tunnelbench.bench import generate as gen
from tunnelbench.bench.cli import main
from tunnelbench.bench.scenario import load_scenario


def run_generate(tmp_path, kind, count, seed, *sets, out="out"):
    argv = ["generate", kind, "--count", str(count), "--seed", str(seed)]
    argv += ["--out", str(tmp_path / out)]
    for s in sets:
        argv += ["--set", s]
    return main(argv), sorted((tmp_path / out).glob("*.toml"))


@pytest.fixture(scope="module")
def drifts(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("drifts")
    code, files = run_generate(tmp, "drift", 6, 7)
    assert code == 0
    return files


@pytest.fixture(scope="module")
def networks(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("networks")
    code, files = run_generate(tmp, "network", 5, 11)
    assert code == 0
    return files


# ----- determinism -----------------------------------------------------------------
@pytest.mark.parametrize("kind", ["drift", "network"])
def test_the_same_seed_gives_the_same_files_byte_for_byte(tmp_path, kind):
    _, a = run_generate(tmp_path, kind, 3, 5, out="a")
    _, b = run_generate(tmp_path, kind, 3, 5, out="b")
    _, c = run_generate(tmp_path, kind, 3, 6, out="c")
    assert [f.name for f in a] == [f.name for f in b] and len(a) == 3
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(a, b, strict=True))
    # Another seed gives other tunnels.
    assert all(
        x.read_text().split("[tunnel]")[1] != y.read_text().split("[tunnel]")[1]
        for x, y in zip(a, c, strict=True)
    )


def test_instance_k_does_not_depend_on_the_count(tmp_path):
    _, two = run_generate(tmp_path, "drift", 2, 9, out="two")
    _, four = run_generate(tmp_path, "drift", 4, 9, out="four")
    assert [f.read_bytes() for f in two] == [f.read_bytes() for f in four[:2]]


def test_each_file_records_generator_version_seed_instance_and_parameters(drifts):
    for k, path in enumerate(drifts):
        text = path.read_text()
        data = tomllib.loads(text)
        source = data["metadata"]["source"]
        digest = gen.parameters_digest("drift", gen.resolve_parameters("drift", {}))
        assert (
            source
            == f"tunnelbench generate drift, version 2, seed 7, params {digest}, instance {k}"
        )
        assert gen.parse_source(source) == (source.rsplit(", instance", 1)[0], k)
        for name in gen.parameter_names("drift"):
            assert f"#   {name} = " in text
        assert data["run"] == {"repeats": 1}
        assert data["robot"] == {"preset": "roadheader-table2"}


def test_field_and_metrics_are_those_of_the_paper_scenario():
    paper = tomllib.loads((SCENARIOS / "paper-obstacle-free.toml").read_text())
    assert paper["field"] == gen.FIELD, "bump GENERATOR_VERSION when copying the new values"
    assert {k: paper["metrics"][k] for k in gen.METRICS} == gen.METRICS
    assert paper["robot"] == gen.ROBOT


# ----- every file passes check, every query is exactly valid ---------------------------
def test_every_generated_file_passes_check(drifts, networks, capsys):
    assert main(["check", *map(str, drifts + networks)]) == 0
    out = capsys.readouterr()
    assert out.err == "" and out.out.count(": ok (") == len(drifts) + len(networks)


def free_space(scene):
    free = scene.map.region
    for o in scene.obstacles:
        free = free.difference(o.geometry)
    return free


def test_query_poses_are_exactly_valid_by_an_independent_oracle(drifts, networks):
    turns = 0
    for path in drifts + networks:
        sc = load_scenario(path)
        scene, free = sc.scene, free_space(sc.scene)
        poses = np.array([p for q in sc.queries for p in (q.start, q.goal)])
        turns += sum(q.name.startswith("turn") for q in sc.queries)
        footprints = shapely.polygons(scene.outline(poses))
        # The footprint lies in the free space, clear of it by the generator's margin.
        assert shapely.within(footprints, free).all(), path.name
        gap = shapely.distance(footprints, free.boundary)
        assert (gap >= gen.PARAMETERS["query_clearance_min"].default - 1e-6).all(), path.name
        assert not scene.collides(poses).any()
        # Within the heading limit of the local axis, facing along it where no junction lifts it.
        assert (scene.heading_offset(poses) <= scene.footprint.theta_max).all()
        outside = ~scene.map.in_junction(poses[:, :2])
        assert (scene.heading_offset(poses[outside]) < 1e-3).all()
    assert turns > 0  # the network files turn into cross-cuts


def test_generated_tunnels_are_clean_and_fcl_agrees_with_shapely(drifts, networks):
    # One valid polygon without zero-width rock, cross-cuts that start on the main
    # drift's axis, every chamfer cut, FCL = shapely near the walls (200 files:
    # tests/test_generated_geometry.py).
    problems = []
    for k, path in enumerate(drifts + networks):
        problems += generated_tunnel_problems(load_scenario(path), np.random.default_rng(k))
    assert problems == []


def test_cross_cuts_start_on_a_vertex_written_into_the_main_centre_line(networks):
    for path in networks:
        main, *cross_cuts = tomllib.loads(path.read_text())["tunnel"]["drifts"]
        assert all(cc["centreline"][0] in main["centreline"] for cc in cross_cuts)


def test_a_network_whose_chamfer_cannot_be_cut_is_drawn_again(tmp_path, monkeypatch):
    drawn = gen._network_tunnel
    calls = []

    def first_with_a_chamfer_too_long(rng, p):
        drifts, chamfers = drawn(rng, p)
        if not calls:
            chamfers[0] = {**chamfers[0], "legs": 500.0}
        calls.append(len(chamfers))
        return drifts, chamfers

    monkeypatch.setattr(gen, "_network_tunnel", first_with_a_chamfer_too_long)
    code, files = run_generate(tmp_path, "network", 1, 11)
    assert code == 0 and len(files) == 1 and len(calls) == 2
    chamfers = tomllib.loads(files[0].read_text())["tunnel"]["chamfers"]
    assert all(c["legs"] <= 3.0 for c in chamfers)


def test_obstacles_stand_against_a_wall_and_keep_the_passage(drifts, networks):
    passage = gen.PARAMETERS["passage_min"].default
    gap_max = gen.PARAMETERS["equipment_gap_max"].default
    kinds = set()
    for path in drifts + networks:
        scene = load_scenario(path).scene
        rock = shapely.box(*scene.map.region.buffer(10).bounds).difference(scene.map.region)
        geoms = [o.geometry for o in scene.obstacles]
        for o in scene.obstacles:
            kinds.add(o.kind)
            wall = shapely.distance(o.geometry, rock)
            if o.kind == "box":
                assert 0 < wall <= gap_max + 1e-3, (path.name, o.name, wall)
            else:  # a pile's base lies in the rock
                assert shapely.intersects(o.geometry, rock), (path.name, o.name)
        for i, a in enumerate(geoms):
            for b in geoms[i + 1 :]:
                assert shapely.distance(a, b) >= passage - 1e-6
    assert kinds == {"box", "polygon"}


def test_a_drift_has_the_drawn_bends_and_a_network_its_cross_cuts(drifts, networks):
    for path in drifts:
        (drift,) = tomllib.loads(path.read_text())["tunnel"]["drifts"]
        assert 2 <= len(drift["centreline"]) - 2 <= 4
        assert 5.5 <= drift["width"] <= 7.0 and 15 <= drift["bend_radius"] <= 40
    for path in networks:
        tunnel = tomllib.loads(path.read_text())["tunnel"]
        assert 3 <= len(tunnel["drifts"]) <= 4 and tunnel["junction_margin"] == 2.0
        sc = load_scenario(path)
        assert not sc.scene.map.junctions.is_empty
        main_w = tunnel["drifts"][0]["width"]
        assert all(d["width"] <= main_w for d in tunnel["drifts"][1:])


# ----- --set ----------------------------------------------------------------------------
def test_set_overrides_a_parameter_and_is_recorded(tmp_path):
    code, files = run_generate(
        tmp_path,
        "drift",
        2,
        3,
        "bends_min=3",
        "bends_max=3",
        "equipment_per_100m=0",
        "piles_per_100m=0",
        "queries=3",
    )
    assert code == 0 and len(files) == 2
    for path in files:
        data = tomllib.loads(path.read_text())
        assert len(data["tunnel"]["drifts"][0]["centreline"]) == 5
        assert data.get("obstacles", []) == [] and len(data["queries"]) == 3
        assert "--set bends_max, bends_min, equipment_per_100m, piles_per_100m, queries" in (
            path.read_text()
        )
    # Other parameters, other digest, other names: two runs never collide.
    assert "-s3-" in files[0].name and files[0].name != "gen-drift-s3-0000.toml"


@pytest.mark.parametrize(
    ("kind", "sets", "expected"),
    [
        ("drift", ["bend_min=3"], "--set: unknown parameter 'bend_min' for drift; did you mean"),
        ("drift", ["turn_share=0.2"], "--set: unknown parameter 'turn_share' for drift"),
        ("drift", ["bends_min=2.5"], "--set bends_min: must be an integer (got 2.5)"),
        ("drift", ["width_min=abc"], "--set width_min: must be a number (got 'abc')"),
        ("drift", ["width_min=-1"], "--set width_min: must be >= 2 (got -1)"),
        ("drift", ["bends_max=1"], "--set bends_max: must be >= bends_min = 2 (got 1)"),
        ("network", ["turn_share=2"], "--set turn_share: must lie in [0, 1] (got 2)"),
        ("drift", ["bend_radius_min=3"], "--set bend_radius_min: must exceed width_max / 2"),
        ("drift", ["bend_angle_max_deg=80"], "--set heading_spread_max_deg: must be at least"),
        ("drift", ["nokey"], "--set: expected key=value"),
    ],
)
def test_set_errors_are_one_line_and_exit_2(tmp_path, capsys, kind, sets, expected):
    code, files = run_generate(tmp_path, kind, 1, 0, *sets)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and files == []
    assert len(err) == 1 and err[0].startswith(expected), err


def test_unknown_kind_and_bad_count_are_one_line(tmp_path, capsys):
    assert main(["generate", "tunnel", "--count", "1", "--seed", "0", "--out", str(tmp_path)]) == 2
    assert "invalid choice: 'tunnel'" in capsys.readouterr().err
    code, _ = run_generate(tmp_path, "drift", 0, 0)
    assert code == 2 and capsys.readouterr().err.strip() == (
        "generate: --count must be at least 1 (got 0)"
    )


def test_an_impossible_query_is_skipped_with_a_message(tmp_path, capsys):
    # No pose of a 7 m drift has 3 m of clearance: every query and instance is given up.
    code, files = run_generate(
        tmp_path, "drift", 1, 0, "query_clearance_min=3", "attempts=2", "piles_per_100m=0"
    )
    out = capsys.readouterr()
    assert code == 0 and files == []
    assert "wrote 0 of 1 drift scenario files" in out.out
    assert "gen-drift-s0-" in out.err and "skipped after 2 draws (no query could be placed)" in (
        out.err
    )


def test_a_query_that_cannot_be_placed_is_skipped_and_named_in_the_file(
    tmp_path, capsys, monkeypatch
):
    # No turn can be drawn: the turn queries are skipped, the others kept.
    monkeypatch.setattr(gen, "_draw_turn", lambda rng, p, scene: None)
    code, files = run_generate(tmp_path, "network", 1, 4, "queries=4", "attempts=5")
    assert code == 0 and len(files) == 1
    text = files[0].read_text()
    names = [q["name"] for q in tomllib.loads(text)["queries"]]
    skipped = [line for line in text.splitlines() if "skipped after 5 draws" in line]
    assert names and all(n.startswith("along-") for n in names)
    assert len(names) + len(skipped) == 4
    err = capsys.readouterr().err
    assert all(line.split("#   ")[1] in err for line in skipped)


# ----- the TOML writer --------------------------------------------------------------------
def test_floats_and_strings_round_trip_exactly():
    rnd = random.Random(0)
    floats = [rnd.uniform(-1e4, 1e4) for _ in range(200)] + [1e-300, 5e-324, 1e16, -0.0, 0.1]
    strings = ['say "hi"', "back\\slash", "tab\tnew\nline", "bell\x07del\x7f", "ünïcode ✓"]
    data = {
        "a": floats,
        "b": strings,
        "t": {"n": 3, "flag": True, "s": "x"},
        "rows": [{"p": [[1.5, 2.0]], "name": "r1"}, {"p": [[0.0, -3.25]], "name": "r2"}],
    }
    back = tomllib.loads(gen.toml_dumps(data))
    assert back == data
    assert all(
        math.copysign(1, x) == math.copysign(1, y) for x, y in zip(back["a"], floats, strict=True)
    )
    with pytest.raises(ValueError, match="cannot write"):
        gen.toml_value(math.inf)


def test_docs_list_every_parameter_with_its_default():
    from helpers import ROOT

    rows = {}
    for line in (ROOT / "docs" / "generator.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 4 and cells[0].startswith("`"):
            keys = [k.strip(" `") for k in cells[0].split(",")]
            values = [float(v) for v in cells[1].split(",")]
            rows |= dict(zip(keys, values, strict=True))
    assert rows == {k: float(p.default) for k, p in gen.PARAMETERS.items()}


def test_other_scenario_files_in_the_folder_are_pointed_out(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "old.toml").write_text("")
    code, _ = run_generate(tmp_path, "drift", 1, 0)
    assert code == 0
    assert "also holds 1 other .toml file(s) (e.g. old.toml)" in capsys.readouterr().err
