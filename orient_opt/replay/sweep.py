"""Sweep the tool solids through a program's moves against the part and fixtures.

Every move is sampled densely enough that no point of the tool (tip to the top of the
highest solid) travels more than ``step`` between samples, and at least
``min_samples`` times; every sample of every move, and every program point, is
checked for every solid with ``python-fcl`` directly -- no broad phase of our own,
no pose skipped:

* the cutter, shrunk by the gouge allowance, must not touch the part (it touches
  the nominal cutter at the contact point by design);
* shank, holder and spindle must keep ``clearance``: a solid whose grown bound
  (:class:`~orient_opt.replay.tool.Solid` ``outer``) touches nothing is clear;
  otherwise one that touches the part is in collision, and the rest are decided
  by ``fcl.distance`` against ``clearance``;
* on a watertight mesh a solid touching nothing lies wholly inside it or wholly
  outside (it is connected): one point inside it is tested by its winding number
  (:mod:`.inside`).

Interpolation between program points is the controller's: joint moves (joint
programs, machine-Z moves) linear in the joints; tool-centre-point moves linear in the
tip, and linear in the rotary joints (angle dialects) or along the great circle
between the tool vectors (vector dialects).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import chain
from .gcode import Block


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh in the part frame, as FCL sees it."""

    obj: object
    trimesh: object
    watertight: bool
    name: str


def fcl_mesh(mesh, name: str) -> Mesh:
    import fcl
    v = np.asarray(mesh.vertices, float)
    f = np.asarray(mesh.faces, np.int32)
    bvh = fcl.BVHModel()
    bvh.beginModel(len(v), len(f))
    bvh.addSubModel(v, f)
    bvh.endModel()
    return Mesh(fcl.CollisionObject(bvh, fcl.Transform()), mesh, bool(mesh.is_watertight), name)


@dataclass(frozen=True, eq=False)
class Machine:
    """What the replay needs of the machine: its family's chain and parameters."""

    family: str
    offsets: np.ndarray
    tool_length: float
    sense: np.ndarray
    axis_names: tuple

    def forward(self, joints):
        return chain.forward(self.family, joints, self.offsets, self.tool_length, self.sense)

    def linear_joints(self, rotary, tip):
        return chain.linear_joints(self.family, rotary, tip, self.offsets, self.tool_length, self.sense)

    def axis(self, rotary):
        r = np.atleast_2d(rotary)
        return self.forward(np.column_stack([np.zeros((len(r), 3)), r]))[1]

    def rotary_for_axis(self, axis, start):
        return chain.rotary_for_axis(self.family, axis, start, self.sense)


@dataclass
class Sweep:
    """Counts of one replay (see :class:`orient_opt.replay.ReplayReport`)."""

    points: int = 0
    samples: int = 0
    pose_collisions: int = 0
    point_collisions: int = 0
    feed_move_collisions: int = 0
    rapid_move_collisions: int = 0
    unchecked_moves: int = 0
    by_solid: dict = field(default_factory=dict)
    first: list = field(default_factory=list)
    point_lines: list = field(default_factory=list)
    move_lines: list = field(default_factory=list)


def axis_rotations(axes: np.ndarray) -> np.ndarray:
    """Rotations ``(N, 3, 3)`` taking +Z to each unit axis ``(N, 3)`` (any such rotation
    will do: the solids are round): Rodrigues about ``z x a``; an axis below the XY plane
    is first turned a half turn about X (``F = diag(1, -1, -1)``, ``R = F R_b`` with
    ``b = F a``), since Rodrigues' ``1 / (1 + a_z)`` loses all precision near -Z."""
    a = np.atleast_2d(np.asarray(axes, float))
    flip = a[:, 2] < 0
    F = np.array([1.0, -1.0, -1.0])
    b = np.where(flip[:, None], a * F, a)                             # b_z >= 0
    v = np.column_stack([-b[:, 1], b[:, 0], np.zeros(len(b))])       # z x b
    K = np.zeros((len(b), 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -v[:, 2], v[:, 1]
    K[:, 1, 0], K[:, 1, 2] = v[:, 2], -v[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -v[:, 1], v[:, 0]
    R = np.eye(3)[None] + K + (K @ K) / (1.0 + b[:, 2])[:, None, None]
    R[flip] = F[None, :, None] * R[flip]                              # F @ R_b
    return R


class Checker:
    """Checks tool poses (part frame) against the meshes; see the module docstring."""

    def __init__(self, solids, meshes, clearance: float):
        import fcl
        self.solids = solids
        self.meshes = meshes
        self.clearance = float(clearance)
        self._objs = [[fcl.CollisionObject(p.geometry, fcl.Transform()) for p in s.pieces] for s in solids]
        self._outer = [[fcl.CollisionObject(p.geometry, fcl.Transform()) for p in s.outer] for s in solids]
        self._creq = fcl.CollisionRequest()
        self._dreq = fcl.DistanceRequest()
        self._fcl = fcl
        self._containment = {}

    def _touches(self, objs, pieces, R, tip, axis) -> bool:
        fcl = self._fcl
        for o, p in zip(objs, pieces):
            o.setTransform(fcl.Transform(R, tip + p.z * axis))
            for m in self.meshes:
                if fcl.collide(o, m.obj, self._creq, fcl.CollisionResult()):
                    return True
        return False

    def _closer_than(self, objs, pieces, limit) -> bool:
        fcl = self._fcl
        for o in objs:        # transforms already set by _touches
            for m in self.meshes:
                d = fcl.distance(o, m.obj, self._dreq, fcl.DistanceResult())
                if d < limit:
                    return True
        return False

    def check(self, tip, axis, R) -> list[str]:
        """Names of the solids in collision at one pose (part frame; ``R`` takes +Z to ``axis``)."""
        return self.check_many(tip[None], axis[None], R[None])[0]

    def check_many(self, tips, axes, Rs) -> list[list[str]]:
        """:meth:`check` of poses ``tips, axes (N, 3)``, ``Rs (N, 3, 3)``.

        A solid that touches no triangle lies wholly inside or wholly outside each
        closed mesh (it is connected), so one of its axis points decides; those points
        are tested together, once every pose's FCL checks are done.
        """
        out = [[] for _ in range(len(tips))]
        free = []                        # (pose, solid) touching nothing
        for j in range(len(tips)):
            tip, axis, R = tips[j], axes[j], Rs[j]
            for k, (s, objs, outer) in enumerate(zip(self.solids, self._objs, self._outer)):
                if s.rule == "gouge":
                    hit = self._touches(objs, s.pieces, R, tip, axis)
                elif not self._touches(outer, s.outer, R, tip, axis):
                    hit = False
                else:
                    hit = (self._touches(objs, s.pieces, R, tip, axis)
                           or self._closer_than(objs, s.pieces, self.clearance))
                if hit:
                    out[j].append(k)
                else:
                    free.append((j, k))
        closed = [m for m in self.meshes if m.watertight]
        if free and closed:
            pj, pk = np.array(free).T
            inner = np.array([s.inner_point for s in self.solids])[pk]
            pts = tips[pj] + np.einsum("nij,nj->ni", Rs[pj], inner)
            inside = np.zeros(len(pts), bool)
            for m in closed:
                inside |= self._inside(m).contains(pts)
            for j, k in zip(pj[inside], pk[inside]):
                out[j].append(int(k))
        return [[self.solids[k].name for k in sorted(ks)] for ks in out]

    def distances(self, tips, axes, Rs) -> np.ndarray:
        """``(N, S)`` FCL distance of each solid's checked pieces (the cutter shrunk) to
        the nearest mesh at each pose; 0 where they touch (for diagnostics)."""
        fcl = self._fcl
        out = np.full((len(tips), len(self.solids)), np.inf)
        for j in range(len(tips)):
            for k, (s, objs) in enumerate(zip(self.solids, self._objs)):
                for o, p in zip(objs, s.pieces):
                    o.setTransform(fcl.Transform(Rs[j], tips[j] + p.z * axes[j]))
                    for m in self.meshes:
                        d = fcl.distance(o, m.obj, self._dreq, fcl.DistanceResult())
                        out[j, k] = min(out[j, k], max(d, 0.0))
        return out

    def _inside(self, mesh):
        from .inside import Inside
        if mesh.name not in self._containment:
            self._containment[mesh.name] = Inside(mesh.trimesh)
        return self._containment[mesh.name]


def _targets(blocks, machine):
    """Joint targets ``(B, 5)`` (NaN where unknown), interpolation kinds and the vector
    blocks' tool vectors of ``blocks``, in order.  Rotaries of vector blocks: the
    solution nearest the previous pose (every 32nd solved in sequence, the others in
    one batch from the last of those)."""
    nb = len(blocks)
    q = np.full(5, np.nan)
    Q = np.full((nb, 5), np.nan)
    kinds = []
    vec_idx = [i for i, b in enumerate(blocks) if b.vector is not None]
    vec_rot = {}
    if vec_idx:
        # the rotary start for each vector block: the last rotaries commanded before it
        starts = {}
        last = np.zeros(2)
        for i, b in enumerate(blocks):
            if b.vector is None and b.space == "joint" and not np.any(np.isnan(b.values[3:])):
                last = np.radians(b.values[3:])
            starts[i] = last
        V = np.array([blocks[i].vector for i in vec_idx])
        key = np.arange(0, len(vec_idx), 32)
        prev = starts[vec_idx[0]]
        anchor = np.empty((len(key), 2))
        for k, j in enumerate(key):
            prev = machine.rotary_for_axis(V[j], prev)[0]
            anchor[k] = prev
        S = anchor[np.arange(len(vec_idx)) // 32]
        rot = machine.rotary_for_axis(V, S)
        vec_rot = {i: rot[k] for k, i in enumerate(vec_idx)}
    for i, b in enumerate(blocks):
        v = b.values
        q1 = q.copy()
        if b.space == "machine-z":
            q1[2] = v[2]
            kinds.append("joint")
        elif b.space == "joint":
            given = ~np.isnan(v)
            q1[given] = np.r_[v[:3], np.radians(v[3:])][given]
            kinds.append("joint")
        else:
            rot = vec_rot[i] if b.vector is not None else np.radians(v[3:])
            q1 = np.r_[machine.linear_joints(rot, v[:3])[0], rot]
            kinds.append("vector" if b.vector is not None else "angles")
        Q[i] = q = q1
    return Q, kinds


def _interpolate(kinds, q0, q1, t0, t1, a0, a1, s, machine):
    """Tips and axes (workpiece) at parameters ``s (M,)`` of moves ``q0 -> q1 (M, 5)``
    (end tips ``t0, t1``, end axes ``a0, a1``, ``(M, 3)``) of kind ``kinds (M,)``."""
    sc = s[:, None]
    joint = kinds == "joint"
    q = q0 + sc * (q1 - q0)
    tips = t0 + sc * (t1 - t0)
    axes = np.empty_like(tips)
    if np.any(joint):
        tips[joint], axes[joint] = machine.forward(q[joint])
    ang = kinds == "angles"
    if np.any(ang):
        axes[ang] = machine.axis(q[ang, 3:])
    vec = kinds == "vector"
    if np.any(vec):
        c = np.clip(np.sum(a0[vec] * a1[vec], axis=1), -1.0, 1.0)
        w = np.arccos(c)[:, None]
        sv = s[vec][:, None]
        small = w[:, 0] < 1e-9
        sw = np.where(small[:, None], 1.0, np.sin(w))
        v = np.where(small[:, None], a0[vec] * (1 - sv) + a1[vec] * sv,
                     (np.sin((1 - sv) * w) * a0[vec] + np.sin(sv * w) * a1[vec]) / sw)
        axes[vec] = v / np.linalg.norm(v, axis=1, keepdims=True)
    return tips, axes


def run(blocks: list[Block], machine: Machine, checker: Checker, to_part, *, step: float,
        min_samples: int, reach: float, first_max: int = 50) -> Sweep:
    """Replay ``blocks``; ``to_part(tips, axes)`` maps workpiece to part coordinates."""
    res = Sweep()
    nb = len(blocks)
    if nb == 0:
        return res
    Q, kinds = _targets(blocks, machine)
    kinds = np.array(kinds)
    done = ~np.any(np.isnan(Q), axis=1)                  # every axis known at the block's end
    tips = np.full((nb, 3), np.nan)
    axes = np.full((nb, 3), np.nan)
    tips[done], axes[done] = machine.forward(Q[done])
    for i in np.flatnonzero(done):
        if blocks[i].vector is not None:      # the program's own tool vector
            axes[i] = blocks[i].vector
    # moves with both ends known are swept
    mv = np.flatnonzero(done[1:] & done[:-1]) + 1
    res.unchecked_moves = nb - len(mv)
    rapid = np.array([b.rapid for b in blocks])
    if len(mv):
        q0, q1, t0, t1, a0, a1 = Q[mv - 1], Q[mv], tips[mv - 1], tips[mv], axes[mv - 1], axes[mv]
        k = kinds[mv]
        npil = 16
        s = np.tile(np.arange(npil + 1) / npil, len(mv))
        rep = np.repeat(np.arange(len(mv)), npil + 1)
        pt, pa = _interpolate(k[rep], q0[rep], q1[rep], t0[rep], t1[rep], a0[rep], a1[rep], s, machine)
        pt, top = pt.reshape(len(mv), npil + 1, 3), (pt + reach * pa).reshape(len(mv), npil + 1, 3)
        travel = np.maximum(np.linalg.norm(np.diff(pt, axis=1), axis=2).sum(1),
                            np.linalg.norm(np.diff(top, axis=1), axis=2).sum(1))
        n = np.maximum(min_samples, np.ceil(travel / step).astype(int))
        rep = np.repeat(np.arange(len(mv)), n - 1)
        s = np.concatenate([np.arange(1, m) / m for m in n]) if len(rep) else np.zeros(0)
        st, sa = _interpolate(k[rep], q0[rep], q1[rep], t0[rep], t1[rep], a0[rep], a1[rep], s, machine)
        st, sa = to_part(st, sa)
        Rs = axis_rotations(sa)
        hit_move = np.zeros(len(mv), bool)
        for j, hits in enumerate(checker.check_many(st, sa, Rs)):
            if hits:
                hit_move[rep[j]] = True
                _record(res, hits, blocks[mv[rep[j]]].line, "move", first_max)
        res.samples += len(rep)
        res.move_lines = [blocks[i].line for i in mv[hit_move]]
        res.rapid_move_collisions = int(np.count_nonzero(hit_move & rapid[mv]))
        res.feed_move_collisions = int(np.count_nonzero(hit_move & ~rapid[mv]))
    pts = np.flatnonzero(done)
    pt, pa = to_part(tips[pts], axes[pts])
    Rs = axis_rotations(pa)
    for i, hits in zip(pts, checker.check_many(pt, pa, Rs)):
        if hits:
            _record(res, hits, blocks[i].line, "point", first_max)
            res.point_lines.append(blocks[i].line)
            res.point_collisions += 1
            res.pose_collisions += int(not blocks[i].rapid)
    res.points = len(pts)
    res.samples += len(pts)
    res.first.sort(key=lambda h: h["line"])
    return res


def _record(res, hits, line, what, first_max):
    for h in hits:
        res.by_solid[h] = res.by_solid.get(h, 0) + 1
    if len(res.first) < first_max:
        res.first.append({"line": line, "at": what, "solids": sorted(set(hits))})
