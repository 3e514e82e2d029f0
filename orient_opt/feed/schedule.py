"""Time-optimal feed scheduling of a piecewise-linear joint path (classic look-ahead).

Model
-----
The controller interpolates the joints linearly inside each block (pose ``i`` to pose
``i+1``), exactly as a joint-space (G93 inverse-time) program is executed.  The whole
path is parameterised by one path parameter ``s`` whose length per block is

    L_i = hypot(|tip_{i+1} - tip_i|,  F_ref * max_j |dq_ij| / v_j)

(tip chord length combined with the length the reference feed ``F_ref`` covers in the
time the slowest joint needs for the block; the second term keeps pure-rotary blocks,
whose tip barely moves, well conditioned).  Inside block ``i`` the joint path is
``q = q_i + q'_i (s - s_i)`` with constant ``q'_i = dq_i / L_i``, so with path speed
``v = ds/dt`` and path acceleration ``u = d²s/dt²``:

* joint velocity  ``|q'_ij| v <= v_j``        ->  ``v <= vmax_i = min_j v_j / |q'_ij|``
* tip feed        ``|dtip_i|/L_i v <= F_i``   ->  ``v <= F_i L_i / |dtip_i|``
* joint accel.    ``|q'_ij| |u| <= a_j``      ->  ``|u| <= alpha_i = min_j a_j / |q'_ij|``

Every block has constant ``vmax_i`` and ``alpha_i`` so the time-optimal profile is the
classic one: a bound ``b_k`` on ``v²`` at each pose, a forward pass
``w_{k+1} = min(b_{k+1}, w_k + 2 alpha_k L_k)``, a backward pass, then a trapezoid (or
triangle) per block between the two pose speeds (e.g. Altintas & Erkorkmaz 2003;
the "bidirectional scan" of CNC look-ahead).  It is time-optimal for this model.

Junctions (corners)
-------------------
At pose ``k`` the joint direction jumps from ``q'_{k-1}`` to ``q'_k``, so at path speed
``v`` joint ``j`` changes velocity by ``|q'_kj - q'_{k-1,j}| v`` instantaneously.  We let
the controller make that change within a window ``tau_k = min(T, Lbar_k / v)``, where
``T`` is the servo period (LinuxCNC / DESIGN.md §5: 1 ms) and ``Lbar_k / v`` the time
spent in the two adjacent half blocks (``Lbar_k = (L_{k-1} + L_k) / 2``), and require
``|dq'_kj| v <= a_j tau_k``, i.e.

    v <= a_j T / |dq'_kj|            (coarse blocks: the corner is taken in one servo
                                      period, a "classic jerk" / velocity-jump limit)
    v² <= a_j Lbar_k / |dq'_kj|      (blocks shorter than a servo period: the discrete
                                      form of the curvature term |q''| v² <= a_j)

The velocity change at a junction and the tangential acceleration inside the blocks
are budgeted separately (not summed), as in classic look-ahead.  So on a densely
sampled smooth path the schedule matches TOPP (``|q' s'' + q'' s'²| <= a``) where only
one of the two terms is active; where both are, the models differ (measured: within
1 % of toppra on velocity-limited curves, about 4 % slower on a curvature-limited one,
see ``tests/test_feed.py``).  A finite difference whose stencil straddles a junction
can see up to ``a_j + jump_j / h``; inside blocks every limit holds exactly.  With the
default 1 ms servo period a coarse polyline is much slower than the smooth curve
through it (its corners are real corners); this is deliberate (path-exact, no corner
blending).  Jerk limits are not modelled (acceleration-limited trapezoids only).

Vectorisation of the passes
---------------------------
The forward recurrence ``w_{k+1} = min(b_{k+1}, w_k + c_k)`` is linear in the (min, +)
semiring, so with ``C_k = sum_{j<k} c_j`` its solution is
``w_k = C_k + min_{j<=k} (b_j - C_j)``: one ``np.minimum.accumulate``.  The backward
pass is the same on reversed arrays.  No Python loop; 1e5 poses take milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import as_float_array, positive
from ..errors import InputError, MachineError, ShapeError

__all__ = ["FeedSchedule", "schedule", "block_profile_time", "DEFAULT_SERVO_PERIOD_S"]

DEFAULT_SERVO_PERIOD_S = 1e-3


@dataclass(frozen=True)
class FeedSchedule:
    """Time-optimal traversal of a joint path (the result of :func:`schedule`).

    Attributes
    ----------
    times : (N,) float
        Time (s) at which each pose is reached; ``times[0] == 0``.
    block_times : (N-1,) float
        Duration (s) of each block.
    block_feed_mm_min : (N-1,) float
        Tip feed actually achieved per block: tip chord length / block time (mm/min);
        0 for zero-time (duplicate) blocks.
    inverse_time : (N-1,) float
        G93 inverse-time word per block, ``1 / block_time`` in 1/min (``inf`` for a
        zero-time duplicate block, which a post-processor should drop).
    cycle_time_s : float
        Total time.
    s : (N,) float
        Path parameter at each pose (mm-equivalent, see the module docstring).
    path_speed : (N,) float
        Path speed ``ds/dt`` at each pose (mm/s of ``s``).
    block_length : (N-1,) float
        ``L_i``, the path-parameter length of each block.
    block_vmax : (N-1,) float
        Bound on the path speed inside each block (joint velocity and feed).
    block_accel : (N-1,) float
        Bound on the path acceleration inside each block (joint acceleration).
    block_peak_speed : (N-1,) float
        Highest path speed reached inside each block.
    junction_speed : (N,) float
        Bound on the path speed at each pose from the junction model (``inf`` where
        there is no corner).
    servo_period_s : float
        Servo period used by the junction model.
    joints : (N, 5) float
        The scheduled joint path (copied), used by :meth:`evaluate`.
    """

    times: np.ndarray
    block_times: np.ndarray
    block_feed_mm_min: np.ndarray
    inverse_time: np.ndarray
    cycle_time_s: float
    s: np.ndarray
    path_speed: np.ndarray
    block_length: np.ndarray
    block_vmax: np.ndarray
    block_accel: np.ndarray
    block_peak_speed: np.ndarray
    junction_speed: np.ndarray
    servo_period_s: float
    joints: np.ndarray = field(repr=False)

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions, path parameter and path speed at times ``t``.

        Parameters
        ----------
        t : (M,) float
            Times in s; clipped to ``[0, cycle_time_s]``.

        Returns
        -------
        joints : (M, 5) float
            Joints on the piecewise-linear path at ``s(t)``.
        s : (M,) float
            Path parameter.
        speed : (M,) float
            Path speed ``ds/dt``.
        """
        t = np.clip(np.asarray(t, float).ravel(), 0.0, self.cycle_time_s)
        n = len(self.times)
        if n < 2 or self.cycle_time_s <= 0:
            return (np.repeat(self.joints[:1], len(t), axis=0), np.zeros(len(t)), np.zeros(len(t)))
        nz = np.flatnonzero(self.block_times > 0)
        starts = self.times[nz]
        k = nz[np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(nz) - 1)]
        tau = np.clip(t - self.times[k], 0.0, self.block_times[k])
        v0, v1 = self.path_speed[k], self.path_speed[k + 1]
        vp, al, L = self.block_peak_speed[k], self.block_accel[k], self.block_length[k]
        t1 = np.maximum(vp - v0, 0.0) / al
        t3 = np.maximum(vp - v1, 0.0) / al
        t2 = np.maximum(self.block_times[k] - t1 - t3, 0.0)
        d1 = (v0 + vp) * 0.5 * t1
        tb = np.clip(tau - t1, 0.0, t2)
        tc = np.clip(tau - t1 - t2, 0.0, t3)
        sl = np.where(tau > t1, d1 + vp * tb + vp * tc - 0.5 * al * tc**2, v0 * tau + 0.5 * al * tau**2)
        sl = np.clip(sl, 0.0, L)
        speed = np.where(tau <= t1, v0 + al * tau, np.where(tau <= t1 + t2, vp, vp - al * tc))
        frac = (sl / L)[:, None]
        q = self.joints[k] + frac * (self.joints[k + 1] - self.joints[k])
        return q, self.s[k] + sl, np.maximum(speed, 0.0)

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint trajectory at a fixed time step (e.g. the servo period).

        Returns
        -------
        t : (M,) float
            ``0, dt, 2 dt, ...`` up to the cycle time.
        joints : (M, 5) float
        """
        dt = positive("dt", dt)
        t = np.arange(0.0, self.cycle_time_s + 0.5 * dt, dt)
        return t, self.evaluate(t)[0]


def _machine_limits(machine) -> tuple[np.ndarray, np.ndarray]:
    try:
        vel = np.asarray(machine.velocity, float)
        acc = np.asarray(machine.acceleration, float)
    except AttributeError as exc:
        raise MachineError(f"machine must have velocity (5,) and acceleration (5,) limits; {exc}") from None
    for name, arr in (("machine.velocity", vel), ("machine.acceleration", acc)):
        if arr.shape != (5,):
            raise MachineError(f"{name} must have shape (5,); received shape {arr.shape}")
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise MachineError(f"{name} must be finite and > 0 for every axis; received {arr.tolist()}")
    return vel, acc


def block_profile_time(L, v0, v1, vmax, alpha) -> tuple[np.ndarray, np.ndarray]:
    """Duration and peak speed of the time-optimal trapezoid over each block.

    Parameters
    ----------
    L, v0, v1, vmax, alpha : (M,) float
        Block length, entry and exit speed, speed bound and acceleration bound
        (``v0, v1 <= vmax`` and ``|v1² - v0²| <= 2 alpha L`` up to rounding).

    Returns
    -------
    time : (M,) float
    peak : (M,) float
        Highest speed in the block (``vmax`` when the block cruises).
    """
    L, v0, v1, vmax, alpha = (np.asarray(x, float) for x in (L, v0, v1, vmax, alpha))
    peak = np.sqrt(np.maximum(0.5 * (v0**2 + v1**2) + alpha * L, 0.0))
    peak = np.maximum(np.minimum(peak, vmax), np.maximum(v0, v1))
    d_acc = np.maximum(peak**2 - v0**2, 0.0) / (2 * alpha)
    d_dec = np.maximum(peak**2 - v1**2, 0.0) / (2 * alpha)
    cruise = np.maximum(L - d_acc - d_dec, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (peak - v0) / alpha + (peak - v1) / alpha + np.where(cruise > 0, cruise / peak, 0.0)
    return t, peak


def _minplus_forward(b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Solve ``w_0 = b_0``, ``w_{k+1} = min(b_{k+1}, w_k + c_k)`` without a loop.

    ``w_k = C_k + min_{j<=k} (b_j - C_j)`` with ``C_k = sum_{j<k} c_j`` (a (min, +) linear
    recurrence, so one ``np.minimum.accumulate``).
    """
    C = np.concatenate(([0.0], np.cumsum(c)))
    w = C + np.minimum.accumulate(b - C)
    return np.minimum(w, b)


def schedule(machine, joints, tip, feed_mm_min, *, jerk: bool = False, stops=None,
             servo_period_s: float | None = None, start_speed: float = 0.0,
             end_speed: float = 0.0) -> FeedSchedule:
    """Time-optimal feed schedule of a joint path under axis and feed limits.

    Classic forward–backward look-ahead over the path parameter (see the module
    docstring for the model, the junction rule and the vectorised passes).

    Parameters
    ----------
    machine : Machine
        Needs ``velocity (5,)`` (mm/s, rad/s) and ``acceleration (5,)`` (mm/s²,
        rad/s²); ``servo_period_s`` is read from it when present.
    joints : (N, 5) float
        X, Y, Z (mm), rotary1, rotary2 (rad) per pose.
    tip : (N, 3) float
        Tool tip in workpiece coordinates (for the programmed feed).
    feed_mm_min : float or (N-1,) float
        Programmed tip feed (mm/min), per block if an array; ``inf`` marks a rapid
        (only the axis limits apply).
    jerk : bool
        Jerk-limited (S-curve) profiles are not implemented; ``True`` raises.
    stops : (N,) bool, optional
        Poses where the path speed must be zero (exact stop, e.g. before a retract).
    servo_period_s : float, optional
        Servo period of the junction model; default ``machine.servo_period_s`` or 1 ms.
    start_speed, end_speed : float
        Path speed at the first and last pose (default: start and end at rest).

    Returns
    -------
    FeedSchedule
    """
    if jerk:
        raise NotImplementedError(
            "jerk=True: jerk-limited (S-curve) feed profiles are not implemented; the "
            "schedule is acceleration-limited (trapezoidal). Call with jerk=False.")
    vel, acc = _machine_limits(machine)
    q = as_float_array("joints", joints, shape=(None, 5))
    n = len(q)
    p = as_float_array("tip", tip, shape=(n, 3)) if n else np.zeros((0, 3))
    if n < 1:
        raise ShapeError("joints must hold at least one pose; received shape (0, 5)")
    f = as_float_array("feed_mm_min", feed_mm_min, finite=False)
    if f.ndim == 0:
        f = np.full(max(n - 1, 0), float(f))
    elif f.shape != (n - 1,):
        raise ShapeError(f"feed_mm_min must be a scalar or have shape ({n - 1},) (one per block); "
                         f"received shape {f.shape}")
    if np.any(np.isnan(f)) or np.any(f <= 0):
        bad = int(np.flatnonzero(np.isnan(f) | (f <= 0))[0])
        raise InputError(f"feed_mm_min must be > 0 (inf for a rapid); received {f[bad]} at block {bad}")
    if servo_period_s is None:
        servo_period_s = getattr(machine, "servo_period_s", None) or DEFAULT_SERVO_PERIOD_S
    T = positive("servo_period_s", servo_period_s)
    stop = np.zeros(n, bool) if stops is None else np.asarray(stops, bool).ravel()
    if stop.shape != (n,):
        raise ShapeError(f"stops must have shape ({n},); received shape {stop.shape}")
    v_start = positive("start_speed", start_speed, allow_zero=True)
    v_end = positive("end_speed", end_speed, allow_zero=True)

    zeros_n1 = np.zeros(max(n - 1, 0))
    if n == 1:
        return FeedSchedule(np.zeros(1), zeros_n1, zeros_n1, zeros_n1, 0.0, np.zeros(1), np.zeros(1),
                            zeros_n1, zeros_n1, zeros_n1, zeros_n1, np.full(1, np.inf), T, q.copy())

    # Joint-wise arrays are kept as (5, N-1) rows: reductions over the 5 joints are then
    # element-wise ops on contiguous rows (much faster than axis=1 reductions of (N, 5)).
    dq = np.diff(q, axis=0)                                   # (N-1, 5)
    dqT = np.ascontiguousarray(dq.T)                          # (5, N-1)
    chord = np.linalg.norm(np.diff(p, axis=0), axis=1)        # (N-1,)
    f_s = f / 60.0                                            # mm/s
    finite_f = f_s[np.isfinite(f_s)]
    f_ref = float(finite_f.min()) if finite_f.size else float(np.min(vel[:3]))
    t_joint = _rowmax(np.abs(dqT) / vel[:, None])             # min block time by velocity
    L_all = np.hypot(chord, f_ref * t_joint)
    live = L_all > 1e-12 * max(1.0, float(L_all.max()))       # drop duplicate poses
    # Compressed problem over the live blocks: vertex m = pose where live block m-1 ends.
    blk = np.flatnonzero(live)
    m = len(blk)
    T_block = np.zeros(n - 1)
    if m == 0:
        s_all = np.zeros(n)
        return FeedSchedule(np.zeros(n), T_block, zeros_n1, np.full(n - 1, np.inf), 0.0, s_all,
                            np.zeros(n), L_all, zeros_n1, zeros_n1, zeros_n1, np.full(n, np.inf), T, q.copy())
    L = L_all[blk]
    qp = dqT[:, blk] / L                                      # (5, m) dq/ds per block
    aqp = np.abs(qp)
    with np.errstate(divide="ignore"):
        # min_j v_j / |q'_j| = 1 / max_j (|q'_j| / v_j)  (inf for a block no joint moves in)
        vmax = 1.0 / _rowmax(aqp / vel[:, None])
        ch = chord[blk]
        vfeed = np.where(ch > 0, f_s[blk] * L / np.where(ch > 0, ch, 1.0), np.inf)
        vmax = np.minimum(vmax, vfeed)
        alpha = 1.0 / _rowmax(aqp / acc[:, None])

        # junction bound at the m-1 interior vertices; both branches decrease in
        # |dq'_j| / a_j, so the binding joint is the one with the largest ratio
        r = _rowmax(np.abs(np.diff(qp, axis=1)) / acc[:, None])   # (m-1,)
        lbar = 0.5 * (L[:-1] + L[1:])
        vj = np.minimum(T / r, np.sqrt(lbar / r))
    vj_all = np.concatenate(([np.inf], vj, [np.inf]))          # (m+1,)

    vb = np.minimum(np.concatenate(([np.inf], vmax)), np.concatenate((vmax, [np.inf])))
    vb = np.minimum(vb, vj_all)
    # poses of compressed vertices: vertex 0 = pose blk[0], vertex i>0 = pose blk[i-1]+1
    vpose = np.concatenate(([blk[0]], blk + 1))
    # a stop anywhere in the run of duplicate poses that a vertex stands for counts
    run_id = np.cumsum(np.concatenate(([0], live.astype(int))))  # pose -> vertex index
    stop_v = np.zeros(m + 1, bool)
    np.logical_or.at(stop_v, run_id, stop)
    vb = np.where(stop_v, 0.0, vb)
    vb[0] = min(vb[0], v_start)
    vb[-1] = min(vb[-1], v_end)

    b = vb**2
    c = 2.0 * alpha * L
    w = _minplus_forward(b, c)
    w = _minplus_forward(w[::-1], c[::-1])[::-1]
    v = np.sqrt(np.maximum(w, 0.0))

    tb, peak = block_profile_time(L, v[:-1], v[1:], vmax, alpha)
    T_block[blk] = tb
    times = np.concatenate(([0.0], np.cumsum(T_block)))
    s_all = np.concatenate(([0.0], np.cumsum(np.where(live, L_all, 0.0))))
    speed_pose = v[run_id]
    full = lambda arr, fill=0.0: _scatter(n - 1, blk, arr, fill)  # noqa: E731
    with np.errstate(divide="ignore", invalid="ignore"):
        feed_ach = np.where(T_block > 0, chord / np.where(T_block > 0, T_block, 1.0) * 60.0, 0.0)
        inv = np.where(T_block > 0, 60.0 / np.where(T_block > 0, T_block, 1.0), np.inf)
    junction_pose = np.full(n, np.inf)
    junction_pose[vpose] = vj_all
    return FeedSchedule(
        times=times, block_times=T_block, block_feed_mm_min=feed_ach, inverse_time=inv,
        cycle_time_s=float(times[-1]), s=s_all, path_speed=speed_pose, block_length=L_all,
        block_vmax=full(vmax, np.inf), block_accel=full(alpha, np.inf),
        block_peak_speed=full(peak, 0.0), junction_speed=junction_pose, servo_period_s=T,
        joints=q.copy())


def _rowmax(a: np.ndarray) -> np.ndarray:
    """Max over the 5 joint rows of a (5, M) array, as element-wise maxima of rows."""
    out = a[0].copy()
    for row in a[1:]:
        np.maximum(out, row, out=out)
    return out


def _scatter(size: int, idx: np.ndarray, values: np.ndarray, fill: float) -> np.ndarray:
    out = np.full(size, fill, float)
    out[idx] = values
    return out
