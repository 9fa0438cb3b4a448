"""A schedule straight from home to a point, whatever lies between: the flight a wrong
setpoint makes, to show what the autopilot's fence does with it."""

from __future__ import annotations

import numpy as np

from sprayplan.flight.schedule import FlightSchedule, SprayCommand
from sprayplan.mission.model import MissionSpec

#: In the demo mission, through the barn's south-west arm (local east, north) from home:
#: the barn's fence zone is crossed at 3 m/s.
INTO_BARN = (75.0, 49.0)
RATE_HZ = 20.0
HOLD_S = 2.0  # at the spray altitude above home before the run


def straight_schedule(
    spec: MissionSpec, to_m: tuple[float, float], speed_m_s: float = 3.0, accel_m_s2: float = 1.0
) -> FlightSchedule:
    """Hold above home, then fly a trapezoidal-speed straight line to ``to_m`` (local
    east, north) at the spray altitude, spraying all the way, and hold there."""
    home = np.asarray(spec.home_m, dtype=float)
    goal = np.asarray(to_m, dtype=float)
    length = float(np.hypot(*(goal - home)))
    u = (goal - home) / length
    ramp_s = speed_m_s / accel_m_s2
    cruise_s = max(0.0, (length - speed_m_s * ramp_s) / speed_m_s)
    run_s = 2.0 * ramp_s + cruise_s
    t = np.arange(0.0, HOLD_S + run_s + HOLD_S, 1.0 / RATE_HZ)
    tau = np.clip(t - HOLD_S, 0.0, run_s)
    s = np.where(
        tau < ramp_s,
        0.5 * accel_m_s2 * tau**2,
        np.where(
            tau < ramp_s + cruise_s,
            0.5 * speed_m_s * ramp_s + speed_m_s * (tau - ramp_s),
            length - 0.5 * accel_m_s2 * (run_s - tau) ** 2,
        ),
    )
    v = np.where(tau < ramp_s, accel_m_s2 * tau, np.where(tau < ramp_s + cruise_s, speed_m_s,
                 accel_m_s2 * (run_s - tau)))  # fmt: skip
    v = np.where((t > HOLD_S) & (t < HOLD_S + run_s), v, 0.0)
    en = home + s[:, None] * u
    alt = spec.vehicle.spray_altitude_m
    position = np.column_stack([en[:, 1], en[:, 0], np.full(len(t), -alt)])
    velocity = np.column_stack([v * u[1], v * u[0], np.zeros(len(t))])
    yaw = np.full(len(t), float(np.degrees(np.arctan2(u[0], u[1]))))
    return FlightSchedule(
        t_s=t,
        position_ned_m=position,
        velocity_ned_m_s=velocity,
        accel_ned_m_s2=np.zeros((len(t), 3)),
        yaw_deg=yaw,
        spray=np.where((t >= HOLD_S) & (t < HOLD_S + run_s), 1.0, 0.0),
        commands=(SprayCommand(HOLD_S, 1.0, 0), SprayCommand(HOLD_S + run_s, 0.0, 0)),
        takeoff_s=0.0,
        spray_intervals_s=np.array([[HOLD_S, HOLD_S + run_s]]),
    )
