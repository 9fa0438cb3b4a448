"""The geometric plan's guarantees: coverage, containment, minimal pieces, bad geometry."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from shapely.geometry import LineString, Point, Polygon, box

from sprayplan.errors import PlanningError
from sprayplan.flight.followable import followable_path
from sprayplan.flight.resume import resume_from
from sprayplan.mission import MissionSpec, load_mission
from sprayplan.planning.coverage import CoveragePlan, check_plan, plan_coverage
from sprayplan.planning.sweep import FOOTPRINT_QUAD_SEGS, leg_footprint, strip_count, width_at
from tests.conftest import MISSIONS
from tests.strategies import TEMPLATE, make_spec, scenes


def assert_plan_guarantees(plan: CoveragePlan) -> None:
    spec = plan.spec
    r_m = spec.sweep_half_width_m
    c = spec.vehicle.corridor_half_width_m
    checks = check_plan(plan)
    assert checks.ok, checks
    # coverage of the sprayable target, to 1e-6 of its area
    assert checks.coverage_ratio >= 1 - 1e-6
    # ... and it stays when the vehicle's track is anywhere within c of each leg
    rng = np.random.default_rng(0)
    spray = [leg for leg in plan.route.legs if leg.kind == "SPRAY"]
    shifted = []
    for leg in spray:
        off = rng.uniform(-1, 1, (2, 2))
        off *= c / np.maximum(np.linalg.norm(off, axis=1, keepdims=True), 1e-12)
        # the true disc of R + c (a polygon round it: an inscribed one dips a few mm
        # inside it, which a shift of c can bring onto the target's edge)
        reach = (r_m + c) / math.cos(math.pi / (4 * FOOTPRINT_QUAD_SEGS))
        shifted.append(leg_footprint(np.array([leg.start_m, leg.end_m]) + off, reach))
    missed = plan.sprayable.difference(shapely.union_all(shifted))
    assert missed.area <= 1e-6 * max(plan.sprayable.area, 1.0)
    # pieces: convex, disjoint, their union is the target
    pieces = [p.polygon for p in plan.pieces]
    for p in pieces:
        assert p.convex_hull.area - p.area <= 1e-9 * max(p.area, 1.0)
    for a, b in itertools.combinations(pieces, 2):
        assert a.intersection(b).area <= 1e-7
    union = shapely.union_all(pieces)
    assert (
        union.symmetric_difference(plan.targets.target).area <= 1e-6 * plan.targets.target_area_m2
    )
    # strips: ceil(width / 2R) at the chosen (edge) direction, which is the minimum
    for p in plan.pieces:
        assert len(p.strips) == strip_count(p.polygon, p.angle_rad, r_m)
        if spec.planning.sweep_angle_deg != "auto":
            continue
        xy = np.asarray(p.polygon.exterior.coords)
        edges = np.arctan2(*np.diff(xy, axis=0)[:, ::-1].T)
        best = min(math.ceil(width_at(p.polygon, float(a)) / (2 * r_m) - 1e-9) for a in edges)
        assert len(p.strips) == max(1, best)
    # legs: one connected path from home back to home; every corridor in free space, but
    # the join legs' (from home to open ground), which keep the vehicle out of obstacles
    legs = plan.route.legs
    assert np.allclose(legs[0].start_m, spec.home_m) and np.allclose(legs[-1].end_m, spec.home_m)
    for a, b in itertools.pairwise(legs):
        assert np.allclose(a.end_m, b.start_m, atol=1e-9)
    free = plan.targets.free_space.buffer(1e-6)
    assert all(free.covers(Polygon(leg.corridor_m)) for leg in legs if not leg.join)
    joins = [leg for leg in legs if leg.join]
    assert all(leg.kind == "TRANSIT" for leg in joins)
    e = spec.vehicle.tracking_tolerance_m
    for leg in joins:
        for a in spec.obstacles:
            assert Polygon(leg.corridor_m).distance(a.polygon) >= e - 1e-6
    leg_space = plan.targets.spray_leg_space.buffer(1e-6)
    for leg in spray:
        geom = LineString([leg.start_m, leg.end_m]) if leg.length_m > 0 else Point(leg.start_m)
        assert leg_space.covers(geom)
    # what is unsprayable plus what is sprayable is every region inside the field
    regions = shapely.union_all([r.polygon for r in plan.targets.regions])
    accounted = plan.sprayable.area + sum(u.area_m2 for u in plan.unsprayable)
    assert accounted == pytest.approx(regions.area, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("name", ["demo", "concave", "geodetic", "nospray", "geojson"])
def test_repository_missions_plan_with_every_guarantee(name: str) -> None:
    plan = plan_coverage(load_mission(MISSIONS / f"{name}.yaml"))
    assert_plan_guarantees(plan)


def test_demo_has_a_hole_and_an_overlap_and_minimal_pieces() -> None:
    plan = plan_coverage(TEMPLATE)
    assert any(part.interiors for part in plan.targets.target.geoms)  # the pump house
    reasons = {u.reason for u in plan.unsprayable}
    assert "inside_obstacle" in reasons  # the barn corner
    assert all(d.optimal for d in plan.decompositions)


# --- generated fields ---------------------------------------------------------------


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(spec=scenes())
def test_generated_scenes_keep_every_guarantee(spec: MissionSpec) -> None:
    assume(len(spec.infected_points_m) > 0)
    try:
        plan = plan_coverage(spec)
    except PlanningError as exc:
        # allowed only with a clear reason: nothing sprayable, or cut off from home
        assert (
            "nothing can be sprayed" in str(exc)
            or "no obstacle-free path" in str(exc)
            or ("home" in str(exc))
        )
        return
    assert_plan_guarantees(plan)


# --- bad geometry ---------------------------------------------------------------------


def cluster(cx: float, cy: float, n: int = 30, spread: float = 3.0) -> np.ndarray:
    return np.random.default_rng(1).normal([cx, cy], spread, (n, 2))


def test_region_inside_an_obstacle_is_reported() -> None:
    spec = make_spec(
        box(0, 0, 100, 60),
        [box(40, 20, 70, 50)],
        np.vstack([cluster(55, 35, spread=1.0), cluster(15, 30)]),
        (2, 2),
    )
    plan = plan_coverage(spec)
    lost = [u for u in plan.unsprayable if u.reason == "inside_obstacle"]
    assert lost and lost[0].geometry.within(box(40, 20, 70, 50).buffer(1e-6))
    assert_plan_guarantees(plan)


def test_only_region_inside_an_obstacle_is_a_planning_error() -> None:
    spec = make_spec(box(0, 0, 100, 60), [box(40, 20, 70, 50)], cluster(55, 35, spread=1.0), (2, 2))
    with pytest.raises(PlanningError, match=r"nothing can be sprayed.*inside_obstacle"):
        plan_coverage(spec)


def test_home_too_close_to_an_obstacle_to_take_off_is_a_planning_error() -> None:
    spec = make_spec(box(0, 0, 100, 60), [box(10, 10, 20, 20)], cluster(60, 30), (20.5, 15))
    with pytest.raises(PlanningError, match=r"home \[20.5, 15.0\] is 0.50 m from an obstacle"):
        plan_coverage(spec)


@pytest.mark.parametrize(
    ("home", "outside_m"),
    [((0.0, 0.0), 0.0), ((1.0, 1.0), 0.0), ((21.0, 15.0), 0.0), ((-20.0, 30.0), 20.0)],
    ids=["field-corner", "at-the-edge", "beside-an-obstacle", "on-the-track-outside"],
)
def test_a_home_where_clearances_do_not_hold_joins_open_ground_by_the_shortest_way(
    home: tuple[float, float], outside_m: float
) -> None:
    spec = make_spec(box(0, 0, 100, 60), [box(10, 10, 20, 20)], cluster(60, 30), home)
    plan = plan_coverage(spec)
    assert_plan_guarantees(plan)
    join = plan.home_join
    assert join.outside_field_m == pytest.approx(outside_m)
    assert np.allclose(join.path_m[0], home) and len(join.path_m) == 2
    # straight to the nearest point of the transit space: nothing shorter reaches it
    nearest = plan.targets.transit_space.distance(Point(home))
    assert join.length_m == pytest.approx(nearest, abs=1e-6)
    assert plan.targets.transit_space.buffer(1e-6).covers(Point(join.path_m[-1]))
    route = plan.route
    assert [leg.join for leg in route.legs[:1]] == [True] and route.legs[-1].join
    assert sum(leg.join for leg in route.legs) == 2
    assert join.min_clearance_m >= spec.vehicle.tracking_tolerance_m


def test_a_home_in_a_narrow_pocket_leaves_it_by_its_mouth_not_through_its_wall() -> None:
    # a slot 2 m wide with 0.5 m walls: the nearest open ground is across the closed end
    slot = box(43.5, 20, 46.5, 40).difference(box(44, 19, 46, 39.5))
    spec = make_spec(box(0, 0, 100, 60), [slot], cluster(75, 30), (45.0, 38.5))
    plan = plan_coverage(spec)
    assert_plan_guarantees(plan)
    path = plan.home_join.path_m
    assert path[-1][1] < 20.0  # out through the mouth at y = 20, not over the wall
    assert LineString(path).distance(slot) >= spec.vehicle.tracking_tolerance_m


def test_no_free_path_between_home_and_a_piece_is_a_planning_error() -> None:
    wall = box(48, -1, 52, 61)  # splits the field in two
    spec = make_spec(box(0, 0, 100, 60), [wall], cluster(75, 30), (5, 5))
    with pytest.raises(PlanningError, match="no obstacle-free path from home to piece"):
        plan_coverage(spec)


def test_target_narrower_than_a_corridor_is_reported_not_dropped() -> None:
    # a cluster squeezed into a 1 m gap between two obstacles: legs cannot enter the gap
    obstacles = [box(40, 0, 60, 29.5), box(40, 30.5, 60, 60)]
    points = np.column_stack([np.linspace(44, 56, 20), np.full(20, 30.0)])
    spec = make_spec(box(0, 0, 100, 60), obstacles, np.vstack([points, cluster(15, 30)]), (2, 2))
    plan = plan_coverage(spec)
    unreachable = [u for u in plan.unsprayable if u.reason == "unreachable"]
    assert unreachable and sum(u.area_m2 for u in unreachable) > 1.0
    assert_plan_guarantees(plan)


def test_fixed_sweep_bearing_is_honoured() -> None:
    spec = make_spec(box(0, 0, 100, 60), [], cluster(50, 30, spread=6), (2, 2), sweep_angle_deg=0.0)
    plan = plan_coverage(spec)
    # bearing 0 (north): the sweep direction is pi/2 from east, and the longest leg of
    # every strip runs north-south
    assert all(abs(p.angle_rad - math.pi / 2) < 1e-9 for p in plan.pieces)
    for p in plan.pieces:
        for s in p.strips:
            steps = np.diff(s.path_m, axis=0)
            if len(steps):
                longest = steps[np.argmax(np.hypot(*steps.T))]
                assert abs(longest[0]) <= 1e-9 * np.hypot(*longest)
    assert_plan_guarantees(plan)


def test_every_strip_is_entered_straight_along_its_line_after_a_free_lead_in() -> None:
    """The leg before each strip runs along the strip's own line, up to ``lead_in_m`` long,
    inside the transit space (so the turn onto the strip is behind the vehicle when the
    spray starts); most strips of the demo get the whole lead-in."""
    plan = plan_coverage(TEMPLATE)
    legs = plan.route.legs
    graph_space = plan.targets.transit_space
    lead = TEMPLATE.planning.lead_in_m
    full = entered = 0
    for k, leg in enumerate(legs):
        if leg.kind != "SPRAY" or k == 0 or legs[k - 1].kind != "TRANSIT" or leg.length_m == 0:
            continue
        entered += 1
        before = legs[k - 1]
        u = (leg.end_m - leg.start_m) / leg.length_m
        d = before.end_m - before.start_m
        if before.length_m <= lead + 1e-9 and abs(u[0] * d[1] - u[1] * d[0]) < 1e-9:
            assert float(np.dot(u, d)) > 0
            assert graph_space.buffer(1e-6).covers(LineString([before.start_m, before.end_m]))
            full += before.length_m >= lead - 1e-9
    assert entered > 10 and full >= 0.8 * entered


def test_a_resumed_flight_leaves_home_by_the_same_join_and_keeps_every_guarantee() -> None:
    spec = make_spec(box(0, 0, 100, 60), [box(10, 10, 20, 20)], cluster(60, 30), (-15.0, 5.0))
    plan = plan_coverage(spec)
    path, schedule, _ = followable_path(plan)
    resumed = resume_from(plan, path, schedule, 3)
    route = resumed.plan.route
    assert np.allclose(route.join_m, plan.route.join_m)
    assert route.legs[0].join and route.legs[-1].join
    assert np.allclose(route.legs[0].start_m, (-15.0, 5.0))
    assert check_plan(resumed.plan).corridors_outside_free_space == 0


def test_a_no_spray_buffer_costs_little_beyond_its_exact_distance() -> None:
    """Buffers are cut with mitred corners (fewer pieces); the slivers between the mitre
    and the true round offset are sprayed where the strips reach them anyway."""
    spec = load_mission(MISSIONS / "nospray.yaml")
    plan = plan_coverage(spec)
    assert_plan_guarantees(plan)
    (zone,) = spec.no_spray_zones
    d = zone.buffer_m + spec.vehicle.spray_radius_m + spec.vehicle.tracking_tolerance_m
    assert plan.sprayable.distance(zone.polygon) >= d - 1e-6  # nothing forbidden
    corners = plan.targets.zone_corners.area
    assert corners > 10.0  # the mitre cuts ~14 m² here
    assert plan.sprayable.area - plan.targets.target.area > 0.75 * corners
    true_offset = zone.polygon.buffer(d, quad_segs=64)  # inscribed: a hair inside the truth
    lost = [u for u in plan.unsprayable if u.reason == "no_spray_buffer"]
    beyond = sum(u.geometry.difference(true_offset).area for u in lost)
    assert beyond < 0.25 * corners
