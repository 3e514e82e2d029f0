"""Joint-limit violations of a plan (DESIGN.md §8 "limits")."""

from __future__ import annotations

import numpy as np

from .._validate import as_float_array
from ..errors import MachineError

__all__ = ["limit_violations"]


def _human(axis: int, value: np.ndarray) -> np.ndarray:
    """mm for the linear axes, degrees for the rotary ones."""
    return np.degrees(value) if axis >= 3 else value


def _add(details, poses, axes, kind, values, limits, names, units, max_details):
    for i, j, v, lim in zip(poses, axes, values, limits):
        if len(details) >= max_details:
            return
        details.append({"pose": int(i), "axis": names[j], "kind": kind,
                        "value": float(_human(j, v)), "limit": float(_human(j, lim)),
                        "unit": units[kind][0 if j < 3 else 1]})


_UNITS = {"position_min": ("mm", "deg"), "position_max": ("mm", "deg"),
          "velocity": ("mm/s", "deg/s"), "acceleration": ("mm/s^2", "deg/s^2"),
          "junction": ("mm/s", "deg/s")}


def limit_violations(machine, joints, schedule=None, *, tol: float = 1e-9, rel_tol: float = 1e-6,
                     max_details: int = 1000) -> tuple[int, list[dict]]:
    """Poses that violate a joint position limit, and with a schedule a rate limit.

    Parameters
    ----------
    machine : Machine
        ``position_min/max``, ``velocity``, ``acceleration`` (5,) and ``axis_names``.
    joints : (N, 5) float
        mm and rad.
    schedule : FeedSchedule, optional
        From :func:`orient_opt.feed.schedule`.  Per block, the peak joint velocity
        ``|dq_j / L| * peak_speed`` and the joint acceleration ``|dq_j / L| * accel``
        are checked against the limits (block ``i`` is reported at pose ``i``); at each
        corner the joint-velocity jump is checked against ``a_j * min(T, Lbar / v)``
        (the junction model of :mod:`orient_opt.feed.schedule`).
    tol : float
        Absolute tolerance on position limits (mm / rad).
    rel_tol : float
        Relative tolerance on rate limits.
    max_details : int
        Cap on the number of detail records (the count is always complete).

    Returns
    -------
    count : int
        Number of distinct poses with at least one violation.
    details : list of dict
        ``{"pose", "axis", "kind", "value", "limit", "unit"}`` with ``kind`` one of
        ``position_min``, ``position_max``, ``velocity``, ``acceleration``,
        ``junction``; values in mm or degrees.
    """
    q = as_float_array("joints", joints, shape=(None, 5))
    try:
        lo = np.asarray(machine.position_min, float)
        hi = np.asarray(machine.position_max, float)
        names = list(getattr(machine, "axis_names", ("X", "Y", "Z", "R1", "R2")))
    except AttributeError as exc:
        raise MachineError(f"machine must have position_min/max (5,); {exc}") from None
    bad = np.zeros(len(q), bool)
    details: list[dict] = []
    below = q < lo - tol
    above = q > hi + tol
    bad |= below.any(axis=1) | above.any(axis=1)
    for mask, kind, lim in ((below, "position_min", lo), (above, "position_max", hi)):
        i, j = np.nonzero(mask)
        _add(details, i, j, kind, q[i, j], lim[j], names, _UNITS, max_details)

    if schedule is not None and len(q) > 1:
        vel = np.asarray(machine.velocity, float)
        acc = np.asarray(machine.acceleration, float)
        L = np.asarray(schedule.block_length, float)
        live = L > 1e-12
        qp = np.zeros((len(q) - 1, 5))
        qp[live] = np.diff(q, axis=0)[live] / L[live, None]
        aqp = np.abs(qp)
        v_blk = aqp * np.asarray(schedule.block_peak_speed, float)[:, None]
        a_used = np.where(np.isfinite(schedule.block_accel), schedule.block_accel, 0.0)
        a_blk = aqp * np.asarray(a_used, float)[:, None]
        for arr, lim, kind in ((v_blk, vel, "velocity"), (a_blk, acc, "acceleration")):
            m = arr > lim * (1 + rel_tol)
            i, j = np.nonzero(m)
            bad[i] |= True
            _add(details, i, j, kind, arr[i, j], lim[j], names, _UNITS, max_details)
        idx = np.flatnonzero(live)
        if len(idx) > 1:
            speed = np.asarray(schedule.path_speed, float)[idx[1:]]
            jump = np.abs(np.diff(qp[idx], axis=0)) * speed[:, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                tau = np.minimum(schedule.servo_period_s, 0.5 * (L[idx[:-1]] + L[idx[1:]]) / speed)
            allow = acc * np.where(np.isfinite(tau), tau, schedule.servo_period_s)[:, None]
            m = jump > allow * (1 + rel_tol) + 1e-12
            r, j = np.nonzero(m)
            poses = idx[1:][r]
            bad[poses] |= True
            _add(details, poses, j, "junction", jump[r, j], allow[r, j], names, _UNITS, max_details)
    return int(np.count_nonzero(bad)), details
