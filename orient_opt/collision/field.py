"""A conservative distance-and-side field of the part, used to prune FCL queries.

FCL answers "does this body touch a triangle"; it cannot say on which side of a
closed mesh a body lies, and a Python loop of FCL calls pays per call.  This
module precomputes, once per job, a regular grid over the part that answers two
vectorised questions for any batch of points:

``lower_bound(points)``
    a value ``<=`` the true unsigned distance from each point to the part surface
    (never larger: it is safe to skip an FCL call when a covering sphere of radius
    ``rho`` around ``p`` satisfies ``lower_bound(p) > rho``);
``side(points)``
    +1 (outside the material), -1 (inside) or 0 (unknown: near the surface).

Construction (written here because no library offers a *conservative* bound):

1. Surface samples: the mesh vertices after :func:`.mesh.subdivide_to_size` to
   a maximum edge ``delta``.  Every surface point lies inside a triangle all of whose
   edges are ``<= delta``; that triangle lies in the ball of radius ``delta`` around
   each of its vertices, so ``d_surf(p) >= d_samples(p) - delta`` (triangle
   inequality).  ``d_samples`` comes from a ``scipy.spatial.cKDTree``.
2. Grid nodes ``x_g`` (spacing ``h``, padded two cells beyond the mesh AABB) store
   ``L_g = max(d_samples(x_g) - delta, 0)`` for nodes within four cells of a sample
   (k-d tree), and ``max(EDT_g - delta - h sqrt(3)/2, 0)`` elsewhere, where ``EDT_g``
   is the exact Euclidean distance transform (:mod:`._edt`, the bits of
   ``scipy.ndimage.distance_transform_edt``) to the nearest node that is the rounding of
   some sample (each surface point is within
   ``delta + h sqrt(3)/2`` of such a node).  For any point ``p`` with nearest node
   ``g``: ``d_surf(p) >= L_g - |p - x_g|`` (1-Lipschitz).  Points outside the grid use
   the distance to the mesh AABB (the mesh lies inside its AABB).
3. Side labels: nodes with ``L_g > h / 2`` are "far"; a grid edge between two far
   nodes cannot cross the surface (each point of the edge is within ``h/2`` of an
   end).  ``scipy.ndimage.label`` (6-connectivity) splits the far nodes into
   components of constant side; one representative per component is classified with
   the mesh's ``contains`` (trimesh's ray parity; the mesh must be watertight).  A point
   ``p`` inherits the side of its nearest node when ``L_g - |p - x_g| > 0`` (the ball
   around ``x_g`` holds no surface, so ``p`` and ``x_g`` are on the same side).

For a mesh that is not watertight "inside" is undefined; every labelled node is then
reported outside (+1) and containment is not detected (documented in
:class:`orient_opt.collision.CollisionChecker`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DistanceField", "build_field"]


@dataclass(frozen=True, eq=False)
class DistanceField:
    """Grid lower bound of the distance to the part and the side of the material.

    Attributes
    ----------
    origin : (3,) float
        Coordinates of node (0, 0, 0).
    h : float
        Grid spacing (mm).
    lower : (nx, ny, nz) float
        Lower bound of the unsigned distance to the surface at each node.
    side_grid : (nx, ny, nz) int8
        +1 outside, -1 inside, 0 unknown (node within ``h/2`` of the surface bound).
    aabb : (2, 3) float
        Axis-aligned bounds of the mesh.
    delta : float
        Sample spacing bound used in the lower bound.
    solid : bool
        True when side labels come from a watertight mesh.
    """

    origin: np.ndarray
    h: float
    lower: np.ndarray
    side_grid: np.ndarray
    aabb: np.ndarray
    delta: float
    solid: bool

    def _nearest(self, points: np.ndarray):
        shape = np.array(self.lower.shape)
        idx = np.rint((points - self.origin) / self.h).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < shape), axis=-1)
        idx = np.clip(idx, 0, shape - 1)
        node = self.origin + idx * self.h
        gap = np.linalg.norm(points - node, axis=-1)
        return idx, inside, gap

    def aabb_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the mesh AABB (0 inside it); ``(...)`` float."""
        d = np.maximum(self.aabb[0] - points, 0.0) + np.maximum(points - self.aabb[1], 0.0)
        return np.sqrt(np.sum(d * d, axis=-1))

    def lower_bound(self, points: np.ndarray) -> np.ndarray:
        """Lower bound of the unsigned distance from ``points (..., 3)`` to the surface.

        Returns
        -------
        (...) float
            ``max(L_g - |p - x_g|, d_AABB(p))`` inside the grid, ``d_AABB(p)`` outside.
        """
        points = np.asarray(points, dtype=np.float64)
        kern = _compiled()
        if kern is not None and points.ndim >= 1 and points.shape[-1] == 3:
            flat = np.ascontiguousarray(points.reshape(-1, 3))
            out = np.empty(len(flat))
            kern.grid_lower_bounds(self.origin, float(self.h), self.lower, self.aabb, flat, out)
            return out.reshape(points.shape[:-1])
        return self._lower_bound_numpy(points)

    def _lower_bound_numpy(self, points: np.ndarray) -> np.ndarray:
        idx, inside, gap = self._nearest(points)
        grid_lb = self.lower[idx[..., 0], idx[..., 1], idx[..., 2]] - gap
        grid_lb = np.where(inside, grid_lb, -np.inf)
        return np.maximum(grid_lb, self.aabb_distance(points))

    def side(self, points: np.ndarray) -> np.ndarray:
        """+1 outside the material, -1 inside, 0 unknown, for ``points (..., 3)``; int8."""
        points = np.asarray(points, dtype=np.float64)
        kern = _compiled()
        if kern is not None and points.ndim >= 1 and points.shape[-1] == 3:
            flat = np.ascontiguousarray(points.reshape(-1, 3))
            out = np.empty(len(flat), np.int8)
            kern.grid_sides(self.origin, float(self.h), self.lower, self.side_grid, self.aabb, flat, out)
            return out.reshape(points.shape[:-1])
        return self._side_numpy(points)

    def _side_numpy(self, points: np.ndarray) -> np.ndarray:
        idx, inside, gap = self._nearest(points)
        ix, iy, iz = idx[..., 0], idx[..., 1], idx[..., 2]
        known = inside & (self.lower[ix, iy, iz] - gap > 0.0)
        out = np.where(known, self.side_grid[ix, iy, iz], 0).astype(np.int8)
        out[self.aabb_distance(points) > 0.0] = 1
        return out


def _compiled():
    """:mod:`._spheres` (its compiled per-point bound, the same operations), or None
    without numba."""
    try:
        from . import _spheres
    except ImportError:
        return None
    return _spheres


_FIELD_KIND = "collision-field"
_SOURCE_DIGEST: list = []


def build_field(mesh, *, cell: float | None = None, max_nodes: int = 300_000,
                solid: bool | None = None) -> DistanceField:
    """Build a :class:`DistanceField` for ``mesh`` (a ``trimesh.Trimesh`` or a
    :class:`~orient_opt.collision.mesh.TriangleMesh`).

    The field is kept in the on-disk cache (:mod:`orient_opt.disk_cache`), keyed by the
    mesh's vertex and face arrays, the arguments, this module's code and the numpy,
    scipy and trimesh versions, so the next process building the same field reads it back.

    Parameters
    ----------
    mesh : trimesh.Trimesh or TriangleMesh
        Part (plus fixtures) surface.
    cell : float, optional
        Grid spacing in mm; default: the spacing that gives about ``max_nodes`` nodes.
    max_nodes : int
        Node budget when ``cell`` is not given.
    solid : bool, optional
        Classify sides with ray parity (needs a watertight mesh); default
        ``mesh.is_watertight``.
    """
    from .. import disk_cache
    key = None
    if disk_cache.enabled():
        key = _field_key(mesh, cell, max_nodes, solid)
        entry = disk_cache.load(_FIELD_KIND, key) if key is not None else None
        field = _field_from_entry(entry) if entry is not None else None
        if field is not None:
            return field
    field = _build_field(mesh, cell, max_nodes, solid)
    if key is not None:
        disk_cache.store(_FIELD_KIND, key, *_field_to_entry(field))
    return field


def _field_key(mesh, cell, max_nodes, solid) -> str | None:
    """The cache key of a field, or None when the arguments do not make one (the build
    then raises its own error)."""
    import hashlib
    from pathlib import Path

    from .. import disk_cache
    try:
        v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        settings = {"vertices": [list(v.shape), hashlib.sha256(memoryview(v).cast("B")).hexdigest()],
                    "faces": [list(f.shape), hashlib.sha256(memoryview(f).cast("B")).hexdigest()],
                    "cell": None if cell is None else float(cell), "max_nodes": int(max_nodes),
                    "solid": None if solid is None else bool(solid)}
        if not _SOURCE_DIGEST:
            here = Path(__file__)
            code = b"".join(here.with_name(f).read_bytes() for f in ("field.py", "mesh.py", "_edt.py"))
            _SOURCE_DIGEST.append(hashlib.sha256(code).hexdigest())
        settings["code"] = _SOURCE_DIGEST[0]
        settings["packages"] = disk_cache.package_versions("numpy", "scipy", "trimesh")
        return disk_cache.make_key(_FIELD_KIND, settings)
    except (TypeError, ValueError, AttributeError):
        return None


def _field_to_entry(field: DistanceField) -> tuple[dict, dict]:
    return ({"h": float(field.h), "delta": float(field.delta), "solid": bool(field.solid)},
            {"origin": field.origin, "lower": field.lower, "side_grid": field.side_grid, "aabb": field.aabb})


def _field_from_entry(entry) -> DistanceField | None:
    """The field of a cache entry, or None when it is not a valid one."""
    info, a = entry
    try:
        h, delta, solid = float(info["h"]), float(info["delta"]), info["solid"]
        lower, side = a["lower"], a["side_grid"]
        ok = (np.isfinite(h) and h > 0 and np.isfinite(delta) and delta >= 0 and isinstance(solid, bool)
              and a["origin"].dtype == np.float64 and a["origin"].shape == (3,)
              and a["aabb"].dtype == np.float64 and a["aabb"].shape == (2, 3)
              and lower.dtype == np.float64 and lower.ndim == 3 and side.dtype == np.int8
              and side.shape == lower.shape and np.isfinite(lower).all() and (lower >= 0).all())
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
    if not ok:
        return None
    return DistanceField(origin=a["origin"], h=h, lower=lower, side_grid=side, aabb=a["aabb"],
                         delta=delta, solid=solid)


def _distance_to_marked(marked: np.ndarray) -> np.ndarray:
    """Node distance to the nearest marked node: the compiled exact transform, else
    ``scipy.ndimage``'s (the same bits)."""
    try:
        from ._edt import distance_to_marked
    except ImportError:
        import scipy.ndimage as ndi
        return ndi.distance_transform_edt(~marked)
    return distance_to_marked(marked)


def _build_field(mesh, cell, max_nodes, solid) -> DistanceField:
    from scipy.spatial import cKDTree

    from .mesh import subdivide_to_size

    aabb = np.asarray(mesh.bounds, dtype=np.float64)
    ext = np.maximum(aabb[1] - aabb[0], 1e-9)
    if cell is None:
        # smallest h (growing geometrically from a lower estimate) whose padded grid
        # fits the node budget; robust to flat meshes (one extent ~ 0)
        h = max(float(np.cbrt(np.prod(ext) / max_nodes)), float(ext.max()) / 2000.0)
        for _ in range(400):
            if np.prod(np.ceil(ext / h) + 5) <= max_nodes:
                break
            h *= 1.05
    else:
        h = float(cell)
        if not np.isfinite(h) or h <= 0:
            raise ValueError(f"cell must be > 0; received {cell}")
    origin = aabb[0] - 2.0 * h
    shape = (np.ceil((aabb[1] + 2.0 * h - origin) / h).astype(int) + 1)

    delta = h
    v, f = subdivide_to_size(mesh.vertices, mesh.faces, max_edge=delta, max_iter=20)
    edges = v[f[:, [1, 2, 0]]] - v[f]
    delta = float(np.sqrt((edges ** 2).sum(-1)).max()) if len(f) else 0.0
    tree = cKDTree(v)

    axes = [origin[k] + h * np.arange(shape[k]) for k in range(3)]
    # far nodes: Euclidean distance transform to the nodes nearest to a sample
    # (|surface point - its marked node| <= delta + h sqrt(3)/2); near nodes
    # (within 4 cells): exact k-d tree distance to the samples minus delta.
    marked = np.zeros(tuple(shape), dtype=bool)
    mi = np.clip(np.rint((v - origin) / h).astype(np.int64), 0, shape - 1)
    marked[mi[:, 0], mi[:, 1], mi[:, 2]] = True
    edt = _distance_to_marked(marked) * h
    lower = np.maximum(edt - (delta + 0.5 * np.sqrt(3.0) * h), 0.0)
    near = np.flatnonzero(edt.ravel() <= 4.0 * h)
    ii = np.stack(np.unravel_index(near, tuple(shape)), axis=1)
    d, _ = tree.query(origin + ii * h, distance_upper_bound=6.0 * h, workers=1)
    lower.ravel()[near] = np.maximum(lower.ravel()[near], np.where(np.isfinite(d), d - delta, 0.0))

    far = lower > 0.5 * h
    solid = bool(mesh.is_watertight) if solid is None else bool(solid)
    if not solid:               # no inside: every far node is outside, whatever its component
        return DistanceField(origin=origin, h=h, lower=lower, side_grid=far.astype(np.int8), aabb=aabb,
                             delta=delta, solid=solid)
    import scipy.ndimage as ndi
    labels, nlab = ndi.label(far)
    side_grid = np.zeros(tuple(shape), dtype=np.int8)
    if nlab:
        # one representative node per component: the first one in C order
        flat = labels.ravel()
        order = np.argsort(flat, kind="stable")
        sorted_lab = flat[order]
        first = order[np.searchsorted(sorted_lab, np.arange(1, nlab + 1))]
        lab_side = np.ones(nlab + 1, dtype=np.int8)
        reps = origin + np.stack(np.unravel_index(first, tuple(shape)), axis=1) * h
        inside = np.asarray(mesh.contains(reps), dtype=bool)
        lab_side[1:] = np.where(inside, -1, 1)
        lab_side[0] = 0
        side_grid = lab_side[labels]
    return DistanceField(origin=origin, h=h, lower=lower, side_grid=side_grid, aabb=aabb,
                         delta=delta, solid=solid)
