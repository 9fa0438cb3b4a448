"""Flying a plan offboard through MAVSDK 4.x (asyncio): the vehicle edge.

The sequence: wait for health, arm, take off to spray altitude with the autopilot, start
the setpoint stream (PX4 wants it running before the switch), switch to offboard, stream
position + velocity + acceleration setpoints from the plan on monotonic deadlines (a late
tick skips ahead instead of bunching up), issue the spray commands at their times (already
early by the nozzle latency), then stop offboard and land, return or hold per
``flight.end``.

Monitoring: while spraying, the vehicle's distance from the planned track must stay within
``tracking_tolerance_m``; beyond it for :data:`TRACKING_GRACE_S` the flight is aborted.

Safety: every exit path — the end, Ctrl-C, an exception, a refused command — turns the
spray off first, then leaves offboard for hold and lands or returns; the stream is never
stopped while offboard is active. The flight log (telemetry CSV, events JSON) is written
incrementally and finished atomically on every path.

``clock_speedup`` runs the same code against the simulator faster than real time: plan
time = wall time x speed-up. The plan's NED frame is about the mission origin and the
vehicle's about where it booted: the offset is measured once before arming.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sprayplan.errors import VehicleError
from sprayplan.io import write_json_atomic
from sprayplan.mission.model import MissionSpec
from sprayplan.output.numbers import clean
from sprayplan.setpoints import FlightSchedule

#: Off the planned track by more than the tracking tolerance for this long (plan seconds)
#: while spraying aborts the flight: spray off, hold, come down.
TRACKING_GRACE_S = 1.0
#: A progress line every this many setpoints.
PROGRESS_EVERY = 10
#: Setpoints either side of the current one that the cross-track check measures against.
TRACK_WINDOW = 40
#: Attempts per spray command before the flight is aborted (each is MAVSDK's own retries).
SPRAY_ATTEMPTS = 3

TELEMETRY_HEADER = "t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,armed,mode,battery"


@dataclass
class FlightLog:
    """Events (commands, acks, failsafes, spray changes) and telemetry rows of a flight."""

    folder: Path
    events: list[dict[str, Any]] = field(default_factory=list)
    started: float = field(default_factory=time.monotonic)
    _rows: Any = None

    def __post_init__(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        self._telemetry = self.folder / "telemetry.csv.part"
        self._rows = self._telemetry.open("w", encoding="utf-8", newline="\n")
        self._rows.write(TELEMETRY_HEADER + "\n")

    def event(self, kind: str, **data: Any) -> None:
        self.events.append(
            {"t_s": round(time.monotonic() - self.started, 3), "event": kind, **data}
        )

    def row(self, values: list[Any]) -> None:
        self._rows.write(",".join(str(v) for v in values) + "\n")

    def finish(self) -> None:
        """Close the telemetry and write the events atomically (also after an abort)."""
        if self._rows is not None and not self._rows.closed:
            self._rows.flush()
            self._rows.close()
            self._telemetry.replace(self.folder / "telemetry.csv")
        write_json_atomic(self.folder / "events.json", clean(self.events))


def actuator_value(spec: MissionSpec, fraction: float, ardupilot: bool = False) -> float:
    """The actuator value for a spray fraction: PX4 -1..1 between the mission's off and on
    values; ArduPilot a servo PWM, 1000 (off) to 2000 us (full)."""
    if ardupilot:
        return 1000.0 + 1000.0 * fraction
    s = spec.spray
    return s.off_value + (s.on_value - s.off_value) * fraction


async def fly_offboard(
    system: Any,
    spec: MissionSpec,
    schedule: FlightSchedule,
    log: FlightLog,
    clock_speedup: float = 1.0,
    ardupilot: bool = False,
    vehicle_clock: Callable[[], float] | None = None,
    progress: Callable[[str], None] | None = None,
) -> None:
    """Fly ``schedule`` on ``system`` (see the module docstring).

    ``vehicle_clock`` (seconds) paces the stream when the vehicle's time is not the wall
    clock's: the in-process simulator passes its own, so a loaded machine slows the whole
    flight down instead of letting the setpoints run ahead of the vehicle.
    """
    clock = vehicle_clock or (lambda: time.monotonic() * clock_speedup)
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import (
        AccelerationNed,
        OffboardAsync,
        PositionNedYaw,
        VelocityNedYaw,
    )
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
    if ardupilot:
        await request_streams(tel)
        await tel.set_rate_position_velocity_ned(10.0)  # the cross-track monitor's input
    seen: dict[str, Any] = {}  # the latest vehicle position, from the telemetry recorder
    watchers = [asyncio.create_task(_record(tel, log, clock_speedup, seen))]
    spray_on = False
    offboard = False

    async def spray(fraction: float) -> None:
        nonlocal spray_on
        value = actuator_value(spec, fraction, ardupilot)
        for attempt in range(SPRAY_ATTEMPTS):
            try:
                await act.set_actuator(spec.spray.actuator, value)
                break
            except Exception as exc:  # a lost ack: MAVSDK's retries are used up, try again
                log.event("spray_retry", fraction=fraction, attempt=attempt + 1, why=str(exc))
                if attempt + 1 == SPRAY_ATTEMPTS:
                    raise
        spray_on = fraction > 0
        log.event("spray", fraction=fraction, value=value)

    try:
        log.event("wait_health")
        await asyncio.wait_for(until_healthy(tel), 30)
        # the vehicle's local frame is about where it booted, the plan's about the
        # mission origin: measure the offset once, from where the vehicle is now
        offset = await _frame_offset(tel, spec)
        log.event("frame_offset", north_m=round(offset[0], 3), east_m=round(offset[1], 3))
        log.event("arm")
        await act.arm()
        # take off with the autopilot's own mode, then hand over to the stream at the
        # point of the schedule where the climb ends (ArduPilot will not lift off in
        # GUIDED without it; PX4 could, but its take-off is the tested path)
        alt = spec.vehicle.spray_altitude_m
        await act.set_takeoff_altitude(alt)
        log.event("takeoff", altitude_m=alt)
        await act.takeoff()
        await asyncio.wait_for(_climbed(tel, alt - 0.3), 60)
        k = int(np.searchsorted(schedule.t_s, schedule.takeoff_s))

        def setpoint(i: int) -> tuple[Any, Any, Any]:
            p = schedule.position_ned_m[i] - offset
            v, a = schedule.velocity_ned_m_s[i], schedule.accel_ned_m_s2[i]
            yaw = float(schedule.yaw_deg[i])
            return (
                PositionNedYaw(float(p[0]), float(p[1]), float(p[2]), yaw),
                VelocityNedYaw(float(v[0]), float(v[1]), float(v[2]), yaw),
                AccelerationNed(float(a[0]), float(a[1]), float(a[2])),
            )

        # PX4 wants the stream running before the switch
        for _ in range(10):
            await off.set_position_velocity_acceleration_ned(*setpoint(k))
            await asyncio.sleep(0.05 / clock_speedup)
        await off.start()
        offboard = True
        log.event("offboard_start")
        commands = list(schedule.commands)
        next_cmd = 0
        times = schedule.t_s
        start = clock() - times[k]  # plan time of now is times[k]
        track = schedule.position_ned_m[:, :2] - offset[:2]  # the plan in the vehicle's frame
        off_track_since: float | None = None
        limit = spec.vehicle.tracking_tolerance_m
        while k < len(times):
            now_s = clock() - start
            # a late tick skips ahead to the setpoint of now
            while k + 1 < len(times) and times[k + 1] <= now_s:
                k += 1
            await off.set_position_velocity_acceleration_ned(*setpoint(k))
            error = cross_track_m(track, k, seen.get("ne"))
            if spray_on and error > limit:
                off_track_since = now_s if off_track_since is None else off_track_since
                if now_s - off_track_since >= TRACKING_GRACE_S:
                    log.event(
                        "tracking_lost", cross_track_m=round(error, 3), plan_t_s=round(now_s, 2)
                    )
                    raise VehicleError(
                        f"cross-track error {error:.2f} m beyond the {limit:g} m tracking "
                        f"tolerance for {TRACKING_GRACE_S:g} s at plan time {now_s:.1f} s: "
                        "spray off, holding and coming down"
                    )
            else:
                off_track_since = None
            if progress is not None and k % PROGRESS_EVERY == 0:
                progress(
                    f"{100 * k / (len(times) - 1):3.0f} %  spray {'on ' if spray_on else 'off'}  "
                    f"cross-track {error:.2f} m  battery {seen.get('battery', '?')} %"
                )
            while next_cmd < len(commands) and commands[next_cmd].t_s <= now_s:
                await spray(commands[next_cmd].fraction)
                next_cmd += 1
            if k == len(times) - 1:
                break
            # sleep until the next setpoint is due (vehicle time, slept in wall time)
            await asyncio.sleep(max(0.0, (times[k + 1] - (clock() - start)) / clock_speedup))
        log.event("stream_done", setpoints=k + 1)
    except (asyncio.CancelledError, KeyboardInterrupt):
        log.event("aborted", why="interrupted")
        raise
    except Exception as exc:  # a refused command or a lost link
        log.event("aborted", why=str(exc))
        raise VehicleError(f"flight aborted: {exc}") from exc
    finally:
        # spray off first, whatever happened
        try:  # even when it is believed off: a lost ack must not leave it on
            off_value = actuator_value(spec, 0.0, ardupilot)
            await act.set_actuator(spec.spray.actuator, off_value)
            log.event("spray", fraction=0.0, value=off_value, was_on=spray_on)
        except Exception as exc:
            log.event("spray_off_failed", why=str(exc))
        try:
            if offboard:
                await off.stop()  # hold
                log.event("offboard_stop")
            end = spec.flight.end
            if end == "land":
                await act.land()
            elif end == "rtl":
                await act.return_to_launch()
            else:
                await act.hold()
            log.event(f"end_{end}")
            if end in ("land", "rtl"):
                await asyncio.wait_for(until_disarmed(tel), 120 / max(clock_speedup, 1.0) + 30)
                log.event("disarmed")
        except Exception as exc:
            log.event("end_failed", why=str(exc))
        for w in watchers:
            w.cancel()


async def _frame_offset(tel: Any, spec: MissionSpec) -> np.ndarray:
    """Mission-frame NED minus vehicle-frame NED (horizontal; down is above the ground)."""
    pv = await tel.position_velocity_ned()
    pos = await tel.position()
    east, north = spec.frame.to_local([[pos.longitude_deg, pos.latitude_deg]])[0]
    return np.array([north - pv.position.north_m, east - pv.position.east_m, 0.0])


async def _climbed(tel: Any, altitude_m: float) -> None:
    async for pos in tel.subscribe_position():
        if pos.relative_altitude_m >= altitude_m:
            return


async def request_streams(tel: Any) -> None:
    """Ask for the telemetry every flight needs (ArduPilot streams nothing until asked)."""
    await tel.set_rate_health(1.0)
    await tel.set_rate_position(5.0)
    await tel.set_rate_gps_info(1.0)


async def until_healthy(tel: Any) -> None:
    async for ok in tel.subscribe_health_all_ok():
        if ok:
            return


async def until_disarmed(tel: Any) -> None:
    async for armed in tel.subscribe_armed():
        if not armed:
            return


def cross_track_m(track: np.ndarray, k: int, ne: np.ndarray | None) -> float:
    """Distance from the vehicle to the planned track near setpoint ``k`` (0 if unknown)."""
    if ne is None:
        return 0.0
    seg = track[max(0, k - TRACK_WINDOW) : k + TRACK_WINDOW + 1]
    if len(seg) < 2:
        return float(np.hypot(*(ne - seg[0])))
    a, b = seg[:-1], seg[1:]
    d = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(np.einsum("ij,ij->i", ne - a, d) / length2, 0.0, 1.0)
    closest = a + t[:, None] * d
    return float(np.min(np.hypot(*(closest - ne).T)))


async def _record(
    tel: Any, log: FlightLog, speedup: float, seen: dict[str, Any] | None = None
) -> None:
    """Telemetry rows at the position rate, with the latest armed state, mode and battery."""
    latest: dict[str, Any] = {"armed": "", "mode": "", "battery": ""}

    async def follow(name: str, stream: Any, value: Any) -> None:
        async for item in stream:
            latest[name] = value(item)

    side = [
        asyncio.create_task(follow("armed", tel.subscribe_armed(), lambda a: int(bool(a)))),
        asyncio.create_task(
            follow("mode", tel.subscribe_flight_mode(), lambda m: getattr(m, "name", m))
        ),
        asyncio.create_task(
            follow("battery", tel.subscribe_battery(), lambda b: round(b.remaining_percent, 1))
        ),
    ]
    try:
        async for pv in tel.subscribe_position_velocity_ned():
            p, v = pv.position, pv.velocity
            if seen is not None:
                seen["ne"] = np.array([p.north_m, p.east_m])
                seen["battery"] = latest["battery"]
            log.row(
                [
                    round((time.monotonic() - log.started) * speedup, 3),
                    round(p.north_m, 3),
                    round(p.east_m, 3),
                    round(p.down_m, 3),
                    round(v.north_m_s, 3),
                    round(v.east_m_s, 3),
                    round(v.down_m_s, 3),
                    latest["armed"],
                    latest["mode"],
                    latest["battery"],
                ]
            )
    finally:
        for task in side:
            task.cancel()
