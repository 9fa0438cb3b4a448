"""mission.plan (QGroundControl) and mission.waypoints (QGC WPL 110) for mission mode.

Both carry the items of :mod:`sprayplan.flight.mavlink_items`; the .plan also carries the field
as an inclusion geofence and each obstacle as an exclusion fence. Formats as QGC and
MAVSDK read them (see the vehicle facts): .plan params are [p1..p4, lat, lon, alt] with
null for unused; WPL lines are 12 TAB-separated fields with line 0 the home position, LF
line endings and ``nan`` in unused slots.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from shapely.geometry.polygon import orient

from sprayplan.flight.mavlink_ids import FRAME_GLOBAL, NAV_WAYPOINT
from sprayplan.flight.mavlink_items import MissionPlan
from sprayplan.mission.model import MissionSpec
from sprayplan.rounding import param, param_text

FIRMWARE = {"px4": 12, "ardupilot": 3}
VEHICLE_MULTIROTOR = 2


def qgc_plan(spec: MissionSpec, mission: MissionPlan) -> dict[str, Any]:
    items = []
    for k, it in enumerate(mission.items):
        pos = [round(it.lat_deg, 9), round(it.lon_deg, 9), round(it.alt_m, 3)]
        items.append(
            {
                "type": "SimpleItem",
                "command": it.command,
                "frame": it.frame,
                "params": [*(param(p) for p in it.params), *(pos if it.is_nav else [0, 0, 0])],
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
            *(param_text(p) for p in it.params),
            *pos,
            "1",
        ]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"
