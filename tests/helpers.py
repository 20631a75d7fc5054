"""Helpers shared by the tests: random poses and the shapely oracle."""

from __future__ import annotations

import numpy as np
import shapely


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
