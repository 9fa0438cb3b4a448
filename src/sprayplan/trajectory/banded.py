"""The unconstrained minimum-snap trajectory: one exact banded solve.

With fixed waypoints and durations, one degree-7 piece per leg, continuity of derivatives
1-6 at every waypoint and rest (velocity, acceleration, jerk zero) at both ends, there
are exactly as many equations as unknowns, and the solution is the unconstrained
minimum-snap trajectory (its optimality conditions are those continuities). The control
points are ordered piece by piece and the rows knot by knot, which makes the matrix
banded (10 below, 3 above the diagonal): one LAPACK banded solve for both axes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.linalg

from sprayplan.arrays import FloatArray, IntArray
from sprayplan.trajectory import bernstein as bz


def banded_min_snap(waypoints_m: FloatArray, durations_s: FloatArray) -> FloatArray:
    """(N, 8, 2) control points of the unconstrained minimum-snap trajectory (rest to rest)."""
    w = np.asarray(waypoints_m, dtype=np.float64)
    t = np.asarray(durations_s, dtype=np.float64)
    p = len(t)
    n = 8 * p
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    vals: list[FloatArray] = []
    rhs = np.zeros((n, 2))

    def put(r: npt.ArrayLike, c: npt.ArrayLike, v: npt.ArrayLike) -> None:
        rows.append(np.asarray(r, dtype=np.int64).ravel())
        cols.append(np.asarray(c, dtype=np.int64).ravel())
        vals.append(np.asarray(v, dtype=np.float64).ravel())

    # start: position, then derivatives 1..3 zero (rows 0..3)
    put([0], [0], [1.0])
    rhs[0] = w[0]
    for r in range(1, 4):
        put(np.full(8, r), np.arange(8), bz.start_row(r))
    # knots k = 1..p-1 between pieces k-1 and k: 8 rows from 4 + 8 (k - 1)
    if p > 1:
        k = np.arange(1, p)
        base = 4 + 8 * (k - 1)
        put(base, 8 * (k - 1) + 7, np.ones(p - 1))
        rhs[base] = w[k]
        put(base + 1, 8 * k, np.ones(p - 1))
        rhs[base + 1] = w[k]
        for r in range(1, 7):
            sa, sb = bz.continuity_scales(t[k - 1], t[k], r)
            row = np.repeat(base + 1 + r, 16)
            col = np.concatenate(
                [8 * (k - 1)[:, None] + np.arange(8), 8 * k[:, None] + np.arange(8)], axis=1
            )
            val = np.concatenate(
                [sa[:, None] * bz.end_row(r)[None, :], -sb[:, None] * bz.start_row(r)[None, :]],
                axis=1,
            )
            put(row, col, val)
    # end: position, derivatives 1..3 zero (last 4 rows)
    last = 8 * (p - 1)
    put([n - 4], [last + 7], [1.0])
    rhs[n - 4] = w[p]
    for r in range(1, 4):
        put(np.full(8, n - 4 + r), last + np.arange(8), bz.end_row(r))
    r_all, c_all, v_all = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    keep = v_all != 0  # the derivative rows carry zeros outside their few columns
    r_all, c_all, v_all = r_all[keep], c_all[keep], v_all[keep]
    # every (row, column) appears once, so the band is filled by plain assignment
    lower, upper = BANDED_LOWER, BANDED_UPPER
    ab = np.zeros((lower + upper + 1, n))
    ab[upper + r_all - c_all, c_all] = v_all
    x = scipy.linalg.solve_banded((lower, upper), ab, rhs, overwrite_ab=True, check_finite=False)
    return np.asarray(x.reshape(p, 8, 2))


#: Band of the banded system with the row order above (continuity of order r at knot k
#: spans columns 8k-1-r .. 8k+r from row 8k-3+r).
BANDED_LOWER = 10
BANDED_UPPER = 3
