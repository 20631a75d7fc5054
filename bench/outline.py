"""Tunnel outlines from mine plans: WKT, GeoJSON or DXF, read with shapely and ezdxf.

An outline is the free area of a panel: one polygon, with holes for its
pillars. WKT (.wkt) and GeoJSON (.geojson, .json) hold it directly; a DXF
(.dxf) holds it as closed LWPOLYLINEs in model space: the largest is the
outline and every other one inside it is a pillar.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import shape

from tunnelbench.bench.limits import MAX_COORD_M, MAX_OUTLINE_BYTES


class OutlineError(ValueError):
    """An outline file that cannot be used: the message says why, in one line."""


def read_outline(path: Path) -> shapely.Geometry:
    """The outline polygon (or multipolygon) of a WKT, GeoJSON or DXF file."""
    if not path.is_file():
        raise OutlineError(f"no such file {path}")
    size = path.stat().st_size
    if size > MAX_OUTLINE_BYTES:
        raise OutlineError(f"{path.name}: {size / 1e6:.3g} MB is too large (at most 2 MB)")
    suffix = path.suffix.lower()
    try:
        if suffix == ".dxf":
            geom = _from_dxf(path)
        elif suffix in (".geojson", ".json"):
            geom = _from_geojson(path.read_text(encoding="utf-8"))
        elif suffix == ".wkt":
            geom = shapely.from_wkt(path.read_text(encoding="utf-8").strip())
        else:
            raise OutlineError(f"{path.name}: unknown format (use .wkt, .geojson or .dxf)")
    except OutlineError:
        raise
    except (OSError, UnicodeDecodeError) as exc:
        raise OutlineError(f"cannot read {path.name} ({exc})") from None
    except (shapely.errors.GEOSException, ValueError, KeyError, TypeError) as exc:
        raise OutlineError(f"cannot parse {path.name} ({' '.join(str(exc).split())})") from None
    return _checked(geom, path.name)


def _checked(geom: shapely.Geometry, name: str) -> shapely.Geometry:
    if not isinstance(geom, shapely.Polygon | shapely.MultiPolygon) or geom.is_empty:
        raise OutlineError(f"{name}: holds a {geom.geom_type}, not a polygon")
    coords = shapely.get_coordinates(geom)
    bad = np.flatnonzero(~(np.abs(coords) <= MAX_COORD_M).all(axis=1))  # NaN is bad too
    if len(bad):
        k = int(bad[0])
        axis = "x" if not abs(coords[k, 0]) <= MAX_COORD_M else "y"
        value = coords[k, 0 if axis == "x" else 1]
        raise OutlineError(f"{name}: vertex {k}: |{axis}| must be <= 1e6 m (got {value:g})")
    if not geom.is_valid:
        reason = shapely.is_valid_reason(geom)
        raise OutlineError(f"{name}: the outline is not a simple polygon ({reason})")
    return geom


def _from_geojson(text: str) -> shapely.Geometry:
    data = json.loads(text)
    if data.get("type") == "FeatureCollection":
        parts = [shape(f["geometry"]) for f in data["features"] if f.get("geometry")]
        return shapely.union_all(parts) if len(parts) > 1 else parts[0]
    if data.get("type") == "Feature":
        return shape(data["geometry"])
    return shape(data)


def _from_dxf(path: Path) -> shapely.Geometry:
    import ezdxf

    try:
        doc = ezdxf.readfile(str(path))
    except (OSError, ezdxf.DXFError) as exc:
        raise OutlineError(f"cannot read {path.name} ({' '.join(str(exc).split())})") from None
    rings = []
    for pl in doc.modelspace().query("LWPOLYLINE"):
        if not pl.closed:
            raise OutlineError(
                f"{path.name}: LWPOLYLINE {pl.dxf.handle} is open; "
                "an outline needs closed polylines"
            )
        pts = [(x, y) for x, y, *_ in pl.get_points("xy")]
        rings.append(shapely.Polygon(pts))
    if not rings:
        raise OutlineError(f"{path.name}: no LWPOLYLINE in model space")
    rings.sort(key=lambda p: p.area, reverse=True)
    outer, holes = rings[0], rings[1:]
    for h in holes:
        if not outer.contains(h):
            raise OutlineError(
                f"{path.name}: a closed LWPOLYLINE lies outside the largest one (the outline)"
            )
    return shapely.Polygon(outer.exterior.coords, [h.exterior.coords for h in holes])
