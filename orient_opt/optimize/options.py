"""Options of the sequential QP and of its QP engines, one frozen dataclass per concern.

:class:`SQPOptions` holds the driver's settings and one nested dataclass per concern:
:class:`ModelOptions` (the QP's assembly), :class:`CoarseOptions` (the coarse-to-fine
start), :class:`IPMOptions` and :class:`OSQPOptions` (the two QP engines);
:class:`CasadiOptions` are the exact NLP backend's.  Each
default is the field's default here and nowhere else; a backend's preset is an
:class:`SQPOptions` value (e.g. the ``osqp`` backend's ``engine="osqp",
banded_start=True``).  Every field is validated on construction; a wrong value raises
:class:`~orient_opt.errors.OptimizerError` naming the option, what was received and
what is expected.

Overrides are given as a mapping of field names, nested for the concerns::

    smooth(problem, options={"max_sqp": 10, "coarse": {"factor": 0}, "ipm": {"warm_start": False}})
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Any, Mapping

from ..errors import OptimizerError
from .verification import DEFAULT_TOL

__all__ = ["SQPOptions", "ModelOptions", "CoarseOptions", "IPMOptions", "OSQPOptions", "CasadiOptions",
           "with_overrides"]


# ---- validation rules: each returns the converted value or raises ---------------------
def _fail(path, expected, value):
    raise OptimizerError(f"options.{path} must be {expected}; received {value!r}")


def _number(lo=None, hi=None, *, lo_open=False, none=False):
    def rule(path, v):
        if v is None and none:
            return None
        if isinstance(v, bool):
            _fail(path, "a number", v)
        try:
            f = float(v)
        except (TypeError, ValueError):
            _fail(path, "a number", v)
        bad = math.isnan(f) or (lo is not None and (f <= lo if lo_open else f < lo)) or \
            (hi is not None and f > hi)
        if bad:
            rng = f"{'>' if lo_open else '>='} {lo:g}" if lo is not None else ""
            rng += (" and " if rng and hi is not None else "") + (f"<= {hi:g}" if hi is not None else "")
            _fail(path, f"a number {rng}".strip() + (" or None" if none else ""), v)
        return f
    return rule


def _integer(lo):
    def rule(path, v):
        try:
            i = operator.index(v)
        except TypeError:
            i = None
        if i is None or isinstance(v, bool) or i < lo:
            _fail(path, f"an integer >= {lo}", v)
        return i
    return rule


def _flag(path, v):
    if not isinstance(v, bool):
        _fail(path, "True or False", v)
    return v


def _choice(*choices):
    def rule(path, v):
        if v not in choices:
            _fail(path, " or ".join(repr(c) for c in choices), v)
        return v
    return rule


def _validate(obj, prefix: str, rules: dict) -> None:
    for name, rule in rules.items():
        path = f"{prefix}{name}"
        object.__setattr__(obj, name, rule(path, getattr(obj, name)))


# ---- the concerns ----------------------------------------------------------------------
@dataclass(frozen=True)
class ModelOptions:
    """How the QP models the problem at an iterate (:class:`~orient_opt.optimize.assembly.QPAssembly`).

    Parameters
    ----------
    facets : int
        Facets of the fixed regular polygon around the deviation cone (>= 3).
    cone_model : {"tangent", "inner"}
        ``"tangent"``: the circumscribed polygon plus the tangent cut at the current
        deviation direction (exact at convergence); ``"inner"``: a fixed inscribed
        polygon (conservative, optimum off by the polygon's radial error).
    objective_scale : float
        Extra factor on the internal ``N / sin^2(theta)`` objective scaling.
    newton : bool
        Second-order deviation and half-space terms, else Gauss-Newton.
    """

    facets: int = 4
    cone_model: str = "tangent"
    objective_scale: float = 1e-3
    newton: bool = True

    def __post_init__(self):
        _validate(self, "model.", {"facets": _integer(3), "cone_model": _choice("tangent", "inner"),
                                   "objective_scale": _number(0.0, lo_open=True), "newton": _flag})


@dataclass(frozen=True)
class CoarseOptions:
    """The coarse-to-fine start (:mod:`~orient_opt.optimize.coarse`).

    Parameters
    ----------
    factor : int
        Keep every ``factor``-th pose of each segment on the coarse level (0: off).
    min_poses : int
        Only problems with at least this many poses get a coarse level.
    max_step : float
        ... and only while the coarse level's median step is at most this many length
        scales of the weights.
    """

    factor: int = 8
    min_poses: int = 500
    max_step: float = 8.0

    def __post_init__(self):
        _validate(self, "coarse.", {"factor": _integer(0), "min_poses": _integer(0),
                                    "max_step": _number(0.0, lo_open=True)})


@dataclass(frozen=True)
class IPMOptions:
    """The banded interior-point engine (:mod:`~orient_opt.optimize.engines.ipm_engine`).

    Parameters
    ----------
    margin : float
        Constraint tightening (rad) against the engine's primal tolerance.
    step_tol : float
        SQP step (rad) below which the SQP has converged.
    warm_start : bool
        Duals warm-started from the previous SQP iterate's QP.
    osqp_rescue : bool
        A QP the interior-point method fails on goes to OSQP (certificate or solution).
    rescue_time_s : float
        OSQP's time limit on such a QP.
    loose_tol_p, loose_tol_d, loose_tol_mu : float
        Interior-point tolerances of the early, long-step QPs of the inexact SQP.
    """

    margin: float = 1e-8
    step_tol: float = 1e-8
    warm_start: bool = True
    osqp_rescue: bool = True
    rescue_time_s: float = 5.0
    loose_tol_p: float = 1e-6
    loose_tol_d: float = 1e-4
    loose_tol_mu: float = 1e-7

    def __post_init__(self):
        pos = _number(0.0, lo_open=True)
        _validate(self, "ipm.", {"margin": _number(0.0), "step_tol": pos, "warm_start": _flag,
                                 "osqp_rescue": _flag, "rescue_time_s": pos, "loose_tol_p": pos,
                                 "loose_tol_d": pos, "loose_tol_mu": pos})

    @property
    def loose_tolerances(self) -> dict:
        """Keyword tolerances of :meth:`orient_opt.optimize.ipm.BandedQP.solve` for a loose solve."""
        return {"tol_p": self.loose_tol_p, "tol_d": self.loose_tol_d, "tol_mu": self.loose_tol_mu}


@dataclass(frozen=True)
class OSQPOptions:
    """The OSQP engine (:mod:`~orient_opt.optimize.engines.osqp_engine`).

    Parameters
    ----------
    margin, step_tol : float
        As in :class:`IPMOptions`, for OSQP's looser primal tolerance.
    eps_abs, eps_rel, max_iter, polishing, adaptive_rho, time_limit, verbose, scaling, rho
        OSQP settings (``time_limit`` in s per QP); relative tolerances are off because
        they mean little with the stiff jerk terms.
    stall_chunk : int
        Check every this many ADMM iterations whether the residuals' decrease projects
        past ``max_iter`` and stop early if so (0: no check).
    """

    margin: float = 2e-6
    step_tol: float = 1e-6
    eps_abs: float = 1e-6
    eps_rel: float = 0.0
    max_iter: int = 20000
    polishing: bool = False
    adaptive_rho: bool = True
    time_limit: float = 1e10
    verbose: bool = False
    scaling: int = 10
    rho: float = 0.1
    stall_chunk: int = 1000

    def __post_init__(self):
        pos = _number(0.0, lo_open=True)
        _validate(self, "osqp.", {"margin": _number(0.0), "step_tol": pos, "eps_abs": _number(0.0),
                                  "eps_rel": _number(0.0), "max_iter": _integer(1), "polishing": _flag,
                                  "adaptive_rho": _flag, "time_limit": pos, "verbose": _flag,
                                  "scaling": _integer(0), "rho": pos, "stall_chunk": _integer(0)})

    def settings(self, **changes) -> dict:
        """OSQP's setup keywords (``changes`` applied)."""
        out = {k: getattr(self, k) for k in ("eps_abs", "eps_rel", "max_iter", "polishing", "adaptive_rho",
                                             "time_limit", "verbose", "scaling", "rho")}
        out.update(changes)
        return out


@dataclass(frozen=True)
class SQPOptions:
    """The sequential QP (:mod:`~orient_opt.optimize.sqp`) and, nested, its concerns.

    Parameters
    ----------
    engine : {"ipm", "osqp"}
        QP engine the SQP starts with.
    max_sqp : int
        SQP iterations; each shrink round allows ``max(max_sqp // 4, 2)`` more.
    shrink_rounds : int
        Extra rounds tightening the poses that fail the exact verification.
    objective_tol, objective_step : float
        Converged when the objective changes by less than ``objective_tol`` (relative)
        over three steps below ``objective_step`` (rad) ...
    superlinear_step : float
        ... or a step below this (rad) is 100 times shorter than the one before ...
        (or, third test, below the engine's ``step_tol``) ...
    stall_iterations : int
        ... or (fourth test) this many consecutive steps below ``superlinear_step`` make
        no new smallest step: the iterate moves only by the QPs' own accuracy, which
        poses a few hundredths of a mm apart (smoothness curvature ~1e13 times the
        deviation's) hold above ``step_tol``.  0: off.
    trust_region : float or None
        Largest change of a joint per SQP step (rad); None: off.
    verify_tol : float
        Tolerance of the exact verification of the result.
    banded_start : bool
        Start from the unconstrained banded solution pulled into the cone.
    hessian : {"exact", "projected"}
        With the interior-point engine, the second-order blocks are used as they are
        once the step is below ``exact_below`` (and the QP solved again with them
        projected onto PSD if it fails); ``"projected"``: always projected.
    exact_below, cone_curvature_below : float
        Steps (rad) below which the exact blocks, then also the cone cut's curvature
        through the axis map, enter the QP.
    jump_factor : float
        A step with the cut curvature this much longer than the previous one is
        rejected and the QP solved again without it.
    fallback_ipm : bool
        An OSQP solve that stalls hands the remaining QPs to the interior-point engine.
    restorations : int
        Infeasible QPs after the first met by pulling the iterate into the cone.
    inexact_qp : float
        Loose interior-point tolerances while the SQP step exceeds this (rad; 0: off).
    model, coarse, ipm, osqp
        The nested concerns.
    """

    engine: str = "ipm"
    max_sqp: int = 40
    shrink_rounds: int = 4
    objective_tol: float = 1e-7
    objective_step: float = 1e-3
    superlinear_step: float = 1e-5
    stall_iterations: int = 5
    trust_region: float | None = None
    verify_tol: float = DEFAULT_TOL
    banded_start: bool = False
    hessian: str = "exact"
    exact_below: float = 0.1
    cone_curvature_below: float = 0.03
    jump_factor: float = 10.0
    fallback_ipm: bool = True
    restorations: int = 3
    inexact_qp: float = 1e-2
    model: ModelOptions = field(default_factory=ModelOptions)
    coarse: CoarseOptions = field(default_factory=CoarseOptions)
    ipm: IPMOptions = field(default_factory=IPMOptions)
    osqp: OSQPOptions = field(default_factory=OSQPOptions)

    def __post_init__(self):
        nonneg = _number(0.0)
        _validate(self, "", {
            "engine": _choice("ipm", "osqp"), "max_sqp": _integer(1), "shrink_rounds": _integer(0),
            "objective_tol": nonneg, "objective_step": nonneg, "superlinear_step": nonneg,
            "stall_iterations": _integer(0),
            "trust_region": _number(0.0, lo_open=True, none=True), "verify_tol": nonneg,
            "banded_start": _flag, "hessian": _choice("exact", "projected"), "exact_below": nonneg,
            "cone_curvature_below": nonneg, "jump_factor": _number(1.0), "fallback_ipm": _flag,
            "restorations": _integer(0), "inexact_qp": nonneg})
        for name, cls in (("model", ModelOptions), ("coarse", CoarseOptions), ("ipm", IPMOptions),
                          ("osqp", OSQPOptions)):
            if not isinstance(getattr(self, name), cls):
                _fail(name, f"a {cls.__name__} (or a mapping of its fields)", getattr(self, name))

    @property
    def engine_options(self) -> IPMOptions | OSQPOptions:
        """The options of the engine the SQP starts with."""
        return self.ipm if self.engine == "ipm" else self.osqp

    @property
    def margin(self) -> float:
        """Constraint tightening: the starting engine's."""
        return self.engine_options.margin

    @property
    def step_tol(self) -> float:
        """SQP step tolerance: the starting engine's."""
        return self.engine_options.step_tol

    @property
    def exact_hessian(self) -> bool:
        """Whether the exact second-order blocks may be used (interior-point engine only:
        OSQP needs a convex P)."""
        return self.hessian == "exact" and self.engine == "ipm"


@dataclass(frozen=True)
class CasadiOptions:
    """Options of the ``casadi`` backend.

    Parameters
    ----------
    warm_start : {"osqp", "nominal"}
        Start IPOPT from the sequential QP's solution (``"osqp"``: the ``osqp``
        backend with ``osqp_options``) or from the nominal joints.
    osqp_options : SQPOptions or mapping, optional
        Options (or overrides) of the warm-start QP.
    tol, constr_viol_tol, max_iter, max_wall_time, print_level, linear_solver
        IPOPT settings (``max_wall_time`` in s).
    margin : float
        Cone and half-space tightening (rad) against IPOPT's tolerance.
    verify_tol : float
        Tolerance of the exact verification of the result.
    interior_pull : float
        The start is moved this fraction toward the nominal (IPOPT stalls when started
        exactly on the boundary of the active constraints, as the QP optimum is).
    """

    warm_start: str = "osqp"
    osqp_options: Any = None
    tol: float = 1e-10
    constr_viol_tol: float = 1e-10
    max_iter: int = 3000
    max_wall_time: float = 600.0
    margin: float = 1e-8
    verify_tol: float = DEFAULT_TOL
    print_level: int = 0
    linear_solver: str = "mumps"
    interior_pull: float = 1e-2

    def __post_init__(self):
        pos = _number(0.0, lo_open=True)
        _validate(self, "", {"warm_start": _choice("osqp", "nominal"), "tol": pos, "constr_viol_tol": pos,
                             "max_iter": _integer(1), "max_wall_time": pos, "margin": _number(0.0),
                             "verify_tol": _number(0.0), "print_level": _integer(0),
                             "interior_pull": _number(0.0, 1.0)})


def with_overrides(base, overrides: Any, path: str = ""):
    """``base`` (an options dataclass) with ``overrides`` applied.

    ``overrides`` is None (``base`` unchanged), an instance of ``base``'s class
    (returned as is) or a mapping of field names; a nested concern takes a mapping of
    its own fields or an instance.  An unknown name raises
    :class:`~orient_opt.errors.OptimizerError` listing the known ones.
    """
    if overrides is None:
        return base
    if isinstance(overrides, type(base)):
        return overrides
    if not isinstance(overrides, Mapping):
        raise OptimizerError(f"options{'.' + path if path else ''} must be a {type(base).__name__} or a "
                             f"mapping of its fields; received {type(overrides).__name__}")
    known = {f.name for f in fields(base)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        where = f"options.{path}" if path else "options"
        raise OptimizerError(f"{where}: unknown key(s) {unknown}; known: {sorted(known)}")
    changes = {}
    for name, value in overrides.items():
        current = getattr(base, name)
        if is_dataclass(current) and not isinstance(value, type(current)):
            value = with_overrides(current, value, f"{path}.{name}" if path else name)
        changes[name] = value
    return replace(base, **changes)
