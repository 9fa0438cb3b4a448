"""ArduCopter's waypoint navigation as modelled: rest-to-rest legs within the limits,
corners rounded inside the waypoint radius without stopping, speed changes as ArduCopter
SITL flew them."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sprayplan.flight.wpnav import (
    TABLE_STEP_S,
    Waypoint,
    WpnavLimits,
    fly_waypoints,
    leg_profile,
)
from sprayplan.mission import load_mission
from sprayplan.output.report import plan_report
from sprayplan.pipeline import plan_mission
from tests.conftest import MISSIONS

LIMITS = WpnavLimits()


@settings(max_examples=40, deadline=None)
@given(
    length_m=st.floats(0.05, 200.0),
    speed_m_s=st.floats(0.5, 12.0),
)
def test_a_leg_goes_from_rest_to_rest_within_the_limits(length_m: float, speed_m_s: float) -> None:
    p = leg_profile(length_m, speed_m_s, LIMITS)
    end = round(p.duration_s / TABLE_STEP_S)
    assert p.s_m[0] == 0.0 and abs(p.s_m[end] - length_m) < 1e-9
    assert np.all(np.diff(p.s_m) >= -1e-12)  # never backwards
    assert abs(p.v_m_s[end]) < 0.01 and abs(p.a_m_s2[end]) < 0.01
    assert p.v_m_s.max() <= speed_m_s * 1.001
    assert np.abs(p.a_m_s2).max() <= LIMITS.accel_m_s2 * 1.01
    jerk = np.diff(p.a_m_s2) / TABLE_STEP_S
    assert np.abs(jerk).max() <= LIMITS.jerk_m_s3 * 1.02
    assert p.at(p.duration_s + 1.0) == (length_m, 0.0, 0.0)


def test_a_long_leg_cruises_and_a_short_one_never_reaches_its_speed() -> None:
    long = leg_profile(100.0, 8.0, LIMITS)
    assert long.v_m_s.max() == np.float64(long.v_m_s.max()) and long.v_m_s.max() > 7.99
    # speeding up to 8 m/s: the jerk's rise (0.3 s), then to 2.5 m/s^2 at 1 m/s^3, held
    ramp_s = 0.3 + 2.5 / 1.0 + 8.0 / 2.5
    assert long.duration_s == np.float64(long.duration_s)
    assert abs(long.duration_s - (100.0 / 8.0 + ramp_s)) < 0.05
    short = leg_profile(1.0, 3.0, LIMITS)
    assert short.v_m_s.max() < 1.5  # the default jerk allows about 1 m/s over a metre
    assert short.duration_s > 1.5


def test_a_speed_raised_on_a_started_leg_takes_effect_after_its_speed_up() -> None:
    """ArduCopter SITL, nospray mission: the transit after a strip, built at the spray
    speed (3 m/s) and raised to 8 m/s as it started, held 3 m/s before speeding up."""
    p = leg_profile(98.6, 8.0, LIMITS, first_speed_m_s=3.0, change_at_s=0.5)
    first = leg_profile(98.6, 3.0, LIMITS)
    k = int(first.accel_end_s / TABLE_STEP_S)
    assert abs(p.v_m_s[k] - 3.0) < 0.01  # at 3 m/s when the first speed-up ends
    assert p.v_m_s.max() > 7.99 and p.accel_end_s > first.accel_end_s + 3.0
    end = round(p.duration_s / TABLE_STEP_S)
    assert abs(p.s_m[end] - 98.6) < 1e-9 and abs(p.v_m_s[end]) < 0.01


def _corner(angle_deg: float, length_m: float = 30.0) -> tuple[list[Waypoint], np.ndarray]:
    a = math.radians(angle_deg)
    corner = np.array([length_m, 0.0, -3.0])
    end = corner + length_m * np.array([math.cos(a), math.sin(a), 0.0])
    return [Waypoint(corner), Waypoint(end)], corner


def test_a_corner_is_rounded_inside_the_waypoint_radius_without_stopping() -> None:
    waypoints, corner = _corner(90.0)
    trace = fly_waypoints(np.array([0.0, 0.0, -3.0]), 5.0, waypoints, LIMITS)
    gap = np.linalg.norm(trace.position_m - corner, axis=1)
    k = int(np.argmin(gap))
    # cut, about the radius: the rule holds the turn's midpoint within it
    assert 0.05 < gap[k] < LIMITS.radius_m + 0.05
    speed = np.linalg.norm(trace.velocity_m_s, axis=1)
    assert speed[k] > 1.0  # through the turn without stopping
    acc = np.diff(trace.velocity_m_s[:, :2], axis=0) / np.diff(trace.t_s)[:, None]
    assert np.linalg.norm(acc, axis=1).max() <= LIMITS.corner_accel_m_s2
    # ends at rest on the last waypoint
    assert np.linalg.norm(trace.position_m[-1] - waypoints[-1].position_m) < 1e-6
    assert speed[-1] < 0.01
    # never outside the two legs' triangle (the cut is on the inside of the corner)
    p = trace.position_m
    assert np.all(p[:, 0] <= corner[0] + 1e-9) and np.all(p[:, 1] >= -1e-9)


def test_a_straight_line_through_a_waypoint_keeps_its_speed() -> None:
    waypoints = [Waypoint(np.array([30.0, 0.0, -3.0])), Waypoint(np.array([60.0, 0.0, -3.0]))]
    trace = fly_waypoints(np.array([0.0, 0.0, -3.0]), 5.0, waypoints, LIMITS)
    speed = np.linalg.norm(trace.velocity_m_s, axis=1)
    near = np.abs(trace.position_m[:, 0] - 30.0) < 3.0
    assert speed[near].min() > 4.0
    one_leg = leg_profile(60.0, 5.0, LIMITS).duration_s
    assert trace.duration_s < one_leg + 1.5  # about one leg's time, not two stops


def test_a_speed_change_after_a_waypoint_applies_to_the_next_leg() -> None:
    waypoints = [
        Waypoint(np.array([60.0, 0.0, -3.0]), speed_after_m_s=2.0),
        Waypoint(np.array([60.0, 40.0, -3.0])),
    ]
    trace = fly_waypoints(np.array([0.0, 0.0, -3.0]), 6.0, waypoints, LIMITS)
    speed = np.linalg.norm(trace.velocity_m_s, axis=1)
    first = trace.position_m[:, 1] < 0.5
    second = trace.position_m[:, 1] > 10.0
    assert speed[first].max() > 5.9
    assert speed[second].max() < 2.01


def test_a_mission_flight_is_timed_by_the_autopilots_own_navigation() -> None:
    spec = load_mission(MISSIONS / "nospray.yaml")
    ardupilot = plan_mission(spec, autopilot="ardupilot", mode="mission")
    assert ardupilot.mission is not None and ardupilot.mission_flight is not None
    flight_s = ardupilot.mission_flight.flight_time_s
    # the waypoints' stop-to-stop legs take longer than the trajectory's smooth turns
    assert ardupilot.planned_flight_time_s == flight_s > 1.1 * ardupilot.schedule.duration_s
    assert plan_report(ardupilot)["mission_flight"]["flight_time_s"] == flight_s
    px4 = plan_mission(spec, autopilot="px4", mode="mission")
    assert px4.mission_flight is None  # not modelled: the trajectory's time stands
    assert px4.planned_flight_time_s == px4.schedule.duration_s
    offboard = plan_mission(spec, autopilot="ardupilot", mode="offboard")
    assert offboard.mission_flight is None
    assert offboard.planned_flight_time_s == offboard.schedule.duration_s
