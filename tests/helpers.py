"""Helpers shared by the tests: random poses, the shapely oracle, and densely drawn scenes."""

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


# ----- densely drawn scenes: outlines as mine plans give them ----------------------
def _mine_machine() -> str:
    """The roadheader, its field and metrics, as in the mine suite."""
    text = (SCENARIOS / "mine-parked.toml").read_text()
    return text[text.index("[robot]") : text.index("[[queries]]")]


def bend_centreline(step: float = 1.0, radius: float = 30.0, turn_deg: float = 45.0,
                    before: float = 60.0, after: float = 60.0) -> np.ndarray:  # fmt: skip
    """A drift's centre-line (M, 2): `before` metres along +y from the origin,
    an arc of `radius` turning left by turn_deg, `after` metres on; a point
    every `step` metres along it, so no fillet is needed."""
    turn = np.radians(turn_deg)
    s = np.arange(0.0, before + radius * turn + after + step / 2, step)
    arc = np.clip(s - before, 0.0, radius * turn) / radius  # angle turned at s
    x = np.where(s <= before, 0.0, radius * (np.cos(arc) - 1.0))
    y = np.where(s <= before, s, before + radius * np.sin(arc))
    past = np.maximum(s - before - radius * turn, 0.0)
    return np.column_stack([x - past * np.sin(turn), y + past * np.cos(turn)])


_PARKED_BOX = """
[[obstacles]]
kind = "box"
name = "parked car"
x = 2.0
y = 40.0
length = 9.0
width = 2.0
angle_deg = 0.0
"""
_DENSE_QUERY = '[[queries]]\nname = "in"\nstart = [0.0, 10.0, 0.0]\ngoal = [0.0, 50.0, 0.0]\n'


def _points(pts: np.ndarray) -> str:
    return "[" + ", ".join(f"[{x:.6f}, {y:.6f}]" for x, y in pts) + "]"


def dense_bend_scenario(step: float = 1.0) -> str:
    """A schema-2 drift (6 m) with a 45 deg bend drawn as a polyline with a
    point every `step` metres and no bend_radius, and a car parked against
    its right wall."""
    return (
        'schema_version = 2\n[metadata]\nname = "dense-bend"\n\n[tunnel]\n'
        f'[[tunnel.drifts]]\nname = "main"\ncentreline = {_points(bend_centreline(step))}\n'
        f"width = 6.0\n\n{_mine_machine()}{_PARKED_BOX}\n{_DENSE_QUERY}"
    )


def dense_outline(spacing: float = 0.5, jitter: float = 0.01, seed: int = 0) -> shapely.Polygon:
    """The outline of the same bending 6 m drift as a mine plan draws it: a
    vertex every `spacing` metres along the centre-line on each wall, each
    moved by up to `jitter` metres (digitising noise), so that no two
    segments are collinear."""
    line = bend_centreline(spacing)
    tangent = np.gradient(line, axis=0)
    tangent /= np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
    left = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    rng = np.random.default_rng(seed)
    walls = [line + 3.0 * left, (line - 3.0 * left)[::-1]]
    ring = np.concatenate([w + rng.uniform(-jitter, jitter, w.shape) for w in walls])
    return shapely.Polygon(ring)


def write_dense_outline_scenario(folder: Path, spacing: float = 0.5) -> Path:
    """dense_outline() written as a DXF file (a closed LWPOLYLINE, with ezdxf)
    and a scenario that loads it (`outline = "dense-bend.dxf"`, its axis
    given, the parked car); returns the scenario's path."""
    import ezdxf

    polygon = dense_outline(spacing)
    doc = ezdxf.new()
    doc.modelspace().add_lwpolyline(list(polygon.exterior.coords)[:-1], close=True)
    doc.saveas(folder / "dense-bend.dxf")
    axis = bend_centreline(5.0)
    text = (
        'schema_version = 2\n[metadata]\nname = "dense-outline"\n\n[tunnel]\n'
        'outline = "dense-bend.dxf"\n'
        f'[[tunnel.axes]]\nname = "main"\ncentreline = {_points(axis)}\n\n'
        f"{_mine_machine()}{_PARKED_BOX}\n{_DENSE_QUERY}"
    )
    path = folder / "dense-outline.toml"
    path.write_text(text)
    return path
