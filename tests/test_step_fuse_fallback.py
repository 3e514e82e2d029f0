"""A STEP part of overlapping solids whose OpenCascade fuse fails: the solids' meshes are
united instead (containment stays right), or the job opts out with a warning in the plan."""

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


def _failing_fuse(shape, path):
    raise step._FuseFailed("BRepAlgoAPI_Fuse of the 2 solids failed")


def test_a_failed_fuse_falls_back_to_the_union_of_the_solids_meshes(two_solids, monkeypatch):
    monkeypatch.setattr(step, "_fuse_solids", _failing_fuse)
    step._MESH_CACHE.clear()
    with pytest.warns(RuntimeWarning, match="meshes united"):
        mesh = step.read_step_mesh(two_solids, tol=0.02)
    assert mesh.is_watertight
    assert abs(mesh.volume - UNION_VOLUME) < 0.01 * UNION_VOLUME
    # inside both solids, inside only the cylinder, inside only the box, outside
    inside = mesh.contains(np.array([[1.0, 1.0, 2.0], [-1.0, -1.0, 6.0], [8.0, 8.0, 2.0], [8.0, 8.0, 6.0]]))
    assert inside.tolist() == [True, True, True, False]


def test_the_unfused_mesh_gets_containment_wrong_where_the_solids_overlap(two_solids):
    step._MESH_CACHE.clear()
    mesh = step.read_step_mesh(two_solids, tol=0.02, fuse=False)
    assert not mesh.contains(np.array([[1.0, 1.0, 2.0]]))[0]      # why the fallback is needed


def test_when_the_mesh_union_fails_too_the_error_names_the_job_opt_out(two_solids, monkeypatch):
    import trimesh
    monkeypatch.setattr(step, "_fuse_solids", _failing_fuse)
    monkeypatch.setattr(trimesh.boolean, "union", lambda *a, **k: (_ for _ in ()).throw(ValueError("no")))
    step._MESH_CACHE.clear()
    with pytest.raises(StepFileError, match=r"collision\.fuse = false"):
        step.read_step_mesh(two_solids, tol=0.02)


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
