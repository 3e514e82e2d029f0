"""Test and demo geometry, each returned as a :class:`NurbsSurface` on ``[0, 1]^2``.

- :func:`saddle` — the hyperbolic paraboloid ``z = h (x^2 - y^2) / a^2``, exact
  (a polynomial surface written in Bernstein form, then knot-refined).
- :func:`cylinder_patch` — an exact rational quadratic x linear cylinder piece.
- :func:`sphere_patch` — an exact rational biquadratic sphere piece (a
  meridian arc revolved about z, Piegl & Tiller §8.5 / A8.1).
- :func:`bump` — a flat plate with a smooth raised middle (bicubic).
- :func:`twisted_blade` — a cambered, twisted ruled surface (cubic x linear),
  a stand-in for a turbine blade.

All lengths in mm, angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import positive
from ..errors import InputError
from .surface import NurbsSurface

__all__ = ["saddle", "cylinder_patch", "sphere_patch", "bump", "twisted_blade"]


def _clamped_uniform(n_ctrl: int, degree: int) -> np.ndarray:
    inner = np.linspace(0.0, 1.0, n_ctrl - degree + 1)[1:-1]
    return np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])


def _count(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}; received {value!r}")
    return int(value)


def _arc(theta0: float, theta1: float):
    """Rational quadratic unit circular arc from ``theta0`` to ``theta1`` (A7.1).

    Returns ``(knots, points (n, 2), weights (n,))`` with ``ceil(|dtheta| / (pi/2))``
    segments joined by double knots, parametrised on ``[0, 1]``.
    """
    dth = theta1 - theta0
    narcs = max(1, math.ceil(abs(dth) / (math.pi / 2) - 1e-12))
    step = dth / narcs
    w1 = math.cos(step / 2)
    pts = []
    wts = []
    for k in range(narcs):
        a0 = theta0 + k * step
        a1 = a0 + step
        am = 0.5 * (a0 + a1)
        if k == 0:
            pts.append((math.cos(a0), math.sin(a0)))
            wts.append(1.0)
        r = 1.0 / w1
        pts.append((r * math.cos(am), r * math.sin(am)))
        wts.append(w1)
        pts.append((math.cos(a1), math.sin(a1)))
        wts.append(1.0)
    inner = np.repeat(np.arange(1, narcs) / narcs, 2)
    knots = np.concatenate([[0.0] * 3, inner, [1.0] * 3])
    return knots, np.array(pts), np.array(wts)


def _bezier_from_function(f, p: int, q: int) -> np.ndarray:
    """Bezier net ``(p+1, q+1, 3)`` of a polynomial map of degree <= (p, q) on [0,1]^2.

    Solves the Bernstein collocation system at equispaced parameters (exact up to
    rounding for polynomial input).
    """
    from math import comb
    s = np.linspace(0.0, 1.0, p + 1)
    t = np.linspace(0.0, 1.0, q + 1)
    bs = np.array([[comb(p, i) * x**i * (1 - x)**(p - i) for i in range(p + 1)] for x in s])
    bt = np.array([[comb(q, j) * y**j * (1 - y)**(q - j) for j in range(q + 1)] for y in t])
    uu, vv = np.meshgrid(s, t, indexing="ij")
    vals = f(uu, vv)  # (p+1, q+1, 3)
    a = np.linalg.solve(bs, vals.reshape(p + 1, -1)).reshape(p + 1, q + 1, 3)
    return np.linalg.solve(bt, a.transpose(1, 0, 2).reshape(q + 1, -1)).reshape(
        q + 1, p + 1, 3).transpose(1, 0, 2)


def _refined_polynomial(f, degree: int, n_ctrl: tuple[int, int]) -> NurbsSurface:
    nu = _count("n_ctrl[0]", n_ctrl[0], degree + 1)
    nv = _count("n_ctrl[1]", n_ctrl[1], degree + 1)
    net = _bezier_from_function(f, degree, degree)
    bez = np.concatenate([np.zeros(degree + 1), np.ones(degree + 1)])
    s = NurbsSurface(degree, degree, bez, bez, net)
    ku = _clamped_uniform(nu, degree)[degree + 1:-(degree + 1)]
    kv = _clamped_uniform(nv, degree)[degree + 1:-(degree + 1)]
    if ku.size:
        s = s.refine("u", ku)
    if kv.size:
        s = s.refine("v", kv)
    return s


def saddle(size: float = 100.0, height: float = 10.0, degree: int = 3,
           n_ctrl: tuple[int, int] = (6, 6)) -> NurbsSurface:
    """Hyperbolic paraboloid ``z = height * (x^2 - y^2) / (size/2)^2``, exact.

    Parameters
    ----------
    size : float
        Side of the square footprint, centred on the origin (mm).
    height : float
        ``z`` at the middle of the edges (``+height`` at ``y = 0``, ``-height`` at ``x = 0``).
    degree : int >= 2
        Degree in both directions.
    n_ctrl : (int, int)
        Control points per direction (uniform interior knots are inserted).
    """
    size = positive("size", size)
    height = float(height)
    degree = _count("degree", degree, 2)
    a = size / 2

    def f(u, v):
        x = -a + size * u
        y = -a + size * v
        return np.stack([x, y, height * (x * x - y * y) / (a * a)], axis=-1)

    return _refined_polynomial(f, degree, n_ctrl)


def cylinder_patch(radius: float = 50.0, length: float = 100.0,
                   angle: float = math.pi / 2, start_angle: float = 0.0) -> NurbsSurface:
    """Exact piece of the cylinder ``x^2 + y^2 = radius^2`` (axis z).

    u runs along the arc (rational quadratic) from ``start_angle`` to
    ``start_angle + angle``; v along the axis from ``z = 0`` to ``z = length``
    (linear).  The normal ``Su x Sv`` points outward.
    """
    radius = positive("radius", radius)
    length = positive("length", length)
    angle = positive("angle", angle)
    if angle > 2 * math.pi:
        raise InputError(f"angle must be <= 2 pi rad; received {angle}")
    ku, pts, w = _arc(start_angle, start_angle + angle)
    n = len(pts)
    cp = np.zeros((n, 2, 3))
    cp[:, :, 0] = radius * pts[:, 0:1]
    cp[:, :, 1] = radius * pts[:, 1:2]
    cp[:, 0, 2] = 0.0
    cp[:, 1, 2] = length
    weights = np.repeat(w[:, None], 2, axis=1)
    return NurbsSurface(2, 1, ku, [0.0, 0.0, 1.0, 1.0], cp, weights)


def sphere_patch(radius: float = 50.0, lon: tuple[float, float] = (0.0, math.pi / 2),
                 lat: tuple[float, float] = (-math.pi / 4, math.pi / 4),
                 center=(0.0, 0.0, 0.0)) -> NurbsSurface:
    """Exact piece of a sphere: the meridian arc ``lat`` revolved through ``lon``.

    Rational biquadratic (Piegl & Tiller A8.1, weights ``w_i * w_j``).  u runs in
    longitude, v in latitude; the normal ``Su x Sv`` points outward (away from
    ``center``).  A latitude of +-pi/2 makes a pole (degenerate normal).
    """
    radius = positive("radius", radius)
    lon0, lon1 = (float(x) for x in lon)
    lat0, lat1 = (float(x) for x in lat)
    if not lon0 < lon1 or lon1 - lon0 > 2 * math.pi:
        raise InputError(f"lon must be (lon0, lon1) with 0 < lon1 - lon0 <= 2 pi; received {lon}")
    if not (-math.pi / 2 <= lat0 < lat1 <= math.pi / 2):
        raise InputError(f"lat must be (lat0, lat1) with -pi/2 <= lat0 < lat1 <= pi/2; "
                         f"received {lat}")
    c = np.asarray(center, dtype=float).reshape(3)
    ku, pu, wu = _arc(lon0, lon1)  # unit circle in xy
    kv, pv, wv = _arc(lat0, lat1)  # (cos lat, sin lat) in (r, z)
    cp = np.empty((len(pu), len(pv), 3))
    cp[..., 0] = radius * pu[:, None, 0] * pv[None, :, 0]
    cp[..., 1] = radius * pu[:, None, 1] * pv[None, :, 0]
    cp[..., 2] = radius * np.broadcast_to(pv[None, :, 1], cp.shape[:2])
    cp += c
    return NurbsSurface(2, 2, ku, kv, cp, wu[:, None] * wv[None, :])


def bump(size: float = 100.0, height: float = 15.0, n_ctrl: int = 9,
         degree: int = 3) -> NurbsSurface:
    """A square plate (side ``size``, centred on the origin) with a smooth bump.

    Control heights ``height * sin^2(pi i/(n-1)) sin^2(pi j/(n-1))``; the border
    rows are flat (z = 0).  Convex on top, concave around the foot: a mixed
    curvature test piece.
    """
    size = positive("size", size)
    height = float(height)
    n = _count("n_ctrl", n_ctrl, 4)
    degree = _count("degree", degree, 1)
    if degree >= n:
        raise InputError(f"degree must be < n_ctrl = {n}; received {degree}")
    g = np.linspace(-size / 2, size / 2, n)
    s2 = np.sin(np.pi * np.arange(n) / (n - 1)) ** 2
    cp = np.empty((n, n, 3))
    cp[..., 0] = g[:, None]
    cp[..., 1] = g[None, :]
    cp[..., 2] = height * s2[:, None] * s2[None, :]
    k = _clamped_uniform(n, degree)
    return NurbsSurface(degree, degree, k, k, cp)


def twisted_blade(span: float = 80.0, chord: float = 40.0, twist: float = math.pi / 4,
                  camber: float = 6.0, n_chord: int = 7, root_z: float = 0.0) -> NurbsSurface:
    """A cambered, twisted ruled surface (cubic in u = chord, linear in v = span).

    The root section (at ``z = root_z``) and the tip section (at
    ``z = root_z + span``) are the same cambered arc of length ``chord`` in the
    xy-plane, the tip rotated by ``twist`` radians about z; straight rulings join
    them (as in flank-milled impeller blades).
    """
    span = positive("span", span)
    chord = positive("chord", chord)
    twist = float(twist)
    camber = float(camber)
    n = _count("n_chord", n_chord, 4)
    t = np.linspace(0.0, 1.0, n)
    x = chord * (t - 0.5)
    # Greville-point control heights of a parabola-like camber line
    y = 4.0 * camber * t * (1.0 - t)
    cp = np.zeros((n, 2, 3))
    for j, (ang, z) in enumerate(((-twist / 2, root_z), (twist / 2, root_z + span))):
        ca, sa = math.cos(ang), math.sin(ang)
        cp[:, j, 0] = ca * x - sa * y
        cp[:, j, 1] = sa * x + ca * y
        cp[:, j, 2] = z
    return NurbsSurface(3, 1, _clamped_uniform(n, 3), [0.0, 0.0, 1.0, 1.0], cp)
