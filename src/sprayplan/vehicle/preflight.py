"""Before a flight: the vehicle's health checks, each reported as it changes.

``fly`` shows one status line per check (gyroscope, accelerometer, magnetometer, local and
global position, home) and waits until the required ones hold. Whether the vehicle may
arm is the autopilot's call when it is asked (its refusal says why, which waiting would
not), so "armable" is waited for only briefly.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from sprayplan.errors import VehicleError
from sprayplan.vehicle.interface import Vehicle

HEALTH_CHECKS = (
    ("is_gyrometer_calibration_ok", "gyroscope"),
    ("is_accelerometer_calibration_ok", "accelerometer"),
    ("is_magnetometer_calibration_ok", "magnetometer"),
    ("is_local_position_ok", "local position"),
    ("is_global_position_ok", "global position"),
    ("is_home_position_ok", "home position"),
    ("is_armable", "armable"),
)
#: Checks the flight waits for (arming readiness is the autopilot's call when asked).
REQUIRED = tuple(attr for attr, _ in HEALTH_CHECKS if attr != "is_armable")
#: After the required checks, how long (s) to wait for "armable" before going on.
ARMABLE_WAIT_S = 3.0


async def report_health(
    vehicle: Vehicle, say: Callable[[str], None], timeout_s: float = 60.0
) -> None:
    """A line through ``say`` per health check as it changes (``ok  gyroscope``); returns
    once the required checks hold; a VehicleError naming what never came."""
    shown: dict[str, bool] = {}
    ready_at: float | None = None
    loop = asyncio.get_running_loop()

    async def watch() -> None:
        nonlocal ready_at
        async for health in vehicle.health():
            for attr, label in HEALTH_CHECKS:
                ok = bool(getattr(health, attr))
                if shown.get(attr) != ok:
                    shown[attr] = ok
                    say(f"  {'ok ' if ok else '.. '} {label}")
            if all(shown.get(a) for a in REQUIRED):
                ready_at = loop.time() if ready_at is None else ready_at
                if shown.get("is_armable"):
                    return
                if loop.time() - ready_at >= ARMABLE_WAIT_S:
                    say("  .. not armable yet: the autopilot will say why if it refuses")
                    return

    try:
        await asyncio.wait_for(watch(), timeout_s)
    except TimeoutError as exc:
        missing = [label for attr, label in HEALTH_CHECKS if not shown.get(attr)]
        raise VehicleError(
            f"not ready after {timeout_s:g} s: {', '.join(missing)}",
            step="health",
            result="TIMEOUT",
        ) from exc
