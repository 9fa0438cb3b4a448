"""The two solvers: the exact banded solve, and the corridor QP (qpsolvers + piqp).

**Banded.** With fixed waypoints and durations, one degree-7 piece per leg, continuity of
derivatives 1-6 at every waypoint and rest (velocity, acceleration, jerk zero) at both
ends, there are exactly as many equations as unknowns, and the solution is the
unconstrained minimum-snap trajectory (its optimality conditions are those continuities).
The control points are ordered piece by piece and the rows knot by knot, which makes the
matrix banded (10 below, 3 above the diagonal): one LAPACK banded solve for both axes.

**QP.** With corridors, each piece's control points are the variables, in its leg's frame
(u along the leg, n across), so a leg-aligned corridor rectangle is a box: simple bounds.
Equalities: the waypoints, rest at both ends, continuity of derivatives 0-4 (up to snap)
at every knot (across legs through the two frames' rotations). Cost: the exact snap
integral. The waypoints and positional continuity are eliminated (fixed and shared
variables) rather than kept as rows, and the QP is solved for the offset from flying each
leg straight, which has zero snap. Rows are normalised and the cost is scaled to order
one; piqp solves it sparse.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import qpsolvers
import scipy.linalg
from scipy.sparse import coo_matrix, csc_matrix
from scipy.sparse.linalg import splu

from sprayplan.trajectory import bernstein as bz
from sprayplan.trajectory.pieces import LegFrame

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Continuity enforced by the QP at every knot (0 position ... 4 snap).
QP_CONTINUITY = 4
#: piqp tolerances (the problem is scaled to order one) and iteration cap (a solve that
#: converges takes 10-30).
QP_EPS = 1e-9
QP_MAX_ITER = 120
#: Iteration cap for optional refinements (splits): a failure must stay cheap.
QP_MAX_ITER_OPTIONAL = 40
#: piqp settings tried in turn until one converges. The rows and the cost are scaled here
#: already, and piqp's own Ruiz equilibration on top made split problems stall; the sparse
#: LDL^T loses the dual residual on routes mixing very short and long pieces unless it
#: refines every step; a few problems want the equilibration back, or more regularisation.
SOLVER_LADDER: tuple[dict[str, Any], ...] = (
    {"preconditioner_iter": 0, "iterative_refinement_always_enabled": True},
    {"preconditioner_iter": 10},
    {"preconditioner_iter": 0, "reg_lower_limit": 1e-8},
)
#: A non-converged iterate is accepted when its (normalised) equality rows hold to this.
FEASIBLE_RESIDUAL = 1e-10


def _continuity_scales(t_a: FloatArray, t_b: FloatArray, r: int) -> tuple[FloatArray, FloatArray]:
    """Row factors (m / T_a)^r, (m / T_b)^r with m = min(T_a, T_b): entries stay <= 1."""
    m = np.minimum(t_a, t_b)
    return (m / t_a) ** r, (m / t_b) ** r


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
            sa, sb = _continuity_scales(t[k - 1], t[k], r)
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


@dataclass(frozen=True, slots=True)
class QPResult:
    control_points_m: FloatArray | None  # (P, 8, 2) world frame; None if not solved
    status: str
    iterations: int
    build_time_s: float
    solve_time_s: float
    equality_residual: float
    active: npt.NDArray[np.bool_]  # (P,) pieces with a control point on a corridor side


def _straight_reference(
    leg: IntArray,
    durations_s: FloatArray,
    length_m: FloatArray,
    first: npt.NDArray[np.bool_],
    last: npt.NDArray[np.bool_],
) -> FloatArray:
    """(16 P,) control points of flying each leg straight at constant speed (zero snap);
    ``first``/``last`` mark each leg's first and last piece."""
    per_leg = np.zeros(len(length_m))
    np.add.at(per_leg, leg, durations_s)
    end = np.cumsum(durations_s)
    leg_start = np.maximum.accumulate(np.where(first, end - durations_s, 0.0))
    t_end = end - leg_start
    t_start = t_end - durations_s
    speed = length_m[leg] / per_leg[leg]
    j = np.arange(8) / 7.0
    u = speed[:, None] * (t_start[:, None] + j[None, :] * durations_s[:, None])
    x = np.zeros((len(leg), 8, 2))
    x[:, :, 0] = u
    x[first, 0, 0] = 0.0
    x[last, 7, 0] = length_m[leg[last]]
    return x.reshape(-1)


def corridor_qp(
    frames: LegFrame,
    leg: IntArray,
    durations_s: FloatArray,
    continuity: int = QP_CONTINUITY,
    retry: bool = True,
) -> QPResult:
    """Minimum-snap control points with every control point in its leg's corridor box.

    The full variables are every piece's 16 control-point coordinates; the QP is solved in
    fewer: waypoint control points are fixed (not variables) and, within a leg, a piece's
    first control point *is* the previous piece's last (position continuity by sharing).
    That removes a fifth of the variables and a quarter of the equality rows, which is what
    each interior-point iteration factors.

    ``retry``: on failure, try the other solver settings (for the QP that must succeed;
    optional refinements fail fast instead).
    """
    t0 = time.perf_counter()
    t = np.asarray(durations_s, dtype=np.float64)
    leg = np.asarray(leg, dtype=np.int64)
    p = len(t)
    nv = 16 * p

    def var(piece: IntArray | int, j: IntArray | int, axis: int) -> IntArray:
        return np.asarray(16 * np.asarray(piece) + 2 * np.asarray(j) + axis, dtype=np.int64)

    # cost: block-diagonal snap Hessian per piece and axis, scaled to order one
    h = bz.snap_hessian_unit()
    t_ref = float(np.median(t))
    weight = (t_ref / t) ** 7 / float(np.abs(h).max())
    jj, kk = np.meshgrid(np.arange(8), np.arange(8), indexing="ij")
    pp = np.arange(p)[:, None, None, None]
    ax = np.arange(2)[None, None, None, :]
    hr = var(pp, jj[None, :, :, None], 0) + ax
    hc = var(pp, kk[None, :, :, None], 0) + ax
    hv = np.broadcast_to(weight[:, None, None, None] * h[None, :, :, None], hr.shape)
    hess = csc_matrix((hv.ravel(), (hr.ravel(), hc.ravel())), shape=(nv, nv))

    rows: list[IntArray] = []
    cols: list[IntArray] = []
    vals: list[FloatArray] = []
    rhs: list[FloatArray] = []
    count = 0

    def add(r_cols: IntArray, r_vals: FloatArray, b: FloatArray) -> None:
        """Rows given as (R, K) columns and values, right-hand sides (R,), normalised."""
        nonlocal count
        r_cols = np.atleast_2d(r_cols)
        r_vals = np.atleast_2d(r_vals)
        b = np.atleast_1d(np.asarray(b, dtype=np.float64))
        norm = np.max(np.abs(r_vals), axis=1)
        norm[norm == 0] = 1.0
        ids = count + np.arange(len(b))
        rows.append(np.repeat(ids, r_cols.shape[1]))
        cols.append(r_cols.ravel())
        vals.append((r_vals / norm[:, None]).ravel())
        rhs.append(b / norm)
        count += len(b)

    # rest at both ends: derivatives 1..3 zero
    for r in range(1, 4):
        for axis in (0, 1):
            add(var(0, np.arange(8), axis)[None, :], bz.start_row(r)[None, :], np.zeros(1))
            add(var(p - 1, np.arange(8), axis)[None, :], bz.end_row(r)[None, :], np.zeros(1))
    # knots: derivatives 1..continuity (positions are eliminated below)
    a = np.arange(p - 1)
    b = a + 1
    same = leg[a] == leg[b]
    ins = np.flatnonzero(same)
    cross = np.flatnonzero(~same)
    for r in range(1, continuity + 1):
        sa, sb = _continuity_scales(t[a], t[b], r)
        e_row, s_row = bz.end_row(r), bz.start_row(r)
        # within a leg: one frame, axis by axis
        if len(ins):
            for axis in (0, 1):
                c = np.concatenate(
                    [var(a[ins, None], np.arange(8), axis), var(b[ins, None], np.arange(8), axis)],
                    axis=1,
                )
                v = np.concatenate([sa[ins, None] * e_row, -sb[ins, None] * s_row], axis=1)
                add(c, v, np.zeros(len(ins)))
        # across a waypoint: in world axes, through the two frames' rotations
        if len(cross):
            ra, rb = frames.rotation[leg[a[cross]]], frames.rotation[leg[b[cross]]]
            for w_axis in (0, 1):
                blocks_c, blocks_v = [], []
                for piece, rot, row, scale, sign in (
                    (a, ra, e_row, sa, 1.0),
                    (b, rb, s_row, sb, -1.0),
                ):
                    for axis in (0, 1):
                        blocks_c.append(var(piece[cross, None], np.arange(8), axis))
                        blocks_v.append(
                            sign * scale[cross, None] * rot[:, w_axis, axis, None] * row[None, :]
                        )
                add(
                    np.concatenate(blocks_c, axis=1),
                    np.concatenate(blocks_v, axis=1),
                    np.zeros(len(cross)),
                )
    r_all, c_all, v_all = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    keep = v_all != 0
    a_full = csc_matrix(coo_matrix((v_all[keep], (r_all[keep], c_all[keep])), shape=(count, nv)))
    b_full = np.concatenate(rhs)
    # bounds: the corridor box of each piece's leg
    lb = np.empty(nv)
    ub = np.empty(nv)
    lb[0::2] = np.repeat(frames.u_bounds[leg, 0], 8)
    ub[0::2] = np.repeat(frames.u_bounds[leg, 1], 8)
    lb[1::2] = np.repeat(frames.n_bounds[leg, 0], 8)
    ub[1::2] = np.repeat(frames.n_bounds[leg, 1], 8)
    # elimination x = x_ref + Z y. The reference x_ref flies each leg straight at constant
    # speed over its pieces' times: it meets the waypoints (each leg's first piece starts
    # at (0, 0), its last ends at (L, 0)), which are then not variables, and it has zero
    # snap, so the cost has no linear term and stays of order one. Within a leg, P_0 of a
    # piece is P_7 of the one before: one variable.
    first = np.r_[True, leg[1:] != leg[:-1]]
    last = np.r_[leg[1:] != leg[:-1], True]
    x_ref = _straight_reference(leg, t, frames.length_m, first, last)
    fixed = np.zeros(nv, dtype=bool)
    for axis in (0, 1):
        fixed[var(np.flatnonzero(first), 0, axis)] = True
        fixed[var(np.flatnonzero(last), 7, axis)] = True
    source = np.arange(nv)
    for axis in (0, 1):
        source[var(b[ins], 0, axis)] = var(a[ins], 7, axis)
    own = (source == np.arange(nv)) & ~fixed
    reduced = np.full(nv, -1, dtype=np.int64)
    reduced[own] = np.arange(int(own.sum()))
    mapped = ~fixed
    z = csc_matrix(
        (np.ones(int(mapped.sum())), (np.flatnonzero(mapped), reduced[source[mapped]])),
        shape=(nv, int(own.sum())),
    )
    y_ref = x_ref[own]
    zt = csc_matrix(z.T)
    hess_r = csc_matrix(zt @ hess @ z)
    a_eq = csc_matrix(a_full @ z)
    # piqp reads CSC as Eigen does, sorted row indices per column; sparse products do not
    # promise that (with unsorted rows piqp returned a wrong optimum, reporting success)
    hess_r.sort_indices()
    a_eq.sort_indices()
    b_eq = b_full - a_full @ x_ref
    lb_r, ub_r = lb[own] - y_ref, ub[own] - y_ref
    build = time.perf_counter() - t0
    problem = qpsolvers.Problem(hess_r, np.zeros(len(y_ref)), None, None, a_eq, b_eq, lb_r, ub_r)
    iterations = 0
    solve = 0.0
    for settings in SOLVER_LADDER if retry else SOLVER_LADDER[:1]:
        solution = qpsolvers.solve_problem(
            problem,
            solver="piqp",
            eps_abs=QP_EPS,
            eps_rel=QP_EPS,
            max_iter=QP_MAX_ITER if retry else QP_MAX_ITER_OPTIONAL,
            **settings,
        )
        info = solution.extras.get("info") if solution.extras else None
        iterations += int(getattr(info, "iter", 0)) if info is not None else 0
        solve += solution.solve_time if solution.solve_time is not None else 0.0
        if solution.found:
            break
    if solution.x is None:
        return QPResult(None, "no solution", iterations, build, solve, np.inf, np.zeros(p, bool))
    y = np.asarray(solution.x)
    # polish: the least-norm correction onto the equality rows (continuity to ~1e-14)
    y = y - a_eq.T @ splu(csc_matrix(a_eq @ a_eq.T)).solve(a_eq @ y - b_eq)
    x = z @ y + x_ref
    residual = float(np.max(np.abs(a_full @ x - b_full)))
    in_box = bool(np.all(x >= lb - 1e-7) and np.all(x <= ub + 1e-7))
    status = "solved"
    if not solution.found:
        # An interior-point iterate that meets every constraint is a valid trajectory,
        # only not proven optimal; everything is verified exactly afterwards anyway.
        if residual > FEASIBLE_RESIDUAL or not in_box:
            return QPResult(
                None,
                "infeasible or not converged",
                iterations,
                build,
                solve,
                residual,
                np.zeros(p, bool),
            )
        status = "feasible, not proven optimal"
    local = x.reshape(p, 8, 2)
    span = np.maximum(ub - lb, 1e-12)
    on_side = np.minimum(x - lb, ub - x) <= 1e-7 * span
    active = on_side.reshape(p, 16).any(axis=1)
    world = frames.to_world(leg, local)
    return QPResult(world, status, iterations, build, solve, residual, active)
