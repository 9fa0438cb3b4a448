"""``sprayplan import FILE --out MISSION``: a field drawn in Google Earth, QGIS or
QGroundControl as a mission to edit (:mod:`sprayplan.mission.farm_import`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from sprayplan.files import write_text_atomic
from sprayplan.mission import check_mission
from sprayplan.mission.farm_import import mission_document, read_farm_file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE", help=".kml .kmz .shp .gpkg .plan")
    parser.add_argument(
        "--out", type=Path, required=True, metavar="MISSION", help="the YAML to write"
    )
    parser.add_argument(
        "--like",
        type=Path,
        default=None,
        metavar="MISSION",
        help="take the name, origin, vehicle, spray, planning and flight settings (and any "
        "kind of shape the file lacks) from this mission",
    )


def run(args: argparse.Namespace) -> int:
    data = read_farm_file(args.file)
    doc = mission_document(data, args.like)
    header = f"# Imported by sprayplan from {args.file.name}; edit it, then sprayplan validate.\n"
    text = header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    write_text_atomic(args.out, text)
    spec, problems = check_mission(args.out)
    for problem in problems:
        print(problem.format(), file=sys.stderr)
    if spec is None:
        print(f"sprayplan: {args.out} written, but it needs the edits above", file=sys.stderr)
        return 2
    print(
        f"{args.out}: {len(spec.obstacles)} obstacles, {len(spec.no_spray_zones)} no-spray "
        f"zones, {len(spec.infected_points_m)} infected points"
    )
    return 0
