"""Atomic writes: a failed write leaves the old file (or folder) whole and no temporary behind."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sprayplan.files import (
    atomic_open,
    folder_swapped_in,
    write_json_atomic,
    write_text_atomic,
)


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


def test_a_folder_is_replaced_whole_or_not_at_all(tmp_path: Path) -> None:
    target = tmp_path / "plan"
    with folder_swapped_in(target) as fresh:
        write_text_atomic(fresh / "plan.json", "one\n")
        write_text_atomic(fresh / "mission.plan", "one\n")
    (target / "notes.txt").write_text("the operator's\n")
    with pytest.raises(RuntimeError), folder_swapped_in(target) as fresh:
        write_text_atomic(fresh / "plan.json", "two\n")
        raise RuntimeError("killed between two files")
    assert (target / "plan.json").read_text() == (target / "mission.plan").read_text() == "one\n"
    with folder_swapped_in(target) as fresh:
        write_text_atomic(fresh / "plan.json", "three\n")
        write_text_atomic(fresh / "mission.plan", "three\n")
    assert (target / "plan.json").read_text() == (target / "mission.plan").read_text() == "three\n"
    assert (target / "notes.txt").read_text() == "the operator's\n"  # not ours: kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan"]  # nothing left behind


def test_a_folder_of_other_things_is_never_swapped_away(tmp_path: Path) -> None:
    """``plan --out`` at a dry run's folder, or at the working directory: its plan files
    are written one by one, and nothing else there moves."""
    from sprayplan import load_mission, plan_mission, write_plan
    from tests.conftest import MISSIONS

    plan = plan_mission(load_mission(MISSIONS / "nospray.yaml"))
    busy = tmp_path / "busy"
    (busy / "flight").mkdir(parents=True)
    (busy / "flight" / "events.json").write_text("[]\n")
    write_plan(plan, busy, plot=False)
    assert (busy / "plan.json").is_file() and (busy / "flight" / "events.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["busy"]
