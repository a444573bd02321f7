"""Whitelist parser for untrusted expression text.

User expressions (CLI arguments, manifests) never reach ``eval``, ``exec`` or
a bare ``sympify``: the text is parsed with :func:`ast.parse` in ``eval`` mode,
every node is checked against the whitelist of :mod:`geoswarm.codegen.grammar`,
and SymPy objects are built directly from the tree.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping

import sympy as sp

from .errors import ParseError
from .grammar import CONSTANT_NAMES, FUNCTION_NAMES, MAX_EXPONENT, MAX_LENGTH, Walker, one_line, parse_tree

__all__ = [
    "CONSTANTS",
    "FUNCTIONS",
    "MAX_EXPONENT",
    "MAX_LENGTH",
    "one_line",
    "parse_expr",
    "parse_float",
    "parse_number",
]

FUNCTIONS: dict[str, type[sp.Function] | object] = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "exp": sp.exp,
    "log": sp.log,
    "sqrt": sp.sqrt,
    "sinh": sp.sinh,
    "cosh": sp.cosh,
    "tanh": sp.tanh,
    "asin": sp.asin,
    "acos": sp.acos,
    "atan": sp.atan,
}
CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi, "E": sp.E}
assert tuple(FUNCTIONS) == FUNCTION_NAMES and tuple(CONSTANTS) == CONSTANT_NAMES

_BINOPS: dict[type[ast.operator], Callable[[sp.Expr, sp.Expr], sp.Expr]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
}


class _Builder(Walker[sp.Expr]):
    """The exact reading: integers and decimals as SymPy Rationals, operations SymPy's own."""

    def __init__(self, text: str, symbols: Mapping[str, sp.Symbol]):
        super().__init__(text, symbols)
        self.symbols = dict(symbols)

    def integer(self, value: int) -> sp.Expr:
        return sp.Integer(value)

    def decimal(self, text: str) -> sp.Expr:
        return sp.Rational(text)  # exact rational of the shortest decimal repr: 0.1 stays 1/10

    def symbol(self, name: str) -> sp.Expr:
        return self.symbols[name]

    def constant(self, name: str) -> sp.Expr:
        return CONSTANTS[name]

    def negative(self, value: sp.Expr) -> sp.Expr:
        return -value

    def arithmetic(self, op: type[ast.operator], left: sp.Expr, right: sp.Expr) -> sp.Expr:
        return _BINOPS[op](left, right)

    def exponent_too_large(self, exponent: sp.Expr) -> bool:
        return bool(exponent.is_Number and abs(exponent) > MAX_EXPONENT)

    def power(self, base: sp.Expr, exponent: sp.Expr) -> sp.Expr:
        return base**exponent

    def call(self, name: str, argument: sp.Expr) -> sp.Expr:
        fn = FUNCTIONS[name]
        assert callable(fn)
        result: sp.Expr = fn(argument)
        return result


# Look-alikes a copy from a document brings: each is refused with what to type instead.
def parse_expr(text: str, symbols: Mapping[str, sp.Symbol] | None = None) -> sp.Expr:
    """Parse untrusted ``text`` into a SymPy expression over ``symbols``.

    Grammar: numbers, the given names, ``pi``, ``E``, ``+ - * / **``,
    parentheses and calls of the functions in :data:`FUNCTIONS`. Everything
    else raises :class:`ParseError` naming the offending token and column.
    """
    tree = parse_tree(text)
    return _Builder(one_line(text).strip(), symbols or {}).walk(tree)


def parse_number(text: str) -> sp.Expr:
    """Parse an untrusted numeric text (``pi/2``, ``-5``, ``cos(4/pi)``) to an exact real SymPy number."""
    value = parse_expr(text, {})
    if not value.is_real or not value.is_finite:
        raise ParseError(f"'{text}' is not a finite real number")
    return value


def parse_float(text: str) -> float:
    """Parse an untrusted numeric text and return it as a Python float (the nearest double of its exact
    value); a value beyond the double range is refused like a non-finite one."""
    value = parse_number(text)
    try:
        result = float(value.evalf(20))
    except OverflowError:
        result = math.inf
    if not math.isfinite(result):
        raise ParseError(f"'{text}' is not a finite real number")
    return result
