"""Siemens Sinumerik 840D sl: ``TRAORI`` with orientation vectors A3= B3= C3=.

Assumptions
-----------
* Controller: Sinumerik 840D sl / ONE with the 5-axis transformation (TRAORI)
  set up for the machine's table-table kinematics.  X Y Z are the tool tip in
  workpiece coordinates (G54 = the plan's rotary-table frame); ``A3= B3= C3=`` is the
  unit tool direction vector (tip -> spindle) in the workpiece frame (ORIWKS),
  written on every block with 6 decimals.
* Orientation interpolation ORIVECT: the vector moves on the great circle between
  blocks (not a linear joint interpolation).  The control chooses the rotary
  positions; the rotaries are pre-positioned to the plan's first pose (in degrees,
  machine axis names) before TRAORI so that the control starts on the plan's
  branch.
* Units G71 (metric; Sinumerik's G21 is not a unit code), absolute G90, plane G17,
  G40, G94 feed mm/min at the tip, continuous-path mode G64.
* Tool: ``T<n> M6``, offset ``D1`` (the tool length to the tip) activated before
  TRAORI, which needs it.
* Safe start: ``SUPA G0 Z<safe_z> D0`` (machine coordinates, no frames, no tool
  offset), rotaries to the first pose, D1, TRAORI ORIWKS ORIVECT, above the first
  approach point, down to it, G1 plunge.  Retracts and links: G0 at the retract
  distance along the tool axis.  End: retract, TRAFOOF, SUPA Z, M5, M30.
  Warnings also go to the operator as ``MSG("...")`` followed by M0.
"""

from __future__ import annotations

import numpy as np

from . import program as pg
from ._base import DEG_DECIMALS, MM_DECIMALS, VEC_DECIMALS, Dialect, fmt, semicolon_comment


def vector_words(tip, axis) -> str:
    xyz = " ".join(f"{a}{fmt(v, MM_DECIMALS)}" for a, v in zip("XYZ", tip))
    vec = " ".join(f"{a}={fmt(v, VEC_DECIMALS)}" for a, v in zip(("A3", "B3", "C3"), axis))
    return f"{xyz} {vec}"


class SiemensTraori(Dialect):
    name = "siemens-traori"
    extension = "mpf"
    description = "Siemens Sinumerik TRAORI, ORIWKS/ORIVECT: tip X Y Z + A3 B3 C3 tool vector, G94"
    assumptions = (
        "TRAORI for the table-table kinematics, ORIWKS: A3 B3 C3 = unit tool vector "
        "tip->spindle in the workpiece frame (G54 = table frame); ORIVECT great-circle "
        "orientation; the control chooses the rotary angles (pre-positioned)",
        "G71 (mm) G90 G17 G94 G64; tool length in D1 to the tip",
    )

    def comment(self, text):
        return semicolon_comment(text)

    def lines(self, program, motion, header):
        letters = tuple(program.machine.axis_names)
        feed = fmt(program.feed_mm_min, 3)
        out = list(header)
        out += ["G17 G90 G71 G94 G40 G64", "G54"]
        if program.warnings:
            for w in program.warnings:
                text = w[:120].replace('"', "'").encode("ascii", "replace").decode("ascii")
                out.append(f'MSG("WARNING: {text}")')
            out += ["M0", 'MSG()']
        out.append(f"T{program.tool_number} M6")
        if program.spindle_rpm is not None:
            out.append(f"S{fmt(program.spindle_rpm, 0)} M3")
        for k, j, tip, ax in zip(motion.kind, motion.joints, motion.tips, motion.axes):
            if k == pg.START_LIFT:
                out.append(f"SUPA G0 Z{fmt(j[2], MM_DECIMALS)} D0")
            elif k == pg.END_LIFT:
                out += ["TRAFOOF", f"SUPA G0 Z{fmt(j[2], MM_DECIMALS)} D0"]
            elif k == pg.START_ROTATE:
                out.append(f"G0 {letters[3]}{fmt(np.degrees(j[3]), DEG_DECIMALS)} "
                           f"{letters[4]}{fmt(np.degrees(j[4]), DEG_DECIMALS)}")
                out += ["D1", "TRAORI", "ORIWKS", "ORIVECT"]
            elif k == pg.PLUNGE:
                out.append(f"G1 {vector_words(tip, ax)} F{feed}")
            elif k == pg.CUT:
                out.append(f"G1 {vector_words(tip, ax)}")
            else:
                out.append(f"G0 {vector_words(tip, ax)}")
        if program.spindle_rpm is not None:
            out.append("M5")
        out.append("M30")
        return out


DIALECT = SiemensTraori()
