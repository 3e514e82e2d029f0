"""The last stages: final collision verification, metrics, and the baselines' metrics.

Every method is measured the same way: its poses' feed schedule (retracts as rapids
between stops), collision counts, and :func:`orient_opt.metrics.compute_metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import OrientOptError
from ..toolpath import arc_length
from .stages import Poses

__all__ = ["Verified", "verify", "method_metrics", "motion_metrics", "with_collisions", "measure_methods",
           "surface_measures_of", "start_surface_measures", "controller_metrics", "controller_model",
           "controller_fields", "feed_series", "rotary_series"]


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
    """DESIGN.md §8 metrics of one method's poses (``cc_points`` from its toolpath):
    :func:`motion_metrics`, the surface measures and :func:`controller_metrics`.

    ``surface_measures``: True measures the chord error and the scallop here
    (:func:`surface_measures_of`); False skips them (they depend on the CC points only;
    the caller copies them from a method on the same toolpath, or from
    :func:`start_surface_measures`).
    """
    met = motion_metrics(op, joints, tips, axes, breaks, toolpath=toolpath, collision=collision, schedule=schedule)
    if surface_measures:
        met.update(surface_measures_of(op, toolpath))
    met.update(controller_metrics(op, joints, tips, axes, breaks, schedule, met))
    return met


def motion_metrics(op, joints, tips, axes, breaks, *, toolpath, collision, schedule) -> dict:
    """:func:`orient_opt.metrics.compute_metrics` of one method's poses without the surface
    measures, ``cc_points`` from its toolpath (``collision`` may be None: then
    :func:`with_collisions` adds the counts later, to the same keys)."""
    from ..metrics import compute_metrics
    met = compute_metrics(machine=op.machine, joints=joints, tip=tips, tool_axes=axes, s=arc_length(tips),
                          feed_mm_min=op.feed.feed_mm_min, surface=None, toolpath=toolpath,
                          tool=op.tool, collision=collision, breaks=breaks, schedule=schedule)
    met["cc_points"] = int(len(toolpath.cc_points))
    return met


def with_collisions(met: dict, collision: dict) -> dict:
    """``met`` (of :func:`motion_metrics` without collisions) with the collision counts
    set as :func:`~orient_opt.metrics.compute_metrics` sets them (the keys it already
    has, so the order of the keys is the same)."""
    from ..metrics.compute import _plain
    for k in ("collisions", "collision_moves", "min_clearance_mm"):
        if collision.get(k) is not None:
            met[k] = _plain(collision[k])
    return met


_SURFACE_KEYS = {"chord": "chord_error_max_mm", "scallop": "scallop_max_mm"}


def surface_measures_of(op, toolpath, which=("chord", "scallop")) -> dict:
    """``chord_error_max_mm`` and ``scallop_max_mm`` of ``toolpath`` on the operation's
    surface (``which``: the measures to take), as :func:`orient_opt.metrics.compute_metrics`
    measures them (no scallop for a flat-bottomed cutter), in chunks over the workers
    when the executor in use is parallel (:mod:`orient_opt.parallel.work`: the serial
    values)."""
    from .. import parallel
    from ..metrics.compute import _flat_bottom, _max_of
    from ..parallel import work
    from ..toolpath import measure
    split = parallel.current().parallel
    out = {}
    if "chord" in which:
        out["chord_error_max_mm"] = _max_of((work if split else measure).measure_chord_error(op.surface, toolpath))
    if "scallop" in which:
        out["scallop_max_mm"] = None
        if op.tool is not None and not _flat_bottom(op.tool):
            out["scallop_max_mm"] = _max_of((work if split else measure).measure_scallop(op.surface, toolpath,
                                                                                         op.tool))
    return out


def _surface_task(item):
    op, toolpath, which = item
    return surface_measures_of(op, toolpath, which)


def start_surface_measures(op, toolpath) -> list:
    """:func:`surface_measures_of` the plan's CC toolpath as tasks on the executor in use
    (the scallop, then the chord error), submitted once the toolpath exists (on a pool
    they run beside the next stages); their results joined in order make the dict."""
    from .. import parallel
    ex = parallel.current()
    return [ex.submit(_surface_task, (op, toolpath, (k,)), label=f"surface {k}") for k in ("scallop", "chord")]


def controller_metrics(op, joints, tips, axes, breaks, schedule, met) -> dict:
    """``cycle_time_s`` of the program on the controller of the operation's dialect
    (:mod:`orient_opt.post.timing`), the path-exact schedule's as
    ``cycle_time_path_exact_s``, and the controller's predicted corner rounding."""
    return controller_fields(met, controller_model(op, joints, tips, axes, breaks, schedule))


def controller_model(op, joints, tips, axes, breaks, schedule) -> dict:
    """The controller model's prediction (:func:`orient_opt.post.timing.predict`) of the
    program of these poses: ``cycle_time_s``, ``corner_error_max_mm``."""
    from ..post.timing import predict
    return predict(op.machine, joints, tips, axes, np.asarray(schedule.block_times, float), breaks,
                   op.feed.feed_mm_min, dialect=op.dialect, tool_length=float(op.tool.gauge_length),
                   options=op.program)


def controller_fields(met: dict, model: dict) -> dict:
    """The metrics of :func:`controller_metrics` from ``met`` (its path-exact
    ``cycle_time_s``) and the :func:`controller_model` output."""
    ce = model["corner_error_max_mm"]
    return {"cycle_time_path_exact_s": met.get("cycle_time_s"), "cycle_time_s": model["cycle_time_s"],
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


def measure_methods(op, joints, tips, axes, breaks, *, toolpath, collision, schedule, nominal: Poses,
                    surface, baselines: dict, poses_out: dict | None = None) -> tuple[dict, dict, dict, dict]:
    """Metrics of the plan (:func:`method_metrics`) and of the baselines.

    ``surface`` (:func:`start_surface_measures` of ``toolpath``) and ``baselines``
    (:func:`orient_opt.planner.baselines.start_baselines`) are tasks submitted
    earlier; the plan's own metrics are two more (:func:`motion_metrics`, the
    :func:`controller_model`), and every task no pool process has started yet runs
    here (:meth:`~orient_opt.parallel.Executor.gather`). ``poses_out`` receives name ->
    poses of every baseline measured.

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
    from .baselines import collect_baselines
    ex = parallel.current()
    item = (op, joints, tips, axes, breaks, toolpath, collision, schedule)
    own = [ex.submit(_own_task, ("motion", *item), label="optimized motion"),
           ex.submit(_own_task, ("controller", *item), label="optimized controller")]
    names = list(baselines)
    pieces = [(name, piece) for name in names for piece in baselines[name]]
    results = ex.gather([*surface, *own, *(baselines[n][p] for n, p in pieces)], return_exceptions=True)
    for res in results[:len(surface) + 2]:
        if isinstance(res, BaseException):
            raise res
    metrics = results[len(surface)]
    metrics.update(controller_fields(metrics, results[len(surface) + 1]))
    for res in results[:len(surface)]:
        metrics.update(res)
    by_name: dict = {name: {} for name in names}
    for (name, piece), res in zip(pieces, results[len(surface) + 2:]):
        if isinstance(res, BaseException) and (name != "uniform" or not isinstance(res, OrientOptError)):
            raise res
        by_name[name][piece] = res
    out, feeds, poses = {}, {}, {}
    for name in names:
        error = next((r for r in by_name[name].values() if isinstance(r, BaseException)), None)
        if error is not None:
            out[name] = {"error": str(error)}
            continue
        poses[name], out[name], feeds[name] = collect_baselines(name, by_name[name], nominal)
        if poses[name].toolpath is nominal.toolpath:
            for k in ("chord_error_max_mm", "scallop_max_mm"):
                out[name][k] = metrics.get(k)
        if poses_out is not None:
            poses_out[name] = poses[name]
    rotary = {name: rotary_series(op.machine, poses[name].joints[:, 3:5])
              for name in ("normals", "moving-average")}
    return metrics, out, rotary, feeds


def _own_task(item):
    """A part of the plan's own metrics: ``motion`` (:func:`motion_metrics`) or
    ``controller`` (:func:`controller_model`)."""
    part, op, joints, tips, axes, breaks, toolpath, collision, schedule = item
    if part == "motion":
        return motion_metrics(op, joints, tips, axes, breaks, toolpath=toolpath, collision=collision,
                              schedule=schedule)
    return controller_model(op, joints, tips, axes, breaks, schedule)


def rotary_series(machine, rotary) -> dict:
    """``{"{r0}_deg": [...], "{r1}_deg": [...]}`` of rotary angles (rad, (N, 2))."""
    letters = [a.lower() for a in machine.axis_names[3:5]]
    return {f"{letters[0]}_deg": np.degrees(rotary[:, 0]).tolist(),
            f"{letters[1]}_deg": np.degrees(rotary[:, 1]).tolist()}
