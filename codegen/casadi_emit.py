"""CasADi emitter: SymPy expressions → CasADi SX by walking the tree, one Function per API entry.

No string round trip: each SymPy node maps to one SX node (memoised, so a
subexpression SymPy shares is evaluated once by CasADi's virtual machine).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca
import sympy as sp

from .geometry import FunctionSpec, Geometry

_FUNCS = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.sinh: ca.sinh,
    sp.cosh: ca.cosh,
    sp.tanh: ca.tanh,
    sp.asin: ca.asin,
    sp.acos: ca.acos,
    sp.atan: ca.atan,
}


def _pow(base: ca.SX, expo: sp.Expr, conv: Callable[[sp.Expr], ca.SX]) -> ca.SX:
    if expo.is_Integer:
        k = int(expo)
        if k == 0:
            return ca.SX(1.0)
        mag = base if abs(k) == 1 else (base * base if abs(k) == 2 else ca.constpow(base, abs(k)))
        return mag if k > 0 else 1 / mag
    if expo == sp.S.Half:
        return ca.sqrt(base)
    if expo == -sp.S.Half:
        return 1 / ca.sqrt(base)
    return ca.power(base, conv(expo))


def to_sx(exprs: Sequence[sp.Basic], mapping: dict[sp.Basic, ca.SX]) -> list[ca.SX]:
    """Translate SymPy expressions to SX given SX values for their free symbols (``mapping``, which
    this extends with every node it translates).

    Post-order walk with an explicit stack (deep trees never hit Python's
    recursion limit); numbers become IEEE doubles (``float(Rational)`` rounds
    correctly), ``pi`` and ``E`` their double values.
    """
    memo = mapping  # shared with the caller: a later call reuses every node translated before

    def leaf(node: sp.Basic) -> ca.SX:
        if node.is_Number:
            return ca.SX(float(node))
        if node is sp.pi:
            return ca.SX(math.pi)
        if node is sp.E:
            return ca.SX(math.e)
        if node.is_Symbol:
            raise KeyError(f"symbol {node} has no value")
        raise TypeError(f"cannot translate {type(node).__name__} to CasADi")

    def build(node: sp.Basic) -> ca.SX:
        args = [memo[a] for a in node.args]
        if node.is_Add:
            out = args[0]
            for a in args[1:]:
                out = out + a
            return out
        if node.is_Mul:
            out = args[0]
            for a in args[1:]:
                out = out * a
            return out
        if node.is_Pow:
            return _pow(args[0], node.exp, lambda e: memo[e])
        if node.func in _FUNCS:
            return _FUNCS[node.func](args[0])
        raise TypeError(f"cannot translate {type(node).__name__} to CasADi")

    for root in exprs:
        stack = [(sp.sympify(root), False)]
        while stack:
            node, ready = stack.pop()
            if node in memo:
                continue
            if not node.args:
                memo[node] = leaf(node)
            elif ready:
                memo[node] = build(node)
            else:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if a not in memo)
    return [memo[sp.sympify(e)] for e in exprs]


class _Translator:
    """SymPy → SX with one memo for the whole API: a subtree several functions share is translated once.

    Every input symbol is one scalar SX symbol, the same in every function; a function's input vector is
    the ``vertcat`` of its symbols (a valid symbolic input for ``casadi.Function``).
    """

    def __init__(self, params: tuple[sp.Symbol, ...]) -> None:
        self.params = params
        self.sx: dict[sp.Symbol, ca.SX] = {}
        self.memo: dict[sp.Basic, ca.SX] = {}

    def vector(self, name: str, syms: Sequence[sp.Symbol]) -> ca.SX:
        for k, s in enumerate(syms):
            if s not in self.sx:
                self.sx[s] = self.memo[s] = ca.SX.sym(f"{name}_{k}")
        return ca.vertcat(*[self.sx[s] for s in syms]) if syms else ca.SX(0, 1)

    def function(self, spec: FunctionSpec) -> ca.Function:
        args, names = [], []
        p = self.vector("p", self.params)
        for i, (arg, syms) in enumerate(spec.inputs):
            args.append(self.vector(arg, syms))
            names.append(arg)
            if i == 0:
                args.append(p)
                names.append("p")
        out = ca.densify(ca.vertcat(*to_sx(spec.outputs, self.memo)))
        return ca.Function(spec.name, args, [out], names, [spec.name])


def _rk4(spec: FunctionSpec, rhs: ca.Function, nparam: int) -> ca.Function:
    """One classical RK4 step s + h/6 (k1 + 2k2 + 2k3 + k4) of an autonomous RHS."""
    s = ca.SX.sym("state", spec.length)
    p = ca.SX.sym("p", nparam)
    h = ca.SX.sym("h")
    k1 = rhs(s, p)
    k2 = rhs(s + h / 2 * k1, p)
    k3 = rhs(s + h / 2 * k2, p)
    k4 = rhs(s + h * k3, p)
    out = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(spec.name, [s, p, h], [out], ["state", "p", "h"], ["state_next"])


def build_functions(geom: Geometry) -> dict[str, ca.Function]:
    """CasADi Functions of docs/generated_folder.md, keyed by name in the API order: inputs ``(x, p)``,
    ``sectional_curvature(x, p, u, v)``, steppers ``(state, p, h)``; dense column outputs."""
    funcs: dict[str, ca.Function] = {}
    tr = _Translator(geom.params)
    for spec in geom.functions():
        if spec.rhs is None:
            funcs[spec.name] = tr.function(spec)
        else:
            funcs[spec.name] = _rk4(spec, funcs[spec.rhs], len(geom.params))
    return funcs


def save_functions(funcs: dict[str, ca.Function], folder: Path) -> list[str]:
    """Save each Function with CasADi's own serialisation as ``casadi/<name>.casadi``; returns relative paths."""
    (folder / "casadi").mkdir(parents=True, exist_ok=True)
    rel = []
    for name, f in funcs.items():
        path = folder / "casadi" / f"{name}.casadi"
        f.save(str(path))
        rel.append(f"casadi/{name}.casadi")
    return rel
