"""Every bad NURBS input raises its specific OrientOptError subclass, naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from orient_opt import errors
from orient_opt.nurbs import NurbsSurface, saddle

KNOTS = [0, 0, 0, 0.5, 1, 1, 1]  # 4 control points, degree 2
CP = np.zeros((4, 3, 3))


def make(**kw):
    args = dict(degree_u=2, degree_v=1, knots_u=KNOTS, knots_v=[0, 0, 0.5, 1, 1],
                control_points=CP, weights=None)
    args.update(kw)
    return NurbsSurface(**args)


def test_valid_reference_builds():
    assert make().shape == (4, 3)


def test_non_monotone_knots():
    with pytest.raises(errors.KnotVectorError, match=r"knots_u must be non-decreasing; received 0.5 at index 4 after 0.7"):
        make(knots_u=[0, 0, 0, 0.7, 0.5, 1, 1])


def test_wrong_knot_count_for_the_degree():
    with pytest.raises(errors.KnotVectorError, match=r"knots_v must have .* = 5 knots; received 4"):
        make(knots_v=[0, 0, 1, 1])


def test_too_much_multiplicity():
    with pytest.raises(errors.KnotVectorError, match="repeated 4 times"):
        make(knots_u=[0, 0, 0, 0, 1, 1, 1])


def test_empty_domain():
    with pytest.raises(errors.KnotVectorError, match="empty domain"):
        make(knots_v=[0, 0, 0, 0, 0])


def test_control_points_wrong_shape():
    with pytest.raises(errors.ShapeError, match=r"control_points must have shape \(nu, nv, 3\)"):
        make(control_points=np.zeros((4, 3, 2)))


def test_weights_shape_must_match_the_net():
    with pytest.raises(errors.ShapeError, match=r"weights must have shape \(nu, nv\) = \(4, 3\)"):
        make(weights=np.ones((3, 4)))


@pytest.mark.parametrize("field", ["control_points", "weights", "knots_u"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_and_inf_anywhere(field, bad):
    kw = {"control_points": CP.copy(), "weights": np.ones((4, 3)), "knots_u": np.array(KNOTS, float)}
    arr = kw[field]
    arr.flat[min(3, arr.size - 1)] = bad
    with pytest.raises(errors.NonFiniteError, match=f"{field} must be finite"):
        make(**kw)


@pytest.mark.parametrize("w", [0.0, -1.0])
def test_non_positive_weights(w):
    weights = np.ones((4, 3))
    weights[2, 1] = w
    with pytest.raises(errors.WeightError, match=r"weights must be > 0.*index \(2, 1\)"):
        make(weights=weights)


@pytest.mark.parametrize("deg", [0, -1, 1.5, True])
def test_degree_must_be_a_positive_integer(deg):
    with pytest.raises(errors.DegreeError, match="degree_u must be an integer >= 1"):
        make(degree_u=deg)


def test_too_few_control_points_for_the_degree():
    with pytest.raises(errors.DegreeError, match="degree_u = 5 needs at least 6"):
        make(degree_u=5, knots_u=[0] * 5 + [1] * 5)


@pytest.mark.parametrize("u,v,field", [(1.1, 0.5, "u"), (0.5, -0.01, "v")])
def test_parameters_outside_the_domain(u, v, field):
    s = saddle()
    with pytest.raises(errors.ParameterDomainError, match=f"{field} must lie in the surface domain"):
        s.evaluate(u, v)
    with pytest.raises(errors.ParameterDomainError):
        s.derivatives([0.5, u], [0.5, v])


def test_parameters_within_rounding_of_the_domain_are_clipped():
    s = saddle()
    np.testing.assert_allclose(s.evaluate(1 + 1e-14, -1e-14), s.evaluate(1.0, 0.0))


def test_nan_parameter():
    with pytest.raises(errors.NonFiniteError, match="u must be finite"):
        saddle().evaluate([0.5, np.nan], 0.5)


def test_grid_parameters_outside_the_domain():
    with pytest.raises(errors.ParameterDomainError, match="vs must lie"):
        saddle().grid([0.5], [0.5, 2.0])


def test_insert_knot_beyond_the_degree_multiplicity():
    s = saddle()  # degree 3
    with pytest.raises(errors.KnotVectorError, match="multiplicity 4 > degree_u = 3"):
        s.insert_knot("u", 0.3, times=4)
    t = s.insert_knot("u", 0.3, times=2)
    with pytest.raises(errors.KnotVectorError, match="insert at most 1"):
        t.insert_knot("u", 0.3, times=2)


def test_insert_knot_outside_domain_and_bad_direction():
    s = saddle()
    with pytest.raises(errors.ParameterDomainError, match="value \\(v\\) must lie in the domain"):
        s.insert_knot("v", 1.5)
    with pytest.raises(errors.InputError, match="direction must be 'u' or 'v'"):
        s.insert_knot("w", 0.5)
    with pytest.raises(errors.ParameterDomainError):
        s.refine("u", [0.2, 1.2])


def test_knot_for_control_point_argument_checks():
    s = saddle()
    with pytest.raises(errors.InputError, match=r"i must be an integer in \[0, 4\]"):
        s.knot_for_control_point("u", 5, 0, 0.5)
    with pytest.raises(errors.InputError, match=r"lam must lie in \[0, 1\]"):
        s.knot_for_control_point("v", 0, 1, 1.5)


def test_from_json_missing_keys_and_bad_text():
    with pytest.raises(errors.NurbsError, match=r"lacks the key\(s\) \['knots_v'\]"):
        NurbsSurface.from_json({"degree_u": 1, "degree_v": 1, "knots_u": [0, 0, 1, 1],
                                "control_points": [[[0, 0, 0]]]})
    with pytest.raises(errors.NurbsError, match="not valid JSON"):
        NurbsSurface.from_json("{not json")
    with pytest.raises(errors.MissingFileError):
        NurbsSurface.from_json("/nonexistent/surface.json")


def test_to_mesh_rejects_non_positive_tolerance():
    with pytest.raises(errors.ToleranceError, match="tol must be a finite chord tolerance > 0"):
        saddle().to_mesh(0.0)
