"""The geometric plan: infected points -> target -> convex pieces -> strip paths -> route.

Stages (each its own module, typed dataclasses between them):
:mod:`.regions` (clusters, regions, free/transit/spray-leg space, target),
:mod:`.decompose` (minimum convex pieces), :mod:`.sweep` (strips and their paths),
:mod:`.transit` and :mod:`.route` (the tour and its legs). Parts of the target that no
strip path reaches are moved to the unsprayable list (reason ``unreachable``) so the
rest, :attr:`CoveragePlan.sprayable`, is covered completely by the SPRAY legs' footprints
of radius R, which :func:`check_plan` verifies.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from sprayplan.errors import PlanningError
from sprayplan.geometry.corridor import corridor_reach_m
from sprayplan.mission.model import MissionSpec
from sprayplan.planning.decompose import NODE_LIMIT, Decomposition, convex_partition
from sprayplan.planning.home_join import HomeJoin, join_home
from sprayplan.planning.regions import (
    DUST_AREA_M2,
    Targets,
    Unsprayable,
    as_multipolygon,
    build_targets,
)
from sprayplan.planning.route import Route, plan_route
from sprayplan.planning.sweep import LegSpace, StripPath, leg_footprint, sweep_piece
from sprayplan.planning.transit import TransitGraph

#: Branch-and-bound nodes per target part with holes for proving a minimum partition.
#: Holes make the problem NP-hard; past this the best of the hole cuts and
#: Hertel-Mehlhorn is kept, with a note in the report. A bound on work, not on time: the
#: plan is the same on a loaded machine.
DECOMPOSE_NODE_LIMIT = NODE_LIMIT

Progress = Callable[[str], None]


@dataclass(frozen=True, slots=True, eq=False)
class Piece:
    """A convex piece of the target and its strips."""

    index: int
    polygon: Polygon
    target_part: int  # which polygon of the target it came from
    angle_rad: float  # sweep direction, counter-clockwise from east
    strips: tuple[StripPath, ...]


@dataclass(frozen=True, slots=True, eq=False)
class CoveragePlan:
    """Everything the geometric planner decided, in local ENU metres."""

    spec: MissionSpec
    targets: Targets
    decompositions: tuple[Decomposition, ...]  # one per target part
    pieces: tuple[Piece, ...]
    route: Route
    sprayable: MultiPolygon  # the target minus what no strip path reaches
    unsprayable: tuple[Unsprayable, ...]
    home_join: HomeJoin  # how the route gets from home into the transit space
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def strip_count(self) -> int:
        return sum(len(p.strips) for p in self.pieces)


def sweep_angle_rad(bearing_deg: float) -> float:
    """A leg bearing (degrees clockwise from north) as a direction (radians from east)."""
    return math.radians(90.0 - bearing_deg) % math.pi


def plan_coverage(
    spec: MissionSpec, progress: Progress | None = None, targets: Targets | None = None
) -> CoveragePlan:
    """The geometric plan for a validated mission (see the module docstring).

    Parameters
    ----------
    spec
        The mission.
    progress
        Called with each stage's name (``regions``, ``decomposition``, ``strips``,
        ``route``) as it starts.
    targets
        :func:`~sprayplan.planning.regions.build_targets` of this spec, when already built.

    Returns
    -------
    CoveragePlan
        Pieces, strips, the route with every leg's corridor, what is sprayable and what is
        not (with why and where).

    Raises
    ------
    PlanningError
        Nothing can be sprayed, home is too close to an obstacle, or a piece is cut off
        from home (``stage`` and ``where_m`` say which and where).
    """
    say = progress or (lambda _: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    say("regions")
    targets = targets if targets is not None else build_targets(spec)
    timings["regions_s"] = time.perf_counter() - t0
    if targets.target.is_empty:
        reasons = ", ".join(sorted({u.reason for u in targets.unsprayable})) or "no regions"
        raise PlanningError(
            f"nothing can be sprayed: every region is unsprayable ({reasons}); "
            "check the infected points against the obstacles, no-spray zones and field",
            stage="regions",
        )

    say("decomposition")
    t = time.perf_counter()
    decompositions = tuple(
        convex_partition(part, DECOMPOSE_NODE_LIMIT) for part in targets.target.geoms
    )
    timings["decomposition_s"] = time.perf_counter() - t

    say("strips")
    t = time.perf_counter()
    r_m = spec.sweep_half_width_m
    fixed = spec.planning.sweep_angle_deg
    angle = None if fixed == "auto" else sweep_angle_rad(float(fixed))
    pieces: list[Piece] = []
    leg_space = LegSpace(targets.spray_leg_space)
    for part, dec in enumerate(decompositions):
        for poly in dec.pieces:
            strips = sweep_piece(poly, r_m, leg_space, angle)
            if not strips:  # too thin to cut: reported, not dropped
                strips = [StripPath(poly, angle or 0.0, np.zeros((0, 2)), poly)]
            pieces.append(Piece(len(pieces), poly, part, strips[0].angle_rad, tuple(strips)))
    if not any(len(s.path_m) for p in pieces for s in p.strips):
        raise PlanningError(
            "nothing can be sprayed: no spray leg fits anywhere in the target (clearances, "
            "corridor and no-spray buffers leave no room); check obstacle_clearance_m and "
            "corridor_half_width_m",
            stage="strips",
        )
    residual = [s.residual for p in pieces for s in p.strips if not s.covered]
    missed: BaseGeometry = shapely.union_all(residual) if residual else Polygon()
    unsprayable = list(targets.unsprayable)
    if missed.area > 0:  # strip residuals are already free of dust
        unsprayable.append(
            Unsprayable(
                "unreachable",
                float(missed.area),
                as_multipolygon(missed),
                "in the target, but no straight leg of its strip can reach it within the "
                "spray-leg space",
            )
        )
        sprayable = as_multipolygon(targets.target.difference(missed))
    else:
        sprayable = targets.target
    timings["strips_s"] = time.perf_counter() - t

    say("route")
    t = time.perf_counter()
    graph = TransitGraph(targets.transit_space)
    names = [f"piece {p.index} (target part {p.target_part})" for p in pieces]
    home_join = take_off_join(spec, targets.transit_space)
    route = plan_route(
        home_join.path_m,
        [p.strips for p in pieces],
        graph,
        spec.vehicle.corridor_half_width_m,
        names,
        spec.planning.lead_in_m,
    )
    sprayable, unsprayable = _zone_corners_sprayed(targets, route, r_m, sprayable, unsprayable)
    timings["route_s"] = time.perf_counter() - t
    timings["planning_s"] = time.perf_counter() - t0
    return CoveragePlan(
        spec,
        targets,
        decompositions,
        tuple(pieces),
        route,
        sprayable,
        tuple(unsprayable),
        home_join,
        timings,
    )


def _zone_corners_sprayed(
    targets: Targets,
    route: Route,
    r_m: float,
    sprayable: MultiPolygon,
    unsprayable: list[Unsprayable],
) -> tuple[MultiPolygon, list[Unsprayable]]:
    """The sprayable target with the no-spray corners the spray legs cover anyway, and
    the rest of them reported (see :mod:`sprayplan.planning.regions`, "No-spray
    corners")."""
    corners = targets.zone_corners
    if corners.is_empty:
        return sprayable, unsprayable
    spray = [leg for leg in route.legs if leg.kind == "SPRAY"]
    ends = [np.array([leg.start_m, leg.end_m]) for leg in spray]
    near = shapely.dwithin(shapely.linestrings(ends), corners, r_m) if ends else []
    covered = corners.intersection(
        shapely.union_all([leg_footprint(e, r_m) for e, n in zip(ends, near, strict=True) if n])
    )
    rest = corners.difference(covered)
    if rest.area > DUST_AREA_M2:
        unsprayable = [
            *unsprayable,
            Unsprayable(
                "no_spray_buffer",
                float(rest.area),
                as_multipolygon(rest),
                "just outside a no-spray buffer's corner, which the planner cuts with a "
                "mitre (fewer pieces); no strip nearby reaches it",
            ),
        ]
    if covered.area <= DUST_AREA_M2:
        return sprayable, unsprayable
    return as_multipolygon(shapely.union_all([sprayable, covered])), unsprayable


@dataclass(frozen=True, slots=True)
class PlanChecks:
    """Independent checks of a plan's guarantees (all must hold for a plan to be flown)."""

    coverage_ratio: float  # of the sprayable target by the SPRAY legs' R footprints
    uncovered_area_m2: float
    corridors_outside_free_space: int  # legs whose corridor leaves F (join legs: see below)
    spray_legs_outside_leg_space: int  # SPRAY legs leaving L
    path_min_clearance_m: float  # from the path (but its join legs) to obstacles, field edge

    @property
    def ok(self) -> bool:
        return (
            self.coverage_ratio >= 1.0 - 1e-6
            and self.corridors_outside_free_space == 0
            and self.spray_legs_outside_leg_space == 0
        )


#: Containment checks allow this much slack (m) for floating point.
CHECK_TOL_M = 1e-6


def check_plan(plan: CoveragePlan) -> PlanChecks:
    """Measure coverage and containment from the plan's legs alone."""
    r_m = plan.spec.sweep_half_width_m
    spray = [leg for leg in plan.route.legs if leg.kind == "SPRAY"]
    covered = shapely.union_all(
        [leg_footprint(np.array([leg.start_m, leg.end_m]), r_m) for leg in spray]
    )
    target = plan.sprayable
    uncovered = target.difference(covered).area if spray else target.area
    ratio = 1.0 - uncovered / target.area if target.area > 0 else 1.0
    free = plan.targets.free_space.buffer(CHECK_TOL_M, quad_segs=2)
    leg_space = plan.targets.spray_leg_space.buffer(CHECK_TOL_M, quad_segs=2)
    shapely.prepare(free)
    shapely.prepare(leg_space)
    legs = [leg for leg in plan.route.legs if not leg.join]
    corridors = shapely.polygons([leg.corridor_m for leg in legs])
    outside = int((~shapely.covers(free, corridors)).sum()) if len(corridors) else 0
    outside += _join_corridors_touching(plan)
    lines = shapely.linestrings([[leg.start_m, leg.end_m] for leg in spray]) if spray else []
    spray_out = int((~shapely.covers(leg_space, lines)).sum()) if spray else 0
    keep_out = shapely.union_all(
        [plan.spec.field.exterior, *[a.polygon for a in plan.spec.obstacles]]
    )
    path = shapely.linestrings([[leg.start_m, leg.end_m] for leg in legs]) if legs else None
    clearance = float(shapely.distance(path, keep_out).min()) if path is not None else math.inf
    return PlanChecks(float(ratio), float(uncovered), outside, spray_out, clearance)


def take_off_join(spec: MissionSpec, transit_space: BaseGeometry, name: str = "home") -> HomeJoin:
    """The join legs from ``spec``'s home (``name``: what the point is called in an
    error) into the transit space (:mod:`sprayplan.planning.home_join`)."""
    return join_home(
        np.asarray(spec.home_m, dtype=np.float64),
        spec.field,
        shapely.union_all([a.polygon for a in spec.obstacles]),
        transit_space,
        spec.vehicle.tracking_tolerance_m + corridor_reach_m(spec.vehicle.corridor_half_width_m),
        name,
    )


def _join_corridors_touching(plan: CoveragePlan) -> int:
    """Join legs whose corridor comes within the tracking tolerance of an obstacle (the
    vehicle could touch it; see :mod:`sprayplan.planning.home_join`)."""
    joins = [leg for leg in plan.route.legs if leg.join]
    if not joins or not plan.spec.obstacles:
        return 0
    e = plan.spec.vehicle.tracking_tolerance_m
    grown = shapely.union_all([a.polygon for a in plan.spec.obstacles]).buffer(e - CHECK_TOL_M)
    corridors = shapely.polygons([leg.corridor_m for leg in joins])
    return int(shapely.intersects(grown, corridors).sum())
