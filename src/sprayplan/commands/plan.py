"""``sprayplan plan MISSION [--out DIR]``: plan a mission and write its files.

Writes plan.json (byte-stable), plan.geojson, setpoints.csv, mission.plan,
mission.waypoints, report.json and plan.png into DIR (default
``out/<mission file stem>``), then prints a summary table, or the report with
``--format json``. Exits 1 without writing a plan when the plan's own checks fail
(coverage below 1, a corridor leaving free space, a trajectory outside its corridors or
over a limit): such a plan must never be flown.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from sprayplan.coverage import CoveragePlan, check_plan, plan_coverage
from sprayplan.errors import MissionError, PlanningError, Problem
from sprayplan.flight_path import FlightPath, check_flight_path, plan_flight_path
from sprayplan.footprint import check_footprint, flight_summary, footprint_figures
from sprayplan.io import write_json_atomic
from sprayplan.mission import MissionSpec, load_mission
from sprayplan.mission_items import mission_items
from sprayplan.output.geojson import write_plan_geojson
from sprayplan.output.mission_files import write_mission_files
from sprayplan.output.plan_json import write_plan_json
from sprayplan.output.plot import write_plan_png, write_profile_png
from sprayplan.output.report import write_report
from sprayplan.resume import plan_sha256
from sprayplan.setpoints import FlightSchedule, build_schedule, spray_intervals

HELP = "plan a mission: convex pieces, strips, route; write plan.json, report.json, maps"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", type=Path, metavar="MISSION")
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: out/<mission name>)"
    )
    parser.add_argument("--format", choices=("text", "json"), default="text", help="output format")
    parser.add_argument("--no-plot", action="store_true", help="skip plan.png")


def default_out(mission: Path) -> Path:
    return Path("out") / mission.stem


#: Stages the progress bar counts: the planner's four, then trajectory, checks, files.
STAGES = ("regions", "decomposition", "strips", "route", "trajectory", "checks and files")


class _Progress:
    """A progress bar on a terminal (stderr); silent otherwise."""

    def __init__(self, enabled: bool) -> None:
        self._bar: Progress | None = None
        if enabled:
            self._bar = Progress(
                TextColumn("planning: {task.description:<16}"),
                BarColumn(),
                TextColumn("{task.completed}/{task.total}"),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self._task = self._bar.add_task("", total=len(STAGES))
            self._bar.start()
        self._done = 0

    def stage(self, name: str) -> None:
        if self._bar is not None:
            self._done = STAGES.index(name) if name in STAGES else self._done
            self._bar.update(self._task, completed=self._done, description=name)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()


@dataclass(frozen=True, slots=True, eq=False)
class Prepared:
    """A planned mission ready to fly: plan, trajectory, report and schedule."""

    spec: MissionSpec
    plan: CoveragePlan
    path: FlightPath
    report: dict[str, Any]
    schedule: FlightSchedule


def prepare(mission: Path, out: Path, plot: bool) -> Prepared:
    """Load, plan and write the plan files into ``out``; the start of dry-run and fly."""
    spec = load(mission)
    plan = plan_coverage(spec)
    path = plan_flight_path(plan)
    report = write_outputs(plan, path, out, plot=plot)
    return Prepared(spec, plan, path, report, build_schedule(spec, path))


def load(mission: Path) -> MissionSpec:
    """Load a mission and show its warnings."""
    spec = load_mission(mission)
    console = Console(stderr=True)
    for warning in spec.warnings:
        console.print(warning.format(), style="yellow", markup=False, highlight=False)
    return spec


def write_outputs(
    plan: CoveragePlan, path: FlightPath, out: Path, plot: bool = True
) -> dict[str, Any]:
    """Check the plan and its trajectory, then write every file; return the report."""
    checks = check_plan(plan)
    if not checks.ok:
        raise PlanningError(
            f"plan failed its own checks (coverage {checks.coverage_ratio:.9f}, "
            f"{checks.corridors_outside_free_space} corridors outside free space, "
            f"{checks.spray_legs_outside_leg_space} spray legs outside the spray-leg space); "
            "nothing written: please report this mission"
        )
    check_flight_path(plan, path)
    spec = plan.spec
    schedule = build_schedule(spec, path)
    figures = footprint_figures(spec, plan.sprayable, path.trajectory, spray_intervals(path))
    check_footprint(figures)
    flight = flight_summary(spec, path, schedule, figures)
    write_plan_json(plan, out / "plan.json", path, schedule)
    # where the plan came from, beside it (plan.json itself stays the same wherever the
    # mission lives): `sprayplan fly PLANDIR` re-plans from it and checks it is the same plan
    source = str(spec.source.resolve()) if spec.source else None
    write_json_atomic(
        out / "source.json", {"mission": source, "plan_sha256": plan_sha256(out / "plan.json")}
    )
    write_plan_geojson(plan, out / "plan.geojson", path)
    schedule.write_csv(out / "setpoints.csv")
    flight["mission_export"] = export_mission(plan, out)
    report = write_report(plan, checks, out / "report.json", path, flight)
    if plot:
        write_plan_png(plan, out / "plan.png", path)
        write_profile_png(spec, schedule, out / "profile.png")
    return report


def planned_mission(plan_dir: Path) -> tuple[Path, str]:
    """The mission a plan folder was planned from and its plan's fingerprint."""
    source = plan_dir / "source.json"
    try:
        data = json.loads(source.read_text(encoding="utf-8"))
        return Path(data["mission"]), str(data["plan_sha256"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise MissionError(
            [
                Problem(
                    source,
                    None,
                    "mission",
                    f"not a plan folder of sprayplan plan ({exc}); give the mission file, or "
                    "the folder sprayplan plan wrote",
                )
            ]
        ) from exc


def prepare_flight(target: Path, out: Path) -> Prepared:
    """``MISSION|PLANDIR`` of fly and upload: plan a mission file into ``out``, or re-plan a
    plan folder's mission there and insist it is the plan reviewed."""
    if not target.is_dir():
        return prepare(target, out, plot=False)
    plan_dir = target
    mission, sha = planned_mission(plan_dir)
    if not mission.exists():
        raise MissionError(
            [Problem(plan_dir / "source.json", None, "mission", f"{mission} is not there any more")]
        )
    ready = prepare(mission, out, plot=False)
    if plan_sha256(out / "plan.json") != sha:
        raise MissionError(
            [
                Problem(
                    plan_dir / "plan.json",
                    None,
                    "plan",
                    f"{mission} now gives a different plan than this folder holds (the mission "
                    "or sprayplan changed since); run sprayplan plan again and review it",
                )
            ]
        )
    return ready


def add_resume_argument(parser: argparse.ArgumentParser) -> None:
    """``--resume LOG`` of fly and dry-run (see :mod:`sprayplan.resume`)."""
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="LOG",
        help="continue the flight logged in LOG (a flight folder) from its first unfinished leg",
    )


def with_autopilot(plan: CoveragePlan, autopilot: str | None) -> CoveragePlan:
    """The plan for another autopilot than the mission names (``--autopilot``)."""
    if autopilot is None or autopilot == plan.spec.flight.autopilot:
        return plan
    flight = replace(plan.spec.flight, autopilot=autopilot)  # type: ignore[arg-type]
    return replace(plan, spec=replace(plan.spec, flight=flight))


def export_mission(plan: CoveragePlan, out: Path) -> dict[str, Any]:
    """mission.plan and mission.waypoints; fatal only when the mission is what will fly."""
    try:
        mission = mission_items(plan)
    except PlanningError as exc:
        if plan.spec.flight.mode == "mission":
            raise
        return {"written": False, "why": str(exc)}
    write_mission_files(plan, mission, out)
    return {"written": True, "items": len(mission.items), "stored_items": mission.stored_items}


def summary_table(report: dict[str, Any], out: Path) -> Table:
    tr = report["trajectory"]
    table = Table(title=f"{report['mission']}: plan written to {out}", show_header=False)
    table.add_column(style="bold")
    table.add_column(justify="right")
    rows = [
        ("target area", f"{report['target_area_m2']:.1f} m²"),
        ("unsprayable", f"{report['unsprayable_area_m2']:.1f} m²"),
        (
            "pieces",
            f"{report['pieces']}" + (" (minimal)" if report["pieces_proven_minimal"] else ""),
        ),
        ("strips", f"{report['strips']}"),
        ("spray length", f"{report['spray_length_m']:.1f} m"),
        ("transit length", f"{report['transit_length_m']:.1f} m"),
        ("coverage", f"{report['coverage_ratio']:.6f}"),
        ("flight time", f"{tr['duration_s']:.0f} s ({tr['mode']})"),
        ("vs rest-to-rest", f"{100 * tr['saving_vs_rest_to_rest']:.0f} % shorter"),
        ("corridor margin", f"{100 * tr['worst_corridor_margin_m']:.1f} cm (whole curve)"),
        ("min clearance (vehicle)", f"{report['obstacle_min_clearance_m']:.2f} m"),
        ("planning time", f"{report['planning_time_s']:.2f} s"),
    ]
    for reason, area in report["unsprayable_by_reason_m2"].items():
        rows.insert(2, (f"  {reason}", f"{area:.1f} m²"))
    for key, value in rows:
        table.add_row(key, value)
    return table


def run(args: argparse.Namespace) -> int:
    out = args.out or default_out(args.mission)
    spec = load(args.mission)
    progress = _Progress(args.format != "json" and Console(stderr=True).is_terminal)
    try:
        plan = plan_coverage(spec, progress.stage)
        progress.stage("trajectory")
        path = plan_flight_path(plan)
        progress.stage("checks and files")
        report = write_outputs(plan, path, out, plot=not args.no_plot)
    finally:
        progress.close()
    if args.format == "json":
        print(json.dumps(report, indent=2, sort_keys=True))
    else:
        Console().print(summary_table(report, out))
        for note in report["decomposition_notes"]:
            print(f"note: {note}", file=sys.stderr)
    return 0
