"""The collision report (issue 18) on real plans: the demo job and the impeller blade.

Both jobs are planned once through the command line (``orient-opt plan``), as a user
would; the tests read what it wrote (``plan.json``, ``toolpath.csv``,
``report_data.npz``, ``report.html``).  Browser checks are in
``test_report_browser.py``.
"""

from __future__ import annotations

import atexit
import base64
import functools
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
JOBS = {"demo": None, "impeller": ROOT / "problems" / "impeller_blade.toml"}


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def cli(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "orient_opt", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=_env())


@functools.lru_cache(maxsize=None)
def planned(job: str) -> Path:
    """Output folder of ``orient-opt plan`` for ``job`` (planned once per session)."""
    d = Path(tempfile.mkdtemp(prefix=f"orient-report-{job}-"))
    atexit.register(shutil.rmtree, d, True)
    path = JOBS[job]
    r = cli("plan", *([path] if path else []), "--out", d, "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    return d


def data_of(d: Path):
    from orient_opt.report import load

    return load(d / "report_data.npz")


def decode(o):
    """A plotly typed-array spec (or a list) as a numpy array."""
    if isinstance(o, dict) and "bdata" in o:
        return np.frombuffer(base64.b64decode(o["bdata"]), dtype=np.dtype(o["dtype"]).newbyteorder("<"))
    return np.asarray(o, dtype=float)


def islands(text: str) -> dict:
    return {m.group(1): m.group(2) for m in re.finditer(
        r"<script type='application/json' id='([^']+)'>(.*?)</script>", text, re.S)}


def figure(text: str, name: str) -> dict:
    return json.loads(islands(text)[f"fig-{name}-spec"])


class _Cells(HTMLParser):
    """Table cells with a data-key, and the cells of each table row."""

    def __init__(self):
        super().__init__()
        self.cells, self.rows, self._key, self._buf, self._row, self._cls = [], [], None, None, None, ""

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr":
            self._row = []
        if tag in ("td", "th"):
            self._key, self._buf, self._cls = a.get("data-key"), [], a.get("class") or ""

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._buf is not None:
            txt = "".join(self._buf).strip()
            if self._key:
                self.cells.append((self._key, txt))
            if self._row is not None:
                self._row.append((txt, self._cls))
            self._buf = None
        if tag == "tr" and self._row is not None:
            self.rows.append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._buf is not None:
            self._buf.append(data)


def resolve(obj, dotted: str):
    for part in dotted.split("."):
        obj = obj[int(part)] if isinstance(obj, list) else obj[part]
    return obj


def tips_from_csv(d: Path) -> np.ndarray:
    rows = (d / "toolpath.csv").read_text().splitlines()
    head = rows[0].split(",")
    cols = [head.index(c) for c in ("tip_x", "tip_y", "tip_z")]
    return np.array([[float(r.split(",")[c]) for c in cols] for r in rows[1:]])


# ----------------------------------------------------------------------------- real plans
@pytest.mark.parametrize("job", ["demo", "impeller"])
def test_report_regenerated_from_outputs_equals_the_planned_one(job, tmp_path):
    d = planned(job)
    r = cli("report", d, "--out", tmp_path / "again.html")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "again.html").read_bytes() == (d / "report.html").read_bytes()


@pytest.mark.parametrize("job", ["demo", "impeller"])
def test_clearance_series_lies_on_the_arc_length_of_the_planned_poses(job):
    d = planned(job)
    data = data_of(d)
    A = data.op_arrays(0)
    tips = tips_from_csv(d)
    # one arc-length value per pose of the program, the tip path's own
    assert len(A["s"]) == len(tips) == len(json.loads((d / "plan.json").read_text())["series"]["s_mm"]) \
        + int(A["inserted"].sum())
    s_csv = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(tips, axis=0), axis=1))]
    np.testing.assert_allclose(A["s"], s_csv, atol=1e-3 * len(tips) ** 0.5)
    idx = A["clr_index"].astype(int)
    assert idx.max() < len(tips) and not A["inserted"][idx].any()
    fig = figure((d / "report.html").read_text(), "clearance")
    holder = next(t for t in fig["data"] if t["name"] == "holder")
    x, y = decode(holder["x"]), decode(holder["y"])
    cd = decode(holder["customdata"]).reshape(-1, 2).astype(int)
    # every drawn point is a checked pose, at that pose's arc length and clearance
    k = np.searchsorted(idx, cd[:, 0])
    assert np.array_equal(idx[k], cd[:, 0])
    np.testing.assert_allclose(x, A["s"][cd[:, 0]], rtol=1e-6, atol=1e-3)
    np.testing.assert_allclose(y, A["clr.holder"][k], rtol=1e-6, atol=1e-5)
    plan = json.loads((d / "plan.json").read_text())
    assert np.nanmin(A["clr.holder"]) >= plan["metrics"]["min_clearance_mm"] - 1e-9


@pytest.mark.parametrize("job", ["demo", "impeller"])
def test_worst_poses_are_the_smallest_clearances_at_their_poses(job):
    d = planned(job)
    data = data_of(d)
    A, op = data.op_arrays(0), data.operations[0]
    worst = op["worst_poses"]
    assert len(worst) == 5
    comps = [c for c in ("shank", "holder", "spindle") if f"clr.{c}" in A]
    per_sample = np.nanmin(np.column_stack([A[f"clr.{c}"] for c in comps]), axis=1)
    assert worst[0]["clearance_mm"] == pytest.approx(np.nanmin(per_sample))
    assert worst[0]["clearance_mm"] == pytest.approx(
        json.loads((d / "plan.json").read_text())["metrics"]["min_clearance_mm"])
    vals = [w["clearance_mm"] for w in worst]
    assert vals == sorted(vals)
    tips = tips_from_csv(d)
    passes = np.array([int(r.split(",")[1]) for r in (d / "toolpath.csv").read_text().splitlines()[1:]])
    limit = op["limits"]["clearance_mm"]
    for w in worst:
        i = w["index"]
        j = int(np.flatnonzero(A["clr_index"] == i)[0])
        assert w["clearance_mm"] == pytest.approx(A[f"clr.{w['component']}"][j])
        assert w["pass"] == passes[i]
        assert w["s_mm"] == pytest.approx(A["s"][i])
        np.testing.assert_allclose(w["tip"], tips[i], atol=1e-4)
        assert w["margin_mm"] == pytest.approx(w["clearance_mm"] - limit)
        assert w["gap"] is not None and w["closeup_faces"] > 0


def test_impeller_worst_gap_is_the_holder_near_the_limit():
    """The impeller's tightest spot is the holder by the neighbouring blade, just over
    the 0.5 mm limit; the nearest points drawn lie about that far apart (the checker's
    16-sided bodies are circumscribed, so the round bodies drawn sit a little farther)."""
    op = data_of(planned("impeller")).operations[0]
    w = op["worst_poses"][0]
    assert w["component"] == "holder" and 0.5 <= w["clearance_mm"] < 1.0
    assert w["clearance_mm"] <= w["gap"]["distance_mm"] < w["clearance_mm"] + 0.3


@pytest.mark.parametrize("job", ["demo", "impeller"])
def test_page_numbers_equal_the_embedded_data(job):
    text = (planned(job) / "report.html").read_text()
    meta = json.loads(islands(text)["report-meta"])
    p = _Cells()
    p.feed(text)
    assert len(p.cells) > 80
    for key, shown in p.cells:
        v = resolve(meta, key)
        assert math.isclose(float(shown.replace(" ", "")), float(v), rel_tol=5e-4, abs_tol=1e-12), key


@pytest.mark.parametrize("job", ["demo", "impeller"])
def test_comparison_marks_the_best_value_of_each_row(job):
    text = (planned(job) / "report.html").read_text()
    sec = text[text.index("<section id='comparison'>"):text.index("<section id='view3d'>")]
    p = _Cells()
    p.feed(sec)
    head = [t for t, _ in p.rows[0]]
    methods = head[2:head.index("optimized ÷ normals")]
    checked = 0
    for row in p.rows[1:]:
        label, unit = row[0][0], row[1][0]
        vals = [float(t.replace(" ", "")) if t not in ("—",) else None for t, _ in row[2:2 + len(methods)]]
        stars = [("best" in c) for _, c in row[2:2 + len(methods)]]
        present = [v for v in vals if v is not None]
        if len(present) < 2:
            assert not any(stars)
            continue
        best = max(present) if label.startswith("min clearance") else min(present)
        assert stars == [v is not None and math.isclose(v, best, rel_tol=1e-3) for v in vals], label
        assert unit, label
        checked += 1
    assert checked >= 10


def test_every_metric_has_a_label_and_a_unit():
    from orient_opt.report.page import metric_label

    plan = json.loads((planned("demo") / "plan.json").read_text())
    for k in plan["metrics"]:
        label, unit, _ = metric_label(k, ["A", "C"])
        assert label and label != k.replace("_", " "), k
        assert unit or k == "cc_points", k


def test_report_without_saved_data_never_replaces_a_richer_one(tmp_path):
    d = tmp_path / "demo"
    shutil.copytree(planned("demo"), d)
    (d / "report_data.npz").unlink()
    before = (d / "report.html").read_bytes()
    r = cli("report", d)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "PoorerReportError" in r.stderr
    assert "not overwritten" in r.stderr and "Traceback" not in r.stderr
    assert (d / "report.html").read_bytes() == before
    # elsewhere it writes what plan.json alone holds, and says so
    r = cli("report", d, "--out", tmp_path / "poor.html")
    assert r.returncode == 0, r.stderr
    poor = (tmp_path / "poor.html").read_text()
    assert "Built from <code>plan.json</code> alone" in poor and "fig-rotary" in poor
    assert "fig-view3d" not in poor and "fig-clearance" not in poor


def test_report_from_plan_json_when_no_report_exists(tmp_path):
    d = tmp_path / "demo"
    d.mkdir()
    shutil.copy(planned("demo") / "plan.json", d / "plan.json")
    r = cli("report", d)
    assert r.returncode == 0, r.stderr
    from orient_opt.report import content_of

    got = content_of((d / "report.html").read_text())
    assert {"status", "comparison", "metrics", "rotary"} <= got and "view3d" not in got


def test_report_of_an_empty_folder_is_one_line_exit_2(tmp_path):
    r = cli("report", tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "MissingFileError" in r.stderr


def test_bad_report_data_file_is_one_line_exit_2(tmp_path):
    (tmp_path / "report_data.npz").write_bytes(b"not a zip")
    r = cli("report", tmp_path)
    assert r.returncode == 2 and "ReportError" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "report.html").exists()


def test_planned_report_shows_every_view():
    from orient_opt.report import content_of

    text = (planned("demo") / "report.html").read_text()
    got = content_of(text)
    for item in ("status", "clearance", "worst-poses", "closeups", "avoidance", "comparison", "view3d",
                 "part", "rotary", "feed", "metrics"):
        assert item in got, item


# ----------------------------------------------------------------------------- units
def test_report_data_round_trips_through_the_file(tmp_path):
    from orient_opt.report import load

    data = data_of(planned("demo"))
    p = data.save(tmp_path / "x.npz")
    back = load(p)
    assert back.meta == data.meta
    assert set(back.arrays) == set(data.arrays)
    for k, v in data.arrays.items():
        assert back.arrays[k].dtype == v.dtype and np.array_equal(back.arrays[k], v, equal_nan=True), k


def test_sections_repeat_per_operation():
    from orient_opt.report import ReportData, render

    data = data_of(planned("demo"))
    op1 = json.loads(json.dumps(data.operations[0]))
    op1["name"] = "second"
    arrays = dict(data.arrays)
    arrays.update({"op1." + k[4:]: v for k, v in data.arrays.items() if k.startswith("op0.")})
    meta = dict(data.meta, operations=[dict(data.operations[0], name="first"), op1])
    page, _ = render(ReportData(meta=meta, arrays=arrays))
    assert "Operation: first" in page and "Operation: second" in page
    for fid in ("fig-clearance", "fig-clearance-1", "fig-view3d", "fig-view3d-1", "fig-rotary-1"):
        assert f"id='{fid}'" in page, fid
    assert page.count("<section id='status'>") == 1


def test_plotly_bundle_is_inlined_once_and_no_network():
    text = (planned("demo") / "report.html").read_text()
    from plotly.offline import get_plotlyjs

    bundle = get_plotlyjs()
    assert text.count(bundle[:2000]) == 1
    rest = text.replace(bundle, "")
    assert "<script src" not in rest and "<link" not in rest
    assert not re.search(r"(src|href)=['\"]https?:", rest)


def test_decimation_gives_the_arrays_trimesh_simplify_quadric_decimation_gives():
    import trimesh

    from orient_opt.report.geometry import decimate

    mesh = trimesh.creation.icosphere(subdivisions=5, radius=30.0)
    for n in (777, 5000):
        ref = mesh.simplify_quadric_decimation(face_count=n)
        if len(ref.faces) > n:
            ref = ref.simplify_quadric_decimation(face_count=int(n * 0.95))
        ours = decimate(mesh, n)
        np.testing.assert_array_equal(ours.vertices, ref.vertices)
        np.testing.assert_array_equal(ours.faces, ref.faces)


def test_merge_vertices_gives_trimesh_constructions_order():
    import trimesh

    from orient_opt.report.geometry import merge_vertices

    rng = np.random.default_rng(3)
    v = rng.normal(size=(300, 3)) * 40.0
    v = np.vstack([v, v[:50] + 1e-10, rng.normal(size=(10, 3))])     # duplicates, unreferenced
    f = rng.integers(0, 350, size=(500, 3))
    ref = trimesh.Trimesh(v, f)
    mv, mf = merge_vertices(v, f)
    assert len(mv) < 350
    np.testing.assert_array_equal(mv, ref.vertices)
    np.testing.assert_array_equal(mf, ref.faces)


@pytest.mark.parametrize("sections", [16, 32])
def test_revolve_gives_trimesh_creation_revolves_mesh(sections):
    import trimesh

    from orient_opt.report.geometry import revolve

    t = np.linspace(-np.pi / 2, 0.0, 9)
    ball = np.c_[3 * np.cos(t), 3 + 3 * np.sin(t)]
    ball[0, 0] = 0.0
    for profile in (np.array([[0, 0], [3, 0], [3, 20], [0, 20.0]]), np.vstack([ball, [3, 25], [0, 25]])):
        ref = trimesh.creation.revolve(profile, sections=sections)
        ref.merge_vertices()
        v, f = revolve(profile, sections=sections)
        np.testing.assert_array_equal(v, ref.vertices)
        np.testing.assert_array_equal(f, ref.faces)


def test_decimation_keeps_the_surface_not_a_subset_of_triangles():
    import trimesh

    from orient_opt.report.geometry import decimate

    mesh = trimesh.creation.icosphere(subdivisions=6, radius=20.0)       # 81 920 triangles
    small = decimate(mesh, 5000).to_trimesh()
    assert 4000 <= len(small.faces) <= 5000
    # every point of the decimated surface lies near the sphere, and it still covers it
    pts = small.sample(4000, seed=1) if "seed" in small.sample.__code__.co_varnames else small.sample(4000)
    r = np.linalg.norm(pts, axis=1)
    assert np.all(np.abs(r - 20.0) < 0.2)
    np.testing.assert_allclose(small.bounds, mesh.bounds, atol=0.2)
    assert small.is_watertight and small.area == pytest.approx(mesh.area, rel=0.01)


def test_small_mesh_is_kept_whole():
    import trimesh

    from orient_opt.report.geometry import decimate

    m = trimesh.creation.box()
    assert decimate(m, 100) is m


def test_envelope_keeps_each_bins_extremes():
    from orient_opt.report import envelope

    rng = np.random.default_rng(3)
    x = np.cumsum(rng.uniform(0.1, 1.0, 200_000))
    y = np.sin(x / 50) + rng.normal(0, 0.3, x.size)
    y[rng.choice(x.size, 500, replace=False)] = np.nan
    idx = envelope(x, y, n_out=1000)
    assert len(idx) <= 1000 and np.all(np.diff(idx) >= 0)
    edges = np.linspace(x[0], x[-1], 501)
    b = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, 499)
    bd = b[idx]
    for k in rng.choice(500, 40, replace=False):
        sel = y[b == k]
        drawn = y[idx][bd == k]
        assert np.nanmax(drawn) == np.nanmax(sel) and np.nanmin(drawn) == np.nanmin(sel)
    assert np.nanmax(y[idx]) == np.nanmax(y) and np.nanmin(y[idx]) == np.nanmin(y)


def test_envelope_keeps_short_series_whole():
    from orient_opt.report import envelope

    assert np.array_equal(envelope(np.arange(10.0), np.ones(10)), np.arange(10))


def test_tool_meshes_span_their_components():
    from orient_opt.report.geometry import tool_meshes
    from orient_opt.tools import BallEnd, HolderSegment, ToolAssembly

    tool = ToolAssembly(cutter=BallEnd(radius=3.0, flute_length=12.0, overall_length=50.0),
                        shank_diameter=6.0, gauge_length=60.0,
                        holder=(HolderSegment(length=25.0, bottom_diameter=16.0, top_diameter=24.0),))
    meshes = tool_meshes(tool, sections=32)
    for c, (name, v, f) in zip(tool.components(), meshes):
        assert name == c.name
        assert v[:, 2].min() == pytest.approx(c.z0, abs=1e-9) and v[:, 2].max() == pytest.approx(c.z1, abs=1e-9)
        r = np.hypot(v[:, 0], v[:, 1])
        assert max(c.r0, c.r1) * math.cos(math.pi / 32) - 1e-9 <= r.max() <= max(c.r0, c.r1) + 1e-9


def test_axis_frame_puts_the_tool_on_its_axis():
    from orient_opt.report.geometry import axis_frame, place

    rng = np.random.default_rng(0)
    for a in rng.normal(size=(50, 3)):
        R = axis_frame(a)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(place([[0, 0, 10.0]], [1, 2, 3], a)[0], [1, 2, 3] + 10 * a / np.linalg.norm(a))


def test_finite_differences_of_a_quadratic_are_exact():
    from orient_opt.report import finite_differences

    s = np.cumsum(np.r_[0.0, np.random.default_rng(1).uniform(0.1, 1.0, 30)])
    (s1, d1), (s2, d2), (s3, d3) = finite_differences(s, 3 * s ** 2, 3)
    np.testing.assert_allclose(d1, 6 * s1, rtol=1e-9)
    np.testing.assert_allclose(d3, 0.0, atol=1e-6)


def test_finite_differences_nan_at_repeated_points():
    from orient_opt.report import finite_differences

    (_, d1), *_ = finite_differences([0.0, 1.0, 1.0, 2.0], [0.0, 1.0, 5.0, 6.0], 3)
    assert np.isnan(d1[1]) and d1[0] == 1.0 and d1[2] == 1.0


@pytest.mark.parametrize("bad, match", [
    ({"job": 3}, "job"),
    ({"job": "j", "axis_names": ["X", "Y"]}, "axis_names"),
    ({"job": "j", "metrics": [1]}, "metrics"),
])
def test_bad_plan_json_raises_report_error(bad, match):
    from orient_opt.errors import ReportError
    from orient_opt.report import from_plan_json

    with pytest.raises(ReportError, match=match):
        from_plan_json(bad)


def test_report_options_are_validated():
    from orient_opt.errors import ReportError
    from orient_opt.report import ReportOptions

    with pytest.raises(ReportError, match="max_part_faces"):
        ReportOptions(max_part_faces=2)


@pytest.fixture(scope="module")
def colliding_out(tmp_path_factory):
    """The demo with a 120 mm holder 16 mm above the tip and no smoothing (so no
    avoidance): the holder hits the saddle wherever the tool tilts."""
    import tomllib

    from orient_opt import plan
    from orient_opt.job import DEMO_JOB, parse_job

    d = tomllib.loads(DEMO_JOB.read_text())
    d["toolpath"]["scallop_height"] = 0.1
    d["tool"].update(gauge_length=30.0, overall_length=20.0,
                     holder=[{"length": 14.0, "bottom_diameter": 120.0, "top_diameter": 120.0}])
    d["smoothing"] = {"enabled": False}
    p = plan(parse_job(d, path=DEMO_JOB))
    out = tmp_path_factory.mktemp("colliding")
    p.write(out)
    return p, out


def test_colliding_plan_report_says_why_and_shows_where(colliding_out):
    p, out = colliding_out
    assert p.status == "infeasible" and p.metrics["collisions"] > 0
    text = (out / "report.html").read_text()
    assert "✘ Not clean: infeasible" in text
    for r in p.reasons:
        assert html_escape(r) in text
    op = data_of(out).operations[0]
    A = data_of(out).op_arrays(0)
    worst = op["worst_poses"]
    assert len(worst) == 5 and all(w["colliding"] for w in worst)
    s = [w["s_mm"] for w in worst]
    sep = A["s"][-1] / 40
    assert all(abs(a - b) >= sep for k, a in enumerate(s) for b in s[k + 1:])
    assert all(w["component"] == "holder" for w in worst)
    assert sum(1 for w in worst if w.get("contacts")) >= 3
    assert "holder collides with the part" in text


def html_escape(s):
    import html

    return html.escape(s)


def test_report_of_a_job_without_collision_checking(tmp_path):
    import tomllib

    from orient_opt import plan
    from orient_opt.job import DEMO_JOB, parse_job

    d = tomllib.loads(DEMO_JOB.read_text())
    d["toolpath"]["scallop_height"] = 0.1
    d["collision"] = {"enabled": False}
    d["smoothing"] = {"enabled": False}
    p = plan(parse_job(d, path=DEMO_JOB))
    p.write(tmp_path)
    text = (tmp_path / "report.html").read_text()
    from orient_opt.report import content_of

    got = content_of(text)
    assert {"status", "comparison", "view3d", "rotary", "feed", "metrics"} <= got
    assert "part" not in got and "clearance" not in got and "closeups" not in got
    assert "Collision checking was off" in text or "collision checking was off" in text
    fig = figure(text, "view3d")
    assert not any(t["type"] == "mesh3d" and t["name"] == "part" for t in fig["data"])
