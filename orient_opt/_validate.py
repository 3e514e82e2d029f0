"""Boundary validation helpers shared by every stage.

Each helper converts its input once and raises an :mod:`orient_opt.errors`
exception whose message names the field, what was received and what is expected.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError, NonFiniteError, ShapeError


def _describe(a: np.ndarray) -> str:
    return f"shape {a.shape}"


def as_float_array(name: str, value, *, ndim: int | None = None, shape: tuple | None = None,
                   finite: bool = True) -> np.ndarray:
    """Return ``value`` as a float64 array, checking dimension, shape and finiteness.

    Parameters
    ----------
    name : str
        Field name used in error messages.
    value : array_like
    ndim : int, optional
        Required number of dimensions.
    shape : tuple, optional
        Required shape; ``None`` entries match any length, e.g. ``(None, 3)``.
    finite : bool
        Reject NaN and infinity.
    """
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric; received {value!r:.80} ({exc})") from None
    if ndim is not None and a.ndim != ndim:
        raise ShapeError(f"{name} must be a {ndim}-d array; received {_describe(a)}")
    if shape is not None:
        if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
            want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
            raise ShapeError(f"{name} must have shape {want}; received {_describe(a)}")
    if finite and a.size and not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise NonFiniteError(
            f"{name} must be finite; received {a[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return a


def positive(name: str, value: float, *, allow_zero: bool = False, unit: str = "",
             error: type = InputError) -> float:
    """Return ``value`` as float, requiring it to be finite and > 0 (>= 0 with ``allow_zero``).

    ``unit`` (e.g. ``"mm"``) is named in the message; ``error`` is the exception class
    raised (an :class:`~orient_opt.errors.InputError` subclass).
    """
    u = f" {unit}" if unit else ""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a number{' in' + u if unit else ''}; received {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        want = ">= 0" if allow_zero else "> 0"
        raise error(f"{name} must be finite and {want}{u}; received {v}")
    return v


def as_breaks(n: int, breaks) -> np.ndarray:
    """``(n,)`` bool retract flags (``breaks[i]``: the tool retracts before pose i);
    ``None`` means none. Raises ShapeError naming the expected shape."""
    if breaks is None:
        return np.zeros(n, dtype=bool)
    b = np.asarray(breaks, dtype=bool).reshape(-1)
    if b.shape != (n,):
        raise ShapeError(f"breaks must have shape ({n},) (one flag per pose); received shape "
                         f"{np.shape(breaks)}")
    return b


def jsonable(x):
    """A JSON-safe copy of ``x``: numpy scalars and arrays to Python, NaN/inf to None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        if len(x) > 8 and set(map(type, x)) == {float}:
            total = sum(x)
            if total - total == 0:                  # a finite sum: every value finite
                return list(x)
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "biu" or (x.dtype.kind == "f" and np.isfinite(x).all()):
            return x.tolist()                     # already JSON-safe Python scalars
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if np.isfinite(x) else None
    return x


def readonly(a, dtype=None) -> np.ndarray:
    """A read-only copy of ``a`` (the arrays frozen dataclasses hold)."""
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


def as_unit_vectors(name: str, value, *, n: int, tol: float, what: str = "row") -> np.ndarray:
    """``value`` as ``(n, 3)`` unit vectors (normalised) whose lengths are within ``tol`` of 1.

    Raises
    ------
    ToolAxisError
        Naming the first vector off, its length and how many are off.
    """
    from .errors import ToolAxisError
    a = as_float_array(name, value, shape=(n, 3))
    norms = np.linalg.norm(a, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > tol)
    if bad.size:
        raise ToolAxisError(f"{name} must be unit vectors; received length {norms[bad[0]]:.9g} at {what} "
                            f"{bad[0]} ({bad.size} {what}s off by more than {tol})")
    return a / norms[:, None]
