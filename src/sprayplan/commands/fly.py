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
import sys
from pathlib import Path

from rich.console import Console

from sprayplan.commands.plan import add_resume_argument, prepare_flight, with_autopilot
from sprayplan.errors import VehicleError
from sprayplan.mission_items import mission_items
from sprayplan.resume import plan_sha256, resume_for
from sprayplan.vehicle.acks import until_acked
from sprayplan.vehicle.flight import fly_plan
from sprayplan.vehicle.flight_log import FlightLog, log_folder
from sprayplan.vehicle.interface import CommandTimeoutError, Vehicle, first
from sprayplan.vehicle.mavsdk_link import connected
from sprayplan.vehicle.waits import within

HELP = "fly a mission on a vehicle through MAVSDK (offboard or as an uploaded mission)"

HEALTH_CHECKS = (
    ("is_gyrometer_calibration_ok", "gyroscope"),
    ("is_accelerometer_calibration_ok", "accelerometer"),
    ("is_magnetometer_calibration_ok", "magnetometer"),
    ("is_local_position_ok", "local position"),
    ("is_global_position_ok", "global position"),
    ("is_home_position_ok", "home position"),
    ("is_armable", "armable"),
)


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
    add_resume_argument(parser)


#: Checks the flight waits for; arming readiness is the autopilot's call when asked to arm
#: (its refusal says why, which waiting would not).
REQUIRED = tuple(attr for attr, _ in HEALTH_CHECKS if attr != "is_armable")
#: After the required checks, how long (s) to wait for "armable" before going on.
ARMABLE_WAIT_S = 3.0


async def wait_healthy(vehicle: Vehicle, console: Console, timeout_s: float = 60.0) -> None:
    """A status line per health check as it changes; VehicleError naming what never came."""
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
                    console.print(f"  {'ok ' if ok else '.. '} {label}", highlight=False)
            if all(shown.get(a) for a in REQUIRED):
                ready_at = loop.time() if ready_at is None else ready_at
                if shown.get("is_armable"):
                    return
                if loop.time() - ready_at >= ARMABLE_WAIT_S:
                    console.print(
                        "  .. not armable yet: the autopilot will say why if it refuses",
                        highlight=False,
                    )
                    return

    try:
        await asyncio.wait_for(watch(), timeout_s)
    except TimeoutError as exc:
        missing = [label for attr, label in HEALTH_CHECKS if not shown.get(attr)]
        raise VehicleError(f"not ready after {timeout_s:g} s: {', '.join(missing)}") from exc


def run(args: argparse.Namespace) -> int:
    out: Path = args.out or Path("out") / f"{args.mission.stem}-flight"
    console = Console(stderr=True)
    ready = prepare_flight(args.mission, out / "plan")
    report = ready.report
    sha = plan_sha256(out / "plan" / "plan.json")
    flight = resume_for(ready.plan, ready.path, ready.schedule, sha, args.resume)
    plan, schedule, first_leg = flight.plan, flight.schedule, flight.first_leg
    if args.resume is not None:
        total = first_leg - 1 + len(schedule.spray_intervals_s)
        console.print(
            f"resuming from spray leg {first_leg} of {total} "
            f"({schedule.duration_s:.0f} s left to fly)",
            highlight=False,
        )
    plan = with_autopilot(plan, args.autopilot)
    spec = plan.spec
    mode = args.mode or spec.flight.mode
    autopilot = spec.flight.autopilot
    url = args.connect or spec.flight.connection
    mission = mission_items(plan) if mode == "mission" else None

    async def go() -> None:
        log = FlightLog(folder)
        try:
            console.print(f"connecting to {url} ...", highlight=False)
            async with connected(url) as vehicle:
                if autopilot == "ardupilot":  # it streams nothing until asked
                    try:
                        await until_acked("telemetry rates", vehicle.request_streams, log)
                    except CommandTimeoutError as exc:
                        raise VehicleError(
                            f"the vehicle did not answer the telemetry requests ({exc}); "
                            "check the link"
                        ) from exc
                console.print("waiting for the vehicle:", highlight=False)
                await wait_healthy(vehicle, console)
                battery = first(vehicle.battery_percent())
                battery_percent = await within(10, "battery state from the vehicle", battery)
                console.print(
                    f"{spec.name}: {report['target_area_m2']:.0f} m² to spray, flight "
                    f"{schedule.duration_s:.0f} s ({mode}), liquid "
                    f"{report['liquid_l'] or 0:.1f} L, battery {battery_percent:.0f} %",
                    highlight=False,
                )
                if not args.yes:
                    answer = await asyncio.get_running_loop().run_in_executor(
                        None, lambda: input("arm and fly? [y/N] ")
                    )
                    if answer.strip().lower() not in ("y", "yes"):
                        log.event("cancelled_by_operator")
                        console.print("not flown", highlight=False)
                        return
                await fly_plan(
                    vehicle,
                    spec,
                    schedule,
                    mission,
                    log,
                    ardupilot=autopilot == "ardupilot",
                    plan_sha256=sha,
                    first_leg=first_leg,
                )
        finally:
            log.finish()

    folder = log_folder(out)
    asyncio.run(go())
    print(f"flight log in {folder}", file=sys.stderr)
    return 0
