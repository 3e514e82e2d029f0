"""The independent replay check (orient_opt.replay): cases known by construction,
every dialect, real plans, the planner's baselines, and fault injection (a broken
avoidance, a blind checker, the final collision count forced to 0)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh

import replay_hooks
from job_texts import ball_tool
from orient_opt import load_job, plan
from orient_opt.errors import ReplayError
from orient_opt.post import DIALECTS, ProgramData, write_program
from orient_opt.replay import load_meshes, replay_plan, replay_program
from orient_opt.replay.tool import tool_solids

TOOL = "\n" + ball_tool(shank_diameter=6.0) + "holder = [{ length = 25.0, bottom_diameter = 24.0, top_diameter = 24.0 }]\n"
TL = 60.0          # the machine's tool length: the job sets the gauge length


def box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def job_with(tmp_path, part, fixtures=(), extra=""):
    """A job whose collision part is the mesh ``part`` (exact: not a tessellation)."""
    part.export(tmp_path / "part.stl")
    names = []
    for i, f in enumerate(fixtures):
        f.export(tmp_path / f"fixture{i}.stl")
        names.append(f'"fixture{i}.stl"')
    text = textwrap.dedent(f"""
        [job]
        name = "replay"
        [surface]
        generator = "saddle"
        {TOOL}
        [machine]
        preset = "xyzac-trt"
        overrides = {{ linear_min_mm = [-500.0, -500.0, -500.0], linear_max_mm = [500.0, 500.0, 500.0] }}
        [collision]
        part_mesh = "part.stl"
        fixtures = [{", ".join(names)}]
        clearance = 0.5
        gouge_tol = 0.02
        """) + extra
    p = tmp_path / "job.toml"
    p.write_text(text)
    return load_job(p)


def joint_program(*lines):
    """A linuxcnc-joint program: G0 / G1 lines of X Y Z A C joint words."""
    return "\n".join(["G21 G90 G94"] + list(lines) + ["M2"]) + "\n"


def at(x, y, tip_z, a=0.0, c=0.0, g="G1"):
    # A = C = 0 on xyzac-trt: joints = tip + (0, 0, tool length)
    return f"{g} X{x:.4f} Y{y:.4f} Z{tip_z + TL:.4f} A{a:.4f} C{c:.4f}"


FLOOR = box((-100, -100, -20), (100, 100, 0))


# ---- by construction --------------------------------------------------------------------
@pytest.mark.parametrize("depth,gouge", [(0.01, False), (0.03, True)])
def test_cutter_entering_the_part_deeper_than_the_gouge_tolerance_is_a_collision(tmp_path, depth, gouge):
    job = job_with(tmp_path, FLOOR)
    rep = replay_program(joint_program(at(0, 0, 40, g="G0"), at(0, 0, -depth)), "linuxcnc-joint", job)
    assert rep.pose_collisions == int(gouge)
    assert rep.feed_move_collisions == 0                   # the descent itself is clear
    assert set(rep.by_solid) == ({"cutter"} if gouge else set())


@pytest.mark.parametrize("gap,hit", [(0.4, True), (0.6, False)])
def test_holder_closer_to_a_wall_than_the_clearance_is_a_collision(tmp_path, gap, hit):
    # vertical tool 5 mm above the floor; holder radius 12 mm from z = 35 to 60 above the tip
    wall = box((12.0 + gap, -50, 0), (60, 50, 120))
    job = job_with(tmp_path, FLOOR, fixtures=[wall])
    rep = replay_program(joint_program(at(0, 0, 5, g="G0"), at(0, 0, 5.5)), "linuxcnc-joint", job)
    assert rep.point_collisions == (2 if hit else 0)
    assert set(rep.by_solid) == ({"holder"} if hit else set())


def test_a_joint_move_is_swept_along_its_arc_not_its_chord(tmp_path):
    # C turns 180 deg with the tip 40 mm off the C axis: in the table frame the tip arcs
    # through (0, -40) (table C turns the part under the fixed tool); a post there is hit,
    # while the tip-linear (TCP) move between the same ends passes it by
    post = box((-3, -43, 0), (3, -37, 30))
    job = job_with(tmp_path, FLOOR, fixtures=[post])
    joint = joint_program(at(40, 0, 10, g="G0"), at(40, 0, 10, c=180.0))
    rj = replay_program(joint, "linuxcnc-joint", job)
    assert rj.point_collisions == 0 and rj.feed_move_collisions == 1
    tcp = "\n".join(["G21 G90 G94", "G0 A0 C0", "G43 H1", "G0 X40 Y0 Z10 A0 C0",
                     "G1 X-40 Y0 Z10 A0 C180 F1000", "M2"])
    rt = replay_program(tcp, "linuxcnc-tcp", job)
    assert rt.point_collisions == 0 and rt.feed_move_collisions == 0


def test_a_tool_wholly_inside_a_closed_part_is_a_collision(tmp_path):
    block = box((-150, -150, -150), (150, 150, 150))       # touches no triangle of it
    job = job_with(tmp_path, block)
    rep = replay_program(joint_program(at(0, 0, 0, g="G0"), at(1, 0, 0)), "linuxcnc-joint", job)
    assert rep.point_collisions == 2
    assert {"cutter", "shank", "holder"} <= set(rep.by_solid)


def test_a_rapid_through_a_fixture_between_clean_points_is_a_move_collision(tmp_path):
    clamp = box((20, -5, 0), (30, 5, 20))
    job = job_with(tmp_path, FLOOR, fixtures=[clamp])
    rep = replay_program(joint_program(at(0, 0, 10, g="G0"), at(50, 0, 10, g="G0")), "linuxcnc-joint", job)
    assert rep.point_collisions == 0 and rep.rapid_move_collisions == 1
    assert set(rep.by_solid) == {"cutter"}


def _tilted_program(job, n=30):
    """Poses at constant A 20 / C 30 deg over the floor, every third one dipping 0.1 mm
    into it: the same motion in every dialect (constant rotaries: joint- and tip-linear
    interpolation coincide)."""
    m = job.build_machine(job.build_tool())
    rot = np.radians([[20.0, 30.0]] * n)
    axes = m.axis_from_rotary(rot)
    x = np.linspace(-20, 20, n)
    dip = np.where(np.arange(n) % 3 == 0, -0.1, 0.5)
    centres = np.c_[x, np.zeros(n), 3.0 + dip]             # ball centre 3 mm + dip above the floor
    tips = centres - 3.0 * axes
    joints = m.joints_from_rotary(tips, rot)
    return ProgramData(job_name="dialects", machine=m, tool="ball", tool_number=1, tool_length=TL,
                       joints=joints, tips=tips, tool_axes=axes, block_times=np.full(n - 1, 0.1),
                       feed_mm_min=1000.0, passes=np.zeros(n, int), retract_before=np.zeros(n, bool),
                       header_metrics={}, warnings=[], retract=5.0, safe_z=150.0)


def test_every_dialect_of_the_same_motion_replays_to_the_same_collisions(tmp_path):
    job = job_with(tmp_path, FLOOR)
    data = _tilted_program(job)
    meshes = load_meshes(job)
    reports = {d: replay_program(write_program(data, d), d, job, meshes=meshes) for d in sorted(DIALECTS)}
    counts = {d: (r.pose_collisions, r.point_collisions, r.feed_move_collisions, r.rapid_move_collisions)
              for d, r in reports.items()}
    assert counts["linuxcnc-joint"] == (10, 10, 0, 0), counts      # the 10 dipping poses
    assert len(set(counts.values())) == 1, counts
    assert all(set(r.by_solid) == {"cutter"} for r in reports.values())


def test_tool_solids_span_the_assembly_as_the_job_describes_it():
    table = {"type": "ball", "diameter": 6.0, "flute_length": 12.0, "overall_length": 50.0,
             "shank_diameter": 6.0, "gauge_length": 60.0,
             "holder": [{"length": 10.0, "diameter": 20.0}, {"length": 15.0, "bottom_diameter": 24.0,
                                                            "top_diameter": 32.0}],
             "spindle_nose": {"length": 40.0, "diameter": 50.0}}
    solids = tool_solids(table, gouge_allowance=0.02, clearance=0.5)
    spans = [(s.name, s.rule, s.z0, s.z1) for s in solids]
    assert spans == [("cutter", "gouge", 0.0, 12.0), ("shank", "clearance", 12.0, 35.0),
                     ("holder", "clearance", 35.0, 45.0), ("holder", "clearance", 45.0, 60.0),
                     ("spindle", "clearance", 60.0, 100.0)]


def test_unknown_dialect_and_unmodelled_moves_are_replay_errors(tmp_path):
    job = job_with(tmp_path, FLOOR)
    with pytest.raises(ReplayError, match="dialect must be one of"):
        replay_program("G0 X0", "haas", job)
    with pytest.raises(ReplayError, match="line 2: circular"):
        replay_program("G0 X0 Y0 Z80 A0 C0\nG2 X10 Y0 I5 J0\n", "linuxcnc-joint", job)


def test_axis_rotations_take_z_to_each_axis_and_are_rotations():
    from orient_opt.replay.sweep import axis_rotations
    rng = np.random.default_rng(7)
    a = rng.normal(size=(20, 3))
    # exactly and nearly -Z too, where Rodrigues' 1 / (1 + a_z) loses its precision
    a = np.r_[a, [[0, 0, 1.0], [0, 0, -1.0], [1e-7, 0, -1.0], [1.5e-6, 0, -1.0], [2e-6, 1e-6, -1.0],
                  [1.5e-6, 0, 1.0], [0, 1.0, 0]]]
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    R = axis_rotations(a)
    np.testing.assert_allclose(R[:, :, 2], a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(R @ np.transpose(R, (0, 2, 1)), np.broadcast_to(np.eye(3), R.shape),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("step, min_samples", [(0.25, 4), (0.5, 6)])
def test_each_move_is_sampled_at_step_or_min_samples_and_every_point_once(tmp_path, step, min_samples):
    # straight moves of the linear axes, 10.1 mm and 0.3 mm, well clear of the floor:
    # a move of length L gets max(min_samples, ceil(L / step)) - 1 samples between its ends
    job = job_with(tmp_path, FLOOR)
    text = joint_program(at(0, 0, 40, g="G0"), at(10.1, 0, 40), at(10.1, 0.3, 40))
    rep = replay_program(text, "linuxcnc-joint", job, step=step, min_samples=min_samples)
    inner = sum(max(min_samples, int(np.ceil(L / step))) - 1 for L in (10.1, 0.3))
    assert rep.points == 3 and rep.samples == 3 + inner
    assert rep.unchecked_moves == 1                    # the first point: no move into it is known
    assert rep.clean and rep.first == () and rep.by_solid == {}


def test_the_first_collisions_are_listed_by_line_with_where_and_which_solids(tmp_path):
    # line 3 gouges the floor (a point), line 5 rapids through a clamp (move samples)
    clamp = box((24, -5, 0), (26, 5, 20))
    job = job_with(tmp_path, FLOOR, fixtures=[clamp])
    text = joint_program(at(0, 0, 10, g="G0"), at(0, 0, -0.1), at(0, 0, 10, g="G0"), at(50, 0, 10, g="G0"))
    rep = replay_program(text, "linuxcnc-joint", job)
    assert set(rep.by_solid) == {"cutter"}
    k = rep.by_solid["cutter"] - 1                       # the colliding samples of line 5
    assert 0 < k < 49
    assert list(rep.first) == ([{"line": 3, "at": "point", "solids": ["cutter"]}]
                               + [{"line": 5, "at": "move", "solids": ["cutter"]}] * k)
    assert rep.colliding_points == (3,) and rep.colliding_moves == (5,)
    assert (rep.pose_collisions, rep.point_collisions, rep.feed_move_collisions,
            rep.rapid_move_collisions) == (1, 1, 0, 1)


def test_the_first_collisions_stop_at_fifty_and_name_each_solid_once(tmp_path):
    block = box((-150, -150, -150), (150, 150, 150))       # the whole tool inside it
    job = job_with(tmp_path, block)
    rep = replay_program(joint_program(at(0, 0, 0, g="G0"), at(30, 0, 0)), "linuxcnc-joint", job)
    assert len(rep.first) == 50 and rep.by_solid["cutter"] > 50
    names = sorted(set(rep.by_solid))
    assert all(e["solids"] == names and e["line"] == 3 and e["at"] == "move" for e in rep.first[:-1])
    assert rep.first[-1]["line"] == 3


def test_replay_distances_are_each_solids_gap_to_the_nearest_mesh(tmp_path):
    # vertical tool, tip 5 mm above the floor, a wall 0.7 mm beyond the holder (radius 12)
    from orient_opt.replay import Replay
    wall = box((12.7, -50, 0), (60, 50, 120))
    job = job_with(tmp_path, FLOOR, fixtures=[wall])
    r = Replay(job)
    d = r.distances(np.array([[0.0, 0.0, 5.0 + TL, 0.0, 0.0], [0.0, 0.0, 15.0 + TL, 0.0, 0.0]]))
    np.testing.assert_allclose(d["holder"], [0.7, 0.7], atol=1e-3)
    np.testing.assert_allclose(d["shank"], [12.7 - 3.0] * 2, atol=1e-3)
    np.testing.assert_allclose(d["cutter"], [5.02, 9.72], atol=1e-3)   # shrunk by the 0.02 allowance


def test_checking_one_pose_names_its_colliding_solids_as_a_batch_does(tmp_path):
    from orient_opt.replay import Replay
    from orient_opt.replay.sweep import axis_rotations
    wall = box((12.2, -50, 0), (60, 50, 120))                # 0.2 mm from the holder
    r = Replay(job_with(tmp_path, FLOOR, fixtures=[wall]))
    tips = np.array([[0.0, 0.0, -0.1], [0.0, 0.0, 5.0], [-20.0, 0.0, 5.0]])
    axes = np.tile([0.0, 0.0, 1.0], (3, 1))
    Rs = axis_rotations(axes)
    want = [["cutter", "holder"], ["holder"], []]
    assert r.checker.check_many(tips, axes, Rs) == want
    assert [r.checker.check(t, a, R) for t, a, R in zip(tips, axes, Rs)] == want


@pytest.mark.parametrize("preset", ["xyzac-trt", "xyzbc-hh", "xyzbc-ht"])
def test_the_replays_machine_agrees_with_the_planners_with_offsets_and_reversed_senses(preset):
    # every parameter the replay's machine passes on to its chain changes the answer
    from orient_opt.kinematics import load_machine
    from orient_opt.replay.sweep import Machine
    m = load_machine(preset, offsets_mm=(4.0, -7.0, 30.0), rotary_sense=(-1, 1), tool_length=TL)
    rm = Machine(family=m.family, offsets=np.asarray(m.offsets, float), tool_length=TL,
                 sense=np.asarray(m.rotary_sense, float), axis_names=tuple(m.axis_names))
    rot = np.radians([[20.0, 30.0], [-35.0, 200.0], [10.0, -60.0]])
    tips = np.array([[10.0, -5.0, 3.0], [0.0, 20.0, -4.0], [-15.0, 2.0, 8.0]])
    joints = m.joints_from_rotary(tips, rot)
    t, a = rm.forward(joints)
    np.testing.assert_allclose(t, tips, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a, m.axis_from_rotary(rot), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rm.axis(rot), m.axis_from_rotary(rot), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rm.linear_joints(rot, tips), joints[:, :3], rtol=0, atol=1e-9)
    found = rm.rotary_for_axis(m.axis_from_rotary(rot), rot + 0.05)
    np.testing.assert_allclose(found, rot, rtol=0, atol=1e-9)


def test_moves_and_points_are_checked_where_the_setup_places_the_part(tmp_path):
    # a clamp at part x 24..26, y -5..5; the part turned 90 deg about Z and moved to x = 100:
    # on the table the clamp spans x 95..105, y 24..26
    clamp = box((24, -5, 0), (26, 5, 20))
    setup = "[setup]\norigin = [100.0, 0.0, 0.0]\nrotation_deg = [0.0, 0.0, 90.0]\n"
    (tmp_path / "placed").mkdir()
    placed = job_with(tmp_path / "placed", FLOOR, fixtures=[clamp], extra=setup)
    text = joint_program(at(100, 0, 10, g="G0"), at(100, 50, 10, g="G0"), at(100, 25, 19.5, g="G0"))
    rep = replay_program(text, "linuxcnc-joint", placed)
    assert rep.rapid_move_collisions >= 1 and rep.colliding_points == (4,)
    (tmp_path / "bare").mkdir()
    bare = job_with(tmp_path / "bare", FLOOR, fixtures=[clamp])
    assert replay_program(text, "linuxcnc-joint", bare).clean


def test_a_rotary_move_is_sampled_by_the_travel_of_the_tools_top_not_only_its_tip(tmp_path):
    # A = 30 deg, the tip 30 mm from the C axis on the side the tool leans to: C turning
    # 90 deg turns the tool about the C axis, the tip on a circle of radius 30, the holder's
    # top (60 mm up the axis) on one of radius 30 + 60 sin 30 deg = 60 (the point 60 mm
    # below the tip would stay on the axis)
    from orient_opt.kinematics import load_machine
    m = load_machine("xyzac-trt", tool_length=TL)
    rot = np.radians([[30.0, 0.0]])
    np.testing.assert_allclose(m.axis_from_rotary(rot)[0, :2], [0.0, 0.5], atol=1e-12)
    j = m.joints_from_rotary(np.array([[0.0, 30.0, 5.0]]), rot)[0]
    lines = [f"{g} X{j[0]:.4f} Y{j[1]:.4f} Z{j[2]:.4f} A30.0000 C{c:.4f}" for g, c in (("G0", 0.0), ("G1", 90.0))]
    job = job_with(tmp_path, FLOOR)
    rep = replay_program(joint_program(*lines), "linuxcnc-joint", job)
    arc = 60.0 * np.pi / 2
    assert rep.clean and rep.points == 2 and rep.samples == 2 + int(np.ceil(arc / 0.25)) - 1


def test_moves_are_interpolated_as_the_controller_does_for_each_kind():
    # joint moves linear in the joints; angle moves linear in the tip and the rotaries;
    # vector moves linear in the tip, the axis along the great circle between the ends
    from orient_opt.kinematics import load_machine
    from orient_opt.replay.sweep import Machine, _interpolate
    m = load_machine("xyzac-trt", tool_length=TL)
    rm = Machine(family=m.family, offsets=np.asarray(m.offsets, float), tool_length=TL,
                 sense=np.asarray(m.rotary_sense, float), axis_names=tuple(m.axis_names))
    r0, r1 = np.radians([10.0, 20.0]), np.radians([40.0, 110.0])
    t0, t1 = np.array([1.0, 2.0, 3.0]), np.array([-4.0, 6.0, 1.0])
    q0, q1 = m.joints_from_rotary(t0[None], r0[None])[0], m.joints_from_rotary(t1[None], r1[None])[0]
    a0, a1 = m.axis_from_rotary(np.array([r0, r1]))
    s = np.array([0.0, 0.3, 0.7, 1.0] * 3)
    kinds = np.array(["joint"] * 4 + ["angles"] * 4 + ["vector"] * 4)
    n = len(s)
    tips, axes = _interpolate(kinds, np.tile(q0, (n, 1)), np.tile(q1, (n, 1)), np.tile(t0, (n, 1)),
                              np.tile(t1, (n, 1)), np.tile(a0, (n, 1)), np.tile(a1, (n, 1)), s, rm)
    jt, ja = m.forward(q0 + s[:4, None] * (q1 - q0))
    np.testing.assert_allclose(tips[:4], jt, rtol=0, atol=1e-9)
    np.testing.assert_allclose(axes[:4], ja, rtol=0, atol=1e-12)
    lin = t0 + s[:, None] * (t1 - t0)
    np.testing.assert_allclose(tips[4:], lin[4:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(axes[4:8], m.axis_from_rotary(r0 + s[4:8, None] * (r1 - r0)), rtol=0, atol=1e-12)
    w = np.arccos(a0 @ a1)
    v = axes[8:]
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.arccos(np.clip(v @ a0, -1, 1)), s[8:] * w, rtol=0, atol=1e-7)
    np.testing.assert_allclose(v @ np.cross(a0, a1), 0.0, rtol=0, atol=1e-12)   # on the great circle
    # equal end vectors (one whose dot product with itself rounds above 1): the axis stays,
    # at the ends too
    rng = np.random.default_rng(2)
    e = next(u for u in (v / np.linalg.norm(v) for v in rng.normal(size=(1000, 3))) if np.sum(u * u) > 1.0)
    s3 = np.array([0.0, 0.25, 1.0])
    same = _interpolate(np.array(["vector"] * 3), np.tile(q0, (3, 1)), np.tile(q1, (3, 1)), np.tile(t0, (3, 1)),
                        np.tile(t1, (3, 1)), np.tile(e, (3, 1)), np.tile(e, (3, 1)), s3, rm)[1]
    np.testing.assert_allclose(same, np.tile(e, (3, 1)), rtol=0, atol=1e-15)


def test_block_targets_keep_unprogrammed_axes_and_solve_work_moves_for_the_joints():
    from orient_opt.kinematics import load_machine
    from orient_opt.replay.gcode import Block
    from orient_opt.replay.sweep import Machine, _targets
    m = load_machine("xyzac-trt", tool_length=TL)
    rm = Machine(family=m.family, offsets=np.asarray(m.offsets, float), tool_length=TL,
                 sense=np.asarray(m.rotary_sense, float), axis_names=tuple(m.axis_names))
    nan = np.nan
    tip, rot = np.array([1.0, 2.0, 3.0]), np.radians([20.0, 30.0])
    vec_rot = np.radians([25.0, 35.0])
    vec = m.axis_from_rotary(vec_rot[None])[0]
    blocks = [Block(1, True, "joint", np.array([nan, nan, 100.0, nan, nan])),
              Block(2, True, "joint", np.array([5.0, 6.0, nan, 0.0, 0.0])),
              Block(3, True, "machine-z", np.array([nan, nan, 150.0, nan, nan])),
              Block(4, False, "joint", np.array([nan, nan, nan, 30.0, 45.0])),
              Block(5, False, "work", np.r_[tip, np.degrees(rot)]),
              Block(6, False, "joint", np.array([7.0, nan, nan, -20.0, 210.0])),
              Block(7, False, "joint", np.array([nan, nan, nan, nan, 200.0])),
              Block(8, False, "work", np.r_[tip, nan, nan], vector=vec)]
    Q, kinds = _targets(blocks, rm)
    assert kinds == ["joint", "joint", "joint", "joint", "angles", "joint", "joint", "vector"]
    np.testing.assert_array_equal(Q[0], [nan, nan, 100.0, nan, nan])
    np.testing.assert_array_equal(Q[1], [5.0, 6.0, 100.0, 0.0, 0.0])
    np.testing.assert_array_equal(Q[2], [5.0, 6.0, 150.0, 0.0, 0.0])
    np.testing.assert_allclose(Q[3], [5.0, 6.0, 150.0, np.radians(30.0), np.radians(45.0)], rtol=0, atol=1e-15)
    np.testing.assert_allclose(Q[4], m.joints_from_rotary(tip[None], rot[None])[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(Q[5], np.r_[7.0, Q[4][1:3], np.radians([-20.0, 210.0])], rtol=0, atol=1e-12)
    # the vector block: of its vector's two solutions, the one nearest the rotaries
    # commanded in full last (block 6's), not the first block's
    other = np.array([-vec_rot[0], vec_rot[1] + np.pi])
    np.testing.assert_allclose(m.axis_from_rotary(other[None])[0], vec, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Q[6], np.r_[Q[5][:4], np.radians(200.0)], rtol=0, atol=1e-12)
    np.testing.assert_allclose(Q[7], m.joints_from_rotary(tip[None], other[None])[0], rtol=0, atol=1e-8)


def test_a_tool_wholly_inside_a_closed_fixture_is_a_collision(tmp_path):
    # the part (the floor) does not contain the tool; the fixture around it does, touching no
    # triangle: each closed mesh answers for itself
    hood = box((-60, -60, 1), (60, 60, 150))
    job = job_with(tmp_path, FLOOR, fixtures=[hood])
    rep = replay_program(joint_program(at(0, 0, 10, g="G0"), at(1, 0, 10)), "linuxcnc-joint", job)
    assert rep.point_collisions == 2 and {"cutter", "shank", "holder"} <= set(rep.by_solid)


def test_a_tool_inside_the_closed_part_is_a_collision_beside_another_closed_fixture(tmp_path):
    block = box((-150, -150, -150), (150, 150, 150))        # contains the tool
    post = box((200, 200, 0), (210, 210, 10))                # closed, far away
    job = job_with(tmp_path, block, fixtures=[post])
    rep = replay_program(joint_program(at(0, 0, 0, g="G0"), at(1, 0, 0)), "linuxcnc-joint", job)
    assert rep.point_collisions == 2


def test_a_pose_whose_every_solid_touches_the_part_names_them_all(tmp_path):
    plate = box((-1, -50, -20), (1, 50, 150))                # through the whole tool
    from orient_opt.replay import Replay
    from orient_opt.replay.sweep import axis_rotations
    r = Replay(job_with(tmp_path, plate))
    axes = np.array([[0.0, 0.0, 1.0]])
    assert r.checker.check_many(np.array([[0.0, 0.0, 5.0]]), axes, axis_rotations(axes)) == \
        [["cutter", "shank", "holder"]]


@pytest.mark.parametrize("corner, hit", [(0.4, False), (0.3, True)])
def test_a_block_corner_near_the_holders_edge_is_decided_by_the_exact_distance(tmp_path, corner, hit):
    # vertical tool, tip at z 5: the holder's bottom edge (radius 12) at z 40; a block whose top
    # inner edge is `corner` mm out and down from it, sqrt(2) corner from the edge, inside the
    # grown bound (radius 12.5, from z 39.5): clear at 0.57 mm, in collision at 0.42 mm
    block = box((12.0 + corner, -1, 0), (20, 1, 40.0 - corner))
    job = job_with(tmp_path, FLOOR, fixtures=[block])
    rep = replay_program(joint_program(at(0, 0, 5, g="G0"), at(0, 0, 5.1)), "linuxcnc-joint", job)
    assert rep.point_collisions == (2 if hit else 0)


def test_a_tilted_tools_solids_turn_with_it(tmp_path):
    # the axis 5 deg toward +X: the holder (radius 12, 35..60 mm up) reaches x = 60 sin 5 +
    # 12 cos 5 = 17.18; upright pieces at the same centres would reach 16.14
    from orient_opt.replay import Replay
    from orient_opt.replay.sweep import axis_rotations
    th = np.radians(5.0)
    reach = 60 * np.sin(th) + 12 * np.cos(th)
    axes = np.array([[np.sin(th), 0.0, np.cos(th)]])
    tips = np.array([[0.0, 0.0, 5.0]])
    for wall_x, hit in ((20.0, []), (17.0, ["holder"])):
        d = tmp_path / f"w{wall_x}"
        d.mkdir()
        r = Replay(job_with(d, FLOOR, fixtures=[box((wall_x, -50, 0), (60, 50, 120))]))
        assert r.checker.check_many(tips, axes, axis_rotations(axes)) == [hit]
        if not hit:
            k = [s.name for s in r.solids].index("holder")
            dist = r.checker.distances(tips, axes, axis_rotations(axes))[0, k]
            assert dist == pytest.approx(wall_x - reach, abs=1e-3)


def test_a_one_point_program_is_checked_and_moves_from_unknown_axes_are_not_swept(tmp_path):
    job = job_with(tmp_path, FLOOR)
    one = replay_program(joint_program(at(0, 0, -0.1)), "linuxcnc-joint", job)
    assert (one.points, one.samples, one.pose_collisions, one.unchecked_moves) == (1, 1, 1, 1)
    # a safe start that programs Z only: X, Y, A, C unknown until the next block
    text = joint_program(f"G0 Z{100 + TL:.4f}", at(0, 0, 40, g="G0"), at(10.1, 0, 40))
    rep = replay_program(text, "linuxcnc-joint", job)
    assert rep.points == 2 and rep.unchecked_moves == 2
    assert rep.samples == 2 + int(np.ceil(10.1 / 0.25)) - 1 and rep.clean
    # with min_samples 1 a move shorter than the step has no sample between its ends
    tiny = replay_program(joint_program(at(0, 0, 40, g="G0"), at(0.1, 0, 40)), "linuxcnc-joint", job,
                          min_samples=1)
    assert (tiny.points, tiny.samples) == (2, 2) and tiny.clean


def test_a_vector_move_turning_the_tool_about_its_tip_is_sampled_along_the_great_circle(tmp_path):
    # fanuc-g43.5: the tip stays at (0, 0, 5) while the tool vector turns 30 deg; the
    # holder's top (60 mm up the axis) travels 60 pi / 6 mm
    job = job_with(tmp_path, FLOOR)
    text = "\n".join(["G21 G90 G94", "G0 A0 C0", "G43.5 H1", "G1 X0 Y0 Z5 I0 J0 K1 F1000",
                      "G1 X0 Y0 Z5 I0.5 J0 K0.8660254", "M2"])
    rep = replay_program(text, "fanuc-g43.5", job)
    assert rep.points == 2 and rep.unchecked_moves == 2 and rep.clean
    assert rep.samples == 2 + int(np.ceil(60 * np.pi / 6 / 0.25)) - 1


# ---- real plans ---------------------------------------------------------------------------
def case_job(tmp_path, name, replacements):
    """A suite case's job file with some of its text replaced (coarser tolerances)."""
    from orient_opt.suite import load_case_job, load_suite
    (case,) = [c for c in load_suite() if c["job"].endswith(name)]
    text = load_case_job(case).path.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    p = tmp_path / name
    p.write_text(text)
    return load_job(p)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    job = case_job(tmp_path_factory.mktemp("demo"), "demo_saddle_ac.toml",
                   [("scallop_height = 0.03", "scallop_height = 0.3"), ("contour_mm = 0.01", "contour_mm = 0.125")])
    return job, plan(job)


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
def test_the_demo_plan_replays_clean_in_every_dialect(demo, dialect):
    job, p = demo
    assert p.status == "ok", p.reasons
    rep = replay_plan(p, job, dialect)
    assert rep.clean, rep.to_dict()
    assert rep.pose_collisions == 0 and rep.points > 100


def _bowl(tmp_path):
    return case_job(tmp_path, "bowl_steep_ac.toml",
                    [("scallop_height = 0.05", "scallop_height = 1.2"), ("chord_tol = 0.01", "chord_tol = 0.1"),
                     ("contour_mm = 0.025", "contour_mm = 0.25")])


@pytest.fixture(scope="module")
def bowl(tmp_path_factory):
    """The steep bowl at coarse tolerances, planned with its baselines captured."""
    mp = pytest.MonkeyPatch()
    try:
        captured = replay_hooks.capture_baselines(mp)
        job = _bowl(tmp_path_factory.mktemp("bowl"))
        p = plan(job)
    finally:
        mp.undo()
    return job, p, captured


def test_the_bowl_plan_replays_clean(bowl):
    job, p, _ = bowl
    assert p.status == "ok", p.reasons
    rep = replay_plan(p, job)
    assert rep.clean, rep.to_dict()


@pytest.mark.parametrize("k,name", [(0, "normals"), (1, "moving-average"), (2, "uniform")])
def test_the_replay_finds_the_collisions_the_planner_reports_for_each_baseline(bowl, k, name):
    job, p, captured = bowl
    assert len(captured) == 3
    base = captured[k]
    assert p.baselines[name]["collisions"] == base["counts"]["collisions"] > 0
    rep = replay_program(replay_hooks.baseline_program(p, base, "linuxcnc-joint"), "linuxcnc-joint", job,
                         step=0.5)
    want = base["counts"]["collisions"]
    assert abs(rep.pose_collisions - want) <= max(2, 0.02 * want), (rep.pose_collisions, want)
    moves = base["counts"]["collision_moves"]
    assert abs(rep.feed_move_collisions - moves) <= max(2, 0.02 * moves), (rep.feed_move_collisions, moves)


# ---- fault injection -----------------------------------------------------------------------
def test_a_broken_avoidance_leaves_an_infeasible_plan_and_no_program(tmp_path, monkeypatch):
    replay_hooks.break_avoidance(monkeypatch)
    job = _bowl(tmp_path)
    p = plan(job)
    assert p.status == "infeasible"
    assert p.metrics["collisions"] > 0
    written = p.write(tmp_path / "out", report=False)
    assert "program" not in written and not list((tmp_path / "out").glob("program.*"))


def test_the_cli_refuses_to_write_the_program_of_a_broken_avoidance(tmp_path):
    # the same fault in a fresh interpreter running the real command line
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(__import__('pathlib').Path(__file__).parent)!r})
        import pytest, replay_hooks
        from orient_opt.cli import main
        mp = pytest.MonkeyPatch()
        replay_hooks.break_avoidance(mp)
        sys.exit(main(["plan", {str(_bowl(tmp_path).path)!r}, "--out", {str(tmp_path / 'cli')!r},
                       "--no-report", "--quiet"]))
        """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    assert res.returncode == 1, res.stderr[-2000:]
    assert "Traceback" not in res.stderr and (tmp_path / "cli" / "plan.json").is_file(), res.stderr[-2000:]
    assert not list((tmp_path / "cli").glob("program.*"))


def test_the_replay_catches_what_a_blind_checker_lets_through(tmp_path, monkeypatch):
    replay_hooks.break_checker(monkeypatch)
    job = _bowl(tmp_path)
    p = plan(job)
    assert p.status == "ok" and p.metrics["collisions"] == 0      # the planner is fooled
    written = p.write(tmp_path / "out", report=False)
    assert "program" in written
    monkeypatch.undo()
    rep = replay_program(written["program"].read_text(), p.dialect, job)
    assert rep.pose_collisions > 0 and "spindle" in rep.by_solid, rep.to_dict()


def test_the_replay_catches_a_plan_whose_final_collision_count_was_forced_to_zero(tmp_path, monkeypatch):
    replay_hooks.break_avoidance(monkeypatch)
    replay_hooks.zero_final_collisions(monkeypatch)
    job = _bowl(tmp_path)
    p = plan(job)
    assert p.status == "ok" and p.metrics["collisions"] == 0      # reported clean, written
    written = p.write(tmp_path / "out", report=False)
    monkeypatch.undo()
    rep = replay_program(written["program"].read_text(), p.dialect, job)
    assert rep.pose_collisions > 0, rep.to_dict()
