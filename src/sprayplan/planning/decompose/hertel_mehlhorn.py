"""Hertel-Mehlhorn: triangulate, then drop every diagonal not needed for convexity.

A constrained Delaunay triangulation respects the holes; a diagonal can go when both its
endpoints keep every angle at most 180 degrees without it. At most 4x the optimum, and
the fallback everywhere.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np
import shapely
from shapely.geometry import Polygon

from sprayplan.planning.decompose.diagonals import (
    ANGLE_EPS_RAD,
    Decomposition,
    Vertices,
    clean,
    faces,
)


def hertel_mehlhorn(poly: Polygon) -> Decomposition:
    """Triangulate, then drop every diagonal not needed for convexity."""
    t0 = time.perf_counter()
    poly = clean(poly)
    verts = Vertices.of(poly)
    index = {(round(x, 12), round(y, 12)): k for k, (x, y) in enumerate(verts.xy)}
    boundary = {tuple(sorted(e)) for e in verts.edges}
    diagonals: set[tuple[int, int]] = set()
    for tri in shapely.get_parts(shapely.constrained_delaunay_triangles(poly)):
        ids = [index[(round(x, 12), round(y, 12))] for x, y in np.asarray(tri.exterior.coords)[:-1]]
        for k in range(3):
            e = tuple(sorted((ids[k], ids[(k + 1) % 3])))
            if e not in boundary:
                diagonals.add((e[0], e[1]))
    ang = verts.interior_angle()
    incident: dict[int, set[int]] = defaultdict(set)
    for i, j in diagonals:
        incident[i].add(j)
        incident[j].add(i)

    def needed_at(v: int, w: int) -> bool:
        others = np.asarray(sorted(incident[v] - {w}), dtype=np.int64)
        phis = np.sort(verts.offset_angle(v, others)) if len(others) else np.zeros(0)
        cuts = np.concatenate([[0.0], phis, [ang[v]]])
        return bool(np.max(np.diff(cuts)) > np.pi + ANGLE_EPS_RAD)

    for i, j in sorted(diagonals):
        if not needed_at(i, j) and not needed_at(j, i):
            incident[i].discard(j)
            incident[j].discard(i)
    chosen = sorted({(min(i, j), max(i, j)) for i in incident for j in incident[i]})
    return Decomposition(
        faces(poly, verts, chosen), "hertel_mehlhorn", False, time.perf_counter() - t0
    )
