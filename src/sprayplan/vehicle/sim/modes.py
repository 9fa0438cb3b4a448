"""Flight modes: sprayplan's simulator names each behaviour by PX4's (main, sub) mode and
maps it to what each autopilot puts in HEARTBEAT.custom_mode and accepts in DO_SET_MODE
(vehicle facts: PX4 custom_mode = main << 16 | sub << 24; ArduCopter mode numbers)."""

from __future__ import annotations

from sprayplan.vehicle.sim.config import Flavor

Mode = tuple[int, int]

# PX4 custom modes: (main, sub)
PX4_MANUAL: Mode = (1, 0)
PX4_POSCTL: Mode = (3, 0)
PX4_TAKEOFF: Mode = (4, 2)
PX4_HOLD: Mode = (4, 3)
PX4_MISSION: Mode = (4, 4)
PX4_RTL: Mode = (4, 5)
PX4_LAND: Mode = (4, 6)
PX4_OFFBOARD: Mode = (6, 0)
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


def custom_mode(flavor: Flavor, mode: Mode) -> int:
    """HEARTBEAT.custom_mode of ``mode`` on that autopilot."""
    if flavor == "ardupilot":
        return COPTER.get(mode, 5)
    main, sub = mode
    return (main << 16) | (sub << 24)


def requested_mode(flavor: Flavor, main: float, sub: float) -> Mode | None:
    """The mode a DO_SET_MODE (params 2 and 3) asks for, or None if there is none."""
    if flavor == "ardupilot":
        return COPTER_MODES.get(int(main))
    wanted = (int(main), int(sub))
    return wanted if wanted in PX4_NAMES else None
