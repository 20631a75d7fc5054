"""The machine's T-shaped footprint and the pose frame.

Frames follow docs/paper-readings.md: a pose is (x, y, theta) in the tunnel
frame, x lateral, y along the tunnel, theta counter-clockwise with theta = 0
facing +y. A body point (a, b) is a metres forward and b metres to the left of
the pose's origin, which sits on the machine's axis L_b2 ahead of the rear edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

DIMENSIONS = ("W_b", "L_c", "L_a", "L_b1", "L_b2", "W_bc", "theta_max_deg")

# The machines of the paper: Table 2 and Table 5 (metres and degrees), and
# their motion model. Both are tracked and may pivot and reverse (the paper's
# Fig. 8 nodes turn in place; O1 -> M drives backwards). The paper gives no
# turning radius: min_turn_radius = W_b is our choice, used only by
# curvature-bound planners (Reeds-Shepp, Hybrid A* arcs).
PRESETS: dict[str, dict[str, float | str | bool]] = {
    "roadheader-table2": {
        "W_b": 3.5,
        "L_c": 0.8,
        "L_a": 4.0,
        "L_b1": 3.25,
        "L_b2": 1.325,
        "W_bc": 1.0,
        "theta_max_deg": 20.0,
        "motion": "tracked",
        "max_slip_deg": 2.0,
        "pivot": True,
        "reverse": True,
        "min_turn_radius": 3.5,
    },
    "lab-robot-table5": {
        "W_b": 0.2,
        "L_c": 0.05,
        "L_a": 0.05,
        "L_b1": 0.1325,
        "L_b2": 0.1325,
        "W_bc": 0.1,
        "theta_max_deg": 20.0,
        "motion": "tracked",
        "max_slip_deg": 2.0,
        "pivot": True,
        "reverse": True,
        "min_turn_radius": 0.2,
    },
}


def forward_left(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit forward and left vectors, each (N, 2), for headings theta (N,)."""
    s, c = np.sin(theta), np.cos(theta)
    return np.stack([-s, c], axis=-1), np.stack([-c, -s], axis=-1)


def body_to_world(poses: np.ndarray, body_points: np.ndarray) -> np.ndarray:
    """Place body points (K, 2) as (forward, left) at every pose: (N, K, 2)."""
    poses = as_poses(poses)
    fwd, left = forward_left(poses[:, 2])
    a = body_points[:, 0]
    b = body_points[:, 1]
    return (
        poses[:, None, :2]
        + a[None, :, None] * fwd[:, None, :]
        + b[None, :, None] * left[:, None, :]
    )


def as_poses(poses: np.ndarray) -> np.ndarray:
    """Return poses as a float (N, 3) array; a single pose (3,) becomes (1, 3)."""
    arr = np.asarray(poses, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3), got {arr.shape}")
    return arr


@dataclass(frozen=True)
class Footprint:
    """The T outline of Fig. 3 as reconstructed in the readings doc.

    W_b: body width; L_b1 / L_b2: body length ahead of / behind the origin;
    L_a and W_bc: the cutting arm's length and width; L_c: the cutting head's
    length, which ends in a point on the axis. theta_max is in radians.
    """

    W_b: float
    L_c: float
    L_a: float
    L_b1: float
    L_b2: float
    W_bc: float
    theta_max: float

    @classmethod
    def from_params(cls, params: dict[str, float]) -> Footprint:
        """The footprint of a robot table: the seven DIMENSIONS (other keys ignored)."""
        p = {k: float(params[k]) for k in DIMENSIONS}
        theta_max = math.radians(p.pop("theta_max_deg"))
        return cls(theta_max=theta_max, **p)

    @cached_property
    def key_points(self) -> np.ndarray:
        """K1..K9 as (forward, left), shape (9, 2), counter-clockwise."""
        hb, ha = self.W_b / 2, self.W_bc / 2
        arm_end = self.L_b1 + self.L_a
        return np.array(
            [
                (-self.L_b2, hb),  # K1 rear-left
                (-self.L_b2, -hb),  # K2 rear-right
                (self.L_b1, -hb),  # K3 body-front-right
                (self.L_b1, -ha),  # K4 arm-base-right
                (arm_end, -ha),  # K5 arm-end-right
                (arm_end + self.L_c, 0.0),  # K6 head tip
                (arm_end, ha),  # K7 arm-end-left
                (self.L_b1, ha),  # K8 arm-base-left
                (self.L_b1, hb),  # K9 body-front-left
            ]
        )

    @property
    def convex_piece_index(self) -> tuple[list[int], list[int]]:
        """Key-point indices of the two convex pieces (see convex_pieces)."""
        return [0, 1, 2, 8], [3, 4, 5, 6, 7]

    @cached_property
    def convex_pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """The T split into two convex polygons (counter-clockwise).

        The body rectangle K1 K2 K3 K9, and the arm with its head K4 K5 K6 K7 K8
        (convex because the head's base is the arm's end).
        """
        body, arm = self.convex_piece_index
        return self.key_points[body], self.key_points[arm]

    @cached_property
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Outline edges as start points and end points, each (9, 2)."""
        k = self.key_points
        return k, np.roll(k, -1, axis=0)

    @cached_property
    def reach(self) -> float:
        """Largest distance from the pose's origin to the outline."""
        return float(np.max(np.hypot(self.key_points[:, 0], self.key_points[:, 1])))

    @property
    def length(self) -> float:
        return self.L_b2 + self.L_b1 + self.L_a + self.L_c

    def outline(self, poses: np.ndarray) -> np.ndarray:
        """World coordinates of K1..K9 at every pose, (N, 9, 2); for plotting too."""
        return body_to_world(poses, self.key_points)

    def sample_counts(self, spacing: float) -> np.ndarray:
        """Samples per edge of sample_outline: ceil(length / spacing), at least 1."""
        if spacing <= 0:
            raise ValueError("spacing must be > 0")
        start, end = self.edges
        lengths = np.hypot(*(end - start).T)
        return np.maximum(1, np.ceil(lengths / spacing)).astype(np.int64)

    def sample_outline(self, spacing: float) -> np.ndarray:
        """Body-frame points along the outline by linear interpolation (Alg. 1).

        Each edge gets ceil(length / spacing) evenly spaced points starting at
        its first key point, so every key point is included.
        """
        start, end = self.edges
        pts = []
        for p0, p1, n in zip(start, end, self.sample_counts(spacing).tolist(), strict=True):
            t = np.arange(n)[:, None] / n
            pts.append(p0 + t * (p1 - p0))
        return np.concatenate(pts)

    def validate(self) -> list[tuple[str, str]]:
        """Problems with the dimensions as (field, message) pairs."""
        problems = []
        for name in ("W_b", "L_a", "L_b1", "L_b2", "W_bc"):
            if getattr(self, name) <= 0:
                problems.append((name, f"must be > 0 (got {getattr(self, name)})"))
        if self.L_c < 0:
            problems.append(("L_c", f"must be >= 0 (got {self.L_c})"))
        if self.W_bc > self.W_b:
            problems.append(("W_bc", f"must not exceed W_b={self.W_b} (got {self.W_bc})"))
        if not 0 < self.theta_max < math.pi / 2:
            problems.append(
                (
                    "theta_max_deg",
                    f"must be in (0, 90) (got {math.degrees(self.theta_max):g})",
                )
            )
        return problems
