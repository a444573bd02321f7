"""Whitelist parser for untrusted expression text.

User expressions (CLI arguments, manifests) never reach ``eval``, ``exec`` or
a bare ``sympify``: the text is parsed with :func:`ast.parse` in ``eval`` mode,
every node is checked against a whitelist, and SymPy objects are built
directly from the tree.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Callable, Mapping

import sympy as sp

from .errors import ParseError

MAX_LENGTH = 4096
MAX_EXPONENT = 256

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

_BINOPS: dict[type[ast.operator], Callable[[sp.Expr, sp.Expr], sp.Expr]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
}
_HINTS = {
    ast.BitXor: "'^' is not a power; write '**'",
    ast.FloorDiv: "'//' is not supported; write '/'",
    ast.Mod: "'%' is not supported",
}


def _where(text: str, node: ast.AST) -> str:
    col = getattr(node, "col_offset", None)
    if col is None:
        return ""
    seg = ast.get_source_segment(text, node) or text[col : col + 20]
    seg = seg if len(seg) <= 40 else seg[:37] + "..."
    return f" at column {col + 1}: '{seg}'"


class _Builder:
    def __init__(self, text: str, symbols: Mapping[str, sp.Symbol]):
        self.text = text
        self.symbols = dict(symbols)

    def fail(self, why: str, node: ast.AST) -> ParseError:
        return ParseError(f"{why}{_where(self.text, node)}")

    def build(self, node: ast.AST) -> sp.Expr:
        method = getattr(self, "_" + type(node).__name__, None)
        if method is None:
            raise self.fail(f"{_describe(node)} is not allowed", node)
        return method(node)

    def _Expression(self, node: ast.Expression) -> sp.Expr:
        return self.build(node.body)

    def _Constant(self, node: ast.Constant) -> sp.Expr:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = "a complex number" if isinstance(value, complex) else f"a {type(value).__name__} literal"
            raise self.fail(f"{kind} is not allowed", node)
        if isinstance(value, int):
            return sp.Integer(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise self.fail("a non-finite number is not allowed", node)
        # Exact rational of the shortest decimal repr: 0.1 stays 1/10.
        return sp.Rational(repr(value))

    def _Name(self, node: ast.Name) -> sp.Expr:
        name = node.id
        if "__" in name:
            raise self.fail("names with '__' are not allowed", node)
        if name in self.symbols:
            return self.symbols[name]
        if name in CONSTANTS:
            return CONSTANTS[name]
        if name in FUNCTIONS:
            raise self.fail(f"function '{name}' must be called", node)
        known = ", ".join(sorted(self.symbols)) or "none"
        raise self.fail(f"unknown name '{name}' (coordinates and parameters: {known})", node)

    def _UnaryOp(self, node: ast.UnaryOp) -> sp.Expr:
        operand = self.build(node.operand)
        if isinstance(node.op, ast.USub):
            return -operand
        if isinstance(node.op, ast.UAdd):
            return operand
        raise self.fail(f"operator {type(node.op).__name__} is not allowed", node)

    def _BinOp(self, node: ast.BinOp) -> sp.Expr:
        op = type(node.op)
        if op in _HINTS:
            raise self.fail(_HINTS[op], node)
        left, right = self.build(node.left), self.build(node.right)
        if op is ast.Pow:
            if right.is_Number and abs(right) > MAX_EXPONENT:
                raise self.fail(f"exponent larger than {MAX_EXPONENT} is not allowed", node)
            return left**right
        if op in _BINOPS:
            return _BINOPS[op](left, right)
        raise self.fail(f"operator {op.__name__} is not allowed", node)

    def _Call(self, node: ast.Call) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            raise self.fail("only plain calls of whitelisted functions are allowed", node)
        name = node.func.id
        if name not in FUNCTIONS:
            allowed = " ".join(FUNCTIONS)
            raise self.fail(f"unknown function '{name}' (allowed: {allowed})", node)
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise self.fail(f"'{name}' takes exactly one argument", node)
        fn = FUNCTIONS[name]
        assert callable(fn)
        return fn(self.build(node.args[0]))


def _describe(node: ast.AST) -> str:
    names = {
        "Attribute": "attribute access",
        "Lambda": "lambda",
        "Subscript": "subscripting",
        "Compare": "a comparison",
        "BoolOp": "a boolean operator",
        "IfExp": "a conditional",
        "List": "a list",
        "Tuple": "a tuple",
        "Dict": "a dict",
        "Set": "a set",
        "JoinedStr": "a string",
        "ListComp": "a comprehension",
        "GeneratorExp": "a generator",
        "NamedExpr": "an assignment",
        "Starred": "unpacking",
    }
    return names.get(type(node).__name__, f"syntax '{type(node).__name__}'")


# Look-alikes a copy from a document brings: each is refused with what to type instead.
_LOOKALIKES = {"\u2212": "-", "\u00d7": "*", "\u00b7": "*", "\u2013": "-"}


def one_line(text: str) -> str:
    """``text`` with its line breaks (and a shell's backslash continuations) read as spaces, so that an
    expression pasted over several lines parses as one and every column refers to one line; a control
    character or a look-alike of an operator (``−`` for ``-``) is refused naming its column."""
    text = re.sub(r"\\[ \t]*\r?\n", " ", text)
    text = re.sub(r"[\r\n\t\f\v]", " ", text)
    for i, c in enumerate(text):
        if c in _LOOKALIKES:
            raise ParseError(f"{c!r} (U+{ord(c):04X}) is not an operator; write '{_LOOKALIKES[c]}' at column {i + 1}")
        if not c.isprintable():
            raise ParseError(f"a control character {c!r} is not allowed at column {i + 1}")
    return text


def parse_expr(text: str, symbols: Mapping[str, sp.Symbol] | None = None) -> sp.Expr:
    """Parse untrusted ``text`` into a SymPy expression over ``symbols``.

    Grammar: numbers, the given names, ``pi``, ``E``, ``+ - * / **``,
    parentheses and calls of the functions in :data:`FUNCTIONS`. Everything
    else raises :class:`ParseError` naming the offending token and column.
    """
    if not isinstance(text, str):
        raise ParseError(f"expected expression text, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ParseError(f"expression is {len(text)} characters long; the limit is {MAX_LENGTH}")
    text = one_line(text)
    if not text.strip():
        raise ParseError("empty expression")
    if "__" in text:
        raise ParseError(f"'__' is not allowed at column {text.index('__') + 1}")
    if ";" in text:
        raise ParseError(f"';' is not allowed at column {text.index(';') + 1}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        col = exc.offset or 0
        raise ParseError(f"syntax error at column {col}: '{text.strip()[max(col - 1, 0) : col + 9]}'") from None
    except (RecursionError, MemoryError, ValueError):
        raise ParseError("expression is nested too deeply") from None
    builder = _Builder(text.strip(), symbols or {})
    try:
        return builder.build(tree)
    except RecursionError:
        raise ParseError("expression is nested too deeply") from None


def parse_number(text: str) -> sp.Expr:
    """Parse an untrusted numeric text (``pi/2``, ``-5``, ``cos(4/pi)``) to an exact real SymPy number."""
    value = parse_expr(text, {})
    if not value.is_real or not value.is_finite:
        raise ParseError(f"'{text}' is not a finite real number")
    return value


def parse_float(text: str) -> float:
    """Parse an untrusted numeric text and return it as a Python float."""
    return float(parse_number(text).evalf(20))
