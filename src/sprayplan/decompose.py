"""Paper section II: split the target into a minimum number of convex pieces.

Pieces are cut along diagonals between the polygon's own vertices, as in Greene's and
Keil's algorithms (cuts that run straight through collinear vertices included).

**Hole-free polygons: exact.** Keil's dynamic program over diagonals
(:mod:`sprayplan.convex_dp`), O(n^3), proven minimal; up to :data:`DP_MAX_VERTICES`
vertices (about a second), past which the fast method is used with a note. With a few
reflex corners the 0/1 program below proves the minimum faster and is tried first.

**Polygons with holes** (an obstacle inside a region; NP-hard): three candidates, the
fewest pieces kept (ties: the proven one):

- *hole cuts*: chords through hole edges remove the holes, then the exact program runs
  on each hole-free part (:mod:`sprayplan.hole_cuts`);
- *0/1 program*: exact, for polygons up to :data:`MILP_MAX_VERTICES` vertices and under a
  time limit. It rests on the local criterion: diagonals split a polygon (holes allowed)
  into faces that are all convex and hole-free exactly when, at every vertex, each angle
  between consecutive incident edges is at most 180 degrees. Only reflex vertices
  constrain anything, and every diagonal of an optimal partition has a reflex endpoint
  (one between two convex vertices can be dropped). HiGHS (scipy's ``milp``) minimises
  the number of such diagonals (pieces = diagonals + 1 - holes) subject to the criterion
  at each reflex vertex and to no two chosen diagonals crossing (added lazily);
- *Hertel-Mehlhorn*: triangulate (constrained Delaunay, holes respected), then drop
  every diagonal whose removal keeps both endpoints' angles at most 180 degrees. At most
  4x the optimum, and the fallback everywhere.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
import shapely
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix, csr_matrix
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.geometry.polygon import orient

from sprayplan.convex_dp import minimum_convex_diagonals
from sprayplan.hole_cuts import bridged_rings
from sprayplan.segments import segments_cross, segments_touch

FloatArray = npt.NDArray[np.float64]

#: Angles within this of 180 degrees count as straight (collinear boundary points).
ANGLE_EPS_RAD = 1e-9
#: Near-touches of a candidate diagonal with the boundary count as touches (see
#: :func:`sprayplan.segments.segments_touch`).
TOUCH_EPS = 1e-12
#: A polygon's vertices are taken as distinct above this distance (m).
VERTEX_EPS_M = 1e-9

#: Above this many vertices the dynamic program (O(n^3) time and bytes) would take well
#: over a second; the fast method is used instead, with a note.
DP_MAX_VERTICES = 260

#: The 0/1 program is tried on polygons with holes up to this many vertices (beyond,
#: its relaxation is too weak to prove anything within a second).
MILP_MAX_VERTICES = 40

#: Hole-free polygons with at most this many reflex corners try the 0/1 program first
#: (a few variables, proven in milliseconds; the dynamic program is O(n^3) in all
#: vertices), for at most MILP_FIRST_TIME_S before the dynamic program takes over.
MILP_FIRST_REFLEX = 4
MILP_FIRST_TIME_S = 0.05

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
class _Vertices:
    """All ring vertices of a polygon, interior on the left of every ring edge."""

    xy: FloatArray  # (V, 2)
    prev: npt.NDArray[np.int64]
    next: npt.NDArray[np.int64]

    @classmethod
    def of(cls, poly: Polygon) -> _Vertices:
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

    def offset_angle(self, v: int | npt.NDArray[np.int64], w: npt.NDArray[np.int64]) -> FloatArray:
        """Angle of each direction v->w, counter-clockwise from the edge v->next(v).

        ``v`` is one vertex or one per ``w``.
        """
        base = self.xy[self.next[v]] - self.xy[v]
        d = self.xy[w] - self.xy[v]
        ang = np.arctan2(d[..., 1], d[..., 0]) - np.arctan2(base[..., 1], base[..., 0])
        return np.asarray(np.mod(ang, 2 * np.pi))


def _clean(poly: Polygon) -> Polygon:
    """Drop repeated and collinear vertices (they would be fake reflex/convex corners)."""
    cleaned = shapely.remove_repeated_points(poly, VERTEX_EPS_M).simplify(0.0)
    return orient(cleaned if isinstance(cleaned, Polygon) else poly, 1.0)


def _candidate_diagonals(
    verts: _Vertices, poly: Polygon, reflex: npt.NDArray[np.bool_] | None
) -> npt.NDArray[np.int64]:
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


def _crossing_pairs(diagonals: npt.NDArray[np.int64], xy: FloatArray) -> npt.NDArray[np.int64]:
    """(K, 2) index pairs d1 < d2 of diagonals that cross at an interior point."""
    m = len(diagonals)
    p, q = xy[diagonals[:, 0]], xy[diagonals[:, 1]]
    out = []
    chunk = max(1, 4_000_000 // max(m, 1))
    for s in range(0, m, chunk):
        sl = slice(s, min(m, s + chunk))
        hit = segments_cross(p[sl, None], q[sl, None], p[None, :], q[None, :])
        shared = (
            (diagonals[sl, None, 0] == diagonals[None, :, 0])
            | (diagonals[sl, None, 0] == diagonals[None, :, 1])
            | (diagonals[sl, None, 1] == diagonals[None, :, 0])
            | (diagonals[sl, None, 1] == diagonals[None, :, 1])
        )
        r, c = np.nonzero(hit & ~shared)
        r = r + s
        keep = r < c
        out.append(np.column_stack([r[keep], c[keep]]))
    return np.vstack(out).astype(np.int64) if out else np.zeros((0, 2), dtype=np.int64)


def _angle_rows(
    verts: _Vertices, diagonals: npt.NDArray[np.int64], reflex_idx: npt.NDArray[np.int64]
) -> tuple[csr_matrix, FloatArray]:
    """Rows A, lower bounds lb of "A x >= lb": the 180-degree rule at every reflex vertex."""
    ang = verts.interior_angle()
    at: dict[int, list[int]] = defaultdict(list)
    for d, (i, j) in enumerate(diagonals):
        at[int(i)].append(d)
        at[int(j)].append(d)
    rows, cols, vals, lbs = [], [], [], []
    r = 0
    for v in reflex_idx:
        v = int(v)
        ds = np.asarray(at.get(v, []), dtype=np.int64)
        others = np.where(diagonals[ds, 0] == v, diagonals[ds, 1], diagonals[ds, 0])
        phi = verts.offset_angle(v, others) if len(ds) else np.zeros(0)
        alpha = ang[v]
        # start directions: the boundary edge (phi = 0, always present) and each diagonal
        starts = [(-1, 0.0)] + [(int(d), float(p)) for d, p in zip(ds, phi, strict=True)]
        for s, phi_s in starts:
            if phi_s + np.pi >= alpha - ANGLE_EPS_RAD:
                continue  # the other boundary edge closes the gap
            window = ds[(phi > phi_s + ANGLE_EPS_RAD) & (phi <= phi_s + np.pi + ANGLE_EPS_RAD)]
            # sum(window) - x_s >= 0   (boundary start: sum(window) >= 1)
            for d in window:
                rows.append(r)
                cols.append(int(d))
                vals.append(1.0)
            if s >= 0:
                rows.append(r)
                cols.append(s)
                vals.append(-1.0)
                lbs.append(0.0)
            else:
                lbs.append(1.0)
            r += 1
    a = coo_matrix((vals, (rows, cols)), shape=(r, len(diagonals))).tocsr()
    return a, np.asarray(lbs, dtype=np.float64)


def _faces(
    poly: Polygon,
    verts: _Vertices,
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


def _prepared(poly: Polygon) -> tuple[Polygon, _Vertices, npt.NDArray[np.bool_]]:
    """The cleaned polygon, its vertices and which of them are reflex."""
    poly = _clean(poly)
    verts = _Vertices.of(poly)
    return poly, verts, verts.interior_angle() > np.pi + ANGLE_EPS_RAD


def _dynamic_program(verts: _Vertices, poly: Polygon) -> list[tuple[int, int]] | None:
    """Keil's program over every diagonal of a (possibly bridged) single ring."""
    n = len(verts.xy)
    every = _candidate_diagonals(verts, poly, None)
    valid = np.zeros((n, n), dtype=bool)
    valid[every[:, 0], every[:, 1]] = True
    return minimum_convex_diagonals(verts.xy, valid)


def exact_partition(poly: Polygon, time_limit_s: float = 1.0) -> Decomposition | None:
    """Minimum convex partition; None if it cannot be proven in time.

    Hole-free polygons: Keil's dynamic program (:mod:`sprayplan.convex_dp`), up to
    :data:`DP_MAX_VERTICES`. Polygons with holes: the 0/1 program, under ``time_limit_s``.
    """
    t0 = time.perf_counter()
    poly, verts, reflex = _prepared(poly)
    if not reflex.any():
        return Decomposition((poly,), "exact", True, time.perf_counter() - t0)
    if not poly.interiors:
        if reflex.sum() <= MILP_FIRST_REFLEX:
            # few reflex corners: the 0/1 program is tiny and proves in milliseconds
            quick = integer_program_partition(poly, MILP_FIRST_TIME_S)
            if quick is not None:
                return quick
        if len(verts.xy) > DP_MAX_VERTICES:
            return None
        chosen = _dynamic_program(verts, poly)
        if chosen is None:
            return None
        return Decomposition(_faces(poly, verts, chosen), "exact", True, time.perf_counter() - t0)
    return integer_program_partition(poly, time_limit_s)


def integer_program_partition(poly: Polygon, time_limit_s: float) -> Decomposition | None:
    """Minimum convex partition by the 0/1 program (holes allowed); None if not proven."""
    t0 = time.perf_counter()
    poly, verts, reflex = _prepared(poly)
    if not reflex.any():
        return Decomposition((poly,), "exact", True, time.perf_counter() - t0)
    diagonals = _candidate_diagonals(verts, poly, reflex)
    if len(diagonals) == 0:
        return None  # degenerate input (no diagonal resolves a reflex corner)
    a, lb = _angle_rows(verts, diagonals, np.flatnonzero(reflex))
    constraints = [LinearConstraint(a, lb, np.inf)]
    m = len(diagonals)
    crossings = _crossing_pairs(diagonals, verts.xy)
    partners: dict[int, list[int]] = defaultdict(list)
    for k, (d1, d2) in enumerate(crossings):
        partners[int(d1)].append(k)
        partners[int(d2)].append(k)
    active: set[int] = set()  # crossing constraints in the model, by row of ``crossings``
    c = np.ones(m)
    while True:
        left = time_limit_s - (time.perf_counter() - t0)
        if left <= 0:
            return None
        all_cons = constraints
        if active:
            pairs = crossings[sorted(active)]
            rows = np.repeat(np.arange(len(pairs)), 2)
            cut_a = csr_matrix(
                (np.ones(2 * len(pairs)), (rows, pairs.ravel())), shape=(len(pairs), m)
            )
            all_cons = [*constraints, LinearConstraint(cut_a, -np.inf, 1.0)]
        res = milp(
            c,
            constraints=all_cons,
            integrality=np.ones(m),
            bounds=Bounds(0, 1),
            options={"time_limit": left, "disp": False},
        )
        if res.status != 0 or res.x is None:
            return None
        picked = res.x > 0.5
        violated = picked[crossings[:, 0]] & picked[crossings[:, 1]] if len(crossings) else []
        if not np.any(violated):
            chosen = [(int(i), int(j)) for i, j in diagonals[picked]]
            return Decomposition(
                _faces(poly, verts, chosen), "exact", True, time.perf_counter() - t0
            )
        # Forbid, for every diagonal in a violated pair, all crossings with it at once.
        for row in np.flatnonzero(violated):
            for d in crossings[row]:
                active.update(partners[int(d)])


def hertel_mehlhorn(poly: Polygon) -> Decomposition:
    """Triangulate, then drop every diagonal not needed for convexity."""
    t0 = time.perf_counter()
    poly = _clean(poly)
    verts = _Vertices.of(poly)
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
        _faces(poly, verts, chosen), "hertel_mehlhorn", False, time.perf_counter() - t0
    )


def _vertex_count(poly: Polygon) -> int:
    return len(_Vertices.of(_clean(poly)).xy)


def _hole_cut_partition(poly: Polygon) -> Decomposition | None:
    """Bridge the holes to the boundary, then partition the weakly simple ring exactly."""
    t0 = time.perf_counter()
    poly = _clean(poly)
    best: tuple[Polygon, ...] | None = None
    for ring, bridges in bridged_rings(poly):
        n = len(ring)
        if n > DP_MAX_VERTICES:
            continue
        idx = np.arange(n)
        verts = _Vertices(ring, (idx - 1) % n, (idx + 1) % n)
        chosen = _dynamic_program(verts, poly)
        if chosen is None:
            continue
        extra = [LineString(b) for b in bridges]
        pieces = _faces(poly, verts, chosen, extra)
        if _is_partition(poly, pieces) and (best is None or len(pieces) < len(best)):
            best = pieces
    if best is None:
        return None
    return Decomposition(best, "hole_cuts", False, time.perf_counter() - t0)


def _is_partition(poly: Polygon, pieces: tuple[Polygon, ...]) -> bool:
    """Convex, hole-free pieces whose areas add up to the polygon's."""
    tol = 1e-9 * max(poly.area, 1.0)
    return (
        all(not p.interiors and p.convex_hull.area - p.area <= tol for p in pieces)
        and abs(sum(p.area for p in pieces) - poly.area) <= tol
    )


def convex_partition(poly: Polygon, time_limit_s: float = 1.0) -> Decomposition:
    """Fewest convex pieces found (see the module docstring for the methods)."""
    t0 = time.perf_counter()
    n = _vertex_count(poly)
    if not poly.interiors:
        exact = exact_partition(poly, time_limit_s)
        if exact is not None:
            return exact
        fast = hertel_mehlhorn(poly)
        return Decomposition(
            fast.pieces,
            "hertel_mehlhorn",
            False,
            fast.solve_time_s,
            note=f"{n} vertices are more than the exact method's {DP_MAX_VERTICES}; "
            "Hertel-Mehlhorn used",
        )
    fast = hertel_mehlhorn(poly)
    found = [fast]
    cut = _hole_cut_partition(poly)
    if cut is not None:
        found.append(cut)
    proven = integer_program_partition(poly, time_limit_s) if n <= MILP_MAX_VERTICES else None
    if proven is not None:
        found.append(proven)
    best = min(found, key=lambda d: (len(d.pieces), not d.optimal))
    note = (
        ""
        if best.optimal
        else (
            f"holes: the 0/1 program did not prove a minimum within {time_limit_s:g} s"
            if n <= MILP_MAX_VERTICES
            else f"holes: {n} vertices are too many to prove a minimum"
        )
        + f"; best of {', '.join(d.method for d in found)} kept"
    )
    return Decomposition(best.pieces, best.method, best.optimal, time.perf_counter() - t0, note)
