"""The on-disk cache of STEP reads (orient_opt.disk_cache): a hit gives exactly what a
miss computed, without OpenCascade; any change of the file or of a setting misses; a
corrupt, truncated or foreign entry is ignored and rebuilt; ORIENT_OPT_CACHE=0 neither
reads nor writes; the folder stays within its bound."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from orient_opt import errors
from orient_opt import disk_cache
from orient_opt.io import step

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _on(disk_cache_on):
    """Every test here with the cache on, in its own folder."""


@pytest.fixture(scope="module")
def part(tmp_path_factory) -> Path:
    """A box and a cylinder overlapping (the fuse is needed) and a sliver box (a warning)."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder
    from OCP.gp import gp_Pnt
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
    from OCP.TopoDS import TopoDS_Compound

    comp = TopoDS_Compound()
    b = BRep_Builder()
    b.MakeCompound(comp)
    b.Add(comp, BRepPrimAPI_MakeBox(10.0, 10.0, 5.0).Shape())
    b.Add(comp, BRepPrimAPI_MakeCylinder(3.0, 8.0).Shape())
    b.Add(comp, BRepPrimAPI_MakeBox(gp_Pnt(20.0, 0.0, 0.0), 1e-3, 1e-3, 1e-3).Shape())
    w = STEPControl_Writer()
    w.Transfer(comp, STEPControl_AsIs)
    p = tmp_path_factory.mktemp("step") / "part.step"
    assert w.Write(str(p)) == IFSelect_RetDone
    return p


@pytest.fixture
def copy_of(part, tmp_path):
    """A fresh copy of the part (a file of this test's, free to edit)."""
    q = tmp_path / "copy.step"
    q.write_bytes(part.read_bytes())
    return q


@pytest.fixture
def counted(monkeypatch):
    """Calls of the uncached readers: ``counted["mesh"]``, ``counted["faces"]``."""
    calls = {"mesh": 0, "faces": 0}
    mesh_fn, faces_fn = step._read_step_mesh_uncached, step._read_step_uncached

    def mesh(*a, **k):
        calls["mesh"] += 1
        return mesh_fn(*a, **k)

    def faces(*a, **k):
        calls["faces"] += 1
        return faces_fn(*a, **k)

    monkeypatch.setattr(step, "_read_step_mesh_uncached", mesh)
    monkeypatch.setattr(step, "_read_step_uncached", faces)
    return calls


def _forget():
    """Empty the in-memory caches: the next read goes to the disk cache."""
    step._MESH_CACHE.clear()
    step._CACHE.clear()


def _read_mesh(path, **kw):
    _forget()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = step.read_step_mesh(path, **kw)
    return mesh, [str(w.message) for w in caught]


def _entries(kind="step-mesh"):
    return sorted(disk_cache.cache_dir().glob(f"{kind}-*.npz"))


def test_a_hit_gives_the_missed_mesh_and_its_warnings_without_reading_the_file(copy_of, counted):
    miss, miss_notes = _read_mesh(copy_of, tol=0.05)
    assert counted["mesh"] == 1 and len(_entries()) == 1
    hit, hit_notes = _read_mesh(copy_of, tol=0.05)
    assert counted["mesh"] == 1
    assert np.array_equal(hit.vertices, miss.vertices) and hit.vertices.dtype == miss.vertices.dtype
    assert np.array_equal(hit.faces, miss.faces) and hit.faces.dtype == miss.faces.dtype
    assert hit.is_watertight and hit.volume == miss.volume
    assert any("sliver" in n for n in miss_notes) and hit_notes == miss_notes


def test_a_hit_through_another_path_names_that_path_in_its_warnings(part, copy_of, counted):
    _, first = _read_mesh(part, tol=0.05)
    _, second = _read_mesh(copy_of, tol=0.05)
    assert counted["mesh"] == 1
    assert second == [n.replace(repr(str(part)), repr(str(copy_of))) for n in first]
    assert all(str(part) not in n for n in second)


@pytest.mark.parametrize("change", [{"tol": 0.1}, {"angular_tol": 0.2}, {"fuse": False}])
def test_each_setting_of_the_tessellation_is_part_of_the_key(copy_of, counted, change):
    _read_mesh(copy_of, tol=0.05)
    other, _ = _read_mesh(copy_of, **{"tol": 0.05, **change})
    assert counted["mesh"] == 2 and len(_entries()) == 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        direct = step._read_step_mesh_uncached(copy_of, **{"tol": 0.05, "angular_tol": 0.3, "fuse": True,
                                                           **change})
    assert np.array_equal(direct.faces, other.faces)


def test_other_file_bytes_miss(copy_of, counted):
    _read_mesh(copy_of, tol=0.05)
    text = copy_of.read_text()
    copy_of.write_text(text.replace("ENDSEC;", "ENDSEC;\n", 1))     # same part, other bytes
    _read_mesh(copy_of, tol=0.05)
    assert counted["mesh"] == 2 and len(_entries()) == 2


def test_the_reader_code_and_package_versions_are_part_of_the_key(copy_of, monkeypatch):
    settings = step._reader_settings(copy_of, {"tol": 0.05}, packages=("cadquery-ocp", "trimesh"))
    assert settings["file_sha256"] == disk_cache.file_sha256(copy_of)
    assert set(settings["packages"]) == {"cadquery-ocp", "trimesh"} and settings["packages"]["trimesh"]
    key = disk_cache.make_key("step-mesh", settings)
    assert disk_cache.make_key("step-mesh", {**settings, "reader": "0" * 64}) != key
    assert disk_cache.make_key("step-mesh", {**settings, "packages": {"cadquery-ocp": "0", "trimesh": "0"}}) != key
    monkeypatch.setattr(disk_cache, "FORMAT", disk_cache.FORMAT + 1)
    assert disk_cache.make_key("step-mesh", settings) != key


def _corrupt_truncated(p: Path):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _corrupt_flipped(p: Path):
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0xFF
    p.write_bytes(bytes(b))


def _corrupt_garbage(p: Path):
    p.write_bytes(b"not an npz file")


def _corrupt_consistent_but_wrong(p: Path):
    # a self-consistent entry under the right name whose faces point past the vertices
    key = p.name[len("step-mesh-"):-len(".npz")]
    with np.load(p) as z:
        meta = json.loads(bytes(z["__meta__"]).decode())
        v, f = z["vertices"], z["faces"]
    disk_cache.store("step-mesh", key, meta["info"], {"vertices": v, "faces": f + len(v)})


def _corrupt_other_key(p: Path):
    # a valid entry of another key moved under this name
    with np.load(p) as z:
        meta = json.loads(bytes(z["__meta__"]).decode())
        arrays = {"vertices": z["vertices"], "faces": z["faces"]}
    disk_cache.store("step-mesh", "f" * 64, meta["info"], arrays)
    os.replace(p.with_name("step-mesh-" + "f" * 64 + ".npz"), p)


@pytest.mark.parametrize("corrupt", [_corrupt_truncated, _corrupt_flipped, _corrupt_garbage,
                                     _corrupt_consistent_but_wrong, _corrupt_other_key])
def test_a_bad_entry_is_ignored_and_rebuilt(copy_of, counted, corrupt):
    miss, _ = _read_mesh(copy_of, tol=0.05)
    (entry,) = _entries()
    corrupt(entry)
    again, _ = _read_mesh(copy_of, tol=0.05)
    assert counted["mesh"] == 2
    assert np.array_equal(again.faces, miss.faces) and np.array_equal(again.vertices, miss.vertices)
    third, _ = _read_mesh(copy_of, tol=0.05)                      # the rebuilt entry is good
    assert counted["mesh"] == 2 and np.array_equal(third.faces, miss.faces)


def test_off_neither_reads_nor_writes(copy_of, counted, monkeypatch):
    _read_mesh(copy_of, tol=0.05)
    assert len(_entries()) == 1
    monkeypatch.setenv("ORIENT_OPT_CACHE", "0")
    _read_mesh(copy_of, tol=0.05)
    _read_mesh(copy_of, tol=0.1)
    step.read_step(copy_of, faces="all")
    assert counted["mesh"] == 3 and counted["faces"] == 1
    assert len(_entries()) == 1 and not _entries("step-faces")


@pytest.mark.parametrize("name, value", [("ORIENT_OPT_CACHE", "yes"), ("ORIENT_OPT_CACHE_MAX_MB", "lots"),
                                         ("ORIENT_OPT_CACHE_MAX_MB", "-1")])
def test_a_bad_setting_is_an_input_error_naming_it(copy_of, monkeypatch, name, value):
    monkeypatch.setenv(name, value)
    with pytest.raises(errors.InputError, match=name):
        _read_mesh(copy_of, tol=0.05)


def test_the_folder_is_the_variable_else_xdg_else_home():
    assert disk_cache.cache_dir({"ORIENT_OPT_CACHE_DIR": "/a/b", "XDG_CACHE_HOME": "/x"}) == Path("/a/b")
    assert disk_cache.cache_dir({"XDG_CACHE_HOME": "/x"}) == Path("/x/orient_opt")
    assert disk_cache.cache_dir({"ORIENT_OPT_CACHE_DIR": " ", "XDG_CACHE_HOME": ""}) == \
        Path.home() / ".cache" / "orient_opt"


def test_the_test_suite_cache_is_not_in_the_home_folder():
    assert not disk_cache.cache_dir().resolve().is_relative_to(Path.home().resolve() / ".cache")


def test_an_unwritable_folder_costs_only_the_time(copy_of, counted, monkeypatch, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("ORIENT_OPT_CACHE_DIR", str(blocker / "cache"))
    a, _ = _read_mesh(copy_of, tol=0.05)
    b, _ = _read_mesh(copy_of, tol=0.05)
    assert counted["mesh"] == 2 and np.array_equal(a.faces, b.faces)


def test_the_least_recently_used_entries_go_beyond_the_bound(monkeypatch):
    root = disk_cache.cache_dir()
    big = {"x": np.zeros(2 ** 17)}                                 # 1 MiB an entry
    for i in range(3):
        assert disk_cache.store("blob", f"{i:064x}", {}, big)
        os.utime(root / f"blob-{i:064x}.npz", (1000.0 + i, 1000.0 + i))
    assert disk_cache.load("blob", f"{0:064x}") is not None        # a hit: now the most recent
    (root / "notes.npz").write_bytes(b"x" * 2 ** 21)               # not an entry: never deleted
    monkeypatch.setenv("ORIENT_OPT_CACHE_MAX_MB", "2.5")
    assert disk_cache.store("blob", f"{3:064x}", {}, big)
    assert {p.name for p in root.glob("blob-*.npz")} == {f"blob-{i:064x}.npz" for i in (0, 3)}
    assert (root / "notes.npz").exists()


def test_a_cached_faces_read_equals_the_uncached_one(copy_of, counted):
    _forget()
    miss = step.read_step(copy_of, faces="all")
    _forget()
    hit = step.read_step(copy_of, faces="all")
    assert counted["faces"] == 1 and len(hit) == len(miss) > 0
    for a, b in zip(hit, miss):
        assert (a.index, a.name, a.reversed, a.bounds) == (b.index, b.name, b.reversed, b.bounds)
        for attr in ("degree_u", "degree_v", "knots_u", "knots_v", "control_points", "weights"):
            assert np.array_equal(getattr(a.surface, attr), getattr(b.surface, attr)), attr
        assert a.surface.is_rational == b.surface.is_rational
        assert len(a.trim_loops) == len(b.trim_loops)
        assert all(np.array_equal(x, y) and not x.flags.writeable for x, y in zip(a.trim_loops, b.trim_loops))


def test_the_face_selection_is_part_of_the_key(copy_of, counted):
    _forget()
    step.read_step(copy_of, faces="all")
    _forget()
    with pytest.raises(errors.StepFileError, match="no B-spline face"):
        step.read_step(copy_of)                                    # the box and cylinder: none
    assert counted["faces"] == 2 and len(_entries("step-faces")) == 1


def test_a_hit_still_needs_the_step_extra(copy_of, monkeypatch):
    _read_mesh(copy_of, tol=0.05)
    monkeypatch.setitem(sys.modules, "OCP", None)
    with pytest.raises(errors.MissingDependencyError, match=r"'step' extra"):
        _read_mesh(copy_of, tol=0.05)


def test_a_hit_does_not_import_opencascade(copy_of):
    code = ("import sys; from orient_opt.io import read_step, read_step_mesh; "
            f"m = read_step_mesh({str(copy_of)!r}, tol=0.05); f = read_step({str(copy_of)!r}, faces='all'); "
            "print(len(m.faces), len(f), 'OCP' in sys.modules)")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    first = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True,
                           env=env, check=True).stdout.split()
    second = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True,
                            env=env, check=True).stdout.split()
    assert first[2] == "True" and second == first[:2] + ["False"]


def test_a_plan_from_a_hit_equals_the_plan_from_a_miss(copy_of, tmp_path):
    from job_texts import tiny_saddle
    from orient_opt import plan
    from orient_opt.collision.cache import clear_checkers
    from orient_opt.job import load_job
    job = tmp_path / "job.toml"
    job.write_text(tiny_saddle(name="cached", tail=f'[smoothing]\nenabled = false\n[collision]\n'
                                                   f'part_mesh = "{copy_of}"\n'))
    plans = []
    for _ in range(2):
        _forget()
        clear_checkers()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plans.append(plan(load_job(job)))
    assert len(_entries()) == 1 and len(_entries("collision-field")) == 1
    miss, hit = plans
    assert np.array_equal(miss.joints, hit.joints)
    assert json.dumps(miss.metrics, sort_keys=True) == json.dumps(hit.metrics, sort_keys=True)
    assert miss.warnings == hit.warnings and any("sliver" in w for w in hit.warnings)


def test_the_no_cache_option_of_plan_writes_no_entry_and_leaves_the_setting_as_it_was(copy_of, tmp_path):
    from job_texts import tiny_saddle
    from orient_opt.cli import main
    job = tmp_path / "job.toml"
    job.write_text(tiny_saddle(name="cli", tail=f'[smoothing]\nenabled = false\n[collision]\n'
                                                f'part_mesh = "{copy_of}"\n'))
    args = ["plan", str(job), "--no-report", "--quiet", "--allow-infeasible", "--workers", "1"]
    _forget()
    assert main([*args, "--out", str(tmp_path / "a"), "--no-cache"]) in (0, 1)
    assert not _entries() and "ORIENT_OPT_CACHE" not in os.environ
    _forget()
    assert main([*args, "--out", str(tmp_path / "b")]) in (0, 1)
    assert len(_entries()) == 1


@pytest.fixture
def sphere_mesh():
    import trimesh
    return trimesh.creation.icosphere(subdivisions=3, radius=20.0)


@pytest.fixture
def field_builds(monkeypatch):
    """Calls of the field's uncached build: ``field_builds["n"]``."""
    from orient_opt.collision import field
    calls = {"n": 0}
    build = field._build_field

    def counted(*a, **k):
        calls["n"] += 1
        return build(*a, **k)

    monkeypatch.setattr(field, "_build_field", counted)
    return calls


def _same_field(a, b) -> bool:
    return (all(np.array_equal(getattr(a, n), getattr(b, n)) and getattr(a, n).dtype == getattr(b, n).dtype
                for n in ("origin", "lower", "side_grid", "aabb"))
            and (a.h, a.delta, a.solid) == (b.h, b.delta, b.solid))


def test_a_cached_distance_field_equals_the_built_one(sphere_mesh, field_builds):
    from orient_opt.collision import build_field
    built = build_field(sphere_mesh, max_nodes=20_000)
    hit = build_field(sphere_mesh, max_nodes=20_000)
    assert field_builds["n"] == 1 and len(_entries("collision-field")) == 1
    assert _same_field(hit, built) and built.solid
    pts = np.random.default_rng(3).uniform(-25, 25, (500, 3))
    assert np.array_equal(hit.lower_bound(pts), built.lower_bound(pts))
    assert np.array_equal(hit.side(pts), built.side(pts))


@pytest.mark.parametrize("change", [{"max_nodes": 30_000}, {"cell": 2.0}, {"solid": False}])
def test_each_argument_of_the_field_and_the_mesh_are_part_of_its_key(sphere_mesh, field_builds, change):
    from orient_opt.collision import build_field
    build_field(sphere_mesh, max_nodes=20_000)
    other = build_field(sphere_mesh, **{"max_nodes": 20_000, **change})
    moved = sphere_mesh.copy()
    moved.vertices = moved.vertices + [1e-9, 0.0, 0.0]
    build_field(moved, max_nodes=20_000)
    assert field_builds["n"] == 3 and len(_entries("collision-field")) == 3
    from orient_opt.collision.field import _build_field
    assert _same_field(other, _build_field(sphere_mesh, change.get("cell"), change.get("max_nodes", 20_000),
                                           change.get("solid")))


def test_a_field_entry_of_the_wrong_shape_is_rebuilt(sphere_mesh, field_builds):
    from orient_opt.collision import build_field
    built = build_field(sphere_mesh, max_nodes=20_000)
    (entry,) = _entries("collision-field")
    key = entry.name[len("collision-field-"):-len(".npz")]
    with np.load(entry) as z:
        meta = json.loads(bytes(z["__meta__"]).decode())
        arrays = {n: z[n] for n in z.files if n != "__meta__"}
    arrays["side_grid"] = arrays["side_grid"][:-1]
    disk_cache.store("collision-field", key, meta["info"], arrays)
    again = build_field(sphere_mesh, max_nodes=20_000)
    assert field_builds["n"] == 2 and _same_field(again, built)


@pytest.mark.parametrize("name, value", [("ORIENT_OPT_CACHE", "off"), ("ORIENT_OPT_CACHE_MAX_MB", "1e999")])
def test_a_bad_cache_setting_is_refused_before_any_work(monkeypatch, capsys, name, value):
    from orient_opt.cli import main
    monkeypatch.setenv(name, value)
    assert main(["check", str(ROOT / "problems" / "demo_saddle_ac.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and name in err and "InputError" in err
