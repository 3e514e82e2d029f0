"""The :class:`NurbsSurface` dataclass and its vectorised evaluation.

Evaluation follows Piegl & Tiller on the homogeneous net, then the rational
correction A4.4 (RatSurfaceDerivs).  Two implementations give the same values:

* compiled (:mod:`._kernel`, with numba installed): the net is split once into one
  Bezier patch per knot-span pair (:func:`.basis.bezier_extraction`); per point the
  span (A2.1), the Bernstein rows of ``u`` and ``v`` and one contraction with the
  ``(p+1) x (q+1)`` patch.  Broadcast inputs and :meth:`NurbsSurface.grid` compute
  the rows once per distinct parameter value.
* numpy: spans by ``np.searchsorted``, basis functions and derivatives by A2.2 / A2.3
  for all points at once (Python loops only over the degree), a gather of the local
  homogeneous nets and two small batched contractions (A3.6), in cache-sized chunks.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import (DegenerateSurfaceError, DegreeError, InputError, KnotVectorError,
                      NonFiniteError, NurbsError, ParameterDomainError, ShapeError,
                      WeightError)
from .basis import (basis_funs, basis_matrix, bezier_extraction, ders_basis_funs,
                    find_spans, last_span)
from .knots import curve_knot_ins, curve_refine_knots, multiplicity

__all__ = ["NurbsSurface", "Curvatures"]

_CHUNK = 4096  # points per block for evaluate (cache-sized)
_CHUNK_DERS = 2048  # ... and for derivatives
_WINDOW_BYTES = 64 * 2**20  # cache the per-span local nets up to this size
_PATCH_BYTES = 64 * 2**20  # compiled evaluation while the Bezier patches fit this size
_NO_INDEX = np.empty(0, dtype=np.int64)
_DOMAIN_RTOL = 1e-12
_DIRECTIONS = ("u", "v")


class Curvatures(NamedTuple):
    """Principal curvatures and directions.

    Sign convention: curvatures are measured against the surface normal
    ``n = Su x Sv / |Su x Sv|``: positive where the surface bends toward ``n``
    (e.g. the inside of a sphere whose normal points inward), negative where it
    bends away (a sphere with outward normals has ``k1 = k2 = -1/R``).
    ``k1 >= k2``.  ``dir1``/``dir2`` are unit tangent vectors (3-D), with
    ``dir2 = n x dir1``.
    """

    k1: np.ndarray
    k2: np.ndarray
    dir1: np.ndarray
    dir2: np.ndarray

    @property
    def mean(self) -> np.ndarray:
        """Mean curvature ``(k1 + k2) / 2``."""
        return 0.5 * (self.k1 + self.k2)

    @property
    def gaussian(self) -> np.ndarray:
        """Gaussian curvature ``k1 * k2``."""
        return self.k1 * self.k2


def _validate_knots(name: str, knots, degree: int, n_ctrl: int) -> np.ndarray:
    try:
        k = np.asarray(knots, dtype=np.float64) if not isinstance(knots, np.ndarray) else knots.astype(np.float64)
    except (TypeError, ValueError):
        raise KnotVectorError(f"{name} must be a 1-d sequence of numbers; received {knots!r:.80}") from None
    if k.ndim != 1:
        raise KnotVectorError(f"{name} must be a 1-d sequence of knots; received shape {k.shape}")
    if not np.all(np.isfinite(k)):
        bad = int(np.flatnonzero(~np.isfinite(k))[0])
        raise NonFiniteError(f"{name} must be finite; received {k[bad]} at index {bad}")
    want = n_ctrl + degree + 1
    if k.size != want:
        raise KnotVectorError(
            f"{name} must have n_ctrl + degree + 1 = {n_ctrl} + {degree} + 1 = {want} knots; "
            f"received {k.size}. Add or remove knots (a clamped vector repeats each end "
            f"degree + 1 times).")
    d = np.diff(k)
    if np.any(d < 0):
        i = int(np.flatnonzero(d < 0)[0]) + 1
        raise KnotVectorError(
            f"{name} must be non-decreasing; received {k[i]} at index {i} after {k[i - 1]}. "
            f"Sort the knots or fix the value.")
    if not k[degree] < k[n_ctrl]:
        raise KnotVectorError(
            f"{name} gives an empty domain [{name}[{degree}], {name}[{n_ctrl}]] = "
            f"[{k[degree]}, {k[n_ctrl]}]; the knots inside the domain must increase.")
    vals, counts = np.unique(k, return_counts=True)
    if np.any(counts > degree + 1):
        v = vals[np.argmax(counts)]
        raise KnotVectorError(
            f"{name} has the knot {v} repeated {counts.max()} times; at most degree + 1 = "
            f"{degree + 1} repetitions are allowed.")
    k.setflags(write=False)
    return k


def _check_degree(name: str, degree) -> int:
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
        raise DegreeError(f"{name} must be an integer >= 1; received {degree!r}")
    return int(degree)


@dataclass(frozen=True, eq=False, repr=False)
class NurbsSurface:
    """A tensor-product NURBS surface, validated once at construction.

    Parameters
    ----------
    degree_u, degree_v : int
        Polynomial degrees ``p``, ``q`` (>= 1).
    knots_u : (nu + p + 1,) float
        Non-decreasing knot vector in u; clamped or unclamped, repeated interior
        knots allowed (multiplicity <= p + 1).  The domain is
        ``[knots_u[p], knots_u[nu]]``.
    knots_v : (nv + q + 1,) float
    control_points : (nu, nv, 3) float
        Cartesian control points (not pre-multiplied by the weights).
    weights : (nu, nv) float or None
        Positive weights; ``None`` means all ones (non-rational).

    Notes
    -----
    Arrays are copied and made read-only; operations return new surfaces.
    """

    degree_u: int
    degree_v: int
    knots_u: np.ndarray
    knots_v: np.ndarray
    control_points: np.ndarray
    weights: np.ndarray | None = None
    _net: np.ndarray = field(init=False, repr=False, compare=False)
    _rational: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        p = _check_degree("degree_u", self.degree_u)
        q = _check_degree("degree_v", self.degree_v)
        try:
            cp = np.array(self.control_points, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"control_points must be numeric; received {exc}") from None
        if cp.ndim != 3 or cp.shape[2] != 3:
            raise ShapeError(f"control_points must have shape (nu, nv, 3); received shape {cp.shape}")
        nu, nv = cp.shape[:2]
        if nu < p + 1:
            raise DegreeError(f"degree_u = {p} needs at least {p + 1} control points in u; "
                              f"control_points has {nu}. Lower the degree or add points.")
        if nv < q + 1:
            raise DegreeError(f"degree_v = {q} needs at least {q + 1} control points in v; "
                              f"control_points has {nv}. Lower the degree or add points.")
        if not np.all(np.isfinite(cp)):
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(cp))[0])
            raise NonFiniteError(f"control_points must be finite; received {cp[bad]} at index {bad}")
        ku = _validate_knots("knots_u", self.knots_u, p, nu)
        kv = _validate_knots("knots_v", self.knots_v, q, nv)
        if self.weights is None:
            w = np.ones((nu, nv))
        else:
            try:
                w = np.array(self.weights, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InputError(f"weights must be numeric; received {exc}") from None
            if w.shape != (nu, nv):
                raise ShapeError(f"weights must have shape (nu, nv) = ({nu}, {nv}) to match "
                                 f"control_points; received shape {w.shape}")
            if not np.all(np.isfinite(w)):
                bad = tuple(int(i) for i in np.argwhere(~np.isfinite(w))[0])
                raise NonFiniteError(f"weights must be finite; received {w[bad]} at index {bad}")
            if np.any(w <= 0):
                bad = tuple(int(i) for i in np.argwhere(w <= 0)[0])
                raise WeightError(f"weights must be > 0; received {w[bad]} at index {bad}. "
                                  f"Use positive weights (1 for a non-rational surface).")
        cp.setflags(write=False)
        w.setflags(write=False)
        rational = bool(np.ptp(w) > 0)
        if rational:
            net = np.concatenate([cp * w[..., None], w[..., None]], axis=2)
        else:
            net = cp
        net = np.ascontiguousarray(net.reshape(nu * nv, -1).T)  # (c, nu*nv)
        net.setflags(write=False)
        for name, val in (("degree_u", p), ("degree_v", q), ("knots_u", ku), ("knots_v", kv),
                          ("control_points", cp), ("weights", w), ("_net", net),
                          ("_rational", rational)):
            object.__setattr__(self, name, val)

    # ------------------------------------------------------------------ properties
    @property
    def shape(self) -> tuple[int, int]:
        """``(nu, nv)``, the size of the control net."""
        return self.control_points.shape[:2]

    @property
    def is_rational(self) -> bool:
        """True when the weights are not all equal."""
        return self._rational

    @property
    def domain(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((u0, u1), (v0, v1))``, the parameter domain."""
        nu, nv = self.shape
        return ((float(self.knots_u[self.degree_u]), float(self.knots_u[nu])),
                (float(self.knots_v[self.degree_v]), float(self.knots_v[nv])))

    @property
    def homogeneous_control_points(self) -> np.ndarray:
        """``(nu, nv, 4)`` float: ``(w x, w y, w z, w)``."""
        return np.concatenate([self.control_points * self.weights[..., None],
                               self.weights[..., None]], axis=2)

    def __repr__(self) -> str:
        (u0, u1), (v0, v1) = self.domain
        return (f"NurbsSurface(degree=({self.degree_u}, {self.degree_v}), "
                f"control_net={self.shape}, rational={self.is_rational}, "
                f"domain=(({u0:g}, {u1:g}), ({v0:g}, {v1:g})))")

    # ------------------------------------------------------------------ parameters
    def _params(self, u, v):
        """Check and clip parameters; return them unbroadcast and the broadcast shape."""
        try:
            u = np.asarray(u, dtype=np.float64)
            v = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"u and v must be numeric; received {u!r:.60}, {v!r:.60}") from None
        try:
            shape = np.broadcast_shapes(u.shape, v.shape)
        except ValueError:
            raise ShapeError(f"u and v must be broadcastable; received shapes {u.shape} and "
                             f"{v.shape}") from None
        u = _check_range("u", u, *self.domain[0])
        v = _check_range("v", v, *self.domain[1])
        return u, v, shape

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, u, v) -> np.ndarray:
        """Surface points.

        Parameters
        ----------
        u, v : array_like, broadcastable, inside :attr:`domain`

        Returns
        -------
        points : (..., 3) float
        """
        u, v, shape = self._params(u, v)
        if self._kernel_inputs() is not None:
            return self._compiled(u, v, shape, 0).reshape(shape + (3,))
        uf, vf = np.broadcast_to(u, shape).ravel(), np.broadcast_to(v, shape).ravel()
        out = np.empty((uf.size, 3))
        for a in range(0, uf.size, _CHUNK):
            b = min(a + _CHUNK, uf.size)
            out[a:b] = self._eval_chunk(uf[a:b], vf[a:b])
        return out.reshape(shape + (3,))

    __call__ = evaluate

    def _kernel_inputs(self):
        """Cached inputs of the compiled kernel; None without numba or for huge nets."""
        inputs = self.__dict__.get("_kin", False)
        if inputs is False:
            inputs = None
            p, q = self.degree_u, self.degree_v
            nu, nv = self.shape
            size = (nu - p) * (nv - q) * (p + 1) * (q + 1) * 4 * 8
            if size <= _PATCH_BYTES and _kernel_module() is not None:
                cu, starts_u, inv_u = bezier_extraction(self.knots_u, p, nu)
                cv, starts_v, inv_v = bezier_extraction(self.knots_v, q, nv)
                h = (self.homogeneous_control_points if self._rational else
                     np.concatenate([self.control_points, np.ones((nu, nv, 1))], axis=2))
                from numpy.lib.stride_tricks import sliding_window_view
                local = sliding_window_view(h, (p + 1, q + 1), axis=(0, 1))  # (a, b, c, r, s)
                patches = np.einsum("ari,bsj,abcrs->abijc", cu, cv, local, optimize=True)
                patches = np.ascontiguousarray(patches.reshape(-1, p + 1, q + 1, 4))
                inputs = (patches, nv - q, p, q, self._rational,
                          np.array(self.knots_u), nu, last_span(self.knots_u, p, nu),
                          starts_u, inv_u,
                          np.array(self.knots_v), nv, last_span(self.knots_v, q, nv),
                          starts_v, inv_v)
            object.__setattr__(self, "_kin", inputs)
        return inputs

    def _compiled(self, u, v, shape, order: int) -> np.ndarray:
        """``(N, order+1, order+1, 3)`` from the compiled kernel; parameters that
        broadcast (fewer values than points) get their Bernstein rows once."""
        n = math.prod(shape)
        out = np.empty((n, order + 1, order + 1, 3))
        if 2 * u.size <= n or 2 * v.size <= n:
            iu = np.broadcast_to(np.arange(u.size).reshape(u.shape), shape).ravel()
            iv = np.broadcast_to(np.arange(v.size).reshape(v.shape), shape).ravel()
            uf, vf = u.ravel(), v.ravel()
        elif u.shape == shape and v.shape == shape:     # nothing to broadcast: no read-only views
            iu = iv = _NO_INDEX
            uf, vf = u.ravel(), v.ravel()
        else:
            iu = iv = _NO_INDEX
            uf, vf = np.broadcast_to(u, shape).ravel(), np.broadcast_to(v, shape).ravel()
        # writable C arrays only: a read-only view would compile another signature
        args = [x if x.flags.c_contiguous and x.flags.writeable else np.require(x, requirements="CW")
                for x in (uf, vf, iu, iv)]
        _kernel_module().evaluate(*self._kernel_inputs(), *args, int(order), out)
        return out

    def _window(self) -> np.ndarray:
        """Local homogeneous nets of every span pair, ``(pairs, (p+1)*c*(q+1))`` (cached).

        Row ``(su - p) * (nv - q) + (sv - q)`` holds ``net[su-p+i, sv-q+j, c]`` in the
        order ``(i, c, j)``, so one contiguous ``np.take`` gathers a point's local net.
        """
        win = self.__dict__.get("_win")
        if win is None:
            from numpy.lib.stride_tricks import sliding_window_view
            p, q = self.degree_u, self.degree_v
            nu, nv = self.shape
            c = self._net.shape[0]
            net3 = self._net.T.reshape(nu, nv, c)
            w = sliding_window_view(net3, (p + 1, q + 1), axis=(0, 1))  # (a, b, c, i, j)
            win = np.ascontiguousarray(w.transpose(0, 1, 3, 2, 4)).reshape(
                (nu - p) * (nv - q), -1)
            win.setflags(write=False)
            object.__setattr__(self, "_win", win)
        return win

    def _local(self, u, v):
        """Spans and the local homogeneous nets ``(N, (p+1)*c*(q+1))`` in (i, c, j) order."""
        p, q = self.degree_u, self.degree_v
        nu, nv = self.shape
        su = find_spans(self.knots_u, p, nu, u)
        sv = find_spans(self.knots_v, q, nv, v)
        c = self._net.shape[0]
        if (nu - p) * (nv - q) * (p + 1) * (q + 1) * c * 8 <= _WINDOW_BYTES:
            g = np.take(self._window(), (su - p) * (nv - q) + (sv - q), axis=0)
        else:  # huge nets: gather directly instead of caching every span window
            net3 = self._net.T.reshape(nu, nv, c)
            rows = (su - p)[:, None, None] + np.arange(p + 1)[None, :, None]
            cols = (sv - q)[:, None, None] + np.arange(q + 1)[None, None, :]
            g = np.ascontiguousarray(net3[rows, cols].transpose(0, 1, 3, 2)).reshape(u.size, -1)
        return su, sv, g

    def _eval_chunk(self, u, v) -> np.ndarray:
        p, q = self.degree_u, self.degree_v
        su, sv, g = self._local(u, v)
        n = u.size
        c = self._net.shape[0]
        bu = basis_funs(self.knots_u, p, su, u)  # (p+1, N)
        bv = basis_funs(self.knots_v, q, sv, v)  # (q+1, N)
        bv = np.ascontiguousarray(bv.T)[:, :, None]  # (N, q+1, 1)
        bu = np.ascontiguousarray(bu.T)[:, None, :]  # (N, 1, p+1)
        t = np.matmul(g.reshape(n, (p + 1) * c, q + 1), bv).reshape(n, p + 1, c)
        s = np.matmul(bu, t)[:, 0]  # (N, c)
        if self._rational:
            return s[:, :3] / s[:, 3:]
        return s

    def derivatives(self, u, v, order: int = 2) -> np.ndarray:
        """Partial derivatives up to ``order`` in each direction.

        Piegl & Tiller A3.6 on the homogeneous net, then A4.4 for rational surfaces.
        Entries with ``k + l > order`` are computed too (exactly; all mixed
        derivatives up to ``order`` in each direction).

        Parameters
        ----------
        u, v : array_like, broadcastable, inside :attr:`domain`
        order : int >= 0

        Returns
        -------
        ders : (..., order + 1, order + 1, 3) float
            ``ders[..., k, l, :]`` = d^(k+l) S / du^k dv^l.
        """
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
            raise InputError(f"order must be an integer >= 0; received {order!r}")
        order = int(order)
        u, v, shape = self._params(u, v)
        d = order + 1
        if self._kernel_inputs() is not None:
            return self._compiled(u, v, shape, order).reshape(shape + (d, d, 3))
        uf, vf = np.broadcast_to(u, shape).ravel(), np.broadcast_to(v, shape).ravel()
        out = np.empty((uf.size, d, d, 3))
        chunk = max(256, _CHUNK_DERS * 9 // (d * d))
        for a in range(0, uf.size, chunk):
            b = min(a + chunk, uf.size)
            out[a:b] = self._ders_chunk(uf[a:b], vf[a:b], order)
        return out.reshape(shape + (d, d, 3))

    def _ders_chunk(self, u, v, order: int) -> np.ndarray:
        p, q = self.degree_u, self.degree_v
        su, sv, g = self._local(u, v)
        n = u.size
        c = self._net.shape[0]
        d = order + 1
        # contiguous per-point matrices: the batched matmuls below are memory bound
        du = np.ascontiguousarray(
            ders_basis_funs(self.knots_u, p, su, u, order).transpose(2, 0, 1))  # (N, d, p+1)
        dv = np.ascontiguousarray(
            ders_basis_funs(self.knots_v, q, sv, v, order).transpose(2, 1, 0))  # (N, q+1, d)
        t = np.matmul(g.reshape(n, (p + 1) * c, q + 1), dv).reshape(n, p + 1, c * d)
        a = np.matmul(du, t).reshape(n, d, c, d)  # (N, k, c, l)
        if not self._rational:
            return a.transpose(0, 1, 3, 2)
        a = np.ascontiguousarray(a.transpose(1, 3, 2, 0))  # (k, l, c, N)
        return _rational_ders(a[:, :, :3], a[:, :, 3], order).transpose(3, 0, 1, 2)

    def grid(self, us, vs, order: int | None = None) -> np.ndarray:
        """Tensor-product evaluation on ``us x vs``.

        Uses dense basis matrices and two contractions (no per-point gather).

        Parameters
        ----------
        us : (m,) float
        vs : (n,) float
        order : int, optional
            If given, return derivatives ``(m, n, order+1, order+1, 3)`` instead.

        Returns
        -------
        points : (m, n, 3) float
        """
        us = _check_range("us", np.atleast_1d(np.asarray(us, dtype=np.float64)).ravel(),
                          *self.domain[0])
        vs = _check_range("vs", np.atleast_1d(np.asarray(vs, dtype=np.float64)).ravel(),
                          *self.domain[1])
        nu, nv = self.shape
        k = 0 if order is None else int(order)
        if self._kernel_inputs() is not None:
            a = self._compiled(us[:, None], vs[None, :], (us.size, vs.size), k)
            a = a.reshape(us.size, vs.size, k + 1, k + 1, 3)
            return np.ascontiguousarray(a[:, :, 0, 0]) if order is None else a
        bu = basis_matrix(self.knots_u, self.degree_u, nu, us, order=k)
        bv = basis_matrix(self.knots_v, self.degree_v, nv, vs, order=k)
        if k == 0:
            bu, bv = bu[None], bv[None]
        c = self._net.shape[0]
        net = self._net.T.reshape(nu, nv, c)
        t = np.einsum("kai,ijc->kajc", bu, net)  # (k, m, nv, c)
        a = np.einsum("lbj,kajc->abklc", bv, t)  # (m, n, k, l, c)
        if self._rational:
            m_, n_ = a.shape[:2]
            flat = np.ascontiguousarray(a.reshape(m_ * n_, k + 1, k + 1, c).transpose(1, 2, 3, 0))
            a = _rational_ders(flat[:, :, :3], flat[:, :, 3], k).transpose(3, 0, 1, 2)
            a = a.reshape(m_, n_, k + 1, k + 1, 3)
        if order is None:
            return np.ascontiguousarray(a[:, :, 0, 0])
        return a

    # ------------------------------------------------------------------ differential geometry
    def _ref_speeds(self) -> tuple[float, float]:
        ext = float(np.ptp(self.control_points.reshape(-1, 3), axis=0).max()) or 1.0
        (u0, u1), (v0, v1) = self.domain
        return ext / (u1 - u0), ext / (v1 - v0)

    def _unit_normals(self, d, on_degenerate: str, u=None, v=None):
        su, sv = d[..., 1, 0, :], d[..., 0, 1, :]
        n = np.cross(su, sv)
        nn = np.linalg.norm(n, axis=-1)
        lu = np.linalg.norm(su, axis=-1)
        lv = np.linalg.norm(sv, axis=-1)
        ru, rv = self._ref_speeds()
        bad = (lu <= 1e-9 * ru) | (lv <= 1e-9 * rv) | (nn <= 1e-10 * lu * lv)
        with np.errstate(invalid="ignore", divide="ignore"):
            n = n / nn[..., None]
        if np.any(bad):
            if on_degenerate == "raise":
                idx = tuple(int(i) for i in np.argwhere(bad)[0])
                where = ""
                if u is not None:
                    uu, vv = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
                    where = f" at (u, v) = ({uu[idx]:.6g}, {vv[idx]:.6g})"
                raise DegenerateSurfaceError(
                    f"the surface normal is undefined{where} (index {idx}; Su x Sv = 0, "
                    f"e.g. a pole or collapsed edge). Pass on_degenerate='nan' or 'nearby'.")
            n[bad] = np.nan
        return n, bad

    def normals(self, u, v, on_degenerate: str = "raise") -> np.ndarray:
        """Unit normals ``Su x Sv / |Su x Sv|`` (orientation fixed by the parametrisation).

        Parameters
        ----------
        u, v : array_like, broadcastable
        on_degenerate : {"raise", "nan", "nearby"}
            At points where the normal is undefined (a pole, a collapsed edge):
            raise :class:`DegenerateSurfaceError`, return NaN, or use the normal at a
            parameter nudged 1e-7 of the domain toward its centre (the limit normal).

        Returns
        -------
        normals : (..., 3) float
        """
        if on_degenerate not in ("raise", "nan", "nearby"):
            raise InputError(f"on_degenerate must be 'raise', 'nan' or 'nearby'; "
                             f"received {on_degenerate!r}")
        d = self.derivatives(u, v, order=1)
        mode = "nan" if on_degenerate == "nearby" else on_degenerate
        n, bad = self._unit_normals(d, mode, u, v)
        if on_degenerate == "nearby" and np.any(bad):
            uu, vv = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
            (u0, u1), (v0, v1) = self.domain
            ub = np.clip(uu[bad], u0, u1)
            vb = np.clip(vv[bad], v0, v1)
            ub = ub + 1e-7 * (0.5 * (u0 + u1) - ub) / max(0.5 * (u1 - u0), 1e-300) * (u1 - u0)
            vb = vb + 1e-7 * (0.5 * (v0 + v1) - vb) / max(0.5 * (v1 - v0), 1e-300) * (v1 - v0)
            ub = np.where(ub == uu[bad], ub + 1e-7 * (u1 - u0), ub).clip(u0, u1)
            vb = np.where(vb == vv[bad], vb + 1e-7 * (v1 - v0), vb).clip(v0, v1)
            n2, bad2 = self._unit_normals(self.derivatives(ub, vb, order=1), "nan")
            n[bad] = n2
        return n

    def _fundamental_forms(self, u, v, on_degenerate: str):
        d = self.derivatives(u, v, order=2)
        n, _ = self._unit_normals(d, on_degenerate, u, v)
        su, sv = d[..., 1, 0, :], d[..., 0, 1, :]
        e = np.einsum("...i,...i", su, su)
        f = np.einsum("...i,...i", su, sv)
        g = np.einsum("...i,...i", sv, sv)
        ll = np.einsum("...i,...i", d[..., 2, 0, :], n)
        mm = np.einsum("...i,...i", d[..., 1, 1, :], n)
        nn = np.einsum("...i,...i", d[..., 0, 2, :], n)
        return su, sv, n, e, f, g, ll, mm, nn

    def curvatures(self, u, v, on_degenerate: str = "raise") -> Curvatures:
        """Principal curvatures and directions from the two fundamental forms.

        Eigen-decomposition of the shape operator ``S = I^-1 II`` (first and second
        fundamental forms from the A4.4 derivatives): ``k1,2 = H +- sqrt(((a-d)/2)^2 + bc)``
        with ``S = [[a, b], [c, d]]``, ``H = (a + d)/2``; directions are the
        eigenvectors mapped to 3-D by ``du Su + dv Sv``.  See :class:`Curvatures` for the sign convention.

        Returns
        -------
        Curvatures
            ``k1, k2 : (...)``; ``dir1, dir2 : (..., 3)``.
        """
        su, sv, n, e, f, g, ll, mm, nn = self._fundamental_forms(u, v, on_degenerate)
        det = e * g - f * f
        with np.errstate(invalid="ignore", divide="ignore"):
            # shape operator S = I^-1 II = [[a, b], [c, d]] acting on (du, dv)
            a = (g * ll - f * mm) / det
            b = (g * mm - f * nn) / det
            c = (e * mm - f * ll) / det
            d = (e * nn - f * mm) / det
            h = 0.5 * (a + d)
            # ((a - d)/2)^2 + bc avoids the cancellation of H^2 - K at umbilics
            disc = np.sqrt(np.maximum(0.25 * (a - d) ** 2 + b * c, 0.0))
            k1 = h + disc
            k2 = h - disc
            # eigenvector of S for k1: (b, k1 - a) or (k1 - d, c), whichever is larger
            x1 = np.stack([b, k1 - a], axis=-1)
            x2 = np.stack([k1 - d, c], axis=-1)
            d1a = x1[..., :1] * su + x1[..., 1:] * sv
            d1b = x2[..., :1] * su + x2[..., 1:] * sv
            na = np.linalg.norm(d1a, axis=-1)
            nb = np.linalg.norm(d1b, axis=-1)
            d1 = np.where((nb > na)[..., None], d1b, d1a)
            l1 = np.maximum(na, nb)
            scale = np.sqrt(e) * (np.abs(k1) + np.abs(k2)) + 1e-300
            umb = ~(l1 > 1e-9 * scale)
            d1 = np.where(umb[..., None], su, d1)  # umbilic: every direction is principal
            d1 = d1 / np.linalg.norm(d1, axis=-1)[..., None]
            d2 = np.cross(n, d1)
        return Curvatures(k1, k2, d1, d2)

    def normal_curvature(self, u, v, du, dv, on_degenerate: str = "raise") -> np.ndarray:
        """Normal curvature along the parametric direction ``(du, dv)``.

        ``kn = (L du^2 + 2 M du dv + N dv^2) / (E du^2 + 2 F du dv + G dv^2)``
        (sign as in :class:`Curvatures`).

        Parameters
        ----------
        u, v, du, dv : array_like, broadcastable

        Returns
        -------
        kn : (...) float
        """
        du = np.asarray(du, dtype=np.float64)
        dv = np.asarray(dv, dtype=np.float64)
        if not (np.all(np.isfinite(du)) and np.all(np.isfinite(dv))):
            raise NonFiniteError("du and dv must be finite")
        _, _, _, e, f, g, ll, mm, nn = self._fundamental_forms(u, v, on_degenerate)
        den = e * du * du + 2 * f * du * dv + g * dv * dv
        if np.any(den <= 0):
            raise InputError("(du, dv) must be a non-zero parametric direction; received a zero "
                             "direction (or a degenerate tangent plane)")
        return (ll * du * du + 2 * mm * du * dv + nn * dv * dv) / den

    # ------------------------------------------------------------------ knot operations
    def _direction(self, direction) -> int:
        if direction not in _DIRECTIONS:
            raise InputError(f"direction must be 'u' or 'v'; received {direction!r}")
        return _DIRECTIONS.index(direction)

    def _with_net(self, axis: int, knots: np.ndarray, hnet: np.ndarray) -> "NurbsSurface":
        """Build a new surface from a homogeneous net ``(n_axis, n_other, 4)``."""
        if axis == 1:
            hnet = hnet.transpose(1, 0, 2)
        w = hnet[..., 3]
        cp = hnet[..., :3] / w[..., None]
        ku, kv = (knots, self.knots_v) if axis == 0 else (self.knots_u, knots)
        return NurbsSurface(self.degree_u, self.degree_v, ku, kv, cp,
                            w if self._rational else None)

    def _net_along(self, axis: int) -> np.ndarray:
        h = self.homogeneous_control_points
        return h if axis == 0 else h.transpose(1, 0, 2)

    def insert_knot(self, direction: str, value: float, times: int = 1) -> "NurbsSurface":
        """Insert a knot ``times`` times (Piegl & Tiller A5.3, homogeneous coordinates).

        The surface is unchanged; the net gains ``times`` rows (u) or columns (v).

        Parameters
        ----------
        direction : {"u", "v"}
        value : float, inside the domain (the domain end excluded)
        times : int >= 1; the resulting multiplicity must stay <= degree.
        """
        axis = self._direction(direction)
        p = (self.degree_u, self.degree_v)[axis]
        knots = (self.knots_u, self.knots_v)[axis]
        n = self.shape[axis]
        if isinstance(times, bool) or not isinstance(times, (int, np.integer)) or times < 1:
            raise InputError(f"times must be an integer >= 1; received {times!r}")
        value = _scalar(f"value ({direction})", value)
        lo, hi = knots[p], knots[n]
        if not lo <= value < hi:
            raise ParameterDomainError(
                f"value ({direction}) must lie in the domain [{lo}, {hi}) to be inserted; "
                f"received {value}")
        s = multiplicity(knots, value)
        if s + times > p:
            raise KnotVectorError(
                f"inserting {direction} = {value} {times} time(s) would give multiplicity "
                f"{s + times} > degree_{direction} = {p} (it already has {s}); insert at most "
                f"{max(p - s, 0)} time(s).")
        net = self._net_along(axis)
        k2, q = curve_knot_ins(knots, p, net.reshape(n, -1), value, int(times))
        return self._with_net(axis, k2, q.reshape(n + times, net.shape[1], 4))

    def refine(self, direction: str, values) -> "NurbsSurface":
        """Insert many knots at once (knot refinement, Piegl & Tiller A5.4/A5.5).

        Parameters
        ----------
        direction : {"u", "v"}
        values : (r,) float
            Knots to insert (any order, repeats allowed), inside the domain; the
            resulting multiplicity of every interior knot must stay <= degree.
        """
        axis = self._direction(direction)
        p = (self.degree_u, self.degree_v)[axis]
        knots = (self.knots_u, self.knots_v)[axis]
        n = self.shape[axis]
        x = np.sort(_as_1d(f"values ({direction})", values))
        if x.size == 0:
            return self
        lo, hi = knots[p], knots[n]
        if x[0] < lo or x[-1] >= hi:
            bad = x[0] if x[0] < lo else x[-1]
            raise ParameterDomainError(
                f"values ({direction}) must lie in the domain [{lo}, {hi}); received {bad}")
        allk = np.concatenate([knots, x])
        vals, counts = np.unique(allk, return_counts=True)
        inside = (vals > lo) & (vals < hi)
        newv = np.isin(vals, x)
        over = newv & (counts > np.where(inside, p, p + 1))
        if np.any(over):
            i = int(np.flatnonzero(over)[0])
            raise KnotVectorError(
                f"refining {direction} would give the knot {vals[i]} multiplicity {counts[i]}; "
                f"at most degree_{direction} = {p} is allowed inside the domain "
                f"({p + 1} at its ends). Insert it fewer times.")
        net = self._net_along(axis)
        k2, q = curve_refine_knots(knots, p, net.reshape(n, -1), x)
        return self._with_net(axis, k2, q.reshape(n + x.size, net.shape[1], 4))

    def knot_for_control_point(self, direction: str, i: int, j: int, lam: float) -> float:
        """Knot whose insertion puts a new control point on a control-net edge.

        The paper's inverse knot insertion (formulas 6 and 7): for the edge
        ``q[i, j] -> q[i+1, j]`` (direction "u") at ratio ``lam``,
        ``u = U[i+1] + lam * (U[i+p+1] - U[i+1])``; for the edge
        ``q[i, j] -> q[i, j+1]`` (direction "v"), ``v = V[j+1] + lam (V[j+q+1] - V[j+1])``.

        After ``insert_knot(direction, value)`` the new control point with index
        ``i + 1`` (resp. ``j + 1``) is ``(1 - lam) q[i] + lam q[i+1]`` in homogeneous
        coordinates, i.e. the paper's ``q_u = ((1-lam) w_i q_i + lam w_{i+1} q_{i+1}) /
        ((1-lam) w_i + lam w_{i+1})``, on every row of the net.

        Returns
        -------
        float
            A knot value inside the domain; pass it to :meth:`insert_knot`.
        """
        axis = self._direction(direction)
        nu, nv = self.shape
        for name, val, hi in (("i", i, nu - (1 if axis == 0 else 0)),
                              ("j", j, nv - (1 if axis == 1 else 0))):
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or not 0 <= val < hi:
                raise InputError(f"{name} must be an integer in [0, {hi - 1}] for direction "
                                 f"{direction!r}; received {val!r}")
        lam = _scalar("lam", lam)
        if not 0.0 <= lam <= 1.0:
            raise InputError(f"lam must lie in [0, 1]; received {lam}")
        idx = i if axis == 0 else j
        p = (self.degree_u, self.degree_v)[axis]
        knots = (self.knots_u, self.knots_v)[axis]
        val = float(knots[idx + 1] + lam * (knots[idx + p + 1] - knots[idx + 1]))
        lo, hi = self.domain[axis]
        return float(min(max(val, lo), hi))

    # ------------------------------------------------------------------ conversions
    def to_json(self) -> dict:
        """A JSON-serialisable dict (exact round trip through :meth:`from_json`)."""
        return {
            "type": "nurbs_surface",
            "version": 1,
            "degree_u": self.degree_u,
            "degree_v": self.degree_v,
            "knots_u": self.knots_u.tolist(),
            "knots_v": self.knots_v.tolist(),
            "control_points": self.control_points.tolist(),
            "weights": self.weights.tolist() if self._rational else None,
        }

    @classmethod
    def from_json(cls, data) -> "NurbsSurface":
        """Build from :meth:`to_json` output, a JSON string, or a path to a JSON file."""
        if isinstance(data, Path) or (isinstance(data, str) and not data.lstrip().startswith("{")):
            path = Path(data)
            if not path.is_file():
                from ..errors import MissingFileError
                raise MissingFileError(f"NURBS JSON file {str(path)!r} does not exist")
            try:
                data = path.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                raise NurbsError(f"NURBS JSON file {str(path)!r} is not UTF-8 text") from None
        if isinstance(data, (str, bytes)):
            try:
                data = json.loads(data)
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise NurbsError(f"NURBS JSON text is not valid JSON: {exc}") from None
        if not isinstance(data, dict):
            raise NurbsError(f"NURBS JSON must be an object; received {type(data).__name__}")
        missing = [k for k in ("degree_u", "degree_v", "knots_u", "knots_v", "control_points")
                   if k not in data]
        if missing:
            raise NurbsError(f"NURBS JSON lacks the key(s) {missing}; expected degree_u, "
                             f"degree_v, knots_u, knots_v, control_points and optional weights")
        return cls(data["degree_u"], data["degree_v"], data["knots_u"], data["knots_v"],
                   data["control_points"], data.get("weights"))

    def to_mesh(self, tol: float, **kwargs):
        """Triangle mesh within chord tolerance ``tol`` (mm); see :func:`mesh.tessellate`."""
        from .mesh import to_mesh
        return to_mesh(self, tol, **kwargs)


# ---------------------------------------------------------------------- helpers
@functools.cache
def _kernel_module():
    """:mod:`._kernel` when numba is installed, else None (numpy evaluation)."""
    try:
        from . import _kernel
    except ImportError:
        return None
    return _kernel


def _scalar(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; received {value!r}") from None
    if not math.isfinite(v):
        raise NonFiniteError(f"{name} must be finite; received {v}")
    return v


def _as_1d(name: str, values) -> np.ndarray:
    try:
        x = np.atleast_1d(np.asarray(values, dtype=np.float64)).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric; received {values!r:.60}") from None
    if not np.all(np.isfinite(x)):
        raise NonFiniteError(f"{name} must be finite; received {x[~np.isfinite(x)][0]}")
    return x


def _check_range(name: str, x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Check ``lo <= x <= hi`` (within 1e-12 relative) and clip; NaN/inf rejected."""
    if x.size == 0:
        return x
    xmin = x.min()
    xmax = x.max()
    if not (np.isfinite(xmin) and np.isfinite(xmax)):
        bad = int(np.flatnonzero(~np.isfinite(x))[0])
        raise NonFiniteError(f"{name} must be finite; received {x.flat[bad]} at flat index {bad}")
    tol = _DOMAIN_RTOL * max(hi - lo, abs(lo), abs(hi))
    if xmin < lo - tol or xmax > hi + tol:
        bad = int(np.flatnonzero((x < lo - tol) | (x > hi + tol))[0])
        raise ParameterDomainError(
            f"{name} must lie in the surface domain [{lo}, {hi}]; received {x.flat[bad]} at flat "
            f"index {bad}")
    if xmin < lo or xmax > hi:
        x = np.clip(x, lo, hi)
    return x


def _rational_ders(aders: np.ndarray, wders: np.ndarray, order: int) -> np.ndarray:
    """Rational surface derivatives (Piegl & Tiller A4.4, vectorised, points last).

    Parameters
    ----------
    aders : (d, d, 3, N) float
        Derivatives of the weighted points ``A = w S`` (``d = order + 1``).
    wders : (d, d, N) float
        Derivatives of the weight function.
    order : int

    Returns
    -------
    skl : (d, d, 3, N) float
    """
    d = order + 1
    skl = np.empty(aders.shape)
    inv_w = 1.0 / wders[0, 0]
    wd = wders * inv_w  # w^(i,j) / w
    for k in range(d):
        for l in range(d):
            v = aders[k, l] * inv_w
            for i in range(k + 1):
                for j in range(l + 1):
                    if i == 0 and j == 0:
                        continue
                    c = math.comb(k, i) * math.comb(l, j)
                    coef = wd[i, j] if c == 1 else c * wd[i, j]
                    v -= coef * skl[k - i, l - j]
            skl[k, l] = v
    return skl
