"""orient_opt.collision.mesh: the array mesh a surface job plans with gives trimesh's
answers (the oracle) for everything the planner reads of it."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from orient_opt.collision import CollisionChecker, build_field
from orient_opt.collision.mesh import TriangleMesh, as_trimesh, is_mesh, subdivide_to_size
from orient_opt.errors import MeshError
from orient_opt.nurbs import generators
from orient_opt.nurbs.mesh import tessellate, to_mesh
from orient_opt.planner.frame import Frame
from orient_opt.tools import BallEnd, HolderSegment, ToolAssembly

SURFACES = {"saddle": generators.saddle, "bump": generators.bump,
            "twisted_blade": generators.twisted_blade, "sphere_patch": generators.sphere_patch}


def closed_meshes():
    return [trimesh.creation.icosphere(subdivisions=2, radius=5.0),
            trimesh.creation.box(extents=(20.0, 10.0, 4.0)),
            trimesh.creation.cylinder(radius=3.0, height=12.0, sections=24)]


def lite(m) -> TriangleMesh:
    return TriangleMesh(np.asarray(m.vertices), np.asarray(m.faces))


def rotation(angle, axis, shift=(0.0, 0.0, 0.0)):
    T = trimesh.transformations.rotation_matrix(angle, axis)
    T[:3, 3] = shift
    return T


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_tessellate_has_the_arrays_of_to_mesh(name):
    s = SURFACES[name]()
    a, b = tessellate(s, 0.05), to_mesh(s, 0.05)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert np.array_equal(a.vertex_normals, b.vertex_normals)
    assert np.array_equal(a.metadata["uv"], b.metadata["uv"])
    assert a.metadata["chord_error"] == b.metadata["chord_error"]


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_bounds_and_watertight_equal_trimesh_on_tessellations(name):
    a = tessellate(SURFACES[name](), 0.05)
    b = a.to_trimesh()
    assert np.array_equal(a.bounds, b.bounds)
    assert a.is_watertight is b.is_watertight is False


@pytest.mark.parametrize("k", range(3))
def test_a_closed_mesh_is_watertight_and_loses_it_with_a_face_removed(k):
    m = closed_meshes()[k]
    assert lite(m).is_watertight and m.is_watertight
    holed = TriangleMesh(m.vertices, m.faces[1:])
    assert not holed.is_watertight
    assert holed.is_watertight == trimesh.Trimesh(m.vertices, m.faces[1:], process=False).is_watertight


def test_bounds_ignore_vertices_no_face_uses():
    m = closed_meshes()[1]
    v = np.vstack([m.vertices, [[1e3, -1e3, 7.0]]])
    assert np.array_equal(TriangleMesh(v, m.faces).bounds,
                          trimesh.Trimesh(v, m.faces, process=False).bounds)


@pytest.mark.parametrize("edge", [0.3, 1.0, 4.0])
@pytest.mark.parametrize("name", ["saddle", "bump"])
def test_subdivide_to_size_equals_trimesh_on_tessellations(name, edge):
    m = tessellate(SURFACES[name](), 0.05)
    v, f = subdivide_to_size(m.vertices, m.faces, edge, max_iter=20)
    tv, tf = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=edge, max_iter=20)
    assert np.array_equal(v, tv) and np.array_equal(f, tf)
    e = v[f[:, [1, 2, 0]]] - v[f]
    assert np.sqrt((e ** 2).sum(-1)).max() <= edge


@pytest.mark.parametrize("k", range(3))
def test_subdivide_to_size_equals_trimesh_on_closed_meshes(k):
    m = closed_meshes()[k]
    v, f = subdivide_to_size(m.vertices, m.faces, 0.7, max_iter=20)
    tv, tf = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=0.7, max_iter=20)
    assert np.array_equal(v, tv) and np.array_equal(f, tf)
    assert TriangleMesh(v, f).is_watertight


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), n_faces=st.integers(1, 40), edge=st.floats(0.05, 2.0))
def test_subdivide_to_size_equals_trimesh_on_random_soups(seed, n_faces, edge):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(max(3, n_faces), 3))
    f = np.array([rng.choice(len(v), 3, replace=False) for _ in range(n_faces)])
    a = subdivide_to_size(v, f, edge, max_iter=30)
    b = trimesh.remesh.subdivide_to_size(v, f, max_edge=edge, max_iter=30)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_subdivide_to_size_gives_up_after_max_iter():
    m = closed_meshes()[1]
    with pytest.raises(ValueError, match="max_iter"):
        subdivide_to_size(m.vertices, m.faces, 0.01, max_iter=2)


@pytest.mark.parametrize("T", [rotation(0.3, [1, 2, 3], [1.0, -2.0, 5.0]), np.eye(4),
                               rotation(0.0, [0, 0, 1], [4.0, 0.0, 0.0]), np.diag([1.0, 1.0, -1.0, 1.0])],
                         ids=["rigid", "identity", "shift", "mirror"])
def test_transformed_equals_apply_transform(T):
    s = generators.bump()
    a, b = tessellate(s, 0.05), to_mesh(s, 0.05)
    b.apply_transform(T)              # vertex normals given: trimesh moves them too
    x = a.transformed(T)
    assert np.array_equal(x.vertices, b.vertices) and np.array_equal(x.faces, b.faces)
    assert np.array_equal(x.vertex_normals, b.vertex_normals)


@pytest.mark.parametrize("angle", [0.0, 0.7])
def test_frame_place_gives_the_trimesh_placement(angle):
    s = generators.saddle()
    a, b = tessellate(s, 0.05), to_mesh(s, 0.05)
    frame = Frame(rotation=rotation(angle, [0, 0, 1])[:3, :3], origin=np.array([3.0, 4.0, 5.0 * angle]))
    pa, pb = frame.place(a), frame.place(b)
    assert isinstance(pa, TriangleMesh) and pa is not a and pa.vertices is not a.vertices
    assert np.array_equal(pa.vertices, pb.vertices) and np.array_equal(pa.faces, pb.faces)
    assert np.array_equal(pa.bounds, pb.bounds)
    # trimesh's copy leaves the given normals behind: both now derive them from the faces
    assert np.array_equal(pa.to_trimesh().vertex_normals, pb.vertex_normals)


def test_meshes_are_recognised_without_importing_trimesh_for_ours():
    m = closed_meshes()[0]
    assert is_mesh(lite(m)) and is_mesh(m) and not is_mesh(np.zeros((3, 3)))
    assert as_trimesh(m) is m and isinstance(as_trimesh(lite(m)), trimesh.Trimesh)


@pytest.mark.parametrize("bad, match", [({"vertices": np.zeros((4, 2)), "faces": [[0, 1, 2]]}, "vertices"),
                                        ({"vertices": np.zeros((4, 3)), "faces": [[0, 1]]}, "faces"),
                                        ({"vertices": np.zeros((3, 3)), "faces": [[0, 1, 3]]}, "index"),
                                        ({"vertices": np.zeros((3, 3)), "faces": [[0, 1, 2]],
                                          "vertex_normals": np.zeros((2, 3))}, "vertex_normals")])
def test_bad_arrays_are_refused_naming_the_field(bad, match):
    with pytest.raises(ValueError, match=match):
        TriangleMesh(**bad)


def test_a_checker_refuses_other_objects_naming_both_mesh_types():
    with pytest.raises(MeshError, match="TriangleMesh"):
        CollisionChecker(np.zeros((3, 3)), _tool())


def _poses(mesh, n=400, seed=7):
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    tips = rng.uniform(lo - 4.0, hi + 4.0, size=(n, 3))
    axes = rng.normal(size=(n, 3))
    axes[:, 2] = np.abs(axes[:, 2]) + 0.3
    return tips, axes / np.linalg.norm(axes, axis=1, keepdims=True)


def _tool():
    return ToolAssembly(cutter=BallEnd(radius=3.0, flute_length=12.0, overall_length=50.0),
                        shank_diameter=6.0, gauge_length=60.0,
                        holder=(HolderSegment(length=20.0, bottom_diameter=16.0, top_diameter=24.0),))


@pytest.mark.parametrize("part", ["saddle", "sphere"])
def test_a_checker_of_the_array_mesh_answers_as_of_the_trimesh(part):
    if part == "saddle":
        a = tessellate(generators.saddle(), 0.05)
        b = a.to_trimesh().copy()
    else:                           # closed: containment through ray parity on both
        b = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
        a = lite(b)
    ca, cb = CollisionChecker(a, _tool(), clearance=0.5), CollisionChecker(b, _tool(), clearance=0.5)
    assert ca.solid == cb.solid == (part == "sphere")
    tips, axes = _poses(b)
    ra = ca.check(tips, axes, distances=True, contacts=True)
    rb = cb.check(tips, axes, distances=True, contacts=True)
    for name in ("in_collision", "contained", "penetration", "contact_points", "clearance", "checked"):
        np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name), err_msg=name)
    assert ra.in_collision.any() and (part == "saddle" or ra.contained.any())


@pytest.mark.parametrize("part", ["saddle", "sphere"])
def test_the_distance_field_of_the_array_mesh_equals_the_trimesh_one(part):
    b = (tessellate(generators.saddle(), 0.05).to_trimesh().copy() if part == "saddle"
         else trimesh.creation.icosphere(subdivisions=3, radius=20.0))
    fa, fb = build_field(lite(b)), build_field(b)
    for name in ("origin", "lower", "side_grid", "aabb"):
        np.testing.assert_array_equal(getattr(fa, name), getattr(fb, name), err_msg=name)
    assert (fa.h, fa.delta, fa.solid) == (fb.h, fb.delta, fb.solid)
