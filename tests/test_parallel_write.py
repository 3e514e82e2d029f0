"""The fast writers write the same bytes as the value-by-value ones (s17-start's).

Number words (``format_rows``, ``format_sig_values``) against ``fmt`` / ``fmt_sig`` on
random values, ties, negative zeros and huge values; every dialect's program against
the per-move reference (``write_reference``); ``plan.json`` text against
``json.dumps(indent=1)``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from decimal import Decimal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from orient_opt._json import append_key, dumps_indented
from orient_opt._validate import jsonable
from orient_opt.post import DIALECTS, write_program
from orient_opt.post._base import fmt, fmt_sig, fmt_signed, format_rows, format_sig_values
from test_post import _with_tool_change, make_program
from write_reference import reference_program


def _awkward_values(rng, decimals: int) -> np.ndarray:
    """Random values of every magnitude, exact and near decimal ties, zeros of both
    signs, values rounding to zero from below, huge values and non-finite ones."""
    unit = 10.0 ** -decimals
    k = rng.integers(-10**6, 10**6, 400)
    ties = [float(Decimal(int(x)) * Decimal(10) ** -decimals + Decimal(5) * Decimal(10) ** (-decimals - 1))
            for x in k]                                              # the double nearest each tie
    exact_ties = [x / 2 ** 8 for x in rng.integers(-2**20, 2**20, 200)]   # binary fractions: true ties
    near = np.concatenate([np.nextafter(ties, np.inf), np.nextafter(ties, -np.inf)])
    mags = 10.0 ** rng.uniform(-12, 17, 600) * rng.choice([-1, 1], 600)
    special = [0.0, -0.0, -1e-300, -unit / 2, -unit / 2 * (1 - 1e-15), -unit * 0.49, unit / 2, -unit,
               2.0**52, -2.0**52, 2.0**53 + 2, 1e9 + 0.5, 5e11 + 1 / 2**13, 4.5e15 + 0.5, 1e300, -1e300,
               math.inf, -math.inf, math.nan, -math.nan]
    return np.concatenate([ties, exact_ties, near, mags, special, rng.normal(0, 200, 400)])


@pytest.mark.parametrize("decimals", [0, 1, 3, 4, 6, 9])
@pytest.mark.parametrize("signed", [False, True])
def test_format_rows_equals_fmt_on_ties_negative_zeros_and_huge_values(decimals, signed):
    v = _awkward_values(np.random.default_rng(decimals), decimals)
    one = fmt_signed if signed else fmt
    got = format_rows(v[:, None], [("X", decimals)], signed=signed)
    assert got == ["X" + one(x, decimals) for x in v.tolist()]


def test_format_rows_mixes_prefixes_and_decimals_per_column():
    rng = np.random.default_rng(3)
    a = rng.normal(0, 50, (500, 5))
    a[::7, 2] = -1e-7                                   # rounds to zero from below
    a[::11, 4] = np.nan
    words = [("X", 4), ("Y", 4), ("A3=", 6), ("%B", 2), ("", 3)]
    want = [" ".join(p + fmt(x, d) for (p, d), x in zip(words, row)) for row in a.tolist()]
    assert format_rows(a, words) == want


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True), st.integers(0, 9))
def test_format_rows_equals_fmt_for_any_float(x, decimals):
    assert format_rows([[x]], [("", decimals)]) == [fmt(x, decimals)]
    assert format_rows([[x]], [("", decimals)], signed=True) == [fmt_signed(x, decimals)]


def test_format_sig_values_equals_fmt_sig_at_powers_of_ten_and_ties():
    rng = np.random.default_rng(5)
    p10 = 10.0 ** np.arange(-9, 16)
    v = np.concatenate([p10, np.nextafter(p10, 0), np.nextafter(p10, np.inf), -p10,
                        10.0 ** rng.uniform(-8, 14, 2000), _awkward_values(rng, 4), [0.0, -0.0]])
    v = v[np.isfinite(v)]
    assert format_sig_values(v) == [fmt_sig(x) for x in v.tolist()]
    assert format_sig_values(v, 6, 2) == [fmt_sig(x, 6, 2) for x in v.tolist()]
    for bad in (math.inf, math.nan):
        with pytest.raises((ValueError, OverflowError)) as want:
            fmt_sig(bad)
        with pytest.raises(want.type):
            format_sig_values([1.0, bad])


@pytest.fixture(scope="module")
def programs():
    """Programs that exercise every writer path: near-zero negative words, huge and
    tiny block times, per-block feeds (a link's lowered feed), a tool change."""
    p = make_program(n_per_pass=40, passes=4)
    tips, joints = p.tips.copy(), p.joints.copy()
    tips[3, 0] = joints[3, 0] = -1e-9
    bt = p.block_times.copy()
    bt[5], bt[9] = 1e-7, 3e5
    feeds = np.full(p.n_poses - 1, p.feed_mm_min)
    feeds[20:30] = p.feed_mm_min / 3
    return [p, dataclasses.replace(p, tips=tips, joints=joints, block_times=bt),
            dataclasses.replace(p, block_feeds=feeds), make_program(n_per_pass=3, passes=1)]


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_every_dialect_writes_the_reference_bytes(programs, dialect):
    for p in programs:
        assert write_program(p, dialect, verify=False) == reference_program(p, dialect, verify=False)


def test_a_program_with_a_tool_change_writes_the_reference_bytes(programs):
    q = _with_tool_change(make_program())
    for d in DIALECTS:
        assert write_program(q, d) == reference_program(q, d), d


_scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70),
                     st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
_json = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=6), st.tuples(inner, inner),
    st.dictionaries(st.one_of(st.text(max_size=6), st.integers(-5, 5), st.floats(allow_nan=False),
                              st.booleans(), st.none()), inner, max_size=5)), max_leaves=40)


@pytest.mark.parametrize("indent", [0, 1, 2])
def test_keys_that_encode_to_the_same_string_stay_separate_entries(indent):
    obj = {"a": {"false": None, False: None, 1: 2, "1": 3}, "b": [{None: 1, "null": 2}]}
    assert dumps_indented(obj, indent) == json.dumps(obj, indent=indent)


@settings(max_examples=400, deadline=None)
@given(_json, st.integers(0, 4))
def test_indented_json_equals_json_dumps(obj, indent):
    assert dumps_indented(obj, indent) == json.dumps(obj, indent=indent)


@given(st.dictionaries(st.text(max_size=6), _json, max_size=5), st.text(max_size=6), _json, st.integers(0, 4))
def test_a_key_appended_to_indented_json_equals_json_dumps_of_the_whole(obj, key, value, indent):
    obj.pop(key, None)
    assert append_key(dumps_indented(obj, indent), key, value, indent) == json.dumps({**obj, key: value},
                                                                                     indent=indent)


def test_appending_a_key_to_text_that_is_no_indented_object_is_an_error():
    with pytest.raises(ValueError, match="indent"):
        append_key(json.dumps({"a": 1}), "b", 2, 1)


def test_indented_json_refuses_what_json_dumps_refuses():
    for bad in ({"a": [1, object()]}, {(1, 2): 3}, [{"x": {1j: 2}}]):
        with pytest.raises(TypeError):
            json.dumps(bad, indent=1)
        with pytest.raises(TypeError):
            dumps_indented(bad, 1)
    loop = {"a": []}
    loop["a"].append(loop)
    with pytest.raises(ValueError, match="Circular"):
        dumps_indented(loop, 1)


@pytest.fixture(scope="module")
def demo_plan():
    from test_planner import demo_job

    from orient_opt import plan
    return plan(demo_job())


@pytest.mark.parametrize("cut", [0, 1, 0.5, -1])
def test_csv_rows_of_two_consecutive_ranges_join_into_the_whole_csv(demo_plan, cut):
    n = len(demo_plan.joints)
    k = int(cut * n) if isinstance(cut, float) else cut % (n + 1)
    text = demo_plan._csv_header() + demo_plan._csv_rows(0, k) + demo_plan._csv_rows(k, n)
    assert text == demo_plan.toolpath_csv()
    assert demo_plan._csv_rows(k, k) == ""


def test_plan_json_of_a_plan_equals_json_dumps(demo_plan, tmp_path):
    written = demo_plan.write(tmp_path / "out", report=False)
    text = written["plan.json"].read_text()
    assert text == json.dumps(json.loads(text), indent=1)
    d = demo_plan.to_dict()
    assert dumps_indented(d, 1) == json.dumps(d, indent=1)


def test_jsonable_float_lists_keep_values_and_turn_non_finite_into_none():
    big = [1e308] * 20                                  # a sum that overflows: still all finite
    assert jsonable(big) == big
    vals = [float(x) for x in np.random.default_rng(1).normal(size=50)]
    assert jsonable(tuple(vals)) == vals and jsonable(vals) is not vals
    for bad in (math.nan, math.inf, -math.inf):
        assert jsonable(vals[:20] + [bad]) == vals[:20] + [None]
    mixed = vals[:10] + [True, 3, np.float64(0.5)]
    assert jsonable(mixed) == vals[:10] + [True, 3, 0.5] and type(jsonable(mixed)[-1]) is float


# ----------------------------------------------------------------------------- submit, and writing beside
def _pid_after(seconds):
    import os
    import time
    time.sleep(seconds)
    return os.getpid()


def _fail(x):
    raise ValueError(f"failed {x}")


def test_serial_submit_runs_when_its_result_is_asked_for_and_raises_there():
    from orient_opt import parallel
    ex = parallel.serial()
    t = ex.submit(_pid_after, 0.0)
    assert t.queued() and not t.done()
    assert t.result() == __import__("os").getpid() and t.done()
    bad = ex.submit(_fail, 1)
    with pytest.raises(ValueError, match="failed 1"):
        bad.result()


def test_submitted_calls_wait_for_a_free_process_and_this_one_takes_those_not_started():
    import os

    from orient_opt.parallel import ProcessExecutor
    with ProcessExecutor(2) as ex:                      # one pool process
        first = ex.submit(_pid_after, 1.0)
        second, third = ex.submit(_pid_after, 0.0), ex.submit(_pid_after, 0.0)
        assert not first.queued() and second.queued() and third.queued()   # none queued ahead
        assert third.result() == os.getpid()            # not started: run here
        assert first.result() != os.getpid()
        assert second.result() != os.getpid()           # started in the pool when the first ended


def test_gather_runs_the_latest_queued_here_and_keeps_the_order():
    import os

    from orient_opt.parallel import ProcessExecutor
    with ProcessExecutor(2) as ex:
        tasks = [ex.submit(_pid_after, 0.6), ex.submit(_pid_after, 0.3), ex.submit(_pid_after, 0.3),
                 ex.submit(_fail, 3)]
        out = ex.gather(tasks, return_exceptions=True)
        assert out[0] != os.getpid() and isinstance(out[3], ValueError)
        assert out[2] == os.getpid()                    # the latest queued ones ran here while the pool worked
        with pytest.raises(ValueError, match="failed 4"):
            ex.gather([ex.submit(_pid_after, 0.0), ex.submit(_fail, 4)])


def test_a_submitted_task_keeps_its_process_and_map_runs_beside_it():
    import os

    from orient_opt.parallel import ProcessExecutor
    with ProcessExecutor(2) as ex:
        long = ex.submit(_pid_after, 2.0)
        pids = ex.map(_pid_after, [0.0] * 4)          # the pool process is taken: all here
        assert pids == [os.getpid()] * 4 and not long.done()
        assert long.result() != os.getpid()
        with pytest.raises(ValueError, match="failed 2"):
            ex.submit(_fail, 2).result()
        assert ex.map(_pid_after, [0.5, 0.0])[0] != os.getpid()     # the process is free again


def test_calls_queued_inside_a_use_that_ends_are_dropped_not_run_later():
    import os

    from orient_opt import parallel
    from orient_opt.parallel import ProcessExecutor
    with ProcessExecutor(2) as ex:
        with parallel.use(ex):
            running = ex.submit(_pid_after, 0.5)
            left = ex.submit(_pid_after, 0.0)
        assert running.result() != os.getpid()
        with pytest.raises(RuntimeError, match="not run"):
            left.result()
        assert ex.map(_pid_after, [0.3, 0.0])[0] != os.getpid()      # the pool is free for the next work


def test_a_pool_of_submitted_tasks_only_waits_then_maps(monkeypatch):
    from orient_opt.parallel import ProcessExecutor
    with ProcessExecutor(2, participate=False) as ex:
        first, second = ex.submit(_pid_after, 0.5), ex.submit(_pid_after, 0.5)
        assert len(ex.map(_pid_after, [0.0, 0.0, 0.0])) == 3
        assert first.result() and second.result()


def _big(n):
    import os
    return os.getpid(), np.arange(n, dtype=float), "x" * n


def test_a_large_result_comes_back_through_a_file_that_is_removed_once_read():
    import os

    from orient_opt.parallel import ProcessExecutor, executors
    n = executors.SPILL_BYTES // 4                      # ~2.5 SPILL_BYTES pickled
    with ProcessExecutor(2) as ex:
        task = ex.submit(_big, n)
        pid, arr, text = task.result()
        folder = ex._spill
        assert pid != os.getpid() and folder is not None and os.path.isdir(folder)
        assert np.array_equal(arr, np.arange(n, dtype=float)) and text == "x" * n
        assert os.listdir(folder) == []                 # read, then removed
        small = ex.map(_big, [3, 4])                    # below the threshold: through the pipe
        assert [len(a) for _, a, _ in small] == [3, 4]
        left = ex.submit(_big, n)                       # never asked for
        while not left.done():
            __import__("time").sleep(0.01)
    assert not os.path.exists(folder)                   # close() removes what is left


def test_the_spill_folder_of_a_process_that_died_is_removed_by_the_next_pool():
    import os
    import subprocess
    import sys

    from orient_opt.parallel import ProcessExecutor, executors
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    with ProcessExecutor(2) as ex:
        ex.map(len, [[1]])
        root = os.path.dirname(ex._spill)
    stale = os.path.join(root, f"{executors._SPILL_PREFIX}{dead}-test")
    os.makedirs(stale)
    open(os.path.join(stale, "left.pickle"), "wb").close()
    with ProcessExecutor(2) as ex:
        ex.map(len, [[1]])
        assert not os.path.exists(stale)
        assert os.path.basename(ex._spill).startswith(f"{executors._SPILL_PREFIX}{os.getpid()}-")


def test_a_large_result_comes_back_through_the_pipe_when_its_file_cannot_be_written():
    import shutil

    from orient_opt.parallel import ProcessExecutor, executors
    n = executors.SPILL_BYTES // 4
    with ProcessExecutor(2) as ex:
        ex.map(_big, [1])                               # the pool and its folder exist
        shutil.rmtree(ex._spill)                        # gone: every spill fails
        pid, arr, text = ex.submit(_big, n).result()
        assert np.array_equal(arr, np.arange(n, dtype=float)) and text == "x" * n


def test_write_with_two_workers_writes_the_same_files(demo_plan, tmp_path, monkeypatch):
    import importlib
    plan_module = importlib.import_module("orient_opt.planner.plan")
    monkeypatch.setattr(plan_module, "PARALLEL_WRITE_POSES", 0)
    monkeypatch.setattr(plan_module, "CSV_PIECE_ROWS", len(demo_plan.joints) // 5)   # 6 pieces
    one = demo_plan.write(tmp_path / "one", workers=1)
    two = demo_plan.write(tmp_path / "two", workers=2)
    assert sorted(one) == sorted(two)
    for k in one:
        assert one[k].read_bytes() == two[k].read_bytes(), k


def test_a_program_that_fails_in_the_second_process_leaves_the_folder_as_it_was(demo_plan, tmp_path,
                                                                                   monkeypatch):
    import importlib
    import os

    import orient_opt.post
    from orient_opt.errors import PostError
    plan_module = importlib.import_module("orient_opt.planner.plan")
    monkeypatch.setattr(plan_module, "PARALLEL_WRITE_POSES", 0)
    before = demo_plan.write(tmp_path / "out", workers=1)
    kept = {k: p.read_bytes() for k, p in before.items()}

    def refuse(program, dialect="linuxcnc-joint", *, verify=True):
        raise PostError("refused in the pool process")

    monkeypatch.setattr(orient_opt.post, "write_program", refuse)   # inherited by the forked process
    with pytest.raises(PostError, match="refused in the pool process"):
        demo_plan.write(tmp_path / "out", workers=2)
    assert {k: p.read_bytes() for k, p in before.items()} == kept
    assert sorted(os.listdir(tmp_path)) == ["out"]                  # no staging folder left
