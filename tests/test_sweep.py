"""Strips of width <= 2R and covering centre-line legs on convex pieces."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, MultiPoint, Polygon, box

from sprayplan.sweep import best_sweep_angle, cut_strips, strip_count, width_at


def min_width(piece: Polygon) -> float:
    return min(width_at(piece, a) for a in np.linspace(0, math.pi, 3601))


convex_pieces = st.lists(
    st.tuples(st.floats(0, 60), st.floats(0, 40)), min_size=3, max_size=12
).map(lambda pts: MultiPoint(pts).convex_hull)


@settings(max_examples=200, deadline=None)
@given(piece=convex_pieces, r_m=st.floats(0.5, 5.0))
def test_strips_cover_the_piece_exactly(piece: object, r_m: float) -> None:
    if not isinstance(piece, Polygon) or piece.area < 1.0:
        return
    angle = best_sweep_angle(piece, r_m)
    strips = cut_strips(piece, angle, r_m)
    # the strip count is the minimum over all directions: ceil(min width / 2R)
    assert len(strips) == strip_count(piece, angle, r_m)
    assert len(strips) == max(1, math.ceil(min_width(piece) / (2 * r_m) - 1e-6))
    covered = shapely.union_all(
        [
            LineString(s.leg_m).buffer(r_m, quad_segs=64)
            if s.leg_m[0].tolist() != s.leg_m[1].tolist()
            else shapely.Point(s.leg_m[0]).buffer(r_m, quad_segs=64)
            for s in strips
        ]
    )
    # polygonal buffers are inscribed in the true footprint: allow their chord error only
    missed = piece.difference(covered.buffer(r_m * (1 - math.cos(math.pi / 256)) + 1e-9))
    assert missed.area <= 1e-6 * piece.area
    assert sum(s.polygon.area for s in strips) == pytest.approx(piece.area, rel=1e-9)
    # (legs may still run past a slanted strip end; clipping them is the next step)


def test_rectangle_is_swept_along_its_long_side() -> None:
    rect = box(0, 0, 100, 24)
    angle = best_sweep_angle(rect, 2.4)
    assert angle == pytest.approx(0.0)
    strips = cut_strips(rect, angle, 2.4)
    assert len(strips) == 5
    for s in strips:
        (x0, _), (x1, _) = sorted(s.leg_m.tolist())
        assert x0 == pytest.approx(0.0, abs=1e-9) and x1 == pytest.approx(100.0, abs=1e-9)
