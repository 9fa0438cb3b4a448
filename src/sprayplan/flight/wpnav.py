"""ArduCopter's waypoint navigation, modelled: where AUTO moves the position target.

In mission mode ArduCopter (4.1 and later) does not fly sprayplan's trajectory: it builds
its own, leg by leg, between the mission's waypoints, and that is what decides the flight
time and where the vehicle goes at a corner. As ArduCopter documents it (AC_WPNav with
S-curves; ardupilot.org "Copter: Waypoint Navigation", the ``WPNAV_*`` parameters):

- each straight leg is a **rest-to-rest profile**: speed up to the leg's speed
  (``WPNAV_SPEED``, or the mission's DO_CHANGE_SPEED), cruise, brake to a stop at the
  waypoint, with the acceleration limited to ``WPNAV_ACCEL``, the jerk to ``WPNAV_JERK``
  and the jerk's own rate (snap) to what the attitude controller can follow
  (``ATC_INPUT_TC``); the jerk rises and falls as a raised cosine. A short leg never
  reaches its speed: with the default jerk of 1 m/s^3 a 1 m leg peaks near 1 m/s;
- a **corner** is rounded by starting the next leg's profile while the current one is
  braking (its remaining time no longer than the next leg's speed-up), once the turn's
  midpoint is within ``WPNAV_RADIUS`` of the waypoint, slower than either leg and within
  the corner acceleration (``WPNAV_ACCEL_C``, default twice ``WPNAV_ACCEL``); the target
  is the sum of both legs' motions, and the waypoint counts as reached half-way through
  the turn, which is when the mission runs the DO items after it;
- a DO_CHANGE_SPEED runs when the waypoint before it is reached, so the leg after it
  has already started in the turn at the old speed: a faster speed takes over once that
  leg's own speed-up is done (ArduCopter SITL held the spray speed of 3 m/s for a second
  before speeding up to 8 m/s on every transit after a strip), a slower one re-aims the
  speed-up still under way; the legs built afterwards have the new speed.

Not modelled: the track scaler that slows the target when the vehicle falls behind (the
position controller keeps up on these speeds), spline waypoints and terrain following.
:func:`fly_waypoints` is the planner's prediction of a mission flight; the built-in
simulator's ArduPilot flavour steps the same :class:`Navigator` in AUTO, and its position
controller follows the target as in GUIDED.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from sprayplan.arrays import FloatArray, IntArray

#: Tabulation step of a leg's profile (s).
TABLE_STEP_S = 0.002


@dataclass(frozen=True, slots=True)
class WpnavLimits:
    """ArduCopter's waypoint-navigation limits (its parameters, in SI units)."""

    speed_m_s: float = 10.0  # WPNAV_SPEED
    accel_m_s2: float = 2.5  # WPNAV_ACCEL
    corner_accel_m_s2: float = 5.0  # WPNAV_ACCEL_C, 0 -> twice WPNAV_ACCEL
    jerk_m_s3: float = 1.0  # WPNAV_JERK
    input_tc_s: float = 0.15  # ATC_INPUT_TC
    radius_m: float = 2.0  # WPNAV_RADIUS

    @property
    def snap_m_s4(self) -> float:
        """The jerk's rate: the jerk reached within the attitude time constant, halved
        (the margin ArduCopter leaves)."""
        return 0.5 * self.jerk_m_s3 * math.pi / (2.0 * max(self.input_tc_s, 0.1))

    @classmethod
    def from_params(cls, params: Mapping[str, float]) -> WpnavLimits:
        """From ArduCopter's parameters (cm and cm/s where ArduCopter uses them)."""
        d = cls()
        accel = params.get("WPNAV_ACCEL", d.accel_m_s2 * 100.0) / 100.0
        corner = params.get("WPNAV_ACCEL_C", 0.0) / 100.0
        return cls(
            speed_m_s=params.get("WPNAV_SPEED", d.speed_m_s * 100.0) / 100.0,
            accel_m_s2=accel,
            corner_accel_m_s2=corner if corner > 0 else 2.0 * accel,
            jerk_m_s3=params.get("WPNAV_JERK", d.jerk_m_s3),
            input_tc_s=params.get("ATC_INPUT_TC", d.input_tc_s),
            radius_m=params.get("WPNAV_RADIUS", d.radius_m * 100.0) / 100.0,
        )


def _rise_s(accel_m_s2: float, limits: WpnavLimits) -> tuple[float, float, float]:
    """(duration, raised-cosine part, peak jerk) of the acceleration's rise to
    ``accel_m_s2``: a raised-cosine jerk ramp, constant jerk, a ramp back down."""
    jerk, snap = limits.jerk_m_s3, limits.snap_m_s4
    ramp = jerk * math.pi / (2.0 * snap)
    if accel_m_s2 >= jerk * ramp:
        return ramp + accel_m_s2 / jerk, ramp, jerk
    ramp = math.sqrt(accel_m_s2 * math.pi / (2.0 * snap))  # the jerk never reaches its limit
    return 2.0 * ramp, ramp, accel_m_s2 / ramp


def _speed_up(speed_m_s: float, limits: WpnavLimits) -> tuple[float, float]:
    """(peak acceleration, duration) of the fastest change from rest to ``speed_m_s``."""
    top = limits.accel_m_s2
    rise = _rise_s(top, limits)[0]
    if speed_m_s >= top * rise:
        return top, rise + speed_m_s / top
    # the acceleration never holds: its rise and fall give the speed, a * rise(a) = v,
    # solved in closed form on whichever side of the jerk limit a lies
    jerk, snap = limits.jerk_m_s3, limits.snap_m_s4
    ramp = jerk * math.pi / (2.0 * snap)
    a = (speed_m_s / (2.0 * math.sqrt(math.pi / (2.0 * snap)))) ** (2.0 / 3.0)
    if a >= jerk * ramp:  # the jerk reaches its limit: a (ramp + a / jerk) = v
        a = 0.5 * jerk * (-ramp + math.sqrt(ramp * ramp + 4.0 * speed_m_s / jerk))
    a = min(a, top)
    return a, 2.0 * _rise_s(a, limits)[0]


def _speed_for(length_m: float, speed_m_s: float, limits: WpnavLimits) -> float:
    """The cruise speed of a rest-to-rest leg: ``speed_m_s`` if the leg is long enough to
    reach it, else the speed whose speed-up and braking take exactly the leg."""

    def run_m(v: float) -> float:  # the speed curve is symmetric: the mean speed is v / 2
        return v * _speed_up(v, limits)[1]  # speeding up and braking

    if run_m(speed_m_s) <= length_m:
        return speed_m_s
    lo, hi = 0.0, speed_m_s
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if run_m(mid) > length_m:
            hi = mid
        else:
            lo = mid
    return lo


def _jerk_pulse(t: FloatArray, start: float, accel: float, limits: WpnavLimits) -> FloatArray:
    """The jerk of one rise of the acceleration by ``accel`` (negative: a fall) from
    ``start``, on the times ``t``."""
    if accel == 0.0:
        return np.zeros_like(t)
    duration, ramp, peak = _rise_s(abs(accel), limits)
    u = t - start
    j = np.zeros_like(t)
    up = (u >= 0) & (u < ramp)
    j[up] = 0.5 * peak * (1.0 - np.cos(math.pi * u[up] / ramp))
    flat = (u >= ramp) & (u < duration - ramp)
    j[flat] = peak
    down = (u >= duration - ramp) & (u < duration)
    j[down] = 0.5 * peak * (1.0 + np.cos(math.pi * (u[down] - duration + ramp) / ramp))
    return j if accel > 0 else -j


@dataclass(frozen=True, slots=True)
class LegProfile:
    """One leg's distance, speed and acceleration along it, tabulated from rest to rest."""

    length_m: float
    speed_m_s: float  # the speed it is set to (a short leg stays below it)
    accel_end_s: float  # when it stops speeding up
    decel_start_s: float  # when it starts braking
    duration_s: float
    s_m: FloatArray
    v_m_s: FloatArray
    a_m_s2: FloatArray

    def at(self, t_s: float) -> tuple[float, float, float]:
        """(distance, speed, acceleration) at ``t_s`` from its start (held at the ends)."""
        if t_s <= 0.0:
            return 0.0, 0.0, 0.0
        if t_s >= self.duration_s:
            return self.length_m, 0.0, 0.0
        x = t_s / TABLE_STEP_S
        k = min(int(x), len(self.s_m) - 2)
        f = x - k
        s = self.s_m[k] + f * (self.s_m[k + 1] - self.s_m[k])
        v = self.v_m_s[k] + f * (self.v_m_s[k + 1] - self.v_m_s[k])
        a = self.a_m_s2[k] + f * (self.a_m_s2[k + 1] - self.a_m_s2[k])
        return float(s), float(v), float(a)


def leg_profile(
    length_m: float,
    speed_m_s: float,
    limits: WpnavLimits,
    first_speed_m_s: float | None = None,
    change_at_s: float = 0.0,
) -> LegProfile:
    """The rest-to-rest profile of a straight leg of ``length_m`` at ``speed_m_s``; with
    ``first_speed_m_s``, a leg built at that speed whose speed changed at ``change_at_s``
    (ArduCopter then changes speed once the leg's own speed-up is done)."""
    if length_m <= 1e-6:
        z = np.zeros(2)
        return LegProfile(length_m, 0.0, 0.0, 0.0, 0.0, z, z, z)
    v1 = _speed_for(length_m, speed_m_s if first_speed_m_s is None else first_speed_m_s, limits)
    a1, t1 = _speed_up(v1, limits)
    v2, change_s = v1, t1
    if first_speed_m_s is not None:
        change_s = max(t1, change_at_s)
        v2 = _changed_speed(length_m, speed_m_s, v1, t1, change_s, limits)
    a2, t2 = _speed_up(v2, limits)
    ac, tc = _speed_up(abs(v2 - v1), limits) if v2 != v1 else (0.0, 0.0)
    accel_end = change_s + tc if v2 != v1 else t1
    brake = accel_end + max(0.0, (length_m - _run_m(v1, t1, change_s, v2, limits)) / v2)
    duration = brake + t2
    n = math.ceil(duration / TABLE_STEP_S) + 2
    t: FloatArray = np.arange(n, dtype=np.float64) * TABLE_STEP_S
    jerk = (
        _jerk_pulse(t, 0.0, a1, limits)
        + _jerk_pulse(t, t1 - _rise_s(a1, limits)[0], -a1, limits)
        + _jerk_pulse(t, brake, -a2, limits)
        + _jerk_pulse(t, duration - _rise_s(a2, limits)[0], a2, limits)
    )
    if tc > 0.0:
        sign = 1.0 if v2 > v1 else -1.0
        jerk += _jerk_pulse(t, change_s, sign * ac, limits)
        jerk += _jerk_pulse(t, accel_end - _rise_s(ac, limits)[0], -sign * ac, limits)
    a = _integrate(jerk)
    vel = np.maximum(_integrate(a), 0.0)
    s = _integrate(vel)
    # the tabulation's small error: scaled to end exactly at the leg's length
    s *= length_m / max(float(s[min(n - 1, round(duration / TABLE_STEP_S))]), 1e-9)
    s = np.minimum(s, length_m)
    return LegProfile(length_m, speed_m_s, accel_end, brake, duration, s, vel, a)


def _run_m(v1: float, t1: float, change_s: float, v2: float, limits: WpnavLimits) -> float:
    """The distance a leg needs besides its cruise: up to ``v1`` (in ``t1``), held until
    ``change_s``, changed to ``v2``, braked from ``v2`` (each change's speed curve is
    symmetric, so its mean speed is the mean of its two ends)."""
    change = (v1 + v2) / 2 * _speed_up(abs(v2 - v1), limits)[1] if v2 != v1 else 0.0
    held = v1 * (change_s - t1) if v2 != v1 else 0.0
    return v1 * t1 / 2 + held + change + v2 * _speed_up(v2, limits)[1] / 2


def _changed_speed(
    length_m: float,
    speed_m_s: float,
    v1: float,
    t1: float,
    change_s: float,
    limits: WpnavLimits,
) -> float:
    """The speed a leg at ``v1`` changes to at ``change_s``: ``speed_m_s`` or the
    closest to it the rest of the leg still holds (``v1`` if too late to change)."""
    if _run_m(v1, t1, change_s, v1, limits) > length_m:
        return v1
    target = (
        min(speed_m_s, _speed_for(length_m, speed_m_s, limits)) if speed_m_s < v1 else speed_m_s
    )
    if _run_m(v1, t1, change_s, target, limits) <= length_m:
        return target
    lo, hi = v1, target
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _run_m(v1, t1, change_s, mid, limits) <= length_m else (lo, mid)
    return lo


def _integrate(y: FloatArray) -> FloatArray:
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1])) * TABLE_STEP_S
    return out


@dataclass(slots=True)
class _Leg:
    origin_m: FloatArray  # (3,) local NED
    direction: FloatArray  # (3,) unit
    profile: LegProfile
    built_speed_m_s: float
    t_s: float = 0.0

    @property
    def end_m(self) -> FloatArray:
        return self.origin_m + self.direction * self.profile.length_m

    def offset(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(position from its end, velocity, acceleration) at its own time ``t_s``."""
        s, v, a = self.profile.at(t_s)
        d = self.direction
        return d * (s - self.profile.length_m), d * v, d * a

    @property
    def remaining_s(self) -> float:
        return self.profile.duration_s - self.t_s


def _leg(origin: FloatArray, end: FloatArray, speed_m_s: float, limits: WpnavLimits) -> _Leg:
    delta = end - origin
    length = float(np.linalg.norm(delta))
    direction = delta / length if length > 1e-9 else np.zeros(3)
    return _Leg(origin.copy(), direction, leg_profile(length, speed_m_s, limits), speed_m_s)


@dataclass(slots=True)
class Navigator:
    """AUTO's position target along waypoints: :meth:`go` to a first waypoint,
    :meth:`advance` when it is reached, :meth:`set_speed` for DO_CHANGE_SPEED, and
    :meth:`step` the clock. ``then`` is the waypoint after the current one, which the
    vehicle is to pass through on its way (None: stop at the current one)."""

    limits: WpnavLimits
    position_m: FloatArray  # the target, local NED
    speed_m_s: float
    velocity_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    accel_m_s2: FloatArray = field(default_factory=lambda: np.zeros(3))
    this: _Leg | None = None
    after: _Leg | None = None  # the next leg (moving once the turn has started)
    before: _Leg | None = None  # the previous leg, finishing its braking

    @property
    def destination_m(self) -> FloatArray | None:
        return None if self.this is None else self.this.end_m

    @property
    def next_destination_m(self) -> FloatArray | None:
        return None if self.after is None else self.after.end_m

    def go(self, destination_m: FloatArray, then_m: FloatArray | None = None) -> None:
        """Fly from where the target is to ``destination_m``."""
        self.before = None
        self.this = _leg(self.position_m, destination_m, self.speed_m_s, self.limits)
        self.after = self._then(destination_m, then_m)

    def advance(self, then_m: FloatArray | None = None) -> None:
        """The current waypoint is reached: the leg started in the turn becomes the
        current one (the finished leg keeps braking); ``then_m`` is the next."""
        assert self.this is not None and self.after is not None
        self.before, self.this = self.this, self.after
        self.after = self._then(self.this.end_m, then_m)

    def set_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED: the legs not yet braking change speed."""
        self.speed_m_s = speed_m_s
        for leg in (self.this, self.after):
            if leg is None or leg.t_s >= leg.profile.decel_start_s:
                continue
            length = leg.profile.length_m
            if speed_m_s < leg.built_speed_m_s and leg.t_s < leg.profile.accel_end_s:
                # slower while still speeding up: its speed-up aims at the new speed (the
                # target jumps by what the two speed-ups differ so far, centimetres where
                # sprayplan's missions change speed, a second into a leg)
                leg.profile = leg_profile(length, speed_m_s, self.limits)
                leg.built_speed_m_s = speed_m_s
            else:
                leg.profile = leg_profile(
                    length,
                    speed_m_s,
                    self.limits,
                    first_speed_m_s=leg.built_speed_m_s,
                    change_at_s=leg.t_s,
                )

    def _then(self, start_m: FloatArray, then_m: FloatArray | None) -> _Leg | None:
        return None if then_m is None else _leg(start_m, then_m, self.speed_m_s, self.limits)

    def step(self, dt_s: float) -> bool:
        """Move the target by ``dt_s``; True once the current waypoint counts as reached
        (its leg done, or half-way through the turn onto the next)."""
        if self.this is None:
            return False
        this, after = self.this, self.after
        if self.before is not None:
            self.before.t_s = min(self.before.t_s + dt_s, self.before.profile.duration_s)
            if self.before.remaining_s <= 0.0:
                self.before = None
        this.t_s = min(this.t_s + dt_s, this.profile.duration_s)
        if after is not None and after.t_s > 0.0:
            after.t_s = min(after.t_s + dt_s, after.profile.duration_s)
        elif after is not None and self._may_turn(this, after):
            after.t_s = dt_s
        self._target()
        if this.remaining_s <= 0.0:
            return True
        return after is not None and after.t_s > 0.0 and after.t_s >= this.remaining_s

    def _may_turn(self, this: _Leg, after: _Leg) -> bool:
        if this.t_s < this.profile.decel_start_s or this.remaining_s > after.profile.accel_end_s:
            return False
        half = 0.5 * this.remaining_s
        p1, v1, a1 = this.offset(this.t_s + half)
        p2, v2, a2 = after.offset(half)
        p = p1 + p2 + after.direction * after.profile.length_m
        v, a = v1 + v2, a1 + a2
        return bool(
            np.linalg.norm(p) < self.limits.radius_m
            and np.linalg.norm(v) < min(this.profile.speed_m_s, after.profile.speed_m_s)
            and math.hypot(a[0], a[1]) < self.limits.corner_accel_m_s2
        )

    def _target(self) -> None:
        assert self.this is not None
        end = self.destination_m
        assert end is not None
        p, v, a = self.this.offset(self.this.t_s)
        pos, vel, acc = end + p, v.copy(), a.copy()
        for leg in (self.before, self.after):
            if leg is None or leg.t_s <= 0.0:
                continue
            lp, lv, la = leg.offset(leg.t_s)
            if leg is self.after:
                lp = lp + leg.direction * leg.profile.length_m  # from its start
            pos, vel, acc = pos + lp, vel + lv, acc + la
        self.position_m, self.velocity_m_s, self.accel_m_s2 = pos, vel, acc


@dataclass(frozen=True, slots=True)
class NavTrace:
    """The target's flight through a mission's waypoints: times (K,), positions and
    velocities (K, 3) local NED; ``corner`` (K,): the waypoint whose corner the target is
    rounding (-1: on a straight leg, or stopped); ``reached_s`` (W,): when each waypoint
    counted as reached (the mission runs its DO items then)."""

    t_s: FloatArray
    position_m: FloatArray
    velocity_m_s: FloatArray
    corner: IntArray
    reached_s: FloatArray

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1]) if len(self.t_s) else 0.0


@dataclass(frozen=True, slots=True)
class Waypoint:
    """A mission waypoint, with the DO_CHANGE_SPEED that follows it (run when it is
    reached), if any; ``hold_s`` > 0: the vehicle stops there and waits that long before
    it counts as reached (ArduCopter's NAV_WAYPOINT delay, param1: no corner is cut)."""

    position_m: FloatArray
    speed_after_m_s: float | None = None
    hold_s: float = 0.0


def fly_waypoints(
    start_m: FloatArray,
    speed_m_s: float,
    waypoints: Sequence[Waypoint],
    limits: WpnavLimits,
    step_s: float = 0.02,
) -> NavTrace:
    """The target from ``start_m`` through ``waypoints``, passing through all but the
    last (and those it holds at), as AUTO steps it: the prediction of a mission flight."""
    nav = Navigator(limits, np.asarray(start_m, dtype=np.float64).copy(), speed_m_s)
    times, rows, vels = [0.0], [nav.position_m.copy()], [nav.velocity_m_s.copy()]
    corners = [-1]
    reached_s: list[float] = []
    if waypoints:
        nav.go(waypoints[0].position_m, _then(waypoints, 0))
    k, t = 0, 0.0

    def sample(corner: int) -> None:
        times.append(t)
        rows.append(nav.position_m.copy())
        vels.append(nav.velocity_m_s.copy())
        corners.append(corner)

    while k < len(waypoints):
        reached = nav.step(step_s)
        t += step_s
        turning = nav.after is not None and nav.after.t_s > 0.0
        sample(k if turning else (k - 1 if nav.before is not None else -1))
        if not reached:
            continue
        held = waypoints[k].hold_s
        for _ in range(math.ceil(held / step_s) if held > 0 else 0):  # stopped there
            t += step_s
            nav.step(step_s)
            sample(-1)
        reached_s.append(t)
        speed = waypoints[k].speed_after_m_s
        if speed is not None:
            nav.set_speed(speed)
        k += 1
        if k < len(waypoints):
            if nav.after is None:  # it stopped at the last: a leg from where it is
                nav.go(waypoints[k].position_m, _then(waypoints, k))
            else:
                nav.advance(_then(waypoints, k))
    return NavTrace(
        np.array(times),
        np.array(rows),
        np.array(vels),
        np.array(corners, dtype=np.int64),
        np.array(reached_s),
    )


def _then(waypoints: Sequence[Waypoint], k: int) -> FloatArray | None:
    """The waypoint after ``k`` when the vehicle passes ``k`` on its way there (None: it
    stops at ``k``: the last, or one it holds at)."""
    if k + 1 >= len(waypoints) or waypoints[k].hold_s > 0:
        return None
    return waypoints[k + 1].position_m
