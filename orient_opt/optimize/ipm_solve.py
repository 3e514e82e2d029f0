"""The iterations of the banded interior-point method (:class:`~orient_opt.optimize.ipm.BandedQP`).

Mehrotra's predictor-corrector method on the inequality form ``G x <= h`` of the QP,
restricted to a working set of rows that grows by constraint generation; see
ARCHITECTURE.md (optimizer section).
"""

from __future__ import annotations


import numpy as np
from scipy.linalg import LinAlgError

from ._ipm_band import Band
from .ipm_rows import FullRows, WorkSet
from .ipm_settings import DEFAULT_SETTINGS, IPMResult, IPMSettings

__all__ = ["IPMSettings", "IPMResult", "DEFAULT_SETTINGS", "Solve"]

_SOLVED = ("solved", "solved_inaccurate")


class Solve:
    """One solve of a :class:`BandedQP`: the constant data of the QP in inequality form
    ``G x <= h`` and the iterate ``(x, s, z)`` on the working set ``ws``.

    The band of the normal matrix is kept in LAPACK's lower storage in Fortran order:
    entry ``(i, j)``, ``i >= j``, at flat index ``(i - j) + j * ld``, so that
    ``flat.reshape(nv, ld).T`` is the F-contiguous ``(ld, nv)`` array ``dpbtrf`` takes
    without a copy; with lower storage its unblocked band Cholesky updates unit-stride
    vectors.  :class:`~orient_opt.optimize._ipm_band.Band` factorises and solves.
    """

    def __init__(self, qp, Px, q, Ax, l, u, x0, z0, cfg: IPMSettings):
        self.qp, self.cfg = qp, cfg
        nv = self.nv = qp.nv
        Px, self.q, Ax = np.asarray(Px, float), np.asarray(q, float), np.asarray(Ax, float)
        l, u = np.asarray(l, float), np.asarray(u, float)
        rs = self.rs = qp.rowset(u < 1e19, l > -1e19)
        h = self.h = np.concatenate([u[rs.iu], -l[rs.il]])
        self.mf = h.size
        self.ld = qp.u + 1
        self.size = self.ld * nv
        self.band = Band(nv, self.ld, cfg.compiled)
        self._ab = np.empty(self.size)      # the factor of the current iteration
        jit = self.band.jit
        pband = np.bincount(qp.p_band_f, Px, minlength=self.size)
        band0 = self.band0 = pband.copy() if jit is not None else pband
        self.diag_f = qp.diag_f
        self.dscale = max(float(np.max(np.abs(band0[self.diag_f]))), 1.0)
        band0[self.diag_f] += 1e-13 * self.dscale
        # P x: the compiled band product, or scipy's on the CSR pattern (the same sums)
        self._pband = pband if jit is not None else None
        self._psym = None if jit is not None else qp.psym.matrix_from(Px)
        self.x = np.zeros(nv) if x0 is None else np.array(x0, float)
        zin = None if z0 is None else rs.sg * np.asarray(z0, float)[rs.rows]
        self.rows = FullRows(rs, Ax, h, self.band.jit)
        s0 = self.rows.slack(self.x)                                  # slacks at x0
        # slack in units of x: |G_i (x - x0)| <= (|G_i1|+|G_i2|) max|x - x0|, so a row
        # whose normalised slack at x0 exceeds D + t has slack > t anywhere within D of x0
        self.rn = self.rows.norms()
        self.screening = bool(cfg.screen) and self.mf > cfg.screen_min_rows
        f = self._warm_floor(zin, s0)
        W = self._initial_working_set(s0, zin, f)
        # working rows in column order: the scatters of G_W^T v and of the band then
        # write (nearly) sequentially instead of jumping between the row families
        W = W[np.argsort(rs.C1[W], kind="stable")]
        self.ws = WorkSet(rs, Ax, h, W, self.diag_f, self.ld, nv, jit)
        s = s0[W]
        self.x_ref = self.x.copy()          # where the screening's slacks were taken
        if zin is not None:
            self.s, self.z = np.maximum(s, f), np.maximum(zin[W], f)
        elif not (x0 is None and cfg.least_squares_start and self._least_squares_start()):
            self.s, self.z = np.maximum(s, 1e-4), np.ones(W.size)
        self.qn = max(1.0, float(np.max(np.abs(self.q))) if self.q.size else 1.0)
        self.entry_centring = cfg.cold_entry_centring if x0 is None and z0 is None else 1.0

    def _px(self, x) -> np.ndarray:
        """``P x``."""
        if self._pband is not None:
            return self.band.jit.band_symv(np.empty(self.nv), self._pband, x, self.nv, self.ld)
        return self._psym @ x

    def _least_squares_start(self) -> bool:
        """Mehrotra's starting point (Nocedal & Wright, *Numerical Optimization*, 2nd ed.,
        §14.2 and §16.6; the QP form of CVXOPT's ``coneqp``): ``x`` minimising
        ``1/2 x^T P x + q^T x + 1/2 |G_W x - h_W|^2`` (a banded Cholesky of ``P + G_W^T G_W``),
        ``s = h_W - G_W x``, ``z = -s``, each shifted into the interior by 1.5 times its most
        negative entry, then by half of ``s^T z`` over the other's sum (from ``x = 0, z = 1``
        the first steps are short while ``z`` finds the scale of ``q``).  Sets ``x, s, z``;
        False (nothing set) when the point is not strictly interior or cannot be computed.
        """
        ws = self.ws
        if not ws.m:
            return False
        try:
            L = self._factor(np.ones(ws.m))
            x = self.band.solve(L, ws.gt(ws.h) - self.q)
        except LinAlgError:
            return False
        s = ws.h - ws.g(x)
        z = -s
        s += max(-1.5 * float(np.min(s)), 0.0)
        z += max(-1.5 * float(np.min(z)), 0.0)
        sz, sum_s, sum_z = float(s @ z), float(np.sum(s)), float(np.sum(z))
        if not (sum_s > 0 and sum_z > 0):       # every slack zero: no centring scale
            return False
        s += 0.5 * sz / sum_z
        z += 0.5 * sz / sum_s
        if not (np.all(s > 0) and np.all(z > 0) and np.all(np.isfinite(x))):
            return False
        self.x, self.s, self.z = x, s, z
        return True

    def _warm_floor(self, zin, s0) -> float:
        """The warm start's floor: lower for a warm start that is already nearly optimal
        for this QP (complementarity and violation both tiny), which needs less re-centring."""
        cfg = self.cfg
        f = cfg.warm_floor
        if zin is not None and cfg.floor_adapt is not None and self.mf:
            gap = max(float(np.max(np.maximum(zin, 0.0) * np.abs(s0))), float(np.max(-s0)), 0.0)
            f = min(cfg.warm_floor, max(cfg.floor_adapt * gap, cfg.warm_floor_min))
        return f

    def _initial_working_set(self, s0, zin, f) -> np.ndarray:
        """Rows with a small normalised slack at ``x0`` or at a predicted minimiser, and
        rows with a significant warm-start multiplier; every row without screening."""
        cfg = self.cfg
        if not self.screening:
            return np.arange(self.mf)
        tau = float(cfg.screen_tol)
        keep = s0 / self.rn < tau
        zsig = None
        if zin is not None:
            zmax = float(np.max(zin))
            if zmax > 0:
                act = zin > cfg.z_active * zmax
                keep |= act
                zsig = np.where(act, zin, 0.0)
        # the predicted minimiser: one Newton step on the objective with the warm start's
        # active multipliers held; the slack along x0 -> xp is linear, so the smaller
        # end value decides (skipped for a nearly optimal warm start)
        if cfg.predict and f >= cfg.warm_floor:
            xp = self._predict(zsig)
            if xp is not None:
                keep |= self.rows.slack(xp) < tau * self.rn
        self.excl_min = tau        # every row with s0n < tau is kept: tau bounds the excluded rows'
        self.inW = keep
        return np.flatnonzero(keep)

    def _predict(self, zsig):
        """``x - P^-1 (P x + q + G^T zsig)`` by one banded Cholesky of ``P`` (lightly
        regularised); None if ``P`` cannot be factored."""
        ld, x = self.ld, self.x
        ab = self.band0.copy()
        ab[0::ld] += 1e-9 * self.dscale
        if self.band.factor(ab) != 0:
            return None
        g = self._px(x) + self.q
        if zsig is not None:
            g += self.rows.gt(zsig)
        try:
            dx = self.band.solve(ab, g)
        except LinAlgError:
            return None
        if not np.all(np.isfinite(dx)):
            return None
        return x - dx

    # ---- the iterations ------------------------------------------------------------
    def run(self) -> IPMResult:
        cfg = self.cfg
        status, it = "max_iter", 0
        rp = rd = mu = np.inf
        stall = _Stall()
        while it < cfg.max_iter:
            it += 1
            rd_prev = rd
            rd_v, rp_v, mu, rp, rd = self._residuals()
            # at least one Newton step per solve: x0 returned unchanged would read as a
            # zero step to the SQP's convergence test
            met = rp < cfg.tol_p and rd < cfg.tol_d * self.qn and it > 1
            settled = stall.settled(self, it, rd > rd_prev, met, mu)
            if settled or (met and mu < cfg.tol_mu):
                if settled:                 # the kept iterate's own residuals
                    rd_v, rp_v, mu, rp, rd = self._residuals()
                if self._grow_at_convergence():
                    continue
                status = "solved"
                break
            status = self._newton_step(rd_v, rp_v, mu)
            if status is not None:
                break
            status = "max_iter"
            if self.screening and cfg.grow_every and it % cfg.grow_every == 0:
                self._grow_violated()
        return self._result(status, it, rp, rd, mu)

    def _residuals(self):
        """Dual and primal residual vectors, ``mu`` and the residuals' max norms."""
        x, s, z, ws = self.x, self.s, self.z, self.ws
        rd_v = self._px(x)
        rd_v += self.q
        rd_v += ws.gt(z)
        rp_v = ws.g(x)
        rp_v += s
        rp_v -= ws.h
        mw = s.size
        mu = float(s @ z) / mw if mw else 0.0
        rp = float(np.max(np.abs(rp_v))) if mw else 0.0
        rd = float(np.max(np.abs(rd_v)))
        return rd_v, rp_v, mu, rp, rd

    def _newton_step(self, rd_v, rp_v, mu) -> str | None:
        """One predictor-corrector step; a final status when the iterations must stop."""
        s, z = self.s, self.z
        w = z / s
        try:
            L = self._factor(w)
        except LinAlgError:
            return "numerical_error"
        wrp = w * rp_v
        mw = s.size
        # predictor (affine): rc = s z, so rc / s = z
        dx, ds, dz = self._direction(L, w, wrp, rd_v, z)
        a_aff = min(_step(s, ds), _step(z, dz))
        mu_aff = float((s + a_aff * ds) @ (z + a_aff * dz)) / mw if mw else 0.0
        sigma = (mu_aff / mu) ** 3 if mu > 0 else 0.0
        # corrector: rc = s z + ds dz - sigma mu
        rcs = ds * dz
        rcs -= sigma * mu
        rcs /= s
        rcs += z
        dx, ds, dz = self._direction(L, w, wrp, rd_v, rcs)
        a_p = min(_step(s, ds), _step(z, dz))
        if self.cfg.gondzio and mw:
            dx, ds, dz, a_p = self._gondzio(L, w, dx, ds, dz, a_p, sigma * mu)
        alpha = min(1.0, 0.995 * a_p)
        self.x += alpha * dx
        self.s += alpha * ds
        self.z += alpha * dz
        # a sum is non-finite iff some entry is (one pass instead of isfinite + all)
        if not np.isfinite(float(np.sum(self.x)) + float(np.sum(self.z))):
            return "numerical_error"
        return None

    def _factor(self, w):
        """Banded Cholesky of ``P + G_W^T diag(w) G_W``; if LAPACK finds it not numerically
        positive definite (``w = z / s`` spans many orders near convergence), the diagonal
        is shifted by 1e-12, 1e-10, 1e-8 times its largest entry in turn (a regularised,
        inexact Newton step: the stopping test is on the true residuals)."""
        diag_f, ws, ab = self.diag_f, self.ws, self._ab
        for reg in (0.0, 1e-12, 1e-10, 1e-8):
            self.band.fill(ab, self.band0, ws.bidx, ws.bval, w)
            if reg:
                ab[diag_f] += reg * float(np.max(ab[diag_f]))
            info = self.band.factor(ab)
            if info == 0:
                return ab
        raise LinAlgError(f"band Cholesky info {info}")

    def _direction(self, L, w, wrp, rd_v, rcs, residuals=True):
        """Newton direction for the complementarity target ``s z = rc``, given
        ``rcs = rc / s``; ``ds = -(rc + s dz) / z = -(rcs + dz) / w``.  Without
        ``residuals`` the primal and dual residuals are taken as zero (a centrality
        corrector's direction)."""
        ws = self.ws
        if residuals:
            rhs = ws.gt(wrp - rcs)
            rhs += rd_v
            np.negative(rhs, out=rhs)
        else:
            rhs = ws.gt(rcs)
        dx = self.band.solve(L, rhs)
        dz = ws.g(dx)
        dz *= w
        if residuals:
            dz += wrp
        dz -= rcs
        ds = rcs + dz
        ds /= w
        np.negative(ds, out=ds)
        return dx, ds, dz

    def _gondzio(self, L, w, dx, ds, dz, a_p, smu):
        """Gondzio's multiple centrality correctors (Gondzio 1996; Colombo & Gondzio
        2008): push the complementarity products at a longer trial step into
        ``[0.1, 10] sigma mu``, keeping a corrector while it lengthens the step enough.
        Each costs one banded solve, no new factorisation."""
        s, z = self.s, self.z
        for _ in range(self.cfg.gondzio):
            if a_p >= self.cfg.gondzio_below:
                break
            a_t = min(1.0, 1.5 * a_p + 0.1)
            v = (s + a_t * ds) * (z + a_t * dz)
            t = np.clip(v, 0.1 * smu, 10.0 * smu)
            t -= v
            np.maximum(t, -10.0 * smu, out=t)
            # complementarity target z ds + s dz = t, i.e. rc = -t
            t /= s
            np.negative(t, out=t)
            cx, cs, cz = self._direction(L, w, None, None, t, residuals=False)
            cx += dx
            cs += ds
            cz += dz
            a_c = min(_step(s, cs), _step(z, cz))
            if a_c < a_p + 0.1 * (a_t - a_p):
                break
            dx, ds, dz, a_p = cx, cs, cz, a_c
        return dx, ds, dz, a_p

    # ---- constraint generation -----------------------------------------------------
    def _candidates(self, xc, thr):
        """Excluded rows (full-set indices) whose slack at ``xc`` is below ``thr``
        (normalised), among the rows the a-priori bound cannot rule out."""
        D = float(np.max(np.abs(xc - self.x_ref))) if self.nv else 0.0
        if D + thr < self.excl_min:
            return self.rs.rows[:0], self.h[:0]
        return self.rows.candidates(xc, thr, self.rn, self.inW)

    def _grow(self, add, sl, s_floor, z_floor, mu=None):
        """Append full-set rows ``add`` (slacks ``sl`` at the current x) to the working set;
        a violated row starts with slack ``|violation|`` (a symmetric infeasible start: a
        tiny slack would cap the step length at that row for many iterations)."""
        self.inW[add] = True
        s_new = np.maximum(np.abs(sl), s_floor)
        z_new = np.full(add.size, z_floor) if mu is None else mu / s_new
        self.ws.extend(add)
        self.s, self.z = np.concatenate([self.s, s_new]), np.concatenate([self.z, z_new])

    def _grow_at_convergence(self) -> bool:
        """At the working-set optimum: excluded rows it violates (and the near-active
        ones) join, and the iterations continue from a re-centred point (True)."""
        if not self.screening:
            return False
        cfg = self.cfg
        add, sl = self._candidates(self.x, 0.0)
        if not np.any(sl < -cfg.tol_p * np.maximum(self.rn[add], 1.0)):
            return False
        add, sl = self._candidates(self.x, cfg.screen_tol if cfg.grow_tol is None else float(cfg.grow_tol))
        self.s = np.maximum(self.s, cfg.warm_floor)
        self.z = np.maximum(self.z, cfg.warm_floor)
        self._grow(add, sl, cfg.warm_floor, cfg.warm_floor)
        return True

    def _grow_violated(self) -> None:
        """Inside the iterations: excluded rows the iterate violates join with ``s z`` at mu
        (times ``IPMSettings.cold_entry_centring`` in a solve without a starting point)."""
        add, sl = self._candidates(self.x, 0.0)
        if add.size:
            s, z = self.s, self.z
            mu_now = max(float(s @ z) / s.size if s.size else 1.0, self.cfg.tol_mu)
            self._grow(add, sl, self.cfg.warm_floor, None, mu_now * self.entry_centring)

    def _result(self, status, it, rp, rd, mu) -> IPMResult:
        cfg = self.cfg
        if self.screening and status != "solved":
            # the violation of the rows left out counts in the primal residual
            add, sl = self._candidates(self.x, 0.0)
            if add.size:
                rp = max(rp, float(np.max(-sl)))
        if (status == "max_iter" and rp < 1e3 * cfg.tol_p and rd < 1e3 * cfg.tol_d * self.qn
                and mu < 1e3 * cfg.tol_mu):
            # out of iterations just short of the tolerances: usable, and said so
            ok = True
            if self.screening:
                add, sl = self._candidates(self.x, 0.0)
                ok = not np.any(sl < -1e3 * cfg.tol_p * np.maximum(self.rn[add], 1.0))
            if ok:
                status = "solved_inaccurate"
        # primal-infeasibility symptom: the multipliers diverge while the primal residual stays
        z = self.z
        if status not in _SOLVED and rp > 1e-6 and z.size and np.max(z) > 1e8:
            status = "primal_infeasible"
        ws, rs = self.ws, self.rs
        self.qp._excluded_rows = self.mf - ws.m     # rows never in the working set (0 unscreened)
        zfull = np.bincount(rs.rows[ws.idx], z * rs.sg[ws.idx], minlength=self.qp.m)
        return IPMResult(status, self.x, it, rp, rd, mu, zfull)


class _Stall:
    """The relative complementarity test of a solve whose band solves have reached their
    accuracy.  An exact Newton step shrinks the dual residual by ``1 - alpha``, so its
    growth with the working set unchanged means the solves lose accuracy (``w = z / s``
    spread over many orders): then ``mu < tol_mu max(1, |q|_inf)``, the scaling of the
    dual test, is accepted, but only ``patience`` iterations later, so that a solve that
    still meets the absolute test soon after ends as before; the first iterate that met
    the relative test is kept for it, since the later ones wander."""

    patience = 10

    def __init__(self):
        self.since = None                   # first iteration with a stall
        self.m = -1                         # the working set size at the last call
        self.kept = None                    # (x, s, z) meeting the relative test

    def settled(self, sol, it, rd_grew, met, mu) -> bool:
        """Whether to stop at a relative-test iterate (restored into ``sol``); ``met``:
        the primal and dual tests hold."""
        if sol.s.size != self.m:
            self.m, self.kept, self.since = sol.s.size, None, None
            rd_grew = False
        if rd_grew and self.since is None:
            self.since = it
        if self.since is None:
            return False
        if self.kept is None and met and mu < sol.cfg.tol_mu * sol.qn:
            self.kept = (sol.x.copy(), sol.s.copy(), sol.z.copy())
        if self.kept is None or it < self.since + self.patience:
            return False
        sol.x, sol.s, sol.z = self.kept
        return True


def _step(v, dv):
    """Largest ``a`` in (0, 1/0.995] with ``v + a dv >= 0`` (``v > 0``): the ratio test
    ``min over dv < 0 of -v/dv`` written as ``1 / max(-dv / v)`` (one pass, no mask)."""
    if v.size == 0:
        return 1.0 / 0.995
    m = -float(np.min(dv / v))
    return 1.0 / max(m, 0.995)
