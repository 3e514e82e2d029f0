"""A primal-dual interior-point QP solver specialised to banded problems.

Solves ``min 1/2 x^T P x + q^T x  s.t.  l <= A x <= u`` where ``P`` is banded and every
row of ``A`` has at most two entries within the band (true for the smoothing QP:
box rows, rate rows, cone facets and half-spaces touch one pose, or two
neighbouring values of one axis).  Mehrotra's predictor-corrector method (Nocedal &
Wright, *Numerical Optimization*, 2nd ed., Alg. 16.4 adapted to inequality QPs);
each iteration forms the reduced normal matrix ``P + G^T W G`` directly in banded
storage (one CSR scatter mat-vec ``M w`` into the column-major band, no sparse
product) and factors it once with LAPACK ``dpbtrf`` (called directly on the
Fortran-ordered band, as :func:`scipy.linalg.cholesky_banded` would after a copy) for
both the predictor and the corrector solve (``dpbtrs``) -- O(N) per iteration.  The
CSR patterns of ``P``, ``G``, ``G^T`` and ``M`` are built on the first solve and
reused by later solves with the same row set (the SQP's sequence of QPs); a solve can
be warm-started from the previous QP's multipliers (``z0``).

Why hand-written: OSQP (first-order ADMM) needs 1e4-1e5 iterations on the stiff
jerk-penalised QPs of this problem (condition numbers 1e7 and more); no installed
library offers a banded interior-point QP.  This solver is used by the
``banded-ipm`` backend; infeasibility certificates still come from OSQP.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpbtrf, dpbtrs

__all__ = ["BandedQP", "IPMResult", "single_thread_blas"]


_BLAS = None


def _blas_controls():
    """``[(get, set)]`` thread controls of the OpenBLAS builds loaded by numpy/scipy.

    Why by hand: the banded factorisations here are small LAPACK calls; with a
    multi-threaded OpenBLAS on a busy machine they were 5x slower than single-threaded
    (thread oversubscription), and threadpoolctl is not a dependency.
    """
    global _BLAS
    if _BLAS is not None:
        return _BLAS
    import ctypes

    out = []
    try:
        with open("/proc/self/maps") as fh:
            libs = {line.split()[-1] for line in fh if "openblas" in line.lower() and ".so" in line}
    except OSError:
        libs = set()
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in (("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
                                   ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                                   ("openblas_get_num_threads", "openblas_set_num_threads")):
            if hasattr(lib, get_name) and hasattr(lib, set_name):
                out.append((getattr(lib, get_name), getattr(lib, set_name)))
                break
    _BLAS = out
    return out


class single_thread_blas:
    """Context manager: OpenBLAS limited to one thread inside, restored after."""

    def __enter__(self):
        self.saved = []
        for get, set_ in _blas_controls():
            try:
                self.saved.append((set_, int(get())))
                set_(1)
            except Exception:  # pragma: no cover - exotic builds
                pass
        return self

    def __exit__(self, *exc):
        for set_, n in self.saved:
            set_(n)
        return False


class IPMResult:
    __slots__ = ("status", "x", "iterations", "primal_residual", "dual_residual", "mu", "z")

    def __init__(self, status, x, iterations, rp, rd, mu, z):
        self.status, self.x, self.iterations = status, x, iterations
        self.primal_residual, self.dual_residual, self.mu, self.z = rp, rd, mu, z


class BandedQP:
    """Structure of a banded QP: P band pattern and two-entry rows of A.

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
        a_rows, a_cols = np.asarray(a_rows), np.asarray(a_cols)
        order = np.lexsort((a_cols, a_rows))
        counts = np.bincount(a_rows, minlength=m)
        if np.any(counts > 2) or np.any(counts < 1):
            raise ValueError("every row of A must have one or two entries")
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self.e1 = order[start]                                          # raw index, first entry
        two = counts == 2
        self.e2 = np.where(two, order[np.minimum(start + 1, len(order) - 1)], -1)
        self.c1 = a_cols[self.e1]
        self.c2 = np.where(two, a_cols[np.maximum(self.e2, 0)], self.c1)
        self.two = two
        if np.any(np.abs(self.c2 - self.c1) > self.u):
            raise ValueError("a row of A spans more than the bandwidth")
        self._psym = None       # CSR patterns, built on the first solve
        self._gpat = None

    # ------------------------------------------------------------------------
    def solve(self, Px, q, Ax, l, u, x0=None, z0=None, **kw) -> IPMResult:
        """Solve the QP with values ``Px`` (raw P order), ``Ax`` (raw A order).

        ``x0 (nv,)`` starts the primal iterate; ``z0 (m,)`` (signed row multipliers in
        the convention of :attr:`IPMResult.z`, e.g. the previous SQP iterate's QP)
        warm-starts the duals: ``z = max(z0, 1e-3)`` per inequality and the slacks
        ``s = max(h - G x0, 1e-3)`` instead of the cold ``z = 1``, ``s >= 1e-4`` (a
        standard interior warm start, the floors keeping the point well inside the
        cone; on the SQP's sequence of nearby QPs it halves the IPM iterations).
        """
        with single_thread_blas():
            return self._solve(Px, q, Ax, l, u, x0, z0, **kw)

    def _solve(self, Px, q, Ax, l, u, x0=None, z0=None, *, tol_p=1e-9, tol_d=1e-7, tol_mu=1e-11,
               max_iter=80, warm_floor=1e-3) -> IPMResult:
        nv, ub = self.nv, self.u
        g1 = Ax[self.e1]
        g2 = np.where(self.two, Ax[np.maximum(self.e2, 0)], 0.0)
        # inequality form G x <= h: finite upper rows, then negated finite lower rows
        iu = np.flatnonzero(np.isfinite(u) & (u < 1e19))
        il = np.flatnonzero(np.isfinite(l) & (l > -1e19))
        rows = np.concatenate([iu, il])
        sg = np.concatenate([np.ones(iu.size), -np.ones(il.size)])
        G1, G2 = sg * g1[rows], sg * g2[rows]
        C1, C2 = self.c1[rows], self.c2[rows]
        two = self.two[rows]
        h = np.concatenate([u[iu], -l[il]])
        mg = h.size

        # Fixed-structure operators of this QP, built once per solve as CSR matrices so
        # that every IPM iteration is a handful of compiled sparse mat-vecs (no
        # fancy-index gathers / bincount scatters over all rows).
        ld = ub + 1
        size = ld * nv
        # banded storage in Fortran (column-major) order: entry (band row k, column j)
        # at flat index k + j * ld, so ``flat.reshape(nv, ld).T`` is the F-contiguous
        # (ld, nv) array LAPACK's dpbtrf wants (no copy inside the f2py wrapper)
        p_band_f = (ub + self.p_rows - self.p_cols) + self.p_cols * ld
        band0 = np.bincount(p_band_f, Px, minlength=size)
        diag_f = ub + np.arange(nv) * ld
        dscale = max(float(np.max(np.abs(band0[diag_f]))), 1.0)
        band0[diag_f] += 1e-13 * dscale
        if self._psym is None:
            off = ~self.p_diag
            self._psym = _CSRPattern(np.concatenate([self.p_rows, self.p_cols[off]]),
                                     np.concatenate([self.p_cols, self.p_rows[off]]), (nv, nv))
        Psym = self._psym.matrix(np.concatenate([Px, Px[~self.p_diag]]))
        ridx = np.arange(mg)
        rt = ridx[two]
        if self._gpat is None or not np.array_equal(self._gpat[0], rows):
            # the row set only changes with the finiteness of l, u: patterns cached
            gr, gc = np.concatenate([ridx, rt]), np.concatenate([C1, C2[two]])
            # M @ w = the band of G^T diag(w) G (C1 <= C2: the cross term is upper)
            mr = np.concatenate([diag_f[C1], diag_f[C2[two]], (ub + C1[two] - C2[two]) + C2[two] * ld])
            mc = np.concatenate([ridx, rt, rt])
            self._gpat = (rows.copy(), _CSRPattern(gr, gc, (mg, nv)), _CSRPattern(gc, gr, (nv, mg)),
                          _CSRPattern(mr, mc, (size, mg)))
        _, gpat, gtpat, mpat = self._gpat
        gv = np.concatenate([G1, G2[two]])
        Gs, GsT = gpat.matrix(gv), gtpat.matrix(gv)
        M = mpat.matrix(np.concatenate([G1 * G1, G2[two] * G2[two], (G1 * G2)[two]]))

        def Pmul(x):
            return Psym @ x

        def Gmul(x):
            return Gs @ x

        def GTmul(v):
            return GsT @ v

        def factor(w):
            ab = (band0 + M @ w).reshape(nv, ld).T
            c, info = dpbtrf(ab, lower=0, overwrite_ab=1)
            if info != 0:
                raise LinAlgError(f"dpbtrf info {info}")
            return c

        x = np.zeros(nv) if x0 is None else np.array(x0, float)
        s = h - Gmul(x)
        if z0 is None:
            s = np.maximum(s, 1e-4)
            z = np.ones(mg)
        else:
            z0 = np.asarray(z0, float)
            s = np.maximum(s, warm_floor)
            z = np.maximum(np.concatenate([z0[iu], -z0[il]]), warm_floor)
        qn = max(1.0, float(np.max(np.abs(q))) if q.size else 1.0)
        status = "max_iter"
        it = 0
        rp = rd = mu = np.inf
        for it in range(1, max_iter + 1):
            rd_v = Pmul(x) + q + GTmul(z)
            rp_v = Gmul(x) + s - h
            mu = float(s @ z) / mg if mg else 0.0
            rp = float(np.max(np.abs(rp_v))) if mg else 0.0
            rd = float(np.max(np.abs(rd_v)))
            if rp < tol_p and rd < tol_d * qn and mu < tol_mu:
                status = "solved"
                break
            w = z / s
            try:
                L = factor(w)
            except LinAlgError:
                status = "numerical_error"
                break
            wrp = w * rp_v

            def direction(rcs):
                """Newton direction for complementarity target ``s z = rc``, given
                ``rcs = rc / s``; ``ds = -(rc + s dz) / z = -(rcs + dz) / w``."""
                rhs = -rd_v - GTmul(wrp - rcs)
                dx, info = dpbtrs(L, rhs, lower=0)
                if info != 0:
                    raise LinAlgError(f"dpbtrs info {info}")
                dz = w * Gmul(dx)
                dz += wrp
                dz -= rcs
                ds = rcs + dz
                ds /= w
                np.negative(ds, out=ds)
                return dx, ds, dz

            # predictor (affine): rc = s z, so rc / s = z
            dx, ds, dz = direction(z)
            a_aff = min(_step(s, ds), _step(z, dz))
            mu_aff = float((s + a_aff * ds) @ (z + a_aff * dz)) / mg
            sigma = (mu_aff / mu) ** 3 if mu > 0 else 0.0
            # corrector: rc = s z + ds dz - sigma mu
            rcs = ds * dz
            rcs -= sigma * mu
            rcs /= s
            rcs += z
            dx, ds, dz = direction(rcs)
            alpha = min(1.0, 0.995 * min(_step(s, ds), _step(z, dz)))
            x += alpha * dx
            s += alpha * ds
            z += alpha * dz
            # a sum is non-finite iff some entry is (one pass instead of isfinite + all)
            if not np.isfinite(float(np.sum(x)) + float(np.sum(z))):
                status = "numerical_error"
                break
        # primal-infeasibility symptom: dual variables diverge while primal residual stays
        if status != "solved" and rp > 1e-6 and np.max(z) > 1e8:
            status = "primal_infeasible"
        zfull = np.bincount(rows, z * sg, minlength=self.m)
        return IPMResult(status, x, it, rp, rd, mu, zfull)


class _CSRPattern:
    """A fixed CSR pattern from unique COO ``(rows, cols)``: ``matrix(values)`` returns
    the CSR matrix with ``values`` (COO order) without re-sorting (the pattern is
    reused over the SQP's QPs; only the data array is replaced)."""

    def __init__(self, rows, cols, shape):
        m = sp.csr_matrix((np.arange(1, len(rows) + 1, dtype=float), (rows, cols)), shape=shape)
        if m.nnz != len(rows):
            raise AssertionError("duplicate entries in a CSR pattern")
        self.perm = m.data.astype(np.int64) - 1
        self.mat = m

    def matrix(self, values):
        self.mat.data = np.asarray(values, float)[self.perm]
        return self.mat


def _step(v, dv):
    """Largest ``a`` in (0, 1/0.995] with ``v + a dv >= 0`` (``v > 0``): the ratio test
    ``min over dv < 0 of -v/dv`` written as ``1 / max(-dv / v)`` (one pass, no mask)."""
    if v.size == 0:
        return 1.0 / 0.995
    m = -float(np.min(dv / v))
    return 1.0 / max(m, 0.995)
