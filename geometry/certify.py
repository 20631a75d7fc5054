"""Certified collision checking of a continuous motion, from exact clearances.

Along a path with linear interpolation, a footprint point at distance
r <= reach from the pose's origin moves at most |dp| + reach |dtheta| over a
segment. Measure the path by u, the running sum of that bound: between two
poses at u_a and u_b, no footprint point moves more than u_b - u_a. A pose
with clearance c keeps every pose within u-distance c free, so the motion
between two sampled poses is free when c_a + c_b > u_b - u_a. A clearance
of under a micrometre (1e-7 of the machine's length) counts as contact. The certifier
samples the path in u, measures exact clearances (python-fcl) in batches,
and halves every stretch it cannot certify until it is certified, or a
sampled pose really touches the scene, or it gives up.

The same bound gives a lower bound on the clearance over a certified
stretch, (c_a + c_b - (u_b - u_a)) / 2, and stretches are refined until the
smallest sampled clearance is within `tolerance` of that bound, so the
reported minimum clearance is accurate to `tolerance` too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tunnelbench.geometry.footprint import as_poses
from tunnelbench.geometry.motion import wrap

_MAX_ROUNDS = 60  # halvings of one stretch before the certifier gives up on it
_MAX_SAMPLES = 500_000  # clearance samples per path before it gives up (seconds of FCL)
# A clearance below this share of the machine length is contact (a touch: the
# footprint "never touches" a wall), and each certificate keeps this slack for
# the precision of FCL's distances. 1e-7 x 9.375 m is under a micrometre.
_EPS_FRACTION = 1e-7


@dataclass(frozen=True)
class Certificate:
    """The verdict on a continuous motion.

    collision_free: every pose of the motion is proven free. certified: the
    verdict is proven either way (a certificate over every stretch, or a
    sampled pose in contact); false only when the certifier gave up, and
    then collision_free is false too. margin_m: a proven lower bound on the
    clearance over the whole motion (nan unless collision_free).
    min_clearance_m: the smallest sampled clearance (within tolerance of the
    true minimum when collision_free). contact_segment: the path segment of
    the first contact or uncertified stretch (-1 if none). samples: poses
    whose clearance was measured.
    """

    collision_free: bool
    certified: bool
    margin_m: float
    min_clearance_m: float
    mean_clearance_m: float
    contact_segment: int
    contact_clearance_m: float
    samples: int


class _Parametrized:
    """A path as a function of u, the bound on how far the outline has moved."""

    def __init__(self, path: np.ndarray, reach: float) -> None:
        self.path = path
        self.delta = np.diff(path, axis=0)
        self.delta[:, 2] = wrap(self.delta[:, 2])
        bound = np.hypot(self.delta[:, 0], self.delta[:, 1]) + reach * np.abs(self.delta[:, 2])
        self.bound = bound
        self.u = np.concatenate([[0.0], np.cumsum(bound)])

    @property
    def total(self) -> float:
        return float(self.u[-1])

    def segment(self, u: np.ndarray) -> np.ndarray:
        n_seg = len(self.bound)
        return np.clip(np.searchsorted(self.u, u, side="right") - 1, 0, max(n_seg - 1, 0))

    def poses(self, u: np.ndarray) -> np.ndarray:
        if len(self.bound) == 0:
            return np.repeat(self.path[:1], len(u), axis=0)
        j = self.segment(u)
        span = self.bound[j]
        t = np.where(span > 0, (u - self.u[j]) / np.where(span > 0, span, 1.0), 0.0)
        return self.path[j] + np.clip(t, 0.0, 1.0)[:, None] * self.delta[j]


def certify(
    path: np.ndarray,
    clearance: Callable[[np.ndarray], np.ndarray],
    collides: Callable[[np.ndarray], np.ndarray],
    reach: float,
    machine_length: float,
    first_spacing: float,
    tolerance: float,
    margin: float = 0.0,
    measure: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Certificate:
    """Certify the continuous motion along path (linear interpolation) as free, or not.

    clearance / collides: the scene's exact batched queries; measure, if given,
    both at once (the clearance forced <= 0 wherever collides reports contact).
    first_spacing: the u-spacing of the first samples (a cost choice, not a verdict);
    tolerance: how close the sampled minimum clearance must come to the
    proven bound (m). margin: free means every pose keeps a clearance above
    margin as well as the contact threshold (a planner that wants its motions
    to pass the validator wherever their poses are later placed asks for one;
    the validator asks for none).
    """
    path = as_poses(path)
    param = _Parametrized(path, reach)
    eps = _EPS_FRACTION * machine_length + max(margin, 0.0)
    total = param.total
    n = max(1, math.ceil(total / first_spacing)) if total > 0 else 0
    s = np.linspace(0.0, total, n + 1) if n else np.zeros(1)
    vertex_u = param.u  # every vertex, so each pose of the path is measured itself
    s = np.unique(np.concatenate([s, vertex_u]))
    if measure is None:

        def measure(poses: np.ndarray) -> np.ndarray:
            return _measure(poses, clearance, collides)

    c = measure(param.poses(s))
    samples = len(s)
    for _ in range(_MAX_ROUNDS):
        hit = np.flatnonzero(c <= eps)
        if len(hit):
            j = int(param.segment(s[hit[:1]])[0])
            return _result(False, True, s, c, samples, j, float(c[hit[0]]))
        if len(s) < 2:
            break
        gap = np.diff(s)
        lower = (c[:-1] + c[1:] - gap) / 2
        uncertified = lower <= eps
        coarse = lower < c.min() - tolerance
        split = (uncertified | coarse) & (gap > 0)
        if not split.any():
            return _result(True, True, s, c, samples, -1, math.nan, margin=float(lower.min()))
        if samples + int(split.sum()) > _MAX_SAMPLES:
            break
        mid = (s[:-1][split] + s[1:][split]) / 2
        cm = measure(param.poses(mid))
        samples += len(mid)
        order = np.argsort(np.concatenate([s, mid]), kind="stable")
        s = np.concatenate([s, mid])[order]
        c = np.concatenate([c, cm])[order]
    if len(s) < 2:  # a single pose, free
        return _result(True, True, s, c, samples, -1, math.nan, margin=float(c.min()))
    gap = np.diff(s)
    lower = (c[:-1] + c[1:] - gap) / 2
    bad = np.flatnonzero(lower <= eps)
    if not len(bad):  # only the minimum's accuracy was left: the motion is certified
        return _result(True, True, s, c, samples, -1, math.nan, margin=float(lower.min()))
    k = int(bad[0])
    j = int(param.segment(s[k : k + 1])[0])
    return _result(False, False, s, c, samples, j, float(min(c[k], c[k + 1])))


def _measure(
    poses: np.ndarray,
    clearance: Callable[[np.ndarray], np.ndarray],
    collides: Callable[[np.ndarray], np.ndarray],
) -> np.ndarray:
    """Exact clearance of each pose, forced <= 0 wherever the exact test reports contact."""
    c = np.asarray(clearance(poses), dtype=float)
    hit = np.asarray(collides(poses), dtype=bool)
    return np.where(hit, np.minimum(c, 0.0), c)


def _result(
    free: bool,
    certified: bool,
    s: np.ndarray,
    c: np.ndarray,
    samples: int,
    segment: int,
    contact: float,
    margin: float = math.nan,
) -> Certificate:
    if len(s) > 1 and s[-1] > s[0]:
        w = np.diff(s)
        mean = float(((c[:-1] + c[1:]) / 2 * w).sum() / w.sum())
    else:
        mean = float(c.mean())
    return Certificate(
        collision_free=free,
        certified=certified,
        margin_m=margin if free else math.nan,
        min_clearance_m=float(c.min()),
        mean_clearance_m=mean,
        contact_segment=segment,
        contact_clearance_m=contact,
        samples=samples,
    )
