"""Shortest obstacle-free paths in the transit space M (a visibility graph).

A shortest path among polygonal obstacles bends only at reflex corners of the free domain,
so the graph's nodes are those corners (convex corners of holes, reflex corners of the
outer boundary) plus the query points, and its edges are the pairs that see each other
(the segment lies in M). Visibility is tested for all pairs at once with shapely's
vectorised ``covers`` on a prepared geometry; distances come from scipy's Dijkstra. A leg
in M has its whole corridor in free space (see :mod:`sprayplan.regions`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from sprayplan.arrays import BoolArray, FloatArray

#: Segments are taken as inside M when inside M grown by this much (m): vertices of M lie
#: on its boundary and floating point must not turn "along the boundary" into "outside".
CONTAIN_TOL_M = 1e-7


def _reflex_corners(space: BaseGeometry) -> FloatArray:
    """Corners of the domain where its interior angle exceeds 180 degrees."""
    out = []
    for poly in shapely.get_parts(space):
        if not isinstance(poly, Polygon) or poly.is_empty:
            continue
        poly = orient(poly, 1.0)  # the domain on the left of every ring
        for ring in [poly.exterior, *poly.interiors]:
            xy = np.asarray(ring.coords)[:-1]
            prev, nxt = np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0)
            turn = (xy[:, 0] - prev[:, 0]) * (nxt[:, 1] - xy[:, 1]) - (xy[:, 1] - prev[:, 1]) * (
                nxt[:, 0] - xy[:, 0]
            )
            out.append(xy[turn < 0])
    return np.vstack(out) if out else np.zeros((0, 2))


@dataclass(frozen=True, slots=True, eq=False)
class Paths:
    """Shortest paths between query points (see :meth:`TransitGraph.solve`)."""

    points: FloatArray  # (Q, 2)
    nodes: FloatArray  # (Q + V, 2): the query points, then the graph's corners
    dist_m: FloatArray  # (Q, Q); inf where no path exists
    _pred: npt.NDArray[np.int32]  # (Q, Q + V) Dijkstra predecessors

    def path(self, i: int, j: int) -> FloatArray:
        """(K, 2) waypoints from query point i to query point j (K >= 2, or 1 if i == j)."""
        if not np.isfinite(self.dist_m[i, j]):
            raise ValueError(f"no path between query points {i} and {j}")
        seq = [j]
        while seq[-1] != i:
            seq.append(int(self._pred[i, seq[-1]]))
        pts = np.asarray(self.nodes[seq[::-1]])
        # a query point can coincide with a corner: drop the zero-length step
        keep = np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]
        return np.asarray(pts[keep])


class TransitGraph:
    """Visibility graph of the transit space; answers shortest-path queries."""

    def __init__(self, space: BaseGeometry) -> None:
        self.space = space
        self._slack = space.buffer(CONTAIN_TOL_M, quad_segs=2)
        shapely.prepare(self._slack)
        self.corners = _reflex_corners(space)

    @cached_property
    def _edges(self) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray]:
        """Corner pairs that see each other, and their lengths: built on the first query
        that needs them (a straight :meth:`path` does not)."""
        i, j = np.triu_indices(len(self.corners), 1)
        ok = self.sees(self.corners[i], self.corners[j])
        return i[ok], j[ok], np.hypot(*(self.corners[i[ok]] - self.corners[j[ok]]).T)

    def contains(self, points: FloatArray) -> BoolArray:
        return np.asarray(shapely.covers(self._slack, shapely.points(points)))

    def sees(self, a: FloatArray, b: FloatArray) -> BoolArray:
        """Whether each segment a[k]-b[k] lies in the transit space."""
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        if len(a) == 0:
            return np.zeros(0, dtype=bool)
        same = np.all(a == b, axis=1)
        geoms = shapely.linestrings(np.stack([a, b], axis=1))
        geoms[same] = shapely.points(a[same])
        return np.asarray(shapely.covers(self._slack, geoms))

    def solve(self, points: FloatArray) -> Paths:
        """Shortest paths between every pair of query points."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        q, v = len(pts), len(self.corners)
        nodes = np.vstack([pts, self.corners])
        rows, cols, w = [self._edges[0] + q], [self._edges[1] + q], [self._edges[2]]
        qi, vi = np.repeat(np.arange(q), v), np.tile(np.arange(v), q)
        ok = self.sees(pts[qi], self.corners[vi]) if v else np.zeros(0, dtype=bool)
        rows.append(qi[ok])
        cols.append(vi[ok] + q)
        w.append(np.hypot(*(pts[qi[ok]] - self.corners[vi[ok]]).T))
        a, b = np.triu_indices(q, 1)
        ok = self.sees(pts[a], pts[b])
        rows.append(a[ok])
        cols.append(b[ok])
        w.append(np.hypot(*(pts[a[ok]] - pts[b[ok]]).T))
        r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        # zero-length edges (coincident points) must survive the sparse matrix
        ww = np.maximum(ww, 1e-12)
        graph = coo_matrix((ww, (r, c)), shape=(q + v, q + v)).tocsr()
        dist, pred = dijkstra(graph, directed=False, indices=np.arange(q), return_predecessors=True)
        d = np.asarray(dist[:, :q])
        np.fill_diagonal(d, 0.0)
        return Paths(pts, nodes, d, pred)

    def path(self, a: FloatArray, b: FloatArray) -> FloatArray | None:
        """Shortest path a -> b (K, 2), or None when they are not connected in M."""
        if self.sees(a, b)[0]:
            return np.vstack([a, b])
        paths = self.solve(np.vstack([a, b]))
        if not np.isfinite(paths.dist_m[0, 1]):
            return None
        return paths.path(0, 1)
