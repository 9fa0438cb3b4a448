"""Rounding for files: the same plan gives the same bytes, at a precision that matters.

Local coordinates are written to the micrometre and geodetic ones to 1e-9 degree (0.1 mm),
far below any tolerance of the plan (the corridor half-width is tens of centimetres), so
containment margins survive the rounding; areas and lengths to 1e-6. This is the one
number formatter of sprayplan's files: JSON values (:func:`num`, :func:`clean`), point
lists (:func:`xy`) and mission-file parameters (:func:`param`, :func:`param_text`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

LOCAL_DECIMALS = 6
DEGREE_DECIMALS = 9


def xy(points: npt.ArrayLike, decimals: int = LOCAL_DECIMALS) -> list[list[float]]:
    """(N, 2) points as nested lists, rounded (and without negative zeros)."""
    arr = np.round(np.asarray(points, dtype=np.float64).reshape(-1, 2), decimals) + 0.0
    return [[float(a), float(b)] for a, b in arr]


def num(value: float, decimals: int = 6) -> float | None:
    """A rounded float; None for infinities and NaN (JSON has no such numbers)."""
    if not math.isfinite(value):
        return None
    return round(float(value), decimals) + 0.0


def clean(data: Any) -> Any:
    """Recursively round floats in dicts and lists (for reports)."""
    if isinstance(data, float):
        return num(data)
    if isinstance(data, dict):
        return {k: clean(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [clean(v) for v in data]
    return data


def param(value: float) -> float | None:
    """A mission-item parameter for JSON: NaN (unused) is null, others to 1e-9."""
    return None if math.isnan(value) else round(float(value), DEGREE_DECIMALS)


def param_text(value: float) -> str:
    """A mission-item parameter for text files: ``nan`` when unused, else the shortest
    decimal to 1e-8 (``1``, ``0.5``, ``-1``)."""
    return "nan" if math.isnan(value) else f"{value:.8f}".rstrip("0").rstrip(".") or "0"
