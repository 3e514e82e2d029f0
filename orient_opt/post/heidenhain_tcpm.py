"""Heidenhain TNC (Klartext): ``FUNCTION TCPM`` with L X Y Z A C blocks.

Assumptions
-----------
* Controller: TNC 640 / 620 / TNC7 with the 5-axis option (FUNCTION TCPM; M128 is
  the older equivalent) and the machine's kinematics description.  Conversational
  format: numbered blocks, ``BEGIN PGM <name> MM`` .. ``END PGM <name> MM``, comments
  after ``;``, signed numbers (``X+1.2500``).
* ``FUNCTION TCPM F TCP AXIS POS PATHCTRL AXIS``: X Y Z are the tool tip in workpiece
  coordinates (the active preset = the plan's rotary-table frame), A C are rotary
  axis positions in degrees (AXIS POS, the plan's angles: branch and unwrapping
  chosen upstream), the feed F is the tip feed in mm/min (F TCP) and the rotaries
  interpolate linearly (PATHCTRL AXIS, the plan's joint interpolation).
* Units MM, tool axis Z (``TOOL CALL <n> Z``); the tool table length is to the tip.
* Safe start: ``L Z<safe_z> R0 FMAX M91`` (machine datum), rotaries to the first
  pose (with M3 when a spindle speed is given), FUNCTION TCPM, FMAX above the first
  approach point, down to it, F plunge.  Retracts and links: FMAX at the retract
  distance along the tool axis.  End: retract, ``FUNCTION RESET TCPM``, M91 Z
  with M30 (which stops the spindle).  Warnings add a ``STOP`` block after the header.
"""

from __future__ import annotations

import re

import numpy as np

from . import program as pg
from ._base import DEG_DECIMALS, MM_DECIMALS, Dialect, fmt, fmt_signed, semicolon_comment


def heidenhain_words(letters, tip, joints_row) -> str:
    vals = [fmt_signed(v, MM_DECIMALS) for v in tip] + \
           [fmt_signed(v, DEG_DECIMALS) for v in np.degrees(joints_row[3:])]
    return " ".join(f"{a}{v}" for a, v in zip(letters, vals))


def program_name(job_name: str) -> str:
    """A TNC program name: letters, digits, underscore, at most 24 characters."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", job_name)[:24]
    return name or "ORIENT_OPT"


class HeidenhainTCPM(Dialect):
    name = "heidenhain-tcpm"
    extension = "h"
    description = "Heidenhain Klartext FUNCTION TCPM (AXIS POS, PATHCTRL AXIS): L X Y Z A C, F mm/min"
    assumptions = (
        "FUNCTION TCPM F TCP AXIS POS PATHCTRL AXIS (M128 on older TNCs): X Y Z = tool "
        "tip in the active preset (table frame), A C = rotary axis positions in degrees",
        "units MM, TOOL CALL <n> Z, tool length to the tip; F = tip feed mm/min",
    )

    def comment(self, text):
        return semicolon_comment(text)

    def lines(self, program, motion, header):
        letters = tuple(program.machine.axis_names)
        name = program_name(program.job_name)
        feed = fmt(program.feed_mm_min, 3)
        body = [f"BEGIN PGM {name} MM"] + list(header)
        if program.warnings:
            body += ["; program stop: read the warnings above", "STOP"]
        call = f"TOOL CALL {program.tool_number} Z"
        if program.spindle_rpm is not None:
            call += f" S{fmt(program.spindle_rpm, 0)}"
        body.append(call)
        m3 = " M3" if program.spindle_rpm is not None else ""
        for k, j, tip in zip(motion.kind, motion.joints, motion.tips):
            if k == pg.START_LIFT:
                body.append(f"L {letters[2]}{fmt_signed(j[2], MM_DECIMALS)} R0 FMAX M91")
            elif k == pg.END_LIFT:
                body += ["FUNCTION RESET TCPM",     # M30 also stops the spindle
                         f"L {letters[2]}{fmt_signed(j[2], MM_DECIMALS)} R0 FMAX M91 M30"]
            elif k == pg.START_ROTATE:
                body.append(f"L {letters[3]}{fmt_signed(np.degrees(j[3]), DEG_DECIMALS)} "
                            f"{letters[4]}{fmt_signed(np.degrees(j[4]), DEG_DECIMALS)} R0 FMAX{m3}")
                body.append("FUNCTION TCPM F TCP AXIS POS PATHCTRL AXIS")
            elif k in pg.FEED_KINDS:
                body.append(f"L {heidenhain_words(letters, tip, j)} R0 F{feed}")
            else:
                body.append(f"L {heidenhain_words(letters, tip, j)} R0 FMAX")
        body.append(f"END PGM {name} MM")
        return [f"{i} {line}" for i, line in enumerate(body)]


DIALECT = HeidenhainTCPM()
