"""Minimum convex partition of a simple polygon (no holes) by dynamic programming.

Keil's dynamic program (J. M. Keil, "Decomposing a polygon into simpler components",
1985), in the form used here. Vertices 0..n-1 run counter-clockwise; for every valid
diagonal or edge (i, j), i < j, the sub-polygon P(i, j) is v_i, v_i+1, ..., v_j closed by
(j, i). In any convex partition of P(i, j) the *base piece* B holds the closing edge; let
a be the vertex after i on B. Cutting the triangle (i, a, j) off B leaves either nothing
(B is that triangle) or the base piece of a partition of P(a, j); P(i, a) is partitioned on
its own. So

    W(i, j) = min over a of  W(i, a) + W(a, j) + (0 if the triangle merges with the base
                                                   piece of P(a, j), else 1)

and the triangle merges with a base piece whose vertex after a is a' and whose vertex
before j is b' exactly when the turns i -> a -> a' and b' -> j -> i are not right turns.

Two facts keep this exact with little state:

- Only minimum partitions of each P(i, j) need keeping: one with a piece more can save at
  most that piece by merging, and the bare triangle (i, a, j), which always merges no
  worse, already gives the same count.
- Of those, only the Pareto-best pairs (a, b) matter (a small angle at i, a small angle at
  j), since a merge tests each end separately and monotonically.

For each finished P(i, j) the merge test against every possible parent vertex p is done
at once with numpy, so the main loop does O(1) vector operations per diagonal: O(n^2)
iterations, O(n^3) work in all, and O(n^3) bytes (about 4 MB at n = 150).
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt
from shapely.geometry import Polygon

from sprayplan.arrays import FloatArray, IntArray
from sprayplan.planning.decompose.diagonals import Vertices, candidate_diagonals

#: Turns with |cross| below this (relative to the squared polygon size) count as straight:
#: an angle of exactly 180 degrees keeps a piece convex.
TURN_EPS = 1e-12

#: Above this many vertices the dynamic program (O(n^3) time and bytes) would take well
#: over a second; the fast method is used instead, with a note.
DP_MAX_VERTICES = 260

Pairs = tuple[IntArray, IntArray, IntArray, IntArray, IntArray]  # a, b, kind, vertex, k
FRONT, BACK = 0, 1


def _turn(u: FloatArray, v: FloatArray, w: FloatArray) -> FloatArray:
    """z of (v - u) x (w - v): positive for a left turn u -> v -> w, broadcasting."""
    return np.asarray(
        (v[..., 0] - u[..., 0]) * (w[..., 1] - v[..., 1])
        - (v[..., 1] - u[..., 1]) * (w[..., 0] - v[..., 0])
    )


def _angle_from(origin: FloatArray, ref: FloatArray, pts: FloatArray) -> FloatArray:
    """Counter-clockwise angle from origin->ref to origin->pts, in [0, 2 pi)."""
    d = pts - origin
    r = ref - origin
    return np.asarray(np.mod(np.arctan2(d[..., 1], d[..., 0]) - np.arctan2(r[1], r[0]), 2 * np.pi))


def extended_chords(
    xy: FloatArray, valid: npt.NDArray[np.bool_], eps: float
) -> npt.NDArray[np.bool_]:
    """``valid`` plus edges plus straight chords made of collinear edges and diagonals.

    A chord (x, y) that runs straight through vertices outside x..y (each step an edge or a
    diagonal) still closes a simple sub-polygon P(x, y); pieces with a 180-degree corner on
    a cut need it (two reflex corners joined along the line of their edges, as in a plus
    sign, is the common case).
    """
    n = len(xy)
    ext = valid.copy()
    idx = np.arange(n)
    ext[idx[:-1], idx[1:]] = True
    ext[0, n - 1] = True

    def step_ok(u: int, w: int) -> bool:
        """Sub-segment u -> w (towards y) walked w -> u by the sub-polygon's closing side."""
        lo, hi = min(u, w), max(u, w)
        if hi - lo == 1 or (lo == 0 and hi == n - 1):
            return (w + 1) % n == u  # an edge, walked in the polygon's own direction
        return bool(valid[lo, hi])

    for x in range(n - 2):
        ys = np.arange(x + 2, n)
        ys = ys[~ext[x, ys]]
        if len(ys) == 0:
            continue
        ys = ys[np.any(xy[ys] != xy[x], axis=1)]  # a bridged ring repeats points
        if len(ys) == 0:
            continue
        d = xy[ys] - xy[x]  # (m, 2)
        rel = xy[None, :, :] - xy[x]  # (1, n, 2)
        length2 = np.einsum("ij,ij->i", d, d)[:, None]
        cross = d[:, None, 0] * rel[..., 1] - d[:, None, 1] * rel[..., 0]
        t = (d[:, None, 0] * rel[..., 0] + d[:, None, 1] * rel[..., 1]) / length2
        on = (np.abs(cross) <= eps * np.sqrt(length2)) & (t > 1e-9) & (t < 1 - 1e-9)
        for row in np.flatnonzero(on.any(axis=1)):
            y = int(ys[row])
            mids = np.flatnonzero(on[row])
            if np.any((mids > x) & (mids < y)):
                continue
            chain = [x, *mids[np.argsort(t[row, mids])].tolist(), y]
            if all(step_ok(u, w) for u, w in itertools.pairwise(chain)):
                ext[x, y] = True
    return ext


def minimum_convex_diagonals(
    xy: FloatArray, valid: npt.NDArray[np.bool_]
) -> list[tuple[int, int]] | None:
    """Cuts of a minimum convex partition (diagonals, possibly through straight vertices).

    ``xy`` (n, 2) is the counter-clockwise ring without its closing point and without
    collinear vertices; ``valid[i, j]`` (i < j) says whether segment (i, j) is a diagonal:
    inside the polygon, touching its boundary only at i and j.
    """
    n = len(xy)
    scale = float(np.ptp(xy, axis=0).max())
    eps = TURN_EPS * scale * scale
    ext = extended_chords(xy, valid, TURN_EPS * scale)
    big = n + 1
    w = np.full((n, n), big, dtype=np.int64)
    idx = np.arange(n - 1)
    w[idx, idx + 1] = 0
    # merge_f[p, i, j]: triangle (p, i, j) merges with a best base piece of P(i, j) along
    # (i, j); merge_b[i, j, q]: triangle (i, j, q) does. *_k: which pair (the best one).
    merge_f = np.zeros((n, n, n), dtype=bool)
    merge_b = np.zeros((n, n, n), dtype=bool)
    k_f = np.zeros((n, n, n), dtype=np.int16)
    k_b = np.zeros((n, n, n), dtype=np.int16)
    pairs: dict[tuple[int, int], Pairs] = {}

    for gap in range(2, n):
        for i in range(0, n - gap):
            j = i + gap
            if not ext[i, j]:
                continue
            top = i == 0 and j == n - 1
            mid = np.arange(i + 1, j)
            mid = mid[ext[i, mid] & ext[mid, j]]
            # front: cut triangle (i, a, j) off the base piece
            a = mid
            merged = merge_f[i, a, j]
            tri = _turn(xy[i], xy[a], xy[j])
            degenerate = (np.abs(tri) <= eps) & (
                np.einsum("ij,j->i", xy[a] - xy[i], xy[j] - xy[i]) < 0
            )
            cnt_f = w[i, a] + w[a, j] + 1 - merged
            cnt_f[degenerate & ~merged] = big
            kf = np.where(merged, k_f[i, a, j].astype(np.int64), -1)
            # back: cut triangle (i, b, j), merging with P(i, b)'s base piece
            bb = mid[merge_b[i, mid, j]]
            kb = k_b[i, bb, j].astype(np.int64)
            cnt_b = w[i, bb] + w[bb, j]
            best = int(min(cnt_f.min(initial=big), cnt_b.min(initial=big)))
            if best >= big:
                continue
            w[i, j] = best
            sf, sb = np.flatnonzero(cnt_f == best), np.flatnonzero(cnt_b == best)
            if top:
                sf, sb = sf[:1], sb[: 1 - len(sf[:1])]
            pa = np.concatenate(
                [
                    a[sf],
                    [int(pairs[(i, int(x))][0][k]) for x, k in zip(bb[sb], kb[sb], strict=True)],
                ]
            ).astype(np.int64)
            pb = np.concatenate(
                [
                    [
                        int(pairs[(int(x), j)][1][k]) if k >= 0 else int(x)
                        for x, k in zip(a[sf], kf[sf], strict=True)
                    ],
                    bb[sb],
                ]
            ).astype(np.int64)
            kind = np.concatenate([np.full(len(sf), FRONT), np.full(len(sb), BACK)])
            vert = np.concatenate([a[sf], bb[sb]])
            kk = np.concatenate([kf[sf], kb[sb]])
            # Pareto filter: large alpha (small angle at i), small beta (small angle at j).
            alpha = _angle_from(xy[i], xy[i + 1], xy[pa])
            beta = _angle_from(xy[j], xy[i], xy[pb])
            order = np.lexsort((beta, -alpha))
            beta_sorted = beta[order]
            prior = np.minimum.accumulate(beta_sorted)
            keep = np.ones(len(order), dtype=bool)
            keep[1:] = beta_sorted[1:] < prior[:-1]
            order = order[keep]
            pa, pb, alpha, beta = pa[order], pb[order], alpha[order], beta[order]
            pairs[(i, j)] = (pa, pb, kind[order], vert[order], kk[order])
            if top:
                break
            # merge tests against every parent triangle, at once
            p = np.arange(0, i)
            p = p[ext[p, i] & ext[p, j]]
            if len(p):
                ok = (_turn(xy[p][:, None], xy[i][None, None], xy[pa][None, :]) >= -eps) & (
                    _turn(xy[pb][None, :], xy[j][None, None], xy[p][:, None]) >= -eps
                )
                merge_f[p, i, j] = ok.any(axis=1)
                k_f[p, i, j] = np.argmin(np.where(ok, beta[None, :], np.inf), axis=1)
            q = np.arange(j + 1, n)
            q = q[ext[i, q] & ext[j, q]]
            if len(q):
                ok = (_turn(xy[pb][None, :], xy[j][None, None], xy[q][:, None]) >= -eps) & (
                    _turn(xy[q][:, None], xy[i][None, None], xy[pa][None, :]) >= -eps
                )
                merge_b[i, j, q] = ok.any(axis=1)
                k_b[i, j, q] = np.argmax(np.where(ok, alpha[None, :], -np.inf), axis=1)

    if (0, n - 1) not in pairs:
        return None  # only on degenerate input (a bridged ring the cuts cannot close)
    return _reconstruct(n, pairs)


def _reconstruct(n: int, pairs: dict[tuple[int, int], Pairs]) -> list[tuple[int, int]]:
    """Walk the stored choices from P(0, n-1) back to the cuts they used."""

    def is_cut(i: int, j: int) -> bool:
        return j - i >= 2 and not (i == 0 and j == n - 1)

    chosen: list[tuple[int, int]] = []
    stack = [(0, n - 1, 0)]
    while stack:
        i, j, k = stack.pop()
        if not is_cut(i, j) and not (i == 0 and j == n - 1):
            continue
        _, _, kind, vert, kk = pairs[(i, j)]
        v, mk = int(vert[k]), int(kk[k])
        if kind[k] == FRONT:
            if is_cut(i, v):
                chosen.append((i, v))
                stack.append((i, v, 0))
            if mk >= 0:
                stack.append((v, j, mk))
            elif is_cut(v, j):
                chosen.append((v, j))
                stack.append((v, j, 0))
        else:
            stack.append((i, v, mk))
            if is_cut(v, j):
                chosen.append((v, j))
                stack.append((v, j, 0))
    return sorted(chosen)


def dynamic_program(verts: Vertices, poly: Polygon) -> list[tuple[int, int]] | None:
    """Keil's program over every diagonal of a (possibly bridged) single ring."""
    n = len(verts.xy)
    every = candidate_diagonals(verts, poly, None)
    valid = np.zeros((n, n), dtype=bool)
    valid[every[:, 0], every[:, 1]] = True
    return minimum_convex_diagonals(verts.xy, valid)
