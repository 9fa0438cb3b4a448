"""README.md stays true: the generated mission reference and the two-command quick start."""

from __future__ import annotations

import re

from sprayplan.mission.reference import BEGIN, END, schema_reference
from tests.conftest import REPO


def test_mission_reference_is_current() -> None:
    text = (REPO / "README.md").read_text()
    inside = text.split(BEGIN, 1)[1].split(END, 1)[0]
    assert inside.strip() == schema_reference().strip(), "run scripts/update-readme"


def test_quick_start_is_exactly_two_commands() -> None:
    text = (REPO / "README.md").read_text()
    block = re.search(r"## Quick start\n.*?```(?:sh|bash)?\n(.*?)```", text, re.S)
    assert block is not None
    commands = [line for line in block.group(1).splitlines() if line.strip()]
    assert commands == ["scripts/demo", "scripts/test"]
    for name in ("demo", "test"):
        assert (REPO / "scripts" / name).stat().st_mode & 0o111
