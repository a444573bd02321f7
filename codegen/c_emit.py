"""C99 emitter: one common-subexpression elimination over the whole API, laid out by Jinja2 templates.

Independent of CasADi's code generator on purpose, so that ``verify``
comparing C against CasADi compares two derivations of the same maths.
Every output of every function goes through one CSE; each function then
prints only the temporaries its outputs need (so ``christoffel`` alone stays
lean) and the fused ``kernel`` shares them all. An output equal to an earlier
one, or to its negative, is printed as a copy (Γ^a_bc = Γ^a_cb, R^e_bcd =
−R^e_bdc), and only the distinct non-constant outputs enter the finiteness
check. All maths and naming is decided here; the templates only lay out text.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from .c_batch import Batch, batch_body
from .c_printer import MATH_FUNCS, RealPrinter, domain_conditions, shared_cse
from .c_templates import render, static_c
from .geometry import FunctionSpec, Geometry, state_symbols
from .names import ABI_VERSION, FORMAT_VERSION
from .potential import Potential
from .references import DRIFT_STEPS, selftest_cases
from .toolchain import HOST

__all__ = ["ABI_VERSION", "FORMAT_VERSION", "CFunction", "StaticC", "print_functions", "render_c"]


@dataclass(frozen=True)
class CFunction:
    """A printed C function: what the templates lay out (no maths left to do)."""

    name: str
    doc: str
    args: tuple[tuple[str, str], ...]  # (name, C length macro)
    unused: tuple[str, ...]
    temps: tuple[str, ...]
    assigns: tuple[str, ...]
    length_macro: str
    rhs: str | None = None
    guards: tuple[str, ...] = ()  # C conditions that must hold, else the function returns NAME_OUTSIDE
    metric: tuple[str, ...] = ()  # for a Metric: statements filling gm[], whose signature is then checked
    sums: tuple[str, ...] = ()  # the partial sums of the distinct outputs: finite when all the outputs are
    offsets: tuple[tuple[str, int], ...] = ()  # the kernel: (macro, offset) of each part
    batch: Batch | None = None  # the _n function's blocks of rows (none: a loop calling the function per row)


def _names(geom: Geometry) -> dict[sp.Symbol, str]:
    """C names of every input symbol, the same in every function: coordinates x[i]; the state slots v, J, J'
    at x[n+i], x[2n+i], x[3n+i]; the sectional directions u[i], v[i]; parameters p[k]."""
    n = geom.dim
    names = {s: f"p[{k}]" for k, s in enumerate(geom.params)}
    names.update({s: f"x[{i}]" for i, s in enumerate(geom.coords)})
    for slot, prefix in enumerate(("v", "J", "Jd"), start=1):
        names.update({s: f"x[{slot * n + i}]" for i, s in enumerate(state_symbols(prefix, n))})
    names.update({s: f"u[{i}]" for i, s in enumerate(state_symbols("u", n))})
    names.update({s: f"v[{i}]" for i, s in enumerate(state_symbols("w", n))})
    return names


def _source_checks(geom: Geometry, printer: RealPrinter) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The guards of every function of ``geom``: domain conditions of F or g, and for a Metric the statements
    that fill ``gm`` for the signature check."""
    src = geom.source
    exprs = [src.F] if isinstance(src, Potential) else list(src.g)
    conds = [c for e in exprs for c in domain_conditions(e)]
    guards = tuple(f"{printer.doprint(c)} >= 0" for c in dict.fromkeys(conds))
    if isinstance(src, Potential):
        return guards, ()
    n = geom.dim
    return guards, tuple(f"gm[{i * n + j}] = {printer.doprint(src.g[i, j])};" for i in range(n) for j in range(n))


SUMS = 4  # independent partial sums of the finiteness check: short dependency chains


@dataclass
class _SharedCSE:
    """The one CSE of every output: temporaries printed once, each output's reduced expression."""

    printer: RealPrinter
    temps: list[tuple[sp.Symbol, sp.Expr]]
    printed: dict[sp.Symbol, str]
    reduced: dict[sp.Basic, sp.Expr]
    texts: dict[sp.Basic, str] = field(default_factory=dict)

    def text(self, e: sp.Expr) -> str:
        """The C of a reduced output ``e``, printed once however many functions (and bodies) store it."""
        if e not in self.texts:
            self.texts[e] = self.printer.doprint(e)
        return self.texts[e]

    @classmethod
    def of(cls, specs: list[FunctionSpec], names: dict[sp.Symbol, str], prefix: str) -> _SharedCSE:
        exprs = list(dict.fromkeys(sp.sympify(o) for s in specs for o in s.outputs))
        temps, reduced = shared_cse(exprs)
        temp_names = {sym: f"t{k}" for k, (sym, _) in enumerate(temps)}
        printer = RealPrinter(prefix, {**names, **temp_names})
        real = f"{prefix}_real"
        printed = {sym: f"const {real} {temp_names[sym]} = {printer.doprint(e)};" for sym, e in temps}
        return cls(printer, temps, printed, dict(zip(exprs, reduced, strict=True)))

    def needed(self, exprs: list[sp.Expr]) -> tuple[list[str], set[sp.Basic]]:
        """The printed temporaries ``exprs`` depend on, in dependency order (SymPy's CSE can leave one no
        output needs, and ``-Werror=unused-variable`` would refuse it), and every symbol they reach."""
        need: set[sp.Basic] = set().union(*(e.free_symbols for e in exprs))
        for sym, expr in reversed(self.temps):
            if sym in need:
                need |= expr.free_symbols
        return [self.printed[s] for s, _ in self.temps if s in need], need

    def assigns(self, outputs: tuple[sp.Expr, ...], summed: bool = True) -> tuple[list[str], list[sp.Expr], int]:
        """``out[k] = …`` statements (repeats and negated repeats as copies), the reduced expressions printed, and
        the number of partial sums the statements add the distinct non-constant outputs to (for the check; none
        when not ``summed``)."""
        first: dict[sp.Expr, int] = {}
        lines, printed, count = [], [], 0
        for k, out in enumerate(outputs):
            e = self.reduced[sp.sympify(out)]
            if e.is_number:
                lines.append(f"out[{k}] = {self.text(e)};")
            elif e in first:
                lines.append(f"out[{k}] = out[{first[e]}];")
            elif -e in first:
                lines.append(f"out[{k}] = -out[{first[-e]}];")
            else:
                first[e] = k
                printed.append(e)
                lines.append(f"out[{k}] = {self.text(e)};")
                if summed:  # added while the value is still in a register: a sum after the stores reloads them
                    lines.append(f"s{count % SUMS} += out[{k}];")
                    count += 1
        return lines, printed, min(count, SUMS)

    def param_only(self, params: set[sp.Symbol]) -> set[sp.Basic]:
        """The temporaries whose value depends on the parameters alone: a stepper computes them once per call,
        not once per stage."""
        fixed: set[sp.Basic] = set()
        for sym, expr in self.temps:
            if expr.free_symbols <= params | fixed:
                fixed.add(sym)
        return fixed


def print_functions(geom: Geometry, prefix: str) -> list[CFunction]:
    """Print every function of ``geom`` from one shared CSE (steppers refer to their right-hand side)."""
    macro, n = prefix.upper(), geom.dim
    by_len = {n: f"{macro}_DIM", 2 * n: f"{macro}_GEODESIC_STATE_LEN", 4 * n: f"{macro}_JACOBI_STATE_LEN"}
    specs = geom.functions()
    names = _names(geom)
    cse = _SharedCSE.of([s for s in specs if s.rhs is None], names, prefix)
    guards, metric = _source_checks(geom, RealPrinter(prefix, names))
    lengths = {s.name: s.length for s in specs}
    rhs = {s.rhs for s in specs if s.rhs}
    funcs = []
    for spec in specs:
        length_macro = f"{macro}_{spec.name.upper()}_LEN"
        if spec.rhs is not None:
            rhs_spec = next(s for s in specs if s.name == spec.rhs)
            funcs.append(
                _stepper(spec, rhs_spec, cse, prefix, set(geom.params), by_len[spec.length], bool(guards or metric))
            )
            continue
        # A right-hand side is tested on its few outputs by a loop; the steppers call it without a test.
        assigns, printed, nsums = cse.assigns(spec.outputs, summed=spec.name not in rhs)
        temps, used = cse.needed(printed)
        unused = [arg for arg, syms in spec.inputs if not used & set(syms)]
        if not used & set(geom.params):
            unused.append("p")
        batch = None
        if not (guards or metric):  # a guarded row may return early: those keep the loop over the function
            row_len = {arg: by_len[len(syms)] for arg, syms in spec.inputs}
            batch = batch_body(cse, spec, prefix, set(geom.params), names, row_len, length_macro)
        offsets, at = [], 0
        for part in spec.parts:
            offsets.append((f"{macro}_KERNEL_{part.upper()}", at))
            at += lengths[part]
        funcs.append(
            CFunction(
                spec.name,
                spec.doc,
                tuple((arg, by_len[len(syms)]) for arg, syms in spec.inputs),
                tuple(unused),
                tuple(temps),
                tuple(assigns),
                length_macro,
                guards=guards,
                metric=metric,
                sums=tuple(f"s{j}" for j in range(nsums)),
                offsets=tuple(offsets),
                batch=batch,
            )
        )
    return funcs


def _stepper(
    spec: FunctionSpec,
    rhs: FunctionSpec,
    cse: _SharedCSE,
    prefix: str,
    params: set[sp.Symbol],
    length_macro: str,
    checked: bool,
) -> CFunction:
    """An RK4 stepper of ``rhs``: its stages printed into it, or, when ``checked`` (the source has domain
    guards or a metric whose signature each stage must check), a call of the right-hand side per stage."""
    temps: tuple[str, ...] = ()
    unused: tuple[str, ...] = ()
    if checked:
        body = _rk4_body(prefix, rhs.name, spec.length)
    else:
        temps, body, unused = _rk4_inline(cse, prefix, rhs.outputs, params, spec.length)
    return CFunction(spec.name, spec.doc, (), unused, temps, body, length_macro, rhs=rhs.name)


def _rk4_body(prefix: str, rhs: str, length: int) -> tuple[str, ...]:
    """One classical RK4 step ``s + h/6 (k1 + 2k2 + 2k3 + k4)`` unrolled over the state (no loop counters on
    a microcontroller), the stages calling the untested right-hand side; the new state is tested once by its
    sum (a non-finite stage reaches it)."""
    idx = range(length)
    lines = [f"rc |= {prefix}_{rhs}_eval(state, p, k1);"]
    for stage, (k, step) in enumerate((("k1", "h2"), ("k2", "h2"), ("k3", "h")), start=2):
        lines += [f"s[{i}] = state[{i}] + {step} * {k}[{i}];" for i in idx]
        lines.append(f"rc |= {prefix}_{rhs}_eval(s, p, k{stage});")
    lines += [f"state[{i}] += h6 * (k1[{i}] + 2 * k2[{i}] + 2 * k3[{i}] + k4[{i}]);" for i in idx]
    lines.append(f"sum = {' + '.join(f'state[{i}]' for i in idx)};")
    return tuple(lines)


UNROLL_OPS = 64  # a stage of at most this many operations is printed four times, a longer one once in a loop


def _rk4_inline(
    cse: _SharedCSE, prefix: str, outputs: tuple[sp.Expr, ...], params: set[sp.Symbol], length: int
) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """One classical RK4 step with the right-hand side printed into the step (``-Os`` does not inline a
    call, and a call per stage costs more than a short stage's arithmetic on a microcontroller): the
    temporaries that depend on p alone come first, once per step; each stage names its input ``x`` and
    its output ``out``, so it prints the right-hand side's own statements. A short stage is unrolled four
    times (its values stay in registers); a long one runs in a loop over the four stages, since four copies
    would cost more flash than they save time. Returns the hoisted temporaries, the body, the unused
    arguments."""
    assigns, printed, _ = cse.assigns(outputs, summed=False)
    temps, used = cse.needed(printed)
    fixed = cse.param_only(params)
    hoisted = tuple(cse.printed[s] for s, _ in cse.temps if s in used and s in fixed)
    ops = sum(sp.count_ops(e) for s, e in cse.temps if s in used and s not in fixed)
    ops += sum(sp.count_ops(e) for e in printed)
    stage = [t for t in temps if t not in hoisted] + assigns
    body = _unrolled(prefix, stage, length) if ops <= UNROLL_OPS else _looped(prefix, stage, length)
    idx = range(length)
    body += [f"state[{i}] += h6 * (k1[{i}] + 2 * k2[{i}] + 2 * k3[{i}] + k4[{i}]);" for i in idx]
    body.append(f"sum = {' + '.join(f'state[{i}]' for i in idx)};")
    return hoisted, tuple(body), () if used & params else ("p",)


def _unrolled(prefix: str, stage: list[str], length: int) -> list[str]:
    """The four stages one after the other, each a block."""
    real, lines = f"{prefix}_real", []
    for k, src in enumerate(("state", "s", "s", "s"), start=1):
        if k > 1:
            step = "h" if k == 4 else "h2"
            lines += [f"s[{i}] = state[{i}] + {step} * k{k - 1}[{i}];" for i in range(length)]
        lines += [f"{{ /* stage {k} */", f"    const {real} *const x = {src};", f"    {real} *const out = k{k};"]
        lines += [f"    {t}" for t in stage] + ["}"]
    return lines


def _looped(prefix: str, stage: list[str], length: int) -> list[str]:
    """The four stages as one loop: stage j reads ``s`` (``state`` first) and writes ``kj``."""
    real = f"{prefix}_real"
    lines = [f"{real} *const ks[4] = {{k1, k2, k3, k4}};", "int j;", "for (j = 0; j < 4; ++j) {"]
    lines += [f"    const {real} *const x = j ? s : state;", f"    {real} *const out = ks[j];"]
    lines += [f"    {t}" for t in stage]
    lines += ["    if (j < 3) {", f"        const {real} step = j == 2 ? h : h2;"]
    lines += [f"        s[{i}] = state[{i}] + step * out[{i}];" for i in range(length)]
    return [*lines, "    }", "}"]


@dataclass(frozen=True)
class StaticC:
    """The static C of ``templates/c/runtime/`` renamed for one folder: what the templates paste in."""

    nonfinite: str
    outside: str
    signature_ok: str
    odmd_h: str
    odmd_c: str

    @classmethod
    def of(cls, prefix: str, signature_neg: int) -> StaticC:
        """The files for ``prefix``; ``signature_neg`` is the number of negative eigenvalues a metric declares."""
        return cls(
            nonfinite=static_c("nonfinite.c", prefix),
            outside=static_c("outside.c", prefix),
            signature_ok=static_c("signature.c", prefix, {"GS_SIGNATURE_NEG": str(signature_neg)}),
            odmd_h=static_c("odmd.h", prefix),
            # the DMD file keeps its old name for the helper: a rename would change every folder for nothing
            odmd_c=static_c("odmd.c", prefix, {"gs_nonfinite": f"{prefix}_odmd_bad"}),
        )


def render_c(geom: Geometry, header: dict[str, Any]) -> dict[str, str]:
    """Render ``NAME.h``, ``NAME.c``, ``NAME_odmd.h``, ``NAME_odmd.c``, ``NAME_selftest.c``, ``CMakeLists.txt``
    and ``Makefile`` as text.

    ``header`` carries the strings the generated-file comment names: the
    source expression, the command and the versions (no paths, no times).
    """
    prefix = geom.source.name
    specs = geom.functions()
    funcs = print_functions(geom, prefix)
    lengths = [(f"{prefix.upper()}_{s.name.upper()}_LEN", s.length) for s in specs if s.rhs is None]
    # What the compiled library declares about itself (ctypes callers size buffers from these, not a manifest).
    queries = [(s.name, f.length_macro) for s, f in zip(specs, funcs, strict=True)]
    defaults = header.get("defaults", {})
    param_values = [float(defaults.get(p.name, 1.0)) for p in geom.params]
    ctx = {
        "prefix": prefix,
        "macro": prefix.upper(),
        "header": header,
        "abi": ABI_VERSION,
        "dim": geom.dim,
        "params": [p.name for p in geom.params],
        "funcs": funcs,
        "lengths": lengths,
        "queries": queries,
        "signature_neg": geom.source.signature[1],
        "is_metric": not isinstance(geom.source, Potential),
        "has_guards": any(f.guards or f.metric for f in funcs),
        "has_batch": any(f.batch for f in funcs),
        "math_funcs": MATH_FUNCS,
        "param_values": [repr(v) for v in param_values],
        "cases": selftest_cases(geom, param_values),
        "drift_steps": DRIFT_STEPS,
        "geodesic_len": 2 * geom.dim,
        "jacobi_len": 4 * geom.dim,
        "static": StaticC.of(prefix, geom.source.signature[1]),
        "host": HOST,
    }
    out = {}
    for template, target in (
        ("header.h.j2", f"{prefix}.h"),
        ("source.c.j2", f"{prefix}.c"),
        ("odmd.h.j2", f"{prefix}_odmd.h"),
        ("odmd.c.j2", f"{prefix}_odmd.c"),
        ("selftest.c.j2", f"{prefix}_selftest.c"),
        ("CMakeLists.txt.j2", "CMakeLists.txt"),
        ("Makefile.j2", "Makefile"),
    ):
        out[target] = render(template, **ctx)
    return out
