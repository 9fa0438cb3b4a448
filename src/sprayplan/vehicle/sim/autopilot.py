"""A simulated autopilot that speaks MAVLink 2 like PX4 (or ArduPilot) SITL.

What MAVSDK 4.x needs from an autopilot (``../shared/reference/vehicle-facts.md``) is what
this implements: HEARTBEAT from compid 1 echoing the current mode, SYS_STATUS health bits,
the position/attitude/extended-state streams, HOME_POSITION and AUTOPILOT_VERSION on
request, COMMAND_ACK for every command (with a STATUSTEXT reason on refusals), the PARAM
protocol, and offboard as PX4 does it: the switch is refused unless setpoints have
streamed at >= 2 Hz over the last second, and losing them for COM_OF_LOSS_T triggers the
configured failsafe. Spray commands (DO_SET_ACTUATOR, DO_SET_SERVO, DO_SPRAYER) are
recorded with their time; the liquid reaches the ground ``nozzle_latency_s`` later, which
is what the ground truth logs.

Time is simulation time, advanced in fixed physics steps; :meth:`SimAutopilot.run` paces
it against the wall clock with a speed-up factor, and tests can call :meth:`step`.
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from sprayplan.geo import LocalFrame
from sprayplan.io import atomic_open
from sprayplan.vehicle.sim import missions
from sprayplan.vehicle.sim.dynamics import DynamicsConfig, PointMass, Target
from sprayplan.vehicle.sim.missions import MissionStore

Flavor = Literal["px4", "ardupilot"]

#: ArduPilot's sprayer command (in its dialect, not in common).
MAV_CMD_DO_SPRAYER = 216
SPRAY_COMMANDS = (mav.MAV_CMD_DO_SET_ACTUATOR, mav.MAV_CMD_DO_SET_SERVO, MAV_CMD_DO_SPRAYER)
ACCEPTED: int = int(mav.MAV_RESULT_ACCEPTED)
DENIED: int = int(mav.MAV_RESULT_DENIED)

# PX4 custom modes: (main, sub)
PX4_MANUAL = (1, 0)
PX4_POSCTL = (3, 0)
PX4_TAKEOFF = (4, 2)
PX4_HOLD = (4, 3)
PX4_MISSION = (4, 4)
PX4_RTL = (4, 5)
PX4_LAND = (4, 6)
PX4_OFFBOARD = (6, 0)
PX4_NAMES = {
    PX4_MANUAL: "MANUAL",
    PX4_POSCTL: "POSCTL",
    PX4_TAKEOFF: "TAKEOFF",
    PX4_HOLD: "HOLD",
    PX4_MISSION: "MISSION",
    PX4_RTL: "RTL",
    PX4_LAND: "LAND",
    PX4_OFFBOARD: "OFFBOARD",
}
# ArduCopter mode numbers for the same behaviours (heartbeat), and what each request means
COPTER = {
    PX4_MANUAL: 0,
    PX4_POSCTL: 16,
    PX4_HOLD: 5,
    PX4_TAKEOFF: 4,
    PX4_MISSION: 3,
    PX4_RTL: 6,
    PX4_LAND: 9,
    PX4_OFFBOARD: 4,
}
COPTER_MODES = {
    0: PX4_MANUAL,  # STABILIZE
    2: PX4_POSCTL,  # ALT_HOLD
    3: PX4_MISSION,  # AUTO
    4: PX4_OFFBOARD,  # GUIDED
    5: PX4_HOLD,  # LOITER
    6: PX4_RTL,
    9: PX4_LAND,
    16: PX4_POSCTL,  # POSHOLD
    17: PX4_HOLD,  # BRAKE
}

SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)

#: Ground-truth samples per second of simulation time.
TRUTH_HZ = 20.0
TRUTH_HEADER = "t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,spray"

#: Default telemetry rates (Hz) by message name.
RATES_HZ = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 2.0,
    "GPS_RAW_INT": 5.0,
    "GLOBAL_POSITION_INT": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "ATTITUDE": 10.0,
    "EXTENDED_SYS_STATE": 2.0,
    "BATTERY_STATUS": 1.0,
}

DEFAULT_PARAMS: dict[str, float] = {
    "MIS_TAKEOFF_ALT": 2.5,
    "COM_OF_LOSS_T": 1.0,
    "COM_OBL_RC_ACT": 5.0,  # 5 hold, 4 land
    "MPC_XY_VEL_MAX": 10.0,
    "MIS_ITEM_LIMIT": 500.0,
    "COM_DISARM_LAND": 2.0,  # after a landing
    "COM_DISARM_PRFLT": 10.0,  # after arming without taking off
}


@dataclass(slots=True)
class Faults:
    """Faults injected in a run (all off by default)."""

    refuse_arming: str | None = None  # reason text
    gps_loss_at_s: float | None = None
    low_battery_at_s: float | None = None
    loss_rx: float = 0.0  # share of incoming packets dropped
    loss_tx: float = 0.0  # share of outgoing packets dropped
    outage_s: tuple[float, float] | None = None  # no traffic either way in [start, end)
    gust: tuple[float, float, float, float] | None = None  # start, end, north, east m/s
    drop_mission_items: tuple[int, ...] = ()  # upload items lost once (by seq)
    latency_s: float = 0.0  # added to everything the vehicle sends


@dataclass(slots=True)
class SprayEvent:
    t_s: float  # command time
    value: float  # 0 off .. 1 full


@dataclass
class SimConfig:
    flavor: Flavor = "px4"
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_amsl_m: float = 488.0
    spray_actuator: int = 1
    spray_on_value: float = 1.0
    spray_off_value: float = -1.0
    nozzle_latency_s: float = 0.3
    physics_hz: float = 100.0
    battery_capacity_s: float = 1800.0  # hover time on a full battery
    seed: int = 0
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    faults: Faults = field(default_factory=Faults)


class SimAutopilot:
    """The simulated vehicle and its MAVLink endpoint (one GCS link)."""

    def __init__(self, config: SimConfig, link: Any) -> None:
        self.config = config
        self.link = link  # a pymavlink connection (udpout:...), or any with .mav and .recv_msg
        self.rng = np.random.default_rng(config.seed)
        self.frame = LocalFrame(config.home_lat_deg, config.home_lon_deg, config.home_alt_amsl_m)
        self.body = PointMass(config.dynamics, self.rng)
        self.t_s = 0.0
        self.armed = False
        self.mode = PX4_HOLD
        self.landed = True
        self.params = dict(DEFAULT_PARAMS)
        self.target: Target | None = None
        self.offboard_target: Target | None = None
        self.setpoint_times: deque[float] = deque(maxlen=200)
        self.spray_events: list[SprayEvent] = [SprayEvent(0.0, 0.0)]
        self.statustexts: list[str] = []
        # ArduPilot streams nothing but its heartbeat until a GCS asks
        self.rates = dict(RATES_HZ) if config.flavor == "px4" else {"HEARTBEAT": 1.0}
        self.next_send: dict[str, float] = dict.fromkeys(self.rates, 0.0)
        self.battery = 1.0
        self.landed_since: float | None = None
        self.flown = False  # since arming (which disarm delay applies)
        self.mission = MissionStore(drop_items=set(config.faults.drop_mission_items))
        self._outbox: deque[tuple[float, Any]] = deque()
        self.land_xy = (0.0, 0.0)
        self.truth: list[tuple[float, ...]] = []
        self._next_truth = 0.0

    # --- helpers -----------------------------------------------------------------------

    @property
    def gps_ok(self) -> bool:
        f = self.config.faults
        return f.gps_loss_at_s is None or self.t_s < f.gps_loss_at_s

    def _offline(self) -> bool:
        f = self.config.faults
        return f.outage_s is not None and f.outage_s[0] <= self.t_s < f.outage_s[1]

    def _flush(self) -> None:
        while self._outbox and self._outbox[0][0] <= self.t_s + 1e-9:
            self.link.mav.send(self._outbox.popleft()[1])

    def send(self, msg: Any) -> None:
        if self._offline() or (
            self.config.faults.loss_tx and self.rng.random() < self.config.faults.loss_tx
        ):
            return
        if self.config.faults.latency_s > 0:
            self._outbox.append((self.t_s + self.config.faults.latency_s, msg))
        else:
            self.link.mav.send(msg)

    def say(self, text: str, severity: int = mav.MAV_SEVERITY_WARNING) -> None:
        self.statustexts.append(text)
        self.send(mav.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    def custom_mode(self) -> int:
        if self.config.flavor == "ardupilot":
            return COPTER.get(self.mode, 5)
        main, sub = self.mode
        return (main << 16) | (sub << 24)

    def spray_fraction(self, at_s: float) -> float:
        """The spray on the ground at ``at_s`` (commands act after the nozzle latency)."""
        value = 0.0
        for ev in self.spray_events:
            if ev.t_s + self.config.nozzle_latency_s <= at_s:
                value = ev.value
        return value

    # --- the loop ----------------------------------------------------------------------

    def step(self) -> None:
        """Receive, control, integrate one physics step, send what is due."""
        self._receive()
        self._flush()
        dt = 1.0 / self.config.physics_hz
        missions.tick(self, self.mission)
        self._control()
        self.body.config.max_speed_m_s = self.params["MPC_XY_VEL_MAX"]
        gust = self.config.faults.gust
        active = gust is not None and gust[0] <= self.t_s < gust[1]
        self.body.extra_wind_m_s = (gust[2], gust[3]) if gust is not None and active else None
        self.body.step(dt, self.target, self.landed)
        self.t_s += dt
        if self.armed and not self.landed:
            self.battery = max(0.0, self.battery - dt / self.config.battery_capacity_s)
        if self.t_s + 1e-9 >= self._next_truth:
            self._next_truth = max(self._next_truth + 1.0 / TRUTH_HZ, self.t_s)
            p, v = self.body.position_m, self.body.velocity_m_s
            self.truth.append((self.t_s, *p, *v, self.spray_fraction(self.t_s)))
        self._telemetry()

    def truth_array(self) -> np.ndarray:
        """(K, 8) truth rows: t_s, north, east, down, vn, ve, vd, spray."""
        return np.asarray(self.truth, dtype=np.float64).reshape(-1, 8)

    def write_truth(self, path: Path) -> None:
        """truth.csv: the true track and the true spray on the ground (atomic)."""
        with atomic_open(path) as handle:
            handle.write(TRUTH_HEADER + "\n")
            if self.truth:
                np.savetxt(
                    handle, np.round(np.asarray(self.truth), 6) + 0.0, delimiter=",", fmt="%.6f"
                )

    def run(self, speedup: float = 1.0, stop: Any = None, duration_s: float | None = None) -> None:
        """Step in real time divided by ``speedup`` until ``stop`` is set or time is up."""
        start = time.monotonic()
        while not (stop is not None and stop.is_set()):
            if duration_s is not None and self.t_s >= duration_s:
                break
            self.step()
            ahead = self.t_s / speedup - (time.monotonic() - start)
            if ahead > 0:
                time.sleep(ahead)

    # --- control -----------------------------------------------------------------------

    def _hold_here(self) -> None:
        self.target = Target(position_m=self.body.position_m.copy())

    def _set_mode(self, mode: tuple[int, int]) -> None:
        self.mode = mode
        if mode == PX4_LAND:
            self.land_xy = (float(self.body.position_m[0]), float(self.body.position_m[1]))
        if mode in (PX4_HOLD, PX4_POSCTL):
            self._hold_here()
        if mode == PX4_OFFBOARD and self.config.flavor == "ardupilot":
            # GUIDED: hold here until a setpoint arrives
            self.offboard_target = Target(position_m=self.body.position_m.copy())
            self.setpoint_times.append(self.t_s)

    def _control(self) -> None:
        p = self.body.position_m
        if self.mode == PX4_MISSION and self.armed:
            missions.fly(self, self.mission)
        elif self.mode == PX4_OFFBOARD and self.config.flavor == "ardupilot":
            self.target = self.offboard_target  # GUIDED keeps the last target
        elif self.mode == PX4_OFFBOARD:
            last = self.setpoint_times[-1] if self.setpoint_times else -math.inf
            if self.t_s - last > self.params["COM_OF_LOSS_T"]:
                action = int(self.params["COM_OBL_RC_ACT"])
                if action == 4:
                    self.say("Failsafe: offboard signal lost, landing")
                    self._set_mode(PX4_LAND)
                else:
                    self.say("Failsafe: offboard signal lost, holding")
                    self._set_mode(PX4_HOLD)
            else:
                self.target = self.offboard_target
        elif self.mode == PX4_TAKEOFF:
            alt = self.params["MIS_TAKEOFF_ALT"]
            assert self.target is not None
            if self.landed and self.armed:
                self.landed = False
            if abs(p[2] + alt) < 0.1:
                # PX4 holds after take-off; ArduPilot stays in GUIDED
                self._set_mode(PX4_HOLD if self.config.flavor == "px4" else PX4_OFFBOARD)
        elif self.mode == PX4_LAND:
            # straight down over the landing spot at 0.7 m/s
            lx, ly = self.land_xy
            self.target = Target(
                position_m=np.array([lx, ly, p[2]]), velocity_m_s=np.array([0.0, 0.0, 0.7])
            )
            if p[2] >= -0.02 and not self.landed:
                self.landed = True
                self.landed_since = self.t_s
                self.flown = True
        elif self.mode == PX4_RTL:
            home = np.array([0.0, 0.0, min(p[2], -self.params["MIS_TAKEOFF_ALT"])])
            speed = math.hypot(*self.body.velocity_m_s[:2])
            if math.hypot(p[0], p[1]) < 0.5 and speed < 0.5:
                self._set_mode(PX4_LAND)
                self.land_xy = (0.0, 0.0)
            else:
                self.target = Target(position_m=home)
        disarm_s = self.params["COM_DISARM_LAND" if self.flown else "COM_DISARM_PRFLT"]
        if (
            self.landed
            and self.armed
            and self.landed_since is not None
            and self.t_s - self.landed_since >= disarm_s
        ):
            self.armed = False
            self.landed_since = None
            text = "Disarmed after landing" if self.flown else "Disarmed: no take-off after arming"
            self.say(text, mav.MAV_SEVERITY_INFO)
        f = self.config.faults
        if (
            f.low_battery_at_s is not None
            and self.t_s >= f.low_battery_at_s
            and self.battery > 0.15
        ):
            self.battery = 0.15
            self.say("Low battery: returning", mav.MAV_SEVERITY_CRITICAL)
            if self.armed and not self.landed:
                self._set_mode(PX4_RTL)

    # --- receive -----------------------------------------------------------------------

    def _receive(self) -> None:
        while True:
            msg = self.link.recv_msg()
            if msg is None:
                return
            if self._offline():
                continue
            if self.config.faults.loss_rx and self.rng.random() < self.config.faults.loss_rx:
                continue
            self.handle(msg)

    def handle(self, msg: Any) -> None:
        if missions.handle(self, self.mission, msg):
            return
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_system not in (0, 1):
                return  # not for us
            self._command(msg)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(msg)
        elif kind == "REQUEST_DATA_STREAM":  # ArduPilot's legacy stream request
            if msg.start_stop:
                for name, hz in RATES_HZ.items():
                    self.rates.setdefault(name, hz)
        elif kind == "PARAM_REQUEST_LIST":
            for k, name in enumerate(sorted(self.params)):
                self._param_value(name, k)
        elif kind == "PARAM_REQUEST_READ":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            name = name.rstrip("\x00")
            if name in self.params:
                self._param_value(name, sorted(self.params).index(name))
        elif kind == "PARAM_SET":
            name = (
                msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            ).rstrip("\x00")
            self.params[name] = float(msg.param_value)
            self._param_value(name, sorted(self.params).index(name))

    def _param_value(self, name: str, index: int) -> None:
        self.send(
            mav.MAVLink_param_value_message(
                name.encode(), self.params[name], mav.MAV_PARAM_TYPE_REAL32, len(self.params), index
            )
        )

    def _setpoint(self, msg: Any) -> None:
        mask = int(msg.type_mask)
        pos = None if mask & 0b111 else np.array([msg.x, msg.y, msg.z], dtype=float)
        vel = None if mask & 0b111000 else np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        acc = None if mask & 0b111000000 else np.array([msg.afx, msg.afy, msg.afz], dtype=float)
        self.offboard_target = Target(pos, vel, acc)
        self.setpoint_times.append(self.t_s)

    def _ack(self, msg: Any, result: int) -> None:
        self.send(
            mav.MAVLink_command_ack_message(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _command(self, msg: Any) -> None:
        c = msg.command
        ok, denied = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                reason = self.config.faults.refuse_arming or (
                    None if self.gps_ok else "no position fix"
                )
                if reason:
                    self.say(f"Arming denied: {reason}", mav.MAV_SEVERITY_CRITICAL)
                    return self._ack(msg, denied)
                self.armed = True
                self.landed_since = self.t_s if self.landed else None
                self.flown = False
            else:
                if not self.landed and msg.param2 != 21196:
                    self.say("Disarming denied: not landed")
                    return self._ack(msg, denied)
                self.armed = False
            return self._ack(msg, ok)
        if c == mav.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                self.say("Takeoff denied: disarmed")
                return self._ack(msg, denied)
            if self.config.flavor == "ardupilot" and msg.param7 > 0:
                self.params["MIS_TAKEOFF_ALT"] = float(msg.param7)  # ArduPilot: altitude in p7
            alt = self.params["MIS_TAKEOFF_ALT"]
            p = self.body.position_m
            self.target = Target(position_m=np.array([p[0], p[1], -alt]))
            self.mode = PX4_TAKEOFF
            self.landed = False
            self.landed_since = None
            return self._ack(msg, ok)
        if c == mav.MAV_CMD_NAV_LAND:
            self._set_mode(PX4_LAND)
            return self._ack(msg, ok)
        if c == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._set_mode(PX4_RTL)
            return self._ack(msg, ok)
        if c == mav.MAV_CMD_DO_SET_MODE:
            return self._ack(msg, self._mode_request(msg))
        if c in (mav.MAV_CMD_DO_SET_ACTUATOR, mav.MAV_CMD_DO_SET_SERVO, MAV_CMD_DO_SPRAYER):
            value = self._spray_value(msg)
            if value is not None:
                self.spray_events.append(SprayEvent(self.t_s, value))
            return self._ack(msg, ok)
        if c == mav.MAV_CMD_REQUEST_MESSAGE:
            self._ack(msg, ok)
            return self._send_by_id(int(msg.param1))
        if c == mav.MAV_CMD_GET_HOME_POSITION:
            self._ack(msg, ok)
            return self._send_by_id(mav.MAVLINK_MSG_ID_HOME_POSITION)
        if c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = (
                mav.mavlink_map[int(msg.param1)].msgname
                if int(msg.param1) in mav.mavlink_map
                else None
            )
            if name is not None and msg.param2 > 0:
                self.rates[name] = 1e6 / msg.param2
                self.next_send.setdefault(name, self.t_s)
            elif name is not None and msg.param2 < 0:
                self.rates.pop(name, None)
            return self._ack(msg, ok)
        if c == mav.MAV_CMD_DO_CHANGE_SPEED:
            if msg.param2 > 0:
                self.mission.speed_m_s = float(msg.param2)
            return self._ack(msg, ok)
        if c == mav.MAV_CMD_MISSION_START:
            if not self.mission.items:
                self.say("Mission start denied: no mission")
                return self._ack(msg, denied)
            self.mode = PX4_MISSION
            return self._ack(msg, ok)
        return self._ack(msg, mav.MAV_RESULT_UNSUPPORTED)

    def _mode_request(self, msg: Any) -> int:
        if self.config.flavor == "ardupilot":
            wanted = COPTER_MODES.get(int(msg.param2))
        else:
            wanted = (int(msg.param2), int(msg.param3))
        if wanted is None or (wanted not in PX4_NAMES and self.config.flavor == "px4"):
            return DENIED
        if wanted == PX4_OFFBOARD and self.config.flavor == "ardupilot":
            self._set_mode(PX4_OFFBOARD)
            return ACCEPTED
        if wanted == PX4_OFFBOARD:
            recent = [t for t in self.setpoint_times if self.t_s - t <= 1.0]
            if len(recent) < 2 or self.offboard_target is None:
                self.say("Offboard denied: no setpoint stream (needs >= 2 Hz)")
                return DENIED
            self.mode = PX4_OFFBOARD
            self.landed = False if self.armed else self.landed
            return ACCEPTED
        self._set_mode(wanted)
        return ACCEPTED

    # --- what the mission runner asks of the vehicle ---------------------------------------

    def mission_do(self, item: Any) -> None:
        """A DO item: speed or spray, as if commanded."""
        if item.command == mav.MAV_CMD_DO_CHANGE_SPEED and item.param2 > 0:
            self.mission.speed_m_s = float(item.param2)
        elif item.command in (
            mav.MAV_CMD_DO_SET_ACTUATOR,
            mav.MAV_CMD_DO_SET_SERVO,
            MAV_CMD_DO_SPRAYER,
        ):
            cmd = _ItemCommand(item)
            value = self._spray_value(cmd)
            if value is not None:
                self.spray_events.append(SprayEvent(self.t_s, value))

    def mission_finished(self) -> None:
        self._set_mode(PX4_HOLD)

    def mission_land(self) -> None:
        self._set_mode(PX4_LAND)

    def mission_rtl(self) -> None:
        self._set_mode(PX4_RTL)

    def _spray_value(self, msg: Any) -> float | None:
        cfg = self.config
        span = cfg.spray_on_value - cfg.spray_off_value
        if msg.command == MAV_CMD_DO_SPRAYER:
            return 1.0 if msg.param1 >= 0.5 else 0.0
        if msg.command == mav.MAV_CMD_DO_SET_SERVO:
            if int(msg.param1) != cfg.spray_actuator:
                return None
            return float(np.clip((msg.param2 - 1000.0) / 1000.0, 0.0, 1.0))
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6]
        raw = params[cfg.spray_actuator - 1]
        if raw is None or math.isnan(raw):
            return None
        return float(np.clip((raw - cfg.spray_off_value) / span, 0.0, 1.0))

    # --- telemetry ---------------------------------------------------------------------

    def _telemetry(self) -> None:
        for name, hz in list(self.rates.items()):
            due = self.next_send.get(name, 0.0)
            if hz > 0 and self.t_s + 1e-9 >= due:
                # keep the schedule (no drift from the physics step); catch up only once
                self.next_send[name] = max(due + 1.0 / hz, self.t_s)
                self._send_by_name(name)

    def _send_by_id(self, msg_id: int) -> None:
        if msg_id in mav.mavlink_map:
            self._send_by_name(mav.mavlink_map[msg_id].msgname)

    def _geodetic(self, ned: np.ndarray) -> tuple[float, float, float]:
        lon, lat = self.frame.to_geodetic(np.array([[ned[1], ned[0]]]))[0]
        return float(lat), float(lon), self.config.home_alt_amsl_m - float(ned[2])

    def _send_by_name(self, name: str) -> None:
        boot_ms = int(self.t_s * 1000) & 0xFFFFFFFF
        pos, vel = self.body.estimate()
        lat, lon, amsl = self._geodetic(pos)
        if name == "HEARTBEAT":
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                mav.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
            )
            autopilot = (
                mav.MAV_AUTOPILOT_ARDUPILOTMEGA
                if self.config.flavor == "ardupilot"
                else mav.MAV_AUTOPILOT_PX4
            )
            state = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
            self.send(
                mav.MAVLink_heartbeat_message(
                    mav.MAV_TYPE_QUADROTOR, autopilot, base, self.custom_mode(), state, 3
                )
            )
        elif name == "SYS_STATUS":
            health = SENSORS if self.gps_ok else SENSORS & ~mav.MAV_SYS_STATUS_SENSOR_GPS
            if self.config.faults.refuse_arming:
                health &= ~mav.MAV_SYS_STATUS_PREARM_CHECK
            self.send(
                mav.MAVLink_sys_status_message(
                    SENSORS,
                    SENSORS,
                    health,
                    200,
                    int(16000 * (0.8 + 0.2 * self.battery)),
                    -1,
                    int(self.battery * 100),
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
            )
        elif name == "GPS_RAW_INT":
            fix = 3 if self.gps_ok else 0
            self.send(
                mav.MAVLink_gps_raw_int_message(
                    int(self.t_s * 1e6),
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
            )
        elif name == "GLOBAL_POSITION_INT":
            self.send(
                mav.MAVLink_global_position_int_message(
                    boot_ms,
                    int(lat * 1e7),
                    int(lon * 1e7),
                    int(amsl * 1000),
                    int(-pos[2] * 1000),
                    int(vel[0] * 100),
                    int(vel[1] * 100),
                    int(vel[2] * 100),
                    0,
                )
            )
        elif name == "LOCAL_POSITION_NED":
            self.send(mav.MAVLink_local_position_ned_message(boot_ms, *pos, *vel))
        elif name == "ATTITUDE":
            yaw = math.atan2(vel[1], vel[0]) if math.hypot(vel[0], vel[1]) > 0.2 else 0.0
            self.send(mav.MAVLink_attitude_message(boot_ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0))
        elif name == "EXTENDED_SYS_STATE":
            if self.landed:
                landed = mav.MAV_LANDED_STATE_ON_GROUND
            elif self.mode == PX4_TAKEOFF:
                landed = mav.MAV_LANDED_STATE_TAKEOFF
            elif self.mode == PX4_LAND:
                landed = mav.MAV_LANDED_STATE_LANDING
            else:
                landed = mav.MAV_LANDED_STATE_IN_AIR
            self.send(mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, landed))
        elif name == "BATTERY_STATUS":
            volts = [int(4000 + 200 * self.battery)] * 4 + [65535] * 6
            self.send(
                mav.MAVLink_battery_status_message(
                    0, 0, 0, 2500, volts, 1000, -1, -1, int(self.battery * 100)
                )
            )
        elif name == "HOME_POSITION":
            hl, hn, ha = self._geodetic(np.zeros(3))
            self.send(
                mav.MAVLink_home_position_message(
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
            )
        elif name == "AUTOPILOT_VERSION":
            caps = (
                mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            )
            self.send(
                mav.MAVLink_autopilot_version_message(
                    caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1
                )
            )


@dataclass(slots=True)
class _ItemCommand:
    """A mission item seen as a command (DO_SET_ACTUATOR's slots 5-6 are its x and y)."""

    item: Any

    def __getattr__(self, name: str) -> Any:
        if name == "param5":
            return float(self.item.x)
        if name == "param6":
            return float(self.item.y)
        return getattr(self.item, name)


@contextlib.contextmanager
def running(
    sim: SimAutopilot, speedup: float = 1.0, join_s: float = 10.0
) -> Iterator[SimAutopilot]:
    """The simulator stepping in a background thread for the block; stopped and joined
    on every exit path (dry runs, tests and benchmarks fly against it like this)."""
    stop = threading.Event()
    thread = threading.Thread(
        target=sim.run, kwargs={"speedup": speedup, "stop": stop}, daemon=True
    )
    thread.start()
    try:
        yield sim
    finally:
        stop.set()
        thread.join(join_s)


def free_udp_port() -> int:
    """A UDP port on loopback that is free now (for a simulator and its GCS)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def udp_link(url: str = "udpout:127.0.0.1:14540") -> Any:
    """A pymavlink connection that sends to a GCS (and hears its replies), as sysid 1/1."""
    return mavutil.mavlink_connection(url, source_system=1, source_component=1, dialect="common")
