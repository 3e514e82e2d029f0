"""LinuxCNC, joint space: machine coordinates of ``xyzac-trt`` with G93 inverse-time feed.

Assumptions
-----------
* Controller: LinuxCNC (rs274ngc) with the axes in **identity kinematics** (trivkins,
  or a switchable ``xyzac-trt-kins`` switched to identity: ``M429`` in the sim
  configs, ``G12.1 P1`` in newer releases) -- the X Y Z A C words are joint positions.
  The program does not switch kinematics itself (the command is configuration
  specific); the header says which mode it needs.
* Units G21 (mm), absolute G90, plane G17, no cutter compensation (G40), no tool
  length compensation (G49): the joint values already contain the tool (the
  Machine's kinematics include its ``tool_length``, which must equal the tool's
  gauge length -- otherwise the post refuses with PostError).  Run with the G54 offset zero (program = machine coordinates);
  the part's setup on the table is already in the joints.
* Rotary words are the Machine's own joint angles in degrees (its senses and
  unwrapped C: C may exceed 360 deg -- configure C as a non-wrapping rotary axis).
  The angles are the plan's: the branch and the unwrapping were chosen upstream.
* Feed: G93 inverse time.  Every cut block carries ``F = 1 / block_time_min``
  with the block time from the feed schedule, so the controller reproduces the
  planned timing; the plunge from each approach point takes ``retract / feed``.
  Path blending G64 P0.01 (0.01 mm).
* Rapids (G0) for the safe start, the retracts along the tool axis, the links
  between passes (at the retract distance) and the end.  Safe start: G53 Z to
  ``safe_z`` (machine), rotaries to the first pose, X Y above the first approach
  point, down to it, plunge.  End: retract, G53 Z to ``safe_z``, M5, M2.
"""

from __future__ import annotations

import numpy as np

from . import program as pg
from ..errors import PostError
from ._base import DEG_DECIMALS, MM_DECIMALS, Dialect, fmt, fmt_sig


def joint_words(letters, joints_row) -> str:
    """``X.. Y.. Z.. A.. C..`` from one joint row (rotaries in radians)."""
    vals = [fmt(v, MM_DECIMALS) for v in joints_row[:3]] + \
           [fmt(v, DEG_DECIMALS) for v in np.degrees(joints_row[3:])]
    return " ".join(f"{a}{v}" for a, v in zip(letters, vals))


def warning_block(program, comment) -> list[str]:
    """Operator messages and a program stop for each warning (LinuxCNC (MSG,...))."""
    if not program.warnings:
        return []
    out = [f"(MSG, WARNING: {w[:200].replace('(', '[').replace(')', ']')})" for w in program.warnings]
    return out + [comment("program stop: read the warnings above, cycle start to continue"), "M0"]


class LinuxCNCJoint(Dialect):
    name = "linuxcnc-joint"
    extension = "ngc"
    description = "LinuxCNC joint space (xyzac-trt machine coordinates), G93 inverse-time feed"
    assumptions = (
        "identity (joint) kinematics: X Y Z A C are machine joint positions; switch "
        "xyzac-trt-kins to identity before running (M429 / G12.1 P1); G54 offset zero",
        "G21 G90 G17, G49: tool length is inside the joint values",
        "G93 inverse time, F = 1/block time [min] from the feed schedule",
        "rapids for start, retracts along the tool axis and links; rotaries in degrees",
    )

    def render(self, program, verify: bool = True) -> str:
        """As :meth:`Dialect.render`; refuses joints computed for another tool length.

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
        return super().render(program, verify=verify)

    def lines(self, program, motion, header):
        letters = tuple(program.machine.axis_names)
        out = list(header)
        out += ["G21 G90 G17 G40 G49 G80 G94 G54", "G64 P0.01"]
        out += warning_block(program, self.comment)
        out.append(f"T{program.tool_number} M6")
        if program.spindle_rpm is not None:
            out.append(f"S{fmt(program.spindle_rpm, 0)} M3")
        in_g93 = False
        for k, j, t in zip(motion.kind, motion.joints, motion.time_s):
            if k == pg.START_LIFT or k == pg.END_LIFT:
                if in_g93:
                    out.append("G94")
                    in_g93 = False
                out.append(f"G53 G0 {letters[2]}{fmt(j[2], MM_DECIMALS)}")
            elif k == pg.START_ROTATE:
                out.append(f"G0 {letters[3]}{fmt(np.degrees(j[3]), DEG_DECIMALS)} "
                           f"{letters[4]}{fmt(np.degrees(j[4]), DEG_DECIMALS)}")
            elif k in pg.FEED_KINDS:
                if not in_g93:
                    out.append("G93")
                    in_g93 = True
                out.append(f"G1 {joint_words(letters, j)} F{fmt_sig(60.0 / t)}")
            else:
                out.append(f"G0 {joint_words(letters, j)}")
        if program.spindle_rpm is not None:
            out.append("M5")
        out.append("M2")
        return out


DIALECT = LinuxCNCJoint()
