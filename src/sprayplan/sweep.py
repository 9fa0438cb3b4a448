"""Paper section IV (first part): strips of width at most 2R across a convex piece.

For a convex piece the number of strips at sweep direction theta is
ceil(width(theta) / 2R), and the minimum width of a convex polygon is attained with the
strips parallel to one of its edges (rotating calipers), so :func:`best_sweep_angle` tries
exactly the edge directions. The n strips are spread evenly (each width/n <= 2R wide),
which leaves slack at the strip ends instead of an overlapping last strip.

:func:`covering_leg` gives the shortest segment on a strip's centre line whose footprint
of radius R covers the whole strip: a point at lateral offset d from the line is covered
by a leg reaching within sqrt(R^2 - d^2) of it along the line, and x + sqrt(R^2 - d^2) is
concave along any edge, so the extreme over the (convex) strip is attained at a vertex.
That replaces the paper's construction of M and Q (points at distance R from the farthest
vertices) with an exact bound. Clipping legs to the spray-leg space and bending their ends
(the paper's M N P Q) is the next step (docs/coverage-design.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from shapely.geometry import Polygon, box
from shapely.geometry.polygon import orient

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class Strip:
    """One strip: its polygon, the sweep direction and the covering centre-line leg."""

    polygon: Polygon
    angle_rad: float  # sweep direction, counter-clockwise from east
    leg_m: FloatArray  # (2, 2) start and end of the leg, [east_m, north_m]


def _rotate(xy: FloatArray, angle_rad: float) -> FloatArray:
    """Coordinates in the frame whose x axis points along ``angle_rad``."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(xy @ np.array([[c, -s], [s, c]]))


def _unrotate(uv: FloatArray, angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(uv @ np.array([[c, s], [-s, c]]))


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
    angles = np.mod(np.arctan2(d[:, 1], d[:, 0]), math.pi)
    best = min(
        (strip_count(piece, float(a), r_m), width_at(piece, float(a)), round(float(a), 12))
        for a in angles
    )
    return best[2]


def covering_leg(strip_uv: FloatArray, centre_v: float, r_m: float) -> FloatArray:
    """(2, 2) [u, v] ends of the shortest centre-line leg covering the strip polygon."""
    u, v = strip_uv[:, 0], strip_uv[:, 1]
    reach = np.sqrt(np.maximum(r_m * r_m - (v - centre_v) ** 2, 0.0))
    start, end = float(np.min(u + reach)), float(np.max(u - reach))
    if start > end:  # a strip shorter than its footprint: one point covers it
        start = end = 0.5 * (start + end)
    return np.array([[start, centre_v], [end, centre_v]])


def cut_strips(piece: Polygon, angle_rad: float, r_m: float) -> list[Strip]:
    """The piece cut into evenly spread strips across the sweep direction, with legs."""
    uv = _rotate(np.asarray(piece.exterior.coords), angle_rad)
    rotated = Polygon(uv)
    u0, v0, u1, v1 = rotated.bounds
    n = strip_count(piece, angle_rad, r_m)
    edges = np.linspace(v0, v1, n + 1)
    strips = []
    for k in range(n):
        part = rotated.intersection(box(u0 - 1.0, edges[k], u1 + 1.0, edges[k + 1]))
        if not isinstance(part, Polygon) or part.is_empty:
            continue
        part_uv = np.asarray(part.exterior.coords)
        leg_uv = covering_leg(part_uv, 0.5 * (edges[k] + edges[k + 1]), r_m)
        strips.append(
            Strip(Polygon(_unrotate(part_uv, angle_rad)), angle_rad, _unrotate(leg_uv, angle_rad))
        )
    return strips
