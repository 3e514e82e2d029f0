"""G-code posts: each dialect's output is read back by a small reader here and must
equal the ProgramData (positions 1e-3 mm, angles 1e-3 deg, vectors 1e-6, block times
from the G93 F words); the joint-space program replayed through the machine's
forward kinematics reproduces the tips and tool axes.

The readers are deliberately independent of orient_opt.post: they parse the words
of the text with regular expressions and keep their own modal state.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from orient_opt.errors import InputError, PostError, ShapeError, ToolAxisError, UnsupportedMachineError
from orient_opt.kinematics import load_machine
from orient_opt.post import DIALECTS, ProgramData, build_motion, get_dialect, write_program
from orient_opt.post import program as pg
from orient_opt.post.linuxcnc_tcp import CAPPED_RAPID

TOL_MM = 1e-3
TOL_DEG = 1e-3
TOL_VEC = 1e-6

METRICS = {"chord_error_max_mm": 0.00123, "scallop_max_mm": 0.0041, "nonlinear_error_max_mm": 0.0007,
           "cycle_time_s": 12.5, "collisions": 0, "limit_violations": 0}


# --- fixture: three passes on an arc, C crossing +-180 deg and unwrapped past 360 --------
def make_program(machine=None, *, n_per_pass=8, passes=3, warnings=(), seed=7, **kw) -> ProgramData:
    """A synthetic plan built with the real machine's inverse kinematics."""
    m = machine if machine is not None else load_machine("xyzac-trt", tool_length=50.0)
    rng = np.random.default_rng(seed)
    n = n_per_pass * passes
    s = np.linspace(0.0, 1.0, n)
    phi = np.radians(-40 + 80 * s)
    tips = np.c_[40 * np.cos(phi) - 20, 40 * np.sin(phi), 5 + 3 * np.sin(2 * phi)]
    tilt = np.radians(15 + 25 * s)                 # away from the A = 0 singularity
    azim = np.radians(150 + 100 * s)               # crosses 180 deg -> C wraps in atan2
    axes = np.c_[np.sin(tilt) * np.cos(azim), np.sin(tilt) * np.sin(azim), np.cos(tilt)]
    inv = m.inverse(tips, axes)                    # (n, 2, 5)
    ok = (inv[:, :, 3] >= m.position_min[3]) & (inv[:, :, 3] <= m.position_max[3])
    b = np.argmax(ok & (inv[:, :, 3] <= 0), axis=1)
    rot = inv[np.arange(n), b, 3:].copy()
    rot[:, 1] = np.unwrap(rot[:, 1]) + 2 * np.pi   # unwrapped, beyond 360 deg
    joints = m.joints_from_rotary(tips, rot)
    seg = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    feed = 1500.0
    block_times = seg / feed * 60 * (1 + 0.5 * rng.random(n - 1))
    pass_idx = np.repeat(np.arange(passes), n_per_pass)
    retract = np.r_[False, np.diff(pass_idx) != 0]
    args = dict(job_name="arc-fixture", machine=m, tool="ball end mill R3 on a shrink-fit holder",
                tool_number=3, tool_length=50.0, joints=joints, tips=tips, tool_axes=axes,
                block_times=block_times, feed_mm_min=feed, passes=pass_idx, retract_before=retract,
                header_metrics=dict(METRICS), warnings=list(warnings), retract=6.0, safe_z=110.0,
                plunge_mm_min=600.0)
    args.update(kw)
    return ProgramData(**args)


@pytest.fixture(scope="module")
def prog():
    return make_program()


def physical_forward(machine, tool_length, q):
    """Tip and axis of machine joints on a table-table machine with the tool hanging
    vertically from the spindle (LinuxCNC's xyzac-trt-kins with G43): the table
    kinematics of the tool-less machine at the gauge line minus the tool length."""
    m0 = dataclasses.replace(machine, tool_length=0.0)
    return m0.forward(np.asarray(q, float) - np.array([0.0, 0.0, tool_length, 0.0, 0.0]))


# --- readers ---------------------------------------------------------------------------
# Multi-letter addresses (Siemens A3=) need "="; single letters are followed by the number.
_WORD = re.compile(r"([A-Z]+\d*)=([-+]?(?:\d+\.?\d*|\.\d+))|([A-Z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


def words(line: str) -> list[tuple[str, float]]:
    out = []
    for m in _WORD.finditer(line):
        if m.group(1):
            out.append((m.group(1), float(m.group(2))))
        else:
            out.append((m.group(3), float(m.group(4))))
    return out


@dataclasses.dataclass
class Move:
    rapid: bool
    machine: bool            # G53 / SUPA / M91: machine coordinates
    pos: dict                # modal position after the move (program words)
    given: dict              # words given on this line
    feed: float | None       # F in force
    inverse_time: bool
    line: str


def read_iso(text: str) -> list[Move]:
    """LinuxCNC / Fanuc reader: parenthesis comments, modal G0/G1, G93/G94, F."""
    motion, g93, feed, pos, moves = None, False, None, {}, []
    for raw in text.splitlines():
        capped = raw.rstrip().endswith(CAPPED_RAPID)       # a rapid the TCP post slows to the joints' limits
        line = re.sub(r"\([^)]*\)", "", raw).strip()
        if not line or line == "%" or re.fullmatch(r"O\d+", line):
            continue
        ws = words(line)
        gs = [v for k, v in ws if k == "G"]
        for g in gs:
            if g in (0, 1):
                motion = int(g)
            elif g == 93:
                g93 = True
            elif g == 94:
                g93 = False
        f = [v for k, v in ws if k == "F"]
        if f:
            feed = f[0]
        given = {k: v for k, v in ws if k in ("X", "Y", "Z", "A", "B", "C", "I", "J", "K")}
        if given:
            pos = {**pos, **given}
            moves.append(Move(motion == 0 or capped, 53 in gs, pos, given, feed, g93, line))
    return moves


def read_siemens(text: str) -> list[Move]:
    motion, feed, pos, moves = None, None, {}, []
    for raw in text.splitlines():
        line = raw.split(";", 1)[0].strip()
        if not line or line.startswith("MSG("):
            continue
        ws = words(line)
        for k, v in ws:
            if k == "G" and v in (0, 1):
                motion = int(v)
            if k == "F":
                feed = v
        given = {k: v for k, v in ws if k in ("X", "Y", "Z", "A", "C", "A3", "B3", "C3")}
        if given:
            pos = {**pos, **given}
            moves.append(Move(motion == 0, "SUPA" in line, pos, given, feed, False, line))
    return moves


def read_heidenhain(text: str) -> list[Move]:
    feed, pos, moves = None, {}, []
    lines = text.splitlines()
    for i, raw in enumerate(lines):
        num, _, rest = raw.partition(" ")
        assert int(num) == i, f"block numbers must count from 0: line {i} is {raw!r}"
        if rest.startswith(";") or not rest.startswith("L "):
            continue
        body = rest[2:]
        ws = words(body.replace("FMAX", ""))
        rapid = "FMAX" in body
        f = [v for k, v in ws if k == "F"]
        if f:
            feed = f[0]
        given = {k: v for k, v in ws if k in ("X", "Y", "Z", "A", "C")}
        pos = {**pos, **given}
        moves.append(Move(rapid, "M91" in body, pos, given, feed, False, rest))
    return moves


READERS = {"linuxcnc-joint": read_iso, "linuxcnc-tcp": read_iso, "fanuc-g43.4": read_iso,
           "fanuc-g43.5": read_iso, "siemens-traori": read_siemens, "heidenhain-tcpm": read_heidenhain}
ANGLE_DIALECTS = ("linuxcnc-tcp", "fanuc-g43.4", "heidenhain-tcpm")     # tip + A C
VECTOR_DIALECTS = {"fanuc-g43.5": ("I", "J", "K"), "siemens-traori": ("A3", "B3", "C3")}


def parsed(prog, dialect):
    return READERS[dialect](write_program(prog, dialect))


def feed_moves(moves):
    return [m for m in moves if not m.rapid]


def _xyz(m: Move) -> np.ndarray:
    return np.array([m.pos["X"], m.pos["Y"], m.pos["Z"]])


def _angle_deg(u, v):
    u = np.asarray(u, float) / np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.asarray(v, float) / np.linalg.norm(v, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(u * v, axis=-1), -1, 1)))


# --- registry --------------------------------------------------------------------------
def test_registry_holds_the_six_dialects_with_extensions():
    assert {k: d.extension for k, d in DIALECTS.items()} == {
        "linuxcnc-joint": "ngc", "linuxcnc-tcp": "ngc", "fanuc-g43.4": "nc", "fanuc-g43.5": "nc",
        "siemens-traori": "mpf", "heidenhain-tcpm": "h"}
    for name, d in DIALECTS.items():
        assert d.name == name and d.description and callable(d.render)


def test_unknown_dialect_raises_post_error_listing_known_ones(prog):
    with pytest.raises(PostError) as exc:
        get_dialect("haas-ish")
    msg = str(exc.value)
    assert "haas-ish" in msg and all(name in msg for name in DIALECTS)
    with pytest.raises(PostError):
        write_program(prog, "haas-ish")


def test_each_dialect_module_documents_its_assumptions():
    import importlib

    for mod in ("linuxcnc_joint", "linuxcnc_tcp", "fanuc_g43_4", "fanuc_g43_5", "siemens_traori",
                "heidenhain_tcpm"):
        doc = importlib.import_module(f"orient_opt.post.{mod}").__doc__
        assert "Assumptions" in doc and "feed" in doc.lower() and "safe start" in doc.lower()


# --- every dialect: poses read back equal the ProgramData ------------------------------
@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_feed_moves_are_the_poses_in_order(prog, dialect):
    fm = feed_moves(parsed(prog, dialect))
    assert len(fm) == prog.n_poses
    if dialect == "linuxcnc-joint":
        got = np.array([[m.pos[a] for a in "XYZAC"] for m in fm])
        got[:, 3:] = np.radians(got[:, 3:])
        tip, _ = physical_forward(prog.machine, prog.tool_length, got)
        np.testing.assert_allclose(tip, prog.tips, atol=TOL_MM)
        np.testing.assert_allclose(got[:, 3:], prog.joints[:, 3:], atol=np.radians(TOL_DEG))
    else:
        got = np.array([_xyz(m) for m in fm])
        np.testing.assert_allclose(got, prog.tips, atol=TOL_MM)


@pytest.mark.parametrize("dialect", ANGLE_DIALECTS)
def test_rotary_words_are_the_plans_joint_angles_in_degrees(prog, dialect):
    fm = feed_moves(parsed(prog, dialect))
    got = np.array([[m.pos["A"], m.pos["C"]] for m in fm])
    np.testing.assert_allclose(got, np.degrees(prog.joints[:, 3:]), atol=TOL_DEG)
    assert got[:, 1].max() > 360.0          # unwrapped C is written as is, not wrapped


@pytest.mark.parametrize("dialect", list(VECTOR_DIALECTS))
def test_vector_words_are_the_unit_tool_axes(prog, dialect):
    keys = VECTOR_DIALECTS[dialect]
    fm = feed_moves(parsed(prog, dialect))
    got = np.array([[m.given[k] for k in keys] for m in fm])    # written on every block
    np.testing.assert_allclose(got, prog.tool_axes, atol=TOL_VEC)


@pytest.mark.parametrize("dialect", [d for d in DIALECTS if d != "linuxcnc-joint"])
def test_tcp_dialects_cut_at_the_tip_feed_and_plunge_at_the_plunge_feed(prog, dialect):
    fm = feed_moves(parsed(prog, dialect))
    starts = set(prog.starts.tolist())
    for i, m in enumerate(fm):
        want = prog.plunge_mm_min if i in starts else prog.feed_mm_min
        assert m.feed == pytest.approx(want, abs=1e-3), (dialect, i, m.line)


def test_joint_program_inverse_time_words_give_the_block_times(prog):
    fm = feed_moves(parsed(prog, "linuxcnc-joint"))
    assert all(m.inverse_time for m in fm)
    times = 60.0 / np.array([m.given_f for m in _with_line_f(fm)])
    starts = np.flatnonzero(np.r_[True, prog.retract_before[1:]])
    cut = np.setdiff1d(np.arange(prog.n_poses), starts)
    written = DIALECTS["linuxcnc-joint"].prepare(prog).block_times    # corners slowed, see below
    np.testing.assert_allclose(times[cut], written[cut - 1], rtol=1e-7)
    assert np.all(written >= prog.block_times * (1 - 1e-12))
    # the plunges take retract / plunge feed
    np.testing.assert_allclose(times[starts], prog.retract / prog.plunge_mm_min * 60, rtol=1e-7)


def _with_line_f(moves):
    """Attach the F word written on each line (G93 needs one on every G1)."""
    out = []
    for m in moves:
        f = [v for k, v in words(m.line) if k == "F"]
        assert f, f"G93 feed block without an F word: {m.line!r}"
        m.given_f = f[0]
        out.append(m)
    return out


# --- joint program replayed through the forward kinematics -----------------------------
@pytest.mark.parametrize("sense", [(1, 1), (-1, -1), (1, -1)])
def test_joint_program_replayed_through_the_table_kinematics_reproduces_tips_and_axes(sense):
    m = load_machine("xyzac-trt", tool_length=50.0, rotary_sense=sense)
    p = make_program(m)
    fm = feed_moves(read_iso(write_program(p, "linuxcnc-joint")))
    q = np.array([[mv.pos[a] for a in "XYZAC"] for mv in fm])
    q[:, 3:] = np.radians(q[:, 3:])
    tip, axis = physical_forward(m, p.tool_length, q)
    assert np.max(np.linalg.norm(tip - p.tips, axis=1)) < TOL_MM
    assert np.max(_angle_deg(axis, p.tool_axes)) < TOL_DEG


def test_joint_program_retract_and_approach_points_lie_on_the_tool_axis(prog):
    m = prog.machine
    moves = read_iso(write_program(prog, "linuxcnc-joint"))
    idx_feed = [i for i, mv in enumerate(moves) if not mv.rapid]
    for k in range(1, prog.n_poses):
        between = moves[idx_feed[k - 1] + 1: idx_feed[k]]
        assert bool(between) == bool(prog.retract_before[k])
        if between:
            q = np.array([[mv.pos[a] for a in "XYZAC"] for mv in (between[0], between[-1])])
            q[:, 3:] = np.radians(q[:, 3:])
            tip, _ = physical_forward(m, prog.tool_length, q)
            np.testing.assert_allclose(tip[0], prog.tips[k - 1] + prog.retract * prog.tool_axes[k - 1],
                                       atol=TOL_MM)
            np.testing.assert_allclose(tip[1], prog.tips[k] + prog.retract * prog.tool_axes[k], atol=TOL_MM)


@pytest.mark.parametrize("dialect", [d for d in DIALECTS if d != "linuxcnc-joint"])
def test_tcp_dialects_retract_and_link_along_the_tool_axis(prog, dialect):
    moves = parsed(prog, dialect)
    idx_feed = [i for i, mv in enumerate(moves) if not mv.rapid]
    for k in range(1, prog.n_poses):
        between = moves[idx_feed[k - 1] + 1: idx_feed[k]]
        assert bool(between) == bool(prog.retract_before[k]), (dialect, k)
        if between:
            np.testing.assert_allclose(_xyz(between[0]),
                                       prog.tips[k - 1] + prog.retract * prog.tool_axes[k - 1], atol=TOL_MM)
            np.testing.assert_allclose(_xyz(between[-1]),
                                       prog.tips[k] + prog.retract * prog.tool_axes[k], atol=TOL_MM)


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_program_starts_and_ends_at_safe_machine_z(prog, dialect):
    moves = parsed(prog, dialect)
    first, last = moves[0], moves[-1]
    assert first.machine and first.rapid and first.given == {"Z": pytest.approx(prog.safe_z)}
    assert last.machine and last.rapid and last.given == {"Z": pytest.approx(prog.safe_z)}
    # the move before the first plunge is the approach point of pose 0 (tip + retract * axis);
    # both LinuxCNC dialects make it in joint space (the TCP one switches to TCP after it)
    i0 = next(i for i, mv in enumerate(moves) if not mv.rapid)
    app = moves[i0 - 1]
    if dialect in ("linuxcnc-joint", "linuxcnc-tcp"):
        q = np.array([[app.pos[a] for a in "XYZAC"]])
        q[:, 3:] = np.radians(q[:, 3:])
        tip = physical_forward(prog.machine, prog.tool_length, q)[0][0]
    else:
        tip = _xyz(app)
    np.testing.assert_allclose(tip, prog.tips[0] + prog.retract * prog.tool_axes[0], atol=TOL_MM)


def test_start_moves_above_the_approach_point_at_safe_machine_z(prog):
    """Before descending, the tool is at machine Z = safe_z above the approach point."""
    moves = read_iso(write_program(prog, "linuxcnc-joint"))
    i0 = next(i for i, mv in enumerate(moves) if not mv.rapid)
    above, app = moves[i0 - 2], moves[i0 - 1]
    assert above.pos["Z"] == pytest.approx(prog.safe_z)
    assert (above.pos["X"], above.pos["Y"]) == pytest.approx((app.pos["X"], app.pos["Y"]))
    # the TCP dialect makes the same moves in joint space, the descent too, then switches to TCP
    tcp = read_iso(write_program(prog, "linuxcnc-tcp"))
    j0 = next(i for i, mv in enumerate(tcp) if not mv.rapid)
    assert tcp[j0 - 2].pos == pytest.approx(above.pos)
    assert tcp[j0 - 1].pos == pytest.approx(app.pos)


def test_tcp_safe_start_switches_to_tcp_only_at_the_approach_point(prog):
    lines = write_program(prog, "linuxcnc-tcp").splitlines()
    m428 = lines.index("M428")
    plunge = next(i for i, ln in enumerate(lines) if ln.startswith("G1 "))
    # above, then down to the approach point, both in joint space; then G43 and M428; no
    # rapid between the switch and the plunge
    assert lines[m428 - 1] == f"G43 H{prog.tool_number}"
    assert lines[m428 - 2].startswith("G0 ") and lines[m428 - 3].startswith("G0 ")
    assert not any(ln.startswith("G0 ") for ln in lines[m428:plunge])


# --- dialect specifics -----------------------------------------------------------------
def test_fanuc_programs_activate_and_cancel_tool_centre_point_control(prog):
    for dialect, code in (("fanuc-g43.4", "G43.4"), ("fanuc-g43.5", "G43.5")):
        text = write_program(prog, dialect)
        lines = text.splitlines()
        assert lines[0] == "%" and lines[-1] == "%" and re.fullmatch(r"O0001 \(.*\)", lines[1])
        tcp_on = [i for i, ln in enumerate(lines) if code in ln and not ln.startswith("(")]
        assert len(tcp_on) == 1 and f"{code} H3" in lines[tcp_on[0]]
        first_feed = next(i for i, ln in enumerate(lines) if ln.startswith("G1 "))
        last_feed = max(i for i, ln in enumerate(lines) if ln.startswith("G1 "))
        g49 = [i for i, ln in enumerate(lines) if ln == "G49"]
        assert tcp_on[0] < first_feed and g49 and g49[-1] > last_feed
        assert "G21" in text and "G90" in text and "G94" in text and "T3 M06" in text


def test_siemens_program_uses_traori_oriwks_orivect_in_that_order(prog):
    lines = write_program(prog, "siemens-traori").splitlines()
    order = [lines.index(k) for k in ("D1", "TRAORI", "ORIWKS", "ORIVECT", "TRAFOOF")]
    first_feed = next(i for i, ln in enumerate(lines) if ln.startswith("G1 "))
    assert order == sorted(order) and order[3] < first_feed < order[4]
    assert "G71" in lines[[i for i, ln in enumerate(lines) if not ln.startswith(";")][0]]


def test_heidenhain_program_is_a_numbered_tcpm_program(prog):
    lines = write_program(prog, "heidenhain-tcpm").splitlines()
    assert lines[0] == "0 BEGIN PGM arc_fixture MM" and lines[-1].endswith("END PGM arc_fixture MM")
    body = [ln.split(" ", 1)[1] for ln in lines]
    on = body.index("FUNCTION TCPM F TCP AXIS POS PATHCTRL AXIS")
    off = body.index("FUNCTION RESET TCPM")
    feeds = [i for i, b in enumerate(body) if b.startswith("L ") and "FMAX" not in b]
    assert on < feeds[0] and feeds[-1] < off and "TOOL CALL 3 Z" in body
    assert all(re.fullmatch(r"L( [XYZAC][+-]\d+\.\d{4}){5} R0 F(1500|600)\.000", body[i]) for i in feeds)


def test_linuxcnc_joint_program_uses_inverse_time_and_no_length_compensation(prog):
    lines = write_program(prog, "linuxcnc-joint").splitlines()
    code = [ln for ln in lines if not ln.startswith("(")]
    assert code[0].split() == ["G21", "G90", "G17", "G40", "G49", "G80", "G94", "G54"]
    assert not any(re.search(r"G43\b", ln) for ln in code)
    g1 = [ln for ln in code if ln.startswith("G1 ")]
    assert all(" F" in ln for ln in g1)
    assert code.index("G93") < code.index(g1[0]) and code[-1] == "M2"


def test_linuxcnc_tcp_program_applies_tool_length_before_the_first_tcp_move(prog):
    code = [ln for ln in write_program(prog, "linuxcnc-tcp").splitlines() if not ln.startswith("(")]
    g43 = code.index("G43 H3")
    above = next(i for i, ln in enumerate(code) if ln.startswith("G0 X"))      # joint space
    first_tcp = next(i for i, ln in enumerate(code) if ln.startswith("G0 X") and i > code.index("M428"))
    assert code.index("G53 G0 Z110.0000") < above < g43 < code.index("M428") < first_tcp
    assert "G93" not in code


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_numbers_have_no_exponent_and_no_negative_zero(dialect):
    p = make_program()
    # force values that format to zero from the negative side and tiny block times
    tips = p.tips.copy()
    tips[0, 0] = -1e-9
    joints = p.joints.copy()
    joints[0, 0] = -1e-9
    text = write_program(dataclasses.replace(p, tips=tips, joints=joints, block_times=p.block_times * 1e-3),
                         dialect, verify=False)
    code = "\n".join(re.sub(r"\([^)]*\)|;.*", "", ln) for ln in text.splitlines())
    assert not re.search(r"\d[eE][-+]?\d", code)
    assert not re.search(r"-0\.0+(?!\d*[1-9])", code)


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_header_names_job_machine_tool_and_metrics(prog, dialect):
    text = write_program(prog, dialect).lower()
    head = text[: text.index("assumptions")]
    assert "arc-fixture" in head and "xyzac-trt" in head and "ball end mill r3" in head
    assert "t3" in head and "50.000 mm" in head
    for key, value in METRICS.items():
        assert f"{key} = {value:.6g}".lower() in head
    assert "warning" not in text and "m0\n" not in text and "stop\n" not in text


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_header_warnings_come_first_and_stop_the_program(dialect):
    warn = ["INFEASIBLE PLAN: 3 poses collide (holder)", "INFEASIBLE PLAN: 1 A limit violation"]
    text = write_program(make_program(warnings=warn), dialect)
    lines = text.splitlines()
    first_code = next(i for i, ln in enumerate(lines)
                      if not re.match(r"^(%|O\d+ |\d+ BEGIN PGM|\(|;|\d+ ;)", ln))
    head = "\n".join(lines[:first_code]).upper()
    assert head.index("WARNING") < head.index("JOB:")        # before everything else
    assert "3 POSES COLLIDE" in head and "1 A LIMIT VIOLATION" in head
    stop = next(i for i, ln in enumerate(lines) if re.search(r"\b(M0|M00|STOP)$", ln))
    first_move = next(i for i, ln in enumerate(lines)
                      if re.match(r"^(\d+ )?(G0|G1|L|G53 G0|G90 G53 G0|SUPA G0) ", ln))
    assert stop < first_move
    if dialect.startswith("linuxcnc"):
        assert "(MSG, WARNING: INFEASIBLE PLAN: 3 poses collide [holder])" in lines


def test_comments_cannot_break_the_parenthesis_syntax():
    p = make_program(job_name="job (v2) msg, 100%", warnings=["bad (nested) text"])
    for dialect in ("linuxcnc-joint", "fanuc-g43.4"):
        for ln in write_program(p, dialect).splitlines():
            if ln.startswith("("):
                assert ln.endswith(")") and ln.count("(") == 1 and ln.count(")") == 1, ln
                assert "%" not in ln


def test_spindle_speed_is_started_and_stopped_when_given():
    p = make_program(spindle_rpm=12000)
    assert "S12000 M3" in write_program(p, "linuxcnc-joint").splitlines()
    assert "TOOL CALL 3 Z S12000" in write_program(p, "heidenhain-tcpm")
    assert "M5" in write_program(p, "siemens-traori").splitlines()


def test_single_pose_program_renders():
    p = make_program(n_per_pass=1, passes=1)
    for dialect in DIALECTS:
        assert len(feed_moves(parsed(p, dialect))) == 1


# --- motion model ----------------------------------------------------------------------
def test_motion_sequence_kinds(prog):
    mo = build_motion(prog)
    k = mo.kind.tolist()
    assert k[:4] == [pg.START_LIFT, pg.START_ROTATE, pg.ABOVE, pg.APPROACH]
    assert k[-2:] == [pg.RETRACT, pg.END_LIFT]
    assert k.count(pg.PLUNGE) == 3 and k.count(pg.CUT) == prog.n_poses - 3
    assert k.count(pg.RETRACT) == 3 and k.count(pg.APPROACH) == 3
    assert mo.pose[mo.pose >= 0].tolist() == list(range(prog.n_poses))


# --- validation ------------------------------------------------------------------------
def test_inconsistent_joints_and_tips_are_refused(prog):
    bad = prog.joints.copy()
    bad[5, 0] += 0.01
    with pytest.raises(PostError, match="pose 5"):
        write_program(dataclasses.replace(prog, joints=bad), "linuxcnc-joint")


@pytest.mark.parametrize("field,value,exc,match", [
    ("tips", np.zeros((3, 3)), ShapeError, "tips"),
    ("joints", np.zeros((24, 4)), ShapeError, "joints"),
    ("block_times", np.ones(5), ShapeError, "block_times"),
    ("tool_axes", np.tile([0.0, 0.0, 2.0], (24, 1)), ToolAxisError, "tool_axes"),
    ("feed_mm_min", -5.0, InputError, "feed_mm_min"),
    ("retract", 0.0, InputError, "retract"),
    ("tool_number", 1.5, InputError, "tool_number"),
    ("job_name", "", InputError, "job_name"),
    ("warnings", "one string", InputError, "warnings"),
    ("program_number", 0, InputError, "program_number"),
])
def test_bad_program_data_raises_naming_the_field(prog, field, value, exc, match):
    with pytest.raises(exc, match=match):
        dataclasses.replace(prog, **{field: value})


def test_non_positive_block_time_names_the_block(prog):
    bt = prog.block_times.copy()
    bt[4] = 0.0
    with pytest.raises(InputError, match="block 4"):
        dataclasses.replace(prog, block_times=bt)


def test_program_data_is_frozen_and_its_arrays_read_only(prog):
    with pytest.raises(dataclasses.FrozenInstanceError):
        prog.feed_mm_min = 1.0
    with pytest.raises(ValueError):
        prog.joints[0, 0] = 1.0


def test_safe_z_defaults_to_the_top_of_z_travel(prog):
    p = dataclasses.replace(prog, safe_z=None)
    assert p.safe_z == pytest.approx(prog.machine.position_max[2])


def test_write_program_rejects_other_types():
    with pytest.raises(PostError, match="ProgramData"):
        write_program({"joints": []}, "linuxcnc-joint")


def test_joint_program_refuses_joints_computed_for_another_tool_length():
    m0 = load_machine("xyzac-trt", tool_length=0.0)
    p = make_program(m0, tool_length=50.0)
    with pytest.raises(PostError, match="tool_length"):
        write_program(p, "linuxcnc-joint")
    write_program(p, "linuxcnc-tcp")        # the controller applies the length under TCP


def test_joint_program_refuses_joints_computed_for_another_tool_length_on_a_tilting_head():
    mh = load_machine("xyzac-hh", tool_length=0.0)
    p = make_program(mh, tool_length=50.0)
    with pytest.raises(PostError, match="tool_length"):
        write_program(p, "linuxcnc-joint")
    write_program(p, "fanuc-g43.4")         # the controller applies the length under TCP


def test_passes_of_a_single_pose_are_each_approached_and_left(prog):
    rb = np.zeros(prog.n_poses, bool)
    rb[[3, 4, 5]] = True                       # poses 3 and 4 are one-pose passes
    p = dataclasses.replace(prog, retract_before=rb)
    mo = build_motion(p)
    assert mo.pose[mo.pose >= 0].tolist() == list(range(p.n_poses))
    assert mo.pose[mo.kind == pg.PLUNGE].tolist() == [0, 3, 4, 5]
    moves = read_iso(write_program(p, "linuxcnc-tcp"))
    idx_feed = [i for i, mv in enumerate(moves) if not mv.rapid]
    gaps = [idx_feed[k] - idx_feed[k - 1] - 1 for k in range(1, p.n_poses)]
    assert [k + 1 for k, g in enumerate(gaps) if g] == [3, 4, 5] and set(gaps) == {0, 2}



# --- conventions a machinist expects, every dialect -----------------------------------
#: dialect -> (spindle start, coolant on, spin-up dwell, blend tolerance word, coolant off,
#: spindle stop, program end), as regular expressions on the code lines; coolant off None:
#: the program end stops it (LinuxCNC's M2).
CONVENTIONS = {
    "linuxcnc-joint": (r"^S12000 M3$", r"^M8$", r"^G4 P2\.000$", r"^G64 P0\.0031$", None, r"^M5$", r"^M2$"),
    "linuxcnc-tcp": (r"^S12000 M3$", r"^M8$", r"^G4 P2\.000$", r"^G64 P0\.0031$", None, r"^M5$", r"^M2$"),
    "fanuc-g43.4": (r"^S12000 M03$", r"^M08$", r"^G04 P2000$", r"^G05\.1 Q1$", r"^M09$", r"^M05$", r"^M30$"),
    "fanuc-g43.5": (r"^S12000 M03$", r"^M08$", r"^G04 P2000$", r"^G05\.1 Q1$", r"^M09$", r"^M05$", r"^M30$"),
    "siemens-traori": (r"^S12000 M3$", r"^M8$", r"^G4 F2\.000$", r"^CYCLE832\(0\.0031, _ORI_FINISH, 0\.100\)$",
                       r"^M9$", r"^M5$", r"^M30$"),
    "heidenhain-tcpm": (r"^\d+ L Z\+110\.0000 R0 FMAX M91 M3 M8$", r"^\d+ L Z\+110\.0000 R0 FMAX M91 M3 M8$",
                        r"^\d+ CYCL DEF 9\.1 DWELL 2\.000$", r"^\d+ CYCL DEF 32\.1 T0\.0031$",
                        r"^\d+ L Z\+110\.0000 R0 FMAX M91 M5 M9$", r"^\d+ L Z\+110\.0000 R0 FMAX M91 M5 M9$",
                        r"^\d+ L Z\+110\.0000 R0 FMAX M91 M30$"),
}
_MOVE = re.compile(r"^(\d+ )?(G0|G1|L [XYZAC]|G53 G0|G90 G53 G0|SUPA G0)")


def _code(text):
    return [ln for ln in text.splitlines() if not re.match(r"^(\d+ )?[(;]", ln)]


def _first(lines, pattern, start=0):
    for i in range(start, len(lines)):
        if re.search(pattern, lines[i]):
            return i
    raise AssertionError(f"no line matches {pattern!r}")


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_spindle_coolant_and_dwell_come_before_the_first_feed_move(dialect):
    lines = _code(write_program(make_program(spindle_rpm=12000, blend_tol=0.0031), dialect))
    spin, cool, dwell, tol, *_ = CONVENTIONS[dialect]
    first_feed = _first(lines, r"^(\d+ )?(G1 |L .* F\d)")
    i_spin, i_cool, i_dwell = _first(lines, spin), _first(lines, cool), _first(lines, dwell)
    assert i_spin <= i_cool < i_dwell < first_feed
    assert _first(lines, tol) < first_feed
    # no move towards the part during the spin-up: the moves before the dwell are the
    # lift to the clearance plane and the rotation (plus Heidenhain's M-function block)
    assert all(not re.match(r"^(\d+ )?(G0|G1|L) .*\bX[-+\d]", ln) for ln in lines[:i_dwell])


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_coolant_and_spindle_stop_after_the_last_cut_then_the_program_ends(dialect):
    lines = _code(write_program(make_program(spindle_rpm=12000), dialect))
    *_, cool_off, spin_off, end = CONVENTIONS[dialect]
    last_feed = max(i for i, ln in enumerate(lines) if re.match(r"^(\d+ )?(G1 |L .* F\d)", ln))
    assert last_feed < _first(lines, cool_off or end, last_feed) <= _first(lines, end, last_feed)
    assert last_feed < _first(lines, spin_off, last_feed)


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_spindle_runs_counter_clockwise_with_m4(dialect):
    text = write_program(make_program(spindle_rpm=8000, spindle_direction="ccw"), dialect)
    assert re.search(r"\bM0?4\b", text) and not re.search(r"\bM0?3\b", "\n".join(_code(text)))


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_mist_and_no_coolant(dialect):
    mist = "\n".join(_code(write_program(make_program(spindle_rpm=8000, coolant="mist"), dialect)))
    assert re.search(r"\bM0?7\b", mist) and not re.search(r"\bM0?8\b", mist)
    off = "\n".join(_code(write_program(make_program(spindle_rpm=8000, coolant="off"), dialect)))
    assert not re.search(r"\bM0?[789]\b", off)


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_header_states_spindle_work_offset_tool_length_kinematics_and_tolerance(dialect):
    text = write_program(make_program(spindle_rpm=12000, blend_tol=0.0031), dialect).lower()
    head = text[: text.index("assumptions")]
    for word in ("spindle: 12000 rpm", "coolant: flood", "plunge feed 600.0", "tolerance 0.0031",
                 "work offsets:", "tool length:", "kinematics:"):
        assert word in head, (dialect, word)


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_program_without_spindle_speed_says_so_and_writes_no_spindle_start(dialect):
    text = write_program(make_program(spindle_rpm=None), dialect)
    assert "NOT PROGRAMMED" in text.upper()
    assert not re.search(r"\bM0?[34]\b", "\n".join(_code(text)))


def test_joint_program_switches_kinematics_itself_when_the_preset_names_the_word(prog):
    lines = _code(write_program(prog, "linuxcnc-joint"))
    assert lines.index("M429") < _first(lines, r"^G53 G0") and "M428" not in lines


def test_tcp_program_switches_to_tcp_after_the_tool_length_and_back_for_the_end_lift(prog):
    lines = _code(write_program(prog, "linuxcnc-tcp"))
    on, off = lines.index("M428"), len(lines) - 1 - lines[::-1].index("M429")
    assert lines.index("M429") < _first(lines, r"^G53 G0") < lines.index("G43 H3") < on
    feeds = [i for i, ln in enumerate(lines) if ln.startswith("G1 ") and not ln.endswith(CAPPED_RAPID)]
    assert on < feeds[0] and feeds[-1] < off < _first(lines, r"^G53 G0", off)
    assert lines[off + 1] == "G49"


def test_without_a_switch_word_the_header_asks_the_operator(prog):
    m = dataclasses.replace(prog.machine, controller={})
    p = dataclasses.replace(prog, machine=m)
    for dialect in ("linuxcnc-joint", "linuxcnc-tcp"):
        text = write_program(p, dialect)
        assert "SELECT" in text and "BEFORE CYCLE START" in text
        assert not re.search(r"^M42[89]$", text, re.M)


# --- template method: families and hooks ---------------------------------------------
def test_tcp_kinematics_dialect_refuses_a_head_head_machine_naming_the_families():
    m = load_machine("xyzac-hh", tool_length=50.0)
    p = make_program(m)
    with pytest.raises(UnsupportedMachineError, match="head-head-ac") as exc:
        write_program(p, "linuxcnc-tcp")
    assert "table-table-ac" in str(exc.value) and isinstance(exc.value, PostError)
    assert not DIALECTS["linuxcnc-tcp"].supports(m) and DIALECTS["fanuc-g43.4"].supports(m)
    write_program(p, "fanuc-g43.4")          # a general TCP control drives it


def test_base_class_walks_the_motion_and_calls_the_hooks_in_order(prog):
    from orient_opt.post._base import Dialect

    class Trace(Dialect):
        name, extension, families = "trace", "txt", ("table-table-ac",)

        def __getattribute__(self, name):
            hooks = ("begin", "safe_start", "warnings", "tool_change", "joint_mode", "lift", "rotate",
                     "spindle_start", "contour_mode", "tcp_on", "rapid", "plunge", "cut", "tcp_off",
                     "spindle_stop", "end")
            if name in hooks:
                return lambda st, *mv: [name]
            return super().__getattribute__(name)

    lines = [ln for ln in Trace().render(prog).splitlines() if not ln.startswith("(")]
    n_pass = len(prog.starts)
    want = (["begin", "safe_start", "tool_change", "joint_mode", "lift", "rotate", "spindle_start",
             "contour_mode", "tcp_on", "rapid", "rapid"]
            + ["plunge", "cut", "cut", "cut", "cut", "cut", "cut", "cut", "rapid", "rapid"] * (n_pass - 1)
            + ["plunge"] + ["cut"] * 7 + ["rapid", "tcp_off", "lift", "spindle_stop", "end"])
    assert lines == want


@pytest.mark.parametrize("field,value,match", [
    ("spindle_direction", "left", "spindle_direction"),
    ("coolant", "oil", "coolant"),
    ("spin_up_s", -1.0, "spin_up_s"),
    ("plunge_mm_min", 0.0, "plunge_mm_min"),
    ("blend_tol", 0.0, "blend_tol"),
])
def test_bad_convention_fields_raise_naming_the_field(prog, field, value, match):
    with pytest.raises(InputError, match=match):
        dataclasses.replace(prog, **{field: value})


# --- the controller models: program timing and corner rounding -------------------------
def test_joint_program_slows_only_the_corners_linuxcnc_would_round_past_the_tolerance(prog):
    from orient_opt.post.linuxcnc_joint import CORNER_MARGIN
    from orient_opt.post.timing import program_timing

    d = DIALECTS["linuxcnc-joint"]
    raw = program_timing(prog, type("Raw", (), {"prepare": staticmethod(lambda q: q),
                                                                    "mode": "joint",
                                                                    "controller": "linuxcnc-2.9"})())
    done = program_timing(prog, d)
    cut = np.ones(prog.n_poses, bool)
    cut[prog.starts] = False
    assert raw.corner_error_mm[cut].max() > CORNER_MARGIN * prog.blend_tol      # the fixture needs it
    assert done.corner_error_mm[cut].max() <= CORNER_MARGIN * prog.blend_tol + 1e-9
    slowed = d.prepare(prog).block_times / prog.block_times
    assert np.any(slowed > 1.01) and np.all(slowed >= 1 - 1e-12)
    assert done.cycle_time_s > raw.cycle_time_s


def test_joint_program_model_does_not_round_the_corners_at_plunges(prog):
    from orient_opt.post.timing import program_timing

    blended = program_timing(prog, type("Blended", (), {"prepare": staticmethod(lambda q: q), "mode": "joint",
                                                        "controller": "linuxcnc-2.9"})())
    stopped = program_timing(prog, DIALECTS["linuxcnc-joint"])
    assert np.all(blended.corner_error_mm[prog.starts[1:]] > 0)
    assert np.all(stopped.corner_error_mm[prog.starts] == 0)


def zigzag_program(blend_tol=0.01) -> ProgramData:
    """One pass: along X with a 5 deg bend, a zigzag turn (90 deg) along Y, then back
    along -X (another 90 deg); the tool axis tilts more and more at every pose, so the
    TCP program keeps every pose as a block end."""
    m = load_machine("xyzac-trt", tool_length=50.0)
    tips = np.array([[0, 0, 0], [1, 0, 0], [2, 0.0875, 0], [2, 1.0875, 0], [1, 1.0875, 0], [0, 1.0875, 0.0]])
    n = len(tips)
    tilt = np.radians(10.0 + np.arange(n) ** 2.0)
    axes = np.c_[np.sin(tilt), np.zeros(n), np.cos(tilt)]
    inv = m.inverse(tips, axes)
    joints = np.asarray(inv[np.arange(n), np.argmax(inv[:, :, 3] <= 0, axis=1)], float)
    return ProgramData(job_name="zigzag", machine=m, tool="", tool_number=1, tool_length=50.0, joints=joints,
                       tips=tips, tool_axes=axes, block_times=np.full(n - 1, 0.1), feed_mm_min=600.0,
                       passes=np.zeros(n, int), retract_before=np.zeros(n, bool), blend_tol=blend_tol,
                       plunge_mm_min=300.0)


@pytest.mark.parametrize("dialect", ["linuxcnc-joint", "linuxcnc-tcp"])
def test_linuxcnc_program_stops_at_plunges_pass_ends_and_sharp_corners_only(dialect):
    from orient_opt.post.linuxcnc_joint import SHARP_CORNER_DEG

    d = DIALECTS[dialect]
    p = zigzag_program()
    q = d.prepare(p)
    assert q.n_poses == p.n_poses                  # the fixture needs every pose kept
    assert SHARP_CORNER_DEG < 90
    assert d.exact_stops(q).tolist() == [True, False, True, True, False, True]


def test_tcp_program_text_stops_at_the_sharp_corners_then_blends_again():
    d = DIALECTS["linuxcnc-tcp"]
    p = zigzag_program(blend_tol=0.0125)
    lines = write_program(p, "linuxcnc-tcp").splitlines()
    feeds = [i for i, ln in enumerate(lines) if ln.startswith("G1 ") and not ln.endswith(CAPPED_RAPID)]
    assert len(feeds) == p.n_poses                 # the plunge, then one block per pose
    stop = d.exact_stops(d.prepare(p))
    for i, s in zip(feeds, stop):
        assert (lines[i - 1] == "G61.1") == bool(s), lines[i - 1:i + 2]
        assert (lines[i + 1] == "G64 P0.0125") == bool(s), lines[i - 1:i + 2]
    assert lines.count("G61.1") == int(stop.sum()) == 4


def test_tcp_program_blends_into_each_exact_stop_at_the_reduced_tolerance_then_restores_it():
    from orient_opt.post.linuxcnc_tcp import STOP_BLEND_ROUNDING

    d = DIALECTS["linuxcnc-tcp"]
    p = zigzag_program(blend_tol=0.0125)
    lines = write_program(p, "linuxcnc-tcp").splitlines()
    feeds = [i for i, ln in enumerate(lines) if ln.startswith("G1 ") and not ln.endswith(CAPPED_RAPID)]
    stop = d.exact_stops(d.prepare(p))
    reduced = f"G64 P{np.floor(0.0125 / STOP_BLEND_ROUNDING * 1e4) / 1e4:.4f}"
    assert reduced == "G64 P0.0091"
    # pose k's block blends into a stopping block: k is not a stop, k + 1 is (pose 1 into
    # the corner at 2; pose 4 into the pass end at 5; 2 -> 3 ends at rest already)
    into = [k for k in range(1, p.n_poses - 1) if not stop[k] and stop[k + 1]]
    assert into == [1, 4]
    for k, i in enumerate(feeds):
        assert (lines[i - 1] == reduced) == (k in into), lines[i - 2:i + 2]
    assert lines.count(reduced) == len(into)
    # every stopping block is followed by the full tolerance again
    for k, i in enumerate(feeds):
        if stop[k]:
            assert lines[i + 1] == "G64 P0.0125"


def test_tcp_program_keeps_the_tolerance_into_a_stop_when_no_rotary_axis_moves():
    p = zigzag_program(blend_tol=0.0125)
    axes = np.tile([0.0, 0.0, 1.0], (p.n_poses, 1))
    m = p.machine
    inv = m.inverse(p.tips, axes)
    joints = np.asarray(inv[:, 0], float)
    joints[:, 3:] = joints[0, 3:]
    q = dataclasses.replace(p, tool_axes=axes, joints=joints)
    text = write_program(q, "linuxcnc-tcp")
    assert "G61.1" in text
    assert set(re.findall(r"^G64 P[0-9.]+$", text, re.M)) == {"G64 P0.0125"}


@pytest.mark.parametrize("turn_deg", [35.0, 60.0, 90.0, 150.0])
def test_stop_blend_rounding_is_the_asymmetric_blends_excess_at_every_angle(turn_deg):
    from orient_opt.post.linuxcnc_tcp import STOP_BLEND_ROUNDING

    def rounding(rise):
        # LinuxCNC's parabolic blend: the first block brakes at a from the tolerance
        # formula's speed over d = 2 T / cos(theta); the second rises at rise * a meanwhile
        phi = np.radians(turn_deg)
        d = 2.0 / np.sin(phi / 2.0)
        v = np.sqrt(2.0 * d)
        t = np.linspace(0.0, v, 200001)
        t_up = v / rise
        s2 = np.where(t < t_up, rise * t ** 2 / 2.0, v * t_up / 2.0 + v * (t - t_up))
        u1, u2 = np.array([1.0, 0.0]), np.array([np.cos(phi), np.sin(phi)])
        pts = (-d + v * t - t ** 2 / 2.0)[:, None] * u1 + s2[:, None] * u2

        def to_ray(u):
            s = np.clip(pts @ u, 0.0, None)
            return np.linalg.norm(pts - s[:, None] * u, axis=1)
        return np.minimum(to_ray(-u1), to_ray(u2)).max()

    assert rounding(1.0) <= 1.0 + 1e-9                 # the symmetric blend keeps G64 P
    assert rounding(2.0) / rounding(1.0) == pytest.approx(STOP_BLEND_ROUNDING, rel=1e-4)


def test_tcp_program_model_stops_at_the_sharp_corners_and_takes_their_time():
    from orient_opt.feed.lcnc import TPSettings
    from orient_opt.post.timing import program_timing

    d = DIALECTS["linuxcnc-tcp"]
    p = zigzag_program()

    class Blended(type(d)):
        def exact_stops(self, program):
            return np.zeros(program.n_poses, bool)

    blended, stopped = program_timing(p, Blended()), program_timing(p, d)
    sharp = [2, 3]
    assert np.all(blended.corner_error_mm[sharp] > 0)
    assert np.all(stopped.corner_error_mm[sharp] == 0)
    # each stop costs at most a brake from the feed to rest and back at half the
    # smallest linear acceleration, and it costs something
    a_half = 0.5 * TPSettings.from_machine(p.machine).acceleration[:3].min()
    v = p.feed_mm_min / 60.0
    rise = stopped.cycle_time_s - blended.cycle_time_s
    assert 0 < rise <= len(sharp) * 2 * v / a_half


def test_a_looser_blend_tolerance_needs_fewer_slow_corners(prog):
    d = DIALECTS["linuxcnc-joint"]
    tight = d.prepare(dataclasses.replace(prog, blend_tol=0.002)).block_times.sum()
    loose = d.prepare(dataclasses.replace(prog, blend_tol=0.02)).block_times.sum()
    assert prog.block_times.sum() <= loose < tight


def test_tcp_program_merges_poses_on_a_straight_line_and_keeps_the_others():
    m = load_machine("xyzac-trt", tool_length=50.0)
    n = 41
    tips = np.c_[np.linspace(-20, 20, n), np.full(n, 5.0), np.full(n, 3.0)]
    tips[20:, 1] += np.linspace(0, 8, n - 20) ** 2 / 8           # a bend after pose 20
    rot = np.c_[np.full(n, np.radians(-20.0)), np.linspace(0.2, 0.4, n)]   # linear rotaries
    joints = m.joints_from_rotary(tips, rot)
    axes = m.axis_from_rotary(rot)
    p = ProgramData(job_name="line", machine=m, tool="t", tool_number=1, tool_length=50.0, joints=joints,
                    tips=tips, tool_axes=axes, block_times=np.full(n - 1, 0.1), feed_mm_min=1000.0,
                    passes=np.zeros(n), retract_before=np.zeros(n, bool), path_tol=0.002, cutter_radius=3.0)
    q = DIALECTS["linuxcnc-tcp"].prepare(p)
    kept = [int(np.flatnonzero(np.all(p.tips == t, axis=1))[0]) for t in q.tips]
    assert kept[:2] == [0, 20] and kept[-1] == n - 1          # one block up to the bend
    assert not any(0 < k < 20 for k in kept)                     # the straight part is one block
    assert q.block_times.sum() == pytest.approx(p.block_times.sum())
    # every left-out pose is within path_tol of its block's chord
    for a, b in zip(kept[:-1], kept[1:]):
        d = np.diff(tips[[a, b]], axis=0)[0]
        for k in range(a + 1, b):
            lam = np.clip((tips[k] - tips[a]) @ d / (d @ d), 0, 1)
            assert np.linalg.norm(tips[k] - (tips[a] + lam * d)) <= p.path_tol + 1e-12
    fm = feed_moves(read_iso(write_program(p, "linuxcnc-tcp")))
    assert len(fm) == len(kept)


def test_tcp_program_keeps_a_pose_where_the_block_feed_changes():
    # a straight line whose second half is capped at a quarter of the feed: merged across
    # the change, the fast half would run at the slow feed
    from orient_opt.post.program import merge_collinear

    m = load_machine("xyzac-trt", tool_length=50.0)
    n = 21
    tips = np.c_[np.linspace(-20, 20, n), np.full(n, 5.0), np.full(n, 3.0)]
    rot = np.c_[np.full(n, np.radians(-20.0)), np.linspace(0.2, 0.4, n)]
    feeds = np.where(np.arange(n - 1) < 10, 1000.0, 250.0)
    seg = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    p = ProgramData(job_name="line", machine=m, tool="t", tool_number=1, tool_length=50.0,
                    joints=m.joints_from_rotary(tips, rot), tips=tips, tool_axes=m.axis_from_rotary(rot),
                    block_times=seg / feeds * 60.0, feed_mm_min=1000.0, passes=np.zeros(n),
                    retract_before=np.zeros(n, bool), path_tol=0.002, block_feeds=feeds)
    q = merge_collinear(p)
    np.testing.assert_array_equal(q.tips, tips[[0, 10, n - 1]])
    np.testing.assert_array_equal(q.block_feeds, [1000.0, 250.0])
    # each merged block at its feed takes what its blocks took
    np.testing.assert_allclose(np.linalg.norm(np.diff(q.tips, axis=0), axis=1) / q.block_feeds * 60.0,
                               q.block_times)


def test_program_timing_counts_the_spin_up_dwell_and_is_longer_than_the_path_exact_schedule(prog):
    from orient_opt.post.timing import program_timing

    with_dwell = program_timing(dataclasses.replace(prog, spindle_rpm=9000, spin_up_s=3.0), "linuxcnc-tcp")
    without = program_timing(dataclasses.replace(prog, spindle_rpm=None), "linuxcnc-tcp")
    assert with_dwell.dwell_s == 3.0 and without.dwell_s == 0.0
    assert with_dwell.cycle_time_s > without.cycle_time_s + 2.9
    look = program_timing(prog, "fanuc-g43.4")
    assert look.model == "look-ahead" and np.isnan(look.corner_error_mm).all()
    assert np.all(np.diff(with_dwell.pose_times) > 0)


def test_tcp_program_lowers_the_feed_where_the_linear_joints_would_outrun_their_limits():
    from orient_opt.post.program import JOINT_SPEED_MARGIN

    p = make_program(feed_mm_min=6000.0, plunge_mm_min=600.0)
    q = DIALECTS["linuxcnc-tcp"].prepare(p)
    assert q.block_feeds is not None and q.block_feeds.min() < p.feed_mm_min      # the fixture needs it
    fm = feed_moves(read_iso(write_program(p, "linuxcnc-tcp")))
    tips = np.array([_xyz(m) for m in fm])
    feeds = np.array([m.feed for m in fm])
    ell = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    dq = np.abs(np.diff(q.joints[:, :3], axis=0))
    cut = ~np.isin(np.arange(1, q.n_poses), q.starts)
    speed = dq[cut] * (feeds[1:][cut] / 60.0 / ell[cut])[:, None]     # average joint speed, mm/s
    assert speed.max() <= JOINT_SPEED_MARGIN * p.machine.velocity[0] * (1 + 1e-3)
    assert feeds[1:][cut].max() <= p.feed_mm_min


# --- the posts' refusals and what they write at a tool change (mutation testing) ---------
def _with_tool_change(p, machine2=None, joints_machine=None):
    """``p`` with tool 5 (gauge 40 mm) taking over at the second pass (pose 8); its poses'
    joints computed with ``joints_machine`` (default: that tool's machine)."""
    from orient_opt.post.program import ToolCall
    m2 = machine2 if machine2 is not None else load_machine("xyzac-trt", tool_length=40.0)
    jm = joints_machine if joints_machine is not None else m2
    joints = np.array(p.joints)
    joints[8:] = jm.joints_from_rotary(p.tips[8:], joints[8:, 3:])
    return dataclasses.replace(p, joints=joints, tool_changes=(
        ToolCall(pose=8, tool_number=5, tool="flat end D4", tool_length=40.0, machine=m2),))


@pytest.mark.parametrize("dialect", ["linuxcnc-joint", "linuxcnc-tcp"])
def test_linuxcnc_program_ends_with_the_lift_m5_m2_and_no_m9(dialect):
    lines = _code(write_program(make_program(spindle_rpm=12000), dialect))
    lift = max(i for i, ln in enumerate(lines) if ln.startswith("G53 G0 "))
    assert lines[lift + 1:] == ["M5", "M2"]
    assert "M9" not in lines


@pytest.mark.parametrize("dialect", ["linuxcnc-joint", "linuxcnc-tcp"])
def test_linuxcnc_program_stops_the_coolant_before_a_tool_change(dialect):
    lines = _code(write_program(_with_tool_change(make_program(spindle_rpm=12000)), dialect))
    change = lines.index("T5 M6")
    assert "M9" in lines[:change] and "M9" not in lines[change:]
    assert lines[-2:] == ["M5", "M2"]


def test_a_tool_change_program_calls_each_tool_by_number_in_every_dialect(prog):
    q = _with_tool_change(prog)
    for name in DIALECTS:
        if not get_dialect(name).supports(q.machine):
            continue
        text = write_program(q, name)
        calls = [int(a or b) for a, b in re.findall(r"\bT(\d+) M0?6\b|\bTOOL CALL (\d+)", text)]
        assert calls == [3, 5], (name, calls)
        assert "None" not in text, name


def test_each_tools_part_is_checked_against_its_own_machine(prog):
    from orient_opt.post.program import verify_consistency
    verify_consistency(_with_tool_change(prog))                  # consistent: no error
    wrong = _with_tool_change(prog, joints_machine=prog.machine)  # joints of the first tool's length
    with pytest.raises(PostError, match="disagree"):
        verify_consistency(wrong)


def test_a_program_whose_axes_are_a_hundredth_of_a_degree_off_is_refused(prog):
    axes = np.array(prog.tool_axes)
    a = np.radians(0.01)
    x, z = axes[5, 0], axes[5, 2]
    axes[5, 0], axes[5, 2] = np.cos(a) * x + np.sin(a) * z, -np.sin(a) * x + np.cos(a) * z
    bad = dataclasses.replace(prog, tool_axes=axes)
    for name in DIALECTS:
        with pytest.raises(PostError, match="disagree at pose 5"):
            get_dialect(name).render(bad)


def _capped_ok(p, capped):
    dq = np.abs(np.diff(p.joints[:, :3], axis=0))
    ell = np.linalg.norm(np.diff(p.tips, axis=0), axis=1)
    vlim = pg.JOINT_SPEED_MARGIN * np.asarray(p.machine.velocity)[:3] * 60.0
    moving = ell > 0
    speed = dq[moving] * capped.block_feeds[moving, None] / ell[moving, None]
    return np.all(speed <= vlim * (1 + 1e-9)), np.isclose(speed, vlim, rtol=1e-9).any()


def test_capped_blocks_keep_every_linear_joint_within_its_share_of_the_limit(prog):
    slow = dataclasses.replace(prog, machine=prog.machine.with_(velocity=np.r_[0.2, 0.2, 0.2, prog.machine.velocity[3:]]))
    capped = pg.cap_joint_speed(slow)
    within, at_cap = _capped_ok(slow, capped)
    assert within and at_cap and capped.block_feeds.min() < slow.feed_mm_min


def test_a_two_pose_program_is_capped_too(prog):
    slow = dataclasses.replace(prog, machine=prog.machine.with_(velocity=np.r_[0.2, 0.2, 0.2, prog.machine.velocity[3:]]))
    full = pg.cap_joint_speed(slow).block_feeds
    k = int(np.argmin(full))
    two = dataclasses.replace(slow, joints=slow.joints[k:k + 2], tips=slow.tips[k:k + 2],
                              tool_axes=slow.tool_axes[k:k + 2], block_times=slow.block_times[k:k + 1],
                              passes=slow.passes[k:k + 2], retract_before=np.array([True, False]))
    assert pg.cap_joint_speed(two).block_feeds.tolist() == [full[k]]


def test_a_block_whose_tip_does_not_move_keeps_the_cut_feed(prog):
    tips = np.array(prog.tips)
    tips[5] = tips[4]
    still = dataclasses.replace(prog, tips=tips)
    assert pg.cap_joint_speed(still).block_feeds[4] == prog.feed_mm_min


def test_the_plans_own_lower_block_feeds_stay_an_upper_bound_of_the_cap(prog):
    bf = np.full(prog.n_poses - 1, prog.feed_mm_min)
    bf[[2, 9]] = 7.0
    capped = pg.cap_joint_speed(dataclasses.replace(prog, block_feeds=bf))
    free = pg.cap_joint_speed(prog).block_feeds
    np.testing.assert_array_equal(capped.block_feeds, np.minimum(free, bf))
    assert capped.block_feeds[2] == capped.block_feeds[9] == 7.0


@pytest.mark.parametrize("name", ["fanuc-g43.4", "fanuc-g43.5", "siemens-traori"])
def test_feed_words_have_three_decimals_and_are_written_where_the_feed_changes(prog, name):
    # the dialects that write the shared G1 ... F<mm/min> cut and plunge words
    lines = write_program(prog, name).splitlines()
    g1 = [ln for ln in lines if re.search(r"\bG0?1\b", ln)]
    feeds = [re.search(r"\bF(\S+)", ln).group(1) for ln in g1 if re.search(r"\bF", ln)]
    assert feeds and all(re.fullmatch(r"\d+\.\d{3}", f) for f in feeds), (name, feeds)
    # a plunge and the first cut after it per pass: the feed changes there and nowhere else
    assert len(feeds) == 2 * len(np.unique(prog.passes)), (name, feeds)


def test_a_tool_change_programs_motion_is_its_tools_parts_in_order_with_a_change_between(prog):
    q = _with_tool_change(prog)
    mo = build_motion(q)
    first, second = (build_motion(seg) for _, seg in pg.tool_segments(q))
    n1 = len(first.kind)
    assert len(mo.kind) == n1 + 1 + len(second.kind)
    assert mo.kind[n1] == pg.TOOL_CHANGE and mo.pose[n1] == -1
    assert np.isnan(mo.joints[n1]).all() and np.isnan(mo.tips[n1]).all() and np.isnan(mo.time_s[n1])
    for f in ("kind", "joints", "tips", "axes", "time_s"):
        np.testing.assert_array_equal(getattr(mo, f)[:n1], getattr(first, f), err_msg=f)
        np.testing.assert_array_equal(getattr(mo, f)[n1 + 1:], getattr(second, f), err_msg=f)
    np.testing.assert_array_equal(mo.pose[:n1], first.pose)
    np.testing.assert_array_equal(mo.pose[n1 + 1:], np.where(second.pose >= 0, second.pose + 8, -1))
    assert mo.pose[n1 + 1:].max() == q.n_poses - 1 and (mo.pose[n1 + 1:] == 8).any()


def test_the_start_rotates_to_the_first_poses_rotaries_and_stands_above_its_approach(prog):
    mo = build_motion(prog)
    assert mo.kind[:3].tolist() == [pg.START_LIFT, pg.START_ROTATE, pg.ABOVE]
    np.testing.assert_array_equal(mo.joints[1, 3:], prog.joints[0, 3:])
    tip, axis = (np.asarray(a).reshape(3) for a in prog.machine.forward(mo.joints[2][None]))
    np.testing.assert_allclose(mo.tips[2], tip, atol=1e-12)
    np.testing.assert_allclose(mo.axes[2], axis, atol=1e-12)


def test_each_retract_leaves_along_the_axis_of_its_passes_last_pose(prog):
    mo = build_motion(prog)
    ends = np.append(prog.starts[1:] - 1, prog.n_poses - 1)
    ret = np.flatnonzero(mo.kind == pg.RETRACT)
    assert len(ret) == len(ends)
    np.testing.assert_array_equal(mo.axes[ret], prog.tool_axes[ends])
    np.testing.assert_allclose(mo.tips[ret], prog.tips[ends] + prog.retract * prog.tool_axes[ends], atol=1e-12)


def test_a_planned_links_poses_are_reached_by_rapids(prog):
    rb = np.zeros(prog.n_poses, bool)
    rb[[3, 4, 12]] = True
    mo = build_motion(dataclasses.replace(prog, rapid_before=rb))
    for i in range(prog.n_poses):
        (slot,) = np.flatnonzero(mo.pose == i)
        if rb[i]:
            assert mo.kind[slot] == pg.LINK and np.isnan(mo.time_s[slot]), i
        else:
            assert mo.kind[slot] in (pg.CUT, pg.PLUNGE) and np.isfinite(mo.time_s[slot]), i


def _held_fixture():
    """Two passes of 1000 poses each whose tool axis turns by a few hundredths of a degree a pose."""
    return make_program(n_per_pass=1000, passes=2)


def test_tcp_program_holds_the_rotaries_where_the_planned_axis_stays_within_the_tolerance():
    from orient_opt.post.linuxcnc_tcp import hold_rotaries

    p = _held_fixture()
    q = hold_rotaries(p)
    rot = np.round(np.degrees(q.joints[:, 3:]), 4)
    same = np.all(rot[1:] == rot[:-1], axis=1)
    assert same.sum() > p.n_poses // 4                  # many blocks without rotary motion
    cos = np.sum(q.tool_axes * p.tool_axes, axis=1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() <= p.orientation_tol_deg + 1e-9
    np.testing.assert_array_equal(q.tips, p.tips)        # TCP: the tips are the plan's
    tip, axis = q.machine.forward(q.joints)              # joints, tips and axes agree
    np.testing.assert_allclose(tip, q.tips, rtol=0, atol=1e-9)
    np.testing.assert_allclose(axis, q.tool_axes, rtol=0, atol=1e-6)
    ends = np.r_[p.starts, p.starts[1:] - 1, p.n_poses - 1]
    np.testing.assert_array_equal(q.joints[ends], p.joints[ends])


def test_tcp_program_holds_nothing_when_every_pose_turns_the_axis_beyond_the_tolerance():
    from orient_opt.post.linuxcnc_tcp import hold_rotaries

    p = dataclasses.replace(_held_fixture(), orientation_tol_deg=1e-4)
    assert hold_rotaries(p) is p


def test_tcp_program_text_repeats_the_rotary_words_of_held_blocks():
    from orient_opt.post.linuxcnc_tcp import hold_rotaries
    from orient_opt.post.program import cap_joint_speed, merge_collinear

    p = _held_fixture()
    # a tip path that wobbles by more than path_tol at every pose: merging leaves out none
    tips = p.tips + np.c_[np.zeros(p.n_poses), np.zeros(p.n_poses), 0.01 * (-1.0) ** np.arange(p.n_poses)]
    p = dataclasses.replace(p, tips=tips, joints=p.machine.joints_from_rotary(tips, p.joints[:, 3:]))
    assert merge_collinear(p).n_poses == p.n_poses
    text = write_program(p, "linuxcnc-tcp")
    g1 = [ln for ln in text.splitlines() if ln.startswith("G1 ")]
    ac = [re.search(r" A(\S+) C(\S+)", ln).groups() for ln in g1]
    repeats = sum(a == b for a, b in zip(ac, ac[1:]))
    assert repeats > 0
    # without the holds the rotaries move in every block of this fixture
    q = cap_joint_speed(merge_collinear(p))
    rot = np.round(np.degrees(q.joints[:, 3:]), 4)
    assert not np.any(np.all(rot[1:] == rot[:-1], axis=1))
    assert hold_rotaries(q) is not q


def test_tcp_safe_start_is_timed_in_joint_space_down_to_the_approach_point(prog):
    from orient_opt.post.timing import world_runs

    mo = build_motion(prog)
    runs, _ = world_runs(prog, "tcp")
    assert [r.world for r in runs[:3]] == ["joint", "joint", "tcp"]
    assert mo.kind[3] == pg.APPROACH
    np.testing.assert_array_equal(runs[1].joints[0, 3:], mo.joints[1, 3:])      # from the rotation
    np.testing.assert_array_equal(runs[1].joints[1:], mo.joints[2:4])           # above, approach
    np.testing.assert_array_equal(runs[2].joints[0], mo.joints[3])      # TCP from the approach point


# --- the TCP post's rapids and plunges within the linear joints' limits ----------------
def _tcp_moves(text):
    """(kind, start words, end words, F) of every move under TCP (between M428 and M429):
    kind "G0", "capped" (a G1 marked as a rapid) or "G1"."""
    out, tcp, pos, feed = [], False, None, None
    for raw in text.splitlines():
        if raw.startswith("M428"):
            tcp = True
        elif raw.startswith("M429"):
            tcp, pos = False, None
        ws = dict(words(re.sub(r"\([^)]*\)", "", raw)))
        if "F" in ws:
            feed = ws["F"]
        if not re.match(r"G[01] ", raw) or not all(k in ws for k in "XYZAC"):
            continue
        new = np.array([ws[k] for k in "XYZAC"])
        if tcp and pos is not None:
            kind = "G0" if raw.startswith("G0") else ("capped" if raw.endswith(CAPPED_RAPID) else "G1")
            out.append((kind, pos, new, feed))
        pos = new
    return out


def _peak_joint_speed(machine, a, b, seconds):
    """Largest linear joint speed (mm/s) of a TCP move a -> b (X Y Z tip, A C deg) lasting ``seconds``."""
    s = np.linspace(0.0, 1.0, 401)[:, None]
    w = a + s * (b - a)
    q = machine.joints_from_rotary(w[:, :3], np.radians(w[:, 3:]))[:, :3]
    return np.abs(np.diff(q, axis=0)).max(axis=0) / (seconds / 400)


def test_tcp_rapids_that_would_outrun_a_linear_joint_become_feed_moves_within_its_limit():
    from orient_opt.post.program import JOINT_SPEED_MARGIN

    p = make_program()
    v = p.machine.velocity
    moves = _tcp_moves(write_program(p, "linuxcnc-tcp"))
    capped = [m for m in moves if m[0] == "capped"]
    assert capped                                   # the fixture's retracts along tilted axes need it
    for _, a, b, f in capped:
        t = np.linalg.norm(b[:3] - a[:3]) / (f / 60.0)
        assert _peak_joint_speed(p.machine, a, b, t).max() <= JOINT_SPEED_MARGIN * v[0] * (1 + 1e-2)
    for kind, a, b, _ in moves:
        if kind == "G0":                            # at the world axes' limits, within the joints'
            t = max(np.max(np.abs(b[:3] - a[:3]) / v[:3]), np.max(np.radians(np.abs(b[3:] - a[3:])) / v[3:]))
            if t > 0:
                assert _peak_joint_speed(p.machine, a, b, t).max() <= v[0] * (1 + 1e-2)


def _first_feeds_after_rapids(text):
    """The first feed move (``G1`` not marked as a rapid) after each run of rapids under TCP:
    the plunges."""
    out, after = [], False
    for ln in text.splitlines():
        if ln.startswith("M428") or ln.startswith("G0 ") or ln.endswith(CAPPED_RAPID):
            after = True
        elif ln.startswith("G1 "):
            if after:
                out.append(ln)
            after = False
    return out


def test_the_feed_after_a_capped_rapid_is_written_again():
    text = write_program(make_program(), "linuxcnc-tcp")
    assert CAPPED_RAPID in text
    first = _first_feeds_after_rapids(text)
    assert len(first) == 3 and all(" F" in ln for ln in first)


def test_a_tcp_plunge_faster_than_the_z_joint_allows_is_slowed_to_it():
    from orient_opt.post.program import JOINT_SPEED_MARGIN

    p = make_program(plunge_mm_min=3000.0)
    f = np.array([dict(words(ln))["F"] for ln in _first_feeds_after_rapids(write_program(p, "linuxcnc-tcp"))])
    # along the tool axis with the rotaries still the Z joint runs at the tip's speed
    assert len(f) == 3 and np.all(f <= JOINT_SPEED_MARGIN * p.machine.velocity[2] * 60.0 + 1e-3)
    slow = np.array([dict(words(ln))["F"] for ln in _first_feeds_after_rapids(
        write_program(make_program(plunge_mm_min=600.0), "linuxcnc-tcp"))])
    assert np.all(slow == 600.0)                    # a plunge within the limit keeps its feed


def test_the_tcp_timing_model_runs_the_capped_rapids_at_their_feeds():
    from orient_opt.post.linuxcnc_tcp import LinuxCNCTCP
    from orient_opt.post.timing import program_timing

    class Uncapped(LinuxCNCTCP):
        def joint_speed_caps(self, program, motion):
            return np.full(len(motion.kind), np.inf)

    p = make_program()
    assert "(rapid)" not in Uncapped().render(p)
    assert program_timing(p, DIALECTS["linuxcnc-tcp"]).cycle_time_s > program_timing(p, Uncapped()).cycle_time_s
