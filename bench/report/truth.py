"""The ground truth in the report: verdicts, best-known costs, bounds, profiles, time.

Each run is joined with its query's certificate (bench/certify.py: the entry
of NAME.ref/certificate.json whose sha256 is the scenario file's): verdict
(feasible, infeasible, unknown; empty where the file has no fresh
certificate), best_known_m, lower_bound_m and, for valid runs,
suboptimality = length / best known.

The section "Ground truth" then gives, per scenario set (the bundled and
hand-made files, and each generator run):

- the verdict counts, and per planner variant the success over the feasible
  problems' runs, the share of runs on infeasible problems that returned no
  path (a planner that "fails" there is right to), the runs on unknown
  problems apart (a valid one there proves the problem feasible: certify it
  again), and the median suboptimality;
- the feasible problems that no variant solved, by name;
- performance profiles (bench/report/profiles.py) of time and of length, a
  figure and the values at tau = 1, 2 and 10;
- success and median suboptimality against time, up to the set's largest
  budget (its cap).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from tunnelbench.bench.report.profiles import (
    PROFILE_TAUS,
    performance_profile,
    success_over_time,
    time_grid,
)
from tunnelbench.bench.report.tables import TRUTH_COLUMNS, fmt, md_table

_PROFILE_GRID = tuple(np.geomspace(1.0, 100.0, 81))


def attach_ground_truth(frame: pd.DataFrame, sources: Mapping[str, Any]) -> pd.DataFrame:
    """The run frame with TRUTH_COLUMNS filled from the scenario files' certificates."""
    from tunnelbench.bench.certify import ground_truth

    truth: dict[tuple[str, str], dict[str, Any]] = {}
    for src in sources.values():
        if src.file is None or src.current_sha256 is None:
            continue
        if src.recorded_sha256 and src.current_sha256 not in src.recorded_sha256:
            continue  # the file changed since the runs: its certificate is not theirs
        truth.update(ground_truth(src.file))
    out = frame.copy()
    keys = list(zip(out["scenario"], out["query"], strict=True))
    entries = [truth.get(k, {}) for k in keys]
    out["verdict"] = [e.get("verdict", "") for e in entries]
    out["best_known_m"] = [_float(e.get("best_known_m")) for e in entries]
    out["lower_bound_m"] = [_float(e.get("lower_bound_m")) for e in entries]
    length = out["length_m"].astype(float)
    ratio = length / out["best_known_m"]
    out["suboptimality"] = ratio.where(out["valid"].astype(bool), math.nan)
    return out


def _float(value: Any) -> float:
    try:
        return float(value) if value is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def scenario_sets(frame: pd.DataFrame, sources: Mapping[str, Any]) -> dict[str, list[str]]:
    """Set name -> its scenarios: 'bundled and hand-made files', then each generator run."""
    from tunnelbench.bench.report.instances import generator_runs

    generated = generator_runs(frame, sources)
    taken = {n for names in generated.values() for n in names}
    plain = [n for n in dict.fromkeys(frame["scenario"]) if n not in taken]
    sets = {"bundled and hand-made files": plain} if plain else {}
    sets.update(generated)
    return sets


def _problem(frame: pd.DataFrame) -> pd.Series:
    return frame["scenario"] + " " + frame["query"]


def success_table(sub: pd.DataFrame) -> pd.DataFrame:
    """Per variant: runs and success over feasible problems, infeasible runs without a
    path, runs on unknown problems (and how many of them are valid), median
    suboptimality over valid runs on feasible problems."""
    rows = []
    for variant, g in sub.groupby("variant", sort=True):
        feas = g[g["verdict"] == "feasible"]
        infeas = g[g["verdict"] == "infeasible"]
        unknown = g[~g["verdict"].isin(["feasible", "infeasible"])]
        valid = feas[feas["valid"].astype(bool)]
        rows.append(
            {
                "variant": variant,
                "feasible_runs": len(feas),
                "success": len(valid) / len(feas) if len(feas) else math.nan,
                "infeasible_runs": len(infeas),
                "infeasible_no_path": int(infeas["path"].isna().sum()) if len(infeas) else 0,
                "unknown_runs": len(unknown),
                "unknown_valid": int(unknown["valid"].astype(bool).sum()),
                "suboptimality_median": float(valid["suboptimality"].median())
                if len(valid)
                else math.nan,
            }
        )
    return pd.DataFrame(rows)


def solved_by_none(sub: pd.DataFrame) -> list[str]:
    """Feasible problems that no run solved validly."""
    feas = sub[sub["verdict"] == "feasible"]
    solved = feas.groupby(_problem(feas))["valid"].any()
    return sorted(solved.index[~solved.astype(bool)])


def truth_section(ctx: Any) -> list[str]:
    """## Ground truth (see the module docstring); [] when no run has a verdict."""
    from tunnelbench.bench.report import figures

    frame = ctx.frame
    if not (frame["verdict"] != "").any():
        return [
            "## Ground truth",
            "",
            "No scenario of this run has a fresh certificate (`tunnelbench certify FILE`): "
            "success is over all runs, and no suboptimality is known.",
            "",
        ]
    lines = [
        "## Ground truth",
        "",
        "Verdicts from `tunnelbench certify` (NAME.ref/certificate.json beside each file): "
        "feasible with a witness path that the validator passes, infeasible with a proof, "
        "or unknown. Success is over the runs on feasible problems; suboptimality is a "
        "valid path's length over the problem's best-known cost (the shortest valid path "
        "known: the witness, or a shorter one certify kept). Performance profiles (Dolan "
        "and More): per problem the median over a variant's runs, an unsolved run "
        "infinite; rho(tau) is the share of feasible problems on which a variant is within "
        "tau of the best variant. Success against time counts a run as solved from its "
        "first valid solution on (its anytime improvements; for the OMPL planners that "
        "search on after a first solution, when their best cost first became finite; "
        "else its run time), and a path's cost from the time it is known (an OMPL "
        "run's at its end: OMPL's costs are not metres of drive).",
        "",
    ]
    for name, scenarios in scenario_sets(frame, ctx.sources).items():
        sub = frame[frame["scenario"].isin(scenarios)].assign(problem=lambda d: _problem(d))
        problems = sub.drop_duplicates("problem")
        counts = problems["verdict"].replace("", "uncertified").value_counts()
        cap = float(sub["budget_s"].max()) if len(sub) else math.nan
        lines += [
            f"### {name}",
            "",
            f"{len(problems)} problems: "
            + ", ".join(f"{int(counts.get(v, 0))} {v}" for v in counts.index)
            + f". Largest budget (the cap of the curves below): {fmt(cap, '.3g')} s.",
            "",
        ]
        table = success_table(sub)
        lines.append(
            md_table(
                [
                    "variant",
                    "runs on feasible",
                    "success",
                    "runs on infeasible (no path)",
                    "runs on unknown (valid)",
                    "median suboptimality",
                ],
                [
                    [
                        r["variant"],
                        r["feasible_runs"],
                        fmt(r["success"], ".0%"),
                        f"{r['infeasible_runs']} ({r['infeasible_no_path']})",
                        f"{r['unknown_runs']} ({r['unknown_valid']})",
                        fmt(r["suboptimality_median"], ".4f"),
                    ]
                    for r in table.to_dict("records")
                ],
            )
        )
        none = solved_by_none(sub)
        lines += [
            "",
            f"Feasible but solved by no variant: {len(none)}"
            + (": " + ", ".join(none) if none else "."),
            "",
        ]
        feasible = sub[sub["verdict"] == "feasible"]
        if feasible.empty:
            continue
        profiles = {
            metric: performance_profile(sub, metric, _PROFILE_GRID)
            for metric in ("time_s", "length_m")
        }
        rows = []
        for variant in profiles["time_s"].columns:
            rho_t = performance_profile(sub, "time_s", PROFILE_TAUS)[variant]
            rho_l = performance_profile(sub, "length_m", PROFILE_TAUS)[variant]
            rows.append([variant, *(fmt(v, ".2f") for v in rho_t), *(fmt(v, ".2f") for v in rho_l)])
        lines += [
            "Performance profiles, rho(tau) at tau = 1, 2 and 10:",
            "",
            md_table(
                [
                    "variant",
                    *(f"time {t:g}" for t in PROFILE_TAUS),
                    *(f"length {t:g}" for t in PROFILE_TAUS),
                ],
                rows,
            ),
            "",
        ]
        times = time_grid(cap if math.isfinite(cap) else 60.0)
        success, subopt = success_over_time(sub, times)
        slug = _slug(name)
        png = figures.profile_figure(
            profiles, success, subopt, ctx.out_dir / "figures" / f"truth_{slug}.png", name, ctx
        )
        ctx.keep(png)
        lines += [f"![profiles and success against time: {name}](figures/{png.name})", ""]
    return lines


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text).strip("_")[:60]


__all__ = [
    "TRUTH_COLUMNS",
    "attach_ground_truth",
    "scenario_sets",
    "solved_by_none",
    "success_table",
    "truth_section",
]
