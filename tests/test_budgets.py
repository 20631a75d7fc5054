"""Budgets that follow the route: budget = budget_s_min + budget_s_per_m x route length."""

from __future__ import annotations

import pytest
from helpers import SCENARIOS

from tunnelbench.bench import runner
from tunnelbench.bench.cli import describe_planner, main
from tunnelbench.bench.errors import UserError
from tunnelbench.bench.execute import planner_budget, planner_settings, route_length
from tunnelbench.bench.scenario import load_scenario, load_scenario_variants

JUNCTION = (SCENARIOS / "mine-junction.toml").read_text()
PER_M = "[planners.pf-astar]\nbudget_s_min = 1.5\nbudget_s_per_m = 0.01\n"


def scenario(tmp_path, extra, text=JUNCTION, name="b.toml"):
    path = tmp_path / name
    path.write_text(text.replace("[run]", f"{extra}\n[run]", 1))
    return path


def test_the_budget_follows_the_route(tmp_path):
    sc = load_scenario(scenario(tmp_path, PER_M))
    q = sc.query("turn-right")
    length, routed = route_length(sc, q)
    assert routed and length == pytest.approx(
        sc.scene.map.route(q.start_pose[:2], q.goal_pose[:2]).length
    )
    params, budget = planner_settings(sc, "pf-astar", {}, q)
    assert "budget_s_min" not in params and "budget_s_per_m" not in params
    assert budget == pytest.approx(1.5 + 0.01 * length, abs=1e-3)
    # Other planners keep theirs: the file's constant, or the default.
    assert planner_settings(sc, "hybrid-astar", {}, q)[1] == 6.0
    assert planner_settings(sc, "grid-astar", {}, q)[1] == 10.0
    # A variant's budget keys replace the file's rule whole.
    assert planner_settings(sc, "pf-astar", {"budget_s": 3.0}, q)[1] == 3.0
    # A per-metre rule needs the query.
    with pytest.raises(ValueError, match="needs the query"):
        planner_settings(sc, "pf-astar")


def test_without_a_route_the_straight_line_counts_and_is_named(tmp_path, capsys):
    # Two parallel drifts that never meet: no chain of axes joins them.
    text = JUNCTION.replace(
        "centreline = [[0.0, 50.0], [60.0, 50.0]]", "centreline = [[30.0, 0.0], [30.0, 100.0]]"
    ).replace("goal = [30.0, 50.0, -90.0]", "goal = [30.0, 60.0, 0.0]")
    text = text[: text.index("[[tunnel.chamfers]]")] + text[text.index("[robot]") :]
    text = text[: text.index('[[queries]]\nname = "back-out"')] + text[text.index("# Budgets") :]
    sc = load_scenario(scenario(tmp_path, PER_M, text, "apart.toml"))
    q = sc.query("turn-right")
    length, routed = route_length(sc, q)
    assert not routed and length == pytest.approx(30.0 * 2**0.5)
    b = planner_budget(sc, "pf-astar", {}, q)
    assert b.straight_line and "straight line" in b.rule
    assert b.seconds == pytest.approx(1.5 + 0.01 * length, abs=1e-3)
    runner.build_matrix([sc.path], planners=["pf-astar"], repeats=1)
    err = capsys.readouterr().err
    assert "no chain of drift axes joins start and goal" in err and "pf-astar" in err


def test_records_carry_the_budget_of_each_query():
    """long-drift.toml: the swept length sets each run's budget."""
    m = runner.build_matrix([SCENARIOS / "long-drift.toml"], planners=["pf-astar"], repeats=1)
    by_length = {t["sweep"]["queries.0.goal.1"]: t["budget_s"] for t in m.tasks}
    sc = load_scenario_variants(SCENARIOS / "long-drift.toml")[0]
    low = sc.planners["pf-astar"]["budget_s_min"]
    per_m = sc.planners["pf-astar"]["budget_s_per_m"]
    assert by_length == {v: pytest.approx(low + per_m * v, abs=1e-3) for v in by_length}
    assert by_length[1000.0] > 2 * by_length[50.0]
    assert all(isinstance(t["budget_s"], float) for t in m.tasks)
    # --budget-s beats every rule
    m = runner.build_matrix(
        [SCENARIOS / "long-drift.toml"], planners=["pf-astar"], repeats=1, budget_s=0.5
    )
    assert {t["budget_s"] for t in m.tasks} == {0.5}


def test_the_network_gives_the_1_km_relocation_the_longest_budgets():
    sc = load_scenario(SCENARIOS / "mine-network.toml")
    for planner in ("pf-astar", "hybrid-astar", "ompl-rrtconnect", "ompl-bitstar"):
        budgets = {q.name: planner_settings(sc, planner, {}, q)[1] for q in sc.queries}
        assert max(budgets, key=budgets.get) == "relocate-1km", (planner, budgets)
        assert budgets["relocate-1km"] > 2.5 * budgets["into-xc1"]


@pytest.mark.parametrize(
    ("table", "expected"),
    [
        (
            "budget_s_min = 1.0\nbudget_s_per_m = -0.01",
            "planners.pf-astar.budget_s_per_m: must be a finite number > 0 (got -0.01)",
        ),
        (
            "budget_s_min = 1.0\nbudget_s_per_m = nan",
            "planners.pf-astar.budget_s_per_m: must be a finite number > 0 (got nan)",
        ),
        (
            'budget_s_min = "1"\nbudget_s_per_m = 0.01',
            "planners.pf-astar.budget_s_min: must be a number of s (got '1')",
        ),
        (
            "budget_s_min = true\nbudget_s_per_m = 0.01",
            "planners.pf-astar.budget_s_min: must be a number of s (got True)",
        ),
        ("budget_s_per_m = 0.01", "planners.pf-astar.budget_s_per_m: needs budget_s_min"),
        ("budget_s_min = 1.0", "planners.pf-astar.budget_s_min: needs budget_s_per_m"),
        (
            "budget_s = 3.0\nbudget_s_per_m = 0.01\nbudget_s_min = 1.0",
            "planners.pf-astar.budget_s: give budget_s, or budget_s_min and budget_s_per_m",
        ),
        ("budget_s = 0", "planners.pf-astar.budget_s: must be a finite number > 0 (got 0)"),
        ("budget_s = 1e300", "planners.pf-astar.budget_s: must be <= 100000 s"),
    ],
)
def test_check_rejects_bad_budget_keys(tmp_path, capsys, table, expected):
    path = scenario(tmp_path, f"[planners.pf-astar]\n{table}\n")
    code = main(["check", str(path)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [f"b.toml: {expected}"] or (
        len(err.strip().splitlines()) == 1 and err.startswith(f"b.toml: {expected}")
    ), err


def test_check_rejects_bad_budget_keys_of_a_variant(tmp_path, capsys):
    text = JUNCTION.replace(
        'planner = "weighted-astar"\n',
        'planner = "weighted-astar"\nparams = { budget_s_per_m = 0.1 }\n',
        1,
    )
    path = tmp_path / "v.toml"
    path.write_text(text)
    # the index of the first variant built on weighted-astar
    index = [
        v.planner for v in load_scenario(SCENARIOS / "mine-junction.toml").spec.variants
    ].index("weighted-astar")
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"v.toml: variants[{index}].params.budget_s_per_m: needs budget_s_min " + (
        "(budget = budget_s_min + budget_s_per_m x route length (m))"
    )


def test_plan_set_with_a_bad_budget_is_one_line(capsys):
    sets = ["--set", "budget_s_per_m=-1", "--set", "budget_s_min=1"]
    network = str(SCENARIOS / "mine-network.toml")
    code = main(["plan", network, "--query", "bend", "--planner", "pf-astar", *sets])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.splitlines() == [
        "mine-network.toml: pf-astar: budget_s_per_m: must be a finite number > 0 (got -1)"
    ]


def test_list_states_the_formula():
    text = describe_planner("pf-astar")
    assert "budget = budget_s_min + budget_s_per_m x route length (m)" in text
    assert "straight line" in text


def test_user_error_for_a_budget_beyond_the_cap(tmp_path):
    sc = load_scenario(
        scenario(tmp_path, "[planners.pf-astar]\nbudget_s_min = 1.0\nbudget_s_per_m = 1e4\n")
    )
    with pytest.raises(UserError, match="at most 100000 s"):
        planner_settings(sc, "pf-astar", {}, sc.queries[0])
