"""Exact sphere-versus-triangle-mesh tests on an AABB tree (numba), the checker's prefilter.

FCL answers one body per Python call; most (pose, piece) pairs near the surface are
decided by spheres instead, all at once in compiled code:

* an *outer* sphere (containing a slab of the piece) whose distance to every triangle
  exceeds its radius proves that slab clear;
* an *inner* sphere (inside the piece) that contains a point of some triangle proves
  the piece touches the surface;
* anything else is left to FCL.

The tree: triangles sorted by centroid, split at the median of the longest centroid
extent (top-down, iterative), leaves of up to ``_LEAF`` triangles, an AABB per node.
A query visits the nodes whose box comes within the outer radius; a node whose box
lies wholly inside the inner sphere is a hit at once (it holds a triangle); at the
leaves the exact point-triangle distance (Ericson, *Real-Time Collision Detection*,
5.1.5) decides.

:func:`inside` answers containment by ray parity on the same tree (three fixed ray
directions; a crossing that grazes an edge or vertex makes the next direction count).

Only importable with numba installed; the checker falls back to FCL otherwise.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["CLEAR", "HIT", "UNDECIDED", "build_tree", "classify", "decide_pairs", "grid_lower_bounds",
           "grid_sides", "inside"]

_JIT = dict(cache=True, nogil=True, error_model="numpy", boundscheck=False)
_LEAF = 4
CLEAR, HIT, UNDECIDED = 0, 1, 2


@numba.njit(**_JIT)
def build_tree(tris):
    """AABB tree of ``tris (n, 3, 3)``.

    Returns
    -------
    lo, hi : (m, 3) float
        Node boxes (``m < 2 n``).
    child : (m,) int
        First child (the second is ``child + 1``); -1 for a leaf.
    first, count : (m,) int
        Leaf triangles ``order[first : first + count]``.
    order : (n,) int
        Triangle permutation.
    """
    n = tris.shape[0]
    cen = np.empty((n, 3))
    for t in range(n):
        for k in range(3):
            cen[t, k] = (tris[t, 0, k] + tris[t, 1, k] + tris[t, 2, k]) / 3.0
    order = np.arange(n)
    cap = max(2 * n, 1)
    lo = np.empty((cap, 3))
    hi = np.empty((cap, 3))
    child = np.full(cap, -1, np.int64)
    first = np.zeros(cap, np.int64)
    count = np.zeros(cap, np.int64)
    first[0] = 0
    count[0] = n
    m = 1
    stack = np.empty(cap, np.int64)
    top = 0
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        node = stack[top]
        a, c = first[node], count[node]
        for k in range(3):
            lo[node, k] = np.inf
            hi[node, k] = -np.inf
        clo = np.full(3, np.inf)
        chi = np.full(3, -np.inf)
        for i in range(a, a + c):
            t = order[i]
            for v in range(3):
                for k in range(3):
                    x = tris[t, v, k]
                    if x < lo[node, k]:
                        lo[node, k] = x
                    if x > hi[node, k]:
                        hi[node, k] = x
            for k in range(3):
                if cen[t, k] < clo[k]:
                    clo[k] = cen[t, k]
                if cen[t, k] > chi[k]:
                    chi[k] = cen[t, k]
        if c <= _LEAF:
            continue
        axis = 0
        for k in range(1, 3):
            if chi[k] - clo[k] > chi[axis] - clo[axis]:
                axis = k
        seg = order[a:a + c].copy()
        keys = np.empty(c)
        for i in range(c):
            keys[i] = cen[seg[i], axis]
        srt = np.argsort(keys)
        for i in range(c):
            order[a + i] = seg[srt[i]]
        half = c // 2
        child[node] = m
        first[m], count[m] = a, half
        first[m + 1], count[m + 1] = a + half, c - half
        stack[top] = m
        stack[top + 1] = m + 1
        top += 2
        m += 2
    return lo[:m].copy(), hi[:m].copy(), child[:m].copy(), first[:m].copy(), \
        count[:m].copy(), order


@numba.njit(inline="always", **_JIT)
def _to_vertex(px, py, pz, t, v, abx, aby, abz, acx, acy, acz):
    """``p - t[v]`` and its dot products with the edges ``ab`` and ``ac``."""
    x, y, z = px - t[v, 0], py - t[v, 1], pz - t[v, 2]
    return x, y, z, abx * x + aby * y + abz * z, acx * x + acy * y + acz * z


@numba.njit(inline="always", **_JIT)
def _sq_minus(x, y, z, s, ex, ey, ez):
    """``|(x, y, z) - s e|^2``."""
    qx, qy, qz = x - s * ex, y - s * ey, z - s * ez
    return qx * qx + qy * qy + qz * qz


@numba.njit(inline="always", **_JIT)
def _vertex_or_edge(xp, yp, zp, own, other, v, a_own, apx, apy, apz, ex, ey, ez):
    """Ericson's tests of vertex ``x`` (B or C) and of the edge ``e`` from A to it:
    ``(True, squared distance)`` when the point lies in the vertex's region, then the
    edge's, else ``(False, 0)``.  ``own``, ``other``: ``(p - x)`` dotted with ``e`` and
    with the triangle's other edge from A; ``a_own``: ``(p - a) . e``; ``v``: the
    barycentric numerator of the edge."""
    if own >= 0.0 and other <= own:
        return True, xp * xp + yp * yp + zp * zp
    if v <= 0.0 and a_own >= 0.0 and own <= 0.0:
        return True, _sq_minus(apx, apy, apz, a_own / (a_own - own), ex, ey, ez)
    return False, 0.0


@numba.njit(**_JIT)
def _point_triangle_sq(px, py, pz, t):
    """Squared distance from a point to triangle ``t (3, 3)`` (Ericson 5.1.5)."""
    abx, aby, abz = t[1, 0] - t[0, 0], t[1, 1] - t[0, 1], t[1, 2] - t[0, 2]
    acx, acy, acz = t[2, 0] - t[0, 0], t[2, 1] - t[0, 1], t[2, 2] - t[0, 2]
    apx, apy, apz, d1, d2 = _to_vertex(px, py, pz, t, 0, abx, aby, abz, acx, acy, acz)
    if d1 <= 0.0 and d2 <= 0.0:
        return apx * apx + apy * apy + apz * apz
    bpx, bpy, bpz, d3, d4 = _to_vertex(px, py, pz, t, 1, abx, aby, abz, acx, acy, acz)
    vc = d1 * d4 - d3 * d2
    found, sq = _vertex_or_edge(bpx, bpy, bpz, d3, d4, vc, d1, apx, apy, apz, abx, aby, abz)
    if found:
        return sq
    cpx, cpy, cpz, d5, d6 = _to_vertex(px, py, pz, t, 2, abx, aby, abz, acx, acy, acz)
    vb = d5 * d2 - d1 * d6
    found, sq = _vertex_or_edge(cpx, cpy, cpz, d6, d5, vb, d2, apx, apy, apz, acx, acy, acz)
    if found:
        return sq
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return _sq_minus(bpx, bpy, bpz, (d4 - d3) / ((d4 - d3) + (d5 - d6)),
                         t[2, 0] - t[1, 0], t[2, 1] - t[1, 1], t[2, 2] - t[1, 2])
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    qx = apx - abx * v - acx * w
    qy = apy - aby * v - acy * w
    qz = apz - abz * v - acz * w
    return qx * qx + qy * qy + qz * qz


@numba.njit(inline="always", **_JIT)
def _descend(child, first, count, node, stack, top):
    """One step of a depth-first walk of the tree: an inner ``node``'s children pushed
    on ``stack``.  Returns the new top and the range of ``node``'s triangles in tree
    order (empty for an inner node)."""
    c = child[node]
    if c >= 0:
        stack[top] = c
        stack[top + 1] = c + 1
        return top + 2, 0, 0
    return top, first[node], first[node] + count[node]


@numba.njit(**_JIT)
def _classify_one(lo, hi, child, first, count, tris, px, py, pz, ri, ro, stack):
    """HIT, CLEAR or UNDECIDED of one sphere (see :func:`classify`)."""
    ri2 = ri * ri if ri > 0.0 else -1.0
    ro2 = max(ro, ri) ** 2  # an inner-only sphere (ro < 0) looks no farther than ri
    result = CLEAR
    top = 1
    stack[0] = 0
    while top > 0:
        top -= 1
        node = stack[top]
        dmin = 0.0
        dmax = 0.0
        for k in range(3):
            p = px if k == 0 else (py if k == 1 else pz)
            a = lo[node, k] - p
            b = p - hi[node, k]
            if a > 0.0:
                dmin += a * a
            elif b > 0.0:
                dmin += b * b
            e = max(abs(a), abs(b))
            dmax += e * e
        if dmin > ro2:
            continue
        if dmax < ri2:
            return HIT
        top, i0, i1 = _descend(child, first, count, node, stack, top)
        for i in range(i0, i1):
            d2 = _point_triangle_sq(px, py, pz, tris[i])
            if d2 < ri2:
                return HIT
            if d2 <= ro2:
                result = UNDECIDED
        # undecided where no hit can follow (no inner radius)
        if result == UNDECIDED and ri2 < 0.0:
            break
    return result


@numba.njit(**_JIT)
def classify(lo, hi, child, first, count, tris, centres, r_in, r_out, out):
    """``out[m]`` = HIT if a triangle point lies within ``r_in[m]`` of ``centres[m]``,
    CLEAR if none lies within ``r_out[m]``, else UNDECIDED; ``r_in < 0``: an outer-only
    sphere, ``r_out < 0``: an inner-only one.  ``tris`` in tree order."""
    stack = np.empty(128, np.int64)
    for m in range(centres.shape[0]):
        out[m] = _classify_one(lo, hi, child, first, count, tris, centres[m, 0], centres[m, 1],
                               centres[m, 2], r_in[m], r_out[m], stack)


@numba.njit(**_JIT, inline="always")
def _grid_axis(p, o, h, n, a0, a1):
    """One coordinate of :func:`_grid_lower_bound`: node index, whether it is in the
    grid, squared gap to the node, squared distance outside the AABB."""
    i = np.int64(np.rint((p - o) / h))
    ok = 0 <= i < n
    i = min(max(i, 0), n - 1)
    g = p - (o + i * h)
    e = max(a0 - p, 0.0) + max(p - a1, 0.0)
    return i, ok, g * g, e * e


@numba.njit(**_JIT)
def _grid_lower_bound(origin, h, lower, aabb, px, py, pz):
    """:meth:`.field.DistanceField.lower_bound` of one point, the same operations."""
    nx, ny, nz = lower.shape
    i, okx, gx, ex = _grid_axis(px, origin[0], h, nx, aabb[0, 0], aabb[1, 0])
    j, oky, gy, ey = _grid_axis(py, origin[1], h, ny, aabb[0, 1], aabb[1, 1])
    k, okz, gz, ez = _grid_axis(pz, origin[2], h, nz, aabb[0, 2], aabb[1, 2])
    gap2 = ((0.0 + gx) + gy) + gz
    d2 = ((0.0 + ex) + ey) + ez
    grid = lower[i, j, k] - np.sqrt(gap2) if (okx and oky and okz) else -np.inf
    return max(grid, np.sqrt(d2))


@numba.njit(**_JIT)
def grid_sides(origin, h, lower, side_grid, aabb, points, out):
    """:meth:`.field.DistanceField.side` of ``points (n, 3)`` into ``out (n,)`` int8."""
    nx, ny, nz = lower.shape
    for q in range(points.shape[0]):
        px, py, pz = points[q, 0], points[q, 1], points[q, 2]
        i, okx, gx, ex = _grid_axis(px, origin[0], h, nx, aabb[0, 0], aabb[1, 0])
        j, oky, gy, ey = _grid_axis(py, origin[1], h, ny, aabb[0, 1], aabb[1, 1])
        k, okz, gz, ez = _grid_axis(pz, origin[2], h, nz, aabb[0, 2], aabb[1, 2])
        gap = np.sqrt(((0.0 + gx) + gy) + gz)
        s = side_grid[i, j, k] if (okx and oky and okz and lower[i, j, k] - gap > 0.0) else 0
        out[q] = 1 if np.sqrt(((0.0 + ex) + ey) + ez) > 0.0 else s


@numba.njit(**_JIT)
def grid_lower_bounds(origin, h, lower, aabb, points, out):
    """:meth:`.field.DistanceField.lower_bound` of ``points (n, 3)`` into ``out (n,)``."""
    for i in range(points.shape[0]):
        out[i] = _grid_lower_bound(origin, h, lower, aabb, points[i, 0], points[i, 1], points[i, 2])


@numba.njit(**_JIT)
def _any_sphere(lo, hi, child, first, count, tris, use_grid, origin, h, lower, aabb,
                tx, ty, tz, ax, ay, az, z, r_in, r_out, idx, j0, j1, hit_only, stack):
    """Whether a sphere ``idx[j0:j1]`` of the pose (tip ``t``, axis ``a``) is HIT, or
    with ``hit_only`` False not CLEAR; bottom to top, the first such ends the test.
    With ``use_grid`` the grid lower bound settles the spheres that lie farther than
    their radius from the surface (CLEAR) before the tree is searched."""
    for j in range(j0, j1):
        s = idx[j]
        px, py, pz = tx + ax * z[s], ty + ay * z[s], tz + az * z[s]
        if use_grid and (_grid_lower_bound(origin, h, lower, aabb, px, py, pz)
                         > max(r_in[s], r_out[s])):
            continue
        c = _classify_one(lo, hi, child, first, count, tris, px, py, pz, r_in[s], r_out[s], stack)
        if c == HIT or (c != CLEAR and not hit_only):
            return True
    return False


@numba.njit(**_JIT)
def decide_pairs(lo, hi, child, first, count, tris, use_grid, origin, h, lower, aabb,
                 tips, axes, pair_n, pair_p, z, r_in, r_out, outer_ptr, outer_idx,
                 inner_ptr, inner_idx, out):
    """Sphere decision of the (pose, piece) pairs ``(pair_n[m], pair_p[m])``.

    ``out[m]`` = CLEAR when every outer sphere of the piece is CLEAR, else HIT when
    one of its inner spheres is HIT, else UNDECIDED (also for a piece without outer
    spheres).  A sphere ``s`` of pose ``n`` is centred at ``tips[n] + axes[n] * z[s]``;
    the outer spheres of piece ``p`` are ``outer_idx[outer_ptr[p]:outer_ptr[p + 1]]``,
    its inner spheres (``r_in > 0``) likewise (:func:`_any_sphere`).
    """
    stack = np.empty(128, np.int64)
    for m in range(pair_n.shape[0]):
        n, p = pair_n[m], pair_p[m]
        out[m] = UNDECIDED
        if outer_ptr[p + 1] == outer_ptr[p]:
            continue
        tx, ty, tz = tips[n, 0], tips[n, 1], tips[n, 2]
        ax, ay, az = axes[n, 0], axes[n, 1], axes[n, 2]
        if not _any_sphere(lo, hi, child, first, count, tris, use_grid, origin, h, lower, aabb,
                           tx, ty, tz, ax, ay, az, z, r_in, r_out, outer_idx, outer_ptr[p],
                           outer_ptr[p + 1], False, stack):
            out[m] = CLEAR
        elif _any_sphere(lo, hi, child, first, count, tris, use_grid, origin, h, lower, aabb,
                         tx, ty, tz, ax, ay, az, z, r_in, r_out, inner_idx, inner_ptr[p],
                         inner_ptr[p + 1], True, stack):
            out[m] = HIT


_RAYS = np.array([[0.3461, 0.5472, 0.7620], [-0.6310, 0.2717, 0.7266],
                  [0.5107, -0.8071, 0.2961]])


@numba.njit(**_JIT)
def _parity(lo, hi, child, first, count, tris, p, d, stack):
    """Crossings of the ray ``p + t d`` (t > 0) with the triangles, or -1 when a
    crossing is too close to an edge, a vertex or the origin to count reliably."""
    inv = np.empty(3)
    for k in range(3):
        inv[k] = 1.0 / d[k] if d[k] != 0.0 else np.inf
    crossings = 0
    top = 1
    stack[0] = 0
    while top > 0:
        top -= 1
        node = stack[top]
        t0, t1 = 0.0, np.inf
        for k in range(3):
            a = (lo[node, k] - p[k]) * inv[k]
            b = (hi[node, k] - p[k]) * inv[k]
            if a > b:
                a, b = b, a
            t0 = max(t0, a)
            t1 = min(t1, b)
        if t0 > t1:
            continue
        top, i0, i1 = _descend(child, first, count, node, stack, top)
        for i in range(i0, i1):
            t = tris[i]
            e1 = t[1] - t[0]
            e2 = t[2] - t[0]
            h0 = d[1] * e2[2] - d[2] * e2[1]
            h1 = d[2] * e2[0] - d[0] * e2[2]
            h2 = d[0] * e2[1] - d[1] * e2[0]
            det = e1[0] * h0 + e1[1] * h1 + e1[2] * h2
            scale = np.sqrt((e1 ** 2).sum() * (e2 ** 2).sum())
            if abs(det) <= 1e-12 * scale:
                continue  # ray parallel to the triangle's plane: no crossing
            f = 1.0 / det
            s0, s1, s2 = p[0] - t[0, 0], p[1] - t[0, 1], p[2] - t[0, 2]
            u = f * (s0 * h0 + s1 * h1 + s2 * h2)
            q0 = s1 * e1[2] - s2 * e1[1]
            q1 = s2 * e1[0] - s0 * e1[2]
            q2 = s0 * e1[1] - s1 * e1[0]
            v = f * (d[0] * q0 + d[1] * q1 + d[2] * q2)
            w = f * (e2[0] * q0 + e2[1] * q1 + e2[2] * q2)  # ray parameter
            eps = 1e-9
            if u < -eps or v < -eps or u + v > 1.0 + eps or w < -eps:
                continue
            if u < eps or v < eps or u + v > 1.0 - eps or w < eps:
                return -1
            crossings += 1
    return crossings


@numba.njit(**_JIT)
def inside(lo, hi, child, first, count, tris, points, out):
    """Ray parity of ``points (M, 3)``: ``out[m]`` 1 inside, 0 outside, -1 undecided
    (every ray grazed an edge); needs a closed mesh.  Up to three fixed directions."""
    stack = np.empty(128, np.int64)
    for m in range(points.shape[0]):
        out[m] = -1
        for r in range(_RAYS.shape[0]):
            d = _RAYS[r] / np.sqrt((_RAYS[r] ** 2).sum())
            n = _parity(lo, hi, child, first, count, tris, points[m], d, stack)
            if n >= 0:
                out[m] = n & 1
                break
