"""Joining planned operations: links between passes and operations, tool changes, one
feed schedule over cuts and links (the second half of :func:`orient_opt.planner.job_plan.plan`).

Each pass end is joined to the next pass start (and an operation's last pose to the
next operation's first, with the same tool) by :func:`orient_opt.links.plan_links`,
checked against the part with the operation's tool; the joined poses are scheduled once
(cutting blocks at the operation's feed, lifts and plunges at the plunge feed, traverses
as rapids), and the baselines are re-timed with the same links.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..links import CUT, LINK_KINDS, TRAVERSE, Link, plan_links
from .start import start_link, start_options
from .collide import Collider, Part, load_mesh
from .frame import Frame
from .job_plan import JobPlan
from .job_records import baselines_like, operation_records, total_metrics

__all__ = ["join", "PLUNGE_SHARE"]

#: Plunge feed as a share of the cutting feed when the job gives none.
PLUNGE_SHARE = 0.5


def join(job, results, links_on: bool, t_ops: float, clock) -> JobPlan:
    """Join planned operations into one program: links, tool changes, one feed schedule.

    Parameters
    ----------
    job : Job
    results : list of (OperationDef, Plan, dict)
        Each operation with its plan and its extras (block feeds, the source's links).
    links_on : bool
        Plan links (``links.enabled``); otherwise the post's retract between passes.
    t_ops : float
        Seconds spent planning the operations.
    clock : callable
        ``time.perf_counter`` (the timings of the join).

    Returns
    -------
    JobPlan
    """
    t0 = clock()
    opts = job.spec.links.to_options()
    seq, state = _Seq(), _JoinState()
    single = len(results) == 1
    for k, (op, p, extra) in enumerate(results):
        state.reasons += list(p.reasons) if single else [f"{op.name}: {r}" for r in p.reasons]
        if op.tool_number not in state.colliders:
            state.colliders[op.tool_number] = _link_collider(op.job, p, extra) if links_on else None
        col = state.colliders[op.tool_number]
        starts = _pass_starts(p)
        ends = np.append(starts[1:] - 1, len(p.joints) - 1)
        feed = float(p.feed_mm_min)
        plunge = _plunge_feed(op.spec, feed)
        planned = (_operation_links(op, p, extra, state.prev, col, starts, ends, feed, plunge, opts)
                   if links_on else {})
        if state.prev is None or state.prev[0].tool_number != op.tool_number:
            state.tool_changes.append({"pose": len(seq), "operation": k,
                                       "tool_number": op.tool_number, "tool": _tool_text(p.tool),
                                       "tool_length": float(p.machine.tool_length)})
            state.machines.append(p.machine)
            state.gauges.append(float(getattr(p.tool, "gauge_length", 0.0)))
        if links_on:
            p = _retime_baselines(p, extra, planned, feed, plunge, opts)
            results[k] = (op, p, extra)
        _append_operation(seq, state, k, op, p, starts, ends, _cut_feeds(extra, len(p.joints)), planned)
        state.pass_base += int(np.max(p.pass_index)) + 1
        state.prev = (op, p, col, p.machine)
    a = seq.arrays()
    a["passes"] = _renumber(a["passes"])
    feeds, retract, sched = _joined_schedule(a, results)
    bt = np.asarray(sched.block_times, float)
    bt = np.where(bt > 0, bt, 1e-6)
    t_link = clock() - t0
    links = _links_summary(state.link_records, a, bt)
    state.reasons += links.pop("reasons")
    if job.spec.links.start != "safe-plane":
        op0, p0, extra0 = results[0]
        col0 = state.colliders.get(op0.tool_number) or _link_collider(op0.job, p0, extra0)
        links["start"] = start_link(job, p0.machine, col0, a["joints"][0])
    ops_records, totals = operation_records(results, a, bt, state.link_records)
    metrics = total_metrics(results, totals, sched, links)
    timings = {"operations": t_ops, "links": t_link, "total": t_ops + (clock() - t0)}
    return _job_plan(job, results, seq, state, a, feeds, retract, bt, metrics, timings, ops_records, links)


@dataclass
class _JoinState:
    """What the join carries from one operation to the next."""

    link_records: list = field(default_factory=list)
    reasons: list = field(default_factory=list)
    tool_changes: list = field(default_factory=list)
    machines: list = field(default_factory=list)
    gauges: list = field(default_factory=list)
    colliders: dict = field(default_factory=dict)
    pass_base: int = 0
    prev: tuple | None = None     # (op, plan, collider, machine) of the previous operation


def _operation_links(op, p, extra, prev, col, starts, ends, feed, plunge, opts) -> dict:
    """Links into every pass start of ``p`` but the first (and into its first pass from the
    previous operation when it has the same tool): ``{pass: (Link, checked)}``."""
    q_end, q_start, where = [], [], []
    if prev is not None and prev[0].tool_number == op.tool_number:
        q_end.append(prev[1].joints[-1])
        q_start.append(p.joints[0])
        where.append(0)
    for j in range(1, len(starts)):
        q_end.append(p.joints[ends[j - 1]])
        q_start.append(p.joints[starts[j]])
        where.append(j)
    if not q_end:
        return {}
    own = extra.get("source_links") if op.is_external else None
    n_internal = len(starts) - 1
    unchecked = dataclasses.replace(opts, direct=False, clearance=1e9)
    never = lambda t, a: np.zeros(len(t), bool)  # noqa: E731 - nothing to check against
    if col is None and own is not None and len(own) == n_internal and all(x is not None for x in own):
        # no part to check against: the source's own moves between its runs stay
        lk = [Link(kind="source", joints=x, moves=np.r_[np.full(len(x), TRAVERSE), TRAVERSE],
                   feeds=np.full(len(x) + 1, np.inf), lift_mm=(0.0, 0.0), clean=True, time_s=0.0)
              for x in own]
        if len(q_end) > n_internal:       # the link from the previous operation
            lk = plan_links(p.machine, np.asarray(q_end[:1]), np.asarray(q_start[:1]), never,
                            feed_mm_min=feed, plunge_mm_min=plunge, options=unchecked) + lk
        checked = False
    elif col is not None:
        lk = plan_links(p.machine, np.asarray(q_end), np.asarray(q_start), _check_fn(col),
                        feed_mm_min=feed, plunge_mm_min=plunge, options=opts)
        checked = True
    else:
        # nothing to check against: the safe plane (what a program without links does)
        lk = plan_links(p.machine, np.asarray(q_end), np.asarray(q_start), never,
                        feed_mm_min=feed, plunge_mm_min=plunge, options=unchecked)
        checked = False
    return {j: (link, checked) for j, link in zip(where, lk)}


def _append_operation(seq, state, k, op, p, starts, ends, feeds, planned) -> None:
    """Append operation ``k``'s passes to ``seq``, each after its planned link (if any)."""
    for j, (s0, e0) in enumerate(zip(starts, ends)):
        idx = np.arange(s0, e0 + 1)
        into = j in planned
        if into:
            link, checked = planned[j]
            li = len(state.link_records)
            state.link_records.append(_link_record(link, checked, k, j, op))
            m = len(link.joints)
            if m:
                lt, la = p.machine.forward(link.joints)
                seq.add(link.joints, lt, la, lt, link.moves[:m], link.feeds[:m], k,
                        state.pass_base + int(p.pass_index[s0]), True, False, li, is_link=True)
            first_move, first_feed, first_link = link.moves[-1], link.feeds[-1], li
        else:
            first_move, first_feed, first_link = CUT, np.nan, -1
        mv = np.full(len(idx), CUT)
        mv[0] = first_move
        fi = np.r_[first_feed, feeds[idx[1:] - 1]]
        lk_idx = np.full(len(idx), -1)
        lk_idx[0] = first_link
        rt = np.zeros(len(idx), bool)
        rt[0] = not into             # the post's own retract / approach (start, tool change, links off)
        seq.add(p.joints[idx], p.tip[idx], p.tool_axes[idx], p.cc_points[idx], mv, fi, k,
                state.pass_base + np.asarray(p.pass_index)[idx], p.inserted[idx], rt, lk_idx)


def _joined_schedule(a: dict, results):
    """Block feeds, retract flags and the feed schedule of the joined poses."""
    from ..feed import schedule
    n = len(a["joints"])
    feeds = a["feed_in"][1:].copy()
    retract = a["retract"]
    retract[0] = True
    # blocks into a post retract (start of an operation without a planned link): a rapid between stops
    rb = np.flatnonzero(retract[1:])
    feeds[rb] = np.inf
    feeds = np.where(np.isfinite(feeds) | np.isinf(feeds), feeds, float(results[0][1].feed_mm_min))
    stops = np.zeros(n, bool)
    stops[rb] = True
    stops[rb + 1] = True
    return feeds, retract, schedule(results[0][1].machine, a["joints"], a["tips"], feeds, stops=stops)


def _job_plan(job, results, seq, state, a, feeds, retract, bt, metrics, timings, ops_records, links):
    single = len(results) == 1
    first = results[0][1]
    rows0 = seq.rows_of(0)
    if single:
        timings = {**{k: v for k, v in first.timings.items() if k != "total"}, **timings}
    return JobPlan(
        job_name=job.name, machine=first.machine, tool=first.tool,
        status="ok" if not state.reasons else "infeasible", reasons=state.reasons,
        joints=a["joints"], tip=a["tips"], tool_axes=a["axes"], cc_points=a["cc"], pass_index=a["passes"],
        retract_before=retract, inserted=a["inserted"], block_times=bt, feed_mm_min=float(first.feed_mm_min),
        metrics=metrics, baselines=baselines_like(first.baselines, metrics) if single else {},
        timings=timings,
        collision=_reindexed_collision(first.collision, rows0) if single else
        {"operations": [r[1].collision for r in results]},
        series=_reindexed_series(first.series, rows0) if single else {}, smoothing=first.smoothing if single else
        {"operations": [r[1].smoothing for r in results]},
        dialect=job.spec.output.dialect, tool_number=results[0][0].tool_number, part_mesh=first.part_mesh,
        moves=a["moves"], operation_index=a["op"], block_feeds=feeds, operations=tuple(ops_records),
        links=links, tool_changes=tuple(state.tool_changes),
        program_options={**first.program_options, **start_options(links.get("start"))},
        warnings=list(dict.fromkeys(w if single else f"{op.name}: {w}"
                                    for op, p, _ in results for w in getattr(p, "warnings", []))),
        _machines=tuple(state.machines), _gauges=tuple(state.gauges))


def _link_collider(job, op_plan, extra):
    """The collision checker of the operation's tool against its part and the job's
    fixtures, for the links (None without a collision check): the operation's own
    (``extra["collider"]``: the part frame's checker, table-frame poses converted), else
    one built on the placed part (an existing toolpath's operation)."""
    c = job.spec.collision
    if not c.enabled or op_plan.part_mesh is None:
        return None
    if extra.get("collider") is not None:
        return extra["collider"]
    tool, machine = op_plan.tool, op_plan.machine
    frame = Frame.of_job(job)
    fixtures = tuple(frame.place(load_mesh(job.resolve(f), c.mesh_tol)) for f in c.fixtures)
    tess = c.part_mesh is None or job.resolve(c.part_mesh).suffix.lower() in (".step", ".stp")
    part = Part(mesh=op_plan.part_mesh, fixtures=fixtures, tessellated=tess)
    identity = Frame(rotation=np.eye(3), origin=np.zeros(3))
    return Collider.build(part, tool, machine, identity, c)


def _check_fn(collider):
    def check(tips, axes):
        return collider.check(tips, axes, distances=False, contacts=False, first_hit=True).pose_in_collision
    return check


def _plunge_feed(spec, feed: float) -> float:
    f = getattr(spec.feed, "plunge_mm_min", None)
    return float(f) if f is not None else PLUNGE_SHARE * float(feed)


#: The joined sequence's per-pose columns: name, dtype, row width (0: one value per pose).
#: ``feed_in``: feed of the block into the pose; ``link``: link index of that block, -1;
#: ``inserted_link``: a pose of a link.
_COLUMNS = (("joints", float, 5), ("tips", float, 3), ("axes", float, 3), ("cc", float, 3),
            ("moves", np.int64, 0), ("feed_in", float, 0), ("op", np.int64, 0),
            ("passes", np.int64, 0), ("inserted", bool, 0), ("retract", bool, 0),
            ("link", np.int64, 0), ("inserted_link", bool, 0))


class _Seq:
    """The joined pose sequence under construction: per column of :data:`_COLUMNS`, the
    list of its blocks of rows."""

    def __init__(self):
        self.blocks = {name: [] for name, _, _ in _COLUMNS}

    def __len__(self) -> int:
        return sum(len(a) for a in self.blocks["joints"])

    def add(self, joints, tips, axes, cc, moves, feed_in, op, passes, inserted, retract, link, is_link=False):
        n = len(joints)
        values = (joints, tips, axes, cc, moves, feed_in, op, passes, inserted, retract, link, is_link)
        for (name, dt, width), v in zip(_COLUMNS, values, strict=True):
            a = np.asarray(v, dt)
            self.blocks[name].append(a.reshape(n, width) if width else np.broadcast_to(a, (n,)).copy())

    def rows_of(self, k: int) -> np.ndarray:
        """Joined indices of operation ``k``'s own poses (not the link poses), in order."""
        op, link_pose = np.concatenate(self.blocks["op"]), np.concatenate(self.blocks["inserted_link"])
        return np.flatnonzero((op == k) & ~link_pose)

    def arrays(self) -> dict:
        """Every column but ``inserted_link``, concatenated."""
        return {name: np.concatenate(self.blocks[name]) for name, _, _ in _COLUMNS[:-1]}


def _pass_starts(p) -> np.ndarray:
    flags = np.asarray(p.retract_before, bool).copy()
    flags[0] = True
    return np.flatnonzero(flags)


def _cut_feeds(extra, n) -> np.ndarray:
    f = extra.get("block_feeds_mm_min")
    return np.broadcast_to(np.asarray(f, float), (n - 1,)).copy() if np.ndim(f) == 0 else np.asarray(f, float)



def _retime_baselines(p, extra, planned, feed, plunge, opts):
    """The plan with each baseline's ``cycle_time_s`` timed with the same links as the plan.

    A baseline's pass ``j`` is joined to pass ``j-1`` by the plan's link of the same kind
    and lift heights, built on the baseline's own end poses (not checked: a baseline is
    not a program); passes the plan has no link for (another pass structure) get the
    lowest lift. Its cycle time with the post's retracts stays as ``cycle_time_retract_s``.
    """
    from ..feed import schedule
    from ..links import _lift_joints
    if not p.baseline_poses:
        return p
    base = {k: dict(v) for k, v in p.baselines.items()}
    m = p.machine
    for name, poses in p.baseline_poses.items():
        met = base.get(name)
        if not met or "error" in met or poses.joints is None:
            continue
        q, n = np.asarray(poses.joints, float), len(poses.joints)
        flags = np.asarray(poses.breaks, bool).copy()
        flags[0] = True
        starts = np.flatnonzero(flags)
        cut = extra.get("baseline_feeds", {}).get(name, extra.get("block_feeds_mm_min", feed))
        cut = np.broadcast_to(np.asarray(cut, float), (n - 1,))
        rows, feeds, is_link = [q[:1]], [], []
        for j in range(1, len(starts) + 1):
            s0 = starts[j - 1]
            e0 = starts[j] - 1 if j < len(starts) else n - 1
            if j > 1:
                link = planned.get(j - 1, (None,))[0]
                kind = link.kind if link is not None else "lift"
                h0, h1 = link.lift_mm if link is not None else (opts.clearance, opts.clearance)
                if kind == "direct":
                    new = [feed]
                elif kind == "source" and link is not None:
                    rows.append(link.joints)
                    new = [np.inf] * (len(link.joints) + 1)
                else:
                    rows.append(_lift_joints(m, q[[s0 - 1, s0]], np.array([h0, h1])))
                    new = [np.inf, np.inf, plunge]
                feeds += new
                is_link += [True] * len(new)
                rows.append(q[s0:s0 + 1])
            rows.append(q[s0 + 1:e0 + 1])
            feeds += list(cut[s0:e0])
            is_link += [False] * (e0 - s0)
        qq = np.vstack(rows)
        tips, _ = m.forward(qq)
        sched = schedule(m, qq, tips, np.asarray(feeds, float))
        met["cycle_time_retract_s"] = met.get("cycle_time_s")
        met["cycle_time_s"] = float(sched.cycle_time_s)
        met["link_time_s"] = float(np.asarray(sched.block_times)[np.asarray(is_link, bool)].sum())
    return dataclasses.replace(p, baselines=base)


def _reindexed_series(series: dict, rows: np.ndarray) -> dict:
    """The operation's series with its pose indices (``clearance_index``) into the joined poses."""
    out = dict(series)
    if out.get("clearance_index"):
        out["clearance_index"] = rows[np.asarray(out["clearance_index"], np.int64)].tolist()
    return out


def _reindexed_collision(collision: dict, rows: np.ndarray) -> dict:
    out = dict(collision)
    if out.get("poses"):
        out["poses"] = [{**q, "index": int(rows[q["index"]])} if q.get("index") is not None else q
                        for q in out["poses"]]
    return out


def _renumber(passes):
    """Consecutive pass numbers in order of appearance."""
    _, inv = np.unique(passes, return_inverse=True)
    change = np.r_[True, passes[1:] != passes[:-1]]
    return np.cumsum(change) - 1


def _tool_text(tool) -> str:
    from .plan import _tool_description
    return _tool_description(tool)


def _link_record(link, checked, op_k, pass_j, op) -> dict:
    return {"operation": op_k, "into_pass": int(pass_j), "kind": link.kind, "clean": bool(link.clean) and checked,
            "checked": checked, "lift_mm": [float(link.lift_mm[0]), float(link.lift_mm[1])],
            "time_s": float(link.time_s), "samples": int(link.samples), "rejected": list(link.rejected)}


def _links_summary(records, a, bt) -> dict:
    """Counts, kinds and times of the links (their block times in the joined schedule)."""
    n_links = len(records)
    link_of_block = a["link"][1:]
    t = np.bincount(link_of_block[link_of_block >= 0], weights=bt[link_of_block >= 0], minlength=n_links)
    kinds = {k: sum(r["kind"] == k for r in records) for k in LINK_KINDS}
    unchecked = sum(not r["checked"] for r in records)
    colliding = sum(r["checked"] and not r["clean"] for r in records)
    for r, ti in zip(records, t):
        r["time_s"] = float(ti)
    reasons = [f"{colliding} links collide (no clean candidate up to the safe plane)"] if colliding else []
    return {"count": n_links, "kinds": kinds, "time_s": float(t.sum()), "colliding": colliding,
            "unchecked": unchecked, "samples_checked": int(sum(r["samples"] for r in records)),
            "records": records, "reasons": reasons}


