"""What a cold plan imports: a surface job's plan (the demo, banded IPM) leaves the
packages it does not use unimported (each costs a fresh interpreter time before any
planning work)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import json, sys
from pathlib import Path
from orient_opt.suite import load_case_job, load_suite
case = next(c for c in load_suite() if Path(c["job"]).stem == "demo_saddle_ac")
job = load_case_job(case, quick=True)
import orient_opt
plan = orient_opt.plan(job, workers=1)
planned = sorted(sys.modules)
import tempfile
with tempfile.TemporaryDirectory() as d:
    plan.write(Path(d) / "out", report=True)
print(json.dumps({"status": plan.status, "modules": planned, "written": sorted(sys.modules)}))
"""


@pytest.fixture(scope="module")
def demo_record() -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), ORIENT_OPT_WORKERS="1")
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, env=env,
                         cwd=str(ROOT), check=True).stdout
    rec = json.loads(out.strip().splitlines()[-1])
    assert rec["status"] == "ok"
    return rec


@pytest.fixture(scope="module")
def demo_modules(demo_record) -> set:
    """Modules imported once the demo is planned (before writing)."""
    return set(demo_record["modules"])


@pytest.fixture(scope="module")
def written_modules(demo_record) -> set:
    """Modules imported once the demo's plan folder, report included, is written."""
    return set(demo_record["written"])


def _top(modules: set) -> set:
    return {m.split(".")[0] for m in modules}


def test_the_default_backend_is_checked_without_importing_osqp(demo_modules):
    assert "osqp" not in _top(demo_modules)


def test_a_surface_job_imports_neither_casadi_nor_opencascade(demo_modules):
    assert not {"casadi", "OCP"} & _top(demo_modules)


def test_a_surface_job_does_not_import_the_file_readers(demo_modules):
    assert "orient_opt.io" not in demo_modules


def test_a_missing_package_still_makes_its_backend_unavailable(monkeypatch):
    from orient_opt.errors import UnknownBackendError
    from orient_opt.optimize import available_backends, get_backend
    monkeypatch.setitem(sys.modules, "casadi", None)
    assert "casadi" not in available_backends()
    with pytest.raises(UnknownBackendError, match="casadi"):
        get_backend("casadi")


def test_a_surface_job_plans_without_trimesh_or_networkx(demo_modules):
    # the part is the surface's own tessellation: plain arrays (collision.mesh.TriangleMesh)
    assert not {"trimesh", "networkx", "shapely", "rtree"} & _top(demo_modules)


def test_densification_does_not_import_scipy_interpolate(demo_modules):
    # kinematics._cubic gives CubicSpline's bits; scipy.interpolate pulls scipy.optimize and scipy.fft
    assert not {"scipy.interpolate", "scipy.optimize", "scipy.fft"} & demo_modules


def test_the_distance_field_of_an_open_surface_does_not_import_scipy_ndimage(demo_modules):
    # collision._edt is the exact transform; labels are needed only inside a closed mesh
    assert "scipy.ndimage" not in demo_modules


def test_a_surface_jobs_report_is_written_without_trimesh(written_modules):
    # report.geometry decimates, merges and revolves on the arrays (fast_simplification alone)
    assert not {"trimesh", "networkx", "shapely", "rtree"} & _top(written_modules)
