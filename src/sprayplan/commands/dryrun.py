"""``sprayplan dry-run MISSION``: plan, fly against the built-in simulator, score the flight.

Plans the mission (the files of ``sprayplan plan``), starts the simulated autopilot in this
process on a free loopback UDP port, flies the plan through the same MAVSDK code as a real
vehicle (:mod:`sprayplan.vehicle.offboard`), and writes into the output folder the plan,
the flight log (``flight/telemetry.csv``, ``flight/events.json``), the simulator's
``truth.csv`` and ``asflown.json`` (coverage by the true track while the spray was really
on, overspray, no-spray intrusion, cross-track error, flight time against the plan). The
simulator is stopped and the files are written on every exit path, Ctrl-C included.
"""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from sprayplan.asflown import score, truth_in_mission_frame
from sprayplan.commands.plan import add_resume_argument, prepare, with_autopilot
from sprayplan.commands.sim import parse_faults
from sprayplan.coverage import CoveragePlan
from sprayplan.io import write_bytes_atomic, write_json_atomic
from sprayplan.mission.model import MissionSpec
from sprayplan.mission_items import mission_items
from sprayplan.output.numbers import clean
from sprayplan.output.plot import asflown_figure_png
from sprayplan.resume import plan_sha256, resume_for
from sprayplan.setpoints import FlightSchedule
from sprayplan.vehicle.flight import fly_plan
from sprayplan.vehicle.flight_log import FlightLog, log_folder
from sprayplan.vehicle.mavsdk_link import connected
from sprayplan.vehicle.sim import SimAutopilot, SimConfig, free_udp_port, running, udp_link

HELP = "plan a mission and fly it against the built-in simulated autopilot, then score it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", type=Path, metavar="MISSION")
    parser.add_argument("--out", type=Path, default=None, help="default: out/<mission>-dryrun")
    parser.add_argument("--flavor", choices=("px4", "ardupilot"), default=None)
    parser.add_argument("--speedup", type=float, default=10.0, help="simulated s per wall s")
    parser.add_argument("--faults", default="", help="simulator faults (see sprayplan sim)")
    parser.add_argument(
        "--mode", choices=("offboard", "mission"), default=None, help="default: flight.mode"
    )
    parser.add_argument("--no-plot", action="store_true", help="skip the plots")
    add_resume_argument(parser)


def sim_config(spec: MissionSpec, flavor: str, faults: str) -> SimConfig:
    lon, lat = spec.frame.to_geodetic([spec.home_m])[0]
    return SimConfig(
        flavor=flavor,  # type: ignore[arg-type]
        home_lat_deg=float(lat),
        home_lon_deg=float(lon),
        home_alt_amsl_m=spec.frame.alt_amsl_m,
        spray_actuator=spec.spray.actuator,
        spray_on_value=spec.spray.on_value,
        spray_off_value=spec.spray.off_value,
        nozzle_latency_s=spec.spray.latency_s,
        faults=parse_faults(faults),
    )


async def _fly(
    plan: CoveragePlan,
    schedule: FlightSchedule,
    sim: SimAutopilot,
    port: int,
    out: Path,
    speedup: float,
    mode: str,
    plan_sha256: str | None = None,
    first_leg: int = 1,
) -> None:
    spec = plan.spec
    log = FlightLog(log_folder(out))
    try:
        async with connected(f"udpin://127.0.0.1:{port}", timeout_s=15) as vehicle:
            await fly_plan(
                vehicle,
                spec,
                schedule,
                mission_items(plan) if mode == "mission" else None,
                log,
                ardupilot=sim.config.flavor == "ardupilot",
                speedup=speedup,
                vehicle_clock=lambda: sim.t_s,
                plan_sha256=plan_sha256,
                first_leg=first_leg,
            )
    finally:
        log.finish()


def run(args: argparse.Namespace) -> int:
    out: Path = args.out or Path("out") / f"{args.mission.stem}-dryrun"
    console = Console(stderr=True)
    ready = prepare(args.mission, out, plot=not args.no_plot)
    spec, plan, path, schedule = ready.spec, ready.plan, ready.path, ready.schedule
    sha = plan_sha256(out / "plan.json")
    flight = resume_for(plan, path, schedule, sha, args.resume)
    plan, path, schedule, first_leg = flight.plan, flight.path, flight.schedule, flight.first_leg
    flavor = args.flavor or spec.flight.autopilot
    plan = with_autopilot(plan, flavor)  # mission items and spray commands for that autopilot
    port = free_udp_port()
    sim = SimAutopilot(sim_config(spec, flavor, args.faults), udp_link(f"udpout:127.0.0.1:{port}"))
    console.print(
        f"dry run: {spec.name} on the simulated {flavor} autopilot at {args.speedup:g}x "
        f"(planned flight {schedule.duration_s:.0f} s"
        + (f", from spray leg {first_leg})" if first_leg > 1 else ")"),
        highlight=False,
    )
    try:
        with running(sim, args.speedup):
            mode = args.mode or spec.flight.mode
            asyncio.run(_fly(plan, schedule, sim, port, out, args.speedup, mode, sha, first_leg))
    finally:
        sim.write_truth(out / "truth.csv")
    truth = truth_in_mission_frame(sim.truth_array(), spec.home_m)
    result = score(plan, path, schedule, truth)
    write_json_atomic(out / "asflown.json", clean(result))
    if not args.no_plot:
        write_bytes_atomic(out / "asflown.png", asflown_figure_png(plan, path, truth))
    Console().print(_table(spec.name, out, result))
    return 0


def _table(name: str, out: Path, r: dict[str, Any]) -> Table:
    table = Table(title=f"{name}: dry run written to {out}", show_header=False)
    table.add_column(style="bold")
    table.add_column(justify="right")
    table.add_row("as-flown coverage", f"{r['asflown_coverage_ratio']:.4f}")
    table.add_row("no-spray intrusion", f"{r['no_spray_intrusion_m2']:.2f} m²")
    table.add_row("overspray", f"{r['overspray_area_m2']:.1f} m²")
    table.add_row("max cross-track", f"{r['max_cross_track_m']:.2f} m")
    table.add_row("spray on over transits", f"{r['spray_on_over_transit_s']:.1f} s")
    table.add_row(
        "flight time", f"{r['flight_time_s']:.0f} s (planned {r['planned_flight_time_s']:.0f} s)"
    )
    return table
