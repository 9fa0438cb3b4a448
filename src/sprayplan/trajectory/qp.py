"""The corridor QP (qpsolvers + piqp): minimum snap with every control point in its corridor.

Each piece's control points are the variables, in its leg's frame (u along the leg, n
across), so a leg-aligned corridor rectangle is a box: simple bounds. Equalities: the
waypoints, rest at both ends, continuity of derivatives 0-4 (up to snap) at every knot
(across legs through the two frames' rotations). Cost: the exact snap integral. The
waypoints and positional continuity are eliminated (fixed and shared variables) rather
than kept as rows, and the QP is solved for the offset from flying each leg straight,
which has zero snap. Rows are normalised and the cost is scaled to order one; piqp solves
it sparse.

The parts, each a function: :func:`snap_hessian` (cost), :func:`equality_rows`
(rest and continuity), :func:`corridor_bounds` (the boxes), :func:`eliminate` (fixed and
shared variables), :func:`solve_reduced` (piqp and its settings ladder);
:func:`corridor_qp` chains them and maps the solution back.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
from scipy.sparse import coo_matrix, csc_matrix
from scipy.sparse.linalg import splu

from sprayplan.arrays import BoolArray, FloatArray, IntArray
from sprayplan.trajectory import bernstein as bz
from sprayplan.trajectory.pieces import LegFrame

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


@dataclass(frozen=True, slots=True)
class QPResult:
    control_points_m: FloatArray | None  # (P, 8, 2) world frame; None if not solved
    status: str
    iterations: int
    build_time_s: float
    solve_time_s: float
    equality_residual: float
    active: BoolArray  # (P,) pieces with a control point on a corridor side


def _var(piece: IntArray | int, j: IntArray | int, axis: int) -> IntArray:
    """Index of control point j's coordinate ``axis`` of ``piece`` (16 per piece)."""
    return np.asarray(16 * np.asarray(piece) + 2 * np.asarray(j) + axis, dtype=np.int64)


def snap_hessian(durations_s: FloatArray) -> csc_matrix:
    """(16 P, 16 P) block-diagonal snap Hessian per piece and axis, scaled to order one."""
    t = durations_s
    p = len(t)
    nv = 16 * p
    h = bz.snap_hessian_unit()
    t_ref = float(np.median(t))
    weight = (t_ref / t) ** 7 / float(np.abs(h).max())
    jj, kk = np.meshgrid(np.arange(8), np.arange(8), indexing="ij")
    pp = np.arange(p)[:, None, None, None]
    ax = np.arange(2)[None, None, None, :]
    hr = _var(pp, jj[None, :, :, None], 0) + ax
    hc = _var(pp, kk[None, :, :, None], 0) + ax
    hv = np.broadcast_to(weight[:, None, None, None] * h[None, :, :, None], hr.shape)
    return csc_matrix((hv.ravel(), (hr.ravel(), hc.ravel())), shape=(nv, nv))


class _Rows:
    """Equality rows collected as (R, K) columns and values, normalised row by row."""

    def __init__(self) -> None:
        self.rows: list[IntArray] = []
        self.cols: list[IntArray] = []
        self.vals: list[FloatArray] = []
        self.rhs: list[FloatArray] = []
        self.count = 0

    def add(self, r_cols: IntArray, r_vals: FloatArray, b: FloatArray) -> None:
        r_cols = np.atleast_2d(r_cols)
        r_vals = np.atleast_2d(r_vals)
        b = np.atleast_1d(np.asarray(b, dtype=np.float64))
        norm = np.max(np.abs(r_vals), axis=1)
        norm[norm == 0] = 1.0
        ids = self.count + np.arange(len(b))
        self.rows.append(np.repeat(ids, r_cols.shape[1]))
        self.cols.append(r_cols.ravel())
        self.vals.append((r_vals / norm[:, None]).ravel())
        self.rhs.append(b / norm)
        self.count += len(b)

    def matrix(self, nv: int) -> tuple[csc_matrix, FloatArray]:
        r_all, c_all = np.concatenate(self.rows), np.concatenate(self.cols)
        v_all = np.concatenate(self.vals)
        keep = v_all != 0
        a = csc_matrix(
            coo_matrix((v_all[keep], (r_all[keep], c_all[keep])), shape=(self.count, nv))
        )
        return a, np.concatenate(self.rhs)


def equality_rows(
    frames: LegFrame, leg: IntArray, durations_s: FloatArray, continuity: int
) -> tuple[csc_matrix, FloatArray]:
    """Rest at both ends (derivatives 1-3 zero) and continuity of derivatives
    1..``continuity`` at every knot, as normalised rows A x = b over all 16 P variables
    (positions are eliminated, see :func:`eliminate`)."""
    t = durations_s
    p = len(t)
    rows = _Rows()
    for r in range(1, 4):
        for axis in (0, 1):
            rows.add(_var(0, np.arange(8), axis)[None, :], bz.start_row(r)[None, :], np.zeros(1))
            rows.add(_var(p - 1, np.arange(8), axis)[None, :], bz.end_row(r)[None, :], np.zeros(1))
    a = np.arange(p - 1)
    b = a + 1
    same = leg[a] == leg[b]
    ins = np.flatnonzero(same)
    cross = np.flatnonzero(~same)
    for r in range(1, continuity + 1):
        sa, sb = bz.continuity_scales(t[a], t[b], r)
        e_row, s_row = bz.end_row(r), bz.start_row(r)
        # within a leg: one frame, axis by axis
        if len(ins):
            for axis in (0, 1):
                c = np.concatenate(
                    [
                        _var(a[ins, None], np.arange(8), axis),
                        _var(b[ins, None], np.arange(8), axis),
                    ],
                    axis=1,
                )
                v = np.concatenate([sa[ins, None] * e_row, -sb[ins, None] * s_row], axis=1)
                rows.add(c, v, np.zeros(len(ins)))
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
                        blocks_c.append(_var(piece[cross, None], np.arange(8), axis))
                        blocks_v.append(
                            sign * scale[cross, None] * rot[:, w_axis, axis, None] * row[None, :]
                        )
                rows.add(
                    np.concatenate(blocks_c, axis=1),
                    np.concatenate(blocks_v, axis=1),
                    np.zeros(len(cross)),
                )
    return rows.matrix(16 * p)


def corridor_bounds(frames: LegFrame, leg: IntArray) -> tuple[FloatArray, FloatArray]:
    """(16 P,) lower and upper bounds: the corridor box of each piece's leg."""
    nv = 16 * len(leg)
    lb = np.empty(nv)
    ub = np.empty(nv)
    lb[0::2] = np.repeat(frames.u_bounds[leg, 0], 8)
    ub[0::2] = np.repeat(frames.u_bounds[leg, 1], 8)
    lb[1::2] = np.repeat(frames.n_bounds[leg, 0], 8)
    ub[1::2] = np.repeat(frames.n_bounds[leg, 1], 8)
    return lb, ub


def _straight_reference(
    leg: IntArray,
    durations_s: FloatArray,
    length_m: FloatArray,
    first: BoolArray,
    last: BoolArray,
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


@dataclass(frozen=True, slots=True)
class Elimination:
    """x = x_ref + Z y: the full variables from the reduced ones.

    The reference x_ref flies each leg straight at constant speed over its pieces' times:
    it meets the waypoints (each leg's first piece starts at (0, 0), its last ends at
    (L, 0)), which are then not variables, and it has zero snap, so the cost has no linear
    term and stays of order one. Within a leg, P_0 of a piece is P_7 of the one before:
    one variable.
    """

    z: csc_matrix  # (16 P, Y)
    x_ref: FloatArray  # (16 P,)
    own: BoolArray  # (16 P,) the full variables that are reduced variables themselves

    @property
    def y_ref(self) -> FloatArray:
        return self.x_ref[self.own]


def eliminate(frames: LegFrame, leg: IntArray, durations_s: FloatArray) -> Elimination:
    """The elimination of the waypoints and of positional continuity (see
    :class:`Elimination`)."""
    p = len(leg)
    nv = 16 * p
    first = np.r_[True, leg[1:] != leg[:-1]]
    last = np.r_[leg[1:] != leg[:-1], True]
    x_ref = _straight_reference(leg, durations_s, frames.length_m, first, last)
    fixed = np.zeros(nv, dtype=bool)
    for axis in (0, 1):
        fixed[_var(np.flatnonzero(first), 0, axis)] = True
        fixed[_var(np.flatnonzero(last), 7, axis)] = True
    a = np.arange(p - 1)
    ins = np.flatnonzero(leg[a] == leg[a + 1])
    source = np.arange(nv)
    for axis in (0, 1):
        source[_var(a[ins] + 1, 0, axis)] = _var(a[ins], 7, axis)
    own = (source == np.arange(nv)) & ~fixed
    reduced = np.full(nv, -1, dtype=np.int64)
    reduced[own] = np.arange(int(own.sum()))
    mapped = ~fixed
    z = csc_matrix(
        (np.ones(int(mapped.sum())), (np.flatnonzero(mapped), reduced[source[mapped]])),
        shape=(nv, int(own.sum())),
    )
    return Elimination(z, x_ref, own)


@dataclass(frozen=True, slots=True)
class ReducedSolve:
    y: FloatArray | None
    found: bool
    iterations: int
    solve_time_s: float


def solve_reduced(problem: qpsolvers.Problem, retry: bool) -> ReducedSolve:
    """piqp on the reduced problem, through :data:`SOLVER_LADDER` when ``retry``."""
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
    y = None if solution.x is None else np.asarray(solution.x)
    return ReducedSolve(y, bool(solution.found), iterations, solve)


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
    hess = snap_hessian(t)
    a_full, b_full = equality_rows(frames, leg, t, continuity)
    lb, ub = corridor_bounds(frames, leg)
    elim = eliminate(frames, leg, t)
    z, x_ref, own = elim.z, elim.x_ref, elim.own
    y_ref = elim.y_ref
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
    solved = solve_reduced(problem, retry)
    iterations, solve = solved.iterations, solved.solve_time_s
    if solved.y is None:
        return QPResult(None, "no solution", iterations, build, solve, np.inf, np.zeros(p, bool))
    y = solved.y
    # polish: the least-norm correction onto the equality rows (continuity to ~1e-14)
    y = y - a_eq.T @ splu(csc_matrix(a_eq @ a_eq.T)).solve(a_eq @ y - b_eq)
    x = z @ y + x_ref
    residual = float(np.max(np.abs(a_full @ x - b_full)))
    in_box = bool(np.all(x >= lb - 1e-7) and np.all(x <= ub + 1e-7))
    status = "solved"
    if not solved.found:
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
