"""Checkers of the same part and tool built once per process (orient_opt.collision.cache)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from orient_opt.collision import CollisionChecker
from orient_opt.collision import cache
from orient_opt.tools import BallEnd, HolderSegment, ToolAssembly


def _tool(gauge=60.0):
    return ToolAssembly(cutter=BallEnd(radius=3.0, flute_length=12.0, overall_length=50.0), shank_diameter=6.0,
                        holder=(HolderSegment(length=30, bottom_diameter=20, top_diameter=20),), gauge_length=gauge)


def _part():
    m = trimesh.creation.box(extents=(40.0, 40.0, 10.0))
    m.apply_translation((0.0, 0.0, -5.0))           # top face at z = 0
    return m


@pytest.fixture(autouse=True)
def _empty_cache():
    cache.clear_checkers()
    yield
    cache.clear_checkers()


def test_the_same_part_tool_and_margins_get_the_checker_built_before():
    a = cache.cached_checker(_part(), _tool(), clearance=0.5, gouge_tol=0.02)
    b = cache.cached_checker(_part().copy(), _tool(), clearance=0.5, gouge_tol=0.02)   # equal content
    assert a is b


@pytest.mark.parametrize("change", ["mesh", "tool", "clearance", "fixture"])
def test_another_part_tool_margin_or_fixture_gets_its_own_checker(change):
    a = cache.cached_checker(_part(), _tool(), clearance=0.5, gouge_tol=0.02)
    part, tool, kw, fixtures = _part(), _tool(), dict(clearance=0.5, gouge_tol=0.02), ()
    if change == "mesh":
        part.apply_translation((0.0, 0.0, 1e-3))
    elif change == "tool":
        tool = _tool(gauge=61.0)
    elif change == "clearance":
        kw["clearance"] = 0.6
    else:
        fixtures = (trimesh.creation.box(extents=(5.0, 5.0, 5.0)),)
    b = cache.cached_checker(part, tool, fixtures, **kw)
    assert b is not a and isinstance(b, CollisionChecker)
    if change == "clearance":
        assert b.clearance == 0.6


def test_at_most_max_checkers_are_kept_least_recently_used_out():
    tools = [_tool(gauge=60.0 + k) for k in range(cache.MAX_CHECKERS + 1)]
    first = cache.cached_checker(_part(), tools[0], clearance=0.5)
    for t in tools[1:]:
        cache.cached_checker(_part(), t, clearance=0.5)
    assert cache.cached_checker(_part(), tools[0], clearance=0.5) is not first
    assert cache.cached_checker(_part(), tools[-1], clearance=0.5) is cache.cached_checker(_part(), tools[-1],
                                                                                        clearance=0.5)


def test_a_kept_checker_answers_as_a_new_one_after_other_queries():
    rng = np.random.default_rng(7)
    tips = np.c_[rng.uniform(-15, 15, (200, 2)), rng.uniform(-1.0, 4.0, 200)]
    axes = rng.normal(size=(200, 3)) * [0.4, 0.4, 1.0] + [0, 0, 1.5]
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    kept = cache.cached_checker(_part(), _tool(), clearance=0.5, gouge_tol=0.02)
    kept.check(tips[::-1] + [0.0, 0.0, -2.0], axes[::-1], distances=True)          # other poses first
    again = cache.cached_checker(_part(), _tool(), clearance=0.5, gouge_tol=0.02).check(tips, axes, distances=True)
    fresh = CollisionChecker(_part(), _tool(), clearance=0.5, gouge_tol=0.02).check(tips, axes, distances=True)
    assert again.pose_in_collision.any() and not again.pose_in_collision.all()
    np.testing.assert_array_equal(again.in_collision, fresh.in_collision)
    np.testing.assert_array_equal(again.clearance, fresh.clearance)


def test_the_plan_command_frees_its_checker_before_writing(tmp_path, monkeypatch):
    from job_texts import tiny_saddle
    from orient_opt import cli
    from orient_opt.planner.plan import Plan
    job = tmp_path / "tiny.toml"
    job.write_text(tiny_saddle(tail=""))                    # collision checking on
    kept = []
    write = Plan.write

    def spy(self, *a, **k):
        kept.append(len(cache._CHECKERS))
        return write(self, *a, **k)

    monkeypatch.setattr(Plan, "write", spy)
    assert cli.main(["plan", str(job), "--out", str(tmp_path / "out"), "--quiet", "--no-report",
                     "--workers", "1"]) == 0
    assert kept == [0]
    assert (tmp_path / "out" / "plan.json").is_file()
