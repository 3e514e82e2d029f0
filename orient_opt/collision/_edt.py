"""Exact Euclidean distance transform of a 3-D grid (numba), for the distance field.

``scipy.ndimage.distance_transform_edt(~marked)`` is the distance from every node to
the nearest marked node; the field needs only that, and importing ``scipy.ndimage``
costs a cold plan more than the transform itself.  This is the separable algorithm
of Felzenszwalb & Huttenlocher (*Distance Transforms of Sampled Functions*, 2012):
one pass per axis of the lower envelope of parabolas over the squared distances of
the previous pass.  Squared distances are integers (exact in float64), so the result
``sqrt(d2)`` has the bits of scipy's (tests compare them).

Only importable with numba installed; :mod:`.field` falls back to scipy otherwise.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["distance_to_marked"]

_JIT = dict(cache=True, nogil=True, error_model="numpy", boundscheck=False)


@numba.njit(**_JIT)
def _envelope(f, n, out, v, z):
    """Squared distance transform of the samples ``f[:n]`` (``inf``: no site) into
    ``out[:n]``; ``v``, ``z`` are work arrays of ``n`` and ``n + 1``."""
    k = -1
    for q in range(n):
        fq = f[q]
        if fq == np.inf:
            continue
        if k < 0:
            k = 0
            v[0] = q
            z[0] = -np.inf
            z[1] = np.inf
            continue
        while True:                         # z[0] = -inf ends the loop at k = 0
            p = v[k]
            s = ((fq + q * q) - (f[p] + p * p)) / (2.0 * q - 2.0 * p)
            if s <= z[k]:
                k -= 1
            else:
                break
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = np.inf
    if k < 0:
        for q in range(n):
            out[q] = np.inf
        return
    j = 0
    for q in range(n):
        while z[j + 1] < q:
            j += 1
        d = q - v[j]
        out[q] = d * d + f[v[j]]


@numba.njit(**_JIT)
def _squared(marked):
    nx, ny, nz = marked.shape
    d2 = np.empty((nx, ny, nz))
    m = max(nx, ny, nz)
    f = np.empty(m)
    g = np.empty(m)
    v = np.empty(m, np.int64)
    z = np.empty(m + 1)
    for i in range(nx):                     # along z: 0 at marked nodes, no site elsewhere
        for j in range(ny):
            for k in range(nz):
                f[k] = 0.0 if marked[i, j, k] else np.inf
            _envelope(f, nz, g, v, z)
            for k in range(nz):
                d2[i, j, k] = g[k]
    for i in range(nx):                     # along y
        for k in range(nz):
            for j in range(ny):
                f[j] = d2[i, j, k]
            _envelope(f, ny, g, v, z)
            for j in range(ny):
                d2[i, j, k] = g[j]
    for j in range(ny):                     # along x
        for k in range(nz):
            for i in range(nx):
                f[i] = d2[i, j, k]
            _envelope(f, nx, g, v, z)
            for i in range(nx):
                d2[i, j, k] = g[i]
    return d2


def distance_to_marked(marked: np.ndarray) -> np.ndarray:
    """Distance (in nodes) from every node of ``marked (nx, ny, nz) bool`` to the
    nearest True node: ``scipy.ndimage.distance_transform_edt(~marked)``, which needs
    at least one True node (``inf`` everywhere without one)."""
    marked = np.ascontiguousarray(marked, dtype=np.bool_)
    if marked.ndim != 3:
        raise ValueError(f"marked must be a 3-D grid; received {marked.ndim}-D")
    return np.sqrt(_squared(marked))
