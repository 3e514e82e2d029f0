"""The banded interior-point method's band Cholesky factorisation and solves.

The compiled loops of :mod:`~orient_opt.optimize._ipm_jit` when numba is installed
(same arithmetic as LAPACK's, without its per-column BLAS calls), LAPACK's ``dpbtrf`` /
``dpbtrs`` otherwise or when asked.  Bands are flat arrays in LAPACK's column-major
lower storage (``(i, j)`` at ``(i - j) + j * ld``), factorised in place.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpbtrf, dpbtrs

__all__ = ["Band", "compiled_available"]


@functools.cache
def _jit():
    try:
        from . import _ipm_jit
    except ImportError:
        return None
    return _ipm_jit


def compiled_available() -> bool:
    """Whether the compiled kernels can be used (numba installed)."""
    return _jit() is not None


class Band:
    """Factorisations and solves of ``(nv, ld)`` flat bands, compiled when ``compiled`` and
    numba is installed, else LAPACK."""

    def __init__(self, nv: int, ld: int, compiled: bool = True):
        self.nv, self.ld = int(nv), int(ld)
        self.jit = _jit() if compiled else None

    def fill(self, out, band0, bidx, bval, w):
        """``out = band0 + bincount(bidx, bval * tile(w, 3), minlength=out.size)``."""
        if self.jit is not None and w.size:
            return self.jit.band_fill(out, band0, bidx, bval, w)
        if not w.size:
            out[:] = band0
            return out
        np.add(band0, np.bincount(bidx, bval * np.tile(w, 3), minlength=out.size), out=out)
        return out

    def factor(self, ab) -> int:
        """In place: the lower Cholesky factor of the flat band ``ab``; LAPACK's ``info``
        (0, or the 1-based column whose pivot is not positive)."""
        nv, ld = self.nv, self.ld
        if self.jit is not None:
            return int(self.jit.cholesky(ab, nv, ld))
        view = ab.reshape(nv, ld).T
        c, info = dpbtrf(view, lower=1, overwrite_ab=1)
        if not np.shares_memory(c, ab):
            view[...] = c
        return int(info)

    def solve(self, L, b):
        """``(L L^T)^{-1} b`` for a factor ``L`` from :meth:`factor`; ``b`` is overwritten."""
        nv, ld = self.nv, self.ld
        if self.jit is not None:
            return self.jit.solve(L, b, nv, ld)
        x, info = dpbtrs(L.reshape(nv, ld).T, b, lower=1, overwrite_b=1)
        if info != 0:
            raise LinAlgError(f"dpbtrs info {info}")
        return x
