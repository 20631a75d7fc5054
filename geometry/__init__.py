"""Geometry of tunnelbench: frames, footprint, fields, predictor, exact collision,
the motion model, metrics and the path validator.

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
    path_length,
)
from tunnelbench.geometry.motion import (
    MOTION_KINDS,
    MotionModel,
    count_cusps,
    cusp_indices,
    driving_directions,
    motion_heading,
    wrap,
)
from tunnelbench.geometry.occupancy import OccupancyGrid
from tunnelbench.geometry.scene import Drift, DriftNetwork, Outline, Scene, Tunnel
from tunnelbench.geometry.shapes import Box, Circle, PolygonObstacle
from tunnelbench.geometry.tunnel import TunnelMap
from tunnelbench.geometry.validation import PathReport, validate_path

__all__ = [
    "MOTION_KINDS",
    "PRESETS",
    "Box",
    "Circle",
    "Drift",
    "DriftNetwork",
    "FieldParams",
    "Footprint",
    "MetricSettings",
    "MotionModel",
    "OccupancyGrid",
    "Outline",
    "PathReport",
    "PolygonObstacle",
    "Scene",
    "Tunnel",
    "TunnelMap",
    "as_poses",
    "body_to_world",
    "count_cusps",
    "cusp_indices",
    "densify",
    "densify_polylines",
    "densify_segments",
    "driving_directions",
    "motion_heading",
    "obstacle_field",
    "path_length",
    "tunnel_field",
    "validate_path",
    "wrap",
]
