"""Load and validate a mission file into a :class:`MissionSpec`.

Checks run in two passes. The first is the YAML itself (syntax, duplicate keys) and the
schema (types, ranges, unknown keys, via pydantic). The second is geometry and cross-key
rules in local metres, section by section (:mod:`sprayplan.mission.build`, with the
polygon checks in :mod:`sprayplan.mission.polygons`).
"""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from sprayplan.errors import MissionError, Problem
from sprayplan.geometry.frame import LocalFrame
from sprayplan.mission.build import Document, build_spec
from sprayplan.mission.diagnostics import Diagnostics, read_input, report_validation_error
from sprayplan.mission.model import MissionSpec
from sprayplan.mission.schema import MissionDocument
from sprayplan.mission.source import SourceError, load_yaml


def load_mission(path: Path | str) -> MissionSpec:
    """Read, validate and convert a mission file.

    Parameters
    ----------
    path
        The mission YAML; side files it names (CSV, GeoJSON) are read relative to it.

    Returns
    -------
    MissionSpec
        The mission in local ENU metres, with its warnings (``spec.warnings``).

    Raises
    ------
    MissionError
        On any error; its ``problems`` say file, line, key path, what is wrong and what
        to do, all of them at once.
    """
    spec, problems = check_mission(path)
    if spec is None:
        raise MissionError(problems)
    return spec


def check_mission(path: Path | str) -> tuple[MissionSpec | None, list[Problem]]:
    """Validate a mission file without raising.

    Returns
    -------
    tuple[MissionSpec | None, list[Problem]]
        The spec (None if there is any error) and every problem found, warnings included,
        in the order found.
    """
    diag = Diagnostics()
    path = Path(path)
    spec = _check(path, diag)
    errors = diag.errors
    if errors:
        return None, diag.problems
    assert spec is not None
    return spec, diag.problems


def _check(path: Path, diag: Diagnostics) -> MissionSpec | None:
    text = read_input(diag, path, None, "mission YAML")
    if text is None:
        return None
    try:
        data, source = load_yaml(text)
    except SourceError as exc:
        diag.add(path, None, (), f"not valid YAML: {exc}; {exc.what_to_do}", line=exc.line)
        return None
    for key_path, first, again in source.duplicates:
        diag.add(
            path,
            source,
            key_path,
            f"key appears twice (lines {first} and {again}); keep one",
            line=again,
        )
    if not isinstance(data, dict):
        diag.add(path, source, (), "expected a mapping of mission keys (name:, origin:, ...)")
        return None
    try:
        doc = MissionDocument.model_validate(data)
    except ValidationError as exc:
        report_validation_error(exc, MissionDocument, diag, path, source)
        return None
    origin = doc.origin
    frame = LocalFrame(origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    return build_spec(Document(path, source, doc, frame), diag)
