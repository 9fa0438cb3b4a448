"""The spray footprint of paths: the area within a radius of them, as a polygon.

One function for planned legs, trajectories and flown tracks alike. Its vertices lie on
the true circle, so the polygon is inscribed in the true footprint: coverage it shows is
real. ``quad_segs`` (segments per quarter circle) sets how close the polygon comes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry


def footprint(paths_m: Sequence[npt.ArrayLike], radius_m: float, quad_segs: int) -> BaseGeometry:
    """The area within ``radius_m`` of any of ``paths_m`` (each (K, 2) points, K >= 1).

    A path of one point (or of equal points) gives a disc; no path gives an empty polygon.
    """
    geoms = []
    for path in paths_m:
        pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        geoms.append(Point(pts[0]) if np.all(pts == pts[0]) else LineString(pts))
    if not geoms:
        return Polygon()
    buffered = shapely.buffer(geoms, radius_m, quad_segs=quad_segs)
    return buffered[0] if len(buffered) == 1 else shapely.union_all(buffered)
