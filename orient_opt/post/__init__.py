"""orient_opt.post -- G-code post-processors.

``write_program(ProgramData(...), "linuxcnc-joint") -> str``.  Dialects (each
module's docstring documents its assumptions):

========================  =====  ====================================================
``linuxcnc-joint``        .ngc   joint-space machine coordinates, G93 inverse time
``linuxcnc-tcp``          .ngc   xyzac-trt TCP kinematics: tip X Y Z + A C, G94
``fanuc-g43.4``           .nc    G43.4 H.., tip X Y Z + A C, G94
``fanuc-g43.5``           .nc    G43.5 H.., tip X Y Z + I J K, G94
``siemens-traori``        .mpf   TRAORI ORIWKS ORIVECT, tip X Y Z + A3 B3 C3, G94
``heidenhain-tcpm``       .h     FUNCTION TCPM, L X Y Z A C, F mm/min
========================  =====  ====================================================

The shared motion model (safe start, approach, plunge, retract, links) is in
:mod:`orient_opt.post.program`.
"""

from ..errors import PostError
from .program import Motion, ProgramData, build_motion, verify_consistency
from .registry import DIALECTS, get_dialect, write_program

__all__ = ["DIALECTS", "Motion", "PostError", "ProgramData", "build_motion", "get_dialect",
           "verify_consistency", "write_program"]
