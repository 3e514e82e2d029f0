"""Meshes for the report's 3-D views: the part (decimated), crops around a pose, the
tool assembly as a surface of revolution, and the nearest points of a tool body and
the part.

Pure functions on arrays (and meshes with ``vertices``/``faces``); everything in the frame of the
part mesh handed in (the planner's workpiece/table frame).
"""

from __future__ import annotations

import numpy as np

__all__ = ["merge_vertices", "revolve", "decimate", "crop", "tool_meshes", "axis_frame", "place", "nearest_points", "contacts"]


def merge_vertices(vertices: np.ndarray, faces: np.ndarray, digits: int = 8):
    """Vertices equal to ``digits`` decimals merged, unreferenced ones dropped.

    The merge ``trimesh.Trimesh(vertices, faces)`` does on construction (positions
    scaled by ``10**digits`` and rounded, the first occurrence of each kept, in order of
    first occurrence among the referenced vertices), written on the arrays so the
    report does not import trimesh for it; the report's bytes depend on this order.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int

    Returns
    -------
    vertices (V', 3) float64, faces (F, 3) int64
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(v) == 0:
        return v, f
    referenced = np.zeros(len(v), dtype=bool)
    if len(f):
        referenced[f] = True
    else:
        referenced[:] = True
    keys = (v * (10 ** digits)).round().astype(np.int64)[referenced]
    rows = np.ascontiguousarray(keys).view(np.dtype((np.void, keys.itemsize * 3))).reshape(-1)
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    order = first.argsort()
    inverse_all = np.zeros(len(v), dtype=np.int64)
    inverse_all[referenced] = order.argsort()[inverse.reshape(-1)]
    keep = np.nonzero(referenced)[0][first[order]]
    return v[keep], inverse_all[f.reshape(-1)].reshape(-1, 3)


def _simplify(vertices: np.ndarray, faces: np.ndarray, face_count: int):
    """``fast_simplification.simplify`` to ``face_count`` faces, vertices merged after
    (what ``trimesh.Trimesh.simplify_quadric_decimation`` returns)."""
    from fast_simplification import simplify

    v, f = simplify(points=np.asarray(vertices, dtype=np.float64),
                    triangles=np.asarray(faces, dtype=np.int64), target_count=int(face_count))
    return merge_vertices(v, f)


def decimate(mesh, max_faces: int):
    """The part mesh reduced to at most ``max_faces`` triangles.

    Quadric-error decimation (the ``fast-simplification`` library, as
    ``trimesh.Trimesh.simplify_quadric_decimation`` calls it): the surface keeps its
    shape and extent, unlike a subset of triangles.  A mesh already within the budget
    is returned unchanged.

    Parameters
    ----------
    mesh : trimesh.Trimesh or TriangleMesh
    max_faces : int

    Returns
    -------
    TriangleMesh
        or ``mesh`` itself when within the budget.
    """
    if len(mesh.faces) <= max_faces:
        return mesh
    from ..collision.mesh import TriangleMesh

    v, f = _simplify(mesh.vertices, mesh.faces, max_faces)
    if len(f) > max_faces:      # the library may stop a little above the target
        v, f = _simplify(v, f, int(max_faces * 0.95))
    return TriangleMesh(vertices=v, faces=f)


def crop(vertices: np.ndarray, faces: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Triangles with at least one vertex inside the box ``[lo, hi]``, re-indexed.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    lo, hi : (3,) float

    Returns
    -------
    vertices (V', 3), faces (F', 3)
        The 3-D view clips at the box (its axis ranges), so partial triangles at the
        border look cut clean.
    """
    v = np.asarray(vertices)
    f = np.asarray(faces)
    inside = np.all((v >= lo) & (v <= hi), axis=1)
    keep = inside[f].any(axis=1)
    f = f[keep]
    used, inv = np.unique(f, return_inverse=True)
    return v[used], inv.reshape(-1, 3)


def _profile(c, n_arc: int = 9) -> np.ndarray:
    """``(m, 2)`` (r, z) outline of a revolved component, bottom to top, closed on the axis."""
    z0, z1, r0, r1 = float(c.z0), float(c.z1), float(c.r0), float(c.r1)
    if c.kind == "sphere-cylinder":
        t = np.linspace(-np.pi / 2, 0.0, n_arc)
        pts = np.c_[r0 * np.cos(t), z0 + r0 + r0 * np.sin(t)]
        pts[0, 0] = 0.0
        return np.vstack([pts, [r1, z1], [0.0, z1]])
    rc = min(float(getattr(c, "corner_radius", 0.0) or 0.0), r0)
    if c.name == "cutter" and rc > 0:       # bull nose: torus corner inside the cylinder
        t = np.linspace(-np.pi / 2, 0.0, n_arc)
        arc = np.c_[r0 - rc + rc * np.cos(t), z0 + rc + rc * np.sin(t)]
        return np.vstack([[0.0, z0], arc, [r1, z1], [0.0, z1]])
    return np.array([[0.0, z0], [r0, z0], [r1, z1], [0.0, z1]])


def revolve(profile: np.ndarray, sections: int = 32):
    """A closed (r, z) ``profile (m, 2)`` revolved a full turn about +Z.

    ``sections`` slices of ``2 (m - 1)`` triangles each, zero-area ones (on the axis)
    dropped, vertices merged: the mesh ``trimesh.creation.revolve`` builds, on the
    arrays so the report does not import trimesh for it.

    Returns
    -------
    vertices (V, 3) float64, faces (F, 3) int64
    """
    line = np.asarray(profile, dtype=np.float64)
    theta = np.linspace(0, np.pi * 2.0, sections + 1)
    points = np.column_stack((np.cos(theta), np.sin(theta)))
    per = len(line)
    vertices = np.column_stack((np.tile(points, (1, per)).reshape((-1, 2))
                                * np.tile(line[:, 0], len(points)).reshape((-1, 1)),
                                np.tile(line[:, 1], len(points))))[:-per]
    single = np.tile(np.array([0, per, 1, 1, per, per + 1]), per - 1).reshape((-1, 3))
    single += np.tile(np.arange(per - 1), (2, 1)).T.reshape((-1, 1))
    tri = vertices[single]
    edges = tri[:, 1:, :] - tri[:, :2, :]
    area = np.sqrt((np.cross(edges[:, 0], edges[:, 1]) ** 2).sum(axis=1)) / 2.0
    single = single[area > 1e-8]
    offset = np.tile(np.arange(sections) * per, (len(single), 1)).T.reshape((-1, 1))
    faces = (np.tile(single.ravel(), sections).reshape((-1, 3)) + offset) % len(vertices)
    return merge_vertices(vertices, faces)


def tool_meshes(tool, sections: int = 32) -> list:
    """The tool assembly's components as triangle meshes in the tool frame.

    Revolved (r, z) outlines (:func:`revolve`) for cylinders, cones, ball and
    bull-nose ends; a ``mesh`` holder is loaded as it is (trimesh's loaders).

    Parameters
    ----------
    tool : ToolAssembly or sequence of Component
    sections : int
        Segments around the axis.

    Returns
    -------
    list of (name, vertices (V, 3), faces (F, 3))
        Tip at the origin, +Z toward the spindle.
    """
    comps = tool.components() if hasattr(tool, "components") else list(tool)
    out = []
    for c in comps:
        if c.kind == "mesh":
            import trimesh
            m = trimesh.load(c.mesh, force="mesh")
            out.append((c.name, np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)))
            continue
        v, f = revolve(_profile(c), sections=sections)
        out.append((c.name, v, f))
    return out


def axis_frame(axis: np.ndarray) -> np.ndarray:
    """``(3, 3)`` rotation whose third column is the unit ``axis``.

    The first column is ``normalize(axis x ref)`` with ``ref = x`` unless the axis is
    within ~25 deg of x (then ``y``); the report's JavaScript builds the same frame.
    """
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(a, ref)
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(a, u), a])


def place(vertices: np.ndarray, tip: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Tool-frame ``vertices (V, 3)`` placed with the tip at ``tip`` along ``axis``."""
    return np.asarray(vertices) @ axis_frame(axis).T + np.asarray(tip, float)


def _fcl_object(v, f):
    import fcl

    m = fcl.BVHModel()
    m.beginModel(len(v), len(f))
    m.addSubModel(np.ascontiguousarray(v, np.float64), np.ascontiguousarray(f, np.int64))
    m.endModel()
    return fcl.CollisionObject(m, fcl.Transform())


def nearest_points(part_vertices, part_faces, body_vertices, body_faces):
    """Closest pair between a placed tool body and the part (``fcl.distance`` with
    nearest points, triangle against triangle).

    Parameters
    ----------
    part_vertices, part_faces : arrays
        The part, or a crop of it around the body.
    body_vertices, body_faces : arrays
        The body's triangles placed in the part's frame.

    Returns
    -------
    (on_body (3,), on_part (3,), distance) or None when the meshes touch or either is
    empty.  The clearance the report states is the collision checker's; this pair
    only places the gap in the picture.
    """
    import fcl

    if len(part_faces) == 0 or len(body_faces) == 0:
        return None

    req = fcl.DistanceRequest(enable_nearest_points=True)
    res = fcl.DistanceResult()
    d = fcl.distance(_fcl_object(body_vertices, body_faces), _fcl_object(part_vertices, part_faces),
                     req, res)
    if not d > 0:
        return None
    return np.asarray(res.nearest_points[0], float), np.asarray(res.nearest_points[1], float), float(d)


def contacts(part_vertices, part_faces, body_vertices, body_faces, max_contacts: int = 16):
    """Points where a placed tool body's surface crosses the part (``fcl.collide``).

    Returns
    -------
    (k, 3) float, or None when they do not touch (or either mesh is empty).
    """
    import fcl

    if len(part_faces) == 0 or len(body_faces) == 0:
        return None
    req = fcl.CollisionRequest(num_max_contacts=max_contacts, enable_contact=True)
    res = fcl.CollisionResult()
    if not fcl.collide(_fcl_object(body_vertices, body_faces), _fcl_object(part_vertices, part_faces),
                       req, res):
        return None
    pts = np.array([c.pos for c in res.contacts], float)
    return pts if len(pts) else None
