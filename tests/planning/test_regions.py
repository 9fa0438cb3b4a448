"""Clusters, regions and the sprayable target (paper section II)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import pdist
from shapely.geometry import MultiPoint, Point

from sprayplan.mission import load_mission
from sprayplan.planning.regions import (
    MIN_POINT_REGION_RADIUS_M,
    build_regions,
    build_targets,
    cluster_points,
)
from tests.conftest import MISSIONS


def brute_force_labels(points: np.ndarray, distance: float) -> np.ndarray:
    if len(points) == 1:
        return np.zeros(1, dtype=np.int64)
    tree = linkage(pdist(points), method="single")
    return np.asarray(fcluster(tree, t=distance, criterion="distance"))


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    pairs_a = {(x, y) for x, y in zip(a, b, strict=True)}
    return len(pairs_a) == len(set(a)) == len(set(b))


coords = st.floats(-50, 50, allow_nan=False).map(lambda v: round(v, 1))


@settings(max_examples=200, deadline=None)
@given(
    points=arrays(np.float64, st.tuples(st.integers(1, 60), st.just(2)), elements=coords),
    distance=st.floats(0.5, 20),
)
def test_single_linkage_matches_brute_force(points: np.ndarray, distance: float) -> None:
    labels = cluster_points(points, distance)
    assert same_partition(labels, brute_force_labels(points, distance))
    # numbered 0, 1, ... by first appearance
    _, first = np.unique(labels, return_index=True)
    assert list(labels[np.sort(first)]) == list(range(labels.max() + 1))


def test_collinear_and_duplicate_points() -> None:
    pts = np.array([[0, 0], [1, 1], [1, 1], [2, 2], [10, 10], [11, 11.0]])
    labels = cluster_points(pts, 1.5)
    assert labels.tolist() == [0, 0, 0, 0, 1, 1]


def test_regions_contain_their_points_and_small_clusters_are_discs() -> None:
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.normal([0, 0], 2, (40, 2)), [[50, 50]], [[80, 0], [82, 0]]])
    labels = cluster_points(pts, 8.0)
    regions = build_regions(pts, labels, "convex", 0.3, 0.0)
    assert [r.point_count for r in regions] == [40, 1, 2]
    for region in regions:
        mine = pts[labels == region.cluster]
        assert region.polygon.buffer(1e-9).contains(MultiPoint(mine))
    disc = regions[1].polygon
    assert disc.area == pytest.approx(np.pi * MIN_POINT_REGION_RADIUS_M**2, rel=0.02)
    capsule = regions[2].polygon
    assert capsule.area == pytest.approx(2 * 2 * MIN_POINT_REGION_RADIUS_M + disc.area, rel=0.02)


def test_concave_region_is_smaller_than_hull() -> None:
    spec = load_mission(MISSIONS / "concave.yaml")
    labels = cluster_points(spec.infected_points_m, spec.planning.cluster_distance_m)
    concave = build_regions(spec.infected_points_m, labels, "concave", 0.2, 1.5)
    convex = build_regions(spec.infected_points_m, labels, "convex", 0.2, 1.5)
    assert len(concave) == len(convex) == 2
    for a, b in zip(concave, convex, strict=True):
        assert a.polygon.area < 0.7 * b.polygon.area
        assert a.polygon.buffer(1e-6).contains(
            MultiPoint(spec.infected_points_m[labels == a.cluster])
        )


@pytest.mark.parametrize("mission", sorted(MISSIONS.glob("*.yaml")), ids=lambda p: p.stem)
def test_target_invariants(mission: Path) -> None:
    spec = load_mission(mission)
    targets = build_targets(spec)
    target = targets.target
    tol = 1e-6 * max(target.area, 1.0)
    assert target.area > 0
    assert target.difference(spec.field).area <= tol
    for ob in spec.obstacles:
        assert target.intersection(ob.polygon).area <= tol
    e = spec.vehicle.tracking_tolerance_m
    for zone in spec.no_spray_zones:
        keep = zone.buffer_m + spec.vehicle.spray_radius_m + e
        assert target.distance(zone.polygon) >= keep - 1e-2 * keep  # chord error of the buffer
    # every part of the regions is either target or reported
    wanted = shapely.union_all([r.polygon for r in targets.regions])
    accounted = target.area + targets.unsprayable_area_m2 + targets.zone_corners.area
    assert accounted == pytest.approx(wanted.area, rel=1e-6)
    # the target is within reach of the spray-leg space, which is inside free space
    assert target.difference(targets.spray_leg_space.buffer(spec.sweep_half_width_m)).area <= tol
    assert targets.spray_leg_space.difference(targets.free_space).area <= 1e-9


def test_no_spray_buffer_is_reported() -> None:
    spec = load_mission(MISSIONS / "nospray.yaml")
    targets = build_targets(spec)
    (lost,) = [u for u in targets.unsprayable if u.reason == "no_spray_buffer"]
    assert lost.area_m2 > 100
    pond = spec.no_spray_zones[0].polygon
    assert lost.geometry.distance(pond) < spec.vehicle.spray_radius_m + 5.3


def test_region_inside_obstacle_is_reported() -> None:
    spec = load_mission(MISSIONS / "demo.yaml")
    targets = build_targets(spec)
    reasons = {u.reason for u in targets.unsprayable}
    assert reasons <= {"inside_obstacle", "unreachable", "outside_field"}
    for u in targets.unsprayable:
        if u.reason == "inside_obstacle":
            assert any(u.geometry.intersects(ob.polygon) for ob in spec.obstacles)
    assert not targets.target.intersects(Point(-100, -100))
