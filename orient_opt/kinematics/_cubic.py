"""The rotary interpolants of densification, without importing ``scipy.interpolate``.

``scipy.interpolate``'s package import pulls in ``scipy.optimize`` and ``scipy.fft``
(its spline fitting), the largest share of a cold surface plan's imports, while
densification needs only two interpolants of the smoothed rotary sequence:

* :func:`not_a_knot` -- the C2 cubic spline through the points with not-a-knot ends,
  ``scipy.interpolate.CubicSpline(x, y, axis=0, bc_type="not-a-knot")``;
* :func:`linear` -- the piecewise-linear interpolant,
  ``scipy.interpolate.interp1d(x, y, axis=0)`` (no extrapolation).

Both are computed with scipy's arithmetic, operation for operation (the slopes
solve the same tridiagonal system with ``scipy.linalg.solve_banded``; the cubic
pieces are evaluated term by term in powers of the local coordinate), so they
return the same bits (``tests/test_kinematics_cubic.py`` compares them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PiecewiseCubic", "not_a_knot", "Linear", "linear"]


@dataclass(frozen=True, eq=False)
class PiecewiseCubic:
    """``y(t) = c0 s^3 + c1 s^2 + c2 s + c3`` on ``[x_i, x_{i+1})``, ``s = t - x_i``.

    Attributes
    ----------
    x : (n,) float
        Breakpoints, strictly increasing.
    c : (4, n - 1, k) float
        Coefficients, highest power first.
    """

    x: np.ndarray
    c: np.ndarray

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Values ``(m, k)`` at ``t (m,)``; the end pieces extend beyond the breakpoints."""
        t = np.ascontiguousarray(np.asarray(t, dtype=np.float64).ravel())
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, len(self.x) - 2)
        s = (t - self.x[i])[:, None]
        c = self.c[:, i]
        s2 = s * s
        return (((0.0 + c[3]) + c[2] * s) + c[1] * s2) + c[0] * (s2 * s)


def _as_samples(x, y, minimum: int):
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim != 1 or len(x) < minimum:
        raise ValueError(f"x must be 1-D with at least {minimum} points; received shape {x.shape}")
    if y.ndim != 2 or len(y) != len(x):
        raise ValueError(f"y must have shape ({len(x)}, k); received {y.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("x and y must be finite")
    dx = np.diff(x)
    if np.any(dx <= 0):
        raise ValueError("x must be strictly increasing")
    return x, y, dx


def not_a_knot(x: np.ndarray, y: np.ndarray) -> PiecewiseCubic:
    """The not-a-knot cubic spline through ``(x_i, y_i)``.

    Parameters
    ----------
    x : (n,) float, n >= 4
        Strictly increasing.
    y : (n, k) float

    Returns
    -------
    PiecewiseCubic

    Notes
    -----
    The first derivatives ``m_i`` solve the tridiagonal system of C2 continuity at the
    inner points, ``dx_i m_{i-1} + 2 (dx_{i-1} + dx_i) m_i + dx_{i-1} m_{i+1} =
    3 (dx_i slope_{i-1} + dx_{i-1} slope_i)``, closed by continuity of the third
    derivative at ``x_1`` and ``x_{n-2}`` (not-a-knot); each piece is then the cubic
    Hermite interpolant of its end values and derivatives.
    """
    from scipy.linalg import solve_banded

    x, y, dx = _as_samples(x, y, 4)
    n = len(x)
    dxr = dx.reshape(-1, 1)
    slope = np.diff(y, axis=0) / dxr
    A = np.zeros((3, n))
    b = np.empty(y.shape, dtype=y.dtype)
    A[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
    A[0, 2:] = dx[:-1]
    A[-1, :-2] = dx[1:]
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    A[1, 0] = dx[1]
    A[0, 1] = x[2] - x[0]
    d = x[2] - x[0]
    b[0] = ((dxr[0] + 2 * d) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d
    A[1, -1] = dx[-2]
    A[-1, -2] = x[-1] - x[-3]
    d = x[-1] - x[-3]
    b[-1] = (dxr[-1] ** 2 * slope[-2] + (2 * d + dxr[-1]) * dxr[-2] * slope[-1]) / d
    m = solve_banded((1, 1), A, b.reshape(n, -1), overwrite_ab=True, overwrite_b=True,
                     check_finite=False).reshape(b.shape)
    t = (m[:-1] + m[1:] - 2 * slope) / dxr
    c = np.stack((t / dxr, (slope - m[:-1]) / dxr - t, m[:-1], y[:-1]))
    return PiecewiseCubic(x=np.ascontiguousarray(x), c=c)


@dataclass(frozen=True, eq=False)
class Linear:
    """Piecewise-linear interpolant of ``(x_i, y_i)`` on ``[x_0, x_{n-1}]``.

    Attributes
    ----------
    x : (n,) float
    y : (n, k) float
    """

    x: np.ndarray
    y: np.ndarray

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Values ``(m, k)`` at ``t (m,)``; a ``ValueError`` outside ``[x_0, x_{n-1}]``."""
        t = np.asarray(t, dtype=np.float64).ravel()
        if len(t) and (t.min() < self.x[0] or t.max() > self.x[-1]):
            raise ValueError(f"t must lie in [{self.x[0]}, {self.x[-1]}]; received "
                             f"{t.min()} .. {t.max()}")
        hi = np.searchsorted(self.x, t).clip(1, len(self.x) - 1).astype(int)
        lo = hi - 1
        x_lo = self.x[lo]
        slope = (self.y[hi] - self.y[lo]) / (self.x[hi] - x_lo)[:, None]
        return slope * (t - x_lo)[:, None] + self.y[lo]


def linear(x: np.ndarray, y: np.ndarray) -> Linear:
    """The piecewise-linear interpolant through ``(x_i, y_i)``, ``x (n,)`` strictly
    increasing with ``n >= 2``, ``y (n, k)``."""
    x, y, _ = _as_samples(x, y, 2)
    return Linear(x=x, y=y)
