"""The C99 printer of generated code: SymPy's C printer made valid for float and double builds alike.

All maths formatting of the C emitter lives here (literals, powers, maths calls,
the domain conditions a function must check); ``c_emit`` only decides what to print.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import sympy as sp
import sympy.core.sorting as sorting
from sympy.printing.c import C99CodePrinter

from .errors import InputError
from .potential import FLOAT_MAX

MATH_FUNCS = ("sin", "cos", "tan", "exp", "log", "sqrt", "sinh", "cosh", "tanh", "asin", "acos", "atan", "pow")
MAX_MUL_POWER = 16
FLOAT_TINY = 1.1754943508222875e-38  # smallest normal float: a smaller literal is truncated (-Werror=overflow)


class RealPrinter(C99CodePrinter):
    """C printer for ``NAME_real`` code that is valid in double and float builds alike.

    Literals go through ``NAME_LIT(c)`` (``c`` or ``c##f``), maths calls through
    ``NAME_SIN`` etc. (``sin`` or ``sinf``; SymPy's ``user_functions`` setting),
    integer powers become products and half-integer powers products with one
    ``sqrt`` — never ``pow(t, 2)``.
    """

    def __init__(self, prefix: str, names: dict[sp.Symbol, str]) -> None:
        self.macro = prefix.upper()
        self.math = {fn: f"{self.macro}_{fn.upper()}" for fn in MATH_FUNCS}
        super().__init__(settings={"user_functions": dict(self.math)})
        self.names = names
        self._memo: dict[sp.Basic, str] = {}

    def doprint(self, expr: Any, assign_to: Any = None) -> str:
        """SymPy's ``doprint``, memoised (the fused kernel and the steppers print the outputs of other
        functions again), and without its rewrite of ``re`` nodes when there are none: that rewrite rebuilds
        the whole tree and was a third of the printing time."""
        if assign_to is not None or not isinstance(expr, sp.Basic):
            return str(super().doprint(expr, assign_to))
        text = self._memo.get(expr)
        if text is None:
            text = self._memo[expr] = self._plain(expr) if not expr.has(sp.re) else str(super().doprint(expr))
        return text

    def _plain(self, expr: sp.Basic) -> str:
        """``doprint`` for a tree without ``re``: the same text, falling back to SymPy's own when the
        printer had anything to say beside the code (an unsupported node, a named number constant)."""
        self._not_supported: set[Any] = set()
        self._number_symbols: set[Any] = set()
        lines = self._print(expr).splitlines()
        if self._not_supported or self._number_symbols:
            return str(super().doprint(expr))
        return "\n".join(self._format_code(lines))

    def lit(self, value: float) -> str:
        """A ``NAME_LIT`` literal that round-trips the double ``value`` exactly; refuses one a float cannot hold."""
        value = float(value)
        if not math.isfinite(value) or abs(value) > FLOAT_MAX or 0 < abs(value) < FLOAT_TINY:
            raise InputError(
                f"the derivation produces the constant {value:g}, which a float build cannot hold "
                f"(|c| must be 0 or in [{FLOAT_TINY:g}, {FLOAT_MAX:g}])"
            )
        text = repr(value)
        if "e" not in text and "." not in text:
            text += ".0"
        return f"{self.macro}_LIT({text})"

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        if expr in self.names:
            return self.names[expr]
        raise KeyError(f"no C name for symbol {expr}")

    def _print_Integer(self, expr: sp.Integer) -> str:
        return str(int(expr)) if abs(int(expr)) < 2**24 else self.lit(float(expr))

    def _print_Rational(self, expr: sp.Rational) -> str:
        return self.lit(float(expr))

    def _print_Float(self, expr: sp.Float) -> str:
        return self.lit(float(expr))

    def _print_Pi(self, expr: sp.Expr) -> str:
        return self.lit(math.pi)

    def _print_Exp1(self, expr: sp.Expr) -> str:
        return self.lit(math.e)

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, expo = self.parenthesize(expr.base, 100), expr.exp
        if expo.is_Integer or (expo.is_Rational and expo.q == 2):
            k2 = int(expo * 2)
            whole, half = divmod(abs(k2), 2)
            if whole <= MAX_MUL_POWER:
                parts = [base] * whole + ([f"{self.math['sqrt']}({self._print(expr.base)})"] if half else [])
                body = "*".join(parts) if parts else "1"
                return f"({body})" if k2 > 0 else f"({self.lit(1.0)}/({body}))"
        return f"{self.math['pow']}({self._print(expr.base)}, {self._print(expo)})"


def domain_conditions(expr: sp.Basic) -> list[sp.Expr]:
    """Where ``expr`` is real, as expressions that must be ≥ 0: the base of a fractional power (sqrt), the
    argument of log, 1 − u² for asin/acos(u). Outside, SymPy's simplified derivatives can stay finite (the
    metric of sqrt(1 − x² − y²) at (0.9, 0.9) reads g00 = −0.31), so the C checks these first."""
    conds: list[sp.Expr] = []
    for node in sp.preorder_traversal(expr):
        if node.is_number:
            continue
        if node.is_Pow and node.exp.is_Rational and not node.exp.is_Integer and not node.base.is_number:
            conds.append(node.base)
        elif isinstance(node, sp.log) and not node.args[0].is_number:
            conds.append(node.args[0])
        elif isinstance(node, (sp.asin, sp.acos)) and not node.args[0].is_number:
            conds.append(1 - node.args[0] ** 2)
    return list(dict.fromkeys(conds))


@contextmanager
def _memoised_node_count() -> Iterator[None]:
    """SymPy's ``ordered`` (which the canonical CSE calls on the arguments of every Add and Mul it rebuilds)
    first sorts by node count, and recounts each argument's whole subtree every time: on a big API that
    recounting was a quarter of the CSE. A memoised count is the same pure function, so the CSE's result is
    unchanged; it is swapped in only while :func:`shared_cse` runs."""
    original = sorting._node_count
    memo: dict[sp.Basic, float] = {}

    def count(e: sp.Basic) -> float:
        value = memo.get(e)
        if value is None:
            value = memo[e] = 0.5 if e.is_Float else 1 + sum(map(count, e.args))
        return value

    sorting._node_count = count
    try:
        yield
    finally:
        sorting._node_count = original


def shared_cse(exprs: list[sp.Basic]) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr]]:
    """SymPy's canonical CSE of ``exprs`` with temporaries ``_t0, _t1, …``: exactly ``sympy.cse``'s result,
    computed faster (:func:`_memoised_node_count`)."""
    with _memoised_node_count():
        return sp.cse(exprs, symbols=sp.numbered_symbols("_t"), order="canonical")
