"""``sprayplan import``: a farm file (KML/KMZ, shapefile, GeoPackage, QGroundControl
``.plan``) into a mission YAML an operator can edit.

The file gives the geometry (:class:`~sprayplan.mission.farm.FarmData`); everything else
(name, origin, vehicle, spray, planning, flight) comes from ``--like MISSION`` or, without
one, from defaults that say what to check. Each kind the file holds (the field, obstacles,
no-spray zones, infected points, home, refill point) replaces the like mission's; a kind
it does not hold is kept from the like mission (a QGroundControl plan has no infected
points: they come from the mission it was drawn for). An unnamed obstacle or zone takes the
name of the like mission's of the same outline (within :data:`SAME_M`).

Coordinates are written as the like mission writes them: local metres about its origin
(rounded to the micrometre, so a field drawn in local metres comes back exactly), or
WGS84 longitude/latitude (to 1e-9 degree, 0.1 mm). Without a like mission they are
geodetic, about an origin at the field's first corner.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely

from sprayplan.errors import MissionError
from sprayplan.geometry.frame import LocalFrame
from sprayplan.mission.farm import FarmData, LonLat
from sprayplan.mission.load import load_mission
from sprayplan.mission.model import MissionSpec
from sprayplan.mission.source import SourceError, load_yaml

#: The file suffixes read, and by what.
SUFFIXES = (".kml", ".kmz", ".shp", ".gpkg", ".plan")
#: An unnamed shape this close (m, Hausdorff) to one of the like mission's takes its name
#: (a QGroundControl fence has no names).
SAME_M = 0.01
#: Decimals of written coordinates: local metres, degrees.
LOCAL_DECIMALS, DEGREE_DECIMALS = 6, 9
#: Keys of a mission that are geometry (replaced by the file's, or kept per kind).
GEOMETRY_KEYS = (
    "field", "field_geojson", "obstacles", "no_spray_zones", "infected_points",
    "infected_points_csv", "home",
)  # fmt: skip


def read_farm_file(path: Path) -> FarmData:
    """The geometry of a farm file, by its suffix; a one-line MissionError otherwise."""
    suffix = path.suffix.lower()
    if path.is_dir():
        from sprayplan.mission.read_ogr import read_ogr

        return read_ogr(path)  # a folder of shapefiles
    if not path.is_file():
        raise MissionError.one(path, "import", "no such file")
    if suffix in (".kml", ".kmz"):
        from sprayplan.mission.read_kml import read_kml

        return read_kml(path)
    if suffix in (".shp", ".gpkg"):
        from sprayplan.mission.read_ogr import read_ogr

        return read_ogr(path)
    if suffix == ".plan":
        from sprayplan.mission.read_qgc import read_qgc

        return read_qgc(path)
    raise MissionError.one(
        path,
        "import",
        f"not a file sprayplan imports: give one of {', '.join(SUFFIXES)} or a folder of .shp",
    )


def mission_document(data: FarmData, like: Path | None = None) -> dict[str, Any]:
    """The mission (as the YAML document to write) of ``data``, shaped like ``like``."""
    base: dict[str, Any]
    spec: MissionSpec | None = None
    if like is not None:
        spec = load_mission(like)  # a like mission with errors stops here, in its own words
        base = _raw(like)
    else:
        base = _defaults(data)
    geodetic = base.get("coordinates", "local") == "geodetic"
    origin = base["origin"]
    frame = LocalFrame(origin["lat_deg"], origin["lon_deg"], origin.get("alt_amsl_m", 0.0))

    def out(points: list[LonLat]) -> list[list[float]]:
        pts = np.asarray(points, dtype=np.float64)
        if not geodetic:
            pts = frame.to_local(pts)
        decimals = DEGREE_DECIMALS if geodetic else LOCAL_DECIMALS
        return [[float(round(x, decimals)) + 0.0, float(round(y, decimals)) + 0.0] for x, y in pts]

    def kept(points_m: Any) -> list[list[float]]:
        """A like mission's geometry (local metres) in the output's coordinates."""
        lonlat = spec.frame.to_geodetic(points_m) if spec is not None else points_m
        return out([(float(a), float(b)) for a, b in lonlat])

    def named(name: str, ring: list[LonLat], areas: Any, what: str, k: int) -> str:
        """An unnamed shape's name: the like mission's of the same outline, or ``what k``."""
        if name:
            return name
        if spec is not None:
            outline = shapely.Polygon(spec.frame.to_local(np.asarray(ring)))
            same = [a.name for a in areas if a.polygon.hausdorff_distance(outline) < SAME_M]
            if same:
                return str(same[0])
        return f"{what} {k}"

    doc = {k: v for k, v in base.items() if k not in GEOMETRY_KEYS}
    doc["field"] = out(_one_field(data))
    like_obstacles = spec.obstacles if spec is not None else ()
    like_zones = spec.no_spray_zones if spec is not None else ()
    if data.obstacles or spec is None:
        doc["obstacles"] = [
            {"name": named(n, r, like_obstacles, "obstacle", k), "polygon": out(_open(r))}
            for k, (n, r) in enumerate(data.obstacles, start=1)
        ]
    else:
        doc["obstacles"] = [
            {"name": a.name, "polygon": kept(_open(list(a.polygon.exterior.coords)))}
            for a in spec.obstacles
        ]
    if data.zones or spec is None:
        zones = [
            (named(z.name, z.ring, like_zones, "zone", k), out(_open(z.ring)), z.buffer_m)
            for k, z in enumerate(data.zones, start=1)
        ]
    else:
        zones = [
            (z.name, kept(_open(list(z.polygon.exterior.coords))), z.buffer_m)
            for z in spec.no_spray_zones
        ]
    doc["no_spray_zones"] = [{"name": n, "polygon": p, "buffer_m": b} for n, p, b in zones]
    if data.points:
        doc["infected_points"] = out(data.points)
    elif spec is not None:
        doc["infected_points"] = kept(spec.infected_points_m)
    else:
        raise data.error(
            "infected_points",
            "no infected points in the file: add them as points (placemarks, a layer "
            "named infected_points), or give --like MISSION with them",
        )
    if data.home is not None:
        doc["home"] = out([data.home])[0]
    elif spec is not None and base.get("home") is not None:
        doc["home"] = kept([spec.home_m])[0]
    if data.refill is not None:
        doc["vehicle"] = {**doc.get("vehicle", {}), "refill_point": out([data.refill])[0]}
    return _ordered(doc)


def _one_field(data: FarmData) -> list[LonLat]:
    if not data.fields:
        raise data.error("field", f"no field polygon: {data.field_hint}")
    if len(data.fields) > 1:
        names = ", ".join(repr(n) for n, _ in data.fields[:4])
        raise data.error("field", f"{len(data.fields)} field polygons ({names}): keep one")
    return _open(data.fields[0][1])


def _open(ring: list[Any]) -> list[LonLat]:
    """A ring without its closing point (a mission's polygons are written open)."""
    pts = [(float(p[0]), float(p[1])) for p in ring]
    return pts[:-1] if len(pts) > 1 and pts[0] == pts[-1] else pts


def _raw(like: Path) -> dict[str, Any]:
    try:
        doc, _ = load_yaml(like.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, SourceError) as exc:  # load_mission read it first
        raise MissionError.one(like, "--like", f"not readable ({exc})") from exc
    if not isinstance(doc, dict):
        raise MissionError.one(like, "--like", "not a mission")
    return dict(doc)


def _defaults(data: FarmData) -> dict[str, Any]:
    """A mission's other keys when no like mission is given: what to check before flying."""
    lon, lat = _one_field(data)[0]
    return {
        "name": data.source.stem[:80] or "imported",
        "description": f"Imported from {data.source.name}: check the vehicle and spray "
        "settings, and the origin's altitude, before planning.",
        "origin": {"lat_deg": round(lat, 7), "lon_deg": round(lon, 7), "alt_amsl_m": 0.0},
        "coordinates": "geodetic",
        "vehicle": {"spray_radius_m": 3.0},
    }


#: The order keys are written in (the README's), the rest after.
_ORDER = (
    "name", "description", "origin", "coordinates", "field", "obstacles", "no_spray_zones",
    "home", "vehicle", "spray", "planning", "flight", "infected_points",
)  # fmt: skip


def _ordered(doc: dict[str, Any]) -> dict[str, Any]:
    first = {k: doc[k] for k in _ORDER if k in doc}
    return {**first, **{k: v for k, v in doc.items() if k not in first}}
