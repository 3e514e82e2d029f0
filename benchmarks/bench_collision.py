"""Benchmark: CollisionChecker pose checks/s vs a bare ``fcl.collide`` loop (issue 6).

Parts (both closed and watertight, ~100k triangles):

* ``heightfield``: a block whose top is a bumpy height field
  (``z = 4 sin(x/9) cos(y/11) + 2 sin((x + y)/5)``; ``--quick``: ~50k triangles);
  poses: a zig-zag raster over the top;
* ``impeller``: ``meshes/impeller.step`` tessellated with ``read_step_mesh`` until it
  has >= 100k triangles; poses: a uv grid inside the trims of its 48 B-spline
  faces (blades and hub; ``read_step``), outward normals, random subset.

Ball-end contact (tip = cc + R n - R a), axis = face normal tilted by a random
0-6 deg (seeded): the cutter is always at the surface, a few poses gouge.
Tool: ball end R3 (flutes 12), shank R3 to z 30, holder cone R10 -> R15 to z 60,
spindle nose R30 to z 100 (5 FCL pieces).

Side by side in one run:

* ``checker``: ``CollisionChecker.check(tips, axes)`` (grid pruning + FCL + containment),
* ``bare``: a Python loop of ``fcl.collide`` of one ``fcl.Cylinder`` (R3, z 0..30 along
  the axis) against the same part BVH, one call per pose, request/objects reused;
* ``naive``: the same loop over every piece of the assembly (no pruning, no
  containment) — what the checker replaces; its surface hits must equal the
  checker's non-contained collisions.

"per primitive" compares the checker's time per (pose, piece) pair with the bare
loop's time per call.  Run: ``.venv/bin/python benchmarks/bench_collision.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def heightfield_block(n: int, size: float = 200.0, depth: float = 30.0):
    """Watertight block ``n x n`` grid top (2 (n-1)^2 triangles) on a flat bottom."""
    import trimesh

    g = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(g, g, indexing="ij")
    Z = 4 * np.sin(X / 9) * np.cos(Y / 11) + 2 * np.sin((X + Y) / 5)
    top = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    bot = np.c_[X.ravel(), Y.ravel(), np.full(n * n, -depth)]
    V = np.vstack([top, bot])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tri_top = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    tri_bot = tri_top[:, ::-1] + n * n
    ring = np.r_[idx[:, 0], idx[-1, 1:], idx[-2::-1, -1], idx[0, -2:0:-1]]
    r2 = np.roll(ring, -1)
    side = np.r_[np.c_[ring, ring + n * n, r2], np.c_[r2, ring + n * n, r2 + n * n]]
    m = trimesh.Trimesh(V, np.r_[tri_top, tri_bot, side], process=True)
    trimesh.repair.fix_normals(m)
    return m


def raster_poses(mesh, n_poses: int, R: float, rng):
    """Contact points on the top surface, ball-end tips, axes = tilted normals."""
    import trimesh

    side = int(np.ceil(np.sqrt(n_poses)))
    g = np.linspace(-90, 90, side)
    X, Y = np.meshgrid(g, g, indexing="ij")
    Y[1::2] = Y[1::2, ::-1]
    xy = np.c_[X.ravel(), Y.ravel()][:n_poses]
    origins = np.c_[xy, np.full(len(xy), 50.0)]
    loc, ray, tri = mesh.ray.intersects_location(origins, np.tile([0, 0, -1.0], (len(xy), 1)),
                                                 multiple_hits=False)
    order = np.argsort(ray)
    cc, nrm = loc[order], mesh.face_normals[tri[order]]
    tilt = np.radians(rng.uniform(0, 6, len(cc)))
    phi = rng.uniform(0, 2 * np.pi, len(cc))
    e1 = np.cross(nrm, [0, 1.0, 0])
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(nrm, e1)
    ax = (np.cos(tilt)[:, None] * nrm
          + np.sin(tilt)[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2))
    tips = cc + R * nrm - R * ax
    del trimesh
    return tips, ax


def impeller_part(min_triangles: int):
    """The impeller STEP tessellated finely enough for ``min_triangles`` (or None)."""
    from orient_opt.io import read_step_mesh

    path = Path(__file__).resolve().parents[1] / "meshes" / "impeller.step"
    if not path.exists():
        return None
    tol = 0.05 if min_triangles <= 20_000 else 0.01
    for _ in range(4):
        mesh = read_step_mesh(path, tol=tol)
        if len(mesh.faces) >= min_triangles:
            return mesh
        tol *= 0.7
    return mesh


def blade_poses(n_poses: int, R: float, rng):
    """Poses on the impeller's B-spline faces: uv grid inside the trims, outward normals."""
    from orient_opt.io import read_step

    path = Path(__file__).resolve().parents[1] / "meshes" / "impeller.step"
    faces = read_step(path)
    per = int(np.ceil(n_poses / len(faces) * 1.6))
    pts, nrm = [], []
    for f in faces:
        (u0, u1), (v0, v1) = f.bounds
        m = int(np.ceil(np.sqrt(per)))
        U, V = np.meshgrid(np.linspace(u0, u1, m + 2)[1:-1], np.linspace(v0, v1, m + 2)[1:-1],
                           indexing="ij")
        U, V = U.ravel(), V.ravel()
        keep = f.contains(U, V)
        if not keep.any():
            continue
        n = f.outward_normals(U[keep], V[keep], on_degenerate="nan")
        ok = np.all(np.isfinite(n), axis=1)
        pts.append(f.surface.evaluate(U[keep][ok], V[keep][ok]))
        nrm.append(n[ok])
    pts, nrm = np.vstack(pts), np.vstack(nrm)
    pick = rng.choice(len(pts), size=min(n_poses, len(pts)), replace=False)
    pts, nrm = pts[pick], nrm[pick]
    return _tilted(pts, nrm, R, rng)


def _tilted(pts, nrm, R, rng):
    tilt = np.radians(rng.uniform(0, 6, len(pts)))
    phi = rng.uniform(0, 2 * np.pi, len(pts))
    ref = np.where(np.abs(nrm[:, [1]]) < 0.9, [[0, 1.0, 0]], [[1.0, 0, 0]])
    e1 = np.cross(nrm, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(nrm, e1)
    ax = (np.cos(tilt)[:, None] * nrm
          + np.sin(tilt)[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2))
    return pts + R * nrm - R * ax, ax


def run_case(mesh, tool, tips, axes) -> dict:
    """Time the checker and the bare loop on one part; returns the figures."""
    import fcl

    from orient_opt.collision import CollisionChecker, axis_quaternions

    N = len(tips)
    t0 = time.perf_counter()
    checker = CollisionChecker(mesh, tool, clearance=1.0, gouge_tol=0.05)
    t_build = time.perf_counter() - t0
    P = len(checker.pieces)
    checker.check(tips[:200], axes[:200])  # warm-up
    t0 = time.perf_counter()
    rep = checker.check(tips, axes)
    t_check = time.perf_counter() - t0
    t0 = time.perf_counter()
    rep_nc = checker.check(tips, axes, contacts=False)
    t_check_nc = time.perf_counter() - t0
    assert np.array_equal(rep.in_collision, rep_nc.in_collision)

    # bare loop: one cylinder, same BVH, one fcl.collide per pose
    cyl = fcl.CollisionObject(fcl.Cylinder(3.0, 30.0), fcl.Transform())
    part = checker._part
    req = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)
    q = axis_quaternions(axes).tolist()
    centres = tips + 15.0 * axes
    hits = 0
    t0 = time.perf_counter()
    for i in range(N):
        cyl.setQuatRotation(q[i])
        cyl.setTranslation(centres[i])
        hits += fcl.collide(cyl, part, req, fcl.CollisionResult()) > 0
    t_bare = time.perf_counter() - t0
    # naive loop: every piece of the assembly, every pose, no pruning, no containment
    objs = checker._objs
    rot = [pc.kind != "sphere" for pc in checker.pieces]
    zc = [pc.z_center for pc in checker.pieces]
    res = fcl.CollisionResult()
    naive_hits = np.zeros((N, P), dtype=bool)
    t0 = time.perf_counter()
    for p, obj in enumerate(objs):
        c = tips + zc[p] * axes
        for i in range(N):
            if rot[p]:
                obj.setQuatRotation(q[i])
            obj.setTranslation(c[i])
            if fcl.collide(obj, part, req, res):
                naive_hits[i, p] = True
                res.contacts.clear()
    t_naive = time.perf_counter() - t0
    naive_comp = np.zeros((N, len(checker.components)), dtype=bool)
    for p, pc in enumerate(checker.pieces):
        naive_comp[:, checker.components.index(pc.component)] |= naive_hits[:, p]
    wrapper_per_pair = t_check / (N * P)
    bare_per_call = t_bare / N
    return {
        "triangles": int(len(mesh.faces)), "watertight": bool(mesh.is_watertight),
        "poses": int(N), "pieces": int(P), "components": list(checker.components),
        "build_s": t_build, "grid_shape": list(checker.field.lower.shape),
        "checker_s": t_check, "checker_poses_per_s": N / t_check,
        "checker_no_contacts_s": t_check_nc, "checker_no_contacts_poses_per_s": N / t_check_nc,
        "checker_fcl_calls": int(rep.fcl_calls), "checker_pruned_pairs": int(rep.pruned),
        "fcl_calls_per_pose": rep.fcl_calls / N,
        "colliding_poses": int(rep.pose_in_collision.sum()), "collision_counts": rep.counts(),
        "contained": int(rep.contained.any(axis=1).sum()),
        "bare_s": t_bare, "bare_calls_per_s": N / t_bare, "bare_hits": int(hits),
        "wrapper_us_per_pose_piece": 1e6 * wrapper_per_pair,
        "wrapper_us_per_fcl_call": 1e6 * t_check / max(rep.fcl_calls, 1),
        "bare_us_per_call": 1e6 * bare_per_call,
        "per_primitive_ratio": wrapper_per_pair / bare_per_call,
        "per_primitive_ratio_no_contacts": t_check_nc / (N * P) / bare_per_call,
        "per_fcl_call_ratio": (t_check / max(rep.fcl_calls, 1)) / bare_per_call,
        "naive_all_pieces_s": t_naive, "naive_poses_per_s": N / t_naive,
        "speedup_vs_naive": t_naive / t_check,
        "surface_hits_agree_with_naive": bool(np.array_equal(
            naive_comp, rep.in_collision & ~rep.contained)),
    }


def print_case(name: str, r: dict) -> None:
    rows = [
        ("part triangles", f"{r['triangles']} (watertight {r['watertight']})"),
        ("poses x pieces", f"{r['poses']} x {r['pieces']}"),
        ("build (BVH + grid)", f"{r['build_s']:.2f} s  grid {r['grid_shape']}"),
        ("checker", f"{r['checker_poses_per_s']:.0f} poses/s  ({r['checker_s']:.2f} s)"),
        ("checker, contacts=False", f"{r['checker_no_contacts_poses_per_s']:.0f} poses/s"),
        ("  fcl calls / pruned pairs", f"{r['checker_fcl_calls']} / {r['checker_pruned_pairs']} "
                                       f"({r['fcl_calls_per_pose']:.2f} calls/pose)"),
        ("  colliding poses", f"{r['colliding_poses']}  {r['collision_counts']}"),
        ("bare fcl.collide cylinder", f"{r['bare_calls_per_s']:.0f} calls/s  ({r['bare_s']:.2f} s)"),
        ("per primitive: checker / bare",
         f"{r['wrapper_us_per_pose_piece']:.2f} us / {r['bare_us_per_call']:.2f} us "
         f"= {r['per_primitive_ratio']:.2f}x (contacts=False: "
         f"{r['per_primitive_ratio_no_contacts']:.2f}x; target <= 3x)"),
        ("per narrow-phase call", f"{r['wrapper_us_per_fcl_call']:.2f} us = "
                                  f"{r['per_fcl_call_ratio']:.2f}x bare"),
        ("naive loop, all pieces", f"{r['naive_poses_per_s']:.0f} poses/s  (checker "
                                   f"{r['speedup_vs_naive']:.2f}x faster; same surface hits: "
                                   f"{r['surface_hits_agree_with_naive']})"),
        ("target >= 20000 poses/s", "met" if r["checker_poses_per_s"] >= 20_000 else "NOT met"),
    ]
    w = max(len(k) for k, _ in rows)
    print(f"[{name}]")
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reduced sizes (~25k triangles)")
    ap.add_argument("--part", choices=("both", "heightfield", "impeller"), default="both",
                    help="parts to run (both: --quick runs the heightfield only)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_collision.json"))
    args = ap.parse_args(argv)

    from orient_opt.suite import machine_info
    from orient_opt.tools import BallEnd, HolderSegment, ToolAssembly

    rng = np.random.default_rng(20261213)
    n_grid = 113 if args.quick else 159   # 2 x 2 (n-1)^2 triangles: ~100k (quick ~50k)
    n_poses = 5_000 if args.quick else 40_000
    tool = ToolAssembly(cutter=BallEnd(radius=3, flute_length=12, overall_length=50),
                        shank_diameter=6,
                        holder=(HolderSegment(length=30, bottom_diameter=20, top_diameter=30),),
                        gauge_length=60,
                        spindle_nose=HolderSegment(length=40, bottom_diameter=60, top_diameter=60))
    cases = [("heightfield", heightfield_block(n_grid), raster_poses)]
    if args.part == "impeller" or (not args.quick and args.part == "both"):
        imp = impeller_part(20_000 if args.quick else 100_000)
        if imp is not None:
            cases.append(("impeller", imp, lambda mesh, n, R, rng: blade_poses(n, R, rng)))
    if args.part == "impeller":
        cases = cases[1:]
    results = {"machine": machine_info(),
               "quick": bool(args.quick), "target_poses_per_s": 20_000, "target_ratio": 3.0,
               "parts": {}}
    for name, mesh, make_poses in cases:
        tips, axes = make_poses(mesh, n_poses, 3.0, rng)
        res = run_case(mesh, tool, tips, axes)
        results["parts"][name] = res
        print_case(name, res)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
