"""tunnelbench.bench: scenarios, the runner's records, reports and the CLI."""

from tunnelbench.bench.records import load_runs
from tunnelbench.bench.scenario import load_scenario

__all__ = ["load_runs", "load_scenario"]
