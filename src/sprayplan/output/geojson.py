"""plan.geojson: the plan on a map (RFC 7946: WGS84 longitude/latitude, CCW exteriors).

One FeatureCollection; every feature has a ``kind`` property (field, obstacle, clearance,
no_spray, no_spray_buffer, region, target, piece, unsprayable, leg, home, refill_point,
fence, trajectory) so a GIS or a web map can style it; an obstacle's ``clearance`` is it
grown by ``obstacle_clearance_m``, a zone's ``no_spray_buffer`` it grown by its buffer;
legs also carry ``leg_kind`` (SPRAY or TRANSIT), their index, spray leg number (``strip``)
and length; fence zones ``fence`` (inclusion or exclusion) and how far they reach beyond
their obstacle (``grown_m``); trajectory pieces carry ``spray``, their mean ``speed_m_s``
and, for a field of several sorties, the ``sortie`` that flies them (the trajectories
are then the sorties', as flown, not the single flight's).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from sprayplan.flight.geofence import Geofence
from sprayplan.flight.path import FlightPath
from sprayplan.flight.resume import spray_strips
from sprayplan.flight.sorties import Sortie
from sprayplan.geometry.frame import LocalFrame
from sprayplan.mission.model import MissionSpec
from sprayplan.planning.coverage import CoveragePlan
from sprayplan.rounding import DEGREE_DECIMALS, num, xy


def _ll(frame: LocalFrame, points: Any) -> list[list[float]]:
    return xy(frame.to_geodetic(np.asarray(points, dtype=np.float64)), DEGREE_DECIMALS)


def _ring(frame: LocalFrame, points: Any) -> list[list[float]]:
    """A ring in degrees, without the repeated points the rounding makes of vertices a
    few millimetres apart (RFC 7946 validators flag them)."""
    ring = _ll(frame, points)
    kept = [p for k, p in enumerate(ring) if k == 0 or p != ring[k - 1]]
    return kept if len(kept) >= 4 else ring


def polygon_geometry(frame: LocalFrame, geom: BaseGeometry) -> dict[str, Any] | None:
    """A (multi)polygon in local metres as GeoJSON geometry in degrees (None if empty)."""
    return _geometry(geom, lambda coords: _ring(frame, coords))


def snapped_polygon_geometry(frame: LocalFrame, geom: BaseGeometry) -> dict[str, Any] | None:
    """:func:`polygon_geometry` of a shape whose outline may come within the degrees'
    rounding of itself (a footprint's pinches): snap-rounded to that grid in degrees
    (GEOS keeps it valid there), so it is as valid written as it was in metres."""
    degrees = shapely.transform(geom, lambda c: frame.to_geodetic(c))
    snapped = shapely.set_precision(degrees, 10.0**-DEGREE_DECIMALS)
    return _geometry(snapped, lambda coords: xy(np.asarray(coords), DEGREE_DECIMALS))


def _geometry(geom: BaseGeometry, ring: Any) -> dict[str, Any] | None:
    polys = [
        orient(p, 1.0) for p in shapely.get_parts(geom) if isinstance(p, Polygon) and not p.is_empty
    ]
    if not polys:
        return None
    coords = [[ring(p.exterior.coords), *[ring(r.coords) for r in p.interiors]] for p in polys]
    if len(coords) == 1:
        return {"type": "Polygon", "coordinates": coords[0]}
    return {"type": "MultiPolygon", "coordinates": coords}


def feature(geometry: dict[str, Any] | None, **props: Any) -> dict[str, Any] | None:
    if geometry is None:
        return None
    return {"type": "Feature", "geometry": geometry, "properties": props}


def _trajectory_features(
    frame: LocalFrame, path: FlightPath, **more: Any
) -> list[dict[str, Any] | None]:
    """One LineString per trajectory piece, with its spray state and mean speed."""
    traj = path.trajectory
    tau = np.linspace(0.0, 1.0, 9)
    t = traj.start_s[:, None] + tau[None, :] * traj.durations_s[:, None]
    xy = traj.evaluate(t.ravel()).reshape(traj.piece_count, len(tau), 2)
    out: list[dict[str, Any] | None] = []
    for k in range(traj.piece_count):
        length = float(np.sum(np.hypot(*np.diff(xy[k], axis=0).T)))
        out.append(
            feature(
                {"type": "LineString", "coordinates": _ll(frame, xy[k])},
                kind="trajectory",
                piece=k,
                leg=int(traj.leg[k]),
                spray=bool(path.spray[k]),
                speed_m_s=num(length / float(traj.durations_s[k])),
                start_s=num(float(traj.start_s[k])),
                **more,
            )
        )
    return out


def area_features(spec: MissionSpec) -> list[dict[str, Any]]:
    """The mission's own areas: the field, each obstacle and its clearance (grown by
    ``obstacle_clearance_m``), each no-spray zone and its buffer."""
    frame = spec.frame
    feats = [feature(polygon_geometry(frame, spec.field), kind="field")]
    clearance_m = spec.planning.obstacle_clearance_m
    for a in spec.obstacles:
        feats.append(feature(polygon_geometry(frame, a.polygon), kind="obstacle", name=a.name))
        grown = a.polygon.buffer(clearance_m, quad_segs=4)
        feats.append(
            feature(polygon_geometry(frame, grown), kind="clearance", name=a.name, m=clearance_m)
        )
    for z in spec.no_spray_zones:
        zone = polygon_geometry(frame, z.polygon)
        feats.append(feature(zone, kind="no_spray", name=z.name, buffer_m=z.buffer_m))
        if z.buffer_m > 0:
            grown = polygon_geometry(frame, z.polygon.buffer(z.buffer_m, quad_segs=4))
            feats.append(feature(grown, kind="no_spray_buffer", name=z.name, m=z.buffer_m))
    return [f for f in feats if f is not None]


def plan_geojson(
    plan: CoveragePlan,
    path: FlightPath | None = None,
    fence: Geofence | None = None,
    sorties: tuple[Sortie, ...] = (),
) -> dict[str, Any]:
    spec, frame = plan.spec, plan.spec.frame
    feats: list[dict[str, Any] | None] = [*area_features(spec)]
    feats.append(feature(polygon_geometry(frame, plan.targets.target), kind="target"))
    feats += [
        feature(
            polygon_geometry(frame, r.polygon),
            kind="region",
            cluster=r.cluster,
            points=r.point_count,
        )
        for r in plan.targets.regions
    ]
    feats += [
        feature(
            polygon_geometry(frame, p.polygon), kind="piece", index=p.index, strips=len(p.strips)
        )
        for p in plan.pieces
    ]
    feats += [
        feature(
            polygon_geometry(frame, u.geometry),
            kind="unsprayable",
            reason=u.reason,
            area_m2=num(u.area_m2),
        )
        for u in plan.unsprayable
    ]
    strip = {r: n for n, r in enumerate(spray_strips(plan.route), start=1)}
    feats += [
        feature(
            {"type": "LineString", "coordinates": _ll(frame, [leg.start_m, leg.end_m])},
            kind="leg",
            leg_kind=leg.kind,
            index=k,
            piece=leg.piece,
            length_m=num(leg.length_m),
            **({"strip": strip[k]} if k in strip else {}),  # a strip's first leg
        )
        for k, leg in enumerate(plan.route.legs)
    ]
    feats.append(
        feature({"type": "Point", "coordinates": _ll(frame, [spec.home_m])[0]}, kind="home")
    )
    if spec.refill_m is not None:  # where the sorties take off and land
        point = {"type": "Point", "coordinates": _ll(frame, [spec.refill_m])[0]}
        feats.append(feature(point, kind="refill_point"))
    feats += [
        feature(
            polygon_geometry(frame, Polygon(z.polygon_m)),
            kind="fence",
            fence=z.kind,
            name=z.name,
            grown_m=num(z.grown_m),
        )
        for z in (fence.zones if fence is not None else ())
    ]
    for s in sorties:
        feats += _trajectory_features(frame, s.path, sortie=s.index)
    if path is not None and not sorties:
        feats += _trajectory_features(frame, path)
    return {"type": "FeatureCollection", "features": [f for f in feats if f is not None]}
