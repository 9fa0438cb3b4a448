"""Whatever a mission file, its CSV or its GeoJSON holds, the loader answers with problems
(each one line, located, saying what to do), never with an exception."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sprayplan.errors import Problem
from sprayplan.mission import check_mission
from tests.mission.test_load import BASE

SETTINGS = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
)
json_values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=12), inner, max_size=5)
    ),
    max_leaves=30,
)
BASE_DATA: dict[str, Any] = yaml.safe_load(BASE)
KEYS = [*sorted(BASE_DATA), "field_geojson", "infected_points_csv", "no_spray_zones", "spray"]


def assert_answered(path: Path) -> list[Problem]:
    """check_mission returns; every problem is one line that names where it is."""
    spec, problems = check_mission(path)
    for problem in problems:
        text = problem.format()
        assert "\n" not in text and "\r" not in text, text
        assert problem.message, text
    if spec is None:
        assert any(p.severity == "error" for p in problems)
    return problems


@SETTINGS
@given(text=st.text(max_size=400))
def test_any_text_as_a_mission(text: str, tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(text, encoding="utf-8")
    assert_answered(path)


@SETTINGS
@given(data=json_values)
def test_any_yaml_document_as_a_mission(data: Any, tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    assert_answered(path)


@SETTINGS
@given(key=st.sampled_from(KEYS), value=json_values)
def test_any_value_under_any_key_of_a_good_mission(key: str, value: Any, tmp_path: Path) -> None:
    data = dict(BASE_DATA)
    data[key] = value
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    assert_answered(path)


@SETTINGS
@given(
    section=st.sampled_from(["vehicle", "planning", "origin"]),
    key=st.text(max_size=20),
    value=json_values,
)
def test_any_key_in_a_section(section: str, key: str, value: Any, tmp_path: Path) -> None:
    data = json.loads(json.dumps(BASE_DATA))
    data[section] = {**data[section], key: value}
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    assert_answered(path)


def mission_with(tmp_path: Path, **side: str) -> Path:
    data = {k: v for k, v in BASE_DATA.items() if k not in ("field", "infected_points")}
    data.setdefault("field", BASE_DATA["field"])
    data.setdefault("infected_points", BASE_DATA["infected_points"])
    for key, name in side.items():
        data.pop(key.removesuffix("_csv").removesuffix("_geojson"), None)
        data[key] = name
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@SETTINGS
@given(body=st.binary(max_size=300))
def test_any_bytes_as_the_points_csv(body: bytes, tmp_path: Path) -> None:
    (tmp_path / "pests.csv").write_bytes(body)
    assert_answered(mission_with(tmp_path, infected_points_csv="pests.csv"))


@SETTINGS
@given(data=json_values)
def test_any_json_as_the_field_geojson(data: Any, tmp_path: Path) -> None:
    (tmp_path / "f.geojson").write_text(json.dumps(data))
    assert_answered(mission_with(tmp_path, field_geojson="f.geojson"))


feature = st.fixed_dictionaries(
    {
        "type": st.sampled_from(["Feature", "feature", 3]),
        "properties": st.one_of(
            st.none(),
            st.fixed_dictionaries(
                {"kind": st.sampled_from(["field", "obstacle", "no_spray", "pond", 1])},
                optional={"buffer_m": scalars, "name": scalars},
            ),
        ),
        "geometry": st.one_of(
            json_values,
            st.fixed_dictionaries(
                {
                    "type": st.sampled_from(["Polygon", "MultiPolygon", "Point"]),
                    "coordinates": json_values,
                }
            ),
        ),
    }
)


@SETTINGS
@given(features=st.lists(feature, max_size=4))
def test_any_features_in_the_field_geojson(features: list[Any], tmp_path: Path) -> None:
    text = json.dumps({"type": "FeatureCollection", "features": features})
    (tmp_path / "f.geojson").write_text(text)
    assert_answered(mission_with(tmp_path, field_geojson="f.geojson"))
