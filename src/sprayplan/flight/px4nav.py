"""PX4's mission navigation for multicopters, modelled as PX4 documents it.

PX4 documents a multicopter mission as passing each waypoint on a smooth curve within
its acceptance radius (param2, else ``NAV_ACC_RAD``), counting it reached on entering the
radius; a waypoint with a hold time (param1) is flown to and held. sprayplan takes the
curve to lie in the corner's triangle (the corner and the two points at that radius on
its legs: :func:`px4_chords`) and flies one such curve: the arc tangent to both legs at
the acceptance radius (inside that triangle), a position target moving along the legs
and arcs at the mission's speed,
slowing for each arc to what turns it within :data:`CORNER_ACCEL_M_S2` and stopping where
a waypoint holds, with its acceleration (braking and the arc's centripetal) fed forward
to the position controller. :func:`fly_px4` is the planner's prediction of a PX4 mission
(:mod:`sprayplan.flight.mission_path`); the built-in simulator's PX4 flavour flies the
same :class:`Px4Carrot` in MISSION. No PX4 SITL could be run here to check it against:
the speeds are PX4's documented defaults (``MPC_ACC_HOR`` 3 m/s²), not a fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from sprayplan.arrays import FloatArray, IntArray

#: The target's acceleration along its path, and sideways in a corner (m/s²): PX4's
#: MPC_ACC_HOR (3) and a margin under it.
ACCEL_M_S2 = 3.0
CORNER_ACCEL_M_S2 = 2.5
#: Sampling step of the path (m).
STEP_M = 0.05
#: Turns under this (degrees) are straight on: nothing of a corner to round.
STRAIGHT_DEG = 0.5


@dataclass(frozen=True, slots=True, eq=False)
class Px4Chords:
    """PX4's path through waypoints as sprayplan models it (see the module docstring):
    ``vertices`` (V, 2) from the start through each waypoint's chord (or through the
    waypoint itself where it stops, or at the last); ``reached`` (W,) the vertex at which
    each waypoint counts as reached; ``corner_of`` (V,) the waypoint whose chord ends at
    a vertex (-1: a leg's straight run); ``triangles`` the corners' triangles p, C, q."""

    vertices: FloatArray
    reached: IntArray
    corner_of: IntArray
    triangles: dict[int, Polygon]


def px4_chords(
    start_m: FloatArray,
    points_m: list[FloatArray],
    radii_m: list[float],
    holds_s: list[float],
) -> Px4Chords:
    """The chords PX4 cuts through ``points_m`` from ``start_m``: each waypoint left at its
    acceptance radius before it for the point at that radius after it (clipped to half
    of either leg), none where it holds or at the last."""
    points = [np.asarray(start_m, dtype=np.float64), *points_m]
    path: list[FloatArray] = [points[0]]
    corner_of: list[int] = [-1]
    reached: list[int] = []
    triangles: dict[int, Polygon] = {}
    for k in range(len(points_m)):
        here, before = points[k + 1], points[k]
        after = points[k + 2] if k + 2 < len(points) else None
        d_in = float(np.hypot(*(here - before)))
        rho = 0.0 if holds_s[k] > 0 or after is None else radii_m[k]
        if after is not None and rho > 0:
            rho = min(rho, 0.5 * d_in, 0.5 * float(np.hypot(*(after - here))))
        if rho <= 1e-6 or after is None or d_in < 1e-9:
            path.append(here)
            corner_of.append(-1)
            reached.append(len(path) - 1)
            continue
        u_in = (here - before) / d_in
        u_out = (after - here) / float(np.hypot(*(after - here)))
        p, q = here - u_in * rho, here + u_out * rho
        turn = math.degrees(math.acos(float(np.clip(np.dot(u_in, u_out), -1.0, 1.0))))
        path += [p, q]
        corner_of += [-1, k]
        reached.append(len(path) - 2)
        if turn > STRAIGHT_DEG:
            triangles[k] = Polygon([p, here, q])
    return Px4Chords(
        np.asarray(path),
        np.asarray(reached, dtype=np.int64),
        np.asarray(corner_of, dtype=np.int64),
        triangles,
    )


@dataclass(frozen=True, slots=True)
class Px4Waypoint:
    """A mission waypoint as PX4 flies it: its item's number, where (any planar frame),
    its acceptance radius and hold, and the DO_CHANGE_SPEED after it (if any)."""

    seq: int
    xy_m: FloatArray
    radius_m: float
    hold_s: float
    speed_after_m_s: float | None = None


class Px4Carrot:
    """A position target along the legs and corner arcs through ``waypoints`` from
    ``start_m``."""

    def __init__(self, start_m: FloatArray, waypoints: list[Px4Waypoint]) -> None:
        self.waypoints = waypoints
        chords = px4_chords(
            np.asarray(start_m, dtype=np.float64),
            [w.xy_m for w in waypoints],
            [w.radius_m for w in waypoints],
            [w.hold_s for w in waypoints],
        )
        # the path: the chords' vertices, each corner's chord p-q replaced by its arc
        points: list[FloatArray] = [chords.vertices[0]]
        curvature: list[float] = [0.0]
        corner_of: list[int] = [-1]
        marks: dict[int, int] = {}  # chord vertex -> sample index
        marks[0] = 0
        corners = {int(chords.reached[k]): k for k in chords.triangles}
        v = 1
        while v < len(chords.vertices):
            a, b = points[-1], chords.vertices[v]
            points_line, k_line = _line(a, b)
            points += points_line
            curvature += k_line
            corner_of += [-1] * len(points_line)
            marks[v] = len(points) - 1
            if v in corners:  # the straight run to p, then the arc p -> q
                corner = np.asarray(waypoints[corners[v]].xy_m)
                arc, bend = _arc(b, corner, chords.vertices[v + 1])
                points += arc
                curvature += [bend] * len(arc)
                corner_of += [corners[v]] * len(arc)
                marks[v + 1] = len(points) - 1
                v += 2
                continue
            v += 1
        self.xy = np.asarray(points)
        self.curvature = np.asarray(curvature)
        self.corner_of = np.asarray(corner_of, dtype=np.int64)
        self.triangles = chords.triangles
        seg = np.hypot(*np.diff(self.xy, axis=0).T)
        self.s_at = np.r_[0.0, np.cumsum(seg)]
        self.reached_s = np.array([self.s_at[marks[int(r)]] for r in chords.reached])
        # the speed each sample allows: an arc's, at rest where a waypoint holds or at
        # the last; then what braking for it allows before it
        limit = np.full(len(self.xy), np.inf)
        curved = self.curvature > 1e-9
        limit[curved] = np.sqrt(CORNER_ACCEL_M_S2 / self.curvature[curved])
        for k, w in enumerate(waypoints):
            if w.hold_s > 0 or k == len(waypoints) - 1:
                limit[marks[int(chords.reached[k])]] = 0.0
        for i in range(len(limit) - 2, -1, -1):
            ds = self.s_at[i + 1] - self.s_at[i]
            limit[i] = min(limit[i], math.sqrt(limit[i + 1] ** 2 + 2.0 * ACCEL_M_S2 * ds))
        self.limit = limit
        self.s = 0.0
        self.v = 0.0
        self.next = 0  # the waypoint (index into ``waypoints``) not yet reached
        self.held_since: float | None = None

    def seqs(self) -> list[int]:
        return [w.seq for w in self.waypoints]

    @property
    def corner(self) -> int:
        """The waypoint whose corner's arc the target is on (-1: a straight run)."""
        i = min(int(np.searchsorted(self.s_at, self.s, side="right")), len(self.xy) - 1)
        return int(self.corner_of[i])

    def step(
        self, dt_s: float, speed_m_s: float, t_s: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
        """Move the target by ``dt_s`` at up to ``speed_m_s``: (position, velocity,
        acceleration, whether the next waypoint counts as reached now)."""
        if self.next < len(self.waypoints):
            w = self.waypoints[self.next]
            at = self.reached_s[self.next]
            if w.hold_s > 0 and self.s >= at - 1e-6:  # on the waypoint: wait there
                self.s, self.v = at, 0.0
                self.held_since = t_s if self.held_since is None else self.held_since
                done = t_s - self.held_since >= w.hold_s
                if done:
                    self.held_since = None
                    self.next += 1
                return self._at(self.s), np.zeros(2), np.zeros(2), done
        j = min(int(np.searchsorted(self.s_at, self.s, side="right")), len(self.limit) - 1)
        # braking for the next sample's limit from here (so a stop is reached, not
        # crept up to)
        ahead = max(0.0, float(self.s_at[j]) - self.s)
        allowed = min(speed_m_s, math.sqrt(float(self.limit[j]) ** 2 + 2.0 * ACCEL_M_S2 * ahead))
        before = self.v
        self.v = min(allowed, self.v + ACCEL_M_S2 * dt_s)
        along = (self.v - before) / dt_s if dt_s > 0 else 0.0
        self.s = min(self.s + self.v * dt_s, float(self.s_at[-1]))
        reached = False
        if self.next < len(self.waypoints):
            w = self.waypoints[self.next]
            if w.hold_s <= 0 and self.s >= self.reached_s[self.next] - 1e-6:
                self.next += 1
                reached = True
        i = min(int(np.searchsorted(self.s_at, self.s, side="right")), len(self.xy) - 1)
        tangent = self._tangent(i)
        normal = np.array([-tangent[1], tangent[0]])
        turn = self._turn_sign(i)
        # both fed forward: the speed's change along the path and the arc's centripetal
        accel = tangent * along + normal * turn * self.v**2 * float(self.curvature[i])
        return self._at(self.s), tangent * self.v, accel, reached

    def _at(self, s: float) -> FloatArray:
        """The path's point at arc length ``s`` (between its two samples about it)."""
        i = max(1, min(int(np.searchsorted(self.s_at, s, side="right")), len(self.xy) - 1))
        s0, s1 = float(self.s_at[i - 1]), float(self.s_at[i])
        f = 0.0 if s1 <= s0 else min(1.0, max(0.0, (s - s0) / (s1 - s0)))
        return np.asarray(self.xy[i - 1] + f * (self.xy[i] - self.xy[i - 1]))

    def _tangent(self, i: int) -> FloatArray:
        i = max(1, i)
        d = self.xy[i] - self.xy[i - 1]
        n = float(np.hypot(*d))
        return d / n if n > 0 else np.zeros(2)

    def _turn_sign(self, i: int) -> float:
        """+1 turning left, -1 right (from the path's own bend about sample ``i``)."""
        if i < 1 or i + 1 >= len(self.xy):
            return 0.0
        a, b = self.xy[i] - self.xy[i - 1], self.xy[i + 1] - self.xy[i]
        return float(np.sign(a[0] * b[1] - a[1] * b[0]))


def _line(a: FloatArray, b: FloatArray) -> tuple[list[FloatArray], list[float]]:
    """Samples from ``a`` (excluded) to ``b``, with no curvature."""
    length = float(np.hypot(*(b - a)))
    n = max(1, math.ceil(length / STEP_M))
    return [a + (b - a) * (i / n) for i in range(1, n + 1)], [0.0] * n


def _arc(p: FloatArray, corner: FloatArray, q: FloatArray) -> tuple[list[FloatArray], float]:
    """The arc from ``p`` to ``q`` tangent to the legs through ``corner`` there (both at
    the same distance from it), and its curvature (1/m)."""
    u_in = (corner - p) / float(np.hypot(*(corner - p)))
    u_out = (q - corner) / float(np.hypot(*(q - corner)))
    cross = u_in[0] * u_out[1] - u_in[1] * u_out[0]
    turn = math.acos(float(np.clip(np.dot(u_in, u_out), -1.0, 1.0)))
    rho = float(np.hypot(*(corner - p)))
    if turn < 1e-6:
        return _line(p, q)[0], 0.0
    radius = rho / math.tan(turn / 2.0)
    side = 1.0 if cross > 0 else -1.0
    normal = np.array([-u_in[1], u_in[0]]) * side
    centre = p + normal * radius
    start = math.atan2(*(p - centre)[::-1])
    n = max(2, math.ceil(radius * turn / STEP_M))
    angles = start + side * turn * np.arange(1, n + 1) / n
    arc = [centre + radius * np.array([math.cos(t), math.sin(t)]) for t in angles]
    return arc, 1.0 / radius


@dataclass(frozen=True, slots=True)
class Px4Trace:
    """The target's flight through a PX4 mission's waypoints: times (K,), positions (K, 2),
    ``corner`` (K,) the waypoint whose arc a sample is on (-1 elsewhere), ``reached_s``
    (W,) when each waypoint counted as reached; the corners' triangles by waypoint."""

    t_s: FloatArray
    xy_m: FloatArray
    corner: IntArray
    reached_s: FloatArray
    triangles: dict[int, Polygon]


def fly_px4(
    start_m: FloatArray,
    speed_m_s: float,
    waypoints: list[Px4Waypoint],
    step_s: float = 0.02,
) -> Px4Trace:
    """The target from ``start_m`` through ``waypoints`` at ``speed_m_s`` (changed at the
    waypoints that say so), as :class:`Px4Carrot` steps it: the prediction of a PX4
    mission flight."""
    carrot = Px4Carrot(start_m, waypoints)
    times, rows, corners = [0.0], [carrot.xy[0].copy()], [-1]
    reached: list[float] = []
    t, speed = 0.0, speed_m_s
    limit = 10 * 3600.0 / step_s  # no mission flies ten hours
    while carrot.next < len(waypoints) and len(times) < limit:
        xy, _, _, was_reached = carrot.step(step_s, speed, t)
        t += step_s
        times.append(t)
        rows.append(xy)
        corners.append(carrot.corner)
        if was_reached:
            reached.append(t)
            after = waypoints[carrot.next - 1].speed_after_m_s
            speed = speed if after is None else after
    return Px4Trace(
        np.array(times), np.array(rows), np.array(corners, dtype=np.int64), np.array(reached),
        carrot.triangles,
    )  # fmt: skip
