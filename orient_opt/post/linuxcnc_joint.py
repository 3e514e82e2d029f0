"""LinuxCNC, joint space: machine coordinates of ``xyzac-trt`` with G93 inverse-time feed.

Assumptions
-----------
* Controller: LinuxCNC (rs274ngc) with the axes in **identity kinematics** (trivkins,
  or a switchable ``xyzac-trt-kins`` switched to identity) -- the X Y Z A C words are
  joint positions.  The program selects the mode itself with the machine preset's
  ``controller.joint_mode`` word (``M429`` for the LinuxCNC xyzac-trt sample
  configuration); a preset without one gets a header line asking the operator to.
* Units G21 (mm), absolute G90, plane G17, no cutter compensation (G40), no tool
  length compensation (G49): the joint values already contain the tool (the
  Machine's kinematics include its ``tool_length``, which must equal the tool's
  gauge length -- otherwise the post refuses with PostError).
* Work offsets: none apply -- the part's placement on the table is inside the joints.
  The program runs in G54, whose offset (and any G92 offset) must be zero; the header
  says so.
* Rotary words are the Machine's own joint angles in degrees (its senses and
  unwrapped C: C may exceed 360 deg -- configure C as a non-wrapping rotary axis).
  The angles are the plan's: the branch and the unwrapping were chosen upstream.
* Feed: G93 inverse time.  Every cut block carries ``F = 1 / block_time_min``
  with the block time from the feed schedule; the plunge from each approach point
  takes ``retract / plunge feed``.  Continuous path ``G64 P<blend_tol>`` (the job's
  blend share of its contour tolerance).  LinuxCNC 2.9 blends blocks that move a
  rotary axis parabolically, one corner at a time, with half the block's
  acceleration (:mod:`orient_opt.feed.lcnc` models it).  Each plunge, each pass's
  last cut and each sharp corner (``SHARP_CORNER_DEG``) end with an exact stop
  (``G61.1`` for that block, then ``G64 P`` again): ``G64 P`` bounds the joints' X Y Z
  only, and blending there swings the tip through the pivot offsets.
* Spindle and coolant: ``S.. M3``/``M4``, ``M8``/``M7`` and a ``G4`` dwell at the
  clearance plane before the approach; ``M9`` before a tool change; ``M5`` after the final lift
  (``M2`` stops the coolant).
* Rapids (G0) for the safe start, the retracts along the tool axis, the links
  between passes (at the retract distance) and the end.  Safe start: G53 Z to
  ``safe_z`` (machine, the clearance plane), rotaries to the first pose, spindle,
  X Y above the first approach point, down to it, plunge.  End: retract, G53 Z to
  ``safe_z``, M5, M2.
"""

from __future__ import annotations

import numpy as np

from ..errors import PostError
from ._base import DEG_DECIMALS, MM_DECIMALS, Dialect, fmt, fmt_sig, format_rows, format_sig_values

#: Predicted corner rounding the joint program allows, as a share of its blend
#: tolerance: room for the model's error against the controller's rounding
#: (``benchmarks/bench_controller.py`` measures both).
CORNER_MARGIN = 0.75
#: Rounds of slowing corners down (each one's neighbours change with it).
CORNER_ROUNDS = 10
#: A corner of the tip path turning by more than this is run with an exact stop.
SHARP_CORNER_DEG = 30.0


def joint_words(letters, joints_row) -> str:
    """``X.. Y.. Z.. A.. C..`` from one joint row (rotaries in radians)."""
    vals = [fmt(v, MM_DECIMALS) for v in joints_row[:3]] + \
           [fmt(v, DEG_DECIMALS) for v in np.degrees(joints_row[3:])]
    return " ".join(f"{a}{v}" for a, v in zip(letters, vals))


def joint_words_rows(letters, joints) -> list[str]:
    """:func:`joint_words` of every row of ``joints`` (M, 5), formatted at once."""
    j = np.asarray(joints, float)
    k = min(len(letters), j.shape[1])
    cols = np.column_stack([j[:, :3], np.degrees(j[:, 3:])])[:, :k]
    return format_rows(cols, [(a, MM_DECIMALS if i < 3 else DEG_DECIMALS)
                              for i, a in enumerate(letters[:k])])


def inverse_time_words(motion) -> list:
    """The G93 ``F`` value ``fmt_sig(60 / time_s)`` of every move with a positive
    finite time (None for the others)."""
    t = np.asarray(motion.time_s, float)
    idx = np.flatnonzero(np.isfinite(t) & (t > 0))
    out = [None] * len(t)
    for i, w in zip(idx.tolist(), format_sig_values(60.0 / t[idx])):
        out[i] = w
    return out


def _joint_words_at(st, mv) -> str:
    """:func:`joint_words` of ``mv``, from the program's words formatted at once."""
    return st.rows("joint_words", lambda m: joint_words_rows(st.letters, m.joints))[mv.index]


def warning_block(program, comment) -> list[str]:
    """Operator messages and a program stop for each warning (LinuxCNC (MSG,...))."""
    if not program.warnings:
        return []
    out = [f"(MSG, WARNING: {w[:200].replace('(', '[').replace(')', ']')})" for w in program.warnings]
    return out + [comment("program stop: read the warnings above, cycle start to continue"), "M0"]


class LinuxCNCBase(Dialect):
    """What both LinuxCNC dialects write alike: safe start, offsets check, spindle, end."""

    extension = "ngc"
    controller = "linuxcnc-2.9"

    def safe_start(self, st):
        return ["G21 G90 G17 G40 G49 G80 G94 G54"]

    def warnings(self, st):
        return warning_block(st.program, self.comment)

    def _switch(self, st, mode: str) -> list[str]:
        word = st.program.machine.controller.get(f"{mode}_mode")
        return [word] if word else []

    def lift(self, st, mv):
        return [f"G53 G0 {st.letters[2]}{fmt(mv.joints[2], MM_DECIMALS)}"]

    def dwell(self, seconds):
        return f"G4 P{fmt(seconds, 3)}"

    def contour_mode(self, st):
        return [f"G64 P{fmt(st.program.blend_tol, 4)}"]

    def end(self, st):
        return ["M2"]

    def finish(self, st, lines):
        """The last operation's ``M9`` goes: ``M2`` turns the coolant off itself (LinuxCNC's
        interpreter ends a program with STOP_SPINDLE_TURNING, FLOOD_OFF / MIST_OFF), and an
        M9 of its own waits for the motion queue to drain and then for the coolant command,
        a stand-still before the program end. An M9 before a tool change stays."""
        k = len(lines) - 1
        while k > 0 and lines[k - 1] == self.m_word(5):
            k -= 1
        if k > 0 and lines[-1] == "M2" and lines[k - 1] == self.m_word(9):
            return lines[:k - 1] + lines[k:]
        return lines

    def exact_stops(self, program):
        """Each plunge, each pass's last cut and each corner of the tip path turning by
        more than ``SHARP_CORNER_DEG`` (a zigzag's turn) end with an exact stop.

        LinuxCNC 2.9 blends a block that moves a rotary axis parabolically, and at such
        a turn that blend leaves the corner by more than ``G64 P`` (in joint space the
        tolerance bounds the joints' X Y Z only and the tip swings through the pivot
        offsets; under TCP kinematics the blend itself overshoots), while the blend
        speed there is low anyway.
        """
        p = program
        stop = np.zeros(p.n_poses, bool)
        stop[p.starts] = True
        stop[np.append(p.starts[1:] - 1, p.n_poses - 1)] = True
        u = np.diff(p.tips, axis=0)
        n = np.linalg.norm(u, axis=1)
        ok = (n[:-1] > 0) & (n[1:] > 0)
        cos = np.sum(u[:-1] * u[1:], axis=1) / np.where(ok, n[:-1] * n[1:], 1.0)
        stop[1:-1] |= ok & (cos < np.cos(np.radians(SHARP_CORNER_DEG)))
        return stop

    def _stopped(self, st, mv, lines):
        """``lines`` of the feed move ending on ``mv.pose``, run with an exact stop
        (``G61.1`` for the block, then ``G64 P`` again) where :meth:`exact_stops` says."""
        if st.modal.get("stops") is None:
            st.modal["stops"] = self.exact_stops(st.program)
        if st.modal["stops"][mv.pose]:
            return ["G61.1"] + lines + self.contour_mode(st)
        return lines

    def _mode_note(self, program, mode: str, what: str) -> str:
        word = program.machine.controller.get(f"{mode}_mode")
        if word:
            return f"kinematics: the program selects {what} itself ({word}, machine preset controller.{mode}_mode)"
        return (f"kinematics: SELECT {what.upper()} BEFORE CYCLE START (machine preset "
                f"{program.machine.name!r} names no controller.{mode}_mode word)")


class LinuxCNCJoint(LinuxCNCBase):
    name = "linuxcnc-joint"
    description = "LinuxCNC joint space (xyzac-trt machine coordinates), G93 inverse-time feed"
    mode = "joint"
    assumptions = (
        "identity (joint) kinematics: X Y Z A C are machine joint positions",
        "G21 G90 G17, G49: tool length is inside the joint values",
        "G93 inverse time, F = 1/block time [min] from the feed schedule; G64 P = the "
        "controller's share of the contour tolerance; exact stop (G61.1) at the end of each "
        "plunge, of each pass's last cut and at sharp corners",
        "rapids for start, retracts along the tool axis and links; rotaries in degrees",
    )

    def check(self, program):
        """Refuse joints computed for another tool length.

        Raises
        ------
        PostError
            When the tool's gauge length (``program.tool_length`` > 0) differs from the
            ``machine.tool_length`` the joints were computed with: the real tip would
            be off by up to that difference.
        """
        mtl = float(getattr(program.machine, "tool_length", 0.0))
        if program.tool_length > 0 and abs(mtl - program.tool_length) > 1e-6:
            raise PostError(
                f"linuxcnc-joint writes machine joints, which hold the tool length, but the joints "
                f"were computed with machine.tool_length={mtl:g} mm while the tool's gauge length is "
                f"{program.tool_length:g} mm; build the machine with tool_length={program.tool_length:g} "
                f"(load_machine(..., tool_length={program.tool_length:g})) or use a TCP dialect")

    def prepare(self, program):
        """Lengthen the G93 block times where LinuxCNC would round a corner too far.

        LinuxCNC's tolerance (``G64 P``) bounds the corner rounding of the joints' X Y Z
        only; the rotaries' share of a corner moves the tip through the pivot offsets.
        The TP model (:mod:`orient_opt.feed.lcnc`) predicts each corner's tip error,
        which grows with the square of the blend speed, so the two blocks of a corner
        predicted above ``CORNER_MARGIN * blend_tol`` are slowed by the square root of
        the ratio, a few rounds (their neighbours' corners change with them).
        """
        from .timing import program_timing

        p = program
        bt = np.array(p.block_times, float)
        starts_mask = np.zeros(p.n_poses, bool)
        starts_mask[p.starts] = True
        for _ in range(CORNER_ROUNDS):
            cand = _replace_times(p, bt)
            ce = program_timing(cand, _Plain(self)).corner_error_mm
            target = CORNER_MARGIN * p.blend_tol
            # corners between two cut blocks (the plunge ends with an exact stop)
            ce = np.where(starts_mask, 0.0, np.nan_to_num(ce))
            over = np.flatnonzero(ce > target)
            if over.size == 0:
                break
            slow = np.ones(p.n_poses + 1)
            np.maximum.at(slow, over, np.sqrt(ce[over] / target) * 1.05)
            # pose k is the corner between block k-1 (ends on k) and block k (starts at k)
            factor = np.maximum(slow[:-1][1:], slow[:-1][:-1])
            bt = bt * factor
        return _replace_times(p, bt)

    def notes(self, program):
        where = ("the spindle's gauge line is the tip plus the tool length along machine Z"
                 if getattr(program.machine, "kind", "") == "table-table" else "inside the head kinematics")
        return [self._mode_note(program, "joint", "identity (joint) kinematics"),
                "work offsets: none apply (machine coordinates; the setup is in the joints): "
                "G54 AND G92 OFFSETS MUST BE ZERO",
                f"tool length: in the joint values ({fmt(program.tool_length, 3)} mm; {where}); "
                "G49, the tool table length is not used"]

    def joint_mode(self, st):
        return self._switch(st, "joint")

    def _feed(self, st, mv):
        out = []
        if not st.modal.get("g93"):
            out.append("G93")
            st.modal["g93"] = True
        f = st.rows("g93_feed", inverse_time_words)[mv.index]
        if f is None:
            f = fmt_sig(60.0 / mv.time_s)
        return out + [f"G1 {_joint_words_at(st, mv)} F{f}"]

    def _feed_stopping(self, st, mv):
        return self._stopped(st, mv, self._feed(st, mv))

    plunge = cut = _feed_stopping

    def motion_words(self, st, mv):
        return _joint_words_at(st, mv)

    def lift(self, st, mv):
        out = []
        if st.modal.pop("g93", False):
            out.append("G94")
        return out + super().lift(st, mv)


def _replace_times(program, block_times):
    import dataclasses
    return dataclasses.replace(program, block_times=block_times)


class _Plain:
    """The joint dialect without its corner preparation (to time a candidate)."""

    def __init__(self, dialect):
        self._d = dialect

    def __getattr__(self, name):
        return getattr(self._d, name)

    def prepare(self, program):
        return program


DIALECT = LinuxCNCJoint()
