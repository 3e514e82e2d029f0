"""orient_opt.optimize -- smoothing of the rotary (A/C) sequence.

``smooth(SmoothingProblem(...), backend="osqp"|"casadi") -> SmoothingResult``; see
:mod:`orient_opt.optimize.problem` for the objective and the constraints,
:mod:`orient_opt.optimize.osqp_backend` for the sequential QP and
:mod:`orient_opt.optimize.casadi_backend` for the exact NLP.  Solvers are imported
lazily.
"""

from .problem import (
    DEFAULT_MAX_DEVIATION_DEG,
    AxisHalfSpace,
    HalfSpaces,
    SmoothingProblem,
    SmoothingResult,
    SmoothingWeights,
    lead_tilt_halfspaces,
    rate_limits,
)
from .registry import available_backends, get_backend, register_backend, smooth
from .terms import rotary_derivative
from .verify import verify

__all__ = [
    "AxisHalfSpace",
    "HalfSpaces",
    "SmoothingProblem",
    "SmoothingResult",
    "SmoothingWeights",
    "DEFAULT_MAX_DEVIATION_DEG",
    "rate_limits",
    "lead_tilt_halfspaces",
    "smooth",
    "available_backends",
    "get_backend",
    "register_backend",
    "rotary_derivative",
    "verify",
]
