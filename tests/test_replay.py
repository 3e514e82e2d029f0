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
