"""Benchmark of orient_opt.feed.schedule against toppra.

Run:  /work/main/.venv/bin/python benchmarks/bench_feed.py [--quick]

Times the look-ahead scheduler on a smooth five-axis path (a spiral with tilting A and
turning C on the LinuxCNC ``xyzac-trt`` sim limits) of 1e4 and 1e5 poses, and toppra
(TOPPRA, joint velocity + acceleration constraints, cubic spline through the same
poses) on the smaller paths; prints a table and writes
``benchmarks/results/bench_feed.json`` with the machine info.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from orient_opt.feed import schedule
from orient_opt.suite import best_of, machine_info


def spiral_path(n: int, turns: float = 10.0):
    th = np.linspace(0.0, 2 * np.pi * turns, n)
    r = 40.0 + 10.0 * th / th[-1]
    q = np.column_stack([r * np.cos(th), r * np.sin(th), 3.0 * np.sin(3 * th),
                         np.radians(20.0) * np.sin(th), 0.5 * th])
    return q, q[:, :3].copy()




def toppra_run(q, vel, acc):
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    ta.setup_logging("WARNING")
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))))
    path = ta.SplineInterpolator(s / s[-1], q)
    cons = [constraint.JointVelocityConstraint(np.column_stack((-vel, vel))),
            constraint.JointAccelerationConstraint(np.column_stack((-acc, acc)))]
    inst = algo.TOPPRA(cons, path, gridpoints=s / s[-1], parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0, 0)
    return None if traj is None else traj.duration


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reduced sizes")
    args = ap.parse_args(argv)
    from orient_opt.kinematics import load_machine
    m = load_machine("xyzac-trt")
    sizes = (1_000, 10_000) if args.quick else (10_000, 100_000)
    toppra_sizes = (1_000,) if args.quick else (1_000, 10_000)
    feed = 1e9            # feed not binding, so toppra (no feed constraint) solves the same problem
    rows = []
    toppra_run(spiral_path(50)[0], m.velocity, m.acceleration)   # warm-up: imports, first-call setup
    for n in sorted(set(sizes) | set(toppra_sizes)):
        q, tip = spiral_path(n)
        t_ours, sc = best_of(lambda: schedule(m, q, tip, feed), 5)
        row = {"poses": n, "schedule_s": t_ours, "cycle_time_s": sc.cycle_time_s}
        if n in toppra_sizes:
            t_tp, dur = best_of(lambda: toppra_run(q, m.velocity, m.acceleration), 1)
            row.update(toppra_s=t_tp, toppra_cycle_time_s=dur,
                       cycle_time_rel_diff=None if dur is None else (sc.cycle_time_s - dur) / dur)
        rows.append(row)
    print(f"{'poses':>8} {'schedule s':>11} {'cycle s':>9} {'toppra s':>9} {'toppra cycle':>13} {'diff':>7}")
    for r in rows:
        tp = (f"{r['toppra_s']:9.3f} {r['toppra_cycle_time_s']:13.3f} {100 * r['cycle_time_rel_diff']:6.2f}%"
              if "toppra_s" in r else f"{'-':>9} {'-':>13} {'-':>7}")
        print(f"{r['poses']:>8} {r['schedule_s']:11.4f} {r['cycle_time_s']:9.3f} {tp}")
    big = {r["poses"]: r["schedule_s"] for r in rows}
    ratio = big[max(sizes)] / big[min(sizes)]
    print(f"time ratio {max(sizes)} / {min(sizes)} poses: {ratio:.2f} (linear = {max(sizes) / min(sizes):.0f})")
    out = {"benchmark": "feed", "quick": args.quick, "machine_preset": m.name,
           "feed_mm_min": feed, "servo_period_s": 1e-3, "rows": rows, "time_ratio": ratio,
           "machine_info": machine_info(), "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "bench_feed.json").write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
