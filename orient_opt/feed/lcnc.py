"""A model of LinuxCNC 2.9's trajectory planner (TP) on five-axis G1/G0 programs.

LinuxCNC plans in its world coordinates: the joints under identity kinematics (our
joint-space programs), the tool tip plus the rotary angles under TCP kinematics.  The
rules below are what ``src/emc/tp/tp.c``, ``tc.c`` and ``blendmath.c`` of 2.9 do with a
block that moves a rotary axis; they are reimplemented here because LinuxCNC has no
library form of its planner (``benchmarks/bench_controller.py`` checks the model
against the running simulator).

Block limits (``emccanon.cc``)
    A block's length ``L`` is its XYZ length (its ABC length, in degrees, when only the
    rotaries move).  Its speed bound is the largest path speed at which no axis exceeds
    its velocity limit, ``L / max_j (d_j / v_j)``, further capped by
    ``[TRAJ]MAX_LINEAR_VELOCITY`` and by ``L / servo period``; its acceleration is
    ``L / max_j (d_j / a_j)``.  The requested speed is ``F`` (G94) or ``L * F`` (G93,
    F in 1/min), a rapid requests the speed bound.

No look-ahead with rotary motion (``tpSetupTangent``, ``tpCheckBlendArcType``)
    Tangent joining and arc blends are skipped when either block moves a rotary axis,
    so under ``G64`` every block keeps the *parabolic* termination: it ends at rest and
    the optimiser (``tpRunOptimization``, which only walks tangent blocks) never raises
    its final speed.  A parabolic block runs with **half** its acceleration
    (``tcGetOverallMaxAccel``: the blend's two blocks share the limit).

Parabolic blend (``tpComputeBlendVelocity``, ``tpUpdateBlend``)
    When a block on its final deceleration drops below its blend speed ``v_b``, the next
    block starts; their displacements add until the first one stops.  With the
    triangle speed ``v_r = min(v_target, sqrt(a' L))`` of each block,
    ``t_b = min(min(L1/v_r1, L2/v_r2), max(v_r1/a1', v_r2/a2'))`` and
    ``v_b = min(v_r, t_b a')`` per block; a ``G64 P`` tolerance ``T`` caps both at
    ``2 sqrt(a1' T / cos theta)``, ``theta = acos(-u1.u2) / 2`` from the blocks' XYZ
    directions (no cap when they are almost collinear).  The next block's speed is
    driven up in step with the first block's deceleration.

Consequences for the time
    Every block is a trapezoid that starts from rest (or from the ramp of the
    preceding blend) and ends at rest, overlapping its neighbours by the blend
    durations ``v_b / a'``: the path speed of a chain of short blocks cannot exceed
    ``sqrt(a' L)`` -- at 300 mm/s² a 1 mm block runs at most 12.2 mm/s, whatever the
    feed.  :func:`tp_time` returns the block times of that model; it is closed-form
    per block and vectorised.

Corner rounding
    During a blend the commanded point is ``P_k - r(t) w_1 + p(t) w_2`` (the remaining
    distance of the first block and the progress of the second along their world
    directions), so the machine cuts the corner.  :func:`corner_error` gives the
    distance from each corner's planned tip to the rounded path under a linear
    model of the tip in the world coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_float_array, positive
from ..errors import InputError, ShapeError
from .schedule import block_profile_time

__all__ = ["TPSettings", "TPTimes", "tp_time", "corner_error", "WorldForward"]

#: Displacements below this are no motion (``CART_FUZZ`` of ``emccanon.cc``).
CART_FUZZ = 1e-7
#: Blend speed cap is skipped when ``cos theta`` is below this (``TP_MIN_ARC_ANGLE``).
_MIN_COS_THETA = np.cos(np.pi / 2 - 1e-3)
#: Acceleration share of a parabolically blended block (``tcGetOverallMaxAccel``).
PARABOLIC_ACCEL_SCALE = 0.5


@dataclass(frozen=True)
class TPSettings:
    """The controller settings the TP model reads, in LinuxCNC's units (mm, deg, s).

    Parameters
    ----------
    velocity, acceleration : (5,) float
        World-axis limits ``[AXIS_*] MAX_VELOCITY / MAX_ACCELERATION`` of X Y Z (mm/s,
        mm/s²) and the two rotaries (deg/s, deg/s²), > 0.
    max_linear_velocity : float
        ``[TRAJ] MAX_LINEAR_VELOCITY`` (mm/s), inf for none.
    servo_period_s : float
        ``[EMCMOT] SERVO_PERIOD`` (= the trajectory period), s.
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    max_linear_velocity: float = np.inf
    servo_period_s: float = 1e-3

    def __post_init__(self):
        for name in ("velocity", "acceleration"):
            a = as_float_array(name, getattr(self, name))
            if a.shape != (5,) or np.any(a <= 0):
                raise InputError(f"TPSettings.{name} must hold 5 values > 0; received {a.tolist()}")
            object.__setattr__(self, name, a)
        object.__setattr__(self, "max_linear_velocity",
                           positive("max_linear_velocity", self.max_linear_velocity) if
                           np.isfinite(self.max_linear_velocity) else np.inf)
        object.__setattr__(self, "servo_period_s", positive("servo_period_s", self.servo_period_s))

    @classmethod
    def from_machine(cls, machine, max_linear_velocity: float = np.inf) -> "TPSettings":
        """Settings whose world-axis limits are ``machine``'s joint limits (rotaries in deg)."""
        conv = np.array([1, 1, 1, 180 / np.pi, 180 / np.pi])
        return cls(velocity=np.asarray(machine.velocity, float) * conv,
                   acceleration=np.asarray(machine.acceleration, float) * conv,
                   max_linear_velocity=max_linear_velocity,
                   servo_period_s=float(getattr(machine, "servo_period_s", 1e-3) or 1e-3))


@dataclass(frozen=True)
class TPTimes:
    """The TP model's timing of a block sequence (:func:`tp_time`).

    Attributes
    ----------
    block_times : (M,) float
        Time each block is active, from its start (its predecessor's blend start) to
        its end, s.
    start, end : (M,) float
        Start and end time of each block, s.
    total_s : float
        ``end[-1]``: the sequence from rest to rest.
    length : (M,) float
        Block length in the TP's units (mm; deg for rotary-only blocks).
    target : (M,) float
        Target speed (requested speed capped by the block's speed bound).
    accel : (M,) float
        Acceleration the block runs with (halved where it blends).
    peak : (M,) float
        Highest speed of the block.
    blend_speed : (M-1, 2) float
        Speeds of the two blocks of each junction when the blend starts (first block)
        and ends (second block); 0 at a stop.
    overlap : (M-1,) float
        Duration of each blend, s (0 at a stop).
    """

    block_times: np.ndarray
    start: np.ndarray
    end: np.ndarray
    total_s: float
    length: np.ndarray
    target: np.ndarray
    accel: np.ndarray
    peak: np.ndarray
    blend_speed: np.ndarray
    overlap: np.ndarray


def _block_geometry(coords: np.ndarray, settings: TPSettings):
    d = np.diff(coords, axis=0)                                  # (M, 5)
    ad = np.abs(d)
    ad[ad < CART_FUZZ] = 0.0
    xyz = np.sqrt(np.sum(ad[:, :3] ** 2, axis=1))
    abc = np.sqrt(np.sum(ad[:, 3:] ** 2, axis=1))
    cart = xyz > 0
    L = np.where(cart, xyz, abc)
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = np.max(ad / settings.velocity, axis=1)
        ta = np.max(ad / settings.acceleration, axis=1)
        vmax = np.where(tv > 0, L / tv, 0.0)
        acc = np.where(ta > 0, L / ta, 0.0)
        u = np.where(cart[:, None], d[:, :3] / np.where(cart, xyz, 1.0)[:, None], 0.0)
    vmax = np.where(cart, np.minimum(vmax, settings.max_linear_velocity), vmax)
    vmax = np.minimum(vmax, L / settings.servo_period_s)
    return L, vmax, acc, u, cart


def tp_time(coords, v_request, *, settings: TPSettings, tolerance: float = 0.0,
            stop_after=None, exact_stop=None) -> TPTimes:
    """Block times of a G1/G0 sequence under LinuxCNC 2.9's parabolic blending.

    Parameters
    ----------
    coords : (M+1, 5) float
        World positions the blocks run between (X Y Z mm, rotaries deg): the start
        point then each block's end point, as written in the program.
    v_request : (M,) float
        Requested speed of each block in TP length units per second (``F/60`` under
        G94, ``L * F / 60`` under G93); ``inf`` for a rapid (G0).
    settings : TPSettings
    tolerance : float
        The ``G64 P`` tolerance (mm), 0 for none.
    stop_after : (M,) bool, optional
        Blocks after which the motion queue runs dry (a dwell, a queue-busting M-code
        such as a kinematics switch, the program end): they end at rest and the next
        block starts from rest.  The last block always does.
    exact_stop : (M,) bool, optional
        Blocks whose termination is an exact stop (G61, or the block before the first
        feed after a spindle start, which waits for the spindle): they end at rest, and
        keep their full acceleration unless their predecessor blends into them.

    Returns
    -------
    TPTimes
    """
    q = as_float_array("coords", coords, shape=(None, 5))
    m = len(q) - 1
    if m < 1:
        raise ShapeError(f"coords must hold at least 2 points (one block); received shape {q.shape}")
    vr = as_float_array("v_request", v_request, shape=(m,), finite=False)
    if np.any(np.isnan(vr)) or np.any(vr <= 0):
        raise InputError("v_request must be > 0 (inf for a rapid) for every block")
    tol = positive("tolerance", tolerance, allow_zero=True)
    flags = []
    for name, f in (("stop_after", stop_after), ("exact_stop", exact_stop)):
        a = np.zeros(m, bool) if f is None else np.asarray(f, bool).ravel().copy()
        if a.shape != (m,):
            raise ShapeError(f"{name} must have shape ({m},); received shape {a.shape}")
        flags.append(a)
    rest, exact = flags
    rest[-1] = True

    L, vmax, acc, u, cart = _block_geometry(q, settings)
    live = (L > 0) & (acc > 0)
    z = np.zeros(m)
    if not live.any():
        return TPTimes(z, z, z, 0.0, L, z, z, z, np.zeros((m - 1, 2)), np.zeros(m - 1))
    # a zero-length block is dropped by the TP: its flags move to the live block before it
    idx = np.flatnonzero(live)
    prev_live = np.maximum.accumulate(np.where(live, np.arange(m), -1))
    rest_l, exact_l = np.zeros(m, bool), np.zeros(m, bool)
    for src, dst in ((rest, rest_l), (exact, exact_l)):
        hit = src & (prev_live >= 0)
        dst[prev_live[hit]] = True
    Li, vti, ui = L[idx], np.minimum(vr[idx], vmax[idx]), u[idx]
    ends_at_rest = rest_l[idx] | exact_l[idx]
    # blended blocks share the acceleration with their blend partner (half each): a block
    # blended into from its predecessor too, even one ending in an exact stop
    # (``tcGetAccelScale``: ``blend_prev`` or a parabolic termination)
    blend_prev = np.r_[False, ~ends_at_rest[:-1]]
    ai = np.where(exact_l[idx] & ~blend_prev, acc[idx], PARABOLIC_ACCEL_SCALE * acc[idx])
    vp = np.minimum(vti, np.sqrt(ai * Li))                     # triangle / cruise speed

    # junction k between live blocks k and k+1
    a1, a2, v1, v2, L1, L2 = ai[:-1], ai[1:], vp[:-1], vp[1:], Li[:-1], Li[1:]
    t_b = np.minimum(np.minimum(L1 / v1, L2 / v2), np.maximum(v1 / a1, v2 / a2))
    vb1 = np.minimum(v1, t_b * a1)
    vb2 = np.minimum(v2, t_b * a2)
    if tol > 0:
        dot = np.clip(np.sum(ui[:-1] * ui[1:], axis=1), -1.0, 1.0)
        cos_t = np.cos(np.arccos(-dot) / 2.0)
        both = cart[idx][:-1] & cart[idx][1:]
        capped = both & (cos_t > _MIN_COS_THETA)
        with np.errstate(divide="ignore", invalid="ignore"):
            v_tol = np.where(capped, 2.0 * np.sqrt(a1 * tol / np.where(capped, cos_t, 1.0)), np.inf)
        vb1, vb2 = np.minimum(vb1, v_tol), np.minimum(vb2, v_tol)
    blend = ~ends_at_rest[:-1]
    vb1, vb2 = np.where(blend, vb1, 0.0), np.where(blend, vb2, 0.0)

    def profile(v_start):
        # the blend starts at the first block's speed min(vb1, its peak) and lasts its
        # final ramp; the second block is driven from rest to v_start * vb2 / vb1 meanwhile,
        # then runs its own trapezoid to rest
        with np.errstate(divide="ignore", invalid="ignore"):
            v_in = np.where(vb1 > 0, v_start * vb2 / np.where(vb1 > 0, vb1, 1.0), 0.0)
        ov = v_start / a1
        v0 = np.concatenate(([0.0], v_in))
        ov_in = np.concatenate(([0.0], ov))
        d0 = 0.5 * v0 * ov_in
        t_rest, pk = block_profile_time(np.maximum(Li - d0, 0.0), v0, np.zeros_like(v0), vti, ai)
        return ov_in + t_rest, pk, ov, v_in

    T, peak, overlap, v_in = profile(vb1)
    T, peak, overlap, v_in = profile(np.minimum(vb1, peak[:-1]))   # a block that never reaches vb1
    start = np.concatenate(([0.0], np.cumsum(T[:-1] - overlap)))  # S_{k+1} = S_k + T_k - overlap_k
    end = start + T

    times, out_start, out_end = np.zeros(m), np.zeros(m), np.zeros(m)
    times[idx], out_start[idx], out_end[idx] = T, start, end
    dead = np.flatnonzero(~live)
    if dead.size:                                # dropped blocks take no time
        before = prev_live[dead]
        t_at = np.where(before >= 0, out_end[np.maximum(before, 0)], 0.0)
        out_start[dead] = out_end[dead] = t_at
    target, accel_all, peak_all = np.zeros(m), np.zeros(m), np.zeros(m)
    target[idx], accel_all[idx], peak_all[idx] = vti, ai, peak
    bs, ov = np.zeros((m - 1, 2)), np.zeros(m - 1)
    jpos = idx[1:] - 1                            # junction reported before the second block
    bs[jpos, 0], bs[jpos, 1], ov[jpos] = np.minimum(vb1, peak[:-1]), v_in, overlap
    return TPTimes(block_times=times, start=out_start, end=out_end, total_s=float(end[-1]),
                   length=L, target=target, accel=accel_all, peak=peak_all, blend_speed=bs, overlap=ov)


def corner_error(times: TPTimes, coords, tips, *, forward=None, samples: int = 17,
                 junctions=None) -> np.ndarray:
    """Distance from each corner's planned tip to the blended tip path, mm.

    During the blend at corner ``k`` the commanded world point is
    ``P_k - r(t) w_1 + p(t) w_2`` (``w = dP / L`` per block): ``r`` the first block's
    remaining distance (decelerating to rest at its acceleration) and ``p`` the
    second's progress (driven linearly up to its blend speed).  The tip there is
    ``forward(point)``, or -- without ``forward`` -- linear along each block between
    the planned ``tips``.

    Parameters
    ----------
    times : TPTimes
        From :func:`tp_time` on the same ``coords``.
    coords : (M+1, 5) float
        World points (mm, deg).
    tips : (M+1, 3) float
        Planned tool tip at each point (workpiece coordinates).
    forward : callable, optional
        ``(K, 5) world points -> (K, 3) tips`` (e.g. the machine's forward kinematics
        for a joint-space program); None: the tip is linear in the world coordinates
        (exact under TCP kinematics, whose world X Y Z is the tip).
    samples : int
        Instants of each blend searched for the closest approach.
    junctions : (M-1,) bool, optional
        Only these junctions are computed (the others get 0); default all.

    Returns
    -------
    (M-1,) float
        Per junction (between block k and k+1); 0 where the blocks do not blend.
    """
    q = as_float_array("coords", coords, shape=(None, 5))
    p = as_float_array("tips", tips, shape=(len(q), 3))
    L = times.length
    ov = times.overlap
    err = np.zeros(len(ov))
    blends = ov > 0
    if junctions is not None:
        blends &= np.asarray(junctions, bool)
    k = np.flatnonzero(blends)
    if k.size == 0:
        return err
    vb1, vb2 = times.blend_speed[k, 0], times.blend_speed[k, 1]
    a1 = times.accel[k]
    s = np.linspace(0.0, 1.0, samples)[None, :]                  # fraction of the blend
    tau = s * ov[k, None]
    r = (vb1[:, None] - a1[:, None] * tau) ** 2 / (2 * a1[:, None])
    pr = 0.5 * (vb2 / ov[k])[:, None] * tau ** 2
    if forward is None:
        g = np.diff(p, axis=0) / np.where(L > 0, L, 1.0)[:, None]
        dev = pr[..., None] * g[k + 1, None, :] - r[..., None] * g[k, None, :]
    else:
        w = np.diff(q, axis=0) / np.where(L > 0, L, 1.0)[:, None]
        tt = _table_table(forward)
        if tt is not None:
            kern, sense, dg, d, tilt_x = tt
            out = np.empty(len(k))
            kern(k, np.ascontiguousarray(q), w, np.ascontiguousarray(p), vb1, vb2, a1,
                 np.ascontiguousarray(ov[k]), s[0], sense, dg, d, tilt_x, out)
            err[k] = out
            return err
        pts = q[k + 1, None, :] - r[..., None] * w[k, None, :] + pr[..., None] * w[k + 1, None, :]
        tip = np.asarray(forward(pts.reshape(-1, 5)), float).reshape(len(k), samples, 3)
        dev = tip - p[k + 1, None, :]
    err[k] = _origin_to_polyline(dev)
    return err


class WorldForward:
    """Tool tips of world points under identity kinematics, a ``forward`` of
    :func:`corner_error`: ``(K, 5)`` joints with the rotaries in degrees -> ``(K, 3)``
    tips by ``machine``'s forward kinematics (:meth:`Machine.forward_tip`).

    On the table-table machines :func:`corner_error` runs it compiled
    (:mod:`._kernel`, the same bits) when numba is installed.
    """

    def __init__(self, machine):
        self.machine = machine

    def __call__(self, world) -> np.ndarray:
        q = np.array(world, float)
        q[:, 3:] = np.radians(q[:, 3:])
        return np.asarray(self.machine.forward_tip(q), float)


def _table_table(forward):
    """``(kernel, sense, offsets + gauge, offsets, tilt about X)`` of a
    :class:`WorldForward` of a table-table machine with numba installed, else None."""
    from ..kinematics.machine import TableTableAC, TableTableBC
    m = getattr(forward, "machine", None) if isinstance(forward, WorldForward) else None
    if type(m) not in (TableTableAC, TableTableBC):
        return None
    try:
        from ._kernel import corner_error_tt
    except ImportError:
        return None
    d = np.array(m.offsets, float)
    return (corner_error_tt, np.array(m.rotary_sense, float), d + np.array([0.0, 0.0, m.tool_length]), d,
            type(m) is TableTableAC)


def _origin_to_polyline(c: np.ndarray) -> np.ndarray:
    """Distance from the origin to the polyline through ``c[j, :, :]`` (J, S, 3), per j."""
    a, b = c[:, :-1], c[:, 1:]
    d = b - a
    dd = np.einsum("jsk,jsk->js", d, d)
    lam = np.clip(-np.einsum("jsk,jsk->js", a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    x = a + lam[..., None] * d
    return np.sqrt(np.einsum("jsk,jsk->js", x, x).min(axis=1))
