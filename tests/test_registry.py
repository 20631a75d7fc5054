"""The planner registry: lazy entry points for built-in planners and plugins alike."""

from __future__ import annotations

import ast
import importlib.metadata
import json
import subprocess
import sys
import tomllib

import pytest
from helpers import DEMO_PLANNER, ROOT

from tunnelbench.planners import base
from tunnelbench.planners.base import (
    ENTRY_POINT_GROUP,
    Planner,
    PlannerError,
    available,
    planner_class,
    register,
)

PLANNER_SOURCES = sorted((ROOT / "planners").glob("*.py"))


def declared() -> dict[str, str]:
    """The built-in planners as pyproject.toml declares them: name -> module:Class."""
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return dict(data["project"]["entry-points"][ENTRY_POINT_GROUP])


def run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )


# ----- built-in planners are entry points ------------------------------------------
def test_a_built_in_planner_names_itself_only_in_its_entry_point():
    """The entry point is the one place a built-in planner's name is written
    (planner_class names the class when it loads it): no @register in planners/."""
    for path in PLANNER_SOURCES:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                names = [getattr(getattr(d, "func", d), "id", "") for d in node.decorator_list]
                assert "register" not in names, f"{path.name}: {node.name}"


def test_the_installed_metadata_matches_pyproject():
    """A stale editable install hides new planners: reinstall (pip install -e .)."""
    ours = {
        ep.name: ep.value
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
        if ep.dist is not None and ep.dist.name == "tunnelbench"
    }
    assert ours == declared(), "reinstall tunnelbench: pip install -e . --no-deps"


def test_available_imports_no_planner_module():
    code = (
        "import json, sys\n"
        "from tunnelbench.planners.base import available\n"
        "names = available()\n"
        "mods = sorted(m for m in sys.modules"
        " if m.startswith('tunnelbench.planners.') or m == 'ompl' or m.startswith('ompl.'))\n"
        "print(json.dumps({'names': names, 'modules': mods}))\n"
    )
    res = run_python(code)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert set(declared()) <= set(out["names"])
    assert out["modules"] == ["tunnelbench.planners.base", "tunnelbench.planners.status"]


def test_list_does_not_import_ompl(tmp_path):
    """`tunnelbench list` in a fresh interpreter: what it printed and imported.

    The summaries need each planner's class, so list imports the planner
    modules; the OMPL planners import ompl only inside their functions.
    """
    seen = tmp_path / "modules.json"
    code = (
        "import json, sys\n"
        "from tunnelbench.bench.cli import main\n"
        "rc = main(['list'])\n"
        f"open({str(seen)!r}, 'w').write(json.dumps(sorted(sys.modules)))\n"
        "sys.exit(rc)\n"
    )
    res = run_python(code)
    assert res.returncode == 0, res.stderr
    assert "ompl-rrtconnect" in res.stdout
    imported = set(json.loads(seen.read_text()))
    assert "tunnelbench.planners.pf_astar" in imported  # the summaries need the classes
    assert not {m for m in imported if m == "ompl" or m.startswith("ompl.")}


def test_a_planner_resolves_to_its_declared_class():
    for name, target in declared().items():
        if name.startswith("ompl-"):
            continue  # importing OMPL is the OMPL tests' business
        cls = planner_class(name)
        assert f"{cls.__module__}:{cls.__qualname__}" == target
        assert cls.name == name


# ----- names: unknown, registered in code, broken entry points -----------------------
def test_an_unknown_name_gets_a_suggestion():
    with pytest.raises(PlannerError, match="unknown planner 'pf-astr'; did you mean 'pf-astar'"):
        planner_class("pf-astr")
    with pytest.raises(PlannerError, match="choose from"):
        planner_class("zzzzzzzz")


@pytest.fixture
def isolated(monkeypatch):
    """The registry's tables as copies, restored after the test."""
    monkeypatch.setattr(base, "_REGISTRY", dict(base._REGISTRY))
    monkeypatch.setattr(base, "_ENTRY_POINTS", dict(base._ENTRY_POINTS))
    return base


def test_a_planner_registered_in_code_is_available(isolated):
    @register("test-in-code")
    class InCode(Planner):
        """A planner registered by a module the caller imported."""

    assert "test-in-code" in available()
    assert planner_class("test-in-code") is InCode and InCode.name == "test-in-code"

    with pytest.raises(PlannerError, match="already registered"):

        @register("test-in-code")
        class Other(Planner):
            pass


def test_an_entry_point_that_is_not_a_planner_is_refused(isolated):
    ep = importlib.metadata.EntryPoint("test-not-a-planner", "math:pi", ENTRY_POINT_GROUP)
    isolated._ENTRY_POINTS[ep.name] = ep
    assert "test-not-a-planner" in available()
    with pytest.raises(PlannerError, match=r"\(math:pi\) is not a tunnelbench Planner"):
        planner_class("test-not-a-planner")


def test_metadata_without_the_built_in_planners_says_reinstall(monkeypatch, isolated):
    plugin_only = [
        ep
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
        if ep.name == DEMO_PLANNER
    ]
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: plugin_only)
    monkeypatch.setattr(base, "_loaded", False)
    with pytest.raises(PlannerError, match=r"reinstall tunnelbench \(pip install -e \.\)"):
        available()


def test_a_plugin_cannot_replace_a_built_in_planner(tmp_path):
    """A distribution that declares pf-astar again does not shadow tunnelbench's own."""
    (tmp_path / "tb_shadow.py").write_text(
        "from tunnelbench.planners.base import Planner\n\n"
        "class Shadow(Planner):\n    '''Not the paper's planner.'''\n"
    )
    info = tmp_path / "tb_shadow-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tb-shadow\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        f"[{ENTRY_POINT_GROUP}]\npf-astar = tb_shadow:Shadow\ntb-shadow = tb_shadow:Shadow\n"
    )
    code = (
        f"import sys; sys.path.insert(0, {str(tmp_path)!r})\n"
        "from tunnelbench.planners.base import planner_class\n"
        "print(planner_class('pf-astar').__module__, planner_class('tb-shadow').__module__)\n"
    )
    res = run_python(code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["tunnelbench.planners.pf_astar", "tb_shadow"]
