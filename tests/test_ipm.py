"""Tests of the banded interior-point QP solver (orient_opt.optimize.ipm.BandedQP).

Oracle: OSQP at tight tolerances with solution polishing on the same QP; KKT
conditions computed here from the returned (x, z)."""

import numpy as np
import pytest
import scipy.sparse as sp

from orient_opt.optimize.ipm import BandedQP

INF = np.inf


def _banded_qp(n=60, seed=0, cone=0.3, box=2.0, rate=0.25, x_shift=1.0):
    """A smoothing-like QP on ``nv = 2 n`` interleaved variables (two axes):
    P = w_dev I + jerk (third differences per axis, half-bandwidth 6); rows: a box row
    per variable, a rate row ``x[i+2] - x[i]`` per variable, and a two-entry "cone" row
    per pose ``c1 x[2k] + c2 x[2k+1] <= cone``.  ``q`` pulls towards a random target."""
    rng = np.random.default_rng(seed)
    nv = 2 * n
    D3 = sp.diags([-1.0, 3.0, -3.0, 1.0], [0, 1, 2, 3], shape=(n - 3, n)).tocsr()
    Pa = 0.5 * sp.eye(n) + 4.0 * (D3.T @ D3)
    perm_a = sp.kron(Pa, sp.diags([1.0, 0.0]))          # axis 0 on even indices
    perm_c = sp.kron(Pa, sp.diags([0.0, 1.0]))          # axis 1 on odd indices
    P = (perm_a + perm_c).tocsr()
    target = x_shift * np.cumsum(rng.normal(size=(n, 2)), axis=0).ravel() * 0.5
    q = -(P @ target) + rng.normal(scale=0.1, size=nv)
    rows, cols, vals, lo, hi = [], [], [], [], []
    r = 0
    for i in range(nv):                                  # box rows
        rows.append(r); cols.append(i); vals.append(1.0); lo.append(-box); hi.append(box); r += 1
    for i in range(nv - 2):                              # rate rows
        rows += [r, r]; cols += [i, i + 2]; vals += [-1.0, 1.0]; lo.append(-rate); hi.append(rate); r += 1
    for k in range(n):                                   # cone facets (upper only)
        c = rng.normal(size=2)
        rows += [r, r]; cols += [2 * k, 2 * k + 1]; vals += list(c / np.linalg.norm(c))
        lo.append(-INF); hi.append(cone); r += 1
    A = sp.csr_matrix((vals, (rows, cols)), shape=(r, nv))
    Pu = sp.triu(P).tocoo()
    Ac = A.tocoo()
    return dict(nv=nv, band=6, P=P, A=A, p_rows=Pu.row, p_cols=Pu.col, Px=Pu.data,
                a_rows=Ac.row, a_cols=Ac.col, Ax=Ac.data, m=r, q=q,
                l=np.array(lo), u=np.array(hi))


def _solve(d, **kw):
    qp = BandedQP(d["nv"], d["band"], d["p_rows"], d["p_cols"], d["a_rows"], d["a_cols"], d["m"])
    return qp.solve(d["Px"], d["q"], d["Ax"], d["l"], d["u"], **kw)


def _osqp(d):
    import osqp

    s = osqp.OSQP()
    Pu = sp.csc_matrix((d["Px"], (d["p_rows"], d["p_cols"])), shape=(d["nv"], d["nv"]))
    A = sp.csc_matrix((d["Ax"], (d["a_rows"], d["a_cols"])), shape=(d["m"], d["nv"]))
    s.setup(Pu, d["q"], A, np.maximum(d["l"], -1e30), np.minimum(d["u"], 1e30), eps_abs=1e-11,
            eps_rel=1e-11, max_iter=200000, polishing=True, verbose=False)
    res = s.solve(raise_error=False)
    assert res.info.status == 'solved'
    return res.x


def _objective(d, x):
    return 0.5 * float(x @ (d["P"] @ x)) + float(d["q"] @ x)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_banded_ipm_matches_osqp_on_random_banded_qps(seed):
    d = _banded_qp(seed=seed)
    res = _solve(d, screen_min_rows=0)
    ref = _osqp(d)
    assert res.status == "solved"
    f, fr = _objective(d, res.x), _objective(d, ref)
    assert abs(f - fr) <= 1e-7 * max(abs(fr), 1.0)
    assert np.max(np.abs(res.x - ref)) < 1e-5


def test_screening_on_and_off_give_the_same_solution():
    d = _banded_qp(seed=3)
    on = _solve(d, screen_min_rows=0)
    off = _solve(d, screen=False)
    assert on.status == off.status == "solved"
    assert np.max(np.abs(on.x - off.x)) < 1e-6
    assert abs(_objective(d, on.x) - _objective(d, off.x)) <= 1e-9 * abs(_objective(d, off.x))


def test_screening_excludes_far_rows_and_gives_them_zero_multipliers():
    d = _banded_qp(seed=4, box=50.0)           # box rows far from everything
    res = _solve(d, screen_min_rows=0)
    assert res.status == "solved"
    assert np.all(res.z[: d["nv"]] == 0.0)      # the box rows were never in the working set


@pytest.mark.parametrize("seed,grow_every", [(5, 2), (5, 0), (12, 1)])
def test_rows_excluded_at_the_start_that_become_active_still_give_the_exact_optimum(seed, grow_every):
    # cold start at x0 = 0, far from the optimum (target shifted by 10), no prediction:
    # the active cone and rate rows have large slack at x0 and are screened out at
    # first; constraint generation (during the iterations, or with grow_every = 0 only
    # once the working-set QP has converged) must bring them back
    d = _banded_qp(seed=seed, x_shift=10.0, cone=3.0, rate=1.0, box=30.0)
    x0 = np.zeros(d["nv"])
    res = _solve(d, x0=x0, screen_min_rows=0, predict=False, grow_every=grow_every)
    ref = _osqp(d)
    Ar = d["A"] @ ref
    slack_ref = np.minimum(d["u"] - Ar, Ar - d["l"])
    slack0 = np.minimum(d["u"] - d["A"] @ x0, d["A"] @ x0 - d["l"])
    late = (slack_ref < 1e-7) & (slack0 > 0.5)
    assert np.count_nonzero(late) >= 3         # the scenario really has late-active rows
    assert res.status == "solved"
    assert abs(_objective(d, res.x) - _objective(d, ref)) <= 1e-7 * abs(_objective(d, ref))
    assert np.max(np.abs(res.x - ref)) < 1e-5


def test_warm_started_solve_gives_the_same_optimum():
    d = _banded_qp(seed=6)
    cold = _solve(d, screen_min_rows=0)
    d2 = dict(d, q=d["q"] + np.random.default_rng(7).normal(scale=0.05, size=d["nv"]))
    warm = _solve(d2, x0=cold.x, z0=cold.z, screen_min_rows=0)
    ref = _osqp(d2)
    assert warm.status == "solved"
    assert np.max(np.abs(warm.x - ref)) < 1e-5


def test_infeasible_qp_is_not_reported_solved():
    d = _banded_qp(seed=8)
    # two rows of one variable that cannot both hold: x[0] >= 1 (box row) and the
    # rate row x[2] - x[0] >= 1 with the box x[2] <= 1.5 -> x[0] <= 0.5
    d = dict(d, l=d["l"].copy(), u=d["u"].copy())
    d["l"][0], d["u"][0] = 1.0, 2.0
    d["l"][2], d["u"][2] = -1.5, 1.5
    d["l"][d["nv"]], d["u"][d["nv"]] = 1.0, 2.0
    for kw in ({"screen_min_rows": 0}, {"screen": False}):
        res = _solve(d, **kw)
        assert res.status != "solved"
        assert res.status in ("primal_infeasible", "max_iter", "numerical_error")


@pytest.mark.parametrize("kw", [{"screen_min_rows": 0}, {"screen": False}])
def test_primal_infeasible_multipliers_are_a_farkas_certificate(kw):
    # the backend checks res.z of a 'primal_infeasible' result as a Farkas
    # certificate: A^T y = 0, u^T y+ - l^T y- < 0 (y scaled to unit max norm); rows
    # left out of the working set carry y = 0, which keeps it a certificate
    d = _banded_qp(seed=8)
    d = dict(d, l=d["l"].copy(), u=d["u"].copy())
    d["l"][0], d["u"][0] = 1.0, 2.0
    d["l"][2], d["u"][2] = -1.5, 1.5
    d["l"][d["nv"]], d["u"][d["nv"]] = 1.0, 2.0
    res = _solve(d, **kw)
    assert res.status == "primal_infeasible"
    y = res.z / np.max(np.abs(res.z))
    assert np.max(np.abs(d["A"].T @ y)) < 1e-6
    yp, ym = np.maximum(y, 0.0), np.maximum(-y, 0.0)
    assert np.all(np.isfinite(d["u"][yp > 0])) and np.all(np.isfinite(d["l"][ym > 0]))
    assert d["u"][yp > 0] @ yp[yp > 0] - d["l"][ym > 0] @ ym[ym > 0] < -1e-6


def test_multipliers_are_signed_per_row_and_zero_for_free_rows():
    d = _banded_qp(seed=9)
    d = dict(d, l=d["l"].copy(), u=d["u"].copy())
    free = np.arange(d["nv"], d["nv"] + 10)     # some rate rows made free
    d["l"][free], d["u"][free] = -INF, INF
    res = _solve(d, screen_min_rows=0)
    assert res.status == "solved"
    Ax = d["A"] @ res.x
    z = res.z
    assert z.shape == (d["m"],)
    assert np.all(z[free] == 0.0)
    # stationarity P x + q + A^T z = 0 with this sign convention
    assert np.max(np.abs(d["P"] @ res.x + d["q"] + d["A"].T @ z)) < 1e-6
    at_u = np.abs(Ax - d["u"]) < 1e-7
    at_l = np.abs(Ax - d["l"]) < 1e-7
    assert at_u.any() and at_l.any()
    big = np.abs(z) > 1e-6
    assert np.all(z[big & at_u] > 0) and np.all(z[big & at_l] < 0)
    assert np.all(~big[~(at_u | at_l)])          # inactive rows: (numerically) zero multipliers


def test_near_convergence_factorisation_failure_is_regularised_not_an_error():
    # on this QP w = z / s spans so many decades near the optimum that the plain
    # banded Cholesky breaks down (without the regularised retry: numerical_error)
    d = _banded_qp(seed=11, x_shift=10.0, cone=3.0, rate=1.0, box=30.0)
    res = _solve(d, x0=np.zeros(d["nv"]), screen=False)
    ref = _osqp(d)
    assert res.status == "solved"
    assert abs(_objective(d, res.x) - _objective(d, ref)) <= 1e-7 * abs(_objective(d, ref))


@pytest.mark.parametrize("n,seed", [(200, 12), (1000, 2), (1000, 13)])
def test_cold_solve_whose_dual_residual_stalls_near_the_optimum_ends_solved(n, seed):
    # far from the optimum, cold, |q| ~ 1e3: near the end the band solve's accuracy
    # limits the dual residual before mu reaches the absolute tol_mu (without the
    # relative test these end at max_iter); the point is still OSQP's optimum
    d = _banded_qp(n=n, seed=seed, x_shift=10.0, cone=3.0, rate=1.0, box=30.0)
    res = _solve(d)
    ref = _osqp(d)
    assert res.status == "solved"
    assert abs(_objective(d, res.x) - _objective(d, ref)) <= 1e-9 * abs(_objective(d, ref))
    assert np.max(np.abs(res.x - ref)) <= 3e-5 * np.max(np.abs(ref))


def test_screened_solve_without_binding_rows_refines_a_near_optimal_start():
    # no row binds (wide limits): the screened working set is empty, and a start that
    # already meets the relative dual tolerance must still be moved to the minimiser
    # (the SQP reads an unchanged x as convergence)
    d = _banded_qp(seed=13, box=1e3, rate=1e3, cone=1e3)
    x_star = np.linalg.solve(d["P"].toarray(), -d["q"])
    x0 = x_star + 1e-9 * np.random.default_rng(14).normal(size=d["nv"])
    res = _solve(d, x0=x0, screen_min_rows=0)
    assert res.status == "solved"
    assert np.max(np.abs(res.x - x_star)) < 1e-11
    assert np.all(res.z == 0.0)


def test_running_out_of_iterations_just_short_of_the_tolerance_is_solved_inaccurate():
    d = _banded_qp(seed=3)
    ref = _solve(d)
    assert ref.status == "solved"
    # a complementarity tolerance 100x below what was reached, no more iterations allowed
    short = _solve(d, tol_mu=ref.mu / 100.0, max_iter=ref.iterations)
    assert short.status == "solved_inaccurate"
    np.testing.assert_allclose(short.x, ref.x, atol=1e-6)
    # far from the tolerances it stays a failure
    assert _solve(d, max_iter=3).status == "max_iter"


def _start(d, **kw):
    """The initial iterate of a solve of ``d`` (no iterations run)."""
    from dataclasses import replace

    from orient_opt.optimize.ipm_settings import DEFAULT_SETTINGS
    from orient_opt.optimize.ipm_solve import Solve

    qp = BandedQP(d["nv"], d["band"], d["p_rows"], d["p_cols"], d["a_rows"], d["a_cols"], d["m"])
    x0, z0 = kw.pop("x0", None), kw.pop("z0", None)
    return Solve(qp, d["Px"], d["q"], d["Ax"], d["l"], d["u"], x0, z0, replace(DEFAULT_SETTINGS, **kw))


@pytest.mark.parametrize("seed", [0, 5, 12])
def test_least_squares_start_reaches_the_optimum_of_the_unit_start(seed):
    d = _banded_qp(seed=seed, x_shift=10.0 if seed else 1.0, cone=3.0 if seed else 0.3)
    ls = _solve(d, screen_min_rows=0)
    unit = _solve(d, screen_min_rows=0, least_squares_start=False)
    ref = _osqp(d)
    assert ls.status == unit.status == "solved"
    assert abs(_objective(d, ls.x) - _objective(d, ref)) <= 1e-7 * abs(_objective(d, ref))
    assert np.max(np.abs(ls.x - unit.x)) < 1e-6


def test_least_squares_start_solves_the_normal_equations_and_is_shifted_inside():
    d = _banded_qp(seed=5, x_shift=10.0, cone=3.0, rate=1.0, box=30.0)
    st = _start(d, screen=False)
    # every finite bound of A a row of G: upper rows G = A, lower rows G = -A
    A = d["A"].toarray()
    fu, fl = np.isfinite(d["u"]), np.isfinite(d["l"])
    G = np.vstack([A[fu], -A[fl]])
    h = np.concatenate([d["u"][fu], -d["l"][fl]])
    x = np.linalg.solve(d["P"].toarray() + G.T @ G, G.T @ h - d["q"])
    np.testing.assert_allclose(st.x, x, rtol=1e-9, atol=1e-9)
    assert np.all(st.s > 0) and np.all(st.z > 0)
    s_hat = (h - G @ x)[st.ws.idx]                          # in the working set's order
    shift_s, shift_z = st.s - s_hat, st.z + s_hat          # z starts at -s_hat
    # one shift for all rows: 1.5 times the most negative entry, then the centring term
    np.testing.assert_allclose(shift_s, shift_s[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(shift_z, shift_z[0], rtol=1e-9, atol=1e-12)
    d1 = max(-1.5 * np.min(s_hat), 0.0)
    d2 = max(-1.5 * np.min(-s_hat), 0.0)
    s1, z1 = s_hat + d1, -s_hat + d2
    sz = s1 @ z1
    assert shift_s[0] == pytest.approx(d1 + 0.5 * sz / z1.sum(), rel=1e-9)
    assert shift_z[0] == pytest.approx(d2 + 0.5 * sz / s1.sum(), rel=1e-9)


def test_a_given_starting_point_is_kept_and_the_multipliers_start_at_one():
    d = _banded_qp(seed=5, x_shift=10.0, cone=3.0, rate=1.0, box=30.0)
    x0 = np.random.default_rng(3).normal(scale=0.1, size=d["nv"])
    st = _start(d, x0=x0, screen=False)
    np.testing.assert_array_equal(st.x, x0)
    np.testing.assert_array_equal(st.z, np.ones(st.z.size))


def test_least_squares_start_off_starts_at_zero_with_unit_multipliers():
    d = _banded_qp(seed=5)
    st = _start(d, screen=False, least_squares_start=False)
    np.testing.assert_array_equal(st.x, np.zeros(d["nv"]))
    np.testing.assert_array_equal(st.z, np.ones(st.z.size))


def test_least_squares_start_falls_back_to_the_unit_start_when_the_matrix_cannot_be_factored():
    d = _banded_qp(seed=5)
    d = dict(d, Px=-np.abs(d["Px"]) * 1e6)        # P far from positive definite
    st = _start(d, screen=False)
    np.testing.assert_array_equal(st.x, np.zeros(d["nv"]))
    np.testing.assert_array_equal(st.z, np.ones(st.z.size))


def test_least_squares_start_with_every_slack_zero_falls_back_and_solves():
    # min 1/2 x^2 s.t. x <= 0: the least-squares point is x = 0 with s = z = 0, which
    # has no centring scale; the unit start is used. The optimum x = 0 is degenerate (active,
    # zero multiplier), so the interior point stops about sqrt(tol_mu) inside it
    args = (np.array([1.0]), np.array([0.0]), np.array([1.0]), np.array([-INF]), np.array([0.0]))
    res = BandedQP(1, 0, [0], [0], [0], [0], 1).solve(*args)
    unit = BandedQP(1, 0, [0], [0], [0], [0], 1).solve(*args, least_squares_start=False)
    assert res.status == "solved"
    assert -1e-5 < res.x[0] <= 0.0
    np.testing.assert_array_equal(res.x, unit.x)


@pytest.mark.parametrize("centring", [0.2, 1.0])
def test_cold_solve_with_late_rows_reaches_the_osqp_optimum_at_any_entry_centring(centring):
    # cold (no x0): rows violated on the way join inside the iterations
    d = _banded_qp(seed=5, x_shift=10.0, cone=3.0, rate=1.0, box=30.0)
    res = _solve(d, screen_min_rows=0, predict=False, cold_entry_centring=centring)
    ref = _osqp(d)
    assert res.status == "solved"
    assert abs(_objective(d, res.x) - _objective(d, ref)) <= 1e-7 * abs(_objective(d, ref))


def test_rows_joining_a_cold_solve_start_at_the_entry_centring_fraction_of_mu():
    d = _banded_qp(seed=5)
    for kw, frac in [({}, 0.2), ({"cold_entry_centring": 0.5}, 0.5),
                     ({"x0": np.zeros(120)}, 1.0)]:          # with a starting point: mu itself
        st = _start(d, screen_min_rows=0, predict=False, screen_tol=0.3, **kw)   # the box rows left out
        assert 0 < st.ws.m < st.mf
        st.x = st.x + 50.0                       # far outside: excluded rows violated
        add, sl = st._candidates(st.x, 0.0)
        assert add.size > 0 and np.all(~st.inW[add]) and np.all(sl < 0)
        m0, mu = st.ws.m, max(float(st.s @ st.z) / st.s.size, st.cfg.tol_mu)
        st._grow_violated()
        assert st.ws.m == m0 + add.size
        np.testing.assert_allclose(st.s[m0:] * st.z[m0:], frac * mu, rtol=1e-12)
