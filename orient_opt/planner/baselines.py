"""The baselines' work, started as soon as the nominal poses are checked.

A baseline (DESIGN.md §8: ``normals``, ``moving-average``, ``uniform``) depends only
on the operation and its nominal poses, never on the smoothed plan, so its whole
measurement (its poses, its collision counts, its feed schedule and metrics) is one
task submitted right after the collision stage: on a process pool it runs while this
process smooths, densifies and verifies the plan (the serial path runs it in the
metrics stage, when its result is asked for). Each task is the serial computation of
that baseline, so its metrics are the same wherever it runs.
"""

from __future__ import annotations

import dataclasses

from .stages import Poses, make_toolpath, nominal_poses, select_joints, tips_for_axes

__all__ = ["BASELINES", "start_baselines", "baseline_poses"]

#: The baselines in the order of ``plan.json`` ``baselines``.
BASELINES = ("normals", "moving-average", "uniform")


def baseline_poses(name: str, op, nominal: Poses, frame, n_points: int | None = None) -> Poses:
    """The poses of baseline ``name`` (with joints): ``normals`` are the nominal poses,
    ``moving-average`` their rotary angles filtered (same toolpath), ``uniform`` the
    nominal poses of a uniform-step toolpath of ``n_points`` CC points (its own)."""
    if name == "normals":
        return nominal
    if name == "moving-average":
        from ..optimize.baselines import moving_average
        ma = moving_average(nominal.joints[:, 3:5], op.smoothing.moving_average_window, nominal.breaks)
        ax_ma = op.machine.axis_from_rotary(ma)
        tips_ma = tips_for_axes(op, nominal.toolpath, ax_ma, frame)
        return Poses(toolpath=nominal.toolpath, tips=tips_ma, tool_axes=ax_ma, breaks=nominal.breaks,
                     s=nominal.s, joints=op.machine.joints_from_rotary(tips_ma, ma))
    tpu = make_toolpath(op, strategy="uniform", n_points=n_points)
    poses = nominal_poses(op, tpu, frame)
    return poses.with_joints(select_joints(op, poses).joints)


def _baseline_task(item):
    """One baseline measured: ``(poses or None, metrics, feed series)``; ``poses`` only
    for the ``uniform`` baseline (the others are rebuilt from the nominal poses), the
    ``moving-average`` one as ``(tips, tool_axes, joints)``."""
    from . import evaluate
    name, op, nominal, frame, n_points, collider, report = item
    poses = baseline_poses(name, op, nominal, frame, n_points)
    counts = evaluate._collision_counts(collider, poses, report if name == "normals" else None)
    met, feed = evaluate._metrics_task((op, poses.joints, poses.tips, poses.tool_axes, poses.breaks, poses.toolpath,
                                        counts, None, name == "uniform"))
    if name == "moving-average":
        back = (poses.tips, poses.tool_axes, poses.joints)
    else:
        back = poses if name == "uniform" else None
    return back, met, feed


def _baseline_task_shared(checker, item):
    """:func:`_baseline_task` with the collider's checker from the executor's shared objects."""
    name, op, nominal, frame, n_points, collider, report = item
    collider = dataclasses.replace(collider, checker=checker)
    return _baseline_task((name, op, nominal, frame, n_points, collider, report))


def start_baselines(op, nominal: Poses, frame, collider=None, nominal_report=None) -> dict:
    """Submit every baseline's measurement to the executor in use.

    Parameters
    ----------
    op : Operation
    nominal : Poses
        The nominal poses, with joints.
    frame : Frame
    collider : Collider, optional
        The operation's; on a pool its checker goes to the tasks as the executor's
        shared object (each worker's own copy), not inside every task.
    nominal_report : CollisionReport, optional
        The collision stage's check of the nominal poses (the ``normals`` baseline's,
        but for the poses its joints move off the nominal axes).

    Returns
    -------
    dict
        name -> :class:`~orient_opt.parallel.executors.Task` of ``(poses, metrics,
        feed series)`` (see :func:`collect_baselines`), in :data:`BASELINES` order;
        submitted largest first (``uniform``), so that the pool starts on it.
    """
    from .. import parallel
    from ..parallel.work import ParallelChecker
    ex = parallel.current()
    shared, light = None, collider
    if collider is not None and isinstance(collider.checker, ParallelChecker):
        shared, light = collider.checker.handle, dataclasses.replace(collider, checker=None)
    fn = _baseline_task if shared is None else _baseline_task_shared
    n = len(nominal.toolpath.cc_points)
    tasks = {}
    for name in reversed(BASELINES):
        # the uniform baseline needs only the operation and the CC point count
        item = (name, op, None if name == "uniform" else nominal, frame, n, light,
                nominal_report if name == "normals" else None)
        tasks[name] = ex.submit(fn, item, shared=shared, label=name)
    return {name: tasks[name] for name in BASELINES}


def collect_baselines(name: str, value, nominal: Poses) -> tuple[Poses, dict, dict]:
    """A baseline task's value as ``(poses, metrics, feed series)``, its poses rebuilt on
    the nominal ones."""
    back, met, feed = value
    if name == "normals":
        return nominal, met, feed
    if name == "moving-average":
        tips, axes, joints = back
        return dataclasses.replace(nominal, tips=tips, tool_axes=axes, joints=joints), met, feed
    return back, met, feed
