"""The sequential QP behind the ``banded-ipm`` and ``osqp`` backends.

Each iteration linearises the problem at the iterate (:class:`~.assembly.QPAssembly`),
solves the QP with an engine (:mod:`~.engines`) and takes the full step; the SQP has
converged when the step is below the engine's ``step_tol``, or a small step is 100
times shorter than the one before (superlinear convergence), or the objective has
stopped changing over three small steps, or the small steps have stopped shrinking
(the QPs' own accuracy is reached) -- and the exact verification then passes.
Poses whose exact cone or half-space is still violated (the linearisation error left
at the fixed point) get their bounds tightened and the SQP goes on.  An infeasible QP
away from the start is first met by pulling the iterate into the cone (restoration);
a certificate that survives is reported as the problem's infeasibility.  Without a
caller's start, the problem is solved from the coarse-to-fine pyramid
(:mod:`~.coarse`); a level that ends non-optimal from its coarse start is solved
again from the standard start.  The model, its second-order terms and the reasons
for each rule are in ARCHITECTURE.md (optimizer section).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .assembly import EXACT, EXACT_WITH_CUT, PROJECTED, QPAssembly
from .coarse import pyramid, start_from_coarse
from .engines import make_engine
from .ipm import single_thread_blas
from .options import SQPOptions
from .problem import SmoothingProblem, SmoothingResult
from .start import banded_start, pull_into_cone
from .terms import objective_terms, squared_deviation
from .verification import verify

__all__ = ["solve"]

_FAILED = ("dual_infeasible", "non_convex", "error", "numerical_error")


@dataclass(frozen=True, eq=False)
class Start:
    """Where one level's SQP starts: ``joints`` (None: the nominal, or the banded start),
    ``warm`` for a caller's start (its QPs are not loosened), and the coarse level
    below it: its ``info`` (reported), its ``result``, its pose indices and time."""

    joints: np.ndarray | None = None
    warm: bool = False
    coarse_info: dict | None = None
    coarse_result: SmoothingResult | None = None
    coarse_idx: np.ndarray | None = None
    coarse_time_s: float = 0.0


@dataclass(frozen=True)
class Stop:
    """How an SQP run ended: ``status`` and ``reason`` (final unless ``converged``,
    which the exact verification turns into optimal or a violation)."""

    status: str
    reason: str = ""
    offending: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    converged: bool = False


@dataclass(eq=False)
class SQPState:
    """The mutable state of one SQP run."""

    asm: QPAssembly
    lin: object                 # Linearisation of the current iterate
    engine: object
    qp: object                  # the QP the next iteration solves
    x_ws: np.ndarray            # the engine's starting point
    f_prev: float
    loose: bool                 # the next QP may be solved inexactly
    it: int = 0
    step_prev: float = np.inf
    step_min: float = np.inf
    flat: int = 0               # consecutive small steps without objective change
    stalled: int = 0            # consecutive small steps without a new smallest step
    qp_model: int = PROJECTED   # second-order model of the QP just loaded ...
    model_cap: int = EXACT_WITH_CUT   # ... and the most the step-jump guard still allows
    y_qp: np.ndarray | None = None
    restorations: int = 0
    shrink_round: int = 0
    inner_iters: int = 0
    convexified: int = 0
    fallback_at: int | None = None
    fallback_why: str = ""
    history: list = field(default_factory=list)


# ---------------------------------------------------------------------------------------
def solve(problem: SmoothingProblem, *, initial: np.ndarray | None = None,
          options: SQPOptions = SQPOptions(), backend_name: str = "banded-ipm") -> SmoothingResult:
    """Smooth ``problem`` with the sequential QP.

    Parameters
    ----------
    problem : SmoothingProblem
    initial : (N, 2) float, optional
        Starting iterate (e.g. a previous result's joints); default: the coarse-to-fine
        start, else the nominal.
    options : SQPOptions
    backend_name : str
        Reported as the result's ``backend``.

    Returns
    -------
    SmoothingResult
        Infeasibility is a status, never an exception.
    """
    with single_thread_blas():      # small banded LAPACK calls: one thread is fastest
        if initial is not None:
            return _run(problem, Start(joints=initial, warm=True), options, backend_name)
        return _solve_pyramid(problem, options, backend_name)


def _solve_pyramid(problem, opts: SQPOptions, name: str) -> SmoothingResult:
    """Solve the coarse levels below ``problem`` coarsest first, each starting the next."""
    levels = pyramid(problem, opts.coarse)
    problems = [problem] + [lv.problem for lv in levels if not lv.skipped]
    # a coarse failure only means the standard start above it: no OSQP rescue there
    coarse_opts = replace(opts, ipm=replace(opts.ipm, osqp_rescue=False))
    below, wall_below = None, 0.0
    for j in reversed(range(len(problems))):
        level = levels[j] if j < len(levels) else None
        start = _level_start(problems[j], level, below, wall_below)
        t = time.perf_counter()
        below = _solve_level(problems[j], start, opts if j == 0 else coarse_opts, name)
        wall_below = start.coarse_time_s + time.perf_counter() - t
    return below


def _level_start(problem, level, below: SmoothingResult | None, wall_below: float) -> Start:
    """The start of ``problem`` from its coarse ``level`` solved as ``below`` (in
    ``wall_below`` s, levels under it included)."""
    if level is None:
        return Start()
    if level.skipped:
        return Start(coarse_info=dict(level.info))
    info = {**level.info, "status": below.status, "iterations": below.iterations,
            "qp_iterations": below.solver_info.get("qp_iterations"),
            "time_s": level.info["time_s"] + wall_below, "nested": below.solver_info.get("coarse_start")}
    joints = start_from_coarse(problem, level, below.joints) if below.status == "optimal" else None
    return Start(joints=joints, coarse_info=info, coarse_result=below, coarse_idx=level.idx,
                 coarse_time_s=info["time_s"])


def _solve_level(problem, start: Start, opts: SQPOptions, name: str) -> SmoothingResult:
    """One level: the SQP from ``start`` and, if it ends non-optimal after an optimal
    coarse start, again from the standard start (a QP linearised far from the nominal
    can be infeasible, or too hard, when the problem is not)."""
    res = _run(problem, start, opts, name)
    coarse = start.coarse_result
    if res.ok or coarse is None or coarse.status != "optimal" or res.iterations < 1:
        return res
    retry = _run(problem, Start(), opts, name)
    first = {"reason": res.reason, "coarse_start": start.coarse_info, "solve_time_s": res.solve_time_s,
             "sqp_iterations": res.iterations}
    return replace(retry, solve_time_s=retry.solve_time_s + res.solve_time_s,
                   solver_info={**retry.solver_info, "retried_after": first})


def _run(problem, start: Start, opts: SQPOptions, name: str) -> SmoothingResult:
    """One SQP run from ``start``."""
    t0 = time.perf_counter()
    asm = QPAssembly(problem, opts.model, opts.margin)
    state = _initial_state(asm, start, opts)
    build_time = time.perf_counter() - t0
    t1 = time.perf_counter()
    stop = _precheck(asm, start, opts)
    while stop is None:
        stop = _iterate(state, opts)
    solve_time = time.perf_counter() - t1 + start.coarse_time_s
    return _result(state, stop, opts, name, build_time, solve_time, start.coarse_info)


def _initial_state(asm: QPAssembly, start: Start, opts: SQPOptions) -> SQPState:
    pb = asm.problem
    r = pb.rotary_nominal.copy() if start.joints is None else np.asarray(start.joints, float).reshape(pb.n, 2)
    lin = asm.linearise(np.clip(r, pb.rotary_min, pb.rotary_max))
    if start.joints is None and opts.banded_start:
        lin = asm.linearise(banded_start(asm, lin, EXACT if opts.exact_hessian else PROJECTED))
    engine = make_engine(opts.engine, asm.structure, opts)
    # the first QP from the nominal or a coarse level's interpolation takes a long step:
    # loose tolerances; a caller's start may already be optimal
    loose = bool(opts.engine == "ipm" and opts.inexact_qp and not start.warm)
    return SQPState(asm=asm, lin=lin, engine=engine, qp=asm.values(lin, PROJECTED, trust=opts.trust_region),
                    x_ws=(lin.r - pb.rotary_nominal).reshape(-1), f_prev=_objective(asm, lin), loose=loose)


def _precheck(asm: QPAssembly, start: Start, opts: SQPOptions) -> Stop | None:
    """Infeasibility known before any QP: a half-space whose offset exceeds ``|n|`` (the
    largest ``n . a`` of a unit axis), or an infeasible coarse level (a relaxation)."""
    hs = asm.problem.halfspaces
    unreach = np.flatnonzero(hs.offset > asm.hs_reach + opts.verify_tol)
    if unreach.size:
        off = np.unique(hs.pose[unreach])
        return Stop("infeasible", (
            f"no joints satisfy the constraints (halfspace): {unreach.size} half-space(s) ask "
            f"n . a >= offset > |n| (by up to {float(np.max(hs.offset[unreach] - asm.hs_reach[unreach])):.3g}) "
            f"at {off.size} pose(s) {_poses(off)}"), off)
    coarse = start.coarse_result
    if coarse is not None and coarse.status == "infeasible":
        off = start.coarse_idx[coarse.offending_poses]
        return Stop("infeasible", (
            f"no joints satisfy the constraints at {off.size} pose(s) {_poses(off)}, found on the "
            f"{opts.coarse.factor}x subsampled problem (a relaxation of this one; its pose numbers): "
            f"{coarse.reason}"), off)
    return None


def _poses(p: np.ndarray) -> str:
    return f"{p[:20].tolist()}" + (" ..." if p.size > 20 else "")


def _max_total(opts: SQPOptions) -> int:
    return opts.max_sqp + opts.shrink_rounds * max(opts.max_sqp // 4, 2)


def _iterate(state: SQPState, opts: SQPOptions) -> Stop | None:
    """One SQP iteration; a :class:`Stop` when the run ends."""
    state.it += 1
    sol = _solve_qp(state, opts)
    st, it = sol.status, state.it
    if st == "primal_infeasible":
        return _on_infeasible(state, sol, opts)
    if st in _FAILED:
        return Stop("solver_error", f"QP solver returned {st} at SQP iteration {it}")
    x = np.asarray(sol.x, float)
    state.x_ws = x
    if not np.all(np.isfinite(x)):
        return Stop("solver_error", f"OSQP returned non-finite values ({st})")
    pb = state.asm.problem
    r_new = pb.rotary_nominal + x.reshape(pb.n, 2)
    step = float(np.max(np.abs(r_new - state.lin.r)))
    state.history[-1]["step"] = step
    if _reject_jump(state, step, opts):
        return None
    state.lin = state.asm.linearise(r_new)
    if st in ("max_iter", "time_limit"):
        return Stop("max_iter", f"QP solver stopped ({st}) at SQP iteration {it}")
    if _converged(state, step, opts):
        return Stop("max_iter", converged=True)
    if it >= _max_total(opts):
        return Stop("max_iter", f"SQP did not converge in {it} iterations (last step {step:.3g} rad > "
                                f"step_tol {opts.step_tol:g})")
    _next_qp(state, sol, step, opts)
    return None


def _solve_qp(state: SQPState, opts: SQPOptions):
    """Solve the loaded QP; an OSQP solve that stalls hands this QP and the rest to the
    interior-point engine (ADMM stalls on the stiff, jerk-dominated QPs)."""
    sol = state.engine.solve(state.qp, state.x_ws, loose=state.loose)
    if sol.status in ("max_iter", "time_limit") and state.engine.name == "osqp" and opts.fallback_ipm:
        it = state.it
        state.fallback_at = it
        state.fallback_why = (f"OSQP stalled at SQP iteration {it} (after {sol.iterations} ADMM iterations "
                              f"its residuals' decrease projected past max_iter {opts.osqp.max_iter})"
                              if sol.stalled else f"OSQP reached {sol.status} at SQP iteration {it}")
        state.inner_iters += sol.iterations
        state.engine = make_engine("ipm", state.asm.structure, opts)
        sol = state.engine.solve(state.qp, state.x_ws, loose=state.loose)
    state.inner_iters += sol.iterations
    state.convexified += int(sol.convexified)
    state.history.append({"qp_status": sol.status, "qp_iter": sol.iterations, "qp_time_s": sol.time_s})
    return sol


def _on_infeasible(state: SQPState, sol, opts: SQPOptions) -> Stop | None:
    """An infeasible QP: restored (None) when its certificate needs linearised rows away
    from the start, else the problem's infeasibility."""
    asm = state.asm
    cert = np.asarray(sol.certificate, float)
    big = np.flatnonzero(np.abs(cert) > 1e-4 * max(np.max(np.abs(cert)), 1e-300))
    offending = asm.rows_to_poses(big)
    fams = asm.row_families(big)
    if {"deviation_cone", "halfspace"} & set(fams) and state.it > 1 and state.restorations < opts.restorations:
        # the linearisation at this iterate may be what is infeasible (at the pole the
        # linearised axis moves along one line): pull the poses back into the cone
        state.restorations += 1
        state.history[-1]["restoration"] = offending[:20].tolist()
        pb = asm.problem
        r = np.clip(pull_into_cone(pb, state.lin.r, 0.9, rounds=8), pb.rotary_min, pb.rotary_max)
        state.lin = asm.linearise(r)
        state.x_ws = (state.lin.r - pb.rotary_nominal).reshape(-1)
        state.qp_model = PROJECTED
        _load(state, PROJECTED, None, opts)
        return None
    return Stop("infeasible", (f"no joints satisfy the constraints ({', '.join(fams)}) at {offending.size} "
                               f"pose(s) {_poses(offending)} ({sol.certificate_source}, SQP iteration "
                               f"{state.it})"), offending)


def _reject_jump(state: SQPState, step: float, opts: SQPOptions) -> bool:
    """A local-phase step with the cut curvature far longer than the one before: the
    curvature has left its region of validity.  The step is rejected, the QP solved
    again without it and it stays out for the rest of the run."""
    if not (state.qp_model == EXACT_WITH_CUT and step > max(opts.jump_factor * state.step_prev, 1e-3)
            and state.it < _max_total(opts)):
        return False
    state.history[-1]["rejected"] = "cone cut curvature"
    state.model_cap = state.qp_model = EXACT
    state.x_ws = (state.lin.r - state.asm.problem.rotary_nominal).reshape(-1)
    _load(state, EXACT, state.y_qp, opts)
    return True


def _converged(state: SQPState, step: float, opts: SQPOptions) -> bool:
    """The convergence tests at the new iterate; a converged iterate whose exact cone or
    half-spaces are violated tightens them (up to ``shrink_rounds`` times) instead."""
    asm = state.asm
    f_new = _objective(asm, state.lin)
    f_change = abs(f_new - state.f_prev) / max(abs(f_new), 1e-300)
    state.f_prev = f_new
    state.history[-1]["objective"] = f_new
    # an objective test alone would stop while C still slides along a flat valley near the pole
    small = f_change < opts.objective_tol and step < opts.objective_step
    state.flat = state.flat + 1 if small else 0
    # superlinear: the error left is ~ step^2 / previous step, far below the QP's accuracy
    superlinear = step < opts.superlinear_step and step < 0.01 * state.step_prev
    state.step_prev = step
    # at the QPs' accuracy the small steps wander instead of shrinking
    state.stalled = 0 if step < state.step_min or step >= opts.superlinear_step else state.stalled + 1
    state.step_min = min(state.step_min, step)
    stalled = 0 < opts.stall_iterations <= state.stalled
    if stalled:
        state.history[-1]["stalled"] = state.stalled
    if not (step < opts.step_tol or state.flat >= 3 or superlinear or stalled):
        return False
    pb = asm.problem
    ver = verify(pb, np.clip(state.lin.r, pb.rotary_min, pb.rotary_max), tol=0.0)
    clean = ver.offending["deviation_cone"].size == 0 and not ver.residuals["halfspace"] > 0
    if clean or state.shrink_round >= opts.shrink_rounds:
        return True
    state.shrink_round += 1
    state.asm = asm.tightened(ver)
    return False


def _next_qp(state: SQPState, sol, step: float, opts: SQPOptions) -> None:
    """Load the next QP: exact second-order blocks only in the local phase (without a
    line search, far from the solution, the non-convex model's steps can cycle), the
    cut curvature only in the last iterations; loose tolerances while steps are long."""
    state.y_qp = sol.y
    ipm = state.engine.name == "ipm"
    exact = opts.exact_hessian and ipm and step < opts.exact_below
    model = PROJECTED if not exact else (EXACT_WITH_CUT if step < opts.cone_curvature_below else EXACT)
    state.qp_model = min(state.model_cap, model)
    _load(state, state.qp_model, state.y_qp, opts)
    if ipm and opts.inexact_qp:
        state.loose = step > opts.inexact_qp


def _load(state: SQPState, model: int, y, opts: SQPOptions) -> None:
    """The QP at the current iterate with second-order ``model``; a non-convex one
    carries its PSD-projected twin for the engine to fall back on."""
    asm, lin, trust = state.asm, state.lin, opts.trust_region
    qp = asm.values(lin, model, trust=trust, y=y)
    if model != PROJECTED:
        qp = replace(qp, convexify=lambda: asm.values(lin, PROJECTED, trust=trust, y=y))
    state.qp = qp


def _objective(asm: QPAssembly, lin) -> float:
    """The problem's objective at ``lin.r`` (exact axes ``lin.a``), cheaply (Q already built)."""
    pb, r = asm.problem, lin.r
    dev = pb.weights.deviation * float(np.sum(asm.omega * squared_deviation(pb, r, lin.a, asm.J0)))
    return dev + float(np.sum(r * (asm.Q @ r)))


def _result(state: SQPState, stop: Stop, opts: SQPOptions, name: str, build_time: float,
            solve_time: float, coarse_info) -> SmoothingResult:
    """The result at the last iterate, verified with exact geometry."""
    asm = state.asm
    pb = asm.problem
    r = np.clip(state.lin.r, pb.rotary_min, pb.rotary_max)      # exact projection onto the box
    ver = verify(pb, r, tol=opts.verify_tol)
    status, reason, offending = stop.status, stop.reason, stop.offending
    if stop.converged:
        status, reason = ("optimal", "") if ver.ok else ("constraint_violation", ver.describe())
        offending = offending if ver.ok else ver.offending_poses
    elif status == "max_iter" and not ver.ok:
        reason += "; " + ver.describe()
        offending = ver.offending_poses
    if state.fallback_at is not None:
        note = f"{state.fallback_why}; the remaining QPs were solved by the banded interior-point method"
        reason = f"{reason}; {note}" if reason else note
    info = {"sqp_iterations": state.it, "qp_solver": opts.engine, "qp_solver_final": state.engine.name,
            "ipm_fallback_at": state.fallback_at, "qp_iterations": state.inner_iters,
            "history": state.history, "shrink_rounds": state.shrink_round,
            "convexified_qps": state.convexified, "restorations": state.restorations,
            "facets": asm.m_facets, "n_variables": asm.nv, "n_constraints": asm.m_rows,
            "settings": opts.osqp.settings(), "margin": opts.margin, "coarse_start": coarse_info}
    return SmoothingResult(status=status, reason=reason, joints=r, tool_axes=ver.axes,
                           objective=objective_terms(pb, r, axes=ver.axes, Q=asm.Q, omega=asm.omega),
                           residuals=ver.residuals, offending_poses=np.asarray(offending, np.int64),
                           deviation_deg=np.degrees(ver.angle), build_time_s=build_time,
                           solve_time_s=solve_time, iterations=state.it, solver_info=info,
                           backend=name)
