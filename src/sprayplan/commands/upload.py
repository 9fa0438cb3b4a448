"""``sprayplan upload MISSION|PLANDIR --connect URL``: mission mode without flying.

Plans the mission (files in ``DIR/plan``), connects, installs the plan's fence (as ``fly``
does before arming: :mod:`sprayplan.vehicle.fence_upload`), uploads the mission items with
their spray commands through MAVSDK's MissionRaw, downloads them back and compares them
item by item; any difference is an error. Nothing is armed: the operator starts the mission from
the ground station. The upload is logged in ``DIR/flight`` like a flight.
"""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path

from rich.console import Console

from sprayplan.commands.common import prepare_flight, saying_where, stoppable
from sprayplan.vehicle.log import FlightLog, log_folder
from sprayplan.vehicle.mavsdk_link import connected
from sprayplan.vehicle.mission_mode import upload_only

HELP = "upload a mission's items (spray commands included) and verify them, without flying"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "mission", type=Path, metavar="MISSION|PLANDIR", help="a mission file or a plan folder"
    )
    parser.add_argument("--connect", default=None, help="MAVSDK URL (default: flight.connection)")
    parser.add_argument("--out", type=Path, default=None, help="default: out/<mission>-upload")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default=None)


def run(args: argparse.Namespace) -> int:
    out: Path = args.out or Path("out") / f"{args.mission.stem}-upload"
    ready = prepare_flight(args.mission, out / "plan", args.autopilot, "mission")
    plan = ready.plan
    spec = plan.spec
    mission = plan.mission
    assert mission is not None  # a mission-mode plan has its items, or planning raised
    url = args.connect or spec.flight.connection
    console = Console(stderr=True)
    folder = log_folder(out)

    async def go() -> int:
        log = FlightLog(folder)
        log.event("plan", sha256=ready.written.sha256, upload_only=True)
        try:
            console.print(f"connecting to {url} ...", highlight=False)
            async with connected(url) as vehicle:
                return await upload_only(vehicle, spec, mission, plan.fence, log)
        finally:
            log.finish()

    with saying_where("upload log", folder):
        count = asyncio.run(stoppable(go()))
    fenced = (
        f" and its fence ({len(plan.fence.zones)} zones, {spec.flight.fence_action} on a breach)"
        if plan.fence is not None
        else ""
    )
    console.print(
        f"{spec.name}: {count} items{fenced} uploaded to the {spec.flight.autopilot} autopilot "
        "and verified item by item; start the mission from the ground station",
        highlight=False,
    )
    return 0
