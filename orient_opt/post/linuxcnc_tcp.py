"""LinuxCNC, TCP: tool tip in workpiece coordinates plus A/C under ``xyzac-trt-kins``.

Assumptions
-----------
* Controller: LinuxCNC with the **xyzac-trt TCP kinematics** active (type 0 of
  ``xyzac-trt-kins``; ``M428`` in the sim configs that start in identity, or
  ``G13.1`` in newer releases).  X Y Z are the tool tip in the rotary table's
  frame -- the workpiece coordinates of the plan -- and A C are the rotary joint
  angles in degrees; the kinematics move the linear joints so that the tip stays
  on the programmed straight line while A/C interpolate linearly (the plan's joint
  interpolation).  The kinematics' pivot parameters (y-offset, z-offset) must be
  the Machine's, the G54 offset zero.
* Units G21 (mm), absolute G90, plane G17, G40.  Tool length: ``G43 H<tool>`` feeds
  the tool table's length to the kinematics (``tool-offset`` pin), so the tool
  table's length must be the gauge length in the header.
* Rotary words: the plan's joint angles in degrees (branch and unwrapping chosen
  upstream; C may exceed 360 deg, configure it non-wrapping).
* Feed G94 mm/min at the programmed tip feed (under TCP kinematics F is the
  feed of the X Y Z tip path).
* Safe start: G49, ``G53 G0 Z<safe_z>`` (world Z under the TCP kinematics, equal to
  the spindle's machine Z with A at 0 -- start the program with A near 0), rotaries
  to the first pose, G43, above the first approach point, down to it, plunge.
  Retracts and links are G0 at the retract distance along the tool axis.  End:
  retract, G49, ``G53 G0 Z<safe_z>``, M5, M2.
"""

from __future__ import annotations

import numpy as np

from . import program as pg
from ._base import DEG_DECIMALS, MM_DECIMALS, Dialect, fmt
from .linuxcnc_joint import warning_block


def tcp_words(letters, tip, joints_row) -> str:
    """``X.. Y.. Z.. A.. C..``: tip (workpiece) then the rotary joints in degrees."""
    vals = [fmt(v, MM_DECIMALS) for v in tip] + [fmt(v, DEG_DECIMALS) for v in np.degrees(joints_row[3:])]
    return " ".join(f"{a}{v}" for a, v in zip(letters, vals))


class LinuxCNCTCP(Dialect):
    name = "linuxcnc-tcp"
    extension = "ngc"
    description = "LinuxCNC xyzac-trt TCP kinematics: tip X Y Z in work coordinates + A C, G94"
    assumptions = (
        "xyzac-trt TCP kinematics active (M428 / G13.1); X Y Z = tool tip in the table "
        "(workpiece) frame, A C = rotary joints in degrees; G54 offset zero",
        "G21 G90 G17, G43 H<tool> gives the tool length to the kinematics",
        "G94 feed mm/min at the tip; start with A near 0 (G53 Z is world Z under TCP)",
    )

    def lines(self, program, motion, header):
        letters = tuple(program.machine.axis_names)
        h = program.tool_number
        feed = fmt(program.feed_mm_min, 3)
        out = list(header)
        out += ["G21 G90 G17 G40 G49 G80 G94 G54", "G64 P0.01"]
        out += warning_block(program, self.comment)
        out.append(f"T{h} M6")
        if program.spindle_rpm is not None:
            out.append(f"S{fmt(program.spindle_rpm, 0)} M3")
        for k, j, tip in zip(motion.kind, motion.joints, motion.tips):
            if k == pg.START_LIFT:
                out.append(f"G53 G0 {letters[2]}{fmt(j[2], MM_DECIMALS)}")
            elif k == pg.END_LIFT:
                out += ["G49", f"G53 G0 {letters[2]}{fmt(j[2], MM_DECIMALS)}"]
            elif k == pg.START_ROTATE:
                out.append(f"G0 {letters[3]}{fmt(np.degrees(j[3]), DEG_DECIMALS)} "
                           f"{letters[4]}{fmt(np.degrees(j[4]), DEG_DECIMALS)}")
                out.append(f"G43 H{h}")
            elif k == pg.PLUNGE:
                out.append(f"G1 {tcp_words(letters, tip, j)} F{feed}")
            elif k == pg.CUT:
                out.append(f"G1 {tcp_words(letters, tip, j)}")
            else:
                out.append(f"G0 {tcp_words(letters, tip, j)}")
        if program.spindle_rpm is not None:
            out.append("M5")
        out.append("M2")
        return out


DIALECT = LinuxCNCTCP()
