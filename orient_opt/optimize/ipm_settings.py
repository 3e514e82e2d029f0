"""Settings and result of the banded interior-point method (:class:`~orient_opt.optimize.ipm.BandedQP`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["IPMSettings", "IPMResult", "DEFAULT_SETTINGS"]


@dataclass(frozen=True)
class IPMSettings:
    """Settings of :meth:`BandedQP.solve`.

    Parameters
    ----------
    tol_p, tol_d, tol_mu : float
        Stopping: max primal residual, max dual residual relative to ``max(1, |q|_inf)``,
        mean complementarity (absolute; relative to ``max(1, |q|_inf)`` too from ten
        iterations after the dual residual has grown between two iterations with the
        same working set, which an exact Newton step cannot do: the band solves have then
        reached their accuracy; see ``ipm_solve._Stall``).
    max_iter : int
    warm_floor : float
        Floor of the warm start's slacks and multipliers ...
    floor_adapt, warm_floor_min : float
        ... lowered to ``floor_adapt`` times the warm start's complementarity gap (or
        violation) when that is smaller, not below ``warm_floor_min``.
    screen : bool
        Working-set screening, for more than ``screen_min_rows`` inequality rows.
    screen_tol : float
        Normalised slack below which a row is in the working set from the start.
    grow_tol : float or None
        Normalised slack below which rows join when excluded rows are violated at
        convergence (None: ``screen_tol``).
    z_active : float
        Relative warm-start multiplier counted as active.
    grow_every : int
        Check the excluded rows every this many iterations (0: only at convergence).
    predict : bool
        Screen also at a predicted minimiser.
    least_squares_start : bool
        Without a starting point (``x0`` and ``z0`` both None), start at Mehrotra's
        least-squares point (:meth:`Solve._least_squares_start`) instead of ``x = 0``,
        ``z = 1``.
    gondzio : int
        At most this many Gondzio centrality correctors per iteration, tried only when
        the Mehrotra step length is below ``gondzio_below`` (off by default: they do not
        pay for their solves on the smoothing QPs).
    cold_entry_centring : float
        In a solve without a starting point (``x0`` and ``z0`` both None), rows that join
        the working set inside the iterations (violated by the iterate) start with
        ``s z`` at this fraction of the current ``mu`` instead of ``mu``: far from the
        optimum most of them are violated only on the way there, and a central multiplier
        on them caps the dual step for many iterations.  1.0: as with a starting point.
    compiled : bool
        Factorise and solve with the compiled band kernels when numba is installed
        (:mod:`~orient_opt.optimize._ipm_band`; the same arithmetic as LAPACK's), else
        with LAPACK.
    """

    tol_p: float = 1e-9
    tol_d: float = 1e-7
    tol_mu: float = 1e-11
    max_iter: int = 80
    warm_floor: float = 1e-3
    screen: bool = True
    screen_tol: float = 0.05
    screen_min_rows: int = 2000
    grow_tol: float | None = None
    z_active: float = 1e-6
    grow_every: int = 2
    predict: bool = True
    floor_adapt: float | None = 10.0
    warm_floor_min: float = 1e-6
    least_squares_start: bool = True
    gondzio: int = 0
    gondzio_below: float = 1.0 / 0.995
    cold_entry_centring: float = 0.2
    compiled: bool = True


#: The default settings.
DEFAULT_SETTINGS = IPMSettings()


@dataclass(eq=False)
class IPMResult:
    """The outcome of :meth:`BandedQP.solve`.

    Attributes
    ----------
    status : str
        ``"solved"``; ``"solved_inaccurate"`` (out of iterations within 1e3 times the
        tolerances); ``"max_iter"``, ``"primal_infeasible"``, ``"numerical_error"``.
    x : (nv,) float
    iterations : int
        All interior-point iterations of the call.
    primal_residual, dual_residual, mu : float
    z : (m,) float
        Signed multipliers per row of ``A`` (positive at the upper bound, negative at
        the lower; zero for rows with both bounds infinite and for rows left out of the
        working set), so that ``P x + q + A^T z = 0`` at the optimum.
    """

    status: str
    x: np.ndarray
    iterations: int
    primal_residual: float
    dual_residual: float
    mu: float
    z: np.ndarray
