"""Time allocation for continuous flight: speed profiles along the legs.

Minimum snap with one piece per leg and times from leg lengths flies every leg like a
rest-to-rest bell (peak speed about 2.2x the mean), which the limits then stretch. Instead:

1. **Corner speeds.** The curve passes exactly through each waypoint and must turn inside
   the corridors there (they reach c past the waypoint), so a turn of deflection phi is
   taken at about sqrt(a * r) with r = c / (2 sin(phi / 2)) (straight-through: no limit).
   Forward and backward passes (v^2 <= v_prev^2 + 2 a L) make them reachable.
2. **Trapezoids.** Each leg gets a trapezoid (or triangle) from its entry to its exit
   speed, cruising at its own speed (the spray speed on spray legs).
3. **Intermediate waypoints.** Each leg is cut at equal time steps of at most
   :data:`MAX_PIECE_S`, at the positions the profile reaches then (on the leg: the paper's
   intermediate points P_ij). The minimum-snap trajectory through them with these times
   follows the profile closely, cruising where the profile cruises.

The accelerations planned use :data:`ACCEL_SHARE` of the limit, leaving room for the
smoothing; the caller's final uniform scaling then makes both limits hold exactly.
"""

from __future__ import annotations

import math

import numpy as np

from sprayplan.arrays import FloatArray, IntArray

#: Longest piece the profile asks for (s): sets how many intermediate waypoints a leg gets.
MAX_PIECE_S = 3.0
#: Shortest piece the profile gives (s): a leg of a few centimetres between two corners
#: is flown slowly rather than in a blink, which keeps neighbouring durations within a
#: factor of about ten (badly mixed durations stall the QP).
MIN_PIECE_S = 0.5
#: At most this many pieces per leg.
MAX_PIECES_PER_LEG = 8
#: Shares of the acceleration and speed limits the profiles plan with (room for the
#: smoothing, which overshoots a little).
ACCEL_SHARE = 0.8
SPEED_SHARE = 1.0


def corner_speeds(
    waypoints_m: FloatArray, leg_speed_m_s: FloatArray, accel_m_s2: float, half_width_m: FloatArray
) -> FloatArray:
    """(N+1,) speeds at the waypoints: 0 at both ends, turn- and reach-limited between."""
    w = np.asarray(waypoints_m, dtype=np.float64)
    d = np.diff(w, axis=0)
    length = np.hypot(*d.T)
    heading = np.arctan2(d[:, 1], d[:, 0])
    phi = np.abs(np.angle(np.exp(1j * (heading[1:] - heading[:-1]))))
    c = np.minimum(half_width_m[:-1], half_width_m[1:])
    radius = c / np.maximum(2.0 * np.sin(phi / 2.0), 1e-12)
    turn = np.sqrt(accel_m_s2 * radius)
    v = np.zeros(len(w))
    v[1:-1] = np.minimum.reduce([turn, leg_speed_m_s[:-1], leg_speed_m_s[1:]])
    for k in range(1, len(w)):  # forward: reachable from the previous waypoint
        v[k] = min(v[k], math.sqrt(v[k - 1] ** 2 + 2 * accel_m_s2 * length[k - 1]))
    for k in range(len(w) - 2, -1, -1):  # backward: can still slow for the next one
        v[k] = min(v[k], math.sqrt(v[k + 1] ** 2 + 2 * accel_m_s2 * length[k]))
    return v


def _trapezoid(
    length: float, v0: float, v1: float, cruise: float, a: float
) -> tuple[float, float, float, float]:
    """(peak speed, accelerate time, cruise time, decelerate time) over ``length``."""
    peak = min(cruise, math.sqrt(max((2 * a * length + v0 * v0 + v1 * v1) / 2.0, 0.0)))
    peak = max(peak, v0, v1)
    t_up = (peak - v0) / a
    t_down = (peak - v1) / a
    d_up = (peak * peak - v0 * v0) / (2 * a)
    d_down = (peak * peak - v1 * v1) / (2 * a)
    t_cruise = max(length - d_up - d_down, 0.0) / peak if peak > 0 else 0.0
    return peak, t_up, t_cruise, t_down


def _distance_at(
    t: FloatArray, v0: float, prof: tuple[float, float, float, float], a: float
) -> FloatArray:
    """Distance covered after time t along a trapezoid starting at speed v0."""
    peak, t_up, t_cruise, _t_down = prof
    d_up = v0 * t_up + 0.5 * a * t_up**2
    d_cruise = peak * t_cruise
    s = np.where(
        t <= t_up,
        v0 * t + 0.5 * a * t**2,
        np.where(
            t <= t_up + t_cruise,
            d_up + peak * (t - t_up),
            d_up + d_cruise + peak * (t - t_up - t_cruise) - 0.5 * a * (t - t_up - t_cruise) ** 2,
        ),
    )
    return np.asarray(s)


def densify(
    waypoints_m: FloatArray,
    leg_speed_m_s: FloatArray,
    max_accel_m_s2: float,
    half_width_m: FloatArray,
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Waypoints with the intermediate points added, durations per sub-leg, parent legs."""
    w = np.asarray(waypoints_m, dtype=np.float64)
    a = ACCEL_SHARE * max_accel_m_s2
    leg_speed_m_s = SPEED_SHARE * np.asarray(leg_speed_m_s, dtype=np.float64)
    v = corner_speeds(w, leg_speed_m_s, a, half_width_m)
    points = [w[0]]
    durations: list[float] = []
    parent: list[int] = []
    for k in range(len(w) - 1):
        d = w[k + 1] - w[k]
        length = float(np.hypot(*d))
        prof = _trapezoid(length, v[k], v[k + 1], float(leg_speed_m_s[k]), a)
        total = max(prof[1] + prof[2] + prof[3], 1e-3)
        parts = int(min(MAX_PIECES_PER_LEG, max(1, math.ceil(total / MAX_PIECE_S))))
        times = total * np.arange(1, parts) / parts
        s = np.clip(_distance_at(times, v[k], prof, a) / max(length, 1e-12), 0.0, 1.0)
        for frac in s:
            points.append(w[k] + frac * d)
        points.append(w[k + 1])
        durations += [max(total / parts, MIN_PIECE_S)] * parts
        parent += [k] * parts
    return np.asarray(points), np.asarray(durations), np.asarray(parent, dtype=np.int64)
