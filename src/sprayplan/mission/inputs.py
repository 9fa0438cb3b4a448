"""Side files a mission may name: a CSV of infected points and a GeoJSON of field features.

Both report problems against their own file and line (CSV row numbers, GeoJSON feature
paths) rather than against the mission file that names them.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sprayplan.arrays import FloatArray, IntArray
from sprayplan.errors import MissionError
from sprayplan.files import parse_json
from sprayplan.mission.diagnostics import Diagnostics, NamedBy, read_input
from sprayplan.mission.source import KeyPath, SourceMap, json_source_map

_EAST = {"x", "east", "east_m", "e"}
_NORTH = {"y", "north", "north_m", "n"}
_LON = {"lon", "lon_deg", "longitude", "lng"}
_LAT = {"lat", "lat_deg", "latitude"}


@dataclass(frozen=True, slots=True)
class PointsTable:
    """Points read from a CSV, in the units its header (or the mission) says."""

    points: FloatArray
    geodetic: bool
    rows: IntArray  # 1-based line number of each point, for messages


def read_points_csv(
    path: Path, geodetic_default: bool, diag: Diagnostics, named_by: NamedBy
) -> PointsTable | None:
    """Read ``x,y`` / ``east_m,north_m`` / ``lon_deg,lat_deg`` rows (header optional).

    Without a header the two columns are in the mission's ``coordinates`` order. Extra
    columns (an id, a severity) are allowed when there is a header.
    """
    text = read_input(diag, path, named_by, "CSV")
    if text is None:
        return None
    reader = csv.reader(text.splitlines())
    try:
        rows = list(reader)
    except csv.Error as exc:  # e.g. a field past the csv module's 128 KiB limit
        diag.add(
            path, None, (), f"not a CSV table ({exc}); one point per row, x,y", line=reader.line_num
        )
        return None
    first = next((i for i, r in enumerate(rows) if any(c.strip() for c in r)), None)
    if first is None:
        diag.add(path, None, (), "the file is empty; add one point per row", line=1)
        return None
    header = [c.strip().lower() for c in rows[first]]
    geodetic = geodetic_default
    cols = (0, 1)
    start = first
    if not _is_number(header[0]):
        names = {name: i for i, name in enumerate(header)}
        pairs = [(_EAST, _NORTH, False), (_LON, _LAT, True)]
        found = None
        for xs, ys, geo in pairs:
            xi = next((names[n] for n in names if n in xs), None)
            yi = next((names[n] for n in names if n in ys), None)
            if xi is not None and yi is not None:
                found = (xi, yi, geo)
                break
        if found is None:
            diag.add(
                path,
                None,
                ("header",),
                f"the first row ({len(header)} columns) names no coordinate columns and is "
                "not a point; start with a header x,y or east_m,north_m or lon_deg,lat_deg",
                line=first + 1,
            )
            return None
        cols, geodetic = (found[0], found[1]), found[2]
        start = first + 1
    pts: list[tuple[float, float]] = []
    lines: list[int] = []
    bad = 0
    for index in range(start, len(rows)):
        row = rows[index]
        if not any(c.strip() for c in row):
            continue
        try:
            x, y = float(row[cols[0]]), float(row[cols[1]])
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError("not finite")
        except (ValueError, IndexError):
            bad += 1
            if bad <= 5:
                shown = ",".join(row)[:40]
                diag.add(
                    path,
                    None,
                    (f"row {index + 1}",),
                    f"{shown!r} is not a pair of finite numbers in columns "
                    f"{cols[0] + 1} and {cols[1] + 1}; fix or delete the row",
                    line=index + 1,
                )
            continue
        pts.append((x, y))
        lines.append(index + 1)
    if bad > 5:
        diag.add(path, None, (), f"{bad} bad rows in all (first 5 shown); fix them", line=None)
    if bad:
        return None
    return PointsTable(
        np.asarray(pts, dtype=np.float64).reshape(-1, 2), geodetic, np.asarray(lines, np.int64)
    )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@dataclass(frozen=True, slots=True)
class RawPolygon:
    """A polygon as given, before conversion: exterior and holes in input units."""

    file: Path | None
    source: SourceMap | None
    path: KeyPath
    exterior: FloatArray
    holes: tuple[FloatArray, ...]
    geodetic: bool
    name: str = ""
    buffer_m: float = 0.0


@dataclass(frozen=True, slots=True)
class GeoFeatures:
    """Field, obstacles and no-spray zones read from a GeoJSON file."""

    fields: list[RawPolygon]
    obstacles: list[RawPolygon]
    no_spray: list[RawPolygon]


KINDS = ("field", "obstacle", "no_spray")


def read_geojson(path: Path, diag: Diagnostics, named_by: NamedBy) -> GeoFeatures | None:
    """Read a FeatureCollection whose features carry ``kind`` (field, obstacle, no_spray).

    Coordinates are WGS84 [lon, lat] (RFC 7946). Polygon holes are kept; MultiPolygons
    give one polygon per part.
    """
    text = read_input(diag, path, named_by, "GeoJSON")
    if text is None:
        return None
    try:
        data = parse_json(text, path, "", "re-export it")
    except MissionError as exc:
        diag.problems.extend(exc.problems)
        return None
    source = json_source_map(text)
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        diag.add(path, source, ("type",), "expected a GeoJSON FeatureCollection; re-export it")
        return None
    features = data.get("features")
    if not isinstance(features, list):
        diag.add(path, source, ("features",), "expected a list of features; re-export it")
        return None
    out = GeoFeatures([], [], [])
    field_at: list[int] = []  # features of kind field, usable or not
    for i, feature in enumerate(features):
        where: KeyPath = ("features", i)
        props = feature.get("properties") if isinstance(feature, dict) else None
        geometry = feature.get("geometry") if isinstance(feature, dict) else None
        kind = props.get("kind") if isinstance(props, dict) else None
        if kind not in KINDS:
            diag.add(
                path,
                source,
                (*where, "properties", "kind"),
                f"kind must be one of {', '.join(KINDS)}, got {_shown(kind)}; set the property",
            )
            continue
        assert isinstance(props, dict)
        if kind == "field":
            field_at.append(i)
            if len(field_at) == 2:
                diag.add(
                    path,
                    source,
                    (*where, "properties", "kind"),
                    f"a second feature of kind 'field' (the first is features[{field_at[0]}]); "
                    "a mission has one field: mark the others obstacle or no_spray, or merge them",
                )
        name = str(props.get("name") or f"{kind} {i}")
        buffer_m = props.get("buffer_m", 0.0)
        if kind == "no_spray" and (
            isinstance(buffer_m, bool)
            or not isinstance(buffer_m, int | float)
            or not math.isfinite(buffer_m)
            or buffer_m < 0
        ):
            diag.add(
                path,
                source,
                (*where, "properties", "buffer_m"),
                f"must be a number >= 0, got {_shown(buffer_m)}; give the buffer in metres",
            )
            continue
        parts = _polygon_parts(geometry)
        if isinstance(parts, tuple):
            diag.add(path, source, (*where, "geometry", *parts[0]), parts[1])
            continue
        if kind == "field" and len(parts) > 1:
            diag.add(
                path,
                source,
                (*where, "geometry", "type"),
                f"the field is a MultiPolygon of {len(parts)} parts; a mission flies one "
                "field: keep one part, or plan each part as its own mission",
            )
            continue
        for k, rings in enumerate(parts):
            gpath: KeyPath = (*where, "geometry", "coordinates")
            if len(parts) > 1:
                gpath = (*gpath, k)
            raw = RawPolygon(
                path,
                source,
                gpath,
                rings[0],
                tuple(rings[1:]),
                True,
                name if len(parts) == 1 else f"{name} {k + 1}",
                float(buffer_m) if kind == "no_spray" else 0.0,
            )
            {"field": out.fields, "obstacle": out.obstacles, "no_spray": out.no_spray}[kind].append(
                raw
            )
    if not field_at:
        diag.add(
            path,
            source,
            ("features",),
            'no feature is the field; give the field\'s polygon the property "kind": "field"',
        )
    return out


def _polygon_parts(geometry: object) -> list[list[FloatArray]] | tuple[KeyPath, str]:
    """The polygons of a Polygon or MultiPolygon geometry, or where (under ``geometry``)
    and what is wrong with it."""
    if not isinstance(geometry, dict):
        return (), "expected a geometry object; draw the feature as a polygon"
    kind, coords = geometry.get("type"), geometry.get("coordinates")
    if kind not in ("Polygon", "MultiPolygon"):
        return ("type",), (
            f"expected a Polygon or MultiPolygon, got {_shown(kind)}; draw it as a polygon"
        )
    if not isinstance(coords, list) or not coords:
        return ("coordinates",), f"a {kind} needs a list of rings; re-export it"
    polys = [coords] if kind == "Polygon" else coords
    parts: list[list[FloatArray]] = []
    for k, poly in enumerate(polys):
        at: KeyPath = ("coordinates",) if kind == "Polygon" else ("coordinates", k)
        if not isinstance(poly, list) or not poly:
            return at, "expected a list of rings of [lon, lat] positions; re-export it"
        rings: list[FloatArray] = []
        for r, ring in enumerate(poly):
            if not isinstance(ring, list):
                return (*at, r), "expected a ring: a list of [lon, lat] positions; re-export it"
            for j, pos in enumerate(ring):
                if not _is_position(pos):
                    return (*at, r, j), (
                        f"expected a [lon, lat] position of numbers, got {_shown(pos)}; "
                        "fix the position"
                    )
            rings.append(np.asarray([p[:2] for p in ring], dtype=np.float64).reshape(-1, 2))
        parts.append(rings)
    return parts


def _is_position(pos: object) -> bool:
    return (
        isinstance(pos, list)
        and len(pos) >= 2
        and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in pos[:2]
        )
    )


def _shown(value: object) -> str:
    """A short, printable rendering of a value from the file (never more than 40 chars)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
