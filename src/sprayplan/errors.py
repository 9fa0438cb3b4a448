"""The exception tree every sprayplan stage raises from.

The command line turns each of these into one readable line and an exit code:
:class:`MissionError` (bad input) exits 2, everything else exits 1. The cause of a
wrapped library error is kept (``raise ... from e``) for ``--debug``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

Severity = Literal["error", "warning"]


@dataclass(frozen=True, slots=True)
class Problem:
    """One finding about an input file, located by file, line and key path.

    ``message`` reads "what is wrong; what to do". ``line`` is 1-based, or None when the
    source has no line (a value built in code rather than read from a file).
    """

    file: Path | None
    line: int | None
    key_path: str
    message: str
    severity: Severity = "error"

    def format(self) -> str:
        """``FILE:LINE: key.path: what is wrong; what to do`` (warnings say so)."""
        if self.file is not None:
            where = str(self.file)
        else:  # a command-line option, or a value built in code
            where = "sprayplan" if self.key_path.startswith("--") else "<mission>"
        if self.line is not None:
            where = f"{where}:{self.line}"
        tag = "warning: " if self.severity == "warning" else ""
        key = f"{self.key_path}: " if self.key_path else ""
        return f"{where}: {key}{tag}{self.message}"


class SprayplanError(Exception):
    """Root of every error sprayplan raises on purpose."""


class MissionError(SprayplanError):
    """The mission input is wrong: which file, which key, why, and what to do.

    Carries every error-level :class:`Problem` found, so a user fixes them in one go.
    """

    def __init__(self, problems: Sequence[Problem]) -> None:
        self.problems: tuple[Problem, ...] = tuple(problems)
        errors = [p for p in self.problems if p.severity == "error"] or list(self.problems)
        text = errors[0].format() if errors else "invalid mission"
        if len(errors) > 1:
            text += f" (and {len(errors) - 1} more)"
        super().__init__(text)


class PlanningError(SprayplanError):
    """The planner cannot meet its guarantees (coverage, containment, limits): where and why."""


class VehicleError(SprayplanError):
    """Talking to the vehicle failed: link, refused command or time-out, naming the step."""
