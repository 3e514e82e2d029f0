"""The adaptive toolpath's prefetch at 2 workers, with and without the window submitted ahead.

    python benchmarks/bench_prefetch.py                       # large saddle, 3 rounds
    python benchmarks/bench_prefetch.py --jobs demo_saddle_ac --rounds 5

Builds one suite job's toolpath (``make_toolpath``, the toolpath stage alone) on a local
pool of two (this process is one of the workers), alternating runs with the next
window submitted while the search uses the current one (``lookahead``) and without
(the window computed only when the search needs it). Reports per run the wall time,
this process's CPU, the pool process's CPU and busy share of the wall time (from the
timeline's tasks), the windows and how many were ready ahead; checks that every run's
toolpath equals the first. Medians per mode. Writes
``benchmarks/results/bench_prefetch.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def run(op, lookahead: bool) -> tuple[dict, object]:
    from orient_opt import parallel
    from orient_opt.parallel import timeline
    from orient_opt.parallel import toolpath as ptp
    from orient_opt.planner.stages import make_toolpath
    made = []

    def prefetcher():
        made.append(ptp.PassPrefetch(parallel.current(), parallel.current().workers, lookahead=lookahead))
        return made[-1]

    ptp_prefetcher, ptp.prefetcher = ptp.prefetcher, prefetcher
    try:
        with parallel.ProcessExecutor(2) as ex, parallel.use(ex), timeline.record() as tl:
            ex.map(len, [[0]])                       # the pool started before the clock
            t, c = timeline.clock(), time.process_time()
            tp = make_toolpath(op)
            wall, cpu = timeline.clock() - t, time.process_time() - c
    finally:
        ptp.prefetcher = ptp_prefetcher
    pool = [e for e in tl.events if e.kind == "task" and e.pid != tl.pid and e.start >= t]
    busy = sum(e.end - e.start for e in pool)
    pf = made[0]
    return {"lookahead": lookahead, "wall_s": wall, "main_cpu_s": cpu, "pool_cpu_s": sum(e.cpu for e in pool),
            "pool_busy_share": busy / wall if wall > 0 else 0.0, "windows": pf.windows,
            "windows_ready_ahead": pf.ahead_used, "passes": int(tp.n_passes), "load": os.getloadavg()[0]}, tp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", nargs="+", default=["large_saddle_ac"])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "bench_prefetch.json")
    args = ap.parse_args(argv)
    import numpy as np

    from orient_opt.planner.frame import Frame
    from orient_opt.planner.stages import operation_of_job
    from orient_opt.suite import load_case_job, load_suite
    result = {"command": "python benchmarks/bench_prefetch.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "jobs": {}}
    same = True
    for name in args.jobs:
        case = next(c for c in load_suite() if Path(c["job"]).stem == name)
        job = load_case_job(case)
        op = operation_of_job(job, Frame.of_job(job))
        runs, ref = [], None
        for _ in range(args.rounds):
            for lookahead in (False, True):
                rec, tp = run(op, lookahead)
                ref = tp if ref is None else ref
                rec["same_toolpath"] = all(np.array_equal(getattr(tp, k), getattr(ref, k))
                                           for k in ("cc_points", "uv", "normals", "pass_index"))
                same &= rec["same_toolpath"]
                runs.append(rec)
                print(f"{name} lookahead={lookahead!s:5} wall {rec['wall_s']:6.2f} s  main CPU {rec['main_cpu_s']:5.2f} s"
                      f"  pool CPU {rec['pool_cpu_s']:5.2f} s  pool busy {rec['pool_busy_share']:.0%}  windows"
                      f" {rec['windows']} ({rec['windows_ready_ahead']} ahead)  load {rec['load']:.1f}", flush=True)
        summary = {str(m): {k: statistics.median(r[k] for r in runs if r["lookahead"] == m)
                            for k in ("wall_s", "main_cpu_s", "pool_cpu_s", "pool_busy_share")} for m in (False, True)}
        result["jobs"][name] = {"runs": runs, "medians": summary}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
        print(name, json.dumps(summary))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
