"""Flying a plan as an uploaded mission through MAVSDK's MissionRaw (mission mode).

Upload the items of :mod:`sprayplan.mission_items`, download them back and compare item by
item — any difference and the flight is refused — then arm, start and follow the progress
to the last item. ArduPilot keeps home as item 0, so it is prepended there. On every exit
path the spray is turned off first (repeated until acknowledged, as offboard does); an
aborted mission is left for hold and a landing.
"""

from __future__ import annotations

import asyncio
import math
import time
from typing import Any

from sprayplan.errors import VehicleError
from sprayplan.mission.model import MissionSpec
from sprayplan.mission_items import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    NAV_WAYPOINT,
    Item,
    MissionPlan,
)
from sprayplan.vehicle.offboard import (
    FlightLog,
    actuator_value,
    explained,
    record_telemetry,
    request_streams,
    spray_off_until_acked,
    until_disarmed,
    until_healthy,
)

#: MAVLink's integer-position frame for the same relative altitudes (MISSION_ITEM_INT).
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_INT = 5


def mavsdk_items(mission: MissionPlan) -> list[Any]:
    from mavsdk.asyncio.plugins.mission_raw import MissionItem

    items: list[Item] = list(mission.items)
    if mission.autopilot == "ardupilot":
        home = Item(
            NAV_WAYPOINT,
            FRAME_GLOBAL,
            (0.0, 0.0, 0.0, 0.0),
            mission.home_lat_deg,
            mission.home_lon_deg,
            mission.home_alt_amsl_m,
        )
        items.insert(0, home)
    out = []
    for seq, it in enumerate(items):
        frame = {
            FRAME_GLOBAL_RELATIVE_ALT: FRAME_GLOBAL_RELATIVE_ALT_INT,
            FRAME_GLOBAL: FRAME_GLOBAL_INT,
        }.get(it.frame, it.frame)
        x = round(it.lat_deg * 1e7) if it.is_nav else 0
        y = round(it.lon_deg * 1e7) if it.is_nav else 0
        out.append(
            MissionItem(
                seq, frame, it.command, int(seq == 0), 1, *it.params, x, y, float(it.alt_m), 0
            )
        )
    return out


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-5 * max(1.0, abs(a))


def differences(sent: list[Any], back: list[Any]) -> list[str]:
    """Human-readable differences between uploaded and downloaded items."""
    if len(sent) != len(back):
        return [f"{len(sent)} items sent, {len(back)} on the vehicle"]
    out = []
    for a, b in zip(sent, back, strict=True):
        fields = ("command", "frame", "x", "y")
        bad = [f for f in fields if getattr(a, f) != getattr(b, f)]
        bad += [
            f
            for f in ("param1", "param2", "param3", "param4", "z")
            if not _same(getattr(a, f), getattr(b, f))
        ]
        if bad:
            out.append(f"item {a.seq}: {', '.join(bad)} differ")
    return out


async def upload_verified(mis: Any, items: list[Any], log: FlightLog) -> None:
    """Upload the items, download them back and refuse on any difference."""
    log.event("upload", items=len(items))
    await mis.upload_mission(items)
    back = list(await mis.download_mission())
    diff = differences(items, back)
    if diff:
        log.event("verify_failed", differences=diff[:10])
        raise VehicleError("the vehicle's mission differs from the plan: " + "; ".join(diff[:3]))
    log.event("verified", items=len(back))


async def upload_only(system: Any, mission: MissionPlan, log: FlightLog) -> int:
    """``sprayplan upload``: the verified upload of mission mode, without flying."""
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    items = mavsdk_items(mission)
    try:
        await upload_verified(MissionRawAsync(system), items, log)
    except VehicleError:
        raise
    except Exception as exc:
        log.event("upload_failed", why=str(exc))
        raise VehicleError(f"upload failed: {exc}") from exc
    return len(items)


async def fly_mission(
    system: Any, spec: MissionSpec, mission: MissionPlan, log: FlightLog, speedup: float = 1.0
) -> None:
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    tel, act, mis = TelemetryAsync(system), ActionAsync(system), MissionRawAsync(system)
    ardupilot = mission.autopilot == "ardupilot"
    if ardupilot:
        await request_streams(tel)
    seen: dict[str, Any] = {}
    recorder = asyncio.create_task(record_telemetry(tel, log, speedup, seen))
    items = mavsdk_items(mission)
    started = done = False
    try:
        await upload_verified(mis, items, log)
        await asyncio.wait_for(until_healthy(tel), 30)
        log.event("arm")
        await explained("arming", act.arm(), seen, log)
        await explained("the mission start", mis.start_mission(), seen, log)
        started = True
        log.event("mission_start")
        async for progress in mis.subscribe_mission_progress():
            log.event("progress", current=progress.current, total=progress.total)
            if progress.current >= progress.total:
                break
        done = True
        log.event("mission_done")
        if spec.flight.end in ("land", "rtl"):
            await asyncio.wait_for(until_disarmed(tel), 300)
            log.event("disarmed")
    except (asyncio.CancelledError, KeyboardInterrupt):
        log.event("aborted", why="interrupted")
        raise
    except VehicleError:
        raise
    except Exception as exc:
        log.event("aborted", why=str(exc))
        raise VehicleError(f"mission flight aborted: {exc}") from exc
    finally:
        # an aborted mission may be mid-strip, with the autopilot's spray on
        await spray_off_until_acked(
            act,
            spec.spray.actuator,
            actuator_value(spec, 0.0, ardupilot),
            log,
            lambda: time.monotonic() * speedup,
            was_on=started and not done,
        )
        if started and not done:  # an aborted mission: hold, then come down
            try:
                await act.hold()
                await act.land()
                log.event("abort_land")
            except Exception as exc:  # keep going to the landing
                log.event("abort_land_failed", why=str(exc))
        recorder.cancel()
