"""The baselines' work, started as soon as the nominal poses are checked.

A baseline (DESIGN.md §8: ``normals``, ``moving-average``, ``uniform``) depends only
on the operation and its nominal poses, never on the smoothed plan, so its
measurement is submitted as tasks right after the collision stage: on a process pool
they run while this process smooths, densifies and verifies the plan (the serial path
runs them in the metrics stage, when their results are asked for). The ``normals``
and ``moving-average`` baselines are three tasks each, of similar size (their poses
are rebuilt from the nominal ones in each): the collision counts, the motion metrics
(feed schedule, :func:`~orient_opt.metrics.compute_metrics`) and the controller model,
so that the tasks left at the end of the metrics stage are small; the ``uniform``
baseline, whose own toolpath every part would rebuild, is one task, submitted first.
Each part is the serial computation, joined as :func:`~.evaluate.method_metrics`
joins it, so the metrics are the same wherever the parts run.
"""

from __future__ import annotations

import dataclasses

from .stages import Poses, make_toolpath, nominal_poses, select_joints, tips_for_axes

__all__ = ["BASELINES", "start_baselines", "baseline_poses", "collect_baselines"]

#: The baselines in the order of ``plan.json`` ``baselines``.
BASELINES = ("normals", "moving-average", "uniform")
#: The parts of the ``normals`` and ``moving-average`` baselines' measurement.
PARTS = ("collisions", "motion", "controller")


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


def _schedule(op, poses):
    from ..feed import schedule_with_breaks
    return schedule_with_breaks(op.machine, poses.joints, poses.tips, op.feed.feed_mm_min, poses.breaks)


def _uniform_task(item):
    """The ``uniform`` baseline measured: ``(poses, metrics, feed series)``."""
    from . import evaluate
    _, op, _, frame, n_points, collider, _ = item
    poses = baseline_poses("uniform", op, None, frame, n_points)
    counts = evaluate._collision_counts(collider, poses)
    sched = _schedule(op, poses)
    met = evaluate.method_metrics(op, poses.joints, poses.tips, poses.tool_axes, poses.breaks,
                                  toolpath=poses.toolpath, collision=counts, schedule=sched)
    return poses, met, evaluate.feed_series(poses.tips, sched)


def _part_task(item):
    """One part of the ``normals`` or ``moving-average`` baseline's measurement:
    ``collisions`` (the counts), ``motion`` (``(tips, axes, joints)`` of a
    ``moving-average``, else None; the metrics without collisions and controller; the
    feed series) or ``controller`` (:func:`~.evaluate.controller_model`)."""
    from . import evaluate
    part, name, op, nominal, frame, collider, report = item
    poses = baseline_poses(name, op, nominal, frame)
    if part == "collisions":
        return evaluate._collision_counts(collider, poses, report if name == "normals" else None)
    sched = _schedule(op, poses)
    if part == "controller":
        return evaluate.controller_model(op, poses.joints, poses.tips, poses.tool_axes, poses.breaks, sched)
    met = evaluate.motion_metrics(op, poses.joints, poses.tips, poses.tool_axes, poses.breaks,
                                  toolpath=poses.toolpath, collision=None, schedule=sched)
    back = (poses.tips, poses.tool_axes, poses.joints) if name == "moving-average" else None
    return back, met, evaluate.feed_series(poses.tips, sched)


def _with_checker(checker, item):
    """``item`` with the collider's checker from the executor's shared objects."""
    *head, collider, report = item
    return (*head, dataclasses.replace(collider, checker=checker), report)


def _uniform_task_shared(checker, item):
    return _uniform_task(_with_checker(checker, item))


def _part_task_shared(checker, item):
    return _part_task(_with_checker(checker, item))


def start_baselines(op, nominal: Poses, frame, collider=None, nominal_report=None) -> dict:
    """Submit every baseline's measurement to the executor in use.

    Parameters
    ----------
    op : Operation
    nominal : Poses
        The nominal poses, with joints.
    frame : Frame
    collider : Collider, optional
        The operation's; on a pool its checker goes to the tasks that count
        collisions as the executor's shared object (each worker's own copy), not
        inside every task.
    nominal_report : CollisionReport, optional
        The collision stage's check of the nominal poses (the ``normals`` baseline's,
        but for the poses its joints move off the nominal axes).

    Returns
    -------
    dict
        name -> part -> :class:`~orient_opt.parallel.executors.Task` (see
        :func:`collect_baselines`), in :data:`BASELINES` order: ``uniform`` -> ``run``,
        the others -> each of :data:`PARTS`. Submitted largest first (``uniform``), the
        collision counts before the other parts (in reverse baseline order, so the
        serial path counts them in :data:`BASELINES` order).
    """
    from .. import parallel
    from ..parallel.work import ParallelChecker
    ex = parallel.current()
    shared, light = None, collider
    if collider is not None and isinstance(collider.checker, ParallelChecker):
        shared, light = collider.checker.handle, dataclasses.replace(collider, checker=None)
    n = len(nominal.toolpath.cc_points)
    tasks = {name: {} for name in BASELINES}
    # the uniform baseline needs only the operation and the CC point count
    tasks["uniform"]["run"] = ex.submit(_uniform_task if shared is None else _uniform_task_shared,
                                        ("uniform", op, None, frame, n, light, None), shared=shared,
                                        label="uniform")
    for part in PARTS:
        for name in ("moving-average", "normals"):
            report = nominal_report if name == "normals" else None
            if part == "collisions":
                item = (part, name, op, nominal, frame, light, report)
                tasks[name][part] = ex.submit(_part_task if shared is None else _part_task_shared, item,
                                              shared=shared, label=f"{name} {part}")
            else:
                tasks[name][part] = ex.submit(_part_task, (part, name, op, nominal, frame, None, None),
                                              label=f"{name} {part}")
    return tasks


def collect_baselines(name: str, parts: dict, nominal: Poses) -> tuple[Poses, dict, dict]:
    """A baseline's task values (part -> value, from :func:`start_baselines`) as
    ``(poses, metrics, feed series)``, its poses rebuilt on the nominal ones."""
    from .evaluate import controller_fields, with_collisions
    if name == "uniform":
        return parts["run"]
    back, met, feed = parts["motion"]
    with_collisions(met, parts["collisions"])
    met.update(controller_fields(met, parts["controller"]))
    if name == "normals":
        return nominal, met, feed
    tips, axes, joints = back
    return dataclasses.replace(nominal, tips=tips, tool_axes=axes, joints=joints), met, feed
