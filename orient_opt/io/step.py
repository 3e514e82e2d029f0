"""STEP import through OpenCascade (cadquery-ocp, the ``step`` extra).

:func:`read_step` returns the B-spline faces of a STEP file as
:class:`StepFace` objects holding an exact :class:`~orient_opt.nurbs.NurbsSurface`
(poles, weights and flat knot vectors copied from ``Geom_BSplineSurface``;
periodic surfaces converted to equivalent non-periodic ones with
``SetUNotPeriodic`` / ``SetVNotPeriodic`` on a copy), the face's parametric
bounds and its trim loops sampled from the edges' p-curves.
:func:`read_step_mesh` tessellates the whole part (``BRepMesh_IncrementalMesh``)
into one ``trimesh.Trimesh`` for the collision stage.

OCP is imported inside the functions so that ``import orient_opt`` stays fast.

Notes on multi-body parts (``read_step_mesh(..., fuse=True)``)
--------------------------------------------------------------
Many STEP exports hold a part as several overlapping solids (the impeller: a hub,
9 blades whose roots run into it, and a 1.7e-4 mm^3 sliver).  Meshing the faces as
stored gives a self-overlapping mesh on which ray-parity containment is wrong (a
point inside two bodies counts as outside; 37 % vs 14 % "inside" for the ball centres
of impeller face 0).  ``read_step_mesh`` therefore unites the solids first with one
General-Fuse ``BRepAlgoAPI_Fuse`` (serial, fuzzy 0.01 mm, oriented bounding boxes, no
``SimplifyResult``; both the fuzzy value and no simplification were needed for a
hole-free BRepMesh, see ``_FUSE_FUZZY``), after dropping slivers (< 1e-6 of the largest
solid's volume, with a warning).  When that fuse fails (or gives a volume outside
[largest solid, sum of the solids]) each solid is meshed on its own and the closed
meshes are united by manifold3d's mesh boolean (with a warning), so containment stays
right; only when that fails too is :class:`StepFileError` raised (never a silent
fall-back to the unsafe unfused mesh); ``fuse=False`` (the job's
``collision.fuse = false``) meshes the faces as stored.  The mesh union would be far
cheaper than the fuse as the primary path, but its tessellation differs (each solid's
faces meshed whole instead of the fused shape's split faces) and so do the plans made
on it.  The fuse is the slowest part of a STEP read, so the mesh is kept in memory and
on disk (:mod:`orient_opt.disk_cache`, keyed by the file's content and the settings);
it is watertight, one body, volume within 0.1 % of OCP's GProp volume of the fused
shape.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, MissingDependencyError, MissingFileError, StepFileError
from .. import disk_cache

__all__ = ["StepFace", "read_step", "read_step_mesh"]


@dataclass(frozen=True, eq=False)
class StepFace:
    """One B-spline face of a STEP file.

    Attributes
    ----------
    surface : NurbsSurface
        The face's underlying surface (in the part's coordinates, mm).
    bounds : ((u0, u1), (v0, v1))
        Parametric bounding box of the face (inside ``surface.domain``).
    trim_loops : list of (k, 2) float
        Closed uv polylines (first point repeated at the end); ``trim_loops[0]``
        is the outer boundary, counter-clockwise in (u, v); holes follow, clockwise.
    index : int
        Position of the face among all faces of the file (``TopExp_Explorer`` order).
    name : str
        The STEP face name, or ``"face<index>"`` when the file gives none.
    reversed : bool
        True when the face is REVERSED in the solid: its outward (material-side)
        normal is ``-surface.normals(u, v)``.
    """

    surface: object
    bounds: tuple[tuple[float, float], tuple[float, float]]
    trim_loops: list
    index: int
    name: str
    reversed: bool = False

    def outward_normals(self, u, v, on_degenerate: str = "raise") -> np.ndarray:
        """Unit normals pointing out of the solid, ``(..., 3)``."""
        n = self.surface.normals(u, v, on_degenerate=on_degenerate)
        return -n if self.reversed else n

    def contains(self, u, v) -> np.ndarray:
        """True where ``(u, v)`` lies inside the trimmed face (even-odd rule on all loops)."""
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        uu, vv = np.broadcast_arrays(u, v)
        inside = np.zeros(uu.shape, dtype=bool)
        for loop in self.trim_loops:
            a = loop[:-1]
            b = loop[1:]
            for (ua, va), (ub, vb) in zip(a, b):
                cond = (va > vv) != (vb > vv)
                with np.errstate(divide="ignore", invalid="ignore"):
                    x = ua + (vv - va) * (ub - ua) / (vb - va)
                inside ^= cond & (uu < x)
        return inside


_NO_OCP = ("reading STEP files needs OpenCascade (cadquery-ocp); install the 'step' extra: "
           "pip install 'orient_opt[step]'")


def _require_ocp():
    try:
        import OCP  # noqa: F401
    except ImportError:
        raise MissingDependencyError(_NO_OCP) from None


def _require_ocp_found():
    """The check of a cached read: OpenCascade installed (found, not imported: importing it
    takes most of a second that a cached read does not need it for)."""
    import importlib.util
    try:
        found = importlib.util.find_spec("OCP") is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise MissingDependencyError(_NO_OCP)


def _load_shape(path, keep: bool = False):
    """``(reader, shape)`` of a STEP file, checked.  ``keep``: the caller only reads the
    shape, so it stays for the next call; otherwise the caller may modify it (the fuse
    does), so it is handed over and not kept."""
    _require_ocp()
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"STEP file {str(p)!r} does not exist; check the path")
    with open(p, "rb") as fh:
        head = fh.read(256)
    if b"ISO-10303-21" not in head:
        raise StepFileError(
            f"{str(p)!r} is not a STEP file (no 'ISO-10303-21' header); pass a STEP "
            f"(.step/.stp, AP203/AP214/AP242) file")
    _probe(p)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    read = _SHAPE[1] if _SHAPE[:1] == [key] else _read_shape(p)
    _SHAPE[:] = [key, read] if keep else []
    return read


_PROBED: dict = {}
#: ``[key, (reader, shape)]`` of the last file read for its faces: a plan reads a part's
#: faces and then its mesh from the same file, and the read is a large part of each
_SHAPE: list = []


def _probe(p: Path) -> None:
    """Read the file once in a forked child first: OpenCascade's reader can crash the
    process (SIGSEGV) on a corrupt file, which must end as a StepFileError, not a crash.
    Results are remembered per file version."""
    if not hasattr(os, "fork"):
        return
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key in _PROBED:
        return
    import sys
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:                       # child: OCP's messages silenced, any error is fine here
        code = 0
        try:
            import faulthandler
            faulthandler.disable()
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 1)
            os.dup2(null, 2)
            _read_shape(p)
        except BaseException:  # noqa: BLE001 - the parent raises the real error itself
            code = 1
        os._exit(code)
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        raise StepFileError(f"OpenCascade crashed (signal {os.WTERMSIG(status)}) reading {str(p)!r}; "
                            "the file is corrupt")
    _PROBED[key] = True


def _read_shape(p: Path):
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPControl import STEPControl_Reader

    reader = STEPControl_Reader()
    status = reader.ReadFile(str(p))
    if status != IFSelect_RetDone:
        raise StepFileError(f"OpenCascade could not read {str(p)!r} as STEP ({status}); the "
                            f"file is corrupt or not STEP")
    if reader.TransferRoots() == 0:
        raise StepFileError(f"{str(p)!r} contains no transferable shape")
    shape = reader.OneShape()
    if shape.IsNull():
        raise StepFileError(f"{str(p)!r} contains no shape")
    return reader, shape


def _bspline_to_nurbs(bs):
    """Copy an OCP ``Geom_BSplineSurface`` into a :class:`NurbsSurface` (non-periodic)."""
    from ..nurbs import NurbsSurface

    b = bs.Copy()
    if b.IsUPeriodic():
        b.SetUNotPeriodic()
    if b.IsVPeriodic():
        b.SetVNotPeriodic()
    nu, nv = b.NbUPoles(), b.NbVPoles()
    # one call per pole for its three coordinates (OCP has no array export)
    cp = np.array([b.Pole(i, j).Coord() for i in range(1, nu + 1) for j in range(1, nv + 1)],
                  dtype=np.float64).reshape(nu, nv, 3)
    weights = None
    if b.IsURational() or b.IsVRational():
        weights = np.array([[b.Weight(i, j) for j in range(1, nv + 1)] for i in range(1, nu + 1)])
    ku = b.UKnotSequence()
    kv = b.VKnotSequence()
    ku = np.array([ku.Value(i) for i in range(ku.Lower(), ku.Upper() + 1)])
    kv = np.array([kv.Value(i) for i in range(kv.Lower(), kv.Upper() + 1)])
    return NurbsSurface(b.UDegree(), b.VDegree(), ku, kv, cp, weights), b


def _sample_edge_2d(edge, face, reversed_edge: bool) -> np.ndarray:
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d
    from OCP.GeomAbs import GeomAbs_BSplineCurve, GeomAbs_BezierCurve, GeomAbs_Line

    c = BRepAdaptor_Curve2d(edge, face)
    t0, t1 = c.FirstParameter(), c.LastParameter()
    kind = c.GetType()
    if kind == GeomAbs_Line:
        n = 2
    elif kind == GeomAbs_BSplineCurve:
        n = int(min(2000, max(24, 8 * c.NbPoles())))
    elif kind == GeomAbs_BezierCurve:
        n = int(max(24, 8 * c.NbPoles()))
    else:
        n = 48
    ts = np.linspace(t0, t1, n)
    pts = np.array([c.Value(t).Coord() for t in ts.tolist()], dtype=np.float64).reshape(n, 2)
    return pts[::-1] if reversed_edge else pts


def _signed_area(loop: np.ndarray) -> float:
    x, y = loop[:, 0], loop[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def _face_loops(face) -> list[np.ndarray]:
    from OCP.BRepTools import BRepTools, BRepTools_WireExplorer
    from OCP.TopAbs import TopAbs_REVERSED, TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    outer = BRepTools.OuterWire_s(face)
    loops = []
    ex = TopExp_Explorer(face, TopAbs_WIRE)
    while ex.More():
        wire = TopoDS.Wire(ex.Current())
        parts = []
        we = BRepTools_WireExplorer(wire, face)
        while we.More():
            e = we.Current()
            parts.append(_sample_edge_2d(e, face, e.Orientation() == TopAbs_REVERSED))
            we.Next()
        if parts:
            loop = parts[0]
            for seg in parts[1:]:
                loop = np.vstack([loop, seg[1:]]) if np.allclose(loop[-1], seg[0], atol=1e-9) \
                    else np.vstack([loop, seg])
            if not np.array_equal(loop[0], loop[-1]):
                loop = np.vstack([loop, loop[:1]])
            is_outer = wire.IsSame(outer)
            area = _signed_area(loop)
            if (is_outer and area < 0) or (not is_outer and area > 0):
                loop = loop[::-1].copy()
            if is_outer:
                loops.insert(0, loop)
            else:
                loops.append(loop)
        ex.Next()
    return loops


def _shift_periodic(loops, bounds, domain, period_u, period_v):
    """Shift loops/bounds by whole periods so they fall in the (non-periodic) domain."""
    (u0, u1), (v0, v1) = bounds
    du = dv = 0.0
    if period_u:
        du = -np.floor((u0 - domain[0][0]) / period_u + 1e-9) * period_u
    if period_v:
        dv = -np.floor((v0 - domain[1][0]) / period_v + 1e-9) * period_v
    if du or dv:
        off = np.array([du, dv])
        loops = [lp + off for lp in loops]
        bounds = ((u0 + du, u1 + du), (v0 + dv, v1 + dv))
    return loops, bounds


_CACHE: dict = {}
_CACHE_SIZE = 8


def read_step(path, faces: str = "bspline") -> list[StepFace]:
    """Read the B-spline faces of a STEP file.

    Results are cached in memory per (resolved path, size, mtime, faces) and on disk
    per (file content, faces, reader version) (:mod:`orient_opt.disk_cache`; a
    cached read does not import OpenCascade); the faces are immutable (read-only
    arrays), and a new list is returned on every call.

    Parameters
    ----------
    path : str or Path
    faces : {"bspline", "all"}
        ``"bspline"``: only faces whose geometry is a B-spline surface (exact copy).
        ``"all"``: also planes, cylinders, ... converted exactly to NURBS with
        ``BRepBuilderAPI_NurbsConvert``.

    Returns
    -------
    list of StepFace
        In file order; ``StepFace.index`` is the face's position among all faces.

    Raises
    ------
    MissingDependencyError
        cadquery-ocp is not installed (the ``step`` extra).
    MissingFileError
        ``path`` does not exist.
    StepFileError
        The file is not STEP, cannot be read, or holds no B-spline face.
    """
    if faces not in ("bspline", "all"):
        raise InputError(f"faces must be 'bspline' or 'all'; received {faces!r}")
    p = Path(path)
    key = disk_key = None
    if p.is_file():
        st = p.stat()
        key = (str(p.resolve()), st.st_size, st.st_mtime_ns, faces)
        if key in _CACHE:
            _require_ocp_found()
            return list(_CACHE[key])
        if disk_cache.enabled():
            disk_key = disk_cache.make_key(_FACES_KIND, _reader_settings(p, {"faces": faces}))
            hit = disk_cache.load(_FACES_KIND, disk_key)
            cached = _faces_from_entry(hit) if hit is not None else None
            if cached is not None:
                _require_ocp_found()
                _remember(_CACHE, _CACHE_SIZE, key, tuple(cached))
                return cached
    out = _read_step_uncached(path, faces)
    if key is not None:
        _remember(_CACHE, _CACHE_SIZE, key, tuple(out))
    if disk_key is not None:
        disk_cache.store(_FACES_KIND, disk_key, *_faces_to_entry(out))
    return out


def _remember(cache: dict, size: int, key, value) -> None:
    if len(cache) >= size:
        cache.pop(next(iter(cache)))
    cache[key] = value


# --- the on-disk cache's entries (orient_opt.disk_cache) ---------------------------------
_FACES_KIND = "step-faces"
_MESH_KIND = "step-mesh"
_SOURCE_DIGEST: list = []


def _reader_settings(p: Path, settings: dict, packages=("cadquery-ocp",)) -> dict:
    """What an entry's key covers besides ``settings``: the file's bytes, this module's code
    (a change of the reader invalidates its entries) and the computing packages' versions."""
    if not _SOURCE_DIGEST:
        import hashlib
        _SOURCE_DIGEST.append(hashlib.sha256(Path(__file__).read_bytes()).hexdigest())
    return {**settings, "file_sha256": disk_cache.file_sha256(p), "reader": _SOURCE_DIGEST[0],
            "packages": disk_cache.package_versions(*packages)}


def _faces_to_entry(faces: list) -> tuple[dict, dict]:
    """``(info, arrays)`` of a list of StepFace: each face's NURBS arrays, bounds and loops."""
    info, arrays = [], {}
    for i, f in enumerate(faces):
        s = f.surface
        info.append({"index": int(f.index), "name": f.name, "reversed": bool(f.reversed),
                     "degree_u": int(s.degree_u), "degree_v": int(s.degree_v),
                     "loops": len(f.trim_loops)})
        arrays.update({f"f{i}_ku": s.knots_u, f"f{i}_kv": s.knots_v, f"f{i}_cp": s.control_points,
                       f"f{i}_w": s.weights, f"f{i}_bounds": np.array(f.bounds, dtype=np.float64)})
        for j, lp in enumerate(f.trim_loops):
            arrays[f"f{i}_loop{j}"] = lp
    return {"faces": info}, arrays


def _faces_from_entry(entry) -> list | None:
    """The StepFace list of a cache entry, or None when it is not a valid one."""
    from ..nurbs import NurbsSurface
    info, arrays = entry
    try:
        out = []
        for i, rec in enumerate(info["faces"]):
            a = {k: arrays[f"f{i}_{k}"] for k in ("ku", "kv", "cp", "w", "bounds")}
            loops = [arrays[f"f{i}_loop{j}"] for j in range(int(rec["loops"]))]
            if any(v.dtype != np.float64 for v in (*a.values(), *loops)) or a["bounds"].shape != (2, 2) \
                    or any(lp.ndim != 2 or lp.shape[1] != 2 for lp in loops):
                return None
            for lp in loops:
                lp.setflags(write=False)
            surface = NurbsSurface(int(rec["degree_u"]), int(rec["degree_v"]), a["ku"], a["kv"], a["cp"], a["w"])
            (u0, u1), (v0, v1) = a["bounds"].tolist()
            out.append(StepFace(surface=surface, bounds=((u0, u1), (v0, v1)), trim_loops=loops,
                                index=int(rec["index"]), name=str(rec["name"]),
                                reversed=bool(rec["reversed"])))
        return out or None
    except Exception:  # noqa: BLE001 - a malformed entry is a miss
        return None


#: stands for the file's path in a stored warning (an entry serves a copy of the file too)
_PATH_MARK = "\x00path\x00"


def _mesh_to_entry(mesh, caught, path) -> tuple[dict, dict] | None:
    """``(info, arrays)`` of a part mesh and the warnings its read gave; None when a warning's
    category is not a built-in one (it could not be raised again from the entry)."""
    import builtins
    notes = []
    for w in caught:
        if getattr(builtins, w.category.__name__, None) is not w.category:
            return None
        text = str(w.message).replace(repr(str(path)), _PATH_MARK)
        notes.append([w.category.__name__, text, w.filename, int(w.lineno)])
    return {"warnings": notes}, {"vertices": np.asarray(mesh.vertices, dtype=np.float64),
                                 "faces": np.asarray(mesh.faces, dtype=np.int64)}


def _mesh_from_entry(entry, path):
    """``(mesh, warnings)`` of a cache entry, or None when it is not a valid one."""
    import builtins
    info, arrays = entry
    try:
        v, f = arrays["vertices"], arrays["faces"]
        if v.dtype != np.float64 or v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all() \
                or f.dtype != np.int64 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 \
                or f.min() < 0 or f.max() >= len(v):
            return None
        notes = []
        for cat, message, filename, lineno in info["warnings"]:
            category = getattr(builtins, cat)
            if not (isinstance(category, type) and issubclass(category, Warning)):
                return None
            text = message.replace(_PATH_MARK, repr(str(path)))
            notes.append(warnings.WarningMessage(category(text), category, filename, int(lineno)))
    except Exception:  # noqa: BLE001 - a malformed entry is a miss
        return None
    import trimesh
    # the stored arrays are the processed mesh's: processing them again would change nothing
    return trimesh.Trimesh(vertices=v, faces=f, process=False), notes


def _read_step_uncached(path, faces: str) -> list[StepFace]:
    reader, shape = _load_shape(path, keep=True)
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert
    from OCP.BRepTools import BRepTools
    from OCP.GeomAbs import GeomAbs_BSplineSurface
    from OCP.GeomAdaptor import GeomAdaptor_Surface
    from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    try:
        treader = reader.WS().TransferReader()
    except Exception:  # pragma: no cover - name lookup is best effort
        treader = None
    out: list[StepFace] = []
    ex = TopExp_Explorer(shape, TopAbs_FACE)
    index = -1
    while ex.More():
        index += 1
        face = TopoDS.Face(ex.Current())
        ex.Next()
        ad = GeomAdaptor_Surface(BRep_Tool.Surface_s(face))
        if ad.GetType() != GeomAbs_BSplineSurface:
            if faces != "all":
                continue
            conv = BRepBuilderAPI_NurbsConvert(face, True)
            face = TopoDS.Face(conv.Shape())
            ad = GeomAdaptor_Surface(BRep_Tool.Surface_s(face))
            if ad.GetType() != GeomAbs_BSplineSurface:
                continue
        bs = ad.BSpline()
        period_u = bs.UPeriod() if bs.IsUPeriodic() else 0.0
        period_v = bs.VPeriod() if bs.IsVPeriodic() else 0.0
        surface, _ = _bspline_to_nurbs(bs)
        umin, umax, vmin, vmax = BRepTools.UVBounds_s(face)
        loops = _face_loops(face)
        loops, bounds = _shift_periodic(loops, ((umin, umax), (vmin, vmax)), surface.domain,
                                        period_u, period_v)
        (du0, du1), (dv0, dv1) = surface.domain
        bounds = ((max(bounds[0][0], du0), min(bounds[0][1], du1)),
                  (max(bounds[1][0], dv0), min(bounds[1][1], dv1)))
        loops = [np.column_stack([np.clip(lp[:, 0], du0, du1), np.clip(lp[:, 1], dv0, dv1)])
                 for lp in loops]
        for lp in loops:
            lp.setflags(write=False)
        name = ""
        if treader is not None:
            try:
                ent = treader.EntityFromShapeResult(face, 1)
                if ent is not None and ent.Name() is not None:
                    name = ent.Name().ToCString()
            except Exception:  # pragma: no cover
                name = ""
        out.append(StepFace(surface=surface, bounds=(tuple(map(float, bounds[0])),
                                                     tuple(map(float, bounds[1]))),
                            trim_loops=loops, index=index, name=name or f"face{index}",
                            reversed=face.Orientation() == TopAbs_REVERSED))
    if not out:
        raise StepFileError(f"{str(path)!r} holds no B-spline face; pass faces='all' to "
                            f"convert analytic faces too")
    return out


_MESH_CACHE: dict = {}
_MESH_CACHE_SIZE = 8
#: what a step-mesh entry holds; bumped when the same settings give another mesh
_MESH_FORMAT = 2
#: solids with a volume below this fraction of the largest solid's are dropped before
#: the fuse (STEP export slivers such as the impeller's 0.2 mm, 1.7e-4 mm^3 solid)
_SLIVER_FRACTION = 1e-6
#: edges of the mesh union (the fallback) shorter than this fraction of ``tol`` are collapsed
#: (manifold3d's ``simplify``): the exact boolean leaves needle triangles where two
#: solids' tessellations cross, and vertices a few 1e-9 mm apart that trimesh's vertex
#: merge would fuse into non-manifold edges.  The shape moves by at most this much.
_UNION_SIMPLIFY = 1e-3
#: fuzzy value (mm) of the OpenCascade fuse: coincident faces of
#: separately modelled bodies (blade roots on the hub) are merged within this distance.
#: On the impeller, 1e-5 leaves 0.007 mm edges where each blade's trailing edge meets
#: the hub's bottom face, and BRepMesh then leaves small holes there; 0.01 merges them.
_FUSE_FUZZY = 1e-2


def read_step_mesh(path, tol: float = 0.05, angular_tol: float = 0.3, fuse: bool = True):
    """Tessellate a STEP part into one mesh (``BRepMesh_IncrementalMesh``).

    With ``fuse=True`` (the default) every solid of the file is first united into one
    with OpenCascade's boolean union (``BRepAlgoAPI_Fuse``, all solids as arguments
    and tools of one General-Fuse operation, serial, fuzzy value 0.01 mm, oriented
    bounding boxes; ``SimplifyResult`` is deliberately not called: its merged faces
    mesh with holes), so a part modelled as several overlapping bodies (hub + blades)
    becomes one non-self-overlapping solid whose mesh answers inside/outside queries
    correctly.  Should the fuse fail, each solid is meshed on its own and the closed
    meshes are united by manifold3d's exact mesh boolean, with a
    :class:`RuntimeWarning`.  Sliver solids (volume below 1e-6 of the largest solid)
    are dropped with a :class:`RuntimeWarning`.

    Results are cached in memory per (resolved path, size, mtime, tol, angular_tol,
    fuse) and on disk per (file content, tol, angular_tol, fuse, reader and package
    versions) (:mod:`orient_opt.disk_cache`: a new part pays the read once, later runs
    read the mesh back); a cached read warns as the first read did, and a copy of the
    cached mesh is returned on every call.

    Parameters
    ----------
    path : str or Path
    tol : float
        Linear deflection (mm), the chord tolerance of the tessellation.
    angular_tol : float
        Angular deflection (rad).
    fuse : bool
        Unite the solids.  ``False`` meshes every face of the file as stored:
        overlapping bodies then give a self-overlapping mesh on which ray-parity
        containment tests are wrong.

    Returns
    -------
    trimesh.Trimesh
        Vertices merged, faces oriented outward (REVERSED faces flipped).

    Raises
    ------
    StepFileError
        The file cannot be read, produces no triangles, or (``fuse=True``) both the
        OpenCascade fuse and the mesh union of its solids fail; the message names the
        opt-out ``fuse=False``.
    """
    from .._validate import positive
    tol = positive("tol", tol)
    angular_tol = positive("angular_tol", angular_tol)
    if not isinstance(fuse, (bool, np.bool_)):
        raise InputError(f"fuse must be True or False; received {fuse!r}")
    p = Path(path)
    key = disk_key = None
    if p.is_file():
        st = p.stat()
        key = (str(p.resolve()), st.st_size, st.st_mtime_ns, tol, angular_tol, bool(fuse))
        hit = _MESH_CACHE.get(key)
        if hit is None and disk_cache.enabled():
            disk_key = disk_cache.make_key(_MESH_KIND, _reader_settings(
                p, {"tol": tol, "angular_tol": angular_tol, "fuse": bool(fuse),
                    "sliver_fraction": _SLIVER_FRACTION, "union_simplify": _UNION_SIMPLIFY,
                    "fuse_fuzzy": _FUSE_FUZZY, "mesh_format": _MESH_FORMAT},
                packages=("cadquery-ocp", "trimesh", "manifold3d")))
            entry = disk_cache.load(_MESH_KIND, disk_key)
            hit = _mesh_from_entry(entry, path) if entry is not None else None
            if hit is not None:
                _remember(_MESH_CACHE, _MESH_CACHE_SIZE, key, hit)
        if hit is not None:
            _require_ocp_found()
            mesh, caught = hit
            for w in caught:            # a cached read warns as the first read did
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            return mesh.copy()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = _read_step_mesh_uncached(path, tol, angular_tol, bool(fuse))
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if key is not None:
        _remember(_MESH_CACHE, _MESH_CACHE_SIZE, key, (mesh.copy(), list(caught)))
    if disk_key is not None:
        entry = _mesh_to_entry(mesh, caught, path)
        if entry is not None:
            disk_cache.store(_MESH_KIND, disk_key, *entry)
    return mesh


def _volume(shape) -> float:
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps
    g = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, g)
    return float(g.Mass())


def _solids(shape) -> list:
    from OCP.TopAbs import TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer
    out = []
    ex = TopExp_Explorer(shape, TopAbs_SOLID)
    while ex.More():
        out.append(ex.Current())
        ex.Next()
    return out


def _drop_slivers(solids: list, path) -> list:
    """``solids`` without those below ``_SLIVER_FRACTION`` of the largest one's volume
    (with a warning naming their volumes)."""
    vols = np.array([abs(_volume(s)) for s in solids])
    keep = vols >= _SLIVER_FRACTION * vols.max()
    if not keep.all():
        warnings.warn(f"{str(path)!r}: dropped {int((~keep).sum())} sliver solid(s) of "
                      f"volume {np.round(vols[~keep], 9).tolist()} mm^3 before the fuse",
                      RuntimeWarning, stacklevel=4)
    return [s for s, k in zip(solids, keep) if k]


class _FuseFailed(Exception):
    """OpenCascade's boolean union failed (the reason); the mesh union is tried next."""


_OPT_OUT = ("; set collision.fuse = false in the job (or fuse=False) to mesh the solids as "
            "stored: containment tests are then wrong where they overlap")


def _fuse_solids(solids: list):
    """OpenCascade's boolean union of ``solids`` (one General-Fuse ``BRepAlgoAPI_Fuse``:
    serial, fuzzy ``_FUSE_FUZZY``, oriented bounding boxes for the interference filter;
    ``SimplifyResult`` is not called: its merged faces mesh with holes).

    Raises _FuseFailed (the reason) when it fails or gives a volume outside [largest
    solid, sum of the solids].
    """
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Fuse
    from OCP.collections import List_TopoDS_Shape

    args, tools = List_TopoDS_Shape(), List_TopoDS_Shape()
    args.Append(solids[0])
    for s in solids[1:]:
        tools.Append(s)
    op = BRepAlgoAPI_Fuse()
    op.SetArguments(args)
    op.SetTools(tools)
    op.SetRunParallel(False)
    # OBBs of the blades around a hub overlap far less than their AABBs: fewer face
    # pairs reach the exact intersection; the result is the same shape
    op.SetUseOBB(True)
    op.SetFuzzyValue(_FUSE_FUZZY)
    op.Build()
    if not op.IsDone():
        raise _FuseFailed(f"BRepAlgoAPI_Fuse of the {len(solids)} solids failed")
    vols = [abs(_volume(s)) for s in solids]
    out = op.Shape()
    v_out = abs(_volume(out)) if not out.IsNull() else float("nan")
    if out.IsNull() or not (0.999 * max(vols) <= v_out <= 1.001 * sum(vols)):
        raise _FuseFailed(f"BRepAlgoAPI_Fuse of the {len(solids)} solids gave volume {v_out:.6g} "
                          f"mm^3, outside [largest solid {max(vols):.6g}, sum {sum(vols):.6g}]")
    return out


def _mesh_union(solids: list, path, tol: float, angular_tol: float, reason: str):
    """Fallback of a failed OpenCascade fuse: each solid meshed on its own, the closed
    meshes united by manifold3d's exact mesh boolean (``Manifold.batch_boolean``,
    float64 vertices), so containment stays right.

    Raises StepFileError when a solid's mesh is not closed or the union fails or is not
    a closed mesh of a volume within [largest solid, sum of the solids] (then only
    ``fuse=False`` remains, with containment wrong where the solids overlap).
    """
    import trimesh
    meshes = [_mesh_shape(s, path, tol, angular_tol) for s in solids]
    open_ = [i for i, m in enumerate(meshes) if not m.is_watertight]
    if open_:
        raise StepFileError(f"{str(path)!r}: {reason}, and solid(s) {open_} do not mesh closed (tol "
                            f"{tol}), so their meshes cannot be united either{_OPT_OUT}")
    try:
        import manifold3d
    except ImportError:
        raise MissingDependencyError(f"{str(path)!r}: {reason}; uniting the solids' meshes instead needs "
                                     "manifold3d: install the 'step' extra: pip install "
                                     "'orient_opt[step]'") from None
    try:
        parts = [manifold3d.Manifold(manifold3d.Mesh64(
            vert_properties=np.ascontiguousarray(m.vertices, dtype=np.float64),
            tri_verts=np.ascontiguousarray(m.faces, dtype=np.uint64))) for m in meshes]
        union = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
        status = union.status()
        if status != manifold3d.Error.NoError:
            raise RuntimeError(str(status))
        out = union.simplify(_UNION_SIMPLIFY * tol).to_mesh64()
    except Exception as exc:  # noqa: BLE001 - any failure of the mesh boolean ends here
        raise StepFileError(f"{str(path)!r}: {reason}, and the mesh union failed too ({exc}){_OPT_OUT}") \
            from None
    mesh = trimesh.Trimesh(vertices=np.asarray(out.vert_properties, dtype=np.float64)[:, :3],
                           faces=np.asarray(out.tri_verts, dtype=np.int64), process=True)
    vols = [abs(m.volume) for m in meshes]
    if not (len(mesh.faces) and mesh.is_watertight
            and 0.999 * max(vols) <= abs(mesh.volume) <= 1.001 * sum(vols)):
        raise StepFileError(f"{str(path)!r}: {reason}, and the mesh union is not a closed solid of "
                            f"volume within [{max(vols):.6g}, {sum(vols):.6g}] mm^3{_OPT_OUT}")
    warnings.warn(f"{str(path)!r}: {reason}; the {len(meshes)} solids were meshed one by one and their "
                  f"meshes united (manifold3d) instead", RuntimeWarning, stacklevel=4)
    return mesh


def _read_step_mesh_uncached(path, tol: float, angular_tol: float, fuse: bool):
    _, shape = _load_shape(path)
    solids = _solids(shape) if fuse else []
    if len(solids) >= 2:
        solids = _drop_slivers(solids, path)
        if len(solids) == 1:
            shape = solids[0]
        else:
            try:
                shape = _fuse_solids(solids)
            except _FuseFailed as exc:
                return _mesh_union(solids, path, tol, angular_tol, str(exc))
    mesh = _mesh_shape(shape, path, tol, angular_tol)
    if fuse and not mesh.is_watertight:
        _, counts = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
        warnings.warn(f"the mesh of the fused {str(path)!r} (tol {tol}, angular_tol "
                      f"{angular_tol}) is not watertight ({int((counts != 2).sum())} edges "
                      f"not shared by exactly two triangles); containment tests may be "
                      f"wrong near them; try another tol", RuntimeWarning, stacklevel=3)
    return mesh


def _mesh_shape(shape, path, tol: float, angular_tol: float):
    """``BRepMesh_IncrementalMesh`` of a shape as one trimesh (REVERSED faces flipped)."""
    import trimesh
    from OCP.BRep import BRep_Tool
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    BRepMesh_IncrementalMesh(shape, tol, False, angular_tol, True)
    verts, tris = [], []
    offset = 0
    ex = TopExp_Explorer(shape, TopAbs_FACE)
    while ex.More():
        face = TopoDS.Face(ex.Current())
        ex.Next()
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is None:
            continue
        trsf = loc.Transformation()
        nn = tri.NbNodes()
        v = np.empty((nn, 3))
        for i in range(1, nn + 1):
            p = tri.Node(i).Transformed(trsf)
            v[i - 1] = (p.X(), p.Y(), p.Z())
        t = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)],
                     dtype=np.int64) - 1
        if face.Orientation() == TopAbs_REVERSED:
            t = t[:, ::-1]
        verts.append(v)
        tris.append(t + offset)
        offset += nn
    if not verts:
        raise StepFileError(f"{str(path)!r} produced no triangles")
    return trimesh.Trimesh(vertices=np.vstack(verts), faces=np.vstack(tris), process=True)
