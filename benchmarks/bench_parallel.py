"""Plans at 1 and 2 workers, end to end: speed-up, stage timings, peak memory, equality.

Each run plans one job in a fresh interpreter (this tree on ``PYTHONPATH``) with
``plan(job, workers=N)`` (or on a local two-worker Dask cluster, ``--cluster``), then
writes ``plan.json``, the program and ``toolpath.csv`` as ``orient-opt plan --no-report``
does (``Plan.write(workers=N)``).
Runs alternate between the worker counts (1, 2, 1, 2, ...) so a change of the
machine's load falls on both; medians and the ratio of medians are reported, with
the load average before every run. The plans of every run of a job are compared
with the first 1-worker plan (:func:`orient_opt.parallel.compare.plan_differences`:
every value of ``plan.json`` and every pose-array element within 1e-12). Every run
records its timeline (:mod:`orient_opt.parallel.timeline`: each stage, write step and
pool task with its process, start, end and CPU) and its :func:`timeline_summary`
(busy and waiting time per process and segment, a text Gantt, printed); the first
1-worker run of a job gives its :func:`scaling_model`.

    python benchmarks/bench_parallel.py                          # large saddle, 3 rounds
    python benchmarks/bench_parallel.py --rounds 5
    python benchmarks/bench_parallel.py --million --rounds 1     # + the 1e6-CC-point saddle
    python benchmarks/bench_parallel.py --jobs demo_saddle_ac --cluster

Writes ``benchmarks/results/bench_parallel.json`` (``--out`` to change), after every
run, so an interrupted benchmark keeps what it measured.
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

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

# The >= 1e6-CC-point variant of the large saddle (finer chord and scallop, shorter steps).
MILLION = {"name": "saddle_million", "toolpath": {"chord_tol": 0.0004, "scallop_height": 0.0004,
                                                  "max_step": 0.4}}

# One run in a fresh interpreter: plan, write, dump arrays; one JSON line on stdout.
_CHILD = r"""
import json, os, resource, sys, time
t0 = time.perf_counter()
root, job_name, million, workers, cluster, out = sys.argv[1:7]
from pathlib import Path
import numpy as np
import orient_opt
assert Path(orient_opt.__file__).resolve().is_relative_to(Path(root).resolve()), orient_opt.__file__
from contextlib import contextmanager
from orient_opt.planner import plan, run as _run
from orient_opt.suite import load_case_job, load_suite
stage_cpu = {}
_Base = _run._Stages
class _CpuStages(_Base):
    @contextmanager
    def __call__(self, name):
        c = time.process_time()
        try:
            with _Base.__call__(self, name):
                yield
        finally:
            stage_cpu[name] = stage_cpu.get(name, 0.0) + time.process_time() - c
_run._Stages = _CpuStages
case = next(c for c in load_suite() if Path(c["job"]).stem == job_name)
over = json.loads(million) if million != "-" else None
job = load_case_job(case, overrides={"job": {"name": over["name"]}, "toolpath": over["toolpath"]} if over else None)
from orient_opt.parallel import timeline
t1, c1 = time.perf_counter(), time.process_time()
with timeline.record() as tl:
    with timeline.span("plan", "run"):
        p = plan(job, workers=int(workers), cluster=None if cluster == "-" else cluster)
    t2, c2 = time.perf_counter(), time.process_time()
    plan_cpu = c2 - c1
    with timeline.span("write", "run"):
        p.write(out, report=False, workers=int(workers) if cluster == "-" else 1)
    t3, c3 = time.perf_counter(), time.process_time()
np.savez(os.path.join(out, "arrays.npz"), **{k: np.asarray(getattr(p, k)) for k in
         ("joints", "tip", "tool_axes", "cc_points", "block_times", "pass_index", "retract_before", "inserted")})
self_ru, kids_ru = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
print("BENCH_PARALLEL " + json.dumps({
    "status": p.status, "cc_points": int(p.metrics["cc_points"]), "poses": int(len(p.joints)),
    "setup_s": t1 - t0, "plan_s": t2 - t1, "write_s": t3 - t2, "end_to_end_s": t3 - t0,
    "stages_s": {k: v for k, v in p.timings.items() if k != "total"},
    "stages_main_cpu_s": stage_cpu, "write_cpu_s": c3 - c2, "plan_cpu_s": plan_cpu,
    "passes": int(np.max(p.pass_index)) + 1 if len(p.pass_index) else 0,
    "retract_segments": int(np.count_nonzero(p.retract_before[1:])) + 1 if len(p.retract_before) else 0,
    "peak_rss_main_bytes": self_ru.ru_maxrss * 1024, "peak_rss_worker_bytes": kids_ru.ru_maxrss * 1024,
    "cpu_s": self_ru.ru_utime + self_ru.ru_stime + kids_ru.ru_utime + kids_ru.ru_stime,
    "timeline": tl.to_dict()}))
"""


def _load() -> float:
    return os.getloadavg()[0]


def run_once(job: str, workers: int, out: Path, *, million: bool, cluster: str | None) -> dict:
    """One plan in a child interpreter; its record (times, memory, status)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("ORIENT_OPT_WORKERS", None)
    load = _load()
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(ROOT), job, json.dumps(MILLION) if million else "-",
                           str(workers), cluster or "-", str(out)], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("BENCH_PARALLEL ")), None)
    if proc.returncode != 0 or line is None:
        raise SystemExit(f"{job} at {workers} workers: exit {proc.returncode}: {proc.stderr.strip()[-600:]}")
    rec = json.loads(line.split(" ", 1)[1])
    rec["timeline_summary"] = timeline_summary(rec["timeline"])
    rec.update(workers=workers, engine="dask" if cluster else ("serial" if workers == 1 else "processes"),
               process_wall_s=wall, load_before=load, load_after=_load())
    return rec


def _plan_of(out: Path):
    """A minimal plan-like object (plan.json + arrays) for plan_differences."""
    import numpy as np

    class _P:
        def __init__(self, d, arrays):
            self._d = d
            for k in arrays.files:
                setattr(self, k, arrays[k])

        def to_dict(self):
            return self._d

    with np.load(out / "arrays.npz") as a:
        return _P(json.loads((out / "plan.json").read_text()), a)


def _differences(ref: Path, other: Path) -> list[str]:
    from orient_opt.parallel.compare import plan_differences
    return plan_differences(_plan_of(ref), _plan_of(other))


def _summary(runs: list[dict]) -> dict:
    by = {}
    for r in runs:
        by.setdefault(r["engine"] if r["engine"] == "dask" else r["workers"], []).append(r)
    out = {}
    for k, rs in by.items():
        out[str(k)] = {"runs": len(rs), "median_end_to_end_s": statistics.median(r["end_to_end_s"] for r in rs),
                       "median_plan_s": statistics.median(r["plan_s"] for r in rs),
                       "median_stages_s": {s: statistics.median(r["stages_s"].get(s, 0.0) for r in rs)
                                           for s in rs[0]["stages_s"]},
                       "median_s_per_cc_point": statistics.median(r["end_to_end_s"] / r["cc_points"] for r in rs),
                       "peak_rss_bytes": max(max(r["peak_rss_main_bytes"], r["peak_rss_worker_bytes"]) for r in rs),
                       "loads": [round(r["load_before"], 2) for r in rs]}
    if "1" in out and "2" in out:
        out["speedup_2_over_1"] = out["1"]["median_end_to_end_s"] / out["2"]["median_end_to_end_s"]
        out["speedup_plan_2_over_1"] = out["1"]["median_plan_s"] / out["2"]["median_plan_s"]
    return out


_LETTERS = {"surface": "s", "toolpath": "t", "axes": "a", "kinematics": "k", "collision": "c", "smoothing": "S",
            "densify": "d", "feed": "f", "verify": "v", "metrics": "m", "write": "w"}


def _union(intervals) -> list[tuple[float, float]]:
    out = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _overlap(union, a: float, b: float) -> float:
    return sum(max(0.0, min(b, y) - max(a, x)) for x, y in union)


def timeline_summary(tl: dict, width: int = 100) -> dict:
    """Busy and idle time per process and segment of one run's timeline, and a text Gantt.

    Segments: the plan's stages (as they follow each other, a stage run again counted
    again), the time between them, and the steps of ``Plan.write``. This process is
    busy in a segment except while it waits for other processes' tasks (``wait``
    events); another process is busy while one of its tasks runs. The critical path
    is this process's own work plus the tasks it waits for; a segment's wall time a
    process was not busy is an idle core (when the machine has as many cores as
    workers). ``main_cpu_s`` (segments that are a stage or step) and
    ``pN_cpu_s`` are CPU seconds: on a loaded machine (a run under ``/work/wt/yield``)
    they, not the wall times, say how the work is shared.
    """
    ev = tl["events"]
    main = tl["pid"]
    others = sorted({e["pid"] for e in ev if e["pid"] != main},
                    key=lambda pid: min(e["start"] for e in ev if e["pid"] == pid))
    names = {main: "main", **{pid: f"p{k + 1}" for k, pid in enumerate(others)}}
    waits = _union((e["start"], e["end"]) for e in ev if e["pid"] == main and e["kind"] == "wait")
    busy = {pid: _union((e["start"], e["end"]) for e in ev if e["pid"] == pid and e["kind"] == "task")
            for pid in others}
    runs = {e["name"]: e for e in ev if e["kind"] == "run"}
    t0 = min((e["start"] for e in ev), default=0.0)
    t1 = max((e["end"] for e in ev), default=0.0)
    segs = []
    stages = sorted((e for e in ev if e["kind"] == "stage" and e["pid"] == main), key=lambda e: e["start"])
    plan_run = runs.get("plan", {"start": t0, "end": stages[-1]["end"] if stages else t0})
    at = plan_run["start"]
    for e in stages:
        if e["start"] - at > 1e-3:
            segs.append(("(between stages)", at, e["start"]))
        segs.append((e["name"], e["start"], e["end"]))
        at = e["end"]
    if plan_run["end"] - at > 1e-3:
        segs.append(("(plan, after the stages)", at, plan_run["end"]))
    if "write" in runs:
        w = runs["write"]
        steps = sorted((e for e in ev if e["pid"] == main and e["kind"] == "step" and e["name"].startswith("write: ")
                        and e["name"] not in ("write: files", "write: plan.json text")
                        and w["start"] <= e["start"] <= w["end"]),
                       key=lambda e: e["start"])
        at = w["start"]
        for e in steps:
            if e["start"] - at > 1e-3:
                segs.append(("write: (other)", at, e["start"]))
            segs.append((e["name"], e["start"], e["end"]))
            at = max(at, e["end"])
        if w["end"] - at > 1e-3:
            segs.append(("write: (other)", at, w["end"]))
    rows, totals = [], {"wall_s": 0.0, "main_busy_s": 0.0, "main_wait_s": 0.0,
                        **{f"{names[p]}_busy_s": 0.0 for p in others}}
    span_cpu = {(e["name"], e["start"]): e.get("cpu") for e in ev if e["pid"] == main and e["kind"] != "task"}
    for name, a, b in segs:
        wait = _overlap(waits, a, b)
        row = {"segment": name, "start_s": round(a - t0, 3), "wall_s": round(b - a, 3),
               "main_busy_s": round(b - a - wait, 3), "main_wait_s": round(wait, 3)}
        if span_cpu.get((name, a)) is not None:
            row["main_cpu_s"] = round(span_cpu[(name, a)], 3)
        totals["wall_s"] += b - a
        totals["main_busy_s"] += b - a - wait
        totals["main_wait_s"] += wait
        for pid in others:
            x = _overlap(busy[pid], a, b)
            row[f"{names[pid]}_busy_s"] = round(x, 3)
            totals[f"{names[pid]}_busy_s"] += x
            # its tasks' CPU, each spread evenly over the task's wall time
            row[f"{names[pid]}_cpu_s"] = round(sum((e["cpu"] or 0.0) * _overlap([(e["start"], e["end"])], a, b)
                                                   / max(e["end"] - e["start"], 1e-9) for e in ev
                                                   if e["pid"] == pid and e["kind"] == "task"), 3)
        rows.append(row)
    totals = {k: round(v, 3) for k, v in totals.items()}
    steps = {}
    for e in ev:
        if e["pid"] == main and e["kind"] == "step":
            steps[e["name"]] = steps.get(e["name"], 0.0) + e["end"] - e["start"]
    tasks = {}
    for e in ev:
        if e["kind"] == "task":
            base = e["name"].split("[")[0]
            t = tasks.setdefault(base, {"count": 0, "wall_s": 0.0, "cpu_s": 0.0, "max_wall_s": 0.0, "by": {}})
            t["count"] += 1
            t["wall_s"] += e["end"] - e["start"]
            t["cpu_s"] += e["cpu"] or 0.0
            t["max_wall_s"] = max(t["max_wall_s"], e["end"] - e["start"])
            t["by"][names.get(e["pid"], str(e["pid"]))] = t["by"].get(names.get(e["pid"], str(e["pid"])), 0) + 1
    for t in tasks.values():
        for k in ("wall_s", "cpu_s", "max_wall_s"):
            t[k] = round(t[k], 3)
    return {"processes": {names[p]: p for p in [main, *others]}, "segments": rows, "totals": totals,
            "main_steps_s": {k: round(v, 3) for k, v in sorted(steps.items(), key=lambda kv: -kv[1])},
            "tasks": tasks, "gantt": _gantt(ev, main, others, names, segs, t0, t1, width)}


def _gantt(ev, main, others, names, segs, t0, t1, width) -> list[str]:
    """One text line per process: a column per ``(t1 - t0) / width`` seconds, the
    stage's letter where the process was busy, ``.`` where this process waited."""
    dt = max(t1 - t0, 1e-9) / width
    stage_at = [" "] * width
    for name, a, b in segs:
        letter = _LETTERS.get(name.split(":")[0], "o") if not name.startswith("(") else "o"
        for c in range(int((a - t0) / dt), min(width, int(np.ceil((b - t0) / dt)))):
            stage_at[c] = letter

    def line(intervals, mark_wait=None):
        cells = [" "] * width
        for c in range(width):
            a, b = t0 + c * dt, t0 + (c + 1) * dt
            if _overlap(intervals, a, b) > 0.5 * dt:
                cells[c] = stage_at[c]
            elif mark_wait is not None and _overlap(mark_wait, a, b) > 0.5 * dt:
                cells[c] = "."
        return "".join(cells)

    waits = _union((e["start"], e["end"]) for e in ev if e["pid"] == main and e["kind"] == "wait")
    main_busy = []
    at = t0
    for a, b in waits:
        main_busy.append((at, a))
        at = b
    main_busy.append((at, t1))
    out = [f"{dt:.3f} s a column; letters: " + " ".join(f"{v}={k}" for k, v in _LETTERS.items()) + " o=other"
           + "; '.' main waiting",
           f"{'main':>5} |{line(main_busy, waits)}|"]
    for pid in others:
        out.append(f"{names[pid]:>5} |{line(_union((e['start'], e['end']) for e in ev if e['pid'] == pid and e['kind'] == 'task'))}|")
    return out


def _schedule(n: int, release: float, tasks: list, main_free: float) -> float:
    """End of the submitted tasks on ``n - 1`` pool lanes free from ``release`` and this
    process from ``main_free``: a free lane takes the earliest submitted task not yet
    started; this process, once free, takes the latest submitted one not yet started
    (as :meth:`Executor.gather` does), then waits for the rest."""
    lanes = [release] * max(n - 1, 0)
    todo = list(tasks)                              # [(release, cpu)] in submission order
    end = main_free
    while todo:
        k = min(range(len(lanes)), key=lambda i: lanes[i]) if lanes else None
        lane_at = max(lanes[k], todo[0][0]) if lanes else float("inf")
        main_at = max(end, todo[-1][0])
        if lane_at <= main_at:
            r, c = todo.pop(0)
            lanes[k] = lane_at + c
        else:
            r, c = todo.pop()
            end = main_at + c
    return max([end, *lanes])


def scaling_model(run: dict, workers=(1, 2, 4, 8, 16, 32, 64)) -> dict:
    """Predicted CPU-bound time (plan and writing) at ``workers`` from a 1-worker run.

    From the run's per-stage CPU seconds and its timeline's task CPU seconds (perfect
    balance, no transfer or start-up cost: a lower bound):

    - a stage of ``k`` independent chunks takes ``t / min(n, k)`` (toolpath: passes;
      collision, densify, verify: 8192-pose chunks); surface, axes, kinematics,
      smoothing and feed stay serial;
    - the submitted tasks (the plan's scallop and chord error from the end of the
      toolpath stage, the baselines' parts from the end of the collision stage) run on the
      ``n - 1`` pool lanes beside this process's stages, and this process, once done
      with the plan's own metrics, takes those not started (:func:`_schedule`);
    - writing: at 1 worker as measured; from 2 workers the program in the second
      process, the ``plan.json`` text here, the pieces of ``toolpath.csv`` on both.
    """
    cpu = run["stages_main_cpu_s"]
    chunks = {"collision": -(-run["poses"] // 8192), "verify": -(-run["poses"] // 8192),
              "densify": -(-run["poses"] // 8192), "toolpath": max(1, run["passes"])}
    ev = (run.get("timeline") or {}).get("events", [])
    task = {}
    for e in ev:
        if e["kind"] == "task":
            key = e["name"].split(":")[-1]
            task[key] = task.get(key, 0.0) + (e["cpu"] or 0.0)
    steps = {}
    for e in ev:
        if e["kind"] == "step":
            steps[e["name"]] = steps.get(e["name"], 0.0) + e["end"] - e["start"]
    surf = [task.get(f"surface {k}", 0.0) for k in ("scallop", "chord")]
    own = sum(v for k, v in task.items() if k.startswith("optimized"))
    # in the order start_baselines submits them
    base = [task.get("uniform", 0.0)] + [task.get(f"{b} {part}", 0.0) for part in ("collisions", "motion", "controller")
                                         for b in ("moving-average", "normals")]
    residual = max(cpu.get("metrics", 0.0) - sum(surf) - own - sum(base), 0.0)
    # between the stages (the re-plan loop's checks of the densified poses), counted serial
    other = max(run.get("plan_cpu_s", 0.0) - sum(cpu.values()), 0.0)
    # the write steps' CPU: the write's CPU in the proportions of their wall times
    w = run["write_cpu_s"]
    walls = [steps.get(k, 0.0) for k in ("write: program", "write: toolpath.csv", "write: plan.json text")]
    total = next((e["end"] - e["start"] for e in ev if e["kind"] == "run" and e["name"] == "write"), sum(walls))
    program, texts, encode = (w * x / total if total > 0 else 0.0 for x in walls)
    out, split, ideal = {}, {}, {}
    segments = max(1, int(run.get("retract_segments") or 1))
    for n in workers:
        def par(st):
            return cpu.get(st, 0.0) / min(n, chunks[st])

        def total(smoothing):
            t = cpu.get("surface", 0.0) + par("toolpath")
            head = cpu.get("axes", 0.0) + cpu.get("kinematics", 0.0) + par("collision")
            chain = smoothing + par("densify") + cpu.get("feed", 0.0) + par("verify") + own + residual + other
            if n == 1:
                return t + head + chain + sum(surf) + sum(base) + w
            t += _schedule(n, head, [(0.0, c) for c in surf] + [(head, b) for b in base], head + chain)
            # the program on the pool process, the plan.json text here, the csv's pieces
            # on both (fine enough to balance)
            return (t + max(program, encode, (program + texts + encode) / 2)
                    + max(w - program - texts - encode, 0.0))

        out[str(n)] = round(total(cpu.get("smoothing", 0.0)), 2)
        # not built: the smoothing solved per run between retracts, the runs over the workers
        split[str(n)] = round(total(cpu.get("smoothing", 0.0) / min(n, segments)), 2)
        # not built: the smoothing solve split evenly over the workers, its other parts on
        # lanes counted as free (a bound on any split)
        ideal[str(n)] = round(total(cpu.get("smoothing", 0.0) / n), 2)
    return {"predicted_s": out, "predicted_s_smoothing_split_at_retracts": split,
            "predicted_s_smoothing_split_evenly": ideal, "retract_segments": segments,
            "serial_stages_cpu_s": {k: round(cpu.get(k, 0.0), 2) for k in ("surface", "axes", "kinematics",
                                                                            "smoothing", "feed")},
            "task_cpu_s": {k: round(v, 2) for k, v in task.items()}, "between_stages_cpu_s": round(other, 2),
            "write_cpu_s": round(w, 2), "write_program_cpu_s": round(program, 2),
            "write_csv_cpu_s": round(texts, 2), "write_plan_json_cpu_s": round(encode, 2)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", nargs="+", default=["large_saddle_ac"], help="suite job stems")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds (one run per worker count each)")
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--million", action="store_true", help="also plan the 1e6-CC-point saddle")
    ap.add_argument("--million-rounds", type=int, default=1)
    ap.add_argument("--cluster", action="store_true", help="also plan on a local two-worker Dask cluster")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "bench_parallel.json")
    args = ap.parse_args(argv)
    import platform

    from orient_opt.suite import machine_info
    cases = [(j, False, args.rounds) for j in args.jobs]
    if args.million:
        cases.append(("large_saddle_ac", True, args.million_rounds))
    result = {"command": "python benchmarks/bench_parallel.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "rev": subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                    text=True).stdout.strip(),
              "machine": machine_info(), "python": platform.python_version(), "cores": os.cpu_count(),
              "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "jobs": {}}
    cluster_ctx = None
    address = None
    if args.cluster:
        sys.path.insert(0, str(ROOT / "tests"))
        from parallel_cluster import local_cluster
        cluster_ctx = local_cluster(2)
        address = cluster_ctx.__enter__()
    try:
        with tempfile.TemporaryDirectory(prefix="bench-parallel-") as tmp:
            for job, million, rounds in cases:
                name = MILLION["name"] if million else job
                runs, ref = [], None
                entry = result["jobs"][name] = {"runs": runs}
                order = [(w, None) for w in args.workers] + ([(2, address)] if address else [])
                for k in range(rounds):
                    for w, addr in order:
                        out = Path(tmp) / f"{name}-{w}-{'dask' if addr else 'local'}-{k}"
                        rec = run_once(job, w, out, million=million, cluster=addr)
                        if ref is None:
                            ref = out
                            rec["differences_to_first"] = []
                        else:
                            rec["differences_to_first"] = _differences(ref, out)[:20]
                        runs.append(rec)
                        print(f"{name:18s} {rec['engine']:9s} w={w} {rec['cc_points']:8d} CC  "
                              f"end-to-end {rec['end_to_end_s']:7.1f} s  plan {rec['plan_s']:7.1f} s  "
                              f"peak {max(rec['peak_rss_main_bytes'], rec['peak_rss_worker_bytes']) / 2**20:6.0f} MiB"
                              f"  load {rec['load_before']:.1f}  diffs {len(rec['differences_to_first'])}",
                              flush=True)
                        print("\n".join(rec["timeline_summary"]["gantt"]), flush=True)
                        entry["summary"] = _summary(runs)
                        if w == 1 and addr is None and "scaling_model" not in entry:
                            entry["scaling_model"] = scaling_model(rec)
                        entry["identical"] = all(not r["differences_to_first"] for r in runs)
                        args.out.parent.mkdir(parents=True, exist_ok=True)
                        args.out.write_text(json.dumps(result, indent=1) + "\n")
    finally:
        if cluster_ctx is not None:
            cluster_ctx.__exit__(None, None, None)
    for name, e in result["jobs"].items():
        s = e["summary"]
        sp = s.get("speedup_2_over_1")
        print(f"{name}: " + ", ".join(f"{k}: median {v['median_end_to_end_s']:.1f} s" for k, v in s.items()
                                      if isinstance(v, dict))
              + (f"; speed-up 2/1 {sp:.2f}x" if sp else "") + f"; identical {e['identical']}")
    return 0 if all(e["identical"] for e in result["jobs"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
