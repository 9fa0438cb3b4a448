"""From the take-off point into the transit space: the join legs.

Operators set the drone down at the field edge, beside a shed, or on the track next to the
field, where the planned clearances (``obstacle_clearance_m`` from obstacles and the field
edge, plus the tracking tolerance e and the corridor reach rho) do not hold. Refusing such
a home would send them to re-measure a field for nothing, so the route starts with *join
legs*: the vehicle climbs at home and takes the shortest path that keeps clear of every
obstacle into the transit space M, where the planned clearances hold again; the flight
back ends the same way, reversed.

The join keeps the vehicle out of every obstacle rather than obstacle_clearance_m from it:
its legs stay in the **join space** J: the field (and, for a home outside it, the strip
between home and the field) grown by e + rho, so that a home on the field's edge is in it,
minus every obstacle grown by e + rho (mitred, a superset of the round offset), so a
vehicle within e of a trajectory inside a join leg's corridor never enters an obstacle.
The report states the join's length, its least distance to an obstacle, and how far
outside the field home is.

A home outside the field is flown from with a warning (``validate`` gives it, and refuses
one farther out than :data:`sprayplan.mission.build.MAX_HOME_OUTSIDE_FIELD_M`): sprayplan
has no map of the ground between home and the field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points, substring

from sprayplan.arrays import FloatArray
from sprayplan.errors import PlanningError
from sprayplan.planning.regions import grow_keepout
from sprayplan.planning.transit import TransitGraph


@dataclass(frozen=True, slots=True, eq=False)
class HomeJoin:
    """The path from home into the transit space (local ENU metres)."""

    path_m: FloatArray  # (K, 2): home, then its corners, then a point of M; (1, 2) if in M
    outside_field_m: float  # home's distance from the field (0 inside it)
    min_clearance_m: float  # the join legs' least distance to an obstacle (inf: no join)

    @property
    def length_m(self) -> float:
        return float(np.hypot(*np.diff(self.path_m, axis=0).T).sum())


def join_space(
    home_m: FloatArray, field: BaseGeometry, obstacles: BaseGeometry, keep_m: float
) -> BaseGeometry:
    """J: where join legs may run (the field, and the way to it from a home outside it),
    minus every obstacle grown by ``keep_m`` (= e + rho)."""
    home = Point(home_m)
    area = field
    if not field.covers(home):
        _, edge = nearest_points(home, field)
        area = area.union(LineString([home, edge]).buffer(keep_m, quad_segs=2))
    return area.buffer(keep_m, quad_segs=2).difference(grow_keepout(obstacles, keep_m))


def join_home(
    home_m: FloatArray,
    field: BaseGeometry,
    obstacles: BaseGeometry,
    transit_space: BaseGeometry,
    keep_m: float,
    name: str = "home",
) -> HomeJoin:
    """The shortest obstacle-free path from home into the transit space (see the module
    docstring); a PlanningError naming home (``name``: the take-off point's) when there is
    none."""
    home = np.asarray(home_m, dtype=np.float64)
    where = (float(home[0]), float(home[1]))
    outside = float(field.distance(Point(home)))
    if transit_space.covers(Point(home)):
        return HomeJoin(home[None, :], outside, float("inf"))
    space = join_space(home, field, obstacles, keep_m)
    graph = TransitGraph(space)
    if not graph.contains(home[None, :])[0]:
        raise PlanningError(
            f"{name} {np.round(home, 1).tolist()} is {obstacles.distance(Point(home)):.2f} m "
            f"from an obstacle, and the vehicle needs {keep_m:.2f} m (tracking tolerance and "
            f"corridor) to take off there without touching it; move {name}",
            stage="route",
            where_m=where,
        )
    path = _shortest_into(graph, home, transit_space)
    if path is None:
        raise PlanningError(
            f"no obstacle-free path from {name} {np.round(home, 1).tolist()} to the field's "
            f"open ground; move {name}",
            stage="route",
            where_m=where,
        )
    path = _until_inside(path, transit_space)
    clearance = float(shapely.distance(obstacles, LineString(path))) if len(path) > 1 else 0.0
    return HomeJoin(path, outside, clearance if not obstacles.is_empty else float("inf"))


def _nearest_in(space: BaseGeometry, p: FloatArray) -> FloatArray:
    _, q = nearest_points(Point(p), space)
    return np.array(q.coords[0], dtype=np.float64)


def _shortest_into(
    graph: TransitGraph, home: FloatArray, transit_space: BaseGeometry
) -> FloatArray | None:
    """The shortest path in J from home to a point of M. Its last segment runs from its
    last bend (home, or a corner of J) to the point of M nearest that bend, so the
    candidates are those nearest points; only corners no farther than the path to the
    point nearest home can be bends of a shorter path."""
    direct = graph.path(home, _nearest_in(transit_space, home))
    if direct is None or len(direct) == 2:
        return direct
    bound_m = float(np.hypot(*np.diff(direct, axis=0).T).sum())
    corners = graph.corners[np.hypot(*(graph.corners - home).T) < bound_m]
    targets = [direct[-1], *(_nearest_in(transit_space, c) for c in corners)]
    paths = graph.solve(np.vstack([home, *targets]))
    best = 1 + int(np.argmin(paths.dist_m[0, 1:]))
    return paths.path(0, best)


def _until_inside(path: FloatArray, transit_space: BaseGeometry) -> FloatArray:
    """The path cut where it first reaches the transit space (a path around an obstacle
    can meet M before the nearest point it was aimed at)."""
    if len(path) < 3:
        return path
    line = LineString(path)
    met = line.intersection(transit_space)
    if met.is_empty:
        return path
    first = min(line.project(Point(xy)) for part in shapely.get_parts(met) for xy in _coords(part))
    if first <= 0.0 or first >= line.length - 1e-9:
        return path
    cut = substring(line, 0.0, first)
    return np.asarray(cut.coords, dtype=np.float64)


def _coords(geom: BaseGeometry) -> FloatArray:
    return np.asarray(shapely.get_coordinates(geom), dtype=np.float64)
