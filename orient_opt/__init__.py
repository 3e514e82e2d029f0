"""orient_opt — optimisation-based tool-orientation planning for five-axis machining.

The top-level names are imported lazily so that ``import orient_opt`` stays fast;
heavy dependencies (casadi, OCP, fcl, matplotlib) load only where they are used.

Pipeline (see DESIGN.md): NURBS surface → cutter-contact toolpath → nominal tool
axes → machine kinematics → orientation smoothing (OSQP / casadi) with collision
avoidance (python-fcl) → verification metrics → G-code, JSON, HTML report.
"""

from __future__ import annotations

import importlib

from .errors import OrientOptError

__version__ = "0.1.0"

_LAZY = {
    "NurbsSurface": ("orient_opt.nurbs", "NurbsSurface"),
    "load_machine": ("orient_opt.kinematics", "load_machine"),
    "load_job": ("orient_opt.job", "load_job"),
    "Job": ("orient_opt.job", "Job"),
    "plan": ("orient_opt.planner", "plan"),
    "Plan": ("orient_opt.planner", "Plan"),
}

__all__ = ["OrientOptError", "__version__", *_LAZY]


def __getattr__(name: str):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'orient_opt' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)
