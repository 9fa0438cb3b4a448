"""Hypothesis strategies for sprayplan's inputs: polygons, routes, fields with obstacles.

Everything is drawn from hypothesis itself (no numpy seed inside), so a failing example
shrinks to a small one. Strategies give what they promise or are filtered with
``assume`` in the tests that need more.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import shapely
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from sprayplan.flight.mavlink_ids import (
    DO_CHANGE_SPEED,
    DO_SET_ACTUATOR,
    DO_SPRAYER,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    NAV_LAND,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
)
from sprayplan.flight.mavlink_items import Item
from sprayplan.mission import MissionSpec, load_mission
from sprayplan.mission.model import Area
from tests.conftest import MISSIONS

TEMPLATE = load_mission(MISSIONS / "demo.yaml")

coordinates = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def star_polygons(
    draw: st.DrawFn, min_vertices: int = 5, max_vertices: int = 10, spikiness: float = 0.6
) -> Polygon:
    """A star-shaped polygon about the origin (radius 10): vertices at distinct angles,
    each radius between (1 - spikiness) and 1 times 10. Simple by construction."""
    n = draw(st.integers(min_vertices, max_vertices))
    slots = draw(st.lists(st.integers(0, 359), min_size=n, max_size=n, unique=True))
    ang = np.radians(np.sort(np.asarray(slots, dtype=np.float64)))
    shrink = draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))
    rad = 10.0 * (1.0 - spikiness * np.asarray(shrink))
    return Polygon(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))


@st.composite
def grid_polygons(draw: st.DrawFn, min_cells: int = 3, max_cells: int = 6) -> Polygon | None:
    """A hole-free union of unit grid squares grown from (0, 0), one neighbour at a time
    (many collinear vertices and straight cuts); None when the union has a hole."""
    cells = draw(st.integers(min_cells, max_cells))
    chosen = {(0, 0)}
    steps = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    while len(chosen) < cells:
        frontier = sorted(
            {(x + dx, y + dy) for x, y in chosen for dx, dy in steps} - chosen,
            key=lambda c: (abs(c[0]) + abs(c[1]), c),
        )
        chosen.add(draw(st.sampled_from(frontier)))
    union = shapely.union_all([box(x, y, x + 1, y + 1) for x, y in chosen]).simplify(0)
    if not isinstance(union, Polygon) or union.interiors:
        return None
    return union


@st.composite
def routes(draw: st.DrawFn, min_legs: int = 1, max_legs: int = 7) -> np.ndarray:
    """(N + 1, 2) waypoints: legs of 0.5-30 m at random turns, U-turns included."""
    legs = draw(st.integers(min_legs, max_legs))
    pts = [np.zeros(2)]
    heading = draw(st.floats(0.0, 2 * np.pi))
    turns = st.one_of(
        st.sampled_from([0.0, np.pi / 2, -np.pi / 2, np.pi]), st.floats(-np.pi, np.pi)
    )
    for _ in range(legs):
        heading += draw(turns)
        length = draw(st.floats(0.5, 30.0))
        pts.append(pts[-1] + length * np.array([np.cos(heading), np.sin(heading)]))
    return np.array(pts)


def make_spec(
    field: Polygon,
    obstacles: list[Polygon],
    points: np.ndarray,
    home: tuple[float, float],
    zones: list[tuple[Polygon, float]] = (),  # type: ignore[assignment]
    **planning: Any,
) -> MissionSpec:
    """The demo mission's vehicle and settings over another field."""
    return dataclasses.replace(
        TEMPLATE,
        field=field,
        obstacles=tuple(Area(f"ob{k}", p) for k, p in enumerate(obstacles)),
        no_spray_zones=tuple(Area(f"zone{k}", p, b) for k, (p, b) in enumerate(zones)),
        infected_points_m=np.asarray(points, dtype=np.float64).reshape(-1, 2),
        home_m=home,
        planning=dataclasses.replace(TEMPLATE.planning, **planning),
        warnings=(),
    )


@st.composite
def _obstacle(draw: st.DrawFn, w: float, h: float) -> Polygon:
    x, y = draw(st.floats(12, w - 20)), draw(st.floats(12, h - 20))
    a, b = draw(st.floats(2, 12)), draw(st.floats(2, 12))
    shape = draw(st.sampled_from(["box", "ell", "sliver"]))
    if shape == "box":
        return box(x, y, x + a, y + b)
    if shape == "ell":
        return Polygon(
            [(x, y), (x + a, y), (x + a, y + 2), (x + 2, y + 2), (x + 2, y + b), (x, y + b)]
        )
    return box(x, y, x + a, y + 0.3)


@st.composite
def _cluster(draw: st.DrawFn, w: float, h: float) -> np.ndarray:
    """Points about a centre: 1, 2, 15 or 40 of them, spread 0.5-6 m (a grid of offsets
    drawn once, scaled: hypothesis draws a handful of numbers, not 40 pairs)."""
    cx, cy = draw(st.floats(8, w - 8)), draw(st.floats(8, h - 8))
    n = draw(st.sampled_from([1, 2, 15, 40]))
    spread = draw(st.floats(0.5, 6.0))
    twist = draw(st.floats(0.0, 2 * np.pi))
    k = np.arange(n)
    radius = spread * np.sqrt((k + 0.5) / n) * 2.0  # a sunflower: even cover of a disc
    angle = twist + k * 2.399963229728653
    return np.column_stack([cx + radius * np.cos(angle), cy + radius * np.sin(angle)])


@st.composite
def scenes(draw: st.DrawFn) -> MissionSpec:
    """A rectangular field with up to four obstacles (boxes, L shapes, slivers; one may
    touch another) and up to five clusters of infected points; home at (3, 3)."""
    w = draw(st.floats(60, 160))
    h = draw(st.floats(50, 120))
    field = box(0, 0, w, h)
    obstacles: list[Polygon] = draw(st.lists(_obstacle(w, h), max_size=4))
    touching = draw(st.booleans())
    if obstacles and touching:  # an obstacle touching another
        _x0, y0, x1, _y1 = obstacles[0].bounds
        obstacles.append(box(x1, y0, x1 + 3, y0 + 3))
    merged = shapely.union_all(obstacles) if obstacles else Polygon()
    obstacles = [p for p in shapely.get_parts(merged) if isinstance(p, Polygon) and not p.is_empty]
    points = np.vstack(draw(st.lists(_cluster(w, h), min_size=1, max_size=5)))
    inside = shapely.contains_xy(field.buffer(-0.5), points[:, 0], points[:, 1])
    if obstacles:
        inside &= ~shapely.intersects_xy(merged.buffer(0.1), points[:, 0], points[:, 1])
    return make_spec(field, obstacles, points[inside], (3.0, 3.0))


NAN = math.nan
a_value = st.floats(-1e4, 1e4, allow_nan=False).map(lambda x: round(x, 6))


@st.composite
def mission_items_of(draw: st.DrawFn, autopilot: str | None = None) -> Item:
    """Any item sprayplan writes: waypoints anywhere near the field, speed, spray (PX4
    slots 1-4, NaN where unused; ArduPilot's sprayer), take-off, land, return; only the
    spray items of ``autopilot`` when one is named."""
    spray = {"px4": ["actuator"], "ardupilot": ["sprayer"], None: ["actuator", "sprayer"]}
    kind = draw(st.sampled_from(["waypoint", "speed", *spray[autopilot], "end"]))
    lat = 21.0381 + draw(st.floats(-0.01, 0.01))
    lon = 105.7822 + draw(st.floats(-0.01, 0.01))
    alt = round(draw(st.floats(0.0, 120.0)), 3)
    if kind == "waypoint":
        command = draw(st.sampled_from([NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND]))
        return Item(command, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, NAN), lat, lon, alt)
    if kind == "speed":
        return Item(DO_CHANGE_SPEED, FRAME_MISSION, (1.0, draw(st.floats(0.1, 30.0)), -1.0, 0.0))
    if kind == "actuator":
        slots = [NAN, NAN, NAN, NAN]
        slots[draw(st.integers(0, 3))] = draw(a_value)
        return Item(DO_SET_ACTUATOR, FRAME_MISSION, (slots[0], slots[1], slots[2], slots[3]))
    if kind == "sprayer":
        return Item(DO_SPRAYER, FRAME_MISSION, (float(draw(st.integers(0, 1))), 0.0, 0.0, 0.0))
    return Item(NAV_RETURN_TO_LAUNCH, FRAME_MISSION, (0.0, 0.0, 0.0, 0.0))
