"""Setpoints and spray schedule: they reproduce the trajectory, spray exactly where due."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, reject, settings

from sprayplan.errors import PlanningError
from sprayplan.flight.footprint_report import application_rate, check_footprint, footprint_figures
from sprayplan.flight.path import FlightPath, plan_flight_path
from sprayplan.flight.schedule import CSV_HEADER, FlightSchedule, build_schedule, spray_intervals
from sprayplan.mission import MissionSpec, load_mission
from sprayplan.output.setpoints_csv import write_setpoints_csv
from sprayplan.planning.coverage import plan_coverage
from tests.conftest import MISSIONS
from tests.strategies import scenes


def planned(name: str) -> tuple[MissionSpec, FlightPath, FlightSchedule]:
    spec = load_mission(MISSIONS / f"{name}.yaml")
    plan = plan_coverage(spec)
    path = plan_flight_path(plan)
    return spec, path, build_schedule(spec, path)


@pytest.fixture(scope="module")
def demo() -> tuple[MissionSpec, FlightPath, FlightSchedule]:
    return planned("demo")


def test_setpoints_reproduce_the_trajectory(
    demo: tuple[MissionSpec, FlightPath, FlightSchedule],
) -> None:
    spec, path, sched = demo
    after = sched.t_s >= sched.takeoff_s
    t = sched.t_s[after] - sched.takeoff_s
    for r, got in (
        (0, sched.position_ned_m),
        (1, sched.velocity_ned_m_s),
        (2, sched.accel_ned_m_s2),
    ):
        xy = path.trajectory.evaluate(t, r)
        assert np.max(np.abs(got[after, 0] - xy[:, 1])) <= 1e-9  # north = local y
        assert np.max(np.abs(got[after, 1] - xy[:, 0])) <= 1e-9  # east = local x
    assert np.allclose(sched.position_ned_m[after, 2], -spec.vehicle.spray_altitude_m)
    # regular samples at the rate, from the ground to home at altitude
    dt = np.diff(sched.t_s)
    assert np.allclose(dt[:-1], 1.0 / spec.planning.setpoint_rate_hz)
    assert np.allclose(sched.position_ned_m[0], [spec.home_m[1], spec.home_m[0], 0.0])
    assert np.allclose(sched.position_ned_m[-1, :2], [spec.home_m[1], spec.home_m[0]], atol=1e-9)
    # the climb is smooth and within the limits
    climb = ~after
    assert np.all(np.abs(sched.velocity_ned_m_s[climb, 2]) <= spec.vehicle.max_speed_m_s)
    assert np.all(np.abs(sched.accel_ned_m_s2[climb, 2]) <= spec.vehicle.max_accel_m_s2 + 1e-9)


def test_spray_commands_lead_the_spray_legs_by_the_latency(
    demo: tuple[MissionSpec, FlightPath, FlightSchedule],
) -> None:
    spec, _path, sched = demo
    lead = spec.spray.latency_s
    step = 1.0 / spec.planning.setpoint_rate_hz
    intervals = sched.spray_intervals_s
    assert len(intervals) > 0
    times = np.array([c.t_s for c in sched.commands])
    values = np.array([c.fraction for c in sched.commands])
    for on, off in intervals:
        assert np.any(np.isclose(times, on - lead) & (values > 0))
        assert np.any(np.isclose(times, off - lead) & (values == 0))
    # the setpoints' spray column follows, to one sample
    inside = np.zeros(len(sched.t_s), dtype=bool)
    near = np.zeros(len(sched.t_s), dtype=bool)
    for on, off in intervals:
        inside |= (sched.t_s >= on - lead + step) & (sched.t_s <= off - lead - step)
        near |= (sched.t_s >= on - lead - step) & (sched.t_s <= off - lead + step)
    assert np.all(sched.spray[inside] > 0)
    assert np.all(sched.spray[~near] == 0)


def test_speed_flow_mode_keeps_the_application_rate_steady(
    demo: tuple[MissionSpec, FlightPath, FlightSchedule],
) -> None:
    spec, path, _ = demo
    assert spec.spray.flow_mode == "speed"
    rate = application_rate(spec, path.trajectory, spray_intervals(path))
    assert rate is not None
    assert rate["cv"] < 0.1 and rate["share_within_10_percent"] > 0.85
    steady = dataclasses.replace(spec, spray=dataclasses.replace(spec.spray, flow_mode="constant"))
    constant = application_rate(steady, path.trajectory, spray_intervals(path))
    assert constant is not None and constant["cv"] > rate["cv"]


@pytest.mark.parametrize("name", ["demo", "concave", "geodetic", "nospray", "geojson"])
def test_flown_footprint_covers_everything_and_keeps_out_of_no_spray(name: str) -> None:
    spec = load_mission(MISSIONS / f"{name}.yaml")
    plan = plan_coverage(spec)
    path = plan_flight_path(plan)
    f = footprint_figures(spec, plan.sprayable, path.trajectory, spray_intervals(path))
    assert f.coverage_ratio >= 1 - 1e-6
    assert f.no_spray_intrusion_m2 == 0.0
    assert (
        f.min_clearance_m - spec.vehicle.tracking_tolerance_m
        >= spec.planning.obstacle_clearance_m - 1e-6
    )


@settings(
    max_examples=6,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(spec=scenes())
def test_generated_scenes_are_covered_by_the_trajectory(spec: MissionSpec) -> None:
    assume(len(spec.infected_points_m) > 0)
    try:
        plan = plan_coverage(spec)
    except PlanningError:
        reject()  # a scene with nothing to spray, or cut off from home
    path = plan_flight_path(plan)
    f = footprint_figures(spec, plan.sprayable, path.trajectory, spray_intervals(path))
    assert f.coverage_ratio >= 1 - 1e-6
    assert f.no_spray_intrusion_m2 == 0.0


def test_csv_has_the_documented_header(
    tmp_path: Path, demo: tuple[MissionSpec, FlightPath, FlightSchedule]
) -> None:
    _, _, sched = demo
    out = tmp_path / "setpoints.csv"
    write_setpoints_csv(sched, out)
    lines = out.read_text().splitlines()
    assert lines[0] == CSV_HEADER
    assert len(lines) == len(sched.t_s) + 1
    row = np.array(lines[100].split(","), dtype=float)
    assert row[0] == pytest.approx(sched.t_s[99], abs=1e-6)


def test_a_coverage_gap_is_refused_saying_where() -> None:
    spec = load_mission(MISSIONS / "geodetic.yaml")
    plan = plan_coverage(spec)
    path = plan_flight_path(plan)
    # a nozzle that stays shut over the first spray piece leaves that strip unsprayed
    first = int(np.flatnonzero(path.spray)[0])
    spray = path.spray.copy()
    spray[first] = False
    broken = dataclasses.replace(path, spray=spray)
    figures = footprint_figures(spec, plan.sprayable, broken.trajectory, spray_intervals(broken))
    with pytest.raises(PlanningError, match=r"covers only 0\.\d+ of the target .* near \["):
        check_footprint(figures)


def test_the_nose_stays_on_the_strip_axis_and_turns_within_the_yaw_rate_limit(
    demo: tuple[MissionSpec, FlightPath, FlightSchedule],
) -> None:
    """No swing at the strip ends: one heading through every spray leg (along its line,
    either way), and nowhere a yaw rate over ``max_yaw_rate_deg_s``."""
    spec, _, sched = demo
    yaw = np.unwrap(np.radians(sched.yaw_deg))
    rate = np.degrees(np.abs(np.diff(yaw)) / np.diff(sched.t_s))
    assert rate.max() <= spec.vehicle.max_yaw_rate_deg_s * (1 + 1e-6)
    for a, b in sched.spray_intervals_s:
        inside = (sched.t_s >= a) & (sched.t_s <= b)
        pos = sched.position_ned_m[inside, :2]
        if len(pos) < 2 or np.hypot(*(pos[-1] - pos[0])) < 1.0:
            continue
        axis = np.degrees(np.arctan2(*(pos[-1] - pos[0])[::-1]))
        off_axis = (sched.yaw_deg[inside] - axis + 90.0) % 180.0 - 90.0
        # strips bend round obstacles; the heading is their mean line's
        assert np.ptp(np.degrees(yaw[inside])) < 1e-6
        assert np.all(np.abs(off_axis) < 15.0)
