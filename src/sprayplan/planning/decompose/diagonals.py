"""A polygon as decomposition sees it: its vertices, its candidate diagonals, and the
faces a set of cuts leaves (shared by every method of :mod:`sprayplan.planning.decompose`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.geometry.polygon import orient

from sprayplan.arrays import FloatArray, IntArray
from sprayplan.geometry.segments import segments_touch

#: Angles within this of 180 degrees count as straight (collinear boundary points).
ANGLE_EPS_RAD = 1e-9
#: Near-touches of a candidate diagonal with the boundary count as touches (see
#: :func:`sprayplan.geometry.segments.segments_touch`).
TOUCH_EPS = 1e-12
#: A polygon's vertices are taken as distinct above this distance (m).
VERTEX_EPS_M = 1e-9

Method = Literal["exact", "hole_cuts", "hertel_mehlhorn"]


@dataclass(frozen=True, slots=True, eq=False)
class Decomposition:
    """Convex pieces of one polygon and how they were found."""

    pieces: tuple[Polygon, ...]
    method: Method
    optimal: bool  # proven minimum
    solve_time_s: float
    note: str = ""


@dataclass(slots=True)
class Vertices:
    """All ring vertices of a polygon, interior on the left of every ring edge."""

    xy: FloatArray  # (V, 2)
    prev: IntArray
    next: IntArray

    @classmethod
    def of(cls, poly: Polygon) -> Vertices:
        poly = orient(poly, 1.0)  # exterior CCW, holes CW: interior always on the left
        xy_parts, prev, nxt = [], [], []
        offset = 0
        for r in [poly.exterior, *poly.interiors]:
            pts = np.asarray(r.coords, dtype=np.float64)[:-1]
            n = len(pts)
            idx = np.arange(n)
            xy_parts.append(pts)
            prev.append(offset + (idx - 1) % n)
            nxt.append(offset + (idx + 1) % n)
            offset += n
        return cls(np.vstack(xy_parts), np.concatenate(prev), np.concatenate(nxt))

    @property
    def edges(self) -> list[tuple[int, int]]:
        """Boundary edges (v, next(v))."""
        return [(int(i), int(j)) for i, j in enumerate(self.next)]

    def interior_angle(self) -> FloatArray:
        """Interior angle at each vertex, in (0, 2 pi)."""
        a = self.xy[self.next] - self.xy
        b = self.xy[self.prev] - self.xy
        return np.asarray(
            np.mod(np.arctan2(b[:, 1], b[:, 0]) - np.arctan2(a[:, 1], a[:, 0]), 2 * np.pi)
        )

    def offset_angle(self, v: int | IntArray, w: IntArray) -> FloatArray:
        """Angle of each direction v->w, counter-clockwise from the edge v->next(v).

        ``v`` is one vertex or one per ``w``.
        """
        base = self.xy[self.next[v]] - self.xy[v]
        d = self.xy[w] - self.xy[v]
        ang = np.arctan2(d[..., 1], d[..., 0]) - np.arctan2(base[..., 1], base[..., 0])
        return np.asarray(np.mod(ang, 2 * np.pi))


def clean(poly: Polygon) -> Polygon:
    """Drop repeated and collinear vertices (they would be fake reflex/convex corners)."""
    cleaned = shapely.remove_repeated_points(poly, VERTEX_EPS_M).simplify(0.0)
    return orient(cleaned if isinstance(cleaned, Polygon) else poly, 1.0)


def candidate_diagonals(
    verts: Vertices, poly: Polygon, reflex: npt.NDArray[np.bool_] | None
) -> IntArray:
    """(D, 2) diagonals i < j whose interior lies inside the polygon.

    With ``reflex`` given, only those with a reflex endpoint.
    """
    n = len(verts.xy)
    pos = np.unique(verts.xy, axis=0, return_inverse=True)[1].reshape(-1)
    ii, jj = np.triu_indices(n, k=1)
    keep = (verts.next[ii] != jj) & (verts.prev[ii] != jj) & (pos[ii] != pos[jj])
    if reflex is not None:
        keep &= reflex[ii] | reflex[jj]
    ii, jj = ii[keep], jj[keep]
    if len(ii) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    p, q = verts.xy[ii], verts.xy[jj]
    # inside near each endpoint: the direction lies within the interior wedge there
    ang = verts.interior_angle()
    ok = np.ones(len(ii), dtype=bool)
    for a, b in ((ii, jj), (jj, ii)):
        off = verts.offset_angle(a, b)
        ok &= (off > ANGLE_EPS_RAD) & (off < ang[a] - ANGLE_EPS_RAD)
    ii, jj, p, q = ii[ok], jj[ok], p[ok], q[ok]
    # no boundary edge (other than those at the endpoints) touched or crossed
    e0 = verts.xy
    e1 = verts.xy[verts.next]
    ea, eb = np.arange(n), verts.next
    clear = np.ones(len(ii), dtype=bool)
    chunk = max(1, 2_000_000 // max(n, 1))
    for s in range(0, len(ii), chunk):
        sl = slice(s, s + chunk)
        hit = segments_touch(
            p[sl, None, :], q[sl, None, :], e0[None, :, :], e1[None, :, :], TOUCH_EPS
        )
        # edges at the endpoints (by position: a bridged ring visits a point twice)
        own = (
            (pos[ea][None, :] == pos[ii[sl], None])
            | (pos[eb][None, :] == pos[ii[sl], None])
            | (pos[ea][None, :] == pos[jj[sl], None])
            | (pos[eb][None, :] == pos[jj[sl], None])
        )
        clear[sl] = ~np.any(hit & ~own, axis=1)
    ii, jj = ii[clear], jj[clear]
    # a segment clear of the boundary is wholly inside or wholly outside: test its midpoint
    if len(ii):
        mids = shapely.points(0.5 * (verts.xy[ii] + verts.xy[jj]))
        inside = shapely.contains(poly, mids)
        ii, jj = ii[inside], jj[inside]
    return np.column_stack([ii, jj]).astype(np.int64)


def faces(
    poly: Polygon,
    verts: Vertices,
    chosen: list[tuple[int, int]],
    extra: list[LineString] | None = None,
) -> tuple[Polygon, ...]:
    lines = [LineString(r.coords) for r in [poly.exterior, *poly.interiors]]
    lines += [LineString([verts.xy[i], verts.xy[j]]) for i, j in chosen] + (extra or [])
    faces = [
        orient(f, 1.0)
        for f in shapely.get_parts(
            shapely.polygonize(shapely.get_parts(shapely.unary_union(MultiLineString(lines))))
        )
        if isinstance(f, Polygon) and f.area > 0 and poly.covers(f.representative_point())
    ]
    return tuple(sorted(faces, key=lambda f: (round(f.bounds[0], 9), round(f.bounds[1], 9))))


def prepared(poly: Polygon) -> tuple[Polygon, Vertices, npt.NDArray[np.bool_]]:
    """The cleaned polygon, its vertices and which of them are reflex."""
    poly = clean(poly)
    verts = Vertices.of(poly)
    return poly, verts, verts.interior_angle() > np.pi + ANGLE_EPS_RAD


def vertex_count(poly: Polygon) -> int:
    return len(Vertices.of(clean(poly)).xy)
