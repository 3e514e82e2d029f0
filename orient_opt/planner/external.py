"""An operation whose toolpath already exists: APT CL data or a five-axis G-code program.

The source (:func:`orient_opt.io.read_cl` / :func:`orient_opt.io.read_gcode`) gives
tips and tool axes. Its runs of feed moves are the passes (the rapids and breaks
between them are links, planned again by :mod:`.job_plan`); its tips are kept and
its axes are the nominal axes, so the stages of a surface operation apply as they
are to a :class:`SourceToolpath`: ``cl_points`` returns the source's tips for any
axis, and the "normals" it carries are the source's axes (with no lead or tilt the
nominal axes are exactly those). The smoothing may turn an axis by at most
``orientation.max_deviation_deg`` (a small default: the source's axes encode
clearances that cannot be seen without the part).

Feeds: the source's programmed tip feed of each move (G93 inverse time converted)
caps the new tip feed of every block inside that move, unless the job gives
``feed.feed_mm_min``. Collisions are checked (and avoided) only against
``collision.part_mesh`` and the fixtures: without a mesh, the plan says that no
collision check was possible.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import JobError
from ..feed import schedule_with_breaks
from ..toolpath import Toolpath, arc_length
from .collide import Collider, Part, load_mesh
from .evaluate import feed_series, rotary_series
from .frame import Frame
from .plan import Plan
from .replan import flags_at, plan_poses
from .stages import Operation, Poses

__all__ = ["SourceToolpath", "read_source", "source_toolpath", "plan_external", "NO_COLLISION_CHECK"]

NO_COLLISION_CHECK = ("no collision check was possible: the job gives no part mesh "
                      "(collision.part_mesh) for this existing toolpath")


@dataclasses.dataclass(frozen=True, eq=False)
class SourceToolpath(Toolpath):
    """The feed runs of an existing toolpath as a :class:`~orient_opt.toolpath.Toolpath`.

    ``cc_points`` holds the source's tips (its cutter-contact points are not known),
    ``normals`` the source's unit tool axes, ``uv`` zeros; :meth:`cl_points` returns
    the tips whatever the axes, so every stage keeps them. ``feeds (N,)`` is the
    source's programmed tip feed of the move into each point (NaN at a pass start).
    """

    feeds: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))

    def cl_points(self, tool, tool_axes=None) -> np.ndarray:
        return np.array(self.cc_points, dtype=float)


def read_source(job, machine):
    """The job's ``[source]`` read with the machine it was written for, cut to ``source.lines``."""
    from ..io import read_cl, read_gcode
    from ..kinematics import load_machine
    src = job.spec.source
    if src.cl is not None:
        tp = read_cl(job._existing("source.cl", src.cl))
    else:
        m = machine
        if src.machine is not None or src.tool_length is not None:
            try:
                m = load_machine(src.machine or job.spec.machine.preset,
                                 tool_length=src.tool_length if src.tool_length is not None
                                 else machine.tool_length)
            except Exception as exc:      # an unknown preset: the job's error family
                raise JobError(f"{job._where()}source.machine: {exc}") from None
        tp = read_gcode(job._existing("source.gcode", src.gcode), machine=m, form=src.form)
    if src.lines is not None:
        first, last = src.lines
        keep = np.flatnonzero((tp.line_numbers >= first) & (tp.line_numbers <= last))
        if keep.size < 2:
            raise JobError(f"{job._where()}source.lines: lines {first}..{last} of {tp.source} hold "
                           f"{keep.size} motion point(s); at least 2 are needed")
        tp = _subset(tp, keep)
    return tp


def _subset(tp, keep):
    """The points ``keep`` of an ExternalToolpath (the first becomes a break)."""
    fields = {f.name: getattr(tp, f.name) for f in dataclasses.fields(tp)}
    for k in ("tips", "tool_axes", "feeds", "block_times", "rapid", "breaks", "line_numbers", "tool_index",
              "spindle_rpm", "spindle_dir", "coolant", "work_offset", "rotary", "joints"):
        if fields[k] is not None:
            fields[k] = np.asarray(fields[k])[keep]
    b = np.array(fields["breaks"], bool)
    b[0] = True
    fields["breaks"] = b
    return type(tp)(**fields)


def source_toolpath(src) -> tuple[SourceToolpath, np.ndarray]:
    """The feed runs of ``src`` as a :class:`SourceToolpath` and the rows of ``src`` they are.

    A run starts at the point a feed move starts from (the end of a rapid, or a
    break) and goes on while the moves are feed moves; runs of one point are dropped.
    """
    cut = src.cutting                      # move into i is a represented feed move
    n = src.n_points
    in_run = np.zeros(n, bool)
    in_run[cut] = True
    in_run[np.flatnonzero(cut) - 1] = True       # the start point of each feed move
    rows = np.flatnonzero(in_run)
    if rows.size < 2:
        raise JobError(f"{src.source}: no feed moves to re-plan (the source holds {int(cut.sum())})")
    start = ~cut[rows]                             # a row whose incoming move is not a feed move
    pass_index = np.cumsum(start) - 1
    tips = src.tips[rows]
    tang = _tangents(tips, start, src.tool_axes[rows])
    feeds = np.where(start, np.nan, src.feeds[rows])
    tp = SourceToolpath(cc_points=tips, uv=np.zeros((len(rows), 2)), normals=src.tool_axes[rows],
                        feed_dirs=tang, pass_index=pass_index, engaged_break=start, direction="u",
                        pattern="source", strategy="source", feeds=feeds)
    return tp, rows


def _tangents(tips, start, axes) -> np.ndarray:
    """Unit travel directions: the move into each point, at a pass start the move out;
    where the tip does not move (a pure rotation) the neighbour's, else any direction
    normal to the axis."""
    n = len(tips)
    d = np.diff(tips, axis=0)
    seg = np.linalg.norm(d, axis=1)
    u = np.where(seg[:, None] > 1e-9, d / np.where(seg > 1e-9, seg, 1.0)[:, None], 0.0)
    joined = ~start[1:]                                  # move i -> i+1 inside a pass
    d_in = np.zeros((n, 3))
    d_in[1:][joined] = u[joined]
    d_out = np.zeros((n, 3))
    d_out[:-1][joined] = u[joined]
    tang = np.where(start[:, None], d_out, d_in)
    for other in (d_out, d_in):
        empty = np.linalg.norm(tang, axis=1) < 0.5
        tang[empty] = other[empty]
    empty = np.linalg.norm(tang, axis=1) < 0.5
    if empty.any():
        a = axes[empty]
        ref = np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        tang[empty] = np.cross(a, ref)
    return tang / np.linalg.norm(tang, axis=1, keepdims=True)


def block_feed_caps(tp: SourceToolpath, source_index: np.ndarray, default: float) -> np.ndarray:
    """(M-1,) mm/min: the source's feed of the move each planned block lies in.

    Block ``j`` (pose ``j`` to ``j+1``) lies in the source move into point
    ``floor(source_index[j]) + 1``; moves without a feed (pure rotations) take
    ``default``.
    """
    idx = np.asarray(source_index, float)
    seg = np.clip(np.floor(idx[:-1] + 1e-9).astype(int) + 1, 0, len(tp.cc_points) - 1)
    f = np.asarray(tp.feeds, float)[seg]
    return np.where(np.isfinite(f) & (f > 0), f, default)


def _source_deviation(tp: SourceToolpath, source_index, tips, axes) -> tuple[float, float, float]:
    """Largest tip distance (mm) of the planned poses from the source, and axis angle
    (deg) at the source's points (what the deviation cone bounds) and at every pose,
    each pose compared with the source interpolated at its fractional index."""
    idx = np.asarray(source_index, float)
    n = len(tp.cc_points)
    lo = np.clip(np.floor(idx).astype(int), 0, n - 1)
    hi = np.clip(lo + 1, 0, n - 1)
    w = (idx - lo)[:, None]
    ref_tip = tp.cc_points[lo] * (1 - w) + tp.cc_points[hi] * w
    ref_ax = tp.normals[lo] * (1 - w) + tp.normals[hi] * w
    ref_ax /= np.linalg.norm(ref_ax, axis=1, keepdims=True)
    dtip = np.linalg.norm(tips - ref_tip, axis=1)
    ang = np.degrees(np.arccos(np.clip(np.sum(axes * ref_ax, axis=1), -1, 1)))
    at_points = np.abs(idx - np.round(idx)) < 1e-12
    return float(dtip.max()), float(ang[at_points].max()), float(ang.max())


def _load_part(job):
    """Part and fixtures from ``collision.part_mesh`` (never a tessellated surface), or None."""
    c = job.spec.collision
    if not c.enabled or c.part_mesh is None:
        return None
    p = job.resolve(c.part_mesh)
    fixtures = tuple(load_mesh(job.resolve(f), c.mesh_tol) for f in c.fixtures)
    return Part(mesh=load_mesh(p, c.mesh_tol), fixtures=fixtures,
                tessellated=p.suffix.lower() in (".step", ".stp"))


def _source_operation(job, tp, tool, machine, feed_given: bool) -> Operation:
    """The operation of a source toolpath: the job's options, the source's fastest
    programmed feed as the feed when the job gives none, no smoothing of a path too short
    for third differences."""
    spec = job.spec
    feed_spec = spec.feed
    if not feed_given:
        cap = np.asarray(tp.feeds, float)
        finite = cap[np.isfinite(cap) & (cap > 0)]
        if finite.size:
            feed_spec = feed_spec.model_copy(update={"feed_mm_min": float(finite.max())})
    smoothing = spec.smoothing
    if len(tp.cc_points) < 4 and smoothing.enabled:     # too short for third differences: as written
        smoothing = smoothing.model_copy(update={"enabled": False})
    return Operation(name=job.name, surface=None, trim=None, flip=False, tool=tool, machine=machine,
                     toolpath=spec.toolpath, orientation=spec.orientation, smoothing=smoothing,
                     feed=feed_spec)


def _source_collision(job, tool, machine, frame, nominal):
    """The part, its collision checker (None without a part) and the collision record with
    the nominal poses' counts."""
    info = {"components": [], "before": {}, "after": {}, "poses": [], "checked": False}
    part = _load_part(job)
    if part is None:
        info["note"] = NO_COLLISION_CHECK
        return None, None, info
    collider = Collider.build(part, tool, machine, frame, job.spec.collision)
    before = collider.check(nominal.tips, nominal.tool_axes, distances=False)
    info.update(components=list(before.components), before=before.counts(), checked=True)
    return part, collider, info


def plan_external(job, *, feed_given: bool, progress: bool = False):
    """Plan an operation whose toolpath is the job's ``[source]``.

    Returns
    -------
    plan : Plan
        As :func:`orient_opt.planner.run.plan` makes for a surface, with the
        ``source`` baseline (the source's own axes, or its own rotary angles where
        it gives them) instead of the surface baselines.
    extra : dict
        ``source`` (the source's summary), ``feed_cap`` (how the feed was bounded),
        ``source_tip_deviation_max_mm``, ``source_axis_deviation_max_deg`` (at the
        source's points) and ``..._all_poses_max_deg`` (densified poses too).
    """
    from .run import _Stages, feed_and_verify, nominal_joint_poses
    stage = _Stages(progress)
    spec = job.spec
    with stage("surface"):
        frame = Frame.of_job(job)
        tool = job.build_tool()
        machine = job.build_machine(tool)
        src = read_source(job, machine)
    with stage("toolpath"):
        tp, rows = source_toolpath(src)
    op = _source_operation(job, tp, tool, machine, feed_given)
    feed_spec = op.feed
    nominal, reasons = nominal_joint_poses(op, tp, frame, stage)
    with stage("collision"):
        part, collider, info = _source_collision(job, tool, machine, frame, nominal)
    planned = plan_poses(op, nominal, frame, collider, stage)
    reasons += planned.reasons
    retract = flags_at(planned.source_index, nominal.breaks)
    if feed_given:
        feeds, cap_note = float(feed_spec.feed_mm_min), f"the job's feed {feed_spec.feed_mm_min:g} mm/min"
    else:
        feeds = block_feed_caps(tp, planned.source_index, float(feed_spec.feed_mm_min))
        cap_note = "the source's programmed feed of each move"
    sched, ver, collides = feed_and_verify(machine, planned, retract, feeds, collider, info, stage)
    reasons += collides
    with stage("metrics"):
        metrics = _metrics(op, planned.joints, planned.tips, planned.tool_axes, retract, feeds, sched,
                           ver.counts if collider is not None else _unchecked(), len(tp.cc_points))
        if metrics.get("limit_violations"):
            reasons.append(f"{metrics['limit_violations']} poses violate a joint limit")
        base, base_rotary, base_feed, base_poses = _source_baseline(op, tp, rows, src, nominal, frame, collider, feeds,
                                                        feed_given)
    dtip, dax, dax_all = _source_deviation(tp, planned.source_index, frame.points_to_part(planned.tips),
                                  frame.vectors_to_part(planned.tool_axes))
    series = {"s_mm": nominal.s.tolist(),
              "methods": {"optimized": rotary_series(machine, planned.rotary_cc), "source": base_rotary},
              "feed": {"optimized": feed_series(planned.tips, sched), "source": base_feed},
              "clearance_mm": ver.clearance_mm, "clearance_index": ver.clearance_index}
    lo = np.clip(np.floor(planned.source_index).astype(int), 0, len(tp.cc_points) - 1)
    plan = Plan(job_name=job.name, machine=machine, tool=tool, status="ok" if not reasons else "infeasible",
                reasons=reasons, joints=planned.joints, tip=planned.tips, tool_axes=planned.tool_axes,
                cc_points=planned.tips, pass_index=np.asarray(tp.pass_index)[lo], retract_before=retract,
                inserted=planned.inserted, block_times=np.asarray(sched.block_times, float),
                feed_mm_min=float(feed_spec.feed_mm_min), metrics=metrics, baselines=base,
                timings=stage.close(), collision=info, series=series, smoothing=planned.smoothing,
                dialect=spec.output.dialect, tool_number=spec.output.tool_number,
                part_mesh=None if part is None else frame.place(part.mesh),
                baseline_poses={k: v[0] for k, v in base_poses.items()})
    extra = {"baseline_feeds": {k: v[1] for k, v in base_poses.items()},"source": src.summary(), "feed_cap": cap_note,
             "source_links": _source_links(src, rows, tp, machine, frame, nominal.joints), "source_tip_deviation_max_mm": dtip,
             "source_axis_deviation_max_deg": dax, "source_axis_deviation_all_poses_max_deg": dax_all,
             "max_deviation_deg": float(spec.orientation.max_deviation_deg),
             "block_feeds_mm_min": feeds, "source_index": np.asarray(planned.source_index, float)}
    return plan, extra


def _source_links(src, rows, tp, machine, frame, nominal_joints):
    """The source's own moves between its runs (table-frame joints of the points between
    run ``k-1``'s end and run ``k``'s start), one entry per run start after the first;
    None where that motion is not known (a break between the runs)."""
    starts = np.flatnonzero(np.asarray(tp.engaged_break, bool))[1:]
    out = []
    for s0 in starts:
        a, b = rows[s0 - 1], rows[s0]
        mid = np.arange(a + 1, b)
        if np.any(src.breaks[a + 1:b + 1]):
            out.append(None)
            continue
        if mid.size == 0:
            out.append(np.zeros((0, 5)))
            continue
        tips = frame.points_to_table(src.tips[mid])
        axes = frame.vectors_to_table(src.tool_axes[mid])
        sel = machine.select_branch(np.vstack([tips, frame.points_to_table(src.tips[[b]])]),
                                    np.vstack([axes, frame.vectors_to_table(src.tool_axes[[b]])]),
                                    previous=nominal_joints[s0 - 1])
        out.append(np.asarray(sel.joints[:-1], float))
    return out


def _unchecked() -> dict:
    return {"collisions": None, "collision_moves": None, "min_clearance_mm": None}


def _metrics(op, joints, tips, axes, breaks, feeds, sched, collision, n_points) -> dict:
    from ..metrics import compute_metrics
    met = compute_metrics(machine=op.machine, joints=joints, tip=tips, tool_axes=axes, s=arc_length(tips),
                          feed_mm_min=feeds, surface=None, toolpath=None, tool=op.tool, collision=collision,
                          breaks=breaks, schedule=sched)
    met["cc_points"] = int(n_points)
    return met


def _source_baseline(op, tp, rows, src, nominal: Poses, frame, collider, feeds, feed_given):
    """Metrics of the source as written: its own rotary angles where it gives them (and
    the part sits as the source assumed), else its axes on the branch the planner picks."""
    joints = nominal.joints
    identity = np.allclose(frame.rotation, np.eye(3)) and np.allclose(frame.origin, 0)
    if src.rotary is not None and identity and np.all(np.isfinite(src.rotary[rows])):
        joints = op.machine.joints_from_rotary(nominal.tips, np.asarray(src.rotary[rows], float))
    tips_f, axes_f = op.machine.forward(joints)
    if not feed_given:
        feeds = block_feed_caps(tp, np.arange(len(rows), dtype=float), float(op.feed.feed_mm_min))
    poses = Poses(toolpath=tp, tips=tips_f, tool_axes=axes_f, breaks=nominal.breaks, s=nominal.s, joints=joints)
    sched = schedule_with_breaks(op.machine, joints, tips_f, feeds, nominal.breaks)
    if collider is not None:
        rep = collider.check(tips_f, axes_f, distances=False)
        coll = {"collisions": int(np.count_nonzero(rep.pose_in_collision)),
                "collision_moves": int(collider.colliding_blocks(joints, nominal.breaks).size),
                "min_clearance_mm": None}
    else:
        coll = _unchecked()
    met = _metrics(op, joints, tips_f, axes_f, nominal.breaks, feeds, sched, coll, len(rows))
    return ({"source": met}, rotary_series(op.machine, joints[:, 3:5]), feed_series(tips_f, sched),
            {"source": (poses, feeds)})
