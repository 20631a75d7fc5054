"""tunnelbench.bench.report: publishing. Everything here is a function of run records.

`tunnelbench report DIR` and the end of `tunnelbench run` call render_report(DIR);
the pytest-benchmark session calls render_benchmark_report. Nothing in this package
plans, and nothing in the running half (scenario, runner, worker, execute, records,
generate) imports it, except the runner's one call that renders a run's report.
"""

from tunnelbench.bench.report.paper import BELOW_BOUND, ROLES
from tunnelbench.bench.report.render import render_benchmark_report, render_report
from tunnelbench.bench.report.sections import PREDICTOR_POSES
from tunnelbench.bench.report.sources import find_scenarios
from tunnelbench.bench.report.tables import run_frame, runs_table, summary_table

__all__ = [
    "BELOW_BOUND",
    "PREDICTOR_POSES",
    "ROLES",
    "find_scenarios",
    "render_benchmark_report",
    "render_report",
    "run_frame",
    "runs_table",
    "summary_table",
]
