"""Fault-injection and capture hooks into the planner, for the replay tests and
benchmarks/replay_suite.py.  They reach into planner internals on purpose and fail
loudly if their hook point is gone, so a restructure cannot turn a fault-injection
test into a silent pass."""

from __future__ import annotations

import dataclasses

import numpy as np


def break_avoidance(monkeypatch):
    """The avoidance loop finds no admissible orientation to tighten towards: it gives
    up at once, leaving the nominal (colliding) orientations."""
    import importlib
    av = importlib.import_module("orient_opt.collision.avoid")    # the module, not the function

    class NoneFound:       # what avoid reads of find_admissible's result
        def __init__(self, poses, axes):
            self.poses = np.asarray(poses, int)
            self.axes = np.asarray(axes)[self.poses]
            self.halfspaces, self.unreachable = [], []

    monkeypatch.setattr(av, "find_admissible", lambda checker, tips, axes, *, poses, **kw:
                        NoneFound(poses, axes))


def break_checker(monkeypatch):
    """Every collision check reports nothing (poses and moves): the planner sees a clean
    plan whatever the geometry."""
    from orient_opt.collision import checker as ck

    orig = ck.CollisionChecker.check

    def blind(self, *a, **kw):
        rep = orig(self, *a, **kw)
        z = np.zeros_like(rep.in_collision)
        changes = {"in_collision": z}
        if hasattr(rep, "contained"):
            changes["contained"] = np.zeros_like(rep.contained)
        return dataclasses.replace(rep, **changes)

    monkeypatch.setattr(ck.CollisionChecker, "check", blind)


def zero_final_collisions(monkeypatch):
    """The planner's final collision counts (poses and moves) are forced to 0; the
    avoidance loop still runs on the real checks."""
    from orient_opt.planner import run
    if not hasattr(run, "verify"):
        raise AssertionError("no final-verification hook found in orient_opt.planner")
    orig_v = run.verify

    def zero_v(*a, **kw):
        ver = orig_v(*a, **kw)
        counts = dict(ver.counts, collisions=0, collision_moves=0)
        return dataclasses.replace(ver, counts=counts)

    monkeypatch.setattr(run, "verify", zero_v)


def capture_baselines(monkeypatch) -> list:
    """Record the baselines' poses as the planner checks them: a list, in planner order
    (``normals``, ``moving-average``, ``uniform``), of dicts with ``joints``, ``tips``,
    ``tool_axes`` (table frame), ``breaks``, the planner's ``counts``, its colliding
    poses ``pose_flags (N,) bool`` and moves ``moves`` (indices ``i`` of ``i -> i+1``),
    and the ``collider`` that checked them."""
    out = []
    # the baselines are checked where their task runs: planned serially, that is here
    monkeypatch.setenv("ORIENT_OPT_WORKERS", "1")
    from orient_opt.planner import evaluate
    if not hasattr(evaluate, "_baseline_collisions"):
        raise AssertionError("no baseline hook (evaluate._baseline_collisions) in orient_opt.planner")
    orig = evaluate._baseline_collisions

    def rec(collider, poses, report=None):
        flags, moves = orig(collider, poses, report)
        out.append({"joints": np.array(poses.joints), "tips": np.array(poses.tips),
                    "tool_axes": np.array(poses.tool_axes), "breaks": np.asarray(poses.breaks, bool).copy(),
                    "counts": {"collisions": int(np.count_nonzero(flags)), "collision_moves": int(moves.size)},
                    "pose_flags": np.asarray(flags, bool).copy(), "moves": np.asarray(moves, int).copy(),
                    "collider": collider})
        return flags, moves

    monkeypatch.setattr(evaluate, "_baseline_collisions", rec)
    return out


def baseline_program(plan, captured: dict, dialect: str) -> str:
    """A baseline's poses written as a program of ``dialect`` (infeasible: warned).

    Tips and axes are those its joints place (inside the singular cone they leave the
    nominal ones): the program is what the joints say."""
    from orient_opt.post import ProgramData, write_program
    n = len(captured["joints"])
    brk = captured["breaks"]
    tips, axes = plan.machine.forward(captured["joints"])
    data = ProgramData(job_name="baseline", machine=plan.machine, tool="baseline", tool_number=1,
                       tool_length=float(plan.tool.gauge_length), joints=captured["joints"],
                       tips=tips, tool_axes=axes, block_times=np.full(n - 1, 0.05), feed_mm_min=1000.0,
                       passes=np.cumsum(brk), retract_before=brk, header_metrics={},
                       warnings=["baseline, not avoided"])
    return write_program(data, dialect)


def pose_lines(text: str, joints) -> np.ndarray:
    """Program line of each pose ``(N,)`` of a ``linuxcnc-joint`` program written by
    :func:`baseline_program`: its feed blocks, one per pose, in order (checked against
    ``joints`` to the program's rounding)."""
    from orient_opt.replay.gcode import read_motion
    feed = [b for b in read_motion(text, "linuxcnc-joint", ("X", "Y", "Z", "A", "C"))
            if not b.rapid and b.space == "joint"]
    q = np.asarray(joints, float)
    if len(feed) != len(q):
        raise AssertionError(f"{len(feed)} feed blocks for {len(q)} poses")
    got = np.array([b.values for b in feed])
    want = np.c_[q[:, :3], np.degrees(q[:, 3:])]
    if not np.allclose(got, want, atol=1e-3, rtol=0):
        raise AssertionError(f"feed blocks differ from the poses by {np.abs(got - want).max():g}")
    return np.array([b.line for b in feed])


def compare_baseline(captured: dict, report, text: str) -> dict:
    """The planner's and the replay's collisions of one baseline, pose by pose and move
    by move (the moves between poses; the replay also sweeps the program's links:
    ``link_moves`` counts its colliding plunges onto a pass start)."""
    lines = pose_lines(text, captured["joints"])
    n = len(lines)
    brk = np.asarray(captured["breaks"], bool)
    rp = np.isin(lines, report.colliding_points)
    pp = np.asarray(captured["pose_flags"], bool)
    into = np.isin(lines, report.colliding_moves)            # the move ending at pose i collides
    between = np.r_[False, ~brk[1:]]                          # pose i-1 -> i is a move between poses
    rm = np.flatnonzero(into & between) - 1                   # as move indices i of i -> i+1
    pm = np.asarray(captured["moves"], int)

    def sets(a, b):
        a, b = set(map(int, a)), set(map(int, b))
        return {"planner": len(a), "replay": len(b), "both": len(a & b),
                "planner_only": sorted(a - b), "replay_only": sorted(b - a)}

    return {"poses": sets(np.flatnonzero(pp), np.flatnonzero(rp)), "moves": sets(pm, rm),
            "link_moves": int(np.count_nonzero(into & ~between)), "n_poses": n}
