"""Collecting problems while reading a mission, and wording pydantic's errors for operators.

pydantic says "Input should be greater than 0"; an operator needs "must be greater than 0,
got -1.5" on the right line, and for a misspelt key "did you mean 'spray_radius_m'?".
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from sprayplan.errors import Problem, Severity
from sprayplan.files import InputFileError, read_text
from sprayplan.mission.source import KeyPath, SourceMap, format_path


class Diagnostics:
    """Problems found so far, in the order found."""

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    def add(
        self,
        file: Path | None,
        source: SourceMap | None,
        path: Sequence[str | int],
        message: str,
        severity: Severity = "error",
        *,
        at_key: bool = False,
        line: int | None = None,
    ) -> None:
        """Record one problem; its line comes from ``source`` unless given."""
        if line is None and source is not None:
            line = source.key_line(path) if at_key else source.line_of(path)
        self.problems.append(Problem(file, line, format_path(path), message, severity))

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    @property
    def warnings(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "warning"]


@dataclasses.dataclass(frozen=True, slots=True)
class NamedBy:
    """Where a mission names another input file: its own file, line map and key."""

    mission: Path
    source: SourceMap | None
    key: KeyPath


def read_input(diag: Diagnostics, path: Path, named_by: NamedBy | None, kind: str) -> str | None:
    """The UTF-8 text of an input file, or None with the reason recorded; for a file the
    mission names, at the mission's key that names it (what an operator edits)."""
    try:
        return read_text(path, kind)
    except InputFileError as exc:
        why = str(exc)
        if named_by is None:
            diag.add(path, None, (), f"{why}; check the path" if why == "file not found" else why)
        else:
            if why == "file not found":
                why = "file not found; check the path (relative to the mission file)"
            diag.add(named_by.mission, named_by.source, named_by.key, f"{path}: {why}")
    return None


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "nothing (null)"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _unwrap(tp: Any) -> Any:
    """Strip Annotated, Optional and list[...] down to the class whose keys a mapping has."""
    while True:
        origin = typing.get_origin(tp)
        if origin is typing.Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp
            tp = args[0]
        elif origin is list:
            tp = typing.get_args(tp)[0]
        else:
            return tp


def _field_types(cls: Any) -> dict[str, Any]:
    if isinstance(cls, type) and issubclass(cls, BaseModel):
        return {name: f.annotation for name, f in cls.model_fields.items()}
    if dataclasses.is_dataclass(cls):
        hints = typing.get_type_hints(cls, include_extras=True)
        return {f.name: hints[f.name] for f in dataclasses.fields(cls)}
    return {}


def allowed_keys(model: type[BaseModel], parent: KeyPath) -> list[str]:
    """The keys the schema allows in the mapping at ``parent``."""
    cls: Any = model
    for part in parent:
        if isinstance(part, int):
            continue
        cls = _unwrap(_field_types(cls).get(part))
    return list(_field_types(cls))


def _message(err: Any, model: type[BaseModel], loc: KeyPath) -> str:
    kind = err["type"]
    ctx = err.get("ctx") or {}
    got = _show(err.get("input"))
    if kind == "missing":
        return "required key is missing; add it (see the mission file reference in README.md)"
    if kind == "invalid_key":
        allowed = allowed_keys(model, loc[:-1])
        return f"a key is a name, not {got}; use one of: {', '.join(allowed)}"
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        allowed = allowed_keys(model, loc[:-1])
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1, cutoff=0.6)
        if close:
            return f"unknown key; did you mean '{close[0]}'?"
        return f"unknown key; remove it or use one of: {', '.join(allowed)}"
    if kind in ("float_type", "float_parsing", "int_type", "int_parsing"):
        return f"expected a number, got {got}; write a plain number such as 2.5"
    if kind == "int_from_float":
        return f"expected a whole number, got {got}; write e.g. 1"
    if kind == "finite_number":
        return f"must be a finite number, got {got}; write a real value"
    if kind == "string_type":
        return f"expected text, got {got}; quote it if needed"
    if kind in ("dict_type", "model_type", "dataclass_type", "model_attributes_type"):
        return f"expected a mapping of keys, got {got}; write key: value lines under it"
    if kind == "list_type":
        return f"expected a list, got {got}; write [..., ...] or '- ' items"
    if kind == "literal_error":
        expected = str(ctx.get("expected"))
        choices = [c.strip(" '") for c in expected.replace(" or ", ", ").split(",")]
        close = difflib.get_close_matches(str(err.get("input")), choices, n=1, cutoff=0.6)
        hint = f"did you mean '{close[0]}'?" if close else "write one of them"
        return f"must be one of {expected}, got {got}; {hint}"
    bounds = {
        "greater_than": ("greater than", "gt"),
        "greater_than_equal": ("at least", "ge"),
        "less_than": ("less than", "lt"),
        "less_than_equal": ("at most", "le"),
    }
    if kind in bounds:
        words, key = bounds[kind]
        bound = ctx.get(key)
        shown = f"{bound:g}" if isinstance(bound, int | float) else str(bound)
        return f"must be {words} {shown}, got {got}; correct the value"
    if kind in ("too_short", "too_long"):
        is_point = ctx.get("max_length") == 2 or ctx.get("min_length") == 2
        if is_point and isinstance(err.get("input"), list):
            return f"a point is [x, y] (2 numbers), got {got}; fix this point"
        if kind == "too_short" and ctx.get("min_length") == 3:
            return f"a polygon needs at least 3 points, got {got}; add points"
        if kind == "too_short" and ctx.get("min_length") == 1:
            return "must not be empty; write a value"
        length = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        return f"length must be {'at least' if kind == 'too_short' else 'at most'} {length}"
    if kind == "value_error":
        text = str(err.get("msg", ""))
        return text.removeprefix("Value error, ")
    return f"{err.get('msg', 'invalid value')}, got {got}"


def report_validation_error(
    exc: ValidationError,
    model: type[BaseModel],
    diagnostics: Diagnostics,
    file: Path | None,
    source: SourceMap | None,
) -> None:
    """Turn each of pydantic's errors into one located :class:`Problem`."""
    seen: set[KeyPath] = set()
    for err in exc.errors():
        loc: KeyPath = tuple(err["loc"])
        if loc in seen:
            continue
        seen.add(loc)
        unknown = err["type"] in ("extra_forbidden", "unexpected_keyword_argument", "invalid_key")
        if err["type"] == "invalid_key":  # the key itself: a name in the path, not an index
            loc = (*loc[:-1], str(loc[-1]))
        diagnostics.add(file, source, loc, _message(err, model, loc), at_key=unknown)
