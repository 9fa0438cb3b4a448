"""GeoJSON field input: kinds, holes, buffers and located errors."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from sprayplan.mission import check_mission, load_mission

Writer = Callable[[str, str], Path]

MISSION = """\
name: gj
origin: {lat_deg: 48.8566, lon_deg: 2.0522}
coordinates: geodetic
field_geojson: f.geojson
vehicle: {spray_radius_m: 3.0}
home: [2.0525, 48.8568]
infected_points: [[2.0530, 48.8570], [2.0531, 48.8571]]
"""

FIELD = [
    [2.0522, 48.8566],
    [2.0546, 48.8565],
    [2.0549, 48.8576],
    [2.0524, 48.8578],
    [2.0522, 48.8566],
]
HOLE = [[2.0535, 48.8572], [2.0538, 48.8572], [2.0538, 48.8574], [2.0535, 48.8572]]
POND = [[2.0540, 48.8567], [2.0543, 48.8567], [2.0543, 48.8569], [2.0540, 48.8567]]


def feature(kind: object, rings: list[list[list[float]]], **props: object) -> dict[str, object]:
    return {
        "type": "Feature",
        "properties": {"kind": kind, **props},
        "geometry": {"type": "Polygon", "coordinates": rings},
    }


def collection(*features: dict[str, object]) -> str:
    return json.dumps({"type": "FeatureCollection", "features": list(features)}, indent=1)


def test_field_with_hole_and_no_spray(write_file: Writer) -> None:
    write_file(
        "f.geojson",
        collection(
            feature("field", [FIELD, HOLE]), feature("no_spray", [POND], buffer_m=5.0, name="pond")
        ),
    )
    spec = load_mission(write_file("m.yaml", MISSION))
    assert [a.name for a in spec.obstacles] == ["field hole 1"]
    assert not spec.field.interiors
    (pond,) = spec.no_spray_zones
    assert pond.name == "pond" and pond.buffer_m == 5.0
    assert 100 < pond.polygon.area < 1000


def test_unknown_kind_is_located(write_file: Writer) -> None:
    text = collection(feature("field", [FIELD]), feature("obstacel", [POND]))
    path = write_file("f.geojson", text)
    spec, problems = check_mission(write_file("m.yaml", MISSION))
    assert spec is None
    (problem,) = problems
    assert problem.file == path
    assert problem.key_path == "features[1].properties.kind"
    lines = text.splitlines()
    assert '"obstacel"' in lines[problem.line - 1] if problem.line else False


def test_a_file_without_a_field_says_how_to_mark_one(write_file: Writer) -> None:
    write_file("f.geojson", collection(feature("obstacle", [POND])))
    spec, problems = check_mission(write_file("m.yaml", MISSION))
    assert spec is None
    (problem,) = problems
    assert problem.key_path == "features" and problem.line == 3
    assert problem.message == (
        'no feature is the field; give the field\'s polygon the property "kind": "field"'
    )


def test_a_second_field_and_a_field_of_several_parts_are_located(write_file: Writer) -> None:
    write_file("f.geojson", collection(feature("field", [FIELD]), feature("field", [POND])))
    _, problems = check_mission(write_file("m.yaml", MISSION))
    (second,) = problems
    assert second.key_path == "features[1].properties.kind"
    assert "second feature of kind 'field' (the first is features[0])" in second.message
    multi = feature("field", [FIELD])
    multi["geometry"] = {"type": "MultiPolygon", "coordinates": [[FIELD], [POND]]}
    write_file("f.geojson", collection(multi))
    _, problems = check_mission(write_file("m.yaml", MISSION))
    (parts,) = problems
    assert parts.key_path == "features[0].geometry.type"
    assert "MultiPolygon of 2 parts; a mission flies one field" in parts.message


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("{not json", "not valid JSON"),
        ('{"type": "Feature"}', "FeatureCollection"),
        (
            collection(feature("field", [[[1, 2], [3]]])),
            "features[0].geometry.coordinates[0][1]: expected a [lon, lat] position of "
            "numbers, got [3]; fix the position",
        ),
        (
            collection({"type": "Feature", "properties": {"kind": "field"}, "geometry": None}),
            "features[0].geometry: expected a geometry object; draw the feature as a polygon",
        ),
        (
            collection(feature("field", [FIELD]) | {"geometry": {"type": "Point"}}),
            "features[0].geometry.type: expected a Polygon or MultiPolygon, got 'Point'; draw",
        ),
        (
            collection(feature("field", [FIELD]), feature("no_spray", [POND], buffer_m=-1)),
            "features[1].properties.buffer_m: must be a number >= 0, got -1; give the buffer",
        ),
    ],
)
def test_bad_geojson(write_file: Writer, text: str, fragment: str) -> None:
    path = write_file("f.geojson", text)
    spec, problems = check_mission(write_file("m.yaml", MISSION))
    assert spec is None
    (problem,) = problems
    assert problem.file == path and (problem.line is not None or "not valid JSON" in fragment)
    assert fragment in problem.format(), problem.format()
