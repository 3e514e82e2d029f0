import pytest

from orient_opt import errors
from orient_opt._validate import as_float_array, positive


def test_every_error_derives_from_orient_opt_error():
    classes = [c for c in vars(errors).values() if isinstance(c, type) and issubclass(c, Exception)]
    assert len(classes) > 10
    for cls in classes:
        assert issubclass(cls, errors.OrientOptError)


def test_as_float_array_rejects_wrong_shape_naming_the_field():
    with pytest.raises(errors.ShapeError, match=r"cc_points must have shape \(n, 3\)"):
        as_float_array("cc_points", [[1.0, 2.0]], shape=(None, 3))


def test_as_float_array_rejects_nan_with_index():
    with pytest.raises(errors.NonFiniteError, match=r"weights must be finite.*index \(1,\)"):
        as_float_array("weights", [1.0, float("nan")])


def test_positive_rejects_zero():
    with pytest.raises(errors.InputError, match="chord_tol must be finite and > 0"):
        positive("chord_tol", 0.0)


def test_unknown_preset_message_has_no_keyerror_quotes():
    assert str(errors.UnknownPresetError("unknown machine 'x'")) == "unknown machine 'x'"
