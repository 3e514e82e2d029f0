"""Benchmark of the banded interior-point QP solver (orient_opt.optimize.ipm.BandedQP).

Usage::

    python benchmarks/bench_ipm.py                 # the captured 1e4-pose SQP QPs
    python benchmarks/bench_ipm.py --quick         # QPs captured live from a 1e3-pose job
    python benchmarks/bench_ipm.py --qps FILE.pkl  # any pickled list of captured QPs

The QPs are the consecutive QPs of one SQP run of the ``banded-ipm`` backend on the
``bench_optimize`` job (keys nv, band, p_rows, p_cols, a_rows, a_cols, m, Px, q, Ax, l,
u, x0, z0).  Without a pickle (default ``/tmp/oo/qps_1e4.pkl``) they are captured here
by running the backend once with ``BandedQP.solve`` wrapped.

Each QP is solved by the current solver and by the reference version of
``ipm.py`` taken from git (``--old-rev``, default the last commit before constraint
screening), each as one ``BandedQP`` object solving the QPs in SQP order (as the
backend does), ``--repeat`` times; the minimum process (CPU) time per QP is reported
(the machine is shared: wall times are noisy), with the iterations, time per
iteration, the relative objective difference and max |x_new - x_old|.  Writes
``benchmarks/results/bench_ipm.json``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from orient_opt.optimize import ipm as ipm_new  # noqa: E402
from orient_opt.suite import machine_info  # noqa: E402

OLD_REV = "95ed30ca9567509b32feb296545de4578030108b"   # ipm.py before screening (issue 5)
DEFAULT_QPS = Path("/tmp/oo/qps_1e4.pkl")


def capture(n: int, max_qps: int = 12) -> list[dict]:
    """The first ``max_qps`` QPs of the banded-ipm SQP on the ``n``-pose bench job."""
    import bench_optimize as B
    from orient_opt.kinematics import load_machine
    from orient_opt.optimize import SmoothingProblem, rate_limits, smooth

    dump = []
    orig = ipm_new.BandedQP.solve

    def solve(self, Px, q, Ax, l, u, x0=None, z0=None, **kw):
        if len(dump) < max_qps:
            dump.append(dict(nv=self.nv, band=self.u, p_rows=self.p_rows, p_cols=self.p_cols,
                             a_rows=self._a_pat[0], a_cols=self._a_pat[1], m=self.m,
                             Px=np.array(Px), q=np.array(q), Ax=np.array(Ax), l=np.array(l),
                             u=np.array(u), x0=None if x0 is None else np.array(x0),
                             z0=None if z0 is None else np.array(z0)))
        return orig(self, Px, q, Ax, l, u, x0=x0, z0=z0, **kw)

    orig_init = ipm_new.BandedQP.__init__

    def init(self, nv, bw, p_rows, p_cols, a_rows, a_cols, m):
        orig_init(self, nv, bw, p_rows, p_cols, a_rows, a_cols, m)
        self._a_pat = (np.asarray(a_rows), np.asarray(a_cols))

    ipm_new.BandedQP.solve, ipm_new.BandedQP.__init__ = solve, init
    try:
        mach = load_machine(B.MACHINE)
        w, cone, feed = B.job_defaults()
        r0, K, s = B.make_job(n)
        pb = SmoothingProblem(r0, K, s, mach, weights=w, max_deviation_deg=cone,
                              rate_max=rate_limits(mach.velocity[3:5], s, feed))
        smooth(pb, backend="banded-ipm", options={"max_sqp": max_qps, "shrink_rounds": 0})
    finally:
        ipm_new.BandedQP.solve, ipm_new.BandedQP.__init__ = orig, orig_init
    return dump


def load_old(rev: str):
    """The ``BandedQP`` of ``orient_opt/optimize/ipm.py`` at git revision ``rev``."""
    src = subprocess.run(["git", "show", f"{rev}:orient_opt/optimize/ipm.py"], cwd=HERE.parent,
                         capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "ipm_old.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("ipm_old", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.BandedQP


def run(cls, qps, repeat):
    d = qps[0]
    qp = cls(d["nv"], d["band"], d["p_rows"], d["p_cols"], d["a_rows"], d["a_cols"], d["m"])
    best = [np.inf] * len(qps)
    res = [None] * len(qps)
    for _ in range(repeat):
        for k, d in enumerate(qps):
            t = time.process_time()
            r = qp.solve(d["Px"], d["q"], d["Ax"], d["l"], d["u"], x0=d["x0"], z0=d["z0"])
            best[k] = min(best[k], time.process_time() - t)
            res[k] = r
    return best, res


def objective(d, x):
    P = sp.csr_matrix((d["Px"], (d["p_rows"], d["p_cols"])), shape=(d["nv"], d["nv"]))
    return 0.5 * float(x @ (P @ x)) + 0.5 * float(x @ (sp.triu(P, 1).T @ x)) + float(d["q"] @ x)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="capture QPs of a 1e3-pose job instead")
    ap.add_argument("--qps", type=Path, default=None, help="pickled captured QPs")
    ap.add_argument("--old-rev", default=OLD_REV)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    if args.quick:
        qps, source = capture(1000), "captured live, 1e3 poses"
    elif args.qps is not None or DEFAULT_QPS.exists():
        path = args.qps or DEFAULT_QPS
        qps, source = pickle.load(open(path, "rb")), str(path)
    else:
        qps, source = capture(10000), "captured live, 1e4 poses"
    Old = load_old(args.old_rev)
    with ipm_new.single_thread_blas():
        t_old, r_old = run(Old, qps, args.repeat)
        t_new, r_new = run(ipm_new.BandedQP, qps, args.repeat)

    rows = []
    hdr = (f"{'QP':>3} {'warm':>4} {'old it':>6} {'old ms':>7} {'ms/it':>6} {'new it':>6} {'new ms':>7} "
           f"{'ms/it':>6} {'speedup':>7} {'rel df':>9} {'max|dx|':>8} {'status':>8}")
    print(f"source: {source}; nv = {qps[0]['nv']}, rows of A = {qps[0]['m']}")
    print(hdr)
    for k, d in enumerate(qps):
        fo, fn = objective(d, r_old[k].x), objective(d, r_new[k].x)
        row = dict(qp=k, warm=d["z0"] is not None,
                   old_iterations=int(r_old[k].iterations), old_time_s=t_old[k],
                   new_iterations=int(r_new[k].iterations), new_time_s=t_new[k],
                   old_status=r_old[k].status, new_status=r_new[k].status,
                   rel_objective_diff=(fn - fo) / max(abs(fo), 1e-300),
                   max_abs_dx=float(np.max(np.abs(r_new[k].x - r_old[k].x))),
                   new_nonzero_multipliers=int(np.count_nonzero(r_new[k].z)))
        rows.append(row)
        print(f"{k:>3} {'y' if row['warm'] else 'n':>4} {row['old_iterations']:>6} {1e3 * t_old[k]:>7.1f} "
              f"{1e3 * t_old[k] / max(row['old_iterations'], 1):>6.2f} {row['new_iterations']:>6} "
              f"{1e3 * t_new[k]:>7.1f} {1e3 * t_new[k] / max(row['new_iterations'], 1):>6.2f} "
              f"{t_old[k] / t_new[k]:>7.2f} {row['rel_objective_diff']:>9.1e} {row['max_abs_dx']:>8.1e} "
              f"{row['new_status']:>8}")
    it_o, it_n = sum(r["old_iterations"] for r in rows), sum(r["new_iterations"] for r in rows)
    T_o, T_n = sum(t_old), sum(t_new)
    print(f"total: old {it_o} it {T_o:.3f} s ({1e3 * T_o / it_o:.2f} ms/it); new {it_n} it {T_n:.3f} s "
          f"({1e3 * T_n / it_n:.2f} ms/it); speedup {T_o / T_n:.2f}x")
    out = dict(benchmark="bench_ipm", source=source, nv=int(qps[0]["nv"]), m=int(qps[0]["m"]),
               old_rev=args.old_rev, repeat=args.repeat, timer="process_time, min over repeats",
               machine=machine_info(), qps=rows,
               total=dict(old_iterations=it_o, new_iterations=it_n, old_time_s=T_o, new_time_s=T_n,
                          old_ms_per_iteration=1e3 * T_o / it_o, new_ms_per_iteration=1e3 * T_n / it_n,
                          speedup=T_o / T_n))
    res_dir = HERE / "results"
    res_dir.mkdir(exist_ok=True)
    (res_dir / "bench_ipm.json").write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {res_dir / 'bench_ipm.json'}")


if __name__ == "__main__":
    main()
