"""Studies of the collision models: the predictor's verdict against the truth.

predictor_study() samples poses near the walls and obstacles within the
heading limit, asks the predictor (risk > T, for a range of T, in both modes)
and exact FCL collision, and counts the confusion table. It also measures the
throughput of each model on the same poses.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from tunnelbench.bench.scenario import Scenario

THRESHOLDS = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1)


@dataclass(frozen=True)
class PredictorStudy:
    scenario: str
    n_poses: int
    band_m: float
    default_T: float
    confusion: pd.DataFrame
    throughput: pd.DataFrame


def sample_near_poses(sc: Scenario, n: int, band: float, seed: int) -> np.ndarray:
    """n poses whose exact clearance lies within +-band of contact.

    Half the candidates are placed so that the footprint's outermost point is
    within band of a wall, half uniformly around the obstacles (or the walls
    again when there are none). Clearance decides which candidates are kept.
    """
    scene = sc.scene
    if scene.map.kind != "corridor":
        return _sample_near_in_network(sc, n, band, seed)
    fp = scene.footprint
    rng = np.random.default_rng(seed)
    half = scene.tunnel.width / 2
    y0, y1 = scene.tunnel.y_range
    kept: list[np.ndarray] = []
    total = 0
    for _ in range(200):
        m = max(2 * n, 1000)
        theta = rng.uniform(-fp.theta_max, fp.theta_max, m)
        y = rng.uniform(y0, y1, m)
        # Lateral extent of the outline at each heading, from the origin.
        k = fp.outline(np.column_stack([np.zeros(m), np.zeros(m), theta]))[..., 0]
        side = rng.choice([-1.0, 1.0], m)
        gap = rng.uniform(-band, band, m)
        x = np.where(side > 0, half - gap - k.max(axis=1), -half + gap - k.min(axis=1))
        if scene.obstacles:
            obs = np.array([(c.x, c.y) for c in scene.obstacles])
            pick = obs[rng.integers(len(obs), size=m)]
            near = rng.random(m) < 0.5
            x = np.where(near, rng.uniform(-half, half, m), x)
            y = np.where(near, pick[:, 1] + rng.uniform(-fp.reach, fp.reach, m), y)
        cand = np.column_stack([x, np.clip(y, y0, y1), theta])
        c = scene.clearance(cand)
        good = cand[np.abs(c) <= band]
        kept.append(good)
        total += len(good)
        if total >= n:
            break
    return np.concatenate(kept)[:n]


def _sample_near_in_network(sc: Scenario, n: int, band: float, seed: int) -> np.ndarray:
    """sample_near_poses in a drift network or outline: candidates along the axes
    (by length), anywhere across the drift, heading within the limit about the
    local axis; half of them around the obstacles when there are any."""
    import shapely

    scene = sc.scene
    fp, tmap = scene.footprint, scene.map
    rng = np.random.default_rng(seed)
    lines = [a.line for a in tmap.axes]
    lengths = np.array([line.length for line in lines])
    anchors = [np.asarray(o.geometry.representative_point().coords)[0] for o in scene.obstacles]
    kept: list[np.ndarray] = []
    total = 0
    for _ in range(200):
        m = max(2 * n, 1000)
        which = rng.choice(len(lines), size=m, p=lengths / lengths.sum())
        at = rng.uniform(0, lengths[which])
        xy = np.array(
            [np.asarray(lines[k].interpolate(d).coords)[0] for k, d in zip(which, at, strict=True)]
        )
        width = np.array([tmap.axes[k].width for k in which])
        heading, _, _ = tmap.axis_at(xy)
        left = np.column_stack([-np.cos(heading), -np.sin(heading)])
        xy = xy + left * rng.uniform(-0.5, 0.5, m)[:, None] * width[:, None]
        if anchors:
            near = rng.random(m) < 0.5
            pick = np.array(anchors)[rng.integers(len(anchors), size=m)]
            xy = np.where(near[:, None], pick + rng.uniform(-fp.reach, fp.reach, (m, 2)), xy)
            heading, _, _ = tmap.axis_at(xy)
        theta = heading + rng.uniform(-fp.theta_max, fp.theta_max, m)
        cand = np.column_stack([xy, theta])
        cand = cand[shapely.contains_xy(tmap.region, cand[:, 0], cand[:, 1])]
        c = scene.clearance(cand)
        good = cand[np.abs(c) <= band]
        kept.append(good)
        total += len(good)
        if total >= n:
            break
    return np.concatenate(kept)[:n]


def _timed(fn, poses: np.ndarray) -> float:
    """Seconds of one call on poses, after a first call has built what the model
    builds on first use (fcl objects near the poses, the paper's grid blocks)."""
    fn(poses)
    t0 = time.perf_counter()
    fn(poses)
    return time.perf_counter() - t0


def _rate(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else float("inf")


def predictor_study(
    sc: Scenario,
    n_poses: int = 20000,
    seed: int = 0,
    band: float | None = None,
    thresholds: tuple[float, ...] = THRESHOLDS,
) -> PredictorStudy:
    scene = sc.scene
    band = band if band is not None else 0.2 * scene.footprint.W_b
    poses = sample_near_poses(sc, n_poses, band, seed)
    truth = scene.collides(poses)
    rows, rates = [], [("exact FCL collides()", _rate(len(poses), _timed(scene.collides, poses)))]
    for mode in ("exact", "paper"):
        risk = scene.risk(poses, mode=mode)
        seconds = _timed(lambda p, m=mode: scene.risk(p, mode=m), poses)
        rates.append((f"predictor risk() {mode}", _rate(len(poses), seconds)))
        for T in sorted({*thresholds, scene.field.T}):
            pred = risk > T
            tp = int((pred & truth).sum())
            fp = int((pred & ~truth).sum())
            fn = int((~pred & truth).sum())
            tn = int((~pred & ~truth).sum())
            rows.append(
                {
                    "mode": mode,
                    "T": T,
                    "TP": tp,
                    "FP": fp,
                    "FN": fn,
                    "TN": tn,
                    "false_negative_rate": fn / (tp + fn) if tp + fn else 0.0,
                    "false_positive_rate": fp / (fp + tn) if fp + tn else 0.0,
                }
            )
    throughput = pd.DataFrame(rates, columns=["model", "poses_per_s"])
    fcl_rate = rates[0][1]
    throughput["speed_vs_fcl"] = throughput["poses_per_s"] / fcl_rate
    return PredictorStudy(
        scenario=sc.name,
        n_poses=len(poses),
        band_m=band,
        default_T=scene.field.T,
        confusion=pd.DataFrame(rows),
        throughput=throughput,
    )


def predictor_markdown(study: PredictorStudy) -> str:
    """The study as Markdown: the confusion table per threshold and the throughput."""
    conf = study.confusion.copy()
    conf["T"] = conf["T"].map(
        lambda t: f"**{t:g}** (default)" if t == study.default_T else f"{t:g}"
    )
    lines = [
        f"### Predictor vs exact collision: {study.scenario}",
        "",
        f"{study.n_poses} poses within {study.band_m:g} m of contact (exact clearance), "
        "headings within the limit. Positive = collision. A false negative is a colliding "
        "pose that the predictor lets through.",
        "",
        conf.to_markdown(index=False, floatfmt=".4f"),
        "",
        "Throughput on the same poses, one process, after a warm-up pass (the fcl objects "
        "near the poses and the paper grid's blocks are built on first use):",
        "",
        study.throughput.to_markdown(index=False, floatfmt=".1f"),
        "",
    ]
    return "\n".join(lines)


def write_predictor_study(study: PredictorStudy, out: Path) -> Path:
    """Write predictor.md, confusion.csv and throughput.csv into out."""
    out.mkdir(parents=True, exist_ok=True)
    study.confusion.to_csv(out / "confusion.csv", index=False)
    study.throughput.to_csv(out / "throughput.csv", index=False)
    md = out / "predictor.md"
    md.write_text(predictor_markdown(study))
    return md
