"""How long a mission flight takes, as the autopilot's own navigation flies the items.

In mission mode the vehicle does not fly sprayplan's trajectory but its own legs between
the waypoints, and with ArduCopter's jerk-limited legs the short legs around each strip
end cost far more time than the trajectory's smooth turns (the nospray mission: 397 s on
ArduCopter SITL against 277 s of trajectory). :func:`predict_mission` steps ArduCopter's
waypoint navigation (:mod:`sprayplan.flight.wpnav`, with ArduCopter's default ``WPNAV_*``
parameters) through the items, which is what the report and the dry run state as the
planned flight time (within 4 % of the SITL's on the shipped missions). PX4's mission
navigation is not modelled (no PX4 SITL could be run here to check a model against): a
PX4 mission keeps the trajectory's time, which it may exceed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sprayplan.flight.mavlink_ids import DO_CHANGE_SPEED, NAV_WAYPOINT
from sprayplan.flight.mavlink_items import MissionPlan
from sprayplan.flight.wpnav import Waypoint, WpnavLimits, fly_waypoints
from sprayplan.geometry.frame import LocalFrame


@dataclass(frozen=True, slots=True)
class MissionPrediction:
    """The autopilot's navigation through a mission's waypoints."""

    autopilot: str
    #: from leaving the take-off point to the last waypoint (what a flight log's moving
    #: time measures; the climb and the landing are vertical)
    flight_time_s: float
    waypoints: int


def predict_mission(
    mission: MissionPlan, frame: LocalFrame, altitude_m: float, home_m: tuple[float, float]
) -> MissionPrediction | None:
    """ArduCopter's flight through ``mission`` from the take-off point ``home_m`` (local
    east, north) at ``altitude_m``; None for an autopilot whose navigation is not
    modelled."""
    if mission.autopilot != "ardupilot":
        return None
    limits = WpnavLimits()
    speed = limits.speed_m_s
    waypoints: list[Waypoint] = []
    for it in mission.items:
        if it.command == DO_CHANGE_SPEED and it.params[1] > 0:
            if waypoints:
                waypoints[-1] = Waypoint(waypoints[-1].position_m, it.params[1])
            else:
                speed = it.params[1]
        elif it.command == NAV_WAYPOINT:
            east, north = frame.to_local([[it.lon_deg, it.lat_deg]])[0]
            waypoints.append(Waypoint(np.array([north, east, -altitude_m])))
    start = np.array([home_m[1], home_m[0], -altitude_m])
    trace = fly_waypoints(start, speed, waypoints, limits)
    return MissionPrediction(mission.autopilot, round(trace.duration_s, 2), len(waypoints))
