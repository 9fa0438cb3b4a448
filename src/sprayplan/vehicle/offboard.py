"""Flying a plan offboard through MAVSDK 4.x (asyncio): the vehicle edge.

The sequence: wait for health, arm, take off to spray altitude with the autopilot, start
the setpoint stream (PX4 wants it running before the switch), switch to offboard, stream
position + velocity + acceleration setpoints from the plan on monotonic deadlines (a late
tick skips ahead instead of bunching up), issue the spray commands at their times (already
early by the nozzle latency), then stop offboard and land, return or hold per
``flight.end``.

Monitoring: while spraying, the vehicle's distance from the planned track must stay within
``tracking_tolerance_m``; beyond it for :data:`TRACKING_GRACE_S` the flight is aborted.
No telemetry for :data:`LINK_LOSS_S` is a lost link: the flight is aborted the same way,
and the spray-off command is repeated until the vehicle acknowledges it, which is as soon
as the link is back (the autopilot's own offboard-loss failsafe holds or lands meanwhile).

Legs: the operator's legs are the spray runs, the intervals when liquid reaches the ground
(a strip, or a pulse on a point), numbered from 1 in flying order. Each one flown to its
end is logged as ``leg_done``, which is what ``fly --resume`` continues from.

Safety: every exit path — the end, Ctrl-C, an exception, a refused command, a lost link —
turns the spray off first, then leaves offboard for hold and lands or returns. The stream
never stops while offboard is active: during the abort a hold setpoint (the last position,
at rest) keeps streaming until offboard is left. The flight log (telemetry CSV, events
JSON) is written incrementally and finished atomically on every path.

``clock_speedup`` runs the same code against the simulator faster than real time: plan
time = wall time x speed-up. The plan's NED frame is about the mission origin and the
vehicle's about where it booted: the offset is measured once before arming.
"""

from __future__ import annotations

import asyncio
import contextlib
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
#: No telemetry for this long (vehicle seconds) is a lost link.
LINK_LOSS_S = 2.0
#: Telemetry older than this (vehicle seconds) is not used for the cross-track check.
FRESH_S = 0.5
#: How long (vehicle seconds) the abort keeps repeating spray off while the link is down.
SPRAY_OFF_PATIENCE_S = 300.0
#: How long (wall seconds) MAVSDK keeps re-sending an unacknowledged command.
COMMAND_RETRY_WINDOW_S = 2.0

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


def log_folder(out: Path) -> Path:
    """``out/flight``, or ``out/flight-2``, ``-3`` ... if earlier flights logged there: a
    flight never overwrites another's log (a resumed flight often flies into the same
    folder)."""
    folder, n = out / "flight", 1
    while (folder / "events.json").exists():
        n += 1
        folder = out / f"flight-{n}"
    return folder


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
    first_leg: int = 1,
) -> None:
    """Fly ``schedule`` on ``system`` (see the module docstring).

    ``vehicle_clock`` (seconds) paces the stream when the vehicle's time is not the wall
    clock's: the in-process simulator passes its own, so a loaded machine slows the whole
    flight down instead of letting the setpoints run ahead of the vehicle. ``first_leg``:
    the number of the schedule's first spray leg (a resumed flight keeps the numbers of
    the whole plan).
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
    watchers = [asyncio.create_task(record_telemetry(tel, log, clock_speedup, seen, clock))]
    spray_on = False
    offboard = False
    hold_at: list[Any] = []  # the last setpoint streamed (the abort holds there)
    legs = schedule.spray_intervals_s
    last_leg = first_leg + len(legs) - 1

    spray = _SpraySender(act, spec, ardupilot, log, clock_speedup)
    sender = asyncio.create_task(spray.run())

    try:
        log.event("wait_health")
        await asyncio.wait_for(until_healthy(tel), 30)
        # the vehicle's local frame is about where it booted, the plan's about the
        # mission origin: measure the offset once, from where the vehicle is now
        offset = await _frame_offset(tel, spec)
        log.event("frame_offset", north_m=round(offset[0], 3), east_m=round(offset[1], 3))
        # the take-off altitude is set before arming: an autopilot disarms again when
        # nothing follows the arming for a few seconds
        alt = spec.vehicle.spray_altitude_m
        await act.set_takeoff_altitude(alt)
        log.event("arm")
        await explained("arming", act.arm(), seen, log)
        # take off with the autopilot's own mode, then hand over to the stream at the
        # point of the schedule where the climb ends (ArduPilot will not lift off in
        # GUIDED without it; PX4 could, but its take-off is the tested path)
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
        hold_at[:] = setpoint(k)
        for _ in range(10):
            await off.set_position_velocity_acceleration_ned(*setpoint(k))
            await asyncio.sleep(0.05 / clock_speedup)
        await explained("offboard mode", off.start(), seen, log)
        offboard = True
        log.event("offboard_start")
        commands = list(schedule.commands)
        next_cmd = 0
        times = schedule.t_s
        start = clock() - times[k]  # plan time of now is times[k]
        track = schedule.position_ned_m[:, :2] - offset[:2]  # the plan in the vehicle's frame
        off_track_since: float | None = None
        limit = spec.vehicle.tracking_tolerance_m
        done = 0  # legs flown to their end
        seen["at_s"] = clock()
        while k < len(times):
            now_s = clock() - start
            # a late tick skips ahead to the setpoint of now
            while k + 1 < len(times) and times[k + 1] <= now_s:
                k += 1
            hold_at[:] = setpoint(k)
            await off.set_position_velocity_acceleration_ned(*hold_at)
            leg = first_leg + int(np.searchsorted(legs[:, 0], now_s, side="right")) - 1
            while done < len(legs) and legs[done, 1] <= now_s:
                log.event("leg_done", leg=first_leg + done, plan_t_s=round(now_s, 2))
                done += 1
            age_s = clock() - seen["at_s"]
            if age_s > LINK_LOSS_S:
                for _ in range(3):  # telemetry queued while this loop was busy counts
                    await asyncio.sleep(0)
                age_s = clock() - seen["at_s"]
            if age_s > LINK_LOSS_S:
                log.event("link_lost", plan_t_s=round(now_s, 2), leg=leg, spray_on=spray_on)
                raise VehicleError(
                    f"no telemetry for {LINK_LOSS_S:g} s at plan time {now_s:.1f} s "
                    f"(leg {max(leg, first_leg - 1)} of {last_leg}): the spray goes off as soon "
                    "as the link is back, then the vehicle holds and comes down"
                )
            error = cross_track_m(track, k, seen.get("ne")) if age_s <= FRESH_S else 0.0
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
                    f"{100 * k / (len(times) - 1):3.0f} %  leg {max(leg, first_leg - 1)} of "
                    f"{last_leg}  spray {'on ' if spray_on else 'off'}  "
                    f"cross-track {error:.2f} m  battery {seen.get('battery', '?')} %"
                )
            while next_cmd < len(commands) and commands[next_cmd].t_s <= now_s:
                spray.want(commands[next_cmd].fraction)
                spray_on = commands[next_cmd].fraction > 0  # as commanded: monitored now
                next_cmd += 1
            if spray.failed is not None:
                raise VehicleError(f"a spray command was not acknowledged: {spray.failed}")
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
        # the stream goes on (a hold where it was) until offboard is left
        keepalive = (
            asyncio.create_task(_stream_hold(off, hold_at, spec, clock_speedup))
            if offboard and hold_at
            else None
        )
        # spray off first, whatever happened; even when it is believed off: a lost ack
        # must not leave it on, and a lost link must not either, so it is repeated until
        # acknowledged (the link is back)
        sender.cancel()
        off_value = actuator_value(spec, 0.0, ardupilot)
        await spray_off_until_acked(act, spec.spray.actuator, off_value, log, clock, spray_on)
        if spray.since is not None:
            # MAVSDK may still be re-sending the command that was in flight: say off again
            # once its retries are over, so that off is the last word
            await asyncio.sleep(max(0.0, spray.since + COMMAND_RETRY_WINDOW_S - time.monotonic()))
            await spray_off_until_acked(act, spec.spray.actuator, off_value, log, clock, spray_on)
        try:
            if offboard:
                await off.stop()  # hold
                log.event("offboard_stop")
            if keepalive is not None:
                keepalive.cancel()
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
        finally:
            if keepalive is not None:
                keepalive.cancel()
        for w in watchers:
            w.cancel()


class _SpraySender:
    """Sends spray commands from its own task, so the setpoint stream never waits for them.

    A command waits for its ack, and MAVSDK re-sends a lost one for a second or two. Only
    the latest wish matters: one that became stale while an earlier command was being
    retried is skipped, not sent late.
    """

    def __init__(
        self, act: Any, spec: MissionSpec, ardupilot: bool, log: FlightLog, speedup: float
    ) -> None:
        self._act, self._spec, self._ardupilot = act, spec, ardupilot
        self._log, self._speedup = log, speedup
        self._wanted: float | None = None
        self._changed = asyncio.Event()
        self.since: float | None = None  # wall time the command in flight was first sent
        self.failed: Exception | None = None  # a command never acknowledged

    def want(self, fraction: float) -> None:
        self._wanted = fraction
        self._changed.set()

    async def run(self) -> None:
        sent: float | None = None
        while True:
            await self._changed.wait()
            self._changed.clear()
            fraction = self._wanted
            if fraction is None or fraction == sent:
                continue
            value = actuator_value(self._spec, fraction, self._ardupilot)
            self.since = time.monotonic()
            for attempt in range(SPRAY_ATTEMPTS):
                try:
                    await self._act.set_actuator(self._spec.spray.actuator, value)
                    break
                except Exception as exc:  # a lost ack: MAVSDK's retries are used up
                    self._log.event(
                        "spray_retry", fraction=fraction, attempt=attempt + 1, why=str(exc)
                    )
                    if attempt + 1 == SPRAY_ATTEMPTS:
                        self.failed = exc
                        return
            # how long the ack took (vehicle seconds): a lossy link shows here as late spray
            ack_s = (time.monotonic() - self.since) * self._speedup
            self.since = None
            sent = fraction
            self._log.event("spray", fraction=fraction, value=value, ack_s=round(ack_s, 3))


async def spray_off_until_acked(
    act: Any,
    actuator: int,
    off_value: float,
    log: FlightLog,
    clock: Callable[[], float],
    was_on: bool,
) -> None:
    """Spray off, repeated until acknowledged (a lost link: as soon as it is back) or
    :data:`SPRAY_OFF_PATIENCE_S` runs out; the first thing every exit path does."""
    patience_end = clock() + SPRAY_OFF_PATIENCE_S
    while True:
        try:
            await act.set_actuator(actuator, off_value)
            log.event("spray", fraction=0.0, value=off_value, was_on=was_on)
            return
        except Exception as exc:
            if clock() > patience_end:
                log.event("spray_off_failed", why=str(exc))
                return
            log.event("spray_off_retry", why=str(exc))


async def _stream_hold(off: Any, hold_at: list[Any], spec: MissionSpec, speedup: float) -> None:
    """Stream the last position at rest until cancelled (offboard needs a live stream)."""
    from mavsdk.asyncio.plugins.offboard import AccelerationNed, VelocityNedYaw

    position = hold_at[0]
    rest = VelocityNedYaw(0.0, 0.0, 0.0, position.yaw_deg), AccelerationNed(0.0, 0.0, 0.0)
    period = 1.0 / spec.planning.setpoint_rate_hz / speedup
    while True:
        with contextlib.suppress(Exception):  # a lost link: keep trying
            await off.set_position_velocity_acceleration_ned(position, *rest)
        await asyncio.sleep(period)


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
    """Until local and global position and home are known. Whether the vehicle may arm is
    the autopilot's call when asked (MAVSDK arms even when ``is_armable`` is false), and
    its refusal says why (:func:`explained`), which waiting would not."""
    async for h in tel.subscribe_health():
        if h.is_local_position_ok and h.is_global_position_ok and h.is_home_position_ok:
            return


#: How long (wall seconds) a refusal waits for the autopilot's STATUSTEXT saying why.
REASON_WAIT_S = 0.5


async def explained(what: str, call: Any, seen: dict[str, Any], log: FlightLog) -> Any:
    """Await a command; if the autopilot refuses it, raise a VehicleError with its reason.

    The reason is the autopilot's latest STATUSTEXT since just before the command (the
    recorder keeps them in ``seen["texts"]``); it can arrive just after the refusal.
    """
    asked = time.monotonic() - 1.0
    try:
        return await call
    except Exception as exc:
        deadline = time.monotonic() + REASON_WAIT_S
        texts: list[str] = []
        while not texts and time.monotonic() < deadline:
            texts = [t for at, t in seen.get("texts", []) if at >= asked]
            await asyncio.sleep(0.05)
        reason = texts[-1] if texts else None
        log.event("refused", command=what, why=str(exc), statustext=reason)
        raise VehicleError(
            f"the autopilot refused {what}: {reason}"
            if reason
            else f"{what} failed ({exc}); the autopilot gave no reason"
        ) from exc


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


async def record_telemetry(
    tel: Any,
    log: FlightLog,
    speedup: float,
    seen: dict[str, Any] | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> None:
    """Telemetry rows at the position rate, with the latest armed state, mode and battery;
    the autopilot's STATUSTEXTs as events.

    ``seen`` gets the latest position and battery, and when (``clock``) it arrived, and
    the STATUSTEXTs with their wall time (for :func:`explained`).
    """
    latest: dict[str, Any] = {"armed": "", "mode": "", "battery": ""}
    seen = {} if seen is None else seen

    async def follow(name: str, stream: Any, value: Any) -> None:
        async for item in stream:
            latest[name] = value(item)

    async def texts() -> None:
        async for status in tel.subscribe_status_text():
            seen.setdefault("texts", []).append((time.monotonic(), status.text))
            log.event("statustext", text=status.text, severity=getattr(status.type, "name", ""))

    side = [
        asyncio.create_task(follow("armed", tel.subscribe_armed(), lambda a: int(bool(a)))),
        asyncio.create_task(
            follow("mode", tel.subscribe_flight_mode(), lambda m: getattr(m, "name", m))
        ),
        asyncio.create_task(
            follow("battery", tel.subscribe_battery(), lambda b: round(b.remaining_percent, 1))
        ),
        asyncio.create_task(texts()),
    ]
    try:
        async for pv in tel.subscribe_position_velocity_ned():
            p, v = pv.position, pv.velocity
            seen["at_s"] = clock()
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
