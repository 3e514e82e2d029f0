"""read_step_mesh(fuse=True): the solids of a STEP file are meshed as their union (each
solid's mesh, united by manifold3d), so overlapping bodies give one watertight solid whose
containment answers match independent oracles (hand-computed union volume, OCP's GProp volume,
OCP's solid classifier on the original bodies, trimesh's signed distance)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from orient_opt import errors
from orient_opt.io import read_step_mesh

import trimesh

IMPELLER = Path(__file__).resolve().parents[1] / "meshes" / "impeller.step"


def _write_step(shape, path: Path) -> Path:
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
    w = STEPControl_Writer()
    w.Transfer(shape, STEPControl_AsIs)
    assert w.Write(str(path)) == IFSelect_RetDone
    return path


def _compound(*shapes):
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound
    b = BRep_Builder()
    c = TopoDS_Compound()
    b.MakeCompound(c)
    for s in shapes:
        b.Add(c, s)
    return c


def _box(x0, y0, z0, dx, dy, dz):
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.gp import gp_Pnt
    return BRepPrimAPI_MakeBox(gp_Pnt(x0, y0, z0), dx, dy, dz).Shape()


@pytest.fixture(scope="module")
def two_boxes(tmp_path_factory) -> Path:
    """Two 10 mm cubes overlapping in a 5 x 10 x 10 slab: union volume 1500 mm^3."""
    d = tmp_path_factory.mktemp("step")
    return _write_step(_compound(_box(0, 0, 0, 10, 10, 10), _box(5, 0, 0, 10, 10, 10)),
                       d / "two_boxes.step")


def test_overlapping_boxes_fuse_to_the_union_volume(two_boxes):
    mesh = read_step_mesh(two_boxes, tol=0.1)
    assert mesh.is_watertight
    assert mesh.body_count == 1
    assert mesh.volume == pytest.approx(1500.0, rel=1e-9)


def test_unfused_overlapping_boxes_keep_two_bodies_and_double_count(two_boxes):
    mesh = read_step_mesh(two_boxes, tol=0.1, fuse=False)
    assert mesh.body_count == 2
    assert mesh.volume == pytest.approx(2000.0, rel=1e-9)


def test_point_in_the_overlap_is_inside_the_fused_mesh(two_boxes):
    pts = np.array([[7.5, 5.0, 5.0], [2.5, 5.1, 4.9], [12.5, 4.9, 5.1], [16.0, 5.0, 5.0]])
    fused = read_step_mesh(two_boxes, tol=0.1)
    np.testing.assert_array_equal(fused.contains(pts), [True, True, True, False])


def test_disjoint_solids_stay_separate_bodies(tmp_path):
    p = _write_step(_compound(_box(0, 0, 0, 1, 1, 1), _box(5, 0, 0, 2, 1, 1)), tmp_path / "d.step")
    mesh = read_step_mesh(p, tol=0.05)
    assert mesh.is_watertight
    assert mesh.body_count == 2
    assert mesh.volume == pytest.approx(3.0, rel=1e-9)


def test_sliver_solid_is_dropped_with_a_warning(tmp_path):
    p = _write_step(_compound(_box(0, 0, 0, 10, 10, 10), _box(20, 0, 0, 1e-3, 1e-3, 1e-3),
                              _box(5, 5, 5, 10, 10, 10)), tmp_path / "s.step")
    with pytest.warns(RuntimeWarning, match="sliver"):
        mesh = read_step_mesh(p, tol=0.1)
    assert mesh.body_count == 1
    assert mesh.volume == pytest.approx(2000.0 - 125.0, rel=1e-9)


def test_cached_mesh_is_returned_as_an_independent_copy(two_boxes):
    a = read_step_mesh(two_boxes, tol=0.1)
    a.vertices[:] += 100.0
    b = read_step_mesh(two_boxes, tol=0.1)
    assert b.bounds[0] == pytest.approx([0.0, 0.0, 0.0])


def test_fuse_must_be_a_bool(two_boxes):
    with pytest.raises(errors.InputError, match="fuse"):
        read_step_mesh(two_boxes, tol=0.1, fuse="yes")


# --- the impeller: hub + 10 blades + one sliver, overlapping ---------------------------
@pytest.fixture(scope="module")
def impeller_mesh():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # the sliver solid
        return read_step_mesh(IMPELLER, tol=0.05)


@pytest.fixture(scope="module")
def impeller_solids():
    from orient_opt.io.step import _load_shape, _solids
    _, shape = _load_shape(IMPELLER)
    return _solids(shape)


def test_impeller_mesh_is_one_watertight_body(impeller_mesh):
    assert impeller_mesh.is_watertight
    assert impeller_mesh.is_winding_consistent
    assert impeller_mesh.body_count == 1
    assert impeller_mesh.volume > 0


def test_impeller_mesh_volume_matches_the_occ_fused_volume(impeller_mesh, impeller_solids):
    # independent fuse here (same OCP operation, written out) and GProp volume
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Fuse
    from OCP.BRepGProp import BRepGProp
    from OCP.collections import List_TopoDS_Shape
    from OCP.GProp import GProp_GProps

    def vol(s):
        g = GProp_GProps()
        BRepGProp.VolumeProperties_s(s, g)
        return g.Mass()

    a, t = List_TopoDS_Shape(), List_TopoDS_Shape()
    a.Append(impeller_solids[0])
    for s in impeller_solids[1:]:
        t.Append(s)
    op = BRepAlgoAPI_Fuse()
    op.SetArguments(a)
    op.SetTools(t)
    op.SetRunParallel(False)
    op.Build()
    assert op.IsDone()
    v_fused = vol(op.Shape())
    v_sum = sum(vol(s) for s in impeller_solids)
    assert v_fused < 0.99 * v_sum                        # the bodies really overlap
    assert impeller_mesh.volume == pytest.approx(v_fused, rel=1e-3)


def test_impeller_containment_matches_occ_classifier_on_the_original_bodies(
        impeller_mesh, impeller_solids):
    """A point is in the union iff OCP classifies it inside some original solid; points
    are sampled near the blade roots, where blades and hub overlap."""
    from OCP.BRepClass3d import BRepClass3d_SolidClassifier
    from OCP.gp import gp_Pnt
    from OCP.TopAbs import TopAbs_IN

    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    rng = np.random.default_rng(7)
    # near the hub's top surface band (y 0..12 mm), across the blade ring (r 15..50 mm)
    n = 200
    r = rng.uniform(15.0, 50.0, n)
    a = rng.uniform(0.0, 2 * np.pi, n)
    pts = np.column_stack([r * np.cos(a), rng.uniform(0.0, 12.0, n), r * np.sin(a)])
    expected = np.zeros(n, bool)
    for s in impeller_solids:
        box = Bnd_Box()
        BRepBndLib.Add_s(s, box)
        cls = BRepClass3d_SolidClassifier(s)
        for k, p in enumerate(pts):
            q = gp_Pnt(*map(float, p))
            if not expected[k] and not box.IsOut(q):
                cls.Perform(q, 1e-7)
                expected[k] = cls.State() == TopAbs_IN
    got = impeller_mesh.contains(pts)
    assert 0.1 < expected.mean() < 0.9
    bad = np.flatnonzero(got != expected)
    if bad.size:   # only allowed within the tessellation tolerance of the surface
        _, dist, _ = impeller_mesh.nearest.on_surface(pts[bad])
        assert np.all(dist < 0.1), dist


def test_impeller_contains_agrees_with_signed_distance(impeller_mesh):
    rng = np.random.default_rng(3)
    lo, hi = impeller_mesh.bounds
    pts = rng.uniform(lo, hi, (200, 3))
    sd = trimesh.proximity.signed_distance(impeller_mesh, pts)
    far = np.abs(sd) > 1e-3
    inside = impeller_mesh.contains(pts)
    assert np.mean(inside[far] != (sd[far] > 0)) == 0.0


def test_a_faces_read_then_a_mesh_read_read_the_file_once(two_boxes, monkeypatch):
    from orient_opt.io import step
    real, calls = step._read_shape, []
    monkeypatch.setattr(step, "_read_shape", lambda p: calls.append(p) or real(p))
    for memo in (step._SHAPE, step._CACHE, step._MESH_CACHE):
        memo.clear()
    step.read_step(two_boxes, faces="all")
    step.read_step_mesh(two_boxes, tol=0.1)
    assert len(calls) == 1


def test_the_mesh_read_after_a_faces_read_equals_a_fresh_one_and_is_not_kept(two_boxes):
    # the fuse may modify the shape it unites: the mesh read takes the kept shape over
    from orient_opt.io import step
    for memo in (step._SHAPE, step._CACHE, step._MESH_CACHE):
        memo.clear()
    fresh = read_step_mesh(two_boxes, tol=0.1)
    step._MESH_CACHE.clear()
    step.read_step(two_boxes, faces="all")
    after = read_step_mesh(two_boxes, tol=0.1)
    assert step._SHAPE == []
    np.testing.assert_array_equal(after.vertices, fresh.vertices)
    np.testing.assert_array_equal(after.faces, fresh.faces)
