"""Densification: poses inserted until the joint interpolation's nonlinear error is in tolerance.

New poses on the great-circle (slerp) interpolation of the tool axis between two
poses would remove the nonlinear error but leave a kink in the rotary angles at every
original pose (the slerp arcs meet at an angle), and a kink spaced by a short block is
a large rotary acceleration and jerk: densification would undo the smoothing.

Here the new poses follow a C2 cubic spline of the *smoothed rotary angles* over the
tip arc length (one spline per engaged segment, i.e. between retracts), and the
cutter pivot (ball centre for a ball end, tip otherwise) moves on the straight chord
between the original poses. The new rotary values then lie on the same smooth curve
the optimizer produced, and every new block is checked again until the nonlinear
error of every engaged block is within the tolerance.

A spline through the smoothed angles is what the controller would follow with
spline interpolation of the rotaries; writing it out as short linear blocks is the
G1-only equivalent. No library offers this planner-specific step; the interpolation
is scipy's not-a-knot ``CubicSpline`` (``interp1d`` below four points), computed by
:mod:`._cubic` with the same arithmetic so a plan does not import ``scipy.interpolate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_float_array
from ..errors import InputError
from .inputs import check_tip
from .nonlinear import nonlinear_error

__all__ = ["Densified", "densify"]


@dataclass(frozen=True)
class Densified:
    """Result of :func:`densify`.

    Attributes
    ----------
    tip : (M, 3) float
        Tool tips (machine's workpiece/table frame).
    axis : (M, 3) float
        Unit tool axes, ``machine.forward(joints)`` exactly.
    joints : (M, 5) float
    source_index : (M,) float
        Fractional index into the original poses (integers for the originals).
    rounds : int
        Refinement rounds used.
    max_error_mm : float
        Largest nonlinear tip error of an engaged block after densification.
    """

    tip: np.ndarray
    axis: np.ndarray
    joints: np.ndarray
    source_index: np.ndarray
    rounds: int
    max_error_mm: float


def _segments(n: int, breaks) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` index ranges between retracts."""
    b = np.zeros(n, bool) if breaks is None else np.asarray(breaks, bool)
    starts = np.flatnonzero(b[1:]) + 1
    edges = np.concatenate([[0], starts, [n]])
    return [(int(a), int(c)) for a, c in zip(edges[:-1], edges[1:]) if c > a]


class _Curve:
    """Rotary spline and pivot chord of one engaged segment, evaluated at fractional index."""

    def __init__(self, s, rotary, pivot):
        from ._cubic import linear, not_a_knot      # scipy.interpolate's, without its import

        self.s = s
        self.pivot = pivot
        self.rotary = rotary
        # strictly increasing knots: drop zero-length steps for the spline only
        keep = np.concatenate([[True], np.diff(s) > 1e-12])
        sk, rk = s[keep], rotary[keep]
        if len(sk) >= 4:
            self.spline = not_a_knot(sk, rk)
        elif len(sk) >= 2:
            self.spline = linear(sk, rk)
        else:
            self.spline = None

    def at(self, u: np.ndarray):
        """Rotary ``(m, 2)`` and pivot ``(m, 3)`` at local fractional indices ``u (m,)``."""
        i = np.clip(np.floor(u).astype(int), 0, len(self.s) - 1)
        j = np.minimum(i + 1, len(self.s) - 1)
        w = (u - i)[:, None]
        piv = self.pivot[i] * (1 - w) + self.pivot[j] * w
        if self.spline is None:
            return self.rotary[i].copy(), piv
        s = self.s[i] * (1 - w[:, 0]) + self.s[j] * w[:, 0]
        rot = np.asarray(self.spline(s), float)
        exact = w[:, 0] == 0.0                      # original poses keep their values exactly
        rot[exact] = self.rotary[i[exact]]
        return rot, piv


def densify(machine, tip, rotary, s, tol: float, breaks=None, *, pivot_offset: float = 0.0,
            samples: int = 16, max_rounds: int = 10, max_points: int | None = None) -> Densified:
    """Insert poses on the rotary spline until every block's nonlinear error <= ``tol``.

    Parameters
    ----------
    machine : Machine
        Needs ``joints_from_rotary``, ``axis_from_rotary``, ``forward``.
    tip : (N, 3) float
        Tool tips of the planned poses (machine's workpiece frame), mm.
    rotary : (N, 2) float
        Smoothed rotary angles (rad, unwrapped).
    s : (N,) float
        Tip arc length (mm), non-decreasing within each segment.
    tol : float
        Nonlinear tip error tolerance (mm, DESIGN.md §8), > 0.
    breaks : (N,) bool, optional
        True where the tool retracts before pose i (no block across it is refined).
    pivot_offset : float
        Distance from the tip along the axis of the point that moves on the chord
        (the ball radius for a ball end: its centre stays on the CL chord).
    samples : int
        Samples per block for the nonlinear error.
    max_rounds : int
        Refinement rounds; each splits a block in ``ceil(sqrt(err / tol))`` parts.
    max_points : int, optional
        Stop refining after the round whose pose count exceeds this (default 50 N).

    Returns
    -------
    Densified
    """
    tip = check_tip(tip)
    n = len(tip)
    rotary = as_float_array("rotary", rotary, shape=(n, 2))
    s = as_float_array("s", s, shape=(n,))
    if not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol must be finite and > 0 (mm); received {tol!r}")
    axis0 = machine.axis_from_rotary(rotary)
    pivot = tip + pivot_offset * axis0
    max_points = max_points or 50 * max(n, 1)

    tips_out, joints_out, src_out = [], [], []
    rounds_used, worst = 0, 0.0
    for a, b in _segments(n, breaks):
        curve = _Curve(s[a:b], rotary[a:b], pivot[a:b])
        u = np.arange(b - a, dtype=float)
        for rnd in range(max_rounds + 1):
            rot, piv = curve.at(u)
            ax = machine.axis_from_rotary(rot)
            tp = piv - pivot_offset * ax
            q = machine.joints_from_rotary(tp, rot)
            if len(u) < 2:
                break
            err, _ = nonlinear_error(machine, q, samples=samples)
            bad = err > tol
            if not bad.any() or rnd == max_rounds or len(u) > max_points:
                rounds_used = max(rounds_used, rnd)
                break
            k = np.where(bad, np.ceil(np.sqrt(err / tol)).astype(int), 1)
            k = np.maximum(k, 1)
            # new parameters: for block i, u_i + (j / k_i) (u_{i+1} - u_i), j = 0..k_i-1
            reps = np.repeat(np.arange(len(u) - 1), k)
            first = np.concatenate([[0], np.cumsum(k)[:-1]])
            j = np.arange(reps.size) - np.repeat(first, k)
            du = np.diff(u)
            u = np.concatenate([u[reps] + j / k[reps] * du[reps], [u[-1]]])
        if len(u) >= 2:
            err, _ = nonlinear_error(machine, q, samples=samples)
            worst = max(worst, float(np.max(err)))
        tips_out.append(tp)
        joints_out.append(q)
        src_out.append(u + a)
    joints = np.concatenate(joints_out) if joints_out else np.zeros((0, 5))
    ftip, fax = machine.forward(joints)
    return Densified(tip=ftip, axis=fax, joints=joints, source_index=np.concatenate(src_out),
                           rounds=rounds_used, max_error_mm=worst)
