"""``banded-ipm`` backend: the same sequential QP as the ``osqp`` backend (same
linearisation, rotating inner polygon, exact verification), with each QP solved by
the banded interior-point method of :mod:`orient_opt.optimize.ipm` instead of
OSQP's ADMM.  Robust to the stiff jerk terms and O(N) per iteration; OSQP is still
used for infeasibility certificates.
"""

from __future__ import annotations

from . import osqp_backend

__all__ = ["solve"]


def solve(problem, *, initial=None, options=None):
    """Smooth ``problem`` (see :func:`orient_opt.optimize.osqp_backend.solve`)."""
    opt = {"qp_solver": "ipm", "banded_start": False}
    opt.update(options or {})
    return osqp_backend.solve(problem, initial=initial, options=opt, backend_name="banded-ipm")
