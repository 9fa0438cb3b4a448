"""Generated fields through plan and dry run, scored from the simulator's truth.

    .venv/bin/python scripts/campaign.py --seeds 0-39 [--every] [--jobs 2] [--out DIR]

Each seed is one generated mission (sprayplan.testing.fields) flown with the autopilot
and mode it was drawn with, or, with --every, with each autopilot in each mode. Prints a
table (planned, flown, coverage, the least true clearance against the one asked, zone
intrusion, dose share, exit, time) and writes DIR/campaign.json; exits 1 if any case
fails.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table

from sprayplan.files import write_json_atomic
from sprayplan.testing.campaign import (
    SPEEDUP,
    Row,
    campaign_table,
    cases,
    hardest,
    rows_json,
    run_campaign,
    summary,
)


def seed_range(text: str) -> list[int]:
    """``0-39`` or ``3,7,12`` (or both, comma-separated)."""
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=seed_range, default=seed_range("0-39"))
    parser.add_argument("--every", action="store_true", help="each autopilot in each mode")
    parser.add_argument(
        "--in-turn", action="store_true", help="the autopilots and modes in turn, seed by seed"
    )
    parser.add_argument("--small", action="store_true", help="the property test's small fields")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--speedup", type=float, default=SPEEDUP)
    parser.add_argument("--out", type=Path, default=Path("out/campaign"))
    parser.add_argument(
        "--record-hardest",
        type=Path,
        default=None,
        metavar="JSON",
        help="write the three hardest ArduPilot mission-mode cases there (for the SITL tests)",
    )
    args = parser.parse_args(argv)
    chosen = cases(args.seeds, args.every, "small" if args.small else "campaign", args.in_turn)
    console = Console(stderr=True)

    def said(row: Row) -> None:
        verdict = "ok" if row.passed else f"FAIL {row.error}"
        console.print(f"{row.case}: {verdict} ({row.wall_s:.0f} s)", highlight=False)

    rows = run_campaign(chosen, args.out, args.jobs, args.speedup, said)
    text = campaign_table(rows)
    table = Table(title=f"campaign: {len(rows)} cases in {args.out}")
    for name in text[0]:
        table.add_column(name)
    for line in text[1:]:
        table.add_row(*line)
    Console(width=200).print(table)
    figures = summary(rows)
    Console().print(figures)
    write_json_atomic(args.out / "campaign.json", rows_json(rows))
    if args.record_hardest is not None:
        picked = hardest(rows)
        write_json_atomic(
            args.record_hardest,
            {
                "seeds": [r.seed for r in picked],
                "size": "small" if args.small else "campaign",
                "criterion": "passed ArduPilot mission-mode cases with the least true "
                "clearance to spare, then the most corners mended, then the lowest coverage",
                "campaign": f"scripts/campaign.py --seeds {args.seeds[0]}-{args.seeds[-1]}"
                + (" --every" if args.every else "")
                + (" --in-turn" if args.in_turn else "")
                + (" --small" if args.small else ""),
                "cases": [rows_json([r])["cases"][0] for r in picked],
            },
        )
    return 0 if figures["passed"] == figures["cases"] else 1


if __name__ == "__main__":
    sys.exit(main())
