"""Path CSV files: header x,y,theta (m, m, rad), one pose per row."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from tunnelbench.bench.errors import UserError

HEADER = ["x", "y", "theta"]


def read_path_csv(path: str | Path) -> np.ndarray:
    """Read a path CSV into an (N, 3) array; UserError names the file and row."""
    path = Path(path)
    label = path.name
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if path.is_dir():
        raise UserError(f"{path}: is a directory, not a path CSV")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{label}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror})") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise UserError(f"{label}: empty file; expected the header x,y,theta")
    header = [h.strip() for h in rows[0]]
    if header != HEADER:
        raise UserError(f"{label}: line 1: header must be x,y,theta (got {','.join(header)})")
    poses = []
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 3:
            raise UserError(f"{label}: line {line}: expected 3 columns (got {len(row)})")
        try:
            values = [float(c) for c in row]
        except ValueError:
            raise UserError(f"{label}: line {line}: not a number: {','.join(row)}") from None
        if not all(math.isfinite(v) for v in values):
            raise UserError(f"{label}: line {line}: non-finite value: {','.join(row)}")
        poses.append(values)
    if not poses:
        raise UserError(f"{label}: no poses after the header")
    return np.array(poses, dtype=float)


def write_path_csv(path: str | Path, poses: np.ndarray) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        for x, y, th in np.asarray(poses, dtype=float):
            w.writerow([repr(float(x)), repr(float(y)), repr(float(th))])
