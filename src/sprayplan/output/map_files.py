"""map.html of a folder sprayplan wrote: a plan folder (``plan``), a dry-run or ``fly``
folder (the plan and its flights' logs), or one flight's log folder (its plan is the
folder above it).

Read from the files alone (``plan.json``, ``plan.geojson``, each flight's
``telemetry.csv`` and ``applied.geojson``, a dry run's ``asflown.geojson``), so
``sprayplan view`` neither re-plans nor needs the mission file; a folder that is none of
these is a one-line error naming it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sprayplan.errors import MissionError
from sprayplan.geometry.frame import LocalFrame
from sprayplan.output.map_layers import flight_layers, plan_layers, truth_layers
from sprayplan.output.map_page import map_html

#: What a folder to view must hold, and what to give instead.
WHAT_TO_GIVE = "give a folder written by sprayplan plan, dry-run or fly (or one flight's log)"


def flight_folders(folder: Path) -> list[Path]:
    """The flight log folders in ``folder``, in flying order (flight, flight-2, ...)."""
    found = [
        f
        for f in folder.glob("flight*")
        if re.fullmatch(r"flight(-\d+)?", f.name) and (f / "events.json").is_file()
    ]  # as sprayplan.vehicle.log.log_folder names them (a "flight-old" is someone else's)
    return sorted(found, key=lambda f: int(f.name.partition("-")[2] or 1))


def folder_map(folder: Path, tiles_url: str | None = None, attribution: str = "") -> str:
    """The map page of ``folder`` (see the module docstring)."""
    flights = flight_folders(folder)
    plan_dir = folder
    if (folder / "events.json").is_file():  # one flight's log: the plan is beside it
        plan_dir, flights = folder.parent, [folder]
    plan = _json(plan_dir / "plan.json", folder)
    geojson = _json(plan_dir / "plan.geojson", folder)
    truth_file = plan_dir / "asflown.geojson"  # a dry run's (of the flights it flew)
    with_truth = flights and plan_dir == folder and truth_file.is_file()
    truth = _json(truth_file, folder) if with_truth else None
    try:
        mission = plan["mission"]
        origin = mission["origin"]
        frame = LocalFrame(origin["lat_deg"], origin["lon_deg"], origin["alt_amsl_m"])
        figures = PlanFigures(
            str(mission["name"]),
            float(plan["parameters"]["spray_radius_m"]),
            len(plan["pieces"]),
            float(plan["trajectory"]["duration_s"]),
            len(plan.get("sorties") or []),
        )
        return map_page(geojson, frame, figures, flights, truth, tiles_url, attribution)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise MissionError.one(
            plan_dir / "plan.json", "view", f"not a plan sprayplan can read ({exc}); {WHAT_TO_GIVE}"
        ) from exc


@dataclass(frozen=True, slots=True)
class PlanFigures:
    """What the page says of its plan (plan.json's, or the plan's own when just planned)."""

    name: str
    spray_radius_m: float
    pieces: int
    flight_s: float
    sorties: int


def map_page(
    geojson: dict[str, Any],
    frame: LocalFrame,
    figures: PlanFigures,
    flights: Sequence[Path] = (),
    truth: dict[str, Any] | None = None,
    tiles_url: str | None = None,
    attribution: str = "",
) -> str:
    """The page of a plan (its plan.geojson), the flights logged in ``flights`` and a dry
    run's ``truth`` (its asflown.geojson)."""
    layers = plan_layers(geojson, frame, figures.spray_radius_m) + flight_layers(flights, frame)
    if truth is not None:
        layers += truth_layers(truth)
    subtitle = (
        f"{figures.pieces} pieces, planned flight {figures.flight_s:.0f} s"
        + (f" in {figures.sorties} sorties" if figures.sorties else "")
        + (f"; {len(flights)} flight(s) logged" if flights else "; plan")
    )
    return map_html(figures.name, subtitle, layers, tiles_url, attribution)


def _json(path: Path, folder: Path) -> Any:
    if not path.is_file():
        raise MissionError.one(folder, "view", f"no {path.name} in {path.parent}; {WHAT_TO_GIVE}")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MissionError.one(path, "view", f"not readable JSON ({exc}); {WHAT_TO_GIVE}") from exc
