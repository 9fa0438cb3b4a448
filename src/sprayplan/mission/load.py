"""Load and validate a mission file into a :class:`MissionSpec`.

Checks run in two passes. The first is the schema (types, ranges, unknown keys, via
pydantic). The second is geometry and cross-key rules, done in local metres: polygons with
fewer than 3 distinct points, zero area or crossing edges (located), obstacles outside the
field or overlapping one another, infected points outside the field or inside obstacles,
the home point, R > 0, geodetic coordinates out of range or with lat/lon swapped.

Decisions (documented in README.md):
- Overlapping or touching obstacles are merged into one obstacle (a warning says so when
  they overlap): the vehicle must avoid their union either way.
- An obstacle entirely outside the field is a warning (it cannot affect the plan, but is
  probably a coordinate mistake); partly outside is normal (a barn on the field edge).
- Infected points outside the field or inside an obstacle are a warning with their count
  and first coordinates; the planner reports them as unsprayable.
- A no-spray zone may lie outside the field: its buffer can still reach into it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import shapely
from pydantic import ValidationError
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient

from sprayplan.errors import MissionError, Problem
from sprayplan.geo import LocalFrame
from sprayplan.mission.diagnostics import Diagnostics, read_input, report_validation_error
from sprayplan.mission.inputs import RawPolygon, read_geojson, read_points_csv
from sprayplan.mission.model import Area, MissionSpec
from sprayplan.mission.schema import MissionDocument
from sprayplan.mission.source import KeyPath, SourceError, SourceMap, load_yaml
from sprayplan.segments import segments_touch

FloatArray = npt.NDArray[np.float64]

#: Polygons with more vertices than this are not searched for the crossing edge pair.
MAX_CROSSING_SEARCH = 5000
#: Geodetic input farther than this from the origin is taken as a mistake.
MAX_RANGE_FROM_ORIGIN_M = 50_000.0


def load_mission(path: Path | str) -> MissionSpec:
    """Read, validate and convert a mission file; raise :class:`MissionError` on any error."""
    spec, problems = check_mission(path)
    if spec is None:
        raise MissionError(problems)
    return spec


def check_mission(path: Path | str) -> tuple[MissionSpec | None, list[Problem]]:
    """Validate a mission file; return the spec (None if any error) and every problem."""
    diag = Diagnostics()
    path = Path(path)
    spec = _check(path, diag)
    errors = diag.errors
    if errors:
        return None, diag.problems
    assert spec is not None
    return spec, diag.problems


def _check(path: Path, diag: Diagnostics) -> MissionSpec | None:
    text = read_input(diag, path, "the path", "mission YAML")
    if text is None:
        return None
    try:
        data, source = load_yaml(text)
    except SourceError as exc:
        diag.add(path, None, (), f"not valid YAML: {exc}; fix the syntax", line=exc.line)
        return None
    for key_path, first, again in source.duplicates:
        diag.add(
            path,
            source,
            key_path,
            f"key appears twice (lines {first} and {again}); keep one",
            line=again,
        )
    if not isinstance(data, dict):
        diag.add(path, source, (), "expected a mapping of mission keys (name:, origin:, ...)")
        return None
    try:
        doc = MissionDocument.model_validate(data)
    except ValidationError as exc:
        report_validation_error(exc, MissionDocument, diag, path, source)
        return None
    return _build(path, source, doc, diag)


def _build(
    path: Path, source: SourceMap, doc: MissionDocument, diag: Diagnostics
) -> MissionSpec | None:
    frame = LocalFrame(doc.origin.lat_deg, doc.origin.lon_deg, doc.origin.alt_amsl_m)
    geodetic = doc.coordinates == "geodetic"
    base = path.parent

    _exactly_one(
        diag,
        path,
        source,
        doc.field is not None,
        doc.field_geojson is not None,
        ("field",),
        "field",
        "field_geojson",
    )
    _exactly_one(
        diag,
        path,
        source,
        doc.infected_points is not None,
        doc.infected_points_csv is not None,
        ("infected_points",),
        "infected_points",
        "infected_points_csv",
    )

    fields: list[RawPolygon] = []
    obstacles: list[RawPolygon] = []
    zones: list[RawPolygon] = []
    if doc.field is not None:
        fields.append(_raw(path, source, ("field",), doc.field, geodetic))
    if doc.field_geojson is not None:
        features = read_geojson(base / doc.field_geojson, diag)
        if features is not None:
            fields += features.fields
            obstacles += features.obstacles
            zones += features.no_spray
            gpath = base / doc.field_geojson
            if len(features.fields) != 1:
                diag.add(
                    gpath,
                    None,
                    ("features",),
                    f"needs exactly one feature of kind 'field', found {len(features.fields)}",
                )
    for i, ob in enumerate(doc.obstacles):
        obstacles.append(
            _raw(path, source, ("obstacles", i, "polygon"), ob.polygon, geodetic, ob.name)
        )
    for i, zone in enumerate(doc.no_spray_zones):
        zones.append(
            _raw(
                path,
                source,
                ("no_spray_zones", i, "polygon"),
                zone.polygon,
                geodetic,
                zone.name,
                zone.buffer_m,
            )
        )

    field_poly: Polygon | None = None
    extra_obstacles: list[Area] = []
    if len(fields) == 1:
        field_poly = _polygon(diag, frame, fields[0], "the field")
        if field_poly is not None and field_poly.interiors:
            # Holes in a drawn field are places the vehicle may not go: obstacles.
            for k, ring in enumerate(field_poly.interiors):
                extra_obstacles.append(Area(f"field hole {k + 1}", orient(Polygon(ring), 1.0)))
            field_poly = Polygon(field_poly.exterior)

    obstacle_pairs: list[tuple[Area, RawPolygon | None]] = [(a, None) for a in extra_obstacles]
    obstacle_pairs += [
        (Area(raw.name, poly), raw)
        for raw in obstacles
        if (poly := _polygon(diag, frame, raw, "the obstacle")) is not None
    ]
    obstacle_areas = [a for a, _ in obstacle_pairs]
    zone_areas = [
        Area(raw.name, poly, raw.buffer_m)
        for raw in zones
        if (poly := _polygon(diag, frame, raw, "the no-spray zone")) is not None
    ]
    if field_poly is not None:
        obstacle_areas = _check_obstacles(diag, field_poly, obstacle_pairs)

    read_points = _infected_points(diag, path, source, doc, frame, base)
    points = read_points[0] if read_points is not None else None
    vehicle = doc.vehicle
    r_m = vehicle.sweep_half_width_m
    if r_m <= 0:
        diag.add(
            path,
            source,
            ("vehicle", "spray_radius_m"),
            f"R = spray_radius_m - tracking_tolerance_m - corridor_half_width_m = "
            f"{vehicle.spray_radius_m:g} - {vehicle.tracking_tolerance_m:g} - "
            f"{vehicle.corridor_half_width_m:g} = {r_m:g} m must be positive; raise "
            "spray_radius_m or lower the tolerances",
        )
    if vehicle.spray_speed_m_s > vehicle.max_speed_m_s:
        diag.add(
            path,
            source,
            ("vehicle", "spray_speed_m_s"),
            f"{vehicle.spray_speed_m_s:g} m/s exceeds max_speed_m_s "
            f"({vehicle.max_speed_m_s:g}); lower it or raise the limit",
        )
    if doc.spray.on_value == doc.spray.off_value:
        diag.add(
            path,
            source,
            ("spray", "on_value"),
            "on_value equals off_value, so the spray could never switch; make them differ",
        )

    home = (0.0, 0.0)
    if doc.home is not None:
        home_local = _to_local(diag, frame, path, source, ("home",), np.array([doc.home]), geodetic)
        home = (float(home_local[0, 0]), float(home_local[0, 1]))
    if field_poly is not None:
        _check_home(diag, path, source, home, field_poly, obstacle_areas, doc.home is None)
        if read_points is not None:
            _warn_unsprayable_points(
                diag, path, source, doc, frame, field_poly, obstacle_areas, *read_points
            )

    if diag.errors or field_poly is None or points is None:
        return None
    return MissionSpec(
        name=doc.name,
        description=doc.description,
        source=path,
        coordinates=doc.coordinates,
        frame=frame,
        field=field_poly,
        obstacles=tuple(obstacle_areas),
        no_spray_zones=tuple(zone_areas),
        infected_points_m=points,
        home_m=home,
        vehicle=vehicle,
        spray=doc.spray,
        planning=doc.planning,
        flight=doc.flight,
        warnings=tuple(diag.warnings),
    )


def _exactly_one(
    diag: Diagnostics,
    path: Path,
    source: SourceMap,
    a: bool,
    b: bool,
    at: KeyPath,
    key_a: str,
    key_b: str,
) -> None:
    if a and b:
        diag.add(
            path,
            source,
            (key_b,),
            f"give either {key_a} or {key_b}, not both; remove one",
            at_key=True,
        )
    elif not a and not b:
        diag.add(path, source, at, f"required key is missing; add {key_a} (or {key_b})")


def _raw(
    path: Path,
    source: SourceMap,
    key: KeyPath,
    ring: list[list[float]],
    geodetic: bool,
    name: str = "",
    buffer_m: float = 0.0,
) -> RawPolygon:
    return RawPolygon(
        path, source, key, np.asarray(ring, dtype=np.float64), (), geodetic, name, buffer_m
    )


def _to_local(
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
    if not geodetic:
        return pts

    def report(i: int, message: str) -> None:
        if rows is None:
            diag.add(file, source, (*key, i), message)
        else:
            diag.add(file, None, (f"row {int(rows[i])}",), message, line=int(rows[i]))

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


def _polygon(diag: Diagnostics, frame: LocalFrame, raw: RawPolygon, what: str) -> Polygon | None:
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
    local_ext, local_holes = ext, holes
    if raw.geodetic:
        local_ext = _to_local(diag, frame, raw.file, raw.source, raw.path, ext, True)
        local_holes = [
            _to_local(diag, frame, raw.file, raw.source, (*raw.path, k + 1), h, True)
            for k, h in enumerate(holes)
        ]
        if not np.isfinite(local_ext).all() or any(not np.isfinite(h).all() for h in local_holes):
            return None
    elif _looks_geodetic(ext, frame):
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
    return orient(Polygon(local_ext, local_holes), 1.0)


def _collinear(ring: FloatArray) -> bool:
    """All points on one line (to 1e-9 of the ring's size): the polygon has no area."""
    d = ring - ring[0]
    far = d[int(np.argmax(np.hypot(d[:, 0], d[:, 1])))]
    size = float(np.hypot(*far))
    if size == 0.0:
        return True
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


def _check_obstacles(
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


def _infected_points(
    diag: Diagnostics,
    path: Path,
    source: SourceMap,
    doc: MissionDocument,
    frame: LocalFrame,
    base: Path,
) -> tuple[FloatArray, bool] | None:
    """The infected points in local metres, and whether they were given geodetic."""
    geodetic = doc.coordinates == "geodetic"
    if doc.infected_points is not None:
        pts = np.asarray(doc.infected_points, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            diag.add(
                path,
                source,
                ("infected_points",),
                "no infected points; there is nothing to spray — add points",
            )
            return None
        local = _to_local(diag, frame, path, source, ("infected_points",), pts, geodetic)
        return (local, geodetic) if np.isfinite(local).all() else None
    if doc.infected_points_csv is None:
        return None
    csv_path = base / doc.infected_points_csv
    table = read_points_csv(csv_path, geodetic, diag)
    if table is None:
        return None
    if len(table.points) == 0:
        diag.add(
            csv_path, None, (), "no infected points; there is nothing to spray — add rows", line=1
        )
        return None
    local = _to_local(diag, frame, csv_path, None, (), table.points, table.geodetic, table.rows)
    return (local, table.geodetic) if np.isfinite(local).all() else None


def _check_home(
    diag: Diagnostics,
    path: Path,
    source: SourceMap,
    home: tuple[float, float],
    field_poly: Polygon,
    obstacles: list[Area],
    defaulted: bool,
) -> None:
    key: KeyPath = ("origin",) if defaulted else ("home",)
    what = "home (the origin, as no home is given)" if defaulted else "home"
    if not field_poly.covers(Point(*home)):
        diag.add(
            path,
            source,
            key,
            f"{what} [{home[0]:.1f}, {home[1]:.1f}] m is outside the field; "
            "move it inside the field",
        )
        return
    for area in obstacles:
        if area.polygon.covers(Point(*home)):
            diag.add(
                path,
                source,
                key,
                f"{what} [{home[0]:.1f}, {home[1]:.1f}] m is inside obstacle "
                f"{area.name!r}; move it to open ground",
            )


def _warn_unsprayable_points(
    diag: Diagnostics,
    path: Path,
    source: SourceMap,
    doc: MissionDocument,
    frame: LocalFrame,
    field_poly: Polygon,
    obstacles: list[Area],
    points: FloatArray,
    geodetic: bool,
) -> None:
    key: KeyPath = (
        ("infected_points",) if doc.infected_points is not None else ("infected_points_csv",)
    )
    x, y = points[:, 0], points[:, 1]
    outside = ~shapely.contains_xy(field_poly, x, y)
    inside_ob = np.zeros(len(points), dtype=bool)
    for area in obstacles:
        inside_ob |= shapely.contains_xy(area.polygon, x, y)
    inside_ob &= ~outside
    for mask, where in ((outside, "outside the field"), (inside_ob, "inside obstacles")):
        count = int(mask.sum())
        if not count:
            continue
        first = points[mask][:3]
        shown = frame.to_geodetic(first) if geodetic else first
        fmt = "{:.6f}" if geodetic else "{:.1f}"
        listed = ", ".join("[" + ", ".join(fmt.format(v) for v in p) + "]" for p in shown)
        diag.add(
            path,
            source,
            key,
            f"{count} of {len(points)} infected points lie {where} and cannot be sprayed "
            f"(first: {listed}); check them",
            "warning",
            at_key=True,
        )
