"""A whole job: its operations planned one by one, joined by collision-checked links.

Data flow of :func:`plan`::

    Job ─► operations (orient_opt.operations; a list of faces: one per face, nearest first)
        ─► per operation: run.plan (a surface) or external.plan_external (a CL / G-code source)
        ─► links: pass end -> next pass start, inside each operation and between two
           operations with the same tool (orient_opt.links: direct, lift, safe plane),
           checked against the part with the operation's tool
        ─► one pose sequence (cut poses + link poses), one feed schedule over all of it
           (cutting blocks at the operation's feed, lifts and plunges at the plunge feed,
           traverses as rapids), tool changes where the tool number changes
        ─► JobPlan: per-operation metrics and totals, links counted

A single surface operation with ``links.enabled = false`` is exactly
:func:`orient_opt.planner.run.plan` (the post's retract between passes).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .plan import Plan

__all__ = ["JobPlan", "plan", "order_faces"]


@dataclass(frozen=True)
class JobPlan(Plan):
    """A :class:`Plan` of one or more operations joined by planned links.

    Extra attributes
    ----------------
    moves : (N,) int
        Kind of the move into each pose (:data:`orient_opt.links.MOVE_NAMES`).
    operation_index : (N,) int
        Operation of each pose (link poses belong to the operation they lead into).
    block_feeds : (N-1,) float
        Programmed tip feed of each block, mm/min (``inf``: rapid).
    operations : tuple of dict
        Per operation: name, kind, source, tool, poses, metrics, reasons (``plan.json``).
    links : dict
        Counts, kinds, times and the per-link records.
    tool_changes : tuple of dict
        ``{"pose", "tool_number", "tool", "tool_length"}`` where a new tool starts.
    """

    moves: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    operation_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    block_feeds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    operations: tuple = ()
    links: dict = field(default_factory=dict)
    tool_changes: tuple = ()
    _machines: tuple = field(default=(), repr=False, compare=False)
    _gauges: tuple = field(default=(), repr=False, compare=False)

    def program_data(self, allow_infeasible: bool = False):
        """The :class:`~orient_opt.post.ProgramData` every post renders: the links' lifts
        and traverses as rapids (``rapid_before``), their plunges and the operations'
        feeds as ``block_feeds``, a :class:`~orient_opt.post.program.ToolCall` where the
        tool changes.

        Raises
        ------
        PostError
            For an infeasible plan unless ``allow_infeasible`` (then the header says why).
        """
        from ..errors import PostError
        from ..links import LIFT, TRAVERSE
        from ..post import ProgramData
        from ..post.program import ToolCall
        from .plan import _tool_description

        if self.status != "ok" and not allow_infeasible:
            raise PostError(f"plan is {self.status} ({'; '.join(self.reasons)}); no G-code written. "
                            "Pass allow_infeasible=True (--allow-infeasible) to write it anyway.")
        warnings = [] if self.status == "ok" else [f"INFEASIBLE PLAN: {r}" for r in self.reasons]
        rapid = np.isin(self.moves, (LIFT, TRAVERSE)) & ~self.retract_before
        finite = self.block_feeds[np.isfinite(self.block_feeds)]
        feed = float(max(self.feed_mm_min, finite.max() if finite.size else 0.0))
        bf = np.where(np.isfinite(self.block_feeds), self.block_feeds, feed)
        calls = tuple(ToolCall(pose=int(t["pose"]), tool_number=int(t["tool_number"]), tool=str(t["tool"]),
                               tool_length=float(t["gauge_length"]), machine=t["machine"])
                      for t in self._tool_calls()[1:])
        opts = dict(self.program_options)
        opts.pop("block_feeds", None)
        return ProgramData(
            job_name=self.job_name, machine=self.machine,
            tool=_tool_description(self.tool), tool_number=self.tool_number,
            tool_length=float(getattr(self.tool, "gauge_length", 0.0)),
            joints=self.joints, tips=self.tip, tool_axes=self.tool_axes,
            block_times=self.block_times, feed_mm_min=feed,
            passes=self.pass_index, retract_before=self.retract_before,
            header_metrics={k: v for k, v in self.metrics.items() if v is not None and not isinstance(v, dict)},
            warnings=warnings, **opts, block_feeds=bf if np.any(bf < feed) else None,
            rapid_before=rapid if rapid.any() else None, tool_changes=calls)

    def _tool_calls(self) -> list:
        return [dict(t, machine=self._machines[i], gauge_length=self._gauges[i])
                for i, t in enumerate(self.tool_changes)]

    def program(self, dialect: str | None = None, allow_infeasible: bool = False) -> tuple[str, str]:
        """Render the G-code program; returns ``(text, extension)`` (see :meth:`program_data`)."""
        from ..post import get_dialect, write_program
        name = dialect or self.dialect
        return write_program(self.program_data(allow_infeasible), name), get_dialect(name).extension

    def cl(self, retract: float = 5.0) -> str:
        """The plan as APT CL data (tips and axes in the table frame, the plan's feeds).

        Lifts and traverses of the links are ``RAPID``; a pass the post approaches from
        above (the start, a tool change) gets an approach point ``retract`` up its axis
        (``RAPID``) and a plunge at its feed; a last point ``retract`` above the end.
        """
        from ..io.cl import _cl_lines
        from ..io.external import ToolInfo
        from ..links import LIFT, TRAVERSE
        n = len(self.joints)
        rows_tip, rows_ax, rapid, feeds, tool_at = [], [], [], [], {}
        changes = {int(t["pose"]): t for t in self.tool_changes}
        for i in range(n):
            if i in changes and i > 0:
                tool_at[len(rows_tip)] = _tool_info(changes[i], self.operations)
            if self.retract_before[i] or i == 0:
                rows_tip.append(self.tip[i] + retract * self.tool_axes[i])
                rows_ax.append(self.tool_axes[i])
                rapid.append(True)
                feeds.append(np.inf)
                f = self.block_feeds[i - 1] if i > 0 and np.isfinite(self.block_feeds[i - 1]) else self.feed_mm_min
            else:
                f = self.block_feeds[i - 1]
            rows_tip.append(self.tip[i])
            rows_ax.append(self.tool_axes[i])
            r = int(self.moves[i]) in (LIFT, TRAVERSE) and not self.retract_before[i]
            rapid.append(r)
            feeds.append(np.inf if r else float(f))
        rows_tip.append(self.tip[-1] + retract * self.tool_axes[-1])
        rows_ax.append(self.tool_axes[-1])
        rapid.append(True)
        feeds.append(np.inf)
        first = _tool_info(self.tool_changes[0], self.operations) if self.tool_changes else None
        return "\n".join(_cl_lines(np.asarray(rows_tip), np.asarray(rows_ax), rapid, feeds,
                                    partno=self.job_name, tool=first, spindle_rpm=None, tool_at=tool_at,
                                    comments=(f"orient_opt plan of job {self.job_name} on {self.machine.name}",
                                              "tips and axes in the machine's table (workpiece) frame"))) + "\n"

    def to_dict(self) -> dict:
        from .._validate import jsonable
        d = super().to_dict()
        d["operations"] = jsonable(list(self.operations))
        d["links"] = jsonable({k: v for k, v in self.links.items()})
        d["tool_changes"] = jsonable(list(self.tool_changes))
        return d


def _tool_info(change: dict, operations) -> "ToolInfo":
    from ..io.external import ToolInfo
    op = operations[change["operation"]] if operations else {}
    d = op.get("cutter") or (None, None)
    return ToolInfo(number=int(change["tool_number"]), name=str(change["tool"]), diameter=d[0],
                    corner_radius=d[1], length=float(change["tool_length"]))


# --- operations ----------------------------------------------------------------------------
def order_faces(centres: np.ndarray, ends: np.ndarray | None = None) -> list[int]:
    """Machining order of faces: the first one given, then always the nearest unvisited one.

    Parameters
    ----------
    centres : (F, 3) float
        A representative point of each face (its parametric middle).
    ends : (F, 3) float, optional
        Where the tool leaves each face (default: its centre).

    Returns
    -------
    list of int
        A permutation of ``range(F)`` starting with 0.
    """
    c = np.asarray(centres, float)
    e = c if ends is None else np.asarray(ends, float)
    order, left = [0], set(range(1, len(c)))
    while left:
        last = e[order[-1]]
        nxt = min(left, key=lambda k: (float(np.linalg.norm(c[k] - last)), k))
        order.append(nxt)
        left.remove(nxt)
    return order


def _expand_faces(ops) -> list:
    """One operation per face of a face list, in :func:`order_faces` order."""
    from ..operations import OperationDef
    out = []
    for op in ops:
        s = op.spec.surface
        if s is None or not isinstance(s.face, list):
            out.append(op)
            continue
        from ..io import read_step           # OpenCascade's reader: only for a list of STEP faces
        path = op.job._existing("surface.step", s.step)
        faces = read_step(path)
        picked = []
        for sel in s.face:
            hit = [f for f in faces if (f.index == sel if isinstance(sel, int) else f.name == sel)]
            if not hit:
                from ..errors import JobError
                raise JobError(f"{op.job._where()}surface.face: {path.name} has no B-spline face {sel!r}; "
                               f"its faces are {[f.index for f in faces][:30]}")
            picked.append(hit[0])
        centres = []
        for f in picked:
            (u0, u1), (v0, v1) = f.bounds
            centres.append(f.surface.evaluate(0.5 * (u0 + u1), 0.5 * (v0 + v1)))
        for k in order_faces(np.asarray(centres)):
            f = picked[k]
            sub = op.spec.model_copy(update={
                "surface": s.model_copy(update={"face": f.index}),
                "job": op.spec.job.model_copy(update={"name": f"{op.spec.job.name} [face {f.index}]"})})
            job = dataclasses.replace(op.job, spec=sub)
            out.append(OperationDef(index=op.index, name=f"{op.name} [face {f.index}]", job=job,
                                    feed_given=op.feed_given))
    return out


def _plan_operation(op, progress, executor=None):
    from .run import plan_and_collider
    if op.is_external:
        from .external import plan_external      # the CL and G-code readers: only for a source
        return plan_external(op.job, feed_given=op.feed_given, progress=progress)
    p, collider = plan_and_collider(op.job, progress=progress, executor=executor)
    return p, {"block_feeds_mm_min": float(p.feed_mm_min), "collider": collider}


# --- the job -------------------------------------------------------------------------------
def plan(job, *, progress: bool = False, workers: int | None = None, cluster: str | None = None,
         executor=None) -> Plan:
    """Plan every operation of ``job`` and join them into one program.

    Parameters
    ----------
    job : Job
    progress : bool
        Progress bars of the operations' stages on stderr.
    workers, cluster, executor
        Where the stages' parallel work runs, as for :func:`orient_opt.planner.run.plan`
        (one executor for every operation).

    Returns
    -------
    Plan
        A :class:`JobPlan`, except for a single surface operation with links off and
        the safe-plane start (then :func:`orient_opt.planner.run.plan` as it is).
    """
    from .. import parallel
    from .join import join          # join builds JobPlan: imported here, not at the top
    from .run import plan as plan_surface
    if executor is None:
        with parallel.make_executor(workers=workers, cluster=cluster) as ex:
            return plan(job, progress=progress, executor=ex)
    t0 = time.perf_counter()
    ops = _expand_faces(job.operations())
    links_on = job.spec.links.enabled
    if len(ops) == 1 and not ops[0].is_external and not links_on and job.spec.links.start == "safe-plane":
        return plan_surface(ops[0].job, progress=progress, executor=executor)
    with parallel.use(executor):
        results = [(op, *_plan_operation(op, progress, executor)) for op in ops]
        t_ops = time.perf_counter() - t0
        return join(job, results, links_on, t_ops, time.perf_counter)
