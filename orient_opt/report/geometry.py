"""Meshes for the report's 3-D views: the part (decimated), crops around a pose, the
tool assembly as a surface of revolution, and the nearest points of a tool body and
the part.

Pure functions on arrays and :class:`trimesh.Trimesh`; everything in the frame of the
part mesh handed in (the planner's workpiece/table frame).
"""

from __future__ import annotations

import numpy as np

__all__ = ["decimate", "crop", "tool_meshes", "axis_frame", "place", "nearest_points", "contacts"]


def decimate(mesh, max_faces: int):
    """The part mesh reduced to at most ``max_faces`` triangles.

    Quadric-error decimation (``trimesh.Trimesh.simplify_quadric_decimation``, the
    ``fast-simplification`` library): the surface keeps its shape and extent, unlike a
    subset of triangles.  A mesh already within the budget is returned unchanged.

    Parameters
    ----------
    mesh : trimesh.Trimesh or TriangleMesh
    max_faces : int

    Returns
    -------
    trimesh.Trimesh or TriangleMesh
        ``mesh`` itself when within the budget.
    """
    if len(mesh.faces) <= max_faces:
        return mesh
    from ..collision.mesh import as_trimesh
    out = as_trimesh(mesh).simplify_quadric_decimation(face_count=int(max_faces))
    if len(out.faces) > max_faces:      # the library may stop a little above the target
        out = out.simplify_quadric_decimation(face_count=int(max_faces * 0.95))
    return out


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


def tool_meshes(tool, sections: int = 32) -> list:
    """The tool assembly's components as triangle meshes in the tool frame.

    Revolved (r, z) outlines (``trimesh.creation.revolve``) for cylinders, cones, ball
    and bull-nose ends; a ``mesh`` holder is loaded as it is.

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
    import trimesh

    comps = tool.components() if hasattr(tool, "components") else list(tool)
    out = []
    for c in comps:
        if c.kind == "mesh":
            m = trimesh.load(c.mesh, force="mesh")
            out.append((c.name, np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)))
            continue
        m = trimesh.creation.revolve(_profile(c), sections=sections)
        m.merge_vertices()
        out.append((c.name, np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)))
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
