"""KML and KMZ (Google Earth) into :class:`~sprayplan.mission.farm.FarmData`, with fastkml.

Every Placemark is read, in folders at any depth: polygons are the field, obstacles and
no-spray zones, points the infected plants (and a home or refill point by name), each
kind told by an ExtendedData ``kind``, else its nearest folder's name, else its own
(:func:`kind_of`); a zone's ``buffer_m`` is ExtendedData too. MultiGeometry is read
part by part. A KMZ is the zip Google Earth writes: its first ``.kml`` entry is read.

Hostile files: a document type (where XML entities live) is refused before parsing, and
so is anything over :data:`MAX_BYTES` (a KMZ entry by its stated size, before unzipping).
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Any

from sprayplan.mission.farm import FarmData, LonLat, kind_for

#: The largest KML read (bytes): a field drawn by hand is a few kB, a GPS-traced one 1 MB.
MAX_BYTES = 50_000_000


def read_kml(path: Path) -> FarmData:
    """The placemarks of a .kml or .kmz file (see the module docstring)."""
    data = FarmData(path)
    text = _kml_bytes(path, data)
    head = text[:4096].lower()
    if b"<!doctype" in head or b"<!entity" in text.lower():
        raise data.error(
            "kml", "a KML with a document type or entities is refused; export it again"
        )
    from fastkml import kml

    try:
        document = kml.KML.parse(io.BytesIO(text), strict=False)  # real files stray
    except Exception as exc:  # lxml's and fastkml's many parse errors: one line
        raise data.error("kml", f"not readable KML ({_first_line(exc)}); export it again") from exc
    _walk(document, None, data, [0])
    return data


def _kml_bytes(path: Path, data: FarmData) -> bytes:
    try:
        if path.suffix.lower() == ".kmz" or zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as archive:
                entries = [i for i in archive.infolist() if i.filename.lower().endswith(".kml")]
                if not entries:
                    raise data.error(
                        "kmz", "no .kml inside the KMZ; export it again from Google Earth"
                    )
                if entries[0].file_size > MAX_BYTES:
                    raise data.error("kmz", f"its KML is over {MAX_BYTES // 1_000_000} MB")
                return archive.read(entries[0])
        if path.stat().st_size > MAX_BYTES:
            raise data.error("kml", f"over {MAX_BYTES // 1_000_000} MB: not a field's KML")
        return path.read_bytes()
    except (OSError, zipfile.BadZipFile, zipfile.LargeZipFile, RuntimeError) as exc:
        raise data.error("kml", f"not readable ({_first_line(exc)})") from exc


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]


def _walk(container: Any, folder: str | None, data: FarmData, count: list[int]) -> None:
    for feature in getattr(container, "features", None) or []:
        name = str(getattr(feature, "name", None) or "")
        geometry = getattr(feature, "geometry", None)
        if geometry is None and getattr(feature, "features", None) is not None:
            # a folder names what it holds; the document (the file's own name) does not
            inner = name if type(feature).__name__ == "Folder" else None
            _walk(feature, inner or folder, data, count)
            continue
        if geometry is None:
            continue
        count[0] += 1
        where = f"placemark {count[0]}" + (f" {name!r}" if name else "")
        extended = _extended(feature)
        buffer_m = _number(extended.get("buffer_m"), data, where)
        for part in _parts(geometry):
            kind = kind_for(type(part).__name__ == "Point", extended.get("kind"), folder, name)
            _add(part, kind, name, where, buffer_m, data)


def _parts(geometry: Any) -> list[Any]:
    geoms = getattr(geometry, "geoms", None)
    return list(geoms) if geoms is not None else [geometry]


def _add(
    part: Any, kind: str | None, name: str, where: str, buffer_m: float | None, data: FarmData
) -> None:
    kind_name = type(part).__name__
    if kind_name == "Point":
        data.add_point(kind, name, (float(part.x), float(part.y)), where)
    elif kind_name == "Polygon":
        ring: list[LonLat] = [(float(c[0]), float(c[1])) for c in part.exterior.coords]
        data.add_polygon(kind, name, ring, where, buffer_m)
    else:
        raise data.error(where, f"a {kind_name}: sprayplan reads polygons and points")


def _extended(feature: Any) -> dict[str, str]:
    """The placemark's ExtendedData as name -> value."""
    extended = getattr(feature, "extended_data", None)
    out: dict[str, str] = {}
    for element in getattr(extended, "elements", None) or []:
        name = getattr(element, "name", None)
        if name:
            out[str(name)] = str(getattr(element, "value", "") or "")
    return out


def _number(text: str | None, data: FarmData, where: str) -> float | None:
    if text is None or text == "":
        return None
    try:
        value = float(text)
    except ValueError as exc:
        raise data.error(where, f"buffer_m {text!r} is not a number of metres") from exc
    if not 0.0 <= value <= 1000.0:
        raise data.error(where, f"buffer_m {value:g} is not between 0 and 1000 m")
    return value
