"""Objective terms shared by every backend: difference operators on non-uniform arc
length, the smoothness matrix, the deviation weights and the exact objective.

All matrices are built with vectorised :mod:`scipy.sparse` constructors (no Python
loop over poses).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

__all__ = [
    "difference_operator",
    "smoothness_matrix",
    "deviation_weights",
    "nominal_jacobian",
    "squared_deviation",
    "rotary_derivative",
    "objective_terms",
    "segment_ids",
]


def segment_ids(breaks: np.ndarray) -> np.ndarray:
    """``(N,) int``: segment number of each pose (a new segment starts at each break)."""
    b = np.asarray(breaks, bool).copy()
    if b.size:
        b[0] = False
    return np.cumsum(b)


def difference_operator(s: np.ndarray, k: int, breaks: np.ndarray | None = None):
    """k-th derivative operator on a non-uniform grid (Newton divided differences).

    ``(D_k f)_j = k! f[s_j, ..., s_{j+k}]`` approximates ``d^k f / ds^k`` (exact for
    polynomials of degree k).  Built recursively,
    ``f[j..j+k] = (f[j+1..j+k] - f[j..j+k-1]) / (s_{j+k} - s_j)``.  Rows whose
    stencil crosses a break are dropped.

    Parameters
    ----------
    s : (N,) float
        Strictly increasing inside each segment.
    k : int
        Order, >= 1.
    breaks : (N,) bool, optional

    Returns
    -------
    D : (M, N) scipy.sparse.csr_matrix
        Rows for the admissible stencils, in order of their first pose ``j``.
    first : (M,) int
        First pose ``j`` of each row's stencil.
    span : (M,) float
        ``s_{j+k} - s_j`` of each row (mm).
    """
    s = np.asarray(s, float)
    n = s.shape[0]
    if n < k + 1:
        return sp.csr_matrix((0, n)), np.zeros(0, np.int64), np.zeros(0)
    M = sp.identity(n, format="csr")
    for order in range(1, k + 1):
        m = n - order
        span = s[order:] - s[:-order]
        with np.errstate(divide="ignore"):
            inv = np.where(span > 0, 1.0 / np.where(span > 0, span, 1.0), 0.0)
        diff = sp.diags([-inv, inv], [0, 1], shape=(m, m + 1), format="csr")
        M = diff @ M
    M = (math.factorial(k) * M).tocsr()
    first = np.arange(n - k)
    span = s[k:] - s[:-k]
    if breaks is not None:
        seg = segment_ids(breaks)
        keep = seg[k:] == seg[:-k]
        M = M[keep]
        first = first[keep]
        span = span[keep]
    return M, first, span


def _engaged_length(s: np.ndarray, breaks: np.ndarray) -> float:
    ds = np.diff(s)
    L = float(np.sum(ds[~np.asarray(breaks, bool)[1:]]))
    return L if L > 0 else 1.0


def smoothness_matrix(s: np.ndarray, breaks: np.ndarray, weights) -> sp.csr_matrix:
    """``Q`` such that the smoothness terms equal ``sum_c r_c^T Q r_c`` (c = A, C).

    ``Q = sum_k w_k l^(2k) D_k^T diag(sigma_k) D_k`` with
    ``sigma_kj = (s_{j+k} - s_j) / k / L`` (see :mod:`orient_opt.optimize.problem`).

    Returns
    -------
    (N, N) scipy.sparse.csr_matrix
        Symmetric, positive semidefinite, bandwidth = the highest weighted order.
    """
    n = len(s)
    L = _engaged_length(s, breaks)
    Q = sp.csr_matrix((n, n))
    for k, w in enumerate(weights.smoothness, start=1):
        if w <= 0:
            continue
        D, _, span = difference_operator(s, k, breaks)
        sig = w * weights.length_scale ** (2 * k) * span / k / L
        Q = Q + (D.T @ sp.diags(sig) @ D)
    return Q.tocsr()


def deviation_weights(s: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """``(N,) float`` trapezoid arc-length weights inside segments, normalised to sum 1.

    A pose alone in its segment gets the mean step of the path (so it still counts).
    """
    s = np.asarray(s, float)
    n = s.shape[0]
    ds = np.diff(s)
    ds = np.where(np.asarray(breaks, bool)[1:], 0.0, ds)
    w = np.zeros(n)
    w[:-1] += 0.5 * ds
    w[1:] += 0.5 * ds
    pos = ds[ds > 0]
    fill = float(np.mean(pos)) if pos.size else 1.0
    w = np.where(w > 0, w, fill)
    return w / np.sum(w)


def rotary_derivative(rotary: np.ndarray, s: np.ndarray, k: int,
                      breaks: np.ndarray | None = None) -> np.ndarray:
    """``(M, 2) float``: k-th derivative of each rotary axis per arc length (rad/mm^k),
    by divided differences inside segments."""
    D, _, _ = difference_operator(s, k, breaks)
    return np.asarray(D @ np.asarray(rotary, float))


def nominal_jacobian(problem) -> np.ndarray:
    """``(N, 3, 2)`` axis Jacobian at the nominal joints (the ``"linear"`` deviation model)."""
    return np.asarray(problem.machine.axis_jacobian(problem.rotary_nominal), float)


def squared_deviation(problem, rotary: np.ndarray, axes: np.ndarray | None = None,
                      J0: np.ndarray | None = None) -> np.ndarray:
    """``(N,) float``: the deviation term's per-pose measure at ``rotary (N,2)``.

    ``"chord"``: ``|a(r_i) - a0_i|^2`` (exact axes ``axes (N,3)``, computed if not given);
    ``"linear"``: ``|J0_i (r_i - r0_i)|^2`` with ``J0 (N,3,2)`` the nominal Jacobian
    (:func:`nominal_jacobian`, computed if not given).
    """
    if problem.deviation_model == "linear":
        if J0 is None:
            J0 = nominal_jacobian(problem)
        e = np.einsum("nij,nj->ni", J0, np.asarray(rotary, float) - problem.rotary_nominal)
    else:
        if axes is None:
            axes = np.asarray(problem.machine.axis_from_rotary(rotary), float)
        e = axes - problem.axis_nominal
    return np.sum(e * e, axis=1)


def objective_terms(problem, rotary: np.ndarray, axes: np.ndarray | None = None,
                    Q: sp.spmatrix | None = None, omega: np.ndarray | None = None) -> dict:
    """The objective's terms at ``rotary (N,2)`` with the exact axis map.

    Returns
    -------
    dict
        ``deviation``, ``velocity``, ``acceleration``, ``jerk`` (each weighted) and
        ``total``.
    """
    w = problem.weights
    if omega is None:
        omega = deviation_weights(problem.s, problem.breaks)
    out = {"deviation": w.deviation * float(np.sum(omega * squared_deviation(problem, rotary, axes)))}
    L = _engaged_length(problem.s, problem.breaks)
    for k, (name, wk) in enumerate(zip(("velocity", "acceleration", "jerk"), w.smoothness), start=1):
        if wk <= 0:
            out[name] = 0.0
            continue
        D, _, span = difference_operator(problem.s, k, problem.breaks)
        d = D @ rotary
        sig = wk * w.length_scale ** (2 * k) * span / k / L
        out[name] = float(np.sum(sig[:, None] * d * d))
    out["total"] = float(sum(out[k] for k in ("deviation", "velocity", "acceleration", "jerk")))
    return out
