"""Shared fixtures: the repository's mission folder and a writer for small mission files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
MISSIONS = REPO / "missions"


@pytest.fixture
def write_file(tmp_path: Path) -> Callable[[str, str], Path]:
    """Write ``text`` to ``tmp_path / name`` and return the path."""

    def write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return write


def flights_in(truth: np.ndarray) -> list[np.ndarray]:
    """The truth rows (t, north, east, down, ...) of each flight: its airborne stretches,
    in order."""
    up = truth[:, 3] < -0.5
    edges = np.flatnonzero(np.diff(np.r_[0, up.astype(int), 0]))
    return [truth[a:b] for a, b in zip(edges[0::2], edges[1::2], strict=True)]
