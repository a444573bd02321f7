"""The float evaluator of run-time numbers against the SymPy parser (docs/cli.md, "Numbers").

The two read the same whitelisted language: every refusal of the text is the same line; a value agrees within
ULP_TOLERANCE units in the last place on expressions whose exact value is well conditioned (SymPy's float
is the nearest double of the exact value); a value that is no finite real is refused by both.
"""

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geoswarm.codegen.errors import ParseError
from geoswarm.codegen.floats import evaluate
from geoswarm.codegen.grammar import FUNCTION_NAMES
from geoswarm.codegen.literal import real_value
from geoswarm.codegen.parser import parse_float

# Documented in docs/cli.md, as measured over some 10^4 examples: 1 ulp for a function of a number, 3 for two
# joined by one operation (pi/3 * tanh(pi/7), about one case in 5000: each side carries its argument's rounding
# times a condition number up to 1.6, plus libm's own); a power f(x)**k multiplies the rounding of f(x) by k
# (5 ulp measured for cubes).
ULP_TOLERANCE = 4
POWER_ULP_TOLERANCE = 6
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Arguments where each function is well conditioned (|x f'(x) / f(x)| <= about 1.6): a rounding of the
# argument moves the value by about as many ulps, so a difference from SymPy is the evaluator's own rounding.
DOMAINS = {
    "sin": (0.05, 1.0),
    "cos": (0.0, 1.0),
    "tan": (0.05, 0.8),
    "exp": (0.05, 1.0),
    "log": (3.0, 100.0),
    "sqrt": (0.01, 100.0),
    "sinh": (0.05, 1.0),
    "cosh": (0.0, 1.0),
    "tanh": (0.05, 1.0),
    "asin": (0.05, 0.7),
    "acos": (0.0, 0.7),
    "atan": (0.05, 10.0),
}
assert set(DOMAINS) == set(FUNCTION_NAMES)


def ulps(a: float, b: float) -> float:
    return abs(a - b) / math.ulp(b) if a != b else 0.0


def outcome(fn, text):
    try:
        return fn(text)
    except ParseError as exc:
        return f"ParseError: {exc}"


@st.composite
def number_in(draw, lo: float, hi: float) -> str:
    """A number in [lo, hi] as a decimal, a fraction of integers, or pi or E over an integer."""
    v = draw(st.floats(lo, hi))
    form = draw(st.sampled_from(["decimal", "ratio", "pi", "E"]))
    if form == "ratio":
        m = draw(st.integers(1, 60))
        n = min(max(math.ceil(lo * m), round(v * m)), math.floor(hi * m))
        if n / m >= lo:
            return f"{n}/{m}"
    if form in ("pi", "E"):
        c = math.pi if form == "pi" else math.e
        k = max(math.ceil(c / hi), round(c / v) if v > 1e-3 else 1)
        if lo <= c / k <= hi:
            return f"{form}/{k}"
    return repr(v)


@st.composite
def term(draw, powers: bool = False) -> str:
    """A positive well-conditioned term: a function of a number in its domain, maybe to a small power."""
    name = draw(st.sampled_from(FUNCTION_NAMES))
    arg = draw(number_in(*DOMAINS[name]))
    if name == "tan" and "E" in arg:
        arg = repr(math.e / int(arg[2:]))  # SymPy cannot tell tan(E/5) is real, so refuses it
    text = f"{name}({arg})"
    power = draw(st.sampled_from([None, None, 2, 3, -1])) if powers else None
    return text if power is None else f"{text}**{power}" if power > 0 else f"{text}**({power})"


@st.composite
def well_conditioned(draw, powers: bool = False) -> str:
    """A term, or two terms joined by + * / (positive operands: no cancellation), maybe negated."""
    left = draw(st.one_of(term(powers), number_in(0.1, 50.0)))
    op = draw(st.sampled_from([None, "+", "*", "/"]))
    text = left if op is None else f"{left} {op} {draw(term(powers))}"
    return f"-({text})" if draw(st.booleans()) else text


@given(well_conditioned())
@SETTINGS
def test_values_agree_with_sympy_within_the_tolerance(text):
    want, got = parse_float(text), evaluate(text)
    assert ulps(got, want) <= ULP_TOLERANCE, (text, got, want)


@given(well_conditioned(powers=True))
@SETTINGS
def test_powers_agree_with_sympy_within_their_tolerance(text):
    want, got = parse_float(text), evaluate(text)
    assert ulps(got, want) <= POWER_ULP_TOLERANCE, (text, got, want)


def test_sympy_refuses_a_tangent_it_cannot_decide_is_real_and_the_float_path_reads_it():
    """The one known case where the float path accepts more: SymPy cannot tell tan(E/5) is real."""
    assert outcome(parse_float, "tan(E/5)") == "ParseError: 'tan(E/5)' is not a finite real number"
    assert evaluate("tan(E/5)") == math.tan(math.e / 5)


@st.composite
def not_a_real(draw) -> str:
    """Text whose exact value is complex, infinite or undefined whatever the rounding."""
    v = draw(well_conditioned()).lstrip("-")
    return draw(
        st.sampled_from(
            [
                f"log(-({v}))",
                f"log(0*({v}))",
                f"sqrt(-({v}))",
                f"asin(1 + {v})",
                f"acos(-(1 + {v}))",
                f"({v})/0",
                f"(-({v}))**(1/2)",
                f"(-({v}))**(2/3)",
                f"(-({v}))**(pi/7)",
                f"0**(-({v}))",
                f"exp(800 + {v})",
                f"10**200*10**200*({v})",
            ]
        )
    )


@given(not_a_real())
@SETTINGS
def test_values_that_are_no_finite_real_are_refused_alike(text):
    want = outcome(parse_float, text)
    assert want == f"ParseError: '{text}' is not a finite real number"
    assert outcome(evaluate, text) == want


TOKENS = [*FUNCTION_NAMES, "pi", "E", "x", "foo", "(", ")", "+", "-", "*", "/", "**", "^", "//", "%", ",", "."]
TOKENS += ["2", "0", "0.5", "1e3", "1j", "'s'", "[0]", "__", ";", "<", "lambda:", "if", " ", "300", "sin(", "=", ":"]


@pytest.mark.filterwarnings("ignore::SyntaxWarning")  # Python's tokenizer on '1e3if' (both readers see it)
@given(st.lists(st.sampled_from(TOKENS), min_size=1, max_size=12).map("".join))
@SETTINGS
def test_the_text_refused_is_refused_with_the_same_line(text):
    """Random token soup: whatever the whitelist refuses, both refuse with the same one line (a value refused
    as no finite real may differ: the float reading of sin(pi) is a rounding-sized number, SymPy's is 0)."""
    want, got = outcome(parse_float, text), outcome(evaluate, text)

    def by_the_whitelist(result):
        return isinstance(result, str) and "is not a finite real number" not in result

    if by_the_whitelist(want) or by_the_whitelist(got):
        assert got == want
        assert "\n" not in got


@pytest.mark.parametrize(
    "text",
    ["foo(2)", "z + 1", "(2).real", "__import__('os')", "(lambda: 1)()", "'abc'", "1; 2", "2 ^ 2", "1j", "1 < 2"],
)
def test_whitelist_refusals_are_the_parsers(text):
    want = outcome(parse_float, text)
    assert want.startswith("ParseError") and outcome(evaluate, text) == want


@pytest.mark.parametrize(
    "text, value",
    [
        ("0.1*30", 3.0),  # exact while rational, as SymPy: 0.1 is 1/10
        ("(-2)**(0.1*30)", -8.0),  # so a negative base meets an integer exponent
        ("4**(1/2)", 2.0),
        ("8**(2/3)", 4.0),
        ("sqrt(9/4)", 1.5),
        ("cos(0)**300", None),  # SymPy's cos(0) is the Number 1: the exponent is refused in both
        ("0**0", 1.0),
        ("2**(1/1000000000)", 1.000000000693147),
        ("cos(pi/18)", 0.984807753012208),  # the paper's head: the same double as SymPy's
    ],
)
def test_exact_rationals_and_the_paper_case(text, value):
    want = outcome(parse_float, text)
    assert outcome(evaluate, text) == want
    if value is not None:
        assert want == value


def test_the_documented_last_bit_differences():
    """docs/cli.md: sin(pi/18) is 1 ulp from SymPy's correctly rounded value; sin(pi) is rounding-sized, not 0;
    a result beyond the double range is refused by both."""
    assert ulps(evaluate("sin(pi/18)"), parse_float("sin(pi/18)")) == 1
    assert parse_float("sin(pi)") == 0.0 and abs(evaluate("sin(pi)")) < 1e-15
    for text in ("exp(1000)", "10**200*10**200"):
        refusal = f"ParseError: '{text}' is not a finite real number"
        assert outcome(evaluate, text) == outcome(parse_float, text) == refusal


def test_real_value_reads_decimals_directly_and_the_rest_by_the_float_evaluator():
    assert real_value(" -0.25 ") == -0.25
    assert real_value("cos(pi/18)") == evaluate("cos(pi/18)")
    assert real_value("sin(pi/18)", exact=True) == parse_float("sin(pi/18)")
    with pytest.raises(ParseError, match="not a finite real"):
        real_value("1e999")


def test_the_worst_case_found_is_within_the_tolerance():
    """The 3-ulp case hypothesis found in CI (a product of two rounded functions of rounded constants)."""
    text = "pi/3 * tanh(pi/7)"
    assert 2 < ulps(evaluate(text), parse_float(text)) <= ULP_TOLERANCE
