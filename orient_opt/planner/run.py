"""The planning pipeline: a :class:`~orient_opt.job.Job` in, a :class:`Plan` out.

Stages (timings in ``Plan.timings``)::

    surface      tool, machine, setup frame and the NURBS part surface
    toolpath     cutter-contact points on iso-parametric passes (chord, scallop)
    axes         nominal tool axes: surface normals + lead/tilt; their tips
    kinematics   both inverse branches, branch/wrap selection, singular cone
    collision    the part's meshes and the tool's checker; nominal poses checked
    smoothing    smoothing of the rotary sequences with collision avoidance
    densify      intermediate poses until the nonlinear error is within tolerance
                 (smoothing and densify run again while poses or moves collide)
    feed         time-optimal feed schedule under every axis limit
    verify       final collision check of the poses and the moves between them
    metrics      DESIGN.md §8 metrics of the plan and of the baselines

The plan is verified with exact geometry after the fact; a plan with collisions,
limit violations or unreachable poses gets ``status = "infeasible"`` and the
reasons, never a silent G-code file.
"""

from __future__ import annotations

import time
import warnings
from contextlib import contextmanager

import numpy as np

from ..feed import schedule_with_breaks
from .collide import Collider, load_part
from .baselines import start_baselines
from .evaluate import feed_series, measure_methods, rotary_series, start_surface_measures, verify
from .frame import Frame
from .plan import Plan
from .replan import flags_at, plan_poses
from .stages import make_toolpath, nominal_poses, operation_of_job, select_joints

__all__ = ["plan", "plan_and_collider"]


class _Stages:
    """Stage timer with an optional progress bar (tqdm, on stderr)."""

    NAMES = ("surface", "toolpath", "axes", "kinematics", "collision", "smoothing", "densify",
             "feed", "verify", "metrics")

    def __init__(self, progress: bool):
        self.timings: dict[str, float] = {}
        self._t0 = time.perf_counter()
        self._bar = None
        if progress:
            from tqdm import tqdm
            self._bar = tqdm(total=len(self.NAMES), desc="plan", unit="stage", leave=True,
                             bar_format="{desc:<22} {bar:20} {n_fmt}/{total_fmt} [{elapsed}]{postfix}")
        self._shown = -1

    @contextmanager
    def __call__(self, name: str):
        if self._bar is not None:
            self._bar.set_description_str(f"plan: {name}")
            self._bar.set_postfix_str("", refresh=False)
            self._shown = -1
        from ..parallel import timeline
        t = time.perf_counter()
        try:
            with timeline.span(name, "stage"):
                yield
        finally:
            first = name not in self.timings
            self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t
            if self._bar is not None and first:
                self._bar.update(1)

    def fraction(self, done: float) -> None:
        """Progress inside the running stage (0..1), shown as a percentage."""
        pct = int(100 * done)
        if self._bar is not None and pct != self._shown:
            self._shown = pct
            self._bar.set_postfix_str(f"{pct}%", refresh=True)

    def close(self) -> dict:
        """Stop; returns stage -> seconds, plus ``total``."""
        if self._bar is not None:
            self._bar.set_description_str("plan: done")
            self._bar.close()
        return {**self.timings, "total": time.perf_counter() - self._t0}


def plan(job, *, progress: bool = False, workers: int | None = None, cluster: str | None = None,
         executor=None) -> Plan:
    """Plan a job end to end.

    Parameters
    ----------
    job : Job
        From :func:`orient_opt.load_job`.
    progress : bool
        Show a progress bar of the stages on stderr.
    workers : int, optional
        Processes for the per-pass and per-pose work (:mod:`orient_opt.parallel`);
        default ``$ORIENT_OPT_WORKERS``, else the machine's cores; 1 is the serial
        path. The plan is the same at any count.
    cluster : str, optional
        A Dask scheduler address (``tcp://host:port``) to run that work on instead.
    executor : orient_opt.parallel.Executor, optional
        An executor to use (and leave open) instead of making one.

    Returns
    -------
    Plan
        ``status`` is ``"ok"`` or ``"infeasible"`` (with ``reasons``); bad input
        raises an :class:`~orient_opt.errors.OrientOptError`, the cheap checks
        (:meth:`~orient_opt.job.Job.preflight`) before any stage runs.
    """
    return plan_and_collider(job, progress=progress, workers=workers, cluster=cluster, executor=executor)[0]


def plan_and_collider(job, *, progress: bool = False, workers: int | None = None, cluster: str | None = None,
                      executor=None) -> tuple[Plan, Collider | None]:
    """:func:`plan`, also returning the plan's :class:`~orient_opt.planner.collide.Collider`
    (None without a collision check): the links of a job are checked against it (the same
    part, fixtures, tool, machine and margins), so the part's checker is built once."""
    job.preflight()                   # every cheap check before any work
    from .. import parallel
    if executor is not None:
        if parallel.current() is executor:
            # inside the caller's use of it (a job's operations): the checker the workers
            # share lives until the caller's scope ends, after the links are checked
            return _plan(job, progress)
        with parallel.use(executor):
            return _plan(job, progress)
    with parallel.make_executor(workers=workers, cluster=cluster) as ex, parallel.use(ex):
        return _plan(job, progress)


def _plan(job, progress: bool) -> tuple[Plan, Collider | None]:
    stage = _Stages(progress)
    with stage("surface"):
        frame = Frame.of_job(job)
        op = operation_of_job(job, frame)
    with stage("toolpath"):
        tp = make_toolpath(op, progress=stage.fraction)
    # work that needs only the toolpath, or only the checked nominal poses, is started as
    # soon as they exist: a pool runs it beside the stages in between (the serial path
    # in the metrics stage, when its result is asked for)
    surface = start_surface_measures(op, tp)
    nominal, reasons = nominal_joint_poses(op, tp, frame, stage)
    collider, info = None, {"components": [], "before": {}, "after": {}, "poses": []}
    nominal_report = None
    with stage("collision"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            part = load_part(job, op.surface)
        notes = list(dict.fromkeys(str(w.message) for w in caught))   # plan.json "warnings"
        for w in caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if part is not None:
            collider = Collider.build(part, op.tool, op.machine, frame, job.spec.collision)
            nominal_report = collider.check(nominal.tips, nominal.tool_axes, distances=False)
            info.update(collider.record(nominal_report))
    baselines = start_baselines(op, nominal, frame, collider, nominal_report)
    planned = plan_poses(op, nominal, frame, collider, stage)
    reasons += planned.reasons
    retract = flags_at(planned.source_index, nominal.breaks)
    sched, ver, collides = feed_and_verify(op.machine, planned, retract, op.feed.feed_mm_min, collider, info,
                                           stage)
    reasons += collides
    with stage("metrics"):
        base_poses = {}
        metrics, base, rotary, feeds = measure_methods(op, planned.joints, planned.tips, planned.tool_axes, retract,
                                                       toolpath=tp, collision=ver.counts, schedule=sched,
                                                       nominal=nominal, surface=surface, baselines=baselines,
                                                       poses_out=base_poses)
        if metrics.get("limit_violations"):
            reasons.append(f"{metrics['limit_violations']} poses violate a joint limit")
    series = {"s_mm": nominal.s.tolist(),
              "methods": {"optimized": rotary_series(op.machine, planned.rotary_cc), **rotary},
              "feed": {"optimized": feed_series(planned.tips, sched), **feeds},
              "clearance_mm": ver.clearance_mm, "clearance_index": ver.clearance_index,
              "clearance_components_mm": ver.clearance_components}
    return Plan(job_name=job.name, machine=op.machine, tool=op.tool, status="ok" if not reasons else "infeasible",
                reasons=reasons, joints=planned.joints, tip=planned.tips, tool_axes=planned.tool_axes,
                cc_points=frame.points_to_table(_interpolate(tp.cc_points, planned.source_index)),
                pass_index=np.asarray(tp.pass_index)[_lower(planned.source_index, len(tp.cc_points))],
                retract_before=retract, inserted=planned.inserted,
                block_times=np.asarray(sched.block_times, float), feed_mm_min=op.feed.feed_mm_min,
                metrics=metrics, baselines=base, timings=stage.close(), collision=info, series=series,
                smoothing=planned.smoothing, warnings=notes, dialect=job.spec.output.dialect,
                tool_number=job.spec.output.tool_number, program_options=op.program,
                part_mesh=None if part is None else frame.place(part.mesh), baseline_poses=base_poses), collider


def nominal_joint_poses(op, toolpath, frame, stage):
    """The axes and kinematics stages: the nominal poses of ``toolpath`` with their
    selected joints, and the reasons of the poses no inverse branch reaches.

    Returns
    -------
    nominal : Poses
        With ``joints`` (N, 5) set.
    reasons : list of str
    """
    with stage("axes"):
        nominal = nominal_poses(op, toolpath, frame)
    with stage("kinematics"):
        sel = select_joints(op, nominal)
        nominal = nominal.with_joints(sel.joints)
    return nominal, _unreachable_reasons(sel.unreachable)


def feed_and_verify(machine, planned, retract, feeds, collider, info: dict, stage):
    """The feed and verify stages of the planned poses.

    Parameters
    ----------
    machine : Machine
    planned : Planned
    retract : (N,) bool
        Poses the tool retracts before.
    feeds : float or (N-1,) float
        Programmed tip feed, mm/min.
    collider : Collider or None
    info : dict
        The plan's ``collision`` record: ``after`` and ``poses`` set here.
    stage : _Stages

    Returns
    -------
    schedule : FeedSchedule
    verified : Verified
    reasons : list of str
        The collisions that remain.
    """
    with stage("feed"):
        sched = schedule_with_breaks(machine, planned.joints, planned.tips, feeds, retract)
    with stage("verify"):
        ver = verify(collider, planned.tips, planned.tool_axes, planned.joints, retract, planned.inserted,
                     pose_report=planned.pose_report, colliding_moves=planned.colliding_moves)
        info.update(after=ver.after, poses=ver.poses)
        return sched, ver, _collision_reasons(ver.counts)


def _unreachable_reasons(unreachable) -> list[str]:
    if not np.any(unreachable):
        return []
    bad = np.flatnonzero(unreachable)
    return [f"{bad.size} poses have no joint solution within the limits (first: {bad[:5].tolist()})"]


def _collision_reasons(counts: dict) -> list[str]:
    out = []
    if counts["collisions"]:
        out.append(f"{counts['collisions']} poses still collide after avoidance")
    if counts["collision_moves"]:
        out.append(f"{counts['collision_moves']} moves between poses collide")
    return out


def _lower(idx, n):
    return np.clip(np.floor(idx).astype(int), 0, n - 1)


def _interpolate(points, idx):
    """``points (N, 3)`` linearly interpolated at fractional indices ``idx (M,)``."""
    lo = _lower(idx, len(points))
    hi = np.clip(lo + 1, 0, len(points) - 1)
    w = (np.asarray(idx, float) - lo)[:, None]
    return points[lo] * (1 - w) + points[hi] * w
