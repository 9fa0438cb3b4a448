"""Degree-7 Bernstein pieces in normalised time: the algebra every solver here shares.

A piece is 8 control points P_0..P_7 over tau in [0, 1], t = t0 + T tau. Working with
control points (not monomials in absolute time, whose conditioning is hopeless) gives:

- derivatives as forward differences: d^r x / dt^r is a degree 7-r Bernstein curve with
  control points (7! / (7-r)!) Delta^r P_j / T^r;
- end values from the first or last r+1 control points only (continuity rows are short);
- the convex-hull property: a piece lies in the convex hull of its control points, so
  control points in a convex corridor certify the whole curve, and derivative control
  points bound speed and acceleration (the norm is convex);
- the snap cost integral(|x''''|^2 dt) = (840^2 / T^7) * Delta^4 P^T G Delta^4 P with the
  Gram matrix G of the cubic Bernstein basis, exact.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from sprayplan.arrays import FloatArray

DEGREE = 7
NCP = DEGREE + 1


@cache
def difference_matrix(r: int, n: int = DEGREE) -> FloatArray:
    """(n+1-r, n+1): Delta^r P_j for j = 0..n-r (no factorial factor)."""
    d = np.eye(n + 1)
    for _ in range(r):
        d = d[1:] - d[:-1]
    return d


def falling(n: int, r: int) -> float:
    """n! / (n - r)!"""
    return float(math.perm(n, r))


@cache
def start_row(r: int) -> FloatArray:
    """(8,): d^r/dtau^r at tau = 0 as a combination of the control points."""
    return np.asarray(falling(DEGREE, r) * difference_matrix(r)[0])


@cache
def end_row(r: int) -> FloatArray:
    """(8,): d^r/dtau^r at tau = 1 as a combination of the control points."""
    return np.asarray(falling(DEGREE, r) * difference_matrix(r)[-1])


@cache
def gram(n: int) -> FloatArray:
    """Integral over [0, 1] of B_i,n B_j,n."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    comb = np.vectorize(math.comb)
    return np.asarray(comb(n, i) * comb(n, j) / ((2 * n + 1) * comb(2 * n, i + j)), dtype=float)


@cache
def snap_hessian_unit() -> FloatArray:
    """(8, 8) H with snap cost = x^T H x / T^7 for one axis of a piece of duration 1."""
    d4 = falling(DEGREE, 4) * difference_matrix(4)
    return np.asarray(d4.T @ gram(DEGREE - 4) @ d4)


def basis(tau: FloatArray, n: int) -> FloatArray:
    """(len(tau), n+1) Bernstein basis values of degree n."""
    tau = np.asarray(tau, dtype=np.float64)[:, None]
    j = np.arange(n + 1)[None, :]
    comb = np.array([math.comb(n, k) for k in range(n + 1)], dtype=float)[None, :]
    return np.asarray(comb * tau**j * (1.0 - tau) ** (n - j))


def derivative_points(cp: FloatArray, durations_s: FloatArray, r: int) -> FloatArray:
    """(P, 8-r, D) control points of the r-th time derivative of each piece."""
    d = difference_matrix(r)
    scale = falling(DEGREE, r) / durations_s**r
    return np.asarray(np.einsum("kj,pjd->pkd", d, cp) * scale[:, None, None])


@cache
def to_monomial(n: int = DEGREE) -> FloatArray:
    """(n+1, n+1) M with monomial coefficients c = M P (c_k multiplies tau^k)."""
    m = np.zeros((n + 1, n + 1))
    for j in range(n + 1):
        for k in range(j, n + 1):
            m[k, j] = math.comb(n, j) * math.comb(n - j, k - j) * (-1) ** (k - j)
    return m


def _real_roots_in_unit(coeffs: FloatArray) -> FloatArray:
    """Real roots in [0, 1] of many polynomials at once (monomial, low -> high).

    Returns (P, m) with NaN where there is no root. Batched companion eigenvalues; leading
    zeros (lower actual degree) are handled by scaling, not by dropping.
    """
    p, n1 = coeffs.shape
    m = n1 - 1
    if m < 1:
        return np.full((p, 0), np.nan)
    lead = coeffs[:, -1:]
    scale = np.max(np.abs(coeffs), axis=1, keepdims=True)
    scale[scale == 0] = 1.0
    tiny = np.abs(lead) <= 1e-12 * scale
    out = np.full((p, m), np.nan)
    ok = ~tiny[:, 0]
    if ok.any():
        c = coeffs[ok] / lead[ok]
        comp = np.zeros((int(ok.sum()), m, m))
        comp[:, 1:, :-1] = np.eye(m - 1)
        comp[:, :, -1] = -c[:, :-1]
        roots = np.linalg.eigvals(comp)
        real = np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots.real))
        r = np.where(real, roots.real, np.nan)
        r[(r < -1e-12) | (r > 1 + 1e-12)] = np.nan
        out[ok] = np.clip(r, 0.0, 1.0)
    if (~ok).any():  # lower degree: recurse on the rest
        sub = _real_roots_in_unit(coeffs[~ok, :-1])
        out[np.flatnonzero(~ok)[:, None], np.arange(sub.shape[1])[None, :]] = sub
    return out


def extremes(poly: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Exact (min, max) over tau in [0, 1] of many polynomials (P, n+1) (monomial)."""
    n1 = poly.shape[1]
    k = np.arange(1, n1)
    dcoef = poly[:, 1:] * k[None, :]
    roots = _real_roots_in_unit(dcoef)
    cand = np.concatenate([np.zeros((len(poly), 1)), np.ones((len(poly), 1)), roots], axis=1)
    safe = np.nan_to_num(cand, nan=0.0)
    vals = np.zeros_like(safe)
    for power in range(n1 - 1, -1, -1):  # Horner over all candidates at once
        vals = vals * safe + poly[:, power : power + 1]
    vals = np.where(np.isnan(cand), np.nan, vals)
    return np.nanmin(vals, axis=1), np.nanmax(vals, axis=1)


def squared_norm_poly(cp: FloatArray) -> FloatArray:
    """(P, 2n+1) monomial coefficients of |x(tau)|^2 for (P, n+1, D) Bernstein pieces."""
    n = cp.shape[1] - 1
    mono = np.einsum("kj,pjd->pkd", to_monomial(n), cp)  # (P, n+1, D)
    out = np.zeros((cp.shape[0], 2 * n + 1))
    for d in range(cp.shape[2]):
        c = mono[:, :, d]
        for i in range(n + 1):
            out[:, i : i + n + 1] += c[:, i : i + 1] * c
    return out


def continuity_scales(t_a: FloatArray, t_b: FloatArray, r: int) -> tuple[FloatArray, FloatArray]:
    """Row factors (m / T_a)^r, (m / T_b)^r with m = min(T_a, T_b): entries stay <= 1."""
    m = np.minimum(t_a, t_b)
    return (m / t_a) ** r, (m / t_b) ** r
