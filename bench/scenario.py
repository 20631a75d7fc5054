"""Scenario files: the TOML schema (pydantic v2), loading, and semantic checks.

A scenario file describes one tunnel, one machine, its obstacles, the
potential field, the metric settings and the queries to plan. Every reading
of the paper that is ambiguous lives in the file, never in code; see
docs/scenario-format.md for each key.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import importlib.util
import json
import math
import tomllib
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
import shapely
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from tunnelbench.bench.errors import UserError, suggest
from tunnelbench.bench.limits import (
    MAX_ANGLE_DEG,
    MAX_CHAMFER_WORK,
    MAX_COORD_M,
    MAX_DRIFTS,
    MAX_FILE_BYTES,
    MAX_LENGTH_M,
    MAX_MEDIAL_SAMPLES,
    MAX_OBSTACLES,
    MAX_QUERIES,
    MAX_WALL_PIECES,
    MAX_WIDTH_M,
    MIN_STEP_M,
)
from tunnelbench.bench.outline import OutlineError, read_outline
from tunnelbench.geometry import (
    PRESETS,
    Box,
    Circle,
    Drift,
    DriftNetwork,
    FieldParams,
    Footprint,
    MetricSettings,
    MotionModel,
    Outline,
    PolygonObstacle,
    Scene,
    Tunnel,
)
from tunnelbench.geometry.field import validate_field
from tunnelbench.geometry.footprint import DIMENSIONS
from tunnelbench.geometry.scene import TunnelSpec as TunnelSpec_
from tunnelbench.geometry.shapes import Obstacle, polygon_problems
from tunnelbench.geometry.space import PlanningSettings
from tunnelbench.geometry.tunnel import CORRIDOR_MARGIN, MAX_WALL_SEGMENT, ChamferError

SCHEMA_VERSION = 2  # version 1 files (straight corridors, circles) still load


def _repeated(names: list[str]) -> list[str]:
    """The names that occur more than once, sorted (linear: files may be long)."""
    return sorted(n for n, k in Counter(names).items() if k > 1)


def _at_most(limit: float, text: str) -> Any:
    def check(value: float) -> float:
        if not value <= limit:
            raise ValueError(f"must be <= {text} (got {value:g})")
        return value

    return AfterValidator(check)


def _resolution(zero_ok: bool) -> Any:
    def check(value: float) -> float:
        if 0 < value < MIN_STEP_M:
            raise ValueError(f"must be {'0 or ' if zero_ok else ''}>= 1e-4 m (got {value:g})")
        return value

    return AfterValidator(check)


def _angle(value: float) -> float:
    if not abs(value) <= MAX_ANGLE_DEG:
        raise ValueError(f"must be within +-360 deg (got {value:g})")
    return value


def _coordinate(value: float, info: ValidationInfo) -> float:
    if not abs(value) <= MAX_COORD_M:
        raise ValueError(f"|{info.field_name}| must be <= 1e6 m (got {value:g})")
    return value


def _point(value: list[float]) -> list[float]:
    for axis, v in zip("xy", value, strict=False):
        if not abs(v) <= MAX_COORD_M:
            raise ValueError(f"|{axis}| must be <= 1e6 m (got {v:g})")
    return value


def _pose(value: list[float]) -> list[float]:
    _point(value[:2])
    if not abs(value[2]) <= MAX_ANGLE_DEG:
        raise ValueError(f"theta must be within +-360 deg (got {value[2]:g})")
    return value


PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(gt=0)]
Length = Annotated[float, Field(gt=0), _at_most(MAX_LENGTH_M, "1e6 m")]
NonNegLength = Annotated[float, Field(ge=0), _at_most(MAX_LENGTH_M, "1e6 m")]
Width = Annotated[float, Field(gt=0), _at_most(MAX_WIDTH_M, "100 m")]
Resolution = Annotated[float, Field(gt=0), _resolution(False), _at_most(MAX_LENGTH_M, "1e6 m")]
NonNegResolution = Annotated[float, Field(ge=0), _resolution(True), _at_most(MAX_LENGTH_M, "1e6 m")]
Coordinate = Annotated[float, AfterValidator(_coordinate)]
Angle = Annotated[float, AfterValidator(_angle)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True, frozen=True)


class MetadataSpec(_Strict):
    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    source: str = ""


Point = Annotated[list[float], Field(min_length=2, max_length=2), AfterValidator(_point)]


class DriftSpec(_Strict):
    """A drift: the region within width/2 of its centre-line, with flat ends."""

    name: Annotated[str, Field(min_length=1)]
    centreline: Annotated[list[Point], Field(min_length=2)]
    width: Width
    bend_radius: NonNegLength = 0.0

    @model_validator(mode="after")
    def _radius_fits_the_width(self) -> DriftSpec:
        if self.bend_radius and not self.bend_radius > self.width / 2:
            raise ValueError(
                f"bend_radius must exceed half the width {self.width / 2:g} "
                f"(got {self.bend_radius:g}): the inner wall would fold"
            )
        return self


class AxisSpec(_Strict):
    """A drift axis given beside an outline file."""

    name: Annotated[str, Field(min_length=1)]
    centreline: Annotated[list[Point], Field(min_length=2)]


class ChamferSpec(_Strict):
    """A cut across the rock corner nearest to `corner`: a triangle with legs of
    `legs` metres along the two walls that meet there (0: no cut)."""

    corner: Point
    legs: NonNegLength


class TunnelSpec(_Strict):
    """One of: a straight corridor (width, length, range: schema 1 and 2), a
    network of drifts, or an outline file with optional axes (schema 2)."""

    width: Width | None = None
    length: Length | None = None
    range: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None
    drifts: Annotated[list[DriftSpec], Field(min_length=1, max_length=MAX_DRIFTS)] | None = None
    outline: Annotated[str, Field(min_length=1)] | None = None
    axes: Annotated[list[AxisSpec], Field(max_length=MAX_DRIFTS)] = []
    chamfers: list[ChamferSpec] = []
    junction_margin: NonNegLength = 0.0
    arc_tolerance: Resolution = 0.01

    @property
    def form(self) -> str:
        if self.drifts is not None:
            return "drifts"
        if self.outline is not None:
            return "outline"
        return "corridor"

    @model_validator(mode="after")
    def _one_form(self) -> TunnelSpec:
        corridor = [k for k in ("width", "length", "range") if getattr(self, k) is not None]
        forms = [n for n, given in (("drifts", self.drifts), ("outline", self.outline)) if given]
        if corridor and forms:
            raise ValueError(f"give a corridor ({', '.join(corridor)}) or {forms[0]}, not both")
        if len(forms) > 1:
            raise ValueError("give drifts or an outline, not both")
        if not forms:
            missing = [k for k in ("width", "length", "range") if getattr(self, k) is None]
            if missing:
                raise ValueError(
                    f"needs width, length and range, or drifts, or outline; missing {missing}"
                )
            lo, hi = self.range
            if not 0 <= lo < hi <= self.length:
                raise ValueError(
                    f"range: must satisfy 0 <= start < end <= length={self.length:g} "
                    f"(got [{lo:g}, {hi:g}])"
                )
        if self.axes and self.outline is None:
            raise ValueError("axes go with an outline file")
        if self.chamfers and self.form == "corridor":
            raise ValueError("chamfers need drifts or an outline")
        names = [d.name for d in self.drifts or []] + [a.name for a in self.axes]
        dupes = _repeated(names)
        if dupes:
            raise ValueError(f"drift and axis names must be unique (repeated: {dupes})")
        return self


_MOTION_DEFAULTS: dict[str, Any] = {
    "motion": "tracked",
    "max_slip_deg": 2.0,
    "pivot": True,
    "reverse": True,
}


class RobotSpec(_Strict):
    """A preset of the paper (Table 2 or 5), any of whose keys may be overridden,
    or all seven dimensions and min_turn_radius. The motion keys default to a
    tracked machine that may pivot and reverse, with 2 degrees of slip."""

    preset: Literal["roadheader-table2", "lab-robot-table5"] | None = None
    W_b: Width | None = None
    L_c: NonNegLength | None = None
    L_a: Length | None = None
    L_b1: Length | None = None
    L_b2: Length | None = None
    W_bc: Width | None = None
    theta_max_deg: Annotated[float, Field(gt=0, lt=90)] | None = None
    motion: Literal["tracked", "holonomic"] | None = None
    max_slip_deg: Annotated[float, Field(ge=0, lt=90)] | None = None
    pivot: bool | None = None
    reverse: bool | None = None
    min_turn_radius: Length | None = None

    @model_validator(mode="after")
    def _preset_or_explicit(self) -> RobotSpec:
        if self.preset is None:
            needed = (*DIMENSIONS, "min_turn_radius")
            missing = [k for k in needed if getattr(self, k) is None]
            if missing:
                raise ValueError(f"needs a preset or all of {list(needed)}; missing {missing}")
        return self

    def params(self) -> dict[str, Any]:
        """Every robot key: the preset's (or the motion defaults), then the keys given."""
        base = dict(PRESETS[self.preset]) if self.preset is not None else dict(_MOTION_DEFAULTS)
        given = {k: getattr(self, k) for k in (*DIMENSIONS, *_MOTION_KEYS)}
        return base | {k: v for k, v in given.items() if v is not None}


_MOTION_KEYS = ("motion", "max_slip_deg", "pivot", "reverse", "min_turn_radius")


def motion_model(params: dict[str, Any]) -> MotionModel:
    """The motion model of a robot table (RobotSpec.params())."""
    return MotionModel(
        kind=params["motion"],
        max_slip_deg=float(params["max_slip_deg"]),
        pivot=bool(params["pivot"]),
        reverse=bool(params["reverse"]),
        min_turn_radius=float(params["min_turn_radius"]),
    )


class CircleSpec(_Strict):
    kind: Literal["circle"]
    name: str = ""
    x: Coordinate
    y: Coordinate
    r: Length


class BoxSpec(_Strict):
    """Parked equipment, a conveyor tail: centre (x, y), `length` along its
    axis, `width` across, the axis at angle_deg counter-clockwise from +y."""

    kind: Literal["box"]
    name: str = ""
    x: Coordinate
    y: Coordinate
    length: Length
    width: Width
    angle_deg: Angle = 0.0


class PolygonSpec(_Strict):
    """A rock pile, a broken support: a simple polygon's vertices."""

    kind: Literal["polygon"]
    name: str = ""
    points: Annotated[list[Point], Field(min_length=3)]

    @field_validator("points")
    @classmethod
    def _simple(cls, value: list[list[float]]) -> list[list[float]]:
        problem = polygon_problems(value)
        if problem:
            raise ValueError(problem)
        return value


ObstacleSpec = Annotated[CircleSpec | BoxSpec | PolygonSpec, Field(discriminator="kind")]


class FieldSpec(_Strict):
    """Every parameter of the composite field and the predictor (Eqs. 3-9, 13)."""

    eta_road1: PositiveFloat
    eta_road2: PositiveFloat
    psi: float
    t: Length
    rate: PositiveFloat
    left_piece: Literal["symmetric", "as-printed"]
    beyond_wall: Literal["extend", "clamp"]
    U_f: PositiveFloat
    U_in: PositiveFloat
    s: NonNegFloat
    R_de: Length
    T: Fraction
    P_T: NonNegFloat
    predictor: Literal["exact", "paper"]
    paper_spacing: Resolution
    paper_grid: NonNegResolution


class MetricsSpec(_Strict):
    step: Resolution
    validate_step: Resolution
    goal_tol: Length
    goal_heading_tol_deg: PositiveFloat = 1.0
    curvature_chord_m: NonNegLength = 0.0


class PaperValues(_Strict):
    time_s: NonNegFloat | None = None
    length_m: NonNegFloat | None = None
    max_turn_rad: NonNegFloat | None = None


class PaperSpec(_Strict):
    """The paper's reported figures for a query, for the paper-vs-ours tables."""

    before: PaperValues | None = None
    after: PaperValues | None = None
    note: str = ""


Pose = Annotated[list[float], Field(min_length=3, max_length=3), AfterValidator(_pose)]


class QuerySpec(_Strict):
    name: Annotated[str, Field(min_length=1)]
    start: Pose
    goal: Pose
    note: str = ""
    paper: PaperSpec | None = None


class PlanningSpec(_Strict):
    """How far the one planning space reaches (geometry.space.PlanningSettings)."""

    detour: Annotated[float, Field(ge=1.0, le=100.0)] = 1.5
    slack_m: NonNegLength = 40.0
    margin_m: NonNegLength = 6.0
    heading_step_m: Length = 0.1


class RunSpec(_Strict):
    """How `tunnelbench run` treats this scenario by default."""

    repeats: Annotated[int, Field(ge=1)] | None = None
    planners: list[str] | None = None


class VariantSpec(_Strict):
    """A planner under a label of its own with changed parameters (an ablation)."""

    label: Annotated[str, Field(min_length=1)]
    planner: Annotated[str, Field(min_length=1)]
    params: dict[str, Any] = {}


class FollowSpec(_Strict):
    """A key that moves with the swept one: its value for each swept value."""

    key: Annotated[str, Field(min_length=1)]
    values: Annotated[list[float], Field(min_length=1)]


Harder = Literal["smaller", "larger"]
HARDER: tuple[str, ...] = get_args(Harder)  # the values of SweepSpec.harder


class SweepSpec(_Strict):
    """One scenario variant per value of the key, a dotted path in this file
    (numbers index lists: "obstacles.0.width"). label names the value in the
    variant's name (default: the key's last part); follow lists keys that take
    their own value for each swept value (parallel lists). harder says which
    way the sweep gets harder, for the report's thresholds: "smaller" (a
    width, a chamfer; the default) or "larger" (an obstacle's size)."""

    key: Annotated[str, Field(min_length=1)]
    values: Annotated[list[float], Field(min_length=1)]
    label: str = ""
    follow: list[FollowSpec] = []
    harder: Harder = "smaller"  # which way the sweep gets harder

    @model_validator(mode="after")
    def _parallel(self) -> SweepSpec:
        for f in self.follow:
            if len(f.values) != len(self.values):
                raise ValueError(
                    f"follow {f.key!r} needs one value per swept value "
                    f"({len(self.values)}, got {len(f.values)})"
                )
        return self


class ScenarioSpec(_Strict):
    schema_version: Literal[1, 2]
    metadata: MetadataSpec
    tunnel: TunnelSpec
    robot: RobotSpec
    obstacles: Annotated[list[ObstacleSpec], Field(max_length=MAX_OBSTACLES)] = []
    field: FieldSpec
    metrics: MetricsSpec
    queries: Annotated[list[QuerySpec], Field(min_length=1, max_length=MAX_QUERIES)]
    planners: dict[str, dict[str, Any]] = {}
    planning: PlanningSpec = PlanningSpec()
    run: RunSpec = RunSpec()
    variants: list[VariantSpec] = []
    sweep: SweepSpec | None = None

    @model_validator(mode="after")
    def _version_features(self) -> ScenarioSpec:
        if self.schema_version == 1:
            if self.tunnel.form != "corridor":
                raise ValueError(f"tunnel: {self.tunnel.form} need schema_version = 2")
            kinds = sorted({o.kind for o in self.obstacles} - {"circle"})
            if kinds:
                raise ValueError(f"obstacles of kind {kinds} need schema_version = 2")
        return self

    @model_validator(mode="after")
    def _unique_query_names(self) -> ScenarioSpec:
        names = [q.name for q in self.queries]
        dupes = _repeated(names)
        if dupes:
            raise ValueError(f"query names must be unique (repeated: {dupes})")
        labels = [v.label for v in self.variants]
        dupes = _repeated(labels)
        if dupes:
            raise ValueError(f"variant labels must be unique (repeated: {dupes})")
        return self


@dataclass(frozen=True)
class Query:
    """One planning query; poses in radians: (x, y, theta)."""

    name: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    paper: PaperSpec | None = None
    note: str = ""

    @property
    def start_pose(self) -> np.ndarray:
        return np.array(self.start)

    @property
    def goal_pose(self) -> np.ndarray:
        return np.array(self.goal)


@dataclass(frozen=True, eq=False)
class Scenario:
    path: Path
    spec: ScenarioSpec
    scene: Scene
    queries: tuple[Query, ...]
    metrics: MetricSettings
    sha256: str
    planners: dict[str, dict[str, Any]] = field(default_factory=dict)
    sweep: dict[str, float] = field(default_factory=dict)
    sweep_label: str = ""

    @property
    def name(self) -> str:
        """The scenario's name; a sweep variant adds its value: name[width=4.5]."""
        base = self.spec.metadata.name
        if not self.sweep:
            return base
        label = self.sweep_label
        inner = ",".join(f"{label or k.rsplit('.', 1)[-1]}={v:g}" for k, v in self.sweep.items())
        return f"{base}[{inner}]"

    @property
    def base_name(self) -> str:
        return self.spec.metadata.name

    def problem_sha256(self, query: str) -> str:
        """The sha256 of what defines one query's problem: the tunnel (an outline's file
        bytes too), the robot and its motion model, the obstacles, the metrics'
        tolerances, the planning space's settings and the query's poses. Planner
        tables, variants, run settings and comments do not count, so editing them
        keeps a certificate fresh (bench/certify.py)."""
        spec = self.spec
        q = next(q for q in spec.queries if q.name == query)
        parts = {
            "tunnel": spec.tunnel.model_dump(),
            "robot": spec.robot.model_dump(),
            "obstacles": [o.model_dump() for o in spec.obstacles],
            "metrics": spec.metrics.model_dump(),
            "planning": spec.planning.model_dump(),
            "query": {"name": q.name, "start": list(q.start), "goal": list(q.goal)},
        }
        if spec.tunnel.outline:
            outline = outline_path(spec.tunnel, self.path.parent)
            parts["outline_sha256"] = hashlib.sha256(outline.read_bytes()).hexdigest()
        text = json.dumps(parts, sort_keys=True, default=str)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def query(self, name: str) -> Query:
        for q in self.queries:
            if q.name == name:
                return q
        names = [q.name for q in self.queries]
        raise UserError(f"{self.path.name}: no query {name!r}{suggest(name, names)}")


class ScenarioError(UserError):
    """A scenario file that cannot be used; one line per problem."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


# ----- error messages ---------------------------------------------------------
def _loc(parts: Iterable[Any]) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        elif p in ("function-after", "function-before") or str(p).startswith(("tagged-union",)):
            continue
        else:
            out += ("." if out else "") + str(p)
    return out


def _got(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _message(err: dict[str, Any]) -> str:
    kind, ctx, value = err["type"], err.get("ctx") or {}, err.get("input")
    if kind == "missing":
        return "missing"
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "greater_than":
        return f"must be > {_got(ctx['gt'])} (got {_got(value)})"
    if kind == "greater_than_equal":
        return f"must be >= {_got(ctx['ge'])} (got {_got(value)})"
    if kind == "less_than":
        return f"must be < {_got(ctx['lt'])} (got {_got(value)})"
    if kind == "finite_number":
        return f"must be a finite number (got {_got(value)})"
    if kind in ("float_type", "int_type", "float_parsing"):
        return f"must be a number (got {_got(value)})"
    if kind in ("bool_type", "bool_parsing"):
        return f"must be true or false (got {_got(value)})"
    if kind == "string_type":
        return f"must be a string (got {_got(value)})"
    if kind == "literal_error":
        return f"must be {ctx.get('expected')} (got {_got(value)})"
    if kind in ("tuple_type", "list_type"):
        return f"must be an array (got {_got(value)})"
    if kind == "too_short" and isinstance(value, (list, tuple)):
        return f"needs at least {ctx.get('min_length')} item(s) (got {len(value)})"
    if kind == "too_long" and isinstance(value, (list, tuple)):
        return f"needs at most {ctx.get('max_length')} item(s) (got {len(value)})"
    if kind == "string_too_short":
        return "must not be empty"
    if kind == "value_error":
        return str(ctx.get("error", err["msg"]))
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return f"must be a table (got {_got(value)})"
    if kind == "union_tag_invalid":
        return f"unknown kind {ctx.get('tag')!r}; expected {ctx.get('expected_tags')}"
    if kind == "union_tag_not_found":
        return f"needs a {ctx.get('discriminator')} key"
    return f"{err['msg']} (got {_got(value)})"


def _format_errors(label: str, exc: ValidationError) -> list[str]:
    lines = []
    for err in exc.errors(include_url=False):
        loc = _loc(err["loc"])
        msg = _message(err)
        lines.append(f"{label}: {loc}: {msg}" if loc else f"{label}: {msg}")
    return lines


# ----- planner budgets ------------------------------------------------------------
# Reserved keys of a [planners.NAME] table (and of a variant's params): the time budget
# of one run. Either budget_s (seconds), or budget_s_min and budget_s_per_m: then
# budget = budget_s_min + budget_s_per_m x the route length of the query (bench/execute.py).
BUDGET_KEY = "budget_s"
BUDGET_PER_M_KEY = "budget_s_per_m"
BUDGET_MIN_KEY = "budget_s_min"
BUDGET_KEYS = (BUDGET_KEY, BUDGET_PER_M_KEY, BUDGET_MIN_KEY)
MAX_BUDGET_S = 1e5  # about a day: a longer budget is a typo (and overflows a timer)
BUDGET_FORMULA = "budget = budget_s_min + budget_s_per_m x route length (m)"


def budget_problems(table: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(key, message) for each bad reserved budget key of a planner table."""
    problems = []
    for key in BUDGET_KEYS:
        if key not in table:
            continue
        value = table[key]
        unit = "s/m" if key == BUDGET_PER_M_KEY else "s"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append((key, f"must be a number of {unit} (got {_got(value)})"))
        elif not (math.isfinite(value) and value > 0):
            problems.append((key, f"must be a finite number > 0 (got {_got(value)})"))
        elif value > MAX_BUDGET_S:
            problems.append((key, f"must be <= {MAX_BUDGET_S:g} {unit} (got {_got(value)})"))
    per_m, low = BUDGET_PER_M_KEY in table, BUDGET_MIN_KEY in table
    if BUDGET_KEY in table and (per_m or low):
        problems.append((BUDGET_KEY, "give budget_s, or budget_s_min and budget_s_per_m, not both"))
    elif per_m and not low:
        problems.append((BUDGET_PER_M_KEY, f"needs budget_s_min ({BUDGET_FORMULA})"))
    elif low and not per_m:
        problems.append((BUDGET_MIN_KEY, f"needs budget_s_per_m ({BUDGET_FORMULA})"))
    return problems


def planner_table_problems(label: str, spec: ScenarioSpec) -> list[str]:
    """Bad reserved keys of the [planners.NAME] tables and of the variants' params."""
    lines = []
    for name, table in spec.planners.items():
        lines += [f"{label}: planners.{name}.{k}: {m}" for k, m in budget_problems(table)]
    for i, v in enumerate(spec.variants):
        lines += [f"{label}: variants[{i}].params.{k}: {m}" for k, m in budget_problems(v.params)]
    return lines


# ----- loading ----------------------------------------------------------------
def read_toml(path: Path) -> tuple[dict[str, Any], bytes]:
    label = path.name
    if not path.exists():
        raise ScenarioError([f"{path}: no such file"])
    if path.is_dir():
        raise ScenarioError([f"{path}: is a directory, not a scenario file"])
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(
                [
                    f"{label}: {size} bytes is too large for a scenario file "
                    f"(at most {MAX_FILE_BYTES})"
                ]
            )
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError([f"{path}: cannot read ({exc.strerror})"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"{label}: not UTF-8 text (byte {exc.start})"]) from None
    try:
        return tomllib.loads(text), raw
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"{label}: TOML syntax error: {exc}"]) from None


class ExtentError(ValueError):
    """A tunnel too large to build quickly: (key, message) per problem."""

    def __init__(self, problems: list[tuple[str, str]]) -> None:
        super().__init__("; ".join(f"{k}: {m}" for k, m in problems))
        self.problems = problems


def _arc_points(radius: float, tolerance: float) -> int:
    """The most points a fillet of this radius puts on one corner (geometry.tunnel.fillet)."""
    if tolerance < radius:
        step = 2 * math.acos(max(-1.0, 1 - tolerance / radius))
    else:
        step = math.pi / 8
    return math.ceil(math.pi / step) + 1 if step > 0 else MAX_WALL_PIECES + 1


def extent_problems(
    spec: TunnelSpec, footprint: Footprint, polygon: shapely.Geometry | None = None
) -> list[tuple[str, str]]:
    """Why this tunnel is too large to build within seconds, before anything is built.

    Bounds the work that grows with the tunnel's extent: the wall pieces of exact
    collision (MAX_WALL_PIECES) and the boundary samples of an outline's medial
    axis (MAX_MEDIAL_SAMPLES). polygon: the outline's, already read.
    """
    piece_m = min(MAX_WALL_SEGMENT, 2 * footprint.reach)
    vertices = 0
    if spec.form == "corridor":
        key, wall_m = "tunnel.length", 4 * (spec.length + 2 * CORRIDOR_MARGIN)
    elif spec.form == "drifts":
        key, wall_m = "tunnel.drifts", 0.0
        for d in spec.drifts:
            pts = np.asarray(d.centreline, dtype=float)
            wall_m += 2 * float(np.hypot(*np.diff(pts, axis=0).T).sum()) + 2 * d.width
            vertices += 2 * len(pts)
            if d.bend_radius > 0 and len(pts) > 2:
                arc = _arc_points(d.bend_radius, spec.arc_tolerance)
                vertices += 2 * (len(pts) - 2) * arc
    else:
        key, wall_m = "tunnel.outline", float(polygon.boundary.length)
        vertices = len(shapely.get_coordinates(polygon))
    problems = []
    pieces = wall_m / piece_m + vertices
    if pieces > MAX_WALL_PIECES:
        problems.append(
            (
                key,
                f"too large to build quickly: about {wall_m:.3g} m of wall"
                + (f" and {vertices} vertices" if vertices else "")
                + f" make {pieces:.3g} pieces for exact collision (<= {piece_m:.3g} m each for"
                f" this machine); at most {MAX_WALL_PIECES} (about"
                f" {MAX_WALL_PIECES * piece_m:.3g} m of straight wall)",
            )
        )
    cuts = sum(c.legs > 0 for c in spec.chamfers)
    if cuts * pieces > MAX_CHAMFER_WORK:
        problems.append(
            (
                "tunnel.chamfers",
                f"too many for a tunnel this large: each of the {cuts} cuts walks every wall "
                f"piece ({pieces:.3g}); {cuts} x {pieces:.3g} must be <= {MAX_CHAMFER_WORK:g}",
            )
        )
    if spec.form == "outline" and not spec.axes:
        perimeter, area = wall_m, float(polygon.area)
        samples = 4 * perimeter**2 / area if area > 0 else math.inf
        if samples > MAX_MEDIAL_SAMPLES:
            problems.append(
                (
                    "tunnel.axes",
                    f"needed: the medial axis of this outline takes about {samples:.3g} "
                    f"boundary samples (4 x perimeter^2 / area); at most {MAX_MEDIAL_SAMPLES} "
                    "without [[tunnel.axes]]",
                )
            )
    return problems


def outline_path(spec: TunnelSpec, base: Path | None) -> Path:
    """The outline file of an outline tunnel, relative to base (the scenario's folder)."""
    path = Path(spec.outline)
    if not path.is_absolute() and base is not None:
        path = base / path
    return path


def build_tunnel(
    spec: TunnelSpec, base: Path | None, polygon: shapely.Geometry | None = None
) -> TunnelSpec_:
    """The scene's tunnel spec; outline files are read relative to base unless
    polygon (the outline already read) is given."""
    chamfers = tuple((tuple(c.corner), float(c.legs)) for c in spec.chamfers)
    if spec.form == "corridor":
        return Tunnel(spec.width, spec.length, tuple(spec.range))
    if spec.form == "drifts":
        drifts = tuple(
            Drift(d.name, tuple(map(tuple, d.centreline)), d.width, d.bend_radius)
            for d in spec.drifts
        )
        return DriftNetwork(drifts, spec.junction_margin, spec.arc_tolerance, chamfers)
    path = outline_path(spec, base)
    if polygon is None:
        polygon = read_outline(path)
    axes = tuple((a.name, tuple(map(tuple, a.centreline))) for a in spec.axes)
    return Outline(polygon, axes, spec.junction_margin, chamfers, str(path))


def build_obstacle(o: Any) -> Obstacle:
    if o.kind == "circle":
        return Circle(o.name, o.x, o.y, o.r)
    if o.kind == "box":
        return Box(o.name, o.x, o.y, o.length, o.width, math.radians(o.angle_deg))
    return PolygonObstacle(o.name, tuple(map(tuple, o.points)))


def build_scene(spec: ScenarioSpec, base: Path | None = None) -> Scene:
    """The scene of a validated spec; base: the scenario file's folder (for outlines).

    Raises OutlineError for an unreadable outline, ExtentError for a tunnel too
    large to build quickly (checked before anything grows with it), and
    ValueError for geometry that cannot be built (a fillet or chamfer that does
    not fit).
    """
    robot = spec.robot.params()
    fp = Footprint.from_params(robot)
    polygon = None
    if spec.tunnel.form == "outline":
        polygon = read_outline(outline_path(spec.tunnel, base))
    problems = extent_problems(spec.tunnel, fp, polygon)
    if problems:
        raise ExtentError(problems)
    params = FieldParams(**spec.field.model_dump())
    scene = Scene(
        tunnel=build_tunnel(spec.tunnel, base, polygon),
        footprint=fp,
        field=params,
        obstacles=tuple(build_obstacle(o) for o in spec.obstacles),
        motion=motion_model(robot),
        planning=PlanningSettings(**spec.planning.model_dump()),
    )
    scene.map  # noqa: B018  (build the geometry now, so that its errors surface here)
    return scene


def _pose_rad(p: Pose) -> tuple[float, float, float]:
    return (float(p[0]), float(p[1]), math.radians(p[2]))


def semantic_problems(
    label: str, spec: ScenarioSpec, scene: Scene, check_queries: bool = True
) -> list[str]:
    """Problems that need the geometry: dimensions, field, obstacles and every query pose.

    Sweep variants skip the query poses: a query that a narrow variant makes
    infeasible is a result (planners report invalid_query), not a bad file.
    """
    problems = [f"{label}: robot.{k}: {m}" for k, m in scene.footprint.validate()]
    problems += [f"{label}: robot.{k}: {m}" for k, m in scene.motion.problems()]
    problems += [
        f"{label}: field.{k}: {m}" for k, m in validate_field(scene.field, scene.map.width)
    ]
    if scene.map.kind != "corridor":
        for i, ob in enumerate(scene.obstacles):
            centre = np.array(ob.geometry.representative_point().coords)
            if not scene.map.contains(centre)[0]:
                where = f"obstacles[{i}]" + (f" ({ob.name})" if ob.name else "")
                problems.append(f"{label}: {where}: lies outside the tunnel")
    if problems or not check_queries:
        return problems
    for i, q in enumerate(spec.queries):
        for role in ("start", "goal"):
            problem = _pose_problem(scene, getattr(q, role))
            if problem:
                problems.append(f"{label}: queries[{i}].{role} ({q.name}): {problem}")
    return problems


def _pose_problem(scene: Scene, pose: list[float]) -> str:
    """Why a query pose cannot be planned from or to, or ''."""
    rad = np.array([_pose_rad(pose)])
    clear = f"clearance {float(scene.clearance(rad)[0]):.4f} m"
    limit = math.degrees(scene.footprint.theta_max)
    offset = math.degrees(float(scene.heading_offset(rad)[0]))
    if offset > limit + 1e-9:
        if scene.map.kind == "corridor":
            return f"heading {pose[2]:g} deg breaks the limit of +-{limit:g} deg ({clear})"
        return (
            f"heading {pose[2]:g} deg is {offset:.3g} deg off the drift axis "
            f"(limit {limit:g}; {clear})"
        )
    if scene.map.kind == "corridor":
        half = scene.tunnel.width / 2
        lo, hi = scene.tunnel.y_range
        if not (abs(pose[0]) < half and lo <= pose[1] <= hi):
            return (
                f"({pose[0]:g}, {pose[1]:g}) lies outside the tunnel "
                f"(|x| < {half:g}, y in [{lo:g}, {hi:g}]; {clear})"
            )
    elif not scene.map.contains(rad[:, :2])[0]:
        return f"({pose[0]:g}, {pose[1]:g}) lies off the tunnel"
    if bool(scene.collides(rad)[0]):
        return f"collides with the scene ({clear})"
    return ""


def _build(
    path: Path,
    data: dict[str, Any],
    raw: bytes,
    sweep: dict[str, float] | None = None,
) -> Scenario:
    label = path.name
    try:
        spec = ScenarioSpec.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_errors(label, exc)) from None
    problems = planner_table_problems(label, spec)
    if problems:
        raise ScenarioError(problems)
    try:
        scene = build_scene(spec, path.parent)
    except OutlineError as exc:
        raise ScenarioError([f"{label}: tunnel.outline: {exc}"]) from None
    except ChamferError as exc:
        raise ScenarioError([f"{label}: tunnel.chamfers[{exc.index}]: {exc.reason}"]) from None
    except ExtentError as exc:
        raise ScenarioError([f"{label}: {k}: {m}" for k, m in exc.problems]) from None
    except ValueError as exc:
        raise ScenarioError([f"{label}: tunnel: {exc}"]) from None
    problems = semantic_problems(label, spec, scene, check_queries=not sweep)
    if problems:
        raise ScenarioError(problems)
    queries = tuple(
        Query(q.name, _pose_rad(q.start), _pose_rad(q.goal), q.paper, q.note) for q in spec.queries
    )
    m = spec.metrics
    settings = MetricSettings(
        m.step, m.validate_step, m.goal_tol, m.goal_heading_tol_deg, m.curvature_chord_m
    )
    return Scenario(
        path=path,
        spec=spec,
        scene=scene,
        queries=queries,
        metrics=settings,
        sha256=hashlib.sha256(raw).hexdigest(),
        planners=dict(spec.planners),
        sweep=dict(sweep or {}),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Load and check a scenario file; raises ScenarioError naming file and key."""
    path = Path(path)
    data, raw = read_toml(path)
    return _build(path, data, raw)


def set_key(data: dict[str, Any], dotted: str, value: Any) -> None:
    """Set a dotted key of a parsed scenario file; numbers index lists
    ("obstacles.0.width"). Raises KeyError when the key does not exist."""
    node: Any = data
    *path, last = dotted.split(".")
    for part in [*path, last]:
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise KeyError(dotted)
        elif not isinstance(node, dict) or part not in node:
            raise KeyError(dotted)
        parent, node = node, (node[int(part)] if isinstance(node, list) else node[part])
    if isinstance(parent, list):
        parent[int(last)] = value
    else:
        parent[last] = value


def apply_sweep(data: dict[str, Any], sweep: Mapping[str, Any], key: str, value: float) -> None:
    """Set the swept key to value in a parsed file, and every follow key to its
    value at the same position (none when the sweep does not list the value,
    as after an edit of the file). sweep is the file's [sweep] table. Raises
    KeyError naming a key the file does not have."""
    set_key(data, key, value)
    if sweep.get("key") != key:
        return
    values = [float(v) for v in sweep.get("values", [])]
    if float(value) in values:
        k = values.index(float(value))
        for f in sweep.get("follow", []):
            set_key(data, f["key"], f["values"][k])


def load_scenario_variants(path: str | Path) -> list[Scenario]:
    """The scenario itself, or one scenario per value of its [sweep].

    The file as written must be valid (with its query poses); each variant
    replaces the swept key (and its follow keys) and is checked again,
    without the query poses.
    """
    path = Path(path)
    data, raw = read_toml(path)
    base = _build(path, data, raw)
    sweep = base.spec.sweep
    if sweep is None:
        return [base]
    out = []
    for value in sweep.values:
        variant = copy.deepcopy(data)
        table = variant.pop("sweep")
        try:
            apply_sweep(variant, table, sweep.key, value)
        except KeyError as exc:
            raise ScenarioError(
                [f"{path.name}: sweep: no key {exc.args[0]!r} in the file"]
            ) from None
        sc = _build(path, variant, raw, sweep={sweep.key: value})
        out.append(dataclasses.replace(sc, sweep_label=sweep.label))
    return out


def bundled_scenarios() -> list[Path]:
    """The scenario files shipped with tunnelbench, sorted by name."""
    # importlib.resources cannot list a namespace package behind an editable
    # install's path hook on Python 3.11, so walk the real directories.
    spec = importlib.util.find_spec("tunnelbench.scenarios")
    dirs = [Path(p) for p in (spec.submodule_search_locations or []) if Path(p).is_dir()]
    return sorted({f.resolve() for d in dirs for f in d.glob("*.toml")}, key=lambda f: f.name)
