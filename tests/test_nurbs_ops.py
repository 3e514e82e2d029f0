"""Knot insertion / refinement, the paper's inverse insertion, interpolation,
tessellation and JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from orient_opt.nurbs import NurbsSurface, bump, interpolate_surface, saddle, sphere_patch
from orient_opt.nurbs.interpolate import mesh_params



def random_surface(rng, p, q):
    """Seeded random rational surface on [0, 1]^2 with a double interior knot."""
    def knots(n, d):
        inner = np.sort(rng.uniform(0.05, 0.95, n - d - 1))
        if inner.size >= 2 and d >= 2:
            inner[1] = inner[0]
        return np.concatenate([np.zeros(d + 1), inner, np.ones(d + 1)])
    nu = p + 1 + int(rng.integers(1, 4))
    nv = q + 1 + int(rng.integers(1, 4))
    return NurbsSurface(p, q, knots(nu, p), knots(nv, q), rng.normal(scale=10.0, size=(nu, nv, 3)),
                        rng.uniform(0.3, 3.0, size=(nu, nv)))


def max_change(a: NurbsSurface, b: NurbsSurface, n=400, seed=0) -> float:
    rng = np.random.default_rng(seed)
    (u0, u1), (v0, v1) = a.domain
    u = np.concatenate([rng.uniform(u0, u1, n), [u0, u1]])
    v = np.concatenate([rng.uniform(v0, v1, n), [v1, v0]])
    scale = np.abs(a.control_points).max()
    return float(np.abs(a.evaluate(u, v) - b.evaluate(u, v)).max() / scale)


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 5), st.integers(1, 4), st.sampled_from("uv"), st.integers(0, 2**31 - 1))
def test_insert_knot_leaves_the_rational_surface_unchanged(p, q, direction, seed):
    rng = np.random.default_rng(seed)
    s = random_surface(rng, p, q)
    deg = p if direction == "u" else q
    knots = s.knots_u if direction == "u" else s.knots_v
    value = float(knots[deg + 1]) if rng.random() < 0.3 else float(rng.uniform(0.01, 0.99))
    free = deg - int(np.count_nonzero(knots == value))
    if free < 1:
        value = 0.5 * value + 0.25  # a fresh knot
        free = deg - int(np.count_nonzero(knots == value))
    times = int(rng.integers(1, free + 1))
    t = s.insert_knot(direction, value, times)
    assert t.shape[0 if direction == "u" else 1] == s.shape[0 if direction == "u" else 1] + times
    assert max_change(s, t) < 1e-12


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 5), st.sampled_from("uv"), st.integers(0, 2**31 - 1))
def test_refine_leaves_the_surface_unchanged_and_equals_repeated_insertion(p, direction, seed):
    rng = np.random.default_rng(seed)
    s = random_surface(rng, p, p)
    values = np.sort(rng.uniform(0.0, 0.999, int(rng.integers(1, 6))))
    t = s.refine(direction, values)
    assert max_change(s, t) < 1e-12
    r = s
    for x in values:
        r = r.insert_knot(direction, float(x))
    np.testing.assert_allclose(t.knots_u, r.knots_u, atol=1e-15)
    np.testing.assert_allclose(t.knots_v, r.knots_v, atol=1e-15)
    np.testing.assert_allclose(t.control_points, r.control_points, rtol=1e-10, atol=1e-10)


def test_insertion_on_unclamped_knots_leaves_the_surface_unchanged():
    rng = np.random.default_rng(3)
    s = NurbsSurface(3, 2, np.arange(11.0), np.arange(8.0), rng.normal(size=(7, 5, 3)),
                     rng.uniform(0.5, 2, (7, 5)))
    t = s.insert_knot("u", 4.5, 2).refine("v", [2.2, 3.0, 4.7])
    assert max_change(s, t) < 1e-12


def test_knot_for_control_point_is_formula_6_and_7():
    s = saddle(n_ctrl=(6, 5))
    u = s.knot_for_control_point("u", 2, 1, 0.25)
    ku = s.knots_u
    assert u == pytest.approx(ku[3] + 0.25 * (ku[2 + 3 + 1] - ku[3]))
    v = s.knot_for_control_point("v", 0, 1, 0.5)
    kv = s.knots_v
    assert v == pytest.approx(kv[2] + 0.5 * (kv[1 + 3 + 1] - kv[2]))
    t = s.insert_knot("u", u).insert_knot("v", v)
    assert t.shape == (7, 6)
    assert max_change(s, t) < 1e-12


@pytest.mark.parametrize("direction", ["u", "v"])
def test_inverse_insertion_puts_the_new_control_point_on_the_edge_at_lam(direction):
    rng = np.random.default_rng(21)
    s = random_surface(rng, 3, 3)
    i, lam = 1, 0.3
    value = s.knot_for_control_point(direction, i, i, lam)
    t = s.insert_knot(direction, value)
    h, ht = s.homogeneous_control_points, t.homogeneous_control_points
    if direction == "v":
        h, ht = h.transpose(1, 0, 2), ht.transpose(1, 0, 2)
    np.testing.assert_allclose(ht[i + 1], (1 - lam) * h[i] + lam * h[i + 1], rtol=1e-12, atol=1e-12)


def test_paper_refinement_four_to_nine_control_points():
    # paper fig. 2: inserting one knot in u and one in v turns 2x2 into 3x3
    s = NurbsSurface(1, 1, [0, 0, 1, 1], [0, 0, 1, 1],
                     [[[0, 0, 0], [0, 10, 1]], [[10, 0, 2], [10, 10, 0]]])
    t = s.insert_knot("u", s.knot_for_control_point("u", 0, 0, 0.5))
    t = t.insert_knot("v", t.knot_for_control_point("v", 0, 0, 0.5))
    assert t.shape == (3, 3)
    np.testing.assert_allclose(t.control_points[1, 1], s.evaluate(0.5, 0.5))


@pytest.mark.parametrize("method", ["chord", "centripetal", "uniform"])
@pytest.mark.parametrize("degrees", [(3, 3), (2, 1), (5, 4)])
def test_interpolation_passes_through_its_data(method, degrees):
    rng = np.random.default_rng(4)
    m, n = 9, 7
    base = bump().grid(np.linspace(0, 1, m), np.linspace(0, 1, n))
    pts = base + rng.normal(scale=0.5, size=base.shape)
    s = interpolate_surface(pts, *degrees, method=method)
    u, v = mesh_params(pts, method)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    np.testing.assert_allclose(s.evaluate(uu, vv), pts, atol=1e-9)
    assert s.shape == (m, n)


def test_interpolation_reproduces_a_polynomial_surface_on_uniform_parameters():
    s0 = saddle(n_ctrl=(4, 4))  # a single bicubic Bezier patch
    us = np.linspace(0, 1, 4)
    s = interpolate_surface(s0.grid(us, us), 3, 3, method="uniform")
    rng = np.random.default_rng(0)
    u, v = rng.random(50), rng.random(50)
    np.testing.assert_allclose(s.evaluate(u, v), s0.evaluate(u, v), atol=1e-10)


def test_interpolation_rejects_too_few_points_and_bad_method():
    from orient_opt.errors import DegreeError, InputError, ShapeError
    with pytest.raises(DegreeError, match="degree_u = 3 needs at least 4 points"):
        interpolate_surface(np.zeros((3, 5, 3)), 3, 3)
    with pytest.raises(ShapeError, match="points must have shape"):
        interpolate_surface(np.zeros((5, 5)), 3, 3)
    with pytest.raises(InputError, match="method must be one of"):
        interpolate_surface(np.random.default_rng(0).random((5, 5, 3)), 3, 3, method="foo")


@pytest.mark.parametrize("surface", [saddle(), sphere_patch(), bump()], ids=["saddle", "sphere", "bump"])
def test_mesh_respects_the_chord_tolerance_on_independent_samples(surface):
    tol = 0.02
    mesh = surface.to_mesh(tol)
    assert mesh.metadata["chord_error"] <= tol
    # independent check: random surface points lie within tol of the mesh
    import trimesh
    rng = np.random.default_rng(9)
    pts = surface.evaluate(rng.random(300), rng.random(300))
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    assert dist.max() <= tol
    # and the mesh is not wastefully fine: halving the tolerance adds vertices
    assert len(surface.to_mesh(tol / 4).vertices) > 2 * len(mesh.vertices)


def test_mesh_faces_follow_the_surface_normal():
    s = sphere_patch()
    mesh = s.to_mesh(0.05)
    centres = mesh.triangles_center
    radial = centres / np.linalg.norm(centres, axis=1)[:, None]
    assert np.all(np.einsum("ij,ij->i", mesh.face_normals, radial) > 0.99)


def test_json_round_trip_is_exact():
    s = random_surface(np.random.default_rng(12), 3, 2)
    text = json.dumps(s.to_json())
    t = NurbsSurface.from_json(text)
    assert t.degree_u == s.degree_u and t.degree_v == s.degree_v
    np.testing.assert_array_equal(t.control_points, s.control_points)
    np.testing.assert_array_equal(t.weights, s.weights)
    np.testing.assert_array_equal(t.knots_u, s.knots_u)
    u = np.linspace(0, 1, 11)
    np.testing.assert_array_equal(t.evaluate(u, u[::-1]), s.evaluate(u, u[::-1]))
    assert NurbsSurface.from_json(s.to_json()).shape == s.shape


def test_json_of_a_non_rational_surface_has_null_weights(tmp_path):
    s = saddle()
    d = s.to_json()
    assert d["weights"] is None and d["type"] == "nurbs_surface"
    path = tmp_path / "s.json"
    path.write_text(json.dumps(d))
    assert not NurbsSurface.from_json(path).is_rational
