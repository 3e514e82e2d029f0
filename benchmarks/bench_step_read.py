"""A new STEP part's set-up, stage by stage, and the ways to unite its solids, on one core.

Usage::

    python benchmarks/bench_step_read.py                     # the impeller, 3 rounds
    python benchmarks/bench_step_read.py --rounds 2 --out benchmarks/results/bench_step_read.json

Each round runs in a fresh interpreter (one BLAS/OpenMP thread, the on-disk cache off)
and times, by the process's CPU time (``resource.getrusage``) and wall time:

* ``import_ocp``: ``import OCP`` and the reader's modules;
* ``read``: ``STEPControl_Reader`` ``ReadFile`` + ``TransferRoots``;
* ``faces``: the B-spline faces' NURBS data and trim loops (``read_step`` after the read);
* ``probe``: the forked child that reads the file first (its CPU is the child's, not the
  process's: listed apart);
* the union of the solids, each variant on freshly read solids: ``fuse`` (the reader's
  ``BRepAlgoAPI_Fuse``: serial, fuzzy 0.01, oriented bounding boxes), ``fuse_aabb``
  (the same without oriented boxes: ``s19-start``'s), ``mesh_union`` (each solid
  tessellated, manifold3d's mesh union: the fallback);
* ``tessellate``: ``BRepMesh_IncrementalMesh`` of the fused shape and the mesh extraction;
* ``field``: the collision checker's distance field of the part mesh.

Every union variant is checked: closed, one body, volume against OCP's GProp volume of
the fused shape, and the SHA-256 of its mesh arrays (the same hash: the same mesh).
Variants alternate within each round; the JSON has every round and the medians.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

_CHILD = r"""
import hashlib, json, os, resource, sys, time, warnings
warnings.simplefilter("ignore")
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF); return r.ru_utime + r.ru_stime
def children():
    r = resource.getrusage(resource.RUSAGE_CHILDREN); return r.ru_utime + r.ru_stime
out = {}
def timed(name, fn, *a):
    w, c = time.perf_counter(), cpu()
    r = fn(*a)
    out[name] = {"cpu_s": cpu() - c, "wall_s": time.perf_counter() - w}
    return r
path, tol, variants = sys.argv[1], float(sys.argv[2]), sys.argv[3].split(",")
import numpy as np
import trimesh
from orient_opt.io import step
from orient_opt.collision import field
p = step.Path(path)
def imp():
    import OCP.STEPControl, OCP.BRepAlgoAPI, OCP.BRepMesh  # noqa: F401
timed("import_ocp", imp)
c0 = children()
timed("probe", step._probe, p)
out["probe"]["child_cpu_s"] = children() - c0
reader, shape = timed("read", step._read_shape, p)
faces = timed("read_and_faces", step._read_step_uncached, p, "bspline")
out["faces"] = {k: out["read_and_faces"][k] - out["read"][k] for k in ("cpu_s", "wall_s")}
def vol(s):
    return step._volume(s)
def fuse(obb):
    _, sh = step._read_shape(p)
    solids = step._drop_slivers(step._solids(sh), p)
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Fuse
    if not obb:
        real = BRepAlgoAPI_Fuse.SetUseOBB
        BRepAlgoAPI_Fuse.SetUseOBB = lambda self, flag: None
    try:
        w, c = time.perf_counter(), cpu()
        fused = step._fuse_solids(solids)
        t = {"cpu_s": cpu() - c, "wall_s": time.perf_counter() - w}
    finally:
        if not obb:
            BRepAlgoAPI_Fuse.SetUseOBB = real
    return fused, t
def mesh_union():
    _, sh = step._read_shape(p)
    solids = step._drop_slivers(step._solids(sh), p)
    w, c = time.perf_counter(), cpu()
    m = step._mesh_union(solids, p, tol, 0.3, "benchmark")
    return m, {"cpu_s": cpu() - c, "wall_s": time.perf_counter() - w}
ref = None
for v in variants:
    if v in ("fuse", "fuse_aabb"):
        fused, t = fuse(v == "fuse")
        w, c = time.perf_counter(), cpu()
        m = step._mesh_shape(fused, p, tol, 0.3)
        t_mesh = {"cpu_s": cpu() - c, "wall_s": time.perf_counter() - w}
        if v == "fuse":
            out["tessellate"] = t_mesh
        ref = vol(fused) if ref is None else ref
        t["fused_volume_mm3"] = vol(fused)
    else:
        m, t = mesh_union()
    t.update({"vertices": len(m.vertices), "faces": len(m.faces), "watertight": bool(m.is_watertight),
              "bodies": int(m.body_count), "mesh_volume_mm3": float(m.volume),
              "mesh_sha256": hashlib.sha256(np.ascontiguousarray(m.vertices).tobytes()
                                            + np.ascontiguousarray(m.faces).tobytes()).hexdigest()})
    out[v] = t
    if v == "fuse":
        part = m
for v in variants:
    if ref:
        out[v]["mesh_volume_vs_fused_gprop"] = out[v]["mesh_volume_mm3"] / ref - 1.0
timed("field", field._build_field, part, None, 300_000, None)
print("BENCH_STEP " + json.dumps(out))
"""


def run_round(path: Path, tol: float, variants: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), ORIENT_OPT_CACHE="0", OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(tol), ",".join(variants)],
                       capture_output=True, text=True, env=env, cwd=str(ROOT))
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("BENCH_STEP ")), None)
    if line is None:
        raise SystemExit(f"round failed:\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}")
    return json.loads(line[len("BENCH_STEP "):])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--step", default=str(ROOT / "meshes" / "impeller.step"))
    ap.add_argument("--tol", type=float, default=0.05, help="tessellation tolerance, mm (the job's mesh_tol)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", default=str(HERE / "results" / "bench_step_read.json"))
    args = ap.parse_args(argv)
    variants = ["fuse", "fuse_aabb", "mesh_union"]
    rounds = []
    for k in range(args.rounds):
        order = variants if k % 2 == 0 else variants[::-1]          # alternated
        rounds.append(run_round(Path(args.step), args.tol, order))
        print(f"round {k + 1}: " + ", ".join(f"{n} {rounds[-1][n]['cpu_s']:.2f}" for n in rounds[-1]
                                            if isinstance(rounds[-1][n], dict) and "cpu_s" in rounds[-1][n]),
              flush=True)
    names = [n for n in rounds[0] if isinstance(rounds[0][n], dict) and "cpu_s" in rounds[0][n]]
    med = {n: {"cpu_s": statistics.median(r[n]["cpu_s"] for r in rounds),
               "wall_s": statistics.median(r[n]["wall_s"] for r in rounds)} for n in names}
    med["probe"]["child_cpu_s"] = statistics.median(r["probe"]["child_cpu_s"] for r in rounds)
    result = {"command": "python benchmarks/bench_step_read.py " + " ".join(argv or sys.argv[1:]),
              "step": Path(args.step).name, "tol": args.tol, "load": os.getloadavg(),
              "medians": med, "rounds": rounds}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(json.dumps(med, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
