import math

import pytest
import sympy as sp

from geoswarm.codegen.parser import MAX_LENGTH, ParseError, parse_expr, parse_float

x, y, a = sp.symbols("x y a", real=True)
SYMS = {"x": x, "y": y, "a": a}


def test_accepts_the_whitelist():
    e = parse_expr("sin(x/a) + cos(y/a) - exp(x)*log(2+y**2) + sqrt(x**2+1) + atan(y) + pi*E - 0.1", SYMS)
    want = (
        sp.sin(x / a)
        + sp.cos(y / a)
        - sp.exp(x) * sp.log(2 + y**2)
        + sp.sqrt(x**2 + 1)
        + sp.atan(y)
        + sp.pi * sp.E
        - sp.Rational(1, 10)
    )
    assert sp.expand(e - want) == 0


def test_decimal_literals_are_exact():
    assert parse_expr("0.1") == sp.Rational(1, 10)
    assert parse_expr("1e-3") == sp.Rational(1, 1000)


def test_numbers_for_cli_values():
    assert parse_float("pi/2") == pytest.approx(1.5707963267948966, rel=1e-15)
    assert parse_float("cos(4/pi)") == pytest.approx(math.cos(4 / math.pi), rel=1e-15)
    assert parse_float("-5") == -5.0


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("foo(x)", "unknown function 'foo'"),
        ("z + x", "unknown name 'z'"),
        ("x.real", "attribute access"),
        ("__import__('os')", "'__'"),
        ("(lambda: 1)()", "only plain calls"),
        ("lambda: 1", "lambda"),
        ("'abc'", "str literal"),
        ("x; y", "';'"),
        ("x ^ 2", "write '**'"),
        ("1j*x", "complex number"),
        ("x if y else a", "conditional"),
        ("x < y", "comparison"),
        ("sin(x, y)", "exactly one argument"),
        ("sin", "must be called"),
        ("x[0]", "subscripting"),
        ("2**10000", "exponent larger"),
        ("sin(x", "syntax error"),
        ("", "empty expression"),
    ],
)
def test_rejections_name_the_token(text, fragment):
    with pytest.raises(ParseError) as info:
        parse_expr(text, SYMS)
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_rejection_points_at_column():
    with pytest.raises(ParseError, match=r"column 10: 'foo\(y\)'"):
        parse_expr("sin(x) + foo(y)", SYMS)


def test_length_limit():
    with pytest.raises(ParseError, match=f"limit is {MAX_LENGTH}"):
        parse_expr("x+" * 2100 + "x", SYMS)


def test_non_number_for_numeric_values():
    with pytest.raises(ParseError, match="unknown name"):
        parse_float("x")
    with pytest.raises(ParseError, match="not a finite real"):
        parse_float("log(0)")


def test_plain_decimals_skip_sympy_and_agree_with_the_parser():
    """real_value reads plain decimals with float and everything else with the whitelist parser: both agree."""
    import math

    from geoswarm.codegen.literal import real_value
    from geoswarm.codegen.parser import parse_float

    for text in ("2", "-0.25", "1e-3", "+7.5E2", ".5", "3.", "0.1"):
        assert real_value(text) == parse_float(text), text
    assert real_value("cos(pi/18)") == math.cos(math.pi / 18)
    for bad in ("1e400", "nan", "inf", "2^3", "x"):
        with pytest.raises(ParseError):
            real_value(bad)


def test_the_c_keywords_are_sympys_c99_reserved_words():
    from sympy.printing.c import C99CodePrinter

    from geoswarm.codegen.names import C_KEYWORDS

    assert frozenset(C99CodePrinter.reserved_words) | {"main"} == C_KEYWORDS
