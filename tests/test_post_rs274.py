"""The LinuxCNC programs run through LinuxCNC's own interpreter (``rs274`` from Debian's
``linuxcnc-uspace``) without error, and its canonical machining commands are the plan.

``rs274 -g`` runs the standalone rs274ngc interpreter in batch mode and prints one
canonical command per line (``STRAIGHT_FEED(x, y, z, a, b, c)``, ``SET_FEED_RATE(f)``);
an interpreter error goes to stderr with exit status 1.  This is an oracle independent
of the test readers: LinuxCNC's parser, modal state and inverse-time conversion.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from oracles import find_oracle, require_oracle
from orient_opt.post import DIALECTS, write_program
from orient_opt.post.linuxcnc_tcp import CAPPED_RAPID
from test_post import make_program, physical_forward, zigzag_program

RS274 = find_oracle("rs274")
#: LinuxCNC's switchable xyzac-trt sample configuration (its REMAP of M428/M429 lets
#: the interpreter run the kinematics switches the programs carry); same package as rs274.
SAMPLE_CONFIG = Path("/usr/share/doc/linuxcnc/examples/sample-configs/sim/axis/vismach/5axis/"
                     "table-rotary-tilting")


@pytest.fixture(autouse=True)
def _rs274():
    require_oracle("rs274")      # fails without it (skips only where the switch allows)
    assert (SAMPLE_CONFIG / "xyzac-trt.ini").is_file(), \
        f"linuxcnc-uspace's xyzac-trt sample configuration is missing: {SAMPLE_CONFIG}"

_CANON = re.compile(r"^\s*\d+ N\.+ (\w+)\((.*)\)\s*$")


def run_rs274(tmp_path, text: str, tool_number: int = 3, var: dict | None = None, ok: bool = True):
    """Run the interpreter under the sample configuration's INI file; returns the
    canonical commands as (name, args) tuples (and the stdout with ``ok=False``)."""
    cfg = tmp_path / "cfg"
    shutil.copytree(SAMPLE_CONFIG, cfg, dirs_exist_ok=True)
    # the sample remaps read a HAL pin, which exists only in a running LinuxCNC: the
    # interpreter alone gets remaps that set the same analog output (M68 E3)
    for code, kins in (("428", 1), ("429", 0)):
        (cfg / "remap_subs" / f"{code}remap.ngc").write_text(
            f"o<{code}remap>sub\nM68 E3 Q{kins}\no<{code}remap>endsub\n")
    prog = tmp_path / "program.ngc"
    prog.write_text(text)
    table = tmp_path / "tool.tbl"
    # zero length: the canonical positions are then the programmed ones (the Machine
    # already holds the gauge length in the joint program; G43 adds the table's length)
    table.write_text(f"T{tool_number} P{tool_number} Z0 D6 ;test tool\n")
    cmd = [RS274, "-g", "-i", str(cfg / "xyzac-trt.ini"), "-t", str(table)]
    if var:
        (tmp_path / "params.var").write_text("".join(f"{k}\t{v}\n" for k, v in var.items()))
        cmd += ["-v", str(tmp_path / "params.var")]
    res = subprocess.run(cmd + [str(prog)], capture_output=True, text=True,
                         stdin=subprocess.DEVNULL, timeout=120, cwd=cfg)
    out, capped = [], False
    for ln in res.stdout.splitlines():
        m = _CANON.match(ln)
        if m:
            name = m.group(1)
            # a rapid the TCP post writes as a feed move at the joints' speed limit (its
            # comment comes first): STRAIGHT_FEED_RAPID, so that STRAIGHT_FEED is the poses
            if name == "COMMENT" and m.group(2) == f'"{CAPPED_RAPID[1:-1]}"':
                capped = True
            elif name in ("STRAIGHT_FEED", "STRAIGHT_TRAVERSE"):
                name, capped = (name + "_RAPID" if capped else name), False
            out.append((name, m.group(2)))
    if not ok:
        return out, res.stdout + res.stderr
    assert res.returncode == 0, f"rs274 failed ({res.returncode}): {res.stderr.strip()[-500:]}"
    err = [ln for ln in res.stderr.splitlines() if ln.strip() and ln.strip() != "executing"]
    assert not err, f"rs274 reported: {err[:5]}"
    assert any(c == "PROGRAM_END" for c, _ in out), "rs274 did not reach the program end"
    return out


def _floats(args: str) -> list[float]:
    return [float(v) for v in re.findall(r"[-+]?\d+\.\d+", args)]


def test_rs274_runs_the_joint_program_and_feeds_through_the_joints(tmp_path):
    p = make_program()
    canon = run_rs274(tmp_path, write_program(p, "linuxcnc-joint"))
    feeds = np.array([_floats(a) for c, a in canon if c == "STRAIGHT_FEED"])
    assert feeds.shape == (p.n_poses, 6)                 # x y z a b c
    q = feeds[:, [0, 1, 2, 3, 5]]
    q[:, 3:] = np.radians(q[:, 3:])
    tip = physical_forward(p.machine, p.tool_length, q)[0]   # gauge line = tip + tool length
    np.testing.assert_allclose(tip, p.tips, atol=2e-3)
    np.testing.assert_allclose(q[:, 3:], p.joints[:, 3:], atol=np.radians(1e-3))


def test_rs274_inverse_time_rates_give_the_block_times(tmp_path):
    """In G93 LinuxCNC turns F into a rate = XYZ length * F; length / rate is the block time."""
    p = make_program()
    canon = run_rs274(tmp_path, write_program(p, "linuxcnc-joint"))
    rate, prev, times = None, None, []
    for c, a in canon:
        if c == "SET_FEED_RATE":
            rate = _floats(a)[0]
        elif c in ("STRAIGHT_FEED", "STRAIGHT_TRAVERSE"):
            pos = np.array(_floats(a))
            if c == "STRAIGHT_FEED":
                times.append(np.linalg.norm(pos[:3] - prev[:3]) / rate * 60.0)
            prev = pos
    times = np.array(times)
    starts = np.flatnonzero(np.r_[True, p.retract_before[1:]])
    cut = np.setdiff1d(np.arange(p.n_poses), starts)
    written = DIALECTS["linuxcnc-joint"].prepare(p).block_times
    np.testing.assert_allclose(times[cut], written[cut - 1], rtol=1e-3)


def test_rs274_runs_the_tcp_program_and_feeds_through_the_tips(tmp_path):
    p = make_program()
    canon = run_rs274(tmp_path, write_program(p, "linuxcnc-tcp"))
    feeds = np.array([_floats(a) for c, a in canon if c == "STRAIGHT_FEED"])
    assert feeds.shape == (p.n_poses, 6)
    np.testing.assert_allclose(feeds[:, :3], p.tips, atol=1e-3)
    np.testing.assert_allclose(feeds[:, [3, 5]], np.degrees(p.joints[:, 3:]), atol=1e-3)
    assert any(c == "USE_TOOL_LENGTH_OFFSET" for c, _ in canon)


def test_rs274_accepts_the_warning_messages_and_program_stop(tmp_path):
    p = make_program(warnings=["INFEASIBLE PLAN: 3 poses collide (holder)"], spindle_rpm=9000)
    canon = run_rs274(tmp_path, write_program(p, "linuxcnc-joint"))
    names = [c for c, _ in canon]
    assert "MESSAGE" in names and "PROGRAM_STOP" in names
    assert names.index("PROGRAM_STOP") < names.index("STRAIGHT_FEED")


def _names(canon):
    return [c for c, _ in canon]


@pytest.mark.parametrize("dialect", ["linuxcnc-joint", "linuxcnc-tcp"])
def test_rs274_program_starts_spindle_and_coolant_and_dwells_before_the_first_feed(tmp_path, dialect):
    p = make_program(spindle_rpm=9000)
    names = _names(run_rs274(tmp_path, write_program(p, dialect)))
    first_feed = names.index("STRAIGHT_FEED")
    spin = names.index("START_SPINDLE_CLOCKWISE")
    assert names.index("CHANGE_TOOL") < names.index("SET_SPINDLE_SPEED") < spin
    assert spin < names.index("FLOOD_ON") < names.index("DWELL") < first_feed
    # stopped after the last feed move, before the program end
    last_feed = len(names) - 1 - names[::-1].index("STRAIGHT_FEED")
    assert last_feed < names.index("FLOOD_OFF") < names.index("PROGRAM_END")
    assert last_feed < names.index("STOP_SPINDLE_TURNING", last_feed)


@pytest.mark.parametrize("dialect", ["linuxcnc-joint", "linuxcnc-tcp"])
@pytest.mark.parametrize("coolant, off", [("flood", "FLOOD_OFF"), ("mist", "MIST_OFF")])
def test_rs274_program_end_turns_the_coolant_off_after_the_final_lift(tmp_path, dialect, coolant, off):
    names = _names(run_rs274(tmp_path, write_program(make_program(spindle_rpm=9000, coolant=coolant), dialect)))
    last_move = len(names) - 1 - names[::-1].index("STRAIGHT_TRAVERSE")
    assert last_move < names.index(off) < names.index("PROGRAM_END")


def test_rs274_joint_program_selects_identity_kinematics_before_any_motion(tmp_path):
    canon = run_rs274(tmp_path, write_program(make_program(), "linuxcnc-joint"))
    names = _names(canon)
    kins = [a for c, a in canon if c == "SET_AUX_OUTPUT_VALUE"]     # M429 -> motion.analog-out-03 = 0
    assert kins == ["3,0.000000"]
    assert names.index("SET_AUX_OUTPUT_VALUE") < names.index("STRAIGHT_TRAVERSE")


def test_rs274_tcp_program_applies_the_tool_length_then_switches_to_tcp(tmp_path):
    canon = run_rs274(tmp_path, write_program(make_program(), "linuxcnc-tcp"), tool_number=3)
    names = _names(canon)
    aux = [i for i, (c, _) in enumerate(canon) if c == "SET_AUX_OUTPUT_VALUE"]
    assert [canon[i][1] for i in aux] == ["3,0.000000", "3,1.000000", "3,0.000000"]
    feeds = [i for i, c in enumerate(names) if c == "STRAIGHT_FEED"]
    # identity for the start lift, TCP for every feed move, identity again for the end lift
    assert aux[0] < names.index("STRAIGHT_TRAVERSE") < aux[1] < feeds[0] and feeds[-1] < aux[2]
    assert names.index("SET_MOTION_CONTROL_MODE") < feeds[0]


def test_rs274_blend_tolerance_is_the_programs(tmp_path):
    p = make_program(blend_tol=0.0031)
    canon = run_rs274(tmp_path, write_program(p, "linuxcnc-joint"))
    mode = {a for c, a in canon if c == "SET_MOTION_CONTROL_MODE"}
    assert mode == {"CANON_CONTINUOUS, 0.003100", "CANON_EXACT_STOP"}


@pytest.mark.parametrize("fixture", ["arc", "zigzag"])
@pytest.mark.parametrize("dialect", ["linuxcnc-joint", "linuxcnc-tcp"])
def test_rs274_program_stops_exactly_where_the_dialect_says_and_nowhere_else(tmp_path, dialect, fixture):
    p = make_program(blend_tol=0.0031) if fixture == "arc" else zigzag_program(blend_tol=0.0031)
    d = DIALECTS[dialect]
    canon = run_rs274(tmp_path, write_program(p, dialect), tool_number=p.tool_number)
    mode, stopped = None, []
    for c, a in canon:
        if c == "SET_MOTION_CONTROL_MODE":
            mode = a
        elif c == "STRAIGHT_FEED":
            stopped.append(mode == "CANON_EXACT_STOP")
        elif c == "STRAIGHT_TRAVERSE":
            assert mode is None or mode.startswith("CANON_CONTINUOUS")
    # the feed moves end on the poses in order (each pass: its plunge, then its cuts)
    q = d.prepare(p)
    want = d.exact_stops(q)
    assert want[q.starts].all() and not want.all()
    assert stopped == want.tolist()
