"""The banded IPM's compiled band kernels (orient_opt.optimize._ipm_jit) against LAPACK.

Oracle: LAPACK's dpbtrf / dpbtrs (scipy), which the kernels must reproduce bit for bit
(same arithmetic in the same order), and numpy's bincount for the band assembly; a
whole interior-point solve with the kernels against the same solve on LAPACK."""

import numpy as np
import pytest
from scipy.linalg.lapack import dpbtrf, dpbtrs

from orient_opt.optimize import _ipm_jit
from orient_opt.optimize._ipm_band import Band
from orient_opt.optimize.ipm import BandedQP

from test_ipm import _banded_qp


def _spd_band(nv, ld, seed, sparse=False):
    """A flat lower band (LAPACK column-major layout) of a random positive definite matrix;
    ``sparse``: every other sub-diagonal zero on alternate columns, as the smoothing QP's
    interleaved axes give."""
    rng = np.random.default_rng(seed)
    ab = rng.normal(size=(nv, ld)) * rng.uniform(0.1, 100.0, size=(nv, 1))
    if sparse and ld > 1:
        ab[::2, 1::2] = 0.0
    j, k = np.meshgrid(np.arange(nv), np.arange(ld), indexing="ij")
    ab[j + k >= nv] = 0.0                               # outside the matrix
    off = np.abs(ab[:, 1:])
    row = np.zeros(nv)                                  # |entries| of each row left of the diagonal
    np.add.at(row, (j + k)[:, 1:].ravel() % nv, off.ravel())
    ab[:, 0] = 1.5 * (off.sum(axis=1) + row) + 1e-3     # diagonally dominant
    return ab.ravel()


def _lapack_factor(flat, nv, ld):
    c, info = dpbtrf(flat.reshape(nv, ld).T.copy(order="F"), lower=1)
    return np.ascontiguousarray(c.T).ravel(), info


@pytest.mark.parametrize("ld", [1, 2, 3, 4, 5, 6, 7, 8])
@pytest.mark.parametrize("nv", [1, 5, 40, 333])
def test_compiled_cholesky_is_bit_equal_to_lapack(ld, nv):
    for seed, sparse in [(0, False), (1, True)]:
        flat = _spd_band(nv, ld, seed + 10 * ld, sparse)
        ref, info = _lapack_factor(flat, nv, ld)
        got = flat.copy()
        assert info == 0 and _ipm_jit.cholesky(got, nv, ld) == 0
        np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("ld", [1, 3, 5, 7, 8])
def test_compiled_solve_is_bit_equal_to_lapack(ld):
    nv = 257
    for seed, sparse in [(2, False), (3, True)]:
        L, _ = _lapack_factor(_spd_band(nv, ld, seed, sparse), nv, ld)
        b = np.random.default_rng(seed).normal(size=nv) * 1e3
        ref, info = dpbtrs(L.reshape(nv, ld).T.copy(order="F"), b, lower=1)
        assert info == 0
        np.testing.assert_array_equal(_ipm_jit.solve(L, b.copy(), nv, ld), ref)


@pytest.mark.parametrize("ld", [3, 7, 8])
@pytest.mark.parametrize("bad", [0, 4, 60, 99])
def test_compiled_cholesky_reports_the_failing_column_as_lapack_does(ld, bad):
    nv = 100
    flat = _spd_band(nv, ld, 4)
    flat[bad * ld] = -1.0                       # that pivot can only get smaller
    _, info = _lapack_factor(flat, nv, ld)
    assert info == bad + 1
    assert _ipm_jit.cholesky(flat.copy(), nv, ld) == info


def test_band_fill_is_bit_equal_to_numpy_bincount():
    rng = np.random.default_rng(5)
    size, m = 700, 300
    band0 = rng.normal(size=size)
    bidx = rng.integers(0, size, size=3 * m)
    bval = rng.normal(size=3 * m) * 1e4
    w = rng.uniform(1e-8, 1e8, size=m)
    ref = band0 + np.bincount(bidx, bval * np.tile(w, 3), minlength=size)
    np.testing.assert_array_equal(_ipm_jit.band_fill(np.empty(size), band0, bidx, bval, w), ref)
    out = np.empty(size)
    np.testing.assert_array_equal(Band(100, 7, compiled=False).fill(out, band0, bidx, bval, w), ref)


def test_lapack_fallback_factorises_in_place():
    nv, ld = 50, 7
    flat = _spd_band(nv, ld, 6)
    ref, _ = _lapack_factor(flat, nv, ld)
    band = Band(nv, ld, compiled=False)
    assert band.jit is None
    got = flat.copy()
    assert band.factor(got) == 0
    np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("kw", [{}, {"screen_min_rows": 0}, {"x_warm": True}])
def test_solve_with_compiled_kernels_is_bit_equal_to_the_lapack_solve(kw):
    d = _banded_qp(seed=5, x_shift=10.0, cone=3.0, rate=1.0, box=30.0)
    kw = dict(kw)
    if kw.pop("x_warm", False):
        first = BandedQP(d["nv"], d["band"], d["p_rows"], d["p_cols"], d["a_rows"], d["a_cols"], d["m"]).solve(
            d["Px"], d["q"], d["Ax"], d["l"], d["u"])
        kw.update(x0=first.x + 0.01, z0=first.z, screen_min_rows=0)
    res = {}
    for compiled in (True, False):
        qp = BandedQP(d["nv"], d["band"], d["p_rows"], d["p_cols"], d["a_rows"], d["a_cols"], d["m"])
        res[compiled] = qp.solve(d["Px"], d["q"], d["Ax"], d["l"], d["u"], compiled=compiled, **kw)
    assert res[True].status == res[False].status == "solved"
    assert res[True].iterations == res[False].iterations
    np.testing.assert_array_equal(res[True].x, res[False].x)
    np.testing.assert_array_equal(res[True].z, res[False].z)


def test_compiled_row_products_are_bit_equal_to_scipy_sparse_products():
    from orient_opt.optimize.ipm_rows import FullRows

    d = _banded_qp(n=200, seed=7)
    qp = BandedQP(d["nv"], d["band"], d["p_rows"], d["p_cols"], d["a_rows"], d["a_cols"], d["m"])
    rs = qp.rowset(d["u"] < 1e19, d["l"] > -1e19)
    h = np.concatenate([d["u"][rs.iu], -d["l"][rs.il]])
    Ax = np.asarray(d["Ax"], float)
    fast, ref = FullRows(rs, Ax, h, _ipm_jit), FullRows(rs, Ax, h, None)
    rng = np.random.default_rng(8)
    x, z = rng.normal(size=d["nv"]), rng.normal(size=h.size)
    np.testing.assert_array_equal(fast.slack(x), ref.slack(x))
    np.testing.assert_array_equal(fast.slack(x), h - ref.G @ x)
    rn = ref.norms()
    np.testing.assert_array_equal(fast.norms(), rn)
    np.testing.assert_array_equal(fast.gt(z), ref.G.T @ z)
    in_w = rng.random(h.size) < 0.5
    got, want = fast.candidates(x, 0.3, rn, in_w), ref.candidates(x, 0.3, rn, in_w)
    assert got[0].size > 0 and not np.any(in_w[got[0]])
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_csr_pattern_is_scipys_canonical_csr_of_the_coo_entries():
    import scipy.sparse as sp

    from orient_opt.optimize.ipm_rows import CSRPattern

    rng = np.random.default_rng(9)
    flat = rng.choice(40 * 30, size=300, replace=False)
    rows, cols = flat // 30, flat % 30
    vals = rng.normal(size=300)
    pat = CSRPattern(rows, cols, (40, 30), src=np.arange(300))
    ref = sp.csr_matrix((vals, (rows, cols)), shape=(40, 30))
    ref.sort_indices()
    got = pat.matrix_from(vals)
    np.testing.assert_array_equal(got.indptr, ref.indptr)
    np.testing.assert_array_equal(got.indices, ref.indices)
    np.testing.assert_array_equal(got.data, ref.data)
    np.testing.assert_array_equal(pat.matrix(vals).toarray(), ref.toarray())
    with pytest.raises(AssertionError, match="duplicate"):
        CSRPattern(np.array([0, 1, 0]), np.array([2, 2, 2]), (2, 3))


@pytest.mark.parametrize("ld", [1, 3, 4, 7])
@pytest.mark.parametrize("nv", [3, 10, 150])
def test_compiled_band_product_is_bit_equal_to_the_csr_product(ld, nv):
    import scipy.sparse as sp

    flat = _spd_band(nv, ld, 11, sparse=True)
    rows, cols = [], []
    for j in range(nv):
        for k in range(ld):
            if j + k < nv and (k == 0 or flat[j * ld + k] != 0.0):
                rows.append(j + k)
                cols.append(j)
    rows, cols = np.array(rows), np.array(cols)
    vals = flat[(rows - cols) + cols * ld]
    off = rows != cols
    P = sp.csr_matrix((np.concatenate([vals, vals[off]]), (np.concatenate([rows, cols[off]]),
                                                           np.concatenate([cols, rows[off]]))), shape=(nv, nv))
    x = np.random.default_rng(12).normal(size=nv)
    np.testing.assert_array_equal(_ipm_jit.band_symv(np.empty(nv), flat, x, nv, ld), P @ x)


def test_compiled_working_set_products_are_bit_equal_to_numpy():
    rng = np.random.default_rng(13)
    nv, m = 90, 200
    c1 = rng.integers(0, nv - 3, size=m)
    c2 = c1 + rng.integers(0, 4, size=m)
    g1, g2 = rng.normal(size=m), rng.normal(size=m) * (rng.random(m) < 0.7)
    x, v = rng.normal(size=nv), rng.normal(size=m)
    np.testing.assert_array_equal(_ipm_jit.work_g(np.empty(m), g1, g2, c1, c2, x), g1 * x[c1] + g2 * x[c2])
    want = np.bincount(np.concatenate([c1, c2]), np.concatenate([g1, g2]) * np.tile(v, 2), minlength=nv)
    np.testing.assert_array_equal(_ipm_jit.work_gt(np.empty(nv), g1, g2, c1, c2, v), want)


@pytest.mark.parametrize("compiled", [True, False])
def test_row_entries_are_ordered_by_column_as_a_lexsort_orders_them(compiled, monkeypatch):
    from orient_opt.optimize import _ipm_band

    if not compiled:
        monkeypatch.setattr(_ipm_band, "_jit", lambda: None)
    rng = np.random.default_rng(14)
    nv, m = 50, 400
    two = rng.random(m) < 0.6
    c = rng.integers(0, nv - 3, size=m)
    rows = np.concatenate([np.arange(m), np.flatnonzero(two)])
    cols = np.concatenate([c, c[two] + rng.integers(1, 4, size=two.sum())])
    perm = rng.permutation(rows.size)                   # entries in any raw order
    rows, cols = rows[perm], cols[perm]
    qp = BandedQP(nv, 3, [0], [0], rows, cols, m)
    order = np.lexsort((cols, rows))
    start = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=m))[:-1]])
    np.testing.assert_array_equal(qp.e1, order[start])
    np.testing.assert_array_equal(qp.e2[two], order[start[two] + 1])
    assert np.all(qp.e2[~two] == -1) and np.all(qp.c1 <= qp.c2)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_row_of_a_with_no_entry_or_three_entries_is_refused(compiled, monkeypatch):
    from orient_opt.optimize import _ipm_band

    if not compiled:
        monkeypatch.setattr(_ipm_band, "_jit", lambda: None)
    with pytest.raises(ValueError, match="one or two entries"):
        BandedQP(4, 2, [0], [0], [0, 0, 0, 1], [0, 1, 2, 1], 2)           # row 0: three entries
    with pytest.raises(ValueError, match="one or two entries"):
        BandedQP(4, 2, [0], [0], [0, 2], [0, 1], 3)                       # row 1: none
    with pytest.raises(ValueError, match="outside"):
        BandedQP(4, 2, [0], [0], [0, 5], [0, 1], 3)
