"""Statistics over many problems: performance profiles and success against time.

Both are computed from run records joined with the ground truth
(bench/certify.py) and are over the feasible problems only: a planner that
"fails" a proven-infeasible problem is right to, and an unknown problem says
nothing about the planners.

- **Performance profiles** (Dolan and More, 2002). For problem p and planner
  s, m(p, s) is the median of a metric over its runs on p (time or length),
  an unsolved run counting as infinite, so that m is finite when more than
  half the runs are valid. The ratio r(p, s) = m(p, s) / min over s of
  m(p, s), and rho_s(tau) is the share of the feasible problems with
  r(p, s) <= tau. rho_s(1) is how often s is the best; rho_s at large tau is
  its success; problems solved by no planner keep every rho_s below 1.
- **Success and cost against time** (Planner Arena's view). Each run has the
  time of its first valid solution (its improvements' first time; else, for
  the OMPL planners that keep searching after one, stats first_solution_s,
  when their best cost first became finite; else its run time when valid)
  and, for anytime planners, the cost of its best path at every time (stats
  improvements: [(t_s, cost_m), ...]; OMPL's costs are in its state space's
  metric, not metres of drive, and its intermediate-solution callback cannot
  be set from Python, so an OMPL run's cost is its final length from its run
  time on); success(t) is
  the share of runs on feasible problems solved by t, and the median
  suboptimality(t) the median over those runs of best cost by t divided by
  the problem's best-known cost (unsolved: infinite).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

PROFILE_TAUS = (1.0, 2.0, 10.0)


def problem_metric(runs: pd.DataFrame, metric: str, by: str = "variant") -> pd.DataFrame:
    """m(p, s): problems x planners, the median of metric over each cell's runs with
    unsolved runs as inf (NaN where a planner has no run on a problem)."""
    value = runs[metric].where(runs["valid"].astype(bool), math.inf).astype(float)
    frame = runs.assign(_m=value)
    return frame.pivot_table(index="problem", columns=by, values="_m", aggfunc="median")


def performance_profile(
    runs: pd.DataFrame, metric: str, taus: Sequence[float], by: str = "variant"
) -> pd.DataFrame:
    """rho_s(tau): rows tau, columns planners; over the feasible problems of runs.

    runs needs the columns problem, verdict, valid, the metric and `by`.
    """
    feasible = runs[runs["verdict"] == "feasible"]
    m = problem_metric(feasible, metric, by)
    if m.empty:
        return pd.DataFrame(index=pd.Index(list(taus), name="tau"))
    best = m.min(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = m.div(best.where(np.isfinite(best)), axis=0)
    n = len(m)
    out = {s: [(ratio[s] <= tau).sum() / n for tau in taus] for s in m.columns}
    return pd.DataFrame(out, index=pd.Index(list(taus), name="tau"))


def first_valid_time(row: pd.Series) -> float:
    """When the run first held a valid solution (s); inf if it never did."""
    if not bool(row["valid"]):
        return math.inf
    improvements = row.get("improvements")
    if isinstance(improvements, (list, tuple)) and improvements:
        return float(improvements[0][0])
    first = row.get("first_solution_s")
    if first is not None and math.isfinite(float(first)):
        return min(float(first), float(row["time_s"]))
    return float(row["time_s"])


def cost_at(row: pd.Series, t: float) -> float:
    """The cost of the run's best valid path by time t (inf before the first)."""
    if not bool(row["valid"]):
        return math.inf
    improvements = row.get("improvements")
    if isinstance(improvements, (list, tuple)) and improvements:
        best = math.inf
        for ti, cost in improvements:
            if ti <= t:
                best = min(best, float(cost))
        # the path returned at the end is what the validator passed
        if t >= float(row["time_s"]):
            best = min(best, float(row["length_m"]))
        return best
    return float(row["length_m"]) if t >= float(row["time_s"]) else math.inf


def success_over_time(
    runs: pd.DataFrame, times: Sequence[float], by: str = "variant"
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """success(t) and median suboptimality(t), rows t, columns planners; over the runs
    on feasible problems (runs needs problem, verdict, valid, time_s, length_m,
    best_known_m, improvements and `by`)."""
    feasible = runs[runs["verdict"] == "feasible"]
    success, subopt = {}, {}
    for name, group in feasible.groupby(by):
        first = np.array([first_valid_time(r) for _, r in group.iterrows()])
        success[name] = [(first <= t).mean() for t in times]
        best = group["best_known_m"].astype(float).to_numpy()
        rows = [r for _, r in group.iterrows()]
        med = []
        for t in times:
            ratio = np.array([cost_at(r, t) for r in rows]) / best
            med.append(float(np.median(ratio)) if len(ratio) else math.nan)
        subopt[name] = med
    index = pd.Index(list(times), name="t_s")
    return pd.DataFrame(success, index=index), pd.DataFrame(subopt, index=index)


def time_grid(cap_s: float, n: int = 60) -> np.ndarray:
    """Times from 1 ms to cap_s on a log scale (n points), for the curves."""
    return np.geomspace(1e-3, max(cap_s, 2e-3), n)
