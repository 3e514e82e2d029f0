"""How long a program runs on its controller and how far the controller rounds its corners.

Each dialect names the model of its controller (``Dialect.controller``):

``"linuxcnc-2.9"``
    LinuxCNC 2.9's trajectory planner (:mod:`orient_opt.feed.lcnc`): every block that
    moves a rotary axis is blended parabolically with its neighbours, one corner at a
    time, at half its acceleration.  Checked against the LinuxCNC xyzac-trt simulator
    (``benchmarks/bench_controller.py``).
``"look-ahead"``
    A controller with path look-ahead that keeps the path (Fanuc AI contour control,
    Siemens CYCLE832, Heidenhain cycle 32): the path-exact time-optimal schedule of
    :func:`orient_opt.feed.schedule` in joint space.  Not checked on a real control.

The program is timed as written: the moves of
:func:`~orient_opt.post.program.build_motion` from the machine at ``start`` (by
default its home, all joints zero) through the safe start, the spindle's spin-up
dwell, the cut, the links and the final lift.  The motion queue runs dry (the
controller stops) at every dwell and kinematics switch.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from . import program as pg
from .program import ProgramData, build_motion

__all__ = ["ProgramTiming", "program_timing", "world_runs"]

#: Decimals the LinuxCNC posts write (mm and deg): the controller plans the rounded words.
_DECIMALS = 4


@dataclass(frozen=True)
class ProgramTiming:
    """The predicted run of one program on its controller.

    Attributes
    ----------
    model : str
        The controller model (``"linuxcnc-2.9"`` or ``"look-ahead"``).
    cycle_time_s : float
        From the first move to the end of the final lift, dwells included, s.
    dwell_s : float
        Time spent in dwells (the spindle's spin-up), s.
    program : ProgramData
        The program as the dialect writes it (``Dialect.prepare``: e.g. merged blocks,
        lengthened block times); the per-pose arrays below are its poses.
    pose_times : (N,) float
        Time at which each pose is reached, s from the program start.
    corner_error_mm : (N,) float
        Distance from each pose's planned tip to the path the controller runs (corner
        rounding; 0 where the controller stops, NaN for a model that keeps the path).
    """

    model: str
    cycle_time_s: float
    dwell_s: float
    program: ProgramData
    pose_times: np.ndarray
    corner_error_mm: np.ndarray

    @property
    def cut_corner_error_max_mm(self) -> float:
        """Largest corner rounding between two cut blocks (not at a plunge), mm."""
        ce = np.array(self.corner_error_mm, float)
        ce[self.program.starts] = np.nan
        return float(np.nanmax(ce)) if np.isfinite(ce).any() else float("nan")


@dataclass(frozen=True)
class _Run:
    """Moves between two points where the motion queue runs dry."""

    coords: np.ndarray        # (K+1, 5) world points (mm, deg): start then each move's end
    v_request: np.ndarray     # (K,) requested speed (TP units / s), inf for rapids
    exact_stop: np.ndarray    # (K,) block ends with an exact stop (spindle at-speed wait)
    pose: np.ndarray          # (K,) plan pose each move ends on, -1 for auxiliary points
    tips: np.ndarray          # (K+1, 3) planned tip at each point (NaN where none)
    world: str                # "joint" or "tcp": what the coordinates are
    joints: np.ndarray        # (K+1, 5) machine joints (rad) at each point


def _deg(j):
    return np.concatenate([j[..., :3], np.degrees(j[..., 3:])], axis=-1)


def world_runs(program: ProgramData, mode: str, start=None, stops=None, caps=None) -> tuple[list[_Run], float]:
    """The program's moves as the controller plans them, split where it stops.

    Parameters
    ----------
    program : ProgramData
    mode : {"joint", "tcp"}
        The kinematics the cut runs under: the world coordinates are the joints, or
        the tip (plus the tool length along Z, as G43 puts it) and the rotaries.
        Lifts and the start rotation run in joint space in both.
    start : (5,) float, optional
        Machine joints (mm, rad) before the program; default zeros (homed).
    stops : (N,) bool, optional
        Poses the feed move ending on them stops at exactly (``Dialect.exact_stops``).
    caps : callable, optional
        ``caps(program, motion) -> (M,)`` tip feeds (mm/min) the dialect lowers the TCP
        plunges and rapids to (``Dialect.joint_speed_caps``; inf: unchanged).

    Returns
    -------
    runs : list of _Run
    dwell_s : float
    """
    p = program
    mo = build_motion(p)
    q0 = np.zeros(5) if start is None else np.asarray(start, float).reshape(5)
    lift_z = mo.joints[-1, 2]
    dwell = p.spin_up_s if p.spindle_rpm is not None else 0.0
    if p.start_joints is not None:
        # the program starts where the machine stands: one rapid to the first approach point,
        # in TCP mode in joint space, then the switch to TCP stops the queue
        runs, first, start_j = [], 1, np.asarray(p.start_joints, float)
        if mode == "tcp":
            pts = np.array([start_j, mo.joints[1]])
            runs = [_Run(coords=np.round(_deg(pts), _DECIMALS), v_request=np.full(1, np.inf),
                         exact_stop=np.zeros(1, bool), pose=np.full(1, -1), tips=np.full((2, 3), np.nan),
                         world="joint", joints=pts)]
            first, start_j = 2, mo.joints[1]
    else:
        runs, first, start_j = _safe_start(p, mo, q0, lift_z, mode)
    cap = None if caps is None else np.asarray(caps(p, mo), float)
    return _body_runs(p, mo, runs, first, start_j, lift_z, mode, stops, cap), dwell


def _safe_start(p, mo, q0, lift_z, mode):
    """The runs of the safe start (lift, rotation, in TCP mode the move above), the
    first motion slot after them and the joints there."""
    pts = [q0.copy()]
    cur = q0.copy()
    cur[2] = lift_z
    pts.append(cur.copy())                                  # G53 Z lift
    rot = cur.copy()
    rot[3:] = mo.joints[1, 3:]
    pts.append(rot)                                         # rotaries to the first pose
    head = _Run(coords=np.round(_deg(np.array(pts)), _DECIMALS), v_request=np.full(2, np.inf),
                exact_stop=np.zeros(2, bool), pose=np.full(2, -1), tips=np.full((3, 3), np.nan),
                world="joint", joints=np.array(pts))
    runs = [head]
    first = 2                                               # ABOVE
    start_j = rot
    if mode == "tcp":
        # the move above the part and the descent to the approach point run in joint space,
        # then the switch to TCP stops the queue
        pts = np.array([rot, mo.joints[2], mo.joints[3]])
        runs.append(_Run(coords=np.round(_deg(pts), _DECIMALS), v_request=np.full(2, np.inf),
                         exact_stop=np.zeros(2, bool), pose=np.full(2, -1), tips=np.full((3, 3), np.nan),
                         world="joint", joints=pts))
        first, start_j = 4, mo.joints[3]
    return runs, first, start_j


def _body_runs(p, mo, runs, first, start_j, lift_z, mode, stops, cap=None):
    """``runs`` and the program's runs from motion slot ``first`` (joints ``start_j``
    before it) to the end lift."""
    body = slice(first, len(mo.kind) - 1)                   # .. the final RETRACT
    kind, joints, tips = mo.kind[body], mo.joints[body], mo.tips[body]
    pose, t = mo.pose[body], mo.time_s[body]
    j_all = np.vstack([start_j, joints])
    if mode == "joint":
        w = _deg(j_all)
    else:
        tip0 = np.asarray(p.machine.forward(start_j[None])[0], float).reshape(3)
        w = np.column_stack([np.vstack([tip0, tips]), np.degrees(j_all[:, 3:])])
        w[:, 2] += p.tool_length
    w = np.round(w, _DECIMALS)
    seg = np.diff(w, axis=0)
    xyz = np.linalg.norm(seg[:, :3], axis=1)
    L = np.where(xyz > 0, xyz, np.linalg.norm(seg[:, 3:], axis=1))
    feed = np.isin(kind, pg.FEED_KINDS)
    if mode == "joint":                                     # G93: L * F / 60 with F = 60 / t
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.where(feed, L / np.where(feed, t, 1.0), np.inf)
    else:                                                   # G94 at the tip
        f_cut = np.full(len(kind), p.feed_mm_min)
        if p.block_feeds is not None:
            cut_pose = pose[kind == pg.CUT]
            f_cut[kind == pg.CUT] = p.block_feeds[cut_pose - 1]
        c = np.full(len(kind), np.inf) if cap is None else cap[body]
        v = np.where(kind == pg.PLUNGE, np.minimum(p.plunge_mm_min, c) / 60.0,
                     np.where(kind == pg.CUT, f_cut / 60.0, c / 60.0))
    exact = np.zeros(len(kind), bool)
    if p.spindle_rpm is not None:                           # the first feed waits for the spindle
        first_feed = int(np.flatnonzero(feed)[0])
        if first_feed > 0:
            exact[first_feed - 1] = True
    if stops is not None:
        exact |= feed & (pose >= 0) & np.asarray(stops, bool)[np.maximum(pose, 0)]
    ptips = np.vstack([np.full(3, np.nan), np.where((pose >= 0)[:, None], tips, np.nan)])
    cut = _Run(coords=w, v_request=v, exact_stop=exact, pose=pose, tips=ptips, world=mode,
               joints=j_all)
    last = mo.joints[-2]
    end_pts = np.array([last, np.r_[last[:2], lift_z, last[3:]]])
    tail = _Run(coords=np.round(_deg(end_pts), _DECIMALS), v_request=np.full(1, np.inf),
                exact_stop=np.zeros(1, bool), pose=np.full(1, -1), tips=np.full((2, 3), np.nan),
                world="joint", joints=end_pts)
    if mode == "joint":
        # no kinematics switch between the cut and the end lift: one queue
        merged = _Run(coords=np.vstack([cut.coords, tail.coords[1:]]),
                      v_request=np.r_[cut.v_request, tail.v_request],
                      exact_stop=np.r_[cut.exact_stop, tail.exact_stop], pose=np.r_[cut.pose, tail.pose],
                      tips=np.vstack([cut.tips, tail.tips[1:]]), world="joint",
                      joints=np.vstack([cut.joints, tail.joints[1:]]))
        return runs + [merged]
    return runs + [cut, tail]


def _machine_forward(machine):
    from ..feed.lcnc import WorldForward
    return WorldForward(machine)


class _CornerMemo(threading.local):
    """The corner errors of the last few runs timed in this thread, per junction.

    The joint dialect's corner preparation (``LinuxCNCJoint.prepare``) times one
    program again and again with a few block times changed, then the result once
    more.  A junction whose run points, tips and blend (speeds, duration,
    acceleration) are unchanged has the same error: only the others are computed.
    """

    SIZE = 4

    def __init__(self):
        self.entries = []

    def errors(self, machine, r, times) -> np.ndarray:
        from ..feed.lcnc import corner_error

        tips = _fill_tips(r, machine)
        joint = bool(r.world == "joint" and np.isfinite(r.tips).any())
        hit = next((i for i, e in enumerate(self.entries) if e["machine"] is machine and e["joint"] == joint
                    and e["coords"].shape == r.coords.shape and np.array_equal(e["coords"], r.coords)
                    and np.array_equal(e["tips"], tips)), None)
        prev = todo = None
        if hit is not None:
            prev = self.entries.pop(hit)
            todo = ~(np.all(prev["blend_speed"] == times.blend_speed, axis=1)
                     & (prev["overlap"] == times.overlap) & (prev["accel"][:-1] == times.accel[:-1]))
        ce = corner_error(times, r.coords, tips, forward=_machine_forward(machine) if joint else None,
                          junctions=todo)
        if prev is not None:
            ce = np.where(todo, ce, prev["err"])
        self.entries = [dict(machine=machine, joint=joint, coords=r.coords, tips=tips,
                             blend_speed=times.blend_speed, overlap=times.overlap, accel=times.accel,
                             err=ce)] + self.entries[:self.SIZE - 1]
        return ce


_CORNERS = _CornerMemo()


def program_timing(program: ProgramData, dialect, start=None) -> ProgramTiming:
    """Predict the run of ``program`` written in ``dialect`` on its controller.

    Parameters
    ----------
    program : ProgramData
    dialect : str or Dialect
    start : (5,) float, optional
        Machine joints before the program (mm, rad); default zeros.

    Returns
    -------
    ProgramTiming
    """
    from .registry import get_dialect

    d = get_dialect(dialect) if isinstance(dialect, str) else dialect
    p = d.prepare(program)
    if p.tool_changes:
        # each tool's part runs as a program of its own, from where the previous one stopped
        n = p.n_poses
        pose_t, corner = np.full(n, np.nan), np.full(n, np.nan)
        total = dwell = 0.0
        here = start
        for a, seg in pg.tool_segments(p):
            t = _prepared_timing(seg, d, here)
            b = a + seg.n_poses
            pose_t[a:b], corner[a:b] = total + t.pose_times, t.corner_error_mm
            total += t.cycle_time_s
            dwell += t.dwell_s
            here = np.r_[seg.joints[-1][:2], seg.safe_z, seg.joints[-1][3:]]
        return ProgramTiming(model=d.controller, cycle_time_s=float(total), dwell_s=float(dwell), program=p,
                             pose_times=pose_t, corner_error_mm=corner)
    return _prepared_timing(p, d, start)


def _prepared_timing(p, d, start) -> ProgramTiming:
    stops = d.exact_stops(p) if hasattr(d, "exact_stops") else None
    runs, dwell = world_runs(p, d.mode, start, stops=stops, caps=getattr(d, "joint_speed_caps", None))
    n = p.n_poses
    pose_t = np.full(n, np.nan)
    corner = np.full(n, np.nan if d.controller == "look-ahead" else 0.0)
    t0 = 0.0
    for k, r in enumerate(runs):
        if d.controller == "linuxcnc-2.9":
            tt, ends = _lcnc_run(p, r, corner)
        else:
            tt, ends = _lookahead_run(p, r)
        has = r.pose >= 0
        pose_t[r.pose[has]] = t0 + ends[has]
        t0 += tt
        if k == 0:
            t0 += dwell                                     # spin-up after the start rotation
    return ProgramTiming(model=d.controller, cycle_time_s=float(t0), dwell_s=float(dwell), program=p,
                         pose_times=pose_t, corner_error_mm=corner)


def _lcnc_run(p, r, corner):
    from ..feed.lcnc import TPSettings, tp_time

    st = TPSettings.from_machine(p.machine)
    times = tp_time(r.coords, r.v_request, settings=st, tolerance=p.blend_tol, exact_stop=r.exact_stop)
    ce = _CORNERS.errors(p.machine, r, times)
    # the corner at the end of block k (k = 0..K-2) is the pose block k ends on
    cut_corner = (r.pose[:-1] >= 0) & (r.pose[1:] >= 0)
    corner[r.pose[:-1][cut_corner]] = ce[cut_corner]
    return times.total_s, times.end


def _fill_tips(r, machine):
    """Tips at every point of a run (the auxiliary points' from the kinematics)."""
    tips = r.tips.copy()
    miss = ~np.isfinite(tips).all(axis=1)
    if miss.any():
        tips[miss] = np.asarray(machine.forward(r.joints[miss])[0], float)
    return tips


def _lookahead_run(p, r):
    from ..feed import schedule

    feed = np.where(np.isfinite(r.v_request), r.v_request * 60.0, np.inf)
    sched = schedule(p.machine, r.joints, _fill_tips(r, p.machine), feed)
    return sched.cycle_time_s, sched.times[1:]


def predict(machine, joints, tips, tool_axes, block_times, retract_before, feed_mm_min, *,
            dialect: str, passes=None, tool_length: float | None = None, options: dict | None = None,
            start=None) -> dict:
    """Controller metrics of a planned joint path written in ``dialect``.

    The planner's hook: builds the :class:`ProgramData` the post would write and
    times it (:func:`program_timing`).

    Returns
    -------
    dict
        ``cycle_time_s`` (the program on its controller, dwells included) and
        ``corner_error_max_mm`` (largest predicted corner rounding between two cut
        blocks, NaN for a path-keeping controller).
    """
    n = len(joints)
    bt = np.maximum(np.asarray(block_times, float), 1e-9)     # duplicate poses take no time
    rb = np.zeros(n, bool) if retract_before is None else np.asarray(retract_before, bool)
    prog = ProgramData(
        job_name="timing", machine=machine, tool="", tool_number=1,
        tool_length=float(getattr(machine, "tool_length", 0.0) if tool_length is None else tool_length),
        joints=joints, tips=tips, tool_axes=tool_axes, block_times=bt, feed_mm_min=feed_mm_min,
        passes=np.cumsum(rb) if passes is None else passes, retract_before=rb, **(options or {}))
    t = program_timing(prog, dialect, start)
    return {"cycle_time_s": t.cycle_time_s, "corner_error_max_mm": t.cut_corner_error_max_mm}
