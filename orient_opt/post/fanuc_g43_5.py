"""Fanuc, tool centre point control type 2: ``G43.5 H..`` with X Y Z I J K.

Assumptions
-----------
* Controller: Fanuc 30i/31i-B class with tool centre point control type 2
  (G43.5) for the machine's kinematics.  X Y Z are the tool tip in workpiece
  coordinates (G54 = the plan's rotary-table frame); I J K is the unit tool
  direction vector (tip -> spindle) in the same frame, written on every block
  with 6 decimals.
* The control, not the post, turns I J K into rotary positions.  The rotaries are
  pre-positioned to the plan's first pose before G43.5 so that a control that picks
  the solution nearest the current position follows the plan's branch; where the
  plan flips branch or unwinds C the control may choose differently -- use
  ``fanuc-g43.4`` to impose the plan's angles.  Between blocks the control
  interpolates the vector (great circle), not the joints.
* Units G21 (mm), absolute G90, plane G17, G40, G80, G94 feed mm/min at the tip.
  Every number has a decimal point.
* Tool length from ``H<tool>`` (to the tip).  Work offsets, spindle, coolant, AI
  contour control, safe start, retracts, links and end as in ``fanuc-g43.4``: G53 Z,
  rotaries to the first pose, spindle with a spin-up dwell, ``G0 G43.5 H..`` above
  the first approach point, down, plunge at the plunge feed; G0 retract/link at the
  retract distance; G49, G53 Z, M09, M05, G05.1 Q0, M30.
"""

from __future__ import annotations

import numpy as np

from ._base import MM_DECIMALS, VEC_DECIMALS, fmt, format_rows
from .fanuc_g43_4 import FanucG434


class FanucG435(FanucG434):
    name = "fanuc-g43.5"
    extension = "nc"
    description = "Fanuc TCP type 2: G43.5 H.., tip X Y Z in work coordinates + I J K tool vector, G94"
    assumptions = (
        "G43.5 tool centre point control; X Y Z = tool tip in G54 (table frame), "
        "I J K = unit tool vector tip->spindle; the control chooses the rotary angles "
        "(pre-positioned to the first pose)",
        "G21 G90 G17 G94; tool length H<tool> to the tip; G0 under G43.5 linear",
    )
    tcp_code = "G43.5"

    def words(self, letters, tip, axis, joints_row) -> str:
        xyz = " ".join(f"{a}{fmt(v, MM_DECIMALS)}" for a, v in zip(letters[:3], tip))
        ijk = " ".join(f"{a}{fmt(v, VEC_DECIMALS)}" for a, v in zip("IJK", axis))
        return f"{xyz} {ijk}"

    def words_rows(self, letters, tips, axes, joints) -> list[str]:
        cols = np.column_stack([np.asarray(tips, float), np.asarray(axes, float)])
        return format_rows(cols, [(a, MM_DECIMALS) for a in letters[:3]] + [(a, VEC_DECIMALS) for a in "IJK"])


DIALECT = FanucG435()
