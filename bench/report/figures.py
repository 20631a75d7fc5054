"""Report figures, drawn with matplotlib's Agg canvas (no display, no pyplot state).

- path_figure: every variant's path of one query over the composite potential
  field, with footprint outlines along each path (the paper's Fig. 12, all
  planners in one picture), plus the lateral position and the heading along
  the tunnel, where centimetre differences between planners become visible.
  Any tunnel: the free region's boundary (scene.map.region, pillars
  included) as walls, the rock beyond hatched, obstacles from their shapely
  geometry, the field evaluated inside the region (scene_layers and
  field_grid say what is drawn). Long paths are subsampled (MAX_DRAWN_POSES).
- box_figure: planning time (log scale) and minimum clearance per variant.
- sweep_figure: success rate, median time and median clearance against a
  swept scenario value, one line per variant.
- scaling_figure: median time against a length (a column or a sweep key),
  log-log, one line per variant, and the time per unit length.

Every map is a plan as surveyors draw it: world x to the right, y up, at equal
aspect, never turned or mirrored. The figure takes the shape of the paths'
window (figure_view, _canvas): a wide window puts the map on top of the two
profile panels, a tall one beside them. A version-1 corridor's profiles are
the lateral position x and the heading against y (along the tunnel); any
other tunnel's are the lateral offset and the heading off the local drift
axis against the distance along the path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import shapely
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from tunnelbench.bench.report.tables import class_rank
from tunnelbench.planners.base import HOLONOMIC
from tunnelbench.planners.status import Status

DPI = 110


def _field_cmap() -> Any:
    """White to mid grey: the field stays a background under coloured paths."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    return ListedColormap(colormaps["Greys"](np.linspace(0.0, 0.72, 256)), name="field")


# The paper's two methods keep the same, most distinct colours in every report.
_FIXED = {"pf-astar": "tab:blue", "weighted-astar": "tab:orange"}


def variant_colours(variants: Sequence[str]) -> dict[str, Any]:
    """A fixed colour per variant label, the same in every figure of a report."""
    from matplotlib import colormaps

    names = list(variants)
    cmap = colormaps["tab10" if len(names) <= 8 else "tab20"]
    taken = {_FIXED[v] for v in names if v in _FIXED}
    free = [c for c in (cmap(i) for i in range(cmap.N)) if _hex(c) not in {_hex(t) for t in taken}]
    out, k = {}, 0
    for v in names:
        if v in _FIXED:
            out[v] = _FIXED[v]
        else:
            out[v] = free[k % len(free)]
            k += 1
    return out


def _hex(colour: Any) -> str:
    from matplotlib.colors import to_hex

    return to_hex(colour)


def _valid(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[frame["valid"] & (frame["status"] == Status.SOLVED)]


def representative(runs: pd.DataFrame) -> tuple[pd.Series | None, str]:
    """The run drawn for a variant: its median-time valid run, else an invalid path.

    Returns the row (or None when no run has a path) and how it was chosen.
    """
    ok = _valid(runs)
    ok = ok[ok["path"].notna()]
    if len(ok):
        ok = ok.sort_values(["time_s", "repeat"], kind="stable")
        return ok.iloc[(len(ok) - 1) // 2], "median-time valid run"
    with_path = runs[runs["path"].notna()]
    if len(with_path):
        return with_path.sort_values("repeat", kind="stable").iloc[0], "invalid"
    return None, "no path"


def _failure_text(runs: pd.DataFrame) -> str:
    counts = runs["status"].value_counts()
    return ", ".join(f"{n} {s}" for s, n in counts.items() if s != Status.SOLVED) or "no path"


def _marks(path: np.ndarray, n: int) -> np.ndarray:
    """Indices of n poses spread evenly by arc length, excluding both ends."""
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path[:, :2], axis=0).T))]
    if d[-1] <= 0 or len(path) < 3:
        return np.array([], dtype=int)
    targets = d[-1] * np.arange(1, n + 1) / (n + 1)
    return np.unique(np.clip(np.searchsorted(d, targets), 1, len(path) - 2))


# At most this many poses of a path are drawn (and profiled); long paths are
# subsampled evenly, their last pose kept, so a 1 km path draws as fast as a short one.
MAX_DRAWN_POSES = 4000
# The field is evaluated on at most about this many grid nodes (corridors keep
# their 160 lateral nodes).
FIELD_NODES = 160_000
# Obstacle names are written when the window holds at most this many obstacles.
MAX_LABELS = 12


def subsample(path: np.ndarray, limit: int = MAX_DRAWN_POSES) -> np.ndarray:
    """Every k-th pose of a path, so that at most limit remain; the last pose kept."""
    path = np.asarray(path, dtype=float)
    if len(path) <= limit:
        return path
    idx = np.unique(
        np.r_[np.arange(0, len(path), math.ceil(len(path) / (limit - 1))), len(path) - 1]
    )
    return path[idx]


@dataclass(frozen=True)
class View:
    """The window of a path figure: the map shows world x to the right, y up.

    bounds: (x0, y0, x1, y1) in world metres. corridor: a version-1 corridor
    (its profile panels run against y, along the tunnel).
    """

    bounds: tuple[float, float, float, float]
    corridor: bool

    @property
    def box(self) -> shapely.Polygon:
        return shapely.box(*self.bounds)

    @property
    def wide(self) -> bool:
        """The window is at least as wide (x) as tall (y): the map goes on top."""
        x0, y0, x1, y1 = self.bounds
        return (x1 - x0) >= (y1 - y0)

    @property
    def labels(self) -> tuple[str, str]:
        """Axis labels (horizontal, vertical) of the map."""
        if self.corridor:
            return ("x lateral (m)", "y along the tunnel (m)")
        return ("x (m)", "y (m)")


def _outlines(scene: Any, poses: np.ndarray) -> np.ndarray:
    """Closed footprint outlines as (N, 10, 2), world coordinates."""
    k = scene.outline(np.atleast_2d(poses))
    return np.concatenate([k, k[:, :1]], axis=1)


@dataclass(frozen=True)
class _Drawn:
    """One variant in a path figure: its runs, the run drawn and how it was chosen."""

    variant: str
    row: pd.Series | None
    how: str
    path: np.ndarray | None
    runs: pd.DataFrame


def _choose(runs: pd.DataFrame) -> list[_Drawn]:
    """The representative run of each variant, the paper's two methods first."""
    chosen = []
    for variant in sorted(runs["variant"].unique(), key=lambda v: (v not in _FIXED, v)):
        here = runs[runs["variant"] == variant]
        row, how = representative(here)
        path = None if row is None else np.asarray(row["path"], dtype=float)
        chosen.append(_Drawn(variant, row, how, path, here))
    return chosen


def figure_view(scene: Any, ends: np.ndarray, paths: Sequence[np.ndarray]) -> View:
    """The window: every footprint at the ends and along the paths, plus a margin.

    A version-1 corridor keeps its lateral window (the walls and 12 % of the
    width beyond them); any other tunnel gets the footprints' bounding box
    grown by 4 % of its larger side or 12 % of the widest drift, whichever is more.
    """
    corridor = scene.map.kind == "corridor"
    pts = [scene.outline(np.atleast_2d(ends)).reshape(-1, 2)]
    for path in paths:
        if path is not None and len(path):
            pts.append(scene.outline(path[:: max(1, len(path) // 50)]).reshape(-1, 2))
            pts.append(scene.outline(path[-1:]).reshape(-1, 2))
    pts = np.concatenate(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if corridor:
        width = scene.tunnel.width
        pad = 0.04 * max(width, float(hi[1] - lo[1]))
        x_pad = 0.12 * width
        bounds = (-width / 2 - x_pad, float(lo[1]) - pad, width / 2 + x_pad, float(hi[1]) + pad)
        return View(bounds, corridor=True)
    pad = max(0.04 * float(np.max(hi - lo)), 0.12 * scene.map.max_width)
    bounds = (float(lo[0]) - pad, float(lo[1]) - pad, float(hi[0]) + pad, float(hi[1]) + pad)
    return View(bounds, corridor=False)


@dataclass(frozen=True)
class SceneLayers:
    """What the field panel draws of a scene inside a window, in world coordinates.

    walls: the free region's boundary (exterior and pillar holes) clipped to
    the window, as polylines (M, 2); rock: the window minus the free region;
    obstacles: (obstacle, its shapely geometry) for those that meet the window.
    """

    walls: list[np.ndarray]
    rock: shapely.Geometry
    obstacles: list[tuple[Any, shapely.Geometry]]


def scene_layers(scene: Any, bounds: tuple[float, float, float, float]) -> SceneLayers:
    """The walls, rock and obstacles of scene.map.region inside bounds (x0, y0, x1, y1)."""
    box = shapely.box(*bounds)
    region = scene.map.region
    boundary = shapely.intersection(region.boundary, box)
    walls = [
        np.asarray(g.coords)
        for g in shapely.get_parts(
            shapely.line_merge(boundary) if not boundary.is_empty else boundary
        )
        if isinstance(g, shapely.LineString) and not g.is_empty
    ]
    rock = shapely.difference(box, shapely.intersection(region, box))
    obstacles = [(o, o.geometry) for o in scene.obstacles if shapely.intersects(o.geometry, box)]
    return SceneLayers(walls, rock, obstacles)


def _polygon_patch(geom: shapely.Geometry, **style: Any) -> Any:
    """A matplotlib patch of a (multi)polygon with holes."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MPath

    verts: list[np.ndarray] = []
    codes: list[int] = []
    for poly in shapely.get_parts(geom):
        if not isinstance(poly, shapely.Polygon) or poly.is_empty:
            continue
        poly = shapely.geometry.polygon.orient(poly, sign=1.0)
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords)
            verts.append(xy)
            codes += [MPath.MOVETO] + [MPath.LINETO] * (len(xy) - 2) + [MPath.CLOSEPOLY]
    if not verts:
        return None
    return PathPatch(MPath(np.concatenate(verts), codes), **style)


MAP_LONG_IN = 8.6  # the map's longer side (inches); the shorter follows the window
PROFILE_IN = (6.8, 2.0)  # one profile panel (width, height) beside a tall map


def map_size_in(view: View) -> tuple[float, float]:
    """The map panel's (width, height) in inches: equal aspect, the longer side
    MAP_LONG_IN, the shorter at least 1.2 in (a very long window then leaves
    some blank beside the map, never distorts it)."""
    x0, y0, x1, y1 = view.bounds
    w, h = max(x1 - x0, 1e-9), max(y1 - y0, 1e-9)
    if w >= h:
        return MAP_LONG_IN, max(1.2, MAP_LONG_IN * h / w)
    return max(1.2, MAP_LONG_IN * w / h), MAP_LONG_IN


def _canvas(view: View) -> tuple[Figure, Any, Any, Any]:
    """The figure and its three panels: the map, the lateral position, the heading.

    Shaped by the window: a wide window puts the map on top of the two profile
    panels (a wide figure), a tall one puts it on the left of them (a tall map
    beside the profiles). Room for the colour bar, titles and the legend on the
    right is added around the panels.
    """
    map_w, map_h = map_size_in(view)
    legend_in = 3.6
    if view.wide:
        width = max(map_w, 8.4)
        fig = Figure(figsize=(width + legend_in, map_h + 1.6 + 4.4), dpi=DPI, layout="constrained")
        gs = fig.add_gridspec(3, 1, height_ratios=[map_h + 1.6, 1.9, 1.9])
        ax = fig.add_subplot(gs[0])
        ax_x = fig.add_subplot(gs[1])
        ax_h = fig.add_subplot(gs[2], sharex=ax_x)
    else:
        profile_w, _ = PROFILE_IN
        height = map_h + 1.6
        fig = Figure(
            figsize=(map_w + 1.4 + profile_w + legend_in, height), dpi=DPI, layout="constrained"
        )
        gs = fig.add_gridspec(2, 2, width_ratios=[map_w + 1.4, profile_w])
        ax = fig.add_subplot(gs[:, 0])
        ax_x = fig.add_subplot(gs[0, 1])
        ax_h = fig.add_subplot(gs[1, 1], sharex=ax_x)
    return fig, ax, ax_x, ax_h


def field_grid(scene: Any, view: View) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World grid (X, Y) over the free region's part of the window and U_complex
    on it (Eq. 7); NaN outside the free region (rock). Rows run along world y,
    columns along world x."""
    if view.corridor:
        _, y0, _, y1 = view.bounds
        half = scene.tunnel.width / 2
        n_lat = 160
        n_long = int(min(900, max(200, n_lat * (y1 - y0) / scene.tunnel.width)))
        xs, ys = np.linspace(-half, half, n_lat), np.linspace(y0, y1, n_long)
        xx, yy = np.meshgrid(xs, ys)
        return xx, yy, scene.potential(np.stack([xx, yy], axis=-1))
    inside = shapely.intersection(scene.map.region, view.box)
    if inside.is_empty:
        return np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
    gx0, gy0, gx1, gy1 = inside.bounds
    sx, sy = max(gx1 - gx0, 1e-9), max(gy1 - gy0, 1e-9)
    cell = max(math.sqrt(sx * sy / FIELD_NODES), max(sx, sy) / 900)
    nx, ny = max(2, math.ceil(sx / cell) + 1), max(2, math.ceil(sy / cell) + 1)
    xx, yy = np.meshgrid(np.linspace(gx0, gx1, nx), np.linspace(gy0, gy1, ny))
    u = np.full(xx.shape, np.nan)
    free = scene.map.contains(np.column_stack([xx.ravel(), yy.ravel()])).reshape(xx.shape)
    if free.any():
        u[free] = scene.potential(np.column_stack([xx[free], yy[free]]))
    return xx, yy, u


def _draw_field(fig: Figure, ax: Any, scene: Any, view: View) -> None:
    """The composite field inside the walls (Eq. 7) and the predictor's limit contour."""
    xx, yy, u = field_grid(scene, view)
    if u.size == 0 or not np.isfinite(u).any():
        return
    top = float(np.nanmax(u))
    # imshow's rows run along the vertical axis, world y: the grid's rows.
    extent = (float(xx.min()), float(xx.max()), float(yy.min()), float(yy.max()))
    mesh = ax.imshow(
        np.ma.masked_invalid(u),
        origin="lower",
        extent=extent,
        cmap=_field_cmap(),
        vmin=0.0,
        vmax=top,
        aspect="auto",
        interpolation="bilinear",
    )
    cb = fig.colorbar(mesh, ax=ax, location="top", shrink=0.5, aspect=40, pad=0.02)
    cb.set_label("composite potential U_complex (Eq. 7)")
    level = scene.field.T * scene.field.U_f
    if float(np.nanmin(u)) < level < top:
        ax.contour(
            xx,
            yy,
            np.ma.masked_invalid(u),
            levels=[level],
            colors=["#7b3294"],
            linewidths=1.4,
            linestyles=[(0, (2, 1.5))],
        )


_ROCK = {"facecolor": "0.55", "edgecolor": "0.35", "hatch": "///", "lw": 0}
_OBSTACLE = {"facecolor": "0.85", "edgecolor": "black", "hatch": "xx", "lw": 1}


def _draw_walls_and_obstacles(ax: Any, scene: Any, view: View) -> None:
    """Hatched rock, the walls (the free region's boundary) and the named obstacles."""
    layers = scene_layers(scene, view.bounds)
    patch = _polygon_patch(layers.rock, **_ROCK)
    if patch is not None:
        ax.add_patch(patch)
    for line in layers.walls:
        ax.plot(line[:, 0], line[:, 1], color="black", lw=1.6, solid_capstyle="butt")
    for ob, geom in layers.obstacles:
        if ob.kind == "circle":
            ax.add_patch(Circle((ob.x, ob.y), ob.r, **_OBSTACLE))
        else:
            ax.add_patch(_polygon_patch(geom, **_OBSTACLE))
        if ob.name and len(layers.obstacles) <= MAX_LABELS:
            _label_obstacle(ax, scene, ob, geom)


def _label_obstacle(ax: Any, scene: Any, ob: Any, geom: shapely.Geometry) -> None:
    """The obstacle's name on its wall side, away from the paths in the middle."""
    centre = np.asarray(geom.centroid.coords[0])
    if scene.map.kind == "corridor":
        out = np.array([1.0 if centre[0] >= 0 else -1.0, 0.0])
    else:
        lines = [a.line for a in scene.map.axes]
        nearest = min(lines, key=lambda g: g.distance(shapely.Point(centre)))
        on_axis = np.asarray(nearest.interpolate(nearest.project(shapely.Point(centre))).coords[0])
        out = centre - on_axis
        out = out / np.hypot(*out) if np.hypot(*out) > 1e-9 else np.array([1.0, 0.0])
    pts = np.asarray(geom.exterior.coords)
    anchor = pts[int(np.argmax(pts @ out))]
    du, dv = out
    if abs(dv) >= abs(du):
        ha, va, off = "center", ("bottom" if dv > 0 else "top"), (0, 3 if dv > 0 else -3)
    else:
        ha, va, off = ("left" if du > 0 else "right"), "center", (3 if du > 0 else -3, 0)
    ax.annotate(
        ob.name, tuple(anchor), xytext=off, textcoords="offset points", ha=ha, va=va, fontsize=8
    )


def path_profile(
    scene: Any, path: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(along, lateral, heading_deg, in_junction) of the poses drawn in the lower panels.

    A version-1 corridor: y, x and theta, as the paper plots them. Any other
    tunnel: the distance travelled along the path, the signed offset of the
    pose origin from the nearest drift axis (left positive) and the signed
    heading off that axis (either way along a two-way axis), with the poses
    inside a junction (where the heading limit is lifted) marked.
    """
    path = np.asarray(path, dtype=float)
    if scene.map.kind == "corridor":
        return path[:, 1], path[:, 0], np.degrees(path[:, 2]), np.zeros(len(path), dtype=bool)
    from tunnelbench.geometry import wrap

    xy = path[:, :2]
    along = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    heading, _, two_way = scene.map.axis_at(xy)
    lines = np.array([a.line for a in scene.map.axes], dtype=object)
    pts = shapely.points(xy)
    which = shapely.STRtree(lines).query_nearest(pts, all_matches=False)
    nearest = np.empty(len(xy), dtype=np.int64)
    nearest[which[0]] = which[1]
    foot = shapely.get_coordinates(shapely.shortest_line(pts, lines[nearest]))[1::2]
    left = np.column_stack([-np.cos(heading), -np.sin(heading)])
    lateral = np.einsum("ij,ij->i", xy - foot, left)
    off = wrap(path[:, 2] - heading)
    flip = two_way & (np.abs(off) > math.pi / 2)
    off = np.where(flip, wrap(off - math.pi), off)
    lateral = np.where(flip, -lateral, lateral)
    return along, lateral, np.degrees(off), scene.map.in_junction(xy)


def _draw_ends(ax: Any, ax_x: Any, scene: Any, ends: np.ndarray, view: View) -> None:
    """The start (solid) and goal (dashed) footprints and their markers."""
    start_k, goal_k = _outlines(scene, ends)
    ax.plot(start_k[:, 0], start_k[:, 1], color="black", lw=1.6, ls="-")
    ax.plot(goal_k[:, 0], goal_k[:, 1], color="black", lw=1.6, ls="--")
    s, g = ends[0, :2], ends[1, :2]
    ax.plot(*s, "o", color="black", ms=5, zorder=5)
    ax.plot(*g, "s", color="black", ms=5, mfc="white", zorder=5)
    if view.corridor:  # the lateral panel: x against y
        ax_x.plot(s[1], s[0], "o", color="black", ms=5, zorder=5)
        ax_x.plot(g[1], g[0], "s", color="black", ms=5, mfc="white", zorder=5)


def _scene_handles(scene: Any) -> list[Any]:
    """Legend entries of the scene: start, goal, predictor limit, wall, obstacle."""
    handles = [
        Line2D([], [], color="black", lw=1.6, marker="o", ms=5, label="start footprint"),
        Line2D(
            [],
            [],
            color="black",
            lw=1.6,
            ls="--",
            marker="s",
            mfc="white",
            ms=5,
            label="goal footprint",
        ),
        Line2D(
            [],
            [],
            color="#7b3294",
            lw=1.4,
            ls=(0, (2, 1.5)),
            label=f"U = T·U_f (T = {scene.field.T:g}): predictor limit",
        ),
        Patch(facecolor="0.55", edgecolor="0.35", hatch="///", label="wall"),
    ]
    if scene.obstacles:
        handles.append(Patch(facecolor="0.85", edgecolor="black", hatch="xx", label="obstacle"))
    return handles


def _draw_variants(
    axes: tuple[Any, Any, Any],
    scene: Any,
    chosen: Sequence[_Drawn],
    colours: Mapping[str, Any],
    n_outlines: int,
) -> list[Any]:
    """Each variant's path, footprints, lateral position and heading; its legend entry."""
    ax, ax_x, ax_h = axes
    handles = []
    for i, d in enumerate(chosen):
        colour = colours.get(d.variant, "tab:gray")
        # Identical paths would hide each other: earlier variants draw wider.
        lw = max(1.0, 4.2 - 0.55 * i)
        if d.path is None:
            label = f"{d.variant}: no path ({_failure_text(d.runs)})"
            handles.append(Line2D([], [], color=colour, lw=0, marker="x", label=label))
            continue
        path = subsample(d.path)
        ls = "-" if d.how != "invalid" else "--"
        ax.plot(path[:, 0], path[:, 1], color=colour, lw=lw, ls=ls, zorder=4)
        for k in _outlines(scene, d.path[_marks(d.path, n_outlines)]):
            ax.plot(k[:, 0], k[:, 1], color=colour, lw=1.0, ls=ls, alpha=0.9, zorder=3)
        along, lateral, heading, junction = path_profile(scene, path)
        ax_x.plot(along, lateral, color=colour, lw=lw, ls=ls)
        if junction.any():
            # The heading limit is lifted in a junction: that stretch is drawn thin.
            ax_h.plot(along, np.where(junction, np.nan, heading), color=colour, lw=lw, ls=ls)
            ax_h.plot(along, np.where(junction, heading, np.nan), color=colour, lw=1.0, ls=":")
        else:
            ax_h.plot(along, heading, color=colour, lw=lw, ls=ls)
        n_ok = len(_valid(d.runs))
        repeat = int(d.row["repeat"])
        if d.how == "invalid":
            note = f"INVALID path, repeat {repeat}; 0/{len(d.runs)} valid"
        else:
            note = f"repeat {repeat}, {d.row['time_s']:.3g} s; {n_ok}/{len(d.runs)} valid"
        handles.append(Line2D([], [], color=colour, lw=lw, ls=ls, label=f"{d.variant} ({note})"))
    return handles


def _style_field(ax: Any, view: View, title: str, n_outlines: int) -> None:
    """The map: x to the right, y up, equal aspect, exactly the window; labels, title."""
    x0, y0, x1, y1 = view.bounds
    # The panel's box fits the window (adjustable="box"), so no part of the plot
    # lies outside what was drawn and neither axis is stretched.
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    horizontal, vertical = view.labels
    ax.set_ylabel(vertical)
    ax.set_xlabel(horizontal)
    # The figure's title: a tall map is narrower than the title.
    ax.figure.suptitle(
        f"{title}: the median-time valid run of each variant over the potential field\n"
        f"footprints at the start (black), the goal (black dashed) and {n_outlines} "
        f"point{'s' if n_outlines != 1 else ''} along each path",
        fontsize=10,
    )


def _style_lateral(
    ax_x: Any, scene: Any, ends: np.ndarray, chosen: Sequence[_Drawn], view: View
) -> None:
    """The lateral panel: walls (corridor), limits stretched to the paths' lateral spread."""
    width = scene.map.width
    lat = [path_profile(scene, subsample(d.path))[1] for d in chosen if d.path is not None]
    if view.corridor:
        half = scene.tunnel.width / 2
        ax_x.set_ylabel("x lateral (m)")
        ax_x.axhline(half, color="black", lw=1)
        ax_x.axhline(-half, color="black", lw=1)
        lat.append(ends[:, 0])
        ax_x.set_title("lateral position of the pose origin (stretched)", fontsize=9)
    else:
        ax_x.set_ylabel("lateral (m)")
        ax_x.set_title(
            "lateral offset of the pose origin from the nearest drift axis, left positive "
            "(stretched)",
            fontsize=9,
        )
    if lat:
        lat = np.concatenate(lat)
        span = max(float(np.ptp(lat)), 0.02 * width)
        ax_x.set_ylim(float(lat.min()) - 0.25 * span, float(lat.max()) + 0.25 * span)


def _style_heading(ax_h: Any, scene: Any, chosen: Sequence[_Drawn], view: View) -> None:
    """The heading panel: the limit theta_max, limits fitted to the headings drawn."""
    limit = math.degrees(scene.footprint.theta_max)
    ax_h.axhline(limit, color="0.4", lw=0.8, ls="--")
    ax_h.axhline(-limit, color="0.4", lw=0.8, ls="--")
    heads = [path_profile(scene, subsample(d.path))[2] for d in chosen if d.path is not None]
    hmax = max([1.0] + [float(np.nanmax(np.abs(h))) for h in heads if len(h)])
    ax_h.set_ylim(-1.15 * min(max(hmax, 1.0), limit), 1.15 * min(max(hmax, 1.0), limit))
    if view.corridor:
        ax_h.set_ylabel("heading (deg)")
        ax_h.set_xlabel("y along the tunnel (m)")
        ax_h.set_title(
            f"heading; dashed: the limit ±{limit:g} deg (off the axis if not reached)", fontsize=9
        )
    else:
        ax_h.set_ylabel("heading off axis (deg)")
        ax_h.set_xlabel("distance along the path (m)")
        ax_h.set_title(
            f"heading off the local drift axis; dashed: the limit ±{limit:g} deg (off the "
            "panel if not reached); dotted: in a junction, where the limit is lifted",
            fontsize=9,
        )


def path_figure(
    scene: Any,
    query: Any,
    runs: pd.DataFrame,
    colours: Mapping[str, Any],
    out: Path,
    title: str,
    n_outlines: int | None = None,
) -> Path:
    """Paths of one query, one representative run per variant, over U_complex,
    written to out (see draw_path_figure)."""
    fig = draw_path_figure(scene, query, runs, colours, title, n_outlines)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def draw_path_figure(
    scene: Any,
    query: Any,
    runs: pd.DataFrame,
    colours: Mapping[str, Any],
    title: str,
    n_outlines: int | None = None,
) -> Figure:
    """The path figure: its axes are the map (x right, y up, equal aspect), the
    lateral position and the heading.

    Any tunnel: the free region's boundary (walls and pillars) from
    scene.map.region, rock hatched, obstacles from their geometry, the field
    evaluated inside the region. n_outlines footprints are drawn along each
    path (default: 3 for up to three variants, 2 for up to five, else 1, so
    that the picture stays legible).
    """
    chosen = _choose(runs)
    if n_outlines is None:
        drawn = sum(d.path is not None for d in chosen)
        n_outlines = 3 if drawn <= 3 else 2 if drawn <= 5 else 1
    ends = np.array([query.start, query.goal], dtype=float)
    view = figure_view(scene, ends, [d.path for d in chosen])
    fig, ax, ax_x, ax_h = _canvas(view)
    _draw_field(fig, ax, scene, view)
    _draw_walls_and_obstacles(ax, scene, view)
    _draw_ends(ax, ax_x, scene, ends, view)
    handles = _scene_handles(scene)
    handles += _draw_variants((ax, ax_x, ax_h), scene, chosen, colours, n_outlines)
    _style_field(ax, view, title, n_outlines)
    _style_lateral(ax_x, scene, ends, chosen, view)
    _style_heading(ax_h, scene, chosen, view)
    for k in (ax_x, ax_h):
        k.grid(True, lw=0.4, alpha=0.5)
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    return fig


def _plain_log_labels(axis: Any) -> None:
    """Tick labels such as 0.02 and 3 on a log axis instead of 2x10^-2."""
    from matplotlib.ticker import FuncFormatter

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(FuncFormatter(lambda v, _: ""))


def _labels(frame: pd.DataFrame, variants: Sequence[str], classes: Mapping[str, str]) -> list[str]:
    out = []
    for v in variants:
        here = frame[frame["variant"] == v]
        tag = "" if classes.get(v) != HOLONOMIC else " (holonomic ref.)"
        out.append(f"{v}{tag}\n{len(_valid(here))}/{len(here)} valid")
    return out


def box_figure(
    frame: pd.DataFrame,
    colours: Mapping[str, Any],
    out: Path,
    title: str,
    classes: Mapping[str, str] | None = None,
) -> Path:
    """Time (log) and min clearance per variant over all queries of a scenario.

    Boxes are over valid runs; every valid run is a dot, a run that is not
    valid but has the value (timeouts, invalid paths) is a red cross.
    classes (variant -> motion class) orders the variants as the tables do:
    those that drive like the machine first, then the holonomic references.
    """
    classes = classes or {}
    variants = sorted(frame["variant"].unique(), key=lambda v: (class_rank(classes.get(v, "")), v))
    fig = Figure(figsize=(12, 1.2 + 0.62 * len(variants)), dpi=DPI, layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    rng = np.random.default_rng(0)
    for ax, col, label in (
        (axes[0], "time_s", "planning time (s, log scale)"),
        (axes[1], "min_clearance_m", "minimum clearance (m)"),
    ):
        _box_panel(ax, frame, variants, colours, col, rng)
        ax.set_xlabel(label)
    axes[0].set_yticks(range(len(variants)), _labels(frame, variants, classes), fontsize=8)
    axes[0].set_ylim(len(variants) - 0.5, -0.5)
    fig.suptitle(
        f"{title}: all queries pooled; boxes over valid runs, dots = valid runs", fontsize=10
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def _box_panel(
    ax: Any,
    frame: pd.DataFrame,
    variants: Sequence[str],
    colours: Mapping[str, Any],
    col: str,
    rng: np.random.Generator,
) -> None:
    """One panel of box_figure: boxes and dots of the valid runs, crosses for the rest."""
    ok_all = _valid(frame)
    data, pos = [], []
    for i, v in enumerate(variants):
        vals = ok_all[ok_all["variant"] == v][col].dropna().to_numpy(float)
        if len(vals):
            data.append(vals)
            pos.append(i)
    if data:
        bp = ax.boxplot(
            data,
            positions=pos,
            orientation="horizontal",
            widths=0.55,
            showfliers=False,
            patch_artist=True,
        )
        for patch, i in zip(bp["boxes"], pos, strict=True):
            patch.set_facecolor(colours.get(variants[i], "tab:gray"))
            patch.set_alpha(0.35)
        for med in bp["medians"]:
            med.set_color("black")
    bad_label = True
    for i, v in enumerate(variants):
        here = frame[frame["variant"] == v]
        ok = _valid(here)[col].dropna().to_numpy(float)
        jitter = i + rng.uniform(-0.18, 0.18, len(ok))
        ax.scatter(ok, jitter, s=12, color=colours.get(v, "tab:gray"), zorder=3)
        bad = here[~(here["valid"] & (here["status"] == Status.SOLVED))][col].dropna()
        if len(bad):
            ax.scatter(
                bad,
                i + rng.uniform(-0.18, 0.18, len(bad)),
                marker="x",
                s=28,
                color="red",
                zorder=4,
                label="not valid" if bad_label else None,
            )
            bad_label = False
    if col == "time_s" and (frame[col].dropna() > 0).any():
        ax.set_xscale("log")
        _plain_log_labels(ax.xaxis)
    ax.grid(True, axis="x", lw=0.4, alpha=0.6)
    if not bad_label:
        ax.legend(loc="best", fontsize=8)


def sweep_figure(
    frame: pd.DataFrame, key: str, colours: Mapping[str, Any], out: Path, title: str
) -> Path:
    """Success rate, median time and median min clearance against the swept value."""
    rows = []
    for (_scen, variant), g in frame.groupby(["scenario", "variant"], sort=False):
        value = g["sweep"].iloc[0].get(key.split(",")[0])
        ok = _valid(g)
        rows.append(
            {
                "variant": variant,
                "value": float(value),
                "success": len(ok) / len(g),
                "time": ok["time_s"].median() if len(ok) else math.nan,
                "clearance": ok["min_clearance_m"].median() if len(ok) else math.nan,
            }
        )
    table = pd.DataFrame(rows).sort_values(["variant", "value"])
    fig = Figure(figsize=(13, 3.8), dpi=DPI, layout="constrained")
    axes = fig.subplots(1, 3)
    order = sorted(table["variant"].unique(), key=lambda v: (v not in _FIXED, v))
    for i, variant in enumerate(order):
        g = table[table["variant"] == variant]
        c = colours.get(variant, "tab:gray")
        # Coinciding lines would hide each other: earlier variants draw wider.
        style = {"color": c, "lw": max(1.0, 4.2 - 0.55 * i), "ms": max(3.5, 10.0 - 1.1 * i)}
        axes[0].plot(g["value"], g["success"], "o-", label=variant, **style)
        axes[1].plot(g["value"], g["time"], "o-", **style)
        axes[2].plot(g["value"], g["clearance"], "o-", **style)
    axes[0].set_ylim(-0.05, 1.05)
    axes[0].set_ylabel("success rate (valid / runs)")
    axes[1].set_ylabel("median time over valid runs (s)")
    if (table["time"].dropna() > 0).any():
        axes[1].set_yscale("log")
        _plain_log_labels(axes[1].yaxis)
    axes[2].set_ylabel("median min clearance (m)")
    for ax in axes:
        ax.set_xlabel(key)
        ax.grid(True, lw=0.4, alpha=0.6)
    fig.suptitle(
        f"{title}: sweep over {key}, queries pooled; missing points: no valid run", fontsize=10
    )
    fig.legend(loc="outside right upper", fontsize=8, frameon=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


# ----- time against a length -------------------------------------------------------
def scaling_table(frame: pd.DataFrame, x: str) -> pd.DataFrame:
    """Per variant x value of x: runs, valid runs and the median time over valid runs.

    x is a numeric column of frame (values rounded to 6 significant digits
    before grouping) or a key of the runs' sweep mappings. Rows whose x is
    missing or not positive (a log axis cannot show them) are left out.
    """
    if x in frame.columns:
        values = pd.to_numeric(frame[x], errors="coerce")
    else:
        values = pd.to_numeric(
            frame["sweep"].map(lambda s: s.get(x) if isinstance(s, Mapping) else None),
            errors="coerce",
        )
    values = values.map(lambda v: float(f"{v:.6g}") if pd.notna(v) else math.nan)
    keep = values.notna() & (values > 0)
    rows = []
    for (variant, value), g in frame[keep].groupby([frame["variant"][keep], values[keep]]):
        ok = _valid(g)
        rows.append(
            {
                "variant": variant,
                "x": float(value),
                "runs": len(g),
                "valid_runs": len(ok),
                "time_s_median": float(ok["time_s"].median()) if len(ok) else math.nan,
            }
        )
    cols = ["variant", "x", "runs", "valid_runs", "time_s_median"]
    return pd.DataFrame(rows, columns=cols).sort_values(["variant", "x"], ignore_index=True)


def scaling_figure(
    frame: pd.DataFrame,
    x: str,
    colours: Mapping[str, Any],
    out: Path,
    title: str,
    x_label: str | None = None,
) -> Path:
    """Median time over valid runs against x (log-log), one line per variant,
    and the same time per unit of x.

    x: a numeric column of frame or a sweep key (scaling_table). A value
    where a variant has no valid run leaves a gap in its line. The dashed
    grey line has slope 1 (time proportional to x) through the smallest x's
    fastest median, so a line steeper than it grows faster than linearly.
    """
    table = scaling_table(frame, x)
    fig = Figure(figsize=(13, 4.4), dpi=DPI, layout="constrained")
    ax, ax_rate = fig.subplots(1, 2)
    order = sorted(table["variant"].unique(), key=lambda v: (v not in _FIXED, v))
    for i, variant in enumerate(order):
        g = table[table["variant"] == variant]
        style = {
            "color": colours.get(variant, "tab:gray"),
            "lw": max(1.0, 3.4 - 0.4 * i),
            "ms": max(3.5, 8.0 - 0.8 * i),
        }
        n_ok = int((g["valid_runs"] > 0).sum())
        ax.plot(g["x"], g["time_s_median"], "o-", label=f"{variant} ({n_ok}/{len(g)})", **style)
        ax_rate.plot(g["x"], g["time_s_median"] / g["x"], "o-", **style)
    timed = table.dropna(subset=["time_s_median"])
    timed = timed[timed["time_s_median"] > 0]
    if len(timed):
        x0 = float(timed["x"].min())
        t0 = float(timed.loc[timed["x"] == x0, "time_s_median"].min())
        xs = np.array([x0, float(table["x"].max())])
        ax.plot(xs, t0 * xs / x0, ls="--", color="0.5", lw=1.0, label="∝ x (slope 1)")
        for k in (ax, ax_rate):
            k.set_xscale("log")
            k.set_yscale("log")
            _plain_log_labels(k.xaxis)
    label = x_label or x
    ax.set_xlabel(label)
    ax_rate.set_xlabel(label)
    ax.set_ylabel("median time over valid runs (s)")
    ax_rate.set_ylabel(f"median time / {label} (s per unit)")
    for k in (ax, ax_rate):
        k.grid(True, which="both", lw=0.4, alpha=0.5)
    fig.suptitle(
        f"{title}: time against {label}, log-log; (k/n): values with a valid run; "
        "gaps: no valid run",
        fontsize=10,
    )
    fig.legend(loc="outside right upper", fontsize=8, frameon=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def profile_figure(
    profiles: Mapping[str, pd.DataFrame],
    success: pd.DataFrame,
    subopt: pd.DataFrame,
    out: Path,
    title: str,
    ctx: Any = None,
) -> Path:
    """Four panels: performance profiles of time and of length (rho against tau, tau on
    a log axis), success against time and median suboptimality against time (log
    time), one line per variant."""
    colours = getattr(ctx, "colours", {}) or {}
    fig = Figure(figsize=(14, 9), dpi=DPI, layout="constrained")
    axes = fig.subplots(2, 2)
    panels = [
        (axes[0, 0], profiles.get("time_s"), "performance profile: time", "tau (x best time)"),
        (
            axes[0, 1],
            profiles.get("length_m"),
            "performance profile: length",
            "tau (x best length)",
        ),
    ]
    for ax, prof, name, xlabel in panels:
        if prof is None or prof.empty:
            continue
        for variant in prof.columns:
            ax.step(
                prof.index, prof[variant], where="post", color=colours.get(variant), label=variant
            )
        ax.set_xscale("log")
        _plain_log_labels(ax.xaxis)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("share of feasible problems")
        ax.set_title(name)
        ax.grid(True, alpha=0.3)
    ax_s, ax_c = axes[1, 0], axes[1, 1]
    for variant in success.columns:
        ax_s.step(
            success.index, success[variant], where="post", color=colours.get(variant), label=variant
        )
        ys = subopt[variant].replace([np.inf, -np.inf], np.nan)
        ax_c.plot(subopt.index, ys, color=colours.get(variant), label=variant)
    for ax in (ax_s, ax_c):
        ax.set_xscale("log")
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
    ax_c.ticklabel_format(axis="y", useOffset=False)
    ax_s.set_ylim(-0.02, 1.02)
    ax_s.set_ylabel("share of runs on feasible problems solved")
    ax_s.set_title("success against time")
    ax_c.set_ylabel("median length / best known (gaps: median unsolved)")
    ax_c.set_title("median suboptimality against time")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if not handles:
        handles, labels = ax_s.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right upper", fontsize=8)
    fig.suptitle(title)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
