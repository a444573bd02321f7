"""CasADi emitter: SymPy expressions → CasADi SX by walking the tree, one Function per API entry.

No string round trip: each SymPy node maps to one SX node (memoised, so a
subexpression SymPy shares is evaluated once by CasADi's virtual machine), the
nodes built level by level with vector operations (:class:`_Plan`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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


Op = tuple[str, Any, int, int, int]  # (kind, constant argument, row a, row b, output row)


class _Plan:
    """A SymPy DAG as rows of one SX column: leaves first, then binary and unary operations, each at a level one
    above its operands'. Each node becomes exactly the SX operations of a scalar walk (``Add`` and ``Mul``
    folded left, integer powers as products or ``constpow``, ½-powers as ``sqrt``), but the operations are
    applied level by level, all those of one kind at once on SX vectors: CasADi builds the same nodes (the
    saved Functions are byte-identical) with a hundred Python calls instead of one per operation, which was
    nine tenths of the translation's time."""

    def __init__(self, known: dict[sp.Basic, ca.SX]) -> None:
        self.known = known
        self.rows: dict[sp.Basic, int] = {}
        self.leaves: list[ca.SX] = []
        self.leaf_rows: list[int] = []
        self.level: list[int] = []
        self.ops: list[Op] = []

    def _row(self, lvl: int) -> int:
        self.level.append(lvl)
        return len(self.level) - 1

    def _leaf(self, node: sp.Basic, value: ca.SX) -> int:
        row = self._row(0)
        self.leaves.append(value)
        self.leaf_rows.append(row)
        self.rows[node] = row
        return row

    def _op(self, kind: str, arg: Any, a: int, b: int = -1) -> int:
        row = self._row(1 + max(self.level[a], self.level[b] if b >= 0 else 0))
        self.ops.append((kind, arg, a, b, row))
        return row

    def add(self, roots: Sequence[sp.Basic]) -> list[int]:
        """Plan every node of ``roots`` not planned yet (post-order, explicit stack); returns the roots' rows."""
        for root in roots:
            stack = [(root, False)]
            while stack:
                node, ready = stack.pop()
                if node in self.rows:
                    continue
                if node in self.known:
                    self._leaf(node, self.known[node])
                elif not node.args:
                    self._leaf(node, _leaf(node))
                elif ready:
                    self.rows[node] = self._node(node)
                else:
                    stack.append((node, True))
                    stack.extend((a, False) for a in node.args if a not in self.rows)
        return [self.rows[r] for r in roots]

    def _node(self, node: sp.Basic) -> int:
        args = [self.rows[a] for a in node.args]
        if node.is_Add or node.is_Mul:
            kind, out = ("plus" if node.is_Add else "times"), args[0]
            for a in args[1:]:
                out = self._op(kind, None, out, a)
            return out
        if node.is_Pow:
            return self._pow(node, args[0], args[1])
        if node.func in _FUNCS:
            return self._op("func", node.func, args[0])
        raise TypeError(f"cannot translate {type(node).__name__} to CasADi")

    def _pow(self, node: sp.Basic, base: int, expo_row: int) -> int:
        expo = node.exp
        if expo.is_Integer:
            k = int(expo)
            if k == 0:
                return self._leaf(sp.Dummy(), ca.SX(1.0))
            if abs(k) == 1:
                mag = base
            else:
                mag = self._op("times", None, base, base) if abs(k) == 2 else self._op("constpow", abs(k), base)
            return mag if k > 0 else self._op("inv", None, mag)
        if expo == sp.S.Half:
            return self._op("sqrt", None, base)
        if expo == -sp.S.Half:
            return self._op("inv", None, self._op("sqrt", None, base))
        return self._op("power", None, base, expo_row)

    def values(self) -> ca.SX:
        """The SX column of every planned row, built level by level, one vector operation per kind."""
        V = ca.SX.zeros(len(self.level))
        if self.leaves:
            V[self.leaf_rows] = ca.vertcat(*self.leaves)
        groups: dict[tuple[int, str, Any], list[Op]] = {}
        for op in self.ops:
            groups.setdefault((self.level[op[4]], op[0], op[1]), []).append(op)
        for (_, kind, arg), ops in sorted(groups.items(), key=lambda item: item[0][0]):
            A = V[[op[2] for op in ops]]
            B = V[[op[3] for op in ops]] if kind in ("plus", "times", "power") else A
            V[[op[4] for op in ops]] = _apply(kind, arg, A, B)
        return V


def _apply(kind: str, arg: Any, A: ca.SX, B: ca.SX) -> ca.SX:
    if kind == "plus":
        return A + B
    if kind == "times":
        return A * B
    if kind == "power":
        return ca.power(A, B)
    if kind == "constpow":
        return ca.constpow(A, arg)
    if kind == "inv":
        return 1 / A
    if kind == "sqrt":
        return ca.sqrt(A)
    return _FUNCS[arg](A)


def _leaf(node: sp.Basic) -> ca.SX:
    if node.is_Number:
        return ca.SX(float(node))
    if node is sp.pi:
        return ca.SX(math.pi)
    if node is sp.E:
        return ca.SX(math.e)
    if node.is_Symbol:
        raise KeyError(f"symbol {node} has no value")
    raise TypeError(f"cannot translate {type(node).__name__} to CasADi")


def to_sx(exprs: Sequence[sp.Basic], mapping: dict[sp.Basic, ca.SX]) -> list[ca.SX]:
    """Translate SymPy expressions to SX given SX values for their free symbols (``mapping``).

    Numbers become IEEE doubles (``float(Rational)`` rounds correctly), ``pi`` and ``E`` their double
    values; a subexpression SymPy shares is translated once (:class:`_Plan`).
    """
    roots = [sp.sympify(e) for e in exprs]
    plan = _Plan(mapping)
    rows = plan.add(roots)
    return ca.vertsplit(plan.values()[rows]) if rows else []


class _Translator:
    """SymPy → SX with one plan for the whole API: a subtree several functions share is translated once.

    Every input symbol is one scalar SX symbol, the same in every function; a function's input vector is
    the ``vertcat`` of its symbols (a valid symbolic input for ``casadi.Function``).
    """

    def __init__(self, params: tuple[sp.Symbol, ...]) -> None:
        self.params = params
        self.sx: dict[sp.Basic, ca.SX] = {}

    def vector(self, name: str, syms: Sequence[sp.Symbol]) -> ca.SX:
        for k, s in enumerate(syms):
            if s not in self.sx:
                self.sx[s] = ca.SX.sym(f"{name}_{k}")
        return ca.vertcat(*[self.sx[s] for s in syms]) if syms else ca.SX(0, 1)

    def inputs(self, spec: FunctionSpec) -> tuple[list[ca.SX], list[str]]:
        """The function's input vectors and names: its first argument, then ``p``, then the others."""
        args, names = [], []
        p = self.vector("p", self.params)
        for i, (arg, syms) in enumerate(spec.inputs):
            args.append(self.vector(arg, syms))
            names.append(arg)
            if i == 0:
                args.append(p)
                names.append("p")
        return args, names

    def functions(self, specs: Sequence[FunctionSpec]) -> dict[str, ca.Function]:
        """One ``casadi.Function`` per spec (none a stepper), every output translated in one plan."""
        inputs = {spec.name: self.inputs(spec) for spec in specs}  # symbols named as a function first takes them
        plan = _Plan(self.sx)
        rows = {spec.name: plan.add([sp.sympify(o) for o in spec.outputs]) for spec in specs}
        V = plan.values()
        out = {}
        for spec in specs:
            args, names = inputs[spec.name]
            res = ca.densify(V[rows[spec.name]] if rows[spec.name] else ca.vertcat())
            out[spec.name] = ca.Function(spec.name, args, [res], names, [spec.name])
        return out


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
    specs = geom.functions()
    plain = _Translator(geom.params).functions([s for s in specs if s.rhs is None])
    funcs: dict[str, ca.Function] = {}
    for spec in specs:
        funcs[spec.name] = plain[spec.name] if spec.rhs is None else _rk4(spec, funcs[spec.rhs], len(geom.params))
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
