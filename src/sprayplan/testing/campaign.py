"""A campaign: generated fields through ``plan`` and ``dry-run``, scored from the truth.

Each case is one generated mission (:mod:`.fields`) flown by one autopilot in one mode:
written as a user would write it, then ``sprayplan dry-run`` in a process of its own
(as a user runs it; a hang or a crash costs that case only, bounded by a timeout), which
plans it (every planning check), flies it through MAVSDK against the built-in simulator
and scores it from the simulator's truth. A case passes when the dry run exits 0 and its
truth shows the as-flown coverage (>= 99.5 %), no spray in a no-spray zone or its buffer,
the vehicle never nearer an obstacle than ``obstacle_clearance_m``, and no fence breach.
:func:`run_campaign` runs cases on a few processes at once and returns a row each, in
order; :func:`campaign_table` is the table ``scripts/campaign.py`` prints.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sprayplan.testing.fields import AUTOPILOTS, MODES, FieldCase, Size, generate_field

#: How much a campaign's dry runs yield the processor (``nice``): CI flies them beside
#: the SITL, whose offboard stream must keep its timing; they ride out lag by design
#: (late pulses shifted, unsprayed legs re-flown). The kill test's do not: niced, its
#: killed runs lagged so far that a re-flown pulse went unsprayed.
NICENESS = 10


def yielding() -> None:
    """In a dry run's child process before it starts: yield the processor to the rest."""
    os.nice(NICENESS)


#: As-flown coverage a case must reach (the dry run's own bar).
MIN_COVERAGE = 0.995
#: Wall seconds a case may take before it is stopped and failed.
CASE_TIMEOUT_S = 600.0
#: The simulator's speed in a campaign (simulated seconds per wall second): a mission
#: flight's and an offboard one's. In mission mode nothing is streamed, but not faster
#: than 20x: near 40x the simulator steps without pause, a whole core even when niced,
#: and beside it in CI the SITL's offboard stream (400 setpoints a wall second) lost its
#: timing. Offboard at 20x the stream's 400 setpoints a wall second fall behind on a busy
#: host: late pulses are shifted to their length and legs whose spray never took are
#: re-flown, but beside two busy CI workers a field was left 97 % covered, the simulator
#: stepping a pulse's on and off together; at 10x the stream keeps up.
SPEEDUP = 20.0
OFFBOARD_SPEEDUP = 10.0


@dataclass(frozen=True, slots=True)
class Case:
    """One run of a campaign: a generated field, an autopilot and a mode."""

    seed: int
    autopilot: str
    mode: str
    size: Size = "campaign"

    @property
    def name(self) -> str:
        return f"gen-{self.seed:04d}-{self.autopilot}-{self.mode}"

    def field(self) -> FieldCase:
        return generate_field(self.seed, size=self.size, autopilot=self.autopilot, mode=self.mode)


@dataclass(frozen=True, slots=True)
class Row:
    """What one case did, from its plan, its exit and the simulator's truth."""

    case: str
    seed: int
    autopilot: str
    mode: str
    field: str  # what kind of field (the generator's summary)
    planned: bool
    sorties: int
    exit_code: int
    coverage: float | None
    min_clearance_m: float | None  # the truth's least distance to an obstacle
    clearance_m: float  # what the mission asks (obstacle_clearance_m)
    zone_m2: float | None  # sprayed inside no-spray zones and buffers
    fence_breached: bool
    dose_share: float | None  # of the sprayed length within 10 % of the dose
    stops: int | None  # corners the mission-mode check stopped or slowed the vehicle at
    wall_s: float
    error: str  # the one line of a case that did not pass (empty when it did)

    @property
    def passed(self) -> bool:
        return (
            self.exit_code == 0
            and self.coverage is not None
            and self.coverage >= MIN_COVERAGE
            and (self.zone_m2 or 0.0) <= 0.01
            and (self.min_clearance_m is None or self.min_clearance_m >= self.clearance_m - 1e-6)
            and not self.fence_breached
        )


#: Every autopilot in every mode, in the order :func:`cases` takes them in turn.
COMBINATIONS = tuple((a, m) for a in AUTOPILOTS for m in MODES)


def cases(
    seeds: Iterable[int],
    every_combination: bool = False,
    size: Size = "campaign",
    in_turn: bool = False,
) -> list[Case]:
    """The cases of ``seeds``: each field with the autopilot and mode it was drawn with,
    with each autopilot in each mode (``every_combination``), or with each combination
    in turn (``in_turn``: as many fields of each)."""
    out = []
    for k, seed in enumerate(seeds):
        if every_combination:
            out += [Case(seed, a, m, size) for a, m in COMBINATIONS]
        elif in_turn:
            a, m = COMBINATIONS[k % len(COMBINATIONS)]
            out.append(Case(seed, a, m, size))
        else:
            drawn = generate_field(seed, size=size)
            out.append(Case(seed, drawn.autopilot, drawn.mode, size))
    return out


def run_case(case: Case, folder: Path, speedup: float = SPEEDUP) -> Row:
    """Write the case's mission into ``folder``, dry-run it in a process of its own and
    score it (see the module docstring); offboard at most :data:`OFFBOARD_SPEEDUP`."""
    field = case.field()
    if case.mode == "offboard":
        speedup = min(speedup, OFFBOARD_SPEEDUP)
    mission = field.write(folder)
    out = folder / case.name
    command = [
        sys.executable, "-m", "sprayplan", "dry-run", str(mission), "--out", str(out),
        "--no-plot", "--speedup", f"{speedup:g}", "--flavor", case.autopilot,
        "--mode", case.mode,
    ]  # fmt: skip
    started = time.monotonic()
    # a wide console: the one-line errors stay one line
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "COLUMNS": "1000"}
    try:
        done = subprocess.run(
            command,
            capture_output=True,
            text=True,
            timeout=CASE_TIMEOUT_S,
            env=env,
            check=False,
            preexec_fn=yielding,
        )
        code, said = done.returncode, done.stderr
    except subprocess.TimeoutExpired:
        code, said = -1, f"sprayplan: error: no end after {CASE_TIMEOUT_S:g} s"
    wall = time.monotonic() - started
    return _row(case, field, out, code, said, wall)


def _row(case: Case, field: FieldCase, out: Path, code: int, said: Any, wall: float) -> Row:
    text = said if isinstance(said, str) else (said.decode() if said else "")
    errors = [line for line in text.splitlines() if line.startswith("sprayplan: error:")]
    report = _json(out / "report.json")
    score = _json(out / "asflown.json")
    rate = (score or {}).get("application_rate") or {}
    mission_path = (report or {}).get("mission_path") or {}
    stops = None
    if mission_path:
        stops = int(mission_path.get("stops", 0)) + int(
            mission_path.get("smaller_acceptance_radii", 0)
        )
    clearance = float(field.document["planning"]["obstacle_clearance_m"])
    return Row(
        case=case.name,
        seed=case.seed,
        autopilot=case.autopilot,
        mode=case.mode,
        field=field.summary,
        planned=report is not None,
        sorties=len((report or {}).get("sorties") or []) or (1 if report else 0),
        exit_code=code,
        coverage=None if score is None else float(score["asflown_coverage_ratio"]),
        min_clearance_m=_finite(score, "min_obstacle_clearance_m"),
        clearance_m=clearance,
        zone_m2=None if score is None else float(score["no_spray_intrusion_m2"]),
        fence_breached=_breached(out),
        dose_share=None if not rate else float(rate.get("share_within_10_percent", 0.0)),
        stops=stops,
        wall_s=round(wall, 1),
        error=" ".join(errors[-1].split()) if errors and code != 0 else "",
    )


def _json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _finite(score: dict[str, Any] | None, key: str) -> float | None:
    if score is None or score.get(key) is None:
        return None
    value = float(score[key])
    return value if math.isfinite(value) else None


def _breached(out: Path) -> bool:
    """Whether any flight of the run heard the autopilot say its fence was breached."""
    for events in out.glob("flight*/events.json"):
        for event in _events(events):
            text = str(event.get("text", "")).lower()
            if event.get("event") == "statustext" and "fence" in text and "breach" in text:
                return True
    return False


def _events(path: Path) -> list[dict[str, Any]]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    return [e for e in data if isinstance(e, dict)] if isinstance(data, list) else []


def run_campaign(
    chosen: Sequence[Case],
    folder: Path,
    jobs: int = 2,
    speedup: float = SPEEDUP,
    progress: Callable[[Row], None] | None = None,
) -> list[Row]:
    """Every case of ``chosen`` in ``folder``, ``jobs`` at once; the rows in order."""
    folder.mkdir(parents=True, exist_ok=True)

    def one(case: Case) -> Row:
        row = run_case(case, folder, speedup)
        if progress is not None:
            progress(row)
        return row

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return list(pool.map(one, chosen))


def summary(rows: Sequence[Row]) -> dict[str, Any]:
    """The campaign's figures: passes, and the worst of each score."""

    def worst(values: Iterable[float | None], pick: Callable[[list[float]], float]) -> float | None:
        known = [v for v in values if v is not None]
        return pick(known) if known else None

    return {
        "cases": len(rows),
        "passed": sum(r.passed for r in rows),
        "planned": sum(r.planned for r in rows),
        "min_coverage": worst((r.coverage for r in rows), min),
        "min_clearance_margin_m": worst(
            (
                None if r.min_clearance_m is None else r.min_clearance_m - r.clearance_m
                for r in rows
            ),
            min,
        ),
        "max_zone_m2": worst((r.zone_m2 for r in rows), max),
        "fence_breaches": sum(r.fence_breached for r in rows),
        "min_dose_share": worst((r.dose_share for r in rows), min),
        "wall_s": round(sum(r.wall_s for r in rows), 1),
    }


def rows_json(rows: Sequence[Row]) -> dict[str, Any]:
    """The campaign as JSON: its summary and a record per case."""
    return {
        "summary": summary(rows),
        "cases": [{**asdict(r), "passed": r.passed} for r in rows],
    }


def campaign_table(rows: Sequence[Row]) -> list[list[str]]:
    """The table's rows as text (header first): planned, flown, coverage, the least true
    clearance against the asked one, zone intrusion, dose share, exit, time."""

    def num(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    out = [
        [
            "case", "planned", "sorties", "flown", "coverage", "min clear (asked)", "zone m²",
            "dose ±10 %", "stops", "exit", "wall s", "",
        ]
    ]  # fmt: skip
    for r in rows:
        out.append(
            [
                r.case,
                "yes" if r.planned else "no",
                str(r.sorties),
                "yes" if r.coverage is not None else "no",
                num(r.coverage, ".4f"),
                f"{num(r.min_clearance_m, '.2f')} ({r.clearance_m:g})",
                num(r.zone_m2, ".2f"),
                num(None if r.dose_share is None else 100 * r.dose_share, ".0f"),
                "-" if r.stops is None else str(r.stops),
                str(r.exit_code),
                f"{r.wall_s:.0f}",
                "ok" if r.passed else ("FENCE " if r.fence_breached else "") + (r.error or "FAIL"),
            ]
        )
    return out


def hardest(rows: Sequence[Row], autopilot: str = "ardupilot", count: int = 3) -> list[Row]:
    """The passed mission-mode cases of ``autopilot`` closest to breaking a promise: the
    least true clearance to spare over the one asked, then the most corners the mission
    check had to stop or slow the vehicle at, then the lowest coverage."""
    chosen = [r for r in rows if r.passed and r.mode == "mission" and r.autopilot == autopilot]

    def margin(r: Row) -> tuple[float, int, float]:
        spare = math.inf if r.min_clearance_m is None else r.min_clearance_m - r.clearance_m
        return (spare, -(r.stops or 0), r.coverage or 0.0)

    return sorted(chosen, key=margin)[:count]
