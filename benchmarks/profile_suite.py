"""Profile every suite job end to end: wall and CPU time per stage, one fresh interpreter per run.

Usage::

    python benchmarks/profile_suite.py                       # full sizes, 3 runs per job
    python benchmarks/profile_suite.py --quick --repeat 1 --warm
    python benchmarks/profile_suite.py --jobs demo_saddle_ac impeller_blade --profile
    python benchmarks/profile_suite.py --rev s14-start --jobs demo_saddle_ac   # A/B, alternating

Each run plans one job of ``problems/suite.toml`` in a fresh interpreter (only the
tree under test on ``PYTHONPATH``, one BLAS/OpenMP thread, one planner worker unless
``--workers N``: the CPU figures are the planning process's own) and records:

* ``plan``: the ``plan(job)`` call, baselines included, report excluded: wall time
  and user+system CPU time of the process (``resource.getrusage``), so runs on a
  loaded machine can be read by their CPU time;
* ``process``: the same from before ``import orient_opt`` to the end of ``plan``
  (imports, job parsing and the plan; Python's own start-up excluded);
* ``write``: ``Plan.write(..., report=False)`` (plan.json, program, toolpath.csv);
* per stage of ``Plan.timings``: wall and CPU seconds (``metrics.baselines``: the
  baselines' part of ``metrics``);
* with ``--warm``: the same job planned a second time in the same interpreter
  (``warm``: imports done, compiled kernels loaded), the re-planning case;
* with ``--profile``: the ``--top`` functions by own and by cumulative CPU time
  (``cProfile`` timed by ``time.process_time``; the profiled run is an extra run,
  not one of the timed ones).

Each tree's modules are compiled to bytecode once, by an untimed warm-up run (with the
numba kernels' caches), into a temporary ``PYTHONPYCACHEPREFIX`` folder that the timed
runs read, as an installed package has its bytecode (``pip install`` compiles it);
``--bytecode source`` makes every run compile the tree's sources instead (what a source
tree gives with ``PYTHONDONTWRITEBYTECODE`` set).

The on-disk cache (``orient_opt.disk_cache``: STEP reads, collision distance fields)
is set per run by ``--cache``: ``empty`` (default) gives every run a new empty cache
folder, so a job pays the STEP reader, the fuse and the field as for a part never
planned before; ``warm`` gives each tree one folder, filled by an untimed run of each
job first, so the timed runs are the cold start of a part planned before (a new
interpreter, the mesh, faces and field read back from disk).  Trees without the cache
ignore the setting.

With ``--rev REV`` the same runs are made with REV checked out in a temporary
git worktree, alternating (this tree, REV, this tree, ...), and the JSON gets the
medians of both and their ratio per job. Writes
``benchmarks/results/profile_suite[_quick].json`` (``--out`` to change).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")

# The child: plans one job in a fresh interpreter and prints one JSON line.
_CHILD = r"""
import json, resource, sys, time
from contextlib import contextmanager
from pathlib import Path

def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime

root, job_name, quick, profile, top, out, warm = sys.argv[1], sys.argv[2], sys.argv[3] == "1", \
    sys.argv[4] == "1", int(sys.argv[5]), sys.argv[6], sys.argv[7] == "1"
w0, c0 = time.perf_counter(), cpu()
import orient_opt
assert Path(orient_opt.__file__).resolve().is_relative_to(Path(root).resolve()), orient_opt.__file__
from orient_opt.suite import load_case_job, load_suite
w_import, c_import = time.perf_counter() - w0, cpu() - c0

# stage CPU times beside the planner's wall times: a subclass of its stage timer
import importlib
mod = None
for name in ("orient_opt.planner.run", "orient_opt.planner"):
    try:
        m = importlib.import_module(name)
    except ImportError:
        continue
    if hasattr(m, "_Stages"):
        mod = m
        break
stage_cpu, sub_stages = {}, {}
if mod is not None:
    Base = mod._Stages

    class Stages(Base):
        @contextmanager
        def __call__(self, name):
            c = time.process_time()
            try:
                with Base.__call__(self, name):
                    yield
            finally:
                stage_cpu[name] = stage_cpu.get(name, 0.0) + time.process_time() - c

    mod._Stages = Stages
    # the baselines run inside the "metrics" stage: timed on their own as "metrics.baselines"
    if hasattr(mod, "baselines"):
        _baselines = mod.baselines

        def baselines(*a, **k):
            w, c = time.perf_counter(), time.process_time()
            try:
                return _baselines(*a, **k)
            finally:
                sub_stages["metrics.baselines"] = {"wall_s": time.perf_counter() - w,
                                                   "cpu_s": time.process_time() - c}

        mod.baselines = baselines

cases = [c for c in load_suite() if not (quick and c.get("full_only"))]
case = next(c for c in cases if Path(c["job"]).stem == job_name)
job = load_case_job(case, quick=quick)
prof = None
if profile:
    import cProfile
    prof = cProfile.Profile(time.process_time)
w1, c1 = time.perf_counter(), cpu()
if prof is not None:
    prof.enable()
p = orient_opt.plan(job)
if prof is not None:
    prof.disable()
w2, c2 = time.perf_counter(), cpu()
p.write(out, report=False)
w3, c3 = time.perf_counter(), cpu()
stages = {k: {"wall_s": v, "cpu_s": stage_cpu.get(k)} for k, v in p.timings.items() if k != "total"}
stages.update(sub_stages)
again = None
if warm:
    # the same job planned again in this interpreter: imports and compiled kernels warm
    stage_cpu.clear()
    w4, c4 = time.perf_counter(), cpu()
    q = orient_opt.plan(job)
    w5, c5 = time.perf_counter(), cpu()
    again = {"wall_s": w5 - w4, "cpu_s": c5 - c4,
             "stages": {**{k: {"wall_s": v, "cpu_s": stage_cpu.get(k)} for k, v in q.timings.items()
                           if k != "total"}, **sub_stages}}
rec = {"status": p.status, "cc_points": int(p.metrics.get("cc_points") or 0), "poses": int(len(p.joints)),
       "import": {"wall_s": w_import, "cpu_s": c_import},
       "plan": {"wall_s": w2 - w1, "cpu_s": c2 - c1},
       "process": {"wall_s": w2 - w0, "cpu_s": c2 - c0},
       "write": {"wall_s": w3 - w2, "cpu_s": c3 - c2},
       "stages": stages, "warm": again}
if prof is not None:
    import pstats
    st = pstats.Stats(prof)
    rows = []
    for (fn, line, func), (cc, nc, tt, ct, _) in st.stats.items():
        rows.append({"function": f"{fn}:{line}({func})", "calls": nc, "own_cpu_s": tt, "cum_cpu_s": ct})
    rec["profile"] = {"by_own": sorted(rows, key=lambda r: -r["own_cpu_s"])[:top],
                      "by_cumulative": sorted(rows, key=lambda r: -r["cum_cpu_s"])[:top]}
print("PROFILE_SUITE " + json.dumps(rec))
"""

_LIST = r"""
import json, sys
from pathlib import Path
from orient_opt.suite import load_suite
quick = sys.argv[1] == "1"
print(json.dumps([Path(c["job"]).stem for c in load_suite() if not (quick and c.get("full_only"))]))
"""


#: Planner workers of every child (``$ORIENT_OPT_WORKERS``; ``--workers``).
WORKERS = 1


#: the STEP cache folder of each tree's runs (``--cache warm``); None: a new one per run
CACHE_DIRS: dict = {}


#: each tree's bytecode folder (``PYTHONPYCACHEPREFIX``; ``--bytecode compiled``), None: sources compiled per run
PYCACHE_DIRS: dict = {}


def _env(root: Path, cache_dir: Path | None = None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root), ORIENT_OPT_WORKERS=str(WORKERS))
    env.pop("ORIENT_OPT_CACHE", None)
    if str(root) in PYCACHE_DIRS:
        # bytecode written by the tree's warm-up run and read by the timed ones, as an
        # installed package has it (pip compiles it); PYTHONDONTWRITEBYTECODE would make
        # every run compile the tree's sources again
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(PYCACHE_DIRS[str(root)])
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    if cache_dir is not None:
        env["ORIENT_OPT_CACHE_DIR"] = str(cache_dir)
    for v in THREAD_VARS:
        env[v] = "1"
    return env


def _jobs(root: Path, quick: bool) -> list[str]:
    r = subprocess.run([sys.executable, "-c", _LIST, "1" if quick else "0"], capture_output=True,
                       text=True, env=_env(root), cwd=str(root))
    if r.returncode:
        raise SystemExit(f"listing the suite of {root} failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def run_once(root: Path, job: str, quick: bool, profile: bool = False, top: int = 25,
             warm: bool = False) -> dict:
    """One fresh-interpreter run of ``job`` under the tree ``root``."""
    with tempfile.TemporaryDirectory() as tmp:
        cache = CACHE_DIRS.get(str(root)) or Path(tmp) / "cache"
        r = subprocess.run([sys.executable, "-c", _CHILD, str(root), job, "1" if quick else "0",
                            "1" if profile else "0", str(top), str(Path(tmp) / "out"),
                            "1" if warm else "0"],
                           capture_output=True, text=True, env=_env(root, cache), cwd=str(root))
    for line in r.stdout.splitlines():
        if line.startswith("PROFILE_SUITE "):
            return json.loads(line[len("PROFILE_SUITE "):])
    tail = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit {r.returncode}"
    return {"error": tail}


def _median(runs: list[dict], *keys) -> float | None:
    vals = []
    for r in runs:
        v = r
        for k in keys:
            v = v.get(k) if isinstance(v, dict) else None
        if isinstance(v, (int, float)):
            vals.append(float(v))
    return statistics.median(vals) if vals else None


def summarise(runs: list[dict]) -> dict:
    """Medians of the runs of one job and tree."""
    ok = [r for r in runs if "error" not in r]
    out = {"runs": len(runs), "errors": [r["error"] for r in runs if "error" in r]}
    if not ok:
        return out
    out.update(status=ok[-1]["status"], cc_points=ok[-1]["cc_points"], poses=ok[-1]["poses"])
    for part in ("plan", "process", "import", "write"):
        out[part] = {k: _median(ok, part, k) for k in ("wall_s", "cpu_s")}
    stages = [k for k in ok[-1]["stages"]]
    out["stages"] = {s: {k: _median(ok, "stages", s, k) for k in ("wall_s", "cpu_s")} for s in stages}
    if ok[-1].get("warm"):
        out["warm"] = {k: _median(ok, "warm", k) for k in ("wall_s", "cpu_s")}
        out["warm"]["stages"] = {s: {k: _median(ok, "warm", "stages", s, k) for k in ("wall_s", "cpu_s")}
                                 for s in ok[-1]["warm"]["stages"]}
    return out


def _fmt_table(result: dict) -> str:
    lines = ["| job | tree | plan wall s | plan CPU s | process CPU s | warm re-plan CPU s | top stages (CPU s) |",
             "|---|---|---|---|---|---|---|"]
    for job, trees in result["jobs"].items():
        for tree, s in trees.items():
            if tree == "ratio" or "plan" not in s:
                continue
            st = sorted(((v["cpu_s"] or 0.0, k) for k, v in s["stages"].items()), reverse=True)[:4]
            lines.append(f"| {job} | {tree} | {s['plan']['wall_s']:.2f} | {s['plan']['cpu_s']:.2f} | "
                         f"{s['process']['cpu_s']:.2f} | "
                         + (f"{s['warm']['cpu_s']:.2f} | " if "warm" in s else "- | ") + ", ".join(f"{k} {v:.2f}" for v, k in st) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the suite's quick sizes")
    ap.add_argument("--jobs", nargs="+", metavar="NAME", help="only these jobs (suite case names)")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per job and tree")
    ap.add_argument("--profile", action="store_true", help="one extra cProfile run per job (this tree)")
    ap.add_argument("--top", type=int, default=25, help="functions listed per profile")
    ap.add_argument("--warm", action="store_true",
                    help="also plan each job a second time in the same interpreter (re-planning)")
    ap.add_argument("--rev", help="also time this git revision, alternating with this tree")
    ap.add_argument("--out", type=Path, help="JSON file (default benchmarks/results/profile_suite[_quick].json)")
    ap.add_argument("--cache", choices=("empty", "warm"), default="empty",
                    help="the on-disk cache of each run: empty (a new part) or warm (filled by an "
                         "untimed run of the job first)")
    ap.add_argument("--bytecode", choices=("compiled", "source"), default="compiled",
                    help="compiled (default): each tree's modules compiled once by its warm-up run, in "
                         "a temporary PYTHONPYCACHEPREFIX folder, and read by the timed runs (an installed "
                         "package); source: every run compiles the tree's sources (no bytecode written)")
    ap.add_argument("--workers", type=int, default=1,
                    help="planner workers per run (default 1: one core; the CPU figures are this process's)")
    args = ap.parse_args(argv)
    global WORKERS
    WORKERS = max(1, args.workers)

    from orient_opt.suite import machine_info

    out_path = args.out or HERE / "results" / f"profile_suite{'_quick' if args.quick else ''}.json"
    jobs = _jobs(ROOT, args.quick)
    if args.jobs:
        unknown = sorted(set(args.jobs) - set(jobs))
        if unknown:
            print(f"profile_suite: unknown jobs {unknown}; the suite has {jobs}", file=sys.stderr)
            return 2
        jobs = [j for j in jobs if j in args.jobs]
    result = {"command": "python benchmarks/profile_suite.py " + " ".join(argv if argv is not None
                                                                         else sys.argv[1:]),
              "date": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": machine_info(),
              "threads": 1, "workers": WORKERS, "quick": args.quick, "rev": args.rev, "cache": args.cache,
              "bytecode": args.bytecode, "jobs": {}}
    tmp = None
    trees = {"this": ROOT}
    cache_tmp = tempfile.TemporaryDirectory(prefix="profile_suite_cache_")
    try:
        if args.rev:
            tmp = Path(tempfile.mkdtemp(prefix="profile_suite_"))
            r = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tmp / "rev"),
                                args.rev], capture_output=True, text=True)
            if r.returncode:
                print(f"profile_suite: cannot check out {args.rev}: {r.stderr.strip()}", file=sys.stderr)
                return 2
            trees[args.rev] = tmp / "rev"
        if args.bytecode == "compiled":
            for t, root in trees.items():
                PYCACHE_DIRS[str(root)] = Path(cache_tmp.name) / ("pycache_" + t.replace("/", "_"))
        # a warm-up run per tree: compiled-kernel caches and bytecode written outside the timing
        for job in jobs[:1]:
            for root in trees.values():
                run_once(root, job, args.quick)
        if args.cache == "warm":
            for t, root in trees.items():
                CACHE_DIRS[str(root)] = Path(cache_tmp.name) / t.replace("/", "_")
        for job in jobs:
            if args.cache == "warm":               # the job's STEP reads written to the cache, untimed
                for root in trees.values():
                    run_once(root, job, args.quick)
            runs = {t: [] for t in trees}
            for i in range(args.repeat):
                order = list(trees.items()) if i % 2 == 0 else list(trees.items())[::-1]
                for tree, root in order:
                    rec = run_once(root, job, args.quick, warm=args.warm)
                    rec["load_avg"] = list(os.getloadavg())
                    runs[tree].append(rec)
                    print(f"{job} {tree} run {i + 1}: " + (
                        rec["error"] if "error" in rec else
                        f"plan {rec['plan']['wall_s']:.2f} s wall, {rec['plan']['cpu_s']:.2f} s CPU"),
                        flush=True)
            entry = {t: {**summarise(r), "samples": r} for t, r in runs.items()}
            if args.profile:
                entry["this"]["profile"] = run_once(ROOT, job, args.quick, profile=True,
                                                    top=args.top).get("profile")
            if args.rev and "plan" in entry["this"] and "plan" in entry[args.rev]:
                entry["ratio"] = {k: entry[args.rev]["plan"][k] / entry["this"]["plan"][k]
                                  for k in ("wall_s", "cpu_s")}
            result["jobs"][job] = entry
            out_path.parent.mkdir(parents=True, exist_ok=True)
            out_path.write_text(json.dumps(result, indent=1))
    finally:
        cache_tmp.cleanup()
        if tmp is not None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp / "rev")],
                           capture_output=True)
    print(_fmt_table(result))
    for job, e in result["jobs"].items():
        if "ratio" in e:
            print(f"{job}: {args.rev} / this = {e['ratio']['cpu_s']:.2f} (CPU), {e['ratio']['wall_s']:.2f} (wall)")
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
