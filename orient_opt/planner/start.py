"""The program's start from a known machine position (job ``links.start = "home"``).

The post's safe start assumes nothing about where the machine stands: it lifts the
spindle to the safe plane, turns the rotaries there, traverses and comes down.  A
machine that is homed before every cycle stands at a known position, from which one
rapid reaches the first approach point (what CAM programs do after their own homing).
That rapid is checked here like a link (:mod:`orient_opt.links`): every sample of both
interpolations a controller may use, joint-linear and tip-linear, against the joint
limits and, with a part mesh, for collisions.  A colliding start, or one leaving the
limits, falls back to the safe start; without a part mesh it is used unchecked and the
record says so.
"""

from __future__ import annotations

import numpy as np

__all__ = ["start_link", "start_options", "approach_joints"]


def approach_joints(machine, pose: np.ndarray, retract: float | None = None) -> np.ndarray:
    """(5,) joints of the post's approach point of ``pose`` (``retract`` mm up its tool axis,
    the post's default distance when None)."""
    from ..post import ProgramData
    d = ProgramData.__dataclass_fields__["retract"].default if retract is None else float(retract)
    q = np.asarray(pose, float).reshape(1, 5)
    tip, axis = machine.forward(q)
    return np.asarray(machine.joints_from_rotary(tip + d * axis, q[:, 3:5]), float).reshape(5)


def start_link(job, machine, collider, first_pose: np.ndarray) -> dict:
    """The record of the start from ``links.home`` to the approach point of ``first_pose``.

    Returns
    -------
    dict
        ``from`` (``"home"``), ``home`` (the job's joints, mm and deg), ``joints`` (mm, rad),
        ``checked`` (a part was there to check against), ``samples``, ``within_limits``,
        ``colliding_samples`` (None unchecked), ``used`` (the program starts there) and
        ``note``.
    """
    from ..links import _counts, _move_samples
    spec = job.spec.links
    home = np.asarray(spec.home, float)
    q0 = np.r_[home[:3], np.radians(home[3:])]
    q1 = approach_joints(machine, first_pose)
    opts = spec.to_options()
    n = _counts(machine, q0[None], q1[None], opts, coarse=False)
    tips, axes, _, qs = _move_samples(machine, q0[None], q1[None], n, end=True)
    inside = bool(np.all(machine.within_limits(np.vstack([q0[None], qs]))))
    hits = None
    if collider is not None and inside:
        rep = collider.check(tips, axes, distances=False, contacts=False, first_hit=True)
        hits = int(np.count_nonzero(rep.pose_in_collision))
    used = inside and not hits
    if not inside:
        note = "the rapid from home leaves the joint limits: the safe start instead"
    elif hits:
        note = f"the rapid from home collides at {hits} of {len(tips)} samples: the safe start instead"
    elif collider is None:
        note = "no collision check was possible (no part mesh): the rapid from home is not checked"
    else:
        note = "the rapid from home is clean"
    return {"from": "home", "home": home.tolist(), "joints": q0.tolist(), "checked": collider is not None,
            "samples": int(len(tips)), "within_limits": inside, "colliding_samples": hits, "used": used,
            "note": note}


def start_options(record: dict | None) -> dict:
    """The :class:`~orient_opt.post.ProgramData` keywords of a start record (none for the
    safe start)."""
    if not record or not record.get("used"):
        return {}
    return {"start_joints": np.asarray(record["joints"], float)}
