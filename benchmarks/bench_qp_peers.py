"""The smoothing QP solved by the banded interior-point method and by PIQP and Clarabel.

Usage::

    python benchmarks/bench_qp_peers.py                       # 1e4 and 1e5 poses, 5 rounds
    python benchmarks/bench_qp_peers.py --sizes 10000 --repeats 3
    python benchmarks/bench_qp_peers.py --sizes 10000 --profile   # where the IPM's time goes

The QPs: the ``bench_optimize.py`` job (zigzag passes through the A/C pole, job-file
default weights and cone, rate limits at the default feed, ``xyzac-trt-production``)
linearised by the SQP's own assembly (``QPAssembly``, PSD-projected second-order
blocks, so every QP is convex) at two iterates: where the SQP's fine level starts
(the coarse level's optimum interpolated and pulled into the cone: the first QP,
long step) and the SQP's optimum (the last QP, short step).  (The QP linearised at
the nominal joints is no benchmark: at 1e5 poses it is infeasible, which is why the
SQP starts elsewhere.)  Each solver gets the same QP in its
own input form (PIQP: the box rows as variable bounds, the others two-sided;
Clarabel: finite bounds as rows of a nonnegative cone), starts cold, runs on one
thread, and is built from the matrices inside the timed region (setup + solve; the
solve alone is reported too), timed as wall clock and as the process's CPU time.  Tolerances: the banded IPM's defaults (primal 1e-9
absolute, dual 1e-7 relative, complementarity 1e-11); PIQP and Clarabel at 1e-9 for
their feasibility and gap tolerances.  What each reached is reported: the objective
relative to the best of the three, the largest constraint violation, the largest
joint difference to the banded IPM.  Rounds alternate the solvers (same machine
load); the medians of the rounds and the ratios to the banded IPM (the best peer
chosen by CPU time) are written to
``benchmarks/results/bench_qp_peers.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

TOL = 1e-9


def _clock():
    """``(wall, CPU)`` seconds: on a shared machine the process's CPU time is the steadier
    measure of single-threaded work; both are reported."""
    return np.array([time.perf_counter(), time.process_time()])


def build_qps(n: int) -> dict:
    """``{"first": (asm, qp, in_sqp), "optimum": (...)}`` for the ``n``-pose bench job: the
    SQP's first fine-level QP (at the coarse level's interpolated optimum, where the
    SQP starts) and its QP at the optimum; ``in_sqp`` the IPM's iterations and time on
    that QP inside the SQP (started at the iterate, duals from the previous QP where
    there is one, the first QP to loose tolerances)."""
    import bench_optimize as B
    from orient_opt.kinematics import load_machine
    from orient_opt.optimize import SmoothingProblem, rate_limits, smooth
    from orient_opt.optimize.assembly import PROJECTED, QPAssembly
    from orient_opt.optimize.coarse import pyramid, start_from_coarse
    from orient_opt.optimize.options import SQPOptions

    m = load_machine(B.MACHINE)
    w, cone, feed = B.job_defaults()
    r0, K, s = B.make_job(n)
    pb = SmoothingProblem(r0, K, s, m, weights=w, max_deviation_deg=cone,
                          rate_max=rate_limits(m.velocity[3:5], s, feed))
    res = smooth(pb, backend="banded-ipm")
    if res.status != "optimal":
        raise RuntimeError(f"the {n}-pose job did not solve: {res.status} {res.reason}")
    opts = SQPOptions()
    level = pyramid(pb, opts.coarse)[0]
    coarse = smooth(level.problem, backend="banded-ipm", options={"ipm": {"osqp_rescue": False}})
    first = np.clip(start_from_coarse(pb, level, coarse.joints), pb.rotary_min, pb.rotary_max)
    asm = QPAssembly(pb, opts.model, opts.margin)
    hist = res.solver_info["history"]
    # inside the SQP these QPs start at the iterate with the previous QP's multipliers
    # (the first one to loose tolerances): context, not the benchmark
    in_sqp = {"first": {"qp_iter": hist[0]["qp_iter"], "qp_time_s": hist[0]["qp_time_s"]},
              "optimum": {"qp_iter": hist[-1]["qp_iter"], "qp_time_s": hist[-1]["qp_time_s"]}}
    return {"first": (asm, asm.values(asm.linearise(first), PROJECTED), in_sqp["first"]),
            "optimum": (asm, asm.values(asm.linearise(res.joints), PROJECTED), in_sqp["optimum"])}


# ---- the solvers: (asm, qp) -> (x, status, setup s, solve s) ---------------------------
def solve_banded_ipm(asm, qp):
    from orient_opt.optimize.ipm import BandedQP

    t0 = _clock()
    solver = BandedQP(asm.nv, asm.band, asm.p_rows, asm.p_cols, asm.a_rows, asm.a_cols, asm.m_rows)
    t1 = _clock()
    res = solver.solve(qp.Px, qp.q, qp.Ax, qp.l, qp.u)
    t2 = _clock()
    return res.x, res.status, t1 - t0, t2 - t1, res.iterations


def _split_box(asm, qp):
    """The box rows (the first ``nv`` rows of A, the identity) as variable bounds and the
    other rows as ``G``."""
    A = asm.A_pattern.csc(qp.Ax).tocsr()
    nv = asm.nv
    return qp.l[:nv], qp.u[:nv], A[nv:].tocsc(), qp.l[nv:], qp.u[nv:]


def solve_piqp(asm, qp, kkt: str = "sparse_ldlt"):
    import piqp

    t0 = _clock()
    P = asm.P_pattern.csc(qp.Px)
    x_l, x_u, G, h_l, h_u = _split_box(asm, qp)
    solver = piqp.SparseSolver()
    st = solver.settings
    st.eps_abs, st.eps_rel, st.num_threads, st.verbose = TOL, TOL, 1, False
    st.kkt_solver = getattr(piqp, kkt)
    solver.setup(P, qp.q, G=G, h_l=h_l, h_u=h_u, x_l=x_l, x_u=x_u)
    t1 = _clock()
    status = solver.solve()
    t2 = _clock()
    return np.array(solver.result.x), str(status).split(".")[-1], t1 - t0, t2 - t1, int(solver.result.info.iter)


def solve_clarabel(asm, qp):
    import clarabel

    t0 = _clock()
    P = asm.P_pattern.csc(qp.Px)
    A = asm.A_pattern.csc(qp.Ax).tocsr()
    fu, fl = np.isfinite(qp.u), np.isfinite(qp.l)
    Ac = sp.vstack([A[fu], -A[fl]]).tocsc()
    b = np.concatenate([qp.u[fu], -qp.l[fl]])
    st = clarabel.DefaultSettings()
    st.verbose, st.max_threads = False, 1
    st.tol_feas = st.tol_gap_abs = st.tol_gap_rel = TOL
    solver = clarabel.DefaultSolver(P, qp.q, Ac, b, [clarabel.NonnegativeConeT(b.size)], st)
    t1 = _clock()
    sol = solver.solve()
    t2 = _clock()
    return np.array(sol.x), str(sol.status), t1 - t0, t2 - t1, int(sol.iterations)


SOLVERS = {
    "banded-ipm": solve_banded_ipm,
    "piqp": solve_piqp,
    "piqp[multistage]": lambda asm, qp: solve_piqp(asm, qp, "sparse_multistage"),
    "clarabel": solve_clarabel,
}


def quality(asm, qp, x) -> dict:
    """Objective ``1/2 x^T P x + q^T x`` and the largest bound violation of ``A x``."""
    P = asm.P_pattern.csc(qp.Px)
    Ax = asm.A_pattern.csc(qp.Ax) @ x
    viol = max(float(np.max(Ax - qp.u)), float(np.max(qp.l - Ax)), 0.0)
    obj = 0.5 * float(x @ (P @ x)) + 0.5 * float(x @ (sp.triu(P, 1).T @ x)) + float(qp.q @ x)
    return {"objective": obj, "max_violation": viol}


def bench_qp(asm, qp, names, repeats: int) -> dict:
    from orient_opt.optimize.ipm import single_thread_blas

    runs = {k: [] for k in names}
    last = {}
    with single_thread_blas():
        for _ in range(repeats):
            for name in names:                      # alternating: every round runs them all
                x, status, t_setup, t_solve, iters = SOLVERS[name](asm, qp)
                runs[name].append((t_setup + t_solve, t_solve))
                last[name] = (x, status, iters)
    out = {}
    for name in names:
        x, status, iters = last[name]
        total = np.array([r[0] for r in runs[name]])        # (repeats, 2): wall, CPU
        solve = np.array([r[1] for r in runs[name]])
        out[name] = {"status": status, "iterations": iters, **quality(asm, qp, x),
                     "total_wall_s_runs": total[:, 0].tolist(), "total_cpu_s_runs": total[:, 1].tolist(),
                     "total_wall_s": float(np.median(total[:, 0])), "total_cpu_s": float(np.median(total[:, 1])),
                     "solve_cpu_s": float(np.median(solve[:, 1])),
                     "max_joint_diff_to_ipm": float(np.max(np.abs(x - last["banded-ipm"][0])))}
    best = min(v["objective"] for v in out.values())
    ref = out["banded-ipm"]
    for v in out.values():
        v["objective_rel_to_best"] = (v["objective"] - best) / max(abs(best), 1e-300)
        v["ratio_to_ipm_cpu"] = v["total_cpu_s"] / ref["total_cpu_s"]
        v["ratio_to_ipm_wall"] = v["total_wall_s"] / ref["total_wall_s"]
    return out


def profile_ipm(asm, qp, top: int = 15) -> None:
    """Print where the banded IPM's time goes on ``qp`` (cProfile on process time, one
    untimed solve first so that compiled kernels are loaded)."""
    import cProfile
    import pstats

    from orient_opt.optimize.ipm import single_thread_blas

    with single_thread_blas():
        solve_banded_ipm(asm, qp)
        prof = cProfile.Profile(time.process_time)
        prof.enable()
        for _ in range(3):
            solve_banded_ipm(asm, qp)
        prof.disable()
    print("banded IPM, 3 solves (setup included):")
    pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 100000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--solvers", nargs="+", default=list(SOLVERS), choices=list(SOLVERS))
    ap.add_argument("--profile", action="store_true",
                    help="only profile the banded IPM's solves (cProfile, process time); no timing, no JSON")
    args = ap.parse_args(argv)
    if args.profile:
        for n in args.sizes:
            for which, (asm, qp, _) in build_qps(n).items():
                print(f"--- {n} poses, {which} QP")
                profile_ipm(asm, qp)
        return
    from orient_opt.suite import machine_info

    names = ["banded-ipm"] + [s for s in args.solvers if s != "banded-ipm"]
    results = []
    for n in args.sizes:
        for which, (asm, qp, in_sqp) in build_qps(n).items():
            row = {"poses": n, "qp": which, "variables": asm.nv, "rows": asm.m_rows,
                   "banded_ipm_inside_sqp": in_sqp, "solvers": bench_qp(asm, qp, names, args.repeats)}
            peers = {k: v for k, v in row["solvers"].items() if k != "banded-ipm"}
            best = min(peers, key=lambda k: peers[k]["total_cpu_s"])
            row["best_peer"] = best
            row["ipm_speedup_over_best_peer_cpu"] = peers[best]["ratio_to_ipm_cpu"]
            row["ipm_speedup_over_best_peer_wall"] = peers[best]["ratio_to_ipm_wall"]
            results.append(row)
            print(f"{n:>7} {which:>8} (inside the SQP, from its iterate, duals from the previous QP: "
                  f"{in_sqp['qp_iter']} IPM iterations, {in_sqp['qp_time_s']:.4f} s wall)", flush=True)
            for k, v in row["solvers"].items():
                print(f"{n:>7} {which:>8} {k:>17} {v['status']:>12} it {v['iterations']:3d} "
                      f"CPU {v['total_cpu_s']:8.4f} s (solve {v['solve_cpu_s']:8.4f}) x{v['ratio_to_ipm_cpu']:6.2f} "
                      f"wall {v['total_wall_s']:8.4f} s x{v['ratio_to_ipm_wall']:6.2f} "
                      f"obj {v['objective_rel_to_best']:9.2e} viol {v['max_violation']:8.1e} "
                      f"|dx| {v['max_joint_diff_to_ipm']:8.1e}", flush=True)
            print(f"{n:>7} {which:>8} banded IPM {row['ipm_speedup_over_best_peer_cpu']:.2f}x (CPU), "
                  f"{row['ipm_speedup_over_best_peer_wall']:.2f}x (wall) faster than the best peer ({best})",
                  flush=True)
    out = HERE / "results" / "bench_qp_peers.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": machine_info(), "tolerance": TOL, "repeats": args.repeats,
                               "command": "python benchmarks/bench_qp_peers.py " + " ".join(argv or sys.argv[1:]),
                               "results": results}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
