"""``sprayplan import``: the shipped missions drawn as the tools farms use would draw them
(KML, KMZ, shapefiles, GeoPackage, QGroundControl .plan; written here with the libraries,
not by sprayplan) come back as missions that plan to a byte-identical plan.json."""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

from sprayplan.cli import main
from sprayplan.mission import MissionSpec, load_mission
from tests.conftest import MISSIONS

#: The shipped missions whose geometry is written exactly as typed (geojson.yaml's field
#: comes from a GeoJSON in degrees inside a local mission: back as local metres it is the
#: same to 1e-8 m, not bit for bit, so it is not among them).
ROUND_TRIP = ("demo", "nospray", "concave", "geodetic")

LonLat = list[tuple[float, float]]


def shapes(spec: MissionSpec) -> dict[str, Any]:
    """The mission's geometry in WGS84: what a farm's tool would hold."""

    def ll(points: Any) -> LonLat:
        return [(float(a), float(b)) for a, b in spec.frame.to_geodetic(np.asarray(points))]

    def ring(polygon: shapely.Polygon) -> LonLat:
        return ll(list(polygon.exterior.coords))

    return {
        "field": ring(spec.field),
        "obstacles": [(a.name, ring(a.polygon)) for a in spec.obstacles],
        "zones": [(z.name, ring(z.polygon), z.buffer_m) for z in spec.no_spray_zones],
        "points": ll(spec.infected_points_m),
        "home": ll([spec.home_m])[0],
    }


def write_kml(geo: dict[str, Any], path: Path) -> Path:
    """Google Earth's way: a folder per kind, a zone's buffer as ExtendedData."""
    import pygeoif.geometry as g
    from fastkml import Document, Folder, Placemark, kml
    from fastkml.data import Data, ExtendedData

    doc = Document(name="farm")
    field = Folder(name="Field")
    field.append(Placemark(name="north paddock", geometry=g.Polygon(geo["field"])))
    obstacles = Folder(name="Obstacles")
    for name, ring in geo["obstacles"]:
        obstacles.append(Placemark(name=name, geometry=g.Polygon(ring)))
    zones = Folder(name="No-spray")
    for name, ring, buffer_m in geo["zones"]:
        extended = ExtendedData(elements=[Data(name="buffer_m", value=repr(buffer_m))])
        zones.append(Placemark(name=name, geometry=g.Polygon(ring), extended_data=extended))
    points = Folder(name="Infected plants")
    for k, (lon, lat) in enumerate(geo["points"]):
        points.append(Placemark(name=f"p{k}", geometry=g.Point(lon, lat)))
    for folder in (field, obstacles, zones, points):
        doc.append(folder)
    doc.append(Placemark(name="Home", geometry=g.Point(*geo["home"])))
    root = kml.KML()
    root.append(doc)
    path.write_text(root.to_string(prettyprint=True))
    return path


def write_kmz(geo: dict[str, Any], path: Path) -> Path:
    kml_file = write_kml(geo, path.with_suffix(".kml"))
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(kml_file, "doc.kml")
    kml_file.unlink()
    return path


def _ogr_layer(path: Path, layer: str, rows: list[dict[str, Any]], driver: str) -> None:
    """One layer of ``rows`` (each a ``geometry`` and attributes) with pyogrio."""
    from pyogrio import raw

    names = [k for k in rows[0] if k != "geometry"]
    geometry = np.array([shapely.to_wkb(r["geometry"]) for r in rows], dtype=object)
    values = [np.array([r[k] for r in rows]) for k in names]
    kind = rows[0]["geometry"].geom_type
    append = driver == "GPKG" and path.exists()
    raw.write(path, geometry, values, names, layer=layer, driver=driver, geometry_type=kind,
              crs="EPSG:4326", append=append)  # fmt: skip


def _layers(geo: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    """QGIS's way: a layer per kind, named by it."""
    out = {
        "field": [{"geometry": shapely.Polygon(geo["field"]), "name": "paddock"}],
        "obstacles": [{"geometry": shapely.Polygon(r), "name": n} for n, r in geo["obstacles"]],
        "no_spray_zones": [
            {"geometry": shapely.Polygon(r), "name": n, "buffer_m": b} for n, r, b in geo["zones"]
        ],
        "infected_points": [{"geometry": shapely.Point(p), "name": ""} for p in geo["points"]],
        "home": [{"geometry": shapely.Point(geo["home"]), "name": "home"}],
    }
    return {k: v for k, v in out.items() if v}


def write_gpkg(geo: dict[str, Any], path: Path) -> Path:
    for layer, rows in _layers(geo).items():
        _ogr_layer(path, layer, rows, "GPKG")
    return path


def write_gpkg_by_kind(geo: dict[str, Any], path: Path) -> Path:
    """One layer of every shape, each with a ``kind`` attribute (QGIS's other way)."""
    from pyogrio import raw

    kinds = {"field": "field", "obstacles": "obstacle", "no_spray_zones": "no-spray",
             "infected_points": "infected", "home": "home"}  # fmt: skip
    rows = [
        {**row, "kind": kinds[layer], "buffer_m": row.get("buffer_m", 0.0)}
        for layer, layer_rows in _layers(geo).items()
        for row in layer_rows
    ]
    geometry = np.array([shapely.to_wkb(r["geometry"]) for r in rows], dtype=object)
    names = ["name", "kind", "buffer_m"]
    values = [np.array([r[k] for r in rows]) for k in names]
    raw.write(path, geometry, values, names, layer="farm", driver="GPKG", geometry_type="Unknown",
              crs="EPSG:4326")  # fmt: skip
    return path


def write_shapefiles(geo: dict[str, Any], path: Path) -> Path:
    """A folder of shapefiles, one per kind (a shapefile holds one kind of geometry)."""
    path.mkdir()
    for layer, rows in _layers(geo).items():
        _ogr_layer(path / f"{layer}.shp", layer, rows, "ESRI Shapefile")
    return path


def write_qgc(geo: dict[str, Any], path: Path) -> Path:
    """QGroundControl's way: a survey over the field, the obstacles as exclusion fences."""

    def latlon(ring: LonLat) -> list[list[float]]:
        return [[lat, lon] for lon, lat in ring[:-1]]

    plan = {
        "fileType": "Plan",
        "groundStation": "QGroundControl",
        "version": 1,
        "mission": {
            "version": 2,
            "firmwareType": 12,
            "vehicleType": 2,
            "cruiseSpeed": 15,
            "hoverSpeed": 5,
            "plannedHomePosition": [geo["home"][1], geo["home"][0], 0],
            "items": [
                {
                    "type": "ComplexItem",
                    "complexItemType": "survey",
                    "version": 5,
                    "polygon": latlon(geo["field"]),
                }
            ],
        },
        "geoFence": {
            "version": 2,
            "circles": [],
            "polygons": [
                {"inclusion": False, "polygon": latlon(r), "version": 1}
                for _, r in geo["obstacles"]
            ],
        },
        "rallyPoints": {"version": 2, "points": []},
    }
    path.write_text(json.dumps(plan, indent=2))
    return path


WRITERS: dict[str, tuple[str, Callable[[dict[str, Any], Path], Path]]] = {
    "kml": (".kml", write_kml),
    "kmz": (".kmz", write_kmz),
    "shapefile": ("", write_shapefiles),
    "gpkg": (".gpkg", write_gpkg),
    "gpkg-kind": (".gpkg", write_gpkg_by_kind),
    "qgc": (".plan", write_qgc),
}


#: The round trips the fast tier makes; the slow tier makes the demo's in every format
#: and each other mission's in one (a format each: what differs is the reader).
FAST_ROUND_TRIPS = {("demo", "kml")}
SLOW_ROUND_TRIPS = {
    *(("demo", fmt) for fmt in ("kmz", "shapefile", "gpkg", "gpkg-kind", "qgc")),
    ("nospray", "kmz"),
    ("concave", "gpkg"),
    ("geodetic", "qgc"),
}


@pytest.mark.parametrize(
    ("name", "fmt"),
    [
        pytest.param(
            name,
            fmt,
            id=f"{name}-{fmt}",
            marks=() if (name, fmt) in FAST_ROUND_TRIPS else pytest.mark.slow,
        )
        for name in ROUND_TRIP
        for fmt in WRITERS
        if (name, fmt) in FAST_ROUND_TRIPS | SLOW_ROUND_TRIPS
    ],
)
def test_a_shipped_mission_round_trips_through_a_farm_file_to_the_same_plan(
    tmp_path: Path, name: str, fmt: str
) -> None:
    original = MISSIONS / f"{name}.yaml"
    spec = load_mission(original)
    suffix, write = WRITERS[fmt]
    farm = write(shapes(spec), tmp_path / f"farm{suffix}")
    imported = tmp_path / "imported" / original.name  # plan.json names its mission file
    imported.parent.mkdir()
    args = ["import", str(farm), "--out", str(imported), "--like", str(original)]
    assert main(args) == 0
    for mission, out in ((original, tmp_path / "a"), (imported, tmp_path / "b")):
        assert main(["plan", str(mission), "--out", str(out), "--no-plot"]) == 0
    assert (tmp_path / "b" / "plan.json").read_bytes() == (
        tmp_path / "a" / "plan.json"
    ).read_bytes()


def test_a_kml_without_a_like_mission_is_a_geodetic_mission_to_edit(tmp_path: Path) -> None:
    """Without ``--like``: the geometry in degrees about an origin at the field's corner,
    a note to check the vehicle, and it validates."""
    spec = load_mission(MISSIONS / "demo.yaml")
    farm = write_kml(shapes(spec), tmp_path / "farm.kml")
    out = tmp_path / "farm.yaml"
    assert main(["import", str(farm), "--out", str(out)]) == 0
    imported = load_mission(out)
    assert imported.coordinates == "geodetic" and "check the vehicle" in imported.description
    assert len(imported.obstacles) == len(spec.obstacles)
    assert len(imported.infected_points_m) == len(spec.infected_points_m)
    assert imported.field.area == pytest.approx(spec.field.area, rel=1e-6)
