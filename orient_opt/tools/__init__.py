"""orient_opt.tools — cutters and tool assemblies (issue 3).

Tool frame: tip at the origin, +Z along the axis toward the spindle (mm).

- :class:`BallEnd`, :class:`FlatEnd`, :class:`BullNose` — frozen cutter shapes with
  ``effective_radius(tilt_rad)`` for the step-over of tilted flat / bull-nose cutters.
- :class:`HolderSegment`, :class:`ToolAssembly`, :class:`Component` —
  ``ToolAssembly.components()`` lists the solids (``cutter``, ``shank``, ``holder``
  (one per segment, bottom to top), ``spindle``) with their z extents and radii.
- :func:`from_dict` — build an assembly from a job-file ``[tool]`` table.
"""

from .assembly import Component, HolderSegment, ToolAssembly, cutter_from_dict, from_dict
from .cutters import CUTTER_TYPES, BallEnd, BullNose, Cutter, FlatEnd

__all__ = ["BallEnd", "FlatEnd", "BullNose", "Cutter", "CUTTER_TYPES", "HolderSegment",
           "Component", "ToolAssembly", "from_dict", "cutter_from_dict", "as_cutter"]


def as_cutter(tool):
    """Return the cutter of ``tool`` (a cutter or a :class:`ToolAssembly`)."""
    from ..errors import ToolError

    if isinstance(tool, ToolAssembly):
        return tool.cutter
    if isinstance(tool, CUTTER_TYPES):
        return tool
    raise ToolError(f"tool must be a BallEnd, FlatEnd, BullNose or ToolAssembly; "
                    f"received {type(tool).__name__}")
