"""The layers of the map page (:mod:`sprayplan.output.map_page`) from what sprayplan wrote.

A plan's layers come from its ``plan.geojson`` (every feature has a ``kind``), so the page
of a plan folder needs no re-planning and shows exactly what was written. A flight's come
from its log folders (``flight``, ``flight-2``, ...): the track the vehicle reported
(:func:`sprayplan.output.flown_track.flown_track`) and the as-applied footprint
(``applied.geojson``), drawn over the plan's own footprint (its spraying trajectory swept
by ``spray_radius_m``, as the as-flown score sweeps it); a dry run's also the simulator's
truth (``asflown.geojson``: the true track and the ground the spray really reached).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString

from sprayplan.geometry.frame import LocalFrame
from sprayplan.output.flown_track import flown_track
from sprayplan.output.geojson import feature, polygon_geometry
from sprayplan.output.map_page import MapLayer
from sprayplan.rounding import DEGREE_DECIMALS, xy

Feature = dict[str, Any]

#: A flown track is drawn simplified within this (m): a flight logs ten fixes a second.
TRACK_TOLERANCE_M = 0.05

_POLYGON = {"weight": 1.5, "fillOpacity": 0.25}


def _kind(kind: str, **props: Any) -> Callable[[Feature], bool]:
    def chosen(f: Feature) -> bool:
        p = f["properties"]
        return bool(p.get("kind") == kind and all(p.get(k) == v for k, v in props.items()))

    return chosen


_Spec = tuple[str, Callable[[Feature], bool], dict[str, Any], tuple[str, ...], bool]
#: The plan's layers, in drawing order: name, which features, style, tooltip, shown.
_PLAN_LAYERS: tuple[_Spec, ...] = (
    ("Field", _kind("field"), {"color": "#2e7d32", "weight": 2.5, "fill": False}, (), True),
    (
        "Autopilot fence",
        _kind("fence"),
        {"color": "#6a1b9a", "weight": 1.5, "dashArray": "6 4", "fill": False},
        ("fence", "name", "grown_m"),
        False,
    ),
    ("Regions", _kind("region"), {"color": "#f9a825", **_POLYGON, "fillOpacity": 0.08},
     ("cluster", "points"), False),
    ("Target", _kind("target"), {"color": "#c62828", "weight": 1, "fillColor": "#ef5350",
     "fillOpacity": 0.2}, (), True),
    ("Pieces", _kind("piece"), {"color": "#ff6f00", "weight": 1.5, "fill": False},
     ("index", "strips"), True),
    ("Unsprayable", _kind("unsprayable"), {"color": "#424242", "fillColor": "#9e9e9e",
     **_POLYGON, "fillOpacity": 0.5}, ("reason", "area_m2"), True),
    ("Obstacle clearance", _kind("clearance"), {"color": "#8d6e63", "weight": 1,
     "dashArray": "3 3", "fillOpacity": 0.08}, ("name", "m"), True),
    ("Obstacles", _kind("obstacle"), {"color": "#4e342e", "fillColor": "#6d4c41", **_POLYGON,
     "fillOpacity": 0.7}, ("name",), True),
    ("No-spray buffers", _kind("no_spray_buffer"), {"color": "#1565c0", "weight": 1,
     "dashArray": "3 3", "fillOpacity": 0.08}, ("name", "m"), True),
    ("No-spray zones", _kind("no_spray"), {"color": "#0d47a1", "fillColor": "#42a5f5",
     **_POLYGON, "fillOpacity": 0.5}, ("name", "buffer_m"), True),
    ("Strips", _kind("leg", leg_kind="SPRAY"), {"color": "#1b5e20", "weight": 2},
     ("strip", "index", "piece", "length_m"), False),
    ("Transits", _kind("leg", leg_kind="TRANSIT"), {"color": "#616161", "weight": 1.5,
     "dashArray": "2 4"}, ("index", "length_m"), False),
)  # fmt: skip

_TRAJECTORY_TIP = ("sortie", "leg", "piece", "speed_m_s", "spray", "start_s")
#: The as-applied footprint, on the map page and on the printable record.
APPLIED_STYLE = {"color": "#e65100", "weight": 0.5, "fillColor": "#ff9800", "fillOpacity": 0.45}


def _layer(spec: _Spec, feats: list[Feature]) -> MapLayer:
    name, chosen, style, tooltip, shown = spec
    return MapLayer(
        name, [f for f in feats if chosen(f)], style, tooltip, shown, fit=name == "Field"
    )


def area_layers(feats: list[Feature], names: Sequence[str]) -> list[MapLayer]:
    """The plan's layers called ``names`` (as :func:`plan_layers` draws them), of ``feats``."""
    return [_layer(spec, feats) for spec in _PLAN_LAYERS if spec[0] in names]


def plan_layers(
    geojson: dict[str, Any], frame: LocalFrame, spray_radius_m: float
) -> list[MapLayer]:
    """The plan's layers (see the module docstring) from its plan.geojson."""
    feats: list[Feature] = geojson["features"]
    layers = [_layer(spec, feats) for spec in _PLAN_LAYERS]
    trajectory = [f for f in feats if f["properties"].get("kind") == "trajectory"]
    sprayed = planned_footprint(trajectory, frame, spray_radius_m)
    layers.append(
        MapLayer(
            "Planned spray footprint",
            [sprayed] if sprayed is not None else [],
            {"color": "#558b2f", "weight": 0.5, "fillColor": "#9ccc65", "fillOpacity": 0.35},
            shown=False,
            legend=f"(trajectory swept by {spray_radius_m:g} m)",
        )
    )
    layers.append(
        MapLayer(
            "Trajectory",
            trajectory,
            {"color": "#1565c0", "weight": 3},
            _TRAJECTORY_TIP,
            by_speed=True,
            fit=True,
        )
    )
    if any(f["properties"].get("sortie") for f in trajectory):
        layers.append(
            MapLayer(
                "Sorties",
                trajectory,
                {"color": "#1b9e77", "weight": 3},
                _TRAJECTORY_TIP,
                shown=False,
                by_sortie=True,
                legend="(a colour each)",
            )
        )
    points = {"radius": 7, "weight": 2, "fillOpacity": 0.9}
    layers.append(
        MapLayer(
            "Home",
            [f for f in feats if f["properties"].get("kind") == "home"],
            {"color": "#0d47a1", "fillColor": "#ffffff", **points},
            fit=True,
        )
    )
    refill = [f for f in feats if f["properties"].get("kind") == "refill_point"]
    if refill:
        layers.append(
            MapLayer(
                "Refill point",
                refill,
                {"color": "#0d47a1", "fillColor": "#ffb300", **points},
                fit=True,
            )
        )
    return layers


def planned_footprint(
    trajectory: list[Feature], frame: LocalFrame, spray_radius_m: float
) -> Feature | None:
    """The trajectory's spraying pieces swept by ``spray_radius_m``, one feature."""
    lines = [
        LineString(frame.to_local(f["geometry"]["coordinates"]))
        for f in trajectory
        if f["properties"].get("spray")
    ]
    if not lines:
        return None
    swept = shapely.union_all([line.buffer(spray_radius_m, quad_segs=4) for line in lines])
    return feature(polygon_geometry(frame, swept.simplify(0.02)), kind="planned_footprint")


def truth_layers(asflown: dict[str, Any]) -> list[MapLayer]:
    """A dry run's simulator truth (``asflown.geojson``): the true footprint and track."""
    feats = asflown["features"]
    return [
        MapLayer(
            "Sprayed (simulator's truth)",
            [f for f in feats if f["properties"].get("kind") == "true_footprint"],
            {"color": "#6a1b9a", "weight": 1, "fillColor": "#ce93d8", "fillOpacity": 0.35},
            shown=False,
        ),
        MapLayer(
            "Flown track (simulator's truth)",
            [f for f in feats if f["properties"].get("kind") == "true_track"],
            {"color": "#6a1b9a", "weight": 1.5, "dashArray": "4 3"},
            ("flight",),
            shown=False,
        ),
    ]


def flight_layers(folders: Sequence[Path], frame: LocalFrame) -> list[MapLayer]:
    """The flights logged in ``folders`` (in order): the track each flew and the as-applied
    footprint (none without a flight)."""
    if not folders:
        return []
    tracks: list[Feature] = []
    applied: list[Feature] = []
    for folder in folders:
        track = (
            flown_track(folder / "telemetry.csv") if (folder / "telemetry.csv").is_file() else None
        )
        if track is not None and len(track) >= 2:
            line = LineString(track[:, [2, 1]]).simplify(TRACK_TOLERANCE_M)
            coords = xy(frame.to_geodetic(np.asarray(line.coords)), DEGREE_DECIMALS)
            tracks.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "LineString", "coordinates": coords},
                    "properties": {"kind": "flown_track", "flight": folder.name},
                }
            )
        record = folder / "applied.geojson"
        if record.is_file():
            for f in json.loads(record.read_text())["features"]:
                applied.append({**f, "properties": {**f["properties"], "flight": folder.name}})
    return [
        MapLayer(
            "Sprayed (as applied)",
            applied,
            APPLIED_STYLE,
            ("flight", "sortie", "run", "leg", "dose_l_ha", "liquid_l", "area_m2", "started_local"),
        ),
        MapLayer(
            "Flown track",
            tracks,
            {"color": "#212121", "weight": 1.5, "opacity": 0.9},
            ("flight",),
        ),
    ]
