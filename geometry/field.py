"""Artificial potential fields of the tunnel and the obstacles (Eqs. 3, 4, 7).

Each reading of the paper that is ambiguous is a named field of FieldParams,
set from the scenario file; docs/paper-readings.md explains each one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

LeftPiece = Literal["symmetric", "as-printed"]
BeyondWall = Literal["extend", "clamp"]
PredictorMode = Literal["exact", "paper"]


@dataclass(frozen=True)
class FieldParams:
    """Parameters of the composite field and of the collision predictor.

    eta_road1, eta_road2, psi: Eq. 3 coefficients. t: width of the high-risk
    zone at each wall (m). rate: the exponent's rate (1/m), 2 in the paper.
    left_piece: "symmetric" mirrors the right wall's piece, "as-printed" keeps
    the paper's exp(rate (x - t)), which falls towards the wall.
    beyond_wall: past a wall the field keeps rising ("extend") or holds the
    symmetric wall value ("clamp"); either way it exceeds U_f there.
    U_f: the outline's potential (Eq. 6). U_in, s, R_de: Eq. 4.
    T: reject threshold on P_U; P_T: switch of the exp(P_U) heuristic (Eq. 13).
    predictor: "exact" (true maximum over the outline) or "paper" (Alg. 1:
    sampled outline, nearest grid node). paper_spacing: outline sample spacing;
    paper_grid: grid spacing (0 reads the closed form at the sample itself).
    """

    eta_road1: float = 10.0
    eta_road2: float = 20.0
    psi: float = 1.0
    t: float = 0.8
    rate: float = 2.0
    left_piece: LeftPiece = "symmetric"
    beyond_wall: BeyondWall = "extend"
    U_f: float = 55.0
    U_in: float = 60.0
    s: float = 2.0
    R_de: float = 0.5
    T: float = 0.9
    P_T: float = 0.5
    predictor: PredictorMode = "exact"
    paper_spacing: float = 0.1
    paper_grid: float = 0.1


def wall_field(
    d: np.ndarray, width: float | np.ndarray, p: FieldParams, far: str = "periodic"
) -> np.ndarray:
    """Eq. 3 (symmetric reading) as a function of the distance d to the nearer wall.

    d < 0 lies past the wall. The middle piece uses psi1 = 1 / (W - 2t) and
    psi2 = 1 - t / (W - 2t), which give the paper's 5/22 and 9/11 for
    W = 6 m and t = 0.8 m and make the pieces continuous for any width.
    width may be an array (the local width of each point). Beyond d = W / 2
    (only a junction or a chamber is that wide) far = "centre" holds the
    centre-line's value 0; "periodic" leaves the sine as printed.
    """
    d = np.asarray(d, dtype=float)
    width = np.asarray(width, dtype=float)
    if far == "centre":
        d = np.minimum(d, width / 2)
    t = p.t
    psi1 = 1.0 / (width - 2 * t)
    psi2 = 1.0 - t / (width - 2 * t)
    depth = t - (np.maximum(d, 0.0) if p.beyond_wall == "clamp" else d)
    near = p.eta_road1 * (np.exp(p.rate * np.minimum(depth, 700.0)) + p.psi)
    middle = p.eta_road2 * (np.sin(math.pi * (psi1 * d + psi2)) + 1.0)
    return np.where(d <= t, near, middle)


def tunnel_field(x: np.ndarray, width: float, p: FieldParams) -> np.ndarray:
    """Eq. 3 at lateral positions x (tunnel frame, centre line at x = 0).

    Symmetric about the centre line unless left_piece = "as-printed", which
    keeps the paper's exp(rate (x - t)) between the left wall and x = t.
    """
    u = np.asarray(x, dtype=float) + width / 2  # distance from the left wall
    field = wall_field(np.minimum(u, width - u), width, p)
    if p.left_piece == "as-printed":
        printed = p.eta_road1 * (np.exp(p.rate * (u - p.t)) + p.psi)
        field = np.where((u >= 0) & (u <= p.t), printed, field)
    return field


def tunnel_field_peaks(width: float, p: FieldParams) -> tuple[float, ...]:
    """Lateral positions x of interior local maxima of the tunnel field.

    Between these and the outline's vertices the field is monotone along any
    straight edge, so the exact maximum over an edge is at a vertex or at one
    of these crossings. The symmetric reading has none.
    """
    if p.left_piece == "as-printed":
        return (p.t - width / 2,)
    return ()


def obstacle_field(r: np.ndarray, radius: np.ndarray, p: FieldParams) -> np.ndarray:
    """Eq. 4: the field at distance r from a circle's centre, for radius R."""
    r = np.asarray(r, dtype=float)
    outside = r - radius
    decay = p.U_in * np.exp(-p.s * (outside / p.R_de) ** 2)
    return np.where(outside <= 0, p.U_in, np.where(outside <= p.R_de, decay, 0.0))


def obstacle_gap_field(gap: np.ndarray, p: FieldParams) -> np.ndarray:
    """Eq. 4 as a function of the distance past an obstacle's rim (<= 0: inside).

    For a circle of radius R, gap = r - R; for a box or polygon, the distance
    to it. U_in inside, a Gaussian decay out to R_de past the rim, 0 beyond.
    """
    gap = np.asarray(gap, dtype=float)
    decay = p.U_in * np.exp(-p.s * (gap / p.R_de) ** 2)
    return np.where(gap <= 0, p.U_in, np.where(gap <= p.R_de, decay, 0.0))


def validate_field(p: FieldParams, width: float) -> list[tuple[str, str]]:
    """Problems with the field parameters as (field, message) pairs."""
    problems = []
    for name in ("eta_road1", "eta_road2", "t", "rate", "U_f", "U_in", "R_de", "T"):
        if getattr(p, name) <= 0:
            problems.append((name, f"must be > 0 (got {getattr(p, name)})"))
    if p.s < 0:
        problems.append(("s", f"must be >= 0 (got {p.s})"))
    if p.P_T < 0:
        problems.append(("P_T", f"must be >= 0 (got {p.P_T})"))
    if p.t > 0 and width > 0 and not 2 * p.t < width:
        problems.append(("t", f"must be below half the tunnel width {width / 2:g} (got {p.t})"))
    if p.U_in <= p.U_f:
        problems.append(("U_in", f"must exceed U_f={p.U_f} so a point inside reads as a collision"))
    if p.predictor == "paper":
        if p.paper_spacing <= 0:
            problems.append(("paper_spacing", f"must be > 0 (got {p.paper_spacing})"))
        if p.paper_grid < 0:
            problems.append(("paper_grid", f"must be >= 0 (got {p.paper_grid})"))
    return problems
