"""The scenario generator: `tunnelbench generate {drift,network}` (generator version 2).

Writes N schema-2 scenario files, each with its queries, that pass `check`,
so that statistics do not hang on a few hand-made queries. Instance k of seed
S draws everything from numpy's PCG64 seeded with SeedSequence(S,
spawn_key=(k,)), the k-th child of SeedSequence(S).spawn(...): instance k
does not depend on N, and the same seed and parameters give the same files,
byte for byte (floats are written with repr after rounding to 0.1 mm, so
they round-trip exactly).

Distributions (U[a, b]: uniform; every parameter is a --set key, the
defaults are in PARAMETERS and docs/generator.md):

- drift: one drift along +y from (0, 0), with bends ~ integer U[bends_min,
  bends_max]; each bend turns by U[bend_angle_min_deg, bend_angle_max_deg],
  left or right with equal odds, except that the drift's headings stay within
  heading_spread_max_deg of each other (the sign is forced when the drawn one
  would break it), so the drift never comes back on itself. One fillet
  radius per drift ~ U[bend_radius_min, bend_radius_max] (the schema has one
  bend_radius per drift); width ~ U[width_min, width_max]; the straight run
  between two arcs (and at the ends) ~ U[straight_min, straight_max].
- network: a main drift drawn the same way with main_bends and
  main_straight_*; crosscuts ~ integer U[crosscuts_min, crosscuts_max]
  straight cross-cuts, each leaving the main drift's axis on a straight
  stretch at a station ~ U over the main drift (at least
  crosscut_spacing_min from the ends and from each other), to a side with
  equal odds, at an angle to the main drift's forward direction ~
  U[crosscut_angle_min_deg, crosscut_angle_max_deg], with length ~
  U[crosscut_length_min, crosscut_length_max] and width ~ U[width_min, main
  width]; a cross-cut that comes within 5 m (wall to wall) of another drift
  is redrawn. A cross-cut starts on a vertex of the main drift's centre-line
  (the junction point, written identically into both centre-lines; it goes
  straight on, so it survives filleting): the two axes meet exactly. Each of
  the two rock corners of a junction gets a chamfer with
  legs ~ U[chamfer_legs_min, chamfer_legs_max] (none below 0.05 m); a
  network whose chamfers cannot all be cut (geometry.tunnel.cut_chamfers) is
  drawn again, so every chamfer written applies; junction_margin is written
  as tunnel.junction_margin.
- obstacles, per drift: parked equipment (boxes against a wall) ~
  Poisson(equipment_per_100m x length / 100), rock piles (polygons against a
  wall) ~ Poisson(piles_per_100m x length / 100), in the order: all
  equipment, then all piles. Each is placed at a station ~ U[end_margin,
  length - end_margin] on a side with equal odds. A box has length ~
  U[equipment_length_*], gap to its wall ~ U[equipment_gap_*] and width ~
  U[equipment_width_min, min(equipment_width_max, width - gap -
  passage_min)], its axis along the drift's local axis. A pile spans
  U[pile_base_*] along its wall, its base 5 cm into the rock, with
  integer U[pile_vertices_*] crest vertices whose depths from the wall are
  U[0.5, 1] x its depth ~ U[pile_depth_min, min(pile_depth_max, width -
  passage_min)] (the deepest is exactly its depth). An obstacle is redrawn
  (at most `attempts` times, then dropped and counted in the file's comment)
  unless it lies inside the tunnel, keeps passage_min from the opposite wall,
  from every other obstacle and from every other drift (junctions stay
  free).
- queries (`queries` per file): in a drift, a start and goal query_length ~
  U[query_length_min, query_length_max] apart along the axis, in a random
  direction of travel; in a network, with odds turn_share, a turn from the
  main drift into a cross-cut (start U[query_length_min, query_length_max] / 2
  before or after the junction facing it, goal a new U[...] / 2, at least the
  main width + 10 m, into the cross-cut facing away; or the reverse, with
  equal odds), else a query along the main drift. Poses lie at
  a lateral offset ~ U[-lateral_max, lateral_max] from the axis and face the
  direction of travel along the local axis. A pose is kept only when it is
  exactly valid: in the tunnel, heading within the limit of the local axis
  (scene.heading_offset), not colliding and with an exact clearance of at
  least query_clearance_min; else it is redrawn, at most `attempts` times,
  then the query is skipped (with a message). An instance left with no query
  is redrawn whole, at most `attempts` times, then skipped (no file).

Every file records its generator, version, seed, instance and a digest of
the parameters in metadata.source ("tunnelbench generate drift, version 2,
seed 7, params 1a2b3c4d5e6f, instance 3"); the report groups instances by
that text without the instance. The comment block at its top lists every
parameter and what was drawn.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.ops

from tunnelbench.bench.errors import UserError, suggest

# Version 2: cross-cuts start on a vertex of the main centre-line (the axes meet
# exactly), chamfers are exact cuts and all of them apply (docs/generator.md).
GENERATOR_VERSION = 2
SOURCE_PREFIX = "tunnelbench generate"
KINDS = ("drift", "network")
# Coordinates and lengths are rounded to this many decimals (0.1 mm) before
# anything is checked, so the file holds exactly what was checked.
DECIMALS = 4
# A pile's base lies this far (m) behind its wall, so no sliver of free space
# separates it from the rock.
PILE_EMBED = 0.05
# Cross-cuts keep this much rock (m) between their walls and other drifts'.
ROCK_BETWEEN = 5.0

# The roadheader's field and metric settings: those of
# scenarios/paper-obstacle-free.toml when generator version 1 was written
# (tests/test_generate.py checks that they still agree).
FIELD: dict[str, Any] = {
    "eta_road1": 10.0,
    "eta_road2": 20.0,
    "psi": 1.0,
    "t": 0.8,
    "rate": 2.0,
    "left_piece": "symmetric",
    "beyond_wall": "extend",
    "U_f": 55.0,
    "U_in": 60.0,
    "s": 2.0,
    "R_de": 0.5,
    "T": 0.9,
    "P_T": 0.7,
    "predictor": "exact",
    "paper_spacing": 0.1,
    "paper_grid": 0.1,
}
METRICS: dict[str, Any] = {
    "step": 0.1,
    "validate_step": 0.01,
    "goal_tol": 0.01,
    "goal_heading_tol_deg": 1.0,
}
ROBOT: dict[str, Any] = {"preset": "roadheader-table2"}


@dataclass(frozen=True)
class Param:
    """One distribution parameter: its default, what it means, its type and lower bound."""

    default: float
    doc: str
    integer: bool = False
    minimum: float = 0.0
    kinds: tuple[str, ...] = KINDS


def _p(default: float, doc: str, **kw: Any) -> Param:
    return Param(default, doc, **kw)


_D, _N = ("drift",), ("network",)
PARAMETERS: dict[str, Param] = {
    "width_min": _p(5.5, "drift width U[min, max] (m); cross-cuts U[min, main width]", minimum=2),
    "width_max": _p(7.0, "", minimum=2),
    "bends_min": _p(2, "number of bends of the drift, integer U[min, max]", integer=True, kinds=_D),
    "bends_max": _p(4, "", integer=True, kinds=_D),
    "main_bends_min": _p(0, "bends of the main drift, integer U", integer=True, kinds=_N),
    "main_bends_max": _p(1, "", integer=True, kinds=_N),
    "bend_angle_min_deg": _p(15.0, "turn of each bend U[min, max] (deg), either way"),
    "bend_angle_max_deg": _p(75.0, ""),
    "heading_spread_max_deg": _p(150.0, "largest spread of a drift's headings (deg)"),
    "bend_radius_min": _p(15.0, "fillet radius of a drift U[min, max] (m), one per drift"),
    "bend_radius_max": _p(40.0, ""),
    "straight_min": _p(30.0, "straight run between arcs and at the ends U (m)", kinds=_D),
    "straight_max": _p(70.0, "", kinds=_D),
    "main_straight_min": _p(100.0, "straight runs of the main drift U (m)", kinds=_N),
    "main_straight_max": _p(180.0, "", kinds=_N),
    "crosscuts_min": _p(2, "number of cross-cuts, integer U", integer=True, minimum=1, kinds=_N),
    "crosscuts_max": _p(3, "", integer=True, minimum=1, kinds=_N),
    "crosscut_angle_min_deg": _p(45.0, "angle to the main drift's forward direction U", kinds=_N),
    "crosscut_angle_max_deg": _p(135.0, "", kinds=_N),
    "crosscut_length_min": _p(40.0, "cross-cut length U (m)", kinds=_N),
    "crosscut_length_max": _p(80.0, "", kinds=_N),
    "crosscut_spacing_min": _p(40.0, "junctions this far apart and from the ends (m)", kinds=_N),
    "chamfer_legs_min": _p(0.0, "chamfer legs at each rock corner of a junction U (m)", kinds=_N),
    "chamfer_legs_max": _p(3.0, "", kinds=_N),
    "junction_margin": _p(2.0, "tunnel.junction_margin (m)", kinds=_N),
    "equipment_per_100m": _p(1.0, "parked equipment: Poisson mean per 100 m of drift"),
    "equipment_length_min": _p(4.0, "box length U (m)"),
    "equipment_length_max": _p(10.0, ""),
    "equipment_width_min": _p(1.0, "box width U[min, min(max, width - gap - passage_min)] (m)"),
    "equipment_width_max": _p(2.0, ""),
    "equipment_gap_min": _p(0.05, "gap between a box and its wall U (m)"),
    "equipment_gap_max": _p(0.3, ""),
    "piles_per_100m": _p(1.0, "rock piles: Poisson mean per 100 m of drift"),
    "pile_base_min": _p(2.0, "pile length along its wall U (m)"),
    "pile_base_max": _p(6.0, ""),
    "pile_depth_min": _p(0.4, "pile depth from its wall U[min, min(max, width - passage_min)]"),
    "pile_depth_max": _p(1.2, ""),
    "pile_vertices_min": _p(3, "crest vertices of a pile, integer U", integer=True, minimum=1),
    "pile_vertices_max": _p(6, "", integer=True, minimum=1),
    "passage_min": _p(4.0, "free width kept beside and between obstacles (m)"),
    "end_margin": _p(12.0, "obstacles and query poses keep this far from drift ends (m)"),
    "queries": _p(2, "queries per file", integer=True, minimum=1),
    "query_length_min": _p(30.0, "start-goal distance along the axis U (m)"),
    "query_length_max": _p(90.0, ""),
    "turn_share": _p(0.5, "odds that a network query turns into a cross-cut", kinds=_N),
    "lateral_max": _p(0.5, "lateral offset of a query pose U[-max, max] (m)"),
    "query_clearance_min": _p(0.25, "exact clearance a query pose needs (m)"),
    "attempts": _p(100, "draws of a pose, an obstacle or an instance", integer=True, minimum=1),
}

# Pairs (name_min, name_max) that must be ordered.
_PAIRS = sorted(
    {k[: -len("_min")] for k in PARAMETERS if k.endswith("_min") and f"{k[:-4]}_max" in PARAMETERS}
    | {
        k[: -len("_min_deg")]
        for k in PARAMETERS
        if k.endswith("_min_deg") and f"{k[:-8]}_max_deg" in PARAMETERS
    }
)


def parameter_names(kind: str) -> list[str]:
    """The parameters of a generator kind, in documentation order."""
    return [k for k, p in PARAMETERS.items() if kind in p.kinds]


def resolve_parameters(kind: str, given: Mapping[str, Any]) -> dict[str, float]:
    """Every parameter of kind: its default unless given. Raises UserError (one
    line naming the key) on an unknown key, a wrong type or an inconsistent value."""
    if kind not in KINDS:
        raise UserError(f"generate: unknown kind {kind!r}{suggest(kind, KINDS)}")
    names = parameter_names(kind)
    out: dict[str, float] = {k: PARAMETERS[k].default for k in names}
    for key, value in given.items():
        if key not in out:
            raise UserError(f"--set: unknown parameter {key!r} for {kind}{suggest(key, names)}")
        p = PARAMETERS[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"--set {key}: must be a number (got {value!r})")
        if p.integer and value != int(value):
            raise UserError(f"--set {key}: must be an integer (got {value!r})")
        if not math.isfinite(value) or value < p.minimum:
            raise UserError(f"--set {key}: must be >= {p.minimum:g} (got {value!r})")
        out[key] = int(value) if p.integer else float(value)
    _check_consistent(kind, out)
    return out


def _check_consistent(kind: str, p: Mapping[str, float]) -> None:
    def fail(key: str, message: str) -> None:
        raise UserError(f"--set {key}: {message}")

    for stem in _PAIRS:
        lo, hi = (f"{stem}_min", f"{stem}_max")
        if lo not in p:
            lo, hi = f"{stem}_min_deg", f"{stem}_max_deg"
        if lo in p and p[lo] > p[hi]:
            fail(hi, f"must be >= {lo} = {p[lo]:g} (got {p[hi]:g})")
    if p["bend_angle_max_deg"] >= 180:
        fail("bend_angle_max_deg", f"must be < 180 (got {p['bend_angle_max_deg']:g})")
    if 2 * p["bend_angle_max_deg"] > p["heading_spread_max_deg"]:
        fail(
            "heading_spread_max_deg",
            f"must be at least twice bend_angle_max_deg = {p['bend_angle_max_deg']:g}, "
            f"so that a bend can always turn one way (got {p['heading_spread_max_deg']:g})",
        )
    if p["heading_spread_max_deg"] >= 180:
        fail("heading_spread_max_deg", "must be < 180, else a drift may fold back on itself")
    if not p["bend_radius_min"] > p["width_max"] / 2:
        fail("bend_radius_min", f"must exceed width_max / 2 = {p['width_max'] / 2:g}")
    if not 2 * FIELD["t"] < p["width_min"]:
        fail("width_min", f"must exceed twice the field's t = {FIELD['t']:g}")
    if kind == "network":
        for key in ("crosscut_angle_min_deg", "crosscut_angle_max_deg"):
            if not 0 < p[key] < 180:
                fail(key, f"must lie in (0, 180) (got {p[key]:g})")
        if not 0 <= p["turn_share"] <= 1:
            fail("turn_share", f"must lie in [0, 1] (got {p['turn_share']:g})")


def parameters_digest(kind: str, params: Mapping[str, float]) -> str:
    """12 hex digits of the sha256 of the kind, version and parameters."""
    text = json.dumps(
        {"kind": kind, "version": GENERATOR_VERSION, "params": dict(sorted(params.items()))},
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def source_line(kind: str, seed: int, digest: str, instance: int) -> str:
    """metadata.source of a generated file."""
    return (
        f"{SOURCE_PREFIX} {kind}, version {GENERATOR_VERSION}, seed {seed}, "
        f"params {digest}, instance {instance}"
    )


_SOURCE = re.compile(r"^(?P<run>tunnelbench generate \S+, version \d+, .*), instance (?P<k>\d+)$")


def parse_source(source: str) -> tuple[str, int] | None:
    """(generator run, instance) of a generated file's metadata.source, else None."""
    m = _SOURCE.match(source or "")
    return (m["run"], int(m["k"])) if m else None


def instance_rng(seed: int, instance: int) -> np.random.Generator:
    """The generator of instance k: SeedSequence(seed).spawn(...)[k], whatever N is."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(instance,))))


# ----- TOML output --------------------------------------------------------------------
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(key: str) -> str:
    return key if _BARE.match(key) else toml_string(key)


def toml_string(text: str) -> str:
    """A TOML basic string (escapes quotes, backslashes and control characters)."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(value: Any) -> str:
    """An inline TOML value; floats with repr, so they read back exactly."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"cannot write {value!r} to a scenario file")
        return repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__}")


def _is_table(v: Any) -> bool:
    return isinstance(v, Mapping)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def toml_dumps(data: Mapping[str, Any]) -> str:
    """A TOML document: scalars and inline arrays first in each table, then its
    tables and arrays of tables, in the mapping's order."""
    lines: list[str] = []
    _emit(lines, [], data, header=None)
    return "\n".join(lines).strip("\n") + "\n"


def _emit(lines: list[str], path: list[str], table: Mapping[str, Any], header: str | None) -> None:
    if header is not None:
        if lines:
            lines.append("")
        lines.append(header)
    for k, v in table.items():
        if not _is_table(v) and not _is_table_array(v):
            lines.append(f"{toml_key(k)} = {toml_value(v)}")
    for k, v in table.items():
        name = ".".join(toml_key(p) for p in [*path, k])
        if _is_table(v):
            _emit(lines, [*path, k], v, f"[{name}]")
        elif _is_table_array(v):
            for item in v:
                _emit(lines, [*path, k], item, f"[[{name}]]")


# ----- plane geometry -------------------------------------------------------------------
def _r(x: float) -> float:
    return round(float(x), DECIMALS) + 0.0  # + 0.0: no "-0.0" in the files


def _direction(heading: float) -> np.ndarray:
    """Unit vector of a heading (rad, counter-clockwise from +y)."""
    return np.array([-math.sin(heading), math.cos(heading)])


def _heading_deg(v: np.ndarray) -> float:
    return math.degrees(math.atan2(-float(v[0]), float(v[1])))


@dataclass
class _Centreline:
    """A sampled centre-line (as written), its width and fillet radius."""

    name: str
    points: list[list[float]]
    width: float
    bend_radius: float
    notes: list[str] = field(default_factory=list)


def _bent_line(
    rng: np.random.Generator,
    p: Mapping[str, float],
    n_bends: int,
    straight: tuple[float, float],
    start: np.ndarray,
    heading: float,
) -> tuple[np.ndarray, float, list[float]]:
    """A polyline with n_bends corners whose fillets fit: (points, radius, turns in deg).

    Each segment is its straight run plus twice the larger tangent length
    R tan(turn / 2) of its corners, so every arc fits (geometry.fillet).
    """
    radius = float(rng.uniform(p["bend_radius_min"], p["bend_radius_max"]))
    spread = math.radians(p["heading_spread_max_deg"])
    turns, h, lo, hi = [], heading, heading, heading
    for _ in range(n_bends):
        a = math.radians(float(rng.uniform(p["bend_angle_min_deg"], p["bend_angle_max_deg"])))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        if max(hi, h + sign * a) - min(lo, h + sign * a) > spread:
            sign = -sign  # the other way always fits: spread >= 2 x the largest turn
        h += sign * a
        lo, hi = min(lo, h), max(hi, h)
        turns.append(sign * a)
    tangents = [0.0, *(radius * math.tan(abs(a) / 2) for a in turns), 0.0]
    pts, h = [np.asarray(start, dtype=float)], heading
    for j in range(n_bends + 1):
        run = float(rng.uniform(*straight))
        seg = run + 2 * max(tangents[j], tangents[j + 1])
        pts.append(pts[-1] + seg * _direction(h))
        if j < n_bends:
            h += turns[j]
    return np.array(pts), radius, [math.degrees(a) for a in turns]


def _band(points: np.ndarray, width: float) -> shapely.Geometry:
    from tunnelbench.geometry.tunnel import drift_polygon

    return drift_polygon(points, width)


def _frame_at(line: shapely.LineString, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Point and unit tangent of a line at station s (the tangent of its segment there)."""
    s = min(max(s, 0.0), line.length)
    a = np.asarray(line.interpolate(max(0.0, s - 0.05)).coords[0])
    b = np.asarray(line.interpolate(min(line.length, s + 0.05)).coords[0])
    d = b - a
    return np.asarray(line.interpolate(s).coords[0]), d / np.hypot(*d)


def _left(t: np.ndarray) -> np.ndarray:
    return np.array([-t[1], t[0]])


# ----- one instance ---------------------------------------------------------------------
@dataclass
class Instance:
    """A drawn instance: the scenario data to write and notes for its comment block."""

    data: dict[str, Any]
    notes: list[str]
    skipped: list[str]


class _Redraw(Exception):
    """This draw of an instance cannot be completed; draw it again."""


def _drift_tunnel(rng: np.random.Generator, p: Mapping[str, float]) -> list[_Centreline]:
    n = int(rng.integers(p["bends_min"], p["bends_max"] + 1))
    width = float(rng.uniform(p["width_min"], p["width_max"]))
    pts, radius, turns = _bent_line(
        rng, p, n, (p["straight_min"], p["straight_max"]), np.zeros(2), 0.0
    )
    c = _Centreline("drift", [[_r(x), _r(y)] for x, y in pts], _r(width), _r(radius))
    c.notes.append(
        f"drift: width {c.width:g} m, {n} bends ({', '.join(f'{t:+.1f}' for t in turns)} deg), "
        f"bend radius {c.bend_radius:g} m"
    )
    return [c]


def _network_tunnel(
    rng: np.random.Generator, p: Mapping[str, float]
) -> tuple[list[_Centreline], list[dict[str, Any]]]:
    """The main drift, its cross-cuts and the chamfers of their rock corners."""
    from tunnelbench.geometry.tunnel import fillet

    n = int(rng.integers(p["main_bends_min"], p["main_bends_max"] + 1))
    width = _r(rng.uniform(p["width_min"], p["width_max"]))
    pts, radius, turns = _bent_line(
        rng, p, n, (p["main_straight_min"], p["main_straight_max"]), np.zeros(2), 0.0
    )
    main = _Centreline("main", [[_r(x), _r(y)] for x, y in pts], width, _r(radius))
    main.notes.append(
        f"main: width {width:g} m, {n} bends ({', '.join(f'{t:+.1f}' for t in turns)} deg), "
        f"bend radius {main.bend_radius:g} m"
    )
    axis = fillet(np.array(main.points), main.bend_radius, 0.01)
    line = shapely.LineString(axis)
    # Straight stretches of the filleted axis: its segments longer than an arc chord.
    seg = np.hypot(*np.diff(axis, axis=0).T)
    starts = np.r_[0.0, np.cumsum(seg)[:-1]]
    straights = [(s0, s0 + ds) for s0, ds in zip(starts, seg, strict=True) if ds > 5.0]
    n_cc = int(rng.integers(p["crosscuts_min"], p["crosscuts_max"] + 1))
    drifts, chamfers, stations = [main], [], []
    bands = [_band(axis, width)]
    for i in range(n_cc):
        for _ in range(int(p["attempts"])):
            got = _draw_crosscut(rng, p, main, line, straights, stations, bands, i)
            if got is not None:
                break
        else:
            raise _Redraw(f"no room for cross-cut {i + 1} after {int(p['attempts'])} draws")
        cc, station, corners = got
        stations.append(station)
        drifts.append(cc)
        ccl = np.array(cc.points)
        bands.append(_band(ccl, cc.width))
        for corner in corners:
            legs = _r(rng.uniform(p["chamfer_legs_min"], p["chamfer_legs_max"]))
            if legs >= 0.05:
                chamfers.append({"corner": [_r(corner[0]), _r(corner[1])], "legs": legs})
                cc.notes[-1] += f", chamfer {legs:g} m"
    main.points = _with_junctions(main.points, [d.points[0] for d in drifts[1:]])
    return drifts, chamfers


def _with_junctions(points: list[list[float]], junctions: list[list[float]]) -> list[list[float]]:
    """The centre-line with each junction point inserted as a vertex of the
    segment it lies on, so that a cross-cut starting there shares it exactly.

    Rounded to 0.1 mm, a junction point lies up to 7e-5 m off its segment: the
    centre-line turns there by far less than STRAIGHT_TURN, so the fillet keeps
    it as it is (geometry.scene.Drift). Raises _Redraw when it would not.
    """
    from tunnelbench.geometry.tunnel import STRAIGHT_TURN

    line = shapely.LineString(points)
    ends = np.r_[0.0, np.cumsum(np.hypot(*np.diff(np.asarray(points), axis=0).T))]
    out = [list(q) for q in points]
    at = sorted((float(line.project(shapely.Point(j))), j) for j in junctions)
    for s, j in reversed(at):  # from the far end, so earlier indices stay put
        k = int(np.searchsorted(ends, s))  # the segment (k - 1, k) holds the point
        if not 0 < k < len(ends) or min(s - ends[k - 1], ends[k] - s) < 1.0:
            raise _Redraw("a junction point lies at a vertex of the main drift")
        a, b = np.asarray(out[k - 1]), np.asarray(out[k])
        u, v = np.asarray(j) - a, b - np.asarray(j)
        turn = math.atan2(u[0] * v[1] - u[1] * v[0], float(u @ v))
        if abs(turn) > STRAIGHT_TURN / 10:
            raise _Redraw(f"a junction point turns the main drift by {turn:.2g} rad")
        out.insert(k, list(j))
    return out


def _draw_crosscut(
    rng: np.random.Generator,
    p: Mapping[str, float],
    main: _Centreline,
    line: shapely.LineString,
    straights: Sequence[tuple[float, float]],
    stations: Sequence[float],
    bands: Sequence[shapely.Geometry],
    i: int,
) -> tuple[_Centreline, float, list[np.ndarray]] | None:
    """One draw of cross-cut i (None when it does not fit)."""
    W = main.width
    s = float(rng.uniform(0.0, line.length))
    side = 1.0 if rng.random() < 0.5 else -1.0
    angle = math.radians(
        float(rng.uniform(p["crosscut_angle_min_deg"], p["crosscut_angle_max_deg"]))
    )
    length = float(rng.uniform(p["crosscut_length_min"], p["crosscut_length_max"]))
    width = _r(rng.uniform(p["width_min"], W))
    # The junction's reach along the main drift, chamfers included.
    reach = width / (2 * math.sin(angle)) + W / (2 * abs(math.tan(angle)) + 1e-9)
    reach = min(reach, 4 * W) + p["chamfer_legs_max"] + 2.0
    spacing = p["crosscut_spacing_min"]
    if not spacing <= s <= line.length - spacing:
        return None
    if any(abs(s - t) < spacing for t in stations):
        return None
    if not any(a + reach <= s <= b - reach for a, b in straights):
        return None
    origin, t = _frame_at(line, s)
    origin = np.array([_r(origin[0]), _r(origin[1])])
    heading = math.atan2(-t[0], t[1]) + side * angle
    end = origin + length * _direction(heading)
    pts = np.array([origin, [_r(end[0]), _r(end[1])]])
    cc_line = shapely.LineString(pts)
    # Away from the junction the cross-cut keeps ROCK_BETWEEN of rock to every drift.
    clear_from = ((W + width) / 2 + ROCK_BETWEEN + 1.0) / math.sin(angle)
    if clear_from >= length - p["end_margin"]:
        return None
    far = shapely.ops.substring(cc_line, clear_from, length)
    own = far.buffer(width / 2, cap_style="flat")
    if any(shapely.distance(own, band) < ROCK_BETWEEN for band in bands):
        return None
    cc = _Centreline(f"crosscut-{i + 1}", pts.tolist(), width, 0.0)
    cc.notes.append(
        f"crosscut-{i + 1}: width {width:g} m, length {length:.1f} m, at station {s:.1f} m "
        f"of main, {math.degrees(angle):.1f} deg to its {'left' if side > 0 else 'right'}"
    )
    # The rock corners: where the cross-cut's walls cross the main drift's wall on its side.
    main_wall = line.offset_curve(side * W / 2)
    corners = []
    for k in (-1.0, 1.0):
        wall = cc_line.offset_curve(k * width / 2)
        hit = shapely.intersection(wall, main_wall)
        pts_hit = shapely.get_coordinates(hit)
        if len(pts_hit) != 1:
            return None
        corners.append(pts_hit[0])
    return cc, s, corners


def _obstacles(
    rng: np.random.Generator,
    p: Mapping[str, float],
    scene: Any,
    notes: list[str],
    skipped: list[str],
) -> list[dict[str, Any]]:
    """Parked equipment and rock piles along every drift of a tunnel-only scene."""
    from tunnelbench.geometry import Box, PolygonObstacle

    region = scene.map.region
    axes = scene.map.axes
    bands = [_band(a.points, a.width) for a in axes]
    placed: list[shapely.Geometry] = []
    out: list[dict[str, Any]] = []
    for i, axis in enumerate(axes):
        line = axis.line
        others = [b for j, b in enumerate(bands) if j != i]
        lam = axis.length / 100.0
        counts = {
            "box": int(rng.poisson(p["equipment_per_100m"] * lam)),
            "polygon": int(rng.poisson(p["piles_per_100m"] * lam)),
        }
        for kind, count in counts.items():
            for j in range(count):
                label = f"{'equipment' if kind == 'box' else 'pile'} {j + 1} of {axis.name}"
                for _ in range(int(p["attempts"])):
                    spec = (_draw_box if kind == "box" else _draw_pile)(rng, p, line, axis.width)
                    if spec is None:
                        continue
                    geom = (
                        Box(
                            "",
                            spec["x"],
                            spec["y"],
                            spec["length"],
                            spec["width"],
                            math.radians(spec["angle_deg"]),
                        ).geometry
                        if kind == "box"
                        else PolygonObstacle("", tuple(map(tuple, spec["points"]))).geometry
                    )
                    if _fits(geom, kind, spec, region, line, axis.width, others, placed, p):
                        break
                else:
                    skipped.append(f"{label}: dropped after {int(p['attempts'])} draws")
                    continue
                placed.append(geom)
                stem = "loader" if kind == "box" else "pile"
                name = f"{stem}-{sum(o['kind'] == kind for o in out) + 1}"
                out.append({"kind": kind, "name": name, **spec})
        notes.append(f"{axis.name}: {counts['box']} equipment, {counts['polygon']} piles drawn")
    return out


def _fits(
    geom: shapely.Geometry,
    kind: str,
    spec: Mapping[str, Any],
    region: shapely.Geometry,
    line: shapely.LineString,
    width: float,
    others: Sequence[shapely.Geometry],
    placed: Sequence[shapely.Geometry],
    p: Mapping[str, float],
) -> bool:
    """The placement rules: inside the tunnel, passage kept, junctions and others clear."""
    from tunnelbench.geometry.shapes import polygon_problems

    if kind == "polygon" and polygon_problems(spec["points"]):
        return False
    inside = geom if kind == "box" else geom.buffer(-2 * PILE_EMBED)
    if inside.is_empty or not region.contains(inside):
        return False
    if not region.contains(geom.representative_point()):
        return False
    passage = p["passage_min"]
    opposite = line.offset_curve(-spec["_side"] * width / 2)
    if shapely.distance(geom, opposite) < passage:
        return False
    if any(shapely.distance(geom, o) < passage for o in others):
        return False
    return all(shapely.distance(geom, o) >= passage for o in placed)


def _station(rng: np.random.Generator, p: Mapping[str, float], line: shapely.LineString) -> float:
    lo, hi = p["end_margin"], line.length - p["end_margin"]
    return float(rng.uniform(lo, hi)) if hi > lo else math.nan


def _draw_box(
    rng: np.random.Generator, p: Mapping[str, float], line: shapely.LineString, W: float
) -> dict[str, Any] | None:
    s = _station(rng, p, line)
    side = 1.0 if rng.random() < 0.5 else -1.0
    length = _r(rng.uniform(p["equipment_length_min"], p["equipment_length_max"]))
    gap = float(rng.uniform(p["equipment_gap_min"], p["equipment_gap_max"]))
    top = min(p["equipment_width_max"], W - gap - p["passage_min"])
    if math.isnan(s) or top < p["equipment_width_min"]:
        return None
    width = _r(rng.uniform(p["equipment_width_min"], top))
    at, t = _frame_at(line, s)
    centre = at + side * _left(t) * (W / 2 - gap - width / 2)
    return {
        "x": _r(centre[0]),
        "y": _r(centre[1]),
        "length": length,
        "width": width,
        "angle_deg": _r(_heading_deg(t)),
        "_side": side,
    }


def _draw_pile(
    rng: np.random.Generator, p: Mapping[str, float], line: shapely.LineString, W: float
) -> dict[str, Any] | None:
    s = _station(rng, p, line)
    side = 1.0 if rng.random() < 0.5 else -1.0
    base = float(rng.uniform(p["pile_base_min"], p["pile_base_max"]))
    top = min(p["pile_depth_max"], W - p["passage_min"])
    n = int(rng.integers(p["pile_vertices_min"], p["pile_vertices_max"] + 1))
    if math.isnan(s) or top < p["pile_depth_min"]:
        return None
    depth = float(rng.uniform(p["pile_depth_min"], top))
    u0, u1 = s - base / 2, s + base / 2
    crest_u = np.sort(rng.uniform(u0, u1, n))
    crest_v = depth * rng.uniform(0.5, 1.0, n)
    crest_v[int(rng.integers(0, n))] = depth

    def at(u: float, v: float) -> list[float]:
        q, t = _frame_at(line, u)
        xy = q + side * _left(t) * (W / 2 - v)
        return [_r(xy[0]), _r(xy[1])]

    steps = max(2, math.ceil(base / 0.5) + 1)
    pts = [at(u, -PILE_EMBED) for u in np.linspace(u0, u1, steps)]
    pts += [at(u, v) for u, v in zip(crest_u[::-1], crest_v[::-1], strict=True)]
    return {"points": pts, "_side": side}


# ----- queries ----------------------------------------------------------------------------
def _pose(
    scene: Any, line: shapely.LineString, s: float, lateral: float, forward: bool
) -> list[float]:
    """[x, y, theta_deg] at station s, lateral metres left of the axis, facing
    along the axis (forward: towards increasing s).

    The heading is that of the axis segment the validator finds nearest
    (scene.map.axis_at), so the pose faces exactly along its local axis; when
    that segment is not this drift's (near another drift) it is the line's tangent.
    """
    q, t = _frame_at(line, s)
    xy = q + _left(t) * lateral
    xy = np.array([_r(xy[0]), _r(xy[1])])
    tangent = math.atan2(-t[0], t[1])
    axis = float(scene.map.axis_at(xy[None])[0][0])
    off = math.remainder(axis - tangent, 2 * math.pi)
    heading = axis if abs(off) < 0.2 else tangent
    if not forward:
        heading += math.pi
    return [float(xy[0]), float(xy[1]), _r(math.degrees(math.remainder(heading, 2 * math.pi)))]


def pose_problem(scene: Any, pose: Sequence[float], min_clearance: float) -> str:
    """Why a query pose [x, y, theta_deg] is not exactly valid, or ''."""
    rad = np.array([[pose[0], pose[1], math.radians(pose[2])]])
    if not scene.map.contains(rad[:, :2])[0]:
        return "off the tunnel"
    if float(scene.heading_offset(rad)[0]) > scene.footprint.theta_max:
        return "heading off the local axis"
    if bool(scene.collides(rad)[0]):
        return "collides"
    if float(scene.clearance(rad)[0]) < min_clearance:
        return "clearance below query_clearance_min"
    return ""


def _queries(
    rng: np.random.Generator,
    p: Mapping[str, float],
    scene: Any,
    kind: str,
    notes: list[str],
    skipped: list[str],
) -> list[dict[str, Any]]:
    axes = scene.map.axes
    out = []
    for i in range(int(p["queries"])):
        turn = kind == "network" and len(axes) > 1 and rng.random() < p["turn_share"]
        what = "turn" if turn else "along"
        for _ in range(int(p["attempts"])):
            drawn = _draw_turn(rng, p, scene) if turn else _draw_along(rng, p, scene)
            if drawn is None:
                continue
            start, goal, note = drawn
            if not pose_problem(scene, start, p["query_clearance_min"]) and not pose_problem(
                scene, goal, p["query_clearance_min"]
            ):
                out.append({"name": f"{what}-{i + 1}", "start": start, "goal": goal, "note": note})
                break
        else:
            skipped.append(f"query {i + 1} ({what}): skipped after {int(p['attempts'])} draws")
    notes.append(f"{len(out)} of {int(p['queries'])} queries placed")
    return out


def _draw_along(
    rng: np.random.Generator, p: Mapping[str, float], scene: Any
) -> tuple[list[float], list[float], str] | None:
    line = scene.map.axes[0].line
    m = p["end_margin"]
    span = line.length - 2 * m
    length = min(float(rng.uniform(p["query_length_min"], p["query_length_max"])), span)
    if length <= 0:
        return None
    s0 = float(rng.uniform(m, line.length - m - length))
    s1 = s0 + length
    forward = rng.random() < 0.5
    lat = rng.uniform(-p["lateral_max"], p["lateral_max"], 2)
    a = _pose(scene, line, s0, float(lat[0]), forward)
    b = _pose(scene, line, s1, float(lat[1]), forward)
    start, goal = (a, b) if forward else (b, a)
    lo, hi = (s0, s1) if forward else (s1, s0)
    return start, goal, f"along the axis from station {lo:.1f} m to {hi:.1f} m"


def _draw_turn(
    rng: np.random.Generator, p: Mapping[str, float], scene: Any
) -> tuple[list[float], list[float], str] | None:
    axes = scene.map.axes
    main, cc = axes[0], axes[int(rng.integers(1, len(axes)))]
    line, cline = main.line, cc.line
    junction = float(line.project(shapely.Point(cline.coords[0])))
    before = rng.random() < 0.5
    d1 = float(rng.uniform(p["query_length_min"], p["query_length_max"])) / 2
    d2 = float(rng.uniform(p["query_length_min"], p["query_length_max"])) / 2
    m = p["end_margin"]
    s_main = min(max(junction - d1 if before else junction + d1, m), line.length - m)
    # Out of the junction: at least the main drift's width plus the machine's length.
    s_cc = min(max(d2, main.width + 10.0), cline.length - m)
    if s_cc <= main.width or abs(s_main - junction) < main.width:
        return None
    lat = rng.uniform(-p["lateral_max"], p["lateral_max"], 2)
    on_main = _pose(scene, line, s_main, float(lat[0]), forward=before)
    in_cc = _pose(scene, cline, s_cc, float(lat[1]), forward=True)
    note = f"main station {s_main:.1f} m -> {cc.name} at {s_cc:.1f} m from the main axis"
    if rng.random() < 0.5:
        return on_main, in_cc, note
    back_cc = _pose(scene, cline, s_cc, float(lat[1]), forward=False)
    back_main = _pose(scene, line, s_main, float(lat[0]), forward=not before)
    return back_cc, back_main, f"{cc.name} at {s_cc:.1f} m -> main station {s_main:.1f} m"


# ----- instances and files ----------------------------------------------------------------
def _placeholder(data: Mapping[str, Any]) -> dict[str, Any]:
    """The data with a placeholder query, so the schema (which needs one) accepts it."""
    return {
        **data,
        "queries": [{"name": "placeholder", "start": [0.0, 0.0, 0.0], "goal": [0.0] * 3}],
    }


def _scene(data: Mapping[str, Any]) -> Any:
    """The scene of scenario data, built exactly as the loader builds it.

    Parameters that draw a tunnel beyond check's sane ranges (docs/scenario-format.md)
    are a user error, named with the first key that breaks them."""
    from pydantic import ValidationError

    from tunnelbench.bench.scenario import ExtentError, ScenarioSpec, _format_errors, build_scene

    name = data["metadata"]["name"]
    try:
        spec = ScenarioSpec.model_validate(_placeholder(data))
    except ValidationError as exc:
        first = _format_errors(name, exc)[0]
        raise UserError(f"generate: --set draws a file that check rejects ({first})") from None
    try:
        return build_scene(spec)
    except ExtentError as exc:
        key, message = exc.problems[0]
        raise UserError(
            f"generate: --set draws a file that check rejects ({name}: {key}: {message})"
        ) from None


def draw_instance(kind: str, params: Mapping[str, float], seed: int, k: int) -> Instance:
    """Instance k of a generator run; its data is empty (and skipped says why)
    when it cannot be drawn in `attempts` tries."""
    from pydantic import ValidationError

    from tunnelbench.bench.scenario import ScenarioSpec, semantic_problems

    rng = instance_rng(seed, k)
    digest = parameters_digest(kind, params)
    defaults = {n: PARAMETERS[n].default for n in parameter_names(kind)}
    tag = f"s{seed}" + ("" if dict(params) == defaults else f"-{digest[:6]}")
    name = f"gen-{kind}-{tag}-{k:04d}"
    why = []
    for _ in range(int(params["attempts"])):
        notes: list[str] = []
        skipped: list[str] = []
        try:
            if kind == "drift":
                drifts, chamfers = _drift_tunnel(rng, params), []
            else:
                drifts, chamfers = _network_tunnel(rng, params)
        except _Redraw as exc:
            why.append(str(exc))
            continue
        tunnel: dict[str, Any] = {}
        if kind == "network":
            tunnel["junction_margin"] = float(params["junction_margin"])
        tunnel["drifts"] = [
            {"name": d.name, "centreline": d.points, "width": d.width, "bend_radius": d.bend_radius}
            for d in drifts
        ]
        if chamfers:
            tunnel["chamfers"] = chamfers
        for d in drifts:
            notes += d.notes
        data: dict[str, Any] = {
            "schema_version": 2,
            "metadata": {
                "name": name,
                "description": "",
                "source": source_line(kind, seed, digest, k),
            },
            "tunnel": tunnel,
            "robot": dict(ROBOT),
            "obstacles": [],
            "field": dict(FIELD),
            "metrics": dict(METRICS),
            "run": {"repeats": 1},
        }
        try:  # a chamfer that cannot be cut, a bend that no longer fits: draw again
            bare = _scene(data)
        except ValidationError:  # the schema rejects the data: a generator bug
            raise
        except ValueError as exc:
            why.append(str(exc))
            continue
        obstacles = _obstacles(rng, params, bare, notes, skipped)
        for o in obstacles:
            o.pop("_side")
        data["obstacles"] = obstacles
        scene = _scene(data)
        spec = ScenarioSpec.model_validate(_placeholder(data))
        problems = semantic_problems(name, spec, scene, check_queries=False)
        if problems:  # the placement rules should make this impossible
            why.append(problems[0])
            continue
        queries = _queries(rng, params, scene, kind, notes, skipped)
        if not queries:
            why.append("no query could be placed")
            continue
        data["queries"] = queries
        boxes = sum(o["kind"] == "box" for o in obstacles)
        data["metadata"]["description"] = (
            f"Generated {kind} ({len(drifts)} drift{'s' if len(drifts) > 1 else ''}, "
            f"{boxes} parked equipment, {len(obstacles) - boxes} rock piles, "
            f"{len(queries)} queries); parameters in the comment block at the top."
        )
        return Instance(data, notes, skipped)
    return Instance({}, [], [f"{name}: skipped after {len(why)} draws ({why[-1]})"])


def render_file(kind: str, params: Mapping[str, float], seed: int, k: int, inst: Instance) -> str:
    """The text of a generated file: its comment block, then the TOML."""
    given = {n: v for n, v in params.items() if v != PARAMETERS[n].default}
    lines = [
        f"# Generated by `tunnelbench generate {kind}` (generator version "
        f"{GENERATOR_VERSION}), seed {seed}, instance {k}.",
        f"# Instance {k} is the same file for any --count above {k}; distributions: "
        "docs/generator.md.",
        f"# Parameters ({'--set ' + ', '.join(sorted(given)) if given else 'all defaults'}; "
        f"digest {parameters_digest(kind, params)}):",
    ]
    lines += [f"#   {n} = {toml_value(v)}" for n, v in params.items()]
    lines += ["# Drawn:"] + [f"#   {n}" for n in inst.notes]
    lines += [f"#   {s}" for s in inst.skipped]
    lines += [
        "# Robot: the roadheader preset; field and metrics: those of paper-obstacle-free.toml.",
        "",
    ]
    return "\n".join(lines) + toml_dumps(inst.data)


@dataclass
class GenerateSummary:
    """What a generator run wrote; skipped: what it had to skip, and notices.

    verdicts: counts of the certified queries by verdict (empty without
    --certify); dropped: queries dropped by --feasible-only after their tries;
    redrawn: queries drawn again by --feasible-only.
    """

    files: list[Path]
    skipped: list[str]
    queries: int
    verdicts: dict[str, int] = field(default_factory=dict)
    dropped: list[str] = field(default_factory=list)
    redrawn: int = 0


FEASIBLE_TRIES = 3  # draws of a query after its first, under --feasible-only


def generate(
    kind: str,
    count: int,
    seed: int,
    out: Path,
    overrides: Mapping[str, Any] | None = None,
    certify_with: Any | None = None,
    feasible_only: bool = False,
    tries: int = FEASIBLE_TRIES,
) -> GenerateSummary:
    """Write instances 0 .. count-1 of a generator run into out; each is checked
    with the loader that `tunnelbench check` uses before the run goes on.

    certify_with (bench.certify.CertifyOptions, its files ignored): certify every
    query of the written files, their verdicts beside them (DIR/NAME.ref/). With
    feasible_only, a query that is not certified feasible is drawn again, from
    its own random stream (instance, query, try), up to `tries` times, and then
    dropped (a file left without queries is removed); the summary says how
    many were redrawn and dropped.
    """
    from tunnelbench.bench.scenario import ScenarioError, load_scenario

    params = resolve_parameters(kind, overrides or {})
    if count < 1:
        raise UserError(f"generate: --count must be at least 1 (got {count})")
    if seed < 0:
        raise UserError(f"generate: --seed must be >= 0 (got {seed})")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files, skipped, n_queries = [], [], 0
    for k in range(count):
        inst = draw_instance(kind, params, seed, k)
        if not inst.data:
            skipped += inst.skipped
            continue
        name = inst.data["metadata"]["name"]
        skipped += [f"{name}: {s}" for s in inst.skipped]
        path = out / f"{name}.toml"
        text = render_file(kind, params, seed, k, inst)
        tomllib.loads(text)  # a writer bug surfaces here, not in the runner
        path.write_text(text, encoding="utf-8", newline="\n")
        try:
            sc = load_scenario(path)
        except ScenarioError as exc:  # a generator bug: say so, keep nothing broken
            path.unlink()
            raise RuntimeError(f"generated {path.name} fails check: {exc.problems[0]}") from None
        n_queries += len(sc.queries)
        files.append(path)
    others = sorted(set(out.glob("*.toml")) - set(files))
    if others:
        skipped.append(
            f"{out} also holds {len(others)} other .toml file(s) (e.g. {others[0].name}) "
            "that `tunnelbench run DIR/*.toml` would run too"
        )
    summary = GenerateSummary(files, skipped, n_queries)
    if certify_with is not None:
        _certify_generated(summary, kind, params, seed, certify_with, feasible_only, tries)
    return summary


def _query_rng(seed: int, k: int, query: int, attempt: int) -> np.random.Generator:
    """The stream of a redrawn query: its own spawn key, so instance k's first draw
    (and every other file) stays as without --feasible-only."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k, 1, query, attempt)))


def _certify_generated(
    summary: GenerateSummary,
    kind: str,
    params: Mapping[str, float],
    seed: int,
    opts: Any,
    feasible_only: bool,
    tries: int,
) -> None:
    """Certify the written files; under feasible_only redraw and drop (see generate)."""
    import dataclasses

    from tunnelbench.bench.certify import certify, ground_truth
    from tunnelbench.bench.scenario import load_scenario

    def verdicts() -> dict[Path, dict[str, dict]]:
        out = {}
        for path in summary.files:
            sc = load_scenario(path)
            truth = ground_truth(path, opts.out)
            out[path] = {q.name: truth.get((sc.name, q.name), {}) for q in sc.queries}
        return out

    run = dataclasses.replace(opts, files=[str(p) for p in summary.files])
    certify(run)
    attempt = 0
    while feasible_only and attempt < tries:
        attempt += 1
        bad = {
            p: [q for q, e in v.items() if e.get("verdict") != "feasible"]
            for p, v in verdicts().items()
        }
        bad = {p: qs for p, qs in bad.items() if qs}
        if not bad:
            break
        for path, names in bad.items():
            summary.redrawn += _redraw(path, names, kind, params, seed, attempt)
        certify(dataclasses.replace(opts, files=[str(p) for p in bad]))
    final = verdicts()
    if feasible_only:
        for path, v in final.items():
            bad = [q for q, e in v.items() if e.get("verdict") != "feasible"]
            if bad:
                summary.dropped += [f"{path.stem}: {q} ({v[q].get('verdict')})" for q in bad]
                if len(bad) == len(v):
                    path.unlink()
                    summary.files.remove(path)
                else:
                    _drop_queries(path, bad)
        final = verdicts()
        if summary.dropped:
            certify(dataclasses.replace(opts, files=[str(p) for p in summary.files]))
            final = verdicts()
    counts: dict[str, int] = {}
    for v in final.values():
        for e in v.values():
            counts[e.get("verdict", "unknown")] = counts.get(e.get("verdict", "unknown"), 0) + 1
    summary.verdicts = counts
    summary.queries = sum(len(v) for v in final.values())


def _instance_of(path: Path) -> tuple[dict[str, Any], int]:
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    parsed = parse_source(data["metadata"]["source"])
    if parsed is None:
        raise RuntimeError(f"{path.name}: not a generated file (metadata.source)")
    return data, parsed[1]


def _rewrite(path: Path, data: dict[str, Any], note: str) -> None:
    """Write data back under the file's comment block, with one more note."""
    text = path.read_text(encoding="utf-8")
    head, _, _ = text.partition("\nschema_version")
    lines = head.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("# Robot:"))
    lines.insert(at, f"#   {note}")
    body = toml_dumps(data)
    path.write_text("\n".join(lines) + "\n" + body, encoding="utf-8", newline="\n")


def _redraw(
    path: Path, names: list[str], kind: str, params: Mapping[str, float], seed: int, attempt: int
) -> int:
    """Draw the named queries of a generated file again; how many were replaced."""
    data, k = _instance_of(path)
    scene = _scene(data)
    one = {**params, "queries": 1}
    done = 0
    for i, q in enumerate(data["queries"]):
        if q["name"] not in names:
            continue
        rng = _query_rng(seed, k, i, attempt)
        drawn = _queries(rng, one, scene, kind, [], [])
        if not drawn:
            continue
        new = drawn[0]
        new["name"] = q["name"]
        data["queries"][i] = new
        done += 1
        note = f"--feasible-only: {q['name']} drawn again (try {attempt}): {new['note']}"
        _rewrite(path, data, note)
    return done


def _drop_queries(path: Path, names: list[str]) -> None:
    data, _ = _instance_of(path)
    data["queries"] = [q for q in data["queries"] if q["name"] not in names]
    _rewrite(path, data, f"--feasible-only: dropped {', '.join(names)} (not certified feasible)")
