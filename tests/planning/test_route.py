"""Shortest paths in the transit space and the tour through the pieces."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon, box

from sprayplan.geometry.corridor import corridor
from sprayplan.planning.route import VARIANTS, PieceRoute
from sprayplan.planning.route.tour import Tour
from sprayplan.planning.sweep import sweep_piece
from sprayplan.planning.transit import TransitGraph


def test_shortest_path_rounds_an_obstacle_at_its_corners() -> None:
    space = box(0, 0, 20, 20).difference(box(8, 0, 12, 14))
    graph = TransitGraph(space)
    path = graph.path(np.array([2.0, 2.0]), np.array([18.0, 2.0]))
    assert path is not None
    expected = 2 * math.hypot(6, 12) + 4  # over the wall's two top corners
    assert LineString(path).length == pytest.approx(expected, rel=1e-9)
    assert space.buffer(1e-6).covers(LineString(path))


def test_visible_points_are_joined_directly_and_cut_off_ones_are_not() -> None:
    space = box(0, 0, 20, 20).difference(box(8, -1, 12, 21))  # two separate halves
    graph = TransitGraph(space)
    assert graph.path(np.array([1.0, 1.0]), np.array([5.0, 15.0])) is not None
    assert len(graph.path(np.array([1.0, 1.0]), np.array([5.0, 15.0]))) == 2  # type: ignore[arg-type]
    assert graph.path(np.array([1.0, 1.0]), np.array([15.0, 15.0])) is None
    paths = graph.solve(np.array([[1.0, 1.0], [5.0, 15.0], [15.0, 15.0]]))
    assert np.isfinite(paths.dist_m[0, 1]) and np.isinf(paths.dist_m[0, 2])


def test_path_under_an_l_shaped_wall_uses_its_two_lower_corners() -> None:
    # the wall reaches the top edge, so the only way east is under its foot
    space = box(0, 0, 30, 20).difference(
        Polygon([(10, 5), (20, 5), (20, 20.5), (18, 20.5), (18, 7), (10, 7)])
    )
    graph = TransitGraph(space)
    a, b = np.array([2.0, 10.0]), np.array([25.0, 18.0])
    path = graph.path(a, b)
    assert path is not None
    expected = LineString([a, (10, 5), (20, 5), b])
    assert LineString(path).length == pytest.approx(expected.length, rel=1e-12)
    assert np.allclose(path, np.asarray(expected.coords))
    assert space.buffer(1e-6).covers(LineString(path))


def test_corridor_is_the_leg_grown_by_c_with_square_ends() -> None:
    a, b = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    rect = Polygon(corridor(a, b, 0.3))
    assert rect.is_valid and rect.exterior.is_ccw
    assert rect.equals(box(-0.3, -0.3, 10.3, 0.3))
    # every corridor point is within c * sqrt(2) of the leg
    assert rect.hausdorff_distance(LineString([a, b])) == pytest.approx(0.3 * math.sqrt(2))


def test_piece_variants_fly_every_strip_once_boustrophedon() -> None:
    strips = tuple(sweep_piece(box(0, 0, 40, 19), 2.4, box(-1, -1, 41, 20)))
    assert len(strips) == 4
    for v in range(len(VARIANTS)):
        flown = PieceRoute(0, strips, v).flown()
        assert sorted(k for k, _ in flown) == [0, 1, 2, 3]
        # consecutive strips are flown in opposite directions
        for (_, p), (_, q) in itertools.pairwise(flown):
            assert np.dot(p[-1] - p[0], q[-1] - q[0]) < 0


def random_tour(rng: np.random.Generator, m: int, piece_m: float = 100.0) -> Tour:
    """Pieces of about ``piece_m`` across (their 4 corners) in a 100 m field."""
    centres = rng.uniform(0, 100, (m, 2))
    corners = centres[:, None, :] + rng.uniform(-piece_m / 2, piece_m / 2, (m, 4, 2))
    pts = np.vstack([rng.uniform(0, 100, (1, 2)), corners.reshape(-1, 2)])
    dist = np.hypot(*(pts[:, None] - pts[None, :]).transpose(2, 0, 1))
    # as for real pieces: variants come in pairs flying the same path backwards
    ends = [[(0, 3), (1, 2), (2, 1), (3, 0)] for _ in range(m)]
    turns = rng.uniform(0, 5, (m, 2))
    return Tour(dist, ends, turns[:, [0, 1, 1, 0]])


def brute_force(tour: Tour, m: int) -> float:
    return min(
        tour.cost(list(order), tour.best_variants(list(order)))
        for order in itertools.permutations(range(m))
    )


@pytest.mark.parametrize("m", [1, 2, 4, 6])
def test_small_tours_are_optimal(m: int) -> None:
    rng = np.random.default_rng(m)
    for _ in range(5):
        tour = random_tour(rng, m)
        order, var = tour.solve()
        assert sorted(order) == list(range(m))
        assert tour.cost(order, var) == pytest.approx(brute_force(tour, m), rel=1e-12)


def test_large_tour_heuristics_improve_on_nearest_neighbour() -> None:
    rng = np.random.default_rng(7)
    ratios = []
    for _ in range(8):
        tour = random_tour(rng, 7, piece_m=15.0)  # pieces small against the field
        nn = tour.nearest_neighbour()
        order, var = tour.improve(*nn)
        assert sorted(order) == list(range(7))
        got = tour.cost(order, var)
        assert got <= tour.cost(*nn) + 1e-9
        ratios.append(got / brute_force(tour, 7))
    assert float(np.median(ratios)) <= 1.05 and max(ratios) <= 1.2
