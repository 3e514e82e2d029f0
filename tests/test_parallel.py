"""orient_opt.parallel: options, executors, shared objects, chunked stage work.

The chunked functions are checked against their serial counterparts on the same
inputs: the results must be identical (the chunks are those of the serial run).
"""

import numpy as np
import pytest
import trimesh

from orient_opt import parallel
from orient_opt.errors import OrientOptError, ParallelError
from orient_opt.parallel import ParallelOptions, ProcessExecutor, SerialExecutor, resolve_workers
from orient_opt.parallel.chunks import ranges


# ----------------------------------------------------------------------------- options
def test_explicit_workers_win_over_the_environment():
    assert resolve_workers(3, env={"ORIENT_OPT_WORKERS": "5"}) == 3


def test_environment_sets_the_default_worker_count():
    assert resolve_workers(None, env={"ORIENT_OPT_WORKERS": " 5 "}) == 5


def test_default_worker_count_is_the_machine_cores():
    assert resolve_workers(None, env={}) == parallel.machine_cores()


@pytest.mark.parametrize("bad", [0, -2, "two", 1.5, ""])
def test_bad_worker_count_is_a_clear_error(bad):
    if bad == "":
        assert resolve_workers(None, env={"ORIENT_OPT_WORKERS": ""}) == parallel.machine_cores()
        return
    with pytest.raises(ParallelError, match="workers"):
        resolve_workers(bad)


def test_bad_environment_value_names_the_variable():
    with pytest.raises(ParallelError, match="ORIENT_OPT_WORKERS"):
        resolve_workers(None, env={"ORIENT_OPT_WORKERS": "0"})


def test_cluster_address_must_be_a_url():
    with pytest.raises(ParallelError, match="tcp://"):
        ParallelOptions(cluster="localhost")
    assert isinstance(ParallelError("x"), OrientOptError)


def test_one_worker_is_the_serial_executor():
    assert isinstance(parallel.make_executor(workers=1), SerialExecutor)


def test_ranges_cover_every_index_once_independent_of_workers():
    assert ranges(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert ranges(0, 4) == []


# ----------------------------------------------------------------------------- executors
def _square(x):
    return x * x


def _fail_on_three(x):
    if x == 3:
        raise ValueError("three")
    return x


def _with_shared(obj, x):
    return obj["offset"] + x


@pytest.fixture(scope="module")
def pool():
    with ProcessExecutor(2) as ex:
        yield ex


def test_process_map_keeps_the_order_of_items(pool):
    assert pool.map(_square, range(20)) == [x * x for x in range(20)]


def test_process_map_records_cpu_time_per_process(pool):
    pool.map(_square, range(8))
    assert pool.tasks >= 8 and all(v >= 0 for v in pool.cpu_s.values())


def test_failed_task_raises_or_is_returned_in_place(pool):
    with pytest.raises(ValueError, match="three"):
        pool.map(_fail_on_three, range(6))
    out = pool.map(_fail_on_three, range(6), return_exceptions=True)
    assert [type(o).__name__ for o in out] == ["int"] * 3 + ["ValueError"] + ["int"] * 2


def test_shared_object_reaches_every_task_without_being_sent(pool):
    with parallel.use(pool):
        h = parallel.share({"offset": 100}, dict, {"offset": 100})
        assert pool.map(_with_shared, range(5), shared=h) == [100, 101, 102, 103, 104]


def test_spawned_workers_build_shared_objects_from_their_recipe():
    with ProcessExecutor(2, start_method="spawn", participate=False) as ex, parallel.use(ex):
        h = parallel.share({"offset": 7}, dict, {"offset": 7})
        assert ex.map(_with_shared, [1, 2, 3], shared=h) == [8, 9, 10]


def _pid_after(seconds):
    import os
    import time
    time.sleep(seconds)
    return os.getpid()


def test_this_process_takes_the_other_tasks_while_the_pool_process_is_busy(pool):
    import os
    pids = pool.map(_pid_after, [3.0, 0.0, 0.0, 0.0])
    assert pids[0] != os.getpid()
    assert pids[1:] == [os.getpid()] * 3      # none queued behind the busy pool process


def _current_workers(_):
    return parallel.current().workers


def test_tasks_run_serially_inside_a_worker(pool):
    with parallel.use(pool):
        assert set(pool.map(_current_workers, range(4))) == {1}


def test_shared_objects_are_released_after_use():
    from orient_opt.parallel import shared
    with parallel.use(SerialExecutor()):
        h = parallel.share(object(), object)
        assert h.token in shared._OBJECTS
    assert h.token not in shared._OBJECTS


# ----------------------------------------------------------------------------- chunked work
@pytest.fixture(scope="module")
def bump_checker():
    from orient_opt.collision import CollisionChecker
    from orient_opt.nurbs import generators
    from orient_opt.tools import BallEnd, HolderSegment, ToolAssembly
    mesh = generators.bump().to_mesh(0.2)
    tool = ToolAssembly(cutter=BallEnd(radius=3.0, flute_length=12.0, overall_length=40.0), shank_diameter=6.0,
                        holder=(HolderSegment(20.0, 20.0, 30.0),), gauge_length=45.0)
    return CollisionChecker(mesh, tool, clearance=0.5, gouge_tol=0.05, block=97), mesh, tool


def _random_poses(mesh, n, seed=3):
    rng = np.random.default_rng(seed)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    axes = np.array([0.0, 0.0, 1.0]) + 0.6 * rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return pts + rng.normal(scale=1.0, size=(n, 3)), axes


def test_chunked_collision_check_equals_the_serial_check(bump_checker, pool):
    from orient_opt.parallel.work import shared_checker
    checker, mesh, tool = bump_checker
    tips, axes = _random_poses(mesh, 1000)
    ref = checker.check(tips, axes, distances=True)
    assert ref.pose_in_collision.any() and not ref.pose_in_collision.all()
    with parallel.use(pool):
        proxy = shared_checker(checker, mesh, tool, clearance=0.5, gouge_tol=0.05, block=97)
        got = proxy.check(tips, axes, distances=True)
    for f in ("in_collision", "contained", "penetration", "contact_points", "clearance"):
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    assert got.fcl_calls == ref.fcl_calls and got.pruned == ref.pruned


def test_checker_rebuilt_from_its_recipe_gives_the_same_answers(bump_checker):
    from orient_opt.parallel.work import _build_checker
    checker, mesh, tool = bump_checker
    tips, axes = _random_poses(mesh, 300, seed=5)
    rebuilt = _build_checker(np.asarray(mesh.vertices), np.asarray(mesh.faces), (), tool,
                             dict(clearance=0.5, gouge_tol=0.05, block=97))
    a, b = checker.check(tips, axes, distances=True), rebuilt.check(tips, axes, distances=True)
    np.testing.assert_array_equal(a.in_collision, b.in_collision)
    np.testing.assert_array_equal(a.clearance, b.clearance)


def test_chunked_nonlinear_error_equals_the_serial_one(pool):
    from orient_opt.kinematics import load_machine, nonlinear_error
    m = load_machine("xyzac-trt")
    rng = np.random.default_rng(0)
    n = 3000
    q = np.column_stack([np.cumsum(rng.normal(size=(n, 3)), axis=0),
                         np.cumsum(0.01 * rng.normal(size=(n, 2)), axis=0)])
    ref = nonlinear_error(m, q, chunk=2048)
    with parallel.use(pool):
        got = nonlinear_error(m, q, chunk=2048)
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])


@pytest.fixture(scope="module")
def saddle_toolpath():
    from orient_opt.nurbs import generators
    from orient_opt.toolpath import isoparametric
    from orient_opt.tools import BallEnd
    surface = generators.saddle()
    tool = BallEnd(radius=3.0, flute_length=12.0, overall_length=50.0)
    return surface, tool, isoparametric(surface, tool, chord_tol=0.01, scallop_height=0.01)


def test_prefetched_adaptive_toolpath_equals_the_serial_one(saddle_toolpath, pool):
    from orient_opt.toolpath import isoparametric
    surface, tool, ref = saddle_toolpath
    with parallel.use(pool):
        got = isoparametric(surface, tool, chord_tol=0.01, scallop_height=0.01)
    for f in ("cc_points", "uv", "normals", "feed_dirs", "pass_index", "engaged_break", "pass_params"):
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    assert got.info["candidates"] == ref.info["candidates"]
    assert got.info["gap_scallop"] == ref.info["gap_scallop"]


def test_prefetch_submits_the_next_window_while_the_search_uses_one(saddle_toolpath, pool, monkeypatch):
    from orient_opt.parallel import toolpath as ptp
    from orient_opt.toolpath import isoparametric
    surface, tool, ref = saddle_toolpath
    made = []

    def capture():
        made.append(ptp.PassPrefetch(parallel.current(), 2, per_task=2))
        return made[-1]

    monkeypatch.setattr(ptp, "prefetcher", capture)
    with parallel.use(pool):
        got = isoparametric(surface, tool, chord_tol=0.01, scallop_height=0.01)
    np.testing.assert_array_equal(got.cc_points, ref.cc_points)
    assert got.info["gap_scallop"] == ref.info["gap_scallop"]
    pf, = made
    assert pf.windows > 3 and pf.ahead_used >= pf.windows // 2     # most windows were ready ahead


def test_a_cancelled_task_that_has_not_started_never_runs():
    import os

    from orient_opt.parallel import ProcessExecutor
    with ProcessExecutor(2) as ex:
        busy = ex.submit(_pid_after, 0.5)
        queued = ex.submit(_pid_after, 0.0)
        queued.cancel()
        busy.cancel()                                   # running: left to finish
        assert busy.result() != os.getpid()
        with pytest.raises(RuntimeError, match="cancelled"):
            queued.result()


def test_chunked_scallop_and_chord_equal_the_serial_measurement(saddle_toolpath, pool, monkeypatch):
    from orient_opt.parallel import work
    from orient_opt.toolpath.measure import measure_chord_error, measure_scallop
    surface, tool, tp = saddle_toolpath
    monkeypatch.setattr(work, "SCALLOP_GAPS", 5)
    monkeypatch.setattr(work, "CHORD_SEGMENTS", 400)
    assert tp.n_passes > 20
    with parallel.use(pool):
        h = work.measure_scallop(surface, tp, tool)
        c = work.measure_chord_error(surface, tp)
    assert h == measure_scallop(surface, tp, tool)
    np.testing.assert_array_equal(c, measure_chord_error(surface, tp))
