"""The output files of the same plans written by this tree and by a git revision: same bytes?

Usage::

    python benchmarks/write_identity.py s17-start                 # the suite at quick size
    python benchmarks/write_identity.py s17-start --full --jobs large_saddle_ac
    python benchmarks/write_identity.py s18-start --full --jobs large_saddle_ac --write-workers 2

Plans each suite job once in this tree (``--full``: at full size) and pickles the
plans; then, in one fresh interpreter per tree (this tree and ``REV`` checked out into
a temporary git worktree, each alone on ``PYTHONPATH``), loads the same plans and
writes, for every dialect, the program (``allow_infeasible``), and the plan folder
(``Plan.write``: ``plan.json``, the program, ``toolpath.csv``, ``report.html``,
``report_data.npz``; ``--no-report`` leaves the report out). Compares the SHA-256 of
every text and file and reports the CPU seconds of ``Plan.write`` in each tree.
Writes ``benchmarks/results/write_identity.json``; exits 1 when any output differs.
A tree from before ``orient_opt.collision.mesh`` loads this tree's array meshes
(``TriangleMesh``, a surface job's part) as ``trimesh.Trimesh`` of the same arrays.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

_PLAN = r"""
import pickle, sys
from pathlib import Path
from orient_opt.planner import plan
from orient_opt.suite import load_case_job, load_suite
full, out = sys.argv[1] == "1", Path(sys.argv[2])
for name in sys.argv[3:]:
    case = next(c for c in load_suite() if Path(c["job"]).stem == name)
    p = plan(load_case_job(case, quick=not full), workers=1)
    (out / f"{name}.pkl").write_bytes(pickle.dumps(p))
"""

_WRITE = r"""
import hashlib, json, pickle, sys, time
from pathlib import Path
import orient_opt
from orient_opt.post import DIALECTS
root, tmp, report, workers = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] == "1", int(sys.argv[4])
assert Path(orient_opt.__file__).resolve().is_relative_to(root.resolve()), orient_opt.__file__
try:
    import orient_opt.collision.mesh
except ImportError:     # a tree before collision.mesh: this tree's array meshes load as trimesh meshes
    import types, trimesh
    shim = types.ModuleType("orient_opt.collision.mesh")
    def _triangle_mesh(v, f, n, meta):
        m = trimesh.Trimesh(vertices=v, faces=f, process=False, **({} if n is None else {"vertex_normals": n}))
        m.metadata.update(meta)
        return m
    shim._triangle_mesh = _triangle_mesh
    sys.modules[shim.__name__] = shim
res = {"hashes": {}, "write_cpu_s": {}, "program_cpu_s": {}}
for name in sys.argv[5:]:
    p = pickle.loads((tmp / f"{name}.pkl").read_bytes())
    for d in DIALECTS:
        c = time.process_time()
        try:
            text, _ = p.program(d, allow_infeasible=True)
            h = hashlib.sha256(text.encode()).hexdigest()
        except Exception as exc:             # a dialect that refuses the machine: the same refusal
            h = f"{type(exc).__name__}: {exc}"
        res["program_cpu_s"][f"{name}/{d}"] = time.process_time() - c
        res["hashes"][f"{name}/program {d}"] = h
    out = tmp / f"{root.name}-{name}"
    c = time.process_time()
    files = p.write(out, report=report, allow_infeasible=True, workers=workers)
    res["write_cpu_s"][name] = time.process_time() - c
    for k, f in sorted(files.items()):
        res["hashes"][f"{name}/{k}"] = hashlib.sha256(f.read_bytes()).hexdigest()
print("WRITE_IDENTITY " + json.dumps(res))
"""


def _child(code: str, tree: Path, *args) -> str:
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=env, capture_output=True,
                          text=True, cwd=tree)
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: exit {proc.returncode}: {proc.stderr.strip()[-800:]}")
    return proc.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rev")
    ap.add_argument("--jobs", nargs="+", default=None, help="suite job stems (default: all)")
    ap.add_argument("--full", action="store_true", help="full-size jobs (default: quick)")
    ap.add_argument("--no-report", action="store_true")
    ap.add_argument("--write-workers", type=int, default=1,
                    help="Plan.write(workers=N) in both trees (from 2: the outputs' texts made in a second "
                         "process for plans of 20 000 poses or more)")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "write_identity.json")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from orient_opt.suite import load_suite
    jobs = args.jobs or [Path(c["job"]).stem for c in load_suite() if args.full or not c.get("full_only")]
    with tempfile.TemporaryDirectory(prefix="write-identity-") as tmp:
        tmp = Path(tmp)
        rev_tree = tmp / "rev"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(rev_tree), args.rev],
                       check=True, capture_output=True)
        try:
            t = time.perf_counter()
            _child(_PLAN, ROOT, int(args.full), tmp, *jobs)
            print(f"planned {len(jobs)} jobs in {time.perf_counter() - t:.0f} s", flush=True)
            res = {}
            for label, tree in (("this", ROOT), (args.rev, rev_tree)):
                line = next(ln for ln in _child(_WRITE, tree, tree, tmp, int(not args.no_report), args.write_workers,
                                                   *jobs).splitlines()
                            if ln.startswith("WRITE_IDENTITY "))
                res[label] = json.loads(line.split(" ", 1)[1])
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(rev_tree)],
                           capture_output=True)
    a, b = res["this"]["hashes"], res[args.rev]["hashes"]
    differ = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    for name in jobs:
        print(f"{name:18s} Plan.write CPU {res[args.rev]['write_cpu_s'][name]:6.2f} s at {args.rev}, "
              f"{res['this']['write_cpu_s'][name]:6.2f} s here; outputs differing: "
              f"{sum(k.startswith(name + '/') for k in differ)} of {sum(k.startswith(name + '/') for k in a)}")
    record = {"command": "python benchmarks/write_identity.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "rev": args.rev, "load_before": os.getloadavg()[0], "jobs": jobs, "compared": len(a),
              "differing": differ, "write_cpu_s": {k: v["write_cpu_s"] for k, v in res.items()},
              "program_cpu_s": {k: v["program_cpu_s"] for k, v in res.items()}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"{len(a)} outputs compared, {len(differ)} differ" + (f": {differ[:10]}" if differ else ""))
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
