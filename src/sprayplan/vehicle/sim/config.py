"""What a simulated autopilot run is: its flavour, home, spray wiring, physics and faults."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from sprayplan.mission.model import MissionSpec
from sprayplan.vehicle.sim.dynamics import DynamicsConfig

Flavor = Literal["px4", "ardupilot"]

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


def config_for(spec: MissionSpec, flavor: Flavor, faults: Faults | None = None) -> SimConfig:
    """A simulator for ``spec``: booting at its home, its sprayer wired as the mission says."""
    lon, lat = spec.frame.to_geodetic([spec.home_m])[0]
    return SimConfig(
        flavor=flavor,
        home_lat_deg=float(lat),
        home_lon_deg=float(lon),
        home_alt_amsl_m=spec.frame.alt_amsl_m,
        spray_actuator=spec.spray.actuator,
        spray_on_value=spec.spray.on_value,
        spray_off_value=spec.spray.off_value,
        nozzle_latency_s=spec.spray.latency_s,
        faults=faults or Faults(),
    )
