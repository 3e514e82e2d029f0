"""End to end: the demo job plans clean, its outputs agree with the plan, and an
infeasible plan never becomes G-code silently."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from orient_opt.job import DEMO_JOB, parse_job
from orient_opt.planner import atomic_write, nominal_axes, plan
from orient_opt.suite import _merge

# a reduced demo (coarser scallop) keeps the test run short; same job otherwise
QUICK = {"toolpath": {"scallop_height": 0.1}}


def demo_job(overrides=None):
    data = tomllib.loads(DEMO_JOB.read_text())
    return parse_job(_merge(_merge(data, QUICK), overrides or {}), path=DEMO_JOB)


@pytest.fixture(scope="module")
def demo_plan():
    return plan(demo_job())


@pytest.fixture(scope="module")
def demo_out(demo_plan, tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    demo_plan.write(out)
    return out


def test_demo_plans_clean(demo_plan):
    m = demo_plan.metrics
    assert demo_plan.status == "ok", demo_plan.reasons
    assert m["collisions"] == 0 and m["collision_moves"] == 0
    assert m["limit_violations"] == 0


def test_demo_metrics_are_within_the_job_tolerances(demo_plan):
    job = demo_job()
    m = demo_plan.metrics
    assert m["chord_error_max_mm"] <= job.spec.toolpath.chord_tol + 1e-9
    assert m["scallop_max_mm"] <= job.spec.toolpath.scallop_height + 1e-9
    assert m["nonlinear_error_max_mm"] <= job.spec.feed.nonlinear_tol + 1e-9
    assert m["cc_points"] == len(np.unique(np.round(demo_plan.cc_points[~demo_plan.inserted], 9), axis=0))


def test_plan_tip_and_axes_are_the_forward_kinematics_of_its_joints(demo_plan):
    tip, axis = demo_plan.machine.forward(demo_plan.joints)
    np.testing.assert_allclose(tip, demo_plan.tip, atol=1e-9)
    np.testing.assert_allclose(axis, demo_plan.tool_axes, atol=1e-12)


def test_optimized_rotary_jerk_is_far_below_the_normals_baseline(demo_plan):
    m, b = demo_plan.metrics, demo_plan.baselines["normals"]
    assert m["a_jerk_max"] <= 0.2 * b["a_jerk_max"]
    assert m["c_jerk_max"] <= 0.2 * b["c_jerk_max"]


def test_optimized_plan_is_faster_than_the_normals_baseline(demo_plan):
    assert demo_plan.metrics["cycle_time_s"] < demo_plan.baselines["normals"]["cycle_time_s"]


def test_baselines_have_the_same_metric_keys(demo_plan):
    keys = set(demo_plan.metrics)
    for name in ("normals", "moving-average", "uniform"):
        assert set(demo_plan.baselines[name]) == keys, name


def test_write_produces_the_four_outputs(demo_out):
    for name in ("plan.json", "program.ngc", "toolpath.csv", "report.html"):
        assert (demo_out / name).is_file(), name
    assert not list(demo_out.glob(".*.tmp"))


def test_plan_json_has_the_design_keys(demo_out, demo_plan):
    data = json.loads((demo_out / "plan.json").read_text())
    for key in ("job", "machine", "status", "reasons", "timings_s", "metrics", "baselines"):
        assert key in data
    assert data["status"] == "ok"
    assert data["metrics"]["cc_points"] == demo_plan.metrics["cc_points"]
    assert data["timings_s"]["total"] > 0


def test_program_replayed_through_forward_kinematics_reproduces_the_plan(demo_out, demo_plan):
    from test_post import read_iso

    moves = [mv for mv in read_iso((demo_out / "program.ngc").read_text()) if not mv.rapid and mv.inverse_time]
    q = np.array([[mv.pos["X"], mv.pos["Y"], mv.pos["Z"], np.radians(mv.pos["A"]), np.radians(mv.pos["C"])]
                  for mv in moves])
    assert len(q) == len(demo_plan.joints)
    tip, axis = demo_plan.machine.forward(q)
    assert np.max(np.linalg.norm(tip - demo_plan.tip, axis=1)) <= 1e-3
    cosang = np.clip(np.sum(axis * demo_plan.tool_axes, axis=1), -1, 1)
    assert np.degrees(np.max(np.arccos(cosang))) <= 1e-3


def test_toolpath_csv_has_one_row_per_pose(demo_out, demo_plan):
    lines = (demo_out / "toolpath.csv").read_text().splitlines()
    assert len(lines) == len(demo_plan.joints) + 1
    assert lines[0].startswith("index,pass,inserted,retract_before,cc_x")


def _toolpath_csv_reference(p) -> str:
    """toolpath.csv field by field through csv.writer (the naive reference)."""
    import csv
    import io
    names = list(p.machine.axis_names)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "pass", "inserted", "retract_before", "cc_x", "cc_y", "cc_z",
                "tip_x", "tip_y", "tip_z", "axis_i", "axis_j", "axis_k",
                *(f"{n}_mm" for n in names[:3]), *(f"{n}_deg" for n in names[3:]),
                "block_time_s", "feed_mm_min"])
    seg = np.linalg.norm(np.diff(p.tip, axis=0), axis=1)
    feeds = np.where(p.block_times > 0, seg / np.maximum(p.block_times, 1e-12) * 60, 0)
    for i, j in enumerate(p.joints):
        bt, fd = (p.block_times[i - 1], feeds[i - 1]) if i > 0 else (0.0, 0.0)
        w.writerow([i, int(p.pass_index[i]), int(p.inserted[i]), int(p.retract_before[i]),
                    *(f"{x:.5f}" for x in p.cc_points[i]), *(f"{x:.5f}" for x in p.tip[i]),
                    *(f"{x:.7f}" for x in p.tool_axes[i]), *(f"{x:.5f}" for x in j[:3]),
                    *(f"{np.degrees(x):.5f}" for x in j[3:]), f"{bt:.6f}", f"{fd:.3f}"])
    return buf.getvalue()


def test_toolpath_csv_equals_the_field_by_field_reference(demo_plan):
    assert demo_plan.toolpath_csv() == _toolpath_csv_reference(demo_plan)


def test_plan_json_values_equal_the_elementwise_conversion(demo_plan):
    from orient_opt._validate import jsonable
    a = np.array([[0.1, -0.0, 1e300], [2.0, np.nan, np.inf]])
    assert jsonable(a) == [[0.1, -0.0, 1e300], [2.0, None, None]]
    assert jsonable(np.array([True, False])) == [True, False]
    assert type(jsonable(np.arange(3))[0]) is int
    s = np.asarray(demo_plan.tip[:50], float)
    assert jsonable(s) == [[float(v) for v in row] for row in s]


@pytest.fixture(scope="module")
def infeasible_plan():
    # A limited to +-3 deg: the saddle's normals need up to ~20 deg of tilt
    over = {"machine": {"overrides": {"rotary_min_deg": [-3.0, -36000.0], "rotary_max_deg": [3.0, 36000.0]}},
            "smoothing": {"enabled": False}, "collision": {"enabled": False}}
    return plan(demo_job(over))


def test_plan_outside_the_joint_limits_is_infeasible_with_reasons(infeasible_plan):
    assert infeasible_plan.status == "infeasible"
    assert any("limit" in r for r in infeasible_plan.reasons)


def test_infeasible_plan_writes_no_gcode_by_default(infeasible_plan, tmp_path):
    written = infeasible_plan.write(tmp_path, report=False)
    assert "program" not in written
    assert not list(tmp_path.glob("program.*"))
    assert json.loads((tmp_path / "plan.json").read_text())["status"] == "infeasible"


def test_infeasible_plan_gcode_on_request_says_what_is_wrong(infeasible_plan, tmp_path):
    written = infeasible_plan.write(tmp_path, report=False, allow_infeasible=True)
    head = written["program"].read_text().splitlines()[:12]
    assert any("INFEASIBLE" in line for line in head)


def test_nominal_axes_lead_and_tilt_angles():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    f = np.cross(n, rng.normal(size=(50, 3)))
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    a = nominal_axes(n, f, lead_deg=10.0)
    np.testing.assert_allclose(np.degrees(np.arccos(np.sum(a * n, axis=1))), 10.0, atol=1e-9)
    assert np.all(np.sum(a * f, axis=1) > 0)          # leans toward the feed direction
    b = nominal_axes(n, f, tilt_deg=-7.0)
    np.testing.assert_allclose(np.sum(b * f, axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.degrees(np.arccos(np.sum(b * n, axis=1))), 7.0, atol=1e-9)


def test_atomic_write_leaves_the_old_file_when_writing_fails(tmp_path):
    p = tmp_path / "plan.json"
    p.write_text("old")

    with pytest.raises(TypeError):
        atomic_write(p, 12345)          # not str/bytes: the write itself fails
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["plan.json"]


def test_cli_plan_exits_1_on_an_infeasible_job_and_writes_no_gcode(tmp_path):
    data = tomllib.loads(DEMO_JOB.read_text())
    data = _merge(_merge(data, QUICK), {"machine": {"overrides": {"rotary_max_deg": [3.0, 36000.0],
                                                                 "rotary_min_deg": [-3.0, -36000.0]}},
                                        "collision": {"enabled": False}})
    import tomllib as _t  # noqa: F401  (tomllib cannot write; emit the small TOML by hand)
    job = tmp_path / "job.toml"
    job.write_text(_to_toml(data))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "orient_opt", "plan", str(job), "--out", str(out), "--quiet",
                        "--no-report"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "infeasible" in r.stderr
    assert (out / "plan.json").is_file()
    assert not list(out.glob("program.*"))


def _to_toml(d: dict) -> str:
    """Minimal TOML writer for job dicts (tables of scalars, lists and inline dicts)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        raise TypeError(v)

    out = []
    for table, body in d.items():
        out.append(f"[{table}]")
        for k, v in body.items():
            out.append(f"{k} = {val(v)}")
        out.append("")
    return "\n".join(out)


def test_feed_series_per_method_for_the_plots(demo_plan):
    feed = demo_plan.series["feed"]
    assert set(feed) == {"optimized", "normals", "moving-average", "uniform"}
    for name, fd in feed.items():
        assert len(fd["s_mm"]) == len(fd["feed_mm_min"]) > 10, name
        assert max(fd["feed_mm_min"]) <= demo_job().spec.feed.feed_mm_min * (1 + 1e-9), name
