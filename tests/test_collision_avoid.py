"""Avoidance: admissible-orientation search and the optimise -> check -> tighten loop."""

from __future__ import annotations

import numpy as np
import pytest

import trimesh

from orient_opt.collision import (CollisionChecker, avoid, cap_halfspace,  # noqa: E402
                                  find_admissible, lead_tilt_grid)
from orient_opt.optimize import AxisHalfSpace  # noqa: E402
from orient_opt.tools import BallEnd, HolderSegment, ToolAssembly  # noqa: E402

R = 3.0


def ball_tool():
    # ball r3 z 0..12, shank r3 12..30, holder r10 30..60
    return ToolAssembly(cutter=BallEnd(radius=R, flute_length=12, overall_length=50),
                        shank_diameter=6,
                        holder=(HolderSegment(length=30, bottom_diameter=20, top_diameter=20),),
                        gauge_length=60)


def box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    m.apply_translation((lo + hi) / 2)
    return m


@pytest.fixture(scope="module")
def wall_checker():
    floor = box((-60, -60, -10), (60, 60, 0))
    wall = box((20, -60, 0), (30, 60, 40))   # inner face x = 20
    return CollisionChecker(floor, ball_tool(), fixtures=(wall,), clearance=1.0, gouge_tol=0.02)


@pytest.fixture(scope="module")
def slot_checker():
    floor = box((-60, -60, -10), (60, 60, 0))
    left = box((-30, -60, 0), (-8, 60, 50))
    right = box((8, -60, 0), (30, 60, 50))   # slot 16 mm wide, holder 20 mm
    return CollisionChecker(floor, ball_tool(), fixtures=(left, right), clearance=1.0,
                            gouge_tol=0.02)


def up(n):
    return np.tile([0.0, 0.0, 1.0], (n, 1))


def test_lead_tilt_grid_sorted_by_deviation_and_inside_cone():
    lt = lead_tilt_grid(10.0, 4)
    dev = np.degrees(np.arctan(np.hypot(np.tan(lt[:, 0]), np.tan(lt[:, 1]))))
    assert lt[0].tolist() == [0.0, 0.0]
    assert np.all(np.diff(dev) >= -1e-9) and dev.max() <= 10.0 + 1e-9


def test_tilt_away_from_wall_is_found_nearest_first(wall_checker):
    tips = np.array([[9.5, 0.0, 0.0]])
    assert wall_checker.check(tips, up(1)).in_collision[0, 2]       # holder hits the wall
    adm = find_admissible(wall_checker, tips, up(1), cone_deg=10.0, steps=8, refine=0)
    assert adm.poses.tolist() == [0] and not adm.unreachable
    a = adm.axes[0]
    assert a[0] < 0 and abs(a[1]) < 1e-12                         # leans away from the wall
    np.testing.assert_allclose(adm.deviation_deg[0], 10.0 / 8, atol=1e-9)  # first ring
    # tip moved so that the ball centre stays put
    np.testing.assert_allclose(adm.tips[0] + R * a, tips[0] + [0, 0, R], atol=1e-12)
    assert not wall_checker.check(adm.tips, adm.axes).in_collision.any()
    (hs,) = adm.halfspaces
    assert type(hs) is AxisHalfSpace and hs.pose == 0
    assert np.dot(hs.normal, a) >= hs.offset - 1e-12 and np.dot(hs.normal, up(1)[0]) < hs.offset


def test_refined_axis_lies_on_the_clean_boundary_of_its_ray(wall_checker):
    tips = np.array([[9.5, 0.0, 0.0]])
    grid = find_admissible(wall_checker, tips, up(1), cone_deg=10.0, steps=8, refine=0)
    adm = find_admissible(wall_checker, tips, up(1), cone_deg=10.0, steps=8, refine=6)
    a = adm.axes[0]
    assert a[0] < 0 and abs(a[1]) < 1e-12                         # same ray, away from the wall
    assert 0 < adm.deviation_deg[0] < grid.deviation_deg[0]
    centre = tips[0] + [0, 0, R]
    assert not wall_checker.check(adm.tips, adm.axes).in_collision.any()
    # a tilt one bisection step (grid tangent / 2**6) less along the ray collides
    t = np.tan(np.radians(adm.deviation_deg[0])) - np.tan(np.radians(10.0 / 8)) / 2 ** 6
    b = np.array([[-t, 0.0, 1.0]]) / np.hypot(t, 1.0)
    assert wall_checker.check(centre - R * b, b).in_collision.any()
    (hs,) = adm.halfspaces
    np.testing.assert_allclose(np.dot(hs.normal, a), hs.offset, atol=1e-12)


def test_cached_search_gives_the_same_constraints_without_searching_again(wall_checker):
    tips = np.array([[9.5, 0.0, 0.0], [10.0, 0.0, 0.0]])        # both collide upright
    fresh = find_admissible(wall_checker, tips, up(2), poses=[0, 1], cone_deg=10.0, steps=8)
    cache = {}
    first = find_admissible(wall_checker, tips, up(2), poses=[0, 1], cone_deg=10.0, steps=8,
                            cache=cache)
    assert sorted(cache) == [0, 1]
    calls = []

    class Counting:
        def __getattr__(self, name):
            return getattr(wall_checker, name)

        def check(self, *a, **k):
            calls.append(len(a[0]))
            return wall_checker.check(*a, **k)

    again = find_admissible(Counting(), tips, up(2), poses=[0, 1], cone_deg=10.0, steps=8,
                            cache=cache)
    assert calls == []                     # escape constraints from the cache alone
    for res in (first, again):
        np.testing.assert_array_equal(res.axes, fresh.axes)
        assert [(h.pose, h.offset) for h in res.halfspaces] == \
            [(h.pose, h.offset) for h in fresh.halfspaces]
    capped = find_admissible(Counting(), tips, up(2), poses=[0, 1], cone_deg=10.0, steps=8,
                             cache=cache, mode="cap")
    ref = find_admissible(wall_checker, tips, up(2), poses=[0, 1], cone_deg=10.0, steps=8,
                          mode="cap")
    assert [(h.pose, h.offset) for h in capped.halfspaces] == [(h.pose, h.offset) for h in ref.halfspaces]
    assert sum(calls) <= 2 * 9 * 12        # only the caps' rim checks


def test_cap_constraint_region_is_clean(wall_checker):
    tips = np.array([[9.5, 0.0, 0.0]])
    adm = find_admissible(wall_checker, tips, up(1), cone_deg=10.0, steps=8, mode="cap")
    (hs,) = adm.halfspaces
    beta = np.arccos(hs.offset)
    assert 0 < beta <= np.radians(10.0 / 16) + 1e-12
    rng = np.random.default_rng(1)
    a = hs.normal + rng.normal(size=(64, 3)) * beta / 2
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    a = a[a @ hs.normal >= hs.offset]
    assert len(a) > 10
    rep = wall_checker.check(tips + [0, 0, R] - R * a, a)
    assert not rep.in_collision.any()


def test_cap_has_clean_axis_on_rim_and_reaches_away_from_nominal(wall_checker):
    tips = np.array([[9.5, 0.0, 0.0]])
    adm = find_admissible(wall_checker, tips, up(1), cone_deg=10.0, steps=8, mode="cap")
    (hs,) = adm.halfspaces
    a_star = adm.axes[0]
    np.testing.assert_allclose(hs.normal @ a_star, hs.offset, atol=1e-12)   # a* on the rim
    beta = np.arccos(hs.offset)
    # the centre lies beyond a* on the great circle from the nominal: farther from it by beta
    dev_star = np.arccos(a_star @ up(1)[0])
    np.testing.assert_allclose(np.arccos(hs.normal @ up(1)[0]), dev_star + beta, atol=1e-9)
    np.testing.assert_allclose(np.cross(up(1)[0], a_star) @ hs.normal, 0.0, atol=1e-12)


def test_cap_halfspace_geometry():
    rng = np.random.default_rng(3)
    a0 = rng.normal(size=(20, 3))
    a0 /= np.linalg.norm(a0, axis=1, keepdims=True)
    a_star = a0 + 0.2 * rng.normal(size=(20, 3))
    a_star /= np.linalg.norm(a_star, axis=1, keepdims=True)
    a_star[0] = a0[0]                                     # no direction away: centred cap
    beta = rng.uniform(1e-4, 0.05, 20)
    centre, offset = cap_halfspace(a_star, a0, beta)
    np.testing.assert_allclose(np.linalg.norm(centre, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(offset, np.cos(beta))
    np.testing.assert_allclose(centre[0], a_star[0], atol=1e-12)
    ang = lambda u, v: np.arccos(np.clip(np.sum(u * v, axis=1), -1, 1))  # noqa: E731
    # (arccos near 1 resolves ~1e-8 rad)
    np.testing.assert_allclose(ang(centre[1:], a_star[1:]), beta[1:], atol=1e-7)
    np.testing.assert_allclose(ang(centre[1:], a0[1:]), ang(a_star[1:], a0[1:]) + beta[1:], atol=1e-7)


def project_plan(nominal):
    """A stand-in optimizer: nominal axes projected onto each pose's half-spaces."""
    def plan(halfspaces):
        axes = nominal.copy()
        for _ in range(20):
            for hs in halfspaces:
                n = np.asarray(hs.normal) / np.linalg.norm(hs.normal)
                a = axes[hs.pose]
                gap = hs.offset / np.linalg.norm(hs.normal) - n @ a
                if gap > 0:
                    a = a + (gap + 1e-9) * n
                    axes[hs.pose] = a / np.linalg.norm(a)
        return axes
    return plan


def test_avoid_loop_clears_pass_toward_wall_and_plan_keeps_constraints(wall_checker):
    x = np.linspace(0.0, 10.0, 21)
    tips = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
    nominal = up(len(x))
    before = wall_checker.check(tips, nominal)
    assert 0 < len(before.colliding_poses) < len(x)
    res = avoid(project_plan(nominal), wall_checker, nominal, tips=tips, cone_deg=10.0, steps=8)
    assert res.status == "ok", res.reasons
    assert res.iterations >= 2
    assert not wall_checker.check(res.tips, res.axes).in_collision.any()
    for hs in res.halfspaces:
        assert np.dot(hs.normal, res.axes[hs.pose]) >= hs.offset - 1e-9
    moved = sorted({hs.pose for hs in res.halfspaces})
    assert moved == before.colliding_poses.tolist()
    assert np.all(res.axes[moved, 0] < 0)
    untouched = np.setdiff1d(np.arange(len(x)), moved)
    np.testing.assert_allclose(res.axes[untouched], nominal[untouched])


def test_pose_in_narrow_slot_is_unreachable(slot_checker):
    tips = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 45.0]])
    adm = find_admissible(slot_checker, tips, up(2), cone_deg=10.0, steps=4)
    assert adm.poses.tolist() == [0]
    (u,) = adm.unreachable
    assert u.pose == 0 and "holder" in u.components
    assert "pose 0" in u.reason and "holder" in u.reason
    assert np.isnan(adm.axes[0]).all()


def test_avoid_reports_unreachable_pose_as_infeasible(slot_checker):
    tips = np.array([[0.0, 0.0, 0.0]])
    res = avoid(project_plan(up(1)), slot_checker, up(1), tips=tips, cone_deg=10.0, steps=4)
    assert res.status == "infeasible"
    assert res.unreachable and res.unreachable[0].pose == 0
    assert "holder" in res.reasons[0]


def test_avoid_with_the_real_optimizer_keeps_the_clearing_tilt():
    from orient_opt import optimize as opt
    from orient_opt.kinematics import load_machine

    m = load_machine("xyzac-trt")
    n = 41
    rot0 = np.c_[np.full(n, np.radians(15.0)), np.zeros(n)]
    a0 = m.axis_from_rotary(rot0)                      # leans 15 deg toward +Y
    floor = box((-60, -60, -10), (60, 60, 0))
    wall = box((-5, 18, 0), (5, 28, 40))               # short wall on the +Y side
    ch = CollisionChecker(floor, ball_tool(), fixtures=(wall,), clearance=1.0, gouge_tol=0.02)
    x = np.linspace(-20.0, 20.0, n)
    pivots = np.c_[x, np.zeros(n), np.full(n, R)]      # ball centres over the floor
    before = ch.check(pivots - R * a0, a0)
    assert 0 < len(before.colliding_poses) < n

    def plan(halfspaces):
        prob = opt.SmoothingProblem(rotary_nominal=rot0, axis_nominal=a0, s=x - x[0], machine=m,
                                    max_deviation_deg=12.0, halfspaces=halfspaces)
        return opt.smooth(prob).tool_axes

    res = avoid(plan, ch, a0, pivots=pivots, cone_deg=12.0, steps=6, max_iter=6)
    assert res.status == "ok", res.reasons
    assert not ch.check(res.tips, res.axes).in_collision.any()
    for hs in res.halfspaces:                          # the optimizer kept the constraints
        assert np.dot(hs.normal, res.axes[hs.pose]) >= hs.offset - 1e-6
    # the tilt leans away from the wall and is spread smoothly over the neighbours
    assert np.all(res.axes[before.colliding_poses, 1] < a0[before.colliding_poses, 1])
    dev = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", res.axes, a0), -1, 1)))
    assert dev.max() <= 12.0 + 1e-6 and np.abs(np.diff(dev)).max() < 1.5


def test_avoid_clears_reachable_poses_and_reports_the_unreachable_one(slot_checker):
    # pose 0 in the slot (no tilt clears the holder), pose 1 beside the right wall
    # (outer face x = 30; holder edge at 40 - 11 = 29): a small tilt away clears it
    tips = np.array([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0]])
    before = slot_checker.check(tips, up(2))
    assert before.pose_in_collision.tolist() == [True, True]
    res = avoid(project_plan(up(2)), slot_checker, up(2), tips=tips, cone_deg=10.0, steps=4)
    assert res.status == "infeasible"
    assert [u.pose for u in res.unreachable] == [0]
    assert [hs.pose for hs in res.halfspaces] == [1]
    final = slot_checker.check(res.tips, res.axes)
    assert final.pose_in_collision.tolist() == [True, False]
    assert res.axes[1, 0] > 0                               # leans away from the wall


def test_ball_inside_material_is_unreachable_without_grid_search(wall_checker):
    tips = np.array([[25.0, 0.0, 5.0], [9.5, 0.0, 0.0]])   # ball centre inside the wall; beside it
    blocked = wall_checker.ball_blocked(tips + [0, 0, R])
    assert blocked.tolist() == [True, False]
    adm = find_admissible(wall_checker, tips, up(2), cone_deg=10.0, steps=8)
    (u,) = adm.unreachable
    assert u.pose == 0 and u.components == ("cutter",) and "ball" in u.reason
    assert np.isfinite(adm.axes[1]).all()


# --- the loop's rounds, levels and result fields, each against a recomputation from
# find_admissible / cap_halfspace / the checker (the independent pieces avoid composes)

class Recorder:
    """A plan_fn that ignores its constraints: returns ``out`` (or ``out(k)``) and records
    the half-spaces of every call."""

    def __init__(self, out):
        self.out, self.calls = out, []

    def __call__(self, halfspaces):
        self.calls.append(list(halfspaces))
        return self.out(len(self.calls) - 1) if callable(self.out) else self.out


def same_halfspaces(got, want, atol=1e-12):
    assert [h.pose for h in got] == [h.pose for h in want]
    for g, w in zip(got, want):
        np.testing.assert_allclose(g.normal, w.normal, rtol=0, atol=atol)
        np.testing.assert_allclose(g.offset, w.offset, rtol=0, atol=atol)


def same_report(got, want):
    assert got.components == want.components
    for name in ("in_collision", "contained", "penetration", "contact_points", "checked"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))


def search(checker, tips, nominal, poses, mode, *, pivot_z=R, cone_deg=10.0, steps=8, refine=4,
           **kw):
    """find_admissible as avoid documents its call: avoid's pivots and nominal, the pose's mode."""
    return find_admissible(checker, tips, nominal, poses=poses, nominal=nominal,
                           pivots=tips + pivot_z * nominal, pivot_z=pivot_z, cone_deg=cone_deg,
                           steps=steps, refine=refine, mode=mode, **kw)


WALL_TIP = np.array([[9.5, 0.0, 0.0]])   # the holder touches the wall upright


def test_a_pose_that_keeps_colliding_gets_an_escape_then_a_cap_then_caps_halved_each_round(wall_checker):
    plan = Recorder(up(1))                       # never follows its constraints
    res = avoid(plan, wall_checker, up(1), tips=WALL_TIP)           # the documented defaults
    esc = search(wall_checker, WALL_TIP, up(1), [0], "escape")
    cap = search(wall_checker, WALL_TIP, up(1), [0], "cap")
    a_star = cap.axes[0]
    np.testing.assert_array_equal(a_star, esc.axes[0])
    assert len(plan.calls) == 7                  # max_iter = 6 tightening rounds by default
    assert plan.calls[0] == []
    same_halfspaces(plan.calls[1], esc.halfspaces)
    same_halfspaces(plan.calls[2], cap.halfspaces)
    # round k >= 2 halves the last cap's radius k - 1 times, a* staying on the rim
    beta = np.arccos(cap.halfspaces[0].offset)
    betas = [beta]
    for k, calls in enumerate(plan.calls[3:], start=2):
        beta = beta * 0.5 ** (k - 1)
        betas.append(beta)
        centre, offset = cap_halfspace(a_star, up(1), beta)
        same_halfspaces(calls, [AxisHalfSpace(pose=0, normal=centre[0], offset=float(offset[0]))])
        (hs,) = calls
        np.testing.assert_allclose(hs.normal @ a_star, hs.offset, rtol=0, atol=1e-12)
    assert np.all(np.diff(betas) < 0) and betas[-1] > 0           # narrowing, never to nothing


def test_the_rounds_exhausted_result_holds_the_last_plan_constraints_and_checks(wall_checker):
    plan = Recorder(up(1))
    res = avoid(plan, wall_checker, up(1), tips=WALL_TIP, max_iter=3)
    assert res.status == "infeasible"
    assert res.reasons == ["still 1 colliding poses after 3 tightening rounds: [0]"]
    assert res.iterations == len(plan.calls) == 4
    same_halfspaces(res.halfspaces, plan.calls[-1])   # the constraints of the last optimisation
    assert res.unreachable == []
    np.testing.assert_array_equal(res.axes, up(1))
    np.testing.assert_array_equal(res.tips, WALL_TIP)
    final = wall_checker.check(WALL_TIP, up(1), contacts=False)
    same_report(res.report, final)
    assert res.history == [{"iteration": k, "colliding_poses": [0], "counts": final.counts()}
                           for k in range(4)]


def test_the_rounds_exhausted_reason_names_the_first_ten_still_colliding_poses(wall_checker):
    tips = np.c_[np.full(12, 9.5), np.linspace(-11, 11, 12), np.zeros(12)]
    res = avoid(Recorder(up(12)), wall_checker, up(12), tips=tips, max_iter=1)
    assert res.reasons == [f"still 12 colliding poses after 1 tightening rounds: {list(range(10))}"]


def test_an_unreachable_pose_is_not_still_colliding_and_its_reason_follows(slot_checker):
    # pose 0 in the slot (unreachable), pose 1 beside the right wall (an ignored escape)
    tips = np.array([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0]])
    res = avoid(Recorder(up(2)), slot_checker, up(2), tips=tips, cone_deg=10.0, steps=4, max_iter=2)
    (u,) = search(slot_checker, tips, up(2), [0, 1], "escape", steps=4).unreachable
    assert res.status == "infeasible"
    assert res.reasons == ["still 1 colliding poses after 2 tightening rounds: [1]", u.reason]
    assert res.unreachable == [u]
    assert [h.pose for h in res.halfspaces] == [1]
    assert [e["colliding_poses"] for e in res.history] == [[0, 1]] * 3


def test_a_clean_exit_reports_every_round_and_counts_the_plan_fn_calls(wall_checker):
    x = np.linspace(0.0, 10.0, 21)
    tips = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
    inner = project_plan(up(len(x)))
    plans = []

    def plan(halfspaces):
        plans.append((list(halfspaces), inner(halfspaces)))
        return plans[-1][1]

    res = avoid(plan, wall_checker, up(len(x)), tips=tips, cone_deg=10.0, steps=8)
    assert res.status == "ok" and res.reasons == [] and res.unreachable == []
    assert res.iterations == len(plans) >= 2
    same_halfspaces(res.halfspaces, plans[-1][0])
    np.testing.assert_array_equal(res.axes, plans[-1][1])
    assert len(res.history) == len(plans)
    for k, (entry, (_, axes)) in enumerate(zip(res.history, plans)):
        rep = wall_checker.check(tips + R * up(len(x)) - R * axes, axes, contacts=False)
        assert entry == {"iteration": k, "colliding_poses": rep.colliding_poses.tolist(),
                         "counts": rep.counts()}
    assert res.history[-1]["colliding_poses"] == [] and res.history[0]["colliding_poses"]
    same_report(res.report, wall_checker.check(res.tips, res.axes, contacts=False))


def test_nothing_left_to_tighten_ends_after_the_round_that_found_it(slot_checker):
    tips = np.array([[0.0, 0.0, 0.0]])
    plan = Recorder(up(1))
    res = avoid(plan, slot_checker, up(1), tips=tips, cone_deg=10.0, steps=4)
    assert res.status == "infeasible"
    assert res.iterations == len(plan.calls) == 1 and res.halfspaces == []
    (u,) = search(slot_checker, tips, up(1), [0], "escape", steps=4).unreachable
    assert res.unreachable == [u] and res.reasons == [u.reason]
    final = slot_checker.check(tips, up(1), contacts=False)
    assert res.history == [{"iteration": 0, "colliding_poses": [0], "counts": final.counts()}]
    same_report(res.report, final)


def test_tips_from_plan_fn_are_checked_as_given_and_the_search_keeps_avoids_pivots(wall_checker):
    # a plan that keeps the tip (not the ball centre) and leans 2 deg toward the wall;
    # the search turns the tool about avoid's pivots, around avoid's nominal axes
    lean = np.radians(2.0)
    axes = np.array([[np.sin(lean), 0.0, np.cos(lean)]])
    plan = Recorder((WALL_TIP.tolist(), axes.tolist()))
    res = avoid(plan, wall_checker, up(1), tips=WALL_TIP, max_iter=1)
    assert res.tips.dtype == np.float64 and res.axes.dtype == np.float64
    np.testing.assert_array_equal(res.tips, WALL_TIP)
    same_report(res.report, wall_checker.check(WALL_TIP, axes, contacts=False))
    want = search(wall_checker, WALL_TIP, up(1), [0], "escape")
    same_halfspaces(plan.calls[1], want.halfspaces)
    moved = find_admissible(wall_checker, WALL_TIP, axes, poses=[0], cone_deg=10.0, steps=8)
    assert abs(moved.halfspaces[0].offset - want.halfspaces[0].offset) > 1e-6   # it matters


def test_axes_of_any_length_are_planned_as_unit_axes_with_tips_by_the_pivot_rule(wall_checker):
    res = avoid(Recorder(2.0 * up(1)), wall_checker, up(1), tips=WALL_TIP, max_iter=0)
    np.testing.assert_allclose(np.linalg.norm(res.axes, axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.tips, WALL_TIP + R * up(1) - R * res.axes, rtol=0, atol=1e-12)
    same_report(res.report, wall_checker.check(WALL_TIP, up(1), contacts=False))


@pytest.mark.parametrize("kw", [{"pivot_z": 0.0}, {"cone_deg": 12.0, "steps": 6}, {"refine": 2},
                                {"feed_dirs": np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2)}],
                         ids=["pivot_z", "cone-steps", "refine", "feed_dirs"])
def test_the_search_arguments_reach_the_search(wall_checker, kw):
    plan = Recorder(up(1))
    res = avoid(plan, wall_checker, up(1), tips=WALL_TIP, max_iter=1, **kw)
    want = search(wall_checker, WALL_TIP, up(1), [0], "escape", **kw)
    same_halfspaces(plan.calls[1], want.halfspaces)
    default = search(wall_checker, WALL_TIP, up(1), [0], "escape")
    assert abs(default.halfspaces[0].offset - want.halfspaces[0].offset) > 1e-6  # it matters
    pz = kw.get("pivot_z", R)
    np.testing.assert_allclose(res.tips, WALL_TIP + pz * up(1) - pz * res.axes, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def post_checker():
    # the wall of wall_checker and a post 0.5 mm from the shank on the other side: every
    # tilt within 10 deg hits the wall (holder) or the post (shank)
    floor = box((-60, -60, -10), (60, 60, 0))
    wall = box((20, -60, 0), (30, 60, 40))
    post = box((5.2, -5, 14), (6.0, 5, 26))
    return CollisionChecker(floor, ball_tool(), fixtures=(wall, post), clearance=1.0, gouge_tol=0.02)


def test_components_limit_both_the_check_and_the_search(post_checker):
    every = avoid(project_plan(up(1)), post_checker, up(1), tips=WALL_TIP, max_iter=2)
    assert every.status == "infeasible" and [u.pose for u in every.unreachable] == [0]
    res = avoid(project_plan(up(1)), post_checker, up(1), tips=WALL_TIP, max_iter=2,
                components=("holder",))
    assert res.status == "ok", res.reasons
    assert res.report.checked.tolist() == [c == "holder" for c in post_checker.components]
    assert not post_checker.check(res.tips, res.axes, components=("holder",)).in_collision.any()
    assert post_checker.check(res.tips, res.axes).counts()["shank"] == 1      # not checked


@pytest.mark.parametrize("case, field", [
    ({"tips": np.zeros((2, 3))}, "tips"),
    ({"tips": None}, "pivots"),
    ({"pivots": np.zeros((2, 3))}, "pivots"),
    ({"nominal_axes": np.array([0.0, 0.0, 1.0])}, "nominal_axes"),
    ({"plan": up(2)}, "plan_fn axes"),
    ({"plan": np.array([0.0, 0.0, 1.0])}, "plan_fn axes"),
    ({"max_iter": -1}, "max_iter"),
    ({"max_iter": 1.5}, "max_iter"),
], ids=["tips-length", "neither", "pivots-length", "nominal-shape", "plan-length", "plan-shape",
        "max_iter-negative", "max_iter-fraction"])
def test_bad_input_is_refused_naming_its_field(wall_checker, case, field):
    from orient_opt.errors import InputError
    kw = {"tips": WALL_TIP, "nominal_axes": up(1), "plan": up(1)}
    kw.update(case)
    plan, nominal = kw.pop("plan"), kw.pop("nominal_axes")
    with pytest.raises(InputError) as err:
        avoid(Recorder(plan), wall_checker, nominal, **kw)
    assert field in str(err.value)
    if case.get("tips", 0) is None:
        assert "tips" in str(err.value)


def test_max_iter_zero_plans_once_and_tightens_nothing(wall_checker):
    plan = Recorder(up(1))
    res = avoid(plan, wall_checker, up(1), tips=WALL_TIP, max_iter=0)
    assert res.iterations == len(plan.calls) == 1 and res.halfspaces == []
    assert res.reasons == ["still 1 colliding poses after 0 tightening rounds: [0]"]


def test_a_poses_grid_is_searched_once_across_the_rounds(wall_checker):
    searched = []

    class Watching:
        def __getattr__(self, name):
            return getattr(wall_checker, name)

        def check(self, tips, axes, *a, first_hit=False, **k):
            if first_hit:               # a search's check; the grid's first candidate is a0
                searched.append(bool(np.any(np.all(np.asarray(axes) == up(1)[0], axis=1))))
            return wall_checker.check(tips, axes, *a, first_hit=first_hit, **k)

    res = avoid(Recorder(up(1)), Watching(), up(1), tips=WALL_TIP, max_iter=4)
    assert res.iterations == 5
    assert sum(searched) == 1 and len(searched) > 1


def test_integer_tips_and_axes_from_plan_fn_give_float_results(wall_checker):
    res = avoid(Recorder(([[9, 0, 0]], [[0, 0, 1]])), wall_checker, up(1), tips=[[9.0, 0.0, 0.0]])
    assert res.status == "ok" and res.tips.dtype == np.float64 and res.axes.dtype == np.float64
    np.testing.assert_array_equal(res.tips, [[9.0, 0.0, 0.0]])
