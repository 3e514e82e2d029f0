"""Compiled corner rounding of the LinuxCNC TP model on table-table machines (numba).

:func:`corner_error_tt` is :func:`orient_opt.feed.lcnc.corner_error` with the
machine's forward kinematics, junction by junction in one loop: the blend's world
points, their tool tips (the tip of ``Machine.forward`` of the table-table
families: ``Rz(-C) (R_tilt(-t) (P - D - g) + D)``), the deviation from the corner's
planned tip and the distance from the origin to that polyline.  The arithmetic is the
numpy path's operation for operation and in the same order (no fast-math, no fused
multiply-add; the dot products summed as numpy's ``einsum`` sums a length-3 axis),
so both give the same bits; the loop only avoids the ``(J, S, 5)`` temporaries, the
second trigonometric pass for the unused tool axes and numpy's per-array overhead.

Only importable with numba installed; :mod:`.lcnc` uses numpy otherwise.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["corner_error_tt"]

# no fastmath: the numpy path's roundings exactly
_JIT = dict(cache=True, nogil=True, error_model="numpy", boundscheck=False)
_DEG = np.pi / 180.0


@numba.njit(inline="always", **_JIT)
def _dot(x0, x1, x2, y0, y1, y2):
    # numpy's einsum over a length-3 axis sums in two lanes: (x0 y0 + x2 y2) + x1 y1
    return (x0 * y0 + x2 * y2) + x1 * y1


@numba.njit(**_JIT)
def corner_error_tt(k, q, w, p, vb1, vb2, a1, ov, s, sense, dg, d, tilt_x, out):
    """``out[j]``: rounding of the corner ``k[j]`` (see the module docstring).

    Parameters
    ----------
    k : (J,) int64
        Blended junctions (between blocks ``k`` and ``k + 1``).
    q : (M+1, 5) float
        World points (mm, deg).
    w : (M, 5) float
        Unit world direction of each block (``diff(q) / L``).
    p : (M+1, 3) float
        Planned tips.
    vb1, vb2, a1, ov : (J,) float
        Blend speeds of the two blocks, the first block's acceleration, the blend's
        duration.
    s : (S,) float
        Fractions of the blend sampled.
    sense : (2,) float
        Rotary senses.
    dg, d : (3,) float
        ``offsets + (0, 0, tool_length)`` and ``offsets``.
    tilt_x : bool
        The tilt axis is X (A/C), else Y (B/C).
    out : (J,) float, written
    """
    ns = s.shape[0]
    c = np.empty((ns, 3))
    for j in range(k.shape[0]):
        kj = k[j]
        for i in range(ns):
            tau = s[i] * ov[j]
            x = vb1[j] - a1[j] * tau
            r = x * x / (2 * a1[j])
            pr = 0.5 * (vb2[j] / ov[j]) * (tau * tau)
            x0 = q[kj + 1, 0] - r * w[kj, 0] + pr * w[kj + 1, 0]
            x1 = q[kj + 1, 1] - r * w[kj, 1] + pr * w[kj + 1, 1]
            x2 = q[kj + 1, 2] - r * w[kj, 2] + pr * w[kj + 1, 2]
            x3 = q[kj + 1, 3] - r * w[kj, 3] + pr * w[kj + 1, 3]
            x4 = q[kj + 1, 4] - r * w[kj, 4] + pr * w[kj + 1, 4]
            t = x3 * _DEG * sense[0]
            ph = x4 * _DEG * sense[1]
            ct, st, cp, sp = math.cos(t), math.sin(t), math.cos(ph), math.sin(ph)
            v0, v1, v2 = x0 - dg[0], x1 - dg[1], x2 - dg[2]
            nst = -st
            if tilt_x:
                u0, u1, u2 = v0, ct * v1 - nst * v2, nst * v1 + ct * v2
            else:
                u0, u1, u2 = ct * v0 + nst * v2, v1, -nst * v0 + ct * v2
            u0, u1, u2 = u0 + d[0], u1 + d[1], u2 + d[2]
            nsp = -sp
            c[i, 0] = (cp * u0 - nsp * u1) - p[kj + 1, 0]
            c[i, 1] = (nsp * u0 + cp * u1) - p[kj + 1, 1]
            c[i, 2] = u2 - p[kj + 1, 2]
        best = np.inf
        for i in range(ns - 1):
            a0, a1_, a2 = c[i, 0], c[i, 1], c[i, 2]
            e0, e1, e2 = c[i + 1, 0] - a0, c[i + 1, 1] - a1_, c[i + 1, 2] - a2
            dd = _dot(e0, e1, e2, e0, e1, e2)
            lam = -_dot(a0, a1_, a2, e0, e1, e2) / (dd if dd > 0 else 1.0)
            if lam < 0.0:
                lam = 0.0
            elif lam > 1.0:
                lam = 1.0
            x0, x1, x2 = a0 + lam * e0, a1_ + lam * e1, a2 + lam * e2
            dist = _dot(x0, x1, x2, x0, x1, x2)
            if dist < best:
                best = dist
        out[j] = math.sqrt(best)
