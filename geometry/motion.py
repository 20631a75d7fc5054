"""The machine's motion model, and what a path must obey to be drivable.

A path is an (N, 3) array of poses; between two poses the machine moves by
linear interpolation of x, y and theta. A tracked machine drives along its
axis (forwards, or backwards where `reverse` allows), may turn in place where
`pivot` allows, and never slides sideways beyond `max_slip_deg`. A holonomic
model is a reference that accepts any motion. Both keep the heading limit,
which belongs to the task (the tunnel), not to the kinematics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from tunnelbench.geometry.footprint import as_poses

MotionKind = Literal["tracked", "holonomic"]
MOTION_KINDS: tuple[str, ...] = ("tracked", "holonomic")

# A segment whose translation is below this share of the machine's length is a
# turn in place: numerical noise in a planner's pivot must not read as a slide.
_STILL_FRACTION = 1e-6
_TURN_EPS = 1e-9  # rad: smaller heading changes are no rotation at all
_HEADING_EPS = 1e-9  # rad of slack on the heading limit
_CURVATURE_SLACK = 0.01  # chords of an arc of radius R read slightly above 1 / R


def wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def motion_heading(d: np.ndarray) -> np.ndarray:
    """Heading theta (our convention, 0 = +y, CCW) of displacement vectors (..., 2)."""
    d = np.asarray(d, dtype=float)
    return np.arctan2(-d[..., 0], d[..., 1])


@dataclass(frozen=True)
class MotionModel:
    """How the machine may move between poses.

    kind: "tracked" (skid-steer tracks) or "holonomic" (any motion; a
    reference). max_slip_deg: the largest angle between the direction of
    motion and the machine's axis, modulo 180 degrees (a tolerance for track
    slip and for the chord error of a densely sampled curve). pivot: turning
    in place is allowed. reverse: driving backwards is allowed.
    min_turn_radius: the radius in metres that curvature-bound planners use;
    the validator enforces 1 / min_turn_radius only where pivot is false.
    """

    kind: MotionKind = "tracked"
    max_slip_deg: float = 2.0
    pivot: bool = True
    reverse: bool = True
    min_turn_radius: float = 1.0

    def problems(self) -> list[tuple[str, str]]:
        """Problems with the values as (key, message) pairs."""
        out = []
        if self.kind not in MOTION_KINDS:
            out.append(("motion", f"must be one of {', '.join(MOTION_KINDS)} (got {self.kind!r})"))
        if not 0 <= self.max_slip_deg < 90:
            out.append(("max_slip_deg", f"must be in [0, 90) (got {self.max_slip_deg:g})"))
        if not self.min_turn_radius > 0:
            out.append(("min_turn_radius", f"must be > 0 (got {self.min_turn_radius:g})"))
        return out


@dataclass(frozen=True)
class Segments:
    """Per-segment kinematics of a path (N - 1 segments).

    still: no translation (below the machine-length tolerance); pivot: still
    with a heading change; reverse: moving against the machine's axis;
    slip_deg: the largest slip over the segment (0 where still).
    """

    translation: np.ndarray
    dtheta: np.ndarray
    still: np.ndarray
    pivot: np.ndarray
    reverse: np.ndarray
    slip_deg: np.ndarray


def _max_slip(phi: np.ndarray, th0: np.ndarray, dth: np.ndarray) -> np.ndarray:
    """Largest distance (rad) of phi - theta(s) to a multiple of pi, s in [0, 1].

    theta runs linearly from th0 to th0 + dth while the direction of motion
    phi stays fixed, so the offset is linear in s: its distance to pi Z peaks
    at an end, or reaches pi / 2 where the offset crosses pi / 2 + k pi.
    """
    a0 = phi - th0
    a1 = a0 - dth

    def dist(a: np.ndarray) -> np.ndarray:
        return np.abs((a + math.pi / 2) % math.pi - math.pi / 2)

    lo, hi = np.minimum(a0, a1), np.maximum(a0, a1)
    crosses = np.floor((hi - math.pi / 2) / math.pi) >= np.ceil((lo - math.pi / 2) / math.pi)
    return np.where(crosses, math.pi / 2, np.maximum(dist(a0), dist(a1)))


def segments(path: np.ndarray, machine_length: float) -> Segments:
    """The kinematics of every segment of a path under linear interpolation."""
    path = as_poses(path)
    d = np.diff(path[:, :2], axis=0)
    dth = wrap(np.diff(path[:, 2]))
    trans = np.hypot(d[:, 0], d[:, 1])
    still = trans <= _STILL_FRACTION * machine_length
    mid = path[:-1, 2] + dth / 2
    along = -d[:, 0] * np.sin(mid) + d[:, 1] * np.cos(mid)
    slip = _max_slip(motion_heading(d), path[:-1, 2], dth)
    return Segments(
        translation=trans,
        dtheta=dth,
        still=still,
        pivot=still & (np.abs(dth) > _TURN_EPS),
        reverse=~still & (along < 0),
        slip_deg=np.where(still, 0.0, np.degrees(slip)),
    )


def driving_directions(path: np.ndarray, machine_length: float) -> np.ndarray:
    """+1 (forward), -1 (backward) or 0 (no translation) for each segment."""
    seg = segments(path, machine_length)
    return np.where(seg.still, 0, np.where(seg.reverse, -1, 1))


def cusp_indices(path: np.ndarray, machine_length: float) -> np.ndarray:
    """Pose indices where the driving direction changes (forward <-> backward).

    The one definition of a cusp in the suite: turns in place between the
    two directions do not hide a cusp. Returns the index of the pose where
    the later direction begins.
    """
    sign = driving_directions(path, machine_length)
    moving = np.flatnonzero(sign != 0)
    change = np.flatnonzero(sign[moving][1:] != sign[moving][:-1])
    return moving[change + 1]


def count_cusps(path: np.ndarray, machine_length: float) -> int:
    """Number of changes of driving direction along a path."""
    return len(cusp_indices(path, machine_length))


def _first(mask: np.ndarray) -> tuple[int, int]:
    idx = np.flatnonzero(mask)
    return int(idx[0]), len(idx)


def _more(count: int) -> str:
    return f" (and {count - 1} more)" if count > 1 else ""


def motion_problems(
    path: np.ndarray,
    model: MotionModel,
    heading_offset: np.ndarray,
    theta_max: float,
    machine_length: float,
) -> list[str]:
    """Why the machine cannot drive the path under the model; empty when it can.

    heading_offset: each pose's heading off its local drift axis (the
    scene's heading_offset; the limit is theta_max). Each violation is named
    once, at the first segment (index of its first pose) where it occurs:
    the heading limit, slip, a pivot or reversing where not allowed, and the
    curvature bound where pivots are not allowed.
    """
    path = as_poses(path)
    out = []
    offset = np.asarray(heading_offset, dtype=float)
    over = offset > theta_max + _HEADING_EPS
    if over.any():
        i, n = _first(over)
        out.append(
            f"heading {math.degrees(offset[i]):.2f} deg off the drift axis > "
            f"{math.degrees(theta_max):g} at pose {i}{_more(n)}"
        )
    if model.kind == "holonomic" or len(path) < 2:
        return out
    seg = segments(path, machine_length)
    slip = seg.slip_deg > model.max_slip_deg
    if slip.any():
        i, n = _first(slip)
        worst = float(seg.slip_deg.max())
        out.append(
            f"slip {seg.slip_deg[i]:.1f} deg > {model.max_slip_deg:g} at pose {i}{_more(n)}; "
            f"worst {worst:.1f} deg"
        )
    if not model.pivot and seg.pivot.any():
        i, n = _first(seg.pivot)
        out.append(
            f"turn in place of {abs(seg.dtheta[i]):.4f} rad at pose {i}{_more(n)}; "
            "pivots are not allowed"
        )
    if not model.reverse and seg.reverse.any():
        i, n = _first(seg.reverse)
        out.append(f"drives backwards at pose {i}{_more(n)}; reversing is not allowed")
    if not model.pivot:
        moving = ~seg.still
        kappa = np.zeros_like(seg.translation)
        kappa[moving] = np.abs(seg.dtheta[moving]) / seg.translation[moving]
        sharp = moving & (kappa > (1 + _CURVATURE_SLACK) / model.min_turn_radius)
        if sharp.any():
            i, n = _first(sharp)
            out.append(
                f"curvature {kappa[i]:.3f} 1/m > 1/{model.min_turn_radius:g} at pose {i}{_more(n)}"
            )
    return out
