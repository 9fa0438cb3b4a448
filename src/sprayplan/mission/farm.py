"""Field data from the tools farms already use, as one shape: :class:`FarmData`.

Operators draw fields in Google Earth (KML/KMZ), QGIS (shapefile, GeoPackage) or
QGroundControl (``.plan``); :func:`sprayplan.mission.farm_import.read_farm_file` reads
those into :class:`FarmData`, WGS84 longitude/latitude, and
:func:`sprayplan.mission.farm_import.mission_document` turns it into a mission an
operator can edit.

What a shape is, when the file does not say it in a ``kind`` attribute, comes from the
name of its folder or layer, else its own name (:func:`kind_of`), case-insensitively, the
first word that matches: ``field``/``boundary``/``paddock`` (the field), ``obstacle``/``barn``/
``shed``/``tree``/``building``/``pole`` (an obstacle), ``no-spray``/``nospray``/
``no_spray``/``buffer``/``water``/``pond`` (a no-spray zone), ``infected``/``pest``/
``point``/``plant`` (infected points), ``home``/``take-off`` and ``refill`` (points).
A zone's buffer is its ``buffer_m`` attribute (default :data:`DEFAULT_BUFFER_M`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from sprayplan.errors import MissionError

LonLat = tuple[float, float]

#: A no-spray zone's buffer (m) when the file gives none.
DEFAULT_BUFFER_M = 5.0

KINDS = ("field", "obstacle", "no_spray", "infected", "home", "refill")

_WORDS = (
    ("no_spray", r"\bno[-_ ]?spray|\bbuffer|\bwater|\bpond|\briver|\bstream|\bwell\b|\bhive"),
    ("refill", r"\brefill|\bsupply|\btank|\btruck"),
    ("home", r"\bhome|\btake[-_ ]?off|\blaunch"),
    ("field", r"\bfield|\bboundary|\bpaddock|\bparcel|\bplot"),
    ("obstacle", r"\bobstacle|\bbarn|\bshed|\btree|\bbuilding|\bhouse|\bpole|\bmast|\bwire|"
     r"\bexclusion"),
    ("infected", r"\binfect|\bpest|\bplant|\bpoint|\bdisease|\btarget"),
)  # fmt: skip


def kind_of(*names: str | None) -> str | None:
    """The kind (:data:`KINDS`) the first of ``names`` that says one says, or None."""
    for name in names:
        if not name:
            continue
        text = name.strip().lower()
        if text in KINDS or text.rstrip("s") in KINDS:
            return text.rstrip("s")
        for kind, pattern in _WORDS:
            if re.search(pattern, text):
                return kind
    return None


POINT_KINDS = ("infected", "home", "refill")


def kind_for(point: bool, *names: str | None) -> str | None:
    """The kind the first of ``names`` gives that a point (``point``) or a polygon can be:
    a folder named "Field" holding the home point leaves the point to its own name."""
    for name in names:
        kind = kind_of(name)
        if kind is not None and (kind in POINT_KINDS) == point:
            return kind
    return None


@dataclass(frozen=True, slots=True)
class Zone:
    name: str
    ring: list[LonLat]
    buffer_m: float = DEFAULT_BUFFER_M


@dataclass(slots=True)
class FarmData:
    """Everything a farm file gave, in WGS84 (longitude, latitude)."""

    source: Path
    fields: list[tuple[str, list[LonLat]]] = field(default_factory=list)
    obstacles: list[tuple[str, list[LonLat]]] = field(default_factory=list)
    zones: list[Zone] = field(default_factory=list)
    points: list[LonLat] = field(default_factory=list)
    home: LonLat | None = None
    refill: LonLat | None = None
    #: what to do when the file has no field (said in the error)
    field_hint: str = "name one polygon (or its folder or layer) field"

    def add_polygon(self, kind: str | None, name: str, ring: list[LonLat], where: str,
                    buffer_m: float | None = None) -> None:  # fmt: skip
        """A polygon of ``kind``; ``where`` names it in an error (its layer or feature)."""
        if kind == "field":
            self.fields.append((name, ring))
        elif kind == "obstacle":
            self.obstacles.append((name, ring))  # "": unnamed (named on import)
        elif kind == "no_spray":
            buffer = DEFAULT_BUFFER_M if buffer_m is None else buffer_m
            self.zones.append(Zone(name, ring, buffer))
        else:
            raise self.error(
                where,
                f"a polygon named {name!r} that is not a field, obstacle or no-spray zone: "
                "name it (or its folder or layer) field, obstacle or no-spray, or give it a "
                "kind attribute",
            )

    def add_point(self, kind: str | None, name: str, at: LonLat, where: str) -> None:
        if kind == "home":
            self.home = at
        elif kind == "refill":
            self.refill = at
        elif kind in (None, "infected"):
            self.points.append(at)
        else:
            raise self.error(where, f"a point named {name!r} where a {kind} polygon belongs")

    def error(self, where: str, message: str) -> MissionError:
        """The one-line error of this file, at ``where``."""
        return MissionError.one(self.source, where, message)
