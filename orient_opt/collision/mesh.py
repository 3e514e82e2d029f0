"""Triangle meshes as plain arrays: what the planner's collision path reads of a part.

A surface job's part is its own tessellation (:func:`orient_opt.nurbs.mesh.tessellate`);
planning it needs the vertex and face arrays, the bounds, whether the mesh is closed, a
placement on the table and (for the distance field) a subdivision to a maximum edge.
:class:`TriangleMesh` holds exactly that, so planning such a job does not import
trimesh, whose package import alone pulls in networkx, shapely, scipy.optimize and
scipy.spatial before any work.  Everything else (ray containment on a closed mesh,
closest points, decimation for the report, export) converts to a ``trimesh.Trimesh``
with :meth:`TriangleMesh.to_trimesh`.  Mesh files and STEP parts stay trimesh meshes;
every consumer accepts either (:func:`is_mesh`, :func:`as_trimesh`).

The operations here give the same arrays as trimesh's for the same input (tests
compare them): ``bounds`` of the referenced vertices, ``is_watertight`` (every edge
shared by exactly two faces), :meth:`TriangleMesh.transformed` (``apply_transform``'s
arithmetic) and :func:`subdivide_to_size` (``trimesh.remesh.subdivide_to_size``'s
splits, vertex and face order).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TriangleMesh", "is_mesh", "as_trimesh", "subdivide_to_size", "edges_watertight"]


@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """A triangle mesh: vertex and face arrays, optional vertex normals and metadata.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
        Vertex indices, counter-clockwise seen from the outside.
    vertex_normals : (V, 3) float64 or None
        Unit normals given with the mesh (not computed from the faces).
    metadata : dict
        Free data travelling with the mesh (a tessellation's ``uv``, ``chord_error``, ``tol``).
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        f = np.ascontiguousarray(self.faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"vertices must have shape (V, 3); received {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"faces must have shape (F, 3); received {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"faces must index the {len(v)} vertices; received indices "
                             f"{int(f.min())}..{int(f.max())}")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        if self.vertex_normals is not None:
            n = np.ascontiguousarray(self.vertex_normals, dtype=np.float64)
            if n.shape != v.shape:
                raise ValueError(f"vertex_normals must have the vertices' shape {v.shape}; "
                                 f"received {n.shape}")
            object.__setattr__(self, "vertex_normals", n)

    @functools.cached_property
    def bounds(self) -> np.ndarray | None:
        """``(2, 3)`` min and max corner of the vertices the faces use (None without any)."""
        used = np.zeros(len(self.vertices), dtype=bool)
        used[self.faces] = True
        v = self.vertices[used]
        if not len(v):
            return None
        return np.array([v.min(axis=0), v.max(axis=0)])

    @functools.cached_property
    def is_watertight(self) -> bool:
        """True when every edge is shared by exactly two faces."""
        return len(self.faces) > 0 and edges_watertight(self.faces)

    def transformed(self, matrix: np.ndarray) -> "TriangleMesh":
        """A new mesh moved by the homogeneous ``(4, 4)`` ``matrix``.

        The arithmetic of ``trimesh.Trimesh.apply_transform``: the identity returns
        the mesh itself; points are ``(matrix @ [v, 1]^T)^T``; normals go through
        the adjugate of the linear part and are normalised; a reflection reverses
        every face.
        """
        m = np.asarray(matrix, dtype=np.float64, order="C")
        if m.shape != (4, 4):
            raise ValueError(f"matrix must be (4, 4); received {m.shape}")
        if float(np.ptp(m - np.eye(4))) < 1e-8:
            return self
        v = self.vertices
        if len(v) and np.abs(m - np.eye(4)).max() >= 1e-8:
            v = np.dot(m, np.column_stack((v, np.ones(len(v)))).T).T[:, :3]
        v = np.ascontiguousarray(v)
        rotates = float(np.ptp(m[:3, :3] - np.eye(3))) >= 1e-6
        flip = rotates and bool(np.linalg.det(m[:3, :3]) < 0.0)
        normals, faces = self.vertex_normals, self.faces
        if rotates and normals is not None:
            lin = m[:3, :3]
            adj = np.cross(lin.T[[1, 2, 0]], lin.T[[2, 0, 1]])
            normals = _unitize(np.dot(normals, -adj if flip else adj))
        if flip:
            faces = np.ascontiguousarray(np.fliplr(faces))
        return TriangleMesh(v, faces, normals, dict(self.metadata))

    def __reduce__(self):
        # the arrays only (not the cached bounds or trimesh copy)
        return (_triangle_mesh, (self.vertices, self.faces, self.vertex_normals, self.metadata))

    def copy(self) -> "TriangleMesh":
        """An equal mesh with its own arrays."""
        return TriangleMesh(self.vertices.copy(), self.faces.copy(),
                            None if self.vertex_normals is None else self.vertex_normals.copy(),
                            dict(self.metadata))

    def to_trimesh(self):
        """The same mesh as a ``trimesh.Trimesh`` (``process=False``: arrays kept as they
        are), made once per mesh."""
        return _trimesh_of(self)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Ray-parity containment of ``points (n, 3)`` (trimesh's; the mesh must be closed)."""
        return self.to_trimesh().contains(points)

    def export(self, path, **kwargs):
        """Write the mesh to a file (trimesh's exporters: STL, OBJ, PLY, ...)."""
        return self.to_trimesh().export(path, **kwargs)


def _triangle_mesh(vertices, faces, vertex_normals, metadata) -> TriangleMesh:
    """Unpickling: the mesh of its arrays."""
    return TriangleMesh(vertices, faces, vertex_normals, metadata)


def _trimesh_of(mesh: TriangleMesh):
    cached = mesh.__dict__.get("_trimesh")
    if cached is None:
        import trimesh
        kw = {} if mesh.vertex_normals is None else {"vertex_normals": mesh.vertex_normals}
        cached = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=False, **kw)
        cached.metadata.update(mesh.metadata)
        mesh.__dict__["_trimesh"] = cached
    return cached


def _unitize(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` scaled to unit length (trimesh's ``util.unitize`` arithmetic); zero
    rows stay zero."""
    norm = np.sqrt(np.dot(v * v, [1.0] * v.shape[1]))
    ok = norm > 0.0
    norm[ok] **= -1
    return v * norm.reshape((-1, 1))


def is_mesh(obj) -> bool:
    """True for a :class:`TriangleMesh` or a ``trimesh.Trimesh`` (trimesh is not imported
    to answer for a :class:`TriangleMesh`)."""
    if isinstance(obj, TriangleMesh):
        return True
    import sys
    tm = sys.modules.get("trimesh")
    return tm is not None and isinstance(obj, tm.Trimesh)


def as_trimesh(mesh):
    """``mesh`` as a ``trimesh.Trimesh`` (itself when it is one)."""
    return mesh.to_trimesh() if isinstance(mesh, TriangleMesh) else mesh


def _sorted_edges(faces: np.ndarray) -> np.ndarray:
    """``(3F, 2)`` edges ``(v0 v1, v1 v2, v2 v0)`` of every face, each row sorted."""
    return np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)


def _unique_edges(edges: np.ndarray, n_vertices: int):
    """``(first, inverse)`` of the distinct sorted edges, ordered by (second, first)
    vertex index -- the order trimesh's row hashing gives."""
    key = edges[:, 1] * np.int64(max(n_vertices, 1)) + edges[:, 0]
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def edges_watertight(faces: np.ndarray) -> bool:
    """True when every edge of ``faces (F, 3)`` is shared by exactly two faces."""
    edges = _sorted_edges(np.asarray(faces, dtype=np.int64))
    n = int(edges.max()) + 1 if len(edges) else 1
    _, counts = np.unique(edges[:, 1] * np.int64(n) + edges[:, 0], return_counts=True)
    return bool((counts == 2).all())


def subdivide_to_size(vertices: np.ndarray, faces: np.ndarray, max_edge: float,
                      max_iter: int = 10):
    """Split triangles until no edge is longer than ``max_edge``.

    Each round bisects every edge longer than ``max_edge`` at one midpoint shared by
    the faces on both sides (no cracks): a face with one long edge becomes two
    triangles fanned from the midpoint to the opposite vertex, one with two long edges
    a corner triangle and the remaining quad cut along its shorter diagonal, one with
    three the regular four.  These are the splits of
    ``trimesh.remesh.subdivide_to_size``, in the same vertex and face order (tested
    equal), written here so the distance field of a surface job needs no trimesh.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    max_edge : float
    max_iter : int
        Rounds allowed; a ``ValueError`` when edges are still too long after them.

    Returns
    -------
    vertices : (V', 3) float64
        The input vertices first, then the midpoints in the order they were made.
    faces : (F', 3) int64
    """
    v = np.array(vertices, dtype=np.float64, copy=True)
    f = np.array(faces, dtype=np.int64, copy=True)
    for it in range(max_iter + 1):
        edges = _sorted_edges(f)
        first, inverse = _unique_edges(edges, len(v))
        uniq = edges[first]
        length = ((v[uniq[:, 0], :3] - v[uniq[:, 1], :3]) ** 2).sum(axis=1) ** 0.5
        long_ = length > max_edge
        if not long_.any():
            break
        if it >= max_iter:
            raise ValueError("max_iter exceeded!")
        mid = np.full(len(first), -1, dtype=np.int64)
        mid[long_] = np.arange(int(long_.sum())) + len(v)
        v = np.vstack((v, v[uniq[long_]].mean(axis=1)))
        fm = mid[inverse].reshape(-1, 3)          # midpoint of edges (01, 12, 20), -1 if kept
        split = fm >= 0
        count = split.sum(axis=1)

        keep = f[count == 0]

        one = count == 1                          # rotate the split edge to (a, b)
        j = np.argmax(split[one], axis=1)
        r = np.arange(len(j))
        g, gm = f[one], fm[one]
        a, b, c = g[r, j], g[r, (j + 1) % 3], g[r, (j + 2) % 3]
        p = gm[r, j]
        ones = np.column_stack((a, p, c, p, b, c)).reshape(-1, 3)

        two = count == 2                          # rotate the kept edge to (c, a)
        j = (np.argmin(split[two], axis=1) + 1) % 3
        r = np.arange(len(j))
        g, gm = f[two], fm[two]
        a, b, c = g[r, j], g[r, (j + 1) % 3], g[r, (j + 2) % 3]
        p, q = gm[r, j], gm[r, (j + 1) % 3]
        short_aq = (((v[a, :3] - v[q, :3]) ** 2).sum(axis=1)
                    <= ((v[p, :3] - v[c, :3]) ** 2).sum(axis=1))[:, None]
        twos = np.vstack((np.column_stack((p, b, q)),
                          np.where(short_aq, np.column_stack((a, p, q)), np.column_stack((a, p, c))),
                          np.where(short_aq, np.column_stack((a, q, c)), np.column_stack((p, q, c)))))

        g, gm = f[count == 3], fm[count == 3]
        v0, v1, v2 = g.T
        m0, m1, m2 = gm.T
        threes = np.column_stack((v0, m0, m2, m0, v1, m1, m2, m1, v2, m0, m1, m2)).reshape(-1, 3)

        f = np.vstack((keep, ones, twos, threes)).astype(np.int64)
    return v, f
