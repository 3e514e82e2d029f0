"""A STEP part of overlapping solids whose OpenCascade fuse fails: the solids' meshes are
united instead (containment stays right), a failure of that too names the job's opt-out,
and a job that opts out gets a warning in the plan."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from job_texts import tiny_saddle
from orient_opt.errors import StepFileError
from orient_opt.io import step

UNION_VOLUME = 10 * 10 * 5 + math.pi * 9 * 8 - math.pi * 9 / 4 * 5   # box + cylinder - quarter overlap


@pytest.fixture(scope="module")
def two_solids(tmp_path_factory):
    """A box [0,10]x[0,10]x[0,5] and a cylinder r 3, h 8 on the z axis: two solids, overlapping."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
    from OCP.TopoDS import TopoDS_Compound

    comp = TopoDS_Compound()
    b = BRep_Builder()
    b.MakeCompound(comp)
    b.Add(comp, BRepPrimAPI_MakeBox(10.0, 10.0, 5.0).Shape())
    b.Add(comp, BRepPrimAPI_MakeCylinder(3.0, 8.0).Shape())
    w = STEPControl_Writer()
    w.Transfer(comp, STEPControl_AsIs)
    p = tmp_path_factory.mktemp("step") / "two_solids.step"
    assert w.Write(str(p)) == IFSelect_RetDone
    return p


#: inside both solids, inside only the cylinder, inside only the box, outside
PROBES = np.array([[1.0, 1.0, 2.0], [-1.0, -1.0, 6.0], [8.0, 8.0, 2.0], [8.0, 8.0, 6.0]])


def _failing_fuse(solids):
    raise step._FuseFailed("BRepAlgoAPI_Fuse of the 2 solids failed")


def _read(path, **kwargs):
    step._MESH_CACHE.clear()
    return step.read_step_mesh(path, tol=0.02, **kwargs)


def test_the_fuse_with_oriented_boxes_gives_the_mesh_of_the_plain_fuse(two_solids, monkeypatch):
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Fuse
    with warnings.catch_warnings():
        warnings.simplefilter("error")             # the primary path: no warning
        fused = _read(two_solids)
    monkeypatch.setattr(BRepAlgoAPI_Fuse, "SetUseOBB", lambda self, flag: None)
    plain = _read(two_solids)
    np.testing.assert_array_equal(fused.vertices, plain.vertices)
    np.testing.assert_array_equal(fused.faces, plain.faces)
    assert fused.is_watertight and abs(fused.volume - UNION_VOLUME) < 0.01 * UNION_VOLUME


def test_a_failed_fuse_falls_back_to_the_union_of_the_solids_meshes(two_solids, monkeypatch):
    monkeypatch.setattr(step, "_fuse_solids", _failing_fuse)
    with pytest.warns(RuntimeWarning, match="meshes united"):
        mesh = _read(two_solids)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.body_count == 1
    assert abs(mesh.volume - UNION_VOLUME) < 0.01 * UNION_VOLUME
    assert mesh.contains(PROBES).tolist() == [True, True, True, False]


def test_the_united_mesh_has_no_edge_shorter_than_the_simplify_tolerance(two_solids, monkeypatch):
    # the boolean's needle triangles are collapsed, so vertex merging cannot pinch an edge
    monkeypatch.setattr(step, "_fuse_solids", _failing_fuse)
    with pytest.warns(RuntimeWarning, match="meshes united"):
        mesh = _read(two_solids)
    assert mesh.edges_unique_length.min() >= step._UNION_SIMPLIFY * 0.02


def test_a_fuse_of_the_wrong_volume_falls_back_to_the_mesh_union(two_solids, monkeypatch):
    real = step._volume
    calls = []

    def volume(shape):              # the fused shape's volume (the last call) reads 0
        calls.append(shape)
        return 0.0 if len(calls) == 5 else real(shape)
    monkeypatch.setattr(step, "_volume", volume)
    with pytest.warns(RuntimeWarning, match=r"gave volume 0 mm\^3.*meshes united"):
        mesh = _read(two_solids)
    assert abs(mesh.volume - UNION_VOLUME) < 0.01 * UNION_VOLUME


def test_a_solid_that_does_not_mesh_closed_ends_in_the_opt_out_error(two_solids, monkeypatch):
    real, calls = step._mesh_shape, []

    def holed(shape, path, tol, angular_tol):      # the first solid's mesh loses a triangle
        m = real(shape, path, tol, angular_tol)
        calls.append(1)
        return type(m)(m.vertices, m.faces[1:], process=False) if len(calls) == 1 else m
    monkeypatch.setattr(step, "_fuse_solids", _failing_fuse)
    monkeypatch.setattr(step, "_mesh_shape", holed)
    with pytest.raises(StepFileError, match=r"solid\(s\) \[0\] do not mesh closed.*collision\.fuse = false"):
        _read(two_solids)


def test_a_union_of_the_wrong_volume_ends_in_the_opt_out_error(two_solids, monkeypatch):
    import manifold3d
    real = manifold3d.Manifold

    class OnlyTheCylinder:          # a "union" that lost the box: below the largest solid
        def __new__(cls, mesh):
            return real(mesh)

        @staticmethod
        def batch_boolean(parts, op):
            return real.batch_boolean(parts[1:], op)
    monkeypatch.setattr(step, "_fuse_solids", _failing_fuse)
    monkeypatch.setattr(manifold3d, "Manifold", OnlyTheCylinder)
    with pytest.raises(StepFileError, match=r"not a closed solid of volume within.*collision\.fuse = false"):
        _read(two_solids)


def test_without_manifold3d_a_failed_fuse_names_the_step_extra(two_solids, monkeypatch):
    import sys
    from orient_opt.errors import MissingDependencyError
    monkeypatch.setattr(step, "_fuse_solids", _failing_fuse)
    monkeypatch.setitem(sys.modules, "manifold3d", None)        # import raises ImportError
    with pytest.raises(MissingDependencyError, match="manifold3d.*step"):
        _read(two_solids)


def test_the_unfused_mesh_gets_containment_wrong_where_the_solids_overlap(two_solids):
    step._MESH_CACHE.clear()
    mesh = step.read_step_mesh(two_solids, tol=0.02, fuse=False)
    assert not mesh.contains(np.array([[1.0, 1.0, 2.0]]))[0]      # why the fallback is needed


def test_when_the_mesh_union_fails_too_the_error_names_the_job_opt_out(two_solids, monkeypatch):
    import manifold3d

    class Refusing:
        def __new__(cls, mesh):
            raise manifold3d.ManifoldError("not an oriented 2-manifold (planted)")
    monkeypatch.setattr(step, "_fuse_solids", _failing_fuse)
    monkeypatch.setattr(manifold3d, "Manifold", Refusing)
    with pytest.raises(StepFileError, match=r"mesh union failed too.*planted.*collision\.fuse = false"):
        _read(two_solids)


def test_a_job_can_opt_out_of_the_fuse_and_the_plan_and_report_say_so(two_solids, tmp_path):
    from orient_opt import plan
    from orient_opt.job import load_job
    job = tmp_path / "job.toml"
    job.write_text(tiny_saddle(name="unfused", tail=f'[smoothing]\nenabled = false\n[collision]\n'
                                                    f'part_mesh = "{two_solids}"\nfuse = false\n'))
    step._MESH_CACHE.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = plan(load_job(job))
    assert any("collision.fuse = false" in w for w in result.warnings)
    result.write(tmp_path / "out", allow_infeasible=True)
    data = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert any("containment tests are wrong" in w for w in data["warnings"])
    assert "collision.fuse = false" in (tmp_path / "out" / "report.html").read_text()
