"""``sprayplan validate MISSION...``: check mission files and summarise the good ones."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sprayplan.errors import Problem
from sprayplan.mission import MissionSpec, check_mission


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("missions", nargs="+", type=Path, metavar="MISSION")
    parser.add_argument(
        "--strict", action="store_true", help="treat warnings as errors (exit 2 on any)"
    )
    parser.add_argument("--format", choices=("text", "json"), default="text", help="output format")


def summary(spec: MissionSpec) -> dict[str, object]:
    """The figures an operator checks first."""
    r_m = spec.sweep_half_width_m
    return {
        "name": spec.name,
        "field_area_ha": round(spec.field.area / 10_000.0, 4),
        "obstacles": len(spec.obstacles),
        "no_spray_zones": len(spec.no_spray_zones),
        "infected_points": len(spec.infected_points_m),
        "sweep_half_width_m": round(r_m, 4),
        "strip_width_m": round(2 * r_m, 4),
    }


def _count(n: object, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _summary_line(path: Path, spec: MissionSpec) -> str:
    s = summary(spec)
    return (
        f"{path}: ok: {s['name']}: field {s['field_area_ha']:.2f} ha, "
        f"{_count(s['obstacles'], 'obstacle')}, {_count(s['no_spray_zones'], 'no-spray zone')}, "
        f"{_count(s['infected_points'], 'infected point')}, "
        f"R = {s['sweep_half_width_m']:.2f} m (strips {s['strip_width_m']:.2f} m wide)"
    )


def run(args: argparse.Namespace) -> int:
    failed = False
    results: list[dict[str, object]] = []
    for path in args.missions:
        spec, problems = check_mission(path)
        bad = spec is None or (args.strict and bool(problems))
        failed |= bad
        if args.format == "json":
            results.append(_json_result(path, spec, problems, bad))
            continue
        for problem in problems:
            print(problem.format(), file=sys.stderr)
        if spec is not None and not bad:
            print(_summary_line(path, spec))
    if args.format == "json":
        print(json.dumps(results, indent=2))
    return 2 if failed else 0


def _json_result(
    path: Path, spec: MissionSpec | None, problems: list[Problem], bad: bool
) -> dict[str, object]:
    return {
        "file": str(path),
        "ok": not bad,
        "problems": [
            {
                "file": str(p.file) if p.file else None,
                "line": p.line,
                "key": p.key_path,
                "severity": p.severity,
                "message": p.message,
            }
            for p in problems
        ],
        "summary": summary(spec) if spec is not None else None,
    }
