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
* Units MM, tool axis Z (``TOOL CALL <n> Z S<rpm>``); the tool table length is to the tip.
* Work offsets: the active preset must be the table frame (the plan's setup is in
  X Y Z); the header says so.
* Contour: ``CYCL DEF 32 TOLERANCE`` with ``T<blend_tol>`` (the job's blend share),
  ``HSC-MODE:1`` (finishing) and ``TA<orientation_tol_deg>`` for the rotary axes; reset
  before the program end.
* Safe start: ``L Z<safe_z> R0 FMAX M91`` (machine datum: the clearance plane),
  rotaries to the first pose, the spindle (M3/M4) and coolant (M8/M7) on a block at
  the same height, a ``CYCL DEF 9`` spin-up dwell, cycle 32, FUNCTION TCPM, FMAX
  above the first approach point, down to it, plunge at the plunge feed.  Retracts
  and links: FMAX at the retract distance along the tool axis.  End: retract,
  ``FUNCTION RESET TCPM``, M91 Z with M9 and M30 (which stops the spindle), cycle 32
  reset.  Warnings add a ``STOP`` block after the header.
"""

from __future__ import annotations

import re

import numpy as np

from ._base import DEG_DECIMALS, MM_DECIMALS, Dialect, fmt, fmt_signed, format_rows, semicolon_comment


def heidenhain_words(letters, tip, joints_row) -> str:
    vals = [fmt_signed(v, MM_DECIMALS) for v in tip] + \
           [fmt_signed(v, DEG_DECIMALS) for v in np.degrees(joints_row[3:])]
    return " ".join(f"{a}{v}" for a, v in zip(letters, vals))


def heidenhain_words_rows(letters, tips, joints) -> list[str]:
    """:func:`heidenhain_words` of every row of ``tips`` (M, 3) and ``joints`` (M, 5), at once."""
    j = np.asarray(joints, float)
    cols = np.column_stack([np.asarray(tips, float), np.degrees(j[:, 3:])])
    k = min(len(letters), cols.shape[1])
    return format_rows(cols[:, :k], [(a, MM_DECIMALS if i < 3 else DEG_DECIMALS)
                                     for i, a in enumerate(letters[:k])], signed=True)


def _words_at(st, mv) -> str:
    return st.rows("words", lambda m: heidenhain_words_rows(st.letters, m.tips, m.joints))[mv.index]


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
        "units MM, TOOL CALL <n> Z, tool length to the tip; F = tip feed mm/min; "
        "CYCL DEF 32 contour tolerance",
    )

    kinematics_note = "FUNCTION TCPM (the control's kinematics description of this machine)"
    work_offset_note = "the active preset must be the table frame (rotary table centre); the plan's setup is in X Y Z"
    tool_length_note = "the tool table's L of tool {n}"

    def comment(self, text):
        return semicolon_comment(text)

    def begin(self, st):
        return [f"BEGIN PGM {program_name(st.program.job_name)} MM"]

    def warnings(self, st):
        return ["; program stop: read the warnings above", "STOP"]

    def tool_change(self, st):
        call = f"TOOL CALL {st.program.tool_number} Z"
        if st.program.spindle_rpm is not None:
            call += f" S{fmt(st.program.spindle_rpm, 0)}"
        return [call]

    def lift(self, st, mv):
        st.modal["z"] = mv.joints[2]
        return [f"L {st.letters[2]}{fmt_signed(mv.joints[2], MM_DECIMALS)} R0 FMAX M91"]

    def rotate(self, st, mv):
        return [f"L {st.letters[3]}{fmt_signed(np.degrees(mv.joints[3]), DEG_DECIMALS)} "
                f"{st.letters[4]}{fmt_signed(np.degrees(mv.joints[4]), DEG_DECIMALS)} R0 FMAX"]

    def spindle_start(self, st):
        p = st.program
        if p.spindle_rpm is None:
            return []
        _, m, c = self.spindle_words(p)
        z = f"{st.letters[2]}{fmt_signed(st.modal['z'], MM_DECIMALS)}"
        out = [f"L {z} R0 FMAX M91 {m}" + (f" {c}" if c else "")]
        if p.spin_up_s > 0:
            out += ["CYCL DEF 9.0 DWELL TIME", f"CYCL DEF 9.1 DWELL {fmt(p.spin_up_s, 3)}"]
        return out

    def contour_mode(self, st):
        p = st.program
        return ["CYCL DEF 32.0 TOLERANCE", f"CYCL DEF 32.1 T{fmt(p.blend_tol, 4)}",
                f"CYCL DEF 32.2 HSC-MODE:1 TA{fmt(p.orientation_tol_deg, 3)}"]

    def tcp_on(self, st):
        return ["FUNCTION TCPM F TCP AXIS POS PATHCTRL AXIS"]

    def rapid(self, st, mv):
        return [f"L {_words_at(st, mv)} R0 FMAX"]

    def plunge(self, st, mv):
        return [f"L {_words_at(st, mv)} R0 F{fmt(st.program.plunge_mm_min, 3)}"]

    def cut(self, st, mv):
        f = st.rows("cut_feed", lambda m: fmt(st.program.feed_mm_min, 3))
        return [f"L {_words_at(st, mv)} R0 F{f}"]

    def tcp_off(self, st):
        return ["FUNCTION RESET TCPM"]

    def spindle_stop(self, st):
        p = st.program
        ms = (["M5"] if p.spindle_rpm is not None else []) + (["M9"] if p.coolant != "off" else [])
        z = f"{st.letters[2]}{fmt_signed(st.modal['z'], MM_DECIMALS)}"
        return [f"L {z} R0 FMAX M91 {' '.join(ms)}"] if ms else []

    def end(self, st):
        return ["CYCL DEF 32.0 TOLERANCE", "CYCL DEF 32.1", f"L {st.letters[2]}"
                f"{fmt_signed(st.modal['z'], MM_DECIMALS)} R0 FMAX M91 M30",
                f"END PGM {program_name(st.program.job_name)} MM"]

    def finish(self, st, lines):
        return [f"{i} {line}" for i, line in enumerate(lines)]


DIALECT = HeidenhainTCPM()
