"""Compiled banded Cholesky factorisation and solves of the interior-point method (numba).

LAPACK's ``dpbtrf`` / ``dpbtrs`` at the smoothing QP's half-bandwidths (2, 4 or 6) spend
most of their time in per-column BLAS calls: ``dpbtf2`` calls a ``dscal`` and a ``dsyr``
of at most ``kd`` entries per column, ``dtbsv`` an ``axpy`` or a ``dot`` per column.
These loops do the same arithmetic in the same order (reciprocal-scaled columns and the
rank-one update; the solves' ``axpy`` forwards and ``dot`` backwards; no fused
multiply-adds: the same roundings), without the calls, and with the bandwidth a
compile-time constant for the common half-bandwidths so that the column loops unroll.
:mod:`~orient_opt.optimize._ipm_band` dispatches to them and falls back to LAPACK.

Storage: the lower band in LAPACK's column-major layout, flat: entry ``(i, j)``,
``i >= j``, at ``(i - j) + j * ld`` with ``ld = kd + 1`` (see
:class:`~orient_opt.optimize.ipm_solve.Solve`).

The row kernels at the end compute products with all rows of ``G`` (slacks, screening
candidates, ``G^T z``) from the index arrays of :class:`~orient_opt.optimize.ipm_rows.RowSet`,
summing in the order of scipy's sparse products, without building ``G``.

Only importable with numba installed.
"""

from __future__ import annotations

from math import sqrt

import numba
import numpy as np

__all__ = ["band_fill", "band_symv", "cholesky", "solve", "row_slack", "row_norms", "row_candidates", "row_gt",
           "work_g", "work_gt", "row_entries"]

_JIT = dict(cache=True, nogil=True, error_model="numpy", boundscheck=False)


@numba.njit(inline="always", **_JIT)
def _column(ab, base, ld, kn):
    """Column ``j`` (flat offset ``base``) of ``dpbtf2``: ``sqrt`` of the pivot, the column
    scaled by its reciprocal, the rank-one update of the next ``kn`` columns.  False for a
    pivot that is not positive."""
    ajj = ab[base]
    if ajj <= 0.0:
        return False
    ajj = sqrt(ajj)
    ab[base] = ajj
    r = 1.0 / ajj
    for i in range(1, kn + 1):
        ab[base + i] *= r
    for q in range(1, kn + 1):
        t = ab[base + q]
        col = base + q * (ld - 1)
        for p in range(q, kn + 1):
            ab[col + p] -= ab[base + p] * t
    return True


@numba.njit(**_JIT)
def _columns(ab, stop, ld, kd):
    """Columns ``0 .. stop - 1``, each with ``kd`` entries below the pivot; the index of the
    first failing column, or -1."""
    for j in range(stop):
        if not _column(ab, j * ld, ld, kd):
            return j
    return -1


@numba.njit(**_JIT)
def cholesky(ab, nv, ld):
    """In place: the lower banded Cholesky factor of the flat band ``ab (nv * ld,)``.

    Returns LAPACK's ``info``: 0, or ``j + 1`` when the pivot of column ``j`` is not
    positive (the band is then partly overwritten).
    """
    kd = ld - 1
    stop = max(nv - kd, 0)
    # the same loop with the bandwidth a constant: unrolled
    if ld == 7:
        bad = _columns(ab, stop, 7, 6)
    elif ld == 5:
        bad = _columns(ab, stop, 5, 4)
    elif ld == 3:
        bad = _columns(ab, stop, 3, 2)
    else:
        bad = _columns(ab, stop, ld, kd)
    if bad >= 0:
        return bad + 1
    for j in range(stop, nv):
        if not _column(ab, j * ld, ld, nv - 1 - j):
            return j + 1
    return 0


@numba.njit(inline="always", **_JIT)
def _forward(L, b, j, ld, kn):
    base = j * ld
    t = b[j] / L[base]
    b[j] = t
    for i in range(1, kn + 1):
        b[j + i] = b[j + i] + (-t) * L[base + i]


@numba.njit(inline="always", **_JIT)
def _backward(L, b, j, ld, kn):
    base = j * ld
    d = 0.0
    for i in range(1, kn + 1):
        d = d + L[base + i] * b[j + i]
    b[j] = (b[j] - d) / L[base]


@numba.njit(**_JIT)
def _forwards(L, b, stop, ld, kd):
    for j in range(stop):
        _forward(L, b, j, ld, kd)


@numba.njit(**_JIT)
def _backwards(L, b, stop, ld, kd):
    for j in range(stop - 1, -1, -1):
        _backward(L, b, j, ld, kd)


@numba.njit(**_JIT)
def solve(L, b, nv, ld):
    """In place: ``b <- (L L^T)^{-1} b`` for the flat lower band factor ``L`` (``dpbtrs``:
    ``L y = b`` forwards, then ``L^T x = y`` backwards)."""
    kd = ld - 1
    stop = max(nv - kd, 0)
    if ld == 7:
        _forwards(L, b, stop, 7, 6)
    elif ld == 5:
        _forwards(L, b, stop, 5, 4)
    elif ld == 3:
        _forwards(L, b, stop, 3, 2)
    else:
        _forwards(L, b, stop, ld, kd)
    for j in range(stop, nv):
        _forward(L, b, j, ld, nv - 1 - j)
    for j in range(nv - 1, stop - 1, -1):
        _backward(L, b, j, ld, nv - 1 - j)
    if ld == 7:
        _backwards(L, b, stop, 7, 6)
    elif ld == 5:
        _backwards(L, b, stop, 5, 4)
    elif ld == 3:
        _backwards(L, b, stop, 3, 2)
    else:
        _backwards(L, b, stop, ld, kd)
    return b


@numba.njit(**_JIT)
def band_fill(out, band0, bidx, bval, w):
    """``out = band0 + bincount(bidx, bval * tile(w, 3))``, summed in numpy's order (the
    same roundings): the band of ``P + G_W^T diag(w) G_W``."""
    out[:] = 0.0
    m = w.size
    for k in range(3):
        o = k * m
        for i in range(m):
            out[bidx[o + i]] += bval[o + i] * w[i]
    for i in range(out.size):
        out[i] = band0[i] + out[i]
    return out


# ---- all rows of G x <= h, in the order of scipy's CSR / CSC products ---------------
# Row i of G: value Ax[e1[i]] * sg[i] in column C1[i] and, if two[i], Ax[e2[i]] * sg[i]
# in column C2[i] > C1[i]; a product sums from 0.0 in that order, as csr_matvec does.
# (Written out in each loop: a helper taking the arrays costs reference counting per row.)

@numba.njit(**_JIT)
def row_slack(out, h, Ax, e1, e2, two, sg, C1, C2, x):
    """``out = h - G x``."""
    for i in range(h.size):
        acc = 0.0
        acc += (Ax[e1[i]] * sg[i]) * x[C1[i]]
        if two[i]:
            acc += (Ax[e2[i]] * sg[i]) * x[C2[i]]
        out[i] = h[i] - acc
    return out


@numba.njit(**_JIT)
def row_norms(out, Ax, e1, e2, two, sg):
    """``out = |G| 1``, at least 1e-300."""
    for i in range(out.size):
        acc = 0.0
        acc += abs(Ax[e1[i]] * sg[i]) * 1.0
        if two[i]:
            acc += abs(Ax[e2[i]] * sg[i]) * 1.0
        out[i] = max(acc, 1e-300)
    return out


@numba.njit(**_JIT)
def row_candidates(h, Ax, e1, e2, two, sg, C1, C2, x, thr, rn, in_w):
    """Rows ``i`` outside the working set (``in_w[i]`` False) with ``h_i - G_i x < thr * rn_i``:
    their indices (ascending) and slacks."""
    idx = np.empty(h.size, np.int64)
    sl = np.empty(h.size)
    k = 0
    for i in range(h.size):
        if in_w[i]:
            continue
        acc = 0.0
        acc += (Ax[e1[i]] * sg[i]) * x[C1[i]]
        if two[i]:
            acc += (Ax[e2[i]] * sg[i]) * x[C2[i]]
        v = h[i] - acc
        if v < thr * rn[i]:
            idx[k] = i
            sl[k] = v
            k += 1
    return idx[:k].copy(), sl[:k].copy()


@numba.njit(**_JIT)
def row_gt(out, Ax, e1, e2, two, sg, C1, C2, z):
    """``out = G^T z``, accumulated row by row (csc_matvec's order)."""
    out[:] = 0.0
    for i in range(z.size):
        out[C1[i]] += (Ax[e1[i]] * sg[i]) * z[i]
        if two[i]:
            out[C2[i]] += (Ax[e2[i]] * sg[i]) * z[i]
    return out


@numba.njit(**_JIT)
def _symv_rows(out, ab, x, start, stop, nv, ld, kd):
    """Rows ``start .. stop - 1`` of the band product, the edges' short rows included."""
    for i in range(start, stop):
        acc = 0.0
        for j in range(max(0, i - kd), i):
            acc += ab[(i - j) + j * ld] * x[j]
        acc += ab[i * ld] * x[i]
        for j in range(i + 1, min(nv, i + kd + 1)):
            acc += ab[(j - i) + i * ld] * x[j]
        out[i] = acc


@numba.njit(**_JIT)
def _symv_inner(out, ab, x, start, stop, ld, kd):
    """Rows whose band lies inside the matrix: fixed-length loops."""
    for i in range(start, stop):
        acc = 0.0
        for k in range(kd, 0, -1):
            acc += ab[k + (i - k) * ld] * x[i - k]
        acc += ab[i * ld] * x[i]
        for k in range(1, kd + 1):
            acc += ab[k + i * ld] * x[i + k]
        out[i] = acc


@numba.njit(**_JIT)
def band_symv(out, ab, x, nv, ld):
    """``out = A x`` for the symmetric matrix of the flat lower band ``ab``, each row summed
    from 0.0 over its columns in ascending order (csr_matvec's order on the band's pattern;
    the band's structural zeros add exact zeros)."""
    kd = ld - 1
    lo, hi = min(kd, nv), max(nv - kd, min(kd, nv))
    _symv_rows(out, ab, x, 0, lo, nv, ld, kd)
    if ld == 7:
        _symv_inner(out, ab, x, lo, hi, 7, 6)
    elif ld == 5:
        _symv_inner(out, ab, x, lo, hi, 5, 4)
    elif ld == 3:
        _symv_inner(out, ab, x, lo, hi, 3, 2)
    else:
        _symv_inner(out, ab, x, lo, hi, ld, kd)
    _symv_rows(out, ab, x, hi, nv, nv, ld, kd)
    return out


# ---- the working set's rows (ipm_rows.WorkSet): G_W x and G_W^T v -----------------

@numba.njit(**_JIT)
def work_g(out, g1, g2, c1, c2, x):
    """``out = g1 * x[c1] + g2 * x[c2]``."""
    for i in range(g1.size):
        out[i] = g1[i] * x[c1[i]] + g2[i] * x[c2[i]]
    return out


@numba.njit(**_JIT)
def work_gt(out, g1, g2, c1, c2, v):
    """``out = bincount(concat(c1, c2), concat(g1, g2) * tile(v, 2))`` in bincount's order
    (every first entry, then every second)."""
    out[:] = 0.0
    for i in range(g1.size):
        out[c1[i]] += g1[i] * v[i]
    for i in range(g1.size):
        out[c2[i]] += g2[i] * v[i]
    return out


@numba.njit(**_JIT)
def row_entries(a_rows, a_cols, m):
    """Each row's one or two entries of ``A``'s pattern, ordered by column (ties by raw
    index: a stable lexsort's order): ``(first, second, ok)`` with ``second = -1`` for a
    one-entry row; ``ok`` False when a row has no entry or more than two."""
    first = np.full(m, -1, np.int64)
    second = np.full(m, -1, np.int64)
    for k in range(a_rows.size):
        r = a_rows[k]
        if first[r] < 0:
            first[r] = k
        elif second[r] < 0:
            second[r] = k
        else:
            return first, second, False
    for r in range(m):
        if first[r] < 0:
            return first, second, False
        e = second[r]
        if e >= 0 and a_cols[e] < a_cols[first[r]]:
            second[r] = first[r]
            first[r] = e
    return first, second, True
