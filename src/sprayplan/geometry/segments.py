"""Vectorised segment predicates shared by validation and decomposition."""

from __future__ import annotations

import numpy as np

from sprayplan.arrays import BoolArray, FloatArray


def cross(o: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """z of (a - o) x (b - o), broadcast over leading axes: > 0 when o, a, b turn left."""
    return np.asarray(
        (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1])
        - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])
    )


def segments_touch(
    p: FloatArray, q: FloatArray, r: FloatArray, s: FloatArray, eps: float = 0.0
) -> BoolArray:
    """Closed segments pq and rs meet (cross, touch or overlap), broadcast.

    ``eps`` widens both tests: orientation products up to eps * (lengths)^2 count as zero
    and bounding boxes are grown by eps, so near-touches count as touches.
    """
    d1, d2 = cross(r, s, p), cross(r, s, q)
    d3, d4 = cross(p, q, r), cross(p, q, s)
    scale = eps * (np.abs(q - p).sum(axis=-1) + np.abs(s - r).sum(axis=-1)) ** 2
    straddle = (d1 * d2 <= scale) & (d3 * d4 <= scale)
    # collinear segments pass the orientation test whether or not they overlap
    boxes = np.all(
        (np.maximum(p, q) >= np.minimum(r, s) - eps) & (np.minimum(p, q) <= np.maximum(r, s) + eps),
        axis=-1,
    )
    return np.asarray(straddle & boxes)


def segments_cross(p: FloatArray, q: FloatArray, r: FloatArray, s: FloatArray) -> BoolArray:
    """pq and rs cross at a point interior to both (touching does not count), broadcast."""
    d1, d2 = cross(r, s, p), cross(r, s, q)
    d3, d4 = cross(p, q, r), cross(p, q, s)
    return np.asarray((d1 * d2 < 0) & (d3 * d4 < 0))


def distance_near(
    track: FloatArray, centres: np.ndarray, points: FloatArray, reach: int
) -> FloatArray:
    """(n,) distance of each point from the polyline ``track`` (K >= 2, 2) within ``reach``
    segments either side of its vertex ``centres[i]`` (a track that comes back near itself,
    a lawnmower's next strip, is not mistaken for the part being flown)."""
    offsets = np.arange(-reach, reach)
    start = np.clip(np.asarray(centres)[:, None] + offsets[None, :], 0, len(track) - 2)
    a, b = track[start], track[start + 1]
    d = b - a
    rel = np.asarray(points)[:, None, :] - a
    length2 = np.maximum(np.einsum("nwk,nwk->nw", d, d), 1e-12)
    u = np.clip(np.einsum("nwk,nwk->nw", rel, d) / length2, 0.0, 1.0)
    return np.asarray(np.hypot(*(rel - u[..., None] * d).transpose(2, 0, 1)).min(axis=1))
