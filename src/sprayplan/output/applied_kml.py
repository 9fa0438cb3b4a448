"""``applied.kml``: the as-applied record's sprayed area for Google Earth (KML 2.2).

The same runs as ``applied.geojson`` (:mod:`sprayplan.output.applied_files`), a
Placemark each with its polygon (the GeoJSON's rings, outer and holes) and its figures
as ExtendedData, so Google Earth, QGIS or a farm-management tool shows what was sprayed
where. Written with the standard library's ElementTree: KML is a small XML vocabulary.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

KML_NS = "http://www.opengis.net/kml/2.2"


def applied_kml(document: dict[str, Any]) -> str:
    """The KML text of an ``applied.geojson`` document."""
    ET.register_namespace("", KML_NS)
    kml = ET.Element(f"{{{KML_NS}}}kml")
    doc = ET.SubElement(kml, f"{{{KML_NS}}}Document")
    record = document.get("record", {})
    _text(doc, "name", f"{record.get('mission', 'sprayplan')}: sprayed area")
    style = ET.SubElement(doc, f"{{{KML_NS}}}Style", id="sprayed")
    poly_style = ET.SubElement(style, f"{{{KML_NS}}}PolyStyle")
    _text(poly_style, "color", "7f00a000")  # aabbggrr: half-transparent green
    for feature in document["features"]:
        props = feature["properties"]
        mark = ET.SubElement(doc, f"{{{KML_NS}}}Placemark")
        _text(mark, "name", f"run {props['run']} (leg {props['leg']})")
        _text(mark, "styleUrl", "#sprayed")
        data = ET.SubElement(mark, f"{{{KML_NS}}}ExtendedData")
        for key, value in props.items():
            if value is not None:
                item = ET.SubElement(data, f"{{{KML_NS}}}Data", name=key)
                _text(item, "value", str(value))
        geometry = feature["geometry"]
        polygons = (
            [geometry["coordinates"]] if geometry["type"] == "Polygon" else geometry["coordinates"]
        )
        parent = mark if len(polygons) == 1 else ET.SubElement(mark, f"{{{KML_NS}}}MultiGeometry")
        for rings in polygons:
            polygon = ET.SubElement(parent, f"{{{KML_NS}}}Polygon")
            for k, ring in enumerate(rings):
                side = "outerBoundaryIs" if k == 0 else "innerBoundaryIs"
                boundary = ET.SubElement(polygon, f"{{{KML_NS}}}{side}")
                linear = ET.SubElement(boundary, f"{{{KML_NS}}}LinearRing")
                _text(linear, "coordinates", " ".join(f"{lon},{lat},0" for lon, lat in ring))
    ET.indent(kml)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(kml, encoding="unicode") + "\n"


def _text(parent: ET.Element, tag: str, text: str) -> None:
    ET.SubElement(parent, f"{{{KML_NS}}}{tag}").text = text
