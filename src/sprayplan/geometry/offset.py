"""Growing an area by at least a distance, robustly.

A mitred offset is the cheapest superset of the exact (round) offset: one vertex per
corner. GEOS can return it self-intersecting where many thin parts meet (a field's union
of corridors did: "TopologyException: side location conflict" in the next union), so a
mitred result that is not valid is replaced by a round offset whose chords lie outside
the true arcs (vertices at ``distance / cos(half a step)``): valid, and still a superset.
"""

from __future__ import annotations

import math

from shapely.geometry.base import BaseGeometry

#: Segments per quarter circle of the fallback's arcs.
FALLBACK_QUAD_SEGS = 4


def grown_at_least(
    geometry: BaseGeometry, distance_m: float, mitre_limit: float = 5.0
) -> BaseGeometry:
    """``geometry`` grown by at least ``distance_m`` everywhere (mitred corners, clipped
    at ``mitre_limit``), always a valid geometry."""
    if distance_m <= 0:
        return geometry
    grown = geometry.buffer(distance_m, join_style="mitre", mitre_limit=mitre_limit)
    if grown.is_valid:
        return grown
    # GEOS may round a corner's segment count up by half a step: a full step's cosine
    step = math.pi / (2 * FALLBACK_QUAD_SEGS)
    return geometry.buffer(distance_m / math.cos(step), quad_segs=FALLBACK_QUAD_SEGS)
