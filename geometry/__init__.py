"""Geometry of tunnelbench: frames, footprint, fields, predictor, exact collision, metrics.

Knows nothing about planners or the runner. Every query is batched over
poses: an (N, 3) array in, an (N,) array out.
"""

from tunnelbench.geometry.field import FieldParams, obstacle_field, tunnel_field
from tunnelbench.geometry.footprint import PRESETS, Footprint, as_poses, body_to_world
from tunnelbench.geometry.metrics import (
    MetricSettings,
    densify,
    densify_polylines,
    densify_segments,
    evaluate_path,
    path_length,
    validate,
    wrap,
)
from tunnelbench.geometry.occupancy import OccupancyGrid
from tunnelbench.geometry.scene import Circle, Scene, Tunnel

__all__ = [
    "PRESETS",
    "Circle",
    "FieldParams",
    "Footprint",
    "MetricSettings",
    "OccupancyGrid",
    "Scene",
    "Tunnel",
    "as_poses",
    "body_to_world",
    "densify",
    "densify_polylines",
    "densify_segments",
    "evaluate_path",
    "obstacle_field",
    "path_length",
    "tunnel_field",
    "validate",
    "wrap",
]
