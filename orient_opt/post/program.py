"""The data every G-code post renders, and the motion sequence the posts share.

:class:`ProgramData` is the post stage's input: the plan's poses in both joint
space and workpiece space, the feed schedule's block times, the pass structure
(where the tool retracts) and the text that goes into the header.

:func:`build_motion` turns it into the ordered list of moves every dialect writes
(safe start, approach, plunge, cut blocks, retract/link between passes, final
retract), so that the dialects differ only in how a move is spelled.  The motion
model is documented once here:

* **Safe start.**  The spindle goes to the machine-coordinate height ``safe_z``
  (tool length compensation off; ``safe_z`` is the clearance plane of the start and
  the end), the rotary axes turn to the first pose's angles, the spindle and the
  coolant start and the spindle gets ``spin_up_s`` to reach its speed, tool centre
  point control (where the dialect has it) comes on, the tool moves horizontally
  (constant machine Z) above the first approach point, then down to it.
  With ``start_joints`` (the machine is known to stand there at cycle start, e.g.
  homed) the spindle, coolant and tool centre point control come on where it stands
  and one rapid takes it to the first approach point (the planner checks that move).
* **Approach / plunge.**  The approach point of pose *i* is ``tips[i] + retract *
  tool_axes[i]`` with pose *i*'s orientation; the plunge from it to pose *i* is a
  feed move at ``plunge_mm_min`` along the tool axis.
* **Cut blocks.**  Pose *i-1* to pose *i* at feed; in inverse-time dialects the
  block lasts ``block_times[i-1]`` seconds (the feed schedule's time).
* **Retract / link** (where ``retract_before[i]``): rapid from pose *i-1* along
  its tool axis by ``retract``, rapid to the approach point of pose *i* (the rotary
  axes move during this link), plunge.  The link is a straight rapid at the
  retract distance: the planner must choose ``retract`` so that it clears the part.
* **Planned links** (where ``rapid_before[i]``): pose *i* is reached by a rapid, a
  link's lift or traverse the planner checked (:mod:`orient_opt.links`); the plunge
  of such a link is a cut block at its ``block_feeds`` feed.
* **Tool changes** (``tool_changes``, each at a ``retract_before`` pose): after the
  retract, the end of one tool's part (lift to ``safe_z``, spindle off), the tool
  change, and the safe start of the next tool's part with its tool length.
* **End.**  Rapid retract along the last tool axis by ``retract``, tool centre
  point control off, spindle to ``safe_z`` in machine coordinates, coolant and
  spindle off, program end.

The dialects spell these moves through the hooks of
:class:`orient_opt.post._base.Dialect` (a template method).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validate import as_float_array, as_unit_vectors, positive, readonly
from ..errors import InputError, PostError, ShapeError
from ..feed.budget import DEFAULT_CONTOUR_TOL, DEFAULT_ORIENTATION_BLEND_DEG, DEFAULT_SHARES

#: How far from unit length a tool axis may be (the plan's axes are normalised).
AXIS_UNIT_TOL = 1e-6
#: Spindle direction -> the M code every dialect here uses for it.
SPINDLE_DIRECTIONS = {"cw": 3, "ccw": 4}
#: Coolant -> the M code that starts it (None: no coolant); M9 stops either.
COOLANTS = {"flood": 8, "mist": 7, "off": None}


@dataclass(frozen=True)
class ToolCall:
    """A tool that takes over at pose ``pose`` of a program (:attr:`ProgramData.tool_changes`).

    Attributes
    ----------
    pose : int
        First pose cut with it (a ``retract_before`` pose, > 0).
    tool_number : int
    tool : str
        Its description (header).
    tool_length : float
        Gauge length, mm.
    machine : Machine
        The machine with this tool's kinematic tool length (its poses' joints hold it).
    """

    pose: int
    tool_number: int
    tool: str
    tool_length: float
    machine: Any


@dataclass(frozen=True, eq=False)
class ProgramData:
    """Everything a G-code post needs about one plan.

    Parameters
    ----------
    job_name : str
        Name of the job (header, program name).
    machine : orient_opt.kinematics.Machine
        The machine the joints belong to; the posts use ``name``, ``axis_names``,
        ``forward``, ``joints_from_rotary`` and ``position_max`` (for the default
        ``safe_z``).
    tool : str
        Human description of the tool assembly (header only).
    tool_number : int
        Tool / offset number (``T``, ``H``, ``D``, ``TOOL CALL``), >= 0.
    tool_length : float
        Gauge length in mm (header; the controller's tool table must agree).  The
        joint-space dialect requires it to equal ``machine.tool_length`` (the joints
        hold the tool); 0 means unknown and skips that check.
    joints : (N, 5) float
        Machine joints per pose, X Y Z in mm then the two rotaries in radians.
    tips : (N, 3) float
        Tool tip per pose in workpiece coordinates, mm.
    tool_axes : (N, 3) float
        Unit tool axis per pose (tip -> spindle) in workpiece coordinates.
    block_times : (N-1,) float
        Duration of the block from pose i to pose i+1 in seconds (feed schedule), > 0.
    feed_mm_min : float
        Programmed tip feed, mm/min, > 0.
    passes : (N,) int
        Pass index per pose.
    retract_before : (N,) bool
        True where the tool retracts and rapids before pose i (pose 0 is always
        approached from the safe start whatever its flag).
    header_metrics : dict
        The plan's verified metrics, printed in the header (key = value).
    warnings : sequence of str
        Printed prominently at the top of the header (and as operator messages
        where the dialect has them), followed by a program stop ``M0``.
    retract : float
        Retract / approach distance along the tool axis, mm, > 0.
    safe_z : float or None
        Machine-coordinate Z of the spindle at the start and the end, mm; None uses
        ``machine.position_max[2]`` (top of Z travel).
    spindle_rpm : float or None
        Spindle speed: started (``S.. M3``/``M4``) above the part before the first
        approach and stopped at the end.  None writes no spindle words and a header
        line saying the spindle is not programmed.
    program_number : int
        Program number for dialects that have one (Fanuc ``O....``), 1..9999.
    spindle_direction : {"cw", "ccw"}
        ``M3`` (clockwise seen from the spindle) or ``M4``.
    spin_up_s : float
        Dwell after the spindle start, before the tool moves towards the part, s (>= 0).
    coolant : {"flood", "mist", "off"}
        ``M8`` / ``M7`` with the spindle start (``M9`` at the end), or none.
    plunge_mm_min : float or None
        Feed of the plunge from each approach point along the tool axis; None: the
        cut feed ``feed_mm_min``.
    blend_tol : float
        The controller's contour (blend) tolerance, mm, > 0: LinuxCNC ``G64 P``,
        Siemens ``CYCLE832``, Heidenhain ``CYCL DEF 32``, Fanuc AI contour control
        (:mod:`orient_opt.feed.budget` gives the job's share).
    orientation_tol_deg : float
        Orientation tolerance for controllers that take one (Siemens, Heidenhain), deg;
        also how far a TCP post's linear rotary interpolation over merged blocks may
        depart from the planned angles.
    path_tol : float
        How far a TCP post may move the tip path off the planned poses by writing one
        block for several collinear ones, mm (the budget's nonlinear share: under TCP
        kinematics there is no joint-interpolation error to spend it on).
    cutter_radius : float
        Distance from the tip along the tool axis of the cutter's centre (ball centre),
        mm, >= 0: merged blocks keep it within ``path_tol`` of the planned poses too
        (with the tip fixed, an orientation error moves the cutting ball).
    rapid_before : (N,) bool or None
        True where pose i is reached by a rapid (a planned link's lift or traverse).
    tool_changes : tuple of ToolCall
        Tools taking over at later poses (the first tool is ``tool_number``...).
    start_joints : (5,) float or None
        Machine joints (mm, rad) the machine stands at when the program starts: one
        rapid from there to the first approach point instead of the safe start's
        lift, rotation and traverse.  None: the safe start (from anywhere).
    block_feeds : (N-1,) float or None
        Tip feed of each cut block for the TCP dialects, mm/min (``feed_mm_min`` or
        less, :func:`cap_joint_speed`); None: ``feed_mm_min`` everywhere.
    """

    job_name: str
    machine: Any
    tool: str
    tool_number: int
    tool_length: float
    joints: np.ndarray
    tips: np.ndarray
    tool_axes: np.ndarray
    block_times: np.ndarray
    feed_mm_min: float
    passes: np.ndarray
    retract_before: np.ndarray
    header_metrics: dict = field(default_factory=dict)
    warnings: tuple = ()
    retract: float = 5.0
    safe_z: float | None = None
    spindle_rpm: float | None = None
    program_number: int = 1
    spindle_direction: str = "cw"
    spin_up_s: float = 2.0
    coolant: str = "flood"
    plunge_mm_min: float | None = None
    blend_tol: float = DEFAULT_CONTOUR_TOL * DEFAULT_SHARES[2]
    orientation_tol_deg: float = DEFAULT_ORIENTATION_BLEND_DEG
    path_tol: float = DEFAULT_CONTOUR_TOL * DEFAULT_SHARES[1]
    cutter_radius: float = 0.0
    block_feeds: np.ndarray | None = None
    rapid_before: np.ndarray | None = None
    tool_changes: tuple = ()
    start_joints: np.ndarray | None = None

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        if not isinstance(self.job_name, str) or not self.job_name.strip():
            raise InputError(f"job_name must be a non-empty string; received {self.job_name!r}")
        for attr in ("name", "axis_names", "forward"):
            if not hasattr(self.machine, attr):
                raise InputError(f"machine must be an orient_opt.kinematics Machine (needs .{attr}); "
                                 f"received {type(self.machine).__name__}")
        if len(tuple(self.machine.axis_names)) != 5:
            raise InputError(f"machine.axis_names must name 5 axes; received {self.machine.axis_names!r}")
        set_("tool", str(self.tool))
        if isinstance(self.tool_number, bool) or not isinstance(self.tool_number, (int, np.integer)) \
                or self.tool_number < 0:
            raise InputError(f"tool_number must be an integer >= 0; received {self.tool_number!r}")
        set_("tool_number", int(self.tool_number))
        set_("tool_length", positive("tool_length", self.tool_length, allow_zero=True))

        joints = as_float_array("joints", self.joints, shape=(None, 5))
        n = len(joints)
        if n < 1:
            raise ShapeError("joints must hold at least one pose; received shape (0, 5)")
        tips = as_float_array("tips", self.tips, shape=(n, 3))
        axes = as_unit_vectors("tool_axes", self.tool_axes, n=n, tol=AXIS_UNIT_TOL, what="pose")
        bt = as_float_array("block_times", self.block_times, shape=(n - 1,))
        badt = np.flatnonzero(bt <= 0)
        if badt.size:
            raise InputError(f"block_times must be > 0 s; received {bt[badt[0]]} at block {badt[0]} "
                             f"(pose {badt[0]} -> {badt[0] + 1})")
        passes_f = as_float_array("passes", self.passes, shape=(n,))
        if np.any(passes_f != np.round(passes_f)):
            i = int(np.flatnonzero(passes_f != np.round(passes_f))[0])
            raise InputError(f"passes must be integers; received {passes_f[i]} at pose {i}")
        rb = np.asarray(self.retract_before)
        if rb.shape != (n,):
            raise ShapeError(f"retract_before must have shape ({n},); received shape {rb.shape}")
        if rb.dtype != bool and not np.all(np.isin(rb, (0, 1))):
            raise InputError(f"retract_before must be booleans; received dtype {rb.dtype}")
        set_("joints", readonly(joints))
        set_("tips", readonly(tips))
        set_("tool_axes", readonly(axes))
        set_("block_times", readonly(bt))
        set_("passes", readonly(passes_f.astype(np.int64)))
        set_("retract_before", readonly(rb.astype(bool)))
        set_("feed_mm_min", positive("feed_mm_min", self.feed_mm_min))
        set_("retract", positive("retract", self.retract))
        if not isinstance(self.header_metrics, dict):
            raise InputError(f"header_metrics must be a dict; received {type(self.header_metrics).__name__}")
        if isinstance(self.warnings, str):
            raise InputError("warnings must be a sequence of strings; received a single string")
        set_("warnings", tuple(str(w) for w in self.warnings))
        if self.safe_z is None:
            pmax = getattr(self.machine, "position_max", None)
            if pmax is None or not np.isfinite(np.asarray(pmax, float)[2]):
                raise InputError("safe_z must be given when the machine has no finite position_max[2]")
            set_("safe_z", float(np.asarray(pmax, float)[2]))
        else:
            v = float(self.safe_z)
            if not np.isfinite(v):
                raise InputError(f"safe_z must be finite; received {self.safe_z!r}")
            set_("safe_z", v)
        if self.spindle_rpm is not None:
            set_("spindle_rpm", positive("spindle_rpm", self.spindle_rpm))
        if isinstance(self.program_number, bool) or not isinstance(self.program_number, (int, np.integer)) \
                or not 1 <= self.program_number <= 9999:
            raise InputError(f"program_number must be an integer in 1..9999; received {self.program_number!r}")
        set_("program_number", int(self.program_number))
        if self.spindle_direction not in SPINDLE_DIRECTIONS:
            raise InputError(f"spindle_direction must be one of {sorted(SPINDLE_DIRECTIONS)}; "
                             f"received {self.spindle_direction!r}")
        if self.coolant not in COOLANTS:
            raise InputError(f"coolant must be one of {sorted(COOLANTS)}; received {self.coolant!r}")
        set_("spin_up_s", positive("spin_up_s", self.spin_up_s, allow_zero=True))
        set_("plunge_mm_min", self.feed_mm_min if self.plunge_mm_min is None
             else positive("plunge_mm_min", self.plunge_mm_min))
        set_("blend_tol", positive("blend_tol", self.blend_tol))
        set_("orientation_tol_deg", positive("orientation_tol_deg", self.orientation_tol_deg))
        set_("path_tol", positive("path_tol", self.path_tol, allow_zero=True))
        set_("cutter_radius", positive("cutter_radius", self.cutter_radius, allow_zero=True))
        if self.block_feeds is not None:
            bf = as_float_array("block_feeds", self.block_feeds, shape=(n - 1,))
            if np.any(bf <= 0) or np.any(bf > self.feed_mm_min * (1 + 1e-12)):
                raise InputError(f"block_feeds must be > 0 and at most feed_mm_min {self.feed_mm_min:g}")
            set_("block_feeds", readonly(bf))
        if self.rapid_before is not None:
            rp = np.asarray(self.rapid_before, bool)
            if rp.shape != (n,):
                raise ShapeError(f"rapid_before must have shape ({n},); received shape {rp.shape}")
            if np.any(rp & self.retract_before) or (n and rp[0]):
                raise InputError("rapid_before must be False at pose 0 and at every retract_before pose "
                                 "(the post approaches those from above)")
            set_("rapid_before", readonly(rp))
        calls = tuple(self.tool_changes)
        poses = [c.pose for c in calls]
        if any(not isinstance(c, ToolCall) for c in calls) or poses != sorted(set(poses)) \
                or any(not 0 < q < n or not self.retract_before[q] for q in poses):
            raise InputError(f"tool_changes must be ToolCall values at increasing retract_before poses in "
                             f"1..{n - 1}; received poses {poses}")
        set_("tool_changes", calls)
        if self.start_joints is not None:
            set_("start_joints", readonly(as_float_array("start_joints", self.start_joints, shape=(5,))))

    @property
    def n_poses(self) -> int:
        return len(self.joints)

    @property
    def starts(self) -> np.ndarray:
        """(k,) int: poses approached from above (pose 0 and every ``retract_before`` pose)."""
        flags = self.retract_before.copy()
        flags[0] = True
        return np.flatnonzero(flags)


# --- the shared motion sequence --------------------------------------------------------
#: Move kinds.  Rapid moves: START_LIFT (machine Z to safe_z, no TCP), START_ROTATE
#: (rotaries to the first pose, no TCP), ABOVE, APPROACH, RETRACT, END_LIFT.
#: Feed moves: PLUNGE (approach point -> pose), CUT (pose -> pose).
#: LINK (rapid onto a pose of a planned link) and TOOL_CHANGE (no motion: the next
#: tool, then its own START_LIFT, START_ROTATE, ABOVE) are rapids too.  START_AT (no
#: motion: the machine at ``start_joints``) replaces START_LIFT, START_ROTATE, ABOVE.
START_LIFT, START_ROTATE, ABOVE, APPROACH, PLUNGE, CUT, RETRACT, END_LIFT, LINK, TOOL_CHANGE, START_AT = range(11)
KIND_NAMES = ("start-lift", "start-rotate", "above", "approach", "plunge", "cut", "retract", "end-lift",
              "link", "tool-change", "start-at")
FEED_KINDS = (PLUNGE, CUT)


@dataclass(frozen=True, eq=False)
class Motion:
    """The ordered moves of a program (all arrays share the first dimension M).

    Attributes
    ----------
    kind : (M,) int
        One of the move-kind constants of this module.
    joints : (M, 5) float
        Machine joints at the end of the move (rotaries in radians).
    tips : (M, 3) float
        Tool tip at the end of the move, workpiece coordinates.
    axes : (M, 3) float
        Unit tool axis at the end of the move, workpiece coordinates.
    pose : (M,) int
        Pose index the move ends on, -1 for auxiliary points.
    time_s : (M,) float
        Duration of feed moves (CUT: the schedule's block time; PLUNGE:
        ``retract / plunge feed``), NaN for rapids.
    """

    kind: np.ndarray
    joints: np.ndarray
    tips: np.ndarray
    axes: np.ndarray
    pose: np.ndarray
    time_s: np.ndarray

    @property
    def is_feed(self) -> np.ndarray:
        return np.isin(self.kind, FEED_KINDS)


def _joints_at(machine, tips: np.ndarray, rotary: np.ndarray) -> np.ndarray:
    """Linear axes that put the tip at ``tips`` with the given rotary angles, (k, 5)."""
    if len(tips) == 0:
        return np.zeros((0, 5))
    if not hasattr(machine, "joints_from_rotary"):
        raise PostError(f"machine {machine.name!r} has no joints_from_rotary(); the post needs it "
                        "for the retract and approach points")
    return np.asarray(machine.joints_from_rotary(tips, rotary), dtype=float).reshape(len(tips), 5)


def tool_segments(program: ProgramData) -> list[tuple[int, ProgramData]]:
    """``(first pose, program)`` of each tool's part of ``program`` (one part without
    tool changes), each with its tool's number, length and machine."""
    import dataclasses
    p = program
    if not p.tool_changes:
        return [(0, p)]
    cuts = [0] + [c.pose for c in p.tool_changes] + [p.n_poses]
    out = []
    for k, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
        sl, bl = slice(a, b), slice(a, b - 1)
        c = p.tool_changes[k - 1] if k else None
        # after a tool change the machine stands where the change left it: the safe start
        extra = {} if c is None else {"tool_number": c.tool_number, "tool": c.tool,
                                      "tool_length": c.tool_length, "machine": c.machine, "start_joints": None}
        out.append((a, dataclasses.replace(
            p, joints=p.joints[sl], tips=p.tips[sl], tool_axes=p.tool_axes[sl], block_times=p.block_times[bl],
            passes=p.passes[sl], retract_before=p.retract_before[sl],
            block_feeds=None if p.block_feeds is None else p.block_feeds[bl],
            rapid_before=None if p.rapid_before is None else p.rapid_before[sl], tool_changes=(), **extra)))
    return out


def build_motion(program: ProgramData) -> Motion:
    """The move sequence of ``program`` (see the module docstring for the motion model).

    Vectorised: the auxiliary points of all passes are computed in a few batched
    kinematics calls, then interleaved with the poses by index arithmetic. A program
    with tool changes is the sequence of its tools' parts, a TOOL_CHANGE move before
    each but the first.
    """
    if program.tool_changes:
        parts = []
        for k, (a, seg) in enumerate(tool_segments(program)):
            mo = build_motion(seg)
            pose = np.where(mo.pose >= 0, mo.pose + a, -1)
            parts.append(Motion(kind=mo.kind, joints=mo.joints, tips=mo.tips, axes=mo.axes, pose=pose,
                                time_s=mo.time_s))
            if k + 1 < len(program.tool_changes) + 1 and k < len(program.tool_changes):
                nan = np.full((1, 3), np.nan)
                parts.append(Motion(kind=np.array([TOOL_CHANGE]), joints=np.full((1, 5), np.nan), tips=nan,
                                    axes=nan, pose=np.array([-1]), time_s=np.array([np.nan])))
        return Motion(*(np.concatenate([getattr(m, f) for m in parts])
                        for f in ("kind", "joints", "tips", "axes", "pose", "time_s")))
    p = program
    n = p.n_poses
    m = p.machine
    starts = p.starts
    ends = np.append(starts[1:] - 1, n - 1)            # last pose of each pass
    rot = p.joints[:, 3:]

    # approach points of every start, retract points after every pass end
    app_tip = p.tips[starts] + p.retract * p.tool_axes[starts]
    app_j = _joints_at(m, app_tip, rot[starts])
    ret_tip = p.tips[ends] + p.retract * p.tool_axes[ends]
    ret_j = _joints_at(m, ret_tip, rot[ends])

    # safe start: lift, rotate, above the first approach point (machine Z = safe_z)
    j0 = p.joints[0]
    lift_j = np.array([np.nan, np.nan, p.safe_z, np.nan, np.nan])   # only Z is commanded
    rot_j = np.array([np.nan, np.nan, p.safe_z, j0[3], j0[4]])
    above_j = np.array([app_j[0, 0], app_j[0, 1], p.safe_z, j0[3], j0[4]])
    above_tip, above_axis = (np.asarray(a, float).reshape(1, 3) for a in m.forward(above_j[None]))

    # Sequence: [lift, rotate, above] (or [start-at]) + per pass k: [retract(k-1) if k>0,
    # approach(k), plunge(k), cuts (starts[k]+1 .. ends[k])] + [retract(last), end lift].
    head = 3 if p.start_joints is None else 1
    npass = len(starts)
    cuts_per_pass = ends - starts                        # poses after the plunge pose
    group = 3 + cuts_per_pass                            # retract/approach/plunge + cuts (first has no retract)
    group[0] -= 1
    total = head + int(group.sum()) + 2
    kind = np.empty(total, dtype=np.int64)
    joints = np.full((total, 5), np.nan)
    tips = np.full((total, 3), np.nan)
    axes = np.full((total, 3), np.nan)
    pose = np.full(total, -1, dtype=np.int64)
    time_s = np.full(total, np.nan)

    if p.start_joints is None:
        kind[:3] = (START_LIFT, START_ROTATE, ABOVE)
        joints[0], joints[1], joints[2] = lift_j, rot_j, above_j
        tips[2], axes[2] = above_tip[0], above_axis[0]
    else:
        kind[0], joints[0] = START_AT, p.start_joints
        tips[0], axes[0] = (np.asarray(a, float).reshape(3) for a in m.forward(p.start_joints[None]))

    offs = head + np.concatenate(([0], np.cumsum(group)[:-1]))   # first slot of each pass group
    has_ret = np.arange(npass) > 0
    ret_slot = offs[has_ret]
    app_slot = offs + has_ret
    plunge_slot = app_slot + 1
    kind[ret_slot] = RETRACT
    joints[ret_slot], tips[ret_slot] = ret_j[:-1], ret_tip[:-1]   # retract after pass k-1
    axes[ret_slot] = p.tool_axes[ends[:-1]]
    kind[app_slot], joints[app_slot] = APPROACH, app_j
    tips[app_slot], axes[app_slot] = app_tip, p.tool_axes[starts]
    kind[plunge_slot], pose[plunge_slot] = PLUNGE, starts
    time_s[plunge_slot] = p.retract / p.plunge_mm_min * 60.0
    # cut slots: pose i (not a start) goes right after its predecessor's slot
    not_start = np.ones(n, bool)
    not_start[starts] = False
    cut_pose = np.flatnonzero(not_start)
    pass_of = np.searchsorted(starts, cut_pose, side="right") - 1
    cut_slot = plunge_slot[pass_of] + (cut_pose - starts[pass_of])
    kind[cut_slot], pose[cut_slot] = CUT, cut_pose
    time_s[cut_slot] = p.block_times[cut_pose - 1]
    if p.rapid_before is not None:
        rapid = p.rapid_before[cut_pose]
        kind[cut_slot[rapid]], time_s[cut_slot[rapid]] = LINK, np.nan
    posed = pose >= 0
    joints[posed], tips[posed], axes[posed] = p.joints[pose[posed]], p.tips[pose[posed]], p.tool_axes[pose[posed]]

    kind[-2], joints[-2], tips[-2], axes[-2] = RETRACT, ret_j[-1], ret_tip[-1], p.tool_axes[ends[-1]]
    kind[-1], joints[-1] = END_LIFT, lift_j
    return Motion(kind=kind, joints=joints, tips=tips, axes=axes, pose=pose, time_s=time_s)


def verify_consistency(program: ProgramData, tol_mm: float = 1e-3, tol_deg: float = 1e-3) -> None:
    """Check that ``machine.forward(joints)`` reproduces ``tips`` and ``tool_axes``.

    Joint-space and workpiece-space dialects must describe the same motion, so a
    plan whose joints and tips disagree is refused rather than written.

    Raises
    ------
    PostError
        Naming the first pose off by more than ``tol_mm`` / ``tol_deg``.
    """
    if program.tool_changes:
        for _, seg in tool_segments(program):
            verify_consistency(seg, tol_mm, tol_deg)
        return
    tip, axis = (np.asarray(a, float) for a in program.machine.forward(program.joints))
    dp = np.linalg.norm(tip - program.tips, axis=1)
    cosang = np.clip(np.sum(axis * program.tool_axes, axis=1)
                     / np.linalg.norm(axis, axis=1), -1.0, 1.0)
    da = np.degrees(np.arccos(cosang))
    bad = np.flatnonzero((dp > tol_mm) | (da > tol_deg))
    if bad.size:
        i = int(bad[0])
        raise PostError(f"joints and tips/tool_axes disagree at pose {i}: machine.forward(joints) is "
                        f"{dp[i]:.6g} mm / {da[i]:.6g} deg away (tolerance {tol_mm} mm / {tol_deg} deg; "
                        f"{bad.size} poses off); the program would not be the plan")


def merge_collinear(program: ProgramData) -> ProgramData:
    """The program without the poses a linear-interpolating TCP control does not need.

    Under tool-centre-point control the tip moves on the straight line between two
    written poses and the rotaries interpolate linearly, so a pose can be left out
    when, at the fraction of the chord its tip projects to, the interpolated tip and
    cutter centre (``cutter_radius`` up the interpolated axis) are within ``path_tol``
    of the planned ones and the interpolated axis within ``orientation_tol_deg``.
    Greedy along each pass: each block is extended (doubling, then bisecting) while
    every pose it skips fits.  Pass starts and ends are kept, and so is every pose where
    ``block_feeds`` changes (a block merged across it would run its faster part at the
    slower feed); the block times of merged blocks add up.
    """
    p = program
    if p.path_tol <= 0 or p.n_poses < 3:
        return p
    m = p.machine
    tips, rot, axes = p.tips, p.joints[:, 3:], p.tool_axes
    R = p.cutter_radius
    cos_tol = np.cos(np.radians(p.orientation_tol_deg))
    starts = p.starts
    ends = np.append(starts[1:] - 1, p.n_poses - 1)
    keep = np.zeros(p.n_poses, bool)

    def fits(i, k):
        a, b = tips[i], tips[k]
        d = b - a
        dd = float(d @ d)
        mid = tips[i + 1:k]
        lam = np.clip((mid - a) @ d / dd, 0.0, 1.0) if dd > 0 else np.full(len(mid), 0.5)
        at = a + lam[:, None] * d
        if np.any(np.sum((mid - at) ** 2, axis=1) > p.path_tol ** 2):
            return False
        ax = np.asarray(m.axis_from_rotary(rot[i] + lam[:, None] * (rot[k] - rot[i])), float)
        if np.any(np.sum(ax * axes[i + 1:k], axis=1) < cos_tol):
            return False
        centre = (at + R * ax) - (mid + R * axes[i + 1:k])
        return bool(np.all(np.sum(centre ** 2, axis=1) <= p.path_tol ** 2))

    if p.block_feeds is not None:
        keep[1:-1] |= p.block_feeds[1:] != p.block_feeds[:-1]
    if p.rapid_before is not None:                   # a planned link's poses stay as they are
        r = np.flatnonzero(p.rapid_before)
        keep[np.clip(np.r_[r - 1, r, r + 1], 0, p.n_poses - 1)] = True
    for s0, e0 in zip(starts, ends):
        keep[s0] = keep[e0] = True
        i = s0
        while i < e0:
            k, step = i + 1, 1
            stop = e0 if not keep[i + 1:e0].any() else i + 1 + int(np.argmax(keep[i + 1:e0 + 1]))
            while k + step <= stop and fits(i, k + step):   # grow by doubling ...
                k += step
                step *= 2
            while step > 1:                                 # ... then bisect back
                step //= 2
                if k + step <= stop and fits(i, k + step):
                    k += step
            keep[k] = True
            i = k
    if keep.all():
        return p
    idx = np.flatnonzero(keep)
    t = np.concatenate(([0.0], np.cumsum(p.block_times)))
    import dataclasses
    feeds = None
    if p.block_feeds is not None:                    # a merged block: one feed throughout
        feeds = p.block_feeds[idx[:-1]]
    new = {int(i): k for k, i in enumerate(idx)}
    calls = tuple(dataclasses.replace(c, pose=new[c.pose]) for c in p.tool_changes)
    return dataclasses.replace(p, joints=p.joints[idx], tips=p.tips[idx], tool_axes=p.tool_axes[idx],
                               block_times=np.diff(t[idx]), passes=p.passes[idx],
                               retract_before=p.retract_before[idx], block_feeds=feeds,
                               rapid_before=None if p.rapid_before is None else p.rapid_before[idx],
                               tool_changes=calls)


#: Share of a linear joint's velocity limit a TCP block may ask for on average.
JOINT_SPEED_MARGIN = 0.9


def cap_joint_speed(program: ProgramData, margin: float = JOINT_SPEED_MARGIN) -> ProgramData:
    """Per-block tip feeds that keep the linear joints within their velocity limits.

    A controller that limits only its world axes under TCP kinematics (LinuxCNC 2.9)
    lets the linear joints run faster than their limits where the table's rotation
    adds to the tip's motion.  At tip feed ``F`` a block of tip length ``l`` lasts
    ``l / F``; its average joint speed ``|dq_j| F / l`` stays within ``margin * v_j``
    when ``F <= margin * v_j * l / |dq_j|``.
    """
    p = program
    if p.n_poses < 2:
        return p
    dq = np.abs(np.diff(p.joints[:, :3], axis=0))
    ell = np.linalg.norm(np.diff(p.tips, axis=0), axis=1)
    vlim = margin * np.asarray(p.machine.velocity, float)[:3] * 60.0      # mm/min
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(dq > 0, vlim * ell[:, None] / dq, np.inf).min(axis=1)
    f = np.minimum(p.feed_mm_min, f)
    f = np.where(f > 0, f, p.feed_mm_min)      # a block whose tip does not move: no cap from it
    if p.block_feeds is not None:              # the plan's own per-block feeds stay the upper bound
        f = np.minimum(f, p.block_feeds)
    import dataclasses
    return dataclasses.replace(p, block_feeds=f)
