"""``sprayplan fly MISSION --connect URL``: fly a mission on a real vehicle through MAVSDK.

Plans the mission (files in ``DIR/plan``), connects, waits for each health check with a
status line, shows the pre-flight summary and asks for confirmation unless ``--yes``, then
flies offboard or as an uploaded mission (``--mode``, default ``flight.mode``) with the
code the dry run uses. The flight log goes to ``DIR/flight`` on every exit path; Ctrl-C
turns the spray off first, then holds and lands.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
from collections.abc import Callable
from pathlib import Path

from rich.console import Console

from sprayplan.commands.common import (
    add_resume_argument,
    live_status,
    prepare_flight,
    saying_where,
    speedup,
    stoppable,
    to_fly,
)
from sprayplan.errors import VehicleError
from sprayplan.flight.asflown import MAX_SPRAY_OFF_TARGET_S
from sprayplan.vehicle.acks import late_spray_off_s, until_acked
from sprayplan.vehicle.clock import VehicleClock, follow_clock
from sprayplan.vehicle.interface import CommandTimeoutError, Vehicle, first
from sprayplan.vehicle.log import FlightLog, log_folder, stopped
from sprayplan.vehicle.mavsdk_link import connected
from sprayplan.vehicle.preflight import report_health
from sprayplan.vehicle.procedures import fly_plan
from sprayplan.vehicle.waits import within

HELP = "fly a mission on a vehicle through MAVSDK (offboard or as an uploaded mission)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "mission",
        type=Path,
        metavar="MISSION|PLANDIR",
        help="a mission file, or a folder written by sprayplan plan (flown only if the "
        "mission still gives exactly that plan)",
    )
    parser.add_argument("--connect", default=None, help="MAVSDK URL (default: flight.connection)")
    parser.add_argument("--out", type=Path, default=None, help="default: out/<mission>-flight")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default=None)
    parser.add_argument("--mode", choices=("offboard", "mission"), default=None)
    parser.add_argument("--yes", action="store_true", help="do not ask before arming")
    parser.add_argument(
        "--speedup",
        type=speedup,
        default=1.0,
        help="for a simulated autopilot (SITL) running this many times faster than real "
        "time: the flight is paced on the vehicle's own clock (default 1: a real vehicle)",
    )
    add_resume_argument(parser)


def run(args: argparse.Namespace) -> int:
    out: Path = args.out or Path("out") / f"{args.mission.stem}-flight"
    console = Console(stderr=True)
    ready = prepare_flight(args.mission, out / "plan", args.autopilot, args.mode)
    plan = to_fly(ready, args.resume)
    spec, schedule = plan.spec, plan.schedule
    report = ready.written.report
    if args.resume is not None:
        total = plan.first_leg - 1 + len(schedule.spray_intervals_s)
        console.print(
            f"resuming from spray leg {plan.first_leg} of {total} "
            f"({plan.planned_flight_time_s:.0f} s left to fly)",
            highlight=False,
        )
    mode = spec.flight.mode
    url = args.connect or spec.flight.connection
    mission = plan.mission if mode == "mission" else None

    def say(text: str) -> None:
        console.print(text, highlight=False)

    async def go() -> FlightLog:
        log = FlightLog(folder, speedup=args.speedup)
        stack = contextlib.AsyncExitStack()
        try:
            say(f"connecting to {url} ...")
            async with connected(url) as vehicle:
                if spec.flight.autopilot == "ardupilot":  # it streams nothing until asked
                    try:
                        await until_acked("telemetry rates", vehicle.request_streams, log)
                    except CommandTimeoutError as exc:
                        raise VehicleError(
                            f"the vehicle did not answer the telemetry requests ({exc}); "
                            "check the link",
                            step="telemetry rates",
                            result="TIMEOUT",
                        ) from exc
                say("waiting for the vehicle:")
                await report_health(vehicle, say)
                battery = first(vehicle.battery_percent())
                battery_percent = await within(10, "battery state from the vehicle", battery)
                say(
                    f"{spec.name}: {report['target_area_m2']:.0f} m² to spray, flight "
                    f"{plan.planned_flight_time_s:.0f} s ({mode}), liquid "
                    f"{report['liquid_l'] or 0:.1f} L, battery {battery_percent:.0f} %"
                )
                if not args.yes:
                    answer = await asyncio.get_running_loop().run_in_executor(
                        None, lambda: input("arm and fly? [y/N] ")
                    )
                    if answer.strip().lower() not in ("y", "yes"):
                        log.event("cancelled_by_operator")
                        say("not flown")
                        return log
                clock = await _vehicle_clock(vehicle, args.speedup, stack)
                with live_status() as status:
                    await fly_plan(
                        vehicle,
                        spec,
                        schedule,
                        mission,
                        log,
                        speedup=args.speedup,
                        vehicle_clock=clock,
                        plan_sha256=ready.written.sha256,
                        first_leg=plan.first_leg,
                        status=status,
                        fence=plan.fence,
                    )
        finally:
            await stack.aclose()
            log.finish()
        return log

    folder = log_folder(out)
    with saying_where("flight log", folder):
        log = asyncio.run(stoppable(go()))
    late_s = late_spray_off_s(log.events)
    if late_s > MAX_SPRAY_OFF_TARGET_S:
        console.print(
            f"sprayplan: error: the flight ended, but spray-off commands were acknowledged up "
            f"to {late_s:.1f} s late in all (more than {MAX_SPRAY_OFF_TARGET_S:g} s): the "
            "spray may have run over transits; check the radio link before the next flight",
            highlight=False,
        )
        return 1
    return 0


async def _vehicle_clock(
    vehicle: Vehicle, speedup: float, stack: contextlib.AsyncExitStack
) -> Callable[[], float] | None:
    """The vehicle's clock for a sped-up simulator (None at 1x: the wall clock's)."""
    if speedup == 1.0:
        return None
    clock = VehicleClock(speedup)
    task = asyncio.create_task(follow_clock(vehicle, clock))
    stack.push_async_callback(stopped, task)
    await within(10, "time stamps from the vehicle", clock.stamped.wait())
    return clock
