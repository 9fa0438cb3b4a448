#!/usr/bin/env python3
"""How fast the real-SITL tests may run: the same flight at several ``--speedup``s.

Usage: scripts/sitl_speedup.py [--mission FILE] [--mode offboard|mission]
       [--speedups 1,5,10,20] [--runs N] [--json FILE]

Each run boots a wiped ArduCopter SITL (``SPRAYPLAN_ARDUCOPTER``, as the tests do), flies
``sprayplan fly`` at that speed-up and scores the flight from the SITL's own recorder
(``tests/sitl/harness.py``): exit code, flight time in vehicle seconds, as-flown coverage,
the cross-track error while spraying (distance of the true position from the planned
trajectory, max and
p95), tracking losses and re-flights. A table goes to stdout (medians over the runs, and
each figure's ratio to the 1x run or, without one, to the slowest speed-up measured), and
every run to JSON. Speed-ups at which the figures match the slowest one are safe for
``SPRAYPLAN_SITL_SPEEDUP``; ``tests/sitl/flights.py`` names the one chosen.

A 1x flight of the nospray mission takes about five minutes of wall time: run this alone
on the machine, the SITL's physics keep pace only if the CPU does.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "src"))

from tests.sitl.flights import fly, planned, scored  # noqa: E402
from tests.sitl.harness import Sitl, binary  # noqa: E402

from sprayplan.files import write_json_atomic  # noqa: E402

FIGURES = ("flight_time_s", "coverage", "spray_xtrack_max_m", "spray_xtrack_p95_m", "reflights")


def one_run(mission: Path, mode: str, speedup: float, instance: int) -> dict[str, Any]:
    plan = planned(mission, mode)
    started = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp, Sitl(plan.spec, instance, speedup) as sitl:
        flight = fly(sitl, mission, mode, Path(tmp) / "fly")
        wall_s = time.monotonic() - started
        result = scored(sitl, plan)
        kinds = flight.kinds()
    return {
        "speedup": speedup,
        "exit": flight.code,
        "wall_s": round(wall_s, 1),
        "flight_time_s": round(result["flight_time_s"], 1),
        "planned_flight_time_s": round(result["planned_flight_time_s"], 1),
        "coverage": round(result["asflown_coverage_ratio"], 5),
        "spray_xtrack_max_m": round(result["spray_cross_track_max_m"], 3),
        "spray_xtrack_p95_m": round(result["spray_cross_track_p95_m"], 3),
        "tracking_losses": kinds.count("tracking_lost"),
        "reflights": kinds.count("refly_done"),
        "no_spray_intrusion_m2": round(result["no_spray_intrusion_m2"], 3),
        "spray_on_over_transit_s": round(result["spray_on_over_transit_s"], 2),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mission", type=Path, default=ROOT / "missions" / "nospray.yaml")
    parser.add_argument("--mode", choices=("offboard", "mission"), default="offboard")
    parser.add_argument("--speedups", default="1,5,10,20")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "sitl_speedup.json")
    args = parser.parse_args()
    if binary() is None:
        print("sitl_speedup: set SPRAYPLAN_ARDUCOPTER to the SITL binary", file=sys.stderr)
        return 2
    speedups = sorted(float(s) for s in args.speedups.split(","))
    runs: list[dict[str, Any]] = []
    for k in range(args.runs):  # rounds, so every speed-up sees the same machine
        for s in speedups:
            run = one_run(args.mission, args.mode, s, instance=3)
            print(f"round {k + 1}: {json.dumps(run)}", file=sys.stderr)
            runs.append(run)
    medians = {
        s: {f: statistics.median(r[f] for r in runs if r["speedup"] == s) for f in FIGURES}
        for s in speedups
    }
    base = medians[speedups[0]]
    header = f"{'speedup':>8} {'exit':>5} {'wall s':>7} " + " ".join(f"{f:>20}" for f in FIGURES)
    print(f"{args.mission.name} ({args.mode}), medians of {args.runs} run(s); ratio to "
          f"{speedups[0]:g}x in brackets")  # fmt: skip
    print(header)
    for s in speedups:
        mine = [r for r in runs if r["speedup"] == s]
        cells = []
        for f in FIGURES:
            ratio = medians[s][f] / base[f] if base[f] else float("nan")
            cells.append(f"{medians[s][f]:>11.3f} ({ratio:5.2f})")
        exits = ",".join(str(r["exit"]) for r in mine)
        wall = statistics.median(r["wall_s"] for r in mine)
        print(f"{s:>8g} {exits:>5} {wall:>7.0f} " + " ".join(f"{c:>20}" for c in cells))
    write_json_atomic(args.json, {"mission": str(args.mission), "mode": args.mode, "runs": runs})
    print(f"runs written to {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
