"""A primal-dual interior-point QP solver for banded QPs.

Solves ``min 1/2 x^T P x + q^T x  s.t.  l <= A x <= u`` where ``P`` is banded and
every row of ``A`` has one or two entries within the band (the smoothing QP: box,
rate, cone and half-space rows touch one pose, or two neighbouring values of one
axis).  Mehrotra's predictor-corrector method (Nocedal & Wright, *Numerical
Optimization*, 2nd ed., Alg. 16.4 adapted to inequality QPs), each iteration one
banded Cholesky factorisation of the reduced normal matrix ``P + G_W^T diag(z/s) G_W``
(LAPACK's ``dpbtrf`` / ``dpbtrs`` arithmetic, compiled when numba is installed:
:mod:`~orient_opt.optimize._ipm_band`), O(N) per iteration, on a screened working set ``W``
of the rows with constraint generation.  ARCHITECTURE.md (optimizer section)
describes the screening and the warm start.

Written by hand because no installed library offers a banded interior-point QP, and
first-order methods (OSQP's ADMM) need tens of thousands of iterations on the stiff
jerk-penalised QPs.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np

from . import _ipm_band
from .ipm_rows import CSRPattern, RowSet
from .ipm_settings import DEFAULT_SETTINGS, IPMResult, IPMSettings
from .ipm_solve import Solve

__all__ = ["BandedQP", "IPMResult", "IPMSettings", "single_thread_blas"]

@functools.cache
def _blas_controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def single_thread_blas():
    """Context manager: the BLAS libraries (OpenBLAS, MKL...) limited to one thread inside.

    The banded factorisations are small LAPACK calls, which a multi-threaded BLAS slows
    down on a busy machine (thread oversubscription).  The controller is built once: a
    fresh :func:`threadpoolctl.threadpool_limits` rescans the loaded libraries each call.
    """
    return _blas_controller().limit(limits=1, user_api="blas")


def _row_entries(a_rows, a_cols, m):
    """The raw indices of each row's first and second entry by column (a stable lexsort
    by (row, column)); -1 for the second entry of a one-entry row."""
    if a_rows.size and (a_rows.min() < 0 or a_rows.max() >= m):
        raise ValueError("a row index of A is outside 0 .. m - 1")
    jit = _ipm_band._jit()
    if jit is not None:
        e1, e2, ok = jit.row_entries(a_rows, a_cols, m)
        if not ok:
            raise ValueError("every row of A must have one or two entries")
        return e1, e2
    counts = np.bincount(a_rows, minlength=m)
    if np.any(counts > 2) or np.any(counts < 1):
        raise ValueError("every row of A must have one or two entries")
    # a stable sort by row, then a swap within the two-entry rows
    order = np.argsort(a_rows, kind="stable")
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    two = counts == 2
    e1, e2 = order[start], order[np.minimum(start + 1, len(order) - 1)]
    swap = two & (a_cols[e2] < a_cols[e1])
    e1, e2 = np.where(swap, e2, e1), np.where(swap, e1, e2)
    return e1, np.where(two, e2, -1)


class BandedQP:
    """Structure of a banded QP: P band pattern and one- or two-entry rows of A.

    Parameters
    ----------
    nv : int
        Number of variables.
    bandwidth : int
        Upper half-bandwidth of ``P`` and of ``A^T A``.
    p_rows, p_cols : (K,) int
        Upper-triangle pattern of ``P`` (raw order of its values).
    a_rows, a_cols : (L,) int
        Pattern of ``A`` (raw order of its values); each row has 1 or 2 entries.
    m : int
        Rows of ``A``.
    """

    def __init__(self, nv, bandwidth, p_rows, p_cols, a_rows, a_cols, m):
        self.nv, self.u, self.m = int(nv), int(bandwidth), int(m)
        p_rows, p_cols = np.asarray(p_rows), np.asarray(p_cols)
        self.p_band = (self.u + p_rows - p_cols) * self.nv + p_cols     # flat index in (u+1, nv)
        self.p_diag = p_rows == p_cols
        self.p_rows, self.p_cols = p_rows, p_cols
        a_rows, a_cols = np.asarray(a_rows, np.int64), np.asarray(a_cols, np.int64)
        self.e1, self.e2 = _row_entries(a_rows, a_cols, self.m)        # raw indices, by column
        two = self.e2 >= 0
        self.c1 = a_cols[self.e1]
        self.c2 = np.where(two, a_cols[np.maximum(self.e2, 0)], self.c1)
        self.two = two
        if np.any(np.abs(self.c2 - self.c1) > self.u):
            raise ValueError("a row of A spans more than the bandwidth")
        ld = self.u + 1
        # P's entries in the column-major lower band (see ipm_solve.Solve): upper-triangle entry
        # (i, j), i <= j, stored as its mirror (j, i) at band row j - i
        self.p_band_f = (p_cols - p_rows) + p_rows * ld
        self.diag_f = np.arange(self.nv) * ld
        self._psym_pattern = None
        self._rowset = None     # RowSet of the last solve (finite l, u)
        self._excluded_rows = 0

    @property
    def psym(self) -> CSRPattern:
        """The CSR pattern of the symmetric ``P`` (both triangles), its data gathered from
        the upper triangle's values; built when first needed (the compiled path multiplies
        with the band instead)."""
        if self._psym_pattern is None:
            p_rows, p_cols, off = self.p_rows, self.p_cols, ~self.p_diag
            self._psym_pattern = CSRPattern(
                np.concatenate([p_rows, p_cols[off]]), np.concatenate([p_cols, p_rows[off]]), (self.nv, self.nv),
                src=np.concatenate([np.arange(p_rows.size), np.flatnonzero(off)]))
        return self._psym_pattern

    def rowset(self, fu: np.ndarray, fl: np.ndarray) -> RowSet:
        """The inequality rows for finite bounds ``fu``, ``fl`` (cached: the pattern only
        changes with the finiteness of the bounds)."""
        if self._rowset is None or not self._rowset.matches(fu, fl):
            self._rowset = RowSet.build(self, fu, fl)
        return self._rowset

    def solve(self, Px, q, Ax, l, u, x0=None, z0=None, settings: IPMSettings = DEFAULT_SETTINGS,
              **kw) -> IPMResult:
        """Solve the QP with values ``Px`` (raw P order), ``Ax`` (raw A order).

        ``x0 (nv,)`` starts the primal iterate; ``z0 (m,)`` (signed row multipliers in
        the convention of :attr:`IPMResult.z`, e.g. the previous SQP iterate's QP)
        warm-starts the duals: ``z = max(z0, f)`` per inequality and the slacks
        ``s = max(h - G x0, f)`` instead of the cold ``z = 1``, ``s >= 1e-4`` (a
        standard interior warm start, the floor ``f`` keeping the point inside the
        cone; see :class:`IPMSettings`).  ``settings``, with the keywords ``kw``
        (fields of :class:`IPMSettings`) replaced.  A screened solve that fails is
        repeated on every row (iterations of both counted).

        Returns
        -------
        IPMResult
        """
        cfg = replace(settings, **kw) if kw else settings
        # an infeasible QP makes the multipliers diverge (that is the certificate): the
        # overflow on the way is expected, not a warning for the caller
        with single_thread_blas(), np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            res = Solve(self, Px, q, Ax, l, u, x0, z0, cfg).run()
            if res.status not in ("solved", "solved_inaccurate", "primal_infeasible") and self._excluded_rows:
                full = Solve(self, Px, q, Ax, l, u, x0, z0, replace(cfg, screen=False)).run()
                full.iterations += res.iterations
                res = full
            return res
