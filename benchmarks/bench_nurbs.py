"""Benchmark: NURBS evaluation throughput, orient_opt vs geomdl.

A bicubic 10 x 10 rational surface (seeded random net and weights, clamped uniform
knots); points/s for ``evaluate`` and ``derivatives(order=2)`` at 1e4, 1e5, 1e6
random parameters, one core (BLAS/OpenMP threads pinned to 1 before numpy loads).
geomdl runs on the first few thousand of the same points and its rate is scaled
(it is a per-point Python loop, so its rate does not depend on the count).

Run:  python benchmarks/bench_nurbs.py [--quick]
Writes benchmarks/results/bench_nurbs.json and prints a table.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from orient_opt.nurbs import NurbsSurface  # noqa: E402
from orient_opt.suite import machine_info  # noqa: E402


def make_surface(seed: int = 0) -> NurbsSurface:
    rng = np.random.default_rng(seed)
    p = q = 3
    n = 10
    k = np.concatenate([np.zeros(p + 1), np.linspace(0, 1, n - p + 1)[1:-1], np.ones(p + 1)])
    g = np.linspace(0, 100, n)
    cp = np.stack(list(np.meshgrid(g, g, indexing="ij")) + [np.zeros((n, n))], axis=-1)
    cp[..., 2] = rng.normal(scale=5.0, size=(n, n))
    w = rng.uniform(0.5, 2.0, size=(n, n))
    return NurbsSurface(p, q, k, k, cp, w)


def best_time(fn, repeats: int, budget_s: float = 0.0) -> float:
    """Best wall time of ``fn`` over at least ``repeats`` runs (more, up to 30, until
    ``budget_s`` seconds were spent): the minimum filters out the other processes
    sharing the machine."""
    best = np.inf
    spent = 0.0
    k = 0
    while k < repeats or (spent < budget_s and k < 30):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best = min(best, dt)
        spent += dt
        k += 1
    return best


def geomdl_surface(s: NurbsSurface):
    from geomdl import NURBS
    g = NURBS.Surface()
    g.degree_u, g.degree_v = s.degree_u, s.degree_v
    g.ctrlpts_size_u, g.ctrlpts_size_v = s.shape
    g.ctrlpts = s.control_points.reshape(-1, 3).tolist()
    g.weights = s.weights.ravel().tolist()
    g.knotvector_u = s.knots_u.tolist()
    g.knotvector_v = s.knots_v.tolist()
    return g


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reduced sizes (for development)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_nurbs.json"))
    args = ap.parse_args(argv)

    counts = [10**3, 10**4] if args.quick else [10**4, 10**5, 10**6]
    geomdl_eval_n, geomdl_der_n = (300, 100) if args.quick else (3000, 1000)
    s = make_surface()
    rng = np.random.default_rng(1)
    nmax = max(counts)
    u_all, v_all = rng.random(nmax), rng.random(nmax)
    s.evaluate(u_all[:100], v_all[:100])  # warm-up (caches the span windows)

    g = geomdl_surface(s)
    uv = list(zip(u_all[:geomdl_eval_n].tolist(), v_all[:geomdl_eval_n].tolist()))
    t_ge = best_time(lambda: g.evaluate_list(uv), 1)
    ge_rate = geomdl_eval_n / t_ge
    uvd = uv[:geomdl_der_n]
    t_gd = best_time(lambda: [g.derivatives(a, b, order=2) for a, b in uvd], 1)
    gd_rate = geomdl_der_n / t_gd
    # correctness on the geomdl sample (scaled error)
    ref = np.array(g.evaluate_list(uv[:200]))
    err_eval = float(np.abs(s.evaluate(u_all[:200], v_all[:200]) - ref).max() / np.abs(ref).max())

    rows = []
    for n in counts:
        u, v = u_all[:n], v_all[:n]
        te = best_time(lambda: s.evaluate(u, v), 3, budget_s=3.0)
        td = best_time(lambda: s.derivatives(u, v, order=2), 3, budget_s=5.0)
        rows.append({
            "points": n,
            "evaluate_s": te, "evaluate_points_per_s": n / te,
            "derivatives2_s": td, "derivatives2_points_per_s": n / td,
            "geomdl_evaluate_points_per_s": ge_rate,
            "geomdl_derivatives2_points_per_s": gd_rate,
            "speedup_evaluate": (n / te) / ge_rate,
            "speedup_derivatives2": (n / td) / gd_rate,
        })
    n_grid = 1000 if not args.quick else 200
    us = np.linspace(0, 1, n_grid)
    tg = best_time(lambda: s.grid(us, us), 3)

    result = {
        "benchmark": "bench_nurbs",
        "surface": "bicubic 10x10 rational, clamped uniform knots",
        "quick": args.quick,
        "machine": {**machine_info(), "threads": os.environ.get("OMP_NUM_THREADS")},
        "geomdl": {"evaluate_points": geomdl_eval_n, "derivatives_points": geomdl_der_n,
                   "evaluate_points_per_s": ge_rate, "derivatives2_points_per_s": gd_rate},
        "max_rel_error_vs_geomdl": err_eval,
        "grid": {"points": n_grid * n_grid, "seconds": tg, "points_per_s": n_grid**2 / tg},
        "rows": rows,
        "targets": {"evaluate_points_per_s": 3e6, "derivatives2_points_per_s": 1e6,
                    "speedup_vs_geomdl": 100},
    }
    hdr = (f"{'points':>9} | {'eval pts/s':>11} | {'geomdl':>9} | {'x':>6} | "
           f"{'d2 pts/s':>11} | {'geomdl':>9} | {'x':>6}")
    print(f"bench_nurbs: {result['surface']}; CPU {result['machine']['cpu']}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['points']:>9} | {r['evaluate_points_per_s']:>11.3g} | "
              f"{r['geomdl_evaluate_points_per_s']:>9.3g} | {r['speedup_evaluate']:>6.0f} | "
              f"{r['derivatives2_points_per_s']:>11.3g} | "
              f"{r['geomdl_derivatives2_points_per_s']:>9.3g} | {r['speedup_derivatives2']:>6.0f}")
    print(f"load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"grid {n_grid}x{n_grid}: {result['grid']['points_per_s']:.3g} points/s; "
          f"max rel. error vs geomdl {err_eval:.1e}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
