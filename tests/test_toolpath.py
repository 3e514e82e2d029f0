"""Tests for orient_opt.toolpath: iso-parametric passes, measured chord error and scallop."""

import math

import numpy as np
import pytest

from orient_opt.errors import OrientOptError, ToleranceError, ToolAxisError, ToolpathError
from orient_opt.nurbs import NurbsSurface
from orient_opt.nurbs.generators import cylinder_patch, saddle, sphere_patch
from orient_opt.tools import BallEnd, BullNose, FlatEnd, from_dict
from orient_opt.toolpath import (Toolpath, cl_from_cc, isoparametric, measure_chord_error,
                                 measure_scallop)

BALL = BallEnd(3.0, 12.0, 50.0)


def plane(lx=60.0, ly=40.0):
    cp = np.array([[[0, 0, 0], [0, ly, 0]], [[lx, 0, 0], [lx, ly, 0]]], float)
    return NurbsSurface(1, 1, [0, 0, 1, 1], [0, 0, 1, 1], cp)


@pytest.fixture(scope="module")
def cyl_path():
    surf = cylinder_patch(radius=50.0, length=10.0)  # u along the arc (rho = 50), v straight
    return surf, isoparametric(surf, BALL, direction="u", chord_tol=0.005, scallop_height=0.05)


@pytest.fixture(scope="module")
def plane_path():
    surf = plane()
    return surf, isoparametric(surf, BALL, direction="u", chord_tol=0.005, scallop_height=0.02,
                               max_step=4.0)


# ------------------------------------------------------------------ along the pass
def test_cylinder_every_segment_chord_error_within_tol(cyl_path):
    surf, tp = cyl_path
    err = measure_chord_error(surf, tp)
    seg = tp.segment_mask()
    assert np.all(np.isfinite(err[seg])) and np.all(np.isnan(err[~seg]))
    assert np.max(err[seg]) <= 0.005


def test_cylinder_step_matches_sqrt_8_rho_eps_within_5_percent(cyl_path):
    _, tp = cyl_path
    L = np.linalg.norm(np.diff(tp.cc_points, axis=0), axis=1)[tp.segment_mask()]
    analytic = math.sqrt(8 * 50.0 * 0.005)
    assert np.all(np.abs(L / analytic - 1.0) <= 0.05)


def test_measured_chord_error_equals_circle_sagitta(cyl_path):
    surf, tp = cyl_path
    seg = tp.segment_mask()
    L = np.linalg.norm(np.diff(tp.cc_points, axis=0), axis=1)[seg]
    sagitta = 50.0 - np.sqrt(50.0**2 - L**2 / 4)  # hand formula, independent of the code
    np.testing.assert_allclose(measure_chord_error(surf, tp)[seg], sagitta, rtol=1e-3)


def test_straight_passes_never_exceed_max_step():
    surf = plane()
    tp = isoparametric(surf, BALL, direction="u", chord_tol=0.01, scallop_height=0.05, max_step=2.5)
    L = np.linalg.norm(np.diff(tp.cc_points, axis=0), axis=1)[tp.segment_mask()]
    assert L.max() <= 2.5 + 1e-9
    assert L.max() > 2.0  # not needlessly short: 60 mm / ceil(60 / 2.5)


# ------------------------------------------------------------------ across passes
def test_plane_scallop_within_limit_and_within_10_percent(plane_path):
    surf, tp = plane_path
    h = measure_scallop(surf, tp, BALL)
    assert 0.9 * 0.02 <= h <= 0.02


def test_plane_measured_scallop_matches_hand_formula(plane_path):
    surf, tp = plane_path
    _, gaps = measure_scallop(surf, tp, BALL, per_gap=True)
    spacing = np.diff(tp.pass_params) * 40.0  # v in [0, 1] maps to 40 mm
    hand = np.sqrt(3.0**2 + spacing**2 / 4) - 3.0  # DESIGN §8 on a plane, worst point midway
    np.testing.assert_allclose(gaps, hand, rtol=1e-4, atol=1e-9)


def test_plane_stepover_close_to_flat_formula(plane_path):
    _, tp = plane_path
    spacing = np.diff(tp.pass_params)[:-1] * 40.0  # the last gap is clamped at the edge
    flat = 2 * math.sqrt(2 * 3.0 * 0.02 - 0.02**2)
    assert np.all(np.abs(spacing / flat - 1) < 0.05)


@pytest.mark.parametrize("name", ["saddle", "sphere"])
def test_curved_surfaces_meet_both_limits_everywhere(name):
    if name == "saddle":
        surf = saddle(size=40.0, height=6.0)
    else:
        surf = sphere_patch(radius=25.0, lon=(0.0, 1.0), lat=(-0.6, 0.6))
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05)
    assert np.nanmax(measure_chord_error(surf, tp)) <= 0.01
    h = measure_scallop(surf, tp, BALL)
    assert 0.5 * 0.05 < h <= 0.05


def test_convex_sphere_needs_closer_passes_than_plane():
    # the curvature correction: convex -> smaller step-over than on a plane
    surf = sphere_patch(radius=10.0, lon=(0.0, 1.0), lat=(-0.5, 0.5))
    tp = isoparametric(surf, BALL, direction="u", chord_tol=0.01, scallop_height=0.05)
    spacing = np.diff(tp.pass_params)[:-1] * 10.0  # latitude step * radius = arc on the surface
    flat = 2 * math.sqrt(2 * 3.0 * 0.05 - 0.05**2)
    assert np.all(spacing < flat)


def test_direction_v_also_meets_limits():
    surf = saddle(size=40.0, height=6.0)
    tp = isoparametric(surf, BALL, direction="v", chord_tol=0.01, scallop_height=0.05)
    assert np.allclose(tp.uv[tp.pass_index == 0, 0], tp.pass_params[0])  # passes at fixed u
    assert np.nanmax(measure_chord_error(surf, tp)) <= 0.01
    assert measure_scallop(surf, tp, BALL) <= 0.05


# ------------------------------------------------------------------ patterns
def test_zigzag_passes_alternate_direction(plane_path):
    _, tp = plane_path
    for k in range(tp.n_passes):
        u = tp.uv[tp.pass_index == k, 0]
        d = np.diff(u)
        assert np.all(d > 0) if k % 2 == 0 else np.all(d < 0)
        f = tp.feed_dirs[tp.pass_index == k]
        assert np.allclose(f, [1, 0, 0] if k % 2 == 0 else [-1, 0, 0], atol=1e-12)
    assert not tp.engaged_break.any()


def test_oneway_passes_same_direction_and_retract_each_pass():
    surf = plane()
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05, pattern="oneway")
    assert np.all(np.diff(tp.uv[:, 0])[tp.segment_mask()] > 0)
    starts = np.flatnonzero(np.diff(tp.pass_index) != 0) + 1
    assert np.array_equal(np.flatnonzero(tp.engaged_break), starts)
    assert tp.n_passes > 2


def test_pass_index_consecutive_and_uv_at_pass_param(plane_path):
    _, tp = plane_path
    assert np.array_equal(np.unique(tp.pass_index), np.arange(tp.n_passes))
    assert np.all(np.diff(tp.pass_index) >= 0)
    np.testing.assert_allclose(tp.uv[:, 1], tp.pass_params[tp.pass_index])


def test_margin_shrinks_domain():
    surf = plane()
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05, margin=3.0)
    assert tp.cc_points[:, 0].min() == pytest.approx(3.0) and tp.cc_points[:, 0].max() == pytest.approx(57.0)
    assert tp.cc_points[:, 1].min() == pytest.approx(3.0) and tp.cc_points[:, 1].max() == pytest.approx(37.0)


# ------------------------------------------------------------------ trimming
def _inside_even_odd(loops, pts):
    """Independent ray-casting oracle (matplotlib Path), even-odd over the loops."""
    from matplotlib.path import Path

    count = np.zeros(len(pts), int)
    for lp in loops:
        count += Path(np.asarray(lp)).contains_points(pts)
    return count % 2 == 1


def test_trim_hole_splits_passes_and_leaves_hole_empty():
    surf = plane()
    outer = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    hole = np.array([[0.4, 0.3], [0.6, 0.3], [0.6, 0.7], [0.4, 0.7]], float)
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05, trim=[outer, hole])
    in_hole = (tp.uv[:, 0] > 0.4) & (tp.uv[:, 0] < 0.6) & (tp.uv[:, 1] > 0.3) & (tp.uv[:, 1] < 0.7)
    assert not in_hole.any()
    crossing = (tp.pass_params > 0.3) & (tp.pass_params < 0.7)
    assert tp.engaged_break.sum() == crossing.sum()  # one retract per split pass (zigzag)
    # split ends lie on the hole's edges
    near_edge = np.isclose(tp.uv[:, 0], 0.4, atol=1e-6) | np.isclose(tp.uv[:, 0], 0.6, atol=1e-6)
    assert near_edge.sum() == 2 * crossing.sum()


@pytest.fixture(scope="module")
def impeller_faces():
    from pathlib import Path

    from orient_opt.io import read_step

    path = Path(__file__).resolve().parents[1] / "meshes" / "impeller.step"
    faces = read_step(path)
    # blade flanks: the large ruled cubic x linear faces
    return [f for f in faces if f.surface.degree_v == 1 and f.surface.shape == (10, 2)][:2]


def test_trimmed_impeller_blade_faces_points_only_inside_trim(impeller_faces):
    tool = BallEnd(2.0, 10.0, 50.0)
    assert len(impeller_faces) == 2
    for face in impeller_faces:
        tp = isoparametric(face, tool, chord_tol=0.02, scallop_height=0.05)
        assert len(tp) > 100
        assert np.all(_inside_even_odd(face.trim_loops, tp.uv))
        assert np.all(face.contains(tp.uv[:, 0], tp.uv[:, 1]))
        assert np.nanmax(measure_chord_error(face.surface, tp)) <= 0.02


# ------------------------------------------------------------------ strategies
def test_knots_strategy_places_points_at_refined_knots_and_meets_limits():
    surf = saddle(size=40.0, height=6.0)
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05, strategy="knots")
    ka, kw = tp.info["knots_along"], tp.info["knots_across"]
    assert np.all(np.isin(tp.uv[:, 0], ka)) and np.all(np.isin(tp.uv[:, 1], kw))
    # the refined surface is the same surface (knot insertion), CC points lie on the original
    np.testing.assert_allclose(tp.cc_points, surf.evaluate(tp.uv[:, 0], tp.uv[:, 1]), atol=1e-9)
    assert np.nanmax(measure_chord_error(surf, tp)) <= 0.01
    assert measure_scallop(surf, tp, BALL) <= 0.05


def test_uniform_strategy_given_counts_is_a_grid():
    surf = saddle(size=40.0, height=6.0)
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05, strategy="uniform",
                       n_points=(11, 7))
    assert len(tp) == 77 and tp.n_passes == 7
    np.testing.assert_allclose(np.unique(tp.uv[:, 0]), np.linspace(0, 1, 11))


def test_uniform_strategy_searched_meets_limits():
    surf = saddle(size=30.0, height=4.0)
    tp = isoparametric(surf, BALL, chord_tol=0.02, scallop_height=0.1, strategy="uniform")
    assert np.nanmax(measure_chord_error(surf, tp)) <= 0.02
    assert measure_scallop(surf, tp, BALL) <= 0.1


# ------------------------------------------------------------------ CL points
def test_ball_cl_points_centre_minus_axis(plane_path):
    _, tp = plane_path
    axis = np.array([0.0, math.sin(0.3), math.cos(0.3)])
    tips = tp.cl_points(BALL, np.broadcast_to(axis, tp.cc_points.shape))
    np.testing.assert_allclose(tips, tp.cc_points + 3.0 * tp.normals - 3.0 * axis)


@pytest.mark.parametrize("cutter", [FlatEnd(4.0, 10, 50), BullNose(4.0, 1.0, 10, 50), BallEnd(4.0, 10, 50)])
def test_cl_points_touch_plane_at_cc_for_tilted_cutters(cutter):
    # oracle: sample the cutter's bottom surface (torus tube / disc) in the tool frame,
    # place it with the computed tip, and check its lowest point is the CC point.
    th = 0.35
    k = np.array([math.sin(th), 0.0, math.cos(th)])
    cc = np.array([[1.0, 2.0, 0.0]])
    n = np.array([[0.0, 0.0, 1.0]])
    tip = cl_from_cc(cc, n, k, cutter)[0]
    r, a = cutter.corner_radius, cutter.radius - cutter.corner_radius
    phi, psi = np.meshgrid(np.linspace(0, 2 * np.pi, 721), np.linspace(-np.pi / 2, 0, 181))
    local = np.stack([(a + r * np.cos(psi)) * np.cos(phi), (a + r * np.cos(psi)) * np.sin(phi),
                      r + r * np.sin(psi)], -1).reshape(-1, 3)
    ex = np.cross([0, 1.0, 0], k)
    ex /= np.linalg.norm(ex)
    ey = np.cross(k, ex)
    world = tip + local @ np.stack([ex, ey, k])
    i = np.argmin(world[:, 2])
    assert world[i, 2] == pytest.approx(0.0, abs=1e-4)
    np.testing.assert_allclose(world[i], cc[0], atol=0.05)


def test_cl_points_reject_non_unit_axes(plane_path):
    _, tp = plane_path
    with pytest.raises(ToolAxisError, match="tool_axes"):
        tp.cl_points(BALL, np.array([0.0, 0.0, 2.0]))


def test_cl_points_accept_tool_assembly(plane_path):
    _, tp = plane_path
    a = from_dict({"type": "ball", "diameter": 6, "flute_length": 12, "overall_length": 50,
                   "gauge_length": 60})
    np.testing.assert_allclose(tp.cl_points(a), tp.cc_points)  # axis = normal: tip = cc


# ------------------------------------------------------------------ the Toolpath object
def test_toolpath_arrays_read_only_and_shaped(plane_path):
    _, tp = plane_path
    N = len(tp)
    assert tp.cc_points.shape == (N, 3) and tp.uv.shape == (N, 2) and tp.normals.shape == (N, 3)
    assert tp.feed_dirs.shape == (N, 3) and tp.pass_index.shape == (N,)
    assert tp.engaged_break.dtype == bool
    with pytest.raises(ValueError):
        tp.cc_points[0, 0] = 1.0
    np.testing.assert_allclose(np.linalg.norm(tp.normals, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(tp.feed_dirs, axis=1), 1.0)


def test_flip_normals_puts_tool_on_other_side():
    surf = plane()
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05, flip_normals=True)
    assert np.allclose(tp.normals, [0, 0, -1])


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("kw,field,err", [
    (dict(chord_tol=0.0), "chord_tol", ToleranceError),
    (dict(chord_tol=-0.01), "chord_tol", ToleranceError),
    (dict(scallop_height=0.0), "scallop_height", ToleranceError),
    (dict(scallop_height=-1.0), "scallop_height", ToleranceError),
    (dict(scallop_height=3.0), "scallop_height", ToleranceError),   # not smaller than R
    (dict(chord_tol=5.0), "chord_tol", ToleranceError),
    (dict(chord_tol=float("nan")), "chord_tol", ToleranceError),
    (dict(pattern="spiral"), "pattern", ToolpathError),
    (dict(direction="w"), "direction", ToolpathError),
    (dict(strategy="random"), "strategy", ToolpathError),
    (dict(margin=-1.0), "margin", ToolpathError),
    (dict(margin=100.0), "margin", ToolpathError),
    (dict(max_step=0.0), "max_step", ToolpathError),
    (dict(n_points=10), "n_points", ToolpathError),                # not with adaptive
    (dict(trim=[np.zeros((2, 2))]), "trim", OrientOptError),
])
def test_bad_inputs_raise_specific_errors_naming_field(kw, field, err):
    args = dict(chord_tol=0.01, scallop_height=0.05)
    args.update(kw)
    with pytest.raises(err, match=field):
        isoparametric(plane(), BALL, **args)


def test_tolerance_errors_are_value_errors():
    with pytest.raises(ValueError):
        isoparametric(plane(), BALL, chord_tol=0.0, scallop_height=0.05)


def test_measure_scallop_rejects_untilted_flat_end(plane_path):
    surf, tp = plane_path
    from orient_opt.errors import ToolError
    with pytest.raises(ToolError, match="tilt_rad"):
        measure_scallop(surf, tp, FlatEnd(3.0, 10, 50))


# ------------------------------------------------------------------ non-ball cutters
def test_tilted_bull_nose_stepover_uses_effective_radius():
    b = BullNose(4.0, 1.0, 10.0, 50.0)
    tilt = 0.2
    tp = isoparametric(plane(), b, chord_tol=0.01, scallop_height=0.02, tilt_rad=tilt)
    r_eff = 3.0 / math.sin(tilt) + 1.0  # hand value of a / sin(tilt) + r
    flat = 2 * math.sqrt(2 * r_eff * 0.02 - 0.02**2)
    spacing = np.diff(tp.pass_params)[:-1] * 40.0
    assert np.all(np.abs(spacing / flat - 1) < 0.05)
    assert measure_scallop(plane(), tp, b, tilt_rad=tilt) <= 0.02


def test_untilted_bull_nose_steps_over_its_flat_footprint():
    b = BullNose(4.0, 1.0, 10.0, 50.0)
    tp = isoparametric(plane(), b, chord_tol=0.01, scallop_height=0.02)
    spacing = np.diff(tp.pass_params)[:-1] * 40.0
    expect = 2 * 3.0 + 2 * math.sqrt(2 * 1.0 * 0.02 - 0.02**2)  # flat part + corner scallops
    np.testing.assert_allclose(spacing, expect, rtol=1e-6)


def test_cl_points_orient_the_normal_toward_the_tool_axis():
    cc = np.zeros((1, 3))
    up = np.array([[0.0, 0.0, 1.0]])
    k = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(cl_from_cc(cc, -up, k, BALL), cl_from_cc(cc, up, k, BALL))
    np.testing.assert_allclose(cl_from_cc(cc, up, k, BALL), cc)


# ------------------------------------------------------------------ property
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=6, deadline=None, derandomize=True)
@given(radius=st.floats(10.0, 200.0), tol=st.floats(0.001, 0.05))
def test_property_cylinder_chord_within_tol_and_step_near_analytic(radius, tol):
    surf = cylinder_patch(radius=radius, length=4.0, angle=1.0)
    tp = isoparametric(surf, BALL, chord_tol=tol, scallop_height=0.5, max_step=50.0)
    seg = tp.segment_mask()
    assert np.max(measure_chord_error(surf, tp)[seg]) <= tol
    L = np.linalg.norm(np.diff(tp.cc_points, axis=0), axis=1)[seg]
    n = len(L) // tp.n_passes  # segments per pass
    analytic = math.sqrt(8 * radius * tol)
    # equidistribution rounds the segment count up: step >= analytic * n / (n + 1)
    assert np.all(L <= analytic * 1.0 + 1e-9)
    assert np.all(L >= analytic * n / (n + 1) * 0.999)


# ----------------------------------------------------------------------------------
# exact nearest-segment distance with a k-d tree (SegmentSet) vs brute force
# ----------------------------------------------------------------------------------
def _naive_segments_distance(P, A, B):
    """Reference: every point against every segment, in plain numpy loops."""
    out = np.full(len(P), np.inf)
    for i, p in enumerate(P):
        for a, b in zip(A, B):
            d = b - a
            dd = float(d @ d)
            lam = 0.0 if dd == 0 else min(max(float((p - a) @ d) / dd, 0.0), 1.0)
            out[i] = min(out[i], float(np.linalg.norm(p - a - lam * d)))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_segment_set_distance_equals_brute_force_on_a_wiggly_polyline(seed):
    from orient_opt.toolpath._geom import SegmentSet

    rng = np.random.default_rng(seed)
    # an uneven polyline (segment lengths 0.01-3 mm, one zero-length) and points around it
    steps = rng.uniform(0.01, 3.0, 80)[:, None] * rng.normal(size=(80, 3))
    C = np.cumsum(np.vstack([np.zeros((1, 3)), steps]), axis=0)
    C[40] = C[39]
    A, B = C[:-1], C[1:]
    P = C[rng.integers(0, len(C), 200)] + rng.normal(scale=4.0, size=(200, 3))
    ref = _naive_segments_distance(P, A, B)
    tree = SegmentSet(A, B)
    tree.brute_max = 0                 # the k-d tree path, with its brute-force fallback
    brute = SegmentSet(A, B)
    brute.brute_max = len(A)
    for ss in (tree, brute):
        np.testing.assert_allclose(ss.distance(P), ref, rtol=0, atol=1e-12)


def test_segment_set_without_segments_gives_infinite_distance():
    from orient_opt.toolpath._geom import SegmentSet

    d = SegmentSet(np.zeros((0, 3)), np.zeros((0, 3))).distance(np.ones((3, 3)))
    assert d.shape == (3,) and np.all(np.isinf(d))


def _wiggly_polyline(rng, n_seg, offset):
    steps = rng.uniform(0.01, 3.0, n_seg)[:, None] * rng.normal(size=(n_seg, 3))
    C = offset + np.cumsum(np.vstack([np.zeros((1, 3)), steps]), axis=0)
    return C[:-1], C[1:]


@pytest.mark.parametrize("seed", [0, 1])
def test_pass_segments_distance_is_to_the_asked_pass_only(seed):
    """One k-d tree over many passes gives, per point, the exact distance to the nearest
    segment of the pass it asks for: passes that cross each other, a pass shorter than
    the k nearest queried (3 segments), an empty pass, and far points (the brute-force
    fallback) -- against the plain reference per pass."""
    from orient_opt.toolpath._geom import PassSegments

    rng = np.random.default_rng(seed)
    sets = [_wiggly_polyline(rng, 60, np.zeros(3)), _wiggly_polyline(rng, 3, np.ones(3)),
            (np.zeros((0, 3)), np.zeros((0, 3))), _wiggly_polyline(rng, 40, np.zeros(3))]
    ps = PassSegments(sets)
    P = rng.normal(scale=6.0, size=(300, 3))
    P[:10] *= 50.0                                      # far away
    which = rng.integers(0, len(sets), len(P))
    got = ps.distance(P, which)
    for k, (A, B) in enumerate(sets):
        sel = which == k
        ref = _naive_segments_distance(P[sel], A, B)
        np.testing.assert_allclose(got[sel], ref, rtol=0, atol=1e-12)
    assert np.all(np.isinf(got[which == 2])) and np.any(which == 2)


@pytest.mark.parametrize("name", ["saddle", "sphere"])
def test_measure_scallop_of_all_gaps_at_once_equals_one_gap_at_a_time(name):
    """measure_scallop solves every gap's columns together (one surface evaluation and
    one distance query per iteration); each gap's worst scallop equals gap_scallop on
    that gap alone with the per-pass SegmentSet."""
    from orient_opt.toolpath._geom import SegmentSet
    from orient_opt.toolpath.measure import _gap_columns_valid, gap_scallop

    if name == "saddle":
        surf = saddle(size=40.0, height=6.0)
    else:
        surf = sphere_patch(radius=25.0, lon=(0.0, 1.0), lat=(-0.6, 0.6))
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05)
    _, gaps = measure_scallop(surf, tp, BALL, per_gap=True)
    R = BALL.radius
    centres = tp.cc_points + R * tp.normals
    seg = tp.segment_mask()
    passes = []
    for k in range(tp.n_passes):
        idx = np.flatnonzero(tp.pass_index == k)
        s = idx[:-1][seg[idx[:-1]]]
        passes.append((float(np.median(tp.uv[idx, 1])), SegmentSet(centres[s], centres[s + 1]),
                       [tp.uv[idx, 0]]))
    passes.sort(key=lambda x: x[0])
    ref = []
    for (wa, sa, pa), (wb, sb, pb) in zip(passes, passes[1:]):
        allt = np.concatenate(pa + pb)
        t_cols = np.linspace(allt.min(), allt.max(), 129)
        h = gap_scallop(surf, "u", wa, wb, sa, sb, R, t_cols, _gap_columns_valid(t_cols, pa, pb))
        ref.append(np.nanmax(h))
    assert len(gaps) == len(ref) > 10
    np.testing.assert_allclose(gaps, ref, rtol=0, atol=1e-8)


def test_measure_scallop_boundary_adds_the_slivers_of_a_slanted_trim():
    """With a slanted trim edge consecutive passes end at different columns: the
    slivers there (covered by one pass only) count with ``boundary=True`` and only
    raise a gap's value; the gaps that have none are unchanged."""
    surf = plane()
    tri = np.array([[0, 0], [1, 0], [0.2, 1]], float)
    tp = isoparametric(surf, BALL, chord_tol=0.01, scallop_height=0.05, trim=[tri])
    h0, g0 = measure_scallop(surf, tp, BALL, trim=[tri], per_gap=True)
    h1, g1 = measure_scallop(surf, tp, BALL, trim=[tri], boundary=True, per_gap=True)
    assert h0 <= 0.05 + 1e-9
    assert np.all(g1 >= g0 - 1e-12)
    assert h1 > h0                      # the slivers along the slanted edge are deeper


def test_pass_segments_distance_in_chunks_equals_one_query(monkeypatch):
    from orient_opt.toolpath._geom import PassSegments

    rng = np.random.default_rng(5)
    sets = [_wiggly_polyline(rng, 30, np.zeros(3)), _wiggly_polyline(rng, 20, np.ones(3))]
    P = rng.normal(scale=5.0, size=(101, 3))
    which = rng.integers(0, 2, len(P))
    whole = PassSegments(sets).distance(P, which)
    ps = PassSegments(sets)
    monkeypatch.setattr(ps, "chunk", 7)
    np.testing.assert_array_equal(ps.distance(P, which), whole)


@pytest.mark.parametrize("masked", [False, True])
def test_compiled_nearest_segment_distance_equals_the_numpy_path_bit_for_bit(masked):
    pytest.importorskip("numba")
    from orient_opt.toolpath import _geom
    rng = np.random.default_rng(11)
    for scale in (1e-3, 1.0, 1e3):
        P = rng.normal(0, scale, (700, 3))
        A = rng.normal(0, scale, (90, 3))
        B = A + rng.normal(0, 0.1 * scale, (90, 3))
        B[:4] = A[:4]                                   # zero-length segments
        idx = rng.integers(0, 90, (700, 9))
        mask = rng.random((700, 9)) < 0.6 if masked else None
        got = _geom._nearest_of(P, idx, A, B, mask)
        want = _geom._nearest_of_numpy(P, idx, A, B, mask)
        assert np.array_equal(got, want)
        if masked:
            assert np.isinf(got).any() or mask.any(axis=1).all()


def test_cross3_is_numpy_cross_bit_for_bit():
    from orient_opt.toolpath._geom import cross3
    rng = np.random.default_rng(12)
    for scale in (1e-6, 1.0, 1e6):
        a, b = rng.normal(0, scale, (1000, 3)), rng.normal(0, scale, (1000, 3))
        assert np.array_equal(cross3(a, b), np.cross(a, b))
        assert np.array_equal(cross3(a[::3], b[::3]), np.cross(a[::3], b[::3]))


def test_compiled_windowed_distance_equals_the_numpy_path_bit_for_bit(monkeypatch):
    pytest.importorskip("numba")
    from orient_opt.toolpath import _geom
    rng = np.random.default_rng(13)
    seg_t = np.sort(rng.uniform(0, 1, 120))
    A = np.c_[seg_t * 50, rng.normal(0, 0.1, 120), rng.normal(0, 0.1, 120)]
    B = np.r_[A[1:], A[-1:] + 0.3]
    tq = rng.uniform(-0.1, 1.1, 900)
    P = np.c_[tq * 50, rng.normal(0, 2, 900), rng.normal(0, 2, 900)]
    got = _geom.point_segments_distance_windowed(P, tq, A, B, seg_t)
    starts = _geom.window_starts(tq, seg_t)
    same_starts = _geom.point_segments_distance_windowed(P, None, A, B, seg_t, starts=starts)
    monkeypatch.setattr(_geom, "_kernel_module", lambda: None)
    want = _geom.point_segments_distance_windowed(P, tq, A, B, seg_t)
    assert np.array_equal(got, want) and np.array_equal(same_starts, want)


def test_compiled_chord_deviation_equals_the_numpy_path_bit_for_bit():
    pytest.importorskip("numba")
    from orient_opt.toolpath import _geom, _kernel
    rng = np.random.default_rng(14)
    for scale in (1e-3, 1.0, 1e3):
        S = rng.normal(0, scale, (500, 17, 3))
        A, B = S[:, 0] + rng.normal(0, 1e-3 * scale, (500, 3)), S[:, -1].copy()
        B[:5] = A[:5]                                   # zero-length chords
        got = np.empty(500)
        _kernel.chord_deviation(S, A, B, got)
        assert np.array_equal(got, _geom._chord_deviation_numpy(S, A, B))
