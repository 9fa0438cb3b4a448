"""Paper section II: split the target into a minimum number of convex pieces.

Pieces are cut along diagonals between the polygon's own vertices, as in Greene's and
Keil's algorithms (cuts that run straight through collinear vertices included).

**Hole-free polygons: exact.** Keil's dynamic program over diagonals
(:mod:`.exact_dp`), O(n^3), proven minimal; up to :data:`.exact_dp.DP_MAX_VERTICES`
vertices (about a second), past which the fast method is used with a note. With a few
reflex corners the 0/1 program below proves the minimum faster and is tried first.

**Polygons with holes** (an obstacle inside a region; NP-hard): three candidates, the
fewest pieces kept (ties: the proven one):

- *hole cuts*: chords through hole edges remove the holes, then the exact program runs
  on each hole-free part (:mod:`.hole_cuts`);
- *0/1 program* (:mod:`.integer_program`): exact, for polygons up to
  :data:`MILP_MAX_VERTICES` vertices and under a time limit;
- *Hertel-Mehlhorn* (:mod:`.hertel_mehlhorn`): at most 4x the optimum, and the fallback
  everywhere.

The parts share :mod:`.diagonals` (vertices, candidate diagonals, faces).
"""

from __future__ import annotations

import time

from shapely.geometry import Polygon

from sprayplan.planning.decompose import exact_dp
from sprayplan.planning.decompose.diagonals import (
    Decomposition,
    Method,
    faces,
    prepared,
    vertex_count,
)
from sprayplan.planning.decompose.hertel_mehlhorn import hertel_mehlhorn
from sprayplan.planning.decompose.hole_cuts import hole_cut_partition
from sprayplan.planning.decompose.integer_program import integer_program_partition

__all__ = [
    "Decomposition",
    "Method",
    "convex_partition",
    "exact_partition",
    "hertel_mehlhorn",
    "integer_program_partition",
]

#: The 0/1 program is tried on polygons with holes up to this many vertices (beyond,
#: its relaxation is too weak to prove anything within a second).
MILP_MAX_VERTICES = 40

#: Hole-free polygons with at most this many reflex corners try the 0/1 program first
#: (a few variables, proven in milliseconds; the dynamic program is O(n^3) in all
#: vertices), for at most MILP_FIRST_TIME_S before the dynamic program takes over.
MILP_FIRST_REFLEX = 4
MILP_FIRST_TIME_S = 0.05


def exact_partition(poly: Polygon, time_limit_s: float = 1.0) -> Decomposition | None:
    """Minimum convex partition; None if it cannot be proven in time.

    Hole-free polygons: Keil's dynamic program (:mod:`.exact_dp`), up to
    :data:`.exact_dp.DP_MAX_VERTICES`. Polygons with holes: the 0/1 program, under ``time_limit_s``.
    """
    t0 = time.perf_counter()
    poly, verts, reflex = prepared(poly)
    if not reflex.any():
        return Decomposition((poly,), "exact", True, time.perf_counter() - t0)
    if not poly.interiors:
        if reflex.sum() <= MILP_FIRST_REFLEX:
            # few reflex corners: the 0/1 program is tiny and proves in milliseconds
            quick = integer_program_partition(poly, MILP_FIRST_TIME_S)
            if quick is not None:
                return quick
        if len(verts.xy) > exact_dp.DP_MAX_VERTICES:
            return None
        chosen = exact_dp.dynamic_program(verts, poly)
        if chosen is None:
            return None
        return Decomposition(faces(poly, verts, chosen), "exact", True, time.perf_counter() - t0)
    return integer_program_partition(poly, time_limit_s)


def convex_partition(poly: Polygon, time_limit_s: float = 1.0) -> Decomposition:
    """Fewest convex pieces found (see the module docstring for the methods)."""
    t0 = time.perf_counter()
    n = vertex_count(poly)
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
            note=f"{n} vertices are more than the exact method's {exact_dp.DP_MAX_VERTICES}; "
            "Hertel-Mehlhorn used",
        )
    fast = hertel_mehlhorn(poly)
    found = [fast]
    cut = hole_cut_partition(poly)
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
