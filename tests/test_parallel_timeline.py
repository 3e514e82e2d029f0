"""orient_opt.parallel.timeline: which process ran each task and stage, and when."""

import os

import pytest

from orient_opt import parallel
from orient_opt.parallel import timeline


def _busy(x):
    s = 0
    for k in range(20_000 * (x + 1)):
        s += k * k
    return os.getpid()


def test_nothing_is_kept_outside_a_recording():
    with timeline.span("outside"):
        pass
    timeline.task("t", 1, 0.0, 1.0, 0.5)
    with timeline.record() as tl:
        pass
    assert tl.events == []
    assert not timeline.active()


def test_serial_tasks_are_recorded_in_this_process_in_order():
    with timeline.record() as tl:
        parallel.serial().map(_busy, [0, 1, 2], label="busy")
    tasks = [e for e in tl.events if e.kind == "task"]
    assert [e.name for e in tasks] == ["_busy:busy[0]", "_busy:busy[1]", "_busy:busy[2]"]
    assert {e.pid for e in tasks} == {os.getpid()}
    assert all(a.end <= b.start for a, b in zip(tasks, tasks[1:]))
    assert all(e.cpu is not None and e.cpu >= 0 for e in tasks)


def test_pool_tasks_carry_the_process_that_ran_them_and_lie_inside_the_recording():
    with parallel.ProcessExecutor(2) as ex, timeline.record() as tl:
        start = timeline.clock()
        pids = ex.map(_busy, list(range(6)), label=[f"item{k}" for k in range(6)])
        end = timeline.clock()
    tasks = {e.name: e for e in tl.events if e.kind == "task"}
    assert set(tasks) == {f"_busy:item{k}" for k in range(6)}
    for k, pid in enumerate(pids):
        e = tasks[f"_busy:item{k}"]
        assert e.pid == pid                     # the process the task itself reported
        assert start <= e.start <= e.end <= end
    assert any(pid != os.getpid() for pid in pids)


def test_a_submitted_task_is_recorded_once_with_its_label():
    with parallel.ProcessExecutor(2) as ex, timeline.record() as tl:
        t = ex.submit(_busy, 3, label="long")
        pid = t.result()
        t.result()
    tasks = [e for e in tl.events if e.kind == "task"]
    assert [(e.name, e.pid) for e in tasks] == [("_busy:long", pid)]
    assert pid != os.getpid()


def test_a_plan_records_every_stage_in_this_process(tmp_path):
    from orient_opt.planner import plan
    from orient_opt.suite import load_case_job, load_suite
    case = next(c for c in load_suite() if c["job"].endswith("demo_saddle_ac.toml"))
    job = load_case_job(case, quick=True)
    with timeline.record() as tl:
        p = plan(job, workers=1)
        p.write(tmp_path / "out", report=False)
    from orient_opt.planner.run import _Stages
    stages = [e.name for e in tl.events if e.kind == "stage"]
    assert set(stages) == set(_Stages.NAMES)
    assert {e.pid for e in tl.events} == {os.getpid()}
    steps = {e.name for e in tl.events if e.kind == "step"}
    assert {"write: program", "write: output set", "smoothing solve"} <= steps


@pytest.mark.parametrize("kind", ["stage", "step"])
def test_a_span_ends_when_its_block_raises(kind):
    with timeline.record() as tl:
        with pytest.raises(ValueError):
            with timeline.span("boom", kind):
                raise ValueError("x")
    assert [(e.name, e.kind) for e in tl.events] == [("boom", kind)]
