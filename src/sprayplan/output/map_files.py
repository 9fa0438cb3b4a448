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
    found = [f for f in folder.glob("flight*") if (f / "events.json").is_file()]
    return sorted(found, key=lambda f: int(f.name.partition("-")[2] or 1))


def folder_map(folder: Path, tiles_url: str | None = None, attribution: str = "") -> str:
    """The map page of ``folder`` (see the module docstring)."""
    flights = flight_folders(folder)
    plan_dir = folder
    if (folder / "events.json").is_file():  # one flight's log: the plan is beside it
        plan_dir, flights = folder.parent, [folder]
    plan = _json(plan_dir / "plan.json", folder)
    geojson = _json(plan_dir / "plan.geojson", folder)
    try:
        mission = plan["mission"]
        origin = mission["origin"]
        frame = LocalFrame(origin["lat_deg"], origin["lon_deg"], origin["alt_amsl_m"])
        radius = float(plan["parameters"]["spray_radius_m"])
        layers = plan_layers(geojson, frame, radius) + flight_layers(flights, frame)
        truth = plan_dir / "asflown.geojson"  # a dry run's (of the flights it flew)
        if flights and truth.is_file() and plan_dir == folder:
            layers += truth_layers(_json(truth, folder))
        title = str(mission["name"])
        sorties = len(plan.get("sorties") or [])
        subtitle = (
            f"{len(plan['pieces'])} pieces, planned flight {plan['trajectory']['duration_s']:.0f} s"
            + (f" in {sorties} sorties" if sorties else "")
            + (f"; {len(flights)} flight(s) logged" if flights else "; plan")
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise MissionError.one(
            plan_dir / "plan.json", "view", f"not a plan sprayplan can read ({exc}); {WHAT_TO_GIVE}"
        ) from exc
    return map_html(title, subtitle, layers, tiles_url, attribution)


def _json(path: Path, folder: Path) -> Any:
    if not path.is_file():
        raise MissionError.one(folder, "view", f"no {path.name} in {path.parent}; {WHAT_TO_GIVE}")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MissionError.one(path, "view", f"not readable JSON ({exc}); {WHAT_TO_GIVE}") from exc
