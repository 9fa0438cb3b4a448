"""The exception tree every sprayplan stage raises from.

The command line turns each of these into one readable line and an exit code:
:class:`MissionError` (bad input) exits 2, everything else exits 1. The cause of a
wrapped library error is kept (``raise ... from e``) for ``--debug``.

Errors carry structure besides their one-line message, so a program using sprayplan as a
library can act on them without parsing text: a :class:`MissionError` has its
:class:`Problem` list (file, line, key path), a :class:`PlanningError` the stage that
failed and where (local metres), a :class:`VehicleError` the step, the result and the
autopilot's own reason (its STATUSTEXT), like MAVSDK's ``XError(result, origin)``.
"""

from __future__ import annotations

import unicodedata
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
        return printable(f"{where}: {key}{tag}{self.message}")


def printable(text: str) -> str:
    """``text`` with control and line-breaking characters escaped (``\\r``, ``\\x1b``):
    a message quoting a file's contents is one line and never drives the terminal."""
    return "".join(
        ch.encode("unicode_escape").decode("ascii")
        if unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp", "Cs")
        else ch
        for ch in text
    )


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

    @classmethod
    def one(cls, file: Path | None, key_path: str, message: str) -> MissionError:
        """A MissionError of a single problem without a line."""
        return cls([Problem(file, None, key_path, message)])


class PlanningError(SprayplanError):
    """The planner cannot meet its guarantees (coverage, containment, limits).

    ``stage`` names the stage that failed (``regions``, ``route``, ``trajectory``,
    ``checks``, ...) and ``where_m`` a point in local metres [east_m, north_m] when the
    failure has a place.
    """

    def __init__(
        self, message: str, *, stage: str = "", where_m: tuple[float, float] | None = None
    ) -> None:
        super().__init__(message)
        self.stage = stage
        self.where_m = where_m


class VehicleError(SprayplanError):
    """Talking to the vehicle failed: link, refused command or time-out.

    ``step`` is the step of the flight (``arming``, ``offboard mode``, ``upload``,
    ``link``, ...), ``result`` the outcome as MAVSDK or the procedure names it
    (``DENIED``, ``TIMEOUT``, ``LINK_LOST``, ``TRACKING_LOST``, ...) and ``reason`` the
    autopilot's own words (its STATUSTEXT) when it gave any.
    """

    def __init__(
        self, message: str, *, step: str = "", result: str = "", reason: str | None = None
    ) -> None:
        super().__init__(message)
        self.step = step
        self.result = result
        self.reason = reason

    @classmethod
    def wrapping(cls, prefix: str, exc: BaseException, step: str = "") -> VehicleError:
        """``prefix: <what exc says>``, keeping a VehicleError's step, result and reason."""
        why = str(exc) or type(exc).__name__
        if isinstance(exc, VehicleError):
            return cls(f"{prefix}: {why}", step=exc.step, result=exc.result, reason=exc.reason)
        return cls(f"{prefix}: {why}", step=step, result=type(exc).__name__)
