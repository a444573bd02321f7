"""The language of untrusted expression text, without SymPy: what is allowed, and the walk that checks it.

Two readers share it so that they accept exactly the same text with the same
one-line refusals: the SymPy parser (:mod:`geoswarm.codegen.parser`, exact,
for ``generate``) and the float evaluator (:mod:`geoswarm.codegen.floats`,
for the numbers of run-time commands, which must not pay SymPy's import).
A reader subclasses :class:`Walker` and supplies the values of leaves and
operations; every whitelist decision is made here.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Collection
from typing import Generic, TypeVar

from .errors import ParseError

MAX_LENGTH = 4096
MAX_EXPONENT = 256
FUNCTION_NAMES = ("sin", "cos", "tan", "exp", "log", "sqrt", "sinh", "cosh", "tanh", "asin", "acos", "atan")
CONSTANT_NAMES = ("pi", "E")

HINTS = {
    ast.BitXor: "'^' is not a power; write '**'",
    ast.FloorDiv: "'//' is not supported; write '/'",
    ast.Mod: "'%' is not supported",
}
_ARITHMETIC = (ast.Add, ast.Sub, ast.Mult, ast.Div)

V = TypeVar("V")


def where(text: str, node: ast.AST) -> str:
    """`` at column N: 'segment'`` for a refusal of ``node`` in ``text`` (empty when the node has no place)."""
    col = getattr(node, "col_offset", None)
    if col is None:
        return ""
    seg = ast.get_source_segment(text, node) or text[col : col + 20]
    seg = seg if len(seg) <= 40 else seg[:37] + "..."
    return f" at column {col + 1}: '{seg}'"


def describe(node: ast.AST) -> str:
    """What a person calls the syntax of a refused ``node`` ("a comparison", "lambda", ...)."""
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


def parse_tree(text: str) -> ast.Expression:
    """The syntax tree of untrusted ``text`` (stripped), after the checks made on the raw text: its type,
    length, line breaks (:func:`one_line`), emptiness, ``__`` and ``;``; :class:`ParseError` otherwise."""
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
        return ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        col = exc.offset or 0
        raise ParseError(f"syntax error at column {col}: '{text.strip()[max(col - 1, 0) : col + 9]}'") from None
    except (RecursionError, MemoryError, ValueError):
        raise ParseError("expression is nested too deeply") from None


class Walker(Generic[V]):
    """Checks each node of a tree against the whitelist, left to right, and folds it into a value of type
    ``V`` with the subclass's leaves and operations. ``names`` are the symbols the text may use besides the
    constants (coordinates and parameters; none for a number)."""

    def __init__(self, text: str, names: Collection[str]):
        self.text = text
        self.names = names

    def walk(self, tree: ast.Expression) -> V:
        """The value of ``tree``; :class:`ParseError` for a node outside the whitelist or a tree too deep."""
        try:
            return self.build(tree.body)
        except RecursionError:
            raise ParseError("expression is nested too deeply") from None

    def fail(self, why: str, node: ast.AST) -> ParseError:
        return ParseError(f"{why}{where(self.text, node)}")

    def build(self, node: ast.AST) -> V:
        method = getattr(self, "_" + type(node).__name__, None)
        if method is None:
            raise self.fail(f"{describe(node)} is not allowed", node)
        value: V = method(node)
        return value

    def _Constant(self, node: ast.Constant) -> V:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = "a complex number" if isinstance(value, complex) else f"a {type(value).__name__} literal"
            raise self.fail(f"{kind} is not allowed", node)
        if isinstance(value, int):
            return self.integer(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise self.fail("a non-finite number is not allowed", node)
        return self.decimal(repr(value))

    def _Name(self, node: ast.Name) -> V:
        name = node.id
        if "__" in name:
            raise self.fail("names with '__' are not allowed", node)
        if name in self.names:
            return self.symbol(name)
        if name in CONSTANT_NAMES:
            return self.constant(name)
        if name in FUNCTION_NAMES:
            raise self.fail(f"function '{name}' must be called", node)
        known = ", ".join(sorted(self.names)) or "none"
        raise self.fail(f"unknown name '{name}' (coordinates and parameters: {known})", node)

    def _UnaryOp(self, node: ast.UnaryOp) -> V:
        operand = self.build(node.operand)
        if isinstance(node.op, ast.USub):
            return self.negative(operand)
        if isinstance(node.op, ast.UAdd):
            return operand
        raise self.fail(f"operator {type(node.op).__name__} is not allowed", node)

    def _BinOp(self, node: ast.BinOp) -> V:
        op = type(node.op)
        if op in HINTS:
            raise self.fail(HINTS[op], node)
        left, right = self.build(node.left), self.build(node.right)
        if op is ast.Pow:
            if self.exponent_too_large(right):
                raise self.fail(f"exponent larger than {MAX_EXPONENT} is not allowed", node)
            return self.power(left, right)
        if issubclass(op, _ARITHMETIC):
            return self.arithmetic(op, left, right)
        raise self.fail(f"operator {op.__name__} is not allowed", node)

    def _Call(self, node: ast.Call) -> V:
        if not isinstance(node.func, ast.Name):
            raise self.fail("only plain calls of whitelisted functions are allowed", node)
        name = node.func.id
        if name not in FUNCTION_NAMES:
            allowed = " ".join(FUNCTION_NAMES)
            raise self.fail(f"unknown function '{name}' (allowed: {allowed})", node)
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise self.fail(f"'{name}' takes exactly one argument", node)
        return self.call(name, self.build(node.args[0]))

    # The reader's algebra: leaves, then operations on values already built.
    def integer(self, value: int) -> V:
        raise NotImplementedError

    def decimal(self, text: str) -> V:
        """A finite decimal literal, as the shortest ``repr`` of its double (``0.1`` is 1/10 exactly)."""
        raise NotImplementedError

    def symbol(self, name: str) -> V:
        raise NotImplementedError

    def constant(self, name: str) -> V:
        raise NotImplementedError

    def negative(self, value: V) -> V:
        raise NotImplementedError

    def arithmetic(self, op: type[ast.operator], left: V, right: V) -> V:
        """``left op right`` for ``op`` one of ``ast.Add``, ``ast.Sub``, ``ast.Mult``, ``ast.Div``."""
        raise NotImplementedError

    def exponent_too_large(self, exponent: V) -> bool:
        """Whether ``exponent`` is a number larger than :data:`MAX_EXPONENT` in size (refused)."""
        raise NotImplementedError

    def power(self, base: V, exponent: V) -> V:
        raise NotImplementedError

    def call(self, name: str, argument: V) -> V:
        raise NotImplementedError
