"""The objective's weights and the deviation cone's default: the one source of both.

No optimizer code here, so that the job-file schema (:mod:`orient_opt.job`) can take
its defaults from this module without importing the optimizer.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from .._validate import positive
from ..errors import OptimizerError

__all__ = ["SmoothingWeights", "DEFAULT_MAX_DEVIATION_DEG"]

#: Default half-angle of the deviation cone, degrees.
DEFAULT_MAX_DEVIATION_DEG = 15.0


@dataclass(frozen=True)
class SmoothingWeights:
    """Dimensionless weights of the objective terms (see :mod:`orient_opt.optimize.problem`).

    Parameters
    ----------
    deviation : float
        Weight of the arc-length mean squared axis deviation (rad^2).
    velocity, acceleration, jerk : float
        Weights of the arc-length mean of ``(l d^k r/ds^k)^2``, k = 1, 2, 3.
    length_scale : float
        ``l`` in mm: the reference length that makes the derivative terms
        dimensionless (rad per ``l`` mm).  The stiffness of the QP grows like
        ``w_k (2 l / h)^(2k)`` (h the pose spacing), which is what first-order QP
        solvers struggle with.
    """

    deviation: float = 1.0
    velocity: float = 10.0
    acceleration: float = 0.0
    jerk: float = 10.0
    length_scale: float = 4.0

    def __post_init__(self):
        for f in fields(self):       # the weights >= 0, the length scale > 0
            scale = f.name == "length_scale"
            object.__setattr__(self, f.name, positive(f"weights.{f.name}", getattr(self, f.name),
                                                      allow_zero=not scale, unit="mm" if scale else "",
                                                      error=OptimizerError))
        if self.deviation == 0 and self.smoothness == (0.0, 0.0, 0.0):
            raise OptimizerError("weights: at least one of deviation, velocity, acceleration, jerk "
                                 "must be > 0; received all zero")

    @property
    def smoothness(self) -> tuple[float, float, float]:
        """``(velocity, acceleration, jerk)``."""
        return (self.velocity, self.acceleration, self.jerk)

    @property
    def order(self) -> int:
        """Highest difference order with a positive weight (0 if none)."""
        ks = [k for k, w in enumerate(self.smoothness, start=1) if w > 0]
        return max(ks) if ks else 0
