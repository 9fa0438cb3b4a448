"""The simulator's telemetry: one encoder per message, sent at its rate.

:data:`ENCODERS` maps a message name to the function that builds it from the vehicle's
state (what MAVSDK needs, vehicle facts: HEARTBEAT echoing the mode, SYS_STATUS health
bits, GPS, positions, attitude, landed state, battery; HOME_POSITION and
AUTOPILOT_VERSION on request). :func:`send_due` sends each stream on its own schedule,
which never drifts with the physics step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mav

from sprayplan.arrays import FloatArray
from sprayplan.vehicle.sim.modes import PX4_LAND, PX4_TAKEOFF, custom_mode
from sprayplan.vehicle.sim.state import SimState

SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)


def _boot_ms(sim: SimState) -> int:
    return int(sim.t_s * 1000) & 0xFFFFFFFF


def _geodetic(sim: SimState, ned: FloatArray) -> tuple[float, float, float]:
    """(lat, lon, altitude AMSL) of a local NED point."""
    lon, lat = sim.frame.to_geodetic(np.array([[ned[1], ned[0]]]))[0]
    return float(lat), float(lon), sim.config.home_alt_amsl_m - float(ned[2])


def _heartbeat(sim: SimState) -> Any:
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mav.MAV_MODE_FLAG_SAFETY_ARMED if sim.armed else 0
    )
    autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA if sim.ardupilot else mav.MAV_AUTOPILOT_PX4
    state = mav.MAV_STATE_ACTIVE if sim.armed else mav.MAV_STATE_STANDBY
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_QUADROTOR, autopilot, base, custom_mode(sim.config.flavor, sim.mode), state, 3
    )


def _sys_status(sim: SimState) -> Any:
    health = SENSORS if sim.gps_ok else SENSORS & ~mav.MAV_SYS_STATUS_SENSOR_GPS
    if sim.config.faults.refuse_arming:
        health &= ~mav.MAV_SYS_STATUS_PREARM_CHECK
    return mav.MAVLink_sys_status_message(
        SENSORS,
        SENSORS,
        health,
        200,
        int(16000 * (0.8 + 0.2 * sim.battery)),
        -1,
        int(sim.battery * 100),
        0,
        0,
        0,
        0,
        0,
        0,
    )


def _gps_raw(sim: SimState) -> Any:
    pos, vel = sim.body.estimate()
    lat, lon, amsl = _geodetic(sim, pos)
    fix = 6 if sim.gps_ok else 0  # RTK fixed, as ArduPilot's SITL reports it
    return mav.MAVLink_gps_raw_int_message(
        int(sim.t_s * 1e6),
        fix,
        int(lat * 1e7),
        int(lon * 1e7),
        int(amsl * 1000),
        80,
        120,
        int(math.hypot(vel[0], vel[1]) * 100),
        0,
        12 if fix else 0,
    )


def _global_position(sim: SimState) -> Any:
    pos, vel = sim.body.estimate()
    lat, lon, amsl = _geodetic(sim, pos)
    return mav.MAVLink_global_position_int_message(
        _boot_ms(sim),
        int(lat * 1e7),
        int(lon * 1e7),
        int(amsl * 1000),
        int(-pos[2] * 1000),
        int(vel[0] * 100),
        int(vel[1] * 100),
        int(vel[2] * 100),
        0,
    )


def _local_position(sim: SimState) -> Any:
    pos, vel = sim.body.estimate()
    return mav.MAVLink_local_position_ned_message(_boot_ms(sim), *pos, *vel)


def _attitude(sim: SimState) -> Any:
    _, vel = sim.body.estimate()
    yaw = math.atan2(vel[1], vel[0]) if math.hypot(vel[0], vel[1]) > 0.2 else 0.0
    return mav.MAVLink_attitude_message(_boot_ms(sim), 0.0, 0.0, yaw, 0.0, 0.0, 0.0)


def _extended_state(sim: SimState) -> Any:
    if sim.landed:
        landed = mav.MAV_LANDED_STATE_ON_GROUND
    elif sim.mode == PX4_TAKEOFF:
        landed = mav.MAV_LANDED_STATE_TAKEOFF
    elif sim.mode == PX4_LAND:
        landed = mav.MAV_LANDED_STATE_LANDING
    else:
        landed = mav.MAV_LANDED_STATE_IN_AIR
    return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, landed)


def _battery(sim: SimState) -> Any:
    """The flight battery (monitor 0) and, with a tank loaded, its level as monitor
    :data:`TANK_BATTERY_ID`, as ArduPilot reports a fuel-level monitor (remaining %)."""
    volts = [int(4000 + 200 * sim.battery)] * 4 + [65535] * 6
    out = [
        mav.MAVLink_battery_status_message(
            0, 0, 0, 2500, volts, 1000, -1, -1, int(sim.battery * 100)
        )
    ]
    tank = sim.config.tank_l
    if tank and sim.liquid_l is not None:
        level = round(100.0 * sim.liquid_l / tank)
        out.append(
            mav.MAVLink_battery_status_message(
                TANK_BATTERY_ID, 0, 0, 32767, [65535] * 10, -1, -1, -1, level
            )
        )
    return out


#: The simulator's tank-level monitor (``spray.tank_level_battery`` of a mission flown on it).
TANK_BATTERY_ID = 1


def _wind_ne(sim: SimState) -> tuple[float, float]:
    """The wind blowing now (north, east m/s), reported as the simulator's estimate (an
    autopilot's is noisier)."""
    north, east, _ = sim.body.wind_m_s()
    return float(north), float(east)


def _wind(sim: SimState) -> Any:
    """ArduPilot's WIND: the direction the wind comes from (deg) and its speed."""
    north, east = _wind_ne(sim)
    from_deg = (math.degrees(math.atan2(-east, -north)) + 360.0) % 360.0
    return apm.MAVLink_wind_message(from_deg, math.hypot(north, east), 0.0)


def _wind_cov(sim: SimState) -> Any:
    """PX4's WIND_COV: the wind's north and east velocity (m/s)."""
    north, east = _wind_ne(sim)
    return mav.MAVLink_wind_cov_message(
        int(sim.t_s * 1e6), north, east, 0.0, 0.1, 0.1, float("nan"), 0.3, 0.3
    )


def _home_position(sim: SimState) -> Any:
    hl, hn, ha = _geodetic(sim, np.zeros(3))
    return mav.MAVLink_home_position_message(
        int(hl * 1e7),
        int(hn * 1e7),
        int(ha * 1000),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
    )


def _autopilot_version(_sim: SimState) -> Any:
    caps = (
        mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    )
    return mav.MAVLink_autopilot_version_message(
        caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1
    )


ENCODERS: dict[str, Callable[[SimState], Any]] = {
    "HEARTBEAT": _heartbeat,
    "SYS_STATUS": _sys_status,
    "GPS_RAW_INT": _gps_raw,
    "GLOBAL_POSITION_INT": _global_position,
    "LOCAL_POSITION_NED": _local_position,
    "ATTITUDE": _attitude,
    "EXTENDED_SYS_STATE": _extended_state,
    "BATTERY_STATUS": _battery,
    "HOME_POSITION": _home_position,
    "AUTOPILOT_VERSION": _autopilot_version,
    "WIND": _wind,
    "WIND_COV": _wind_cov,
}


def send_by_name(sim: SimState, name: str) -> None:
    encoder = ENCODERS.get(name)
    if encoder is not None:
        sent = encoder(sim)
        for message in sent if isinstance(sent, list) else [sent]:
            sim.send(message)


def send_by_id(sim: SimState, msg_id: int) -> None:
    if msg_id in MESSAGES:
        send_by_name(sim, MESSAGES[msg_id].msgname)


#: The messages the simulator knows by id: common's and ArduPilot's own (WIND).
MESSAGES = apm.mavlink_map


def send_due(sim: SimState) -> None:
    """Every stream whose time has come (keeping each schedule; catching up only once)."""
    for name, hz in list(sim.rates.items()):
        due = sim.next_send.get(name, 0.0)
        if hz > 0 and sim.t_s + 1e-9 >= due:
            sim.next_send[name] = max(due + 1.0 / hz, sim.t_s)
            send_by_name(sim, name)
