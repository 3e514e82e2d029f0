"""Index arrays of the banded interior-point method's inequality rows ``G x <= h``.

Every row of ``A`` with a finite upper bound gives a row of ``G``, every finite lower
bound a negated one; each row is two (value, column) pairs within the band (a
one-entry row has a zero second value).  :class:`RowSet` holds those arrays for one
pattern of finite bounds (cached across the SQP's QPs), :class:`WorkSet` the rows of
the current working set as gather/scatter arrays, :class:`FullRows` the products with
all rows, :class:`CSRPattern` a fixed CSR pattern whose data is gathered straight from
the QP's values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["RowSet", "WorkSet", "FullRows", "CSRPattern"]


class CSRPattern:
    """A fixed CSR pattern from unique COO ``(rows, cols)``, reused over the SQP's QPs
    with only the data array replaced (no re-sorting).

    ``src (K,)`` names, for each COO entry, the index of its value in the source array
    given to :meth:`matrix_from`.
    """

    def __init__(self, rows, cols, shape, src=None):
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        # the canonical CSR order (by row, then column) directly: one sort of a combined key
        # instead of scipy's COO conversion, duplicate check and per-row index sort
        key = rows * int(shape[1]) + cols
        perm = np.argsort(key, kind="stable")
        key = key[perm]
        if key.size > 1 and np.any(key[1:] == key[:-1]):
            raise AssertionError("duplicate entries in a CSR pattern")
        itype = np.int32 if max(shape[0], shape[1], rows.size) < 2**31 - 1 else np.int64
        indptr = np.zeros(int(shape[0]) + 1, itype)
        np.cumsum(np.bincount(rows, minlength=int(shape[0])), out=indptr[1:])
        m = sp.csr_matrix((np.zeros(rows.size), cols[perm].astype(itype), indptr), shape=shape, copy=False)
        m.has_sorted_indices = True
        self.perm = perm
        self.mat = m
        self.src = None if src is None else np.asarray(src, np.int64)[self.perm]

    def matrix_from(self, source, scale=None):
        """The matrix with COO entry ``k`` = ``source[src[k]]`` (times ``scale`` in CSR
        order): one gather, no concatenation."""
        d = np.asarray(source, float)[self.src]
        if scale is not None:
            d *= scale
        self.mat.data = d
        return self.mat

    def matrix(self, values):
        self.mat.data = np.asarray(values, float)[self.perm]
        return self.mat


@dataclass(frozen=True, eq=False)
class RowSet:
    """The inequality rows for one pattern of finite bounds.

    Attributes
    ----------
    fu, fl : (m,) bool
        Finite upper / lower bounds of ``A``'s rows (the pattern this set is for).
    iu, il : int arrays
        ``A`` rows with a finite upper / lower bound.
    rows : (mf,) int
        ``A`` row of each row of ``G`` (``iu`` then ``il``).
    sg : (mf,) float
        +1 for an upper-bound row, -1 for a negated lower-bound row.
    e1, e2 : (mf,) int
        Raw index in ``A``'s values of each row's first and second entry (``e2 = e1``
        for a one-entry row, whose second value is masked by ``m2``).
    m2 : (mf,) float
        1 for a two-entry row, else 0; ``two`` the same as bool.
    C1, C2 : (mf,) int
        Columns of the two entries (``C1 < C2`` for a two-entry row).
    cache : dict
        ``G`` as CSR (:meth:`csr`), built when first needed.
    """

    fu: np.ndarray
    fl: np.ndarray
    iu: np.ndarray
    il: np.ndarray
    rows: np.ndarray
    sg: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    m2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    two: np.ndarray
    cache: dict

    @classmethod
    def build(cls, qp, fu: np.ndarray, fl: np.ndarray) -> "RowSet":
        """The row set of :class:`~orient_opt.optimize.ipm.BandedQP` ``qp`` for finite
        bounds ``fu`` (upper) and ``fl`` (lower)."""
        iu, il = np.flatnonzero(fu), np.flatnonzero(fl)
        rows = np.concatenate([iu, il])
        sg = np.ones(rows.size)
        sg[iu.size:] = -1.0
        two = qp.two[rows]
        e1, e2 = qp.e1[rows], np.where(two, qp.e2[rows], qp.e1[rows])
        C1, C2 = qp.c1[rows], qp.c2[rows]
        return cls(fu.copy(), fl.copy(), iu, il, rows, sg, e1, e2, two.astype(float), C1, C2, two,
                   {"nv": qp.nv})

    def csr(self):
        """``(pattern, signs, abs_pattern)``: ``G`` as a :class:`CSRPattern` with its data
        gathered from ``A``'s values, its signs in CSR order, the same pattern for ``|G|``."""
        if "gpat" not in self.cache:
            ridx, two = np.arange(self.rows.size), self.two
            gpat = CSRPattern(np.concatenate([ridx, ridx[two]]), np.concatenate([self.C1, self.C2[two]]),
                              (self.rows.size, self.cache["nv"]), src=np.concatenate([self.e1, self.e2[two]]))
            self.cache["gpat"] = (gpat, np.concatenate([self.sg, self.sg[two]])[gpat.perm], gpat.mat.copy())
        return self.cache["gpat"]

    def matches(self, fu: np.ndarray, fl: np.ndarray) -> bool:
        return np.array_equal(self.fu, fu) and np.array_equal(self.fl, fl)


class FullRows:
    """Products with every row of ``G x <= h`` for one solve (the screening's slacks and
    candidates, ``G^T z``): compiled loops over the row set's index arrays
    (:mod:`~orient_opt.optimize._ipm_jit`, the same sums in the same order) when ``jit``
    is given, else scipy's CSR products."""

    def __init__(self, rowset: RowSet, Ax: np.ndarray, h: np.ndarray, jit=None):
        self.rs, self.Ax, self.h, self.jit = rowset, Ax, h, jit
        rs = rowset
        self._args = (Ax, rs.e1, rs.e2, rs.two, rs.sg, rs.C1, rs.C2)
        if jit is None:
            gpat, gsgn, self._gabs = rs.csr()
            self.G = gpat.matrix_from(Ax, gsgn)

    def slack(self, x) -> np.ndarray:
        """``h - G x``."""
        if self.jit is not None:
            return self.jit.row_slack(np.empty(self.h.size), self.h, *self._args, x)
        return self.h - self.G @ x

    def norms(self) -> np.ndarray:
        """``|G| 1`` (at least 1e-300): each row's absolute sum."""
        if self.jit is not None:
            return self.jit.row_norms(np.empty(self.h.size), *self._args[:5])
        self._gabs.data = np.abs(self.G.data)
        rn = self._gabs @ np.ones(self.G.shape[1])
        return np.maximum(rn, 1e-300, out=rn)

    def candidates(self, x, thr: float, rn, in_w):
        """Rows outside the working set (``in_w`` False) whose slack at ``x`` is below
        ``thr * rn``: ``(indices, slacks)``."""
        if self.jit is not None:
            return self.jit.row_candidates(self.h, *self._args, x, float(thr), rn, in_w)
        sl = self.slack(x)
        c = np.flatnonzero((sl < thr * rn) & ~in_w)
        return c, sl[c]

    def gt(self, z) -> np.ndarray:
        """``G^T z``."""
        if self.jit is not None:
            return self.jit.row_gt(np.empty(self.rs.cache["nv"]), *self._args, z)
        return self.G.T @ z


class WorkSet:
    """The rows of ``G x <= h`` in the working set as gather/scatter index arrays:
    :meth:`g` ``= G_W x``, :meth:`gt` ``= G_W^T v``; ``bidx``, ``bval``: the band of
    ``G_W^T diag(w) G_W`` is ``bincount(bidx, bval * tile(w, 3))`` (column-major flat lower
    band, leading dimension ``ld``).  With ``jit`` (:mod:`~orient_opt.optimize._ipm_jit`)
    the products are compiled loops with the same sums in the same order.
    Growing is a concatenation."""

    def __init__(self, rowset: RowSet, Ax: np.ndarray, h: np.ndarray, idx, diag_f, ld: int, nv: int, jit=None):
        self.rs, self.Ax, self.h_full = rowset, Ax, h
        self.diag_f, self.ld, self.nv, self.jit = diag_f, ld, nv, jit
        self.idx = np.zeros(0, np.int64)
        self._set(np.asarray(idx, np.int64))

    _ROW_ARRAYS = ("idx", "g1", "g2", "c1", "c2", "h", "b1", "b2", "b3", "v1", "v2", "v3")

    def _rows(self, idx) -> dict:
        """The per-row arrays of rows ``idx``."""
        rs, Ax = self.rs, self.Ax
        sgi = rs.sg[idx]
        g1 = sgi * Ax[rs.e1[idx]]
        g2 = sgi * rs.m2[idx] * Ax[rs.e2[idx]]
        c1, c2 = rs.C1[idx], rs.C2[idx]
        return dict(idx=idx, g1=g1, g2=g2, c1=c1, c2=c2, h=self.h_full[idx],
                    b1=self.diag_f[c1], b2=self.diag_f[c2], b3=(c2 - c1) + c1 * self.ld,
                    v1=g1 * g1, v2=g2 * g2, v3=g1 * g2)

    def _set(self, idx):
        self._store(self._rows(idx))

    def _store(self, r: dict):
        for k in self._ROW_ARRAYS:
            setattr(self, k, r[k])
        if self.jit is None:        # the numpy products' operands
            self.cc = np.concatenate([self.c1, self.c2])
            self.gg = np.concatenate([self.g1, self.g2])
        self.bidx = np.concatenate([self.b1, self.b2, self.b3])
        self.bval = np.concatenate([self.v1, self.v2, self.v3])
        self.m = self.idx.size

    def extend(self, add):
        new = self._rows(np.asarray(add, np.int64))
        self._store({k: np.concatenate([getattr(self, k), new[k]]) for k in self._ROW_ARRAYS})

    def g(self, x):
        if self.jit is not None:
            return self.jit.work_g(np.empty(self.m), self.g1, self.g2, self.c1, self.c2, x)
        out = self.g1 * x[self.c1]
        out += self.g2 * x[self.c2]
        return out

    def gt(self, v):
        if not self.m:
            return np.zeros(self.nv)
        if self.jit is not None:
            return self.jit.work_gt(np.empty(self.nv), self.g1, self.g2, self.c1, self.c2, v)
        return np.bincount(self.cc, self.gg * np.tile(v, 2), minlength=self.nv)
