"""The program's start from a known machine position (``links.start = "home"``).

Oracles: LinuxCNC's own interpreter (``rs274``) for what the program commands, the
motion sequence of the safe start for the rest of the program (unchanged), and parts
and homes chosen so that the rapid from home is clean, collides or leaves the joint
limits by construction.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from job_texts import tiny_saddle
from orient_opt.errors import JobError
from orient_opt.job import load_job
from orient_opt.planner import plan
from orient_opt.planner.start import approach_joints
from orient_opt.post import write_program
from orient_opt.post import program as pg
from orient_opt.post.timing import program_timing
from test_post import make_program
from test_post_rs274 import _floats, run_rs274

HOME = np.array([0.0, 0.0, 110.0, 0.0, 0.0])      # above the synthetic part, inside the limits


def home_program(**kw):
    return dataclasses.replace(make_program(**kw), start_joints=HOME)


def test_home_start_motion_is_one_move_to_the_first_approach_point_then_the_safe_programs_moves():
    safe = make_program()
    home = home_program()
    a, b = pg.build_motion(safe), pg.build_motion(home)
    assert b.kind[0] == pg.START_AT and b.kind[1] == pg.APPROACH
    np.testing.assert_array_equal(b.joints[0], HOME)
    # everything after the start is the safe program's motion
    for f in ("kind", "pose", "time_s"):
        np.testing.assert_array_equal(getattr(a, f)[3:], getattr(b, f)[1:])
    np.testing.assert_array_equal(a.joints[3:], b.joints[1:])



def test_home_start_move_has_the_tip_and_axis_the_machine_stands_at():
    # the CL writer (io.cl.plan_to_cl) writes the start from these; NaN would drop it
    home = home_program()
    tip, axis = (np.asarray(a, float).reshape(3) for a in home.machine.forward(HOME[None]))
    b = pg.build_motion(home)
    np.testing.assert_allclose(b.tips[0], tip, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.axes[0], axis, rtol=0, atol=1e-12)
    assert np.isfinite(b.tips[1]).all() and np.isfinite(b.axes[1]).all()

@pytest.mark.parametrize("dialect", ["linuxcnc-tcp", "linuxcnc-joint"])
def test_rs274_runs_a_home_start_whose_first_move_is_the_rapid_to_the_approach_point(tmp_path, dialect):
    p = home_program(spindle_rpm=9000)
    text = write_program(p, dialect)
    canon = run_rs274(tmp_path, text)
    moves = [(c, _floats(a)) for c, a in canon if c in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED")]
    assert moves[0][0] == "STRAIGHT_TRAVERSE" and moves[1][0] == "STRAIGHT_FEED"
    app = approach_joints(p.machine, p.joints[0], p.retract)
    # both dialects: the machine joints of the approach point (the TCP program switches
    # its kinematics after this rapid)
    np.testing.assert_allclose(moves[0][1][:3], app[:3], atol=1e-3)
    np.testing.assert_allclose(np.array(moves[0][1])[[3, 5]], np.degrees(app[3:]), atol=1e-3)
    names = [c for c, _ in canon]
    assert names.index("START_SPINDLE_CLOCKWISE") < names.index("DWELL") < names.index("STRAIGHT_TRAVERSE")
    # the only machine-coordinate lift is the end's
    assert len(re.findall(r"^G53 ", text, re.M)) == 1 and text.rindex("G53") > text.rindex("G1 ")


def test_tcp_home_start_rapid_runs_in_joint_space_before_the_switch_to_tcp():
    p = home_program()
    lines = write_program(p, "linuxcnc-tcp").splitlines()
    g0 = next(i for i, ln in enumerate(lines) if ln.startswith("G0 "))
    app = approach_joints(p.machine, p.joints[0], p.retract)
    words = dict(re.findall(r"([XYZAC])(-?[0-9.]+)", lines[g0]))
    np.testing.assert_allclose([float(words[a]) for a in "XYZ"], app[:3], atol=1e-4)
    np.testing.assert_allclose([float(words[a]) for a in "AC"], np.degrees(app[3:]), atol=1e-4)
    # identity kinematics and no tool length before it, TCP on right after it
    before = lines[:g0]
    assert before.index("M429") < before.index("G49") and "M428" not in before
    assert lines[g0 + 1:g0 + 3] == [f"G43 H{p.tool_number}", "M428"]


def test_tcp_home_start_is_timed_as_a_joint_space_rapid():
    from orient_opt.feed.lcnc import TPSettings, tp_time
    from orient_opt.post.timing import world_runs

    p = home_program()
    runs, _ = world_runs(p, "tcp")
    app = approach_joints(p.machine, p.joints[0], p.retract)
    assert runs[0].world == "joint"
    np.testing.assert_allclose(runs[0].joints, np.array([HOME, app]), rtol=0, atol=1e-12)
    # the TCP world run starts at the approach point, after the switch
    np.testing.assert_allclose(runs[1].joints[0], app, rtol=0, atol=1e-12)
    # its time is bounded by the slowest joint at its own velocity limit
    st = TPSettings.from_machine(p.machine)
    t = tp_time(runs[0].coords, runs[0].v_request, settings=st).total_s
    dq = np.abs(np.r_[app[:3] - HOME[:3], np.degrees(app[3:] - HOME[3:])])
    assert t >= np.max(dq / st.velocity)


def test_home_start_header_says_where_the_machine_must_stand():
    text = write_program(home_program(), "linuxcnc-tcp")
    assert "THE MACHINE MUST STAND AT X0.000 Y0.000 Z110.000 A0.000 C0.000" in text


def test_part_after_a_tool_change_keeps_the_safe_start():
    p = home_program(passes=2)
    m = p.machine
    call = pg.ToolCall(pose=8, tool_number=2, tool="T2", tool_length=50.0, machine=m)
    rb = p.retract_before.copy()
    rb[8] = True
    mo = pg.build_motion(dataclasses.replace(p, retract_before=rb, tool_changes=(call,)))
    after = np.flatnonzero(mo.kind == pg.TOOL_CHANGE)[0]
    assert mo.kind[0] == pg.START_AT
    assert tuple(mo.kind[after + 1:after + 4]) == (pg.START_LIFT, pg.START_ROTATE, pg.ABOVE)


@pytest.mark.parametrize("dialect", ["linuxcnc-tcp", "linuxcnc-joint"])
def test_controller_timing_of_a_home_start_drops_the_safe_starts_moves(dialect):
    safe = program_timing(make_program(), dialect).cycle_time_s
    home = program_timing(home_program(), dialect).cycle_time_s
    p = make_program()
    near = program_timing(dataclasses.replace(p, start_joints=approach_joints(p.machine, p.joints[0], p.retract)),
                          dialect).cycle_time_s
    assert near < home < safe


# --- the planner's check of the rapid from home ----------------------------------------------
def _plan(tmp_path, home, collision=True):
    tail = f'[links]\nstart = "home"\nhome = {list(home)}\n' + ("" if collision else "[collision]\nenabled = false\n")
    (tmp_path / "job.toml").write_text(tiny_saddle(tail=tail))
    return plan(load_job(tmp_path / "job.toml"))


def test_clean_rapid_from_home_starts_the_program_there(tmp_path):
    p = _plan(tmp_path, [0.0, 0.0, 110.0, 0.0, 0.0])
    rec = p.links["start"]
    assert rec["checked"] and rec["colliding_samples"] == 0 and rec["used"]
    text = p.program("linuxcnc-tcp")[0]
    assert "THE MACHINE MUST STAND AT" in text and text.count("G53 ") == 1


def test_rapid_from_home_through_the_part_falls_back_to_the_safe_start(tmp_path):
    # at Z 0 the 60 mm tool hangs through the table: the tip starts inside the part
    p = _plan(tmp_path, [0.0, 0.0, 0.0, 0.0, 0.0])
    rec = p.links["start"]
    assert rec["checked"] and rec["colliding_samples"] > 0 and not rec["used"]
    assert "collides" in rec["note"]
    text = p.program("linuxcnc-tcp")[0]
    assert "MUST STAND AT" not in text and text.count("G53 ") == 2


def test_rapid_from_home_outside_the_joint_limits_falls_back_to_the_safe_start(tmp_path):
    p = _plan(tmp_path, [0.0, 0.0, 300.0, 0.0, 0.0])
    rec = p.links["start"]
    assert not rec["within_limits"] and not rec["used"] and rec["colliding_samples"] is None


def test_rapid_from_home_without_a_part_is_used_unchecked_and_says_so(tmp_path):
    p = _plan(tmp_path, [0.0, 0.0, 0.0, 0.0, 0.0], collision=False)
    rec = p.links["start"]
    assert not rec["checked"] and rec["used"] and "no collision check" in rec["note"]


def test_safe_plane_start_writes_no_start_record(tmp_path):
    (tmp_path / "job.toml").write_text(tiny_saddle())
    assert "start" not in (plan(load_job(tmp_path / "job.toml")).links or {})


@pytest.mark.parametrize("table, field", [('start = "anywhere"', "links.start"),
                                          ("start = \"home\"\nhome = [0.0, 0.0, 1.0]", "links.home"),
                                          ("home = [0.0, 0.0, nan, 0.0, 0.0]", "links.home")])
def test_bad_start_values_are_refused_naming_the_field(tmp_path, table, field):
    (tmp_path / "job.toml").write_text(tiny_saddle(tail=f"[links]\n{table}\n"))
    with pytest.raises(JobError, match=re.escape(field)):
        load_job(tmp_path / "job.toml")


def test_report_says_the_rapid_from_home_was_not_checked_without_a_part(tmp_path):
    from orient_opt.report import from_plan, render

    p = _plan(tmp_path, [0.0, 0.0, 0.0, 0.0, 0.0], collision=False)
    html, _ = render(from_plan(p, p.to_dict()))
    row = re.search(r"<tr><th>program start</th><td>(.*?)</td></tr>", html)
    assert row and "from home (X0 Y0 Z0 A0 C0, machine joints)" in row.group(1)
    assert "no collision check was possible (no part mesh): the rapid from home is not checked" in row.group(1)


def test_report_of_a_safe_plane_start_has_no_start_row(tmp_path):
    from orient_opt.report import from_plan, render

    (tmp_path / "job.toml").write_text(tiny_saddle(tail="[collision]\nenabled = false\n"))
    p = plan(load_job(tmp_path / "job.toml"))
    assert "program start" not in render(from_plan(p, p.to_dict()))[0]
