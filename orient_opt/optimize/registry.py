"""Backend registry and the :func:`smooth` entry point.

Each backend lives in its own module and exposes
``solve(problem, *, initial=None, options=None) -> SmoothingResult``.  Modules are
imported lazily, so ``import orient_opt.optimize`` never imports OSQP or casadi.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys

from ..errors import OptimizerError, UnknownBackendError
from .problem import SmoothingProblem, SmoothingResult

__all__ = ["smooth", "register_backend", "available_backends", "get_backend", "DEFAULT_BACKEND"]

#: The backend a job and :func:`smooth` use unless told otherwise.
DEFAULT_BACKEND = "banded-ipm"

# name -> (module, package the module needs, install hint)
_BACKENDS: dict[str, tuple[str, str, str]] = {
    "osqp": ("orient_opt.optimize.osqp_backend", "osqp", "pip install 'osqp>=1.0'"),
    "casadi": ("orient_opt.optimize.casadi_backend", "casadi", "pip install 'casadi>=3.6'"),
    "banded-ipm": ("orient_opt.optimize.ipm_backend", "osqp", "pip install 'osqp>=1.0'"),
}


def register_backend(name: str, module: str, requires: str = "", install_hint: str = "") -> None:
    """Register a backend module (exposing ``solve``) under ``name``."""
    _BACKENDS[str(name)] = (module, requires, install_hint)


def _importable(pkg: str) -> bool:
    """Whether ``pkg`` is installed: found on the path, not imported (OSQP is only the
    banded IPM's rescue, and importing it costs a cold plan tenths of a second)."""
    if not pkg:
        return True
    if pkg in sys.modules:
        return sys.modules[pkg] is not None
    try:
        return importlib.util.find_spec(pkg) is not None
    except (ImportError, ValueError):
        return False


def available_backends() -> tuple[str, ...]:
    """Names of the registered backends whose package imports."""
    return tuple(name for name, (_, pkg, _) in _BACKENDS.items() if _importable(pkg))


def get_backend(name: str):
    """The ``solve`` function of backend ``name``.

    Raises
    ------
    UnknownBackendError
        Unknown name, or its package is missing; the message lists the available
        backends (and the install hint for a missing one).
    """
    if not isinstance(name, str) or name not in _BACKENDS:
        raise UnknownBackendError(
            f"backend must be one of {sorted(_BACKENDS)} (available here: "
            f"{list(available_backends())}); received {name!r}")
    module, pkg, hint = _BACKENDS[name]
    if not _importable(pkg):
        raise UnknownBackendError(
            f"backend {name!r} needs the package {pkg!r}, which is not installed ({hint}); "
            f"available backends: {list(available_backends())}")
    return importlib.import_module(module).solve


def smooth(problem: SmoothingProblem, backend: str = DEFAULT_BACKEND, *, initial=None,
           options=None) -> SmoothingResult:
    """Smooth the rotary sequence of ``problem``.

    Parameters
    ----------
    problem : SmoothingProblem
    backend : str
        ``"banded-ipm"`` (the default: sequential QP, each QP by a banded interior-point
        method), ``"osqp"`` (the same sequential QP, each QP by OSQP) or ``"casadi"`` (exact NLP
        with IPOPT, warm-started from the QP); see :func:`available_backends`.
    initial : (N, 2) float or SmoothingResult, optional
        Warm start (e.g. the previous pass of the collision loop).
    options : mapping or options dataclass, optional
        The backend's options (:class:`~orient_opt.optimize.options.SQPOptions` for
        ``banded-ipm`` and ``osqp``, :class:`~orient_opt.optimize.options.CasadiOptions`
        for ``casadi``) or overrides of their defaults, e.g.
        ``{"max_sqp": 10, "coarse": {"factor": 0}}``.

    Returns
    -------
    SmoothingResult
        Infeasibility is a status, never an exception.
    """
    if not isinstance(problem, SmoothingProblem):
        raise OptimizerError(f"problem must be a SmoothingProblem; received {type(problem).__name__}")
    solve = get_backend(backend)
    if isinstance(initial, SmoothingResult):
        initial = initial.joints
    return solve(problem, initial=initial, options=options)

