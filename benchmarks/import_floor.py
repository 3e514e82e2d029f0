"""What a cold plan pays before any planning work: the imports and numba's first dispatch.

Usage::

    python benchmarks/import_floor.py                    # the demo job, 5 rounds
    python benchmarks/import_floor.py --job impeller_blade --rounds 3

1. One fresh interpreter loads the job (``orient_opt.suite``), plans it (one thread,
   one planner worker) and records the modules the plan imported, in import order.
2. ``--rounds`` times, alternated, in fresh interpreters (one thread each):

   * ``interpreter``: ``python -c pass``;
   * ``third-party``: the interpreter importing every module of step 1 outside
     ``orient_opt`` and the standard library's own (numpy, scipy's submodules,
     trimesh, numba, fcl, osqp, ...), in step 1's order;
   * ``numba first use``: after those imports, the first call of one cached compiled
     kernel (``orient_opt.nurbs`` evaluation: numba's typing and target context set-up
     and one cache load; every further kernel is a cache load only);
   * ``cold plan``: the job loaded, then ``plan(job)`` timed alone (what
     ``profile_suite.py`` reports as the plan), and a second ``plan(job)`` in the same
     interpreter (warm).

3. With ``--marginal MOD ...``: the same rounds, each ``MOD`` imported alone in a fresh
   interpreter after ``--base`` (numpy, scipy.linalg, scipy.sparse, numba, fcl: what the
   planner imports itself), so each figure is what that module adds (``trimesh``: with
   the networkx, shapely, scipy.optimize/spatial/special it imports).

Every run has an empty on-disk cache (``orient_opt.disk_cache``), as for a part never
planned before.  CPU seconds (``resource.getrusage``: user + system of the process); medians over the
rounds and every round in ``benchmarks/results/import_floor[_JOB].json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": "1", "ORIENT_OPT_WORKERS": "1"}

_CPU = "import resource as _r\ndef cpu():\n    u = _r.getrusage(_r.RUSAGE_SELF)\n    return u.ru_utime + u.ru_stime\n"

_RECORD = _CPU + """
import json, sys
from pathlib import Path
from orient_opt.suite import load_case_job, load_suite
case = next(c for c in load_suite() if Path(c["job"]).stem == sys.argv[1])
job = load_case_job(case)
before = list(sys.modules)
import orient_opt
orient_opt.plan(job, workers=1)
seen = set(before)
new = [m for m in sys.modules if m not in seen]
print(json.dumps(new))
"""

_IMPORTS = _CPU + """
import importlib, json, sys
mods = json.loads(open(sys.argv[1]).read())
c0 = cpu()
for m in mods:
    try:
        importlib.import_module(m)
    except Exception:
        pass
c1 = cpu()
import numpy as np
from orient_opt.nurbs import generators
s = generators.saddle()
c2 = cpu()
s.evaluate(np.array([0.5]), np.array([0.5]))
c3 = cpu()
print(json.dumps({"process_start": c0, "third_party": c1 - c0, "numba_first_use": c3 - c2}))
"""

_PLAN = _CPU + """
import json, sys
from pathlib import Path
c0 = cpu()
from orient_opt.suite import load_case_job, load_suite
import orient_opt
case = next(c for c in load_suite() if Path(c["job"]).stem == sys.argv[1])
job = load_case_job(case)
c1 = cpu()
orient_opt.plan(job, workers=1)
c2 = cpu()
orient_opt.plan(job, workers=1)
c3 = cpu()
print(json.dumps({"process_start": c0, "load_job": c1 - c0, "plan_cold": c2 - c1, "plan_warm": c3 - c2}))
"""


_MARGINAL = _CPU + """
import importlib, json, sys
for m in sys.argv[1].split(","):
    importlib.import_module(m)
c0 = cpu()
importlib.import_module(sys.argv[2])
print(json.dumps(cpu() - c0))
"""

#: what the planner itself imports before the modules ``--marginal`` measures
BASE = ("numpy", "scipy.linalg", "scipy.sparse", "numba", "fcl")


def _run(code: str, *args: str) -> dict | list:
    env = {**os.environ, **_ENV, "PYTHONPATH": str(ROOT)}
    env.pop("ORIENT_OPT_CACHE", None)
    with tempfile.TemporaryDirectory(prefix="import_floor_cache_") as cache:
        env["ORIENT_OPT_CACHE_DIR"] = cache          # every run a new part: nothing read back from disk
        r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env,
                           cwd=str(ROOT))
    if r.returncode != 0:
        raise SystemExit(f"import_floor: a run failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def _interpreter() -> float:
    env = {**os.environ, **_ENV}
    r = subprocess.run([sys.executable, "-c", _CPU + "print(cpu())"], capture_output=True, text=True, env=env)
    return float(r.stdout.strip())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--job", default="demo_saddle_ac", help="suite case name (default: the demo)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--marginal", nargs="*", metavar="MOD",
                    help="also time importing each MOD alone after --base (e.g. trimesh networkx osqp)")
    ap.add_argument("--base", nargs="*", default=list(BASE), metavar="MOD",
                    help=f"modules imported before each --marginal one (default: {' '.join(BASE)})")
    args = ap.parse_args(argv)
    mods = _run(_RECORD, args.job)
    stdlib = set(sys.stdlib_module_names)
    third = [m for m in mods if m.split(".")[0] not in stdlib and not m.startswith("orient_opt")
             and not m.startswith("_")]
    mod_file = Path(os.environ.get("TMPDIR", "/tmp")) / f"import_floor_{os.getpid()}.json"
    mod_file.write_text(json.dumps(third))
    rounds = []
    try:
        for k in range(args.rounds):
            with open("/proc/loadavg") if Path("/proc/loadavg").exists() else open(os.devnull) as f:
                load = f.read().split()[:1]
            rec = {"interpreter": _interpreter(), **_run(_IMPORTS, str(mod_file))}
            rec.update({k_: v for k_, v in _run(_PLAN, args.job).items() if k_ != "process_start"})
            for m in args.marginal or ():
                rec[f"marginal:{m}"] = float(_run(_MARGINAL, ",".join(args.base), m))
            rec["load_1min"] = float(load[0]) if load else None
            rounds.append(rec)
            print(f"round {k + 1}: " + ", ".join(f"{n} {v:.3f}" for n, v in rec.items() if isinstance(v, float)),
                  flush=True)
    finally:
        mod_file.unlink(missing_ok=True)
    keys = [k for k in rounds[0] if k not in ("process_start", "load_1min")]
    med = {k: statistics.median(r[k] for r in rounds) for k in keys}
    tops = sorted({m.split(".")[0] for m in third})
    out = {"command": "python benchmarks/import_floor.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "date": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": platform.processor() or platform.machine(),
           "python": platform.python_version(), "job": args.job, "third_party_packages": tops,
           "third_party_modules": len(third), "marginal_base": args.base if args.marginal else None,
           "median_cpu_s": med, "rounds": rounds}
    path = args.out or HERE / "results" / ("import_floor.json" if args.job == "demo_saddle_ac"
                                           else f"import_floor_{args.job}.json")
    path.write_text(json.dumps(out, indent=1) + "\n")
    print("medians (CPU s): " + ", ".join(f"{k} {v:.3f}" for k, v in med.items()))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
