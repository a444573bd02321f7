"""One error hierarchy: every error geoswarm raises on purpose is a GeoswarmError, and names its parameter."""

import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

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


# Item 9 of issue 20: every input class a hostile user tries is one line on stderr naming the flag and the
# cause, exit 2, no traceback and no file written.
GEN = ["generate", "sin(x/a) + y", "--coords", "x,y", "--name", "p", "--out", "p"]
MESSAGES = [
    (["--param", "a=nan"], "--param a=nan: a value must be a finite real number"),
    (["--param", "a=inf"], "--param a=inf: a value must be a finite real number"),
    (["--param", "a=-Infinity"], "--param a=-Infinity: a value must be a finite real number"),
    (["--param", "a=1e400"], "--param a=1e400: a non-finite number"),
    (["--param", "a=10**400"], "--param a=10**400: exponent larger than"),
    (["--param", "a", "--default", "a=nan"], "--default a=nan: a value must be a finite real number"),
    (["--param", "x=2"], "--param x: x is a coordinate (--coords)"),
    (["--coords", "x,x"], "--coords 'x,x': x is given twice"),
    (["--coords", ""], "--coords is empty"),
    (["--coords", " "], "--coords is empty"),
    (["--coords", "x,"], "--coords 'x,': coordinate 2 of 2 is empty"),
    (["--coords", ",y"], "--coords ',y': coordinate 1 of 2 is empty"),
    (["--coords", "x"], "--coords 'x': at least two coordinates"),
    (["--coords", "1x,y"], "--coords '1x,y': '1x' is not a name"),
    (["--out", ""], "--out is empty"),
    (["--out", "afile"], "--out afile is a file, not a folder"),
]


@pytest.mark.parametrize(("extra", "message"), MESSAGES)
def test_generate_refuses_in_one_line_naming_the_flag(extra, message, tmp_path, monkeypatch, capsys):
    from geoswarm.runtime.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("mine")
    argv = list(GEN)
    for flag, value in zip(extra[::2], extra[1::2], strict=True):  # a repeated flag replaces the base one
        if flag in argv and flag in ("--coords", "--out"):
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("geoswarm generate: error: ") and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"] and (tmp_path / "afile").read_text() == "mine"


@given(st.text(max_size=60))
@settings(max_examples=300, deadline=None)
def test_any_expression_text_parses_or_is_refused_in_one_line(text):
    """Newlines, continuations, control characters, look-alikes: a parse or one ParseError line."""
    from geoswarm.codegen.errors import ParseError
    from geoswarm.codegen.parser import parse_expr

    x, y = sp.symbols("x y", real=True)
    try:
        parse_expr(text, {"x": x, "y": y})
    except ParseError as exc:
        assert "\n" not in str(exc) and "\r" not in str(exc), repr(str(exc))


@pytest.mark.parametrize("text", ["x*\ny", "x* \\\ny", "(x*\ny)", "x*y\n", "\tx *\r\n y"])
def test_an_expression_over_several_lines_reads_as_one(text):
    from geoswarm.codegen import Potential

    assert str(Potential.parse(text, ["x", "y"], name="p").expr) == "x*y"


@pytest.mark.parametrize(
    ("coords", "message"),
    [(["x", "x"], "coordinate names must be distinct: x is given twice"), (["x", ""], "coordinate 2 of 2")],
)
def test_the_api_refuses_bad_coordinates_before_blaming_the_expression(coords, message):
    from geoswarm.codegen import Potential

    with pytest.raises(InputError, match=message):
        Potential.parse("x*y", coords, name="p")


def test_a_look_alike_operator_is_named():
    from geoswarm.codegen.errors import ParseError
    from geoswarm.codegen.parser import parse_expr

    with pytest.raises(ParseError, match=r"U\+2212\) is not an operator; write '-' at column 2"):
        parse_expr("x\u2212y", {"x": sp.Symbol("x")})


RUN = ["--head=0,0,1,0", "--followers", "12", "--d", "0.1", "--ts", "0.1", "--T", "1", "--no-plot"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--param", "a=nan", "--out", "r"], "--param a=nan: a value must be a finite real number"),
        (["--param", "a=inf", "--out", "r"], "--param a=inf: a value must be a finite real number"),
        (["--param", "a=1e400", "--out", "r"], "--param a=1e400: "),
        (["--out", ""], "--out is empty"),
        (["--out", "afile"], "--out afile is a file, not a folder"),
        (["--out", "."], ". already exists; pass --force"),
    ],
)
def test_simulate_refuses_in_one_line_naming_the_flag(extra, message, golden_copy, tmp_path, monkeypatch, capsys):
    from geoswarm.runtime.cli import main

    folder = golden_copy("sincos")
    work = tmp_path / "work"
    work.mkdir()
    (work / "afile").write_text("mine")
    monkeypatch.chdir(work)
    assert main(["simulate", str(folder), *RUN, *extra]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert sorted(p.name for p in work.iterdir()) == ["afile"]
