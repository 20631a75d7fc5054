"""Clean generated geometry (generator version 2), over 200 generated files.

Every generated tunnel is one valid polygon without zero-width rock, its
cross-cuts start on a vertex of the main drift's axis (no gap for the route
graph to bridge), every chamfer it writes is cut, and the exact collision
check (FCL on the wall slabs) agrees with shapely's footprint polygon against
the rock and the obstacles at poses near its walls and corners. Version 1
failed all of these: 84 zero-width spikes of rock in 34 of 50 networks (seed
1), 11 chamfers apart from the region in 10, 18 cross-cuts that missed the
main axis by up to 6e-5 m, and slabs that reached into the free region at the
spikes' tips.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import generated_tunnel_problems

from tunnelbench.bench import generate as gen
from tunnelbench.bench.scenario import load_scenario


@pytest.mark.slow
def test_200_generated_tunnels_are_clean_and_fcl_agrees_with_shapely(tmp_path):
    files = []
    for kind in ("drift", "network"):
        summary = gen.generate(kind, 100, 1, tmp_path / kind)
        assert len(summary.files) == 100, summary.skipped
        files += summary.files
    problems = []
    for k, path in enumerate(files):
        sc = load_scenario(path)
        problems += generated_tunnel_problems(sc, np.random.default_rng(k), n_poses=40)
    assert problems == [], "\n".join(problems[:20])
