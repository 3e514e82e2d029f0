"""Tool-assembly vs part collision checking with python-fcl (DESIGN.md §7).

:class:`CollisionChecker` is built once per job: one ``fcl.BVHModel`` (OBBRSS) for the
part and fixtures, one FCL object per convex checked piece of the tool
(:mod:`.bodies`), and a conservative distance/side grid of the part (:mod:`.field`).
Per pose only the piece transforms change.

Algorithm of :meth:`CollisionChecker.check` for a batch of poses:

1. Vectorised broad phase (numpy): the covering spheres of every piece are placed
   along each tool axis; a piece whose every sphere has ``lower_bound > rho`` is
   provably clear of the surface and skips FCL; its side (outside / inside the
   material) is read from the grid.
2. Exact sphere tests (``prefilter="spheres"``, numba, :mod:`._spheres`): for the
   pieces left, outer spheres that no triangle reaches prove a piece clear and
   inner spheres that hold a triangle point prove a contact, all poses in one
   compiled call on an AABB tree of the part.
3. Narrow phase: ``fcl.collide`` (one contact, no contact data) for the remaining
   (pose, piece) pairs only -- those near the surface that the spheres leave open.
4. Containment (FCL sees surfaces only): a component none of whose pieces touches
   the surface is wholly outside or wholly inside (its pieces form one connected
   body), and so is a run of adjacent such components (the components are stacked
   along the axis and joined).  A side known for one piece of the run from step 1
   holds for the run; a run with no known side is probed at the axis point of its
   covering sphere farthest from the surface: grid side, else ray parity (on the
   sphere tree, ``Trimesh.contains`` without it).  A contained component is in collision.  Containment needs
   a watertight part (fixtures too); for an open surface it is off (``solid=False``).
5. For colliding pairs (``contacts=True``): ``fcl.collide`` again with contact data;
   the deepest contact gives the contact point and the penetration estimate.
6. ``distances=True``: ``fcl.distance`` of each piece not in collision, visiting the
   pieces of a component in order of their grid lower bound and skipping any whose
   bound already exceeds the best exact distance (exact minimum, fewer calls);
   ``distances="min"`` applies the same rule across shank, holder and spindle, so
   only the per-pose minimum clearance is exact (others NaN).

Steps 1 and 2 decide only what they prove, so ``in_collision`` and ``contained`` equal
those of ``prefilter="none"`` (FCL for every pair).  Throughput and the peers are in
``benchmarks/bench_collision.py``.

Semantics of the numbers (see :mod:`.bodies` for the offsets):

``in_collision[n, k]``
    the *checked* body of component ``k`` (cutter shrunk by ``gouge_tol``; shank,
    holder, spindle inflated by ``clearance``) touches the part or lies inside it.
``penetration[n, k]``
    depth of the part inside the checked body (the clearance deficit for shank /
    holder / spindle, the gouge beyond ``gouge_tol`` for the cutter), from FCL's
    contact ``penetration_depth``; for a contained body, the distance from its axis
    point to the surface (a lower bound of its depth).  0 where clean.
``clearance[n, k]``
    ``distance(checked body, part) + offset`` where ``offset = +clearance`` or
    ``-gouge_tol``: the distance of the nominal body for an approach along the
    radius or the axis (exact for a plane under a cylinder), a lower bound near
    edges.  Negative when in collision: ``offset - penetration``.  NaN unless
    ``distances=True``.  For the cutter it is ~0 at a proper contact and
    ``-gouge depth`` when gouging.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_float_array, positive
from ..errors import CollisionSetupError, MeshError, ShapeError, ToolAxisError
from .bodies import Piece, component_pieces, tool_components
from .field import DistanceField, build_field

__all__ = ["CollisionChecker", "CollisionReport", "MotionReport", "axis_quaternions",
           "axis_rotations"]


def axis_rotations(axes: np.ndarray) -> np.ndarray:
    """Minimal rotations taking +Z to each unit axis; ``(N, 3)`` -> ``(N, 3, 3)``.

    Rodrigues' formula for the rotation about ``z x a`` (``a = -z`` maps to a half
    turn about X).
    """
    ax, ay, az = axes[:, 0], axes[:, 1], axes[:, 2]
    den = 1.0 + az
    safe = den > 1e-12
    inv = np.where(safe, 1.0 / np.where(safe, den, 1.0), 0.0)
    R = np.empty((len(axes), 3, 3))
    R[:, 0, 0] = 1 - ax * ax * inv
    R[:, 0, 1] = -ax * ay * inv
    R[:, 0, 2] = ax
    R[:, 1, 0] = -ax * ay * inv
    R[:, 1, 1] = 1 - ay * ay * inv
    R[:, 1, 2] = ay
    R[:, 2, 0] = -ax
    R[:, 2, 1] = -ay
    R[:, 2, 2] = az
    R[~safe] = np.diag([1.0, -1.0, -1.0])
    return R


def axis_quaternions(axes: np.ndarray) -> np.ndarray:
    """Quaternions ``(w, x, y, z)`` of :func:`axis_rotations`; ``(N, 3)`` -> ``(N, 4)``."""
    q = np.stack([1.0 + axes[:, 2], -axes[:, 1], axes[:, 0], np.zeros(len(axes))], axis=1)
    n = np.linalg.norm(q, axis=1)
    bad = n < 1e-9
    q[bad] = [0.0, 1.0, 0.0, 0.0]
    n[bad] = 1.0
    return q / n[:, None]


@dataclass(frozen=True, eq=False)
class CollisionReport:
    """Per pose, per component collision results of :meth:`CollisionChecker.check`.

    Attributes
    ----------
    components : tuple of str
        Column names (``"cutter"``, ``"shank"``, ``"holder"``, ``"spindle"``...).
    in_collision : (N, K) bool
    contained : (N, K) bool
        In collision because the body lies wholly inside the part.
    penetration : (N, K) float
        Depth of the part inside the checked body (mm); 0 where clean, NaN where
        colliding but ``contacts=False``.
    contact_points : (N, K, 3) float
        Deepest contact point (workpiece frame); NaN where none or not computed.
    clearance : (N, K) float
        Signed clearance of the nominal body (mm); NaN unless ``distances=True``.
    checked : (K,) bool
        Which components were checked.
    fcl_calls : int
        Narrow-phase ``fcl.collide`` calls made (statistics).
    pruned : int
        (pose, piece) pairs decided without FCL (grid bound or exact sphere tests).
    """

    components: tuple
    in_collision: np.ndarray
    contained: np.ndarray
    penetration: np.ndarray
    contact_points: np.ndarray
    clearance: np.ndarray
    checked: np.ndarray
    fcl_calls: int = 0
    pruned: int = 0

    @classmethod
    def concatenate(cls, parts) -> "CollisionReport":
        """One report of the consecutive pose ranges ``parts`` (a sequence of reports of
        the same components), statistics summed."""
        parts = list(parts)
        if len(parts) == 1:
            return parts[0]
        return cls(components=parts[0].components,
                   in_collision=np.concatenate([r.in_collision for r in parts]),
                   contained=np.concatenate([r.contained for r in parts]),
                   penetration=np.concatenate([r.penetration for r in parts]),
                   contact_points=np.concatenate([r.contact_points for r in parts]),
                   clearance=np.concatenate([r.clearance for r in parts]),
                   checked=parts[0].checked, fcl_calls=sum(r.fcl_calls for r in parts),
                   pruned=sum(r.pruned for r in parts))

    @property
    def pose_in_collision(self) -> np.ndarray:
        """``(N,)`` bool: any component in collision."""
        return self.in_collision.any(axis=1)

    @property
    def colliding_poses(self) -> np.ndarray:
        """Indices of the poses in collision."""
        return np.flatnonzero(self.pose_in_collision)

    def counts(self) -> dict:
        """``{component: number of poses in collision}``."""
        return {c: int(self.in_collision[:, k].sum()) for k, c in enumerate(self.components)}

    def min_clearance(self, exclude=("cutter",)) -> np.ndarray:
        """``(N,)`` minimum clearance over the components not in ``exclude`` (NaN-aware)."""
        keep = [k for k, c in enumerate(self.components) if c not in exclude]
        if not keep:
            return np.full(len(self.in_collision), np.nan)
        sub = self.clearance[:, keep]
        out = np.full(len(sub), np.nan)
        ok = ~np.all(np.isnan(sub), axis=1)
        out[ok] = np.nanmin(sub[ok], axis=1)
        return out

    def worst(self, k: int = 3) -> np.ndarray:
        """Indices of the ``k`` worst poses: colliding ones first by deepest
        penetration, then the rest by smallest non-cutter clearance (NaN last)."""
        pen = np.nan_to_num(self.penetration, nan=np.inf).max(axis=1, initial=0.0)
        col = self.pose_in_collision
        clr = self.min_clearance()
        clr = np.where(np.isnan(clr), np.inf, clr)
        order = np.lexsort((clr, -np.where(col, pen, 0.0), ~col))
        return order[:k]

    def column(self, name: str) -> int:
        """Index of component ``name``."""
        try:
            return self.components.index(name)
        except ValueError:
            raise KeyError(f"component {name!r} not in {self.components}") from None


@dataclass(frozen=True, eq=False)
class MotionReport:
    """Collisions of the interpolated joint motion between consecutive poses.

    Attributes
    ----------
    components : tuple of str
    move_in_collision : (N-1, K) bool
        Move ``i`` (pose ``i`` -> ``i+1``) collides at some interior sample.
    first_t : (N-1,) float
        Smallest colliding interpolation parameter in ``(0, 1)``; NaN if clean.
    samples : int
        Interior samples per move plus one (``t = j / samples``, ``j = 1..samples-1``).
    penetration : (N-1, K) float
        Worst penetration over the samples of each move.
    """

    components: tuple
    move_in_collision: np.ndarray
    first_t: np.ndarray
    samples: int
    penetration: np.ndarray

    @property
    def colliding_moves(self) -> np.ndarray:
        """Indices ``i`` of the moves ``i -> i+1`` in collision."""
        return np.flatnonzero(self.move_in_collision.any(axis=1))

    def counts(self) -> dict:
        """``{component: number of moves in collision}``."""
        return {c: int(self.move_in_collision[:, k].sum()) for k, c in enumerate(self.components)}


class _QuatRows:
    """``quats[n]`` as a list, converted on first use (most poses never reach FCL)."""

    __slots__ = ("_q", "_rows")

    def __init__(self, quats: np.ndarray):
        self._q = quats
        self._rows: dict = {}

    def __getitem__(self, n: int) -> list:
        row = self._rows.get(n)
        if row is None:
            row = self._rows[n] = self._q[n].tolist()
        return row


def _as_mesh(name: str, mesh):
    from .mesh import is_mesh

    if not is_mesh(mesh):
        raise MeshError(f"{name} must be a trimesh.Trimesh or an orient_opt TriangleMesh; "
                        f"received {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise MeshError(f"{name} has no triangles; expected a non-empty mesh")
    return mesh


class CollisionChecker:
    """Tool assembly vs part (and fixtures) collision checker, built once per job.

    Parameters
    ----------
    part_mesh : trimesh.Trimesh or TriangleMesh
        Part surface in workpiece coordinates.  Watertight -> containment is tested.
    tool : orient_opt.tools.ToolAssembly or sequence of Component
        Tool components in the tool frame (tip at the origin, +Z toward the spindle).
    fixtures : sequence of trimesh.Trimesh or TriangleMesh
        Fixture / stock meshes, checked like the part (merged into one BVH).
    clearance : float
        Minimum distance shank, holder and spindle must keep (mm, >= 0).
    gouge_tol : float
        Allowed penetration of the part into the cutter (mm, >= 0).
    n_sides : int
        Polygon sides for cones and bull noses (circumscribed).
    field_nodes : int
        Node budget of the pruning grid; 0 disables the grid (every pair goes to
        FCL, containment by ray parity).
    solid : bool, optional
        Force containment tests on / off (default: all meshes watertight).
    block : int
        Poses per internal batch of :meth:`check` (bounds the broad-phase memory to
        about ``block * spheres * 100`` bytes).
    prefilter : {"spheres", "grid", "none"}
        What decides (pose, piece) pairs before FCL: ``"spheres"`` the grid bound, then
        exact sphere tests on an AABB tree of the part (needs numba; without it the
        same as ``"grid"``); ``"grid"`` the grid bound only; ``"none"`` nothing (every
        pair goes to FCL; the grid still classifies sides for containment) -- the
        exact reference the others must equal.

    Notes
    -----
    Containment uses ray parity on the merged mesh, so the part and fixtures must not
    overlap each other when ``solid`` is on.
    """

    def __init__(self, part_mesh, tool, fixtures=(), *, clearance: float = 1.0,
                 gouge_tol: float = 0.01, n_sides: int = 16, field_nodes: int = 300_000,
                 solid: bool | None = None, block: int = 8192, prefilter: str = "spheres"):
        import fcl

        if prefilter not in ("spheres", "grid", "none"):
            raise CollisionSetupError(f"prefilter must be 'spheres', 'grid' or 'none'; "
                                      f"received {prefilter!r}")
        self.prefilter = prefilter
        part = _as_mesh("part_mesh", part_mesh)
        fx = [_as_mesh(f"fixtures[{i}]", m) for i, m in enumerate(fixtures)]
        self.clearance = positive("clearance", clearance, allow_zero=True)
        self.gouge_tol = positive("gouge_tol", gouge_tol, allow_zero=True)
        meshes = [part, *fx]
        if fx:
            import trimesh
            from .mesh import as_trimesh
            self.mesh = trimesh.util.concatenate([as_trimesh(m) for m in meshes])
        else:
            self.mesh = part
        self.solid = all(m.is_watertight for m in meshes) if solid is None else bool(solid)

        self.tool_components = tool_components(tool)
        self._n_sides = int(n_sides)
        self.block = int(block)
        if self.block < 1:
            raise CollisionSetupError(f"block must be >= 1; received {block}")
        self.pieces: list[Piece] = component_pieces(self.tool_components, clearance=self.clearance,
                                                    gouge_tol=self.gouge_tol, n_sides=n_sides)
        names: list[str] = []
        for c in sorted(self.tool_components, key=lambda c: float(c.z0)):
            if c.name not in names:
                names.append(c.name)
        self.components = tuple(names)
        self._piece_comp = np.array([names.index(p.component) for p in self.pieces])
        cutter = [c for c in self.tool_components if c.name == "cutter"]
        self.ball_radius = (float(cutter[0].r0) if cutter and cutter[0].kind == "sphere-cylinder"
                            else 0.0)

        v = np.ascontiguousarray(self.mesh.vertices, dtype=np.float64)
        f = np.ascontiguousarray(self.mesh.faces, dtype=np.int64)
        bvh = fcl.BVHModel()
        bvh.beginModel(len(v), len(f))
        bvh.addSubModel(v, f)
        bvh.endModel()
        self._bvh = bvh
        self._part = fcl.CollisionObject(bvh, fcl.Transform())
        self._objs = [self._fcl_object(p) for p in self.pieces]
        # nominal bodies (no clearance inflation) for distance queries; the cutter
        # keeps its shrunk body and its distance is corrected by -gouge_tol (exact
        # for the inward offset of a convex body).
        nominal = component_pieces(self.tool_components, clearance=0.0,
                                   gouge_tol=self.gouge_tol, n_sides=n_sides)
        if [q.component for q in nominal] != [q.component for q in self.pieces]:
            raise CollisionSetupError("internal: nominal and checked pieces differ")  # pragma: no cover
        self._nominal_pieces = nominal
        self._nominal_objs = [self._fcl_object(q) for q in nominal]
        self._req = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)
        self._req_contact = fcl.CollisionRequest(num_max_contacts=8, enable_contact=True)
        self._dreq = fcl.DistanceRequest()

        # broad phase: covering spheres of every piece, grouped by piece
        self._cover_z = np.concatenate([p.cover_z for p in self.pieces])
        self._cover_r = np.concatenate([p.cover_r for p in self.pieces])
        counts = np.array([len(p.cover_z) for p in self.pieces])
        self._cover_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self._zc = np.array([p.z_center for p in self.pieces])
        self._offset = np.array([p.offset for p in self.pieces])
        self._rotating = np.array([p.kind != "sphere" for p in self.pieces])
        try:
            self.field: DistanceField | None = (
                build_field(self.mesh, max_nodes=int(field_nodes), solid=self.solid)
                if field_nodes else None)
        except Exception as exc:  # noqa: BLE001 - report as a setup error with the cause
            raise CollisionSetupError(f"cannot build the pruning grid of the part: {exc}") from exc
        self._tree = None
        if prefilter == "spheres":
            try:
                from . import _spheres
            except ImportError:
                _spheres = None
            if _spheres is not None:
                tris = np.ascontiguousarray(v[f])
                lo, hi, child, first, count, order = _spheres.build_tree(tris)
                self._tree = (lo, hi, child, first, count, np.ascontiguousarray(tris[order]))
                self._sph = _spheres
                self._sphere_tables()

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _fcl_object(p: Piece):
        import fcl

        if p.kind == "sphere":
            g = fcl.Sphere(p.radius)
        elif p.kind == "cylinder":
            g = fcl.Cylinder(p.radius, p.length)
        elif p.kind == "capsule":
            g = fcl.Capsule(p.radius, p.length)
        else:
            faces = np.hstack([np.full((len(p.faces), 1), 3), p.faces]).ravel().tolist()
            g = fcl.Convex(p.vertices, len(p.faces), faces)
        return fcl.CollisionObject(g, fcl.Transform())

    def _validate_poses(self, tips, axes):
        tips = as_float_array("tips", tips, shape=(None, 3))
        axes = as_float_array("axes", axes, shape=(None, 3))
        if len(tips) != len(axes):
            raise ShapeError(f"tips and axes must have the same length; received "
                             f"{len(tips)} and {len(axes)}")
        n = np.linalg.norm(axes, axis=1)
        if len(n) and np.any(np.abs(n - 1.0) > 1e-6):
            i = int(np.argmax(np.abs(n - 1.0)))
            raise ToolAxisError(f"axes must be unit vectors; received norm {n[i]:.6g} at index {i}")
        return tips, axes / np.where(n > 0, n, 1.0)[:, None]

    def _contains(self, points: np.ndarray) -> np.ndarray:
        """Exact side test (ray parity) for the points the grid cannot classify: on the
        sphere tree when there is one, ``trimesh`` for the points it leaves open."""
        if not len(points):
            return np.zeros(0, dtype=bool)
        if self._tree is None:
            return np.asarray(self.mesh.contains(points), dtype=bool)
        side = np.empty(len(points), dtype=np.int8)
        self._sph.inside(*self._tree, np.ascontiguousarray(points, dtype=np.float64), side)
        out = side == 1
        open_ = side < 0
        if open_.any():
            out[open_] = np.asarray(self.mesh.contains(points[open_]), dtype=bool)
        return out

    @staticmethod
    def _propagate_side(touch: np.ndarray, side: np.ndarray) -> None:
        """Copy known sides along runs of adjacent non-touching components (in place)."""
        K = side.shape[1]
        for _ in range(K):
            changed = False
            for k in range(1, K):
                for a, b in ((k - 1, k), (k, k - 1)):
                    m = ~touch[:, a] & ~touch[:, b] & (side[:, b] == 0) & (side[:, a] != 0)
                    if m.any():
                        side[m, b] = side[m, a]
                        changed = True
            if not changed:
                break

    def _sphere_tables(self) -> None:
        """Flat tables of the exact test spheres: axial position, inner radius (HIT
        proves a contact; -1: none), outer radius (CLEAR of all outer spheres proves the
        piece clear; -1: not an outer sphere) and piece; margins of 1e-9 relative plus
        1e-7 mm leave near-ties to FCL."""
        z, r_in, r_out, piece = [], [], [], []
        for k, pc in enumerate(self.pieces):
            oz, orr = (pc.outer_z, pc.outer_r) if len(pc.outer_z) else (pc.cover_z, pc.cover_r)
            if pc.kind == "sphere":  # the sphere itself: exact both ways
                z.append([pc.z_center])
                r_in.append([pc.radius * (1 - 1e-9) - 1e-7])
                r_out.append([pc.radius * (1 + 1e-9) + 1e-7])
                piece.append([k])
                continue
            z += [oz, pc.inner_z]
            r_out += [orr * (1 + 1e-9) + 1e-7, np.full(len(pc.inner_z), -1.0)]
            r_in += [np.full(len(oz), -1.0), pc.inner_r * (1 - 1e-9) - 1e-7]
            piece.append(np.full(len(oz) + len(pc.inner_z), k))
        self._sz = np.concatenate(z).astype(float)
        self._srin = np.concatenate(r_in).astype(float)
        self._srout = np.concatenate(r_out).astype(float)
        self._spiece = np.concatenate(piece).astype(np.int64)
        self._souter = self._srout > 0
        self._sinner = self._srin > 0
        self._n_outer = np.bincount(self._spiece[self._souter], minlength=len(self.pieces))
        # per piece, its outer and its inner spheres (CSR: pointers, indices in table order)
        tables = []
        for members in (self._souter, self._sinner):
            idx = np.flatnonzero(members)
            idx = idx[np.argsort(self._spiece[idx], kind="stable")]
            ptr = np.searchsorted(self._spiece[idx], np.arange(len(self.pieces) + 1))
            tables += [ptr.astype(np.int64), idx.astype(np.int64)]
        self._piece_spheres = tuple(tables)
        self._no_grid = (np.zeros(3), 1.0, np.zeros((1, 1, 1)), np.zeros((2, 3)))

    def _sphere_decide(self, tips, axes, need):
        """Exact sphere tests for the pairs ``need (N, P)``: ``(hit, clear)`` (N, P) bool.

        Per pair (:func:`._spheres.decide_pairs`): the outer spheres bottom to top until
        one is not clear; the inner spheres only of the pairs they leave open."""
        N, P = need.shape
        hit = np.zeros((N, P), dtype=bool)
        clear = np.zeros((N, P), dtype=bool)
        nn, pp = np.nonzero(need)
        if not len(nn):
            return hit, clear
        status = np.empty(len(nn), dtype=np.int8)
        f = self.field
        grid = (f.origin, float(f.h), f.lower, f.aabb) if f is not None else self._no_grid
        self._sph.decide_pairs(*self._tree, f is not None, *grid, np.ascontiguousarray(tips),
                               np.ascontiguousarray(axes), nn, pp, self._sz, self._srin,
                               self._srout, *self._piece_spheres, status)
        hit[nn, pp] = status == self._sph.HIT
        clear[nn, pp] = status == self._sph.CLEAR
        return hit, clear

    def _place(self, obj, p: int, q, t):
        if self._rotating[p]:
            obj.setQuatRotation(q)
        obj.setTranslation(t)

    # ------------------------------------------------------------------ check
    def check(self, tips, axes, distances: bool | str = False, *, contacts: bool = True,
              components=None, penetration: str = "contact",
              first_hit: bool = False) -> CollisionReport:
        """Check poses ``tips (N, 3)``, ``axes (N, 3)`` (unit, tip -> spindle).

        Parameters
        ----------
        tips, axes : (N, 3) float
            Tool tip and axis in workpiece coordinates.
        distances : bool or "min"
            ``True``: the signed clearance of every component (``fcl.distance``,
            the slowest query, large bodies most).  ``"min"``: only what the per-pose minimum over the
            non-cutter components needs (:meth:`CollisionReport.min_clearance` is
            exact; components that cannot be the minimum stay NaN) — use it for
            clearance along a path.
        contacts : bool
            Compute contact point and penetration for colliding pairs.
        components : sequence of str, optional
            Check only these components (others: False / NaN).
        penetration : {"contact", "bisect"}
            ``"contact"``: the deepest of FCL's contacts (up to 8; an estimate, poor
            against large triangles).  ``"bisect"``: the smallest extra inward offset
            of the checked body that clears it, by bisection (12 FCL calls per
            colliding pair; exact to ~size/4000 — e.g. the gouge depth of a flat end
            below a plane).
        first_hit : bool
            Stop testing a pose at its first colliding piece (pieces bottom to
            top): ``pose_in_collision`` is exact, but ``in_collision`` then marks
            only the first colliding component of each pose (containment of the
            others is not resolved).  Meant for candidate searches.

        Returns
        -------
        CollisionReport
        """
        import fcl

        if penetration not in ("contact", "bisect"):
            raise CollisionSetupError(f"penetration must be 'contact' or 'bisect'; received "
                                      f"{penetration!r}")

        tips, axes = self._validate_poses(tips, axes)
        if len(tips) > self.block:
            # bounded memory: the broad phase holds (block, spheres, 3) arrays
            return CollisionReport.concatenate(
                self.check(tips[i:i + self.block], axes[i:i + self.block], distances,
                           contacts=contacts, components=components,
                           penetration=penetration, first_hit=first_hit)
                for i in range(0, len(tips), self.block))
        N, P, K = len(tips), len(self.pieces), len(self.components)
        if components is None:
            checked = np.ones(K, dtype=bool)
        else:
            unknown = [c for c in components if c not in self.components]
            if unknown:
                raise CollisionSetupError(f"components {unknown} unknown; expected some of "
                                          f"{list(self.components)}")
            checked = np.array([c in components for c in self.components])
        piece_on = checked[self._piece_comp]

        hit = np.zeros((N, P), dtype=bool)          # touches the surface (FCL)
        inside = np.zeros((N, P), dtype=bool)       # clear of surface, inside material
        side_known_out = np.zeros((N, P), dtype=bool)
        piece_margin = np.full((N, P), -np.inf)     # grid lower bound - rho (min over spheres)
        fcl_calls = 0
        pruned = 0

        quats = axis_quaternions(axes)
        centres = tips[:, None, :] + axes[:, None, :] * self._zc[None, :, None]   # (N, P, 3)
        need = np.broadcast_to(piece_on, (N, P)).copy()
        lb_all = None
        if self.field is not None and N and self.prefilter != "none":
            pts = tips[:, None, :] + axes[:, None, :] * self._cover_z[None, :, None]
            lb_all = self.field.lower_bound(pts)
            margin = lb_all - self._cover_r[None, :]
            piece_margin = np.minimum.reduceat(margin, self._cover_start, axis=1)
            clear = (piece_margin > 0.0) & piece_on
            first = pts[:, self._cover_start, :]
            side = self.field.side(first) if self.solid else np.ones((N, P), dtype=np.int8)
            side_known_out = clear & (side == 1)
            inside = clear & (side == -1)
            need = piece_on & ~clear
            pruned = int(clear.sum())
            # pieces clear with unknown side: resolved below with the component test
        proven = np.zeros((N, P), dtype=bool)
        if self._tree is not None and N:
            # exact sphere tests: contacts proven by inner spheres, clearance by outer
            # ones; what they leave undecided goes to FCL
            s_hit, s_clear = self._sphere_decide(tips, axes, need)
            proven = s_hit
            need = need & ~s_hit & ~s_clear
            pruned += int(s_hit.sum() + s_clear.sum())
        collide = fcl.collide
        req = self._req
        objs = self._objs
        part = self._part
        qlist = _QuatRows(quats)
        rot = self._rotating.tolist()
        res = fcl.CollisionResult()  # reused: collide() returns this call's contact count
        if first_hit:
            # a pose is rejected at its first colliding piece (pose-major order, pieces
            # bottom to top); poses already rejected by the grid (a piece inside the
            # part) skip FCL; a proven contact rejects its pose unless an undecided piece
            # below it collides first
            done = inside.any(axis=1)
            first_proven = np.where(proven.any(axis=1), np.argmax(proven, axis=1), P)
            need = need & (np.arange(P)[None, :] < first_proven[:, None]) & ~done[:, None]
            nn, pp = np.nonzero(need)
            done = done.tolist()
            calls = 0
            for n, p, c in zip(nn.tolist(), pp.tolist(), centres[nn, pp]):
                if done[n]:
                    continue
                obj = objs[p]
                if rot[p]:
                    obj.setQuatRotation(qlist[n])
                obj.setTranslation(c)
                calls += 1
                if collide(obj, part, req, res):
                    hit[n, p] = True
                    done[n] = True
                    res.contacts.clear()
            fcl_calls += calls
            rest = ~hit.any(axis=1) & (first_proven < P) & ~inside.any(axis=1)
            hit[np.flatnonzero(rest), first_proven[rest]] = True
        else:
            hit |= proven
            nn, pp = np.nonzero(need)
            for n, p, c in zip(nn.tolist(), pp.tolist(), centres[nn, pp]):
                obj = objs[p]
                if rot[p]:
                    obj.setQuatRotation(qlist[n])
                obj.setTranslation(c)
                if collide(obj, part, req, res):
                    hit[n, p] = True
                    res.contacts.clear()
            fcl_calls += len(nn)

        # --- aggregate per component, containment
        pen = np.zeros((N, K))
        cpts = np.full((N, K, 3), np.nan)
        touch = np.zeros((N, K), dtype=bool)     # touches the surface, or unchecked (barrier)
        side = np.zeros((N, K), dtype=np.int8)   # +1 outside, -1 inside, 0 unknown
        rejected = hit.any(axis=1) if first_hit else np.zeros(N, dtype=bool)
        for k in range(K):
            cols = np.flatnonzero(self._piece_comp == k)
            # first_hit: the other components of a rejected pose were not tested;
            # treat them as barriers (no containment probe)
            touch[:, k] = hit[:, cols].any(axis=1) | (not checked[k]) | rejected
            side[:, k] = np.where(inside[:, cols].any(axis=1), -1,
                                  np.where(side_known_out[:, cols].any(axis=1), 1, 0))
        side[touch] = 0
        if self.solid and K:
            # Consecutive components are joined bodies (stacked along the axis), so a
            # run of adjacent components none of which touches the surface lies
            # wholly on one side: propagate any known side along the run, and probe
            # one point only for runs with no known side.
            sph_comp = np.repeat(self._piece_comp, [len(p.cover_z) for p in self.pieces])
            self._propagate_side(touch, side)
            for k in range(K):
                und = np.flatnonzero(~touch[:, k] & (side[:, k] == 0))
                if not len(und):
                    continue
                scol = np.flatnonzero(sph_comp == k)
                if lb_all is not None:
                    best = scol[np.argmax(lb_all[np.ix_(und, scol)], axis=1)]
                else:
                    best = np.full(len(und), scol[0])
                probe = tips[und] + axes[und] * self._cover_z[best][:, None]
                sd = self.field.side(probe) if self.field is not None else np.zeros(len(und), np.int8)
                unk = sd == 0
                if unk.any():
                    sd[unk] = np.where(self._contains(probe[unk]), -1, 1)
                side[und, k] = sd
                self._propagate_side(touch, side)
        contained = ~touch & (side == -1) & checked[None, :]
        in_col = np.zeros((N, K), dtype=bool)
        for k in range(K):
            cols = np.flatnonzero(self._piece_comp == k)
            in_col[:, k] = (hit[:, cols].any(axis=1) | contained[:, k]) & checked[k]

        # --- contacts and penetration for colliding pairs
        if contacts:
            for n, p in zip(*[a.tolist() for a in np.nonzero(hit)]):
                k = self._piece_comp[p]
                obj = objs[p]
                self._place(obj, p, qlist[n], centres[n, p])
                res = fcl.CollisionResult()
                collide(obj, part, self._req_contact, res)
                if res.contacts:
                    depths = [c.penetration_depth for c in res.contacts]
                    j = int(np.argmax(depths))
                    if depths[j] >= pen[n, k]:
                        pen[n, k] = depths[j]
                        cpts[n, k] = res.contacts[j].pos
            nc, kc = np.nonzero(contained)
            if len(nc):
                import trimesh

                from .mesh import as_trimesh
                probe = tips[nc] + axes[nc] * np.array(
                    [self.pieces[np.flatnonzero(self._piece_comp == k)[0]].cover_z[0] for k in kc]
                )[:, None]
                closest, dist, _ = trimesh.proximity.closest_point(as_trimesh(self.mesh), probe)
                pen[nc, kc] = np.maximum(pen[nc, kc], dist)
                cpts[nc, kc] = closest
            if penetration == "bisect":
                hk = np.zeros((N, K), dtype=bool)
                for k in range(K):
                    hk[:, k] = hit[:, self._piece_comp == k].any(axis=1)
                for n, k in zip(*[a.tolist() for a in np.nonzero(hk)]):
                    pen[n, k] = self._bisect_depth(k, tips[n], axes[n], qlist[n])
        else:
            pen[in_col] = np.nan

        # --- distances
        clearance = np.full((N, K), np.nan)
        if distances:
            clearance = self._distances(tips, axes, qlist, in_col, pen, piece_margin, checked,
                                        "min" if distances == "min" else "all")
        return CollisionReport(components=self.components, in_collision=in_col,
                               contained=contained, penetration=pen, contact_points=cpts,
                               clearance=clearance, checked=checked, fcl_calls=fcl_calls,
                               pruned=pruned)

    def _distances(self, tips, axes, qlist, in_col, pen, piece_margin, checked, mode):
        """Signed clearance of the nominal bodies (see the module docstring).

        Pieces of a group are visited in order of their grid lower bound (the margin
        of the checked body, <= the nominal distance since the nominal body lies
        inside the checked one; cutter: shrunk distance - t) and the visit stops when
        the bound reaches the best exact value of the group.  ``mode="all"``: one
        group per component (exact per component); ``mode="min"``: one group of all
        components but the cutter (exact per-pose minimum; components never visited
        stay NaN; the cutter is NaN unless it gouges).
        """
        import fcl

        N, K = in_col.shape
        out = np.full((N, K), np.nan)
        dist_fn, part, dreq = fcl.distance, self._part, self._dreq
        t = self.gouge_tol
        cutter_k = [k for k in range(K) if self.components[k] == "cutter"]
        if mode == "all":
            groups = [[k] for k in range(K) if checked[k]]
        else:
            groups = [[k for k in range(K) if checked[k] and k not in cutter_k]]
            for k in cutter_k:
                if checked[k]:
                    d = np.where(np.isfinite(pen[:, k]), pen[:, k], 0.0)
                    out[in_col[:, k], k] = -t - d[in_col[:, k]]
        for g in groups:
            cols = np.flatnonzero(np.isin(self._piece_comp, g))
            if not len(cols):
                continue
            comp_of = self._piece_comp[cols]
            cut = np.isin(comp_of, cutter_k)
            for n in range(N):
                best_g = np.inf
                best = {}
                order = np.argsort(piece_margin[n, cols])
                for j in order:
                    p, k = int(cols[j]), int(comp_of[j])
                    lb = piece_margin[n, p] - (t if cut[j] else 0.0)
                    if lb >= best_g:
                        break
                    depth = pen[n, k] if np.isfinite(pen[n, k]) else 0.0
                    if cut[j] and in_col[n, k]:
                        val = -t - depth
                    else:
                        obj = self._objs[p] if cut[j] else self._nominal_objs[p]
                        piece = self.pieces[p] if cut[j] else self._nominal_pieces[p]
                        self._place(obj, p, qlist[n], tips[n] + axes[n] * piece.z_center)
                        d = dist_fn(obj, part, dreq, fcl.DistanceResult())
                        if d < 0:  # FCL returns -1 for intersecting bodies
                            val = -t - depth if cut[j] else min(0.0, self.clearance - depth)
                        else:
                            val = d - (t if cut[j] else 0.0)
                    best[k] = min(best.get(k, np.inf), val)
                    best_g = min(best_g, val)
                for k, v in best.items():
                    out[n, k] = v
        return out

    def _bisect_depth(self, k: int, tip, axis, q, iters: int = 12) -> float:
        """Depth of the part in the checked body of component ``k`` at one pose.

        Bisection on ``delta``: the component's pieces rebuilt with clearance
        ``clearance - delta`` (cutter: ``gouge_tol + delta``); the depth is the
        smallest ``delta`` for which they no longer touch the surface.
        """
        import fcl

        name = self.components[k]
        comps = self.tool_components
        radius = max(max(float(c.r0), float(c.r1)) for c in comps if c.name == name)
        hi = radius + (self.clearance if name != "cutter" else 0.0) + 1e-6

        def hits(delta: float) -> bool:
            try:
                ps = component_pieces(comps, clearance=self.clearance - delta,
                                      gouge_tol=self.gouge_tol + delta, n_sides=self._n_sides,
                                      only=name)
            except CollisionSetupError:  # body vanished
                return False
            for p in ps:
                if p.component != name:
                    continue
                obj = self._fcl_object(p)
                if p.kind != "sphere":
                    obj.setQuatRotation(q)
                obj.setTranslation(tip + axis * p.z_center)
                if fcl.collide(obj, self._part, self._req, fcl.CollisionResult()):
                    return True
            return False

        if hits(hi):
            return hi
        lo = 0.0
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            if hits(mid):
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def ball_blocked(self, centres) -> np.ndarray:
        """Where the shrunk ball of a ball-end cutter, centred at ``centres (M, 3)``,
        touches the part or lies inside it; ``(M,)`` bool (all False without a ball).

        The ball is invariant under reorientation about its centre, so a blocked
        ball means no tool orientation can clear the pose (used by the avoidance
        search as an exact shortcut).
        """
        import fcl

        centres = as_float_array("centres", centres, shape=(None, 3))
        idx = [i for i, p in enumerate(self.pieces)
               if p.component == "cutter" and p.kind == "sphere"]
        out = np.zeros(len(centres), dtype=bool)
        if not idx or not len(centres):
            return out
        p = self.pieces[idx[0]]
        obj = self._objs[idx[0]]
        if self.field is not None and self.prefilter != "none":
            clear = self.field.lower_bound(centres) > p.radius
        else:
            clear = np.zeros(len(centres), dtype=bool)
        if self._tree is not None:
            rows = np.flatnonzero(~clear)
            k = int(np.flatnonzero(self._spiece == idx[0])[0])
            status = np.empty(len(rows), dtype=np.int8)
            self._sph.classify(*self._tree, np.ascontiguousarray(centres[rows]),
                               np.full(len(rows), self._srin[k]),
                               np.full(len(rows), self._srout[k]), status)
            out[rows[status == self._sph.HIT]] = True
            clear[rows[status != self._sph.UNDECIDED]] = True
        res = fcl.CollisionResult()
        for i in np.flatnonzero(~clear).tolist():
            obj.setTranslation(centres[i])
            if fcl.collide(obj, self._part, self._req, res):
                out[i] = True
                res.contacts.clear()
        if self.solid:
            free = np.flatnonzero(~out)
            sd = (self.field.side(centres[free]) if self.field is not None
                  else np.zeros(len(free), dtype=np.int8))
            unk = sd == 0
            if unk.any():
                sd[unk] = np.where(self._contains(centres[free][unk]), -1, 1)
            out[free[sd == -1]] = True
        return out

    # ------------------------------------------------------------------ motion
    def check_motion(self, machine, joints, samples: int = 8, *, components=None) -> MotionReport:
        """Check the linear joint interpolation between consecutive poses.

        The controller moves ``q(t) = (1 - t) q_i + t q_{i+1}``; the samples
        ``t = j / samples`` (``j = 1 .. samples-1``) of every move are mapped with
        ``machine.forward`` and checked with :meth:`check`.

        Parameters
        ----------
        machine : orient_opt.kinematics.Machine
            Anything with ``forward(joints (M, 5)) -> (tip (M, 3), axis (M, 3))``.
        joints : (N, 5) float
            X, Y, Z (mm), rotary1, rotary2 (rad).
        samples : int
            Sub-division of each move (>= 2).
        components : sequence of str, optional
            Components to check (e.g. leave out the cutter when the chord error is
            known to exceed ``gouge_tol``).

        Returns
        -------
        MotionReport
        """
        joints = as_float_array("joints", joints, shape=(None, 5))
        samples = int(samples)
        if samples < 2:
            raise CollisionSetupError(f"samples must be >= 2; received {samples}")
        M = len(joints) - 1
        K = len(self.components)
        if M < 1:
            return MotionReport(self.components, np.zeros((0, K), bool), np.zeros(0), samples,
                                np.zeros((0, K)))
        t = np.arange(1, samples) / samples                                   # (S,)
        q = joints[:-1, None, :] * (1 - t)[None, :, None] + joints[1:, None, :] * t[None, :, None]
        tip, axis = machine.forward(q.reshape(-1, 5))
        axis = np.asarray(axis, dtype=np.float64)
        axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
        rep = self.check(np.asarray(tip, dtype=np.float64), axis, components=components)
        col = rep.in_collision.reshape(M, samples - 1, K)
        pen = np.nan_to_num(rep.penetration, nan=0.0).reshape(M, samples - 1, K).max(axis=1)
        any_t = col.any(axis=2)
        first = np.where(any_t.any(axis=1), t[np.argmax(any_t, axis=1)], np.nan)
        return MotionReport(self.components, col.any(axis=1), first, samples, pen)

    # ------------------------------------------------------------------ misc
    def tips_for_axes(self, pivots, axes, pivot_z: float | None = None) -> np.ndarray:
        """Tips that keep ``pivots`` fixed on the axis at height ``pivot_z`` above the tip.

        For a ball end (default ``pivot_z = ball radius``) ``pivots`` are the ball
        centres and tilting keeps the contact point: ``tip = pivot - pivot_z * axis``.
        """
        h = self.ball_radius if pivot_z is None else float(pivot_z)
        return np.asarray(pivots, dtype=np.float64) - h * np.asarray(axes, dtype=np.float64)
