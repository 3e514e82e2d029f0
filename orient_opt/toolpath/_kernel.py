"""Compiled nearest-segment distance (numba), the inner loop of the scallop measurement.

:func:`nearest_of` is :func:`orient_opt.toolpath._geom._nearest_of` point by point:
for each point the distance to each of its candidate segments (projection parameter
clipped to the segment), the smallest one kept.  The arithmetic is the numpy path's,
operation for operation and in the same order (no fast-math, no fused multiply-add;
the dot products summed as numpy's ``einsum`` sums them), so both give the same bits; the compiled loop only avoids the ``(n, k, 3)``
temporaries and numpy's per-call overhead on the many small calls of a pass search.

Only importable with numba installed; :mod:`._geom` falls back to numpy otherwise.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["nearest_of", "nearest_windowed", "chord_deviation"]

# no fastmath: the numpy path's roundings exactly
_JIT = dict(cache=True, nogil=True, error_model="numpy", boundscheck=False)


@numba.njit(inline="always", **_JIT)
def _dot(x0, x1, x2, y0, y1, y2):
    # numpy's einsum over a length-3 axis sums in two lanes: (x0 y0 + x2 y2) + x1 y1
    return (x0 * y0 + x2 * y2) + x1 * y1


@numba.njit(inline="always", **_JIT)
def _segment_sq(p0, p1, p2, A, B, j):
    a0, a1, a2 = A[j, 0], A[j, 1], A[j, 2]
    d0, d1, d2 = B[j, 0] - a0, B[j, 1] - a1, B[j, 2] - a2
    r0, r1, r2 = p0 - a0, p1 - a1, p2 - a2
    dd = _dot(d0, d1, d2, d0, d1, d2)
    lam = 0.0
    if dd > 0:
        lam = _dot(r0, r1, r2, d0, d1, d2) / dd
        if lam < 0.0:
            lam = 0.0
        elif lam > 1.0:
            lam = 1.0
    e0, e1, e2 = r0 - lam * d0, r1 - lam * d1, r2 - lam * d2
    return _dot(e0, e1, e2, e0, e1, e2)


@numba.njit(**_JIT)
def nearest_windowed(P, starts, k, A, B, out):
    """``out[i]``: :func:`nearest_of` over the segments ``starts[i] - k .. starts[i] + k``
    (clipped to ``0 .. m-1``) of ``A, B``: the window of
    :func:`orient_opt.toolpath._geom.point_segments_distance_windowed`."""
    m = A.shape[0]
    for i in range(P.shape[0]):
        best = np.inf
        for c in range(-k, k + 1):
            j = min(max(starts[i] + c, 0), m - 1)
            s = _segment_sq(P[i, 0], P[i, 1], P[i, 2], A, B, j)
            if s < best:
                best = s
        out[i] = math.sqrt(best)


@numba.njit(**_JIT)
def nearest_of(P, idx, A, B, mask, use_mask, out):
    """``out[i]``: distance from ``P[i]`` to the nearest segment ``A[j] B[j]``,
    ``j`` in ``idx[i, :]`` (where ``mask[i, :]``, if ``use_mask``); inf for none.

    Parameters
    ----------
    P : (n, 3) float
    idx : (n, k) int64
    A, B : (m, 3) float
    mask : (n, k) bool (any shape when ``use_mask`` is False)
    use_mask : bool
    out : (n,) float, written
    """
    n, k = idx.shape
    for i in range(n):
        p0, p1, p2 = P[i, 0], P[i, 1], P[i, 2]
        best = np.inf
        for c in range(k):
            if use_mask and not mask[i, c]:
                continue
            s = _segment_sq(p0, p1, p2, A, B, idx[i, c])
            if s < best:
                best = s
        out[i] = math.sqrt(best)


@numba.njit(**_JIT)
def chord_deviation(S, A, B, out):
    """``out[i]``: largest distance of the points ``S[i, :]`` from the chord ``A[i] B[i]``
    (projection parameter clipped to the chord): the post-processing of
    :func:`orient_opt.toolpath._geom.chord_deviation` (its norms summed in order, as
    ``np.linalg.norm`` does; its dot products as ``einsum``)."""
    m, ns = S.shape[0], S.shape[1]
    for i in range(m):
        a0, a1, a2 = A[i, 0], A[i, 1], A[i, 2]
        d0, d1, d2 = B[i, 0] - a0, B[i, 1] - a1, B[i, 2] - a2
        dd = _dot(d0, d1, d2, d0, d1, d2)
        best = -np.inf
        for j in range(ns):
            s0, s1, s2 = S[i, j, 0], S[i, j, 1], S[i, j, 2]
            lam = 0.0
            if dd > 0:
                lam = _dot(s0 - a0, s1 - a1, s2 - a2, d0, d1, d2) / dd
            if lam < 0.0:
                lam = 0.0
            elif lam > 1.0:
                lam = 1.0
            e0, e1, e2 = s0 - (a0 + lam * d0), s1 - (a1 + lam * d1), s2 - (a2 + lam * d2)
            n = math.sqrt((e0 * e0 + e1 * e1) + e2 * e2)
            if n > best:
                best = n
        out[i] = best
