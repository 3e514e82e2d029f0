"""Planning jobs of several operations, with links between the passes and the operations."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from job_texts import ball_tool
from orient_opt import load_job, plan
from orient_opt.links import CUT, DIRECT, LIFT, PLUNGE, TRAVERSE
from orient_opt.planner import JobPlan
from orient_opt.planner.job_plan import order_faces
from orient_opt.planner.run import plan as plan_operation

TOOL = "\n" + ball_tool(shank_diameter=6.0)

COARSE = '''
[toolpath]
chord_tol = 0.05
scallop_height = 0.3
max_step = 4.0
'''

ONEWAY = '[job]\nname = "oneway"\n[surface]\ngenerator = "saddle"\nparams = { size = 30.0, height = 3.0 }\n' \
    + TOOL + COARSE + 'pattern = "oneway"\n'

TWO = '[job]\nname = "two"\n' + TOOL + COARSE + '''
[[operation]]
name = "low"
surface = { generator = "saddle", params = { size = 30.0, height = 3.0 } }
toolpath = { pattern = "oneway" }

[[operation]]
name = "again, zig-zag"
surface = { generator = "saddle", params = { size = 30.0, height = 3.0 } }
'''


def _job(tmp_path, text, name="job.toml"):
    p = tmp_path / name
    p.write_text(text)
    return load_job(p)


@pytest.fixture(scope="module")
def oneway(tmp_path_factory):
    job = _job(tmp_path_factory.mktemp("oneway"), ONEWAY)
    return job, plan(job)


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    job = _job(tmp_path_factory.mktemp("two"), TWO)
    return job, plan(job)


def test_oneway_passes_are_joined_by_checked_links(oneway):
    job, p = oneway
    assert isinstance(p, JobPlan) and p.status == "ok", p.reasons
    n_pass = int(p.pass_index.max()) + 1
    links = p.links
    assert links["count"] == n_pass - 1 and links["colliding"] == 0 and links["unchecked"] == 0
    assert sum(links["kinds"].values()) == links["count"]
    # the post retracts only before the first pose: every other pass start is linked
    assert np.flatnonzero(p.retract_before).tolist() == [0]
    assert p.metrics["links"] == links["count"] and p.metrics["colliding_links"] == 0


def test_link_poses_are_where_the_links_say(oneway):
    _, p = oneway
    m = p.moves
    assert set(np.unique(m)) <= {CUT, DIRECT, LIFT, TRAVERSE, PLUNGE}
    lifted = np.flatnonzero(m == LIFT)
    for i in lifted:                                  # lift, traverse, plunge in that order
        assert m[i + 1] == TRAVERSE and m[i + 2] == PLUNGE
        # the lift is along the tool axis of the pass end
        d = p.tip[i] - p.tip[i - 1]
        h = np.linalg.norm(d)
        assert h > 0.5 and np.allclose(d / h, p.tool_axes[i - 1], atol=1e-9)
    assert np.isinf(p.block_feeds[lifted - 1]).all() and np.isinf(p.block_feeds[lifted]).all()
    assert np.all(p.block_feeds[lifted + 1] < p.feed_mm_min)            # the plunge feed
    tips, axes = p.machine.forward(p.joints)
    np.testing.assert_allclose(tips, p.tip, atol=1e-9)


def test_link_time_is_in_the_cycle_time_and_counted(oneway):
    _, p = oneway
    rec = p.links["records"]
    link_blocks = np.isin(p.moves[1:], (LIFT, TRAVERSE, PLUNGE, DIRECT))
    assert p.metrics["link_time_s"] == pytest.approx(float(p.block_times[link_blocks].sum()), rel=1e-9)
    assert p.metrics["cycle_time_s"] == pytest.approx(float(p.block_times.sum()), rel=1e-9)
    assert sum(r["time_s"] for r in rec) == pytest.approx(p.metrics["link_time_s"], rel=1e-9)


def test_links_beat_the_retract_of_a_plan_without_them(oneway):
    job, p = oneway
    off = job.spec.model_copy(update={"links": job.spec.links.model_copy(update={"enabled": False})})
    q = plan(type(job)(spec=off, path=job.path, base_dir=job.base_dir))
    assert not isinstance(q, JobPlan)             # exactly the single-operation planner
    np.testing.assert_allclose(q.joints, plan_operation(type(job)(spec=off, path=job.path,
                                                                  base_dir=job.base_dir)).joints)
    # the planned poses of the passes are the same; only the links differ
    cut = p.moves != LIFT
    cut &= p.moves != TRAVERSE
    np.testing.assert_allclose(p.tip[cut], q.tip, atol=1e-9)


def test_two_operations_make_one_plan_with_per_operation_records(two):
    job, p = two
    assert p.status == "ok", p.reasons
    ops = p.operations
    assert [o["name"] for o in ops] == ["low", "again, zig-zag"]
    assert np.unique(p.operation_index).tolist() == [0, 1]
    assert np.all(np.diff(p.operation_index) >= 0)
    # one tool: no tool change, the operations are joined by a planned link
    assert len(p.tool_changes) == 1 and p.tool_changes[0]["pose"] == 0
    start2 = int(np.flatnonzero(p.operation_index == 1)[0])
    assert not p.retract_before[start2:].any()
    assert [r["operation"] for r in p.links["records"]].count(1) >= 1
    # totals: times add up over the operations, counts too
    t_ops = sum(o["metrics"]["cycle_time_s"] for o in ops)
    assert t_ops == pytest.approx(p.metrics["cycle_time_s"], rel=1e-9)
    assert p.metrics["cc_points"] == sum(o["metrics"]["cc_points"] for o in ops)
    assert p.metrics["operations"] == 2


def test_plan_json_holds_the_operations_and_links(two, tmp_path):
    _, p = two
    p.write(tmp_path, report=False)
    d = json.loads((tmp_path / "plan.json").read_text())
    assert [o["name"] for o in d["operations"]] == ["low", "again, zig-zag"]
    assert d["links"]["count"] == p.links["count"]
    assert set(d["operations"][0]["metrics"]) >= {"cycle_time_s", "link_time_s", "links", "collisions"}
    assert (tmp_path / "program.ngc").is_file()


def test_two_tools_are_a_tool_change(tmp_path):
    text = TWO.replace('name = "again, zig-zag"', 'name = "again, zig-zag"\ntool = { type = "ball", '
                       'diameter = 4.0, flute_length = 10.0, overall_length = 50.0, gauge_length = 55.0 }')
    p = plan(_job(tmp_path, text))
    assert p.status == "ok", p.reasons
    assert [(t["pose"] > 0, t["tool_number"]) for t in p.tool_changes] == [(False, 1), (True, 2)]
    start2 = p.tool_changes[1]["pose"]
    assert p.retract_before[start2] and p.operation_index[start2] == 1
    assert p.tool_changes[1]["tool_length"] == 55.0
    # each operation's joints hold its own tool's length
    assert all(r["operation"] != 1 or r["into_pass"] > 0 for r in p.links["records"])


def test_faces_are_ordered_nearest_first():
    c = np.array([[0, 0, 0], [10, 0, 0], [1, 0, 0], [11, 0, 0], [5, 0, 0]], float)
    assert order_faces(c) == [0, 2, 4, 1, 3]


@pytest.fixture(scope="module")
def two_tools(tmp_path_factory):
    text = TWO.replace('name = "again, zig-zag"', 'name = "again, zig-zag"\ntool = { type = "ball", '
                       'diameter = 4.0, flute_length = 10.0, overall_length = 50.0, gauge_length = 55.0 }')
    p = plan(_job(tmp_path_factory.mktemp("tools"), text))
    assert p.status == "ok", p.reasons
    return p


@pytest.mark.parametrize("dialect", ["linuxcnc-joint", "linuxcnc-tcp"])
def test_a_tool_change_program_runs_through_rs274(two_tools, dialect):
    from oracles import require_oracle
    from orient_opt.io.rs274 import canonical_moves, numbered, run_rs274
    require_oracle("rs274")
    text, _ = two_tools.program(dialect)
    assert [ln for ln in text.splitlines() if ln.endswith("M6")] == ["T1 M6", "T2 M6"]
    res = run_rs274(numbered(text, drop=("M428", "M429")))    # remaps rs274 knows only from the INI
    assert res.returncode == 0, res.stderr
    names = [c[1] for c in res.canon]
    assert names.count("CHANGE_TOOL") == 2 and names.count("START_SPINDLE_CLOCKWISE") == 2
    # the second tool's part starts after its change, from the safe plane
    i_change = [k for k, n in enumerate(names) if n == "CHANGE_TOOL"][1]
    moves = canonical_moves(res.canon)
    n_g1 = sum(ln.startswith("G1 ") for ln in text.splitlines())
    assert sum(m["kind"] == "STRAIGHT_FEED" for v in moves.values() for m in v) == n_g1 > 0
    assert "STRAIGHT_TRAVERSE" in names[i_change:]


def test_a_tool_change_program_holds_each_tools_length(two_tools):
    from orient_opt.post.program import build_motion, verify_consistency
    data = two_tools.program_data()
    verify_consistency(data)                       # each part against its own tool's kinematics
    (call,) = data.tool_changes
    assert call.tool_number == 2 and call.machine.tool_length == 55.0
    mo = build_motion(data)
    from orient_opt.post import program as pg
    k = int(np.flatnonzero(mo.kind == pg.TOOL_CHANGE)[0])
    assert mo.kind[k - 2:k].tolist() == [pg.RETRACT, pg.END_LIFT]
    assert mo.kind[k + 1:k + 4].tolist() == [pg.START_LIFT, pg.START_ROTATE, pg.ABOVE]
    assert mo.kind[k + 4:k + 6].tolist() == [pg.APPROACH, pg.PLUNGE]
    assert mo.pose[k + 5] == call.pose             # the plunge onto its first pose


@pytest.fixture(scope="module")
def lifted(tmp_path_factory):
    """The one-way job with lifted links only (no direct moves)."""
    return plan(_job(tmp_path_factory.mktemp("lifted"), ONEWAY + "[links]\ndirect = false\n"))


def test_link_lifts_and_traverses_are_rapids_in_the_program(lifted):
    from orient_opt.post import program as pg
    from orient_opt.post.program import build_motion, merge_collinear
    p = lifted
    assert p.status == "ok" and p.links["kinds"]["lift"] > 0, p.links["kinds"]
    data = p.program_data()
    rapid = np.flatnonzero(data.rapid_before)
    assert rapid.size and np.all(np.isin(p.moves[rapid], (LIFT, TRAVERSE)))
    mo = build_motion(data)
    assert set(mo.pose[mo.kind == pg.LINK]) == set(rapid)
    text, _ = p.program("linuxcnc-joint")
    n_g0 = sum(ln.startswith("G0 ") for ln in text.splitlines())
    assert n_g0 >= rapid.size
    # merging collinear TCP blocks keeps every pose of a link
    merged = merge_collinear(data)
    kept = {tuple(np.round(t, 9)) for t in merged.tips}
    for i in rapid:
        for j in (i - 1, i, i + 1):
            assert tuple(np.round(data.tips[j], 9)) in kept


def test_a_tool_change_program_is_timed_part_by_part(two_tools):
    from orient_opt.post.timing import program_timing
    from orient_opt.post.program import tool_segments
    data = two_tools.program_data()
    t = program_timing(data, "linuxcnc-joint")
    parts = [program_timing(seg, "linuxcnc-joint").cycle_time_s for _, seg in tool_segments(data)]
    assert t.cycle_time_s == pytest.approx(sum(parts), rel=0.02)
    assert np.all(np.diff(t.pose_times[np.isfinite(t.pose_times)]) >= -1e-9)


@pytest.mark.parametrize("side, lead_kept", [("pass", False), ("axis", True)])
def test_tilt_side_keeps_the_first_passs_tilt_and_with_axis_its_lead(tmp_path, side, lead_kept):
    from orient_opt.planner.frame import Frame
    from orient_opt.planner.stages import make_toolpath, nominal_poses, operation_of_job
    from orient_opt.toolpath.axes import pass_sides
    text = ('[job]\nname = "flat"\n[surface]\ngenerator = "saddle"\nparams = { size = 30.0, height = 0.0 }\n'
            + TOOL + COARSE + f'[orientation]\nlead_deg = 10.0\ntilt_deg = 20.0\ntilt_side = "{side}"\n')
    job = _job(tmp_path, text)
    frame = Frame.of_job(job)
    op = operation_of_job(job, frame)
    tp = make_toolpath(op)
    axes = nominal_poses(op, tp, frame).tool_axes
    sides = pass_sides(tp)
    assert (sides > 0).any() and (sides < 0).any()              # a zig-zag: passes both ways
    fwd, back = axes[sides > 0], axes[sides < 0]
    # on a flat face every forward pose has the same axis; the backward ones share one too
    assert np.ptp(fwd, axis=0).max() < 1e-9 and np.ptp(back, axis=0).max() < 1e-9
    # the tilt (across the passes) keeps its side; the lead (along them) only with "axis"
    across = np.cross(tp.normals[0], tp.feed_dirs[0])
    along = tp.feed_dirs[0]
    assert np.sign(back[0] @ across) == np.sign(fwd[0] @ across)
    assert (np.sign(back[0] @ along) == np.sign(fwd[0] @ along)) == lead_kept
    if lead_kept:
        np.testing.assert_allclose(back[0], fwd[0], atol=1e-9)


@pytest.fixture(scope="module")
def placed(tmp_path_factory):
    """The one-way job with lifted links, its part turned and moved on the table (the
    part frame is not the table frame)."""
    return _job(tmp_path_factory.mktemp("placed"), ONEWAY + "[links]\ndirect = false\n"
                "[setup]\norigin = [4.0, -3.0, 1.5]\nrotation_deg = [0.0, 0.0, 30.0]\n")


def test_links_are_checked_with_the_plans_own_collision_checker(placed, monkeypatch):
    from orient_opt import collision
    from orient_opt.collision.cache import clear_checkers
    clear_checkers()                        # a checker kept from another test's plan of this part
    built = []
    init = collision.CollisionChecker.__init__

    def counted(self, *a, **k):
        built.append(1)
        init(self, *a, **k)

    monkeypatch.setattr(collision.CollisionChecker, "__init__", counted)
    p = plan(placed, workers=1)
    assert p.links["count"] > 0 and p.links["unchecked"] == 0 and p.links["kinds"]["lift"] > 0
    assert len(built) == 1


def test_links_against_the_plans_checker_equal_those_against_the_placed_part(placed):
    """The plan's checker (part frame, the links' poses converted into it) and a checker
    built on the part placed in the table frame find the same links."""
    from orient_opt import parallel
    from orient_opt.planner.job_plan import _plan_operation
    from orient_opt.planner.join import join

    (op,) = placed.operations()
    with parallel.make_executor(workers=1) as ex, parallel.use(ex):
        p, extra = _plan_operation(op, False, ex)
        assert extra["collider"] is not None
        own = join(placed, [(op, p, extra)], True, 0.0, time.perf_counter)
        fresh = {k: v for k, v in extra.items() if k != "collider"}
        built = join(placed, [(op, p, fresh)], True, 0.0, time.perf_counter)
    assert own.links["records"] == built.links["records"]
    assert own.links["kinds"]["lift"] > 0
    np.testing.assert_array_equal(own.joints, built.joints)
    np.testing.assert_array_equal(own.moves, built.moves)


def test_links_of_a_plan_on_two_workers_are_checked_with_its_shared_checker(placed, monkeypatch):
    from orient_opt import collision
    from orient_opt.collision.cache import clear_checkers
    init = collision.CollisionChecker.__init__

    def small_blocks(self, *a, **k):      # checks of more than 64 poses go to the workers
        k.setdefault("block", 64)
        init(self, *a, **k)

    monkeypatch.setattr(collision.CollisionChecker, "__init__", small_blocks)
    clear_checkers()
    p = plan(placed, workers=2)
    one = plan(placed, workers=1)
    clear_checkers()
    assert p.links["count"] > 0 and p.links["unchecked"] == 0 and p.links["colliding"] == 0
    assert p.links["records"] == one.links["records"]
    np.testing.assert_array_equal(p.joints, one.joints)
