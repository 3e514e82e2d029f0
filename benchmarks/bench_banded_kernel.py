"""How fast can one interior-point iteration's linear algebra be? (issue 5)

Usage::

    python benchmarks/bench_banded_kernel.py              # 2e4 and 2e5 variables, bandwidth 6
    pip install numba && python benchmarks/bench_banded_kernel.py   # ... and a compiled kernel

Each iteration of the banded interior-point method (``orient_opt.optimize.ipm``) factors
``P + G^T W G`` (lower band storage, ``2 * jerk order`` = 6 sub-diagonals, 2 variables
per pose) once and solves with the factor twice (predictor, corrector).  This script
times LAPACK's ``dpbtrf`` / ``dpbtrs`` (as the solver calls them, single-threaded BLAS)
on a random diagonally dominant band of that shape, and, when numba is installed, a
straightforward compiled band Cholesky and forward/back substitution of the same
matrix (numba is not a dependency of orient_opt; this only answers whether a compiled
kernel would lift the floor).  Medians of 30 runs.  Writes
``benchmarks/results/bench_banded_kernel.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.linalg.lapack import dpbtrf, dpbtrs

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from orient_opt.optimize.ipm import single_thread_blas  # noqa: E402
from orient_opt.suite import machine_info  # noqa: E402


def _numba_kernels():
    """``(cholesky, solve)`` compiled with numba, or None when numba is missing."""
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(cache=False)
    def cholesky(abt, kd):      # abt (n, kd+1): abt[j, i] = A[j + i, j]; in place -> L
        n = abt.shape[0]
        for j in range(n):
            d = abt[j, 0]
            if d <= 0.0:
                return j + 1
            d = np.sqrt(d)
            abt[j, 0] = d
            kn = min(kd, n - 1 - j)
            inv = 1.0 / d
            for i in range(1, kn + 1):
                abt[j, i] *= inv
            for c in range(1, kn + 1):
                v = abt[j, c]
                for r in range(c, kn + 1):
                    abt[j + c, r - c] -= abt[j, r] * v
        return 0

    @numba.njit(cache=False)
    def solve(L, kd, b):        # L L^T x = b
        n = L.shape[0]
        x = b.copy()
        for j in range(n):
            x[j] /= L[j, 0]
            xj = x[j]
            for i in range(1, min(kd, n - 1 - j) + 1):
                x[j + i] -= L[j, i] * xj
        for j in range(n - 1, -1, -1):
            acc = x[j]
            for i in range(1, min(kd, n - 1 - j) + 1):
                acc -= L[j, i] * x[j + i]
            x[j] = acc / L[j, 0]
        return x

    return cholesky, solve


def _median_ms(fn, runs=30):
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def run(nv: int, kd: int, kernels) -> dict:
    rng = np.random.default_rng(0)
    ab = rng.normal(size=(kd + 1, nv)) * 0.1       # lower band: ab[i, j] = A[j + i, j]
    ab[0] = 10.0
    b = rng.normal(size=nv)
    out = {"variables": nv, "bandwidth": kd}
    with single_thread_blas():
        # dpbtrf timed with the copy into Fortran order, which is then subtracted
        with_copy = _median_ms(lambda: dpbtrf(np.asfortranarray(ab), lower=1, overwrite_ab=1))
        out["lapack_dpbtrf_ms"] = with_copy - _median_ms(lambda: np.asfortranarray(ab))
        c, info = dpbtrf(np.asfortranarray(ab), lower=1)
        assert info == 0
        out["lapack_dpbtrs_ms"] = _median_ms(lambda: dpbtrs(c, b, lower=1))
        x_ref = dpbtrs(c, b, lower=1)[0]
    if kernels is not None:
        chol, solve = kernels
        abt = np.ascontiguousarray(ab.T)
        t = time.perf_counter()
        L = abt.copy()
        chol(L, kd)
        solve(L, kd, b)
        out["numba_compile_s"] = time.perf_counter() - t
        out["numba_cholesky_ms"] = _median_ms(lambda: chol(abt.copy(), kd)) - _median_ms(lambda: abt.copy())
        out["numba_solve_ms"] = _median_ms(lambda: solve(L, kd, b))
        out["numba_vs_lapack_max_diff"] = float(np.max(np.abs(solve(L, kd, b) - x_ref)))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[20000, 200000], help="variables (2 per pose)")
    ap.add_argument("--bandwidth", type=int, default=6)
    args = ap.parse_args(argv)
    kernels = _numba_kernels()
    rows = [run(n, args.bandwidth, kernels) for n in args.sizes]
    print(f"{'variables':>10} {'dpbtrf ms':>10} {'dpbtrs ms':>10} {'numba chol ms':>14} {'numba solve ms':>15}")
    for r in rows:
        nb = (f"{r['numba_cholesky_ms']:14.3f} {r['numba_solve_ms']:15.3f}" if "numba_solve_ms" in r
              else f"{'(no numba)':>14} {'':>15}")
        print(f"{r['variables']:>10} {r['lapack_dpbtrf_ms']:10.3f} {r['lapack_dpbtrs_ms']:10.3f} {nb}")
    print("(dpbtrs and the numba solve: forward + back substitution; copies not counted)")
    out = {"machine": machine_info(), "rows": rows, "numba": kernels is not None}
    path = HERE / "results" / "bench_banded_kernel.json"
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
