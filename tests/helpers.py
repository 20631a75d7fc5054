"""Helpers shared by the tests: random poses and the shapely oracle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def oracle(scene, poses):
    """Shapely clearance and collision of each pose: the independent truth."""
    w, length = scene.tunnel.width, scene.tunnel.length
    walls = [
        shapely.box(-w / 2 - 100, 0, -w / 2, length),
        shapely.box(w / 2, 0, w / 2 + 100, length),
    ]
    out_d, out_c = [], []
    for k in scene.outline(poses):
        poly = shapely.Polygon(k)
        d = [poly.distance(wall) for wall in walls]
        hit = any(poly.intersects(wall) for wall in walls)
        for c in scene.obstacles:
            centre = shapely.Point(c.x, c.y)
            d.append(poly.distance(centre) - c.r)
            hit |= poly.distance(centre) <= c.r
        out_d.append(min(d))
        out_c.append(hit)
    return np.array(out_d), np.array(out_c)


def random_poses(scene, n, seed, spread=1.0):
    rng = np.random.default_rng(seed)
    half = scene.tunnel.width / 2
    y0, y1 = scene.tunnel.y_range
    th = scene.footprint.theta_max
    return np.column_stack(
        [
            rng.uniform(-half * spread, half * spread, n),
            rng.uniform(y0, y1, n),
            rng.uniform(-th, th, n),
        ]
    )


# ----- a throwaway third-party distribution ---------------------------------------
# A dist-info with entry_points.txt on a temporary path, as `pip install` of a
# user's planner package would leave it. It is put on sys.path before collection,
# so the conformance suite sees its planner like any other.
DEMO_PLANNER = "demo-straight"
_DEMO_SITE = None


def demo_site() -> Path:
    """The temporary site directory that holds the demo distribution."""
    global _DEMO_SITE
    if _DEMO_SITE is None:
        import shutil
        import tempfile

        site = Path(tempfile.mkdtemp(prefix="tb-demo-site-"))
        shutil.copy(Path(__file__).parent / "demo_plugin" / "tb_demo_straight.py", site)
        info = site / "tb_demo_straight-0.1.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(
            "Metadata-Version: 2.1\nName: tb-demo-straight\nVersion: 0.1\n"
        )
        (info / "entry_points.txt").write_text(
            f"[tunnelbench.planners]\n{DEMO_PLANNER} = tb_demo_straight:StraightLine\n"
        )
        _DEMO_SITE = site
    return _DEMO_SITE


def goal_missed_only(flags) -> bool:
    """An invalid run's flags (a record or Assessment.flags) say it missed the goal and
    nothing else: no collision, nothing the motion model forbids."""
    return bool(flags["goal_missed"]) and not (flags["collides"] or flags["not_drivable"])
