"""Measured toolpath quality: chord error and scallop height (DESIGN.md §8).

These are measurements, not estimates; the pass generator uses the same kernels to
verify its own steps, and the metrics stage can call them on any toolpath.
"""

from __future__ import annotations

import numpy as np

from .._validate import positive
from ..errors import ToleranceError, ToolError
from ..tools import BallEnd, as_cutter
from ._geom import (PassSegments, SegmentSet, chord_deviation, evaluate_uv, point_segments_distance_windowed,
                    segments_distance, to_uv, window_starts)

__all__ = ["measure_chord_error", "measure_scallop", "scallop_radius"]


def measure_chord_error(surface, toolpath, samples: int = 33) -> np.ndarray:
    """Chord error of every segment of ``toolpath``.

    For each pair of consecutive CC points ``i, i+1`` on the same pass (no retract
    between), the surface pass curve between them — the straight parameter segment
    ``uv_i -> uv_{i+1}`` mapped through the surface — is sampled ``samples`` times
    (ends included, >= 16) and the maximum distance to the chord ``P_i P_{i+1}`` is
    returned (DESIGN.md §8, measured on the CC chord).

    Parameters
    ----------
    surface : NurbsSurface
    toolpath : Toolpath
    samples : int
        Samples per segment, >= 16.

    Returns
    -------
    err : (N-1,) float
        Chord error per segment (mm); NaN for links between passes and retracts.
    """
    if int(samples) < 16:
        raise ToleranceError(f"samples must be >= 16 per segment; received {samples}")
    N = len(toolpath)
    out = np.full(max(N - 1, 0), np.nan)
    if N < 2:
        return out
    seg = toolpath.segment_mask()
    i = np.flatnonzero(seg)
    out[i] = chord_deviation(surface, toolpath.uv[i], toolpath.uv[i + 1], int(samples),
                             toolpath.cc_points[i], toolpath.cc_points[i + 1])
    return out


def scallop_radius(tool, tilt_rad: float = 0.0) -> float:
    """Radius of the ball that stands in for ``tool`` in the scallop definition.

    Ball end: its radius (DESIGN.md §8).  Flat / bull-nose: the effective cutting
    radius at the given tilt (an approximation, see ``effective_radius``); a flat
    bottom that is not tilted has no ball equivalent and raises ToolError.
    """
    c = as_cutter(tool)
    if isinstance(c, BallEnd):
        return c.radius
    r = c.effective_radius(tilt_rad)
    if not np.isfinite(r):
        raise ToolError(f"scallop of a {type(c).__name__} with tilt_rad = {tilt_rad} has no ball-end "
                        f"equivalent (infinite effective radius); give tilt_rad > 0")
    return float(r)


def _gap_columns_valid(t_cols, pieces_a, pieces_b):
    """Columns covered by some piece of both passes."""
    def cover(pieces):
        ok = np.zeros(t_cols.shape, bool)
        for t in pieces:
            if len(t) >= 2:
                lo, hi = min(t[0], t[-1]), max(t[0], t[-1])
                ok |= (t_cols >= lo) & (t_cols <= hi)
        return ok
    return cover(pieces_a) & cover(pieces_b)


def _equidistant_w(surface, direction: str, t: np.ndarray, wl: np.ndarray, wh: np.ndarray,
                   dist_lh, R: float, iters: int = 40) -> np.ndarray:
    """``(M,)`` cross parameter ``w`` in ``[wl, wh]`` of each column ``t (M,)`` where the
    surface point is equidistant from the column's low and high centre polylines.

    ``dist_lh(P (k, 3), cols (k,) int) -> (d_l, d_h)`` gives the two distances of
    points of the columns ``cols``.  Vectorised safeguarded regula falsi (Illinois) on
    ``g(w) = d_l - d_h`` (continuous, close to linear across a gap, so a few
    evaluations); a column stops once ``|g| <= 1e-10 R`` or its bracket is below
    ``1e-12`` of its gap, and only the columns still going are evaluated.
    """
    M = len(t)

    def g(cols, w):  # > 0 where the point is nearer the high pass
        P = evaluate_uv(surface, to_uv(direction, t[cols], w))
        d_l, d_h = dist_lh(P, cols)
        return d_l - d_h

    every = np.arange(M)
    lo, hi = np.array(wl, float), np.array(wh, float)
    glo, ghi = g(every, lo), g(every, hi)
    tol = 1e-12 * np.maximum(np.abs(hi - lo), 1e-300) + 1e-15
    side = np.zeros(M, int)
    w = 0.5 * (lo + hi)
    act = every
    for _ in range(iters):
        if act.size == 0:
            break
        la, ha, gl, gh = lo[act], hi[act], glo[act], ghi[act]
        denom = gh - gl
        with np.errstate(invalid="ignore", divide="ignore"):
            x = np.where((gl < 0) & (gh > 0) & (denom > 0), (la * gh - ha * gl) / denom, 0.5 * (la + ha))
        span = ha - la
        x = np.clip(x, la + 0.005 * span, ha - 0.005 * span)
        gx = g(act, x)
        right = gx > 0  # root in [lo, x]
        hi[act] = np.where(right, x, ha)
        lo[act] = np.where(right, la, x)
        gh_new = np.where(right, gx, gh)
        gl_new = np.where(right, gl, gx)
        # Illinois: halve the retained end's value when the same end is kept twice
        sd = side[act]
        glo[act] = np.where(right & (sd == 1), 0.5 * gl_new, gl_new)
        ghi[act] = np.where(~right & (sd == -1), 0.5 * gh_new, gh_new)
        side[act] = np.where(right, 1, -1)
        w[act] = x
        done = (np.abs(gx) <= 1e-10 * R) | (hi[act] - lo[act] <= tol[act])
        act = act[~done]
    return w


def gap_scallop(surface, direction: str, wa: float, wb: float, seg_a, seg_b, R: float,
                t_cols: np.ndarray, valid: np.ndarray | None = None, region=None,
                iters: int = 40) -> np.ndarray:
    """Worst scallop per column between two passes (DESIGN.md §8, ball radius ``R``).

    For each column ``t`` the surface point ``p = S(t, w)`` with ``w`` in
    ``[wa, wb]`` that is equidistant from the two tool-centre polylines is found by
    a vectorised safeguarded regula falsi (Illinois) on ``w`` (the maximum of ``min(d_a, d_b) - R`` over the
    gap sits where the two distances are equal: ``d_a`` grows and ``d_b`` shrinks
    across the gap), and ``h = min(d_a, d_b) - R`` there is returned.

    Parameters
    ----------
    seg_a, seg_b : tuple or SegmentSet
        ``(A, B)`` segment ends ``(m, 3)`` of the two centre polylines (exact,
        brute-force distance), a :class:`~orient_opt.toolpath._geom.SegmentSet` of them
        (exact, k-d tree), or ``(A, B, seg_t)`` with each segment's ascending
        along-parameter (windowed distance, a conservative upper bound; faster).
    t_cols : (M,) float
        Along-pass parameters of the columns.
    valid : (M,) bool, optional
        Columns to use (others give NaN).
    region : TrimRegion, optional
        Columns whose worst point lies outside give NaN.

    Returns
    -------
    h : (M,) float
    """
    starts = {}                             # window of every column, once per polyline

    def dist(P, seg, cols):
        if len(seg) == 3:
            key = id(seg)
            if key not in starts:
                starts[key] = window_starts(t_cols, seg[2])
            return point_segments_distance_windowed(P, None, seg[0], seg[1], seg[2], starts=starts[key][cols])
        return segments_distance(P, seg)

    M = len(t_cols)
    wl, wh = float(min(wa, wb)), float(max(wa, wb))
    seg_l, seg_h = (seg_a, seg_b) if wa <= wb else (seg_b, seg_a)
    w = _equidistant_w(surface, direction, t_cols, np.full(M, wl), np.full(M, wh),
                       lambda P, cols: (dist(P, seg_l, cols), dist(P, seg_h, cols)), R, iters)
    uv = to_uv(direction, t_cols, w)
    P = evaluate_uv(surface, uv)
    every = np.arange(M)
    h = np.minimum(dist(P, seg_a, every), dist(P, seg_b, every)) - R
    if valid is not None:
        h = np.where(valid, h, np.nan)
    if region is not None:
        h = np.where(region.contains(uv), h, np.nan)
    return h


def uncovered_scallop(surface, direction: str, wa: float, wb: float, seg_a, seg_b, R: float,
                      t_cols: np.ndarray, region, rows: int = 17):
    """Scallop in the columns of a gap that not both passes cover (trimmed faces).

    Samples ``rows`` parameter rows across ``[wa, wb]`` in the given columns, keeps
    the points inside ``region`` and returns the max of ``min(d_a, d_b) - R`` over
    them (``inf`` where neither centre polyline exists), or None when no sample is
    inside.  Exact distances to all segments.
    """
    if len(t_cols) == 0:
        return None
    T, W = np.meshgrid(np.asarray(t_cols, float), np.linspace(wa, wb, rows))
    uv = to_uv(direction, T.ravel(), W.ravel())
    ins = region.contains(uv)
    if not ins.any():
        return None
    P = evaluate_uv(surface, uv[ins])
    da = segments_distance(P, seg_a)
    db = segments_distance(P, seg_b)
    return float(np.max(np.minimum(da, db))) - R


def measure_scallop(surface, toolpath, tool, samples: int = 129, trim=None,
                    tilt_rad: float = 0.0, per_gap: bool = False, boundary: bool = False):
    """Maximum scallop height of ``toolpath`` (DESIGN.md §8, ball end).

    ``h(p) = min over tool-centre polylines of dist(p, polyline) - R`` for surface
    points ``p`` between passes, ball centres ``cc + R n``.  Between each pair of
    consecutive passes, ``samples`` columns along the pass are taken over the
    parameter range both passes cover, and in each column the worst point is located
    exactly (root finding for the point equidistant from the two neighbouring centre
    polylines, see :func:`gap_scallop`); the polylines of the two neighbouring passes
    are the ones used for the minimum.  With ``trim``, only points inside count.

    Trimmed faces leave slivers between the ends of consecutive passes and a slanted
    trim boundary, covered by one pass only; a boundary-following pass (not built
    here) would clean them.  ``boundary=True`` includes them, sampled on 17 rows
    across the gap (:func:`uncovered_scallop`); by default they are excluded.

    Parameters
    ----------
    surface : NurbsSurface
    toolpath : Toolpath
    tool : BallEnd | FlatEnd | BullNose | ToolAssembly
        Flat / bull-nose cutters are measured as a ball of their effective radius
        at ``tilt_rad`` (approximation).
    samples : int
        Columns per gap (>= 16).
    trim : list of (k, 2) float, optional
        Only points inside these uv loops count.
    tilt_rad : float
    per_gap : bool
        Also return the per-gap maxima ``(K-1,)``.
    boundary : bool
        Include the trim-boundary slivers (needs ``trim``).

    Returns
    -------
    hmax : float
        Max scallop height (mm); 0.0 for fewer than two passes.
    gaps : (K-1,) float
        Only with ``per_gap``.
    """
    from ._trim import TrimRegion

    if int(samples) < 16:
        raise ToleranceError(f"samples must be >= 16 columns per gap; received {samples}")
    R = scallop_radius(tool, tilt_rad)
    region = TrimRegion(trim) if trim is not None else None
    direction = toolpath.direction
    col = 0 if direction == "u" else 1
    centres = toolpath.cc_points + R * toolpath.normals
    seg = toolpath.segment_mask()
    pieces_all = toolpath.pieces()          # once: (one call per pass was O(passes^2))
    pieces_of = {}
    for p in pieces_all:
        pieces_of.setdefault(int(toolpath.pass_index[p[0]]), []).append(toolpath.uv[p, col])
    passes = []
    for k in range(toolpath.n_passes):
        idx = np.flatnonzero(toolpath.pass_index == k)
        if len(idx) == 0:
            continue
        s = idx[:-1][seg[idx[:-1]]] if len(idx) > 1 else idx[:0]
        w = float(np.median(toolpath.uv[idx, 1 - col]))
        passes.append((w, (centres[s], centres[s + 1]), pieces_of.get(k, [])))
    passes.sort(key=lambda x: x[0])
    if len(passes) < 2:
        return (0.0, np.zeros(0)) if per_gap else 0.0
    # every gap's columns at once: one surface evaluation and one k-d tree query per
    # regula falsi iteration for the whole toolpath (gap_scallop's algorithm, with the
    # exact distances of PassSegments)
    segs = PassSegments([p[1] for p in passes])
    t_list, ok_list = [], []
    for (_, _, pa), (_, _, pb) in zip(passes, passes[1:]):
        allt = np.concatenate(pa + pb) if (pa or pb) else np.zeros(0)
        if allt.size == 0:
            t_cols = np.zeros(int(samples))
            valid = np.zeros(int(samples), bool)
        else:
            t_cols = np.linspace(allt.min(), allt.max(), int(samples))
            valid = _gap_columns_valid(t_cols, pa, pb)
        t_list.append(t_cols)
        ok_list.append(valid)
    t_all, ok_all = np.concatenate(t_list), np.concatenate(ok_list)
    use = np.flatnonzero(ok_all)                # columns both passes cover
    # passes sorted by w: gap i lies between pass i (low w) and pass i + 1 (high w)
    low = use // int(samples)
    w_pass = np.array([p[0] for p in passes])
    n_use = use.size

    def dist_lh(P, cols):
        d = segs.distance(np.vstack([P, P]), np.concatenate([low[cols], low[cols] + 1]))
        return d[:cols.size], d[cols.size:]

    h_all = np.full(t_all.size, np.nan)
    if n_use:
        tu = t_all[use]
        w = _equidistant_w(surface, direction, tu, w_pass[low], w_pass[low + 1], dist_lh, R)
        uv = to_uv(direction, tu, w)
        d_l, d_h = dist_lh(evaluate_uv(surface, uv), np.arange(n_use))
        h = np.minimum(d_l, d_h) - R
        if region is not None:
            h = np.where(region.contains(uv), h, np.nan)
        h_all[use] = h
    gaps = []
    h_gaps = h_all.reshape(len(passes) - 1, int(samples))     # every gap has `samples` columns
    for i, ((wa, sa, pa), (wb, sb, pb)) in enumerate(zip(passes, passes[1:])):
        h = h_gaps[i]
        vals = [float(np.nanmax(h))] if np.any(np.isfinite(h)) else []
        valid = ok_list[i]
        if boundary and region is not None and not valid.all():
            hu = uncovered_scallop(surface, direction, wa, wb, SegmentSet(*sa), SegmentSet(*sb), R,
                                   t_list[i][~valid], region)
            if hu is not None:
                vals.append(hu)
        gaps.append(max(vals) if vals else np.nan)
    g = np.asarray(gaps, float)
    hmax = float(np.nanmax(g)) if np.any(np.isfinite(g)) else 0.0
    return (hmax, g) if per_gap else hmax


def _check_positive(name, value):
    try:
        return positive(name, value)
    except Exception as exc:  # re-raise as the tolerance family
        raise ToleranceError(str(exc)) from None
