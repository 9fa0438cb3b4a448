"""Atomic writes: a failed write leaves the old file whole and no temporary behind."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sprayplan.files import atomic_open, write_json_atomic, write_text_atomic


def test_failed_write_keeps_old_file(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    write_text_atomic(target, "old\n")
    with pytest.raises(RuntimeError), atomic_open(target) as handle:
        handle.write("half of the new")
        raise RuntimeError("disk pulled")
    assert target.read_text() == "old\n"
    assert list(tmp_path.iterdir()) == [target]


def test_json_is_stable_and_lf(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "r.json"
    write_json_atomic(target, {"b": 1, "a": [1.5, 2]})
    raw = target.read_bytes()
    assert b"\r\n" not in raw and raw.endswith(b"\n")
    assert raw.index(b'"a"') < raw.index(b'"b"')
    assert json.loads(raw) == {"a": [1.5, 2], "b": 1}
    with pytest.raises(ValueError):
        write_json_atomic(target, {"x": float("nan")})
    assert json.loads(target.read_bytes()) == {"a": [1.5, 2], "b": 1}
