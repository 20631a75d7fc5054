"""The package's shape: bench/ runs, bench/report/ publishes, and setuptools ships both."""

from __future__ import annotations

import ast
import tomllib

from helpers import ROOT

RUNNING = sorted(p for p in (ROOT / "bench").glob("*.py") if p.name != "__init__.py")
# The CLI's `report` command and the end of `tunnelbench run` render a report.
ALLOWED = {("cli.py", "cmd_report"), ("runner.py", "_render_report")}


def _report_imports(path):
    """(enclosing function or '<module>', imported module) of every import of bench.report."""
    tree = ast.parse(path.read_text())
    found = []

    def visit(node, where):
        for child in ast.iter_child_nodes(node):
            inner = child.name if isinstance(child, ast.FunctionDef) else where
            if isinstance(child, ast.ImportFrom) and child.module:
                names = [child.module] + [f"{child.module}.{a.name}" for a in child.names]
            elif isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            else:
                names = []
            if any(n.startswith("tunnelbench.bench.report") for n in names):
                found.append((where, child.module if isinstance(child, ast.ImportFrom) else names))
            visit(child, inner)

    visit(tree, "<module>")
    return found


def test_running_modules_do_not_import_the_report_package():
    assert {p.name for p in RUNNING} >= {
        "scenario.py",
        "runner.py",
        "worker.py",
        "execute.py",
        "records.py",
        "generate.py",
        "cli.py",
    }
    offenders = []
    for path in RUNNING:
        for where, module in _report_imports(path):
            if (path.name, where) not in ALLOWED:
                offenders.append(f"{path.name}:{where} imports {module}")
    assert offenders == []


def test_publishing_lives_in_the_report_subpackage():
    names = {p.stem for p in (ROOT / "bench" / "report").glob("*.py")}
    assert {"render", "tables", "figures", "ompl_log", "paper", "ladder", "sweeps"} <= names
    assert not any(p.name.startswith("report_") for p in RUNNING)
    assert not {"tables.py", "figures.py", "ompl_log.py"} & {p.name for p in RUNNING}


def test_every_source_folder_is_a_listed_package():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    dirs = {ROOT / folder: name for name, folder in config["package-dir"].items()}
    for folder, name in dirs.items():
        for sub in [folder, *sorted(p.parent for p in folder.rglob("*.py"))]:
            if "__pycache__" in sub.parts:
                continue
            rel = sub.relative_to(folder).parts
            assert ".".join([name, *rel]) in listed, f"{sub} is not in [tool.setuptools] packages"
