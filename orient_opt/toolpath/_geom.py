"""Vectorised geometry kernels shared by the pass generator and the measurements.

A *pass* is an iso-parametric curve.  With ``direction == "u"`` a pass runs along
``u`` at fixed ``v``: the along parameter is ``t = u`` and the cross parameter
``w = v``; with ``direction == "v"`` the roles swap.  Everything here works on flat
1-d arrays of ``(t, w)`` and returns arrays (no Python loops over points).
"""

from __future__ import annotations

import numpy as np

_DIRS = ("u", "v")


def to_uv(direction: str, t, w) -> np.ndarray:
    """Stack along/cross parameters into ``(n, 2)`` ``(u, v)`` rows."""
    t, w = np.broadcast_arrays(np.asarray(t, float), np.asarray(w, float))
    return np.stack([t, w], -1) if direction == "u" else np.stack([w, t], -1)


def clip_domain(surface, uv: np.ndarray) -> np.ndarray:
    (u0, u1), (v0, v1) = surface.domain
    out = np.array(uv, float, copy=True)
    out[..., 0] = np.clip(out[..., 0], u0, u1)
    out[..., 1] = np.clip(out[..., 1], v0, v1)
    return out


def evaluate_uv(surface, uv: np.ndarray) -> np.ndarray:
    """Surface points at ``uv (..., 2)`` -> ``(..., 3)`` (``uv`` clipped to the domain)."""
    uv = np.asarray(uv, float)
    (u0, u1), (v0, v1) = surface.domain
    # clipped columns are new contiguous arrays: the kernel takes them without a copy
    return surface.evaluate(np.clip(uv[..., 0], u0, u1), np.clip(uv[..., 1], v0, v1))


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of ``(n, 3)`` rows: the same products and differences (the same
    bits), without its generic-shape handling (this runs on many small arrays)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    out = np.empty((len(a), 3))
    np.subtract(a1 * b2, a2 * b1, out=out[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=out[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=out[:, 2])
    return out


def pass_frame(surface, direction: str, t, w):
    """Point, derivatives and differential quantities of passes at ``(t, w)``.

    Returns a dict of arrays (n = number of samples):
    ``P (n,3)`` point; ``Ct``, ``Cw`` (n,3) first derivatives along / across;
    ``Ctt``, ``Ctw``, ``Cww`` second derivatives; ``n (n,3)`` unit normal
    ``Su x Sv / |Su x Sv|`` (NaN where degenerate); ``speed (n,)`` ``|Ct|``;
    ``kappa (n,)`` curvature of the pass curve ``|Ct x Ctt| / |Ct|^3``;
    ``T (n,3)`` unit tangent; ``m (n,3)`` unit cross direction ``n x T``;
    ``cross_rate (n,)`` ``|Cw . m|`` (distance across per unit of ``w``);
    ``kappa_cross (n,)`` normal curvature along ``m`` with the sign "convex as seen
    from the tool side (+n) is positive".
    """
    uv = clip_domain(surface, to_uv(direction, t, w))
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=2)
    P = d[:, 0, 0]
    Su, Sv = d[:, 1, 0], d[:, 0, 1]
    Suu, Suv, Svv = d[:, 2, 0], d[:, 1, 1], d[:, 0, 2]
    if direction == "u":
        Ct, Cw, Ctt, Cww = Su, Sv, Suu, Svv
    else:
        Ct, Cw, Ctt, Cww = Sv, Su, Svv, Suu
    nrm = cross3(Su, Sv)
    ln = np.linalg.norm(nrm, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = nrm / ln[:, None]
        speed = np.linalg.norm(Ct, axis=1)
        T = Ct / speed[:, None]
        kappa = np.linalg.norm(cross3(Ct, Ctt), axis=1) / speed**3
        m = cross3(n, T)
        cross_rate = np.abs(np.einsum("ij,ij->i", Cw, m))
        # unit-speed direction m = a Ct + b Cw: solve with the first fundamental form
        E = np.einsum("ij,ij->i", Ct, Ct)
        F = np.einsum("ij,ij->i", Ct, Cw)
        G = np.einsum("ij,ij->i", Cw, Cw)
        r1 = np.einsum("ij,ij->i", Ct, m)
        r2 = np.einsum("ij,ij->i", Cw, m)
        det = E * G - F * F
        a = (G * r1 - F * r2) / det
        b = (E * r2 - F * r1) / det
        second = (a * a)[:, None] * Ctt + (2 * a * b)[:, None] * d[:, 1, 1] + (b * b)[:, None] * Cww
        kappa_cross = -np.einsum("ij,ij->i", second, n)
    return {"P": P, "Ct": Ct, "Cw": Cw, "n": n, "speed": speed, "kappa": kappa, "T": T, "m": m,
            "cross_rate": cross_rate, "kappa_cross": kappa_cross, "uv": uv}


def chord_step(rho_inv: np.ndarray, eps: float, max_step: float) -> np.ndarray:
    """Chord length giving sagitta ``eps`` on a circle of curvature ``rho_inv``.

    ``L = 2 sqrt(2 rho eps - eps^2)`` (exact circle sagitta; ``= sqrt(8 rho eps)`` to
    first order, DESIGN.md §4), capped at ``max_step``; straight: ``max_step``.
    """
    k = np.abs(np.asarray(rho_inv, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(k > 0, 1.0 / k, np.inf)
        L = 2.0 * np.sqrt(np.maximum(2.0 * rho * eps - eps * eps, 0.0))
    L = np.where(np.isfinite(L), L, max_step)
    L = np.where(rho <= eps, np.minimum(2.0 * rho, max_step), L)  # tighter than the tolerance
    return np.clip(L, 1e-9 * max_step, max_step)


def stepover_width(R: float, h: float, kappa_cross: np.ndarray) -> np.ndarray:
    """Ball-end step-over (arc width on the surface) for scallop ``h``.

    Plane: ``L = 2 sqrt(2 R h - h^2)`` (DESIGN.md §4).  Curved (signed normal
    curvature ``k`` across the pass, convex from the tool side positive,
    ``rho = 1/|k|``, ``s = sign(k)``): tool centres lie on a circle of radius
    ``rho + s R``, the cusp on the bisector at ``rho + s h``, so the half angle
    ``phi`` obeys ``R^2 = (rho+sR)^2 + (rho+sh)^2 - 2 (rho+sR)(rho+sh) cos(phi)`` and
    the width is ``2 rho phi`` (convex: smaller than the plane's, concave: larger).
    Concave radii below ``1.05 R`` (the tool does not fit) are clamped.
    """
    k = np.asarray(kappa_cross, float)
    flat = 2.0 * np.sqrt(max(2.0 * R * h - h * h, 0.0))
    out = np.full(k.shape, flat)
    curved = np.isfinite(k) & (np.abs(k) * R > 1e-7)
    if np.any(curved):
        kk = k[curved]
        s = np.sign(kk)
        rho = 1.0 / np.abs(kk)
        rho = np.where(s < 0, np.maximum(rho, 1.05 * R), rho)
        A = rho + s * R
        B = rho + s * h
        c = (A * A + B * B - R * R) / (2.0 * A * B)
        phi = np.arccos(np.clip(c, -1.0, 1.0))
        out[curved] = 2.0 * rho * phi
    return out


def chord_deviation(surface, uv0: np.ndarray, uv1: np.ndarray, samples: int = 17,
                    P0: np.ndarray | None = None, P1: np.ndarray | None = None) -> np.ndarray:
    """Max distance between the surface curve ``S(uv0 + s (uv1 - uv0))`` and its chord.

    Parameters
    ----------
    uv0, uv1 : (m, 2) float
        Segment end parameters (straight in parameter space: iso-parametric passes).
    samples : int
        Sample count per segment including the ends (>= 16 interior-inclusive).
    P0, P1 : (m, 3) float, optional
        Chord end points (default: the surface points at the ends).

    Returns
    -------
    dev : (m,) float
    """
    uv0 = np.asarray(uv0, float)
    uv1 = np.asarray(uv1, float)
    m = len(uv0)
    if m == 0:
        return np.zeros(0)
    s = np.linspace(0.0, 1.0, samples)
    uvs = uv0[:, None, :] + s[None, :, None] * (uv1 - uv0)[:, None, :]
    S = evaluate_uv(surface, uvs.reshape(-1, 2)).reshape(m, samples, 3)
    A = S[:, 0] if P0 is None else P0
    B = S[:, -1] if P1 is None else P1
    kern = _kernel_module()
    if kern is not None:
        out = np.empty(m)
        kern.chord_deviation(_cw(S, float), _cw(A, float), _cw(B, float), out)
        return out
    return _chord_deviation_numpy(S, A, B)


def _chord_deviation_numpy(S, A, B):
    """:func:`chord_deviation`'s distances of the samples ``S (m, s, 3)`` from the
    chords ``A B`` in numpy (the compiled loop of :mod:`._kernel` gives the same bits)."""
    d = B - A
    dd = np.einsum("ij,ij->i", d, d)
    rel = S - A[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(dd[:, None] > 0, np.einsum("isj,ij->is", rel, d) / dd[:, None], 0.0)
    lam = np.clip(lam, 0.0, 1.0)
    close = A[:, None, :] + lam[..., None] * d[:, None, :]
    return np.linalg.norm(S - close, axis=2).max(axis=1)


def point_segments_distance(P: np.ndarray, A: np.ndarray, B: np.ndarray,
                            chunk: int = 2_000_000) -> np.ndarray:
    """Distance from each point to the nearest of the segments ``A[j]B[j]``.

    Brute force over segments, chunked over points to bound memory.

    Parameters
    ----------
    P : (n, 3) float
    A, B : (m, 3) float

    Returns
    -------
    dist : (n,) float (``inf`` when ``m == 0``)
    """
    n = len(P)
    out = np.full(n, np.inf)
    if len(A) == 0 or n == 0:
        return out
    d = B - A
    dd = np.einsum("ij,ij->i", d, d)
    safe = np.where(dd > 0, dd, 1.0)
    step = max(1, chunk // max(len(A), 1))
    for a in range(0, n, step):
        p = P[a:a + step]
        rel = p[:, None, :] - A[None, :, :]
        lam = np.clip(np.einsum("ijk,jk->ij", rel, d) / safe, 0.0, 1.0)
        lam = np.where(dd > 0, lam, 0.0)
        diff = rel - lam[..., None] * d[None]
        out[a:a + step] = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff).min(axis=1))
    return out


class SegmentSet(tuple):
    """Segments ``A[j] B[j]`` (the 2-tuple ``(A, B)``, ``(m, 3)`` each) with a k-d tree
    of their midpoints, built once: :meth:`distance` is the exact nearest-segment
    distance of :func:`point_segments_distance` without its ``(n, m)`` brute force.

    Bound: a point ``X`` of segment ``j`` is within ``h_j`` (its half length) of the
    midpoint ``M_j``, so ``dist(P, segment j) >= |P - M_j| - H`` with ``H = max h_j``.
    The segments of the ``k`` nearest midpoints (``cKDTree.query``) are measured
    exactly; their minimum is the answer wherever it is at most ``r_k - H`` (``r_k``
    the k-th midpoint distance), and the brute force decides the other points.  (By
    hand because scipy has no point-to-segment nearest query.)
    """

    #: up to this many segments :meth:`distance` is the brute force (measured faster)
    brute_max = 64

    def __new__(cls, A, B):
        A = np.asarray(A, float).reshape(-1, 3)
        B = np.asarray(B, float).reshape(-1, 3)
        if A.shape != B.shape:
            raise ValueError(f"A and B must have the same shape; received {A.shape} and {B.shape}")
        return super().__new__(cls, (A, B))

    def __init__(self, A, B):
        self._passes = None     # the k-d tree, built on the first query that needs it

    def distance(self, P: np.ndarray, k: int = 8) -> np.ndarray:
        """``(n,)`` exact distance from each of ``P (n, 3)`` to the nearest segment
        (``inf`` without segments)."""
        P = np.asarray(P, float).reshape(-1, 3)
        n, m = len(P), len(self[0])
        if m == 0 or n == 0:
            return np.full(n, np.inf)
        if m <= self.brute_max:
            # few segments: the brute force is cheaper than the tree queries
            return point_segments_distance(P, self[0], self[1])
        if self._passes is None:
            self._passes = PassSegments([self])       # one pass: the same tree and bound
        return self._passes.distance(P, np.zeros(n, np.int64), k)


class PassSegments:
    """The segments of many polylines (one :class:`SegmentSet` per pass) in one k-d
    tree: :meth:`distance` is the exact distance from each point to the nearest segment
    of *its own* pass, for points of many passes in one query.

    The tree holds each segment's midpoint with its pass number as a fourth
    coordinate, scaled by ``label_scale`` (far more than any distance between points):
    a query point carries the label of the pass it asks for, so its nearest midpoints
    are that pass's (4-d distance = 3-d distance, the labels being equal exactly), and
    another pass's midpoint is at least ``label_scale`` away.  The bound of
    :class:`SegmentSet` (``dist >= |P - M_j| - H``) then holds as it is; segments of
    other passes among the ``k`` nearest (a pass with fewer than ``k`` segments) are
    masked.  One tree instead of a tree per pass: the measurement of every gap of a
    toolpath at once (``measure_scallop``) made 2 queries per gap and iteration, of
    ~130 points each, whose per-call overhead was most of the time.
    """

    def __init__(self, sets):
        As = [np.asarray(s[0], float).reshape(-1, 3) for s in sets]
        Bs = [np.asarray(s[1], float).reshape(-1, 3) for s in sets]
        self.n_passes = len(As)
        sizes = np.array([len(a) for a in As], np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(sizes)])
        self.A = np.concatenate(As) if As else np.zeros((0, 3))
        self.B = np.concatenate(Bs) if Bs else np.zeros((0, 3))
        self.label = np.repeat(np.arange(self.n_passes), sizes)
        self._tree = None

    def _query_tree(self):
        if self._tree is None:
            from scipy.spatial import cKDTree

            mid = 0.5 * (self.A + self.B)
            ext = float(np.ptp(np.vstack([self.A, self.B]), axis=0).max()) if len(self.A) else 0.0
            self._H = float(0.5 * np.max(np.linalg.norm(self.B - self.A, axis=1)))
            self.label_scale = 1e3 * (ext + 1.0)
            self._tree = cKDTree(np.column_stack([mid, self.label * self.label_scale]))
        return self._tree, self._H

    #: points per query: bounds the ``(chunk, k, 3)`` temporaries (~100 MB)
    chunk = 200_000

    def distance(self, P: np.ndarray, passes: np.ndarray, k: int = 8) -> np.ndarray:
        """``(n,)`` exact distance from ``P[i] (n, 3)`` to the nearest segment of pass
        ``passes[i]`` (``inf`` for a pass without segments)."""
        P = np.asarray(P, float).reshape(-1, 3)
        passes = np.asarray(passes, np.int64).reshape(-1)
        n = len(P)
        if n == 0 or len(self.A) == 0:
            return np.full(n, np.inf)
        if n > self.chunk:
            return np.concatenate([self.distance(P[a:a + self.chunk], passes[a:a + self.chunk], k)
                                   for a in range(0, n, self.chunk)])
        tree, H = self._query_tree()
        kq = min(int(k), len(self.A))
        r, j = tree.query(np.column_stack([P, passes * self.label_scale]), k=kq)
        r, j = r.reshape(n, kq), j.reshape(n, kq)
        out = _nearest_of(P, j, self.A, self.B, mask=self.label[j] == passes[:, None])
        # the pass's other segments are at least r[:, -1] - H away (see SegmentSet);
        # where that does not settle it, the brute force over the pass's segments
        bad = np.flatnonzero(out > r[:, -1] - H)
        for p in np.unique(passes[bad]):
            sel = bad[passes[bad] == p]
            a, b = self.offsets[p], self.offsets[p + 1]
            out[sel] = point_segments_distance(P[sel], self.A[a:b], self.B[a:b]) if b > a else np.inf
        return out


def _nearest_of(P, idx, A, B, mask=None):
    """``(n,)`` distance from ``P[i] (n, 3)`` to the nearest of the segments
    ``A[idx[i, :]] B[idx[i, :]]`` (``idx (n, k)`` int); with ``mask (n, k)`` bool only
    the segments where it is True count (``inf`` where none does).

    The compiled loop of :mod:`._kernel` when numba is installed (the same bits),
    else :func:`_nearest_of_numpy`."""
    kern = _kernel_module()
    if kern is None:
        return _nearest_of_numpy(P, idx, A, B, mask)
    idx = _cw(idx, np.int64)
    out = np.empty(len(idx))
    m = _NO_MASK if mask is None else _cw(mask, bool)
    kern.nearest_of(_cw(P, float), idx, _cw(A, float), _cw(B, float), m, mask is not None, out)
    return out


#: Placeholder of the compiled kernel's mask argument when there is none.
_NO_MASK = np.zeros((1, 1), bool)


def _kernel_module():
    """:mod:`._kernel` when numba is installed, else None."""
    try:
        from . import _kernel
    except ImportError:
        return None
    return _kernel


def _nearest_of_numpy(P, idx, A, B, mask=None):
    """:func:`_nearest_of` in numpy: ``(n, k, 3)`` temporaries."""
    a = A[idx]
    d = B[idx] - a
    rel = P[:, None, :] - a
    dd = np.einsum("ijk,ijk->ij", d, d)
    lam = np.clip(np.einsum("ijk,ijk->ij", rel, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    lam = np.where(dd > 0, lam, 0.0)
    diff = rel - lam[..., None] * d
    d2 = np.einsum("ijk,ijk->ij", diff, diff)
    if mask is not None:
        d2 = np.where(mask, d2, np.inf)
    return np.sqrt(d2.min(axis=1))


def segments_distance(P: np.ndarray, seg) -> np.ndarray:
    """Nearest-segment distance to ``seg``: a :class:`SegmentSet` (exact, k-d tree) or
    an ``(A, B)`` tuple (exact, brute force)."""
    if isinstance(seg, SegmentSet):
        return seg.distance(P)
    return point_segments_distance(P, seg[0], seg[1])


def window_starts(tq: np.ndarray, seg_t: np.ndarray) -> np.ndarray:
    """``(n,)`` index of the segment whose start parameter precedes each ``tq`` (the
    centre of :func:`point_segments_distance_windowed`'s window)."""
    m = len(seg_t)
    return np.clip(np.searchsorted(seg_t, tq) - 1, 0, max(m - 1, 0))


def point_segments_distance_windowed(P: np.ndarray, tq: np.ndarray, A: np.ndarray, B: np.ndarray,
                                     seg_t: np.ndarray, k: int = 4, starts=None) -> np.ndarray:
    """Distance from ``P[i]`` to the segments near its along-parameter ``tq[i]``.

    The segments of a pass are ordered along the pass; only the ``2k + 1`` segments
    around the one whose start parameter precedes ``tq[i]`` are tested.  A minimum
    over a subset, so the result is >= :func:`point_segments_distance` (an upper
    bound: scallops computed with it are conservative).

    Parameters
    ----------
    P : (n, 3) float
    tq : (n,) float
    A, B : (m, 3) float
    seg_t : (m,) float, ascending
        Along-parameter of each segment's lower end.
    starts : (n,) int, optional
        :func:`window_starts` of ``tq`` when known (``tq`` is then not read).
    """
    n = len(P)
    m = len(A)
    if m == 0 or n == 0:
        return np.full(n, np.inf)
    i0 = window_starts(tq, seg_t) if starts is None else starts
    kern = _kernel_module()
    if kern is not None:
        out = np.empty(n)
        kern.nearest_windowed(_cw(P, float), _cw(i0, np.int64), int(k), _cw(A, float), _cw(B, float), out)
        return out
    idx = np.clip(i0[:, None] + np.arange(-k, k + 1)[None, :], 0, m - 1)  # (n, 2k+1)
    return _nearest_of(P, idx, A, B)


def _cw(x, dtype):
    """``x`` as a writable C-contiguous array of ``dtype`` (no copy when it is one)."""
    x = np.asarray(x)
    if x.dtype == dtype and x.flags.c_contiguous and x.flags.writeable:
        return x
    return np.require(x, dtype, "CW")
