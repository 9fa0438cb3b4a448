"""mission.plan (QGroundControl) and mission.waypoints (QGC WPL 110) for mission mode.

Both carry the items of :mod:`sprayplan.mission_items`; the .plan also carries the field
as an inclusion geofence and each obstacle as an exclusion fence. Formats as QGC and
MAVSDK read them (see the vehicle facts): .plan params are [p1..p4, lat, lon, alt] with
null for unused; WPL lines are 12 TAB-separated fields with line 0 the home position, LF
line endings and ``nan`` in unused slots.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry.polygon import orient

from sprayplan.coverage import CoveragePlan
from sprayplan.io import write_json_atomic, write_text_atomic
from sprayplan.mission_items import FRAME_GLOBAL, NAV_WAYPOINT, MissionPlan

FIRMWARE = {"px4": 12, "ardupilot": 3}
VEHICLE_MULTIROTOR = 2


def _num(x: float) -> float | None:
    return None if math.isnan(x) else round(float(x), 9)


def qgc_plan(plan: CoveragePlan, mission: MissionPlan) -> dict[str, Any]:
    spec = plan.spec
    items = []
    for k, it in enumerate(mission.items):
        pos = [round(it.lat_deg, 9), round(it.lon_deg, 9), round(it.alt_m, 3)]
        items.append(
            {
                "type": "SimpleItem",
                "command": it.command,
                "frame": it.frame,
                "params": [*(_num(p) for p in it.params), *(pos if it.is_nav else [0, 0, 0])],
                "autoContinue": True,
                "doJumpId": k + 1,
                "AMSLAltAboveTerrain": None,
                "Altitude": round(it.alt_m, 3),
                "AltitudeMode": 1,
            }
        )

    def latlon(poly_xy: np.ndarray) -> list[list[float]]:
        ll = spec.frame.to_geodetic(poly_xy)
        return [[round(float(lat), 9), round(float(lon), 9)] for lon, lat in ll]

    fences = [
        {
            "inclusion": True,
            "version": 1,
            "polygon": latlon(np.asarray(orient(spec.field, 1.0).exterior.coords)[:-1]),
        }
    ]
    fences += [
        {
            "inclusion": False,
            "version": 1,
            "polygon": latlon(np.asarray(orient(a.polygon, 1.0).exterior.coords)[:-1]),
        }
        for a in spec.obstacles
    ]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE[mission.autopilot],
            "vehicleType": VEHICLE_MULTIROTOR,
            "globalPlanAltitudeMode": 1,
            "cruiseSpeed": spec.vehicle.max_speed_m_s,
            "hoverSpeed": spec.vehicle.spray_speed_m_s,
            "plannedHomePosition": [
                round(mission.home_lat_deg, 9),
                round(mission.home_lon_deg, 9),
                round(mission.home_alt_amsl_m, 3),
            ],
            "items": items,
        },
        "geoFence": {"version": 2, "polygons": fences, "circles": []},
        "rallyPoints": {"version": 2, "points": []},
    }


def _wpl_value(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.8f}".rstrip("0").rstrip(".") or "0"


def wpl_text(mission: MissionPlan) -> str:
    home = "\t".join(
        [
            "0",
            "1",
            str(FRAME_GLOBAL),
            str(NAV_WAYPOINT),
            "0",
            "0",
            "0",
            "0",
            f"{mission.home_lat_deg:.9f}",
            f"{mission.home_lon_deg:.9f}",
            f"{mission.home_alt_amsl_m:.3f}",
            "1",
        ]
    )
    lines = ["QGC WPL 110", home]
    for k, it in enumerate(mission.items, start=1):
        pos = (
            [f"{it.lat_deg:.9f}", f"{it.lon_deg:.9f}", f"{it.alt_m:.3f}"]
            if it.is_nav
            else ["0", "0", "0"]
        )
        fields = [
            str(k),
            "0",
            str(it.frame),
            str(it.command),
            *(_wpl_value(p) for p in it.params),
            *pos,
            "1",
        ]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def write_mission_files(plan: CoveragePlan, mission: MissionPlan, out: Path) -> None:
    write_json_atomic(out / "mission.plan", qgc_plan(plan, mission))
    write_text_atomic(out / "mission.waypoints", wpl_text(mission))
