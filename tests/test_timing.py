"""The controller-timing model's shortcuts give the answers of the full computation, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orient_opt.feed.lcnc import TPSettings, corner_error, tp_time
from orient_opt.kinematics import list_presets, load_machine
from orient_opt.post import timing
from orient_opt.post.registry import get_dialect


@pytest.mark.parametrize("preset", list_presets())
def test_forward_tip_is_the_tip_of_forward_bit_for_bit(preset):
    m = load_machine(preset, tool_length=40.0)
    rng = np.random.default_rng(3)
    q = np.c_[rng.uniform(-50, 50, (500, 3)), rng.uniform(-1.5, 1.5, (500, 2))]
    assert np.array_equal(m.forward_tip(q), m.forward(q)[0])


def _joint_run(n=60, seed=5):
    """World points (mm, deg) of a wavy joint path and its tips on the xyzac-trt machine."""
    m = load_machine("xyzac-trt", tool_length=50.0)
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n + 1)
    j = np.c_[30 * s, 5 * np.sin(6 * s), 2 * s, np.radians(-20 + 10 * np.sin(5 * s)),
              np.radians(40 * s + rng.normal(0, 0.2, n + 1))]
    world = np.c_[j[:, :3], np.degrees(j[:, 3:])]
    return m, world, m.forward(j)[0]


def test_corner_error_of_chosen_junctions_is_the_full_computation_there():
    m, world, tips = _joint_run()
    t = tp_time(world, np.full(len(world) - 1, 20.0), settings=TPSettings.from_machine(m), tolerance=0.004)
    fk = timing._machine_forward(m)
    full = corner_error(t, world, tips, forward=fk)
    pick = np.zeros(len(full), bool)
    pick[[3, 4, 17, 40]] = True
    part = corner_error(t, world, tips, forward=fk, junctions=pick)
    assert np.count_nonzero(full[pick]) == 4
    assert np.array_equal(part[pick], full[pick]) and np.all(part[~pick] == 0)


def _program():
    from tests.test_post import make_program
    return make_program(n_per_pass=40, passes=3)


def _fresh(program, dialect):
    timing._CORNERS.entries = []
    return timing.program_timing(program, dialect)


def _slower_second_pass(p):
    bt = np.array(p.block_times)
    bt[45:75] *= 3.0
    return dataclasses.replace(p, block_times=bt)


def test_program_timed_after_a_similar_one_is_timed_as_from_scratch():
    d = get_dialect("linuxcnc-joint")
    p = _program()
    q = _slower_second_pass(p)
    before = _fresh(p, d)                            # the memo holds p's runs
    reused = timing.program_timing(q, d)
    fresh = _fresh(q, d)
    assert not np.array_equal(before.corner_error_mm, fresh.corner_error_mm)   # q's corners differ
    assert reused.cycle_time_s == fresh.cycle_time_s
    assert np.array_equal(reused.corner_error_mm, fresh.corner_error_mm, equal_nan=True)
    assert np.array_equal(reused.pose_times, fresh.pose_times, equal_nan=True)


def _run(world, tips, joints):
    n = len(world) - 1
    return timing._Run(coords=world, v_request=np.full(n, 20.0), exact_stop=np.zeros(n, bool),
                       pose=np.arange(n), tips=tips, world="joint", joints=joints)


def test_corner_memo_recomputes_the_corners_whose_blend_changed_only():
    m, world, tips = _joint_run()
    st = TPSettings.from_machine(m)
    memo = timing._CornerMemo()
    j = np.c_[world[:, :3], np.radians(world[:, 3:])]
    a = tp_time(world, np.full(len(world) - 1, 20.0), settings=st, tolerance=0.004)
    v = np.full(len(world) - 1, 20.0)
    v[20:30] = 5.0
    b = tp_time(world, v, settings=st, tolerance=0.004)
    memo.errors(m, _run(world, tips, j), a)
    got = memo.errors(m, _run(world, tips, j), b)
    want = corner_error(b, world, tips, forward=timing._machine_forward(m))
    assert not np.array_equal(want, corner_error(a, world, tips, forward=timing._machine_forward(m)))
    assert np.array_equal(got, want)


def test_corner_memo_does_not_reuse_another_machines_corners():
    m, world, tips = _joint_run()
    other = m.with_(offsets=np.asarray(m.offsets) + [0.0, 40.0, 25.0])
    j = np.c_[world[:, :3], np.radians(world[:, 3:])]
    t = tp_time(world, np.full(len(world) - 1, 20.0), settings=TPSettings.from_machine(m), tolerance=0.004)
    memo = timing._CornerMemo()
    first = memo.errors(m, _run(world, tips, j), t)
    second = memo.errors(other, _run(world, tips, j), t)
    assert np.array_equal(second, corner_error(t, world, tips, forward=timing._machine_forward(other)))
    assert not np.array_equal(first, second)


@pytest.mark.parametrize("preset", ["xyzac-trt", "xyzbc-trt"])
@pytest.mark.parametrize("sense", [(1, 1), (-1, 1), (1, -1)])
def test_compiled_corner_rounding_of_table_tables_equals_the_numpy_path_bit_for_bit(preset, sense):
    pytest.importorskip("numba")
    from orient_opt.feed.lcnc import WorldForward, _table_table
    m = load_machine(preset, tool_length=45.0).with_(rotary_sense=np.array(sense, float))
    rng = np.random.default_rng(8)
    n = 400
    s = np.linspace(0, 1, n + 1)
    j = np.c_[40 * s, 8 * np.sin(9 * s), 3 * s, np.radians(-30 + 25 * np.sin(7 * s)),
              np.radians(300 * s + rng.normal(0, 0.5, n + 1))]
    world = np.round(np.c_[j[:, :3], np.degrees(j[:, 3:])], 4)
    tips = m.forward(j)[0]
    t = tp_time(world, np.full(n, 25.0), settings=TPSettings.from_machine(m), tolerance=0.004)
    fwd = WorldForward(m)
    assert _table_table(fwd) is not None                   # the compiled path is taken
    got = corner_error(t, world, tips, forward=fwd)
    want = corner_error(t, world, tips, forward=lambda x: fwd(x))   # a plain callable: numpy
    assert np.count_nonzero(want) > n // 2
    assert np.array_equal(got, want)
