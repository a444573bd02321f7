"""One error hierarchy: every error geoswarm raises on purpose is a GeoswarmError, and names its parameter."""

import pytest

from geoswarm.codegen import errors
from geoswarm.codegen.errors import GeoswarmError, InputError, check_positive


@pytest.mark.parametrize(
    "name", ["InputError", "ParseError", "ManifestError", "BuildError", "SimulationError", "NonFiniteError"]
)
def test_every_error_is_a_geoswarm_error(name):
    assert issubclass(getattr(errors, name), GeoswarmError)


def test_input_errors_are_value_errors_and_non_finite_is_arithmetic():
    assert issubclass(InputError, ValueError) and issubclass(errors.ParseError, InputError)
    exc = errors.NonFiniteError("christoffel", 4)
    assert isinstance(exc, ArithmeticError) and exc.row == 4 and "row 4" in str(exc)


def test_cli_names_the_flag():
    exc = InputError("followers must be at least 3 (got 0)", param="followers")
    assert exc.for_cli() == "--followers must be at least 3 (got 0)"
    assert InputError("no_switch is odd", param="no_switch").for_cli() == "--no-switch is odd"
    assert InputError("plain message").for_cli() == "plain message"


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_check_positive(value):
    with pytest.raises(InputError, match="d must be a positive finite number") as info:
        check_positive("d", value)
    assert info.value.param == "d"
    assert check_positive("d", 0.1) == 0.1
