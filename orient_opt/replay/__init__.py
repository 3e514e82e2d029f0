"""Independent end-to-end safety check: replay a written program against the part.

:func:`replay_program` reads a G-code program that orient_opt wrote (any dialect),
runs the machine's forward kinematics along every move (a kinematic chain of 4x4
transforms, :mod:`.chain`), and sweeps the full tool assembly -- cutter, shank,
holder, spindle nose, built from the job's ``[tool]`` table (:mod:`.tool`) -- through
every move against the part and fixture meshes with python-fcl (:mod:`.sweep`).

It shares no code with the planner's kinematics or collision stage: it reads the
program text (:mod:`.gcode`), not the plan, and from the job only its description
(tool table, machine parameters, setup placement, collision tolerances) and the
part's mesh, loaded the same way the planner loads it.  A disagreement between its
counts and the planner's is a bug in one of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Replay", "ReplayReport", "replay_program", "replay_plan", "load_meshes"]


@dataclass(frozen=True)
class ReplayReport:
    """What the replay found.

    Attributes
    ----------
    pose_collisions : int
        Feed-move end points (the plan's poses) in collision.
    point_collisions : int
        Program points (every move's end) in collision.
    feed_move_collisions, rapid_move_collisions : int
        Moves with a colliding sample strictly between their end points.
    points, samples : int
        Program points checked; poses checked in all (points and move samples).
    unchecked_moves : int
        Moves not swept because an axis was still unknown (the safe start).
    by_solid : dict
        Colliding samples per solid (``cutter`` = gouge).
    first : tuple of dict
        The first colliding samples: ``line``, ``at`` (``point`` / ``move``), ``solids``.
    colliding_points, colliding_moves : tuple of int
        Program lines of the colliding points, and of the blocks whose move collides.
    """

    pose_collisions: int
    point_collisions: int
    feed_move_collisions: int
    rapid_move_collisions: int
    points: int
    samples: int
    unchecked_moves: int
    by_solid: dict = field(default_factory=dict)
    first: tuple = ()
    colliding_points: tuple = ()
    colliding_moves: tuple = ()

    @property
    def clean(self) -> bool:
        """No collision at any program point or move sample."""
        return not (self.point_collisions or self.feed_move_collisions or self.rapid_move_collisions)

    def to_dict(self) -> dict:
        return {"clean": self.clean, "pose_collisions": self.pose_collisions,
                "point_collisions": self.point_collisions,
                "feed_move_collisions": self.feed_move_collisions,
                "rapid_move_collisions": self.rapid_move_collisions, "points": self.points,
                "samples": self.samples, "unchecked_moves": self.unchecked_moves,
                "by_solid": dict(self.by_solid), "first": list(self.first)}


def load_meshes(job):
    """``(part, fixtures, tessellated)``: the job's part mesh (``collision.part_mesh``,
    else its surface tessellated within ``collision.mesh_tol``) and fixture meshes,
    also when the job turns collision checking off."""
    # the planner's mesh loader: the one piece the replay shares with its collision stage
    from ..planner.collide import load_mesh
    c = job.spec.collision
    if c.part_mesh is not None:
        p = job.resolve(c.part_mesh)
        part, tessellated = load_mesh(p, c.mesh_tol), p.suffix.lower() in (".step", ".stp")
    else:
        surface = job.build_surface()[0]
        part, tessellated = surface.to_mesh(c.mesh_tol), True
    fixtures = [load_mesh(job.resolve(f), c.mesh_tol) for f in c.fixtures]
    return part, fixtures, tessellated


def _machine(job):
    """The machine's parameters (preset + overrides, read by the preset loader; none of
    its kinematics is used).  The kinematic tool length is the tool table's gauge length
    unless the overrides set one, as for the planner."""
    from .sweep import Machine
    m = job.build_machine(None)
    tl = float(m.tool_length)
    if not ({"tool_length", "tool_length_mm"} & set(job.spec.machine.overrides)):
        tl = float(dict(job.spec.tool)["gauge_length"])
    return Machine(family=m.family, offsets=np.asarray(m.offsets, float), tool_length=tl,
                   sense=np.asarray(m.rotary_sense, float), axis_names=tuple(m.axis_names))


class Replay:
    """The replay's model of one job: its tool solids, meshes, machine and setup.

    Parameters
    ----------
    job : Job
        The job the programs were planned for (:func:`orient_opt.load_job`).
    meshes : tuple, optional
        ``load_meshes(job)``, when already loaded.
    """

    def __init__(self, job, meshes=None):
        from scipy.spatial.transform import Rotation

        from .sweep import Checker, fcl_mesh
        from .tool import tool_solids

        c = job.spec.collision
        part, fixtures, tessellated = meshes if meshes is not None else load_meshes(job)
        allowance = c.gouge_tol + (c.mesh_tol if tessellated else 0.0)
        self.solids = tool_solids(dict(job.spec.tool), gouge_allowance=allowance, clearance=c.clearance,
                                  base_dir=job.base_dir)
        fmeshes = [fcl_mesh(part, "part")] + [fcl_mesh(f, f"fixture {i}") for i, f in enumerate(fixtures)]
        self.checker = Checker(self.solids, fmeshes, c.clearance)
        self.machine = _machine(job)
        # Q_table = Rz Ry Rx Q_part + origin: rotations about the fixed x, y, z axes in turn
        self._R = Rotation.from_euler("xyz", job.spec.setup.rotation_deg, degrees=True).as_matrix()
        self._t = np.asarray(job.spec.setup.origin, float)

    def to_part(self, tips, axes):
        """Workpiece (table) tips and axes ``(N, 3)`` in the part frame."""
        return (np.asarray(tips) - self._t) @ self._R, np.asarray(axes) @ self._R

    def program(self, text: str, dialect: str, *, step: float = 0.25, min_samples: int = 4) -> ReplayReport:
        """Replay a program; see :func:`replay_program`."""
        from .gcode import read_motion
        from .sweep import run

        blocks = read_motion(text, dialect, self.machine.axis_names)
        reach = max(s.z1 for s in self.solids)
        sw = run(blocks, self.machine, self.checker, self.to_part, step=step, min_samples=min_samples,
                 reach=reach)
        return ReplayReport(pose_collisions=sw.pose_collisions, point_collisions=sw.point_collisions,
                            feed_move_collisions=sw.feed_move_collisions,
                            rapid_move_collisions=sw.rapid_move_collisions, points=sw.points,
                            samples=sw.samples, unchecked_moves=sw.unchecked_moves,
                            by_solid=sw.by_solid, first=tuple(sw.first), colliding_points=tuple(sw.point_lines),
                            colliding_moves=tuple(sw.move_lines))

    def distances(self, joints) -> dict:
        """Solid name -> FCL distance ``(N,)`` of its checked body (the cutter shrunk by
        the gouge allowance) to the part and fixtures, at joints ``(N, 5)`` (radians)."""
        from .sweep import axis_rotations
        tips, axes = self.to_part(*self.machine.forward(np.atleast_2d(joints)))
        d = self.checker.distances(tips, axes, axis_rotations(axes))
        out = {}
        for k, s in enumerate(self.solids):
            out[s.name] = np.minimum(out[s.name], d[:, k]) if s.name in out else d[:, k]
        return out


def replay_program(text: str, dialect: str, job, *, step: float = 0.25, min_samples: int = 4,
                   meshes=None) -> ReplayReport:
    """Replay a program of ``job`` and count its collisions.

    Parameters
    ----------
    text : str
        The program as written.
    dialect : str
        Its dialect (``orient-opt dialects``).
    job : Job
        The job it was planned for (:func:`orient_opt.load_job`).
    step : float
        Largest travel of any tool point between two checked samples of a move, mm.
    min_samples : int
        Fewest samples per move (its end points included).
    meshes : tuple, optional
        ``load_meshes(job)``, when already loaded.
    """
    return Replay(job, meshes).program(text, dialect, step=step, min_samples=min_samples)


def replay_plan(plan, job, dialect: str | None = None, *, replay: Replay | None = None, **kw) -> ReplayReport:
    """Render ``plan`` in ``dialect`` (its own by default; infeasible plans too) and
    replay the text (with ``replay``, a :class:`Replay` of ``job``, when given)."""
    name = dialect or plan.dialect
    text, _ = plan.program(name, allow_infeasible=True)
    if replay is not None:
        return replay.program(text, name, **kw)
    return replay_program(text, name, job, **kw)
