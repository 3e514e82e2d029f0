"""Fanuc, tool centre point control type 1: ``G43.4 H..`` with X Y Z A C.

Assumptions
-----------
* Controller: Fanuc 30i/31i-B class with the 5-axis option (tool centre point
  control, G43.4) configured for the machine's kinematics (table-table, head-head
  or mixed).  X Y Z are the tool tip in workpiece coordinates (G54 = the rotary table
  frame of the plan, i.e. the table centre and the pivot as set in the TCP
  parameters); A C are the rotary axis positions in degrees, interpolated linearly by
  the control while the tip moves on the straight line (type 1 = the plan's joint
  interpolation).
* Units G21 (mm), absolute G90, plane G17, G40, G80, G94 feed mm/min (F = tip feed).
  Every number has a decimal point (Fanuc reads ``X10`` as 10 increments).
* Work offsets: G54 must hold the table frame (the plan's setup is in X Y Z); the
  header says so, the program cannot check it.
* Rotary words: the plan's joint angles (branch and unwrapping chosen upstream;
  the rotary axes must not use rollover / shortest-path absolute commands).
* Tool length from offset ``H<tool>`` (the length to the tip, the header's gauge
  length).
* Contour: AI contour control ``G05.1 Q1`` (look-ahead with corner and feed
  smoothing) from the safe start to the end, ``G05.1 Q0`` before M30; its
  tolerance is a machine parameter, which the header names (the job's blend share).
* Spindle and coolant: ``S.. M03``/``M04``, ``M08``/``M07`` and a ``G04 P..`` (ms) spin-up
  dwell above the part; ``M09 M05`` after the final lift.
* Safe start: ``G90 G53 G0 Z<safe_z>`` (machine, the clearance plane), rotaries to
  the first pose, spindle, ``G0 G43.4 H..`` to above the first approach point
  (machine Z unchanged), down to it, G1 plunge at the plunge feed.  G0 under G43.4
  is assumed linear (rapid interpolation type set to linear).  Retracts and links:
  G0 at the retract distance along the tool axis.  End: retract, G49, G53 Z, M09,
  M05, G05.1 Q0, M30.  The program is ``O<program_number>`` between ``%`` lines.
"""

from __future__ import annotations

from ._base import MM_DECIMALS, Dialect, fmt, paren_comment
from .linuxcnc_tcp import tcp_words, tcp_words_rows


def fanuc_warning_block(program, comment) -> list[str]:
    if not program.warnings:
        return []
    return [comment("program stop: read the warnings above"), "M00"]


class FanucG434(Dialect):
    name = "fanuc-g43.4"
    extension = "nc"
    description = "Fanuc TCP type 1: G43.4 H.., tip X Y Z in work coordinates + A C, G94"
    assumptions = (
        "G43.4 tool centre point control for the machine's kinematics; X Y Z = tool tip "
        "in G54 (table frame), A C = rotary axis positions in degrees, no rollover",
        "G21 G90 G17 G94; tool length H<tool> to the tip; G0 under G43.4 linear; "
        "AI contour control G05.1 Q1",
    )
    tcp_code = "G43.4"
    m_format = "M{:02d}"
    kinematics_note = "tool centre point control (the control's 5-axis option for this machine)"

    def notes(self, program):
        return super().notes(program) + [
            f"contour tolerance: set the AI contour control (G05.1 Q1) smoothing tolerance "
            f"parameter to {fmt(program.blend_tol, 4)} mm or less"]

    def comment(self, text):
        return paren_comment(text.upper())

    def words(self, letters, tip, axis, joints_row) -> str:
        return tcp_words(letters, tip, joints_row)

    def words_rows(self, letters, tips, axes, joints) -> list[str]:
        """:meth:`words` of every move, formatted at once."""
        return tcp_words_rows(letters, tips, joints)

    def begin(self, st):
        name = "".join(c for c in st.program.job_name.upper() if c.isalnum() or c in "-_ ")[:32]
        return ["%", f"O{st.program.program_number:04d} ({name})"]

    def safe_start(self, st):
        return ["G21 G90 G17 G40 G49 G80 G94", "G54"]

    def warnings(self, st):
        return fanuc_warning_block(st.program, self.comment)

    def lift(self, st, mv):
        return [f"G90 G53 G0 {st.letters[2]}{fmt(mv.joints[2], MM_DECIMALS)}"]

    def dwell(self, seconds):
        # P in milliseconds, an integer (X would read as an axis word to a casual reader)
        return f"G04 P{int(round(seconds * 1000))}"

    def contour_mode(self, st):
        return ["G05.1 Q1"]

    def motion_words(self, st, mv):
        return st.rows("words", lambda m: self.words_rows(st.letters, m.tips, m.axes, m.joints))[mv.index]

    def rapid(self, st, mv):
        w = self.motion_words(st, mv)
        if not st.modal.get("tcp"):
            st.modal["tcp"] = True
            return [f"G0 {self.tcp_code} H{st.program.tool_number} {w}"]
        return [f"G0 {w}"]

    def tcp_off(self, st):
        return ["G49"]

    def end(self, st):
        return ["G05.1 Q0", "M30", "%"]


DIALECT = FanucG434()
