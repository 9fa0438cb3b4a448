"""plan.json: the versioned, byte-stable record of a plan, in local ENU metres.

Every later stage and tool reads this file rather than re-planning: the mission's frame,
the parameters the guarantees rest on, the pieces with their strips and paths, and every
leg with its kind and corridor. No timings or dates, so planning the same mission twice
gives identical bytes (planning_time_s lives in report.json).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from sprayplan.flight.geofence import Geofence
from sprayplan.flight.path import FlightPath
from sprayplan.flight.schedule import CSV_HEADER, FlightSchedule
from sprayplan.flight.sorties import Sortie
from sprayplan.geometry.corridor import corridor_reach_m
from sprayplan.planning.coverage import CoveragePlan
from sprayplan.planning.route import Route
from sprayplan.rounding import num, xy
from sprayplan.version import __version__

FORMAT = "sprayplan-plan"
VERSION = 1


def polygon_rings(poly: Polygon) -> list[list[list[float]]]:
    """A polygon as [exterior, *holes], each ring closed."""
    return [xy(poly.exterior.coords), *[xy(r.coords) for r in poly.interiors]]


def polygons(geom: BaseGeometry) -> list[list[list[list[float]]]]:
    return [polygon_rings(p) for p in shapely.get_parts(geom) if isinstance(p, Polygon)]


def bearing_deg(angle_rad: float) -> float:
    """A direction (radians counter-clockwise from east) as a bearing in [0, 180)."""
    return (90.0 - math.degrees(angle_rad)) % 180.0


def trajectory_document(path: FlightPath) -> dict[str, Any]:
    traj = path.trajectory
    return {
        "mode": path.mode,
        "duration_s": num(traj.duration_s),
        "basis": "Bernstein degree 7 per piece, tau = (t - start_s) / duration_s in [0, 1]",
        "pieces": [
            {
                "leg": int(traj.leg[k]),
                "spray": bool(path.spray[k]),
                "start_s": num(float(traj.start_s[k])),
                "duration_s": num(float(traj.durations_s[k])),
                "control_points_m": xy(traj.control_points_m[k]),
            }
            for k in range(traj.piece_count)
        ],
    }


def setpoints_document(schedule: FlightSchedule, rate_hz: float) -> dict[str, Any]:
    data = schedule.table()
    return {
        "frame": "local NED metres about the origin",
        "rate_hz": rate_hz,
        "columns": CSV_HEADER.split(","),
        "rows": np.round(data, 6).tolist(),
        "spray_commands": [
            {"t_s": num(c.t_s), "fraction": num(c.fraction)} for c in schedule.commands
        ],
    }


def legs_document(route: Route) -> list[dict[str, Any]]:
    """The legs of a route, in flying order."""
    return [
        {
            "index": k,
            "kind": leg.kind,
            "piece": leg.piece,
            "strip": leg.strip,
            "start_m": xy([leg.start_m])[0],
            "end_m": xy([leg.end_m])[0],
            "length_m": num(leg.length_m),
            "corridor_m": xy(leg.corridor_m),
            **({"join": True} if leg.join else {}),  # home to open ground, and back
        }
        for k, leg in enumerate(route.legs)
    ]


def sorties_document(sorties: tuple[Sortie, ...]) -> list[dict[str, Any]]:
    """Each sortie: the plan's spray legs it flies, its liquid and time, its own legs."""
    return [
        {
            "sortie": s.index,
            "spray_legs": [s.first_leg, s.last_leg],
            "liquid_l": num(s.liquid_l) if s.liquid_l is not None else None,
            "flight_time_s": num(s.schedule.duration_s),
            "legs": legs_document(s.coverage.route),
        }
        for s in sorties
    ]


def plan_document(
    plan: CoveragePlan,
    path: FlightPath | None = None,
    schedule: FlightSchedule | None = None,
    fence: Geofence | None = None,
    sorties: tuple[Sortie, ...] = (),
) -> dict[str, Any]:
    spec = plan.spec
    v = spec.vehicle
    return {
        "format": FORMAT,
        "version": VERSION,
        "generator": f"sprayplan {__version__}",
        "mission": {
            "name": spec.name,
            "source": spec.source.name if spec.source else None,
            "origin": {
                "lat_deg": spec.frame.lat_deg,
                "lon_deg": spec.frame.lon_deg,
                "alt_amsl_m": spec.frame.alt_amsl_m,
            },
            "frame": "local ENU metres about the origin: [east_m, north_m]",
        },
        "parameters": {
            "spray_radius_m": v.spray_radius_m,
            "tracking_tolerance_m": v.tracking_tolerance_m,
            "corridor_half_width_m": v.corridor_half_width_m,
            "corridor_reach_m": num(corridor_reach_m(v.corridor_half_width_m)),
            "sweep_half_width_m": num(spec.sweep_half_width_m),
            "obstacle_clearance_m": spec.planning.obstacle_clearance_m,
            "spray_altitude_m": v.spray_altitude_m,
            "spray_speed_m_s": v.spray_speed_m_s,
        },
        "home_m": xy([spec.home_m])[0],
        **({} if spec.refill_m is None else {"refill_point_m": xy([spec.refill_m])[0]}),
        "decomposition": [
            {
                "target_part": k,
                "method": d.method,
                "optimal": d.optimal,
                "pieces": len(d.pieces),
                "note": d.note,
            }
            for k, d in enumerate(plan.decompositions)
        ],
        "pieces": [
            {
                "index": p.index,
                "target_part": p.target_part,
                "polygon_m": polygon_rings(p.polygon),
                "sweep_bearing_deg": num(bearing_deg(p.angle_rad)),
                "strips": [
                    {"polygon_m": polygon_rings(s.polygon), "path_m": xy(s.path_m)}
                    for s in p.strips
                ],
            }
            for p in plan.pieces
        ],
        "piece_order": [r.piece for r in plan.route.pieces],
        "legs": legs_document(plan.route),
        "unsprayable": [
            {
                "reason": u.reason,
                "area_m2": num(u.area_m2),
                "note": u.note,
                "polygons_m": polygons(u.geometry),
            }
            for u in plan.unsprayable
        ],
        # what the autopilot is told to keep the vehicle in (sprayplan.flight.geofence)
        "geofence": [
            {
                "kind": z.kind,
                "name": z.name,
                "grown_m": num(z.grown_m),
                "polygon_m": xy(z.polygon_m),
            }
            for z in (fence.zones if fence is not None else ())
        ],
        "sorties": sorties_document(sorties),
        "trajectory": trajectory_document(path) if path is not None else None,
        "setpoints": (
            setpoints_document(schedule, plan.spec.planning.setpoint_rate_hz)
            if schedule is not None
            else None
        ),
    }
