"""Collision avoidance: admissible orientations and the optimise -> check -> tighten loop.

:func:`find_admissible` searches, for each colliding pose, a lead/tilt grid inside the
orientation cone around the nominal axis, nearest to the nominal first, and returns
the first clean axis ``a*`` together with a linear constraint on the tool axis for
the optimizer (:class:`orient_opt.optimize.AxisHalfSpace`, ``normal . axis >= offset``,
the one half-space type of every stage):

``mode="escape"``
    ``normal`` = the unit tangent at the nominal ``a0`` pointing to ``a*``
    (``a* - (a*.a0) a0``, normalised), ``offset = normal . a*``: the axis must lean
    at least as far as ``a*`` in the direction that cleared the collision.  Loose (it
    leaves the optimizer freedom to smooth) but not guaranteed clean.
``mode="cap"``
    ``normal = c``, ``offset = cos(beta)``: the axis stays in a cap of radius ``beta``
    around a centre ``c`` whose rim (8 samples) and centre were checked clean.  ``a*``
    (the clean axis nearest the nominal) lies on the rim: ``c`` is ``a*`` turned by
    ``beta`` further away from the nominal ``a0`` (:func:`cap_halfspace`), so the cap
    reaches into the clean region beyond ``a*`` instead of straddling the boundary of
    the collision zone that ``a*``, being nearest the nominal, sits on (a cap centred
    there must shrink until it pins the axis).  ``beta`` = half the grid step, halved until the rim is
    clean, down to 1e-3°; with ``a* = a0`` the cap is centred at ``a*``.

:func:`avoid` iterates: call ``plan_fn(halfspaces) -> axes`` (any optimizer), check,
add an escape constraint for each newly colliding pose and tighten a pose that
collides again to a cap (then to a smaller cap), until every pose is clean or
proven unreachable (no grid orientation in the cone clears it; the result names the
pose, the components that block it and how often), or ``max_iter`` is reached.
Unreachable poses do not stop the loop: the other poses are still constrained, so
the final plan is clean everywhere except at the reported poses.

Lead and tilt: with feed direction ``f`` (projected normal to ``a0``) and side
``s = a0 x f``, the grid axis for lead ``l`` and tilt ``t`` is
``normalize(a0 + tan(l) f + tan(t) s)``; the grid keeps ``|(l, t)| <= cone``.  With no
feed direction an arbitrary orthonormal frame around ``a0`` is used.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import as_float_array, positive
from ..errors import InputError, ShapeError
from ..optimize.halfspaces import AxisHalfSpace

__all__ = ["AxisHalfSpace", "Unreachable", "AdmissibleResult", "AvoidResult",
           "lead_tilt_grid", "find_admissible", "cap_halfspace", "avoid"]


@dataclass(frozen=True)
class Unreachable:
    """A pose that no orientation in the cone clears.

    Attributes
    ----------
    pose : int
    components : tuple of str
        The blocking components: those that are the first colliding component
        (bottom to top) of at least a quarter of the candidate orientations
        (at least the most frequent one).
    reason : str
        Human-readable explanation.
    """

    pose: int
    components: tuple
    reason: str


@dataclass(frozen=True, eq=False)
class AdmissibleResult:
    """Result of :func:`find_admissible`.

    Attributes
    ----------
    poses : (M,) int
        Poses searched.
    axes : (M, 3) float
        First clean axis per pose (NaN if unreachable).
    tips : (M, 3) float
        Tip for that axis (pivot rule).
    deviation_deg : (M,) float
        Angle between the admissible axis and the nominal one.
    lead_tilt_deg : (M, 2) float
        Lead and tilt of the admissible axis.
    halfspaces : list of AxisHalfSpace
    unreachable : list of Unreachable
    """

    poses: np.ndarray
    axes: np.ndarray
    tips: np.ndarray
    deviation_deg: np.ndarray
    lead_tilt_deg: np.ndarray
    halfspaces: list
    unreachable: list


@dataclass(frozen=True, eq=False)
class AvoidResult:
    """Result of :func:`avoid`.

    Attributes
    ----------
    status : str
        ``"ok"`` or ``"infeasible"``.
    reasons : list of str
    axes, tips : (N, 3) float
        Last plan.
    halfspaces : list of AxisHalfSpace
        Constraints of the last optimisation.
    iterations : int
        Optimiser calls.
    unreachable : list of Unreachable
    history : list of dict
        Per iteration: ``{"iteration", "colliding_poses", "counts"}``.
    report : CollisionReport
        Check of the last plan.
    """

    status: str
    reasons: list
    axes: np.ndarray
    tips: np.ndarray
    halfspaces: list
    iterations: int
    unreachable: list
    history: list = field(default_factory=list)
    report: object = None


def _frames(a0: np.ndarray, feed: np.ndarray | None):
    """Orthonormal (f, s) around each ``a0 (M, 3)``; ``f`` from ``feed`` when given."""
    if feed is None:
        ref = np.where(np.abs(a0[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    else:
        ref = feed
    f = ref - np.einsum("ij,ij->i", ref, a0)[:, None] * a0
    fn = np.linalg.norm(f, axis=1)
    bad = fn < 1e-9
    if bad.any():  # feed parallel to the axis: arbitrary frame
        alt = np.where(np.abs(a0[bad][:, [0]]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        f[bad] = alt - np.einsum("ij,ij->i", alt, a0[bad])[:, None] * a0[bad]
        fn[bad] = np.linalg.norm(f[bad], axis=1)
    f /= fn[:, None]
    s = np.cross(a0, f)
    return f, s


def lead_tilt_grid(cone_deg: float, steps: int) -> np.ndarray:
    """Lead/tilt pairs (rad) inside the cone, sorted by deviation from the nominal.

    Parameters
    ----------
    cone_deg : float
        Half-angle of the orientation cone.
    steps : int
        Grid points per half axis (the step is ``cone_deg / steps``).

    Returns
    -------
    (C, 2) float
        ``(lead, tilt)``; row 0 is ``(0, 0)``.  Sorted by the deviation angle
        ``atan(hypot(tan l, tan t))``, ties by polar angle (deterministic).
    """
    c = np.radians(cone_deg)
    g = np.linspace(-c, c, 2 * steps + 1)
    L, T = np.meshgrid(g, g, indexing="ij")
    L, T = L.ravel(), T.ravel()
    dev = np.arctan(np.hypot(np.tan(L), np.tan(T)))
    keep = dev <= c + 1e-12
    L, T, dev = L[keep], T[keep], dev[keep]
    order = np.lexsort((np.arctan2(T, L), np.round(dev, 12)))
    return np.stack([L[order], T[order]], axis=1)


def cap_halfspace(a_star, a0, beta):
    """Centre and offset of the caps of radius ``beta`` with ``a_star`` on the rim, on the
    side away from ``a0`` (see the module docstring, ``mode="cap"``).

    Parameters
    ----------
    a_star, a0 : (M, 3) float
        Unit clean axes and unit nominal axes.
    beta : (M,) float
        Cap radii (rad).

    Returns
    -------
    centre : (M, 3) float
        ``cos(beta) a* + sin(beta) d`` with ``d`` the unit tangent at ``a*`` of the great
        circle from ``a0`` through ``a*`` (pointing away from ``a0``); ``a*`` itself where
        ``a* = a0`` (no direction away).
    offset : (M,) float
        ``cos(beta)``: the cap is ``centre . axis >= offset``.
    """
    a_star = np.asarray(a_star, float).reshape(-1, 3)
    a0 = np.asarray(a0, float).reshape(-1, 3)
    beta = np.broadcast_to(np.asarray(beta, float), (len(a_star),))
    d = np.einsum("ij,ij->i", a0, a_star)[:, None] * a_star - a0   # -(a0 normal to a*)
    dn = np.linalg.norm(d, axis=1)
    away = dn > 1e-9
    d = np.where(away[:, None], d / np.where(away, dn, 1.0)[:, None], 0.0)
    centre = np.cos(beta)[:, None] * a_star + np.where(away, np.sin(beta), 0.0)[:, None] * d
    centre /= np.linalg.norm(centre, axis=1, keepdims=True)
    return centre, np.cos(beta)


def _ray_axes(a0, f, s, tan_lt, t):
    """``normalize(a0 + t (tan(l) f + tan(t) s))`` per row: ``(k, 3)`` axes at fraction
    ``t (k,)`` of the lead/tilt tangents ``tan_lt (k, 2)`` (the bisection of
    :func:`find_admissible`)."""
    v = a0 + (t * tan_lt[:, 0])[:, None] * f + (t * tan_lt[:, 1])[:, None] * s
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _grid_axes(a0, f, s, lt):
    """Candidate axes ``(M, C, 3)`` for lead/tilt pairs ``lt (C, 2)``."""
    v = (a0[:, None, :] + np.tan(lt[None, :, 0, None]) * f[:, None, :]
         + np.tan(lt[None, :, 1, None]) * s[:, None, :])
    return v / np.linalg.norm(v, axis=2, keepdims=True)


def find_admissible(checker, tips, axes, *, poses=None, nominal=None, pivots=None,
                    pivot_z: float | None = None, feed_dirs=None, cone_deg: float = 10.0,
                    steps: int = 8, mode: str = "escape", components=None,
                    modes=None, refine: int = 4, cache: dict | None = None) -> AdmissibleResult:
    """Search admissible orientations for the colliding poses.

    Parameters
    ----------
    checker : CollisionChecker
    tips, axes : (N, 3) float
        Current plan.
    poses : sequence of int, optional
        Poses to search; default the poses in collision in the current plan.
    nominal : (N, 3) float, optional
        Centre of the cone (default ``axes``).
    pivots : (N, 3) float, optional
        Points kept fixed when the axis turns (ball centres); default
        ``tips + pivot_z * axes`` with ``pivot_z`` = the ball radius (0 for other
        cutters: the tip is kept).
    feed_dirs : (N, 3) float, optional
        Feed directions defining lead (along ``f``) and tilt (along ``a0 x f``).
    cone_deg : float
        Half-angle of the search cone (use the optimizer's max deviation).
    steps : int
        Grid points per half axis.
    mode : {"escape", "cap"}
        Constraint type (module docstring); ``modes`` (per searched pose) overrides.
    components : sequence of str, optional
        Components to check.
    refine : int
        Bisection steps refining each clean grid axis toward the nominal along its ray
        (the boundary of the clean region within ``step / 2**refine``); 0 keeps the
        grid point.
    cache : dict, optional
        ``pose -> (axis, tip, deviation_deg, lead_tilt_deg)`` of clean axes found by
        earlier calls with the same pivots, nominal, feed directions, cone, grid,
        ``refine`` and components (the search depends on nothing else): those poses
        are not searched again, and the poses found now are added.  :func:`avoid`
        keeps one across its rounds.

    Returns
    -------
    AdmissibleResult
    """
    tips = as_float_array("tips", tips, shape=(None, 3))
    axes = as_float_array("axes", axes, shape=(None, 3))
    if len(tips) != len(axes):
        raise ShapeError(f"tips and axes must have the same length; received {len(tips)} and {len(axes)}")
    positive("cone_deg", cone_deg)
    if mode not in ("escape", "cap"):
        raise ShapeError(f"mode must be 'escape' or 'cap'; received {mode!r}")
    N = len(tips)
    h = checker.ball_radius if pivot_z is None else float(pivot_z)
    nominal = axes if nominal is None else as_float_array("nominal", nominal, shape=(N, 3))
    nominal = nominal / np.linalg.norm(nominal, axis=1, keepdims=True)
    pivots = (tips + h * axes) if pivots is None else as_float_array("pivots", pivots, shape=(N, 3))
    if poses is None:
        poses = checker.check(tips, axes, components=components, contacts=False,
                              first_hit=True).colliding_poses
    poses = np.asarray(poses, dtype=np.int64).reshape(-1)
    M = len(poses)
    empty = AdmissibleResult(poses, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                             np.zeros((0, 2)), [], [])
    if M == 0:
        return empty
    lt = lead_tilt_grid(cone_deg, steps)
    C = len(lt)
    cached = np.array([cache is not None and int(p) in cache for p in poses], dtype=bool)
    # exact shortcut: a ball end turning about its centre cannot clear a ball that
    # already touches (or lies inside) the part
    ball_blocked = np.zeros(M, dtype=bool)
    if (h > 0 and abs(h - checker.ball_radius) < 1e-12 and hasattr(checker, "ball_blocked")
            and not cached.all()):
        ball_blocked[~cached] = checker.ball_blocked(pivots[poses[~cached]])
    a0 = nominal[poses]
    fd = None if feed_dirs is None else as_float_array("feed_dirs", feed_dirs, shape=(N, 3))[poses]
    f, s = _frames(a0, fd)
    cand = _grid_axes(a0, f, s, lt)                                   # (M, C, 3)
    ctips = pivots[poses][:, None, :] - h * cand
    # evaluate the candidates in growing chunks (nearest first); a pose leaves the
    # search as soon as a chunk holds a clean orientation, so only unreachable poses
    # pay for the whole grid
    K = len(checker.components)
    col = np.zeros((M, C, K), dtype=bool)
    evaluated = np.zeros((M, C), dtype=bool)
    found = cached.copy()               # cached poses: clean axis known, not searched
    col[ball_blocked, :, checker.components.index("cutter") if ball_blocked.any() else 0] = True
    evaluated[ball_blocked] = True
    edges = np.unique(np.r_[0, np.ceil(C * np.linspace(0.0, 1.0, 9)[1:] ** 2).astype(int), C])
    for a, b in zip(edges[:-1], edges[1:]):
        rows = np.flatnonzero(~found & ~ball_blocked)
        if not len(rows):
            break
        rep = checker.check(ctips[rows, a:b].reshape(-1, 3), cand[rows, a:b].reshape(-1, 3),
                            components=components, contacts=False, first_hit=True)
        chunk = rep.in_collision.reshape(len(rows), b - a, K)
        col[rows, a:b] = chunk
        evaluated[rows, a:b] = True
        found[rows[~chunk.any(axis=2).all(axis=1)]] = True
    bad = col.any(axis=2) | ~evaluated
    ok_any = found
    first = np.argmax(~bad, axis=1)
    out_axes = np.full((M, 3), np.nan)
    out_tips = np.full((M, 3), np.nan)
    dev = np.full(M, np.nan)
    ltd = np.full((M, 2), np.nan)
    idx = np.flatnonzero(ok_any & ~cached)          # found by this call's search
    out_axes[idx] = cand[idx, first[idx]]
    out_tips[idx] = ctips[idx, first[idx]]
    lt_first = lt[first]                                              # (M, 2)
    # refine a* by bisection on the ray from the nominal: the axis normalize(a0 + t (tan l
    # f + tan t s)) with t in (0, 1] (t = 1 the grid point, t = 0 the colliding nominal).
    # The grid quantises a* to its step, so neighbouring poses' constraints would jump by
    # a whole step (a staircase for the smoothing); the refined a* follows the clean
    # boundary within step / 2**refine.  Only clean points are kept.
    ref = idx[first[idx] > 0]
    if refine and len(ref):
        lo = np.zeros(len(ref))
        hi = np.ones(len(ref))
        tl = np.tan(lt_first[ref])                                    # (k, 2)
        for _ in range(int(refine)):
            mid = 0.5 * (lo + hi)
            ax = _ray_axes(a0[ref], f[ref], s[ref], tl, mid)
            rep = checker.check(pivots[poses[ref]] - h * ax, ax, components=components,
                                contacts=False, first_hit=True)
            clean = ~rep.pose_in_collision
            hi = np.where(clean, mid, hi)
            lo = np.where(clean, lo, mid)
        ax = _ray_axes(a0[ref], f[ref], s[ref], tl, hi)
        out_axes[ref] = ax
        out_tips[ref] = pivots[poses[ref]] - h * ax
        lt_first[ref] = np.arctan(hi[:, None] * tl)
    dev[idx] = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", out_axes[idx], a0[idx]), -1, 1)))
    ltd[idx] = np.degrees(lt_first[idx])
    if cache is not None:
        for m in np.flatnonzero(cached):
            out_axes[m], out_tips[m], dev[m], ltd[m] = cache[int(poses[m])]
        for m in idx:
            cache[int(poses[m])] = (out_axes[m].copy(), out_tips[m].copy(), float(dev[m]),
                                    ltd[m].copy())

    halfspaces, unreachable = [], []
    step = np.radians(cone_deg) / steps
    cap_rows = []
    for m in range(M):
        pose = int(poses[m])
        if not ok_any[m] and ball_blocked[m]:
            unreachable.append(Unreachable(
                pose, ("cutter",),
                f"pose {pose}: the ball (radius {checker.ball_radius - checker.gouge_tol:g} mm "
                f"after the gouge tolerance, centre fixed by the contact point) touches the "
                f"part or lies inside it, so no orientation can clear it (gouge or contact "
                f"point inside the material)"))
            continue
        if not ok_any[m]:
            frac = col[m].mean(axis=0)
            comps = checker.components
            # frac: share of the candidates whose first colliding component (bottom
            # to top) is c; the blocking components are the ones above 1/4
            names = tuple(c for c, fr in sorted(zip(comps, frac), key=lambda x: -x[1])
                          if fr >= 0.25) or (comps[int(np.argmax(frac))],)
            detail = ", ".join(f"{c} {int(round(fr * C))}/{C}"
                               for c, fr in zip(comps, frac) if fr > 0)
            unreachable.append(Unreachable(
                pose, names,
                f"pose {pose}: none of the {C} lead/tilt orientations within {cone_deg:g} deg "
                f"of the nominal axis (grid step {np.degrees(step):.3g} deg) is collision-free; "
                f"first colliding component per orientation: {detail}"))
            continue
        pm = mode if modes is None else modes[m]
        a_star = out_axes[m]
        n = a_star - np.dot(a_star, a0[m]) * a0[m]
        n_len = np.linalg.norm(n)
        # escape needs a direction away from the nominal; a clean axis equal to the
        # nominal (up to rounding: arccos(1 - 1e-16) is ~1e-6 deg) gets a cap instead
        if pm == "escape" and n_len > 1e-9:
            n /= n_len
            halfspaces.append(AxisHalfSpace(pose=pose, normal=n, offset=float(np.dot(n, a_star))))
        else:
            cap_rows.append(m)
    # caps: a* on the rim, the centre beyond it (away from the nominal); verify the
    # centre and a clean rim, shrinking beta (the centre moves toward a*) until they are
    if cap_rows:
        rows = np.array(cap_rows)
        beta = np.full(len(rows), 0.5 * step)
        done = np.zeros(len(rows), dtype=bool)
        ang = 2 * np.pi * np.arange(8) / 8
        for _ in range(12):
            todo = np.flatnonzero(~done)
            if not len(todo):
                break
            r = rows[todo]
            centre, _ = cap_halfspace(out_axes[r], a0[r], beta[todo])
            fa, sa = _frames(centre, None)
            ring = (np.cos(beta[todo])[:, None, None] * centre[:, None, :]
                    + np.sin(beta[todo])[:, None, None]
                    * (np.cos(ang)[None, :, None] * fa[:, None, :]
                       + np.sin(ang)[None, :, None] * sa[:, None, :]))
            ring = np.concatenate([centre[:, None, :], ring], axis=1)     # (k, 9, 3)
            rt = pivots[poses[r]][:, None, :] - h * ring
            rr = checker.check(rt.reshape(-1, 3), ring.reshape(-1, 3), components=components,
                               contacts=False, first_hit=True)
            clean = ~rr.pose_in_collision.reshape(len(r), 9).any(axis=1)
            done[todo[clean]] = True
            beta[todo[~clean]] *= 0.5
            beta = np.maximum(beta, np.radians(1e-3))
        centre, offset = cap_halfspace(out_axes[rows], a0[rows], beta)
        for j, m in enumerate(rows):
            halfspaces.append(AxisHalfSpace(pose=int(poses[m]), normal=centre[j], offset=float(offset[j])))
    halfspaces.sort(key=lambda hs: hs.pose)
    return AdmissibleResult(poses, out_axes, out_tips, dev, ltd, halfspaces, unreachable)


def avoid(plan_fn, checker, nominal_axes, *, tips=None, pivots=None, pivot_z=None,
          feed_dirs=None, cone_deg: float = 10.0, steps: int = 8, max_iter: int = 6,
          components=None, refine: int = 4) -> AvoidResult:
    """Optimise -> check -> tighten until the plan is clean or provably infeasible.

    Parameters
    ----------
    plan_fn : callable
        ``plan_fn(halfspaces: list[AxisHalfSpace]) -> axes (N, 3)`` or
        ``-> (tips (N, 3), axes (N, 3))``; e.g. a closure around
        ``orient_opt.optimize.smooth``.
    checker : CollisionChecker
    nominal_axes : (N, 3) float
        Centre of the orientation cone (the optimizer's nominal axes).
    tips : (N, 3) float, optional
        Nominal tips; with ``pivot_z`` define the pivots (default pivot rule of
        :func:`find_admissible`).
    pivots : (N, 3) float, optional
        Fixed points (ball centres); tips of a plan are ``pivots - pivot_z * axes``
        when ``plan_fn`` returns axes only.
    cone_deg, steps, feed_dirs, components, refine
        As in :func:`find_admissible`.
    max_iter : int
        Maximum tightening rounds (``plan_fn`` is called at most ``max_iter + 1`` times).

    Returns
    -------
    AvoidResult
    """
    nominal_axes = as_float_array("nominal_axes", nominal_axes, shape=(None, 3))
    N = len(nominal_axes)
    if not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise InputError(f"max_iter must be an integer >= 0; received {max_iter!r}")
    h = checker.ball_radius if pivot_z is None else float(pivot_z)
    if pivots is None:
        if tips is None:
            raise ShapeError("avoid needs tips (N, 3) or pivots (N, 3); received neither")
        tips = as_float_array("tips", tips, shape=(N, 3))
        pivots = tips + h * nominal_axes
    pivots = as_float_array("pivots", pivots, shape=(N, 3))

    constraints: dict[int, object] = {}
    level: dict[int, int] = {}
    clean_axes: dict = {}   # find_admissible's cache (same search inputs every round)
    lost: dict[int, Unreachable] = {}   # proven unreachable: not searched again
    history = []
    rep = None
    cur_tips = cur_axes = None
    it = 0

    def finish(hs, iters):
        if lost:
            us = [lost[k] for k in sorted(lost)]
            return AvoidResult("infeasible", [u.reason for u in us], cur_axes, cur_tips, hs,
                               iters, us, history, rep)
        return AvoidResult("ok", [], cur_axes, cur_tips, hs, iters, [], history, rep)

    for it in range(max_iter + 1):
        hs = [constraints[k] for k in sorted(constraints)]
        out = plan_fn(hs)
        if isinstance(out, tuple):
            cur_tips, cur_axes = (np.asarray(o, dtype=np.float64) for o in out)
        else:
            cur_tips, cur_axes = None, out
        cur_axes = as_float_array("plan_fn axes", cur_axes, shape=(N, 3))
        cur_axes = cur_axes / np.linalg.norm(cur_axes, axis=1, keepdims=True)
        if cur_tips is None:    # the pivot rule on the unit axes
            cur_tips = pivots - h * cur_axes
        rep = checker.check(cur_tips, cur_axes, components=components, contacts=False)
        bad = np.array([p for p in rep.colliding_poses if int(p) not in lost], dtype=np.int64)
        history.append({"iteration": it, "colliding_poses": rep.colliding_poses.tolist(),
                        "counts": rep.counts()})
        if not len(bad):
            return finish(hs, it + 1)
        if it == max_iter:
            break
        modes = ["cap" if level.get(int(p), 0) >= 1 else "escape" for p in bad]
        adm = find_admissible(checker, cur_tips, cur_axes, poses=bad, nominal=nominal_axes,
                              pivots=pivots, pivot_z=h, feed_dirs=feed_dirs, cone_deg=cone_deg,
                              steps=steps, components=components, modes=modes, refine=refine,
                              cache=clean_axes)
        for u in adm.unreachable:
            lost[int(u.pose)] = u
        if not adm.halfspaces:  # nothing left to tighten
            return finish(hs, it + 1)
        where = {int(p): k for k, p in enumerate(adm.poses)}
        for hsp in adm.halfspaces:
            p = int(hsp.pose)
            lv = level.get(p, 0)
            if lv >= 2:  # already capped and still colliding: shrink the cap
                old = constraints[p]
                beta = min(np.arccos(np.clip(old.offset, -1, 1)) * 0.5 ** (lv - 1),
                           np.arccos(np.clip(hsp.offset, -1, 1)))
                # the smaller cap keeps this round's clean axis on its rim
                centre, off = cap_halfspace(adm.axes[where[p]], nominal_axes[p], beta)
                hsp = AxisHalfSpace(pose=p, normal=centre[0], offset=float(off[0]))
            constraints[p] = hsp
            level[p] = lv + 1
    still = [int(p) for p in rep.colliding_poses if int(p) not in lost]
    reasons = [f"still {len(still)} colliding poses after {max_iter} tightening rounds: "
               f"{still[:10]}"] + [lost[k].reason for k in sorted(lost)]
    return AvoidResult("infeasible", reasons, cur_axes, cur_tips,
                       [constraints[k] for k in sorted(constraints)], it + 1,
                       [lost[k] for k in sorted(lost)], history, rep)
