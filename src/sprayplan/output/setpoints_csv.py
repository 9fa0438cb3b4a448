"""setpoints.csv: one row per offboard setpoint, local NED about the origin."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sprayplan.files import atomic_open
from sprayplan.flight.schedule import CSV_HEADER, FlightSchedule


def write_setpoints_csv(schedule: FlightSchedule, path: Path) -> None:
    """The schedule's setpoints as CSV (:data:`CSV_HEADER`, to the micrometre), atomically."""
    with atomic_open(path) as handle:
        handle.write(CSV_HEADER + "\n")
        np.savetxt(handle, np.round(schedule.table(), 6) + 0.0, delimiter=",", fmt="%.6f")
