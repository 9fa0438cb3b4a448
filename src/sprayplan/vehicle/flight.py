"""One entry for flying a prepared plan, offboard or as a mission (fly and dry-run)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from rich.console import Console

from sprayplan.mission.model import MissionSpec
from sprayplan.mission_items import MissionPlan
from sprayplan.setpoints import FlightSchedule
from sprayplan.vehicle.flight_log import FlightLog
from sprayplan.vehicle.interface import Vehicle
from sprayplan.vehicle.mission_flight import fly_mission
from sprayplan.vehicle.offboard import fly_offboard


@contextlib.contextmanager
def live_status() -> Iterator[Callable[[str], None] | None]:
    """A one-line live status on a terminal (progress, spray, cross-track, battery)."""
    console = Console(stderr=True)
    if not console.is_terminal:
        yield None
        return
    with console.status("flying") as status:
        yield lambda text: status.update(f"flying: {text}")


async def fly_plan(
    vehicle: Vehicle,
    spec: MissionSpec,
    schedule: FlightSchedule,
    mission: MissionPlan | None,
    log: FlightLog,
    ardupilot: bool,
    speedup: float = 1.0,
    vehicle_clock: Callable[[], float] | None = None,
    plan_sha256: str | None = None,
    first_leg: int = 1,
) -> None:
    """Upload and fly ``mission`` when given, else stream ``schedule`` offboard.

    The log starts with the plan flown (its ``plan.json`` fingerprint and spray legs, as
    ``fly --resume`` reads them); ``first_leg`` > 1 for a resumed flight.
    """
    log.event(
        "plan",
        sha256=plan_sha256,
        legs=first_leg - 1 + len(schedule.spray_intervals_s),
        first_leg=first_leg,
    )
    with live_status() as show:
        if mission is not None:
            legs = len(schedule.spray_intervals_s)
            await fly_mission(vehicle, spec, mission, log, speedup, first_leg, legs, show)
            return
        await fly_offboard(
            vehicle,
            spec,
            schedule,
            log,
            speedup,
            ardupilot=ardupilot,
            vehicle_clock=vehicle_clock,
            progress=show,
            first_leg=first_leg,
        )
