"""Fanuc, tool centre point control type 1: ``G43.4 H..`` with X Y Z A C.

Assumptions
-----------
* Controller: Fanuc 30i/31i-B class with the 5-axis option (tool centre point
  control, G43.4) configured for the machine's kinematics (table-table A/C).
  X Y Z are the tool tip in workpiece coordinates (G54 = the rotary table frame of
  the plan, i.e. the table centre and the A pivot as set in the TCP parameters);
  A C are the rotary axis positions in degrees, interpolated linearly by the control
  while the tip moves on the straight line (type 1 = the plan's joint interpolation).
* Units G21 (mm), absolute G90, plane G17, G40, G80, G94 feed mm/min (F = tip feed).
  Every number has a decimal point (Fanuc reads ``X10`` as 10 increments).
* Rotary words: the plan's joint angles (branch and unwrapping chosen upstream;
  the rotary axes must not use rollover / shortest-path absolute commands).
* Tool length from offset ``H<tool>`` (the length to the tip, the header's gauge
  length).
* Safe start: ``G90 G53 G0 Z<safe_z>`` (machine), rotaries to the first pose,
  ``G0 G43.4 H..`` to above the first approach point (machine Z unchanged), down
  to it, G1 plunge.  G0 under G43.4 is assumed linear (rapid interpolation type set
  to linear).  Retracts and links: G0 at the retract distance along the tool axis.
  End: retract, G49, G53 Z, M5, M30.  The program is ``O<program_number>``
  between ``%`` lines.
"""

from __future__ import annotations

import numpy as np

from . import program as pg
from ._base import DEG_DECIMALS, MM_DECIMALS, Dialect, fmt, paren_comment
from .linuxcnc_tcp import tcp_words


def fanuc_warning_block(program, comment) -> list[str]:
    if not program.warnings:
        return []
    return [comment("program stop: read the warnings above"), "M00"]


class FanucG434(Dialect):
    name = "fanuc-g43.4"
    extension = "nc"
    description = "Fanuc TCP type 1: G43.4 H.., tip X Y Z in work coordinates + A C, G94"
    assumptions = (
        "G43.4 tool centre point control for the table-table A/C; X Y Z = tool tip in "
        "G54 (table frame), A C = rotary axis positions in degrees, no rollover",
        "G21 G90 G17 G94; tool length H<tool> to the tip; G0 under G43.4 linear",
    )
    tcp_code = "G43.4"

    def comment(self, text):
        return paren_comment(text.upper())

    def words(self, letters, tip, axis, joints_row) -> str:
        return tcp_words(letters, tip, joints_row)

    def lines(self, program, motion, header):
        letters = tuple(program.machine.axis_names)
        h = program.tool_number
        feed = fmt(program.feed_mm_min, 3)
        name = "".join(c for c in program.job_name.upper() if c.isalnum() or c in "-_ ")[:32]
        out = ["%", f"O{program.program_number:04d} ({name})"] + list(header)
        out += ["G21 G90 G17 G40 G49 G80 G94", "G54"]
        out += fanuc_warning_block(program, self.comment)
        out.append(f"T{h} M06")
        if program.spindle_rpm is not None:
            out.append(f"S{fmt(program.spindle_rpm, 0).rstrip('.')} M03")
        first_tcp = True
        for k, j, tip, ax in zip(motion.kind, motion.joints, motion.tips, motion.axes):
            if k == pg.START_LIFT:
                out.append(f"G90 G53 G0 {letters[2]}{fmt(j[2], MM_DECIMALS)}")
            elif k == pg.END_LIFT:
                out += ["G49", f"G90 G53 G0 {letters[2]}{fmt(j[2], MM_DECIMALS)}"]
            elif k == pg.START_ROTATE:
                out.append(f"G0 {letters[3]}{fmt(np.degrees(j[3]), DEG_DECIMALS)} "
                           f"{letters[4]}{fmt(np.degrees(j[4]), DEG_DECIMALS)}")
            elif k == pg.PLUNGE:
                out.append(f"G1 {self.words(letters, tip, ax, j)} F{feed}")
            elif k == pg.CUT:
                out.append(f"G1 {self.words(letters, tip, ax, j)}")
            else:
                if first_tcp:
                    out.append(f"G0 {self.tcp_code} H{h} {self.words(letters, tip, ax, j)}")
                    first_tcp = False
                else:
                    out.append(f"G0 {self.words(letters, tip, ax, j)}")
        if program.spindle_rpm is not None:
            out.append("M05")
        out += ["M30", "%"]
        return out


DIALECT = FanucG434()
