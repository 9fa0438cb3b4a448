"""The piecewise trajectory: pieces, evaluation, cost and exact checks.

A :class:`Trajectory` is a sequence of degree-7 Bernstein pieces in normalised time (see
:mod:`.bernstein`), each belonging to one route leg. Checks here are exact, not sampled:
extremes of a piece's lateral offset, speed and acceleration come from the real roots of
their derivative polynomials (batched companion eigenvalues), so a margin or a limit
reported here holds for the whole curve.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sprayplan.arrays import FloatArray, IntArray
from sprayplan.trajectory import bernstein as bz


@dataclass(frozen=True, slots=True)
class LegFrame:
    """A leg's frame: origin at its start, u along it, n to its left; corridor box in it."""

    start_m: FloatArray  # (L, 2)
    rotation: FloatArray  # (L, 2, 2): world = start + R @ [u, n]
    length_m: FloatArray  # (L,)
    u_bounds: FloatArray  # (L, 2): corridor extent along the leg
    n_bounds: FloatArray  # (L, 2): corridor extent across it

    @classmethod
    def of(
        cls,
        waypoints_m: FloatArray,
        corridors_m: list[FloatArray] | None,
        default_half_width_m: float,
    ) -> LegFrame:
        w = np.asarray(waypoints_m, dtype=np.float64)
        d = np.diff(w, axis=0)
        length = np.hypot(d[:, 0], d[:, 1])
        safe = np.where(length > 0, length, 1.0)
        u = np.where(length[:, None] > 0, d / safe[:, None], np.array([1.0, 0.0]))
        n = np.column_stack([-u[:, 1], u[:, 0]])
        rot = np.stack([u, n], axis=2)  # columns u, n
        if corridors_m is None:
            c = default_half_width_m
            ub = np.column_stack([np.full(len(d), -c), length + c])
            nb = np.tile([-c, c], (len(d), 1))
        else:
            ub = np.zeros((len(d), 2))
            nb = np.zeros((len(d), 2))
            for k, poly in enumerate(corridors_m):
                local = (np.asarray(poly, dtype=np.float64) - w[k]) @ rot[k]
                ub[k] = local[:, 0].min(), local[:, 0].max()
                nb[k] = local[:, 1].min(), local[:, 1].max()
        return cls(w[:-1], rot, length, ub, nb)

    def to_local(self, leg: IntArray, pts: FloatArray) -> FloatArray:
        """(P, K, 2) world points of pieces on legs ``leg`` -> their legs' frames."""
        return np.asarray(
            np.einsum("pkd,pde->pke", pts - self.start_m[leg][:, None, :], self.rotation[leg])
        )

    def to_world(self, leg: IntArray, local: FloatArray) -> FloatArray:
        return np.asarray(
            np.einsum("pde,pke->pkd", self.rotation[leg], local) + self.start_m[leg][:, None, :]
        )


@dataclass(frozen=True, slots=True, eq=False)
class Trajectory:
    """Piecewise degree-7 trajectory in the horizontal plane (local ENU metres).

    ``control_points_m`` (P, 8, 2) are each piece's Bernstein control points, ``durations_s``
    (P,) its duration, ``leg`` (P,) the route leg it flies. Piece p runs over
    ``[start_s[p], start_s[p] + durations_s[p]]`` with tau = (t - start_s[p]) / durations_s[p].
    """

    control_points_m: FloatArray
    durations_s: FloatArray
    leg: IntArray

    @property
    def start_s(self) -> FloatArray:
        return np.concatenate([[0.0], np.cumsum(self.durations_s)[:-1]])

    @property
    def duration_s(self) -> float:
        return float(self.durations_s.sum())

    @property
    def piece_count(self) -> int:
        return len(self.durations_s)

    def locate(self, t_s: npt.ArrayLike) -> tuple[IntArray, FloatArray]:
        """Piece index and normalised time of each time (clamped to the trajectory)."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, self.duration_s)
        start = self.start_s
        idx = np.clip(np.searchsorted(start, t, side="right") - 1, 0, self.piece_count - 1)
        tau = np.clip((t - start[idx]) / self.durations_s[idx], 0.0, 1.0)
        return idx.astype(np.int64), tau

    def evaluate(self, t_s: npt.ArrayLike, derivative: int = 0) -> FloatArray:
        """(K, 2) position (derivative 0) or its time derivatives 1-4 (m/s^r) at times t_s."""
        if not 0 <= derivative <= 4:
            raise ValueError(f"derivative must be 0..4, got {derivative}")
        scalar = np.ndim(t_s) == 0
        idx, tau = self.locate(np.atleast_1d(t_s))
        pts = bz.derivative_points(self.control_points_m[idx], self.durations_s[idx], derivative)
        basis = bz.basis(tau, bz.DEGREE - derivative)
        out = np.einsum("kj,kjd->kd", basis, pts)
        return np.asarray(out[0] if scalar else out)

    def snap_cost(self) -> float:
        """Integral of |d^4 x / dt^4|^2 over the whole trajectory (m^2 / s^7)."""
        h = bz.snap_hessian_unit()
        per = np.einsum("pjd,jk,pkd->p", self.control_points_m, h, self.control_points_m)
        return float(np.sum(per / self.durations_s**7))

    def monomial_coefficients(self) -> FloatArray:
        """(P, 8, 2): c[p, k] multiplies tau^k on piece p (normalised time)."""
        return np.asarray(np.einsum("kj,pjd->pkd", bz.to_monomial(), self.control_points_m))

    def max_norm(self, derivative: int) -> FloatArray:
        """(P,) exact maximum of |d^r x / dt^r| over each piece (r = 1 speed, 2 acceleration)."""
        pts = bz.derivative_points(self.control_points_m, self.durations_s, derivative)
        _, hi = bz.extremes(bz.squared_norm_poly(pts))
        return np.asarray(np.sqrt(np.maximum(hi, 0.0)))

    def max_norm_overall(self, derivative: int) -> float:
        """Exact maximum of |d^r x / dt^r| over the whole trajectory, computed only where
        it can be attained: a piece whose control-point bound (its derivative control
        points' largest norm, >= the curve's) is below the best exact value found cannot
        hold the maximum."""
        pts = bz.derivative_points(self.control_points_m, self.durations_s, derivative)
        bound = np.sqrt(np.max(np.sum(pts * pts, axis=2), axis=1))
        return _pruned(bound, lambda idx: self._max_norm_of(pts[idx]), larger=True)

    def _max_norm_of(self, pts: FloatArray) -> FloatArray:
        _, hi = bz.extremes(bz.squared_norm_poly(pts))
        return np.asarray(np.sqrt(np.maximum(hi, 0.0)))

    def worst_corridor_margin(self, frames: LegFrame) -> float:
        """Exact smallest corridor margin over the whole trajectory (pruned as above: the
        control points' margin is a lower bound of the curve's)."""
        local = frames.to_local(self.leg, self.control_points_m)
        ub, nb = frames.u_bounds[self.leg], frames.n_bounds[self.leg]
        bound = np.minimum.reduce(
            [
                local[..., 0].min(axis=1) - ub[:, 0],
                ub[:, 1] - local[..., 0].max(axis=1),
                local[..., 1].min(axis=1) - nb[:, 0],
                nb[:, 1] - local[..., 1].max(axis=1),
            ]
        )
        return _pruned(
            bound, lambda idx: self._margins_of(local[idx], ub[idx], nb[idx]), larger=False
        )

    @staticmethod
    def _margins_of(local: FloatArray, ub: FloatArray, nb: FloatArray) -> FloatArray:
        mono = np.einsum("kj,pjd->pkd", bz.to_monomial(), local)
        u_lo, u_hi = bz.extremes(mono[:, :, 0])
        n_lo, n_hi = bz.extremes(mono[:, :, 1])
        return np.asarray(
            np.minimum.reduce([u_lo - ub[:, 0], ub[:, 1] - u_hi, n_lo - nb[:, 0], nb[:, 1] - n_hi])
        )

    def continuity_residuals(self, order: int) -> FloatArray:
        """(P-1, order+1) scaled jumps of derivatives 0..order at every knot.

        Each jump is divided by the size of the terms the derivative is computed from,
        7!/(7-r)! * max|P| / T^r (the two pieces' largest control point and shorter
        duration), and by at least the derivative's own size: 1e-8 means eight good
        digits of what double precision can represent there, whatever the units.
        """
        cp, t = self.control_points_m, self.durations_s
        out = np.zeros((max(self.piece_count - 1, 0), order + 1))
        size = np.maximum(np.abs(cp[:-1]).max(axis=(1, 2)), np.abs(cp[1:]).max(axis=(1, 2)))
        shorter = np.minimum(t[:-1], t[1:])
        for r in range(order + 1):
            end = np.einsum("j,pjd->pd", bz.end_row(r), cp[:-1]) / t[:-1, None] ** r
            start = np.einsum("j,pjd->pd", bz.start_row(r), cp[1:]) / t[1:, None] ** r
            terms = bz.falling(bz.DEGREE, r) * np.maximum(size, 1.0) / shorter**r
            scale = np.maximum.reduce([terms, np.hypot(*end.T), np.hypot(*start.T)])
            out[:, r] = np.hypot(*(end - start).T) / scale
        return out


#: Pieces checked exactly per round of :func:`_pruned`.
PRUNE_BATCH = 64


def _pruned(bound: FloatArray, exact: Callable[[IntArray], FloatArray], larger: bool) -> float:
    """The exact extreme over pieces, evaluating ``exact`` only where ``bound`` allows it.

    ``bound[p]`` bounds piece p's exact value from above (``larger``: we want the maximum)
    or from below (we want the minimum).
    """
    if len(bound) == 0:
        return -np.inf if larger else np.inf
    key = -bound if larger else bound
    order = np.argsort(key, kind="stable")
    best = -np.inf if larger else np.inf
    done = 0
    while done < len(order):
        batch = order[done : done + PRUNE_BATCH]
        values = exact(batch)
        best = max(best, float(values.max())) if larger else min(best, float(values.min()))
        done += len(batch)
        if done < len(order):
            nxt = bound[order[done]]
            if (larger and nxt <= best) or (not larger and nxt >= best):
                break
    return best
