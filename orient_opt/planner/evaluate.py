"""The last stages: final collision verification, metrics, and the baselines' metrics.

Every method is measured the same way: its poses' feed schedule (retracts as rapids
between stops), collision counts, and :func:`orient_opt.metrics.compute_metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import OrientOptError
from ..feed import schedule_with_breaks
from ..toolpath import arc_length
from .stages import Poses, make_toolpath, nominal_poses, select_joints, tips_for_axes

__all__ = ["Verified", "verify", "method_metrics", "measure_methods", "feed_series", "rotary_series"]


@dataclass(frozen=True)
class Verified:
    """Collision verification of the final poses.

    Attributes
    ----------
    counts : dict
        ``collisions``, ``collision_moves``, ``min_clearance_mm`` (the metrics' keys).
    after : dict
        Colliding poses per tool component.
    poses : list of dict
        The colliding poses (up to 200) and components.
    clearance_mm, clearance_index : list
        Clearance of the sampled CC poses and their pose indices.
    clearance_components : dict
        Tool component -> its clearance at the same poses.
    """

    counts: dict
    after: dict = field(default_factory=dict)
    poses: list = field(default_factory=list)
    clearance_mm: list = field(default_factory=list)
    clearance_index: list = field(default_factory=list)
    clearance_components: dict = field(default_factory=dict)


# At most this many planned CC poses get FCL distance queries for the clearance
# series; densified poses lie between them.
CLEARANCE_POSES = 500


def verify(collider, tips, axes, joints, retract, inserted, *, pose_report=None,
           colliding_moves=None) -> Verified:
    """Check the final poses and the moves between them, and sample their clearance.

    ``pose_report`` (the poses' check) and ``colliding_moves`` (the count), when the
    planning loop already has them, are used instead of checking again.
    """
    counts = {"collisions": 0, "collision_moves": 0, "min_clearance_mm": None}
    if collider is None:
        return Verified(counts)
    rep = pose_report if pose_report is not None else collider.check(tips, axes, distances=False)
    coll = rep.pose_in_collision
    counts["collisions"] = int(np.count_nonzero(coll))
    idx = np.flatnonzero(~inserted)
    idx = idx[:: max(1, len(idx) // CLEARANCE_POSES)]
    drep = collider.check(tips[idx], axes[idx], distances=True, contacts=False)
    clr = np.asarray(drep.min_clearance(), float)
    clearance, clearance_index, components = [], [], {}
    if clr.size and np.any(np.isfinite(clr)):
        counts["min_clearance_mm"] = float(np.nanmin(clr))
        clearance, clearance_index = clr.tolist(), idx.tolist()
        components = {name: drep.clearance[:, k].tolist() for k, name in enumerate(drep.components)}
    poses = [{"index": int(i), "pass": None, "component": name, "clearance_mm": None, "resolved": False}
             for i in np.flatnonzero(coll)[:200] for ci, name in enumerate(rep.components)
             if rep.in_collision[i, ci]]
    counts["collision_moves"] = (colliding_moves if colliding_moves is not None
                                 else int(collider.colliding_blocks(joints, retract).size))
    return Verified(counts, rep.counts(), poses, clearance, clearance_index, components)


def feed_series(tips, sched, max_points: int = 2000) -> dict:
    """Tip feed per block along the tip path (decimated to ``max_points``), for plots."""
    seg = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    s_mid = np.cumsum(seg) - 0.5 * seg
    feed = np.asarray(sched.block_feed_mm_min, float)
    k = max(1, len(feed) // max_points)
    return {"s_mm": s_mid[::k].tolist(), "feed_mm_min": feed[::k].tolist()}


def method_metrics(op, joints, tips, axes, breaks, *, toolpath, collision, schedule,
                   surface_measures=True) -> dict:
    """DESIGN.md §8 metrics of one method's poses (``cc_points`` from its toolpath).

    ``surface_measures=False`` skips the chord and scallop measurements (they depend
    on the CC points only; the caller copies them from a method on the same toolpath).
    """
    from .. import parallel
    from ..metrics import compute_metrics
    # chord and scallop in chunks over the workers (orient_opt.parallel.work), the rest as one
    split = surface_measures and parallel.current().parallel
    met = compute_metrics(machine=op.machine, joints=joints, tip=tips, tool_axes=axes, s=arc_length(tips),
                          feed_mm_min=op.feed.feed_mm_min,
                          surface=op.surface if surface_measures and not split else None, toolpath=toolpath,
                          tool=op.tool, collision=collision, breaks=breaks, schedule=schedule)
    if split:
        from ..metrics.compute import _max_of
        from ..parallel import work
        met["chord_error_max_mm"] = _max_of(work.measure_chord_error(op.surface, toolpath))
        met["scallop_max_mm"] = _max_of(work.measure_scallop(op.surface, toolpath, op.tool))
    met["cc_points"] = int(len(toolpath.cc_points))
    met.update(controller_metrics(op, joints, tips, axes, breaks, schedule, met))
    return met


def controller_metrics(op, joints, tips, axes, breaks, schedule, met) -> dict:
    """``cycle_time_s`` of the program on the controller of the operation's dialect
    (:mod:`orient_opt.post.timing`), the path-exact schedule's as
    ``cycle_time_path_exact_s``, and the controller's predicted corner rounding."""
    from ..post.timing import predict
    out = predict(op.machine, joints, tips, axes, np.asarray(schedule.block_times, float), breaks,
                  op.feed.feed_mm_min, dialect=op.dialect, tool_length=float(op.tool.gauge_length),
                  options=op.program)
    ce = out["corner_error_max_mm"]
    return {"cycle_time_path_exact_s": met.get("cycle_time_s"), "cycle_time_s": out["cycle_time_s"],
            "corner_error_max_mm": ce if np.isfinite(ce) else None}


def _baseline_collisions(collider, poses: Poses, report=None) -> tuple[np.ndarray, np.ndarray]:
    """Colliding poses ``(N,) bool`` and colliding moves (indices ``i`` of ``i -> i+1``)
    of a baseline, its tool placed by its joints: inside the singular cone the joints
    hold the rotary angle and leave the nominal axis (by up to the cone's half-angle).
    ``report``: the check of ``poses.tips, poses.tool_axes`` when known; only the poses
    its joints move off them are checked again."""
    tips, axes = collider.machine.forward(poses.joints)
    if report is None:
        flags = collider.check(tips, axes, distances=False).pose_in_collision
    else:
        flags = np.array(report.pose_in_collision, bool)
        moved = np.flatnonzero(np.any(np.abs(tips - poses.tips) > 1e-9, axis=1)
                               | np.any(np.abs(axes - poses.tool_axes) > 1e-12, axis=1))
        if moved.size:
            flags[moved] = collider.check(tips[moved], axes[moved], distances=False).pose_in_collision
    return flags, collider.colliding_blocks(poses.joints, poses.breaks)


def _collision_counts(collider, poses: Poses, report=None) -> dict:
    """Colliding poses and moves of ``poses``; ``report``: their poses' check when known."""
    if collider is None:
        return {"collisions": 0, "collision_moves": 0, "min_clearance_mm": None}
    coll, moves = _baseline_collisions(collider, poses, report)
    return {"collisions": int(np.count_nonzero(coll)), "collision_moves": int(moves.size),
            "min_clearance_mm": None}


def _baseline_poses(op, nominal: Poses, frame) -> dict:
    """name -> Poses of the ``normals`` and ``moving-average`` baselines (on the
    nominal toolpath) and a callable making the ``uniform`` one (its own toolpath)."""
    from ..optimize.baselines import moving_average
    ma = moving_average(nominal.joints[:, 3:5], op.smoothing.moving_average_window, nominal.breaks)
    ax_ma = op.machine.axis_from_rotary(ma)
    tips_ma = tips_for_axes(op, nominal.toolpath, ax_ma, frame)
    moving = Poses(toolpath=nominal.toolpath, tips=tips_ma, tool_axes=ax_ma, breaks=nominal.breaks,
                   s=nominal.s, joints=op.machine.joints_from_rotary(tips_ma, ma))

    def uniform():
        tpu = make_toolpath(op, strategy="uniform", n_points=len(nominal.toolpath.cc_points))
        poses = nominal_poses(op, tpu, frame)
        return poses.with_joints(select_joints(op, poses).joints)

    return {"normals": nominal, "moving-average": moving, "uniform": uniform}


def measure_methods(op, joints, tips, axes, breaks, *, toolpath, collision, schedule, nominal: Poses, frame,
                    collider, nominal_report=None, poses_out: dict | None = None) -> tuple[dict, dict, dict, dict]:
    """Metrics of the plan (:func:`method_metrics`) and of the baselines.

    The baselines' poses and collision counts are made here (``nominal_report``, the
    collision stage's check of the nominal poses, is used for the ``normals``
    baseline instead of checking them again); the four methods' metrics are
    independent tasks on the executor in use (:mod:`orient_opt.parallel`; one after
    the other on the serial path), each its own serial computation; the plan's own
    task is submitted first and runs while the baselines' poses are made. ``poses_out``
    receives name -> poses of every baseline measured.

    Returns
    -------
    metrics : dict
        The plan's.
    baselines : dict
        name -> metrics (``{"error": ...}`` when the uniform toolpath cannot be made).
    rotary : dict
        name -> rotary angles in degrees (``{letter}_deg`` lists) at the CC poses.
    feeds : dict
        name -> :func:`feed_series`.
    """
    from .. import parallel
    from ..parallel import timeline
    ex = parallel.current()
    # the plan's own metrics start first and run beside the making of the baselines' poses
    own = ex.submit(_metrics_task, (op, joints, tips, axes, breaks, toolpath, collision, schedule, True),
                    label="optimized")
    with timeline.span("baseline poses"):
        poses = _baseline_poses(op, nominal, frame)
    items, names, failed = [], [], {}
    for name, p in poses.items():
        try:
            with timeline.span(f"baseline poses: {name}"):
                p = poses[name] = p() if callable(p) else p
            with timeline.span(f"baseline collisions: {name}"):
                counts = _collision_counts(collider, p, nominal_report if p is nominal else None)
        except OrientOptError as exc:
            if name != "uniform":
                raise
            failed[name] = exc
            continue
        names.append(name)
        items.append((op, p.joints, p.tips, p.tool_axes, p.breaks, p.toolpath, counts, None,
                      p.toolpath is not nominal.toolpath))
    results = ex.map(_metrics_task, items, return_exceptions=True, label=names)
    try:
        results.insert(0, own.result())
    except Exception as exc:  # noqa: BLE001 - raised below, as the baselines' are
        results.insert(0, exc)
    for name, res in zip(["optimized", *names], results):
        if isinstance(res, BaseException):
            if name != "uniform" or not isinstance(res, OrientOptError):
                raise res
            failed[name] = res
    metrics = results[0][0]
    out, feeds = {}, {}
    for name, res in zip(names, results[1:]):
        if name in failed:
            continue
        out[name], feeds[name] = res
        if poses[name].toolpath is nominal.toolpath:
            for k in ("chord_error_max_mm", "scallop_max_mm"):
                out[name][k] = metrics.get(k)
        if poses_out is not None:
            poses_out[name] = poses[name]
    out = {name: out[name] if name in out else {"error": str(failed[name])} for name in poses}
    rotary = {name: rotary_series(op.machine, poses[name].joints[:, 3:5])
              for name in ("normals", "moving-average")}
    return metrics, out, rotary, feeds


def _metrics_task(item):
    """One method's metrics (and, for a baseline, its feed schedule and feed series)."""
    op, joints, tips, axes, breaks, toolpath, collision, schedule, surface = item
    baseline = schedule is None
    if baseline:
        schedule = schedule_with_breaks(op.machine, joints, tips, op.feed.feed_mm_min, breaks)
    met = method_metrics(op, joints, tips, axes, breaks, toolpath=toolpath, collision=collision,
                         schedule=schedule, surface_measures=surface)
    return met, (feed_series(tips, schedule) if baseline else None)


def rotary_series(machine, rotary) -> dict:
    """``{"{r0}_deg": [...], "{r1}_deg": [...]}`` of rotary angles (rad, (N, 2))."""
    letters = [a.lower() for a in machine.axis_names[3:5]]
    return {f"{letters[0]}_deg": np.degrees(rotary[:, 0]).tolist(),
            f"{letters[1]}_deg": np.degrees(rotary[:, 1]).tolist()}
