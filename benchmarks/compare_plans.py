"""Plan every suite job in this tree and at a git revision; compare the two plans.

Usage::

    python benchmarks/compare_plans.py REV --quick              # quick sizes (as the tests)
    python benchmarks/compare_plans.py REV                      # full sizes
    python benchmarks/compare_plans.py REV --quick --jobs bump_pole_ac impeller_blade

Checks ``REV`` out into a temporary git worktree and plans each job of
``problems/suite.toml`` (``full_only`` cases skipped with ``--quick``, as
``benchmarks/run_suite.py`` does) under each tree, one fresh interpreter per tree
and job with that tree alone on ``PYTHONPATH``. Each tree's suite file gives its
jobs; the jobs compared are the ones both trees list.

Compared, for every job: ``status`` and ``reasons`` equal; every value of
``plan.json`` (metrics, baselines, collision, smoothing, series) equal, numbers
within ``--rtol`` relative (or ``--atol`` absolute, for values that should be 0);
``joints``, ``tip``, ``tool_axes``, ``cc_points``, ``block_times`` and the pose flags
with the same shapes and every element within ``--array-tol`` of scale ``max(1, |x|)``
(absolute below 1 mm or 1 rad, relative above: a coordinate that is 0 in one tree and
1e-13 in the other is the same pose). Wall-clock entries
(``timings_s``, the smoothing's ``build_time_s`` / ``solve_time_s``, at any depth) are
not compared, and paths into either tree read ``<tree>``; with ``--added-keys-ok``, ``plan.json`` keys that only this tree writes
(a new record field) are listed and not counted as differences. Prints, per job, the largest differences; exits 1 when any job differs,
0 when every job is identical within the tolerance.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

ARRAYS = ("joints", "tip", "tool_axes", "cc_points", "block_times", "pass_index", "retract_before",
          "inserted")
# wall-clock values: differ from run to run, not part of the plan (at any depth: a job of
# operations has them per operation)
IGNORED = {("timings_s",), ("smoothing", "build_time_s"), ("smoothing", "solve_time_s")}


def _ignored(path: tuple) -> bool:
    return any(path[i:] in IGNORED for i in range(len(path)))

# Runs in a fresh interpreter with only ``root`` on PYTHONPATH: lists the suite's jobs
# (``list``) or plans one job and writes ``<out>.json`` (plan.json) and ``<out>.npz``.
_CHILD = r"""
import json, sys
from pathlib import Path
root, what = sys.argv[1], sys.argv[2]
import numpy as np
import orient_opt
assert Path(orient_opt.__file__).resolve().is_relative_to(Path(root).resolve()), orient_opt.__file__
from orient_opt.suite import load_case_job, load_suite
quick = sys.argv[3] == "1"
cases = [c for c in load_suite() if not (quick and c.get("full_only"))]
if what == "list":
    print(json.dumps([Path(c["job"]).stem for c in cases]))
    sys.exit(0)
case = next(c for c in cases if Path(c["job"]).stem == what)
from orient_opt import plan
p = plan(load_case_job(case, quick=quick))
out = Path(sys.argv[4])
out.with_suffix(".json").write_text(json.dumps(p.to_dict()))
np.savez(out.with_suffix(".npz"), **{k: np.asarray(getattr(p, k)) for k in sys.argv[5].split(",")})
"""


def _child(root: Path, args: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(root))
    return subprocess.run([sys.executable, "-c", _CHILD, str(root), *args], capture_output=True,
                          text=True, env=env, cwd=str(root))


def _jobs(root: Path, quick: bool) -> list[str]:
    r = _child(root, ["list", "1" if quick else "0"])
    if r.returncode:
        raise SystemExit(f"listing the suite of {root} failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def _plan(root: Path, job: str, quick: bool, out: Path) -> dict:
    t = time.perf_counter()
    r = _child(root, [job, "1" if quick else "0", str(out), ",".join(ARRAYS)])
    wall = time.perf_counter() - t
    if r.returncode:
        return {"error": r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit {r.returncode}",
                "wall_s": wall}
    arrays = dict(np.load(out.with_suffix(".npz")))
    text = out.with_suffix(".json").read_text()
    for r in sorted({str(root.resolve()), str(root)}, key=len, reverse=True):     # paths into the tree (a job's files in warnings)
        text = text.replace(json.dumps(r)[1:-1], "<tree>")
    return {"plan": json.loads(text), "arrays": arrays, "wall_s": wall}


def _close(a: float, b: float, rtol: float, atol: float) -> tuple[bool, float]:
    """(within tolerance, relative difference) of two numbers; NaN equals NaN."""
    if a == b or (math.isnan(a) and math.isnan(b)):
        return True, 0.0
    d = abs(a - b)
    rel = d / max(abs(a), abs(b))
    return (d <= atol or rel <= rtol), rel


def compare_values(a, b, rtol: float, atol: float, path: tuple = (), added_ok: bool = False) -> list[dict]:
    """Differences between two JSON values: one record per differing leaf.

    Numbers compare within ``rtol`` relative or ``atol`` absolute; everything else
    (strings, None, booleans, key sets, list lengths) must be equal, except that with
    ``added_ok`` a key only ``b`` has is listed (``added``) but not a difference.
    Records carry the key ``path``, both values, the relative difference ``rel``
    (``inf`` for a structural difference) and ``ok`` (within tolerance).
    """
    if _ignored(path):
        return []
    num = (int, float)
    if isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool) and not isinstance(b, bool):
        ok, rel = _close(float(a), float(b), rtol, atol)
        return [] if rel == 0.0 else [{"path": path, "before": a, "after": b, "rel": rel, "ok": ok}]
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                if not _ignored(path + (k,)):
                    added = added_ok and k not in a
                    out.append({"path": path + (k,), "before": a.get(k, "<missing>"),
                                "after": b.get(k, "<missing>"), "rel": 0.0 if added else math.inf,
                                "ok": added, "added": added})
                continue
            out += compare_values(a[k], b[k], rtol, atol, path + (k,), added_ok)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [{"path": path, "before": f"{len(a)} items", "after": f"{len(b)} items",
                     "rel": math.inf, "ok": False}]
        if a and all(isinstance(x, num) and not isinstance(x, bool) for x in a + b):
            return compare_arrays(np.asarray(a, float), np.asarray(b, float), rtol, atol, path)
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out += compare_values(x, y, rtol, atol, path + (i,), added_ok)
        return out
    if a == b:
        return []
    return [{"path": path, "before": a, "after": b, "rel": math.inf, "ok": False}]


def compare_arrays(a: np.ndarray, b: np.ndarray, rtol: float, atol: float, path: tuple,
                   floor: float = 0.0) -> list[dict]:
    """The largest difference between two arrays (one record, or none when identical).

    Elements are within tolerance when ``|a - b| <= atol`` or
    ``|a - b| <= rtol * max(floor, |a|, |b|)``; ``rel`` is the difference over that scale.
    """
    if a.shape != b.shape:
        return [{"path": path, "before": f"shape {a.shape}", "after": f"shape {b.shape}",
                 "rel": math.inf, "ok": False}]
    a, b = a.astype(float), b.astype(float)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    if same.all():
        return []
    d = np.where(same, 0.0, np.abs(a - b))
    scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), floor)
    rel = np.where(same, 0.0, d / np.where(scale > 0, scale, 1.0))
    rel = np.where(np.isnan(rel), np.inf, rel)
    bad = ~same & ~((d <= atol) | (rel <= rtol))
    k = int(np.argmax(np.where(bad, rel, -1.0))) if bad.any() else int(np.argmax(rel))
    idx = np.unravel_index(k, a.shape)
    return [{"path": path + (f"[{','.join(map(str, idx))}]",), "before": float(a[idx]),
             "after": float(b[idx]), "rel": float(rel[idx]), "ok": not bad.any(),
             "count": int(np.count_nonzero(~same))}]


def compare_plans(before: dict, after: dict, rtol: float, atol: float, array_tol: float,
                  added_ok: bool = False) -> list[dict]:
    """Every difference between two planned jobs (``plan`` JSON and ``arrays``)."""
    out = compare_values(before["plan"], after["plan"], rtol, atol, added_ok=added_ok)
    for k in sorted(set(before["arrays"]) | set(after["arrays"])):
        if k not in before["arrays"] or k not in after["arrays"]:
            out.append({"path": (k,), "before": "<missing>" if k not in before["arrays"] else "array",
                        "after": "<missing>" if k not in after["arrays"] else "array",
                        "rel": math.inf, "ok": False})
            continue
        out += compare_arrays(before["arrays"][k], after["arrays"][k], array_tol, 0.0, (k,), floor=1.0)
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.12g}"
    s = json.dumps(v) if not isinstance(v, str) else v
    return s if len(s) <= 40 else s[:37] + "..."


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare against (a tag or commit)")
    ap.add_argument("--quick", action="store_true", help="the suite's quick sizes")
    ap.add_argument("--jobs", nargs="+", metavar="NAME", help="only these jobs (suite case names)")
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--atol", type=float, default=0.0, help="absolute tolerance of plan.json values")
    ap.add_argument("--array-tol", type=float, default=1e-9,
                    help="tolerance of the pose arrays, on the scale max(1, |x|)")
    ap.add_argument("--added-keys-ok", action="store_true",
                    help="plan.json keys only this tree writes are listed, not differences")
    ap.add_argument("--top", type=int, default=5, help="differences listed per job")
    ap.add_argument("--workers", type=int, default=2, help="plans run at the same time")
    args = ap.parse_args(argv)

    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        before_root = tmp / "before"
        r = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(before_root),
                            args.rev], capture_output=True, text=True)
        if r.returncode:
            print(f"compare_plans: cannot check out {args.rev}: {r.stderr.strip()}", file=sys.stderr)
            return 2
        try:
            jobs_b, jobs_a = _jobs(before_root, args.quick), _jobs(ROOT, args.quick)
            jobs = [j for j in jobs_a if j in jobs_b]
            for j in sorted(set(jobs_a) ^ set(jobs_b)):
                print(f"{j}: only in {'this tree' if j in jobs_a else args.rev}; not compared")
            if args.jobs:
                unknown = sorted(set(args.jobs) - set(jobs))
                if unknown:
                    print(f"compare_plans: unknown jobs {unknown}; the suite has {jobs}", file=sys.stderr)
                    return 2
                jobs = [j for j in jobs if j in args.jobs]
            tasks = [(tree, root, j) for j in jobs for tree, root in (("before", before_root),
                                                                        ("after", ROOT))]
            with ThreadPoolExecutor(max(1, args.workers)) as pool:
                futures = {(tree, j): pool.submit(_plan, root, j, args.quick, tmp / f"{tree}-{j}")
                           for tree, root, j in tasks}
                results = {k: f.result() for k, f in futures.items()}
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before_root)],
                           capture_output=True)

    rows = [_row(j, results[("before", j)], results[("after", j)], args) for j in jobs]
    _print(rows, args)
    wall = time.perf_counter() - t_start
    failed = any(r["verdict"] in ("DIFFERENT", "ERROR") for r in rows)
    print(f"\ncompare_plans: {len(jobs)} jobs in {wall:.0f} s: "
          f"{'DIFFERENCES FOUND' if failed else 'all identical within tolerance'}")
    _write_json(rows, args, wall)
    return 1 if failed else 0


def _row(job: str, b: dict, a: dict, args) -> dict:
    """The comparison of one job: verdict, counts and its largest differences."""
    if "error" in b or "error" in a:
        return {"job": job, "verdict": "ERROR", "before": b.get("error", "planned"),
                "after": a.get("error", "planned")}
    diffs = compare_plans(b, a, args.rtol, args.atol, args.array_tol, args.added_keys_ok)
    added = [".".join(map(str, d["path"])) for d in diffs if d.get("added")]
    diffs = [d for d in diffs if not d.get("added")]
    bad = any(not d["ok"] for d in diffs)
    return {"job": job, "verdict": "DIFFERENT" if bad else "identical" if not diffs else "within tol",
            "before": f"{b['plan']['status']} {b['wall_s']:.0f} s", "after": f"{a['plan']['status']} {a['wall_s']:.0f} s",
            "differing_values": sum(d.get("count", 1) for d in diffs),
            "largest_rel": max((d["rel"] for d in diffs), default=0.0), "added_keys": added,
            "largest": [{**d, "path": ".".join(map(str, d["path"]))}
                        for d in sorted(diffs, key=lambda d: (d["ok"], -d["rel"]))[:args.top]]}


def _print(rows: list[dict], args) -> None:
    print(f"\ncompare_plans: {args.rev} (before) vs {ROOT} (after), "
          f"{'quick' if args.quick else 'full'} sizes, rtol {args.rtol:g}, atol {args.atol:g}, "
          f"pose arrays {args.array_tol:g} x max(1, |x|)\n")
    print("| job | before | after | differing values | largest rel. diff | verdict |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        n, rel = r.get("differing_values", "–"), r.get("largest_rel")
        print(f"| {r['job']} | {r['before']} | {r['after']} | {n} | "
              f"{'–' if rel is None else format(rel, '.3g')} | {r['verdict']} |")
    for r in rows:
        if r.get("added_keys"):
            print(f"\n{r['job']}: keys only in this tree (not compared): {', '.join(r['added_keys'])}")
        if r.get("largest"):
            print(f"\n{r['job']}: largest differences")
        for d in r.get("largest", []):
            cnt = f" ({d['count']} elements differ)" if "count" in d else ""
            print(f"  {'ok ' if d['ok'] else 'BAD'} {d['path']}: {_fmt(d['before'])} -> {_fmt(d['after'])} "
                  f"rel {d['rel']:.3g}{cnt}")


def _write_json(rows: list[dict], args, wall: float) -> None:
    sys.path.insert(0, str(ROOT))
    from orient_opt._validate import jsonable
    from orient_opt.suite import machine_info

    out = HERE / "results" / f"compare_plans{'-quick' if args.quick else ''}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = " ".join(["python benchmarks/compare_plans.py", args.rev] + (["--quick"] if args.quick else [])
                   + (["--added-keys-ok"] if args.added_keys_ok else []))
    out.write_text(json.dumps(jsonable({"command": cmd, "rev": args.rev, "wall_s": wall,
                                        "machine": machine_info(), "jobs": rows}), indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    sys.exit(main())
