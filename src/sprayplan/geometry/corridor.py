"""The corridor around a leg: where the planned trajectory may go while flying it.

A corridor is the rectangle of half-width c around its leg, extended by c past each end,
so a trajectory can round a corner inside it; every corridor point is within the corridor
reach rho = c sqrt(2) of its leg (the rectangle's corner).
"""

from __future__ import annotations

import math

import numpy as np

from sprayplan.arrays import FloatArray


def corridor(a: FloatArray, b: FloatArray, half_width_m: float) -> FloatArray:
    """(4, 2) corners, counter-clockwise, of the corridor of leg a-b (half-width c)."""
    d = b - a
    length = float(np.hypot(*d))
    u = d / length if length > 0 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    c = half_width_m
    return np.array([a - c * u - c * n, b + c * u - c * n, b + c * u + c * n, a - c * u + c * n])


def corridor_reach_m(corridor_half_width_m: float) -> float:
    """rho: how far a corridor point can be from its leg (the corridor's corner)."""
    return corridor_half_width_m * math.sqrt(2.0)
