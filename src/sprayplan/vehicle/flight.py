"""One entry for flying a prepared plan, offboard or as a mission (fly and dry-run)."""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

from rich.console import Console

from sprayplan.errors import VehicleError
from sprayplan.mission.model import MissionSpec
from sprayplan.mission_items import MissionPlan
from sprayplan.setpoints import FlightSchedule
from sprayplan.vehicle.mission_flight import fly_mission
from sprayplan.vehicle.offboard import FlightLog, fly_offboard


@contextlib.asynccontextmanager
async def connected(url: str, timeout_s: float = 30.0) -> AsyncIterator[Any]:
    """The first autopilot on ``url`` (a MAVSDK connection URL), as a ground station."""
    import mavsdk
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    mavsdk.log_subscribe(lambda *_: True)  # MAVSDK's own log stays out of the terminal
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        system = await sdk.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise VehicleError(
                f"no autopilot answered on {url} within {timeout_s:g} s; check the link"
            )
        yield system


def telemetry(system: Any) -> Any:
    """The MAVSDK telemetry plugin of ``system``."""
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    return TelemetryAsync(system)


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
    system: Any,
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
    if mission is not None:
        await fly_mission(system, spec, mission, log, speedup)
        return
    with live_status() as show:
        await fly_offboard(
            system,
            spec,
            schedule,
            log,
            speedup,
            ardupilot=ardupilot,
            vehicle_clock=vehicle_clock,
            progress=show,
            first_leg=first_leg,
        )
