"""The planner's gate between a plan and its G-code: the final verification counts
what collides, a count makes the plan infeasible with a reason, and an infeasible plan
is never written as a program unless asked (then its header says why).

One small planned job (the demo at a coarse scallop and a small size) is planned once
per process and shared; collisions are made by construction, by pushing poses into the
part along the tool axis."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from orient_opt import plan as run_plan
from orient_opt.errors import PostError
from orient_opt.planner import evaluate, run
from orient_opt.planner.collide import Collider, load_part
from orient_opt.planner.frame import Frame
from orient_opt.planner.stages import operation_of_job
from orient_opt.suite import load_case_job, load_suite


@functools.lru_cache(maxsize=None)
def _planned_demo():
    # once per process, not per module: mutmut's forked runs of one mutant each inherit
    # it from its clean run instead of planning again
    case = next(c for c in load_suite() if c["job"].startswith("demo"))
    job = load_case_job(case, overrides={"surface": {"params": {"size": 30.0, "height": 3.0}},
                                         "toolpath": {"scallop_height": 0.3}})
    p = run_plan(job, workers=1)   # the serial path: the same plan, no worker processes per mutant
    assert p.status == "ok", p.reasons
    frame = Frame.of_job(job)
    op = operation_of_job(job, frame)
    collider = Collider.build(load_part(job, op.surface), op.tool, op.machine, frame, job.spec.collision)
    return p, collider


@pytest.fixture(scope="module")
def demo():
    p, collider = _planned_demo()
    return {"plan": p, "collider": collider}


def _pushed(p, idx, depth):
    """The plan's tips with poses ``idx`` moved ``depth`` mm into the part along the axis."""
    tips = np.array(p.tip)
    tips[idx] -= depth * np.asarray(p.tool_axes)[idx]
    return tips


def _verify(demo, tips, **kw):
    p = demo["plan"]
    return evaluate.verify(demo["collider"], tips, p.tool_axes, p.joints, p.retract_before, p.inserted, **kw)


def test_verification_of_the_clean_plan_counts_nothing_and_samples_its_clearance(demo, monkeypatch):
    p = demo["plan"]
    monkeypatch.setattr(evaluate, "CLEARANCE_POSES", 40)
    ver = _verify(demo, p.tip)
    assert ver.counts["collisions"] == 0 and ver.counts["collision_moves"] == 0 and ver.poses == []
    # the clearance series: every k-th planned (not inserted) pose from the first, k the
    # largest stride leaving at least CLEARANCE_POSES of them
    idx = np.asarray(ver.clearance_index)
    planned = np.flatnonzero(~np.asarray(p.inserted))
    k = max(1, len(planned) // evaluate.CLEARANCE_POSES)
    assert len(planned) > evaluate.CLEARANCE_POSES
    np.testing.assert_array_equal(idx, planned[::k])
    assert ver.counts["min_clearance_mm"] == pytest.approx(min(ver.clearance_mm))
    assert ver.counts["min_clearance_mm"] > 0
    assert set(ver.clearance_components) == set(demo["collider"].components)
    for v in ver.clearance_components.values():
        assert len(v) == len(idx)


def test_verification_counts_exactly_the_poses_pushed_into_the_part(demo):
    p = demo["plan"]
    idx = np.array([3, 40, 41, len(p.joints) - 2])
    ver = _verify(demo, _pushed(p, idx, 2.0))
    assert ver.counts["collisions"] == len(idx)
    assert sorted({e["index"] for e in ver.poses}) == idx.tolist()
    assert all(e["component"] in demo["collider"].components for e in ver.poses)
    assert sum(ver.after.values()) >= len(idx)


def test_verification_reports_the_moves_it_is_given_or_checks_them(demo):
    p = demo["plan"]
    assert _verify(demo, p.tip, colliding_moves=7).counts["collision_moves"] == 7
    assert _verify(demo, p.tip, colliding_moves=0).counts["collision_moves"] == 0
    # checked when not given: joints pushed into the part (the moves into and out of them)
    joints = np.array(p.joints)
    joints[40:43, 2] -= 3.0
    ver = evaluate.verify(demo["collider"], p.tip, p.tool_axes, joints, p.retract_before, p.inserted)
    assert ver.counts["collision_moves"] >= 2


def test_a_given_pose_report_is_used_instead_of_checking_again(demo):
    p = demo["plan"]
    idx = np.array([5, 6])
    rep = demo["collider"].check(_pushed(p, idx, 2.0), p.tool_axes, distances=False)
    ver = _verify(demo, p.tip, pose_report=rep)
    assert ver.counts["collisions"] == 2


def test_verification_samples_every_planned_pose_when_there_are_fewer_than_its_budget(demo, monkeypatch):
    p = demo["plan"]
    planned = np.flatnonzero(~np.asarray(p.inserted))
    monkeypatch.setattr(evaluate, "CLEARANCE_POSES", len(planned) + 5)
    ver = _verify(demo, p.tip)
    np.testing.assert_array_equal(ver.clearance_index, planned)


def test_the_clearance_of_a_colliding_plan_is_the_exact_distance_check_of_its_samples(demo, monkeypatch):
    # every planned pose sampled, two of them pushed into the part past the cutter: the
    # series is the checker's distance query of those poses (contacts off: a colliding
    # body at clearance 0, not at its penetration depth)
    p = demo["plan"]
    planned = np.flatnonzero(~np.asarray(p.inserted))
    monkeypatch.setattr(evaluate, "CLEARANCE_POSES", len(planned))
    tips = _pushed(p, planned[[10, 30]], 15.0)
    ver = _verify(demo, tips)
    axes = np.asarray(p.tool_axes)
    want = demo["collider"].check(tips[planned], axes[planned], distances=True, contacts=False)
    np.testing.assert_array_equal(ver.clearance_mm, want.min_clearance())
    assert ver.counts["min_clearance_mm"] == np.nanmin(want.min_clearance()) == 0
    deep = demo["collider"].check(tips[planned], axes[planned], distances=True, contacts=True)
    assert np.nanmin(deep.min_clearance()) < 0                 # the depth would count with contacts
    for k, name in enumerate(want.components):
        np.testing.assert_array_equal(ver.clearance_components[name], want.clearance[:, k])


def test_verification_lists_each_colliding_component_of_the_first_200_colliding_poses(demo):
    p = demo["plan"]
    idx = np.arange(5, 5 + 205)
    assert len(p.joints) > idx[-1]
    tips = _pushed(p, idx, 2.0)
    ver = _verify(demo, tips)
    rep = demo["collider"].check(tips, p.tool_axes, distances=False)
    assert ver.counts["collisions"] == 205
    want = [{"index": int(i), "pass": None, "component": name, "clearance_mm": None, "resolved": False}
            for i in idx[:200] for k, name in enumerate(rep.components) if rep.in_collision[i, k]]
    assert ver.poses == want


def test_no_collider_verifies_nothing():
    ver = evaluate.verify(None, np.zeros((3, 3)), np.tile([0, 0, 1.0], (3, 1)), np.zeros((3, 5)),
                          np.zeros(3, bool), np.zeros(3, bool))
    assert ver.counts == {"collisions": 0, "collision_moves": 0, "min_clearance_mm": None}


@pytest.mark.parametrize("counts, n", [({"collisions": 0, "collision_moves": 0}, 0),
                                       ({"collisions": 4, "collision_moves": 0}, 1),
                                       ({"collisions": 0, "collision_moves": 1}, 1),
                                       ({"collisions": 2, "collision_moves": 3}, 2)])
def test_every_collision_count_is_a_reason(counts, n):
    reasons = run._collision_reasons(counts)
    assert len(reasons) == n
    if counts["collisions"]:
        assert f"{counts['collisions']} poses" in reasons[0]
    if counts["collision_moves"]:
        assert f"{counts['collision_moves']} moves" in reasons[-1]


def test_unreachable_poses_are_a_reason_naming_them():
    assert run._unreachable_reasons(np.zeros(5, bool)) == []
    r = run._unreachable_reasons(np.array([False, True, False, True, True, True, True, True, True]))
    assert len(r) == 1 and r[0].startswith("7 poses") and "[1, 3, 4, 5, 6]" in r[0]


@pytest.fixture
def infeasible(demo):
    return dataclasses.replace(demo["plan"], status="infeasible", reasons=["3 poses still collide after avoidance"])


def test_an_infeasible_plan_renders_no_program(infeasible):
    with pytest.raises(PostError, match="infeasible.*3 poses still collide"):
        infeasible.program()
    with pytest.raises(PostError):
        infeasible.program("fanuc-g43.4")


def test_an_infeasible_program_written_on_request_says_why_in_its_header(infeasible, demo):
    text, ext = infeasible.program(allow_infeasible=True)
    assert "INFEASIBLE PLAN: 3 poses still collide after avoidance" in text
    clean, ext_ok = demo["plan"].program()
    assert "INFEASIBLE" not in clean and ext == ext_ok


def test_another_dialect_renders_the_same_poses_in_its_own_words(demo):
    from orient_opt.post import get_dialect
    from orient_opt.replay.gcode import read_motion
    p = demo["plan"]
    own, _ = p.program()
    other = "fanuc-g43.4" if p.dialect != "fanuc-g43.4" else "linuxcnc-joint"
    text, ext = p.program(other)
    assert ext == get_dialect(other).extension and text != own
    letters = tuple(p.machine.axis_names)
    feeds = [b for b in read_motion(text, other, letters) if not b.rapid and b.space == "work"]
    assert len(feeds) > 0.3 * len(p.joints)


def test_writing_an_infeasible_plan_leaves_no_program(infeasible, tmp_path):
    written = infeasible.write(tmp_path, report=False)
    assert "program" not in written and set(written) == {"plan.json", "toolpath.csv"}
    assert not list(tmp_path.glob("program.*"))
    assert (tmp_path / "plan.json").read_text().count('"infeasible"') >= 1


def test_writing_a_clean_plan_or_an_infeasible_one_on_request_writes_its_program(demo, infeasible, tmp_path):
    w = demo["plan"].write(tmp_path / "ok", report=False)
    assert w["program"].exists() and "INFEASIBLE" not in w["program"].read_text()
    w = infeasible.write(tmp_path / "forced", allow_infeasible=True, report=False)
    assert "INFEASIBLE PLAN" in w["program"].read_text()
    assert w["plan.json"].exists() and w["toolpath.csv"].exists()


def test_writing_in_another_dialect_writes_that_dialects_program(demo, tmp_path):
    from orient_opt.post import get_dialect
    other = "fanuc-g43.4" if demo["plan"].dialect != "fanuc-g43.4" else "linuxcnc-joint"
    w = demo["plan"].write(tmp_path, dialect=other, report=False)
    assert w["program"].name == f"program.{get_dialect(other).extension}"
    assert w["program"].read_text() == demo["plan"].program(other)[0]


def test_writing_a_plan_with_its_report_lists_the_report_files(demo, tmp_path):
    w = demo["plan"].write(tmp_path)
    assert {"report.html", "report_data.npz"} <= set(w)
    assert all(w[k].exists() for k in ("report.html", "report_data.npz"))


# ---------------------------------------------------------- what the gate hands the posts
def test_an_infeasible_plans_program_data_is_refused_by_default(infeasible):
    with pytest.raises(PostError, match="infeasible"):
        infeasible.program_data()


def test_the_program_data_names_the_plans_tool_and_its_gauge_length(demo):
    from orient_opt.planner.plan import _tool_description
    p = demo["plan"]
    data = p.program_data()
    assert data.tool == _tool_description(p.tool) and "gauge 60" in data.tool
    assert data.tool_length == p.tool.gauge_length == 60.0


def test_a_tool_without_a_gauge_length_is_written_with_length_zero(demo):
    data = dataclasses.replace(demo["plan"], tool="probe").program_data()
    assert data.tool == "probe" and data.tool_length == 0.0


def test_the_program_data_carries_the_plans_program_options(demo):
    p = demo["plan"]
    data = p.program_data()
    assert p.program_options
    for k, v in p.program_options.items():
        assert getattr(data, k) == v, k


def test_a_block_feeds_program_option_does_not_replace_the_plans_block_feeds(demo):
    p = demo["plan"]
    data = dataclasses.replace(p, program_options=dict(p.program_options, block_feeds=np.full(
        len(p.joints) - 1, 10.0))).program_data()
    assert data.block_feeds is None and data.feed_mm_min == p.feed_mm_min


def test_the_header_metrics_are_the_plans_scalar_metrics(demo):
    p = dataclasses.replace(demo["plan"], metrics={"cycle_time_s": 12.5, "collisions": 0,
                                                   "min_clearance_mm": None, "links": {"lift": 2}})
    assert p.program_data().header_metrics == {"cycle_time_s": 12.5, "collisions": 0}


def _with_block_feeds(p, changes, **kw):
    bf = np.array(p.block_feeds, float)
    for i, f in changes.items():
        bf[i] = f
    return dataclasses.replace(p, block_feeds=bf, **kw)


def test_a_lowered_block_feed_is_written_and_the_others_stay_at_the_cut_feed(demo):
    p = demo["plan"]
    data = _with_block_feeds(p, {20: 400.0}).program_data()
    want = np.full(len(p.joints) - 1, p.feed_mm_min)
    want[20] = 400.0
    np.testing.assert_array_equal(data.block_feeds, want)
    assert data.feed_mm_min == p.feed_mm_min


def test_a_block_faster_than_the_cut_feed_sets_the_programs_feed(demo):
    p = demo["plan"]
    data = _with_block_feeds(p, {30: 1.5 * p.feed_mm_min}).program_data()
    assert data.feed_mm_min == 1.5 * p.feed_mm_min
    assert data.block_feeds[30] == 1.5 * p.feed_mm_min and data.block_feeds[0] == p.feed_mm_min


def test_rapid_blocks_take_the_programs_feed(demo):
    p = demo["plan"]
    data = _with_block_feeds(p, {10: np.inf, 20: 400.0}).program_data()
    assert data.block_feeds[10] == p.feed_mm_min and data.block_feeds[20] == 400.0


def test_a_plan_of_rapid_blocks_only_is_written_at_its_own_feed(demo):
    # a feed below 1 mm/min (valid: feed_mm_min > 0) is kept, not raised to any floor
    p = demo["plan"]
    every = {i: np.inf for i in range(len(p.joints) - 1)}
    data = _with_block_feeds(p, every, feed_mm_min=0.5).program_data()
    assert data.feed_mm_min == 0.5 and data.block_feeds is None


def test_link_lifts_and_traverses_are_the_programs_rapids_except_at_a_retract(demo):
    from orient_opt.links import CUT, LIFT, TRAVERSE
    p = demo["plan"]
    moves = np.full(len(p.joints), CUT)
    moves[[100, 101, 102]] = LIFT, TRAVERSE, LIFT
    assert p.retract_before[0]
    moves[0] = LIFT                                 # the start is approached from above
    data = dataclasses.replace(p, moves=moves).program_data()
    assert np.flatnonzero(data.rapid_before).tolist() == [100, 101, 102]


def test_each_later_tool_is_a_tool_call_with_its_machine_and_gauge_length(demo):
    p = demo["plan"]
    rb = np.array(p.retract_before)
    rb[[300, 600]] = True
    m2, m3 = p.machine.with_(tool_length=45.0), p.machine.with_(tool_length=80.0)
    first = p.tool_changes[0]
    later = [{"pose": 300, "operation": 1, "tool_number": 2, "tool": "FlatEnd D4 gauge 45 mm", "tool_length": 45.0},
             {"pose": 600, "operation": 2, "tool_number": 7, "tool": "BallEnd D8 gauge 80 mm", "tool_length": 80.0}]
    q = dataclasses.replace(p, retract_before=rb, tool_changes=(first, *later),
                            _machines=(p.machine, m2, m3), _gauges=(60.0, 45.0, 80.0))
    from orient_opt.post.program import ToolCall
    assert q.program_data().tool_changes == (
        ToolCall(pose=300, tool_number=2, tool="FlatEnd D4 gauge 45 mm", tool_length=45.0, machine=m2),
        ToolCall(pose=600, tool_number=7, tool="BallEnd D8 gauge 80 mm", tool_length=80.0, machine=m3))
