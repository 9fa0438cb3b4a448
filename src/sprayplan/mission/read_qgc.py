"""A QGroundControl ``.plan`` into :class:`~sprayplan.mission.farm.FarmData`.

QGroundControl's plan file (JSON, ``fileType: Plan``) draws a field two ways: a survey
(a ``ComplexItem`` of ``complexItemType: survey`` and its ``polygon``) and a geofence
(``geoFence.polygons``, each ``inclusion`` or not). The field is the survey's polygon, or
without a survey the inclusion fence; every exclusion fence is an obstacle; the
``plannedHomePosition`` is home. Coordinates are [latitude, longitude] there. A plan file
has no infected points and no no-spray zones: ``sprayplan import --like MISSION`` takes
them from a mission.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from sprayplan.mission.farm import FarmData, LonLat

#: The largest plan file read (bytes).
MAX_BYTES = 20_000_000


def read_qgc(path: Path) -> FarmData:
    """The field, obstacles and home of a QGroundControl .plan (see the module docstring)."""
    data = FarmData(path, field_hint="draw a survey or an inclusion fence over it in QGC")
    try:
        if path.stat().st_size > MAX_BYTES:
            raise data.error("plan", f"over {MAX_BYTES // 1_000_000} MB: not a field's plan")
        doc = json.loads(path.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise data.error("plan", f"not readable JSON ({exc}); save it again from QGC") from exc
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise data.error("fileType", "not a QGroundControl plan (fileType: Plan)")
    mission = _dict(doc.get("mission"), data, "mission")
    surveys = [
        item
        for item in _list(mission.get("items", []), data, "mission.items")
        if isinstance(item, dict) and item.get("complexItemType") == "survey"
    ]
    for k, survey in enumerate(surveys):
        ring = _ring(survey.get("polygon"), data, f"mission.items survey {k + 1}.polygon")
        data.add_polygon("field", f"survey {k + 1}", ring, "survey")
    fence = _dict(doc.get("geoFence", {}), data, "geoFence")
    for k, zone in enumerate(_list(fence.get("polygons", []), data, "geoFence.polygons")):
        where = f"geoFence.polygons[{k}]"
        zone = _dict(zone, data, where)
        ring = _ring(zone.get("polygon"), data, f"{where}.polygon")
        if not zone.get("inclusion", True):
            data.add_polygon("obstacle", "", ring, where)  # a fence has no name
        elif not surveys:
            data.add_polygon("field", "inclusion fence", ring, where)
    home = mission.get("plannedHomePosition")
    if home is not None:
        data.home = _lonlat(home, data, "mission.plannedHomePosition")
    return data


def _dict(value: Any, data: FarmData, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise data.error(where, "expected an object; save the plan again from QGC")
    return value


def _list(value: Any, data: FarmData, where: str) -> list[Any]:
    if not isinstance(value, list):
        raise data.error(where, "expected a list; save the plan again from QGC")
    return value


def _lonlat(value: Any, data: FarmData, where: str) -> LonLat:
    """[lat, lon, ...] -> (lon, lat), checked."""
    ok = isinstance(value, list) and len(value) >= 2
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value[:2])
    if not ok or not (-90.0 <= value[0] <= 90.0 and -180.0 <= value[1] <= 180.0):
        raise data.error(where, f"not a [latitude, longitude] ({str(value)[:60]})")
    return (float(value[1]), float(value[0]))


def _ring(value: Any, data: FarmData, where: str) -> list[LonLat]:
    points = _list(value, data, where)
    if len(points) < 3:
        raise data.error(where, "a polygon of fewer than 3 points")
    return [_lonlat(p, data, f"{where}[{k}]") for k, p in enumerate(points)]
