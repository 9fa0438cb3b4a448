"""The order the pieces are flown in and which way each is flown: a small tour problem.

A piece can be flown four ways (first strip at either side, first strip in either
direction), which fixes where the vehicle enters and leaves it. Given the shortest-path
distances between home and every piece's corners:

1. up to :data:`EXACT_TOUR_PIECES` pieces, the optimal tour (Held-Karp dynamic program
   over subsets of pieces and their four ways);
2. beyond, nearest neighbour from home, then 2-opt (reversing a run of pieces also
   reverses how each is flown), or-opt (moving one piece) and an exact choice of the
   four ways for the current order (a Viterbi pass), repeated until none improves.
"""

from __future__ import annotations

import numpy as np

from sprayplan.arrays import FloatArray

#: Up to this many pieces the tour is solved exactly (Held-Karp over pieces x variants:
#: 2^n * (4n)^2 work, about 0.1 s at 10).
EXACT_TOUR_PIECES = 10


class Tour:
    """Order and variants of the pieces, with the cost model of the module docstring.

    Points: 0 is home, 1 + 4 p + corner are piece p's corners. A tour is an order of the
    pieces and a variant per piece; its cost is every transit plus every piece's turns.
    """

    def __init__(self, dist: FloatArray, ends: list[list[tuple[int, int]]], turns: FloatArray):
        self.dist = dist
        m = len(ends)
        base = 1 + 4 * np.arange(m)[:, None]
        self.entry_id = base + np.array([[e for e, _ in v] for v in ends], dtype=np.int64).reshape(
            m, 4
        )
        self.exit_id = base + np.array([[x for _, x in v] for v in ends], dtype=np.int64).reshape(
            m, 4
        )
        self.turns = np.asarray(turns, dtype=np.float64).reshape(m, 4)
        # the variant flying the same path backwards (entry and exit swapped)
        self.reverse = np.tile(np.arange(4), (m, 1))
        for p in range(m):
            for v in range(4):
                for w in range(4):
                    if (
                        self.entry_id[p, w] == self.exit_id[p, v]
                        and self.exit_id[p, w] == self.entry_id[p, v]
                        and abs(self.turns[p, w] - self.turns[p, v]) < 1e-9
                    ):
                        self.reverse[p, v] = w
                        break

    @property
    def size(self) -> int:
        return len(self.turns)

    def cost(self, order: list[int], var: list[int]) -> float:
        if not order:
            return 0.0
        o, v = np.asarray(order), np.asarray(var)
        starts = np.r_[0, self.exit_id[o, v]]
        ends = np.r_[self.entry_id[o, v], 0]
        return float(self.dist[starts, ends].sum() + self.turns[o, v].sum())

    def nearest_neighbour(self) -> tuple[list[int], list[int]]:
        left = np.ones(self.size, dtype=bool)
        order: list[int] = []
        var: list[int] = []
        at = 0
        for _ in range(self.size):
            cost = self.dist[at, self.entry_id] + self.turns
            cost[~left] = np.inf
            p, v = np.unravel_index(int(np.argmin(cost)), cost.shape)
            order.append(int(p))
            var.append(int(v))
            left[p] = False
            at = int(self.exit_id[p, v])
        return order, var

    def best_variants(self, order: list[int]) -> list[int]:
        """Exact best variants for a fixed order (dynamic programming over 4 states)."""
        m = len(order)
        if m == 0:
            return []
        first = order[0]
        cost = self.dist[0, self.entry_id[first]] + self.turns[first]
        back = np.zeros((m, 4), dtype=np.int64)
        for k in range(1, m):
            p, q = order[k - 1], order[k]
            total = cost[:, None] + self.dist[self.exit_id[p][:, None], self.entry_id[q][None, :]]
            back[k] = np.argmin(total, axis=0)
            cost = total[back[k], np.arange(4)] + self.turns[q]
        cost = cost + self.dist[self.exit_id[order[-1]], 0]
        var = [int(np.argmin(cost))]
        for k in range(m - 1, 0, -1):
            var.append(int(back[k, var[-1]]))
        return var[::-1]

    def two_opt(self, order: list[int], var: list[int]) -> tuple[list[int], list[int], bool]:
        """One pass of 2-opt, all second cut points of a first cut at once."""
        improved = False
        m = len(order)
        d = self.dist
        for i in range(m - 1):
            o, v = np.asarray(order), np.asarray(var)
            entry, exit_ = self.entry_id[o, v], self.exit_id[o, v]
            before = exit_[i - 1] if i > 0 else 0
            j = np.arange(i + 1, m)
            after = np.where(j + 1 < m, entry[np.minimum(j + 1, m - 1)], 0)
            old = d[before, entry[i]] + d[exit_[j], after]
            new = d[before, exit_[j]] + d[entry[i], after]
            gain = old - new
            k = int(np.argmax(gain))
            if gain[k] > 1e-9:
                jj = int(j[k])
                seg = list(range(i, jj + 1))[::-1]
                order[i : jj + 1] = [int(o[s]) for s in seg]
                var[i : jj + 1] = [int(self.reverse[o[s], v[s]]) for s in seg]
                improved = True
        return order, var, improved

    def or_opt(self, order: list[int], var: list[int]) -> tuple[list[int], list[int], bool]:
        """Move single pieces to their best other gap and variant (one pass)."""
        improved = False
        d = self.dist
        k = 0
        while k < len(order):
            m = len(order)
            o, v = np.asarray(order), np.asarray(var)
            entry, exit_ = self.entry_id[o, v], self.exit_id[o, v]
            p = int(o[k])
            prev = exit_[k - 1] if k > 0 else 0
            nxt = entry[k + 1] if k + 1 < m else 0
            gain = d[prev, entry[k]] + self.turns[p, v[k]] + d[exit_[k], nxt] - d[prev, nxt]
            keep = np.r_[0:k, k + 1 : m]
            a = np.r_[0, exit_[keep]]  # gap g runs from a[g] to b[g]
            b = np.r_[entry[keep], 0]
            ins = (
                d[a[:, None], self.entry_id[p][None, :]]
                + self.turns[p][None, :]
                + d[self.exit_id[p][None, :], b[:, None]]
                - d[a, b][:, None]
            )
            g, w = np.unravel_index(int(np.argmin(ins)), ins.shape)
            if ins[g, w] < gain - 1e-9:
                rest_o, rest_v = [order[i] for i in keep], [var[i] for i in keep]
                order = [*rest_o[:g], p, *rest_o[g:]]
                var = [*rest_v[:g], int(w), *rest_v[g:]]
                improved = True
            k += 1
        return order, var, improved

    def held_karp(self) -> tuple[list[int], list[int]]:
        """The optimal tour by dynamic programming over subsets (pieces x variants)."""
        m = self.size
        if m == 0:
            return [], []
        states = np.arange(4 * m)
        piece, variant = states // 4, states % 4
        entry, exit_ = self.entry_id.reshape(-1), self.exit_id.reshape(-1)
        step = self.dist[exit_[:, None], entry[None, :]] + self.turns.reshape(-1)[None, :]
        full = (1 << m) - 1
        dp = np.full((1 << m, 4 * m), np.inf)
        parent = np.full((1 << m, 4 * m), -1, dtype=np.int64)
        for p in range(m):
            dp[1 << p, 4 * p : 4 * p + 4] = self.dist[0, entry[4 * p : 4 * p + 4]] + self.turns[p]
        for subset in range(1, full):
            cur = dp[subset]
            if not np.isfinite(cur).any():
                continue
            total = cur[:, None] + step  # (from state, to state)
            arg = np.argmin(total, axis=0)
            val = total[arg, states]
            for q in range(m):
                if subset >> q & 1:
                    continue
                nxt = subset | (1 << q)
                sl = slice(4 * q, 4 * q + 4)
                better = val[sl] < dp[nxt, sl]
                dp[nxt, sl] = np.where(better, val[sl], dp[nxt, sl])
                parent[nxt, sl] = np.where(better, arg[sl], parent[nxt, sl])
        last = int(np.argmin(dp[full] + self.dist[exit_, 0]))
        seq = []
        subset = full
        while last >= 0:
            seq.append(last)
            prev = int(parent[subset, last])
            subset &= ~(1 << int(piece[last]))
            last = prev
        seq.reverse()
        return [int(piece[s]) for s in seq], [int(variant[s]) for s in seq]

    def solve(self) -> tuple[list[int], list[int]]:
        """Optimal for up to :data:`EXACT_TOUR_PIECES` pieces, else the heuristics."""
        if self.size <= EXACT_TOUR_PIECES:
            return self.held_karp()
        return self.improve(*self.nearest_neighbour())

    def improve(self, order: list[int], var: list[int]) -> tuple[list[int], list[int]]:
        """2-opt, or-opt and exact variants, repeated until none improves."""
        best = self.cost(order, var)
        for _ in range(50):
            order, var, _ = self.two_opt(order, var)
            order, var, _ = self.or_opt(order, var)
            var = self.best_variants(order)
            cost = self.cost(order, var)
            if cost >= best - 1e-9:
                break
            best = cost
        return order, var
