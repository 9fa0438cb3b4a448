"""Paper section IV (route): the order the pieces are sprayed in and the legs between.

Within a piece the strips are flown back and forth (boustrophedon). A piece can be flown
four ways (first strip at either side, first strip in either direction), which fixes where
the vehicle enters and leaves it. The tour from home through every piece and back:

1. distances between every piece's possible entry/exit points and home are shortest
   paths in the transit space (:mod:`sprayplan.transit`), not straight lines;
2. up to :data:`EXACT_TOUR_PIECES` pieces, the optimal tour (Held-Karp dynamic program
   over subsets of pieces and their four ways);
3. beyond, nearest neighbour from home, then 2-opt (reversing a run of pieces also
   reverses how each is flown), or-opt (moving one piece) and an exact choice of the
   four ways for the current order (a Viterbi pass), repeated until none improves.

Every leg is tagged SPRAY (a strip's path) or TRANSIT (turns between strips and flights
between pieces, home and back) and carries its corridor: the rectangle of half-width c
around the leg, extended by c past each end (see :mod:`sprayplan.regions`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from sprayplan.errors import PlanningError
from sprayplan.sweep import StripPath
from sprayplan.transit import Paths, TransitGraph

FloatArray = npt.NDArray[np.float64]
LegKind = Literal["SPRAY", "TRANSIT"]

#: Up to this many pieces the tour is solved exactly (Held-Karp over pieces x variants:
#: 2^n * (4n)^2 work, about 0.1 s at 10).
EXACT_TOUR_PIECES = 10
#: Variants of flying a piece: (strips in reverse order, first strip flown backwards).
VARIANTS: tuple[tuple[bool, bool], ...] = (
    (False, False),
    (False, True),
    (True, False),
    (True, True),
)


@dataclass(frozen=True, slots=True, eq=False)
class Leg:
    """A straight leg of the route and its corridor (local ENU metres)."""

    kind: LegKind
    start_m: FloatArray  # (2,)
    end_m: FloatArray  # (2,)
    corridor_m: FloatArray  # (4, 2), counter-clockwise
    piece: int  # the piece it sprays or turns in; -1 between pieces
    strip: int  # the strip it sprays; -1 for transits

    @property
    def length_m(self) -> float:
        return float(np.hypot(*(self.end_m - self.start_m)))


@dataclass(frozen=True, slots=True, eq=False)
class PieceRoute:
    """A piece's strips in the order flown, each with its direction."""

    piece: int
    strips: tuple[StripPath, ...]
    variant: int

    def flown(self) -> list[tuple[int, FloatArray]]:
        """(strip index, path in flying direction) in flying order."""
        reverse_order, first_back = VARIANTS[self.variant]
        order = [k for k, s in enumerate(self.strips) if len(s.path_m)]
        if reverse_order:
            order = order[::-1]
        out = []
        for n, k in enumerate(order):
            path = self.strips[k].path_m
            back = first_back ^ (n % 2 == 1)
            out.append((k, path[::-1] if back else path))
        return out


@dataclass(frozen=True, slots=True, eq=False)
class Route:
    """The whole route: legs from home through every piece and back."""

    home_m: FloatArray
    legs: tuple[Leg, ...]
    pieces: tuple[PieceRoute, ...]  # in flying order

    @property
    def waypoints_m(self) -> FloatArray:
        """(N, 2): home, then the end of every leg."""
        return np.vstack([self.home_m, *[leg.end_m for leg in self.legs]])

    def length_m(self, kind: LegKind | None = None) -> float:
        return float(sum(leg.length_m for leg in self.legs if kind is None or leg.kind == kind))


def corridor(a: FloatArray, b: FloatArray, half_width_m: float) -> FloatArray:
    """Rectangle of half-width c around a-b, extended by c past each end (CCW corners)."""
    d = b - a
    length = float(np.hypot(*d))
    u = d / length if length > 0 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    c = half_width_m
    return np.array([a - c * u - c * n, b + c * u - c * n, b + c * u + c * n, a - c * u + c * n])


def _ends(strips: tuple[StripPath, ...]) -> FloatArray:
    """(4, 2): start and end of the first and of the last flyable strip."""
    paths = [s.path_m for s in strips if len(s.path_m)]
    return np.array([paths[0][0], paths[0][-1], paths[-1][0], paths[-1][-1]])


def _variant_ends(strips: tuple[StripPath, ...]) -> tuple[list[tuple[int, int]], list[float]]:
    """Per variant: (entry corner, exit corner) indices into :func:`_ends`, and turn length."""
    ends: list[tuple[int, int]] = []
    turns: list[float] = []
    count = sum(1 for s in strips if len(s.path_m))
    for v in range(4):
        flown = PieceRoute(-1, strips, v).flown()
        reverse_order, first_back = VARIANTS[v]
        entry = (2 if reverse_order else 0) + (1 if first_back else 0)
        last_back = first_back ^ ((count - 1) % 2 == 1)
        exit_ = (0 if reverse_order else 2) + (0 if last_back else 1)
        ends.append((entry, exit_))
        turns.append(
            float(sum(np.hypot(*(b[0] - a[-1])) for (_, a), (_, b) in itertools.pairwise(flown)))
        )
    return ends, turns


class _Tour:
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


def plan_route(
    home_m: FloatArray,
    pieces: list[tuple[StripPath, ...]],
    graph: TransitGraph,
    corridor_half_width_m: float,
    names: list[str] | None = None,
) -> Route:
    """The tour from home through every piece with a flyable strip, and its legs."""
    home = np.asarray(home_m, dtype=np.float64)
    if not graph.contains(home[None, :])[0]:
        raise PlanningError(
            f"home {home.tolist()} is too close to an obstacle or the field edge for the "
            "vehicle's clearance and corridor; move it further in"
        )
    flyable = [p for p, strips in enumerate(pieces) if any(len(s.path_m) for s in strips)]
    corners = [_ends(pieces[p]) for p in flyable]
    points = np.vstack([home[None, :], *corners]) if corners else home[None, :]
    paths = graph.solve(points)
    unreachable = [k for k in range(len(flyable)) if not np.isfinite(paths.dist_m[0, 1 + 4 * k])]
    if unreachable:
        p = flyable[unreachable[0]]
        label = names[p] if names else f"piece {p}"
        raise PlanningError(
            f"no obstacle-free path from home to {label} "
            f"(near {np.round(corners[unreachable[0]][0], 1).tolist()}); "
            "the obstacles and clearances cut it off: move home or reduce obstacle_clearance_m"
        )
    ends_turns = [_variant_ends(pieces[p]) for p in flyable]
    tour = _Tour(
        paths.dist_m,
        [e for e, _ in ends_turns],
        np.array([t for _, t in ends_turns]).reshape(-1, 4),
    )
    order, var = tour.solve()
    routes = [
        PieceRoute(flyable[k], pieces[flyable[k]], v) for k, v in zip(order, var, strict=True)
    ]
    legs = _legs(home, routes, order, paths, graph, corridor_half_width_m)
    return Route(home, tuple(legs), tuple(routes))


def _legs(
    home: FloatArray,
    routes: list[PieceRoute],
    order: list[int],
    paths: Paths,
    graph: TransitGraph,
    c: float,
) -> list[Leg]:
    legs: list[Leg] = []

    def transit(a: FloatArray, b: FloatArray, piece: int, via: FloatArray | None = None) -> None:
        if np.array_equal(a, b):
            return
        pts = via if via is not None else graph.path(a, b)
        if pts is None:
            raise PlanningError(
                f"no obstacle-free path from {np.round(a, 2).tolist()} to {np.round(b, 2).tolist()}"
            )
        for s, e in itertools.pairwise(pts):
            legs.append(Leg("TRANSIT", s, e, corridor(s, e, c), piece, -1))

    at, at_id = home, 0
    for route, k in zip(routes, order, strict=True):
        flown = route.flown()
        first = flown[0][1][0]
        entry_id = 1 + 4 * k + _corner_of(paths.points[1 + 4 * k : 5 + 4 * k], first)
        transit(at, first, -1, paths.path(at_id, entry_id))
        for n, (strip, path) in enumerate(flown):
            if n:
                transit(legs[-1].end_m, path[0], route.piece)
            pts = path if len(path) > 1 else np.vstack([path, path])
            for s, e in itertools.pairwise(pts):
                legs.append(Leg("SPRAY", s, e, corridor(s, e, c), route.piece, strip))
        at = flown[-1][1][-1]
        at_id = 1 + 4 * k + _corner_of(paths.points[1 + 4 * k : 5 + 4 * k], at)
    transit(at, home, -1, paths.path(at_id, 0) if at_id else None)
    return legs


def _corner_of(corners: FloatArray, p: FloatArray) -> int:
    return int(np.argmin(np.hypot(*(corners - p).T)))
