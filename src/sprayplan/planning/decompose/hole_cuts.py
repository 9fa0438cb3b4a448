"""Remove a polygon's holes with cuts (bridges), so the exact hole-free method applies.

A minimum convex partition of a polygon with holes is NP-hard. Joining each hole to the
boundary by a bridge (a diagonal from a hole corner to a visible vertex of the outer ring
or of an already joined hole) turns the polygon into one closed walk that runs along the
bridge twice: a weakly simple polygon, on which Keil's program finds the minimum among the
partitions that use those bridges as cuts. :func:`bridged_rings` proposes a few bridge
sets (for every hole, its k-th shortest bridge); the caller partitions each and keeps the
fewest pieces, against Hertel-Mehlhorn and the 0/1 program.
"""

from __future__ import annotations

import time

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

from sprayplan.arrays import FloatArray
from sprayplan.geometry.segments import segments_cross
from sprayplan.planning.decompose import exact_dp
from sprayplan.planning.decompose.diagonals import Decomposition, Vertices, clean, faces

#: Bridge sets tried (the k-th shortest bridge of every hole, k < this) on polygons up to
#: SMALL_RING vertices; larger ones try the shortest bridges only (each try is an O(n^3)
#: exact partition).
BRIDGE_VARIANTS = 3
SMALL_RING = 32


def _bridges_from(
    poly: Polygon, hole: FloatArray, ring: FloatArray, taken: list[tuple[FloatArray, FloatArray]]
) -> list[tuple[float, int, int]]:
    """(length, hole vertex, ring vertex) of every bridge inside the polygon, shortest first."""
    h, r = len(hole), len(ring)
    hi, ri = np.repeat(np.arange(h), r), np.tile(np.arange(r), h)
    a, b = hole[hi], ring[ri]
    length = np.hypot(*(a - b).T)
    ok = length > 0
    # inside the polygon, its interior clear of the boundary (shapely's exact predicates)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    ok &= shapely.covers(poly, lines) & shapely.relate_pattern(lines, poly.boundary, "F********")
    for p, q in taken:
        ok &= ~segments_cross(a, b, p[None, :], q[None, :])
        # one bridge per point: a point visited three times confuses the angle bookkeeping
        ok &= ~np.all(b == p, axis=1) & ~np.all(b == q, axis=1)
    idx = np.flatnonzero(ok)
    order = idx[np.lexsort((ri[idx], hi[idx], length[idx]))]
    return [(float(length[k]), int(hi[k]), int(ri[k])) for k in order]


def bridged_rings(poly: Polygon) -> list[tuple[FloatArray, list[tuple[FloatArray, FloatArray]]]]:
    """Weakly simple rings (counter-clockwise, no closing point) and the bridges they use."""
    poly = orient(poly, 1.0)  # holes clockwise: the interior stays on the left of the walk
    holes = sorted(
        (np.asarray(r.coords)[:-1] for r in poly.interiors),
        key=lambda h: (-Polygon(h).area, h[0, 0], h[0, 1]),
    )
    out: list[tuple[FloatArray, list[tuple[FloatArray, FloatArray]]]] = []
    size = len(poly.exterior.coords) + sum(len(r.coords) + 1 for r in poly.interiors)
    for variant in range(BRIDGE_VARIANTS if size <= SMALL_RING else 1):
        ring = np.asarray(poly.exterior.coords)[:-1]
        taken: list[tuple[FloatArray, FloatArray]] = []
        ok = True
        for hole in holes:
            options = _bridges_from(poly, hole, ring, taken)
            if not options:
                ok = False
                break
            _, hk, rk = options[min(variant, len(options) - 1)]
            walk = np.roll(hole, -hk, axis=0)
            ring = np.vstack([ring[: rk + 1], walk, walk[:1], ring[rk : rk + 1], ring[rk + 1 :]])
            taken.append((hole[hk], ring[rk]))
        if ok and not any(np.array_equal(ring, r) for r, _ in out):
            out.append((ring, taken))
    return out


def hole_cut_partition(poly: Polygon) -> Decomposition | None:
    """Bridge the holes to the boundary, then partition the weakly simple ring exactly."""
    t0 = time.perf_counter()
    poly = clean(poly)
    best: tuple[Polygon, ...] | None = None
    for ring, bridges in bridged_rings(poly):
        n = len(ring)
        if n > exact_dp.DP_MAX_VERTICES:
            continue
        idx = np.arange(n)
        verts = Vertices(ring, (idx - 1) % n, (idx + 1) % n)
        chosen = exact_dp.dynamic_program(verts, poly)
        if chosen is None:
            continue
        extra = [LineString(b) for b in bridges]
        pieces = faces(poly, verts, chosen, extra)
        if is_partition(poly, pieces) and (best is None or len(pieces) < len(best)):
            best = pieces
    if best is None:
        return None
    return Decomposition(best, "hole_cuts", False, time.perf_counter() - t0)


def is_partition(poly: Polygon, pieces: tuple[Polygon, ...]) -> bool:
    """Convex, hole-free pieces whose areas add up to the polygon's."""
    tol = 1e-9 * max(poly.area, 1.0)
    return (
        all(not p.interiors and p.convex_hull.area - p.area <= tol for p in pieces)
        and abs(sum(p.area for p in pieces) - poly.area) <= tol
    )
