"""Geometry validation of mission input: polygons, coordinates and obstacles.

Each check works in the file's own units first (so a message quotes what the operator
wrote), converts to local metres once, and records a located problem instead of raising:
polygons with fewer than 3 distinct points, zero area or crossing edges (the crossing
point and the two edges are named), geodetic coordinates out of range, far from the
origin or with latitude and longitude swapped, local coordinates that look like degrees,
obstacles outside the field or overlapping one another (merged).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from sprayplan.arrays import FloatArray
from sprayplan.geometry.frame import LocalFrame
from sprayplan.geometry.segments import segments_touch
from sprayplan.mission.diagnostics import Diagnostics
from sprayplan.mission.inputs import RawPolygon
from sprayplan.mission.model import Area
from sprayplan.mission.source import KeyPath, SourceMap

#: Polygons with more vertices than this are not searched for the crossing edge pair.
MAX_CROSSING_SEARCH = 5000
#: Polygons with more points than this are planned with a simplified outline: the
#: transit graph is quadratic in the corners, and a curve digitised point by point (a
#: pond's bank, a tree line traced by GPS) can have 10^5.
MAX_PLAN_VERTICES = 1000
#: How far (m) a simplified outline may deviate from its safe-side offset (see
#: :func:`simplified`); it lies at most twice this from the given outline.
SIMPLIFY_TOLERANCE_M = 0.05
#: Input farther than this from the origin (m) is taken as a mistake (units, or the origin).
MAX_RANGE_FROM_ORIGIN_M = 50_000.0


def to_local(
    diag: Diagnostics,
    frame: LocalFrame,
    file: Path | None,
    source: SourceMap | None,
    key: KeyPath,
    pts: FloatArray,
    geodetic: bool,
    rows: npt.NDArray[np.int64] | None = None,
) -> FloatArray:
    """Convert input points to local metres, reporting the first out-of-range point.

    ``rows`` gives CSV line numbers, used instead of an index in the key path.
    """

    def report(i: int, message: str) -> None:
        if rows is None:
            diag.add(file, source, (*key, i) if len(pts) > 1 else key, message)
        else:
            diag.add(file, None, (f"row {int(rows[i])}",), message, line=int(rows[i]))

    if not geodetic:
        far = np.flatnonzero(~(np.abs(pts) <= MAX_RANGE_FROM_ORIGIN_M).all(axis=1))
        if far.size:
            i = int(far[0])
            report(
                i,
                f"[{pts[i, 0]:.6g}, {pts[i, 1]:.6g}] m lies more than "
                f"{MAX_RANGE_FROM_ORIGIN_M / 1000:.0f} km from the origin; check the "
                "coordinates and their units",
            )
            return np.full_like(pts, np.nan)
        return pts

    lon, lat = pts[:, 0], pts[:, 1]
    bad = np.flatnonzero((np.abs(lon) > 180) | (np.abs(lat) > 90))
    if bad.size:
        i = int(bad[0])
        hint = (
            "points are [lon_deg, lat_deg]: swap them"
            if abs(pts[i, 0]) <= 90 and abs(pts[i, 1]) <= 180
            else "check the value"
        )
        report(i, f"[{pts[i, 0]:g}, {pts[i, 1]:g}] is not a valid [lon_deg, lat_deg]; {hint}")
        return np.full_like(pts, np.nan)
    local = frame.to_local(pts)
    far = np.flatnonzero(np.hypot(local[:, 0], local[:, 1]) > MAX_RANGE_FROM_ORIGIN_M)
    if far.size:
        i = int(far[0])
        swapped = frame.to_local(pts[i, ::-1].reshape(1, 2))
        dist_km = float(np.hypot(*local[i])) / 1000.0
        if float(np.hypot(*swapped[0])) <= MAX_RANGE_FROM_ORIGIN_M:
            why = "looks like [lat, lon]; write [lon_deg, lat_deg]"
        else:
            why = "check the coordinates or the origin"
        report(i, f"[{pts[i, 0]:g}, {pts[i, 1]:g}] lies {dist_km:.0f} km from the origin; {why}")
        return np.full_like(pts, np.nan)
    return local


def _dedupe(ring: FloatArray) -> FloatArray:
    if len(ring) > 1 and np.array_equal(ring[0], ring[-1]):
        ring = ring[:-1]
    if len(ring) > 1:
        keep = np.any(ring != np.roll(ring, 1, axis=0), axis=1)
        ring = ring[keep] if keep.any() else ring[:1]
    return ring


def check_polygon(
    diag: Diagnostics, frame: LocalFrame, raw: RawPolygon, what: str
) -> Polygon | None:
    """Check and convert one polygon; None (with a problem recorded) if it is unusable."""
    ext = _dedupe(raw.exterior)
    holes = [_dedupe(h) for h in raw.holes]
    if len(ext) < 3:
        diag.add(
            raw.file,
            raw.source,
            raw.path,
            f"{what} needs at least 3 distinct points, got {len(ext)}; add points",
        )
        return None
    for k, hole in enumerate(holes):
        if len(hole) < 3:
            diag.add(
                raw.file,
                raw.source,
                (*raw.path, k + 1),
                f"a hole of {what} needs at least 3 distinct points; fix or remove it",
            )
            return None
    if _collinear(ext):
        diag.add(
            raw.file,
            raw.source,
            raw.path,
            f"{what} has zero area (its points are on one line); fix the outline",
        )
        return None
    local_ext = to_local(diag, frame, raw.file, raw.source, raw.path, ext, raw.geodetic)
    local_holes = [
        to_local(diag, frame, raw.file, raw.source, (*raw.path, k + 1), h, raw.geodetic)
        for k, h in enumerate(holes)
    ]
    if not np.isfinite(local_ext).all() or any(not np.isfinite(h).all() for h in local_holes):
        return None
    if not raw.geodetic and _looks_geodetic(ext, frame):
        diag.add(
            raw.file,
            raw.source,
            raw.path,
            f"{what} is given in local metres but its points look like "
            "[lon_deg, lat_deg] near the origin; set coordinates: geodetic",
        )
        return None
    given = Polygon(ext, holes)
    reason = shapely.is_valid_reason(given)
    if reason != "Valid Geometry":
        pair = _crossing_edges(ext) if len(ext) <= MAX_CROSSING_SEARCH else None
        path = (*raw.path, pair[0]) if pair is not None else raw.path
        diag.add(raw.file, raw.source, path, _invalid_message(what, reason, len(ext), pair))
        return None
    poly = orient(Polygon(local_ext, local_holes), 1.0)
    points = len(ext) + sum(len(h) for h in holes)
    if points <= MAX_PLAN_VERTICES:
        return poly
    outward = what != "the field"  # keep-outs may only grow, the field only shrink
    simple = simplified(poly, outward)
    if simple is not None:
        count = len(simple.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in simple.interiors)
        diag.add(
            raw.file,
            raw.source,
            raw.path,
            f"{what} has {points} points; it is planned with {count}, an outline at most "
            f"{2 * SIMPLIFY_TOLERANCE_M * 100:.0f} cm {'outside' if outward else 'inside'} "
            "the given one",
            "warning",
        )
        return simple
    return poly


def simplified(poly: Polygon, outward: bool) -> Polygon | None:
    """``poly`` with few vertices, containing it (``outward``) or inside it; None if the
    simplification fails its check. Grown (or shrunk) by the tolerance first, so the
    Douglas-Peucker outline, within the tolerance of that, stays on the safe side: a
    curve digitised point by point becomes a few dozen chords."""
    tol = SIMPLIFY_TOLERANCE_M
    for grow in (1.01, 1.5, 2.0):
        simple = poly.buffer(grow * tol if outward else -grow * tol, quad_segs=2).simplify(tol)
        safe = simple.covers(poly) if outward else poly.covers(simple)
        if isinstance(simple, Polygon) and simple.is_valid and not simple.is_empty and safe:
            return orient(simple, 1.0)
    return None


def _collinear(ring: FloatArray) -> bool:
    """All points on one line (to 1e-9 of the ring's size): the polygon has no area."""
    d = ring - ring[0]
    far = d[int(np.argmax(np.hypot(d[:, 0], d[:, 1])))]
    size = float(np.hypot(*far))
    if size == 0.0:
        return True
    with np.errstate(over="ignore", invalid="ignore"):  # huge values: the range check names them
        offsets = np.abs(d[:, 0] * far[1] - d[:, 1] * far[0]) / size
    return bool(offsets.max() <= 1e-9 * size)


def _looks_geodetic(ext: FloatArray, frame: LocalFrame) -> bool:
    near_lon = np.abs(ext[:, 0] - frame.lon_deg) < 0.5
    near_lat = np.abs(ext[:, 1] - frame.lat_deg) < 0.5
    span = float(np.ptp(ext, axis=0).max())
    return bool(near_lon.all() and near_lat.all() and span < 1.0 and abs(frame.lat_deg) > 1.0)


def _crossing_edges(ext: FloatArray) -> tuple[int, int] | None:
    """First pair of non-adjacent edges (i, j) of the ring that touch or cross."""
    n = len(ext)
    a, b = ext, np.roll(ext, -1, axis=0)
    for i in range(n):
        j = np.arange(i + 2, n)
        if i == 0:
            j = j[j != n - 1]
        if j.size == 0:
            continue
        if np.any(hit := segments_touch(a[i], b[i], a[j], b[j])):
            return i, int(j[np.argmax(hit)])
    return None


def _invalid_message(what: str, reason: str, n: int, pair: tuple[int, int] | None) -> str:
    """Name where the outline fails (point and edges, in the file's own units)."""
    where = reason[reason.find("[") + 1 : reason.find("]")] if "[" in reason else ""
    at = ""
    if where:
        nums = [float(v) for v in where.split()[:2]]
        at = f" at [{nums[0]:.7g}, {nums[1]:.7g}]"
    if pair is not None:
        i, j = pair
        return (
            f"{what} crosses itself{at}: edge {i}->{(i + 1) % n} meets edge "
            f"{j}->{(j + 1) % n}; reorder the points so no edges cross"
        )
    if "Self-intersection" in reason or "Ring Self-intersection" in reason:
        return f"{what} crosses itself{at}; reorder the points so no edges cross"
    if "Hole" in reason or "hole" in reason:
        return f"a hole of {what} is not inside it or crosses it{at}; fix the hole"
    return f"{what} is not a simple polygon ({reason.split('[')[0].strip()}{at}); fix the outline"


def merge_obstacles(
    diag: Diagnostics, field_poly: Polygon, pairs: list[tuple[Area, RawPolygon | None]]
) -> list[Area]:
    """Warn about obstacles outside the field; merge overlapping or touching ones."""
    for area, raw in pairs:
        if raw is not None and not area.polygon.intersects(field_poly):
            diag.add(
                raw.file,
                raw.source,
                raw.path,
                f"obstacle {area.name!r} lies entirely outside the field and has no "
                "effect; check its coordinates",
                "warning",
            )
    merged: list[Area] = []
    for area, raw in pairs:
        group = [m for m in merged if m.polygon.intersects(area.polygon)]
        union = shapely.union_all([area.polygon, *(m.polygon for m in group)])
        if not group or not isinstance(union, Polygon):  # apart, or touching at points only
            merged.append(area)
            continue
        for other in group:
            if raw is not None and other.polygon.intersection(area.polygon).area > 0:
                diag.add(
                    raw.file,
                    raw.source,
                    raw.path,
                    f"obstacle {area.name!r} overlaps {other.name!r}; they are merged "
                    "into one obstacle",
                    "warning",
                )
        names = "+".join([*(m.name for m in group), area.name])
        merged = [m for m in merged if m not in group] + [Area(names, orient(union, 1.0))]
    if merged:
        free = field_poly.difference(shapely.union_all([a.polygon for a in merged]))
        if free.area <= 1e-6 * field_poly.area:
            raw = next((r for _, r in pairs if r is not None), None)
            diag.add(
                raw.file if raw else None,
                raw.source if raw else None,
                raw.path if raw else ("obstacles",),
                "the obstacles cover the whole field; nothing can be flown",
            )
    return merged
