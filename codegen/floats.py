"""The value of an untrusted numeric text in double precision, without SymPy (docs/cli.md, "Numbers").

Run-time commands read numbers such as ``--head=0,0,cos(pi/18),sin(pi/18)``;
SymPy's import would be most of their start-up. This reader walks the same
whitelisted tree as the SymPy parser (:mod:`geoswarm.codegen.grammar`), so it
accepts the same text with the same refusals, and computes:

* exactly, as a :class:`~fractions.Fraction`, while only integers, decimals
  and ``+ - * /`` and rational powers are involved (``0.1*30`` is 3, as in
  SymPy, and a rational result is the nearest double);
* with :mod:`math` in double precision as soon as ``pi``, ``E`` or a function
  enters. A value may then differ from SymPy's correctly rounded one in its
  last bits (``sin(pi/18)`` is 1 ulp off); an exact zero of SymPy's
  (``sin(pi)``) is a rounding-sized number here.

A value SymPy would call complex, infinite or undefined (``log(-1)``,
``1/0``, ``acos(2)``) poisons the walk instead of raising, so that a
whitelist refusal later in the text is reported first, as SymPy reports it;
the poisoned result is refused with SymPy's message. A value outside the
double range is refused too.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable
from fractions import Fraction
from typing import Any

from .errors import ParseError
from .grammar import MAX_EXPONENT, Walker, parse_tree

# The walk's value: exact while rational, a finite double otherwise, None when SymPy's would not be a finite
# real (complex, infinite or undefined); None propagates through every operation.
Value = Fraction | float | None

_MAX_BITS = 1 << 16  # an exact power beyond this many bits is computed in floats (and overflows there)
_MATH: dict[str, Callable[[float], float]] = {
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "exp": math.exp,
    "log": math.log,
    "sqrt": math.sqrt,
    "sinh": math.sinh,
    "cosh": math.cosh,
    "tanh": math.tanh,
    "asin": math.asin,
    "acos": math.acos,
    "atan": math.atan,
}
# Where SymPy's function is exactly rational: at 0 (and acos at 1), so that e.g. cos(0) stays exactly 1.
_EXACT: dict[tuple[str, Fraction], int] = {
    ("cos", Fraction(0)): 1,
    ("exp", Fraction(0)): 1,
    ("cosh", Fraction(0)): 1,
    ("acos", Fraction(1)): 0,
    ("log", Fraction(1)): 0,
}
_AT_ZERO = frozenset({"sin", "tan", "sinh", "tanh", "asin", "atan", "sqrt"})
# Open or closed domains where SymPy's value is real; outside them math raises and SymPy's is complex.
_DOMAIN: dict[str, Callable[[Fraction | float], bool]] = {
    "log": lambda v: v > 0,
    "sqrt": lambda v: v >= 0,
    "asin": lambda v: -1 <= v <= 1,
    "acos": lambda v: -1 <= v <= 1,
}


_OPERATIONS: dict[type[ast.operator], Callable[[Any, Any], Fraction | float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
}


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _as_float(value: Fraction | float) -> float | None:
    try:
        return _finite(float(value))
    except OverflowError:
        return None


def _root(value: Fraction, q: int) -> Fraction | None:
    """The exact ``q``-th root of a non-negative rational when there is one (SymPy's ``4**(1/2)`` is 2)."""

    def iroot(n: int) -> int | None:
        if n < 2:
            return n
        if q > n.bit_length() or n.bit_length() > 1000:
            return None  # no exact root (2**q > n), or one too large to guess in floats
        guess = round(n ** (1.0 / q))
        return next((r for r in (guess - 1, guess, guess + 1) if r > 0 and r**q == n), None)

    num, den = iroot(value.numerator), iroot(value.denominator)
    return None if num is None or den is None else Fraction(num, den)


class _Evaluator(Walker[Value]):
    """The double-precision reading of a number's text (no symbols)."""

    def integer(self, value: int) -> Value:
        return Fraction(value)

    def decimal(self, text: str) -> Value:
        return Fraction(text)

    def constant(self, name: str) -> Value:
        return math.pi if name == "pi" else math.e

    def negative(self, value: Value) -> Value:
        return None if value is None else -value

    def arithmetic(self, op: type[ast.operator], left: Value, right: Value) -> Value:
        if left is None or right is None:
            return None
        if op is ast.Div and right == 0:
            return None  # SymPy's zoo (or nan for 0/0)
        try:
            result = _OPERATIONS[op](left, right)
        except OverflowError:  # a rational beyond the double range met a double
            return None
        return result if isinstance(result, Fraction) else _finite(result)

    def exponent_too_large(self, exponent: Value) -> bool:
        # SymPy refuses only an exponent that is a Number; a rational one is, a transcendental one (pi*100) not.
        return isinstance(exponent, Fraction) and abs(exponent) > MAX_EXPONENT

    def power(self, base: Value, exponent: Value) -> Value:
        if base is None or exponent is None:
            return None
        if base == 0:
            if exponent == 0:
                return Fraction(1)
            return Fraction(0) if exponent > 0 else None
        if isinstance(base, Fraction) and isinstance(exponent, Fraction):
            exact = self._rational_power(base, exponent)
            if exact is not None:
                return exact
        if base < 0 and not (isinstance(exponent, Fraction) and exponent.denominator == 1):
            return None  # SymPy's principal root of a negative number is complex
        b, e = _as_float(base), _as_float(exponent)
        if b is None or e is None:
            return None
        try:
            return _finite(b**e)
        except (OverflowError, ZeroDivisionError):
            return None

    @staticmethod
    def _rational_power(base: Fraction, exponent: Fraction) -> Fraction | None:
        size = max(base.numerator.bit_length(), base.denominator.bit_length())
        if size * abs(exponent.numerator) > _MAX_BITS:
            return None
        if exponent.denominator != 1:
            if base < 0:
                return None
            root = _root(base, exponent.denominator)
            if root is None:
                return None
            base = root
        return base**exponent.numerator

    def call(self, name: str, argument: Value) -> Value:
        if argument is None:
            return None
        if isinstance(argument, Fraction):
            if argument == 0 and name in _AT_ZERO:
                return Fraction(0)
            if (name, argument) in _EXACT:
                return Fraction(_EXACT[name, argument])
            if name == "sqrt" and argument > 0:
                root = _root(argument, 2)
                if root is not None:
                    return root
        if name in _DOMAIN and not _DOMAIN[name](argument):
            return None
        x = _as_float(argument)
        if x is None:
            return None
        try:
            return _finite(_MATH[name](x))
        except (OverflowError, ValueError):
            return None


def evaluate(text: str) -> float:
    """The double ``text`` denotes (``pi/2``, ``-5``, ``cos(pi/18)``): exact while rational, then
    :mod:`math` in double precision; a :class:`ParseError` with the SymPy parser's one line for text it
    refuses or a value that is not a finite real (docs/cli.md)."""
    tree = parse_tree(text)
    value = _Evaluator(text.strip(), ()).walk(tree)
    result = None if value is None else _as_float(value)
    if result is None:
        raise ParseError(f"'{text}' is not a finite real number")
    return result
