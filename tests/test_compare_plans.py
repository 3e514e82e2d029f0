"""benchmarks/compare_plans.py: what it counts as the same plan and what as a difference."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "compare_plans", Path(__file__).resolve().parent.parent / "benchmarks" / "compare_plans.py")
cp = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cp)


def _plan(**metrics):
    return {"status": "ok", "reasons": [], "timings_s": {"total": 1.0},
            "metrics": {"cycle_time_s": 10.0, "a_jerk_max": 3.0e4, **metrics},
            "smoothing": {"solve_time_s": 0.5, "iterations": 7}}


def _job(plan, joints):
    return {"plan": plan, "arrays": {"joints": np.asarray(joints, float)}}


def test_identical_plans_have_no_differences():
    d = cp.compare_plans(_job(_plan(), [[0.0, 1.0]]), _job(_plan(), [[0.0, 1.0]]), 1e-9, 0.0, 1e-9)
    assert d == []


def test_wall_clock_entries_are_not_compared():
    a, b = _plan(), _plan()
    b["timings_s"]["total"] = 99.0
    b["smoothing"]["solve_time_s"] = 3.0
    assert cp.compare_values(a, b, 1e-9, 0.0) == []


def test_wall_clock_entries_of_each_operation_are_not_compared_but_its_other_values_are():
    a, b = ({"operations": [{"smoothing": {"build_time_s": 0.1, "solve_time_s": 0.5, "iterations": 7},
                             "timings_s": {"total": 1.0}}]} for _ in range(2))
    b["operations"][0]["smoothing"].update(build_time_s=0.3, solve_time_s=2.0)
    b["operations"][0]["timings_s"]["total"] = 5.0
    assert cp.compare_values(a, b, 1e-9, 0.0) == []
    b["operations"][0]["smoothing"]["iterations"] = 8
    assert [d["path"] for d in cp.compare_values(a, b, 1e-9, 0.0)] == [("operations", 0, "smoothing", "iterations")]


@pytest.mark.parametrize("rel, ok", [(1e-12, True), (1e-6, False)])
def test_metric_within_relative_tolerance(rel, ok):
    d = cp.compare_values(_plan(), _plan(a_jerk_max=3.0e4 * (1 + rel)), 1e-9, 0.0)
    assert len(d) == 1 and d[0]["path"] == ("metrics", "a_jerk_max") and d[0]["ok"] is ok


def test_changed_status_or_reason_is_a_difference():
    b = _plan()
    b["status"], b["reasons"] = "infeasible", ["2 poses still collide after avoidance"]
    d = cp.compare_values(_plan(), b, 1e-9, 0.0)
    assert {x["path"] for x in d} == {("status",), ("reasons",)} and not any(x["ok"] for x in d)


def test_missing_metric_key_is_a_difference():
    b = _plan()
    del b["metrics"]["cycle_time_s"]
    d = cp.compare_values(_plan(), b, 1e-9, 0.0)
    assert d[0]["path"] == ("metrics", "cycle_time_s") and not d[0]["ok"]


def test_pose_arrays_absolute_near_zero_relative_above_one():
    a = [[0.0, 200.0]]
    near_zero = cp.compare_plans(_job(_plan(), a), _job(_plan(), [[1e-13, 200.0]]), 1e-9, 0.0, 1e-9)
    assert near_zero and near_zero[0]["ok"]
    far = cp.compare_plans(_job(_plan(), a), _job(_plan(), [[0.0, 200.0 + 1e-6]]), 1e-9, 0.0, 1e-9)
    assert far and not far[0]["ok"] and far[0]["path"][0] == "joints"


def test_pose_count_change_is_a_difference():
    d = cp.compare_plans(_job(_plan(), [[0.0, 1.0]]), _job(_plan(), [[0.0, 1.0], [0.0, 1.0]]),
                         1e-9, 0.0, 1e-9)
    assert d and not d[0]["ok"] and "shape" in d[0]["before"]


def test_key_only_the_new_tree_writes_is_a_difference_unless_added_keys_are_allowed():
    b = _plan()
    b["metrics"]["new_metric_mm"] = 1.0
    strict = cp.compare_values(_plan(), b, 1e-9, 0.0)
    assert len(strict) == 1 and not strict[0]["ok"]
    lenient = cp.compare_values(_plan(), b, 1e-9, 0.0, added_ok=True)
    assert len(lenient) == 1 and lenient[0]["ok"] and lenient[0]["added"]
    removed = cp.compare_values(b, _plan(), 1e-9, 0.0, added_ok=True)
    assert len(removed) == 1 and not removed[0]["ok"]
