"""The ``collision`` section of ``plan.json`` built from two :class:`CollisionReport`\\ s."""

from __future__ import annotations

import numpy as np

__all__ = ["collision_summary"]


def _num(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def collision_summary(before, after, pass_index=None, motion_before=None,
                      motion_after=None) -> dict:
    """``{"components", "before", "after", "poses"}`` as the report and plan.json use it.

    Parameters
    ----------
    before, after : CollisionReport
        Checks of the nominal and of the optimised plan (same poses).
    pass_index : (N,) int, optional
        Toolpath pass of each pose.
    motion_before, motion_after : MotionReport, optional
        Adds ``"moves_before"`` / ``"moves_after"`` counts per component.

    Returns
    -------
    dict
        ``poses`` lists every (pose, component) pair in collision before or after,
        sorted by pose then component: ``index``, ``pass``, ``component``,
        ``clearance_mm`` (the optimised plan's clearance when distances were computed,
        else minus the penetration; negative = penetration, ``None`` if unknown),
        ``penetration_mm`` (before), ``resolved`` (clean after optimisation).
    """
    comps = list(before.components)
    out = {"components": comps, "before": before.counts(), "after": after.counts(), "poses": []}
    n_pose = before.in_collision.shape[0]
    passes = np.zeros(n_pose, dtype=int) if pass_index is None else np.asarray(pass_index)
    either = before.in_collision | after.in_collision
    for i, k in zip(*np.nonzero(either)):
        if np.isfinite(after.clearance[i, k]):
            clr = _num(after.clearance[i, k])
        elif after.in_collision[i, k]:
            clr = _num(-after.penetration[i, k])
        elif np.isfinite(before.clearance[i, k]):
            clr = _num(before.clearance[i, k])
        else:
            clr = _num(-before.penetration[i, k])
        out["poses"].append({
            "index": int(i), "pass": int(passes[i]), "component": comps[k],
            "clearance_mm": clr, "penetration_mm": _num(before.penetration[i, k]),
            "resolved": bool(not after.in_collision[i, k]),
        })
    if motion_before is not None:
        out["moves_before"] = motion_before.counts()
    if motion_after is not None:
        out["moves_after"] = motion_after.counts()
    return out
