"""Benchmark: cutter-contact toolpaths (issue 3).

For each case and strategy, the toolpath is generated, then *measured* with
``measure_chord_error`` / ``measure_scallop`` (DESIGN.md §8), and reported:

* ``adaptive`` — chord-error step along the pass, measured scallop step-over;
* ``knots``    — the paper's §3.3 strategy (mid-knot insertion until both limits hold,
  CC points at the refined surface's knots);
* ``uniform``  — the smallest uniform parameter grid that meets the same two limits
  (found by search and verified by measurement): the baseline the point-count ratio is
  taken against.  ``uniform_fixed`` times the generation of that same grid with the
  counts given, i.e. the raw evaluation speed without the search.

Cases: the bicubic saddle (100 mm, ball R3) and an impeller blade flank from
``meshes/impeller.step`` (trimmed face, ball R2); ``--quick``: smaller saddle, looser
tolerances.  Figures: CC points/s of generation, and ``points / uniform points``
(adaptive must need fewer).

Run: ``.venv/bin/python benchmarks/bench_toolpath.py [--quick]``; writes
``benchmarks/results/bench_toolpath.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def cases(quick: bool):
    from orient_opt.io import read_step
    from orient_opt.nurbs.generators import saddle
    from orient_opt.tools import BallEnd

    out = []
    if quick:
        out.append(dict(name="saddle-50mm", surface=saddle(size=50.0, height=5.0), face=None,
                        tool=BallEnd(3.0, 12.0, 50.0), chord_tol=0.01, scallop_height=0.05))
    else:
        out.append(dict(name="saddle-100mm", surface=saddle(), face=None,
                        tool=BallEnd(3.0, 12.0, 50.0), chord_tol=0.005, scallop_height=0.02))
    step = ROOT / "meshes" / "impeller.step"
    if step.exists():
        faces = read_step(step)
        blades = [f for f in faces if f.surface.degree_v == 1 and f.surface.shape == (10, 2)]
        f = blades[0]
        out.append(dict(name=f"impeller-blade-face{f.index}", surface=f.surface, face=f,
                        tool=BallEnd(2.0, 10.0, 50.0),
                        chord_tol=0.02 if quick else 0.005,
                        scallop_height=0.05 if quick else 0.01))
    return out


def run_case(c: dict) -> dict:
    from orient_opt.toolpath import isoparametric, measure_chord_error, measure_scallop

    src = c["face"] if c["face"] is not None else c["surface"]
    surf = c["surface"]
    trim = c["face"].trim_loops if c["face"] is not None else None
    kw = dict(chord_tol=c["chord_tol"], scallop_height=c["scallop_height"], max_step=5.0)
    rows = {}
    for strat in ("adaptive", "knots", "uniform", "uniform_fixed"):
        extra = {}
        if strat == "uniform_fixed":
            extra = dict(strategy="uniform", n_points=rows["uniform"]["uniform_counts"])
        else:
            extra = dict(strategy=strat)
        t0 = time.perf_counter()
        tp = isoparametric(src, c["tool"], **kw, **extra)
        dt = time.perf_counter() - t0
        t1 = time.perf_counter()
        chord = float(np.nanmax(measure_chord_error(surf, tp)))
        scallop = float(measure_scallop(surf, tp, c["tool"], trim=trim))
        tm = time.perf_counter() - t1
        rows[strat] = {
            "points": len(tp), "passes": tp.n_passes, "time_s": dt, "points_per_s": len(tp) / dt,
            "chord_error_max_mm": chord, "scallop_max_mm": scallop,
            "meets_limits": bool(chord <= c["chord_tol"] and scallop <= c["scallop_height"]),
            "measure_time_s": tm,
            "uniform_counts": list(tp.info.get("uniform_counts", ())) or None,
        }
    nu = rows["uniform"]["points"]
    for s in rows:
        rows[s]["ratio_to_uniform"] = rows[s]["points"] / nu
    return {"case": c["name"], "chord_tol_mm": c["chord_tol"], "scallop_height_mm": c["scallop_height"],
            "tool_radius_mm": c["tool"].radius, "strategies": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller surfaces, looser tolerances")
    args = ap.parse_args(argv)
    from orient_opt.suite import machine_info

    results = []
    hdr = (f"{'case':28s} {'strategy':14s} {'points':>7s} {'passes':>6s} {'time s':>7s} "
           f"{'pts/s':>8s} {'chord mm':>9s} {'scallop mm':>10s} {'ok':>3s} {'/uniform':>8s}")
    print(hdr)
    print("-" * len(hdr))
    for c in cases(args.quick):
        r = run_case(c)
        results.append(r)
        for s, v in r["strategies"].items():
            print(f"{r['case']:28s} {s:14s} {v['points']:7d} {v['passes']:6d} {v['time_s']:7.2f} "
                  f"{v['points_per_s']:8.0f} {v['chord_error_max_mm']:9.5f} {v['scallop_max_mm']:10.5f} "
                  f"{'yes' if v['meets_limits'] else 'NO':>3s} {v['ratio_to_uniform']:8.3f}")
        print(f"{'':28s} limits: chord {r['chord_tol_mm']} mm, scallop {r['scallop_height_mm']} mm, "
              f"ball R{r['tool_radius_mm']:g}")
    out = {"benchmark": "toolpath", "quick": bool(args.quick), "machine": machine_info(),
           "results": results}
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / "bench_toolpath.json").write_text(json.dumps(out, indent=2))
    print(f"wrote {res / 'bench_toolpath.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
