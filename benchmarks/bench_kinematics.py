"""Benchmark of orient_opt.kinematics: inverse + branch selection, nonlinear error, densify.

Run:  /work/main/.venv/bin/python benchmarks/bench_kinematics.py [--quick]

A synthetic pass (tool axis circling the pole with a varying tilt that dips into the
singular cone, tips on a slow spiral) of 1e4 and 1e6 poses (``--quick``: 1e4 and 1e5)
on the LinuxCNC ``xyzac-trt`` sim (2 DP states: branch x continuous C) and the
``xyzac-hh`` head-head (6 DP states: branch x 3 wraps of the limited C).  Reports
poses/s for ``inverse`` alone, ``inverse + select_branch`` and ``nonlinear_error``
(16 samples per block), plus one ``densify`` run (1e4 poses to 1e-4 mm); prints a table and writes
``benchmarks/results/bench_kinematics.json`` with the machine info.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from orient_opt.kinematics import densify, load_machine, nonlinear_error, select_branch
from orient_opt.suite import best_of, machine_info


def pass_poses(n: int, turns: float = 40.0):
    s = np.linspace(0.0, 1.0, n)
    th = 2 * np.pi * turns * s
    tilt = np.radians(25.0 + 24.0 * np.sin(2 * np.pi * 7 * s))        # 1..49 deg
    ax = np.column_stack([np.sin(tilt) * np.cos(th), np.sin(tilt) * np.sin(th), np.cos(tilt)])
    r = 20.0 + 30.0 * s
    tip = np.column_stack([r * np.cos(th / 8), r * np.sin(th / 8), 5.0 * np.sin(th / 5)])
    return tip, ax




def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1e4 and 1e5 poses instead of 1e4 and 1e6")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_kinematics.json"))
    args = ap.parse_args(argv)
    sizes = [10_000, 100_000] if args.quick else [10_000, 1_000_000]
    rows = []
    for name in ("xyzac-trt", "xyzac-hh"):
        m = load_machine(name)
        for n in sizes:
            tip, ax = pass_poses(n)
            rep = 3 if n <= 100_000 else 1
            t_inv, _ = best_of(lambda: m.inverse(tip, ax), rep)
            t_sel, sel = best_of(lambda: select_branch(m, tip, ax), rep)
            t_nl, (td, od) = best_of(lambda: nonlinear_error(m, sel.joints, samples=16), rep)
            row = {"machine": name, "poses": n,
                   "inverse_poses_per_s": n / t_inv,
                   "inverse_select_poses_per_s": n / t_sel,
                   "nonlinear_error_blocks_per_s": (n - 1) / t_nl,
                   "select_s": t_sel, "nonlinear_s": t_nl,
                   "singular_poses": int(sel.singular.sum()),
                   "jumps": int(sel.jumps.sum()),
                   "limit_violations": int(sel.limit_violation.sum()),
                   "nonlinear_error_max_mm": float(td.max()),
                   "orientation_error_max_deg": float(np.degrees(od.max()))}
            rows.append(row)
            print(f"{name:10s} N={n:>8d}  inverse {row['inverse_poses_per_s']:11.3e}/s  "
                  f"inverse+select {row['inverse_select_poses_per_s']:11.3e}/s  "
                  f"nonlinear_error {row['nonlinear_error_blocks_per_s']:11.3e} blocks/s  "
                  f"(singular {row['singular_poses']}, jumps {row['jumps']}, "
                  f"limit violations {row['limit_violations']})", flush=True)

    # densify one 1e4-pose pass to 0.1 um
    m = load_machine("xyzac-trt")
    tip, ax = pass_poses(10_000)
    sel = select_branch(m, tip, ax)
    tol = 1e-4
    t_d, D = best_of(lambda: densify(m, tip, ax, sel.joints, tol), 1)
    after = float(nonlinear_error(m, D.joints)[0].max())
    dens = {"poses_in": 10_000, "poses_out": int(len(D.tip)), "tol_mm": tol,
            "before_max_mm": float(nonlinear_error(m, sel.joints)[0].max()),
            "after_max_mm": after, "seconds": t_d}
    print(f"densify: {dens['poses_in']} -> {dens['poses_out']} poses in {t_d:.3f} s, "
          f"max nonlinear error {dens['before_max_mm']:.4g} -> {after:.4g} mm (tol {tol:g})")

    out = {"benchmark": "kinematics", "quick": args.quick, "machine_info": machine_info(),
           "results": rows, "densify": dens}
    p = Path(args.out)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(out, indent=2))
    print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
