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
  G40, G94 feed mm/min at the tip.  Contour: ``CYCLE832(<blend_tol>, _ORI_FINISH,
  <orientation_tol_deg>)`` (high-speed settings: continuous path, compressor and
  look-ahead with the job's blend share as contour tolerance and an orientation
  tolerance), ``CYCLE832(0, _OFF, 1)`` before M30.
* Work offsets: G54 must hold the table frame (the plan's setup is in X Y Z); the
  header says so.
* Tool: ``T<n> M6``, offset ``D1`` (the tool length to the tip) activated before
  TRAORI, which needs it.
* Spindle and coolant: ``S.. M3``/``M4``, ``M8``/``M7`` and a ``G4 F..`` spin-up
  dwell above the part; ``M9 M5`` after the final lift.
* Safe start: ``SUPA G0 Z<safe_z> D0`` (machine coordinates, no frames, no tool
  offset: the clearance plane), rotaries to the first pose, spindle, CYCLE832, D1,
  TRAORI ORIWKS ORIVECT, above the first approach point, down to it, G1 plunge at
  the plunge feed.  Retracts and links: G0 at the retract distance along the tool
  axis.  End: retract, TRAFOOF, SUPA Z, M9, M5, CYCLE832 off, M30.
  Warnings also go to the operator as ``MSG("...")`` followed by M0.
"""

from __future__ import annotations

import numpy as np

from ._base import MM_DECIMALS, VEC_DECIMALS, Dialect, fmt, format_rows, semicolon_comment


def vector_words(tip, axis) -> str:
    xyz = " ".join(f"{a}{fmt(v, MM_DECIMALS)}" for a, v in zip("XYZ", tip))
    vec = " ".join(f"{a}={fmt(v, VEC_DECIMALS)}" for a, v in zip(("A3", "B3", "C3"), axis))
    return f"{xyz} {vec}"


def vector_words_rows(tips, axes) -> list[str]:
    """:func:`vector_words` of every row of ``tips`` and ``axes`` (M, 3), at once."""
    cols = np.column_stack([np.asarray(tips, float), np.asarray(axes, float)])
    return format_rows(cols, [(a, MM_DECIMALS) for a in "XYZ"] + [(f"{a}=", VEC_DECIMALS) for a in ("A3", "B3", "C3")])


class SiemensTraori(Dialect):
    name = "siemens-traori"
    extension = "mpf"
    description = "Siemens Sinumerik TRAORI, ORIWKS/ORIVECT: tip X Y Z + A3 B3 C3 tool vector, G94"
    assumptions = (
        "TRAORI for the machine's kinematics, ORIWKS: A3 B3 C3 = unit tool vector "
        "tip->spindle in the workpiece frame (G54 = table frame); ORIVECT great-circle "
        "orientation; the control chooses the rotary angles (pre-positioned)",
        "G71 (mm) G90 G17 G94; CYCLE832 contour and orientation tolerance; tool length "
        "in D1 to the tip",
    )

    kinematics_note = "5-axis transformation TRAORI (the control's kinematic chain for this machine)"
    tool_length_note = "D1 of T{n}"

    def comment(self, text):
        return semicolon_comment(text)

    def safe_start(self, st):
        return ["G17 G90 G71 G94 G40", "G54"]

    def warnings(self, st):
        out = []
        for w in st.program.warnings:
            text = w[:120].replace('"', "'").encode("ascii", "replace").decode("ascii")
            out.append(f'MSG("WARNING: {text}")')
        return out + ["M0", 'MSG()']

    def lift(self, st, mv):
        return [f"SUPA G0 Z{fmt(mv.joints[2], MM_DECIMALS)} D0"]

    def dwell(self, seconds):
        return f"G4 F{fmt(seconds, 3)}"

    def motion_words(self, st, mv):
        return st.rows("vector_words", lambda m: vector_words_rows(m.tips, m.axes))[mv.index]

    def contour_mode(self, st):
        p = st.program
        return [f"CYCLE832({fmt(p.blend_tol, 4)}, _ORI_FINISH, {fmt(p.orientation_tol_deg, 3)})"]

    def tcp_on(self, st):
        return ["D1", "TRAORI", "ORIWKS", "ORIVECT"]

    def tcp_off(self, st):
        return ["TRAFOOF"]

    def end(self, st):
        return ["CYCLE832(0, _OFF, 1)", "M30"]


DIALECT = SiemensTraori()
