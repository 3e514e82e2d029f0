"""Branch/wrap selection: Viterbi against a loop oracle, pole crossing, branch switch,
unwrapping, limited rotary ranges, singular cone, bad input."""

import numpy as np
import pytest

from orient_opt.errors import InputError, NonFiniteError, ShapeError, ToolAxisError
from orient_opt.kinematics import load_machine, select_branch, viterbi


def axes_from(tilt, phi):
    """Unit axes at geometric tilt/azimuth (azimuth measured from +x)."""
    return np.stack([np.sin(tilt) * np.cos(phi), np.sin(tilt) * np.sin(phi), np.cos(tilt)], 1)


def loop_viterbi(node, T, init):
    """Textbook O(m S^2) Viterbi with Python loops (independent oracle)."""
    m, S = node.shape
    a = init.copy()
    bp = np.zeros((m, S), int)
    for i in range(1, m):
        c = a[:, None] + T[i - 1]
        bp[i] = np.argmin(c, axis=0)
        a = c[bp[i], np.arange(S)] + node[i]
    path = [int(np.argmin(a))]
    for i in range(m - 1, 0, -1):
        path.append(bp[i][path[-1]])
    return np.array(path[::-1]), float(a.min())


@pytest.mark.parametrize("S,m", [(2, 1), (2, 2), (2, 37), (3, 100), (6, 257), (18, 64)])
def test_vectorised_viterbi_equals_loop_oracle(S, m):
    rng = np.random.default_rng(S * 1000 + m)
    node = rng.uniform(0, 1, (m, S))
    T = rng.uniform(0, 1, (max(m - 1, 0), S, S))
    init = rng.uniform(0, 1, S)
    path, cost = viterbi(node, lambda a, b: T[a - 1:b - 1], init)
    ref_path, ref_cost = loop_viterbi(node, T, init)
    assert cost == pytest.approx(ref_cost, rel=1e-12)
    # the path cost equals the optimum (ties may pick another optimal path)
    pc = init[path[0]] + sum(T[i - 1][path[i - 1], path[i]] + node[i, path[i]] for i in range(1, m))
    assert pc == pytest.approx(ref_cost, rel=1e-12)


def test_viterbi_across_chunks_equals_oracle():
    rng = np.random.default_rng(0)
    m, S = 70000, 2                      # longer than one chunk (65536)
    node = rng.uniform(0, 1, (m, S))
    T = rng.uniform(0, 1, (m - 1, S, S))
    init = np.zeros(S)
    path, cost = viterbi(node, lambda a, b: T[a - 1:b - 1], init)
    ref_path, ref_cost = loop_viterbi(node, T, init)
    assert cost == pytest.approx(ref_cost, rel=1e-10)
    assert np.mean(path == ref_path) > 0.999


@pytest.mark.parametrize("sense", [(1, 1), (-1, -1)])
def test_pole_crossing_keeps_c_continuous_and_bounded(sense):
    m = load_machine("xyzac-trt", rotary_sense=sense)
    n = 201
    th = np.radians(np.linspace(30, -40, n))          # through the pole in the y-z plane
    off = np.radians(0.3)                             # passes 0.3 deg beside the pole
    ax = np.stack([np.full(n, np.sin(off)), np.sin(th), np.cos(th)], 1)
    ax /= np.linalg.norm(ax, axis=1)[:, None]
    tip = np.stack([np.linspace(-10, 10, n), np.zeros(n), np.zeros(n)], 1)
    r = select_branch(m, tip, ax, singular_cone_deg=2.0)
    C = r.joints[:, 4]
    assert r.singular.sum() > 0
    assert np.degrees(np.abs(np.diff(C)).max()) < 5.0
    assert np.degrees(np.ptp(C)) < 30.0
    assert not r.jumps.any() and not r.unreachable.any()
    assert np.degrees(r.axis_deviation.max()) <= 2.0 + 1e-9
    assert np.all(r.axis_deviation[~r.singular] < 1e-9)
    # the tilt passes through zero: the branch label changes once (a continuous change)
    assert np.count_nonzero(np.diff(r.branch)) == 1


def test_exact_pole_crossing_without_cone_stays_continuous():
    m = load_machine("xyzac-trt")
    n = 101
    th = np.radians(np.linspace(20, -20, n))          # exactly through the pole at i=50
    ax = np.stack([np.zeros(n), np.sin(th), np.cos(th)], 1)
    r = select_branch(m, np.zeros((n, 3)), ax, singular_cone_deg=0.0)
    assert np.abs(np.diff(r.joints[:, 4])).max() < 1e-12
    np.testing.assert_allclose(r.joints[:, 3], np.abs(th) * np.where(r.branch == 0, 1, -1),
                               atol=1e-12)
    assert r.singular.tolist() == [i == 50 for i in range(n)]     # the exact pole only
    assert np.abs(np.diff(r.joints[:, 3])).max() < np.radians(0.5)


def test_singular_cone_blends_c_between_entry_and_exit():
    m = load_machine("xyzac-trt")
    n = 60
    tilt = np.radians(np.concatenate([np.linspace(10, 1, 20), np.full(20, 1.0), np.linspace(1, 10, 20)]))
    phi = np.concatenate([np.full(20, 0.0), np.linspace(0, np.pi / 2, 20), np.full(20, np.pi / 2)])
    ax = axes_from(tilt, phi)
    r = select_branch(m, np.stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)], 1), ax,
                      singular_cone_deg=3.0)
    inside = np.flatnonzero(r.singular)
    assert r.singular[20:40].all()
    e, x = inside[0] - 1, inside[-1] + 1
    C = r.joints[:, 4]
    # linear in arc length (tips evenly spaced) between the entry and exit values
    expect = C[e] + (np.arange(e, x + 1) - e) / (x - e) * (C[x] - C[e])
    np.testing.assert_allclose(C[e:x + 1], expect, atol=1e-12)


def test_natural_branch_leaving_a_limits_switches_once_at_best_place():
    m = load_machine("xyzac-trt")                     # A -100..+50 deg
    n = 300
    tilt = np.radians(np.interp(np.arange(n), [0, 120, 299], [40, 10, 70]))
    ax = axes_from(tilt, np.full(n, np.pi / 2))       # K in the +y half of the y-z plane
    prev = m.inverse(np.zeros((1, 3)), ax[:1])[0, 0]  # coming from branch 0 (A = +40 deg)
    r = select_branch(m, np.zeros((n, 3)), ax, previous=prev)
    sw = np.flatnonzero(np.diff(r.branch))
    assert len(sw) == 1
    assert sw[0] in (119, 120)                        # the switch straddles the lowest tilt
    assert r.branch[0] == 0 and r.branch[-1] == 1
    assert not r.unreachable.any() and not r.limit_violation.any()
    assert np.count_nonzero(r.jumps) == 1


def test_pose_with_no_solution_in_limits_is_reported_unreachable():
    m = load_machine("xyzac-trt")                     # |tilt| > 100 deg: no branch fits
    tilt = np.radians([30, 120, 30])
    r = select_branch(m, np.zeros((3, 3)), axes_from(tilt, np.zeros(3)))
    assert r.unreachable.tolist() == [False, True, False]
    assert r.limit_violation[1]


def test_linear_limits_are_respected_by_branch_choice():
    # branch 0 puts Y at -61 mm (outside -50), branch 1 at +61 mm
    m = load_machine("xyzac-trt", offsets_mm=(0, 0, 0), linear_min_mm=(-200, -50, -120))
    tip = np.array([[0.0, 0.0, 95.0]])
    ax = axes_from(np.radians([40.0]), np.array([np.pi / 2]))
    sols = m.inverse(tip, ax)
    ok = m.within_limits(sols[0])
    assert ok.sum() == 1
    r = select_branch(m, tip, ax)
    assert r.branch[0] == int(np.flatnonzero(ok)[0])
    assert not r.unreachable[0]


@pytest.mark.parametrize("sense", [(1, 1), (1, -1)])
def test_unwrapping_never_jumps_360(sense):
    m = load_machine("xyzac-trt", rotary_sense=sense)
    n = 3000
    phi = np.linspace(0, 7 * 2 * np.pi, n)            # 7 turns around the pole
    r = select_branch(m, np.zeros((n, 3)), axes_from(np.full(n, np.radians(25)), phi))
    dC = np.diff(r.joints[:, 4])
    assert np.abs(dC).max() < np.radians(2)
    assert abs(abs(r.joints[-1, 4] - r.joints[0, 4]) - 7 * 2 * np.pi) < 1e-9
    assert not r.jumps.any()


def test_unwrapping_continues_from_previous_pose():
    m = load_machine("xyzac-trt")
    ax = axes_from(np.full(5, 0.5), np.linspace(0, 0.2, 5))
    sols = m.inverse(np.zeros((1, 3)), ax[:1])[0, 0].copy()
    sols[4] += 6 * np.pi                                # previous pass ended 3 turns up
    r = select_branch(m, np.zeros((5, 3)), ax, previous=sols)
    assert abs(r.joints[0, 4] - sols[4]) < 1e-12


def test_limited_c_axis_stays_within_range_by_rewinding():
    m = load_machine("xyzac-hh")                      # C -360..+360 deg, not continuous
    n = 1500
    phi = np.linspace(0, 3 * 2 * np.pi, n)            # 3 turns: cannot be done without rewind
    r = select_branch(m, np.zeros((n, 3)), axes_from(np.full(n, np.radians(30)), phi))
    assert not r.limit_violation.any()
    assert r.jumps.sum() >= 1
    big = np.abs(np.diff(r.joints[:, 4])) > np.radians(90)
    assert big.sum() == r.jumps.sum()
    t, a = m.forward(r.joints)
    np.testing.assert_allclose(a, axes_from(np.full(n, np.radians(30)), phi), atol=1e-9)


def test_break_makes_a_jump_free():
    m = load_machine("xyzac-hh")
    n = 1500
    phi = np.linspace(0, 3 * 2 * np.pi, n)
    ax = axes_from(np.full(n, np.radians(30)), phi)
    brk = np.zeros(n, bool)
    brk[700] = True
    r = select_branch(m, np.zeros((n, 3)), ax, breaks=brk)
    assert not r.limit_violation.any()
    assert not r.jumps.any()                          # the rewind moved to the retract


@pytest.mark.parametrize("name", ["xyzbc-trt", "xyzbc-hh", "xyzbc-ht", "xyzac-trt-production"])
def test_every_family_selection_reproduces_the_request(name):
    m = load_machine(name)
    n = 400
    s = np.linspace(0, 1, n)
    ax = axes_from(np.radians(15 + 10 * np.sin(6 * s)), 4 * s)
    tip = np.stack([30 * s, 10 * np.cos(3 * s), np.zeros(n)], 1)
    r = select_branch(m, tip, ax)
    t, a = m.forward(r.joints)
    np.testing.assert_allclose(t, tip, atol=1e-9)
    np.testing.assert_allclose(a, ax, atol=1e-9)
    assert not r.jumps.any() and not r.unreachable.any()


def test_select_branch_method_equals_function():
    m = load_machine("xyzac-trt")
    ax = axes_from(np.full(10, 0.4), np.linspace(0, 1, 10))
    a = m.select_branch(np.zeros((10, 3)), ax)
    b = select_branch(m, np.zeros((10, 3)), ax)
    np.testing.assert_array_equal(a.joints, b.joints)


def test_bad_inputs():
    m = load_machine("xyzac-trt")
    ax = axes_from(np.full(3, 0.4), np.zeros(3))
    with pytest.raises(InputError, match="singular_cone_deg"):
        select_branch(m, np.zeros((3, 3)), ax, singular_cone_deg=-1)
    with pytest.raises(ShapeError, match="breaks"):
        select_branch(m, np.zeros((3, 3)), ax, breaks=[True])
    with pytest.raises(ToolAxisError):
        select_branch(m, np.zeros((3, 3)), ax * 2)
    with pytest.raises(NonFiniteError):
        select_branch(m, np.full((3, 3), np.nan), ax)
    with pytest.raises(ShapeError, match="previous"):
        select_branch(m, np.zeros((3, 3)), ax, previous=np.zeros(4))


def test_empty_pass():
    r = select_branch(load_machine("xyzac-trt"), np.zeros((0, 3)), np.zeros((0, 3)))
    assert r.joints.shape == (0, 5)


def test_singular_hold_mode_keeps_entry_value():
    m = load_machine("xyzac-trt")
    tilt = np.radians(np.concatenate([np.linspace(10, 1, 20), np.full(20, 1.0), np.linspace(1, 10, 20)]))
    phi = np.concatenate([np.full(20, 0.0), np.linspace(0, np.pi / 2, 20), np.full(20, np.pi / 2)])
    r = select_branch(m, np.zeros((60, 3)), axes_from(tilt, phi), singular_cone_deg=3.0,
                      singular_mode="hold")
    inside = np.flatnonzero(r.singular)
    np.testing.assert_allclose(r.joints[inside, 4], r.joints[inside[0] - 1, 4], atol=1e-12)
    with pytest.raises(InputError, match="singular_mode"):
        select_branch(m, np.zeros((60, 3)), axes_from(tilt, phi), singular_mode="freeze")


def test_vertical_tool_everywhere_holds_c():
    m = load_machine("xyzac-trt")
    n = 50
    tip = np.column_stack([np.linspace(-20, 20, n), np.zeros(n), np.zeros(n)])
    ax = np.tile([0.0, 0.0, 1.0], (n, 1))
    r = select_branch(m, tip, ax)
    assert r.singular.all()
    np.testing.assert_allclose(r.joints[:, 3:], 0.0, atol=1e-15)
    np.testing.assert_allclose(r.joints[:, :3], tip, atol=1e-12)
    prev = np.array([0, 0, 0, 0.2, 1.0 + 4 * np.pi])
    r2 = select_branch(m, tip, ax, previous=prev)
    np.testing.assert_allclose(r2.joints[:, 4], prev[4])
