"""Scenario files found again for recorded runs, and how they match the records.

A report draws scenes and reads the paper's values from the scenario files.
They are re-loaded from the paths in the records, then the files given, then
the bundled ones; a file whose sha256 differs from the recorded one is named
in the report.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tunnelbench.bench.records import portable_path
from tunnelbench.bench.report.tables import base_name, sweep_of


@dataclass
class ScenarioSource:
    """A scenario file found again for a recorded scenario, and how it matches."""

    name: str
    recorded_files: list[str]
    recorded_sha256: list[str]
    file: Path | None = None
    current_sha256: str | None = None
    scenario: Any = None  # tunnelbench.bench.scenario.Scenario (unswept)
    data: dict[str, Any] | None = None
    problem: str = ""
    changed: list[str] = field(default_factory=list)  # recorded files edited since
    _scenes: dict[tuple, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        if self.scenario is None:
            return f"not found ({self.problem})" if self.problem else "not found"
        if len(self.recorded_sha256) > 1:
            return (
                f"runs were recorded against {len(self.recorded_sha256)} versions of the file; "
                f"{portable_path(self.file)} ({str(self.current_sha256)[:12]}) is used"
            )
        if not self.recorded_sha256:
            return "no sha256 recorded"
        recorded = self.recorded_sha256[0][:12]
        if self.current_sha256 != self.recorded_sha256[0]:
            return (
                f"CHANGED since the runs (recorded {recorded}, now "
                f"{str(self.current_sha256)[:12]}): scenes and paper values come from the "
                "current file"
            )
        if self.changed:
            edited = ", ".join(dict.fromkeys(self.changed))
            return (
                f"CHANGED since the runs (recorded {recorded}): {edited} "
                f"differs now; {portable_path(self.file)}, which has the recorded sha256, is used"
            )
        return "matches the runs"

    def scene(self, sweep: Mapping[str, Any]) -> Any:
        """The scene of this scenario with the swept keys set (None if unavailable)."""
        if self.scenario is None:
            return None
        if not sweep:
            return self.scenario.scene
        key = tuple(sorted(sweep.items()))
        if key not in self._scenes:
            from tunnelbench.bench.scenario import ScenarioSpec, apply_sweep, build_scene

            data = copy.deepcopy(self.data)
            try:
                table = data.pop("sweep", {})
                for dotted, value in sweep.items():
                    apply_sweep(data, table, dotted, value)
                spec = ScenarioSpec.model_validate(data)
                self._scenes[key] = build_scene(spec, self.scenario.path.parent)
            except Exception:  # a swept key the current file no longer has
                self._scenes[key] = None
        return self._scenes[key]


def find_scenarios(
    runs: Sequence[Mapping[str, Any]],
    headers: Sequence[Mapping[str, Any]],
    scenario_files: Sequence[Path] | None = None,
    base: Path | None = None,
) -> dict[str, ScenarioSource]:
    """Re-load the scenario file of every recorded base scenario.

    Candidates in order: the recorded paths (as given, then relative to base),
    the files named in the headers, scenario_files, the bundled scenarios. A
    candidate counts if its metadata.name is the scenario's name; one with
    the recorded sha256 wins.
    """
    from tunnelbench.bench.scenario import bundled_scenarios

    found = _recorded_sources(runs)
    try:
        bundled = bundled_scenarios()
    except Exception:
        bundled = []
    later = _header_files(headers) + [Path(p) for p in (scenario_files or [])] + bundled
    loader = _Loader()
    for src in found.values():
        cands: list[Path] = []
        for f in src.recorded_files:
            cands.append(Path(f))
            if base is not None and not Path(f).is_absolute():
                cands.append(base / f)
        _match(src, cands + later, loader)
    return found


def _recorded_sources(runs: Sequence[Mapping[str, Any]]) -> dict[str, ScenarioSource]:
    """One source per base scenario, with the files and sha256 its runs recorded."""
    found: dict[str, ScenarioSource] = {}
    for rec in runs:
        sweep = sweep_of(rec.get("sweep"))
        name = base_name(str(rec.get("scenario")), sweep)
        src = found.setdefault(name, ScenarioSource(name, [], []))
        f, sha = rec.get("scenario_file"), rec.get("scenario_sha256")
        if f and f not in src.recorded_files:
            src.recorded_files.append(str(f))
        if sha and sha not in src.recorded_sha256:
            src.recorded_sha256.append(str(sha))
    return found


def _header_files(headers: Sequence[Mapping[str, Any]]) -> list[Path]:
    """The scenario files the header records name."""
    files: list[Path] = []
    for header in headers:
        # {name: {"file", "sha256"}} or the runner's {file: sha256}.
        for info in (header.get("scenarios") or {}).values():
            if isinstance(info, Mapping) and info.get("file"):
                files.append(Path(str(info["file"])))
        files += [Path(str(f)) for f in (header.get("scenario_sha256") or {})]
    return files


class _Loader:
    """load_scenario with a cache; a file that does not load gives its exception."""

    def __init__(self) -> None:
        self._cache: dict[Path, Any] = {}

    def __call__(self, path: Path) -> Any:
        from tunnelbench.bench.scenario import load_scenario

        path = path.resolve()
        if path not in self._cache:
            try:
                self._cache[path] = load_scenario(path)
            except Exception as exc:  # a broken or changed file is reported, not fatal
                self._cache[path] = exc
        return self._cache[path]


def _match(src: ScenarioSource, candidates: Sequence[Path], load: _Loader) -> None:
    """Set src's scenario from the first fitting candidate (the recorded sha256 first)."""
    from tunnelbench.bench.scenario import read_toml

    matches, problems = [], []
    recorded = {Path(f).resolve() for f in src.recorded_files}
    for c in dict.fromkeys(candidates):
        if not c.is_file():
            continue
        sc = load(c)
        if isinstance(sc, Exception):
            problems.append(f"{c.name}: {str(sc).splitlines()[0] if str(sc) else sc}")
            if c.resolve() in recorded:
                src.changed.append(f"{portable_path(c)} (no longer loads)")
            continue
        if sc.base_name == src.name:
            matches.append(sc)
            if c.resolve() in recorded and sc.sha256 not in src.recorded_sha256:
                src.changed.append(portable_path(c))
    if not matches:
        src.problem = "; ".join(problems) or "no file with this scenario name"
        return
    best = next((m for m in matches if m.sha256 in src.recorded_sha256), matches[0])
    src.scenario, src.file, src.current_sha256 = best, best.path, best.sha256
    src.data = read_toml(best.path)[0]
