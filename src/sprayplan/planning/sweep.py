"""Paper section IV: strips of width at most 2R across a convex piece, and their paths.

**Strips.** For a convex piece the number of strips at sweep direction theta is
ceil(width(theta) / 2R), and the minimum width of a convex polygon is attained with the
strips parallel to one of its edges (rotating calipers), so :func:`best_sweep_angle` tries
exactly the edge directions (ties: the smaller width). The n strips are spread evenly
(each width/n <= 2R wide), which leaves slack at the strip ends instead of an overlapping
last strip.

**Legs.** :func:`covering_leg` gives the shortest segment on a strip's centre line whose
footprint covers the strip. A point at lateral offset d is covered by a leg reaching
within sqrt(R^2 - d^2) of it along the line, and u + sqrt(R^2 - d^2) is concave along any
edge, so the extreme over the (convex) strip is at a vertex: an exact bound where the
paper constructs M and Q from the farthest vertices. Footprints are handled as polygons
(:func:`sprayplan.geometry.footprint.footprint`: the exact straight sides, and arcs inscribed with
:data:`FOOTPRINT_QUAD_SEGS` segments per quarter circle), and the bound is taken for the
inscribed arc radius, so the polygon check proves what the bound promises: a leg is at
most R * sin(pi / (4 * FOOTPRINT_QUAD_SEGS)) (under 2 % of R) longer per end than the
true disc would need, usually far less.

**Generalised M N P Q.** A leg must lie in the piece and in the spray-leg space L (clear of
obstacles, field edge and no-spray buffers with its corridor). The centre-line leg is
clipped to that; what clipping leaves uncovered is reached by bends: from the nearer end
towards the farthest uncovered point, stopping once it is within reach (the paper's M and
Q, which bend to the extreme vertices of a slanted strip end). A strip whose centre line
has no room at all starts from the allowed point nearest to it. Whatever no straight bend
can reach is returned as the strip's residual, reported as unsprayable, never dropped.

**Soft ends.** A bend is what covers a slanted strip end, but a short one at a sharp
angle is a turn within a few decimetres at spray speed, which no position controller
follows (ArduCopter SITL left the track by 0.3 m on a 0.3 m bend of 50 degrees) and which
in mission mode is a waypoint of its own where the vehicle nearly stops. So each end bend
shorter than R is made gentler where the allowed space and the coverage let it: its
corner moves back along the strip (:data:`SOFTEN_BACK_M`), so the bend is longer and
turns less; the strip's own segment stays on the strip's line and the longest of its
path. A change is kept only if the strip stays as covered as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient
from shapely.ops import nearest_points

from sprayplan.arrays import FloatArray
from sprayplan.geometry.footprint import footprint
from sprayplan.planning.transit import CONTAIN_TOL_M, TransitGraph

#: Segments per quarter circle of a footprint polygon. Vertices lie on the true circle, so
#: the polygon is inside the true footprint: coverage it shows is real.
FOOTPRINT_QUAD_SEGS = 16
#: Radius of the largest disc inside a footprint polygon, as a fraction of R.
INSCRIBED_FRACTION = math.cos(math.pi / (4 * FOOTPRINT_QUAD_SEGS))
#: At most this many bends per strip.
MAX_BENDS = 6
#: Uncovered areas below this (m^2) are numerical dust (set operations on geometry that
#: touches exactly leave ~1e-12); anything larger is a real gap and gets a bend.
DUST_AREA_M2 = 1e-9
#: A bend at a strip end turning by more than this (degrees) is softened if it can be.
SOFTEN_ANGLE_DEG = 10.0
#: How far back along the strip (m) a bend's corner may move to make it gentler.
SOFTEN_BACK_M = (4.0, 2.0, 1.0)


@dataclass(frozen=True, slots=True, eq=False)
class StripPath:
    """One strip and the path that sprays it (the paper's M N P Q, generalised).

    ``path_m`` (K, 2) runs in the sweep direction for K >= 1 ([east_m, north_m]); K = 1
    is a strip so short that one point covers it. ``residual`` is what the path cannot
    cover (empty when the strip is fully covered).
    """

    polygon: Polygon
    angle_rad: float
    path_m: FloatArray
    residual: BaseGeometry

    @property
    def covered(self) -> bool:
        return bool(self.residual.is_empty or self.residual.area <= DUST_AREA_M2)


def _rotate(xy: FloatArray, angle_rad: float) -> FloatArray:
    """Coordinates in the frame whose u axis points along ``angle_rad``."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(xy @ np.array([[c, -s], [s, c]]))


def _unrotate(uv: FloatArray, angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(uv @ np.array([[c, s], [-s, c]]))


def leg_footprint(path_m: FloatArray, r_m: float) -> BaseGeometry:
    """The area within ``r_m`` of a strip path, as an inscribed polygon (never larger)."""
    return footprint([path_m], r_m, FOOTPRINT_QUAD_SEGS)


def legs_footprint(path_m: FloatArray, r_m: float) -> BaseGeometry:
    """The union of each segment's :func:`leg_footprint` along a strip path: what the
    route's SPRAY legs cover (:func:`sprayplan.planning.coverage.check_plan` checks it
    leg by leg). A polyline's own buffer rounds its joints with other chords, and on a
    path of many short bends the two differed by 5e-4 m² (a generated scene)."""
    if len(path_m) < 3:
        return leg_footprint(path_m, r_m)
    return shapely.union_all(
        [leg_footprint(path_m[k : k + 2], r_m) for k in range(len(path_m) - 1)]
    )


def width_at(piece: Polygon, angle_rad: float) -> float:
    """Extent of the piece across the sweep direction."""
    v = _rotate(np.asarray(piece.exterior.coords), angle_rad)[:, 1]
    return float(v.max() - v.min())


def strip_count(piece: Polygon, angle_rad: float, r_m: float) -> int:
    """ceil(width / 2R), at least 1 (a tolerance keeps exact multiples exact)."""
    return max(1, math.ceil(width_at(piece, angle_rad) / (2.0 * r_m) - 1e-9))


def best_sweep_angle(piece: Polygon, r_m: float) -> float:
    """Edge direction giving the fewest strips; ties go to the smallest width."""
    xy = np.asarray(orient(piece, 1.0).exterior.coords)
    d = np.diff(xy, axis=0)
    angles = np.round(np.mod(np.arctan2(d[:, 1], d[:, 0]), math.pi), 12)
    # width across each edge direction, all at once: extent of -x sin(a) + y cos(a)
    across = -np.outer(np.sin(angles), xy[:, 0]) + np.outer(np.cos(angles), xy[:, 1])
    widths = across.max(axis=1) - across.min(axis=1)
    counts = np.maximum(1, np.ceil(widths / (2.0 * r_m) - 1e-9))
    best = np.lexsort((angles, widths, counts))[0]
    return float(angles[best])


def covering_leg(strip_uv: Polygon, centre_v: float, r_m: float) -> FloatArray:
    """(2, 2) [u, v] ends of the shortest centre-line leg whose footprint covers the strip.

    Exact for the footprint polygon: in the band |d| <= r_in (the inscribed arc radius) the
    cap reaches sqrt(r_in^2 - d^2) past the leg end; beyond the band only the straight
    sides (at R) cover, so the leg must reach those points' u.
    """
    r_in = r_m * INSCRIBED_FRACTION
    u0, _, u1, _ = strip_uv.bounds
    band = strip_uv.intersection(box(u0 - 1.0, centre_v - r_in, u1 + 1.0, centre_v + r_in))
    pts = [np.asarray(g.exterior.coords) for g in shapely.get_parts(band) if not g.is_empty]
    uv = np.vstack(pts) if pts else np.zeros((0, 2))
    reach = np.sqrt(np.maximum(r_in * r_in - (uv[:, 1] - centre_v) ** 2, 0.0))
    outer = np.asarray(strip_uv.exterior.coords)
    outer = outer[np.abs(outer[:, 1] - centre_v) > r_in]
    start = float(
        min(np.min(uv[:, 0] + reach, initial=np.inf), np.min(outer[:, 0], initial=np.inf))
    )
    end = float(
        max(np.max(uv[:, 0] - reach, initial=-np.inf), np.max(outer[:, 0], initial=-np.inf))
    )
    if start > end:  # a strip shorter than its footprint: one point covers it
        start = end = 0.5 * (start + end)
    return np.array([[start, centre_v], [end, centre_v]])


def cut_strips(piece: Polygon, angle_rad: float, r_m: float) -> list[tuple[Polygon, FloatArray]]:
    """The piece cut into evenly spread strips across the sweep direction.

    Returns (strip polygon, covering centre-line leg (2, 2)) pairs in world coordinates,
    in order across the sweep direction.
    """
    uv = _rotate(np.asarray(piece.exterior.coords), angle_rad)
    rotated = Polygon(uv)
    u0, v0, u1, v1 = rotated.bounds
    n = strip_count(piece, angle_rad, r_m)
    edges = np.linspace(v0, v1, n + 1)
    out = []
    for k in range(n):
        cut = rotated.intersection(box(u0 - 1.0, edges[k], u1 + 1.0, edges[k + 1]))
        polys = [g for g in shapely.get_parts(cut) if isinstance(g, Polygon) and g.area > 0]
        if not polys:
            continue  # a numerically empty strip
        # a strip of a convex piece is convex; slivers from rounding are folded back in
        part = polys[0] if len(polys) == 1 else shapely.union_all(polys).convex_hull
        if not isinstance(part, Polygon):
            continue
        leg_uv = covering_leg(part, 0.5 * (edges[k] + edges[k + 1]), r_m)
        polygon = orient(Polygon(_unrotate(np.asarray(part.exterior.coords), angle_rad)), 1.0)
        out.append((polygon, _unrotate(leg_uv, angle_rad)))
    return out


class LegSpace:
    """The spray-leg space L, prepared once for fast containment tests."""

    def __init__(self, geometry: BaseGeometry) -> None:
        self.geometry = geometry
        self._slack = geometry.buffer(CONTAIN_TOL_M, quad_segs=2)
        shapely.prepare(self._slack)

    def holds(self, geom: BaseGeometry) -> bool:
        return bool(self._slack.covers(geom))


class AllowedSpace:
    """Where a piece's legs may run: the (convex) piece and the spray-leg space."""

    def __init__(self, piece: Polygon, leg_space: LegSpace) -> None:
        self.piece = orient(piece, 1.0)
        self.leg_space = leg_space
        ring = np.asarray(self.piece.exterior.coords)
        self._edge_start, self._edge_dir = ring[:-1], np.diff(ring, axis=0)
        self._edge_len = np.hypot(*self._edge_dir.T)
        self._geometry: BaseGeometry | None = None
        self._graph: TransitGraph | None = None

    @property
    def geometry(self) -> BaseGeometry:
        """piece ∩ L (computed only when a leg needs clipping or bending)."""
        if self._geometry is None:
            self._geometry = self.piece.intersection(self.leg_space.geometry)
        return self._geometry

    def _in_piece(self, pts: FloatArray) -> bool:
        """Convex piece: inside iff left of (or within tolerance of) every edge."""
        rel = pts[:, None, :] - self._edge_start[None, :, :]
        cross = self._edge_dir[None, :, 0] * rel[..., 1] - self._edge_dir[None, :, 1] * rel[..., 0]
        return bool(np.all(cross >= -CONTAIN_TOL_M * self._edge_len[None, :]))

    def holds(self, a: FloatArray, b: FloatArray) -> bool:
        """Whether segment a-b (or point a) lies in the allowed space."""
        if not self._in_piece(np.vstack([a, b])):
            return False
        geom = Point(a) if np.array_equal(a, b) else LineString([a, b])
        return self.leg_space.holds(geom)

    def route(self, a: FloatArray, b: FloatArray) -> FloatArray | None:
        """Shortest path a -> b inside the allowed space (K, 2), or None."""
        if self._graph is None:
            self._graph = TransitGraph(self.geometry)
        return self._graph.path(a, b)

    def nearest(self, p: FloatArray) -> FloatArray | None:
        if self.geometry.is_empty:
            return None
        q = nearest_points(self.geometry, Point(p))[0]
        return np.array([q.x, q.y])


def _clip(leg: FloatArray, allowed: AllowedSpace) -> FloatArray | None:
    """The longest part of the leg inside the allowed space, (K, 2) with K in {1, 2}."""
    a, b = leg[0], leg[1]
    if np.allclose(a, b, rtol=0, atol=1e-12):
        return leg[:1].copy() if allowed.holds(a, a) else None
    if allowed.holds(a, b):
        return leg.copy()
    inside = allowed.geometry.intersection(LineString(leg))
    parts = [g for g in shapely.get_parts(inside) if isinstance(g, LineString) and g.length > 0]
    if not parts:
        return None
    part = max(parts, key=lambda g: g.length)
    xy = np.asarray(part.coords)[[0, -1]]
    # keep the leg's direction
    if np.dot(xy[1] - xy[0], b - a) < 0:
        xy = xy[::-1]
    return np.asarray(xy, dtype=np.float64)


def _bend_target(e: FloatArray, v: FloatArray, r_in: float) -> FloatArray:
    """Point on e->v just within reach of v (or e itself when v is already in reach)."""
    d = v - e
    dist = float(np.hypot(*d))
    if dist <= r_in:
        return e.copy()
    return np.asarray(v - d * (r_in * (1.0 - 1e-9) / dist))


def _bend(e: FloatArray, far: FloatArray, r_in: float, allowed: AllowedSpace) -> FloatArray | None:
    """Waypoints after ``e`` that bring the path within reach of ``far``, or None.

    Straight towards ``far`` when that stays allowed; otherwise to the allowed point
    nearest ``far``, along the shortest path inside the allowed space.
    """
    target = _bend_target(e, far, r_in)
    if not np.allclose(target, e) and allowed.holds(e, target):
        return target[None, :]
    near = allowed.nearest(far)
    if near is None or np.allclose(near, e):
        return None
    if allowed.holds(e, near):
        return near[None, :]
    way = allowed.route(e, near)
    return None if way is None else way[1:]


def strip_path(
    polygon: Polygon, angle_rad: float, leg: FloatArray, r_m: float, allowed: AllowedSpace
) -> StripPath:
    """Clip the covering leg to the allowed space and bend its ends until the strip is covered."""
    r_in = r_m * INSCRIBED_FRACTION
    if allowed.holds(leg[0], leg[1]):
        # the exact covering leg fits: covered by construction (module docstring)
        whole = leg[:1].copy() if np.array_equal(leg[0], leg[1]) else leg.copy()
        return StripPath(polygon, angle_rad, whole, Polygon())
    clipped = _clip(leg, allowed)
    given_up: list[BaseGeometry] = []
    if clipped is None:
        start = allowed.nearest(np.asarray(polygon.representative_point().coords[0]))
        if start is None or not polygon.buffer(r_in).contains(Point(start)):
            return StripPath(polygon, angle_rad, np.zeros((0, 2)), polygon)
        clipped = start[None, :]
    path: FloatArray = clipped
    for _ in range(MAX_BENDS + 1):
        residual = polygon.difference(legs_footprint(path, r_m))
        for g in given_up:
            residual = residual.difference(g)
        parts = [g for g in shapely.get_parts(residual) if g.area > DUST_AREA_M2]
        if not parts:
            break
        zone = max(parts, key=lambda g: g.area)
        corners = np.asarray(zone.exterior.coords)[:-1]
        far = corners[np.argmax(shapely.distance(shapely.points(corners), _as_line(path)))]
        at_start = np.hypot(*(far - path[0])) < np.hypot(*(far - path[-1]))
        e = path[0] if at_start else path[-1]
        bend = _bend(e, far, r_in, allowed)
        if bend is None:
            given_up.append(zone.buffer(1e-9))
            continue
        path = np.vstack([bend[::-1], path]) if at_start else np.vstack([path, bend])
    final = polygon.difference(legs_footprint(path, r_m))
    for g in given_up:
        final = final.difference(g)
    path = _soften_ends(path, polygon, r_m, allowed, _drop_dust(final).area)
    final = polygon.difference(legs_footprint(path, r_m))
    return StripPath(polygon, angle_rad, path, _drop_dust(final))


def _soften_ends(
    path: FloatArray, polygon: Polygon, r_m: float, allowed: AllowedSpace, uncovered_m2: float
) -> FloatArray:
    """The path with its short, sharp end bends made gentler (module docstring), each
    change kept only if no more of the strip is left uncovered."""
    for at_start in (False, True):
        p = path[::-1] if at_start else path
        if len(p) < 3:
            continue
        a, e, t = p[-3], p[-2], p[-1]
        out, back = t - e, e - a
        length, run = float(np.hypot(*out)), float(np.hypot(*back))
        if not 0.0 < length < r_m or run == 0.0:
            continue
        cos_turn = float(np.dot(out, back)) / (length * run)
        if cos_turn >= math.cos(math.radians(SOFTEN_ANGLE_DEG)):
            continue
        for m in SOFTEN_BACK_M:
            corner = e - back * (m / run)
            if float(np.hypot(*(t - corner))) > run - m:  # the strip's segment stays longest
                continue
            candidate = np.vstack([p[:-2], corner, t])
            forward = candidate[::-1] if at_start else candidate
            left = _drop_dust(polygon.difference(legs_footprint(forward, r_m))).area
            if allowed.holds(candidate[-2], t) and left <= uncovered_m2 + DUST_AREA_M2:
                path = forward
                break
    return path


def _as_line(path: FloatArray) -> BaseGeometry:
    return Point(path[0]) if len(path) == 1 else LineString(path)


def _drop_dust(geom: BaseGeometry) -> BaseGeometry:
    parts = [g for g in shapely.get_parts(geom) if g.area > DUST_AREA_M2]
    return shapely.union_all(parts) if parts else Polygon()


def sweep_piece(
    piece: Polygon,
    r_m: float,
    leg_space: LegSpace | BaseGeometry,
    angle_rad: float | None = None,
) -> list[StripPath]:
    """Strips and their paths for one convex piece, at the best angle unless one is given."""
    angle = best_sweep_angle(piece, r_m) if angle_rad is None else angle_rad
    space = leg_space if isinstance(leg_space, LegSpace) else LegSpace(leg_space)
    allowed = AllowedSpace(piece, space)
    return [
        strip_path(poly, angle, leg, r_m, allowed) for poly, leg in cut_strips(piece, angle, r_m)
    ]
