"""``sprayplan view DIR``: the plan, or the plan and its flights, on one map page that works
offline (:mod:`sprayplan.output.map_files`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from sprayplan.files import write_text_atomic
from sprayplan.output.map_files import folder_map


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=Path, metavar="DIR", help="PLANDIR or FLIGHTDIR")
    parser.add_argument(
        "--out", type=Path, default=None, metavar="FILE", help="default DIR/map.html"
    )
    parser.add_argument(
        "--tiles",
        default=None,
        metavar="URL",
        help="a basemap's tile URL ({z}/{x}/{y}), e.g. a satellite layer when online; "
        "none by default (the page fetches nothing)",
    )
    parser.add_argument(
        "--attribution", default="", help="the basemap's attribution, shown on the map"
    )


def run(args: argparse.Namespace) -> int:
    page = folder_map(args.folder, args.tiles, args.attribution)
    out: Path = args.out or args.folder / "map.html"
    write_text_atomic(out, page)
    print(f"map page written to {out} ({len(page.encode()) / 1e6:.1f} MB)")
    return 0
