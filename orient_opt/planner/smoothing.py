"""The smoothing stage: the rotary sequence smoothed, iterated with collision avoidance."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

__all__ = ["Smoothed", "smooth_poses"]


@dataclass(frozen=True)
class Smoothed:
    """The smoothed rotary sequence of :func:`smooth_poses`, its axes and how the
    smoothing went.

    Attributes
    ----------
    rotary : (N, 2) float
        Smoothed rotary angles (rad, unwrapped).
    tool_axes : (N, 3) float
        Their tool axes, table frame.
    info : dict
        The ``plan.json`` ``smoothing`` record (status, solves, avoidance, ...).
    reasons : tuple of str
        Why the smoothed poses cannot be used as they are (empty when they can).
    """

    rotary: np.ndarray
    tool_axes: np.ndarray
    info: dict
    reasons: tuple


class _Solves:
    """The smoothing solves of one avoidance loop and what they leave behind.

    Called with the collision half-spaces, returns the tool axes to check. A failed
    solve after a good one returns the last good solution (avoidance goes on from a
    verified plan) and is remembered as the failure to report.
    """

    def __init__(self, problem, rate_max, backend: str):
        self.problem = problem      # problem(rate_max=, halfspaces=) -> SmoothingProblem
        self.rate_max = rate_max
        self.backend = backend
        self.rate_note = "kept"
        self.result = None
        self.halfspaces: list = []
        self.calls = 0
        self.failed = None

    def _smooth(self, problem):
        """``optimize.smooth``; a backend that raises (a solver's own failure, not bad
        input) becomes a ``solver_error`` result at the nominal joints, so the plan ends
        as a status with the reason, never as an exception."""
        from ..errors import OrientOptError
        from ..optimize import SmoothingResult, smooth
        from ..parallel import timeline
        try:
            with timeline.span("smoothing solve"):
                return smooth(problem, backend=self.backend)
        except OrientOptError:
            raise
        except Exception as exc:  # noqa: BLE001 - any solver failure is reported, not raised
            r = np.asarray(problem.rotary_nominal, float)
            n = len(r)
            return SmoothingResult(
                status="solver_error", reason=f"the {self.backend} backend failed: {type(exc).__name__}: "
                f"{' '.join(str(exc).split())[:300]}", joints=r, tool_axes=np.asarray(problem.axis_nominal, float),
                objective={}, residuals={}, offending_poses=np.arange(n), deviation_deg=np.zeros(n),
                build_time_s=0.0, solve_time_s=0.0, iterations=0, solver_info={"exception": type(exc).__name__},
                backend=self.backend)

    def __call__(self, halfspaces: list) -> np.ndarray:
        problem = self.problem(rate_max=self.rate_max, halfspaces=halfspaces)
        result = self._smooth(problem)
        if result.status != "optimal" and self.rate_max is not None:
            # The per-step rate limits keep the programmed feed achievable; when they
            # cannot hold (a pass sweeping round the pole), drop them: the feed
            # schedule then slows the tool down instead, within every axis limit.
            self.rate_max = None
            self.rate_note = f"rate limits dropped: {result.reason}"
            result = self._smooth(problem.replace(rate_max=None))
        self.calls += 1
        if result.status != "optimal":
            self.failed = result
            if self.result is not None:
                return self.result.tool_axes
        else:
            self.failed = None
        self.result, self.halfspaces = result, halfspaces
        return result.tool_axes


def _problem(op, poses):
    """``problem(rate_max=..., halfspaces=...) -> SmoothingProblem`` of the poses."""
    from ..optimize import SmoothingProblem
    m, sm = op.machine, op.smoothing
    return functools.partial(SmoothingProblem, rotary_nominal=poses.joints[:, 3:5],
                             axis_nominal=poses.tool_axes, s=poses.s, machine=m,
                             weights=sm.weights.to_weights(),
                             rotary_min=m.position_min[3:5], rotary_max=m.position_max[3:5],
                             max_deviation_deg=op.orientation.max_deviation_deg, breaks=poses.breaks,
                             deviation_model=sm.deviation_model)


def smooth_poses(op, poses, collider=None) -> Smoothed:
    """Smooth the rotary sequence of ``poses``, iterated with collision avoidance.

    :meth:`Collider.avoid` drives the loop optimise -> check -> tighten: each round
    the colliding poses get admissible-orientation half-spaces (escape, then cap
    cones) and the smoothing is solved again; poses that no orientation within the
    cone clears are reported unreachable and the rest of the plan is still cleaned.

    Parameters
    ----------
    op : Operation
    poses : Poses
        Nominal poses with their joints.
    collider : Collider, optional
        ``None``: smoothing without a collision check.

    Returns
    -------
    Smoothed
    """
    sm, cone = op.smoothing, op.orientation.max_deviation_deg
    if not sm.enabled:
        return Smoothed(poses.joints[:, 3:5], poses.tool_axes, {"status": "disabled"}, ())
    from ..optimize import rate_limits
    rate_max = rate_limits(op.machine.velocity[3:5], poses.s, op.feed.feed_mm_min, poses.breaks)
    solves = _Solves(_problem(op, poses), rate_max, sm.backend)
    reasons = []
    if collider is None:
        solves([])
        avoid_note = "no collision check"
    else:
        res = collider.avoid(solves, poses.toolpath, op.tool, poses.tool_axes, cone_deg=cone,
                             max_iter=max(sm.iterations - 1, 0))
        avoid_note = res.status
        if res.unreachable:
            u = res.unreachable
            reasons.append(f"{len(u)} poses cannot be cleared within the {cone:g} deg "
                           f"cone (first: pose {u[0].pose}: {u[0].reason})")
    if solves.failed is not None:
        reasons.append(f"smoothing: {solves.failed.status}: {solves.failed.reason}")
    r = solves.result
    info = {"status": r.status, "reason": r.reason, "iterations": r.iterations,
            "build_time_s": r.build_time_s, "solve_time_s": r.solve_time_s, "solves": solves.calls,
            "avoidance": avoid_note, "halfspaces": len(solves.halfspaces), "rate_limits": solves.rate_note,
            "residuals": r.residuals}
    return Smoothed(r.joints, r.tool_axes, info, tuple(reasons))
