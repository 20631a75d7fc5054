"""Report figures, drawn with matplotlib's Agg canvas (no display, no pyplot state).

- path_figure: every variant's path of one query over the composite potential
  field, with footprint outlines along each path (the paper's Fig. 12, all
  planners in one picture), plus the lateral position and the heading along
  the tunnel, where centimetre differences between planners become visible.
- box_figure: planning time (log scale) and minimum clearance per variant.
- sweep_figure: success rate, median time and median clearance against a
  swept scenario value, one line per variant.

The tunnel runs left to right: the horizontal axis is y (along the tunnel),
the vertical axis is x (lateral; the left wall x = -W/2 at the bottom).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from tunnelbench.bench.tables import class_rank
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


def _outline_yx(scene: Any, poses: np.ndarray) -> np.ndarray:
    """Closed footprint outlines as (N, 10, 2) in plot coordinates (y, x)."""
    k = scene.outline(np.atleast_2d(poses))
    k = np.concatenate([k, k[:, :1]], axis=1)
    return k[..., ::-1]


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


def _window(scene: Any, ends: np.ndarray, chosen: Sequence[_Drawn]) -> tuple[float, ...]:
    """(y0, y1, x0, x1): the plotted window, every footprint drawn inside it."""
    width = scene.tunnel.width
    pts = [_outline_yx(scene, ends).reshape(-1, 2)]
    for d in chosen:
        if d.path is not None and len(d.path):
            pts.append(_outline_yx(scene, d.path[:: max(1, len(d.path) // 50)]).reshape(-1, 2))
    pts = np.concatenate(pts)
    pad = 0.04 * max(width, float(np.ptp(pts[:, 0])))
    y0, y1 = float(pts[:, 0].min()) - pad, float(pts[:, 0].max()) + pad
    x_pad = 0.12 * width
    return y0, y1, -width / 2 - x_pad, width / 2 + x_pad


def _canvas(window: tuple[float, ...]) -> tuple[Figure, Any, Any, Any]:
    """The figure and its three panels: the field, the lateral position, the heading."""
    y0, y1, x0, x1 = window
    # The field panel's box is made a little taller than equal aspect needs,
    # so that the lateral limits grow (never shrink) to keep the aspect.
    long_in = 8.4
    field_h = max(2.2, min(7.0, 1.2 * long_in * (x1 - x0) / (y1 - y0)))
    fig = Figure(figsize=(12.5, field_h + 4.4), dpi=DPI, layout="constrained")
    gs = fig.add_gridspec(3, 1, height_ratios=[field_h + 0.6, 1.9, 1.9])
    ax = fig.add_subplot(gs[0])
    ax_x = fig.add_subplot(gs[1], sharex=ax)
    ax_h = fig.add_subplot(gs[2], sharex=ax)
    return fig, ax, ax_x, ax_h


def _draw_field(fig: Figure, ax: Any, scene: Any, y0: float, y1: float) -> None:
    """The composite field inside the walls (Eq. 7) and the predictor's limit contour."""
    width = scene.tunnel.width
    half = width / 2
    ny = 160
    nlong = int(min(900, max(200, ny * (y1 - y0) / width)))
    ys = np.linspace(y0, y1, nlong)
    xs = np.linspace(-half, half, ny)
    yy, xx = np.meshgrid(ys, xs)
    u = scene.potential(np.stack([xx, yy], axis=-1))
    top = float(np.nanmax(u)) if np.isfinite(u).any() else 1.0
    mesh = ax.imshow(
        u,
        origin="lower",
        extent=(y0, y1, -half, half),
        cmap=_field_cmap(),
        vmin=0.0,
        vmax=top,
        aspect="auto",
        interpolation="bilinear",
    )
    cb = fig.colorbar(mesh, ax=ax, location="top", shrink=0.5, aspect=40, pad=0.02)
    cb.set_label("composite potential U_complex (Eq. 7)")
    level = scene.field.T * scene.field.U_f
    if float(np.nanmin(u)) < level < float(np.nanmax(u)):
        ax.contour(
            yy,
            xx,
            u,
            levels=[level],
            colors=["#7b3294"],
            linewidths=1.4,
            linestyles=[(0, (2, 1.5))],
        )


def _draw_walls_and_obstacles(ax: Any, scene: Any) -> None:
    """Hatched walls beyond x = +-W/2 and the named circular obstacles."""
    width = scene.tunnel.width
    half = width / 2
    for sign in (-1, 1):
        lo, hi = (-half - 3 * width, -half) if sign < 0 else (half, half + 3 * width)
        ax.axhspan(lo, hi, facecolor="0.55", edgecolor="0.35", hatch="///", lw=0)
        ax.axhline(sign * half, color="black", lw=1.6)
    for c in scene.obstacles:
        ax.add_patch(Circle((c.y, c.x), c.r, facecolor="0.85", edgecolor="black", hatch="xx", lw=1))
        if c.name:
            # On the wall side of the obstacle, away from the paths in the middle.
            up = c.x >= 0
            ax.annotate(
                c.name,
                (c.y, c.x + (c.r if up else -c.r)),
                xytext=(0, 3 if up else -3),
                textcoords="offset points",
                ha="center",
                va="bottom" if up else "top",
                fontsize=8,
            )


def _draw_ends(ax: Any, ax_x: Any, scene: Any, ends: np.ndarray) -> None:
    """The start (solid) and goal (dashed) footprints and their markers."""
    start_k, goal_k = _outline_yx(scene, ends)
    ax.plot(start_k[:, 0], start_k[:, 1], color="black", lw=1.6, ls="-")
    ax.plot(goal_k[:, 0], goal_k[:, 1], color="black", lw=1.6, ls="--")
    for k in (ax, ax_x):
        k.plot(*ends[0, [1, 0]], "o", color="black", ms=5, zorder=5)
        k.plot(*ends[1, [1, 0]], "s", color="black", ms=5, mfc="white", zorder=5)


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
        path = d.path
        ls = "-" if d.how != "invalid" else "--"
        ax.plot(path[:, 1], path[:, 0], color=colour, lw=lw, ls=ls, zorder=4)
        for k in _outline_yx(scene, path[_marks(path, n_outlines)]):
            ax.plot(k[:, 0], k[:, 1], color=colour, lw=1.0, ls=ls, alpha=0.9, zorder=3)
        ax_x.plot(path[:, 1], path[:, 0], color=colour, lw=lw, ls=ls)
        ax_h.plot(path[:, 1], np.degrees(path[:, 2]), color=colour, lw=lw, ls=ls)
        n_ok = len(_valid(d.runs))
        repeat = int(d.row["repeat"])
        if d.how == "invalid":
            note = f"INVALID path, repeat {repeat}; 0/{len(d.runs)} valid"
        else:
            note = f"repeat {repeat}, {d.row['time_s']:.3g} s; {n_ok}/{len(d.runs)} valid"
        handles.append(Line2D([], [], color=colour, lw=lw, ls=ls, label=f"{d.variant} ({note})"))
    return handles


def _style_field(ax: Any, window: tuple[float, ...], title: str, n_outlines: int) -> None:
    """Equal aspect on a shared x axis, the field panel's labels and title."""
    y0, y1, x0, x1 = window
    # The lateral limits give way (datalim), centred on the window, so the
    # three panels keep one width.
    ax.dataLim.set_points(np.array([[y0, x0], [y1, x1]]))
    ax.margins(0)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_ylabel("x lateral (m)")
    ax.set_title(
        f"{title}: the median-time valid run of each variant over the potential field\n"
        f"footprints at the start (black), the goal (black dashed) and {n_outlines} "
        f"point{'s' if n_outlines != 1 else ''} along each path",
        fontsize=10,
    )


def _style_lateral(ax_x: Any, scene: Any, ends: np.ndarray, chosen: Sequence[_Drawn]) -> None:
    """The lateral panel: walls, and limits stretched to the paths' lateral spread."""
    width = scene.tunnel.width
    half = width / 2
    ax_x.set_ylabel("x lateral (m)")
    ax_x.axhline(half, color="black", lw=1)
    ax_x.axhline(-half, color="black", lw=1)
    lat = np.concatenate([ends[:, 0]] + [d.path[:, 0] for d in chosen if d.path is not None])
    span = max(float(np.ptp(lat)), 0.02 * width)
    ax_x.set_ylim(float(lat.min()) - 0.25 * span, float(lat.max()) + 0.25 * span)
    ax_x.set_title("lateral position of the pose origin (stretched)", fontsize=9)


def _style_heading(ax_h: Any, scene: Any, chosen: Sequence[_Drawn]) -> None:
    """The heading panel: the limit theta_max, limits fitted to the headings drawn."""
    limit = math.degrees(scene.footprint.theta_max)
    ax_h.axhline(limit, color="0.4", lw=0.8, ls="--")
    ax_h.axhline(-limit, color="0.4", lw=0.8, ls="--")
    heads = [np.degrees(d.path[:, 2]) for d in chosen if d.path is not None]
    hmax = max([1.0] + [float(np.abs(h).max()) for h in heads])
    ax_h.set_ylim(-1.15 * min(max(hmax, 1.0), limit), 1.15 * min(max(hmax, 1.0), limit))
    ax_h.set_ylabel("heading (deg)")
    ax_h.set_xlabel("y along the tunnel (m)")
    ax_h.set_title(
        f"heading; dashed: the limit ±{limit:g} deg (off the axis if not reached)", fontsize=9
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
    """Paths of one query, one representative run per variant, over U_complex.

    n_outlines footprints are drawn along each path (default: 3 for up to three
    variants, 2 for up to five, else 1, so that the picture stays legible).
    """
    chosen = _choose(runs)
    if n_outlines is None:
        drawn = sum(d.path is not None for d in chosen)
        n_outlines = 3 if drawn <= 3 else 2 if drawn <= 5 else 1
    ends = np.array([query.start, query.goal], dtype=float)
    window = _window(scene, ends, chosen)
    fig, ax, ax_x, ax_h = _canvas(window)
    _draw_field(fig, ax, scene, window[0], window[1])
    _draw_walls_and_obstacles(ax, scene)
    _draw_ends(ax, ax_x, scene, ends)
    handles = _scene_handles(scene)
    handles += _draw_variants((ax, ax_x, ax_h), scene, chosen, colours, n_outlines)
    _style_field(ax, window, title, n_outlines)
    _style_lateral(ax_x, scene, ends, chosen)
    _style_heading(ax_h, scene, chosen)
    for k in (ax_x, ax_h):
        k.grid(True, lw=0.4, alpha=0.5)
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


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
