"""Issue 16's figures: a CAM-made program re-optimised and run on the LinuxCNC sim, the CL
round trip and bad CL files, the impeller job's links, a two-operation impeller job on the sim.

The program is LinuxCNC's own ``impeller-7bl-xyzac.ngc`` (repository LinuxCNC/linuxcnc,
``configs/sim/axis/vismach/5axis/table-rotary-tilting/demos/``, GPL-2+, CAM output of
2011 added in 2016), which Debian's ``linuxcnc-uspace`` installs under
``/usr/share/doc/linuxcnc/examples/sample-configs/sim/axis/vismach/5axis/table-rotary-tilting/demos/``.
Nothing of it is committed here; this script reads it from there.

One command::

    python benchmarks/bench_replan.py [--program PATH] [--lines 1 600] [--no-sim]
        [--only source cl links two_op] [--readme]

``source``: read a contiguous part of the program (TCP form, tips X Y Z + A C, G93 inverse
time) with ``orient_opt.io.read_gcode``; re-plan it with ``orient_opt.plan`` (no part
mesh exists for it: no collision check is possible, and the plan says so) twice --
at the programmed tip feed 1000 mm/min, and with the source's own feeds as the cap;
measure the plan against the source (tips, axes, rotary jerk per mm of tip path);
write the programs; and run on the simulator (``/work/shared/lcnc/run.sh`` under
``flock /tmp/lcnc.lock``, one at a time, real time):

* the source's part in TCP form at ``G94 F1000`` against the re-optimised program at
  1000 mm/min (``linuxcnc-tcp`` and ``linuxcnc-joint``);
* the source's part as written (its own G93 feeds) against the re-optimised program
  capped by them (``linuxcnc-joint``, G93 block times);
* the source's part at ``G94 F1000`` with A and C frozen at their first values: the
  trajectory planner's time for those tips when no block moves a rotary axis (a bound,
  not a program to run); and at the re-optimised programs' ``G64 P0.004`` (it has none);
* the re-optimised TCP program from the simulator's home (``links.start = "home"``: one
  rapid to the first approach point instead of the safe start; unchecked, no part) at
  the cones 3, 5, 10, 15 and 20 deg, and at the source's own feeds.

* like-for-like ends: the source with the re-optimised programs' final retract appended
  (``with_retract``), and with that retract and its rapid from home in joint space as
  theirs (``with_joint_start``).

Every run's non-cutting part is measured too: from its first motion to the first source
tip and from the last source tip to rest, the joint speeds before the first tip, and
where the joints leave their limits (travel, and the stretches over a joint's speed
limit: under TCP LinuxCNC 2.9 limits the world axes only).

``--lines 1 4510``: the whole program (three operations, its own start and end), so that
neither program's start or end dominates; like for like at the start only (its end is
its own), JSON ``bench_replan_lines1-4510.json``. The sim takes ~6 min a program at F1000,
~20 min at the source's own feeds: ``--rerun NAME... --recorded`` takes runs made by hand
(``LCNC_OUT=<programs>/<NAME> LCNC_TOOL_LENGTH=50 flock /tmp/lcnc.lock run.sh
<programs>/<NAME>.ngc M429 LIMIT``, one at a time) instead of running them.
A run counts when it is complete (:func:`run_complete`), else it is run again.

``cl``: a one-way saddle job planned, written as APT CL (``JobPlan.cl``) and re-planned
from that file without smoothing (tips, axes and cycle time against the plan), and
four bad CL files through ``orient-opt replan`` (exit code, the line named).

``links``: the impeller blade job (``problems/impeller_blade.toml``, full size) with
planned links, one-way as the job is and zig-zag (``impeller_blade_zigzag.toml``):
link time, colliding links, the cycle time with the post's retracts instead.

``two_op``: ``problems/impeller_two_blades.toml`` (faces 0 and 9, T1 and T2) planned,
written for ``linuxcnc-joint`` and run on the simulator (started in TCP mode).

Results go to ``benchmarks/results/bench_replan.json`` (and the folder of programs);
``--readme`` writes the table between the ``replan-table`` markers of README.md.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEMOS = Path("/usr/share/doc/linuxcnc/examples/sample-configs/sim/axis/vismach/5axis/"
             "table-rotary-tilting/demos")
PROGRAM = DEMOS / "impeller-7bl-xyzac.ngc"
SIM = Path("/work/shared/lcnc/run.sh")
RESULTS = ROOT / "benchmarks" / "results"
#: The part of the program run by default: the start of operation 1 (592 points).
DEFAULT_LINES = (1, 600)
LOCK = "/tmp/lcnc.lock"
#: The demo names no tool; the gauge length must keep its Z joint inside the sim's travel
#: (at 60 mm it leaves it).
TOOL = {"type": "ball", "diameter": 3.0, "flute_length": 10.0, "overall_length": 40.0,
        "shank_diameter": 3.0, "gauge_length": 50.0}


def source_part(text: str, first: int, last: int, *, feed: float | None, freeze_rotary: bool = False,
                blend: float | None = None) -> str:
    """The source's header (the lines before its first motion) with ``G43 H1`` before its
    ``M428`` (the controller then holds the same tool length as for the re-optimised
    programs; on a table-table machine it only shifts the Z joint), a rapid to the first
    point of lines ``first..last``, then those lines. ``feed`` given: G93 becomes G94,
    every F word goes and ``F<feed>`` is on the first G1; ``freeze_rotary``: every A and
    C word takes the first one's value; ``blend``: ``G64 P<blend>`` after the feed mode."""
    lines = text.splitlines()
    head = next(i for i, ln in enumerate(lines) if re.match(r"\s*G[01]\b", ln))
    lines = [("G43 H1\n" + ln if re.match(r"\s*M428\b", ln) else ln) for ln in lines[:head]] + lines[head:]
    lines = "\n".join(lines).splitlines()
    head = next(i for i, ln in enumerate(lines) if re.match(r"\s*G[01]\b", ln))
    first, last = first + 1, last + 1                       # the inserted line
    part = lines[max(first - 1, head):last]
    start = next(ln for ln in part if re.match(r"\s*G[01]\b", ln))
    body = lines[:head] + [re.sub(r"^\s*G[01]\b", "G0", re.sub(r"F\s*[0-9.]+", "", start))] + part
    out, a0, c0, first_g1 = [], None, None, True
    for ln in body:
        if feed is not None:
            if ln.strip() == "G93":
                ln = "G94" + (f"\nG64 P{blend:.4f}" if blend is not None else "")
            ln = re.sub(r"F\s*[0-9.]+", "", ln)
            if first_g1 and re.match(r"\s*G1\b", ln):
                ln, first_g1 = ln + f" F{feed:g}", False
        if freeze_rotary:
            a = re.search(r"A\s*(-?[0-9.]+)", ln)
            c = re.search(r"C\s*(-?[0-9.]+)", ln)
            if a and c and a0 is None:
                a0, c0 = a.group(1), c.group(1)
            if a0 is not None:
                ln = re.sub(r"A\s*-?[0-9.]+", f"A{a0}", ln)
                ln = re.sub(r"C\s*-?[0-9.]+", f"C{c0}", ln)
        out.append(ln)
    return "\n".join(out + ["M5", "M2"]) + "\n"


def with_retract(source: str, ours: str, axis: np.ndarray) -> str:
    """``source`` (a :func:`source_part`, in TCP form) with the end ``ours`` (a
    re-optimised ``linuxcnc-tcp`` program) makes after its last cut appended before the
    source's ``M5 M2``: the rapid retract along the tool axis (``axis``, the source's last
    one; the same length as ours; A and C kept), then the same blocks to the machine's
    clearance plane (``M429``, ``G49``, ``G53 G0 Z``). The source's cutting part is unchanged."""
    num = r"(-?[0-9.]+)"
    xyz = lambda ln: np.array([float(re.search(k + r"\s*" + num, ln).group(1)) for k in "XYZ"])  # noqa: E731
    ac = lambda ln: [re.search(k + r"\s*" + num, ln).group(1) for k in "AC"]                    # noqa: E731
    o = ours.splitlines()
    last_cut = max(i for i, ln in enumerate(o) if ln.startswith("G1 "))
    ret = next(i for i in range(last_cut, len(o)) if o[i].startswith("G0 "))
    end = next(i for i in range(ret, len(o)) if o[i].startswith("G53 G0 "))
    length = float(np.linalg.norm(xyz(o[ret]) - xyz(o[last_cut])))
    s = source.splitlines()
    last = max(i for i, ln in enumerate(s) if re.match(r"\s*G1\b", ln))
    tip = xyz(s[last]) + length * np.asarray(axis) / np.linalg.norm(axis)
    a, c = ac(s[last])
    lift = [f"G0 X{tip[0]:.4f} Y{tip[1]:.4f} Z{tip[2]:.4f} A{a} C{c}"] + o[ret + 1:end + 1]
    return "\n".join(s[:last + 1] + lift + s[last + 1:]) + "\n"


def with_joint_start(source: str, machine) -> str:
    """``source`` (a :func:`source_part`, in TCP form) with its rapid from where the machine
    stands run in joint space, as the re-optimised ``linuxcnc-tcp`` programs start from
    home: ``G0`` to the machine joints of its first point (``machine``: the kinematics
    with the tool length) before ``G43 H1`` and ``M428``; its TCP rapid there is then
    of length zero. Under TCP kinematics LinuxCNC 2.9 limits only the world axes, and
    the source's rapid from home runs the linear joints past their limits."""
    num = r"\s*(-?[0-9.]+)"
    s = source.splitlines()
    g43 = s.index("G43 H1")
    first = next(ln for ln in s[g43:] if re.match(r"\s*G0\b", ln))
    w = {k: float(re.search(k + num, first).group(1)) for k in "XYZAC"}
    q = machine.joints_from_rotary(np.array([[w["X"], w["Y"], w["Z"]]]), np.radians([[w["A"], w["C"]]]))[0]
    jump = "G0 " + " ".join(f"{k}{v:.4f}" for k, v in zip("XYZAC", np.r_[q[:3], np.degrees(q[3:])]))
    return "\n".join(s[:g43] + [jump] + s[g43:]) + "\n"


def run_sim(program: Path, mode: str, limit: float, out_dir: Path, tool_length: float) -> dict:
    """Run ``program`` on the simulator started in kinematics ``mode`` (M428 TCP or M429
    joint: the other one than the program's, which selects its own), T1 of
    ``tool_length``; RUNTIME and errors."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for f in ("runner.log", "samples.txt"):        # run.sh appends to the log: one run per folder
        (out_dir / f).unlink(missing_ok=True)
    os.chmod(out_dir, 0o777)
    os.chmod(program, 0o644)
    env = {**os.environ, "LCNC_OUT": str(out_dir), "LCNC_TOOL_LENGTH": f"{tool_length:g}"}
    t0 = time.time()
    r = subprocess.run(["flock", LOCK, str(SIM), str(program), mode, str(int(limit))], capture_output=True,
                       text=True, env=env, timeout=limit + 3600)
    return {**sim_log_figures(r.stdout + r.stderr), "program": program.name, "start_mode": mode,
            "tool_length": tool_length, "wall_s": round(time.time() - t0, 1)}


def sim_log_figures(log: str) -> dict:
    """What ``run.sh`` printed: RUNTIME, the interpreter's line when it went idle, the
    controller errors, whether the time limit stopped it."""
    m = ([None] + list(re.finditer(r"RUNTIME ([0-9.]+) s, line (\d+), errors (\d+)", log)))[-1]
    errors = [ln for ln in log.splitlines() if ln.startswith("CONTROLLER:")]
    return {"runtime_s": float(m.group(1)) if m else None, "line": int(m.group(2)) if m else None,
            "errors": int(m.group(3)) if m else None, "controller_messages": errors[:5],
            "limit_reached": "LIMIT reached" in log}


def recorded_sim(program: Path, mode: str, out_dir: Path, tool_length: float) -> dict:
    """The figures of a run made before by hand (``flock LOCK run.sh program mode limit`` with
    ``LCNC_OUT=out_dir``, ``LCNC_TOOL_LENGTH=tool_length``), from its ``runner.log``."""
    log = out_dir / "runner.log"
    if not log.is_file():
        raise SystemExit(f"bench_replan: --recorded: {log} not found (run {program.name} on the simulator first)")
    return {**sim_log_figures(log.read_text()), "program": program.name, "start_mode": mode,
            "tool_length": tool_length, "recorded": True}


#: A source tip the executed tips miss by more than this (mm) was not reached.
INCOMPLETE_MM = 0.5
#: A complete run may miss at most this share of the source tips (mm): corners its controller
#: rounds by more than :data:`INCOMPLETE_MM` (LinuxCNC's blend without ``G64 P`` rounds a corner by up
#: to a quarter of its shorter block).
MISSED_SHARE = 0.01


def run_complete(runtime_s: float | None, limit_reached: bool, deviations) -> tuple[bool, str]:
    """Whether a simulator run went through the whole program, and why not.

    A run is complete when it moved (a RUNTIME over 3 s, the time limit not reached), its
    executed tips reach the program's last source tip within :data:`INCOMPLETE_MM`, and they
    miss at most :data:`MISSED_SHARE` of its source tips by more (``deviations (N,)``: each
    source tip's distance from the executed tip polyline, in program order). A run stopped
    part way misses every tip after the stop, the last one included; one that rounds a few
    corners more freely than the threshold misses those corners only. The threshold is a
    test of completeness, not of accuracy: the largest deviation is reported separately."""
    if not runtime_s or runtime_s <= 3:
        return False, f"no motion (RUNTIME {runtime_s})"
    if limit_reached:
        return False, "time limit reached"
    if deviations is None or len(deviations) == 0:
        return False, "no samples"
    d = np.asarray(deviations, dtype=float)
    if not d[-1] <= INCOMPLETE_MM:
        return False, f"the last source tip missed by {d[-1]:.3g} mm"
    missed = int(np.count_nonzero(~(d <= INCOMPLETE_MM)))
    if missed > MISSED_SHARE * len(d):
        return False, f"{missed} of {len(d)} source tips missed by more than {INCOMPLETE_MM} mm"
    return True, f"{missed} of {len(d)} source tips missed by more than {INCOMPLETE_MM} mm"


def run_checked(program: Path, mode: str, limit: float, out_dir: Path, tool_length: float, deviations,
                tries: int = 3, cut_time=None, recorded: bool = False, excursions=None) -> dict:
    """:func:`run_sim` until a run is complete (:func:`run_complete`; ``deviations(samples)
    -> (N,) mm``, each source tip's distance from the executed tips): the headless sim can
    end a program at once, stop it part way without an error message, or fail to leave
    E-stop. Every attempt is kept in ``attempts``. ``recorded``: the figures of the run
    already in ``out_dir`` (:func:`recorded_sim`), no new run."""
    attempts = []
    for _ in range(1 if recorded else tries):
        r = (recorded_sim(program, mode, out_dir, tool_length) if recorded
             else run_sim(program, mode, limit, out_dir, tool_length))
        samples = out_dir / "samples.txt"
        if samples.is_file():
            r["program_sha256"] = hashlib.sha256(program.read_bytes()).hexdigest()
        dev = deviations(samples)
        r["executed_tip_deviation_max_mm"] = None if dev is None or not len(dev) else float(np.max(dev))
        r["executed_tips_missed"] = None if dev is None else int(np.count_nonzero(~(np.asarray(dev) <= INCOMPLETE_MM)))
        r["executed_rotary_jerk_max"] = executed_rotary_jerk(samples)
        r["joint_speed_max"] = executed_joint_speed(samples)
        r["joint_excursions"] = excursions(samples) if excursions else None
        r.update((cut_time and cut_time(samples)) or {})
        r["complete"], r["completeness"] = run_complete(r["runtime_s"], r["limit_reached"], dev)
        attempts.append({k: r[k] for k in ("runtime_s", "line", "errors", "executed_tip_deviation_max_mm",
                                           "complete", "completeness")})
        if r["complete"]:
            break
    r["attempts"] = attempts
    return r


def executed_cut(samples: Path, machine, first_tip, last_tip) -> dict | None:
    """The cutting part alone, without each program's own start (safe plane, spindle
    dwell) and end: from the executed tip's closest approach to ``first_tip`` to its
    closest approach to ``last_tip``, its seconds (1 ms samples) and largest joint
    speeds (:func:`executed_joint_speed` of that part); the seconds before and after
    it, and the largest joint speeds before it (the start)."""
    q = _recorded_joints(samples)
    if q is None or len(q) < 2:
        return None
    qr = q.copy()
    qr[:, 3:] = np.radians(qr[:, 3:])
    tips, _ = machine.forward(qr)
    i0 = int(np.argmin(np.linalg.norm(tips - first_tip, axis=1)))
    i1 = int(np.argmin(np.linalg.norm(tips - last_tip, axis=1)))
    moving = np.flatnonzero(np.any(np.abs(np.diff(q, axis=0)) > 1e-7, axis=1))
    return {"cut_s": (i1 - i0) * 1e-3, "joint_speed_max_cut": _joint_speed(q[i0:i1 + 1]),
            "rotary_jerk_max_cut": _rotary_jerk(q[i0:i1 + 1]),
            # the non-cutting part: from the first motion to the first tip, from the last tip to rest
            "before_cut_s": (i0 - int(moving[0])) * 1e-3 if moving.size else None,
            "after_cut_s": (int(moving[-1]) + 1 - i1) * 1e-3 if moving.size else None,
            # the start (first motion to the first tip): LinuxCNC 2.9 limits only world axes under TCP
            "start_joint_speed_max": _joint_speed(q[int(moving[0]):i0 + 1]) if moving.size else None}


def operation_lines(text: str, first: int, last: int) -> list[list[int]]:
    """``[first line, last line]`` of each operation of the source within ``first..last``
    (its ``( --- Operation N )`` comments; one operation when it has none)."""
    starts = [i + 1 for i, ln in enumerate(text.splitlines()) if re.match(r"\s*\(\s*-+\s*Operation\b", ln)]
    starts = [a for a in starts if first <= a <= last] or [first]
    return [[a, b - 1] for a, b in zip(starts, starts[1:] + [last + 1])]


def executed_operation_times(samples: Path, machine, tips: np.ndarray, lines: np.ndarray, ops) -> dict | None:
    """Seconds from each operation's first source tip to its last, and between operations,
    from the samples: each tip's passage is its nearest sample at or after the previous
    tip's (among its 8 nearest), so that a tip the path crosses again later keeps its
    first visit."""
    from scipy.spatial import cKDTree
    q = _recorded_joints(samples)
    if q is None or len(q) < 2:
        return None
    q[:, 3:] = np.radians(q[:, 3:])
    _, idx = cKDTree(machine.forward(q)[0]).query(tips, k=min(8, len(q)))
    t, last = np.empty(len(tips)), 0
    for n, cands in enumerate(np.sort(idx, axis=1)):
        later = cands[cands >= last]
        last = int(later[0]) if later.size else last
        t[n] = last * 1e-3
    rows = [(lines >= a) & (lines <= b) for a, b in ops]
    have = [r.any() for r in rows]
    op_s = [float(t[r][-1] - t[r][0]) if h else None for r, h in zip(rows, have)]
    gaps = [float(t[rows[k + 1]][0] - t[rows[k]][-1]) if have[k] and have[k + 1] else None
            for k in range(len(ops) - 1)]
    return {"operation_lines": ops, "operation_s": op_s, "between_s": gaps}


def executed_joint_speed(samples: Path, window_ms: int = 10) -> list | None:
    """Largest speed of each joint (X Y Z mm/s, A C deg/s) over ``window_ms`` windows of
    the samples (the whole run: rapids, homing moves and the start included)."""
    q = _recorded_joints(samples)
    return None if q is None else _joint_speed(q, window_ms)


def _recorded_joints(samples: Path) -> np.ndarray | None:
    """The joints of a run's ``samples.txt`` ``(n, 5)``, the all-zero rows (the sampler's
    before the machine is on) dropped; None without the file."""
    if not samples.is_file():
        return None
    q = np.loadtxt(samples)
    return q[np.any(q != 0, axis=1)]


def _joint_speed(q: np.ndarray, window_ms: int = 10) -> list | None:
    if len(q) < 2 * window_ms:
        return None
    v = np.abs(q[window_ms:] - q[:-window_ms]) / (window_ms * 1e-3)
    return [float(x) for x in v.max(axis=0)]


#: A joint step over this many times the joint's velocity limit times the servo period is a jump.
JUMP_FACTOR = 3.0


def executed_joint_excursions(samples: Path, machine, window_ms: int = 10, margin: float = 0.02) -> dict | None:
    """Where the executed joints leave ``machine``'s limits: each joint's travel (min, max
    against the position limits, mm / deg) and the stretches where its speed (over
    ``window_ms`` windows) exceeds its velocity limit by more than ``margin``: joint, start
    (s after the first motion), duration (s), peak speed; the stretches' total seconds per
    joint; and the servo periods in which a joint jumped (moved more than :data:`JUMP_FACTOR`
    times its limit: no motion, a step of the controller's output). Under TCP kinematics
    LinuxCNC 2.9 limits the world axes only, so the joints can exceed their own limits."""
    q = _recorded_joints(samples)
    if q is None or len(q) < 2 * window_ms:
        return None
    moving = np.flatnonzero(np.any(np.abs(np.diff(q, axis=0)) > 1e-7, axis=1))
    t0 = int(moving[0]) if moving.size else 0
    v = np.abs(q[window_ms:] - q[:-window_ms]) / (window_ms * 1e-3)
    vmax = np.r_[machine.velocity[:3], np.degrees(machine.velocity[3:])]
    names = list(machine.axis_names)
    over, seconds = [], {}
    for j in range(q.shape[1]):
        hot = np.r_[False, v[:, j] > vmax[j] * (1 + margin), False]
        edges = np.flatnonzero(np.diff(hot.astype(int)))
        for a, b in zip(edges[::2], edges[1::2]):
            over.append({"joint": names[j], "start_s": (a - t0) * 1e-3, "duration_s": (b - a) * 1e-3,
                         "peak": float(v[a:b, j].max()), "limit": float(vmax[j])})
        seconds[names[j]] = sum(o["duration_s"] for o in over if o["joint"] == names[j])
    over.sort(key=lambda o: o["start_s"])
    # a joint moving over JUMP_FACTOR times its limit within one servo period did not move: it jumped
    step = np.abs(np.diff(q, axis=0)) / (vmax * 1e-3)
    jumps = np.flatnonzero((step > JUMP_FACTOR).any(axis=1))
    return {"jumps": [{"start_s": (int(i) - t0) * 1e-3, "step": [float(x) for x in np.abs(q[i + 1] - q[i])]}
                      for i in jumps[:10]], "jump_count": int(jumps.size),"travel": {n: [float(q[:, j].min()), float(q[:, j].max())] for j, n in enumerate(names)},
            "travel_limits": {n: [float(a), float(b)] for n, a, b in zip(names, machine.position_min_deg,
                                                                       machine.position_max_deg)},
            "position_ok": bool(np.all(q >= machine.position_min_deg) and np.all(q <= machine.position_max_deg)),
            "over_speed": over[:20], "over_speed_count": len(over), "over_speed_s": seconds,
            "window_ms": window_ms, "margin": margin}


def executed_tip_deviations(samples: Path, machine, src_tips: np.ndarray) -> np.ndarray | None:
    """Each source tip's distance from the executed tip polyline (1 ms samples), ``(N,)`` mm."""
    from scipy.spatial import cKDTree
    if not samples.is_file():
        return None
    s = np.loadtxt(samples)
    s = s[np.any(s != 0, axis=1)]
    if len(s) < 2:
        return None
    q = s.copy()
    q[:, 3:] = np.radians(q[:, 3:])
    tips, _ = machine.forward(q)
    tree = cKDTree(tips)
    _, i = tree.query(src_tips)
    best = np.full(len(src_tips), np.inf)
    for off in (-1, 0):                          # the two segments at the nearest sample
        a = np.clip(i + off, 0, len(tips) - 2)
        p0, p1 = tips[a], tips[a + 1]
        d = p1 - p0
        t = np.clip(np.sum((src_tips - p0) * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-300), 0, 1)
        best = np.minimum(best, np.linalg.norm(p0 + t[:, None] * d - src_tips, axis=1))
    return best


#: The simulator's joints after homing: where a program with ``links.start = "home"`` starts.
SIM_HOME = [0.0, 0.0, 0.0, 0.0, 0.0]


def make_job(program: Path, first: int, last: int, feed: float | None, name: str, *, cone: float | None = None,
             start: str = "safe-plane"):
    """The re-plan job (``cone``: ``orientation.max_deviation_deg``, the source default when
    None; ``start``: ``links.start``, from the simulator's home for ``"home"``)."""
    from orient_opt.job import parse_job
    data = {"job": {"name": name}, "source": {"gcode": str(program), "form": "tcp", "lines": [first, last]},
            "tool": TOOL, "collision": {"enabled": False}, "machine": {"preset": "xyzac-trt"},
            "links": {"start": start, "home": SIM_HOME}}
    if feed is not None:
        data["feed"] = {"feed_mm_min": feed}
    if cone is not None:
        data["orientation"] = {"max_deviation_deg": cone}
    return parse_job(data, base_dir=Path.cwd())


#: The re-plans: name -> (feed or None for the source's own, cone or None, links.start).
PLANS = {"f1000": (1000.0, None, "safe-plane"), "own_feeds": (None, None, "safe-plane"),
         "f1000_home": (1000.0, None, "home"), "f1000_home_c5": (1000.0, 5.0, "home"),
         "f1000_home_c10": (1000.0, 10.0, "home"), "f1000_home_c15": (1000.0, 15.0, "home"),
         "f1000_home_c20": (1000.0, 20.0, "home"), "own_feeds_home": (None, None, "home")}


def plan_figures(p) -> dict:
    op = p.operations[0]
    m, b = p.metrics, op["baselines"]["source"]
    keys = ("a_jerk_max", "c_jerk_max", "a_velocity_max", "c_velocity_max", "a_acceleration_max",
            "c_acceleration_max", "cycle_time_s", "feed_floor_s", "nonlinear_error_max_mm")
    return {"status": p.status, "reasons": list(p.reasons), "poses": int(len(p.joints)),
            "source_points": int(op["metrics"]["cc_points"]),
            "tip_deviation_max_mm": op["source_tip_deviation_max_mm"],
            "axis_deviation_max_deg": op["source_axis_deviation_max_deg"],
            "axis_deviation_all_poses_max_deg": op["source_axis_deviation_all_poses_max_deg"],
            "cone_deg": op["max_deviation_deg"], "feed_cap": op["feed_cap"],
            "collision_note": op["collision"].get("note"),
            "optimized": {k: m.get(k) for k in keys}, "source": {k: b.get(k) for k in keys},
            "jerk_ratio_a": m["a_jerk_max"] / b["a_jerk_max"], "jerk_ratio_c": m["c_jerk_max"] / b["c_jerk_max"],
            "smoothing_status": (p.smoothing or {}).get("status"), "start": (p.links or {}).get("start"),
            "plan_time_s": p.timings.get("total")}


def bench_source(args, d: Path, rec: dict) -> None:
    """The CAM-made program: two re-plans, six programs on the simulator (``args.rerun``:
    only those, into the figures already in ``rec``)."""
    import orient_opt
    from orient_opt.kinematics import load_machine
    first, last = args.lines
    text = args.program.read_text(encoding="latin-1")
    old = rec.get("source", {}).get("sim", {}) if args.rerun else {}
    out = rec["source"] = {"program": str(args.program), "lines": [first, last], "machine": "xyzac-trt",
                           "tool": TOOL}
    plans = {}
    for key, (feed, cone, start) in PLANS.items():
        p = orient_opt.plan(make_job(args.program, first, last, feed, f"impeller-{key}", cone=cone, start=start))
        plans[key] = p
        out[key] = plan_figures(p)
        print(key, json.dumps({k: out[key][k] for k in ("status", "tip_deviation_max_mm", "axis_deviation_max_deg",
                                                      "jerk_ratio_a", "jerk_ratio_c")}), flush=True)
    progs = {
        # started in the other kinematics mode: each program selects its own
        "source_f1000": (source_part(text, first, last, feed=1000.0), "M429"),
        "source_own": (source_part(text, first, last, feed=None), "M429"),
        "source_f1000_rotary_frozen": (source_part(text, first, last, feed=1000.0, freeze_rotary=True), "M429"),
        "replan_f1000_tcp": (plans["f1000"].program("linuxcnc-tcp")[0], "M429"),
        "replan_f1000_joint": (plans["f1000"].program("linuxcnc-joint")[0], "M428"),
        "replan_own_joint": (plans["own_feeds"].program("linuxcnc-joint")[0], "M428"),
        # from the simulator's home: one rapid to the first approach point (no part: unchecked)
        "replan_f1000_tcp_home": (plans["f1000_home"].program("linuxcnc-tcp")[0], "M429"),
        "replan_f1000_tcp_home_c5": (plans["f1000_home_c5"].program("linuxcnc-tcp")[0], "M429"),
        "replan_f1000_tcp_home_c10": (plans["f1000_home_c10"].program("linuxcnc-tcp")[0], "M429"),
        "replan_f1000_tcp_home_c15": (plans["f1000_home_c15"].program("linuxcnc-tcp")[0], "M429"),
        "replan_f1000_tcp_home_c20": (plans["f1000_home_c20"].program("linuxcnc-tcp")[0], "M429"),
        # the source at the re-optimised programs' blend tolerance (it has no G64 P of its own)
        "source_f1000_p4": (source_part(text, first, last, feed=1000.0, blend=0.004), "M429"),
        "replan_own_tcp_home": (plans["own_feeds_home"].program("linuxcnc-tcp")[0], "M429"),
    }
    src = orient_opt.io.read_gcode(args.program, machine=load_machine("xyzac-trt"), form="tcp")
    keep = (src.line_numbers >= first) & (src.line_numbers <= last) & src.cutting
    m_tl = load_machine("xyzac-trt", tool_length=float(TOOL["gauge_length"]))
    if last < int(src.line_numbers.max()):
        # a like-for-like end: the source with the re-optimised programs' final retract appended
        # (lines first..last of it end in the material)
        ours = plans["f1000_home_c15"].program("linuxcnc-tcp")[0]
        for name, src_name in (("source_f1000_retract", "source_f1000"), ("source_own_retract", "source_own")):
            progs[name] = (with_retract(progs[src_name][0], ours, src.tool_axes[keep][-1]), "M429")
        # like for like at both ends: the retract, and the start from home in joint space
        like = (("source_f1000_like", "source_f1000_retract"), ("source_own_like", "source_own_retract"))
    else:
        # the whole program ends with its own retract: like for like at the start only
        like = (("source_f1000_like", "source_f1000"), ("source_own_like", "source_own"))
    out["whole_program"] = last >= int(src.line_numbers.max())
    for name, src_name in like:
        progs[name] = (with_joint_start(progs[src_name][0], m_tl), "M429")
    for name, (prog, _) in progs.items():
        f = d / f"{name}.ngc"
        if args.recorded and name in (args.rerun or ()) and (not f.is_file() or f.read_text() != prog):
            raise SystemExit(f"bench_replan: --recorded: {f} is not the program this revision writes")
        f.write_text(prog)
    out["sim"] = dict(old)
    if args.no_sim:
        return
    tl = float(TOOL["gauge_length"])
    m0 = load_machine("xyzac-trt", tool_length=tl)
    ops = operation_lines(text, first, last)
    out["operations"] = ops

    def cut_figures(f):
        r = executed_cut(f, m0, src.tips[keep][0], src.tips[keep][-1]) or {}
        if len(ops) > 1:
            r.update(executed_operation_times(f, m0, src.tips[keep], src.line_numbers[keep], ops) or {})
        return r
    for name, (_, mode) in progs.items():
        if args.rerun and name not in args.rerun:
            continue
        limit = 1.5 * max(plans["own_feeds"].metrics["cycle_time_s"], 60) + 60
        # the frozen program has the same tips (TCP: X Y Z are the tip whatever A and C)
        r = run_checked(d / f"{name}.ngc", mode, limit, d / name, tl,
                        lambda f: executed_tip_deviations(f, m0, src.tips[keep]),
                        cut_time=lambda f: cut_figures(f),
                        recorded=args.recorded, excursions=lambda f: executed_joint_excursions(f, m0))
        out["sim"][name] = r
        print(name, json.dumps(r), flush=True)
    s = out["sim"]
    for name, r in s.items():              # figures of runs from before a --rerun, from their samples
        f = d / name / "samples.txt"
        if r.get("complete", True) and f.is_file():
            if "start_joint_speed_max" not in r:
                r.update(executed_cut(f, m0, src.tips[keep][0], src.tips[keep][-1]) or {})
            r.setdefault("joint_speed_max", executed_joint_speed(f))
            r.setdefault("executed_rotary_jerk_max", executed_rotary_jerk(f))
            r.setdefault("joint_excursions", executed_joint_excursions(f, m0))

    def ratio(a, b, key="runtime_s"):
        x, y = s.get(a, {}).get(key), s.get(b, {}).get(key)
        return x / y if x and y else None
    pairs = {"f1000_tcp_vs_source": ("replan_f1000_tcp", "source_f1000"),
             "f1000_joint_vs_source": ("replan_f1000_joint", "source_f1000"),
             "own_feeds_joint_vs_source": ("replan_own_joint", "source_own"),
             "f1000_tcp_home_vs_source": ("replan_f1000_tcp_home", "source_f1000"),
             "f1000_tcp_home_c5_vs_source": ("replan_f1000_tcp_home_c5", "source_f1000"),
             "f1000_tcp_home_c10_vs_source": ("replan_f1000_tcp_home_c10", "source_f1000"),
             "f1000_tcp_home_c15_vs_source": ("replan_f1000_tcp_home_c15", "source_f1000"),
             "f1000_tcp_home_c20_vs_source": ("replan_f1000_tcp_home_c20", "source_f1000"),
             "f1000_tcp_home_c20_vs_source_p4": ("replan_f1000_tcp_home_c20", "source_f1000_p4"),
             "f1000_tcp_home_vs_source_p4": ("replan_f1000_tcp_home", "source_f1000_p4"),
             "f1000_tcp_home_c15_vs_source_p4": ("replan_f1000_tcp_home_c15", "source_f1000_p4"),
             "own_feeds_tcp_home_vs_source": ("replan_own_tcp_home", "source_own"),
             "rotary_frozen_vs_source": ("source_f1000_rotary_frozen", "source_f1000"),
             "f1000_tcp_home_c15_vs_source_retract": ("replan_f1000_tcp_home_c15", "source_f1000_retract"),
             "own_feeds_tcp_home_vs_source_retract": ("replan_own_tcp_home", "source_own_retract"),
             "f1000_tcp_home_vs_source_like": ("replan_f1000_tcp_home", "source_f1000_like"),
             "f1000_tcp_home_c15_vs_source_like": ("replan_f1000_tcp_home_c15", "source_f1000_like"),
             "f1000_tcp_home_c20_vs_source_like": ("replan_f1000_tcp_home_c20", "source_f1000_like"),
             "own_feeds_tcp_home_vs_source_like": ("replan_own_tcp_home", "source_own_like")}
    out["ratios"] = {k: ratio(*v) for k, v in pairs.items()}
    out["cut_ratios"] = {k: ratio(*v, key="cut_s") for k, v in pairs.items()}
    print(json.dumps(out["ratios"]), flush=True)


def executed_rotary_jerk(samples: Path, window_ms: int = 10) -> dict | None:
    """Largest A and C jerk (deg/s^3) of the executed motion: third differences of the
    1 ms samples averaged over ``window_ms`` (the servo's quantisation otherwise
    dominates)."""
    q = _recorded_joints(samples)
    return None if q is None else _rotary_jerk(q, window_ms)


def _rotary_jerk(q: np.ndarray, window_ms: int = 10) -> dict | None:
    w = window_ms
    if len(q) < 4 * w:
        return None
    n = len(q) // w
    avg = q[:n * w].reshape(n, w, -1).mean(axis=1)[:, 3:5]
    dt = w * 1e-3
    j = np.abs(np.diff(avg, 3, axis=0)) / dt ** 3
    return {"a_deg_s3": float(j[:, 0].max()), "c_deg_s3": float(j[:, 1].max()), "window_ms": w}


def run_cli(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "orient_opt", *args], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": str(ROOT)})


CL_JOB = """[job]
name = "cl_round_trip"
[surface]
generator = "saddle"
params = { size = 30.0, height = 3.0 }
[toolpath]
chord_tol = 0.05
scallop_height = 0.3
max_step = 4.0
pattern = "oneway"
[tool]
type = "ball"
diameter = 6.0
flute_length = 12.0
overall_length = 50.0
shank_diameter = 6.0
gauge_length = 60.0
"""

#: Bad CL files: (body after "PARTNO T / MULTAX/ON", the bad line's number in the file).
BAD_CL = {"bad record": ("GOTO/1,2,3\nBOGUS/1,2\n", 4), "missing GOTO fields": ("GOTO/1,2,3\nGOTO/1,2\n", 4),
          "NaN": ("GOTO/1,2,3\nGOTO/1,nan,3\n", 4), "unknown units": ("UNITS/FURLONG\nGOTO/1,2,3\n", 3)}


def bench_cl(d: Path, rec: dict) -> None:
    """Plan -> CL -> plan again (no smoothing): the same poses; bad CL files exit 2."""
    import orient_opt
    from scipy.spatial import cKDTree
    cd = d / "cl"
    cd.mkdir(parents=True, exist_ok=True)
    (cd / "job.toml").write_text(CL_JOB)
    p = orient_opt.plan(orient_opt.load_job(cd / "job.toml"))
    (cd / "plan.cls").write_text(p.cl())
    p.part_mesh.export(cd / "part.stl")
    tool = CL_JOB[CL_JOB.index("[tool]"):]
    (cd / "again.toml").write_text(f'[job]\nname = "again"\n[source]\ncl = "{cd / "plan.cls"}"\n' + tool
                                   + f'[smoothing]\nenabled = false\n[collision]\npart_mesh = "{cd / "part.stl"}"\n'
                                   + "gouge_tol = 0.07\n")
    q = orient_opt.plan(orient_opt.load_job(cd / "again.toml"))
    dist, idx = cKDTree(q.tip).query(p.tip)
    cos = np.clip(np.sum(q.tool_axes[idx] * p.tool_axes, axis=1), -1, 1)
    out = rec["cl"] = {
        "plan_poses": int(len(p.joints)), "replan_poses": int(len(q.joints)), "replan_status": q.status,
        "cl_lines": len((cd / "plan.cls").read_text().splitlines()),
        "tip_max_mm": float(dist.max()), "axis_max_deg": float(np.degrees(np.arccos(cos)).max()),
        "cycle_time_s": [p.metrics["cycle_time_s"], q.metrics["cycle_time_s"]],
        "links": [p.links["count"], q.links["count"]], "colliding_links": q.links["colliding"], "bad": {}}
    for name, (body, line) in BAD_CL.items():
        f = cd / "bad.cls"
        f.write_text("PARTNO T\nMULTAX/ON\n" + body + "FINI\n")
        r = run_cli("replan", str(f), "--machine", "xyzac-trt", "--tool",
                    "type=ball,diameter=6,flute_length=12,overall_length=50,gauge_length=60",
                    "--out", str(cd / "bad_out"), "--quiet")
        msg = r.stderr.strip()
        out["bad"][name] = {"exit": r.returncode, "message": msg, "names_line": f"line {line}:" in msg,
                            "one_line": len(msg.splitlines()) == 1, "nothing_written": not (cd / "bad_out").exists()}
    print("cl", json.dumps({k: v for k, v in out.items() if k != "bad"}), flush=True)


def _problem(name: str):
    import orient_opt
    root = Path(orient_opt.__file__).parent / "data" / "problems"
    return orient_opt.load_job(root / f"{name}.toml")


def link_figures(p, wall_s: float) -> dict:
    m = p.metrics
    return {"status": p.status, "cycle_time_s": m["cycle_time_s"], "link_time_s": m["link_time_s"],
            "engaged_time_s": m["cycle_time_s"] - m["link_time_s"],
            "cycle_time_retract_s": m.get("cycle_time_retract_s"), "links": p.links["count"],
            "kinds": p.links["kinds"], "colliding": p.links["colliding"], "unchecked": p.links["unchecked"],
            "samples_checked": p.links["samples_checked"], "cc_points": m.get("cc_points"),
            "collisions": m.get("collisions"), "plan_wall_s": wall_s}


def bench_links(rec: dict) -> None:
    """The impeller blade job's links: one-way (the job) and zig-zag."""
    import orient_opt
    out = rec["links"] = {"issue_link_time_s": 202.0, "issue_cycle_time_s": 479.0}
    for name in ("impeller_blade", "impeller_blade_zigzag"):
        t0 = time.perf_counter()
        p = orient_opt.plan(_problem(name))
        out[name] = link_figures(p, time.perf_counter() - t0)
        print(name, json.dumps(out[name]), flush=True)
    r = out["impeller_blade"]
    out["impeller_blade"]["retract_link_time_s"] = r["cycle_time_retract_s"] - r["engaged_time_s"]


def bench_two_op(args, d: Path, rec: dict) -> None:
    """The two-blade impeller job: planned, one program (tool change, links), on the sim."""
    import orient_opt
    from orient_opt.links import CUT
    t0 = time.perf_counter()
    p = orient_opt.plan(_problem("impeller_two_blades"))
    out = rec["two_op"] = link_figures(p, time.perf_counter() - t0)
    out["tool_changes"] = [{k: t[k] for k in ("pose", "tool_number", "tool_length")} for t in p.tool_changes]
    out["operations"] = [{"name": o["name"], "cycle_time_s": o["metrics"]["cycle_time_s"],
                          "link_time_s": o["metrics"]["link_time_s"], "collisions": o["metrics"].get("collisions")}
                         for o in p.operations]
    print("two_op", json.dumps(out), flush=True)
    if p.status != "ok":
        return
    text, _ = p.program("linuxcnc-joint")
    f = d / "two_blades_joint.ngc"
    f.write_text(text)
    out["program_lines"] = len(text.splitlines())
    out["m6"] = [ln for ln in text.splitlines() if ln.endswith("M6")]
    out["predicted_s"] = program_seconds(p, "linuxcnc-joint")
    if args.no_sim:
        return
    tl = float(p.tool_changes[0]["tool_length"])
    def deviation(samples):                   # the operations' cut tips in program order
        dev = []
        for k, t in enumerate(p.tool_changes):
            rows = (p.operation_index == t["operation"]) & (p.moves == CUT)
            dev.append(executed_tip_deviations(samples, p._machines[k], p.tip[rows]))
        return None if any(d is None for d in dev) else np.concatenate(dev)
    r = run_checked(f, "M428", 1.5 * out["predicted_s"] + 120, d / "two_blades", tl, deviation)
    out["sim"] = r
    print("two_op sim", json.dumps(r), flush=True)


def program_seconds(p, dialect: str) -> float:
    """The posts' own prediction of the program's run time (orient_opt.post.timing)."""
    from orient_opt.post.timing import program_timing
    return float(program_timing(p.program_data(), dialect).cycle_time_s)


def _f(v, fmt="{:.3g}"):
    return "–" if v is None else fmt.format(v)


def _jerk_ratio(sim: dict, key: str) -> str:
    a = (sim.get("replan_f1000_tcp") or {}).get("rotary_jerk_max_cut")
    b = (sim.get("source_f1000") or {}).get("rotary_jerk_max_cut")
    return "–" if not a or not b else f"{a[key] / b[key]:.3f} ({a[key]:.3g} / {b[key]:.3g} °/s³)"


def _home_rows(s: dict, b: dict, rt, ct) -> list[str]:
    """README rows of the programs that start from the simulator's home, per cone."""
    r = s.get("ratios", {})
    cr = s.get("cut_ratios", {})
    pre = lambda k: _f(b.get(k, {}).get("before_cut_s"), "{:.1f}")      # noqa: E731
    post = lambda k: _f(b.get(k, {}).get("after_cut_s"), "{:.1f}")      # noqa: E731
    rows = [f"| | non-cutting part at F1000 (first motion to the first source tip; last tip to rest): source / "
            f"re-opt TCP safe start / re-opt TCP from home | {pre('source_f1000')}, {post('source_f1000')} / "
            f"{pre('replan_f1000_tcp')}, {post('replan_f1000_tcp')} / {pre('replan_f1000_tcp_home')}, "
            f"{post('replan_f1000_tcp_home')} s | ≤ source's |"]
    for name, key, plan in (("replan_f1000_tcp_home", "f1000_tcp_home_vs_source", "f1000_home"),
                            ("replan_f1000_tcp_home_c5", "f1000_tcp_home_c5_vs_source", "f1000_home_c5"),
                            ("replan_f1000_tcp_home_c10", "f1000_tcp_home_c10_vs_source", "f1000_home_c10"),
                            ("replan_f1000_tcp_home_c15", "f1000_tcp_home_c15_vs_source", "f1000_home_c15"),
                            ("replan_f1000_tcp_home_c20", "f1000_tcp_home_c20_vs_source", "f1000_home_c20")):
        pf = s.get(plan)
        if not pf or name not in b:
            continue
        rows.append(f"| | from the sim's home (`links.start = \"home\"`, unchecked: no part mesh), F1000, cone "
                    f"{pf['cone_deg']:g}°: sim runtime, cutting part vs the source's (plan: axes, A; C jerk / source's) | "
                    f"{rt(name)} s ({_f(r.get(key), '{:.3f}')}×), {ct(name)} s ({_f(cr.get(key), '{:.3f}')}×) ({pf['axis_deviation_max_deg']:.3f}°, "
                    f"{pf['jerk_ratio_a']:.4f}; {pf['jerk_ratio_c']:.3f}) | ≤ 0.8× |")
    if "source_f1000_p4" in b:
        rows.append(f"| | the source at the same `G64 P0.004` (it has none: LinuxCNC then rounds its corners freely): "
                    f"sim runtime, cutting part, executed tips vs its own; re-opt from home at 20° against it | "
                    f"{rt('source_f1000_p4')} s, {ct('source_f1000_p4')} s, "
                    f"{_f(b['source_f1000_p4'].get('executed_tip_deviation_max_mm'), '{:.4f}')} mm; "
                    f"{_f(r.get('f1000_tcp_home_c20_vs_source_p4'), '{:.3f}')}× | ≤ 0.8× |")
    if "replan_own_tcp_home" in b:
        rows.append(f"| | source's own feeds, re-opt TCP from the sim's home: sim runtime, cutting part | "
                    f"{rt('source_own')} / {rt('replan_own_tcp_home')} s ({_f(r.get('own_feeds_tcp_home_vs_source'), '{:.3f}')}×); "
                    f"{ct('source_own')} / {ct('replan_own_tcp_home')} s ({_f(cr.get('own_feeds_tcp_home_vs_source'), '{:.3f}')}×) "
                    f"| ≤ 1× |")
    if "source_f1000_retract" in b or "source_own_retract" in b:
        rows.append(f"| | like-for-like end: every ratio above is against the source AS IS (lines cut off at the "
                    f"last one: it ends in the material, no retract); here the source WITH our final retract appended "
                    f"(G0 the same length along its last tool axis, M429, G49, G53 G0 Z120): sim runtime, source with "
                    f"retract / re-opt TCP from home, F1000 cone 15°; own feeds (cone 3°) | "
                    f"{rt('source_f1000_retract')} / {rt('replan_f1000_tcp_home_c15')} s "
                    f"({_f(r.get('f1000_tcp_home_c15_vs_source_retract'), '{:.3f}')}×); "
                    f"{rt('source_own_retract')} / {rt('replan_own_tcp_home')} s "
                    f"({_f(r.get('own_feeds_tcp_home_vs_source_retract'), '{:.3f}')}×); after the last tip "
                    f"{post('source_f1000_retract')} / {post('replan_f1000_tcp_home_c15')} s | ≤ 0.8×; ≤ 1× |")
    if "source_f1000_like" in b or "source_own_like" in b:
        sp = lambda k: _f(max((b.get(k, {}).get("start_joint_speed_max") or [None])[1:3], default=None),  # noqa: E731
                          "{:.1f}")
        rows.append(f"| | like for like at both ends: the source with our retract AND its rapid from home in joint "
                    f"space as ours (under TCP LinuxCNC 2.9 limits the world axes only: as is its rapid runs the Y Z "
                    f"joints at {sp('source_f1000')} mm/s, ours in joint space {sp('replan_f1000_tcp_home_c15')}, "
                    f"limit 20): sim runtime, source / re-opt TCP from home, F1000 cone 15°; 20°; own feeds; "
                    f"before the first tip source / ours | {rt('source_f1000_like')} / {rt('replan_f1000_tcp_home_c15')} s "
                    f"({_f(r.get('f1000_tcp_home_c15_vs_source_like'), '{:.3f}')}×); "
                    f"{_f(r.get('f1000_tcp_home_c20_vs_source_like'), '{:.3f}')}×; "
                    f"{rt('source_own_like')} / {rt('replan_own_tcp_home')} s "
                    f"({_f(r.get('own_feeds_tcp_home_vs_source_like'), '{:.3f}')}×); "
                    f"{pre('source_f1000_like')} / {pre('replan_f1000_tcp_home_c15')} s | ≤ 0.8×; ≤ 1× |")
    return rows


def _speeds(run) -> str:
    v = (run or {}).get("joint_speed_max_cut")
    return "–" if not v else " ".join(f"{x:.1f}" for x in v)


def _over_s(run) -> str:
    ex = (run or {}).get("joint_excursions")
    if not ex:
        return "–"
    sec = ex["over_speed_s"]
    return (" ".join(f"{sec.get(k, 0):.2f}" for k in ("X", "Y", "Z")) + ("" if ex["position_ok"] else " (travel left)")
            + (f" (jumped {ex['jump_count']})" if ex.get("jump_count") else ""))


def _whole_rows(s: dict) -> list[str]:
    """README rows of a run of the whole source program (``s["whole_program"]``): F1000 at each
    cone from the sim's home and the source's own feeds, as is and like for like at the start."""
    b, r, cr = s.get("sim", {}), s.get("ratios", {}), s.get("cut_ratios", {})
    rt = lambda k: _f(b.get(k, {}).get("runtime_s"), "{:.1f}")      # noqa: E731
    ct = lambda k: _f(b.get(k, {}).get("cut_s"), "{:.1f}")          # noqa: E731
    x = lambda d, k: _f(d.get(k), "{:.3f}")                         # noqa: E731
    cones = [(n, pk, key) for n, pk, key in (
        ("replan_f1000_tcp_home", "f1000_home", "f1000_tcp_home"),
        ("replan_f1000_tcp_home_c15", "f1000_home_c15", "f1000_tcp_home_c15"),
        ("replan_f1000_tcp_home_c20", "f1000_home_c20", "f1000_tcp_home_c20")) if pk in s]
    ran = [c for c in cones if c[0] in b]
    cone = lambda pk: f"{s[pk]['cone_deg']:g}°"                     # noqa: E731
    sp = lambda k: _f(max((b.get(k, {}).get("start_joint_speed_max") or [None])[1:3], default=None), "{:.1f}")  # noqa: E731
    pts = s["f1000"]["source_points"]
    rows = [
        f"| CAM program, the whole `{Path(s['program']).name}` (lines {s['lines'][0]}–{s['lines'][1]}: 3 operations, "
        f"{pts} points, its own start and end) | tips kept (plan); axes vs the source's (plan), cones "
        + ", ".join(cone(pk) for _, pk, _ in cones) + " | "
        + f"{max(s[pk]['tip_deviation_max_mm'] for _, pk, _ in cones):.1e} mm; "
        + ", ".join(f"{s[pk]['axis_deviation_max_deg']:.3f}°" for _, pk, _ in cones) + " | ≤ 0.005 mm; ≤ cone |",
        "| | max rotary jerk / source's (plan, A; C), same cones | "
        + ", ".join(f"{s[pk]['jerk_ratio_a']:.4f}; {s[pk]['jerk_ratio_c']:.3f}" for _, pk, _ in cones) + " | ≤ 0.3 |"]
    if ran:
        rows += [
            "| | sim runtime at F1000 from the sim's home, **as is**: source / re-opt TCP at cones "
            + ", ".join(cone(pk) for _, pk, _ in ran) + f" | {rt('source_f1000')} / "
            + " / ".join(rt(n) for n, _, _ in ran) + " s ("
            + ", ".join(x(r, f"{key}_vs_source") + "×" for _, _, key in ran) + ") | ≤ 0.8× |",
            "| | cutting part alone (first to last source tip), same runs | "
            + f"{ct('source_f1000')} / " + " / ".join(ct(n) for n, _, _ in ran) + " s ("
            + ", ".join(x(cr, f"{key}_vs_source") + "×" for _, _, key in ran) + ") | ≤ 0.8× |"]
    jumped = lambda k: ((b.get(k, {}).get("joint_excursions") or {}).get("jump_count") or 0)  # noqa: E731
    if "source_f1000_like" in b and jumped("source_f1000_like"):
        like, src0 = b["source_f1000_like"], b.get("source_f1000", {})
        composed = src0["runtime_s"] - src0["before_cut_s"] + like["before_cut_s"]
        rows.append(
            "| | **like for like**: the source with its rapid from home in joint space as ours (as is it runs the "
            f"Y Z joints at {sp('source_f1000')} mm/s, limit 20): that run's joints jumped at its end "
            f"({jumped('source_f1000_like')} servo periods, the last `G0 A0 C0`: RUNTIME {rt('source_f1000_like')} s is "
            f"no measurement of it), so its start ({like['before_cut_s']:.1f} s to the first tip, as is "
            f"{src0['before_cut_s']:.1f}) with the as-is run's cut and end: {composed:.1f} s; re-opt, same cones | "
            + ", ".join(_f(b[n]["runtime_s"] / composed, "{:.3f}") + "×" for n, _, _ in ran) + " | ≤ 0.8× |")
    elif "source_f1000_like" in b:
        rows.append(
            "| | **like for like**: the source with its rapid from home in joint space as ours (as is it runs the "
            f"Y Z joints at {sp('source_f1000')} mm/s, limit 20; both end as written): source / re-opt, same cones | "
            f"{rt('source_f1000_like')} s; " + ", ".join(x(r, f"{key}_vs_source_like") + "×" for _, _, key in ran)
            + " | ≤ 0.8× |")
    if "replan_own_tcp_home" in b or "source_own" in b:
        like = (f"; like for like {rt('source_own_like')} s ({x(r, 'own_feeds_tcp_home_vs_source_like')}×)"
                if "source_own_like" in b else "")
        if "source_own_like" in b and jumped("source_own_like") and b.get("replan_own_tcp_home"):
            lk, s0 = b["source_own_like"], b["source_own"]
            composed = s0["runtime_s"] - s0["before_cut_s"] + lk["before_cut_s"]
            like = (f"; like for like (its start in joint space, {lk['before_cut_s']:.1f} s to the first tip; that "
                    f"run's joints jumped at its end, RUNTIME {rt('source_own_like')} s; with the as-is cut and end) "
                    f"{composed:.1f} s ({b['replan_own_tcp_home']['runtime_s'] / composed:.3f}×)")
        rows.append(
            f"| | source's own feeds as the cap (cone {s['own_feeds_home']['cone_deg']:g}°), re-opt TCP from home: "
            f"sim runtime source / re-opt, cutting part | {rt('source_own')} / {rt('replan_own_tcp_home')} s "
            f"({x(r, 'own_feeds_tcp_home_vs_source')}×); {ct('source_own')} / {ct('replan_own_tcp_home')} s "
            f"({x(cr, 'own_feeds_tcp_home_vs_source')}×){like} | ≤ 1× |")
    if "source_f1000_p4" in b:
        rows.append(
            "| | the source at the programs' `G64 P0.004` (it has none: LinuxCNC then rounds its corners by up to a "
            "quarter of the shorter block): sim runtime; re-opt against it, same cones | "
            f"{rt('source_f1000_p4')} s; " + ", ".join(x(r, f"{key}_vs_source_p4") + "×" for _, _, key in ran)
            + " | ≤ 0.8× |")
    per_op = [k for k in ("source_f1000", *(n for n, _, _ in ran), "source_f1000_p4", "source_own", "replan_own_tcp_home")
              if b.get(k, {}).get("operation_s")]
    if per_op:
        fmt_op = lambda k: (" + ".join(_f(v, "{:.1f}") for v in b[k]["operation_s"]) + " (between "  # noqa: E731
                            + " + ".join(_f(v, "{:.1f}") for v in b[k]["between_s"]) + ")")
        rows.append("| | each operation's first to last tip (between operations): " + ", ".join(per_op) + " | "
                    + " / ".join(fmt_op(k) for k in per_op) + " s | – |")
    runs = [k for k in ("source_f1000", *(n for n, _, _ in ran), "source_f1000_like", "source_f1000_p4", "source_own",
                        "replan_own_tcp_home", "source_own_like") if k in b]
    if runs:
        rows += [
            "| | executed tips vs the source's: " + ", ".join(runs) + " | "
            + " / ".join(_f(b[k].get("executed_tip_deviation_max_mm"), "{:.4f}") for k in runs) + " mm | – |",
            "| | joint speed over its limit (by > 2 %, 10 ms windows; LinuxCNC 2.9 limits world axes only under TCP): "
            "seconds X Y Z (servo periods a joint jumped), same runs | " + " / ".join(_over_s(b[k]) for k in runs)
            + " | 0 |",
            "| | before the first tip / after the last, same runs | "
            + " / ".join(f"{_f(b[k].get('before_cut_s'), '{:.1f}')}, {_f(b[k].get('after_cut_s'), '{:.1f}')}"
                         for k in runs) + " s | – |",
            "| | executed rotary jerk in the cutting part, A; C, re-opt / source at F1000, same cones | "
            + ", ".join(_jerk_pair(b.get(n), b.get("source_f1000")) for n, _, _ in ran) + " | ≤ 0.3 |",
            f"| | controller errors (all {len(runs)} runs) | {sum((b[k].get('errors') or 0) for k in runs)} | 0 |"]
    return rows


def _jerk_pair(a, src) -> str:
    a, src = (a or {}).get("rotary_jerk_max_cut"), (src or {}).get("rotary_jerk_max_cut")
    if not a or not src:
        return "–"
    return f"{a['a_deg_s3'] / src['a_deg_s3']:.2f}; {a['c_deg_s3'] / src['c_deg_s3']:.2f}"


def readme_table(rec: dict) -> str:
    """The README table of the figures in ``rec`` (missing sections are left out)."""
    rows = ["| Must show | figure | measured | target |", "|---|---|---|---|"]
    s = rec.get("source")
    if s and s.get("whole_program"):
        rows += _whole_rows(s)
    elif s:
        a, b = s["f1000"], s.get("sim", {})
        r = s.get("ratios", {})
        rt = lambda k: _f(b.get(k, {}).get("runtime_s"), "{:.1f}")      # noqa: E731
        ct = lambda k: _f(b.get(k, {}).get("cut_s"), "{:.1f}")          # noqa: E731
        cr = s.get("cut_ratios", {})
        ed = lambda k: _f(b.get(k, {}).get("executed_tip_deviation_max_mm"), "{:.4f}")      # noqa: E731
        rows += [
            f"| CAM program, lines {s['lines'][0]}–{s['lines'][1]} of `{Path(s['program']).name}` | tips kept (plan) | "
            f"{_f(a['tip_deviation_max_mm'], '{:.1e}')} mm | ≤ 0.005 mm |",
            f"| | axes vs the source's (plan) | {a['axis_deviation_max_deg']:.3f}° | ≤ cone {a['cone_deg']:g}° |",
            f"| | max rotary jerk / source's (plan, A; C) | {a['jerk_ratio_a']:.4f}; {a['jerk_ratio_c']:.3f} | ≤ 0.3 |",
            f"| | sim runtime at F1000: source TCP / re-opt TCP / re-opt joint | {rt('source_f1000')} / "
            f"{rt('replan_f1000_tcp')} / {rt('replan_f1000_joint')} s (ratios {_f(r.get('f1000_tcp_vs_source'))}, "
            f"{_f(r.get('f1000_joint_vs_source'))}) | ≤ 0.8× |",
            f"| | cutting part alone (first to last source tip, from the samples) at F1000: source / re-opt TCP / "
            f"joint | {ct('source_f1000')} / {ct('replan_f1000_tcp')} / {ct('replan_f1000_joint')} s (ratios "
            f"{_f(cr.get('f1000_tcp_vs_source'))}, {_f(cr.get('f1000_joint_vs_source'))}) | ≤ 0.8× |",
            f"| | same tips, A C frozen (TP bound for the tips alone): runtime, cutting part | "
            f"{rt('source_f1000_rotary_frozen')} s, {ct('source_f1000_rotary_frozen')} s | – |",
            f"| | sim runtime, source's own feeds: source / re-opt joint | {rt('source_own')} / {rt('replan_own_joint')} s "
            f"({_f(r.get('own_feeds_joint_vs_source'))}×); cutting part {ct('source_own')} / {ct('replan_own_joint')} s "
            f"({_f(cr.get('own_feeds_joint_vs_source'))}×) | ≤ 1× |",
            *_home_rows(s, b, rt, ct),
            f"| | executed rotary jerk in the cutting part (10 ms means of the samples), A; C, re-opt TCP / source "
            f"at F1000 | {_jerk_ratio(b, 'a_deg_s3')}; {_jerk_ratio(b, 'c_deg_s3')} | ≤ 0.3 |",
            f"| | largest joint speed in the cutting part, X Y Z (mm/s) A C (°/s), source / re-opt TCP at F1000 "
            f"(LinuxCNC 2.9 limits world axes only under TCP; joint limits 20, 30) | "
            f"{_speeds(b.get('source_f1000'))} / {_speeds(b.get('replan_f1000_tcp'))} | ≤ limits |",
            f"| | executed tips vs the source's (source F1000 / re-opt TCP / joint / own) | {ed('source_f1000')} / "
            f"{ed('replan_f1000_tcp')} / {ed('replan_f1000_joint')} / {ed('replan_own_joint')} mm | – |",
            f"| | controller errors (all {len(b)} runs) | {sum((v.get('errors') or 0) for v in b.values()) if b else '–'} | 0 |",
        ]
    c = rec.get("cl")
    if c:
        bad = c["bad"]
        rows += [
            f"| CL round trip (saddle, one-way, {c['plan_poses']} poses) | re-plan from the CL vs the plan | tips "
            f"{c['tip_max_mm']:.1e} mm, axes {c['axis_max_deg']:.1e}°, cycle {c['cycle_time_s'][0]:.1f} / "
            f"{c['cycle_time_s'][1]:.1f} s, links {c['links'][0]} / {c['links'][1]} | reproduced |",
            "| bad CL files (" + ", ".join(bad) + ") | exit code, line named, one line, nothing written | "
            + ", ".join(f"{v['exit']}{'' if v['names_line'] and v['one_line'] and v['nothing_written'] else ' ✗'}"
                        for v in bad.values()) + " | 2, yes |",
        ]
    lk = rec.get("links")
    if lk:
        o, z = lk.get("impeller_blade"), lk.get("impeller_blade_zigzag")
        if o:
            rows.append(f"| impeller blade job, one-way, planned links | link time (of cycle), colliding | "
                        f"{o['link_time_s']:.1f} s (of {o['cycle_time_s']:.1f}), {o['colliding']} of {o['links']} "
                        f"(post retracts instead: {o['retract_link_time_s']:.1f} s) | ≤ 101 s, 0 |")
        if z:
            rows.append(f"| impeller blade job, zig-zag, planned links | link time (of cycle), colliding | "
                        f"{z['link_time_s']:.1f} s (of {z['cycle_time_s']:.1f}), {z['colliding']} of {z['links']} "
                        f"| ≤ 101 s, 0 |")
    t = rec.get("two_op")
    if t:
        sim = t.get("sim", {})
        rows.append(f"| two-blade impeller job (faces 0, 9; T1, T2) | status, tool changes, links, colliding | "
                    f"{t['status']}, {' '.join(t.get('m6', []))}, {t['links']} links, {t['colliding']} | ok, 0 |")
        if sim:
            rows.append(f"| | on the sim (`linuxcnc-joint`): runtime / predicted, errors, executed tips vs plan | "
                        f"{_f(sim.get('runtime_s'), '{:.1f}')} / {t['predicted_s']:.1f} s, {sim.get('errors')}, "
                        f"{_f(sim.get('executed_tip_deviation_max_mm'), '{:.4f}')} mm | runs, 0 |")
    return "\n".join(rows)


def result_path(lines) -> Path:
    """The JSON of a run of ``lines``: ``bench_replan.json`` for the default part (1-600),
    ``bench_replan_lines<first>-<last>.json`` for another."""
    first, last = lines
    return RESULTS / ("bench_replan.json" if (first, last) == DEFAULT_LINES else f"bench_replan_lines{first}-{last}.json")


def readme_records(rec: dict, out: Path) -> list[tuple[Path, dict]]:
    """The records the README table shows: ``bench_replan.json`` (every section), then each
    ``bench_replan_lines*.json`` (its source rows); ``rec``, just written to ``out``, for its file."""
    paths = [RESULTS / "bench_replan.json", *sorted(RESULTS.glob("bench_replan_lines*.json"))]
    if out.resolve() not in [q.resolve() for q in paths]:
        paths.append(out)
    return [(q, rec if q.resolve() == out.resolve() else json.loads(q.read_text())) for q in paths if q.is_file()]


def write_readme(records: list[tuple[Path, dict]]) -> None:
    """The table of ``records`` (:func:`readme_records`) between the README's markers, each
    record's commands above it."""
    path = ROOT / "README.md"
    text = path.read_text()
    a, b = "<!-- replan-table:begin -->", "<!-- replan-table:end -->"
    if a not in text or b not in text:
        print("bench_replan: README.md has no replan-table markers; table not written", file=sys.stderr)
        return
    head, rest = text.split(a, 1)
    _, tail = rest.split(b, 1)
    notes, rows = [], []
    for k, (q, rec) in enumerate(records):
        notes.append(f"`{rec['command']}` ({rec['date']} UTC, rev {rec.get('rev', '?')}, load average "
                     f"{rec['load_avg']:.1f}; `benchmarks/results/{q.name}`"
                     + "".join(f"; then `{r['command']}` ({r['date']} UTC)" for r in rec.get("reruns", [])) + ")")
        rows += readme_table(rec).splitlines()[0 if k == 0 else 2:]
    note = "\n" + ";\n\n".join(notes) + ":\n\n"
    path.write_text(head + a + note + "\n".join(rows) + "\n" + b + tail)


SECTIONS = ("source", "cl", "links", "two_op")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--program", type=Path, default=PROGRAM)
    ap.add_argument("--lines", type=int, nargs=2, default=DEFAULT_LINES, metavar=("FIRST", "LAST"))
    ap.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS))
    ap.add_argument("--no-sim", action="store_true", help="plan and write the programs only")
    ap.add_argument("--readme", action="store_true", help="write the table into README.md")
    ap.add_argument("--rerun", nargs="+", metavar="PROGRAM",
                    help="run only these programs of the source section again, into the figures of --out")
    ap.add_argument("--recorded", action="store_true",
                    help="with --rerun: take each program's run from its folder under --programs (runner.log, "
                         "samples.txt of a run made by hand with run.sh) instead of running the simulator; the "
                         "program there must be the one this revision writes")
    ap.add_argument("--out", type=Path, default=None,
                    help="the JSON (default benchmarks/results/bench_replan.json for lines 1-600, "
                         "bench_replan_lines<first>-<last>.json for others)")
    ap.add_argument("--programs", type=Path, default=Path("/tmp/bench_replan"),
                    help="folder for the programs and the simulator's samples")
    args = ap.parse_args(argv)
    args.lines = tuple(args.lines)
    args.out = args.out or result_path(args.lines)
    if args.recorded and not args.rerun:
        ap.error("--recorded needs --rerun PROGRAM...")
    if "source" in args.only and not args.program.is_file():
        print(f"bench_replan: {args.program} not found (Debian package linuxcnc-uspace)", file=sys.stderr)
        return 2
    if not args.no_sim and not SIM.is_file():
        print(f"bench_replan: the simulator script {SIM} is missing; --no-sim plans only", file=sys.stderr)
        return 2
    d = args.programs
    if d.exists() and not args.rerun:
        shutil.rmtree(d)
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o755)
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    rec = {"command": "python benchmarks/bench_replan.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "date": time.strftime("%Y-%m-%d %H:%M"), "rev": rev.stdout.strip(), "load_avg": os.getloadavg()[0]}
    if args.rerun:
        prev = json.loads(args.out.read_text())
        prev.setdefault("reruns", []).append({k: rec[k] for k in ("command", "date", "rev", "load_avg")})
        rec = prev
        args.only = ["source"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    steps = {"source": lambda: bench_source(args, d, rec), "cl": lambda: bench_cl(d, rec),
             "links": lambda: bench_links(rec), "two_op": lambda: bench_two_op(args, d, rec)}
    for name in SECTIONS:
        if name in args.only:
            steps[name]()
            args.out.write_text(json.dumps(rec, indent=1, default=float))      # after every section
    rec["load_avg_end"] = os.getloadavg()[0]
    args.out.write_text(json.dumps(rec, indent=1, default=float))
    table = readme_table(rec)
    print(table)
    if args.readme:
        write_readme(readme_records(rec, args.out))
    print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
