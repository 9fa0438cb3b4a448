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
  :data:`MILP_MAX_VERTICES` vertices and within a budget of branch-and-bound nodes;
- *Hertel-Mehlhorn* (:mod:`.hertel_mehlhorn`): at most 4x the optimum, and the fallback
  everywhere.

The parts share :mod:`.diagonals` (vertices, candidate diagonals, faces).

Every bound is on work (vertices, nodes, rounds), never on the clock: the same target
gives the same pieces on an idle or a loaded machine.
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
#: vertices), for at most MILP_FIRST_NODES nodes before the dynamic program takes over.
MILP_FIRST_REFLEX = 4
MILP_FIRST_NODES = 200
#: The 0/1 program's budget of branch-and-bound nodes for a polygon with holes (over all
#: its rounds of crossing cuts): what about 0.2 s proved on this machine.
NODE_LIMIT = 5000


def exact_partition(poly: Polygon, node_limit: int = NODE_LIMIT) -> Decomposition | None:
    """Minimum convex partition; None if it cannot be proven within the budget.

    Hole-free polygons: Keil's dynamic program (:mod:`.exact_dp`), up to
    :data:`.exact_dp.DP_MAX_VERTICES`. Polygons with holes: the 0/1 program, within
    ``node_limit`` branch-and-bound nodes.
    """
    t0 = time.perf_counter()
    poly, verts, reflex = prepared(poly)
    if not reflex.any():
        return Decomposition((poly,), "exact", True, time.perf_counter() - t0)
    if not poly.interiors:
        if reflex.sum() <= MILP_FIRST_REFLEX:
            # few reflex corners: the 0/1 program is tiny and proves in milliseconds
            quick = integer_program_partition(poly, MILP_FIRST_NODES)
            if quick is not None:
                return quick
        if len(verts.xy) > exact_dp.DP_MAX_VERTICES:
            return None
        chosen = exact_dp.dynamic_program(verts, poly)
        if chosen is None:
            return None
        return Decomposition(faces(poly, verts, chosen), "exact", True, time.perf_counter() - t0)
    return integer_program_partition(poly, node_limit)


def convex_partition(poly: Polygon, node_limit: int = NODE_LIMIT) -> Decomposition:
    """Fewest convex pieces found (see the module docstring for the methods)."""
    t0 = time.perf_counter()
    n = vertex_count(poly)
    if not poly.interiors:
        exact = exact_partition(poly, node_limit)
        if exact is not None:
            return exact
        fast = hertel_mehlhorn(poly)
        why = (
            f"{n} vertices are more than the exact method's {exact_dp.DP_MAX_VERTICES}"
            if n > exact_dp.DP_MAX_VERTICES
            else "the exact method found no partition of its degenerate outline"
        )
        return Decomposition(
            fast.pieces,
            "hertel_mehlhorn",
            False,
            fast.solve_time_s,
            note=f"{why}; Hertel-Mehlhorn used",
        )
    fast = hertel_mehlhorn(poly)
    found = [fast]
    cut = hole_cut_partition(poly)
    if cut is not None:
        found.append(cut)
    proven = integer_program_partition(poly, node_limit) if n <= MILP_MAX_VERTICES else None
    if proven is not None:
        found.append(proven)
    best = min(found, key=lambda d: (len(d.pieces), not d.optimal))
    note = (
        ""
        if best.optimal
        else (
            f"holes: the 0/1 program did not prove a minimum within {node_limit} nodes"
            if n <= MILP_MAX_VERTICES
            else f"holes: {n} vertices are too many to prove a minimum"
        )
        + f"; best of {', '.join(d.method for d in found)} kept"
    )
    return Decomposition(best.pieces, best.method, best.optimal, time.perf_counter() - t0, note)
