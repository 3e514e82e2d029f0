"""Tests of orient_opt.feed.schedule (time-optimal look-ahead feed scheduling)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from orient_opt.errors import InputError, MachineError, ShapeError
from orient_opt.feed import schedule
from orient_opt.feed.schedule import _minplus_forward

VEL = np.array([20.0, 20.0, 20.0, np.radians(30), np.radians(30)])   # LinuxCNC xyzac-trt sim
ACC = np.array([300.0, 300.0, 300.0, np.radians(300), np.radians(300)])


def sim_machine(vel=VEL, acc=ACC):
    return SimpleNamespace(velocity=np.asarray(vel, float), acceleration=np.asarray(acc, float))


def trapezoid_time(d, v, a):
    d = abs(d)
    return d / v + v / a if d >= v * v / a else 2.0 * np.sqrt(d / a)


def random_path(rng, n=120):
    """Random joint walk with mixed block sizes, some pure-rotary blocks and a duplicate pose."""
    steps = rng.normal(size=(n - 1, 5)) * np.array([2.0, 2.0, 1.0, 0.05, 0.1])
    steps *= rng.uniform(0.05, 3.0, size=(n - 1, 1))
    steps[::17, :3] = 0.0          # pure rotary blocks (tip still)
    steps[n // 3] = 0.0            # a duplicate pose
    q = np.vstack([np.zeros(5), np.cumsum(steps, axis=0)])
    tip = q[:, :3].copy()          # tip moves with the linear axes (A = C = 0 stand-in)
    return q, tip


# --- analytic cases -------------------------------------------------------------------
@pytest.mark.parametrize("axis,dist", [(0, 100.0), (0, 0.5), (2, -30.0), (3, 1.2), (4, 0.05)])
def test_single_axis_line_matches_analytic_trapezoid(axis, dist):
    q = np.zeros((2, 5))
    q[1, axis] = dist
    tip = q[:, :3].copy()
    sc = schedule(sim_machine(), q, tip, 1e9)
    assert sc.cycle_time_s == pytest.approx(trapezoid_time(dist, VEL[axis], ACC[axis]), rel=1e-12)


def test_straight_line_split_into_collinear_blocks_keeps_trapezoid_time():
    q = np.zeros((51, 5))
    q[:, 1] = np.linspace(0.0, 80.0, 51) ** 1.3 / 80.0 ** 0.3   # uneven collinear blocks
    sc = schedule(sim_machine(), q, q[:, :3], 1e9)
    assert sc.cycle_time_s == pytest.approx(trapezoid_time(80.0, VEL[1], ACC[1]), rel=1e-9)


def test_programmed_feed_limits_a_single_axis_line():
    q = np.zeros((2, 5))
    q[1, 0] = 60.0
    sc = schedule(sim_machine(), q, q[:, :3], 600.0)            # 10 mm/s < 20 mm/s axis limit
    assert sc.cycle_time_s == pytest.approx(trapezoid_time(60.0, 10.0, ACC[0]), rel=1e-12)


def test_rotary_only_block_is_limited_by_rotary_axis_not_feed():
    q = np.zeros((2, 5))
    q[1, 4] = np.pi
    tip = np.zeros((2, 3))                                        # tip does not move
    sc = schedule(sim_machine(), q, tip, 100.0)
    assert sc.cycle_time_s == pytest.approx(trapezoid_time(np.pi, VEL[4], ACC[4]), rel=1e-12)


def test_inverse_time_is_reciprocal_block_time_in_minutes():
    rng = np.random.default_rng(1)
    q, tip = random_path(rng, 30)
    sc = schedule(sim_machine(), q, tip, 800.0)
    live = sc.block_times > 0
    np.testing.assert_allclose(sc.inverse_time[live], 60.0 / sc.block_times[live], rtol=1e-12)
    assert np.all(np.isinf(sc.inverse_time[~live]))
    assert sc.cycle_time_s == pytest.approx(sc.block_times.sum(), rel=1e-12)
    np.testing.assert_allclose(np.diff(sc.times), sc.block_times, rtol=1e-12, atol=1e-15)


def test_duplicate_pose_gets_zero_block_time():
    q = np.zeros((3, 5))
    q[1, 0] = q[2, 0] = 10.0
    sc = schedule(sim_machine(), q, q[:, :3], 1e9)
    assert sc.block_times[1] == 0.0
    assert sc.cycle_time_s == pytest.approx(trapezoid_time(10.0, VEL[0], ACC[0]), rel=1e-12)


def test_stops_force_zero_speed():
    q = np.zeros((5, 5))
    q[:, 0] = np.linspace(0.0, 40.0, 5)
    sc = schedule(sim_machine(), q, q[:, :3], 1e9, stops=[False, False, True, False, False])
    assert sc.path_speed[2] == 0.0
    assert sc.cycle_time_s == pytest.approx(2 * trapezoid_time(20.0, VEL[0], ACC[0]), rel=1e-12)


def test_right_angle_corner_is_slower_than_straight_line():
    corner = np.zeros((3, 5))
    corner[1, 0] = 20.0
    corner[2, :2] = 20.0
    straight = np.zeros((3, 5))
    straight[1, 0], straight[2, 0] = 20.0, 40.0
    m = sim_machine()
    sc_c = schedule(m, corner, corner[:, :3], 1e9)
    sc_s = schedule(m, straight, straight[:, :3], 1e9)
    # at the corner the X velocity drops to 0 (and Y starts) within one servo period
    vx_in = 20.0 / sc_c.block_length[0] * sc_c.path_speed[1]
    vy_out = 20.0 / sc_c.block_length[1] * sc_c.path_speed[1]
    assert vx_in == pytest.approx(ACC[0] * 1e-3, rel=1e-9)
    assert vy_out == pytest.approx(ACC[1] * 1e-3, rel=1e-9)
    assert sc_c.cycle_time_s > sc_s.cycle_time_s


# --- the schedule never exceeds a limit (finite differences of the output) ----------------
def _fd_check(sc, q, tip, feed_mm_min, dt):
    t, traj = sc.sample(dt)
    vel_fd = np.diff(traj, axis=0) / dt
    assert np.all(np.abs(vel_fd) <= VEL * (1 + 1e-6) + 1e-9), "velocity limit exceeded"
    # second differences whose stencil stays inside one block: a weighted mean of q''
    acc_fd = np.diff(traj, 2, axis=0) / dt**2
    pose_t = sc.times[np.concatenate(([True], sc.block_times > 0))]
    k0 = np.searchsorted(pose_t, t[:-2], side="right")
    k2 = np.searchsorted(pose_t, t[2:], side="left")
    inside = k0 == k2
    assert inside.sum() > 0.8 * len(inside)
    assert np.all(np.abs(acc_fd[inside]) <= ACC * (1 + 1e-6) + 1e-6), "acceleration limit exceeded"
    # tip feed: tip interpolated with the same block fraction as the joints
    _, sp, _ = sc.evaluate(t)
    k = np.clip(np.searchsorted(sc.s, sp, side="right") - 1, 0, len(q) - 2)
    L = np.where(sc.block_length[k] > 0, sc.block_length[k], 1.0)
    frac = np.clip((sp - sc.s[k]) / L, 0, 1)[:, None]
    tip_t = tip[k] + frac * (tip[k + 1] - tip[k])
    tip_speed = np.linalg.norm(np.diff(tip_t, axis=0), axis=1) / dt
    assert np.all(tip_speed <= feed_mm_min / 60.0 * (1 + 1e-6) + 1e-9), "programmed feed exceeded"


def _junction_check(sc, q):
    """Velocity jump of every joint at every corner <= a_j * min(T, Lbar / v)."""
    live = np.flatnonzero(sc.block_length > 1e-12)
    L = sc.block_length[live]
    qp = np.diff(q, axis=0)[live] / L[:, None]
    v = sc.path_speed[live[1:]]
    jump = np.abs(np.diff(qp, axis=0)) * v[:, None]
    with np.errstate(divide="ignore"):
        tau = np.minimum(sc.servo_period_s, 0.5 * (L[:-1] + L[1:]) / v)
    assert np.all(jump <= ACC * tau[:, None] * (1 + 1e-6) + 1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_path_never_exceeds_axis_limits_or_feed(seed):
    rng = np.random.default_rng(seed)
    q, tip = random_path(rng)
    feed = 900.0
    sc = schedule(sim_machine(), q, tip, feed)
    _fd_check(sc, q, tip, feed, dt=2e-4)
    _junction_check(sc, q)


def test_dense_smooth_curve_never_exceeds_axis_limits():
    th = np.linspace(0, 2 * np.pi, 2001)
    q = np.column_stack([25 * np.cos(th), 25 * np.sin(th), 2 * th, 0.4 * np.sin(th), th])
    sc = schedule(sim_machine(), q, q[:, :3], 1500.0)
    _fd_check(sc, q, q[:, :3], 1500.0, dt=2e-4)
    _junction_check(sc, q)


def test_achieved_block_feed_never_exceeds_programmed_feed():
    rng = np.random.default_rng(5)
    q, tip = random_path(rng, 200)
    feed = np.full(199, 700.0)
    feed[50:80] = 300.0
    sc = schedule(sim_machine(), q, tip, feed)
    assert np.all(sc.block_feed_mm_min <= feed * (1 + 1e-9))
    assert sc.block_feed_mm_min.max() > 0.5 * 700.0


def test_vectorised_minplus_pass_matches_loop():
    rng = np.random.default_rng(3)
    b = rng.uniform(0, 100, 500)
    b[rng.integers(0, 500, 50)] = np.inf
    b[0] = 0.0
    c = rng.uniform(0, 10, 499)
    w = np.empty(500)
    w[0] = b[0]
    for k in range(499):
        w[k + 1] = min(b[k + 1], w[k] + c[k])
    np.testing.assert_allclose(_minplus_forward(b, c), w, rtol=1e-12, atol=1e-9)


# --- toppra agreement ---------------------------------------------------------------------
def _toppra_time(q, vel, acc, ss):
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    ta.setup_logging("WARNING")
    path = ta.SplineInterpolator(ss, q)
    cons = [constraint.JointVelocityConstraint(np.column_stack((-vel, vel))),
            constraint.JointAccelerationConstraint(np.column_stack((-acc, acc)))]
    inst = algo.TOPPRA(cons, path, gridpoints=np.linspace(ss[0], ss[-1], max(len(q), 501)),
                       parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0, 0).duration


def test_single_straight_block_agrees_with_toppra():
    q = np.zeros((2, 5))
    q[1] = [60.0, -20.0, 5.0, 0.6, 1.5]
    t_ours = schedule(sim_machine(), q, q[:, :3], 1e9).cycle_time_s
    t_toppra = _toppra_time(q, VEL, ACC, np.array([0.0, 1.0]))
    assert t_ours == pytest.approx(t_toppra, rel=0.01)


def test_dense_smooth_curve_agrees_with_toppra_when_curvature_limits():
    # fast linear axes, so the curvature (junction) term and the rotary limits both act
    vel = np.array([200.0, 200.0, 200.0, 2.0, 2.0])
    acc = np.array([300.0, 300.0, 300.0, 20.0, 20.0])
    th = np.linspace(0, 2 * np.pi, 2001)
    q = np.column_stack([10 * np.cos(th) + 3 * th, 10 * np.sin(th), np.zeros_like(th),
                         0.5 * np.sin(th), 0.3 * th])
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(q[:, :3], axis=0), axis=1))))
    # servo period longer than a block: the junction rule is the discrete |q''| v² <= a
    sc = schedule(sim_machine(vel, acc), q, q[:, :3], 1e9, servo_period_s=1.0)
    t_toppra = _toppra_time(q, vel, acc, s / s[-1])
    assert sc.cycle_time_s == pytest.approx(t_toppra, rel=0.05)
    # the junction bound is active somewhere (otherwise this would test nothing new)
    assert np.any(sc.junction_speed[1:-1] < sc.block_vmax[:-1] * 0.999)


def test_dense_smooth_curve_agrees_with_toppra_when_velocity_limits():
    th = np.linspace(0, np.pi, 1001)
    q = np.column_stack([30 * np.cos(th), 30 * np.sin(th), np.zeros_like(th), 0.5 * np.sin(th), th])
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(q[:, :3], axis=0), axis=1))))
    t_ours = schedule(sim_machine(), q, q[:, :3], 1e9).cycle_time_s
    assert t_ours == pytest.approx(_toppra_time(q, VEL, ACC, s / s[-1]), rel=0.02)


# --- input validation ---------------------------------------------------------------------
def test_wrong_joint_shape_raises_shape_error():
    with pytest.raises(ShapeError, match="joints"):
        schedule(sim_machine(), np.zeros((4, 4)), np.zeros((4, 3)), 100.0)


def test_tip_length_mismatch_raises_shape_error():
    with pytest.raises(ShapeError, match="tip"):
        schedule(sim_machine(), np.zeros((4, 5)), np.zeros((3, 3)), 100.0)


def test_non_positive_feed_raises_input_error():
    with pytest.raises(InputError, match="feed_mm_min"):
        schedule(sim_machine(), np.zeros((4, 5)), np.zeros((4, 3)), 0.0)


def test_machine_without_positive_limits_raises_machine_error():
    with pytest.raises(MachineError, match="acceleration"):
        schedule(sim_machine(acc=np.zeros(5)), np.zeros((4, 5)), np.zeros((4, 3)), 100.0)


def test_jerk_limited_profiles_are_reported_unsupported():
    with pytest.raises(NotImplementedError, match="jerk"):
        schedule(sim_machine(), np.zeros((4, 5)), np.zeros((4, 3)), 100.0, jerk=True)


def test_preset_machine_schedules_when_kinematics_available():
    from orient_opt import kinematics as kin
    m = kin.load_machine("xyzac-trt")
    q = np.zeros((2, 5))
    q[1, 0] = 50.0
    sc = schedule(m, q, q[:, :3], 1e9)
    assert sc.cycle_time_s == pytest.approx(trapezoid_time(50.0, m.velocity[0], m.acceleration[0]),
                                            rel=1e-12)


def test_evaluate_passes_through_every_pose_at_its_time():
    rng = np.random.default_rng(7)
    q, tip = random_path(rng, 50)
    sc = schedule(sim_machine(), q, tip, 900.0)
    qt, st, _ = sc.evaluate(sc.times)
    np.testing.assert_allclose(qt, q, atol=1e-9)
    np.testing.assert_allclose(st, sc.s, atol=1e-9)


def test_tip_speed_of_real_kinematics_respects_feed():
    from orient_opt import kinematics as kin
    m = kin.load_machine("xyzac-trt")
    th = np.linspace(0, np.pi, 400)
    q = np.column_stack([30 * np.cos(th), 30 * np.sin(th), 5 * th, np.radians(-20) * np.sin(th), 0.8 * th])
    tip = m.forward(q)[0]                       # workpiece (C-table) tip positions
    feed = 240.0
    sc = schedule(m, q, tip, feed)
    t, traj = sc.sample(2e-3)
    tip_t = m.forward(traj)[0]
    speed = np.linalg.norm(np.diff(tip_t, axis=0), axis=1) / 2e-3
    # the feed bounds the chord speed; the FK tip path bows off the chord (nonlinear error)
    assert speed.max() <= feed / 60.0 * 1.01
    assert speed.max() >= feed / 60.0 * 0.9
    assert limit_violations_free(m, q, sc)


def limit_violations_free(m, q, sc):
    from orient_opt.metrics import limit_violations
    return limit_violations(m, q, sc)[0] == 0


# --- LinuxCNC 2.9 TP model (orient_opt.feed.lcnc) ------------------------------------------
from orient_opt.feed.lcnc import TPSettings, corner_error, tp_time  # noqa: E402
from orient_opt.kinematics import load_machine  # noqa: E402

_TP = TPSettings(velocity=[20, 20, 20, 30, 30], acceleration=[300, 300, 300, 300, 300])


def _chain(n, L, dc=0.01):
    """n collinear blocks of length L along X, each turning C by dc degrees (rotary motion)."""
    c = np.zeros((n + 1, 5))
    c[:, 0] = np.arange(n + 1) * L
    c[:, 4] = np.arange(n + 1) * dc
    return c


def test_tp_single_block_is_a_trapezoid_at_half_the_acceleration():
    c = _chain(1, 10.0)
    t = tp_time(c, [15.0], settings=_TP)
    a = 0.5 * 300
    assert t.total_s == pytest.approx(10.0 / 15.0 + 15.0 / a, rel=1e-9)
    assert t.accel[0] == pytest.approx(a) and t.peak[0] == pytest.approx(15.0)


def test_tp_chain_of_short_rotary_blocks_runs_at_the_triangle_speed():
    # every block rises from rest and falls to rest, overlapping its neighbours by half:
    # the path speed is sqrt(a' L) whatever the feed (16.7 mm/s asked, 8.7 mm/s run)
    n, L = 60, 0.5
    t = tp_time(_chain(n, L), np.full(n, 1000 / 60), settings=_TP)
    half = np.sqrt(L / 150.0)
    assert t.total_s == pytest.approx((n + 1) * half, rel=1e-9)
    np.testing.assert_allclose(t.overlap, half, rtol=1e-9)


def test_tp_chain_of_long_blocks_blends_at_the_feed():
    n, L, v = 20, 5.0, 1000 / 60
    t = tp_time(_chain(n, L), np.full(n, v), settings=_TP)
    assert t.total_s == pytest.approx(n * L / v + v / 150.0, rel=1e-9)     # one ramp up, one down


def test_tp_corner_speed_obeys_the_blend_tolerance_and_the_corner_error_equals_it():
    c = np.zeros((3, 5))
    c[1, 0], c[2, :2] = 10.0, (10.0, 10.0)
    c[1:, 4] = (1.0, 2.0)
    tol = 0.005
    t = tp_time(c, [15.0, 15.0], settings=_TP, tolerance=tol)
    a1 = t.accel[0]
    v_tol = 2 * np.sqrt(a1 * tol / np.cos(np.pi / 4))
    assert t.blend_speed[0, 0] == pytest.approx(v_tol)
    tips = c[:, :3]
    assert corner_error(t, c, tips)[0] == pytest.approx(tol, rel=2e-3)
    loose = tp_time(c, [15.0, 15.0], settings=_TP, tolerance=1.0)
    assert loose.total_s < t.total_s and corner_error(loose, c, tips)[0] > tol


def test_tp_exact_stop_keeps_the_full_acceleration_and_does_not_blend():
    c = _chain(2, 10.0)
    t = tp_time(c, [15.0, 15.0], settings=_TP, exact_stop=[True, False])
    assert t.overlap[0] == 0 and t.accel[0] == pytest.approx(300.0) and t.accel[1] == pytest.approx(150.0)
    assert t.total_s == pytest.approx((10 / 15 + 15 / 300) + (10 / 15 + 15 / 150), rel=1e-9)


def test_tp_exact_stop_blended_into_from_its_predecessor_runs_at_half_acceleration():
    c = _chain(3, 10.0)
    t = tp_time(c, np.full(3, 15.0), settings=_TP, exact_stop=[False, True, False])
    assert t.overlap[0] > 0 and t.overlap[1] == 0
    assert t.accel.tolist() == pytest.approx([150.0, 150.0, 150.0])


def test_tp_zero_length_blocks_are_dropped():
    c = _chain(3, 2.0)
    c2 = np.insert(c, 2, c[2], axis=0)                  # a duplicate point: a zero-length block
    a = tp_time(c, np.full(3, 10.0), settings=_TP)
    b = tp_time(c2, np.full(4, 10.0), settings=_TP)
    assert b.total_s == pytest.approx(a.total_s) and b.block_times[2] == 0.0


def test_tp_block_speed_bound_is_the_slowest_axis():
    c = np.zeros((2, 5))
    c[1, 0], c[1, 4] = 1.0, 90.0                        # 1 mm of X while C turns 90 deg
    t = tp_time(c, [np.inf], settings=_TP)
    assert t.target[0] == pytest.approx(1.0 / (90.0 / 30.0))


@pytest.mark.parametrize("kw,exc,match", [
    (dict(coords=np.zeros((1, 5)), v_request=[]), ShapeError, "coords"),
    (dict(coords=np.zeros((3, 5)), v_request=[1.0]), ShapeError, "v_request"),
    (dict(coords=np.zeros((3, 5)), v_request=[1.0, -1.0]), InputError, "v_request"),
    (dict(coords=np.zeros((3, 5)), v_request=[1.0, 1.0], tolerance=-1.0), InputError, "tolerance"),
])
def test_tp_bad_input_names_the_argument(kw, exc, match):
    with pytest.raises(exc, match=match):
        tp_time(settings=_TP, **kw)


def test_tp_settings_from_the_machine_are_in_degrees():
    s = TPSettings.from_machine(load_machine("xyzac-trt"))
    np.testing.assert_allclose(s.velocity, [20, 20, 20, 30, 30])
    np.testing.assert_allclose(s.acceleration, [300, 300, 300, 300, 300])
    with pytest.raises(InputError, match="velocity"):
        TPSettings(velocity=[1, 1, 1, 1], acceleration=[1] * 5)


# --- the tolerance budget (orient_opt.feed.budget, the job's [tolerance] table) ----------
from orient_opt.errors import JobError  # noqa: E402
from orient_opt.feed.budget import DEFAULT_SHARES, ToleranceBudget  # noqa: E402

_JOB = {"job": {"name": "b"}, "surface": {"generator": "saddle"}, "tool": {"type": "ball", "diameter": 6.0}}


def _job(**tables):
    from orient_opt.job import parse_job
    return parse_job({**_JOB, **tables})


def test_budget_split_gives_each_stage_its_share_and_refuses_an_overdraft():
    b = ToleranceBudget.split(0.01, (0.4, 0.2, 0.4))
    assert (b.chord, b.nonlinear, b.blend) == pytest.approx((0.004, 0.002, 0.004))
    with pytest.raises(InputError, match="exceeds the contour tolerance"):
        ToleranceBudget(contour=0.01, chord=0.006, nonlinear=0.003, blend=0.004)
    with pytest.raises(InputError, match="sum to at most 1"):
        ToleranceBudget.split(0.01, (0.5, 0.5, 0.5))
    with pytest.raises(InputError, match="blend"):
        ToleranceBudget(contour=0.01, chord=0.004, nonlinear=0.002, blend=0.0)


def test_job_without_tolerances_takes_the_default_budget_and_hands_the_blend_share_to_the_post():
    job = _job()
    b = job.budget
    assert job.spec.toolpath.chord_tol == pytest.approx(DEFAULT_SHARES[0] * b.contour)
    assert job.spec.feed.nonlinear_tol == pytest.approx(DEFAULT_SHARES[1] * b.contour)
    assert job.program_options()["blend_tol"] == pytest.approx(b.blend) == pytest.approx(0.004)
    assert b.chord + b.nonlinear + b.blend <= b.contour + 1e-12


def test_job_contour_tolerance_sets_the_shares():
    job = _job(tolerance={"contour_mm": 0.02, "shares": [0.5, 0.25, 0.25]})
    assert (job.spec.toolpath.chord_tol, job.spec.feed.nonlinear_tol, job.budget.blend) == \
        pytest.approx((0.01, 0.005, 0.005))


def test_explicit_tolerances_must_fit_an_explicit_contour():
    with pytest.raises(JobError, match=r"toolpath\.chord_tol 0\.01 .* exceeds tolerance\.contour_mm 0\.01"):
        _job(toolpath={"chord_tol": 0.01}, tolerance={"contour_mm": 0.01})


def test_explicit_tolerances_without_a_contour_widen_it_and_keep_the_default_blend():
    job = _job(toolpath={"chord_tol": 0.01}, feed={"nonlinear_tol": 0.005})
    b = job.budget
    assert b.blend == pytest.approx(0.004) and b.contour == pytest.approx(0.019)


# --- behaviours that pin the schedule's edges (found by mutation testing) -------------
_FIELDS_N = ("times", "s", "path_speed", "junction_speed")
_FIELDS_N1 = ("block_times", "block_feed_mm_min", "inverse_time", "block_length", "block_vmax",
              "block_accel", "block_peak_speed")


def test_a_single_pose_is_an_empty_schedule_at_rest():
    q = np.array([[1.0, 2.0, 3.0, 0.1, 0.2]])
    sc = schedule(sim_machine(), q, q[:, :3], 600.0, servo_period_s=0.002)
    for name in _FIELDS_N:
        assert isinstance(getattr(sc, name), np.ndarray) and getattr(sc, name).shape == (1,), name
    for name in _FIELDS_N1:
        assert isinstance(getattr(sc, name), np.ndarray) and getattr(sc, name).shape == (0,), name
    assert sc.times[0] == 0.0 and sc.s[0] == 0.0 and sc.path_speed[0] == 0.0
    assert sc.junction_speed[0] == np.inf
    assert sc.cycle_time_s == 0.0 and isinstance(sc.cycle_time_s, float)
    assert sc.servo_period_s == 0.002
    np.testing.assert_array_equal(sc.joints, q)
    t, joints = sc.sample(0.001)
    np.testing.assert_array_equal(joints, q)


def test_a_path_of_only_duplicate_poses_takes_no_time_and_every_block_is_dropped():
    q = np.tile([[5.0, 0.0, 1.0, 0.2, 0.0]], (4, 1))
    sc = schedule(sim_machine(), q, q[:, :3], 600.0, servo_period_s=0.003)
    for name in _FIELDS_N:
        assert isinstance(getattr(sc, name), np.ndarray) and getattr(sc, name).shape == (4,), name
    for name in _FIELDS_N1:
        assert isinstance(getattr(sc, name), np.ndarray) and getattr(sc, name).shape == (3,), name
    np.testing.assert_array_equal(sc.times, 0.0)
    np.testing.assert_array_equal(sc.s, 0.0)
    np.testing.assert_array_equal(sc.path_speed, 0.0)
    np.testing.assert_array_equal(sc.junction_speed, np.inf)
    np.testing.assert_array_equal(sc.block_times, 0.0)
    np.testing.assert_array_equal(sc.block_feed_mm_min, 0.0)
    np.testing.assert_array_equal(sc.inverse_time, np.inf)
    np.testing.assert_array_equal(sc.block_length, 0.0)
    np.testing.assert_array_equal(sc.block_vmax, 0.0)
    np.testing.assert_array_equal(sc.block_accel, 0.0)
    np.testing.assert_array_equal(sc.block_peak_speed, 0.0)
    assert sc.cycle_time_s == 0.0 and sc.servo_period_s == 0.003
    np.testing.assert_array_equal(sc.joints, q)


def test_a_duplicate_pose_inside_a_path_reports_a_dropped_block():
    q = np.zeros((4, 5))
    q[1:, 0] = [10.0, 10.0, 25.0]
    sc = schedule(sim_machine(), q, q[:, :3], 600.0)
    assert sc.block_vmax[1] == np.inf and sc.block_accel[1] == np.inf
    assert sc.block_peak_speed[1] == 0.0 and sc.block_feed_mm_min[1] == 0.0
    assert sc.inverse_time[1] == np.inf and sc.block_length[1] == 0.0
    assert sc.junction_speed.dtype == float and sc.junction_speed[0] == np.inf
    assert sc.junction_speed[-1] == np.inf
    assert sc.path_speed[1] == sc.path_speed[2]       # the two poses are one vertex


def test_achieved_feed_is_chord_over_block_time_for_short_and_long_blocks():
    q = np.zeros((4, 5))
    q[1:, 0] = [0.5, 40.0, 40.2]                      # blocks well under and over 1 s
    sc = schedule(sim_machine(), q, q[:, :3], 900.0)
    chord = np.abs(np.diff(q[:, 0]))
    assert np.any(sc.block_times < 1.0) and np.any(sc.block_times > 1.0)
    np.testing.assert_allclose(sc.block_feed_mm_min, chord / sc.block_times * 60.0, rtol=1e-12)


def test_rapids_at_infinite_feed_run_at_the_axis_limits():
    q = np.zeros((3, 5))
    q[1, 0] = 50.0
    q[2, 0] = 50.0
    q[2, 3] = 0.4                                     # a rapid, then a pure rotary rapid
    sc = schedule(sim_machine(), q, q[:, :3], np.inf, stops=[False, True, False])
    want = trapezoid_time(50.0, VEL[0], ACC[0]) + trapezoid_time(0.4, VEL[3], ACC[3])
    assert sc.cycle_time_s == pytest.approx(want, rel=1e-12)
    # with no finite feed the reference feed is the slowest linear axis (not a rotary one)
    f_ref = VEL[:3].min()
    t_joint = np.array([50.0 / VEL[0], 0.4 / VEL[3]])
    np.testing.assert_allclose(sc.block_length, np.hypot([50.0, 0.0], f_ref * t_joint), rtol=1e-12)


def test_block_length_combines_the_chord_and_the_slowest_joint_time_at_the_lowest_feed():
    vel = np.array([20.0, 10.0, 20.0, 0.5, 0.5])
    q = np.zeros((3, 5))
    q[1] = [4.0, 3.0, 0.0, 0.2, 0.0]
    q[2] = [4.0, 3.0, 1.0, 0.2, 0.3]
    tip = q[:, :3].copy()
    sc = schedule(sim_machine(vel=vel), q, tip, [1200.0, 300.0])
    f_ref = 300.0 / 60.0
    t_joint = np.abs(np.diff(q, axis=0)) / vel
    want = np.hypot(np.linalg.norm(np.diff(tip, axis=0), axis=1), f_ref * t_joint.max(axis=1))
    np.testing.assert_allclose(sc.block_length, want, rtol=1e-12)
    np.testing.assert_allclose(sc.s, np.concatenate(([0.0], np.cumsum(want))), rtol=1e-12)


def test_a_short_pure_rotary_block_is_a_rotary_triangle_whatever_the_feed():
    q = np.zeros((2, 5))
    q[1, 3] = 0.0025                                  # triangle: peak 0.5 rad/s < 1 rad/s
    m = sim_machine(vel=[20.0, 20.0, 20.0, 1.0, 1.0], acc=[300.0, 300.0, 300.0, 100.0, 100.0])
    sc = schedule(m, q, np.zeros((2, 3)), 600.0)
    assert sc.cycle_time_s == pytest.approx(2.0 * np.sqrt(0.0025 / 100.0), rel=1e-12)


def test_a_start_speed_is_kept_when_the_first_block_allows_it():
    q = np.zeros((3, 5))
    q[1:, 0] = [200.0, 201.0]                         # long fast block, then a slow one
    sc = schedule(sim_machine(vel=[1000.0, 1000, 1000, 1, 1], acc=[300.0, 300, 300, 3, 3]),
                  q, q[:, :3], [6000.0, 600.0], start_speed=50.0)
    assert sc.path_speed[0] == pytest.approx(50.0, rel=1e-12)
    assert sc.block_vmax[0] > 50.0 > sc.block_vmax[1]


def test_an_end_speed_is_kept_when_the_last_block_allows_it():
    q = np.zeros((3, 5))
    q[1:, 0] = [1.0, 201.0]                           # slow short block, then a long fast one
    sc = schedule(sim_machine(vel=[1000.0, 1000, 1000, 1, 1], acc=[300.0, 300, 300, 3, 3]),
                  q, q[:, :3], [600.0, 6000.0], end_speed=50.0)
    assert sc.path_speed[-1] == pytest.approx(50.0, rel=1e-12)
    assert sc.block_vmax[-1] > 50.0 > sc.block_vmax[0]


@pytest.mark.parametrize("servo_period_s", [1e-3, 1.0])   # the servo bound, the half blocks' bound
def test_junction_speed_at_each_corner_is_the_servo_or_the_half_blocks_bound(servo_period_s):
    q = np.zeros((6, 5))
    q[:, 0] = [0.0, 0.01, 0.01, 0.03, 0.03, 0.0]      # short blocks of different lengths
    q[:, 1] = [0.0, 0.0, 0.02, 0.02, 0.05, 0.05]
    sc = schedule(sim_machine(), q, q[:, :3], 600.0, servo_period_s=servo_period_s)
    L = sc.block_length
    qp = np.diff(q, axis=0) / L[:, None]
    for k in range(1, 5):
        r = np.max(np.abs(qp[k] - qp[k - 1]) / ACC)
        want = min(sc.servo_period_s / r, np.sqrt(0.5 * (L[k - 1] + L[k]) / r))
        assert sc.junction_speed[k] == pytest.approx(want, rel=1e-12), k
    assert sc.junction_speed[0] == np.inf and sc.junction_speed[-1] == np.inf


def test_the_machines_servo_period_sets_the_junction_model():
    q = np.zeros((3, 5))
    q[1, 0] = q[2, 0] = q[2, 1] = 10.0
    m = sim_machine()
    m.servo_period_s = 0.004
    sc = schedule(m, q, q[:, :3], 600.0)
    ref = schedule(sim_machine(), q, q[:, :3], 600.0, servo_period_s=0.004)
    assert sc.servo_period_s == 0.004
    assert sc.cycle_time_s == ref.cycle_time_s
    assert sc.junction_speed[1] == ref.junction_speed[1]


@pytest.mark.parametrize("L,v0,v1,vmax,alpha", [
    (1.0, 1.0, 2.0, 10.0, 3.0),       # triangle between unequal speeds
    (0.01, 0.0, 0.0, 10.0, 1.0),      # a tiny triangle from rest (peak 0.1)
    (0.02, 0.05, 0.0, 10.0, 1.0),
    (5.0, 2.0, 0.5, 2.5, 3.0),        # trapezoid
])
def test_block_profile_time_matches_a_hand_computed_profile(L, v0, v1, vmax, alpha):
    from orient_opt.feed.schedule import block_profile_time

    peak = min(np.sqrt(0.5 * (v0 * v0 + v1 * v1) + alpha * L), vmax)
    d_acc = (peak ** 2 - v0 ** 2) / (2 * alpha)
    d_dec = (peak ** 2 - v1 ** 2) / (2 * alpha)
    want = (peak - v0) / alpha + (peak - v1) / alpha + (L - d_acc - d_dec) / peak
    t, pk = block_profile_time([L], [v0], [v1], [vmax], [alpha])
    assert pk[0] == pytest.approx(peak, rel=1e-12)
    assert t[0] == pytest.approx(want, rel=1e-12)


def test_a_feed_below_one_mm_min_is_accepted():
    q = np.zeros((2, 5))
    q[1, 0] = 0.01
    sc = schedule(sim_machine(), q, q[:, :3], 0.5)
    assert sc.cycle_time_s == pytest.approx(trapezoid_time(0.01, 0.5 / 60.0, ACC[0]), rel=1e-12)


@pytest.mark.parametrize("kw,exc,match", [
    (dict(feed_mm_min=[600.0, np.nan, 600.0]), InputError, r"feed_mm_min must be > 0.*nan at block 1"),
    (dict(feed_mm_min=[0.5, 600.0, 0.0]), InputError, r"feed_mm_min.*received 0.0 at block 2"),
    (dict(feed_mm_min="fast"), InputError, "feed_mm_min must be numeric"),
    (dict(feed_mm_min=[600.0, 600.0]), ShapeError, r"feed_mm_min must be a scalar or have shape \(3,\)"),
    (dict(stops=[True, False]), ShapeError, r"stops must have shape \(4,\)"),
    (dict(start_speed=-1.0), InputError, "start_speed"),
    (dict(end_speed=-1.0), InputError, "end_speed"),
    (dict(servo_period_s=0.0), InputError, "servo_period_s"),
])
def test_bad_schedule_input_names_the_argument(kw, exc, match):
    q = np.zeros((4, 5))
    q[:, 0] = [0.0, 1.0, 2.0, 3.0]
    args = dict(feed_mm_min=600.0)
    args.update(kw)
    f = args.pop("feed_mm_min")
    with pytest.raises(exc, match=match):
        schedule(sim_machine(), q, q[:, :3], f, **args)


def test_no_poses_raise_a_shape_error_naming_the_joints():
    with pytest.raises(ShapeError, match="joints must hold at least one pose"):
        schedule(sim_machine(), np.zeros((0, 5)), np.zeros((0, 3)), 600.0)


def test_a_block_below_1e_12_of_the_longest_is_dropped_as_a_duplicate():
    q = np.zeros((3, 5))
    q[1:, 0] = [1e6, 1e6 + 1e-7]                      # 1e-7 mm after a 1e6 mm block
    sc = schedule(sim_machine(vel=[1e4, 1e4, 1e4, 1, 1]), q, q[:, :3], np.inf)
    assert sc.block_times[1] == 0.0 and sc.block_length[0] > 0.0


def test_no_poses_with_a_mismatched_tip_still_name_the_joints():
    with pytest.raises(ShapeError, match="joints must hold at least one pose"):
        schedule(sim_machine(), np.zeros((0, 5)), np.zeros((1, 3)), 600.0)
