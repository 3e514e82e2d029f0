"""Where the part sits on the machine: the job's setup placement as one value object."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["Frame"]


@dataclass(frozen=True)
class Frame:
    """Part (workpiece) coordinates placed on the rotary table: ``x_table = R x_part + t``.

    The toolpath and the collision meshes live in the part frame; kinematics, the
    optimizer, the feed schedule and the plan in the table frame. Every change of
    frame goes through these methods.

    Attributes
    ----------
    rotation : (3, 3) float
        ``R``, a rotation matrix.
    origin : (3,) float
        ``t``, mm.
    """

    rotation: np.ndarray
    origin: np.ndarray

    @classmethod
    def of_job(cls, job) -> "Frame":
        """The placement of :meth:`orient_opt.job.Job.setup_transform`."""
        R, t = job.setup_transform()
        return cls(rotation=R, origin=t)

    def points_to_table(self, points: np.ndarray) -> np.ndarray:
        """``(..., 3)`` part-frame points in the table frame."""
        return points @ self.rotation.T + self.origin

    def vectors_to_table(self, vectors: np.ndarray) -> np.ndarray:
        """``(..., 3)`` part-frame directions in the table frame."""
        return vectors @ self.rotation.T

    def points_to_part(self, points: np.ndarray) -> np.ndarray:
        """``(..., 3)`` table-frame points in the part frame."""
        return (points - self.origin) @ self.rotation

    def vectors_to_part(self, vectors: np.ndarray) -> np.ndarray:
        """``(..., 3)`` table-frame directions in the part frame."""
        return vectors @ self.rotation

    def place(self, mesh):
        """A copy of ``mesh`` (``trimesh.Trimesh`` or ``TriangleMesh``, part frame) placed
        on the table."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.origin
        if hasattr(mesh, "transformed"):         # TriangleMesh: a new mesh
            # without the given vertex normals, as trimesh's copy() leaves them behind
            bare = replace(mesh, vertex_normals=None)
            placed = bare.transformed(T)
            return placed.copy() if placed is bare else placed
        m = mesh.copy()
        m.apply_transform(T)
        return m
