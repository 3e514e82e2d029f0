"""The collision stage: the part's meshes, and checks of table-frame poses against them.

The collision checker works in the part frame (the meshes' own); the planner in the
table frame. :class:`Collider` is the boundary: every method takes and returns
table-frame poses and converts once, inside.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Part", "Collider", "load_part", "load_mesh"]


@dataclass(frozen=True)
class Part:
    """The part and fixture meshes (part frame) of a job.

    Attributes
    ----------
    mesh : trimesh.Trimesh or TriangleMesh
        A mesh file's or STEP part's trimesh mesh, or the surface's own tessellation
        (:func:`orient_opt.nurbs.mesh.tessellate`).
    fixtures : tuple of trimesh.Trimesh
    tessellated : bool
        True when ``mesh`` is a tessellation of the true surface (up to ``mesh_tol`` off it).
    """

    mesh: object
    fixtures: tuple
    tessellated: bool


def load_mesh(path: Path, mesh_tol: float, fuse: bool = True):
    """A triangle mesh from a STEP file (tessellated within ``mesh_tol``, its solids united
    unless ``fuse`` is False) or any trimesh format."""
    from ..errors import MeshError
    if path.suffix.lower() in (".step", ".stp"):
        from ..io import read_step_mesh
        if not fuse:
            import warnings
            warnings.warn(f"collision.fuse = false: the solids of {path.name} are meshed as stored; "
                          "containment tests are wrong where they overlap", RuntimeWarning, stacklevel=2)
        return read_step_mesh(path, mesh_tol, fuse=fuse)
    import trimesh
    try:
        m = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise MeshError(f"cannot load mesh {path}: {exc}") from None
    if len(m.faces) == 0:
        raise MeshError(f"mesh {path} has no triangles")
    return m


def load_part(job, surface) -> Part | None:
    """The job's part mesh (``collision.part_mesh``, else ``surface`` tessellated) and
    fixtures; ``None`` when collision checking is off."""
    c = job.spec.collision
    if not c.enabled:
        return None
    if c.part_mesh is not None:
        p = job.resolve(c.part_mesh)
        mesh, tessellated = load_mesh(p, c.mesh_tol, c.fuse), p.suffix.lower() in (".step", ".stp")
    else:
        from ..nurbs.mesh import tessellate      # plain arrays: no trimesh import
        mesh, tessellated = tessellate(surface, c.mesh_tol), True
    fixtures = tuple(load_mesh(job.resolve(f), c.mesh_tol, c.fuse) for f in c.fixtures)
    return Part(mesh=mesh, fixtures=fixtures, tessellated=tessellated)


@dataclass(frozen=True)
class Collider:
    """Collision checks of one tool against a :class:`Part`, for table-frame poses.

    Attributes
    ----------
    checker : CollisionChecker
        Part frame.
    frame : Frame
    machine : Machine
        For the moves between poses (joint interpolation).
    motion_samples : int
        Samples inside each move; 0 turns the move check off.
    """

    checker: object
    frame: object
    machine: object
    motion_samples: int

    @classmethod
    def build(cls, part: Part, tool, machine, frame, spec) -> "Collider":
        """The checker of ``tool`` against ``part`` with the job's ``CollisionSpec`` margins."""
        from ..collision.cache import cached_checker
        # A tessellation lies up to mesh_tol off the true surface, so the cutter's gouge
        # allowance against a tessellated surface includes it.
        gouge = spec.gouge_tol + (spec.mesh_tol if part.tessellated else 0.0)
        # a re-planned job (same part, tool and margins) gets the checker built before
        checker = cached_checker(part.mesh, tool, part.fixtures, clearance=spec.clearance, gouge_tol=gouge)
        from ..parallel import current
        if current().parallel:   # checks split over the workers, each with its own copy
            from ..parallel.work import shared_checker
            checker = shared_checker(checker, part.mesh, tool, part.fixtures, clearance=spec.clearance,
                                     gouge_tol=gouge)
        return cls(checker=checker, frame=frame, machine=machine, motion_samples=spec.motion_samples)

    @property
    def components(self) -> list:
        return list(self.checker.components)

    def record(self, report) -> dict:
        """The ``plan.json`` ``collision`` record of the nominal poses' ``report``."""
        return {"components": list(report.components), "before": report.counts(),
                "before_index": {name: np.flatnonzero(report.in_collision[:, k]).tolist()
                                 for k, name in enumerate(report.components)},
                "clearance_limit_mm": self.checker.clearance, "gouge_tol_mm": self.checker.gouge_tol}

    def check(self, tips: np.ndarray, axes: np.ndarray, **kw):
        """``CollisionReport`` of table-frame poses (keywords of ``CollisionChecker.check``)."""
        f = self.frame
        return self.checker.check(f.points_to_part(tips), f.vectors_to_part(axes), **kw)

    def colliding_blocks(self, joints: np.ndarray, retract_before: np.ndarray) -> np.ndarray:
        """Indices ``i`` of the engaged moves ``i -> i+1`` whose sub-sampled joint
        interpolation collides."""
        k = self.motion_samples
        if k <= 0 or len(joints) < 2:
            return np.zeros(0, np.int64)
        t = (np.arange(1, k + 1) / (k + 1))[None, :, None]
        q = joints[:-1, None, :] * (1 - t) + joints[1:, None, :] * t      # (N-1, k, 5)
        block = np.repeat(np.arange(len(joints) - 1), k)
        keep = ~retract_before[1:][block]
        if not keep.any():
            return np.zeros(0, np.int64)
        tips, axes = self.machine.forward(q.reshape(-1, 5)[keep])
        rep = self.check(tips, axes, distances=False, contacts=False)
        return np.unique(block[keep][rep.pose_in_collision]).astype(np.int64)

    def avoid(self, solve, toolpath, tool, axes: np.ndarray, *, cone_deg: float, max_iter: int):
        """:func:`orient_opt.collision.avoid` around ``solve``, in the table frame.

        Parameters
        ----------
        solve : callable
            ``solve(halfspaces) -> tool_axes (N, 3)``: the smoothing with the
            admissible-orientation half-spaces (table frame) of the colliding poses.
        toolpath : Toolpath
            The poses' CC points (part frame).
        tool : ToolAssembly
        axes : (N, 3) float
            Nominal tool axes (table frame): the centre of each pose's cone.

        Returns
        -------
        AvoidResult
            Its half-spaces and axes in the part frame (``status``, ``unreachable`` read).
        """
        from ..collision import avoid
        from ..optimize import AxisHalfSpace
        f = self.frame

        def plan_fn(halfspaces):
            hs = [AxisHalfSpace(pose=int(h.pose), normal=f.vectors_to_table(np.asarray(h.normal, float)),
                                offset=float(h.offset)) for h in halfspaces]
            axes_part = f.vectors_to_part(solve(hs))
            return toolpath.cl_points(tool, axes_part), axes_part

        nominal = f.vectors_to_part(axes)
        return avoid(plan_fn, self.checker, nominal, tips=toolpath.cl_points(tool, nominal),
                     feed_dirs=toolpath.feed_dirs, cone_deg=cone_deg, max_iter=max_iter)
