"""What the report draws, gathered once from a plan and saved next to ``plan.json``.

:func:`from_plan` turns a :class:`~orient_opt.planner.Plan` into a
:class:`ReportData`: the ``plan.json`` numbers (``meta``) plus the arrays the figures
need, all on one arc-length axis (the planned tip path, every pose of the program),
the part decimated for drawing, the tool assembly as meshes, and the worst poses with
a crop of the full-resolution part around each.  :meth:`ReportData.save` writes it as
``report_data.npz``; :func:`load` reads it back unchanged, so ``orient-opt report DIR``
renders exactly the report the planner wrote.  :func:`from_plan_json` builds the
poorer data that ``plan.json`` alone holds (no 3-D, no per-pose clearance).

Array keys (``arrays``) of an operation ``k`` start with ``op<k>.``; part keys with
``part.``.  Per final pose (N): ``s`` (mm), ``tip``, ``axis``, ``pass``, ``retract``,
``inserted``, ``rot1_deg``, ``rot2_deg`` (the two rotaries); per block (N-1): ``feed``
(mm/min), ``rate1``, ``rate2`` (deg/s, NaN on retract blocks); clearance samples: ``clr_index`` (final
pose indices) and ``clr.<component>`` (mm); per CC point (n_cc): ``cc_pose`` (final
pose index), ``rot.<method>.<letter>`` (deg), ``dev_deg`` (optimized axis from the
nominal), ``before.<component>`` (CC indices colliding before avoidance);
``feed.<method>.s`` / ``.v`` (the plan's feed series); ``tool.<i>.v`` / ``.f``;
``close.<j>.v`` / ``.f`` (crop around worst pose ``j``).
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._files import atomic_write
from .._validate import jsonable
from ..errors import ReportError

__all__ = ["ReportData", "ReportOptions", "from_plan", "from_plan_json", "load", "SCHEMA",
           "DATA_FILE"]

SCHEMA = "orient_opt.report/2"
DATA_FILE = "report_data.npz"


@dataclass(frozen=True)
class ReportOptions:
    """Budgets of the report's drawings.

    Attributes
    ----------
    max_part_faces : int
        Triangles of the part in the overview (quadric decimation above it).
    max_closeup_faces : int
        Triangles of each close-up crop (full resolution below it).
    worst_poses : int
        Worst poses listed, each with a close-up.
    tool_sections : int
        Segments around the tool axis of the revolved tool bodies.
    """

    max_part_faces: int = 60_000
    max_closeup_faces: int = 20_000
    worst_poses: int = 5
    tool_sections: int = 32

    def __post_init__(self):
        for name in ("max_part_faces", "max_closeup_faces", "worst_poses", "tool_sections"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < (0 if name == "worst_poses" else 4):
                raise ReportError(f"ReportOptions.{name} must be an integer >= "
                                  f"{0 if name == 'worst_poses' else 4}; received {v!r}")


@dataclass(frozen=True, eq=False)
class ReportData:
    """Everything one report shows.

    Attributes
    ----------
    meta : dict
        JSON-safe: ``schema``, ``job``, ``machine``, ``axis_names``, ``status``,
        ``reasons``, ``timings_s``, ``part`` (face counts, bounds) and
        ``operations`` (a list: per operation ``name``, ``status``, ``reasons``,
        ``metrics``, ``baselines``, ``collision``, ``smoothing``, ``limits``,
        ``tool``, ``worst_poses``, ``has`` (which drawings the data supports)).
    arrays : dict of str -> ndarray
        See the module docstring.
    """

    meta: dict
    arrays: dict = field(default_factory=dict)

    @property
    def operations(self) -> list:
        return self.meta.get("operations", [])

    def op_arrays(self, k: int) -> dict:
        """Arrays of operation ``k`` without their ``op<k>.`` prefix."""
        pre = f"op{k}."
        return {key[len(pre):]: v for key, v in self.arrays.items() if key.startswith(pre)}

    def save(self, path) -> Path:
        """Write ``path`` (``.npz``, compressed) atomically; returns the path."""
        path = Path(path)
        buf = io.BytesIO()
        np.savez_compressed(buf, __meta__=np.frombuffer(
            json.dumps(self.meta, allow_nan=False).encode("utf-8"), np.uint8),
            **self.arrays)
        atomic_write(path, buf.getvalue())
        return path


def load(path) -> ReportData:
    """Read a :meth:`ReportData.save` file.

    Raises
    ------
    ReportError
        Not a report-data file, or of another schema.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["__meta__"]).decode("utf-8"))
            arrays = {k: z[k] for k in z.files if k != "__meta__"}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise ReportError(f"{path}: not a report-data file ({type(exc).__name__}: {exc})") from None
    if meta.get("schema") != SCHEMA:
        raise ReportError(f"{path}: report-data schema {meta.get('schema')!r}; expected {SCHEMA!r}")
    return ReportData(meta=meta, arrays=arrays)


# ----------------------------------------------------------------------------- helpers
def _f32(a):
    return np.ascontiguousarray(a, dtype=np.float32)


def _arc_length(points):
    d = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d)])


def _block_rates(s, joints, block_times, retract):
    """Feed (mm/min) and rotary rates (deg/s) per block; NaN on retract blocks and
    zero-time blocks."""
    bt = np.asarray(block_times, float)
    ok = (bt > 0) & ~np.asarray(retract, bool)[1:]
    safe = np.where(ok, bt, 1.0)
    feed = np.where(ok, np.diff(s) / safe * 60.0, np.nan)
    rates = np.where(ok[:, None], np.degrees(np.diff(joints[:, 3:5], axis=0)) / safe[:, None], np.nan)
    return feed, rates[:, 0], rates[:, 1]


def _limits(machine, collision: dict) -> dict:
    v = np.degrees(np.asarray(machine.velocity[3:5], float))
    acc = np.degrees(np.asarray(machine.acceleration[3:5], float))
    letters = [a.lower() for a in machine.axis_names[3:5]]
    out = {"clearance_mm": collision.get("clearance_limit_mm"),
           "gouge_tol_mm": collision.get("gouge_tol_mm")}
    for L, vv, aa in zip(letters, v, acc):
        out[f"{L}_velocity_deg_s"] = float(vv)
        out[f"{L}_acceleration_deg_s2"] = float(aa)
    return out


def _tool_description(tool) -> dict:
    comps = tool.components() if hasattr(tool, "components") else list(tool)
    return {"components": [{"name": c.name, "kind": c.kind, "z0": float(c.z0), "z1": float(c.z1),
                            "r0": float(c.r0), "r1": float(c.r1)} for c in comps]}


def _pick_worst(s, candidates, k: int, separation: float):
    """The ``k`` worst of ``candidates`` ``(pose, component, clearance | None,
    colliding)``: colliding poses first, then by clearance, each at least
    ``separation`` mm of arc length from those already picked."""
    order = sorted(range(len(candidates)), key=lambda j: (
        not candidates[j][3], -np.inf if candidates[j][2] is None else candidates[j][2], candidates[j][0]))
    picked: list[int] = []
    for j in order:
        if len(picked) == k:
            break
        i = candidates[j][0]
        if all(abs(s[i] - s[candidates[p][0]]) >= separation for p in picked):
            picked.append(j)
    return [candidates[j] for j in picked]


def _candidates(clr_index, clr_by_comp: dict, colliding: dict) -> list:
    """Worst-pose candidates: each checked pose with its tightest non-cutter
    component, and the poses still colliding (``colliding``: pose -> component)."""
    names = [c for c in clr_by_comp if c != "cutter"]
    out, seen = [], set()
    if names:
        C = np.column_stack([np.asarray(clr_by_comp[c], float) for c in names])
        for j, row in enumerate(C):
            if not np.isfinite(row).any():
                continue
            c = int(np.nanargmin(row))
            i = int(clr_index[j])
            seen.add(i)
            out.append((i, colliding.get(i, names[c]), float(row[c]), i in colliding or row[c] <= 0))
    out += [(i, comp, None, True) for i, comp in colliding.items() if i not in seen]
    return out


def _closeup_box(comp, tool_desc):
    """Cube around the part of component ``comp`` nearest the part, for a close-up."""
    comps = [c for c in tool_desc["components"] if c["name"] == comp] or tool_desc["components"]
    z0 = min(c["z0"] for c in comps)
    z1 = max(c["z1"] for c in comps)
    rmax = max(max(c["r0"], c["r1"]) for c in comps)
    half = float(np.clip(2.0 * rmax + 4.0, 6.0, 30.0))
    return half, z0, z1


# ----------------------------------------------------------------------------- builders
def from_plan(plan, plan_data: dict | None = None, options: ReportOptions | None = None) -> ReportData:
    """Gather the report's data from a planned job.

    Parameters
    ----------
    plan : orient_opt.planner.Plan
    plan_data : dict, optional
        ``plan.to_dict()`` (computed if not given).
    options : ReportOptions, optional

    Returns
    -------
    ReportData
    """
    from . import geometry

    opt = options or ReportOptions()
    pd = plan_data if plan_data is not None else plan.to_dict()
    series = plan.series or {}
    collision = dict(pd.get("collision") or {})
    letters = [a.lower() for a in plan.machine.axis_names[3:5]]
    arrays: dict[str, np.ndarray] = {}
    A = {}

    tip = np.asarray(plan.tip, float)
    axis = np.asarray(plan.tool_axes, float)
    joints = np.asarray(plan.joints, float)
    N = len(tip)
    s = _arc_length(tip)
    retract = np.asarray(plan.retract_before, bool)
    moves = getattr(plan, "moves", None)      # a JobPlan: the kind of move into each pose (links)
    if moves is not None and len(moves) == N:
        retract = retract | (np.asarray(moves) != 0)    # reached by a link, not by cutting
    inserted = np.asarray(plan.inserted, bool)
    feed, ra, rc = _block_rates(s, joints, plan.block_times, retract)
    A.update({"s": s, "tip": _f32(tip), "axis": _f32(axis),
              "pass": np.asarray(plan.pass_index, np.int32), "retract": retract,
              "inserted": inserted, "rot1_deg": _f32(np.degrees(joints[:, 3])),
              "rot2_deg": _f32(np.degrees(joints[:, 4])),
              "feed": _f32(feed), "rate1": _f32(ra), "rate2": _f32(rc)})

    # CC points -> final poses: the poses not inserted by densification, in order
    cc_pose = np.flatnonzero(~inserted)
    n_cc = len(series.get("s_mm") or [])
    has = {"pose_series": True, "cc_series": False, "clearance": False, "part": False,
           "tool": True, "closeups": False}
    if n_cc and len(cc_pose) == n_cc:
        A["cc_pose"] = cc_pose.astype(np.int32)
        has["cc_series"] = True
        for m, vals in (series.get("methods") or {}).items():
            for L in letters:
                y = vals.get(f"{L}_deg")
                if y is not None and len(y) == n_cc:
                    A[f"rot.{m}.{L}"] = np.asarray([np.nan if v is None else v for v in y], float)
        opt_m, nom_m = "optimized", "normals"
        if all(f"rot.{m}.{L}" in A for m in (opt_m, nom_m) for L in letters):
            rot = lambda m: np.radians(np.column_stack([A[f"rot.{m}.{L}"] for L in letters]))  # noqa: E731
            a1 = plan.machine.axis_from_rotary(rot(opt_m))
            a0 = plan.machine.axis_from_rotary(rot(nom_m))
            A["dev_deg"] = _f32(np.degrees(np.arccos(np.clip(np.sum(a1 * a0, axis=1), -1, 1))))
    for name, idx in (collision.pop("before_index", None) or {}).items():
        A[f"before.{name}"] = np.asarray(idx, np.int32)
    for m, fs in (series.get("feed") or {}).items():
        if fs.get("s_mm") is not None and len(fs["s_mm"]) == len(fs.get("feed_mm_min") or []):
            A[f"feed.{m}.s"] = _f32(fs["s_mm"])
            A[f"feed.{m}.v"] = _f32(fs["feed_mm_min"])

    # clearance samples, per component, on the final poses
    clr_index = np.asarray(series.get("clearance_index") or [], np.int64)
    by_comp = series.get("clearance_components_mm") or {}
    if not by_comp and series.get("clearance_mm"):
        by_comp = {"min": series["clearance_mm"]}
    if clr_index.size and clr_index.max() < N and by_comp:
        A["clr_index"] = clr_index.astype(np.int32)
        for c, v in by_comp.items():
            if len(v) == len(clr_index):
                A[f"clr.{c}"] = np.asarray([np.nan if x is None else x for x in v], float)
        has["clearance"] = any(k.startswith("clr.") for k in A)

    tool_desc = _tool_description(plan.tool)
    for i, (_, v, f) in enumerate(geometry.tool_meshes(plan.tool, sections=opt.tool_sections)):
        A[f"tool.{i}.v"] = _f32(v)
        A[f"tool.{i}.f"] = np.asarray(f, np.int32)
        tool_desc["components"][i]["mesh"] = i

    # the part, decimated for the overview
    part_meta = None
    mesh = plan.part_mesh
    if mesh is not None and len(mesh.faces):
        shown = geometry.decimate(mesh, opt.max_part_faces)
        arrays["part.v"] = _f32(shown.vertices)
        arrays["part.f"] = np.asarray(shown.faces, np.int32)
        lo, hi = mesh.bounds
        part_meta = {"faces": int(len(mesh.faces)), "faces_shown": int(len(shown.faces)),
                     "decimated": bool(len(shown.faces) < len(mesh.faces)),
                     "bounds": [np.asarray(lo).tolist(), np.asarray(hi).tolist()]}
        has["part"] = True

    # worst poses: smallest sampled clearance, then the poses still colliding
    colliding = {}
    for p in collision.get("poses") or []:
        if not p.get("resolved", True) and p.get("index") is not None and 0 <= p["index"] < N:
            colliding.setdefault(int(p["index"]), p.get("component"))
    clr_comp = {k[4:]: A[k] for k in A if k.startswith("clr.")}
    cands = _candidates(A["clr_index"] if has["clearance"] else [], clr_comp if has["clearance"] else {},
                        colliding)
    sep = max(float(s[-1]) / 40.0, 1.0) if N > 1 else 1.0
    worst = [{"index": i, "component": comp, "clearance_mm": val, "colliding": col}
             for i, comp, val, col in _pick_worst(s, cands, opt.worst_poses, sep)]
    limit = collision.get("clearance_limit_mm")
    V = np.asarray(mesh.vertices) if part_meta else None
    F = np.asarray(mesh.faces) if part_meta else None
    tool_meshes = [(c["name"], A[f"tool.{c['mesh']}.v"], A[f"tool.{c['mesh']}.f"])
                   for c in tool_desc["components"]]
    for j, w in enumerate(worst):
        i = w["index"]
        w.update({"rank": j + 1, "pass": int(plan.pass_index[i]), "s_mm": float(s[i]),
                  "tip": tip[i].tolist(), "axis": axis[i].tolist(),
                  f"{letters[0]}_deg": float(np.degrees(joints[i, 3])),
                  f"{letters[1]}_deg": float(np.degrees(joints[i, 4])),
                  "margin_mm": (None if w["clearance_mm"] is None or limit is None
                                else float(w["clearance_mm"] - limit))})
        if part_meta is None:
            continue
        half, z0, z1 = _closeup_box(w["component"], tool_desc)
        body = [(v, f) for name, v, f in tool_meshes if name == w["component"]]
        gap = None
        centre = tip[i] + axis[i] * 0.5 * (z0 + z1)
        if body:
            bv = np.vstack([geometry.place(v, tip[i], axis[i]) for v, _ in body])
            offs = np.cumsum([0] + [len(v) for v, _ in body[:-1]])
            bf = np.vstack([f + o for (_, f), o in zip(body, offs)])
            cv, cf = geometry.crop(V, F, bv.min(axis=0) - half, bv.max(axis=0) + half)
            gap = geometry.nearest_points(cv, cf, bv, bf)
            if gap is not None:
                centre = 0.5 * (gap[0] + gap[1])
            else:
                touch = geometry.contacts(cv, cf, bv, bf)
                if touch is not None:
                    centre = touch.mean(axis=0)
                    w["contacts"] = touch.tolist()
        lo, hi = centre - half, centre + half
        cv, cf = geometry.crop(V, F, lo, hi)
        if len(cf) > opt.max_closeup_faces:
            from ..collision.mesh import TriangleMesh
            sub = geometry.decimate(TriangleMesh(vertices=cv, faces=cf), opt.max_closeup_faces)
            cv, cf = np.asarray(sub.vertices), np.asarray(sub.faces)
        A[f"close.{j}.v"] = _f32(cv)
        A[f"close.{j}.f"] = np.asarray(cf, np.int32)
        w["box"] = [lo.tolist(), hi.tolist()]
        w["closeup_faces"] = int(len(cf))
        w["gap"] = None if gap is None else {"on_tool": gap[0].tolist(), "on_part": gap[1].tolist(),
                                             "distance_mm": gap[2]}
        has["closeups"] = True

    op = {"name": pd.get("job"), "status": pd.get("status"), "reasons": list(pd.get("reasons") or []),
          "metrics": pd.get("metrics") or {}, "baselines": pd.get("baselines") or {},
          "collision": collision, "smoothing": pd.get("smoothing") or {},
          "limits": _limits(plan.machine, collision), "tool": tool_desc,
          "feed_mm_min": float(plan.feed_mm_min), "poses": int(N), "cc_points": int(n_cc),
          "passes": int(np.unique(plan.pass_index).size), "worst_poses": worst, "has": has,
          "components": list(collision.get("components") or [])}
    for key, v in A.items():
        arrays[f"op0.{key}"] = v
    meta = {"schema": SCHEMA, "job": pd.get("job"), "machine": pd.get("machine"),
            "axis_names": list(pd.get("axis_names") or plan.machine.axis_names),
            "status": pd.get("status"), "reasons": list(pd.get("reasons") or []),
            "warnings": list(pd.get("warnings") or []),
            "timings_s": pd.get("timings_s") or {}, "part": part_meta, "source": "plan",
            "operations": [op]}
    _add_start(meta, pd)
    return ReportData(meta=jsonable(meta), arrays=arrays)


def _add_start(meta: dict, plan_data: dict) -> None:
    """``meta["start"]``: the plan's record of a start from a known machine position
    (``links.start``), where it has one."""
    start = (plan_data.get("links") or {}).get("start") if isinstance(plan_data.get("links"), dict) else None
    if isinstance(start, dict):
        meta["start"] = {k: start.get(k) for k in ("from", "home", "checked", "used", "note")}


def from_plan_json(plan_data: dict) -> ReportData:
    """The data ``plan.json`` alone holds: status, metrics, collision counts and the
    per-CC-point rotary series (on its own arc length); no poses, part or tool.

    Raises
    ------
    ReportError
        ``plan_data`` is not a ``plan.json`` layout.
    """
    if not isinstance(plan_data, dict) or not isinstance(plan_data.get("job"), str):
        raise ReportError("plan.json must be an object with a string 'job'; received "
                          f"{type(plan_data).__name__}")
    axis_names = plan_data.get("axis_names", ["X", "Y", "Z", "A", "C"])
    if (not isinstance(axis_names, list) or len(axis_names) != 5
            or not all(isinstance(a, str) and len(a) == 1 for a in axis_names)):
        raise ReportError(f"plan.json axis_names must be 5 one-letter strings; received {axis_names!r}")
    for key, typ in (("metrics", dict), ("baselines", dict), ("collision", dict), ("series", dict),
                     ("timings_s", dict), ("reasons", list)):
        if key in plan_data and not isinstance(plan_data[key], typ):
            raise ReportError(f"plan.json {key!r} must be a {typ.__name__}; received "
                              f"{type(plan_data[key]).__name__}")
    letters = [a.lower() for a in axis_names[3:5]]
    series = plan_data.get("series") or {}
    A: dict[str, np.ndarray] = {}
    s_cc = series.get("s_mm") or []
    has = {"pose_series": False, "cc_series": False, "clearance": False, "part": False,
           "tool": False, "closeups": False}
    if s_cc:
        A["cc_s"] = np.asarray(s_cc, float)
        for m, vals in (series.get("methods") or {}).items():
            for L in letters:
                y = (vals or {}).get(f"{L}_deg")
                if y is not None and len(y) == len(s_cc):
                    A[f"rot.{m}.{L}"] = np.asarray([np.nan if v is None else v for v in y], float)
        has["cc_series"] = any(k.startswith("rot.") for k in A)
    for m, fs in (series.get("feed") or {}).items():
        if fs.get("s_mm") is not None and len(fs["s_mm"]) == len(fs.get("feed_mm_min") or []):
            A[f"feed.{m}.s"] = _f32(fs["s_mm"])
            A[f"feed.{m}.v"] = _f32(fs["feed_mm_min"])
    collision = dict(plan_data.get("collision") or {})
    for name, idx in (collision.pop("before_index", None) or {}).items():
        A[f"before.{name}"] = np.asarray(idx, np.int32)
    op = {"name": plan_data["job"], "status": plan_data.get("status"),
          "reasons": list(plan_data.get("reasons") or []), "metrics": plan_data.get("metrics") or {},
          "baselines": plan_data.get("baselines") or {}, "collision": collision,
          "smoothing": plan_data.get("smoothing") or {},
          "limits": {"clearance_mm": collision.get("clearance_limit_mm"),
                     "gouge_tol_mm": collision.get("gouge_tol_mm")},
          "tool": None, "feed_mm_min": None, "poses": None, "cc_points": len(s_cc) or None,
          "passes": None, "worst_poses": [], "has": has,
          "components": list(collision.get("components") or [])}
    meta = {"schema": SCHEMA, "job": plan_data["job"], "machine": plan_data.get("machine"),
            "axis_names": list(axis_names), "status": plan_data.get("status"),
            "reasons": list(plan_data.get("reasons") or []), "timings_s": plan_data.get("timings_s") or {},
            "warnings": list(plan_data.get("warnings") or []), "part": None, "source": "plan.json", "operations": [op]}
    _add_start(meta, plan_data)
    return ReportData(meta=jsonable(meta), arrays={f"op0.{k}": v for k, v in A.items()})
