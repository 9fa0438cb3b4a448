"""Shapefiles and GeoPackages (QGIS) into :class:`~sprayplan.mission.farm.FarmData`, with
pyogrio (GDAL).

Either one layer per kind, told by the layer's name (``field``, ``obstacles``,
``no_spray_zones``, ``infected_points``, ``home``...; :func:`kind_of`), or any layer whose
features carry a ``kind`` attribute. A feature's ``name`` attribute names it, a zone's
``buffer_m`` is its buffer. Any coordinate reference system the file declares is
converted to WGS84; one without any is refused (sprayplan cannot guess where it is).
A shapefile is one layer (one kind of geometry): a folder of them, a layer each named by
its file, is read whole.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from sprayplan.mission.farm import FarmData, kind_for

#: The most features read from one file: a field is a few dozen shapes and points.
MAX_FEATURES = 1_000_000


def read_ogr(path: Path) -> FarmData:
    """The layers of a .shp or .gpkg, or of every .shp in a folder (a layer each, named by
    its file), as the module docstring says."""
    import pyogrio

    data = FarmData(path)
    files = sorted(path.glob("*.shp")) if path.is_dir() else [path]
    if not files:
        raise data.error("folder", "no .shp in the folder: give a .shp, .gpkg or a folder of .shp")
    for file in files:
        try:
            layers = [str(name) for name, _ in pyogrio.list_layers(file)]
        except Exception as exc:  # GDAL's errors for a file it cannot open: one line
            raise data.error(file.name, f"not readable ({_first_line(exc)})") from exc
        if not layers:
            raise data.error(file.name, "no layer in the file")
        for layer in layers:
            _read_layer(file, layer, data)
    return data


def _first_line(exc: BaseException) -> str:
    """GDAL's message, its first sentence (the rest is advice for programmers)."""
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0].split(";")[0][:200]


def _read_layer(path: Path, layer: str, data: FarmData) -> None:
    from pyogrio import raw

    where = f"layer {layer!r}"
    try:
        meta, _, geometry, values = raw.read(path, layer=layer, max_features=MAX_FEATURES)
    except Exception as exc:
        raise data.error(where, f"not readable ({_first_line(exc)})") from exc
    fields = [str(f) for f in meta.get("fields", [])]
    column = {f.lower(): k for k, f in enumerate(fields)}
    to_wgs84 = _to_wgs84(meta.get("crs"), data, where)
    for n, wkb in enumerate(geometry if geometry is not None else []):
        at = f"{where}, feature {n + 1}"
        attrs = {name: _value(values[k][n]) for name, k in column.items()}
        name = str(attrs.get("name") or "")
        given = attrs.get("kind")
        if wkb is None:
            raise data.error(at, "a feature without a geometry")
        try:
            shape = shapely.from_wkb(wkb)
        except shapely.errors.GEOSException as exc:
            raise data.error(at, f"a broken geometry ({_first_line(exc)})") from exc
        buffer_m = _buffer(attrs.get("buffer_m"), data, at)
        for part in shapely.get_parts(shape):
            kind = kind_for(isinstance(part, shapely.Point), given, layer, name)
            if isinstance(part, shapely.Point):
                lon, lat = to_wgs84(np.array([[part.x, part.y]]))[0]
                data.add_point(kind, name, (float(lon), float(lat)), at)
            elif isinstance(part, shapely.Polygon):
                ring = [(float(x), float(y)) for x, y in to_wgs84(np.asarray(part.exterior.coords))]
                data.add_polygon(kind, name, ring, at, buffer_m)
            else:
                raise data.error(at, f"a {part.geom_type}: sprayplan reads polygons and points")


def _value(v: Any) -> Any:
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, float) and np.isnan(v):
        return None
    return v.item() if hasattr(v, "item") else v


def _buffer(value: Any, data: FarmData, where: str) -> float | None:
    if value is None or value == "":
        return None
    try:
        metres = float(value)
    except (TypeError, ValueError) as exc:
        raise data.error(where, f"buffer_m {value!r} is not a number of metres") from exc
    if not 0.0 <= metres <= 1000.0:
        raise data.error(where, f"buffer_m {metres:g} is not between 0 and 1000 m")
    return metres


def _to_wgs84(crs: Any, data: FarmData, where: str) -> Any:
    """(N, 2) x, y in the layer's CRS -> (N, 2) lon, lat."""
    if not crs:
        raise data.error(where, "no coordinate reference system: save it with one (EPSG:4326)")
    try:
        source = CRS.from_user_input(crs)
    except CRSError as exc:
        raise data.error(where, f"an unknown coordinate reference system ({crs})") from exc
    if source.equals(CRS.from_epsg(4326), ignore_axis_order=True):
        return lambda xy: np.asarray(xy, dtype=np.float64)
    transformer = Transformer.from_crs(source, CRS.from_epsg(4326), always_xy=True)

    def convert(xy: Any) -> Any:
        pts = np.asarray(xy, dtype=np.float64)
        lon, lat = transformer.transform(pts[:, 0], pts[:, 1])
        return np.column_stack([lon, lat])

    return convert
