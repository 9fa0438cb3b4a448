"""``applied.html``: the as-applied record on one printable page, the farm's record of use.

The map (the field, obstacles, no-spray zones with their buffers, and the sprayed
footprint run by run, as ``applied.geojson`` holds it) above what an inspector reads: the
mission, product and batch, operator and vehicle, when (local time and UTC), the liquid,
the area and the mean dose, whether the no-spray zones were kept clear, and a row per
spray run. It prints on one A4 page (the map 120 mm high, the layer control hidden); like
the map page (:mod:`sprayplan.output.map_page`) it needs no network.
"""

from __future__ import annotations

import html
from typing import Any

from sprayplan.mission.model import MissionSpec
from sprayplan.output.geojson import area_features
from sprayplan.output.map_layers import APPLIED_STYLE, area_layers
from sprayplan.output.map_page import MapLayer, map_html

#: The per-run columns of the table: (property, heading).
COLUMNS = (
    ("run", "run"),
    ("sortie", "sortie"),
    ("leg", "spray leg"),
    ("started_local", "started (local)"),
    ("liquid_l", "liquid (L)"),
    ("dose_l_ha", "dose (L/ha)"),
    ("area_m2", "area (m²)"),
    ("wind_m_s", "wind (m/s)"),
    ("wind_from_deg", "from (deg)"),
)


def applied_html(document: dict[str, Any], spec: MissionSpec, flight: str) -> str:
    """The page of the record ``document`` (applied.geojson's) of ``flight``."""
    areas = area_layers(
        area_features(spec), ("Field", "Obstacles", "No-spray buffers", "No-spray zones")
    )
    sprayed = MapLayer(
        "Sprayed", document["features"], APPLIED_STYLE, tuple(k for k, _ in COLUMNS), fit=True
    )
    layers = [*areas, sprayed]
    record = document["record"]
    runs = [f["properties"] for f in document["features"]]
    title = f"Record of application: {record['mission']}"
    subtitle = f"{flight}: {len(runs)} spray runs" + (
        f" from {runs[0]['started_local']}" if runs else ""
    )
    return map_html(title, subtitle, layers, below_html=_below(record, runs, title))


def _below(record: dict[str, Any], runs: list[dict[str, Any]], title: str) -> str:
    esc = html.escape
    area_ha = float(record["area_m2"]) / 10_000.0
    liquid = record.get("liquid_l")
    # the runs' doses are over their 2R strips (as spray.rate_l_ha); their mean, by liquid
    strips_ha = sum(r["liquid_l"] / r["dose_l_ha"] for r in runs if r.get("dose_l_ha"))
    dose = (
        f"{liquid / strips_ha:.1f} L/ha over the strips sprayed" if liquid and strips_ha else None
    )
    intrusion = float(record.get("no_spray_intrusion_m2") or 0.0)
    kept = "kept clear" if intrusion == 0.0 else f"{intrusion:.1f} m² of spray reached a buffer"
    names = record.get("no_spray_zones") or []
    zones = f"{', '.join(names)}: {kept}" if names else "none in the mission"
    facts = (
        ("product", record.get("product")),
        ("batch", record.get("batch")),
        ("operator", record.get("operator")),
        ("vehicle", record.get("vehicle")),
        ("started", runs[0]["started_local"] if runs else None),
        ("ended (UTC)", runs[-1]["ended_utc"] if runs else None),
        ("liquid", f"{liquid:.3f} L" if liquid is not None else None),
        ("area sprayed", f"{area_ha:.4f} ha ({record['area_m2']:.0f} m²)"),
        ("mean dose", dose),
        ("no-spray zones", zones),
        ("wind (autopilot)", _wind_text(record.get("wind"))),
        ("plan", record.get("plan_sha256")),
    )
    rows = "".join(
        f"<tr><th>{esc(k)}</th><td>{esc(str(v)) if v is not None else '(not set)'}</td></tr>"
        for k, v in facts
    )
    head = "".join(f"<th>{esc(h)}</th>" for _, h in COLUMNS)
    body = "".join(
        "<tr>"
        + "".join(
            f'<td class="n">{esc(str(r.get(k) if r.get(k) is not None else ""))}</td>'
            for k, _ in COLUMNS
        )
        + "</tr>"
        for r in runs
    )
    return (
        f"<h1>{esc(title)}</h1><table>{rows}</table>"
        f'<table class="sp-runs"><tr>{head}</tr>{body}</table>'
    )


def _wind_text(wind: dict[str, Any] | None) -> str:
    if not wind:
        return "not reported by the autopilot"
    return (
        f"{wind['wind_m_s']:.1f} m/s from {wind['wind_from_deg']:.0f}° (mean of "
        f"{wind['samples']} reports), at most {wind['max_m_s']:.1f} m/s"
    )
