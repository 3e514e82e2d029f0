"""Machine families: inverse/forward round trips, DESIGN.md §5 formulas, Jacobian, presets, bad input."""

import numpy as np
import pytest

from orient_opt.errors import (MachineError, NonFiniteError, OrientOptError, ShapeError,
                               ToolAxisError, UnknownPresetError)
from orient_opt.kinematics import (FAMILIES, TableTableAC, list_presets, load_machine,
                                   wrap_angle)

PRESETS = list_presets()
SENSES = [(1, 1), (1, -1), (-1, 1), (-1, -1)]


def random_poses(n, seed=0):
    rng = np.random.default_rng(seed)
    tip = rng.uniform(-60, 60, (n, 3))
    ax = rng.normal(size=(n, 3))
    ax /= np.linalg.norm(ax, axis=1)[:, None]
    return tip, ax


def test_bundled_presets_include_every_family():
    fams = {load_machine(n).family for n in PRESETS}
    assert {"table-table-ac", "table-table-bc", "head-head-ac", "head-head-bc",
            "head-table-bc"} <= fams
    assert "xyzac-trt-production" in PRESETS


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("sense", SENSES)
def test_forward_inverse_round_trip_both_branches(name, sense):
    m = load_machine(name, rotary_sense=sense, tool_length=37.5)
    tip, ax = random_poses(300, seed=hash((name, sense)) % 1000)
    sols = m.inverse(tip, ax)
    assert sols.shape == (300, 2, 5)
    for b in range(2):
        t2, a2 = m.forward(sols[:, b])
        np.testing.assert_allclose(t2, tip, atol=1e-9, rtol=0)
        np.testing.assert_allclose(a2, ax, atol=1e-9, rtol=0)


@pytest.mark.parametrize("fam", sorted(FAMILIES))
def test_family_with_random_offsets_round_trips(fam):
    cls = FAMILIES[fam]
    m = cls(name="t", axis_names=("X", "Y", "Z", cls.tilt_letter, "C"),
            position_min=-np.ones(5) * 1e3, position_max=np.ones(5) * 1e3,
            velocity=np.ones(5), acceleration=np.ones(5), offsets=(3.0, -7.0, 11.0),
            tool_length=5.0, rotary_sense=(-1, 1))
    tip, ax = random_poses(200, seed=3)
    sols = m.inverse(tip, ax)
    for b in range(2):
        t2, a2 = m.forward(sols[:, b])
        np.testing.assert_allclose(t2, tip, atol=1e-9)
        np.testing.assert_allclose(a2, ax, atol=1e-12)


def test_branches_are_mirror_solutions():
    m = load_machine("xyzac-trt")
    _, ax = random_poses(100, seed=1)
    sols = m.inverse(np.zeros((100, 3)), ax)
    np.testing.assert_allclose(sols[:, 1, 3], -sols[:, 0, 3])
    np.testing.assert_allclose(wrap_angle(sols[:, 1, 4] - sols[:, 0, 4] - np.pi), 0, atol=1e-12)
    assert np.all(sols[:, 0, 3] >= 0)


def test_xyzac_trt_matches_design_expanded_formulas():
    # the tool (length l) hangs from the spindle gauge point and never turns: Pz + l
    m = load_machine("xyzac-trt", offsets_mm=(0.0, 23.0, -14.0), tool_length=6.0)
    Dy, Dz, tl = 23.0, -14.0, 6.0
    rng = np.random.default_rng(5)
    Q = rng.uniform(-80, 80, (200, 3))
    A = rng.uniform(-np.pi, np.pi, 200)
    C = rng.uniform(-np.pi, np.pi, 200)
    P = m.joints_from_rotary(Q, np.stack([A, C], 1))[:, :3]
    cA, sA, cC, sC = np.cos(A), np.sin(A), np.cos(C), np.sin(C)
    Qx, Qy, Qz = Q.T
    Px = cC * Qx - sC * Qy
    Py = sC * cA * Qx + cC * cA * Qy - sA * Qz - cA * Dy + sA * Dz + Dy
    Pz = sC * sA * Qx + cC * sA * Qy + cA * Qz - sA * Dy - cA * Dz + Dz + tl
    np.testing.assert_allclose(P, np.stack([Px, Py, Pz], 1), atol=1e-10)
    K = m.axis_from_rotary(np.stack([A, C], 1))
    np.testing.assert_allclose(K, np.stack([sC * sA, cC * sA, cA], 1), atol=1e-14)


def test_xyzac_trt_inverse_angles_match_design():
    m = load_machine("xyzac-trt")
    _, K = random_poses(100, seed=7)
    sols = m.inverse(np.zeros((100, 3)), K)
    np.testing.assert_allclose(sols[:, 0, 3], np.arccos(K[:, 2]))
    np.testing.assert_allclose(sols[:, 0, 4], np.arctan2(K[:, 0], K[:, 1]), atol=1e-12)


def test_negative_sense_negates_joint_angles():
    m = load_machine("xyzac-trt")
    mn = load_machine("xyzac-trt", rotary_sense=(-1, -1))
    tip, ax = random_poses(50, seed=9)
    a, b = m.inverse(tip, ax), mn.inverse(tip, ax)
    np.testing.assert_allclose(b[:, :, 3], -a[:, :, 3])
    np.testing.assert_allclose(wrap_angle(b[:, :, 4] + a[:, :, 4]), 0, atol=1e-12)
    np.testing.assert_allclose(b[:, :, :3], a[:, :, :3], atol=1e-10)


@pytest.mark.parametrize("name", PRESETS)
def test_axis_equals_spindle_direction_of_rigid_transform(name):
    # Independent of the closed form for K: a point 1 mm up the spindle maps to tip + K.
    m = load_machine(name, tool_length=10.0)
    rng = np.random.default_rng(2)
    q = np.concatenate([rng.uniform(-50, 50, (40, 3)), rng.uniform(-3, 3, (40, 2))], 1)
    tip, K = m.forward(q)
    if m.kind == "table-table":      # spindle fixed along machine +Z
        up = m.forward(q + [0, 0, 1.0, 0, 0])[0]
    else:                            # one tool-length unit shorter tool: tip 1 mm up the axis
        up = load_machine(name, tool_length=9.0).forward(q)[0]
    np.testing.assert_allclose(up - tip, K, atol=1e-10)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("sense", [(1, 1), (-1, -1), (1, -1)])
def test_axis_jacobian_matches_finite_differences(name, sense):
    m = load_machine(name, rotary_sense=sense)
    r = np.random.default_rng(4).uniform(-3, 3, (30, 2))
    J = m.axis_jacobian(r)
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (m.axis_from_rotary(r + e) - m.axis_from_rotary(r - e)) / (2 * h)
        np.testing.assert_allclose(J[:, :, j], fd, atol=1e-8)


def test_axis_derivatives_order_selects_how_many_derivatives():
    # their values: test_kinematics_oracles (finite differences of the kinematic chain)
    m = load_machine("xyzbc-hh")
    r = np.random.default_rng(6).uniform(-3, 3, (30, 2))
    assert [len(m.axis_derivatives(r, order=k)) for k in (0, 1, 2)] == [1, 2, 3]
    assert [a.shape for a in m.axis_derivatives(r, order=2)] == [(30, 3), (30, 3, 2), (30, 3, 2, 2)]
    with pytest.raises(ValueError, match="order"):
        m.axis_derivatives(r, order=3)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("sense", [(1, 1), (-1, -1), (1, -1)])
def test_axis_hessian_matches_finite_differences_of_the_jacobian(name, sense):
    m = load_machine(name, rotary_sense=sense)
    r = np.random.default_rng(5).uniform(-3, 3, (30, 2))
    H = m.axis_hessian(r)
    np.testing.assert_allclose(H, np.swapaxes(H, 2, 3), atol=0)          # symmetric
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (m.axis_jacobian(r + e) - m.axis_jacobian(r - e)) / (2 * h)
        np.testing.assert_allclose(H[:, :, :, j], fd, atol=1e-8)


def test_jacobian_gram_matrix_is_diag_1_sin2_tilt():
    m = load_machine("xyzac-trt")
    r = np.random.default_rng(8).uniform(-3, 3, (20, 2))
    J = m.axis_jacobian(r)
    G = np.einsum("nki,nkj->nij", J, J)
    np.testing.assert_allclose(G[:, 0, 0], 1, atol=1e-12)
    np.testing.assert_allclose(G[:, 1, 1], np.sin(r[:, 0]) ** 2, atol=1e-12)
    np.testing.assert_allclose(G[:, 0, 1], 0, atol=1e-12)


def test_joints_from_rotary_then_forward_returns_tip():
    m = load_machine("xyzbc-ht", tool_length=20)
    tip, _ = random_poses(30, seed=11)
    r = np.random.default_rng(1).uniform(-2, 2, (30, 2))
    q = m.joints_from_rotary(tip, r)
    t2, a2 = m.forward(q)
    np.testing.assert_allclose(t2, tip, atol=1e-10)
    np.testing.assert_allclose(a2, m.axis_from_rotary(r), atol=1e-14)


def test_head_head_tool_length_enters_linear_axes():
    m0 = load_machine("xyzac-hh", tool_length=0.0)
    m1 = load_machine("xyzac-hh", tool_length=50.0)
    tip = np.zeros((1, 3))
    ax = np.array([[0.0, np.sin(0.3), np.cos(0.3)]])
    d = m1.inverse(tip, ax)[0, 0, :3] - m0.inverse(tip, ax)[0, 0, :3]
    np.testing.assert_allclose(d, 50.0 * ax[0], atol=1e-12)


def test_presets_load_sim_values_in_internal_units():
    m = load_machine("xyzac-trt")
    assert isinstance(m, TableTableAC)
    assert m.axis_names == ("X", "Y", "Z", "A", "C")
    np.testing.assert_allclose(m.position_min_deg, [-200, -100, -120, -100, -36000])
    np.testing.assert_allclose(m.position_max_deg, [200, 100, 120, 50, 36000])
    np.testing.assert_allclose(m.velocity, [20, 20, 20, np.radians(30), np.radians(30)])
    np.testing.assert_allclose(m.acceleration[3:], np.radians(300))
    np.testing.assert_allclose(m.offsets, [0, 20, 10])
    assert m.continuous.tolist() == [False, True]


def test_overrides_change_the_preset():
    m = load_machine("xyzac-trt", rotary_min_deg=(-90, -36000), rotary_sense=(1, -1))
    assert m.position_min_deg[3] == pytest.approx(-90)
    assert m.rotary_sense.tolist() == [1, -1]


# ---- bad input ------------------------------------------------------------------------
def test_unknown_preset_lists_known_ones():
    with pytest.raises(UnknownPresetError) as e:
        load_machine("xyzac-nope")
    assert "xyzac-trt" in str(e.value) and "xyzac-nope" in str(e.value)


def test_unknown_override_key_is_a_machine_error():
    with pytest.raises(MachineError, match="rotary_mni_deg"):
        load_machine("xyzac-trt", rotary_mni_deg=(0, 0))


def test_offsets_of_wrong_shape_rejected():
    with pytest.raises(MachineError, match="offsets"):
        load_machine("xyzac-trt", offsets_mm=(1.0, 2.0))


def test_min_greater_than_max_rejected_and_names_axis():
    with pytest.raises(MachineError, match="A"):
        load_machine("xyzac-trt", rotary_min_deg=(60, -36000))


def test_bad_sense_rejected():
    with pytest.raises(MachineError, match="rotary_sense"):
        load_machine("xyzac-trt", rotary_sense=(1, 0.5))


def test_non_positive_velocity_rejected():
    with pytest.raises(MachineError, match="velocity"):
        load_machine("xyzac-trt", rotary_velocity_deg_s=(0, 30))


def test_nearly_unit_axis_is_normalised():
    m = load_machine("xyzac-trt")
    ax = np.array([[0.0, 0.0, 1.0 + 5e-7]])
    sols = m.inverse(np.zeros((1, 3)), ax)
    assert np.isfinite(sols).all()


def test_non_unit_axis_raises_tool_axis_error():
    m = load_machine("xyzac-trt")
    with pytest.raises(ToolAxisError, match="row 1"):
        m.inverse(np.zeros((2, 3)), [[0, 0, 1], [0, 0, 1.01]])
    with pytest.raises(ToolAxisError):
        m.inverse(np.zeros((1, 3)), [[0, 0, 0]])


def test_nan_inputs_raise_non_finite():
    m = load_machine("xyzac-trt")
    with pytest.raises(NonFiniteError):
        m.inverse([[np.nan, 0, 0]], [[0, 0, 1]])
    with pytest.raises(NonFiniteError):
        m.forward([[0, 0, 0, np.nan, 0]])


def test_shape_errors():
    m = load_machine("xyzac-trt")
    with pytest.raises(ShapeError):
        m.forward(np.zeros((3, 4)))
    with pytest.raises(ShapeError):
        m.inverse(np.zeros((3, 3)), np.tile([0, 0, 1.0], (2, 1)))
    with pytest.raises(OrientOptError):
        m.axis_from_rotary(np.zeros((3, 3)))


# ---- property-based round trip --------------------------------------------------------
from hypothesis import given, settings, strategies as st  # noqa: E402

_f = st.floats(-100, 100, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(fam=st.sampled_from(sorted(FAMILIES)), sense=st.sampled_from(SENSES),
       off=st.tuples(_f, _f, _f), tl=st.floats(0, 200), tip=st.tuples(_f, _f, _f),
       tilt=st.floats(0, np.pi), phi=st.floats(-np.pi, np.pi))
def test_round_trip_property(fam, sense, off, tl, tip, tilt, phi):
    cls = FAMILIES[fam]
    m = cls(name="h", axis_names=("X", "Y", "Z", cls.tilt_letter, "C"),
            position_min=-np.ones(5) * 1e4, position_max=np.ones(5) * 1e4,
            velocity=np.ones(5), acceleration=np.ones(5), offsets=off, tool_length=tl,
            rotary_sense=sense)
    ax = np.array([[np.sin(tilt) * np.cos(phi), np.sin(tilt) * np.sin(phi), np.cos(tilt)]])
    sols = m.inverse(np.array([tip]), ax)
    for b in range(2):
        t2, a2 = m.forward(sols[:, b])
        np.testing.assert_allclose(t2[0], tip, atol=1e-9)
        np.testing.assert_allclose(a2, ax, atol=1e-12)


def test_xyzbc_trt_forward_matches_linuxcnc_expanded_formula():
    # LinuxCNC xyzbc-trt-kins forward (x-offset dx, z-offset dz + tool offset), written out;
    # its world position under G43 is the tip raised by the tool offset
    m = load_machine("xyzbc-trt", offsets_mm=(17.0, 0.0, -9.0), tool_length=4.0)
    dx, dz = 17.0, -9.0 + 4.0
    rng = np.random.default_rng(12)
    P = rng.uniform(-90, 90, (100, 3))
    B, C = rng.uniform(-np.pi, np.pi, (2, 100))
    tip, _ = m.forward(np.column_stack([P, B, C]))
    cB, sB, cC, sC = np.cos(B), np.sin(B), np.cos(C), np.sin(C)
    x = cC * cB * (P[:, 0] - dx) + sC * P[:, 1] - cC * sB * (P[:, 2] - dz) + cC * dx
    y = -sC * cB * (P[:, 0] - dx) + cC * P[:, 1] + sC * sB * (P[:, 2] - dz) - sC * dx
    z = sB * (P[:, 0] - dx) + cB * (P[:, 2] - dz) + dz
    np.testing.assert_allclose(tip, np.column_stack([x, y, z - 4.0]), atol=1e-10)


def test_xyzac_trt_forward_matches_linuxcnc_expanded_formula():
    m = load_machine("xyzac-trt", offsets_mm=(0.0, 20.0, 10.0), tool_length=7.0)
    dy, dz = 20.0, 17.0
    rng = np.random.default_rng(13)
    P = rng.uniform(-90, 90, (100, 3))
    A, C = rng.uniform(-np.pi, np.pi, (2, 100))
    tip, _ = m.forward(np.column_stack([P, A, C]))
    cA, sA, cC, sC = np.cos(A), np.sin(A), np.cos(C), np.sin(C)
    x = cC * P[:, 0] + sC * cA * (P[:, 1] - dy) + sC * sA * (P[:, 2] - dz) + sC * dy
    y = -sC * P[:, 0] + cC * cA * (P[:, 1] - dy) + cC * sA * (P[:, 2] - dz) + cC * dy
    z = -sA * (P[:, 1] - dy) + cA * (P[:, 2] - dz) + dz
    np.testing.assert_allclose(tip, np.column_stack([x, y, z - 7.0]), atol=1e-10)


@pytest.mark.parametrize("name", PRESETS)
def test_the_machine_description_states_the_presets_values_in_its_units(name):
    # plan.json's machine: the preset table's own numbers (mm, degrees), JSON-ready
    import json

    from orient_opt.kinematics.presets import preset_data
    raw = preset_data(name)
    m = load_machine(name)
    d = json.loads(json.dumps(m.to_dict()))
    assert (d["name"], d["family"], d["description"]) == (raw["name"], raw["family"], raw["description"])
    assert d["kind"] == m.kind and d["axis_names"] == list(raw["axis_names"])
    for key, lin, rot in (("position_min", "linear_min_mm", "rotary_min_deg"),
                          ("position_max", "linear_max_mm", "rotary_max_deg"),
                          ("velocity", "linear_velocity_mm_s", "rotary_velocity_deg_s"),
                          ("acceleration", "linear_acceleration_mm_s2", "rotary_acceleration_deg_s2"),
                          ("jerk", "linear_jerk_mm_s3", "rotary_jerk_deg_s3")):
        if lin in raw:
            np.testing.assert_allclose(d[key], raw[lin] + raw[rot], rtol=1e-12, err_msg=key)
        else:
            assert d[key] is None, key
    assert d["rotary_sense"] == list(raw.get("rotary_sense", [1, 1]))
    assert all(type(s) is int for s in d["rotary_sense"])          # written as 1 / -1
    if "continuous" in raw:
        assert d["continuous"] == list(raw["continuous"])
    np.testing.assert_allclose(d["offsets_mm"], raw.get("offsets_mm", [0.0, 0.0, 0.0]), rtol=1e-12)
    assert d["tool_length_mm"] == raw.get("tool_length_mm", 0.0)
    assert d["servo_period_s"] == raw.get("servo_period_s", 0.001)
    assert "deg" in d["units"] and "mm" in d["units"]


def test_with_replaces_the_named_fields_and_keeps_the_rest():
    m = load_machine("xyzac-trt-production")
    n = m.with_(tool_length=45.0, name="shorter")
    assert type(n) is type(m) and (n.tool_length, n.name) == (45.0, "shorter")
    assert m.tool_length == 0.0 and m.name == "xyzac-trt-production"
    for f in ("position_min", "position_max", "velocity", "acceleration", "jerk", "offsets"):
        np.testing.assert_array_equal(getattr(n, f), getattr(m, f), err_msg=f)


# ---- best_tilt, within_limits and select_branch against independent references ----------
@pytest.mark.parametrize("sense", [(1, 1), (-1, 1), (1, -1), (-1, -1)])
@pytest.mark.parametrize("name", ["xyzac-trt", "xyzbc-trt", "xyzac-hh", "xyzbc-ht"])
def test_best_tilt_maximises_the_forward_axis_along_the_request(name, sense):
    m = load_machine(name, rotary_sense=sense)
    rng = np.random.default_rng(7)
    k = rng.normal(size=(6, 3))
    k[:, 2] = np.abs(k[:, 2]) + 0.3
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    p = rng.uniform(-3.0, 3.0, 6)
    t_best = m.best_tilt(k, p)
    grid = np.linspace(-np.pi, np.pi, 7201)
    for i in range(len(k)):
        q = np.zeros((len(grid) + 1, 5))
        q[:, 3] = np.r_[t_best[i], grid]
        q[:, 4] = p[i]
        axes = m.forward(q)[1]
        dots = axes @ k[i]
        assert dots[0] >= dots[1:].max() - 1e-9, (name, sense, i)


def test_within_limits_includes_the_limits_themselves():
    m = load_machine("xyzac-trt")
    lo, hi = m.position_min, m.position_max
    assert m.within_limits(np.vstack([lo, hi]), tol=0.0).tolist() == [True, True]


def test_within_limits_excludes_a_joint_just_past_either_limit():
    m = load_machine("xyzac-trt")
    lo, hi = m.position_min, m.position_max
    for j in range(5):
        below, above = lo.copy(), hi.copy()
        below[j] -= 1e-6
        above[j] += 1e-6
        assert m.within_limits(np.vstack([below, above])).tolist() == [False, False], j


def test_within_limits_widens_by_its_tolerance_on_both_sides():
    m = load_machine("xyzac-trt")
    lo, hi = m.position_min, m.position_max
    mid = (lo + hi) / 2
    out_lo, out_hi = mid.copy(), mid.copy()
    out_lo[0], out_hi[0] = lo[0] - 0.4, hi[0] + 0.4
    assert m.within_limits(np.vstack([out_lo, out_hi]), tol=0.5).tolist() == [True, True]
    assert m.within_limits(np.vstack([lo, hi]), tol=-0.5).tolist() == [False, False]
    # the default tolerance is round-off sized, far below a micrometre
    assert m.within_limits(np.vstack([hi + 5e-10, hi + 1e-7])).tolist() == [True, False]


def _near_pole_pass(n=40):
    """Tips along X, axes passing 2.5 deg from the pole (inside a 3 deg cone, outside 2)."""
    s = np.linspace(-1, 1, n)
    tilt = np.radians(np.hypot(2.5, 10 * s))
    az = np.arctan2(10 * s, 2.5)
    axis = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], axis=1)
    tip = np.stack([10 * s, np.zeros(n), np.zeros(n)], axis=1)
    return tip, axis


def test_machine_select_branch_is_the_module_function_with_its_defaults():
    from orient_opt.kinematics import select_branch
    m = load_machine("xyzac-trt")
    tip, axis = _near_pole_pass()
    a, b = m.select_branch(tip, axis), select_branch(m, tip, axis)
    np.testing.assert_array_equal(a.joints, b.joints)
    wide = select_branch(m, tip, axis, singular_cone_deg=3.0)
    assert not np.array_equal(wide.joints, a.joints)     # the default cone matters here


def test_machine_select_branch_passes_cone_previous_breaks_and_options_on():
    from orient_opt.kinematics import select_branch
    m = load_machine("xyzac-trt")
    tip, axis = _near_pole_pass()
    prev = np.array([0.0, 0.0, 0.0, 0.0, 2 * np.pi + 0.3])
    brk = np.zeros(len(tip), bool)
    brk[20] = True                        # inside the cone: the blend does not cross it
    for kw in (dict(singular_cone_deg=3.0, previous=prev, breaks=brk),
               dict(singular_cone_deg=3.0, singular_mode="hold")):
        a, b = m.select_branch(tip, axis, **kw), select_branch(m, tip, axis, **kw)
        np.testing.assert_array_equal(a.joints, b.joints)
        for drop in kw:                   # each argument changes the answer on this pass
            other = select_branch(m, tip, axis, **{k: v for k, v in kw.items() if k != drop})
            assert not np.array_equal(other.joints, a.joints), drop


@pytest.mark.parametrize("bad", [[("joint_mode", "M429")], {"joint_mode": 429}, {1: "M429"}, "M429"])
def test_a_controller_table_of_other_than_words_is_refused(bad):
    m = load_machine("xyzac-trt")
    with pytest.raises(MachineError, match="controller must be a table of program words"):
        m.with_(controller=bad)
