"""The batched bodies of the ``NAME_<fn>_n`` functions: rows in blocks the compiler vectorises.

A per-point function called once per row keeps each row's arithmetic scalar
and recomputes the terms that depend on p alone. Here a block of
:data:`BLOCK` rows is evaluated lane by lane in ``for (l = 0; l < BLOCK; ++l)``
loops over structure-of-arrays temporaries, which GCC vectorises at the
library's ``-O2``; the terms that depend on p alone are computed once per call.
A maths call (``sin``, ``exp``, ``sqrt``…) cannot be vectorised without
changing libm's results, so the body is cut into stages: arithmetic loops
(vectorised) and call loops (scalar), each statement in the earliest stage its
operands allow. Every row computes the same operations in the same order as
the per-point function, so the outputs are bit-identical; the finiteness test
is one sum per row as there, tested once per block, and only a block whose
total is not finite is searched row by row (the reported row stays the same).
All maths and naming is decided here; the template only lays the lines out.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy as sp

if TYPE_CHECKING:
    from .c_emit import _SharedCSE
    from .geometry import FunctionSpec

__all__ = ["BLOCK", "Batch", "batch_body"]

BLOCK = 8  # rows per block: four SSE2 vectors of doubles (two of floats); fewer blocks, fewer call loops
SUMS = 4  # as the per-point functions: the partial sums of the finiteness check
_CALL = re.compile(r"\b([A-Za-z_]\w*)\(")


@dataclass(frozen=True)
class Batch:
    """A batched ``_n`` body: ``hoisted`` runs once per call (the p-only terms), ``block`` once per block of
    ``rows`` rows starting at row ``i`` (it may set ``first``)."""

    rows: int
    hoisted: tuple[str, ...]
    block: tuple[str, ...]


@dataclass(frozen=True)
class _Stmt:
    """One value of a row: a temporary or a distinct output, and the stage (loop) it is computed in."""

    name: str
    expr: sp.Expr
    text: str  # its C with the per-point function's names (t<k>, x[i], p[k]); renamed per lane by _lane
    call: bool
    stage: int


def _is_call(text: str, macro: str) -> bool:
    """Whether printed C calls a function other than the literal macro (a libm call is not vectorised)."""
    return any(m.group(1) != f"{macro}_LIT" for m in _CALL.finditer(text))


def _stage(expr: sp.Expr, call: bool, stages: dict[sp.Basic, _Stmt]) -> int:
    """The earliest stage of a statement: even stages are arithmetic loops, odd ones call loops. A call may
    share a loop with the calls it depends on; arithmetic after a call goes in the next arithmetic loop."""
    at = 0
    for sym in expr.free_symbols:
        dep = stages.get(sym)
        if dep is None:
            continue
        need = dep.stage + (1 if dep.stage % 2 and not call else 0)
        at = max(at, need)
    if call and at % 2 == 0:
        at += 1
    return at


def _outputs(cse: _SharedCSE, outputs: tuple[sp.Expr, ...]) -> tuple[list[tuple[int, str]], list[sp.Expr]]:
    """The stores of one row as (index, value), as :meth:`_SharedCSE.assigns` prints them (constants,
    copies and negated copies of an earlier distinct output), a distinct output's value being its slot
    ``ob[j][{lane}]``; and the distinct outputs' reduced expressions, slot by slot."""
    first: dict[sp.Expr, int] = {}
    stores: list[tuple[int, str]] = []
    distinct: list[sp.Expr] = []
    for k, out in enumerate(outputs):
        e = cse.reduced[sp.sympify(out)]
        if e.is_number:
            stores.append((k, cse.text(e)))
        elif e in first:
            stores.append((k, f"ob[{first[e]}][{{lane}}]"))
        elif -e in first:
            stores.append((k, f"-ob[{first[-e]}][{{lane}}]"))
        else:
            first[e] = len(distinct)
            stores.append((k, f"ob[{len(distinct)}][{{lane}}]"))
            distinct.append(e)
    return stores, distinct


def batch_body(
    cse: _SharedCSE,
    spec: FunctionSpec,
    prefix: str,
    params: set[sp.Symbol],
    names: dict[sp.Symbol, str],
    row_len: dict[str, str],
    out_len: str,
) -> Batch:
    """The batched body of ``spec``'s ``_n`` function from the shared CSE; ``names`` are the per-point C names
    of the input symbols (p[k] for the parameters), ``row_len`` the length macro of each array argument and
    ``out_len`` the output's."""
    macro, real = prefix.upper(), f"{prefix}_real"
    stores, distinct = _outputs(cse, spec.outputs)
    _, need = cse.needed(distinct)
    fixed = cse.param_only(params)
    hoisted = tuple(cse.printed[s] for s, _ in cse.temps if s in need and s in fixed)
    # p copied to locals: a store through out may alias p, and would make every later p[k] a reload
    local_p = {s: n.replace("[", "").replace("]", "") for s, n in names.items() if s in params}  # p[k] -> pk
    stages: dict[sp.Basic, _Stmt] = {}
    for sym, expr in cse.temps:
        if sym in need and sym not in fixed:
            name, text = cse.printed[sym].split(" ", 2)[2].rstrip(";").split(" = ", 1)  # const real tK = …;
            call = _is_call(text, macro)
            stages[sym] = _Stmt(name, expr, text, call, _stage(expr, call, stages))
    outs = []
    for j, e in enumerate(distinct):
        call = _is_call(cse.text(e), macro)
        outs.append(_Stmt(f"ob[{j}]", e, cse.text(e), call, _stage(e, call, stages)))
    in_loops: set[sp.Basic] = set().union(*(st.expr.free_symbols for st in (*stages.values(), *outs)))
    hoisted += tuple(f"const {real} {local_p[s]} = {names[s]};" for s in local_p if s in in_loops)
    last = max([s.stage for s in (*stages.values(), *outs)], default=0)
    last += last % 2  # the last arithmetic loop comes after every call
    outs = [s if s.call else _Stmt(s.name, s.expr, s.text, False, last) for s in outs]
    inputs = {s: f"b{arg}{k}" for arg, syms in spec.inputs for k, s in enumerate(syms) if s in need}
    arrays = _crossing(stages, outs)
    lane = _Lane({st.name: f"{st.name}[l]" for st in stages.values() if st.name in arrays})
    block = _gather(spec, inputs, row_len, real)
    block += _stages([*stages.values(), *outs], last, arrays, lane, real)
    block += _stores(stores, out_len, real)
    block += _check(prefix, out_len, real)
    decl = [f"{a}[{BLOCK}]" for a in [*inputs.values(), *sorted(arrays, key=_natural), "sum"]]
    decl += [f"ob[{len(distinct)}][{BLOCK}]"] if distinct else []
    return Batch(BLOCK, hoisted, (f"{real} {', '.join(decl)};", "int l;", *block))


def _natural(name: str) -> tuple[str, int]:
    head = name.rstrip("0123456789")
    return head, int(name[len(head) :] or 0)


def _crossing(stages: dict[sp.Basic, _Stmt], outs: list[_Stmt]) -> set[str]:
    """The temporaries read in a later loop than their own: those live in block arrays, the rest in
    registers (the outputs always live in ``ob``)."""
    arrays: set[str] = set()
    for user in [*stages.values(), *outs]:
        for sym in user.expr.free_symbols:
            dep = stages.get(sym)
            if dep is not None and dep.stage != user.stage:
                arrays.add(dep.name)
    return arrays


def _gather(spec: FunctionSpec, inputs: dict[sp.Symbol, str], row_len: dict[str, str], real: str) -> list[str]:
    """The loop that copies the block's input rows into the block arrays."""
    lines = ["for (l = 0; l < " + str(BLOCK) + "; ++l) {"]
    for arg, syms in spec.inputs:
        used = [(k, inputs[s]) for k, s in enumerate(syms) if s in inputs]
        if used:
            lines.append(f"    const {real} *const r{arg} = {arg} + (i + l) * {row_len[arg]};")
            lines += [f"    {a}[l] = r{arg}[{k}];" for k, a in used]
    return [*lines, "}"]


@dataclass(frozen=True)
class _Lane:
    """Renames the per-point function's C for one lane ``l``: a crossing temporary ``tK`` becomes ``tK[l]``,
    an input ``x[i]`` its block array ``bxi[l]`` (likewise ``u``, ``v``), a parameter ``p[k]`` its local
    ``pk``; hoisted and loop-local temporaries keep their names. Text, not a second SymPy print: printing
    is most of generation's time."""

    arrays: dict[str, str]

    def __call__(self, text: str) -> str:
        text = _TEMP.sub(lambda m: self.arrays.get(m.group(0), m.group(0)), text)
        text = _INPUT.sub(lambda m: f"b{m.group(1)}{m.group(2)}[l]", text)
        return _PARAM.sub(lambda m: f"p{m.group(1)}", text)


_TEMP = re.compile(r"\bt\d+\b")
_INPUT = re.compile(r"\b([xuv])\[(\d+)\]")
_PARAM = re.compile(r"\bp\[(\d+)\]")


def _assign(st: _Stmt, arrays: set[str], lane: _Lane, real: str) -> str:
    value = lane(st.text)
    return (
        f"{st.name}[l] = {value};"
        if st.name in arrays or st.name.startswith("ob[")
        else f"const {real} {st.name} = {value};"
    )


def _loop(comment: str, body: list[str]) -> list[str]:
    return [f"for (l = 0; l < {BLOCK}; ++l) {{ /* {comment} */", *(f"    {b}" for b in body), "}"]


def _stages(stmts: list[_Stmt], last: int, arrays: set[str], lane: _Lane, real: str) -> list[str]:
    """One loop over the lanes per stage, its statements in the CSE's order; the last one also adds the
    distinct outputs into each row's sum (the per-point function's partial sums, in its order: the same
    value, so the same test)."""
    lines: list[str] = []
    for stage in range(last + 1):
        body = [_assign(s, arrays, lane, real) for s in stmts if s.stage == stage]
        if stage < last:
            if body:
                lines += _loop("calls: scalar" if stage % 2 else "arithmetic: vectorised", body)
            continue
        outs = [s.name for s in stmts if s.name.startswith("ob[")]
        adds = [f"s{j % SUMS} += {o}[l];" for j, o in enumerate(outs)]
        sums = [f"s{j}" for j in range(min(len(outs), SUMS))]
        head = [f"{real} {' = 0, '.join(sums)} = 0;"] if sums else []
        lines += _loop("arithmetic: vectorised", [*head, *body, *adds, f"sum[l] = {' + '.join(sums) or 0};"])
    return lines


PAIR = 2  # rows stored together: two lanes of a vector, written as two neighbouring outputs of each row


def _stores(stores: list[tuple[int, str]], out_len: str, real: str) -> list[str]:
    """Every store of the block's rows, a pair of rows at a time: a pair of neighbouring outputs of one row
    is then one vector store, taken from the two rows' lanes by a shuffle (a loop over single rows would
    store each value alone: a row's stores, at the constant stride of a row, are a group the vectoriser
    refuses)."""
    lines = [f"for (l = 0; l < {BLOCK}; l += {PAIR}) {{ /* the stores */"]
    lines += [f"    {real} *const r{lane} = out + (i + l + {lane}) * {out_len};" for lane in range(PAIR)]
    for lane in range(PAIR):
        lines += [f"    r{lane}[{k}] = {value.format(lane=f'l + {lane}')};" for k, value in stores]
    return [*lines, "}"]


def _check(prefix: str, out_len: str, real: str) -> list[str]:
    """The block's test: the total of its rows' sums is finite when every row's is; only when it is not is
    each row tested as the per-point function tests it, the first bad row kept."""
    return [
        "{",
        f"    {real} total = 0;",
        f"    for (l = 0; l < {BLOCK}; ++l) total += sum[l];",
        "    if (!(total - total == 0)) {",
        f"        for (l = 0; l < {BLOCK}; ++l) {{",
        "            if (!(sum[l] - sum[l] == 0) && first == 0",
        f"                && {prefix}_nonfinite(out + (i + l) * {out_len}, {out_len})) {{",
        "                first = i + l + 1;",
        "            }",
        "        }",
        "    }",
        "}",
    ]
