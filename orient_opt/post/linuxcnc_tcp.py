"""LinuxCNC, TCP: tool tip in workpiece coordinates plus A/C under ``xyzac-trt-kins``.

Assumptions
-----------
* Controller: LinuxCNC with a switchable ``xyzac-trt-kins`` (or ``xyzbc-trt-kins``):
  the safe start runs in identity kinematics, then the program switches to the TCP
  kinematics with the machine preset's ``controller.tcp_mode`` word (``M428`` in the
  LinuxCNC sample configuration; ``controller.joint_mode``, ``M429``, switches back
  for the final lift).  Under the TCP kinematics X Y Z are the tool tip in the
  rotary table's frame -- the workpiece coordinates of the plan -- and A C are the
  rotary joint angles in degrees; the kinematics move the linear joints so that the
  tip stays on the programmed straight line while A/C interpolate linearly.  The
  kinematics' pivot parameters (y-offset, z-offset) must be the Machine's.
* Units G21 (mm), absolute G90, plane G17, G40.  Tool length: ``G43 H<tool>`` feeds
  the tool table's length to the kinematics (``tool-offset`` pin); it is applied in
  identity kinematics, before the switch, so that no joint jumps.  The tool table's
  length must be the gauge length in the header.
* Work offsets: X Y Z are the table frame (the plan's setup placed the part on it);
  the G54 offset (and any G92 offset) must be zero, the header says so.
* Rotary words: the plan's joint angles in degrees (branch and unwrapping chosen
  upstream; C may exceed 360 deg, configure it non-wrapping).
* Feed G94 mm/min at the programmed tip feed (under TCP kinematics F is the
  feed of the X Y Z tip path; the plunge at the plunge feed).  Continuous path
  ``G64 P<blend_tol>``: under TCP kinematics the tolerance bounds the tip's corner
  rounding, except where LinuxCNC 2.9's parabolic blend of a block that moves a
  rotary axis turns sharply: each plunge, each pass's last cut and each sharp corner
  (``SHARP_CORNER_DEG``) end with an exact stop (``G61.1`` for that block, then
  ``G64 P`` again), as in the joint dialect.  The cut block that blends into such a
  stop runs at ``G64 P`` / :data:`STOP_BLEND_ROUNDING`: LinuxCNC 2.9 halves the
  acceleration of a block that moves a rotary axis by its own parabolic termination
  only (``tpHandleBlendArc`` returns before ``tpChooseBestBlend`` sets ``blend_prev``),
  so the stopping block keeps its full acceleration, rises twice as fast as its
  predecessor brakes, and the blend leaves the corner by that factor times what
  ``G64 P`` allows.
* Safe start: M429, G49, ``G53 G0 Z<safe_z>`` (machine Z, the clearance plane),
  rotaries to the first pose, spindle and coolant with a ``G4`` spin-up dwell,
  above the first approach point and down to it (still in joint space: LinuxCNC
  checks the TCP world position, tip plus tool length, against the axis limits, and
  the top of Z travel exceeds them once A tilts; and under TCP it limits only the
  world axes, so a descent along a tilted axis drives the linear joints past their
  limits), G43, M428, plunge.  Retracts and
  links are G0 at the retract distance along the tool axis.  A start from where the
  machine stands (``ProgramData.start_joints``, e.g. homed) is one rapid in joint space
  to the first approach point (rotation and traverse at once, each joint within its
  own limits), then G43, M428 and the plunge.  End: retract, M429,
  G49, ``G53 G0 Z<safe_z>``, M5, M2 (M2 stops the coolant).
"""

from __future__ import annotations

import math

import numpy as np

from ._base import DEG_DECIMALS, MM_DECIMALS, fmt, format_rows
from .linuxcnc_joint import LinuxCNCBase, joint_words
from .program import (ABOVE, APPROACH, CUT, END_LIFT, JOINT_SPEED_MARGIN, LINK, PLUNGE, RETRACT, START_AT, START_LIFT,
                      START_ROTATE, TOOL_CHANGE, cap_joint_speed, merge_collinear)

#: How much farther than ``G64 P`` allows LinuxCNC 2.9 rounds the corner into a block
#: ending in an exact stop when a rotary axis moves: that block accelerates at twice the
#: rate its predecessor brakes at.  With braking ``a`` from the tolerance formula's speed
#: ``v`` over ``d = v^2 / (2a)`` and the next block rising at ``2a``, the two distances
#: from the polyline meet at ``a t / v = sqrt(2) - 1``, at ``8 (sqrt(2) - 1)^2 = 1.3726``
#: times the symmetric blend's ``d / 4``, at every corner angle.
STOP_BLEND_ROUNDING = 8.0 * (math.sqrt(2.0) - 1.0) ** 2


def tcp_words(letters, tip, joints_row) -> str:
    """``X.. Y.. Z.. A.. C..``: tip (workpiece) then the rotary joints in degrees."""
    vals = [fmt(v, MM_DECIMALS) for v in tip] + [fmt(v, DEG_DECIMALS) for v in np.degrees(joints_row[3:])]
    return " ".join(f"{a}{v}" for a, v in zip(letters, vals))


def tcp_words_rows(letters, tips, joints) -> list[str]:
    """:func:`tcp_words` of every row of ``tips`` (M, 3) and ``joints`` (M, 5), at once."""
    j = np.asarray(joints, float)
    cols = np.column_stack([np.asarray(tips, float), np.degrees(j[:, 3:])])
    k = min(len(letters), cols.shape[1])
    return format_rows(cols[:, :k], [(a, MM_DECIMALS if i < 3 else DEG_DECIMALS)
                                     for i, a in enumerate(letters[:k])])


def hold_rotaries(program):
    """The program with its rotaries held through the blocks that do not need them to move.

    LinuxCNC 2.9 plans a block that moves a rotary axis with no look-ahead and no arc
    blend (``tpSetupTangent`` and ``tpCheckBlendArcType`` skip it): it ends at rest,
    blended parabolically at half its acceleration, so a chain of short blocks runs
    at ``sqrt(a L / 2)`` whatever the feed.  A block whose rotary words repeat the
    previous ones is a plain XYZ move that it joins to its neighbours and looks ahead
    over.  Under TCP the tip stays on its straight line whatever A and C do, so along
    each pass a pose takes the rotaries of the last pose that moved them while its
    planned axis is within ``orientation_tol_deg`` of that pose's axis (the tolerance
    :func:`~orient_opt.post.program.merge_collinear` leaves to a skipped pose; between
    two poses within it the planned axis is too).  Pass starts and ends, and the poses
    around a planned link, keep their own; the joints of a held pose are the ones that
    put its tip at the held rotaries, its tool axis the held one.

    Returns
    -------
    ProgramData
        ``program`` itself when no pose is held.
    """
    import dataclasses

    p = program
    n = p.n_poses
    if n < 3:
        return p
    cos_tol = math.cos(math.radians(p.orientation_tol_deg))
    own = np.zeros(n, bool)
    own[p.starts] = True
    own[np.append(p.starts[1:] - 1, n - 1)] = True
    if p.rapid_before is not None:
        r = np.flatnonzero(p.rapid_before)
        own[np.clip(np.r_[r - 1, r, r + 1], 0, n - 1)] = True
    axes = np.asarray(p.tool_axes, float)
    src = np.arange(n)
    held = 0
    ax = axes.tolist()
    for i, fixed in enumerate(own.tolist()):
        h = ax[held]
        a = ax[i]
        if not fixed and h[0] * a[0] + h[1] * a[1] + h[2] * a[2] >= cos_tol:
            src[i] = held
        else:
            held = i
    moved = np.flatnonzero(src != np.arange(n))
    if moved.size == 0:
        return p
    joints = np.array(p.joints, float)
    rot = joints[src[moved], 3:]
    joints[moved] = np.asarray(p.machine.joints_from_rotary(p.tips[moved], rot), float)
    tool_axes = axes.copy()
    tool_axes[moved] = axes[src[moved]]
    return dataclasses.replace(p, joints=joints, tool_axes=tool_axes)


#: The comment that marks a rapid written as a feed move (:func:`joint_speed_caps`).
CAPPED_RAPID = "(rapid)"
#: Samples along a move at which :func:`joint_speed_caps` evaluates its joint path.
CAP_SAMPLES = 16


def joint_speed_caps(program, motion, margin: float = JOINT_SPEED_MARGIN) -> np.ndarray:
    """The tip feed (mm/min) that keeps every linear joint within its limit, per motion slot.

    Under TCP kinematics LinuxCNC 2.9 limits only the world axes: a ``G0`` runs the tip
    and the rotaries at the world axes' limits, and a retract along a tilted tool axis,
    or a link that turns the table, then drives a linear joint past its own limit (the
    move is split among the world axes, but the joint moves along one).  For each
    plunge, retract, approach and link that runs under TCP (not the first approach of a
    start, which runs in joint space), the joints along the move are the kinematics'
    inverse at ``CAP_SAMPLES`` points of the straight tip line and the linearly
    interpolated rotaries; at tip feed ``F`` over tip length ``l`` the joint ``j`` runs
    at ``max_s |dq_j/ds| F / l``, within ``margin * v_j`` when
    ``F <= margin v_j l / max_s |dq_j/ds|``.

    Returns
    -------
    (M,) float
        That feed for a plunge; for a rapid the feed when its ``G0`` (each world axis at
        the machine's velocity limit) would drive a linear joint past its limit, else
        inf; inf for every other slot and for moves whose tip does not move (a G94 feed
        cannot be given to them).
    """
    m = motion
    kind = np.asarray(m.kind)
    n = len(kind)
    caps = np.full(n, np.inf)
    prev = np.r_[-1, kind[:-1]]
    joint_space = np.isin(prev, (START_AT, ABOVE, START_LIFT, START_ROTATE, TOOL_CHANGE, END_LIFT))
    cand = np.flatnonzero(np.isin(kind, (PLUNGE, RETRACT, APPROACH, LINK)) & ~joint_space & (np.arange(n) > 0))
    if cand.size == 0:
        return caps
    tool = np.cumsum(kind == TOOL_CHANGE)
    machines = [program.machine] + [c.machine for c in program.tool_changes]
    tips = np.asarray(m.tips, float)
    rot = np.asarray(m.joints, float)[:, 3:]
    d_tip = tips[cand] - tips[cand - 1]
    d_rot = rot[cand] - rot[cand - 1]
    ell = np.linalg.norm(d_tip, axis=1)
    ok = np.isfinite(ell) & (ell > 0) & np.isfinite(d_rot).all(axis=1)
    cand, d_tip, d_rot, ell = cand[ok], d_tip[ok], d_rot[ok], ell[ok]
    s = np.linspace(0.0, 1.0, CAP_SAMPLES + 1)
    peak = np.zeros((len(cand), 3))
    for t in np.unique(tool[cand]):
        sel = np.flatnonzero(tool[cand] == t)
        k = cand[sel]
        pts = tips[k - 1][:, None, :] + s[None, :, None] * d_tip[sel][:, None, :]
        ang = rot[k - 1][:, None, :] + s[None, :, None] * d_rot[sel][:, None, :]
        q = np.asarray(machines[t].joints_from_rotary(pts.reshape(-1, 3), ang.reshape(-1, 2)), float)
        q = q.reshape(len(k), len(s), 5)[:, :, :3]
        peak[sel] = np.abs(np.diff(q, axis=1)).max(axis=1) * CAP_SAMPLES      # max |dq/ds|, mm
    v = np.asarray(program.machine.velocity, float)                        # mm/s, rad/s
    with np.errstate(divide="ignore"):
        cap = np.where(peak > 0, margin * v[:3] * ell[:, None] / peak, np.inf).min(axis=1) * 60.0
        # the G0's duration: each world axis (tip X Y Z, the rotaries) at its limit
        t_g0 = np.maximum((np.abs(d_tip) / v[:3]).max(axis=1), (np.abs(d_rot) / v[3:]).max(axis=1))
        over = (peak / np.maximum(t_g0, 1e-12)[:, None] > v[:3]).any(axis=1)
    rapid = kind[cand] != PLUNGE
    caps[cand] = np.where(rapid & ~over, np.inf, cap)
    return caps


class LinuxCNCTCP(LinuxCNCBase):
    name = "linuxcnc-tcp"
    description = "LinuxCNC xyzac-trt TCP kinematics: tip X Y Z in work coordinates + A C, G94"
    families = ("table-table-ac", "table-table-bc")
    mode = "tcp"
    assumptions = (
        "xyzac-trt TCP kinematics (M428) for the cut, identity (M429) for the start "
        "and end lifts; X Y Z = tool tip in the table (workpiece) frame, A C = rotary "
        "joints in degrees",
        "G21 G90 G17, G43 H<tool> gives the tool length to the kinematics",
        "G94 feed mm/min at the tip; G64 P = the controller's share of the contour tolerance; "
        "exact stop (G61.1) at the end of each plunge, of each pass's last cut and at sharp corners",
    )

    def prepare(self, program):
        """Leave out the poses the TCP kinematics does not need (:func:`merge_collinear`):
        fewer, longer blocks run faster under LinuxCNC's one-corner-at-a-time blending;
        hold the rotaries through the blocks that do not need them (:func:`hold_rotaries`:
        LinuxCNC looks ahead over blocks without rotary motion); then lower the feed of
        the blocks whose linear joints would outrun their limits (:func:`cap_joint_speed`:
        LinuxCNC 2.9 limits only the world axes under TCP)."""
        return cap_joint_speed(hold_rotaries(merge_collinear(program)))

    def notes(self, program):
        h = program.tool_number
        return [self._mode_note(program, "tcp", "TCP kinematics"),
                "work offsets: X Y Z are the table frame (the setup is in the program): G54 "
                "AND G92 OFFSETS MUST BE ZERO",
                f"tool length: G43 H{h} from the tool table, which must hold the gauge length "
                f"{fmt(program.tool_length, 3)} mm for T{h}"]

    def joint_mode(self, st):
        return self._switch(st, "joint") + ["G49"]

    def above(self, st, mv):
        # in joint space: LinuxCNC checks the TCP world position (tip + tool length along
        # Z) against the axis limits, which the top of Z travel exceeds once A tilts; the
        # descent to the approach point too (rapid), then TCP on
        k = mv.index + 1
        if k < len(st.motion.kind) and st.motion.kind[k] == APPROACH:
            return [f"G0 {joint_words(st.letters, mv.joints)}"]
        return [f"G0 {joint_words(st.letters, mv.joints)}"] + self.tcp_on(st)

    def start_at(self, st):
        # the rapid from where the machine stands runs in joint space (rapid), then TCP on
        return self.joint_mode(st) + self.spindle_start(st) + self.contour_mode(st)

    def rapid(self, st, mv):
        """``G0`` in TCP words; the first approach of a start in joint space, then TCP
        on: from where the machine stands (after ``START_AT``) it turns the rotaries and
        traverses at once, and after the safe start's move above (``ABOVE``) it descends
        along the tool axis.  LinuxCNC 2.9 limits only the world axes under TCP
        kinematics, so a TCP rapid that turns A far, or runs along a tilted axis, drives
        the linear joints past their limits; in joint space each joint runs at its own
        limit, which no path within the limits beats (with the rotaries still, the tip's
        path is the same straight line)."""
        if mv.index > 0 and st.motion.kind[mv.index - 1] in (START_AT, ABOVE):
            return [f"G0 {joint_words(st.letters, mv.joints)}"] + self.tcp_on(st)
        f = self._joint_speed_cap(st, mv)
        if math.isfinite(f):
            # its G0 would outrun a linear joint (:func:`joint_speed_caps`): a feed move
            w = fmt(math.floor(f * 1e3) / 1e3, 3)
            st.modal["feed"] = w
            return [f"G1 {self.motion_words(st, mv)} F{w} {CAPPED_RAPID}"]
        return super().rapid(st, mv)

    def joint_speed_caps(self, program, motion):
        """The tip feeds of :func:`joint_speed_caps` (the timing model's hook too)."""
        return joint_speed_caps(program, motion)

    def _joint_speed_cap(self, st, mv) -> float:
        return st.rows("joint_speed_caps", lambda m: self.joint_speed_caps(st.program, m))[mv.index]

    def tcp_on(self, st):
        return [f"G43 H{st.program.tool_number}"] + self._switch(st, "tcp")

    def tcp_off(self, st):
        return self._switch(st, "joint") + ["G49"]

    def motion_words(self, st, mv):
        return st.rows("tcp_words", lambda m: tcp_words_rows(st.letters, m.tips, m.joints))[mv.index]

    def plunge(self, st, mv):
        f = self._joint_speed_cap(st, mv)
        if f < st.program.plunge_mm_min:
            # a plunge along a tilted axis runs the Z joint faster than the tip
            st.modal["feed"] = "plunge"
            lines = [f"G1 {self.motion_words(st, mv)} F{fmt(math.floor(f * 1e3) / 1e3, 3)}"]
        else:
            lines = super().plunge(st, mv)
        return self._stopped(st, mv, lines)

    def cut(self, st, mv):
        return self._stopped(st, mv, super().cut(st, mv))

    def _stopped(self, st, mv, lines):
        """The joint dialect's exact stops, and before a cut block that blends into one
        the reduced tolerance of :meth:`_into_stop_tolerance`."""
        lines = super()._stopped(st, mv, lines)
        tol = self._into_stop_tolerance(st, mv) if mv.kind == CUT else None
        return lines if tol is None else [f"G64 P{tol}"] + lines

    def _into_stop_tolerance(self, st, mv) -> str | None:
        """The ``G64 P`` word's value for the cut block ``mv`` when it blends into a cut
        block that ends in an exact stop and one of the two moves a rotary axis (the
        tolerance divided by :data:`STOP_BLEND_ROUNDING`, rounded down to the word's
        decimals), else None."""
        stops = st.modal.get("stops")
        i, k = mv.pose, mv.index
        m = st.motion
        if stops is None or stops[i] or k + 1 >= len(m.kind) or m.kind[k + 1] != CUT or not stops[m.pose[k + 1]]:
            return None
        rot = np.round(np.degrees(np.asarray(m.joints)[[k - 1, k, k + 1], 3:]), DEG_DECIMALS)
        if not np.any(np.diff(rot, axis=0)):
            return None
        tol = math.floor(round(st.program.blend_tol, 4) / STOP_BLEND_ROUNDING * 1e4) / 1e4
        return fmt(tol, 4) if tol > 0 else None


DIALECT = LinuxCNCTCP()
