"""Convex decomposition: exact minimum (against brute force), Hertel-Mehlhorn, holes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from shapely.geometry import LineString, MultiLineString, Polygon, box

from sprayplan.planning.decompose import (
    convex_partition,
    exact_dp,
    exact_partition,
    hertel_mehlhorn,
    integer_program_partition,
)
from tests.strategies import grid_polygons, star_polygons


def star_polygon(seed: int, n: int, spikiness: float = 0.6) -> Polygon:
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = 10 * (1 - spikiness * rng.uniform(0, 1, n))
    return Polygon(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))


def is_convex(p: Polygon) -> bool:
    return bool(p.convex_hull.area - p.area <= 1e-9 * max(p.area, 1.0))


def assert_partition(poly: Polygon, pieces: tuple[Polygon, ...]) -> None:
    assert all(is_convex(p) for p in pieces)
    assert sum(p.area for p in pieces) == pytest.approx(poly.area, rel=1e-9)
    assert shapely.union_all(pieces).symmetric_difference(poly).area <= 1e-9 * poly.area
    for a, b in itertools.combinations(pieces, 2):
        assert a.intersection(b).area <= 1e-9 * poly.area


def brute_force_minimum(poly: Polygon) -> int:
    """Fewest convex faces over all sets of non-crossing vertex-to-vertex diagonals."""
    xy = np.asarray(poly.exterior.coords)[:-1]
    n = len(xy)
    diagonals = []
    for i, j in itertools.combinations(range(n), 2):
        if (j - i) % n in (1, n - 1):
            continue
        seg = LineString([xy[i], xy[j]])
        inner = seg.interpolate(1e-7, normalized=True), seg.interpolate(1 - 1e-7, normalized=True)
        core = LineString(inner)
        if poly.contains(core) and not core.intersects(poly.exterior):
            diagonals.append(seg)
    for k in range(len(diagonals) + 1):
        for subset in itertools.combinations(diagonals, k):
            if any(a.crosses(b) for a, b in itertools.combinations(subset, 2)):
                continue
            faces = list(
                shapely.get_parts(
                    shapely.polygonize(
                        shapely.get_parts(
                            shapely.unary_union(MultiLineString([poly.exterior, *subset]))
                        )
                    )
                )
            )
            if len(faces) == k + 1 and all(is_convex(f) for f in faces):
                return k + 1
    raise AssertionError("no convex partition found")


@settings(max_examples=40, deadline=None)
@given(poly=star_polygons(5, 10))
def test_exact_matches_brute_force(poly: Polygon) -> None:
    assume(poly.is_valid and poly.area >= 1)
    result = exact_partition(poly, node_limit=100_000)
    assert result is not None and result.optimal
    assert_partition(poly, result.pieces)
    assert len(result.pieces) == brute_force_minimum(poly)


@settings(max_examples=40, deadline=None)
@given(poly=grid_polygons(3, 6))
def test_exact_matches_brute_force_with_collinear_vertices(poly: Polygon | None) -> None:
    assume(poly is not None and len(poly.exterior.coords) <= 11)
    assert poly is not None
    result = exact_partition(poly)
    assert result is not None and result.optimal
    assert_partition(poly, result.pieces)
    assert len(result.pieces) == brute_force_minimum(poly)


@pytest.mark.parametrize("seed", range(8))
def test_exact_never_worse_than_hertel_mehlhorn(seed: int) -> None:
    poly = star_polygon(seed, 16)
    hm = hertel_mehlhorn(poly)
    best = convex_partition(poly, node_limit=100_000)
    assert_partition(poly, hm.pieces)
    assert_partition(poly, best.pieces)
    assert len(best.pieces) <= len(hm.pieces)
    assert best.method == "exact" and best.optimal


def test_known_answer_l_shape_and_cross() -> None:
    ell = Polygon([(0, 0), (4, 0), (4, 1), (1, 1), (1, 4), (0, 4)])
    assert len(convex_partition(ell).pieces) == 2
    cross = Polygon(
        [
            (1, 0),
            (2, 0),
            (2, 1),
            (3, 1),
            (3, 2),
            (2, 2),
            (2, 3),
            (1, 3),
            (1, 2),
            (0, 2),
            (0, 1),
            (1, 1),
        ]
    )
    result = convex_partition(cross)
    assert_partition(cross, result.pieces)
    assert len(result.pieces) == 3 == brute_force_minimum(cross)


@pytest.mark.parametrize(
    "holes",
    [
        [box(4, 4, 6, 6)],
        [box(2, 2, 4, 4), box(6, 5, 8, 8)],
        [Polygon([(3, 3), (7, 3), (5, 4), (7, 7), (3, 7)])],
    ],
)
def test_polygons_with_holes(holes: list[Polygon]) -> None:
    poly = Polygon(box(0, 0, 10, 10).exterior, [h.exterior for h in holes])
    hm = hertel_mehlhorn(poly)
    best = convex_partition(poly, node_limit=100_000)
    assert_partition(poly, hm.pieces)
    assert_partition(poly, best.pieces)
    assert len(best.pieces) <= len(hm.pieces)
    for piece in best.pieces:
        assert not piece.interiors
        for hole in holes:
            assert piece.intersection(hole).area <= 1e-9


def test_square_hole_needs_four_pieces() -> None:
    poly = Polygon(box(0, 0, 10, 10).exterior, [box(4, 4, 6, 6).exterior])
    assert len(convex_partition(poly, node_limit=100_000).pieces) == 4


def test_convex_input_is_one_piece_and_collinear_points_are_ignored() -> None:
    square = Polygon([(0, 0), (5, 0), (10, 0), (10, 10), (0, 10)])
    result = convex_partition(square)
    assert len(result.pieces) == 1 and result.optimal


def test_holes_without_proof_say_so() -> None:
    poly = Polygon(star_polygon(1, 30).exterior, [box(-1, -1, 1, 1).exterior])
    result = convex_partition(poly, node_limit=0)
    assert not result.optimal and result.method in ("hole_cuts", "hertel_mehlhorn")
    assert "did not prove" in result.note
    assert_partition(poly, result.pieces)
    assert len(result.pieces) <= len(hertel_mehlhorn(poly).pieces)


@pytest.mark.parametrize("n", [12, 16, 20])
def test_hole_cuts_reach_the_proven_minimum(n: int) -> None:
    poly = Polygon(star_polygon(1, n).exterior, [box(-1, -1, 1, 1).exterior])
    proven = integer_program_partition(poly, node_limit=1_000_000)
    best = convex_partition(poly, node_limit=0)  # no work for the 0/1 program
    assert proven is not None
    assert_partition(poly, best.pieces)
    assert len(best.pieces) == len(proven.pieces)


def test_size_limit_falls_back_with_a_note(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(exact_dp, "DP_MAX_VERTICES", 20)
    poly = star_polygon(1, 30)
    result = convex_partition(poly)
    assert result.method == "hertel_mehlhorn" and not result.optimal
    assert "30 vertices" in result.note
    assert_partition(poly, result.pieces)


@pytest.mark.parametrize("seed", range(4))
def test_dynamic_program_agrees_with_integer_program(seed: int) -> None:
    """Two independent exact methods agree beyond what brute force can check."""
    poly = star_polygon(seed, 16)
    dp = exact_partition(poly)
    ip = integer_program_partition(poly, node_limit=1_000_000)
    assert dp is not None and ip is not None
    assert_partition(poly, dp.pieces)
    assert len(dp.pieces) == len(ip.pieces)
    assert len(dp.pieces) <= len(hertel_mehlhorn(poly).pieces)
