"""The distance field's exact distance transform (collision._edt) against scipy.ndimage's."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import distance_transform_edt

from orient_opt.collision import build_field, field
from orient_opt.collision._edt import distance_to_marked
from orient_opt.collision.mesh import TriangleMesh
from orient_opt.nurbs import generators
from orient_opt.nurbs.mesh import tessellate


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), nx=st.integers(1, 24), ny=st.integers(1, 24), nz=st.integers(1, 24),
       density=st.sampled_from([0.0005, 0.01, 0.1, 0.6]))
def test_distance_to_marked_equals_scipy_edt_bit_for_bit(seed, nx, ny, nz, density):
    rng = np.random.default_rng(seed)
    marked = rng.random((nx, ny, nz)) < density
    marked[tuple(rng.integers(0, n) for n in (nx, ny, nz))] = True
    np.testing.assert_array_equal(distance_to_marked(marked), distance_transform_edt(~marked))


def test_distance_to_marked_of_one_node_is_the_euclidean_norm():
    marked = np.zeros((7, 5, 9), bool)
    marked[2, 4, 0] = True
    i, j, k = np.indices(marked.shape)
    np.testing.assert_array_equal(distance_to_marked(marked), np.sqrt((i - 2) ** 2 + (j - 4) ** 2 + k ** 2))


def test_distance_to_marked_refuses_a_flat_grid():
    with pytest.raises(ValueError, match="3-D"):
        distance_to_marked(np.ones((4, 4), bool))


@pytest.mark.parametrize("part", ["saddle", "bump", "sphere", "box"])
def test_the_field_equals_the_one_of_scipy_edt_and_labels(part, monkeypatch):
    if part in ("saddle", "bump"):
        mesh = tessellate(getattr(generators, part)(), 0.05)
    else:
        m = (trimesh.creation.icosphere(subdivisions=3, radius=20.0) if part == "sphere"
             else trimesh.creation.box(extents=(30.0, 20.0, 8.0)))
        mesh = TriangleMesh(m.vertices, m.faces)
    ours = build_field(mesh, max_nodes=60_000)
    monkeypatch.setattr(field, "_distance_to_marked", lambda marked: distance_transform_edt(~marked))
    ref = build_field(mesh, max_nodes=60_000)
    for name in ("origin", "lower", "side_grid", "aabb"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(ref, name), err_msg=name)
    assert (ours.h, ours.delta, ours.solid) == (ref.h, ref.delta, ref.solid) == (ref.h, ref.delta, part in ("sphere", "box"))
    assert (ours.side_grid == 1).any() and ((ours.side_grid == -1).any() == ours.solid)


def test_an_open_surface_field_marks_every_far_node_outside():
    import scipy.ndimage as ndi
    f = build_field(tessellate(generators.saddle(), 0.05), max_nodes=60_000)
    far = f.lower > 0.5 * f.h
    labels, n = ndi.label(far)
    assert n >= 1
    np.testing.assert_array_equal(f.side_grid, np.where(labels > 0, 1, 0).astype(np.int8))
