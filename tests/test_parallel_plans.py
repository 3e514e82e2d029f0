"""Plans are the same at 1 and 2 workers and on a two-worker local Dask cluster:
every suite job the test run covers (quick sizes), every value of plan.json and every
element of the pose arrays within 1e-12 (full sizes: benchmarks/parallel_equality.py)."""

from pathlib import Path

import pytest

from orient_opt import parallel
from orient_opt.parallel.compare import plan_differences
from orient_opt.planner import plan
from orient_opt.suite import load_case_job, load_suite

from parallel_cluster import local_cluster

CASES = [c for c in load_suite() if not c.get("full_only") and c.get("in_tests", True)]


@pytest.fixture(scope="module")
def cluster():
    with local_cluster(2) as address:
        yield address


@pytest.fixture(scope="module")
def pool():
    with parallel.ProcessExecutor(2) as ex:
        yield ex


@pytest.mark.parametrize("case", CASES, ids=lambda c: Path(c["job"]).stem)
def test_plan_is_the_same_on_one_and_two_workers_and_the_cluster(case, pool, cluster):
    job = load_case_job(case, quick=True)
    serial = plan(job, workers=1)
    two = plan(job, executor=pool)
    assert pool.tasks > 0                       # the work did go to the pool
    assert plan_differences(serial, two) == []
    on_cluster = plan(job, cluster=cluster)
    assert plan_differences(serial, on_cluster) == []


def test_compare_finds_a_changed_joint():
    import dataclasses

    import numpy as np
    job = load_case_job(CASES[0], quick=True)
    a = plan(job, workers=1)
    j = np.array(a.joints)
    j[len(j) // 2, 3] += 1e-9
    assert any(d.startswith("joints") for d in plan_differences(a, dataclasses.replace(a, joints=j)))


def test_a_uniform_baseline_that_cannot_be_made_is_an_error_entry_at_one_and_two_workers(pool, monkeypatch):
    from orient_opt.errors import ToolpathError
    from orient_opt.planner import baselines

    def refuse(op, **kw):           # the baselines make only the uniform baseline's toolpath
        assert kw.get("strategy") == "uniform"
        raise ToolpathError("uniform: refused by the test")

    # (a pool process forked for the plan's shared checker inherits the patch)
    monkeypatch.setattr(baselines, "make_toolpath", refuse)
    job = load_case_job(CASES[0], quick=True, overrides={"toolpath": {"scallop_height": 0.3}})
    serial = plan(job, workers=1)
    assert serial.baselines["uniform"] == {"error": "uniform: refused by the test"}
    assert list(serial.baselines) == ["normals", "moving-average", "uniform"]
    assert plan_differences(serial, plan(job, executor=pool)) == []


def test_a_cached_step_mesh_warns_as_its_first_read_did():
    import warnings

    from orient_opt.io import step
    path = Path(__file__).resolve().parents[1] / "meshes" / "impeller.step"
    with warnings.catch_warnings(record=True) as first:
        warnings.simplefilter("always")
        step.read_step_mesh(path, 0.05)
    with warnings.catch_warnings(record=True) as again:
        warnings.simplefilter("always")
        step.read_step_mesh(path, 0.05)
    assert [str(w.message) for w in again] == [str(w.message) for w in first]


def test_the_metrics_measured_in_parts_are_the_whole_measurement_key_for_key():
    """The plan's and each baseline's metrics, measured as parts (surface measures,
    motion, collisions, controller) and joined, equal one ``method_metrics`` call on the
    same poses: the same values and the same key order (plan.json's bytes)."""
    from orient_opt.feed import schedule_with_breaks
    from orient_opt.planner import evaluate, run
    from orient_opt.planner.frame import Frame
    from orient_opt.planner.stages import operation_of_job
    job = load_case_job(CASES[0], quick=True)
    p, collider = run.plan_and_collider(job, workers=1)
    op = operation_of_job(job, Frame.of_job(job))

    def whole(poses_joints, tips, axes, breaks, toolpath, collision, schedule):
        return evaluate.method_metrics(op, poses_joints, tips, axes, breaks, toolpath=toolpath,
                                       collision=collision, schedule=schedule)

    counts = {k: p.metrics[k] for k in ("collisions", "collision_moves", "min_clearance_mm")}
    sched = schedule_with_breaks(op.machine, p.joints, p.tip, op.feed.feed_mm_min, p.retract_before)
    tp = p.baseline_poses["normals"].toolpath               # the plan's CC toolpath (its poses densified)
    expect = whole(p.joints, p.tip, p.tool_axes, p.retract_before, tp, counts, sched)
    assert list(p.metrics.items()) == list(expect.items())
    for name, poses in p.baseline_poses.items():
        counts = evaluate._collision_counts(collider, poses)
        sched = schedule_with_breaks(op.machine, poses.joints, poses.tips, op.feed.feed_mm_min, poses.breaks)
        expect = whole(poses.joints, poses.tips, poses.tool_axes, poses.breaks, poses.toolpath, counts, sched)
        assert list(p.baselines[name].items()) == list(expect.items()), name
