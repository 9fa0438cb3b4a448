"""Paper section II: infected points -> clusters -> regions -> the sprayable target.

Definitions used throughout sprayplan (e = tracking_tolerance_m, c =
corridor_half_width_m, R = spray_radius_m - e - c):

- **free space** F: the field inset by e + obstacle_clearance_m, minus every obstacle grown
  by the same. The planned path and trajectory stay inside it, so the vehicle (within e of
  the trajectory) keeps obstacle_clearance_m from every obstacle and the field edge.
- **corridor reach** rho = c * sqrt(2): a leg's corridor is the rectangle of half-width c
  around it, extended by c past each end (so a trajectory can round a corner inside it);
  every corridor point is within rho of its leg.
- **transit space** M: F inset by rho. A leg in M has its whole corridor in F.
- **spray-leg space** L: M minus every no-spray zone grown by buffer_m + spray_radius_m +
  e + rho (a footprint of radius spray_radius_m + e around a trajectory inside the corridor
  then stays out of the zone and its buffer).
- **target** T: the union of the regions, clipped to the field, minus obstacles, minus each
  no-spray zone grown by buffer_m + spray_radius_m + e, and limited to what a leg in L can
  reach (L grown by R). Every part of a region that is left out is reported with its area,
  where it is, and why (outside the field, inside an obstacle, inside a no-spray buffer,
  unreachable).

**No-spray corners.** What may not be sprayed is within buffer_m + spray_radius_m + e of a
zone: a round offset, taken exactly (:func:`exact_keepout`). The planner itself grows zones
with mitred corners, a superset with a single corner where the round offset has an arc:
the target then has one reflex corner there instead of a dozen, and the decomposition
fewer pieces (the nospray mission: 5 pieces and 282 s of flight; cut by the round offset,
17 pieces and 400 s). The sliver between the two outlines (:attr:`Targets.zone_corners`)
is sprayable: the part of it the strips nearby cover anyway (within R of a spray leg, most
of it: 12.3 of 14.4 m² in the nospray mission) is added to the sprayable target, the rest
is reported as unsprayable with its own note.

Clustering is single linkage: points closer than cluster_distance_m share a cluster. Its
components are those of the Delaunay edges no longer than the distance (the Euclidean
minimum spanning tree is a subgraph of the Delaunay triangulation), so memory stays O(n)
however dense the points are, where a fixed-radius neighbour search would list O(n^2)
pairs inside a dense patch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError
from shapely.geometry import MultiPoint, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from sprayplan.arrays import FloatArray, IntArray
from sprayplan.geometry.corridor import corridor_reach_m
from sprayplan.geometry.offset import grown_at_least
from sprayplan.mission.model import MissionSpec

#: Radius of the disc (or capsule) around a cluster of 1-2 (or collinear) points when
#: region_margin_m is smaller: an infected plant is always sprayed over some area.
MIN_POINT_REGION_RADIUS_M = 0.5
#: Segments per quarter circle when growing polygons (vertices lie on the true offset, so
#: the chords are inside it: a grown keep-out is slightly larger, never smaller, when it
#: is subtracted; a grown reach is slightly smaller, never larger).
QUAD_SEGS = 8
#: Segments per quarter circle of :func:`exact_keepout` (its arcs lie 0.12 % beyond the
#: true distance; it only measures what is forbidden, so its vertices cost nothing).
EXACT_QUAD_SEGS = 32
#: Segments per quarter circle of a hull's margin. Few are enough (the polygon still
#: contains the cluster's hull and every infected point), and each arc vertex costs the
#: exact decomposition time (O(n^3)) without ever adding a piece (they are convex).
#: Discs around one or two points keep QUAD_SEGS: there the margin is all there is.
REGION_QUAD_SEGS = 3
#: Keep-outs (obstacles and no-spray zones grown by a distance) use mitred corners: a
#: superset of the round offset (safe), with far fewer vertices, so the target and free
#: space gain fewer reflex corners and the decomposition fewer pieces.
MITRE_LIMIT = 2.0
#: Areas below this (m^2) are numerical dust from set operations and are dropped.
DUST_AREA_M2 = 1e-6

UnsprayableReason = Literal["outside_field", "inside_obstacle", "no_spray_buffer", "unreachable"]


@dataclass(frozen=True, slots=True, eq=False)
class Region:
    """The area drawn around one cluster of infected points (local metres)."""

    cluster: int
    polygon: Polygon
    point_count: int


@dataclass(frozen=True, slots=True, eq=False)
class Unsprayable:
    """A part of the regions that will not be sprayed, and why."""

    reason: UnsprayableReason
    area_m2: float
    geometry: BaseGeometry
    note: str


@dataclass(frozen=True, slots=True, eq=False)
class Targets:
    """What must be sprayed and where the vehicle may go (see the module docstring)."""

    labels: IntArray  # (N,) cluster of each infected point
    regions: tuple[Region, ...]
    free_space: BaseGeometry  # F
    transit_space: BaseGeometry  # M
    spray_leg_space: BaseGeometry  # L
    target: MultiPolygon  # T
    unsprayable: tuple[Unsprayable, ...]
    #: Parts of the regions outside every no-spray buffer that T leaves out only because
    #: buffers are grown with mitred corners (see "No-spray corners"); sprayed where the
    #: strips reach them anyway.
    zone_corners: MultiPolygon = field(default_factory=MultiPolygon)

    @property
    def target_area_m2(self) -> float:
        return float(self.target.area)

    @property
    def unsprayable_area_m2(self) -> float:
        return float(sum(u.area_m2 for u in self.unsprayable))


def cluster_points(points_m: FloatArray, distance_m: float) -> IntArray:
    """Single-linkage cluster label of each point (0, 1, ... in order of first point).

    Two points are linked when their distance is at most ``distance_m``. Deterministic:
    the same points give the same labels.
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    unique, inverse = np.unique(pts, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    edges = _short_edges(unique, distance_m)
    m = len(unique)
    graph = coo_matrix(
        (np.ones(len(edges), dtype=np.int8), (edges[:, 0], edges[:, 1])), shape=(m, m)
    )
    _, comp = connected_components(graph, directed=False)
    labels = comp[inverse]
    # Renumber by first appearance in the input, so labels follow the user's order.
    _, first = np.unique(labels, return_index=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    result: IntArray = rank[labels].astype(np.int64)
    return result


def _short_edges(unique: FloatArray, distance_m: float) -> IntArray:
    """Delaunay edges (or, for collinear input, consecutive pairs) no longer than the limit."""
    m = len(unique)
    if m < 2:
        return np.zeros((0, 2), dtype=np.int64)
    candidates: IntArray
    try:
        if m < 3:
            raise QhullError("too few points")
        tri = Delaunay(unique)
        s = tri.simplices
        candidates = np.vstack([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]]).astype(np.int64)
        if len(tri.coplanar):
            # Points qhull left out (numerically on another point): link to their nearest vertex.
            candidates = np.vstack([candidates, tri.coplanar[:, [0, 2]].astype(np.int64)])
    except QhullError:
        # All points on one line: neighbours along it are the only candidates.
        axis = unique[-1] - unique[0]
        order = np.argsort(unique @ axis, kind="stable")
        candidates = np.column_stack([order[:-1], order[1:]]).astype(np.int64)
    d = unique[candidates[:, 0]] - unique[candidates[:, 1]]
    keep = np.einsum("ij,ij->i", d, d) <= distance_m * distance_m
    short: IntArray = candidates[keep]
    return short


def build_regions(
    points_m: FloatArray,
    labels: IntArray,
    shape: Literal["convex", "concave"],
    concave_ratio: float,
    margin_m: float,
) -> tuple[Region, ...]:
    """One region per cluster: hull or concave boundary grown by ``margin_m``.

    Clusters of one or two points, or of collinear points, become the disc or capsule of
    radius ``max(margin_m, MIN_POINT_REGION_RADIUS_M)`` around them.
    """
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    regions: list[Region] = []
    for idx in np.split(order, bounds):
        if len(idx) == 0:
            continue
        cluster_pts = MultiPoint(points_m[idx])
        hull = (
            shapely.concave_hull(cluster_pts, ratio=concave_ratio)
            if shape == "concave"
            else cluster_pts.convex_hull
        )
        if isinstance(hull, Polygon) and hull.area > DUST_AREA_M2:
            poly = hull.buffer(margin_m, quad_segs=REGION_QUAD_SEGS) if margin_m > 0 else hull
        else:
            radius = max(margin_m, MIN_POINT_REGION_RADIUS_M)
            poly = hull.buffer(radius, quad_segs=QUAD_SEGS)
        poly = _largest_polygon(shapely.make_valid(poly))
        regions.append(Region(int(labels[idx[0]]), poly, len(idx)))
    return tuple(regions)


def _largest_polygon(geom: BaseGeometry) -> Polygon:
    polys = _polygons(geom)
    return max(polys, key=lambda p: p.area) if polys else Polygon()


def _polygons(geom: BaseGeometry) -> list[Polygon]:
    """The polygonal parts of any geometry, dropping dust."""
    if isinstance(geom, Polygon):
        parts = [geom]
    elif hasattr(geom, "geoms"):
        parts = [p for g in geom.geoms for p in _polygons(g)]
    else:
        parts = []
    return [p for p in parts if p.area > DUST_AREA_M2]


def as_multipolygon(geom: BaseGeometry) -> MultiPolygon:
    """Polygonal parts of ``geom`` as a MultiPolygon, in a deterministic order."""
    polys = _polygons(geom)
    polys.sort(key=lambda p: (round(p.bounds[0], 6), round(p.bounds[1], 6), -p.area))
    return MultiPolygon(polys)


def exact_keepout(poly: BaseGeometry, distance_m: float) -> BaseGeometry:
    """``poly`` grown by ``distance_m`` with round corners whose chords lie outside the true
    arcs: vertices at ``distance_m / cos(step)``, since GEOS rounds a corner's segment
    count, so a step can reach 1.5 times the nominal one (half a step's cosine is not
    enough: a chord then dipped 6 mm inside 8.3 m). It contains every point within
    ``distance_m`` and little else."""
    if distance_m <= 0:
        return poly
    grown = distance_m / math.cos(math.pi / (2 * EXACT_QUAD_SEGS))
    # the edges' offsets at distance_m exactly: the mitred offset has them there
    outline = poly.buffer(grown, quad_segs=EXACT_QUAD_SEGS)
    return outline.intersection(grow_keepout(poly, distance_m))


def grow_keepout(poly: BaseGeometry, distance_m: float) -> BaseGeometry:
    """A keep-out: ``poly`` grown by at least ``distance_m`` everywhere (mitred corners)."""
    if distance_m <= 0:
        return poly
    return grown_at_least(poly, distance_m, MITRE_LIMIT)


def _shrink(area: BaseGeometry, distance_m: float) -> BaseGeometry:
    """``area`` inset by at least ``distance_m`` everywhere (mitred: a subset of the round
    inset, since a mitre or its clip at MITRE_LIMIT >= 1 lies farther from the corner)."""
    if distance_m <= 0:
        return area
    return area.buffer(-distance_m, join_style="mitre", mitre_limit=MITRE_LIMIT)


def build_targets(spec: MissionSpec) -> Targets:
    """Clusters, regions, free space, spray-leg space, the target and what is left out."""
    vehicle, planning = spec.vehicle, spec.planning
    e, c = vehicle.tracking_tolerance_m, vehicle.corridor_half_width_m
    r_m = vehicle.sweep_half_width_m
    keep_m = e + planning.obstacle_clearance_m

    labels = cluster_points(spec.infected_points_m, planning.cluster_distance_m)
    regions = build_regions(
        spec.infected_points_m,
        labels,
        planning.region_shape,
        planning.concave_ratio,
        planning.region_margin_m,
    )
    obstacles = shapely.union_all([a.polygon for a in spec.obstacles])
    grown_obstacles = shapely.union_all([grow_keepout(a.polygon, keep_m) for a in spec.obstacles])
    free = shapely.make_valid(_shrink(spec.field, keep_m)).difference(grown_obstacles)

    def zones_grown_by(
        extra_m: float, grow: Callable[[BaseGeometry, float], BaseGeometry] = grow_keepout
    ) -> BaseGeometry:
        """Every no-spray zone grown by its buffer, the footprint radius, e and extra_m."""
        return shapely.union_all(
            [
                grow(z.polygon, z.buffer_m + vehicle.spray_radius_m + e + extra_m)
                for z in spec.no_spray_zones
            ]
        )

    rho = corridor_reach_m(c)
    zone_target_keepout = zones_grown_by(0.0)
    zone_exact = zones_grown_by(0.0, exact_keepout)
    zone_leg_keepout = zones_grown_by(rho)
    transit = shapely.make_valid(_shrink(free, rho))
    leg_space = transit.difference(zone_leg_keepout)
    reach = leg_space.buffer(r_m, quad_segs=QUAD_SEGS)

    wanted = shapely.union_all([r.polygon for r in regions])
    unsprayable: list[Unsprayable] = []

    def cut(
        area: BaseGeometry, away: BaseGeometry, reason: UnsprayableReason, note: str
    ) -> BaseGeometry:
        lost = area.intersection(away)
        if lost.area > DUST_AREA_M2:
            unsprayable.append(Unsprayable(reason, float(lost.area), as_multipolygon(lost), note))
        return area.difference(away)

    remaining = cut(
        wanted, wanted.difference(spec.field), "outside_field", "regions reach past the field"
    )
    remaining = cut(remaining, obstacles, "inside_obstacle", "regions overlap obstacles")
    mitred = remaining.intersection(zone_target_keepout)
    corners = mitred.difference(zone_exact)
    cut(
        mitred,
        zone_exact,
        "no_spray_buffer",
        "within buffer_m + spray_radius_m + tracking_tolerance_m of a no-spray zone",
    )
    remaining = remaining.difference(zone_target_keepout)
    remaining = cut(
        remaining,
        remaining.difference(reach),
        "unreachable",
        "farther than R from anywhere a spray leg may run (clearances and corridor)",
    )
    return Targets(
        labels=labels,
        regions=regions,
        free_space=free,
        transit_space=transit,
        spray_leg_space=leg_space,
        target=as_multipolygon(remaining),
        unsprayable=tuple(unsprayable),
        zone_corners=as_multipolygon(corners),
    )
