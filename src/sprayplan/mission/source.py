"""Reading YAML and JSON with line numbers, so every problem can say where it is.

A document is composed once into PyYAML's node tree (the C parser when available); the
Python data is constructed from that tree and the tree is kept to answer "which line is
``obstacles[1].polygon[3]`` on?". Duplicate mapping keys, which ``yaml.safe_load`` silently
resolves to the last one, are reported as problems. JSON (GeoJSON) is read with ``json``
and its lines are found the same way, since JSON is YAML flow syntax.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml

KeyPath = tuple[str | int, ...]

_Base: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Loader(_Base):  # type: ignore[valid-type,misc]
    """Safe YAML, with YAML 1.2's exponent numbers: PyYAML's YAML 1.1 rule wants a dot and
    a signed exponent, so ``1e-3`` and ``2.5e4`` were strings ("expected a number")."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def format_path(path: Sequence[str | int]) -> str:
    """``("obstacles", 1, "polygon")`` -> ``obstacles[1].polygon``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


@dataclass
class SourceMap:
    """Maps key paths of a parsed document to 1-based line numbers."""

    root: yaml.Node | None
    duplicates: list[tuple[KeyPath, int, int]] = field(default_factory=list)

    def line_of(self, path: Sequence[str | int]) -> int | None:
        """Line of the deepest node on ``path`` that exists.

        Where that node is the value of a mapping key, the key's line is given (so a
        problem with a whole block, or a key missing inside it, points at ``vehicle:``).
        """
        node = self.root
        if node is None:
            return None
        line = int(node.start_mark.line) + 1
        for part in path:
            found = _child(node, part)
            if found is None:
                break
            key_node, node = found
            line = int((key_node or node).start_mark.line) + 1
        return line

    def key_line(self, path: Sequence[str | int]) -> int | None:
        """Line of an unknown key itself (which the schema walk cannot reach)."""
        return self.line_of(path)


def _child(node: yaml.Node, part: str | int) -> tuple[yaml.Node | None, yaml.Node] | None:
    """(key node or None, value node) of ``part`` under ``node``, if present."""
    if isinstance(node, yaml.MappingNode) and isinstance(part, str):
        found = None
        for key_node, value_node in node.value:
            if isinstance(key_node, yaml.ScalarNode) and key_node.value == part:
                found = (key_node, value_node)  # last wins, as in the constructed data
        return found
    if isinstance(node, yaml.SequenceNode) and isinstance(part, int):
        return (None, node.value[part]) if 0 <= part < len(node.value) else None
    return None


def _find_duplicates(node: yaml.Node, path: KeyPath, out: list[tuple[KeyPath, int, int]]) -> None:
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                continue
            line = int(key_node.start_mark.line) + 1
            if key_node.value in seen:
                out.append(((*path, key_node.value), seen[key_node.value], line))
            seen[key_node.value] = line
            _find_duplicates(value_node, (*path, key_node.value), out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            if isinstance(item, yaml.MappingNode | yaml.SequenceNode):
                if isinstance(item, yaml.SequenceNode) and all(
                    isinstance(v, yaml.ScalarNode) for v in item.value
                ):
                    continue  # a coordinate pair: nothing to find, and there may be 100 000
                _find_duplicates(item, (*path, i), out)


class SourceError(Exception):
    """The text is not well-formed YAML/JSON; ``line`` is where the parser stopped."""

    def __init__(self, message: str, line: int | None, what_to_do: str = "fix the syntax") -> None:
        super().__init__(message)
        self.line = line
        self.what_to_do = what_to_do


#: Mapping and sequence nodes a document may hold (the largest shipped mission has a few
#: thousand; 100 000 infected points inline are 100 000 small sequences).
MAX_NODES = 2_000_000


def load_yaml(text: str) -> tuple[Any, SourceMap]:
    """Parse one YAML document safely (no tags that build objects); keep its line map.

    Anchors and aliases are refused before anything is built: nine nested aliases of nine
    make a kilobyte stand for 10^9 values (a "billion laughs"), and a mission has nothing
    to repeat that a value written out does not say as well."""
    loader = _Loader(text)
    try:
        root = loader.get_single_node()
        if root is not None:
            _refuse_aliases(root)
        data = loader.construct_document(root) if root is not None else None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = int(mark.line) + 1 if mark is not None else None
        raise SourceError(f"{exc.problem or exc.context or 'invalid YAML'}", line) from exc
    except yaml.YAMLError as exc:
        raise SourceError(str(exc).splitlines()[0], None) from exc
    except RecursionError as exc:
        raise SourceError("nested too deep to be a mission", None, "flatten it") from exc
    finally:
        loader.dispose()
    source = SourceMap(root)
    if root is not None:
        _find_duplicates(root, (), source.duplicates)
    return data, source


def _refuse_aliases(root: yaml.Node) -> None:
    """A SourceError at the first node reached twice (an alias to an anchor), or when the
    document holds more than :data:`MAX_NODES` collections."""
    seen: set[int] = set()
    stack = [root]
    while stack:
        node = stack.pop()
        if not isinstance(node, yaml.MappingNode | yaml.SequenceNode):
            continue
        if id(node) in seen:
            raise SourceError(
                "YAML anchors and aliases (&name, *name) are not read in mission files",
                int(node.start_mark.line) + 1,
                "write the value out where it is used",
            )
        seen.add(id(node))
        if len(seen) > MAX_NODES:
            raise SourceError(f"more than {MAX_NODES} lists and mappings", None, "split the field")
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                stack += [key, value]
        else:
            stack += node.value


def json_source_map(text: str) -> SourceMap:
    """Line map of a JSON text (parsed as YAML flow syntax); empty if that fails."""
    try:
        loader = _Loader(text.replace("\t", " "))
        try:
            return SourceMap(loader.get_single_node())
        finally:
            loader.dispose()
    except (yaml.YAMLError, RecursionError):
        return SourceMap(None)
