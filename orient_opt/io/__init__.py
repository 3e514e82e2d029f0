"""orient_opt.io — file import (STEP through OpenCascade; OCP is imported lazily).

``read_step(path) -> list[StepFace]``, ``read_step_mesh(path, tol) -> trimesh.Trimesh``.
"""

from __future__ import annotations

from .step import StepFace, read_step, read_step_mesh

__all__ = ["StepFace", "read_step", "read_step_mesh"]
