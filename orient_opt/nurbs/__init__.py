"""orient_opt.nurbs — exact, vectorised NURBS surfaces (Piegl & Tiller).

Public API
----------
NurbsSurface
    Frozen, validated tensor-product NURBS surface: ``evaluate``, ``derivatives``,
    ``normals``, ``curvatures``, ``normal_curvature``, ``grid``, ``insert_knot``,
    ``refine``, ``knot_for_control_point``, ``to_mesh``, ``to_json``/``from_json``.
Curvatures
    Named tuple ``(k1, k2, dir1, dir2)`` returned by ``NurbsSurface.curvatures``.
interpolate_surface
    Global surface interpolation (A9.4).
generators
    ``saddle``, ``cylinder_patch``, ``sphere_patch``, ``bump``, ``twisted_blade``.
"""

from __future__ import annotations

from . import generators
from .generators import bump, cylinder_patch, saddle, sphere_patch, twisted_blade
from .surface import Curvatures, NurbsSurface

__all__ = [
    "NurbsSurface",
    "Curvatures",
    "interpolate_surface",
    "generators",
    "saddle",
    "cylinder_patch",
    "sphere_patch",
    "bump",
    "twisted_blade",
]


def __getattr__(name: str):
    if name == "interpolate_surface":
        from .interpolate import interpolate_surface
        return interpolate_surface
    raise AttributeError(f"module 'orient_opt.nurbs' has no attribute {name!r}")
