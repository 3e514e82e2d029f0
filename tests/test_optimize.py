"""Tests of orient_opt.optimize (issue 5): the rotary smoothing optimizer.

Oracles: casadi/IPOPT on the exact nonlinear model, the closed-form A/C axis map
K = (sin C sin A, cos C sin A, cos A) of DESIGN.md §5 (recomputed here, not taken
from the machine), hand computations and invariants.
"""

from __future__ import annotations

import numpy as np
import pytest

from orient_opt import errors
from orient_opt.kinematics import load_machine
from orient_opt.optimize import (
    AxisHalfSpace,
    HalfSpaces,
    SmoothingProblem,
    SmoothingWeights,
    available_backends,
    lead_tilt_halfspaces,
    rate_limits,
    rotary_derivative,
    smooth,
)
from orient_opt.optimize.baselines import moving_average, unconstrained_banded
from orient_opt.optimize.terms import difference_operator

MACHINE = load_machine("xyzac-trt")


def axis_formula(r):
    """Independent oracle of the A/C table-table axis map (DESIGN.md §5)."""
    A, C = r[:, 0], r[:, 1]
    return np.stack([np.sin(C) * np.sin(A), np.cos(C) * np.sin(A), np.cos(A)], axis=1)


def angle_between(a, b):
    return np.arccos(np.clip(np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1)
                             / np.linalg.norm(b, axis=1), -1, 1))


def noisy_pass(n=150, seed=0, noise_deg=0.4, a_mean_deg=30.0):
    """A pass with a smooth A/C trend plus per-pose noise; nominal axes consistent."""
    rng = np.random.default_rng(seed)
    s = np.cumsum(np.r_[0.0, rng.uniform(0.6, 1.4, n - 1)])
    A = np.radians(a_mean_deg + 8 * np.sin(s / 25)) + np.radians(noise_deg) * rng.standard_normal(n)
    C = np.radians(40 * np.cos(s / 30)) + np.radians(noise_deg) * rng.standard_normal(n)
    r0 = np.stack([A, C], axis=1)
    return r0, axis_formula(r0), s


def W(**kw):
    """Weights with explicit values (independent of the library defaults)."""
    base = dict(deviation=1.0, velocity=0.0, acceleration=0.0, jerk=1.0, length_scale=2.0)
    base.update(kw)
    return SmoothingWeights(**base)


def problem(n=150, seed=0, **kw):
    r0, a0, s = noisy_pass(n, seed)
    kw.setdefault("max_deviation_deg", 1.0)
    kw.setdefault("weights", W())
    return SmoothingProblem(rotary_nominal=r0, axis_nominal=a0, s=s, machine=MACHINE, **kw)


def max_jerk(rotary, s, breaks=None):
    return float(np.max(np.abs(rotary_derivative(rotary, s, 3, breaks))))


# ----------------------------------------------------------------------------------
# agreement with the exact NLP
# ----------------------------------------------------------------------------------
def assert_qp_matches_casadi(pb, backend, min_active):
    """The QP backend's optimum equals IPOPT's on the exact model (from the nominal):
    objective within 1e-3 relative, joints within 1e-3 deg, with the cone active at
    ``min_active`` poses or more."""
    qp = smooth(pb, backend=backend)
    nlp = smooth(pb, backend="casadi", options={"warm_start": "nominal"})
    assert qp.status == "optimal", qp.reason
    assert nlp.status == "optimal", nlp.reason
    assert np.count_nonzero(nlp.deviation_deg > pb.max_deviation_deg - 1e-4) >= min_active
    rel = abs(qp.objective["total"] - nlp.objective["total"]) / nlp.objective["total"]
    assert rel < 1e-3
    assert np.degrees(np.max(np.abs(qp.joints - nlp.joints))) < 1e-3


@pytest.mark.parametrize("backend", ["banded-ipm", "osqp"])
def test_qp_and_casadi_agree_on_the_optimum_with_active_cone(backend):
    # length_scale 1 keeps the QP mild enough for OSQP's ADMM to reach full accuracy
    pb = problem(n=120, weights=W(length_scale=1.0), max_deviation_deg=0.5)
    assert_qp_matches_casadi(pb, backend, min_active=5)


def pole_pass(n=120, seed=3):
    """A pass whose nominal axes tilt through the pole (A from 6 deg down to 0 and back,
    C turning 180 deg there), with per-pose noise."""
    rng = np.random.default_rng(seed)
    s = np.cumsum(np.r_[0.0, rng.uniform(0.8, 1.2, n - 1)])
    t = (s - s[n // 2]) / 20.0
    A = np.radians(6.0) * np.abs(np.tanh(t)) + np.radians(0.2) * np.abs(rng.standard_normal(n))
    C = np.radians(30.0) + np.radians(90.0) * np.tanh(3 * t) + np.radians(0.3) * rng.standard_normal(n)
    r0 = np.stack([A, C], axis=1)
    return r0, axis_formula(r0), s


@pytest.mark.parametrize("deviation_model", ["chord", "linear"])
def test_qp_and_casadi_agree_through_the_pole(deviation_model):
    r0, a0, s = pole_pass()
    pb = SmoothingProblem(r0, a0, s, MACHINE, weights=W(velocity=1.0, length_scale=2.0),
                          max_deviation_deg=2.0, deviation_model=deviation_model)
    assert_qp_matches_casadi(pb, "banded-ipm", min_active=3)


def wavy_zigzag(passes=10, per_pass=100):
    """Zigzag passes (1 mm steps) over ``z = 5 sin(2 pi x / 100) cos(2 pi y / 100)``, nominal
    axis = surface normal on the branch chosen by the kinematics stage: the pass at
    y = 0 runs through the pole while the nominal tilt is up to 17 deg."""
    from orient_opt.kinematics import select_branch

    x = np.arange(per_pass, dtype=float)
    X = np.concatenate([x if j % 2 == 0 else x[::-1] for j in range(passes)])
    Y = np.repeat(np.arange(passes, dtype=float), per_pass)
    k = 2 * np.pi / 100
    K = np.stack([-5 * k * np.cos(k * X) * np.cos(k * Y), 5 * k * np.sin(k * X) * np.sin(k * Y),
                  np.ones_like(X)], axis=1)
    K /= np.linalg.norm(K, axis=1, keepdims=True)
    P = np.stack([X, Y, 5 * np.sin(k * X) * np.cos(k * Y)], axis=1)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    sel = select_branch(MACHINE, P + 3.0 * K, K, singular_cone_deg=2.0)
    return np.asarray(sel.joints)[:, 3:5].copy(), K, s


def test_exact_hessian_converges_in_fewer_sqp_iterations_to_as_low_an_objective():
    # Projecting each pose's indefinite near-pole block onto PSD overstates the curvature
    # along the flat C valley, and the SQP creeps; the exact blocks do not.
    r0, K, s = wavy_zigzag()
    pb = SmoothingProblem(r0, K, s, MACHINE, weights=W(velocity=10.0, jerk=10.0, length_scale=4.0),
                          max_deviation_deg=15.0)
    exact = smooth(pb, backend="banded-ipm", options={"hessian": "exact"})
    proj = smooth(pb, backend="banded-ipm", options={"hessian": "projected"})
    assert exact.status == proj.status == "optimal"
    assert exact.iterations < proj.iterations
    assert exact.objective["total"] <= proj.objective["total"] * (1 + 1e-9)


def test_cone_cut_curvature_through_the_axis_map_ends_the_sqp_superlinearly():
    # the cone is active where the path passes the pole; its boundary is strongly curved
    # in (A, C) there and, without that curvature in the model, the last steps creep
    r0, K, s = wavy_zigzag(passes=20)
    pb = SmoothingProblem(r0, K, s, MACHINE, weights=W(velocity=10.0, jerk=10.0, length_scale=4.0),
                          max_deviation_deg=15.0)
    full = smooth(pb, backend="banded-ipm")
    flat = smooth(pb, backend="banded-ipm", options={"cone_curvature_below": 0.0})
    assert full.status == flat.status == "optimal"
    assert np.count_nonzero(full.deviation_deg > 15.0 - 1e-4) > 0
    steps = [h["step"] for h in full.solver_info["history"]]
    assert steps[-1] < 0.01 * steps[-2]
    assert full.iterations < flat.iterations
    assert full.objective["total"] <= flat.objective["total"] * (1 + 1e-9)


def near_coincident_pass(seed=0):
    """A pass whose middle holds 17 poses a few hundredths of a mm apart, 2 mm from their
    neighbours, their nominal C 5 deg off the trend (as CAM programs write them): the
    smoothness curvature there is ~1e13 times the deviation's."""
    rng = np.random.default_rng(seed)
    ds = np.concatenate([np.full(15, 0.5), [2.3], rng.uniform(0.035, 0.13, 17), [1.8], np.full(15, 0.5)])
    s = np.concatenate([[0.0], np.cumsum(ds)])
    cluster = np.zeros(len(s), bool)
    cluster[16:34] = True
    A = np.radians(-71.0 + 0.5 * np.sin(s / 5.0))
    C = np.radians(-17.0 - 0.6 * s + np.where(cluster, -5.0, 0.0))
    r0 = np.stack([A, C], axis=1)
    return SmoothingProblem(r0, axis_formula(r0), s, MACHINE, weights=W(velocity=10.0, jerk=10.0, length_scale=4.0),
                            max_deviation_deg=10.0)


def test_near_coincident_poses_keep_the_sqp_steps_above_step_tol_without_the_stall_test():
    res = smooth(near_coincident_pass(), backend="banded-ipm", options={"stall_iterations": 0})
    assert res.status == "max_iter"
    steps = np.array([h["step"] for h in res.solver_info["history"]])
    assert np.all(steps[-20:] > 1e-8) and np.all(steps[-20:] < 1e-4)


def test_sqp_ends_optimal_where_its_small_steps_stop_shrinking():
    pb = near_coincident_pass()
    res = smooth(pb, backend="banded-ipm")
    long = smooth(pb, backend="banded-ipm", options={"stall_iterations": 0})
    assert res.status == "optimal" and res.iterations < 30
    assert res.solver_info["history"][-1]["stalled"] == 5
    assert np.all(res.deviation_deg <= 10.0 + 1e-6)
    # stopping there loses nothing the 80 iterations after it find
    assert abs(res.objective["total"] - long.objective["total"]) <= 1e-6 * long.objective["total"]
    assert np.degrees(np.abs(res.joints - long.joints)).max() < 1e-3


def test_a_step_jump_with_the_cut_curvature_is_rejected_and_the_qp_solved_without_it(monkeypatch):
    # a model with the cut curvature that sends the step far away (here: a corrupted
    # gradient) must not be followed: the step is rejected, the QP solved again with
    # the exact blocks alone, and the SQP still reaches their optimum
    from dataclasses import replace

    import scipy.sparse as sps

    from orient_opt.optimize import assembly

    r0, K, s = wavy_zigzag(passes=20)
    pb = SmoothingProblem(r0, K, s, MACHINE, weights=W(velocity=10.0, jerk=10.0, length_scale=4.0),
                          max_deviation_deg=15.0)
    ref = smooth(pb, backend="banded-ipm", options={"cone_curvature_below": 0.0})
    honest = assembly.QPAssembly.values

    def corrupted(self, lin, model, **kw):
        if model != assembly.EXACT_WITH_CUT:
            return honest(self, lin, model, **kw)
        # a convex QP (projected blocks) whose unconstrained minimiser is moved 0.3 rad
        qp = honest(self, lin, assembly.PROJECTED, **kw)
        P = self.P_pattern.csc(qp.Px)
        P = P + sps.triu(P, 1).T
        return replace(qp, q=qp.q - P @ np.full(qp.q.size, 0.3))

    monkeypatch.setattr(assembly.QPAssembly, "values", corrupted)
    res = smooth(pb, backend="banded-ipm")
    assert res.status == "optimal", res.reason
    assert "cone cut curvature" in [h.get("rejected") for h in res.solver_info["history"]]
    assert res.objective["total"] == pytest.approx(ref.objective["total"], rel=1e-9)


def test_osqp_is_only_given_convex_qps(monkeypatch):
    # OSQP needs P positive semidefinite: the exact (possibly indefinite) blocks are for
    # the interior-point backend only (not even after the fallback to the IPM, which
    # then continues the projected model OSQP started)
    from orient_opt.optimize import assembly

    r0, K, s = wavy_zigzag(passes=3)
    pb = SmoothingProblem(r0, K, s, MACHINE, weights=W(velocity=10.0, jerk=10.0, length_scale=4.0),
                          max_deviation_deg=15.0)
    models = []
    honest = assembly.QPAssembly.values

    def recording(self, lin, model, **kw):
        models.append(model)
        return honest(self, lin, model, **kw)

    monkeypatch.setattr(assembly.QPAssembly, "values", recording)
    res = smooth(pb, backend="osqp")
    assert res.status == "optimal", res.reason
    assert res.iterations > 2 and models
    assert set(models) == {assembly.PROJECTED}


def test_an_exact_hessian_qp_the_interior_point_method_fails_on_is_solved_with_projected_blocks(monkeypatch):
    # an engine that fails on every QP whose second-order blocks were not projected onto
    # PSD (as the factorisation does when P + A^T W A is indefinite): the SQP must still
    # reach the optimum, each such QP solved again with the projected blocks
    import orient_opt.optimize.ipm as ipm
    from orient_opt.optimize.assembly import PROJECTED, QPAssembly

    r0, K, s = wavy_zigzag()
    pb = SmoothingProblem(r0, K, s, MACHINE, weights=W(velocity=10.0, jerk=10.0, length_scale=4.0),
                          max_deviation_deg=15.0)
    projected = []
    values, solve = QPAssembly.values, ipm.BandedQP.solve

    def recording_values(self, lin, model, **kw):
        out = values(self, lin, model, **kw)
        if model == PROJECTED:
            projected.append(out.Px)
        return out

    def fails_unless_projected(self, Px, q, Ax, l, u, **kw):
        if not any(p.shape == Px.shape and np.array_equal(p, Px) for p in projected[-2:]):
            return ipm.IPMResult("numerical_error", np.zeros(self.nv), 1, np.inf, np.inf, np.inf,
                                 np.zeros(self.m))
        return solve(self, Px, q, Ax, l, u, **kw)

    monkeypatch.setattr(QPAssembly, "values", recording_values)
    monkeypatch.setattr(ipm.BandedQP, "solve", fails_unless_projected)
    res = smooth(pb, backend="banded-ipm")
    monkeypatch.undo()
    ref = smooth(pb, backend="banded-ipm", options={"hessian": "projected"})
    assert res.status == "optimal", res.reason
    assert res.solver_info["convexified_qps"] >= 1
    assert res.objective["total"] == pytest.approx(ref.objective["total"], rel=1e-6)


def test_closed_form_psd_projection_matches_the_eigen_decomposition():
    from orient_opt.optimize.curvature import psd_project_2x2

    rng = np.random.default_rng(0)
    M = rng.standard_normal((500, 2, 2))
    M = M + np.swapaxes(M, 1, 2)
    M[:5] = np.diag([1.0, 2.0])                      # PSD: unchanged
    M[5:10] = -np.eye(2)                             # NSD: zero
    w, V = np.linalg.eigh(M)
    ref = (V * np.maximum(w, 0.0)[:, None, :]) @ np.swapaxes(V, 1, 2)
    np.testing.assert_allclose(psd_project_2x2(M), ref, atol=1e-13)


def test_coarse_poses_keep_segment_ends_and_halfspace_poses():
    from orient_opt.optimize.coarse import coarse_poses

    r0, a0, s = noisy_pass(100)
    breaks = np.zeros(100, bool)
    breaks[37] = True
    hs = [AxisHalfSpace(pose=53, normal=a0[53], offset=0.5)]
    pb = SmoothingProblem(r0, a0, s, MACHINE, breaks=breaks, halfspaces=hs)
    idx = coarse_poses(pb, 8)
    assert {0, 36, 37, 53, 99} <= set(idx.tolist())
    assert set(range(0, 37, 8)) <= set(idx.tolist())
    assert set(range(37, 100, 8)) <= set(idx.tolist())


def test_coarse_problem_sums_the_rate_limits_of_the_steps_it_merges():
    from orient_opt.optimize.coarse import coarse_problem

    r0, a0, s = noisy_pass(30)
    rate = np.random.default_rng(1).uniform(0.01, 0.02, (29, 2))
    rate[5, 1] = np.inf
    pb = SmoothingProblem(r0, a0, s, MACHINE, rate_max=rate)
    idx = np.array([0, 4, 9, 29])
    sub = coarse_problem(pb, idx)
    np.testing.assert_allclose(sub.rate_max[0], rate[0:4].sum(axis=0))
    assert sub.rate_max[1, 0] == pytest.approx(rate[4:9, 0].sum()) and np.isinf(sub.rate_max[1, 1])
    np.testing.assert_array_equal(sub.s, s[idx])


def test_pull_into_cone_moves_only_poses_outside_it_and_brings_them_inside():
    from orient_opt.optimize.start import pull_into_cone

    r0, a0, s = noisy_pass(80, seed=6)
    pb = SmoothingProblem(r0, a0, s, MACHINE, max_deviation_deg=2.0)
    rng = np.random.default_rng(6)
    r = r0 + np.radians(rng.uniform(-4.0, 4.0, r0.shape))
    out = pull_into_cone(pb, r, 0.995)
    before = np.degrees(angle_between(axis_formula(r), a0))
    after = np.degrees(angle_between(axis_formula(out), a0))
    inside = before <= 0.995 * 2.0
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(out[inside], r[inside])
    assert np.all(after <= 2.0 + 1e-9)


def test_coarse_start_reaches_the_same_optimum_on_a_convex_pass():
    # far from the pole, small cone: a unique optimum whatever the start
    r0, a0, s = noisy_pass(2400, seed=7, a_mean_deg=35.0)
    pb = SmoothingProblem(r0, a0, s, MACHINE, weights=W(velocity=1.0), max_deviation_deg=0.5)
    plain = smooth(pb, backend="banded-ipm", options={"coarse": {"factor": 0}})
    coarse = smooth(pb, backend="banded-ipm", options={"coarse": {"factor": 8, "min_poses": 2000}})
    assert coarse.solver_info["coarse_start"]["status"] == "optimal"
    assert plain.status == coarse.status == "optimal"
    assert np.degrees(np.max(np.abs(plain.joints - coarse.joints))) < 1e-4


def test_coarse_level_much_coarser_than_the_length_scale_is_skipped():
    # 8x subsampling of 1 mm steps: 8 mm coarse steps, 16 length scales of 0.5 mm
    r0, a0, s = noisy_pass(2400, seed=7, a_mean_deg=35.0)
    pb = SmoothingProblem(r0, a0, s, MACHINE, weights=W(velocity=1.0, length_scale=0.5),
                          max_deviation_deg=0.5)
    res = smooth(pb, backend="banded-ipm", options={"coarse": {"factor": 8, "min_poses": 2000}})
    info = res.solver_info["coarse_start"]
    assert res.status == "optimal", res.reason
    assert info["status"] == "skipped"
    assert info["median_step_mm"] > 8 * 0.5


def test_linear_deviation_term_is_the_nominal_jacobian_quadratic():
    # oracle: J0 of the closed-form axis map K = (sin C sin A, cos C sin A, cos A)
    r0, a0, s = noisy_pass(60, seed=4)
    pb = SmoothingProblem(r0, a0, s, MACHINE, weights=W(jerk=0.0), max_deviation_deg=5.0,
                          deviation_model="linear")
    rng = np.random.default_rng(5)
    r = r0 + np.radians(1.0) * rng.standard_normal(r0.shape)
    A, C = r0[:, 0], r0[:, 1]
    dKdA = np.stack([np.sin(C) * np.cos(A), np.cos(C) * np.cos(A), -np.sin(A)], axis=1)
    dKdC = np.stack([np.cos(C) * np.sin(A), -np.sin(C) * np.sin(A), np.zeros_like(A)], axis=1)
    e = dKdA * (r - r0)[:, :1] + dKdC * (r - r0)[:, 1:]
    ds = np.diff(s)
    omega = np.r_[ds / 2, 0] + np.r_[0, ds / 2]
    omega /= omega.sum()
    from orient_opt.optimize.terms import objective_terms

    assert objective_terms(pb, r)["deviation"] == pytest.approx(np.sum(omega * np.sum(e * e, axis=1)),
                                                                rel=1e-10)


def test_unknown_deviation_model_is_rejected_with_the_choices():
    r0, a0, s = noisy_pass(30)
    with pytest.raises(errors.OptimizerError, match="deviation_model.*chord.*linear.*'exact'"):
        SmoothingProblem(r0, a0, s, MACHINE, deviation_model="exact")


def test_unknown_hessian_option_is_rejected_with_the_choices():
    pb = problem(n=30)
    with pytest.raises(errors.OptimizerError, match="hessian.*'exact' or 'projected'.*'newton'"):
        smooth(pb, backend="banded-ipm", options={"hessian": "newton"})


def test_unknown_option_keys_are_rejected_listing_the_known_ones():
    pb = problem(n=30)
    with pytest.raises(errors.OptimizerError, match=r"options: unknown key\(s\) \['max_sqps'\]; known: .*'max_sqp'"):
        smooth(pb, backend="banded-ipm", options={"max_sqps": 3})
    with pytest.raises(errors.OptimizerError, match=r"options\.coarse: unknown key\(s\) \['factr'\]"):
        smooth(pb, backend="banded-ipm", options={"coarse": {"factr": 0}})
    with pytest.raises(errors.OptimizerError, match=r"options\.ipm\.margin must be a number >= 0; received -1"):
        smooth(pb, backend="banded-ipm", options={"ipm": {"margin": -1}})


def test_options_dataclass_and_nested_overrides_give_the_same_solve():
    from orient_opt.optimize.options import CoarseOptions, SQPOptions

    pb = problem(n=100)
    a = smooth(pb, backend="banded-ipm", options=SQPOptions(max_sqp=3, coarse=CoarseOptions(factor=0)))
    b = smooth(pb, backend="banded-ipm", options={"max_sqp": 3, "coarse": {"factor": 0}})
    assert a.iterations == b.iterations <= 3 + 4 * 2
    np.testing.assert_array_equal(a.joints, b.joints)


def test_backend_presets_differ_only_in_engine_and_start():
    from dataclasses import fields

    from orient_opt.optimize import ipm_backend, osqp_backend

    diff = {f.name for f in fields(ipm_backend.PRESET)
            if getattr(ipm_backend.PRESET, f.name) != getattr(osqp_backend.PRESET, f.name)}
    assert diff == {"engine", "banded_start"}
    assert osqp_backend.PRESET.margin > ipm_backend.PRESET.margin       # OSQP's looser tolerance


def test_casadi_warm_started_from_the_qp_reaches_the_same_optimum():
    pb = problem(n=100, weights=W(acceleration=0.1), max_deviation_deg=0.8)
    nlp = smooth(pb, backend="casadi", options={"osqp_options": {"engine": "ipm"}})
    ref = smooth(pb, backend="banded-ipm")
    assert nlp.status == "optimal", nlp.reason
    assert nlp.solver_info["warm_start"] == "osqp"
    assert np.degrees(np.max(np.abs(ref.joints - nlp.joints))) < 1e-3


# ----------------------------------------------------------------------------------
# exact feasibility of every returned solution
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["banded-ipm", "osqp", "casadi"])
def test_every_returned_solution_satisfies_its_constraints_exactly(backend):
    r0, a0, s = noisy_pass(120, seed=3)
    w = W(length_scale=1.0)
    lo = np.array([np.radians(-100), -10.0])
    hi = np.array([r0[:, 0].max() - np.radians(0.3), 10.0])        # binds near the max of A
    hs = [AxisHalfSpace(pose=p, normal=np.array([1.0, 0.0, 0.0]), offset=float(a0[p, 0]) + 0.004)
          for p in range(10, 20)]
    free = SmoothingProblem(r0, a0, s, MACHINE, weights=w, rotary_min=lo, rotary_max=hi,
                            max_deviation_deg=1.0, halfspaces=hs)
    step_free = np.max(np.abs(np.diff(smooth(free, backend="banded-ipm").joints, axis=0)), axis=0)
    rate = np.tile(0.9 * step_free, (119, 1))                        # binds somewhere
    pb = free.replace(rate_max=rate)
    res = smooth(pb, backend=backend)
    assert res.status == "optimal", res.reason
    r = res.joints
    ax = axis_formula(r)
    tol = 1e-6
    assert np.max(angle_between(ax, a0)) <= np.radians(1.0) + tol
    assert np.all(r >= lo - tol) and np.all(r <= hi + tol)
    assert np.all(np.abs(np.diff(r, axis=0)) <= rate + tol)
    for h in hs:
        assert h.normal @ ax[h.pose] >= h.offset - tol
    assert np.allclose(res.tool_axes, ax, atol=1e-12)
    assert max(res.residuals.values()) <= tol
    # the constraints are not vacuous: limits, rates and half-spaces bind somewhere
    assert np.max(r[:, 0]) > hi[0] - 1e-5
    assert np.max(np.abs(np.diff(r, axis=0)) - rate) > -1e-5
    assert min(h.normal @ ax[h.pose] - h.offset for h in hs) < 1e-5


def test_zero_smoothness_weights_return_the_nominal():
    pb = problem(n=80, weights=W(jerk=0.0))
    res = smooth(pb, backend="banded-ipm")
    assert res.status == "optimal"
    assert np.max(np.abs(res.joints - pb.rotary_nominal)) < 1e-9
    assert res.objective["total"] < 1e-18


def test_raising_the_jerk_weight_lowers_max_jerk_monotonically():
    r0, a0, s = noisy_pass(200, seed=5)
    jerks = []
    for w in (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0):
        pb = SmoothingProblem(r0, a0, s, MACHINE, weights=W(jerk=w),
                              max_deviation_deg=5.0)
        res = smooth(pb, backend="banded-ipm")
        assert res.status == "optimal"
        jerks.append(max_jerk(res.joints, s))
    assert all(b < a for a, b in zip(jerks, jerks[1:])), jerks
    assert jerks[-1] < 0.05 * max_jerk(r0, s)


def test_limits_tighter_than_the_cone_give_infeasible_status_with_the_offending_poses():
    r0, a0, s = noisy_pass(100, seed=1)
    # A may not exceed its nominal minus 2 deg at poses 40..49 (the cone allows only 1 deg):
    # with a per-pose limit emulated by a half-space on the axis z component
    hs = [AxisHalfSpace(pose=p, normal=np.array([0.0, 0.0, 1.0]),
                        offset=float(np.cos(r0[p, 0] - np.radians(2.0)))) for p in range(40, 50)]
    pb = SmoothingProblem(r0, a0, s, MACHINE, weights=W(), max_deviation_deg=1.0, halfspaces=hs)
    res = smooth(pb, backend="banded-ipm")
    assert res.status == "infeasible"
    off = set(res.offending_poses.tolist())
    assert off & set(range(40, 50))
    assert len(off - set(range(38, 52))) <= len(off) // 4        # mostly the culprits
    assert "deviation_cone" in res.reason or "halfspace" in res.reason


def a_limit_below_the_cone(n):
    """A pass whose A limit is 1.5 deg below its largest nominal A, with a 1 deg cone:
    infeasible at the poses near that maximum.  Returns ``(problem, r0, A limit)``."""
    r0, a0, s = noisy_pass(n, seed=2, a_mean_deg=30.0)
    hi = np.array([r0[:, 0].max() - np.radians(1.5), 100.0])
    pb = SmoothingProblem(r0, a0, s, MACHINE, weights=W(), max_deviation_deg=1.0, rotary_max=hi,
                          rotary_min=np.array([-2.0, -100.0]))
    return pb, r0, hi[0]


def test_joint_limit_below_the_cone_is_infeasible_at_those_poses():
    pb, r0, a_max = a_limit_below_the_cone(100)
    res = smooth(pb, backend="osqp")
    assert res.status == "infeasible"
    need = np.flatnonzero(r0[:, 0] - np.radians(1.0) > a_max + 1e-9)      # provably infeasible
    assert need.size >= 1
    assert set(res.offending_poses.tolist()) & set(need.tolist())
    assert np.all(r0[res.offending_poses, 0] > a_max - np.radians(1.0))


def test_infeasibility_found_on_the_coarse_level_names_fine_poses():
    pb, r0, a_max = a_limit_below_the_cone(2400)
    res = smooth(pb, backend="banded-ipm", options={"coarse": {"factor": 8, "min_poses": 2000}})
    assert res.status == "infeasible"
    assert "subsampled" in res.reason
    assert res.solver_info["coarse_start"]["status"] == "infeasible"
    # every pose named really needs A above the limit minus the cone
    assert res.offending_poses.size >= 1
    assert np.all(r0[res.offending_poses, 0] > a_max - np.radians(1.0))


def test_an_infeasible_linearisation_away_from_the_start_is_restored_not_reported():
    # with a triangle for the cone's step polygon the SQP reaches an iterate near the
    # pole whose linearised cone misses the rate-limited motion (Farkas-checked, but
    # only for that QP); pulling the poses back into the cone and solving again must
    # reach the optimum the problem has (verified exactly), not report infeasibility
    r0, K, s = wavy_zigzag(passes=3)
    pb = SmoothingProblem(r0, K, s, MACHINE, weights=W(velocity=10.0, jerk=10.0, length_scale=4.0),
                          max_deviation_deg=10.0, rate_max=rate_limits(np.radians([180.0, 360.0]), s, 1000.0))
    plain = smooth(pb, backend="banded-ipm", options={"model": {"facets": 3}, "restorations": 0})
    res = smooth(pb, backend="banded-ipm", options={"model": {"facets": 3}})
    assert plain.status == "infeasible" and "SQP iteration 1)" not in plain.reason
    assert res.status == "optimal", res.reason
    assert res.solver_info["restorations"] >= 1
    assert max(res.residuals.values()) <= 1e-6
    assert res.offending_poses.size == 0                # the restored QP's certificate is no result


def test_interior_point_infeasibility_certificate_is_farkas_checked():
    from orient_opt.optimize.assembly import PROJECTED, QPAssembly
    from orient_opt.optimize.engines.certificate import farkas_certificate_ok
    from orient_opt.optimize.options import ModelOptions

    pb, _, _ = a_limit_below_the_cone(100)
    res = smooth(pb, backend="banded-ipm")
    assert res.status == "infeasible" and "Farkas-checked" in res.reason
    # the check itself: a random multiplier vector is no certificate
    asm = QPAssembly(pb, ModelOptions(), margin=1e-8)
    qp = asm.values(asm.linearise(pb.rotary_nominal), PROJECTED)
    A = asm.A_pattern.csc(qp.Ax)
    y = np.random.default_rng(0).standard_normal(asm.m_rows)
    assert not farkas_certificate_ok(A, qp.l, qp.u, y)
    assert not farkas_certificate_ok(A, qp.l, qp.u, np.zeros(asm.m_rows))


def test_qp_infeasible_only_at_a_far_start_is_solved_again_from_the_nominal(monkeypatch):
    # start every pose at the pole with C turned 90 deg: the linearised axis can then only
    # move along a line that misses the 3 deg cone around the nominal (A 10 deg, C 0),
    # so the first QP is infeasible although the problem is not
    from orient_opt.optimize import sqp

    n = 60
    s = np.arange(n, dtype=float)
    r0 = np.column_stack([np.full(n, np.radians(10.0)), np.zeros(n)])
    pb = SmoothingProblem(r0, axis_formula(r0), s, MACHINE, weights=W(), max_deviation_deg=3.0)
    far = np.column_stack([np.zeros(n), np.full(n, np.pi / 2)])
    monkeypatch.setattr(sqp, "start_from_coarse", lambda problem, level, joints: far)
    res = smooth(pb, backend="banded-ipm", options={"coarse": {"factor": 8, "min_poses": 10}})
    assert res.status == "optimal", res.reason
    assert "infeasible" not in res.reason
    assert res.solver_info["retried_after"]["coarse_start"]["status"] == "optimal"
    assert "no joints satisfy" in res.solver_info["retried_after"]["reason"]
    np.testing.assert_allclose(res.joints, r0, atol=1e-9)


def test_pole_crossing_pass_has_bounded_c_velocity():
    n = 301
    s = np.linspace(0.0, 150.0, n)
    t = np.linspace(-0.3, 0.3, n)
    K = np.stack([t, np.full(n, 0.002), np.ones(n)], axis=1)            # passes 0.11 deg from the pole
    K /= np.linalg.norm(K, axis=1, keepdims=True)
    r0 = np.stack([np.arccos(K[:, 2]), np.unwrap(np.arctan2(K[:, 0], K[:, 1]))], axis=1)
    nominal_cv = np.max(np.abs(rotary_derivative(r0, s, 1)[:, 1]))
    pb = SmoothingProblem(r0, K, s, MACHINE, max_deviation_deg=2.0)
    res = smooth(pb, backend="banded-ipm")
    assert res.status == "optimal"
    cv = np.max(np.abs(rotary_derivative(res.joints, s, 1)[:, 1]))
    assert nominal_cv > np.radians(80)                  # the nominal C flips by ~180 deg in ~2 mm
    assert cv < 0.15 * nominal_cv
    assert cv < np.radians(10)                          # deg per mm of tip path
    # C still turns by ~180 deg across the pass, A stays near the pole
    assert abs(res.joints[-1, 1] - res.joints[0, 1]) > np.radians(150)
    assert np.max(res.deviation_deg) <= 2.0 + 1e-6


def test_breaks_smooth_segments_separately():
    r0, a0, s = noisy_pass(120, seed=4)
    breaks = np.zeros(120, bool)
    breaks[60] = True
    s2 = s.copy()
    s2[60:] += 50.0                                       # the retract moves the tip
    kw = dict(machine=MACHINE, weights=W(), max_deviation_deg=1.0)
    full = smooth(SmoothingProblem(r0, a0, s2, breaks=breaks, **kw), backend="banded-ipm")
    first = smooth(SmoothingProblem(r0[:60], a0[:60], s[:60], **kw), backend="banded-ipm")
    second = smooth(SmoothingProblem(r0[60:], a0[60:], s[60:], **kw), backend="banded-ipm")
    assert np.max(np.abs(full.joints[:60] - first.joints)) < 1e-7
    assert np.max(np.abs(full.joints[60:] - second.joints)) < 1e-7


def test_warm_start_from_a_previous_result_reaches_the_same_optimum():
    pb = problem(n=100)
    a = smooth(pb, backend="banded-ipm")
    b = smooth(pb, backend="banded-ipm", initial=a)
    assert b.status == "optimal"
    assert b.iterations <= a.iterations
    assert np.max(np.abs(a.joints - b.joints)) < 1e-7
    assert b.objective["total"] == pytest.approx(a.objective["total"], rel=1e-9)


# ----------------------------------------------------------------------------------
# building blocks
# ----------------------------------------------------------------------------------
def test_difference_operator_is_exact_for_polynomials_on_a_nonuniform_grid():
    rng = np.random.default_rng(0)
    s = np.cumsum(rng.uniform(0.2, 1.5, 30))
    for k, coeffs in ((1, [3.0, -2.0]), (2, [0.5, 1.0, 2.0]), (3, [0.25, -1.0, 0.3, 4.0])):
        f = np.polyval(coeffs, s)
        D, _, _ = difference_operator(s, k)
        expect = np.polyval(np.polyder(coeffs, k), s)    # constant for degree k
        assert np.allclose(D @ f, expect[: len(s) - k], rtol=1e-8, atol=1e-8)


def test_difference_operator_drops_stencils_across_breaks():
    s = np.arange(10.0)
    b = np.zeros(10, bool)
    b[5] = True
    D, first, _ = difference_operator(s, 3, b)
    assert first.tolist() == [0, 1, 5, 6]
    assert D.shape == (4, 10)


def test_rate_limits_from_axis_velocity_and_feed_by_hand():
    s = np.array([0.0, 1.0, 3.0, 3.0, 4.0])
    b = np.array([False, False, False, True, False])
    rate = rate_limits(np.radians([30.0, 60.0]), s, feed_mm_min=600.0, breaks=b)
    # 600 mm/min = 10 mm/s: 1 mm takes 0.1 s -> 3 deg (A at 30 deg/s), 6 deg (C)
    assert np.allclose(np.degrees(rate[0]), [3.0, 6.0])
    assert np.allclose(np.degrees(rate[1]), [6.0, 12.0])
    assert np.all(np.isinf(rate[2]))
    assert np.allclose(np.degrees(rate[3]), [3.0, 6.0])


def test_lead_tilt_box_halfspaces_match_the_angles():
    rng = np.random.default_rng(1)
    n = 200
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1))
    f = np.tile([1.0, 0.0, 0.0], (n, 1))
    lead = rng.uniform(-30, 30, n)
    tilt = rng.uniform(-30, 30, n)
    ax = np.stack([np.tan(np.radians(lead)), np.tan(np.radians(tilt)), np.ones(n)], axis=1)
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)       # atan2(a.f, a.n) = lead, b = n x f = +y
    hs = lead_tilt_halfspaces(nrm, f, lead_range_deg=(-10, 20), tilt_range_deg=(-5, 5))
    ok = np.ones(n, bool)
    val = np.sum(hs.normal * ax[hs.pose], axis=1) >= hs.offset
    np.logical_and.at(ok, hs.pose, val)
    expect = (lead >= -10) & (lead <= 20) & (tilt >= -5) & (tilt <= 5)
    assert np.array_equal(ok, expect)


def test_moving_average_handles_edges_and_breaks_by_hand():
    r = (np.arange(10.0) ** 2)[:, None]
    b = np.zeros(10, bool)
    b[5] = True
    out = moving_average(r, 3, b).ravel()
    assert out[0] == 0.0 and out[4] == 16.0 and out[5] == 25.0 and out[9] == 81.0
    assert np.isclose(out[1], (0 + 1 + 4) / 3)
    assert np.isclose(out[7], (36 + 49 + 64) / 3)
    lin = np.stack([np.arange(20.0), 2 * np.arange(20.0)], axis=1)
    assert np.allclose(moving_average(lin, 7), lin)          # linear trends pass unchanged


def test_unconstrained_banded_solution_matches_the_qp_when_no_constraint_binds():
    pb = problem(n=100, max_deviation_deg=30.0)
    res = smooth(pb, backend="banded-ipm")
    r_band, _ = unconstrained_banded(pb, rotary=res.joints)
    assert np.max(np.abs(r_band - res.joints)) < 1e-7


def test_axis_halfspace_converts_its_fields_and_rejects_a_non_integer_pose():
    hs = AxisHalfSpace(np.int64(3), [0, 0, 1], np.float32(0.5))
    assert type(hs.pose) is int and hs.normal.dtype == np.float64 and type(hs.offset) is float
    with pytest.raises(errors.InputError, match=r"AxisHalfSpace\.pose must be an integer; received 1\.5"):
        AxisHalfSpace(1.5, [0, 0, 1.0], 0.5)
    with pytest.raises(errors.ShapeError, match=r"AxisHalfSpace\.normal must have shape \(3\)"):
        AxisHalfSpace(1, [0, 1.0], 0.5)


def test_collision_stage_builds_the_optimizers_halfspace_type():
    from orient_opt import collision

    assert collision.AxisHalfSpace is AxisHalfSpace


def test_job_file_weight_and_cone_defaults_are_the_optimizers():
    from orient_opt.job import OrientationSpec, WeightsSpec
    from orient_opt.optimize import DEFAULT_MAX_DEVIATION_DEG

    assert WeightsSpec().to_weights() == SmoothingWeights()
    assert OrientationSpec().max_deviation_deg == DEFAULT_MAX_DEVIATION_DEG == SmoothingProblem.max_deviation_deg


def test_halfspaces_accepts_arrays_and_lists_alike():
    pb1 = problem(n=50, halfspaces=[AxisHalfSpace(3, [0, 0, 1.0], 0.5)])
    pb2 = problem(n=50, halfspaces=HalfSpaces(np.array([3]), np.array([[0, 0, 1.0]]), np.array([0.5])))
    assert np.array_equal(pb1.halfspaces.normal, pb2.halfspaces.normal)
    assert len(pb1.halfspaces) == 1


# ----------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------
def test_negative_weight_is_rejected_naming_the_field():
    with pytest.raises(errors.OptimizerError, match=r"weights\.jerk must be finite and >= 0; received -1"):
        SmoothingWeights(jerk=-1.0)


@pytest.mark.parametrize("cone", [0.0, -1.0, 90.0, 120.0])
def test_deviation_cone_outside_0_90_is_rejected(cone):
    with pytest.raises(errors.OptimizerError, match=r"max_deviation_deg must lie in \(0, 90\)"):
        problem(n=20, max_deviation_deg=cone)


def test_fewer_poses_than_the_difference_order_is_rejected():
    r0, a0, s = noisy_pass(3)
    with pytest.raises(errors.OptimizerError, match="at least 4 poses for difference order 3"):
        SmoothingProblem(r0, a0, s, MACHINE)


def test_mismatched_lengths_are_rejected_naming_the_fields():
    r0, a0, s = noisy_pass(20)
    with pytest.raises(errors.ShapeError, match="axis_nominal must have one row per pose"):
        SmoothingProblem(r0, a0[:-1], s, MACHINE)
    with pytest.raises(errors.ShapeError, match="s must have one value per pose"):
        SmoothingProblem(r0, a0, s[:-2], MACHINE)
    with pytest.raises(errors.ShapeError, match=r"rate_max must have shape \(19, 2\)"):
        SmoothingProblem(r0, a0, s, MACHINE, rate_max=np.ones((20, 2)))
    with pytest.raises(errors.ShapeError, match=r"breaks must have shape \(20,\)"):
        SmoothingProblem(r0, a0, s, MACHINE, breaks=np.zeros(19, bool))


def test_non_unit_axes_and_non_increasing_arc_length_are_rejected():
    r0, a0, s = noisy_pass(20)
    with pytest.raises(errors.ToolAxisError, match="axis_nominal must hold unit vectors"):
        SmoothingProblem(r0, 2 * a0, s, MACHINE)
    s_bad = s.copy()
    s_bad[5] = s_bad[4]
    with pytest.raises(errors.OptimizerError, match="s must increase strictly inside a segment"):
        SmoothingProblem(r0, a0, s_bad, MACHINE)


def test_unknown_backend_lists_the_available_ones():
    pb = problem(n=20)
    with pytest.raises(errors.UnknownBackendError, match=r"backend must be one of .*'casadi'.*'osqp'") as e:
        smooth(pb, backend="gurobi")
    assert "received 'gurobi'" in str(e.value)
    assert {"osqp", "casadi", "banded-ipm"} <= set(available_backends())


def test_missing_casadi_is_reported_with_an_install_hint(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "casadi" or name.startswith("casadi."):
            raise ImportError("no casadi")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(errors.UnknownBackendError, match=r"needs the package 'casadi'.*pip install"):
        smooth(problem(n=20), backend="casadi")


def test_machine_without_the_axis_map_is_rejected():
    r0, a0, s = noisy_pass(20)
    with pytest.raises(errors.OptimizerError, match="machine must provide axis_from_rotary"):
        SmoothingProblem(r0, a0, s, object())


def test_osqp_stalling_on_a_stiff_qp_falls_back_to_the_banded_ipm_and_says_so():
    pb = problem(n=120, weights=W(jerk=10.0, length_scale=4.0))
    res = smooth(pb, backend="osqp", options={"osqp": {"max_iter": 50}})
    ref = smooth(pb, backend="banded-ipm")
    assert res.status == "optimal"
    assert "banded interior-point" in res.reason
    assert res.solver_info["ipm_fallback_at"] is not None
    assert np.degrees(np.max(np.abs(res.joints - ref.joints))) < 1e-3


def test_osqp_stall_is_detected_before_its_iteration_budget_is_spent():
    # the same stiff QP: OSQP left alone spends all 20000 iterations without converging;
    # the stall check sees the residuals' decrease project past that budget and hands
    # over to the IPM much earlier, reaching the same optimum
    pb = problem(n=120, weights=W(jerk=10.0, length_scale=4.0))
    full = smooth(pb, backend="osqp", options={"osqp": {"stall_chunk": 0}})
    quick = smooth(pb, backend="osqp", options={"osqp": {"stall_chunk": 200}})
    assert full.status == quick.status == "optimal"
    # qp_iterations: OSQP's ADMM iterations, then the IPM's
    assert full.solver_info["qp_iterations"] > 20000 and "reached max_iter" in full.reason
    assert "stalled" in quick.reason and quick.solver_info["ipm_fallback_at"] is not None
    assert quick.solver_info["qp_iterations"] < full.solver_info["qp_iterations"] / 2
    assert np.degrees(np.max(np.abs(quick.joints - full.joints))) < 1e-3


def test_osqp_without_fallback_reports_max_iter_and_still_verifies():
    pb = problem(n=120, weights=W(jerk=10.0, length_scale=4.0))
    res = smooth(pb, backend="osqp", options={"osqp": {"max_iter": 50}, "fallback_ipm": False})
    assert res.status in ("max_iter", "optimal")
    if res.status == "max_iter":
        assert "max_iter" in res.reason
    assert set(res.residuals) == {"deviation_cone", "rotary_min", "rotary_max", "rate", "halfspace"}


def test_ipm_dual_warm_start_reaches_the_cold_start_optimum():
    pb = problem(max_deviation_deg=0.3)
    warm = smooth(pb, backend="banded-ipm")
    cold = smooth(pb, backend="banded-ipm", options={"ipm": {"warm_start": False}})
    assert warm.status == cold.status == "optimal"
    np.testing.assert_allclose(warm.joints, cold.joints, atol=1e-6)
    assert warm.solver_info["qp_iterations"] < cold.solver_info["qp_iterations"]


def test_banded_qp_warm_started_at_its_solution_returns_it_in_fewer_iterations():
    from orient_opt.optimize.ipm import BandedQP

    rng = np.random.default_rng(3)
    nv = 40
    # tridiagonal SPD P, box rows and difference rows (two entries, within the band)
    d = 2.0 + rng.random(nv)
    e = -0.5 * rng.random(nv - 1)
    p_rows = np.concatenate([np.arange(nv), np.arange(nv - 1)])
    p_cols = np.concatenate([np.arange(nv), np.arange(1, nv)])
    Px = np.concatenate([d, e])
    q = rng.normal(size=nv) * 3
    nd = nv - 1
    a_rows = np.concatenate([np.arange(nv), nv + np.arange(nd), nv + np.arange(nd)])
    a_cols = np.concatenate([np.arange(nv), np.arange(nd), np.arange(1, nv)])
    Ax = np.concatenate([np.ones(nv), -np.ones(nd), np.ones(nd)])
    lo = np.concatenate([np.full(nv, -0.5), np.full(nd, -0.2)])
    hi = np.concatenate([np.full(nv, 0.5), np.full(nd, 0.2)])
    qp = BandedQP(nv, 1, p_rows, p_cols, a_rows, a_cols, nv + nd)
    cold = qp.solve(Px, q, Ax, lo, hi)
    warm = qp.solve(Px, q, Ax, lo, hi, x0=cold.x, z0=cold.z)
    assert cold.status == warm.status == "solved"
    assert np.sum(np.abs(cold.z) > 1e-6) > 0                  # some constraint binds
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-7)
    assert warm.iterations < cold.iterations


def test_a_nearly_exact_certificate_is_polished_into_an_exact_one():
    """The interior-point multipliers of an infeasible QP can stop short of A^T y = 0
    (|A^T y| a small fraction of max |y|); polish_certificate moves them to the nearest
    vector on their support that passes the Farkas check, and cannot make a
    certificate out of a vector that is none."""
    from orient_opt.optimize.assembly import PROJECTED, QPAssembly
    from orient_opt.optimize.engines.certificate import farkas_certificate_ok, polish_certificate
    from orient_opt.optimize.ipm import BandedQP
    from orient_opt.optimize.options import ModelOptions

    pb, _, _ = a_limit_below_the_cone(100)
    asm = QPAssembly(pb, ModelOptions(), margin=1e-8)
    lin = asm.linearise(pb.rotary_nominal)
    qp = asm.values(lin, PROJECTED)
    A = asm.A_pattern.csc(qp.Ax)
    bqp = BandedQP(asm.nv, asm.band, asm.p_rows, asm.p_cols, asm.a_rows, asm.a_cols, asm.m_rows)
    res = bqp.solve(qp.Px, qp.q, qp.Ax, qp.l, qp.u)
    assert res.status == "primal_infeasible"
    y = res.z / np.max(np.abs(res.z))
    sup = np.abs(y) > 1e-4
    rng = np.random.default_rng(3)
    y_off = y + np.where(sup, 1e-3 * rng.standard_normal(y.size), 0.0)
    assert not farkas_certificate_ok(A, qp.l, qp.u, y_off)
    yp = polish_certificate(A, y_off)
    assert yp is not None and farkas_certificate_ok(A, qp.l, qp.u, yp)
    # the feasible relaxation (no A limit): no vector is a certificate, polished or not
    free = pb.replace(rotary_max=np.array([100.0, 100.0]))
    asm2 = QPAssembly(free, ModelOptions(), margin=1e-8)
    qp2 = asm2.values(lin, PROJECTED)
    A2 = asm2.A_pattern.csc(qp2.Ax)
    yp2 = polish_certificate(A2, y_off)
    assert yp2 is None or not farkas_certificate_ok(A2, qp2.l, qp2.u, yp2)
