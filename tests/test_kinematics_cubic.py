"""kinematics._cubic: densification's interpolants give scipy.interpolate's bits (the oracle)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline, interp1d

from orient_opt.kinematics._cubic import linear, not_a_knot


def samples(seed: int, n: int):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(1e-6, 3.0, n)) * rng.uniform(0.01, 100.0) - rng.uniform(0, 50)
    y = rng.normal(size=(n, 2)) * rng.uniform(0.01, 100.0)
    return rng, x, y


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(4, 80))
def test_not_a_knot_equals_cubic_spline_bit_for_bit(seed, n):
    rng, x, y = samples(seed, n)
    t = np.concatenate([rng.uniform(x[0] - 2.0, x[-1] + 2.0, 300), x, 0.5 * (x[1:] + x[:-1])])
    np.testing.assert_array_equal(not_a_knot(x, y)(t), CubicSpline(x, y, axis=0, bc_type="not-a-knot")(t))


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(2, 6))
def test_linear_equals_interp1d_bit_for_bit(seed, n):
    rng, x, y = samples(seed, n)
    t = np.concatenate([rng.uniform(x[0], x[-1], 100), x])
    np.testing.assert_array_equal(linear(x, y)(t), interp1d(x, y, axis=0)(t))


def test_not_a_knot_reproduces_a_cubic_exactly_enough():
    x = np.array([0.0, 0.7, 1.1, 2.5, 3.0, 4.2])
    y = np.stack([x ** 3 - 2 * x, -0.5 * x ** 2 + 1], axis=1)
    t = np.linspace(-0.5, 4.5, 41)
    np.testing.assert_allclose(not_a_knot(x, y)(t), np.stack([t ** 3 - 2 * t, -0.5 * t ** 2 + 1], axis=1),
                               rtol=0, atol=1e-12)


def test_linear_refuses_points_outside_its_range():
    f = linear(np.array([0.0, 1.0]), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="must lie in"):
        f(np.array([1.5]))


@pytest.mark.parametrize("x, y, match", [(np.arange(3.0), np.zeros((3, 2)), "at least 4"),
                                         (np.array([0.0, 1.0, 1.0, 2.0]), np.zeros((4, 2)), "increasing"),
                                         (np.arange(4.0), np.zeros((3, 2)), "shape"),
                                         (np.arange(4.0), np.full((4, 2), np.nan), "finite")])
def test_not_a_knot_refuses_bad_samples(x, y, match):
    with pytest.raises(ValueError, match=match):
        not_a_knot(x, y)
