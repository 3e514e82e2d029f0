"""Global surface interpolation (Piegl & Tiller A9.4) — the paper's "surface
reconstruction": find the control net of a non-rational B-spline surface that
passes through an ``(m, n)`` grid of data points.

Parameters by A9.3 (chord length, centripetal, or uniform, averaged over the
rows / columns), knots by averaging (eq. 9.8), then two sets of banded collocation
solves (``scipy.linalg.lu_factor`` / ``lu_solve``), all right-hand sides at once.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_float_array
from ..errors import DegreeError, InputError
from .basis import basis_matrix
from .surface import NurbsSurface

__all__ = ["interpolate_surface", "mesh_params", "averaged_knots"]

_METHODS = ("chord", "centripetal", "uniform")


def _params_1d(q: np.ndarray, method: str) -> np.ndarray:
    """Averaged parameters along axis 0 of ``q (m, k, 3)`` (A9.3)."""
    m = q.shape[0]
    uniform = np.linspace(0.0, 1.0, m)
    if method == "uniform" or m == 1:
        return uniform
    d = np.linalg.norm(np.diff(q, axis=0), axis=-1)  # (m-1, k)
    if method == "centripetal":
        d = np.sqrt(d)
    total = d.sum(axis=0)  # (k,)
    ok = total > 1e-12 * max(float(total.max()), 1e-300)
    if not np.any(ok):
        return uniform
    t = np.cumsum(d[:, ok] / total[ok], axis=0)  # (m-1, k_ok)
    ubar = np.concatenate([[0.0], t.mean(axis=1)])
    ubar[-1] = 1.0
    if np.any(np.diff(ubar) <= 0):
        return uniform
    return ubar


def mesh_params(points: np.ndarray, method: str = "chord") -> tuple[np.ndarray, np.ndarray]:
    """Parameters ``(u (m,), v (n,))`` for a point grid (Piegl & Tiller A9.3).

    Parameters
    ----------
    points : (m, n, 3) float
    method : {"chord", "centripetal", "uniform"}
    """
    if method not in _METHODS:
        raise InputError(f"method must be one of {_METHODS}; received {method!r}")
    return _params_1d(points, method), _params_1d(points.transpose(1, 0, 2), method)


def averaged_knots(params: np.ndarray, degree: int) -> np.ndarray:
    """Clamped knot vector by averaging (Piegl & Tiller eq. 9.8).

    Parameters
    ----------
    params : (m,) float, increasing from 0 to 1
    degree : int

    Returns
    -------
    knots : (m + degree + 1,) float
    """
    m = params.size
    p = degree
    inner = np.array([params[j:j + p].mean() for j in range(1, m - p)])
    return np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])


def interpolate_surface(points, degree_u: int = 3, degree_v: int = 3,
                        method: str = "chord") -> NurbsSurface:
    """Non-rational B-spline surface through a grid of points (Piegl & Tiller A9.4).

    Parameters
    ----------
    points : (m, n, 3) float
        Data points; ``points[k, l]`` is interpolated at ``(u_k, v_l)``.
    degree_u, degree_v : int
        Degrees, with ``m >= degree_u + 1`` and ``n >= degree_v + 1``.
    method : {"chord", "centripetal", "uniform"}
        Parametrisation (A9.3 averaged over rows / columns).

    Returns
    -------
    NurbsSurface
        ``m x n`` control points, clamped averaged knots, domain ``[0, 1]^2``;
        ``surface.evaluate(u_k, v_l) == points[k, l]`` (see :func:`mesh_params`).
    """
    q = as_float_array("points", points, shape=(None, None, 3))
    m, n = q.shape[:2]
    for name, deg, cnt in (("degree_u", degree_u, m), ("degree_v", degree_v, n)):
        if isinstance(deg, bool) or not isinstance(deg, (int, np.integer)) or deg < 1:
            raise DegreeError(f"{name} must be an integer >= 1; received {deg!r}")
        if cnt < deg + 1:
            raise DegreeError(f"{name} = {deg} needs at least {deg + 1} points in that "
                              f"direction; points has {cnt}")
    from scipy.linalg import lu_factor, lu_solve

    ub, vb = mesh_params(q, method)
    ku = averaged_knots(ub, int(degree_u))
    kv = averaged_knots(vb, int(degree_v))
    nu = basis_matrix(ku, int(degree_u), m, ub)
    nv = basis_matrix(kv, int(degree_v), n, vb)
    r = lu_solve(lu_factor(nu), q.reshape(m, n * 3)).reshape(m, n, 3)
    c = lu_solve(lu_factor(nv), r.transpose(1, 0, 2).reshape(n, m * 3)).reshape(n, m, 3)
    return NurbsSurface(int(degree_u), int(degree_v), ku, kv, c.transpose(1, 0, 2))
