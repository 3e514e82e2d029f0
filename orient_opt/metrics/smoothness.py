"""Rotary smoothness over tip arc length (DESIGN.md §8).

The k-th derivative of an angle sequence sampled at non-uniform arc lengths is
estimated by the Newton divided difference ``k! * f[s_i, ..., s_{i+k}]`` over each
window of ``k + 1`` consecutive poses.  It is exact for polynomials of degree ``<= k``
and, for degree ``k + 1``, equals the derivative at the mean of the window's nodes
(the mean-value form of divided differences).  Windows that straddle a break
(a retract between passes) or contain two poses at the same arc length are skipped.
"""

from __future__ import annotations

from math import factorial

import numpy as np

from .._validate import as_breaks, as_float_array, positive
from ..errors import ShapeError

__all__ = ["divided_differences", "rotary_smoothness", "rotary_smoothness_time", "segment_ids"]

_ORDER_NAMES = ((1, "velocity"), (2, "acceleration"), (3, "jerk"))


def segment_ids(n: int, breaks=None) -> np.ndarray:
    """``(n,) int`` segment number of each pose; a break at pose ``i`` starts a new one.

    ``breaks[i]`` is True where the tool retracts before pose ``i`` (the
    ``Toolpath.engaged_break`` convention); ``breaks[0]`` is irrelevant.
    """
    if breaks is None:
        return np.zeros(n, int)
    b = as_breaks(n, breaks).copy()
    b[:1] = False
    return np.cumsum(b)


def divided_differences(y, s, k: int, breaks=None, min_ds: float = 1e-9) -> np.ndarray:
    """``k!``-scaled Newton divided differences of ``y`` over ``s`` (derivative estimates).

    Parameters
    ----------
    y : (N,) float
        Samples (e.g. an angle in any unit).
    s : (N,) float
        Non-decreasing abscissae (arc length, time).
    k : int
        Order, ``k >= 1``.
    breaks : (N,) bool, optional
        True where a new segment starts; windows across segments are NaN.
    min_ds : float
        Windows spanning ``<= min_ds`` (repeated abscissae) are NaN.

    Returns
    -------
    (N - k,) float
        ``k! f[s_i, ..., s_{i+k}]`` for each window ``i`` (NaN where skipped); empty
        when ``N <= k``.
    """
    y = np.asarray(y, float)
    s = np.asarray(s, float)
    n = len(y)
    if k < 1:
        raise ValueError(f"k must be >= 1; received {k}")
    if n <= k:
        return np.empty(0)
    d = y.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        for j in range(1, k + 1):   # k <= 3 recursion levels, each vectorised over windows
            span = s[j:] - s[:-j]
            d = np.where(span > min_ds, (d[1:] - d[:-1]) / np.where(span > min_ds, span, 1.0), np.nan)
    seg = segment_ids(n, breaks)
    d = np.where(seg[k:] == seg[:-k], d, np.nan)
    return d * factorial(k)


def rotary_smoothness(rotary, s, letters=("a", "c"), breaks=None, min_ds: float = 1e-9) -> dict:
    """Max and RMS of the first three arc-length derivatives of the rotary angles.

    Parameters
    ----------
    rotary : (N, 2) float
        Rotary joint values in radians (unwrapped).
    s : (N,) float
        Tip arc length in mm (non-decreasing).
    letters : tuple of 2 str
        Key prefixes, e.g. ``("a", "c")`` (``machine.axis_names[3:5]`` lowercased).
    breaks : (N,) bool, optional
        True where the tool retracts before pose ``i``; no difference spans a break.
    min_ds : float
        Windows spanning ``<= min_ds`` mm of tip path are skipped.

    Returns
    -------
    dict
        ``{l}_velocity_max``, ``{l}_acceleration_max``, ``{l}_jerk_max`` (deg/mm,
        deg/mm², deg/mm³, of the absolute value) and the same with ``_rms``, for each
        letter ``l``; plain floats, ``None`` when no window is valid.
    """
    r = as_float_array("rotary", rotary, shape=(None, 2))
    n = len(r)
    sv = as_float_array("s", s, shape=(n,))
    if n > 1 and np.any(np.diff(sv) < -1e-12):
        i = int(np.flatnonzero(np.diff(sv) < -1e-12)[0])
        raise ShapeError(f"s must be non-decreasing (tip arc length); received s[{i + 1}]={sv[i + 1]:g} "
                         f"< s[{i}]={sv[i]:g}")
    if len(letters) != 2:
        raise ShapeError(f"letters must name the two rotary axes; received {letters!r}")
    positive("min_ds", min_ds, allow_zero=True)
    return _smoothness(r, sv, letters, breaks, min_ds, ("", "", ""))


def _smoothness(r, sv, letters, breaks, min_ds, suffixes) -> dict:
    deg = np.degrees(r)
    out: dict = {}
    for col, letter in enumerate(letters):
        letter = str(letter).lower()
        for (k, name), suf in zip(_ORDER_NAMES, suffixes):
            d = np.abs(divided_differences(deg[:, col], sv, k, breaks, min_ds))
            d = d[np.isfinite(d)]
            out[f"{letter}_{name}_max{suf}"] = float(d.max()) if d.size else None
            out[f"{letter}_{name}_rms{suf}"] = float(np.sqrt(np.mean(d**2))) if d.size else None
    return out


def rotary_smoothness_time(rotary, times, letters=("a", "c"), breaks=None, min_dt: float = 1e-9) -> dict:
    """The same divided-difference rates per time, over the pose times of a feed schedule.

    Parameters
    ----------
    rotary : (N, 2) float
        Rotary joint values (rad).
    times : (N,) float
        ``FeedSchedule.times`` (s), non-decreasing.
    letters, breaks
        As in :func:`rotary_smoothness`.
    min_dt : float
        Windows spanning ``<= min_dt`` s (zero-time duplicate blocks) are skipped.

    Returns
    -------
    dict
        ``{l}_velocity_max_deg_s``, ``{l}_acceleration_max_deg_s2``,
        ``{l}_jerk_max_deg_s3`` and the ``_rms`` companions (e.g.
        ``a_velocity_rms_deg_s``).  These are rates between poses (block averages), so
        they stay below the axis limits; the in-block extremes are the schedule's.
    """
    r = as_float_array("rotary", rotary, shape=(None, 2))
    tv = as_float_array("times", times, shape=(len(r),))
    if len(tv) > 1 and np.any(np.diff(tv) < -1e-12):
        raise ShapeError("times must be non-decreasing (FeedSchedule.times)")
    return _smoothness(r, tv, letters, breaks, min_dt, ("_deg_s", "_deg_s2", "_deg_s3"))
