#!/usr/bin/env python3
"""Record what ArduCopter SITL makes of sprayplan's plans, for the simulator to match.

Usage: scripts/sitl_record.py [--out tests/data/sitl_tracking.json] [--runs N]
       [--flights nospray/offboard,demo/offboard,...]

Flies each mission/mode with ``sprayplan fly`` against a wiped ArduCopter SITL
(``SPRAYPLAN_ARDUCOPTER``, at the tests' speed-up) and scores it from the SITL's own
recorder: as-flown coverage, flight time against the plan's, and the true cross-track error
while spraying (distance from the planned trajectory, max and p95), with the exit code,
tracking losses and re-flights. The medians over the runs go to the JSON file;
``tests/commands/test_sim_predicts_sitl.py`` holds the built-in simulator's ArduPilot
flavour (and the plan's prediction) to them. Run it alone on the machine after a change
to the planner or the vehicle code, and commit the file.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "src")]

from tests.sitl.flights import SPEEDUP, fly, planned, scored  # noqa: E402
from tests.sitl.harness import Sitl, binary  # noqa: E402

from sprayplan.files import write_json_atomic  # noqa: E402

FLIGHTS = "nospray/offboard,demo/offboard,nospray/mission,demo/mission"


def one_flight(mission: Path, mode: str) -> dict[str, Any]:
    plan = planned(mission, mode)
    with tempfile.TemporaryDirectory() as tmp, Sitl(plan.spec, 6, SPEEDUP) as sitl:
        flight = fly(sitl, mission, mode, Path(tmp) / "fly")
        result = scored(sitl, plan)
        kinds = flight.kinds()
    return {
        "exit": flight.code,
        "coverage": result["asflown_coverage_ratio"],
        "flight_time_s": result["flight_time_s"],
        "planned_flight_time_s": result["planned_flight_time_s"],
        "spray_cross_track_max_m": result["spray_cross_track_max_m"],
        "spray_cross_track_p95_m": result["spray_cross_track_p95_m"],
        "tracking_losses": kinds.count("tracking_lost"),
        "reflights": kinds.count("refly_done"),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "tests" / "data" / "sitl_tracking.json")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--flights", default=FLIGHTS)
    args = parser.parse_args()
    exe = binary()
    if exe is None:
        print("sitl_record: set SPRAYPLAN_ARDUCOPTER to an ArduCopter SITL binary", file=sys.stderr)
        return 2
    # the flights not re-recorded keep their figures
    flights: dict[str, Any] = (
        json.loads(args.out.read_text())["flights"] if args.out.exists() else {}
    )
    for name in args.flights.split(","):
        mission, mode = name.split("/")
        runs = [one_flight(ROOT / "missions" / f"{mission}.yaml", mode) for _ in range(args.runs)]
        flights[name] = {
            key: round(statistics.median(r[key] for r in runs), 4) for key in runs[0]
        } | {"runs": len(runs)}
        print(name, flights[name], flush=True)
    write_json_atomic(
        args.out,
        {
            "recorded": datetime.date.today().isoformat(),
            "autopilot": "ArduCopter SITL V4.7.0-dev (copter.parm defaults, quad)",
            "speedup": SPEEDUP,
            "flights": dict(sorted(flights.items())),
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
