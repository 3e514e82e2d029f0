"""Knot insertion and refinement on homogeneous control nets (pure functions).

The surface algorithms A5.3 (SurfaceKnotIns) and A5.5 (RefineKnotVectSurface) of
Piegl & Tiller apply the curve algorithms A5.1 / A5.4 to every row (or column) of
the control net.  Here the net is reshaped so that the direction being modified
is the first axis and all other data (the other direction and the four
homogeneous coordinates) form one vector per "control point"; one pass of the
curve algorithm then updates the whole net at once.
"""

from __future__ import annotations

import numpy as np

from .basis import find_spans

__all__ = ["curve_knot_ins", "curve_refine_knots", "multiplicity"]


def multiplicity(knots: np.ndarray, value: float) -> int:
    """Number of knots exactly equal to ``value``."""
    return int(np.count_nonzero(knots == value))


def curve_knot_ins(knots: np.ndarray, degree: int, ctrl: np.ndarray, u: float,
                   times: int) -> tuple[np.ndarray, np.ndarray]:
    """Insert ``u`` ``times`` times (Piegl & Tiller A5.1 on vector-valued points).

    Parameters
    ----------
    knots : (n + degree + 1,) float
    degree : int
    ctrl : (n, d) float
        Homogeneous control points (any trailing dimension ``d``).
    u : float
        Inside the domain; the caller checks ``multiplicity + times <= degree``.
    times : int

    Returns
    -------
    knots_new : (n + degree + 1 + times,) float
    ctrl_new : (n + times, d) float
    """
    p = degree
    n = ctrl.shape[0]
    r = int(times)
    k = int(find_spans(knots, p, n, np.array([u]))[0])
    s = multiplicity(knots, u)
    uq = np.concatenate([knots[:k + 1], np.full(r, u), knots[k + 1:]])
    q = np.empty((n + r,) + ctrl.shape[1:])
    q[:k - p + 1] = ctrl[:k - p + 1]
    q[k - s + r:] = ctrl[k - s:]
    rr = ctrl[k - p:k - s + 1].copy()
    L = k - p
    for j in range(1, r + 1):
        L = k - p + j
        for i in range(p - j - s + 1):
            alpha = (u - knots[L + i]) / (knots[i + k + 1] - knots[L + i])
            rr[i] = alpha * rr[i + 1] + (1.0 - alpha) * rr[i]
        q[L] = rr[0]
        q[k + r - j - s] = rr[p - j - s]
    for i in range(L + 1, k - s):
        q[i] = rr[i - L]
    return uq, q


def curve_refine_knots(knots: np.ndarray, degree: int, ctrl: np.ndarray,
                       values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Insert many knots at once (Piegl & Tiller A5.4 on vector-valued points).

    Parameters
    ----------
    knots : (n + degree + 1,) float
    degree : int
    ctrl : (n, d) float
        Homogeneous control points.
    values : (r,) float
        Sorted, non-empty, inside the domain.

    Returns
    -------
    knots_new : (n + degree + 1 + r,) float
    ctrl_new : (n + r, d) float
    """
    p = degree
    x = np.asarray(values, dtype=np.float64)
    nq = ctrl.shape[0]
    n = nq - 1
    m = n + p + 1
    r = x.size - 1
    a = int(find_spans(knots, p, nq, x[:1])[0])
    b = int(find_spans(knots, p, nq, x[-1:])[0]) + 1
    qw = np.zeros((nq + r + 1,) + ctrl.shape[1:])
    ub = np.zeros(m + r + 2)
    qw[:a - p + 1] = ctrl[:a - p + 1]
    qw[b - 1 + r + 1:n + r + 2] = ctrl[b - 1:n + 1]
    ub[:a + 1] = knots[:a + 1]
    ub[b + p + r + 1:m + r + 2] = knots[b + p:m + 1]
    i = b + p - 1
    k = b + p + r
    for j in range(r, -1, -1):
        while x[j] <= knots[i] and i > a:
            qw[k - p - 1] = ctrl[i - p - 1]
            ub[k] = knots[i]
            k -= 1
            i -= 1
        qw[k - p - 1] = qw[k - p]
        for l in range(1, p + 1):
            ind = k - p + l
            alfa = ub[k + l] - x[j]
            if alfa == 0.0:
                qw[ind - 1] = qw[ind]
            else:
                alfa = alfa / (ub[k + l] - knots[i - p + l])  # book errata: U[i-p+l]
                qw[ind - 1] = alfa * qw[ind - 1] + (1.0 - alfa) * qw[ind]
        ub[k] = x[j]
        k -= 1
    return ub, qw
