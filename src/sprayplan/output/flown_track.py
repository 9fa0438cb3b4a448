"""The track a flight logged, read back from its ``telemetry.csv`` (the as-applied record
and the map page draw it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def flown_track(telemetry: Path) -> np.ndarray:
    """(K, 4) vehicle seconds, mission-frame north and east, ground speed: the row's own
    local position moved by the frame offset followed then (the latest global fix may be
    a tenth of a second older than the row), else that global fix."""
    lines = telemetry.read_text().splitlines()
    header = lines[0].split(",")
    col = {name: k for k, name in enumerate(header)}
    out = []
    for line in lines[1:]:
        v = line.split(",")
        if v[col["offset_north_m"]]:
            n = float(v[col["north_m"]]) + float(v[col["offset_north_m"]])
            e = float(v[col["east_m"]]) + float(v[col["offset_east_m"]])
        elif v[col["global_north_m"]]:
            n, e = float(v[col["global_north_m"]]), float(v[col["global_east_m"]])
        else:
            continue
        speed = float(np.hypot(float(v[col["vn_m_s"]]), float(v[col["ve_m_s"]])))
        out.append((float(v[col["t_s"]]), n, e, speed))
    return np.asarray(out, dtype=np.float64).reshape(-1, 4)
