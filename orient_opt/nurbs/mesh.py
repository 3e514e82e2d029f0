"""Tessellation of a :class:`NurbsSurface` within a chord tolerance.

trimesh stores and processes meshes but has no NURBS tessellator, so the grid
choice is written here (:func:`tessellate` gives plain arrays, :func:`to_mesh` a
``trimesh.Trimesh``):

1. Per knot span, bound the second derivatives ``|Suu|``, ``|Svv|``, ``|Suv|`` by
   sampling them (``grid(..., order=2)``) and pick a segment count so that the
   bilinear chord error estimate ``(Muu hu^2 + 2 Muv hu hv + Mvv hv^2) / 8`` stays
   below the tolerance (knots are always grid lines).
2. Verify: evaluate the surface at every triangle's edge midpoints and centroid
   and measure the distance to the flat triangle; spans whose cells exceed the
   tolerance are subdivided further, until the measured error is within ``tol``;
   a too-fine first grid is coarsened once by the measured error (and re-verified).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, ToleranceError

__all__ = ["to_mesh", "tessellate", "tessellation_grid", "chord_errors"]


def _spans(knots: np.ndarray, lo: float, hi: float) -> np.ndarray:
    k = np.unique(knots)
    return np.concatenate([[lo], k[(k > lo) & (k < hi)], [hi]])


def _subdivide(breaks: np.ndarray, counts: np.ndarray) -> np.ndarray:
    parts = [np.linspace(a, b, int(c) + 1)[:-1] for a, b, c in zip(breaks[:-1], breaks[1:], counts)]
    return np.concatenate(parts + [breaks[-1:]])


def _second_derivative_bounds(surface, bu: np.ndarray, bv: np.ndarray, samples: int = 5):
    """Sampled maxima of |Suu| per u-span, |Svv| per v-span and |Suv| overall."""
    t = np.linspace(0.0, 1.0, samples)
    us = (bu[:-1, None] + (bu[1:] - bu[:-1])[:, None] * t[None, :]).ravel()
    vs = (bv[:-1, None] + (bv[1:] - bv[:-1])[:, None] * t[None, :]).ravel()
    d = surface.grid(us, vs, order=2)  # (mu, mv, 3, 3, 3)
    suu = np.linalg.norm(d[:, :, 2, 0], axis=-1).reshape(len(bu) - 1, samples, -1)
    svv = np.linalg.norm(d[:, :, 0, 2], axis=-1).reshape(-1, len(bv) - 1, samples)
    suv = np.linalg.norm(d[:, :, 1, 1], axis=-1)
    return suu.max(axis=(1, 2)), svv.max(axis=(0, 2)), float(suv.max())


def chord_errors(surface, us: np.ndarray, vs: np.ndarray, pts: np.ndarray | None = None):
    """Measured deviation of each grid cell's two triangles from the surface.

    Parameters
    ----------
    surface : NurbsSurface
    us : (m,) float, vs : (n,) float
        Grid lines (increasing).
    pts : (m, n, 3) float, optional
        ``surface.grid(us, vs)`` if already computed.

    Returns
    -------
    err : (m - 1, n - 1) float
        Maximum distance (mm) between surface and mesh over the cell's edge
        midpoints and triangle centroids.
    """
    if pts is None:
        pts = surface.grid(us, vs)
    um = 0.5 * (us[:-1] + us[1:])
    vm = 0.5 * (vs[:-1] + vs[1:])
    e_u = np.linalg.norm(surface.grid(um, vs) - 0.5 * (pts[:-1] + pts[1:]), axis=-1)  # (m-1, n)
    e_v = np.linalg.norm(surface.grid(us, vm) - 0.5 * (pts[:, :-1] + pts[:, 1:]), axis=-1)
    e_d = np.linalg.norm(surface.grid(um, vm) - 0.5 * (pts[:-1, :-1] + pts[1:, 1:]), axis=-1)
    a, b, c, d = pts[:-1, :-1], pts[1:, :-1], pts[1:, 1:], pts[:-1, 1:]
    u0, u1 = us[:-1, None], us[1:, None]  # cell corners, broadcast over (m-1, n-1)
    v0, v1 = vs[None, :-1], vs[None, 1:]
    # triangle (a, b, c): uv centroid ((u0 + 2 u1)/3, (2 v0 + v1)/3); triangle (a, c, d)
    c1 = surface.grid(((u0 + 2 * u1) / 3).ravel(), ((2 * v0 + v1) / 3).ravel())
    c2 = surface.grid(((2 * u0 + u1) / 3).ravel(), ((v0 + 2 * v1) / 3).ravel())
    e_c1 = np.linalg.norm(c1 - (a + b + c) / 3, axis=-1)
    e_c2 = np.linalg.norm(c2 - (a + c + d) / 3, axis=-1)
    err = np.maximum.reduce([e_u[:, :-1], e_u[:, 1:], e_v[:-1], e_v[1:], e_d, e_c1, e_c2])
    return err


def tessellation_grid(surface, tol: float, max_vertices: int = 4_000_000, max_iter: int = 8):
    """Grid lines ``(us, vs)`` whose triangulation is within ``tol`` of the surface.

    Returns
    -------
    us : (m,) float
    vs : (n,) float
    err : float
        The largest measured deviation (<= tol unless ``max_iter`` ran out).
    """
    (u0, u1), (v0, v1) = surface.domain
    bu = _spans(surface.knots_u, u0, u1)
    bv = _spans(surface.knots_v, v0, v1)
    muu, mvv, muv = _second_derivative_bounds(surface, bu, bv)
    hu = np.diff(bu)
    hv = np.diff(bv)
    # budget tol/2 to the pure terms, the rest to the mixed term (with a 1.2 safety factor)
    nu_ = np.maximum(1, np.ceil(hu * np.sqrt(1.2 * muu / (8 * tol / 2.5))))
    nv_ = np.maximum(1, np.ceil(hv * np.sqrt(1.2 * mvv / (8 * tol / 2.5))))
    if surface.degree_u == 1:
        nu_[:] = 1 if muv == 0 else nu_
    if surface.degree_v == 1:
        nv_[:] = 1 if muv == 0 else nv_
    if muv > 0:  # mixed term: Muv hu hv / 4 <= tol / 2.5 (assume the finer side)
        cu = hu / nu_
        cv = hv / nv_
        lim = 4 * tol / 2.5 / (1.2 * muv)
        worst = cu.max() * cv.max()
        if worst > lim:
            f = np.sqrt(worst / lim)
            nu_ = np.ceil(nu_ * f)
            nv_ = np.ceil(nv_ * f)
    err = np.inf
    for _ in range(max_iter):
        if (nu_.sum() + 1) * (nv_.sum() + 1) > max_vertices:
            raise ToleranceError(
                f"tol = {tol} mm needs more than max_vertices = {max_vertices} mesh vertices; "
                f"use a larger tolerance or raise max_vertices")
        us = _subdivide(bu, nu_)
        vs = _subdivide(bv, nv_)
        cell = chord_errors(surface, us, vs)
        err = float(cell.max())
        if err <= tol:
            # the bound is pessimistic: try one coarser grid scaled by the measured error
            if err < 0.6 * tol and (nu_.max() > 1 or nv_.max() > 1):
                f = np.sqrt(max(err, 1e-300) / tol) * 1.1
                cu = np.maximum(1, np.ceil(nu_ * f))
                cv = np.maximum(1, np.ceil(nv_ * f))
                us2, vs2 = _subdivide(bu, cu), _subdivide(bv, cv)
                err2 = float(chord_errors(surface, us2, vs2).max())
                if err2 <= tol:
                    return us2, vs2, err2
            return us, vs, err
        # map cells back to spans and refine the spans that fail
        iu = np.searchsorted(bu, us[:-1], side="right") - 1
        iv = np.searchsorted(bv, vs[:-1], side="right") - 1
        ratio_u = np.zeros(len(bu) - 1)
        ratio_v = np.zeros(len(bv) - 1)
        np.maximum.at(ratio_u, iu, cell.max(axis=1) / tol)
        np.maximum.at(ratio_v, iv, cell.max(axis=0) / tol)
        fu = np.where(ratio_u > 1, np.sqrt(ratio_u) * 1.1, 1.0)
        fv = np.where(ratio_v > 1, np.sqrt(ratio_v) * 1.1, 1.0)
        nu_ = np.ceil(nu_ * fu)
        nv_ = np.ceil(nv_ * fv)
    return us, vs, err


def to_mesh(surface, tol: float, max_vertices: int = 4_000_000, normals: bool = True):
    """Triangulate ``surface`` so that no measured deviation exceeds ``tol`` (mm).

    Parameters
    ----------
    surface : NurbsSurface
    tol : float > 0
        Chord tolerance (mm).
    max_vertices : int
        Safety limit; a :class:`~orient_opt.errors.ToleranceError` if exceeded.
    normals : bool
        Attach the exact surface normals as vertex normals.

    Returns
    -------
    trimesh.Trimesh
        :func:`tessellate`'s mesh as a ``trimesh.Trimesh`` (``process=False``): grid
        vertices in row-major ``(u, v)`` order, faces oriented like ``Su x Sv``;
        ``mesh.metadata["uv"]`` holds ``(V, 2)`` parameters and
        ``mesh.metadata["chord_error"]`` the measured deviation.
    """
    return tessellate(surface, tol, max_vertices=max_vertices, normals=normals).to_trimesh()


def tessellate(surface, tol: float, max_vertices: int = 4_000_000, normals: bool = True):
    """:func:`to_mesh`'s triangulation as a :class:`~orient_opt.collision.mesh.TriangleMesh`
    (plain arrays; trimesh is not imported).

    Returns
    -------
    TriangleMesh
        Vertices ``(m n, 3)`` of the :func:`tessellation_grid` lines in row-major
        ``(u, v)`` order; faces ``(2 (m-1)(n-1), 3)``, first every cell's ``(a, b, c)``
        then its ``(a, c, d)`` triangle, oriented like ``Su x Sv``; the exact surface
        normals as ``vertex_normals`` when ``normals``; ``metadata`` ``uv`` ``(V, 2)``,
        ``chord_error`` (the measured deviation) and ``tol``.
    """
    try:
        tol = float(tol)
    except (TypeError, ValueError):
        raise ToleranceError(f"tol must be a number; received {tol!r}") from None
    if not np.isfinite(tol) or tol <= 0:
        raise ToleranceError(f"tol must be a finite chord tolerance > 0 mm; received {tol}")
    if not isinstance(max_vertices, (int, np.integer)) or max_vertices < 4:
        raise InputError(f"max_vertices must be an integer >= 4; received {max_vertices!r}")
    from ..collision.mesh import TriangleMesh

    us, vs, err = tessellation_grid(surface, tol, max_vertices=int(max_vertices))
    m, n = len(us), len(vs)
    pts = surface.grid(us, vs).reshape(-1, 3)
    idx = np.arange(m * n).reshape(m, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    uu, vv = np.meshgrid(us, vs, indexing="ij")
    vn = surface.normals(uu, vv, on_degenerate="nearby").reshape(-1, 3) if normals else None
    meta = {"uv": np.stack([uu.ravel(), vv.ravel()], axis=1), "chord_error": err, "tol": tol}
    return TriangleMesh(vertices=pts, faces=faces, vertex_normals=vn, metadata=meta)
