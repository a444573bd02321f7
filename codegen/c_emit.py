"""C99 emitter: SymPy's C printer + common-subexpression elimination, laid out by Jinja2 templates.

Independent of CasADi's code generator on purpose, so that ``verify``
comparing C against CasADi compares two derivations of the same maths.
All maths and naming is decided here; the templates only lay out text.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from typing import Any

import jinja2
import sympy as sp
from sympy.printing.c import C99CodePrinter

from .errors import InputError
from .geometry import FunctionSpec, Geometry
from .potential import FLOAT_MAX, Potential

ABI_VERSION = 1
# Version of the generated-folder format, named in every generated header instead of geoswarm's own
# version, so that a release that changes nothing generated rewrites no golden file.
FORMAT_VERSION = 1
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


def _source_checks(geom: Geometry, printer: RealPrinter) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The guards of every function of ``geom`` (printed with ``printer``): domain conditions of F or g, and
    for a Metric the statements that fill ``gm`` for the signature check."""
    src = geom.source
    exprs = [src.F] if isinstance(src, Potential) else list(src.g)
    conds = [c for e in exprs for c in domain_conditions(e)]
    guards = tuple(f"{printer.doprint(c)} >= 0" for c in dict.fromkeys(conds))
    if isinstance(src, Potential):
        return guards, ()
    n = geom.dim
    return guards, tuple(f"gm[{i * n + j}] = {printer.doprint(src.g[i, j])};" for i in range(n) for j in range(n))


def _input_names(spec: FunctionSpec, params: tuple[sp.Symbol, ...]) -> dict[sp.Symbol, str]:
    names = {s: f"p[{k}]" for k, s in enumerate(params)}
    for arg, syms in spec.inputs:
        names.update({s: f"{arg}[{k}]" for k, s in enumerate(syms)})
    return names


def print_function(spec: FunctionSpec, geom: Geometry, prefix: str) -> CFunction:
    """CSE the outputs of one spec and print them as C statements over ``x``, ``p`` (and ``u``, ``v``)."""
    macro = prefix.upper()
    n = geom.dim
    by_len = {n: f"{macro}_DIM", 2 * n: f"{macro}_GEODESIC_STATE_LEN", 4 * n: f"{macro}_JACOBI_STATE_LEN"}
    length_macro = f"{macro}_{spec.name.upper()}_LEN"
    if spec.rhs is not None:
        return CFunction(spec.name, spec.doc, (), (), (), (), by_len[spec.length], rhs=spec.rhs)
    names = _input_names(spec, geom.params)
    used: set[sp.Basic] = set().union(*(sp.sympify(o).free_symbols for o in spec.outputs))
    temps_syms = sp.numbered_symbols("_t")
    replacements, reduced = _pruned(*sp.cse(list(spec.outputs), symbols=temps_syms, order="canonical"))
    temp_names = {sym: f"t{k}" for k, (sym, _) in enumerate(replacements)}
    printer = RealPrinter(prefix, {**names, **temp_names})
    real = f"{prefix}_real"
    temps = tuple(f"const {real} {temp_names[s]} = {printer.doprint(e)};" for s, e in replacements)
    assigns = tuple(f"out[{k}] = {printer.doprint(e)};" for k, e in enumerate(reduced))
    args = tuple((arg, by_len[len(syms)]) for arg, syms in spec.inputs)
    unused = [arg for arg, syms in spec.inputs if not used & set(syms)]
    if not used & set(geom.params):
        unused.append("p")
    guards, metric = _source_checks(geom, RealPrinter(prefix, names))
    return CFunction(
        spec.name, spec.doc, args, tuple(unused), temps, assigns, length_macro, guards=guards, metric=metric
    )


def _pruned(
    replacements: list[tuple[sp.Symbol, sp.Expr]], reduced: list[sp.Expr]
) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr]]:
    """Drop the CSE temporaries no output needs: SymPy's CSE can leave one behind (an expression holding both
    1 − a/r and a/r − 1), and ``-Werror=unused-variable`` would refuse it."""
    needed: set[sp.Basic] = set().union(*(sp.sympify(e).free_symbols for e in reduced))
    for sym, expr in reversed(replacements):
        if sym in needed:
            needed |= expr.free_symbols
    return [(s, e) for s, e in replacements if s in needed], reduced


def _environment() -> jinja2.Environment:
    loader = jinja2.FunctionLoader(
        lambda name: resources.files("geoswarm.templates").joinpath("c", name).read_text(encoding="utf-8")
    )
    return jinja2.Environment(
        loader=loader,
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def _selftest_cases(geom: Geometry, param_values: list[float]) -> list[dict[str, Any]]:
    """Reference values for the self-test, evaluated by SymPy at 30 digits (not by the C printer's path)."""
    box = [geom.source.domain[c.name] for c in geom.coords]
    cases: list[dict[str, Any]] = []
    for frac in (0.3, 0.71):
        pt = [lo + (hi - lo) * ((frac + 0.13 * i) % 1.0) for i, (lo, hi) in enumerate(box)]
        subs = {
            **dict(zip(geom.coords, map(sp.Float, pt), strict=True)),
            **dict(zip(geom.params, map(sp.Float, param_values), strict=True)),
        }
        for name, expr in (
            ("scalar_curvature", geom.scalar_curvature),
            ("gaussian_curvature", geom.gaussian_curvature),
        ):
            if expr is None:
                continue
            val = complex(sp.sympify(expr).evalf(30, subs=subs))
            if math.isfinite(val.real) and abs(val.imag) < 1e-30:
                cases.append({"fn": name, "x": [repr(v) for v in pt], "ref": repr(val.real)})
    return cases


def render_c(geom: Geometry, header: dict[str, Any]) -> dict[str, str]:
    """Render ``NAME.h``, ``NAME.c``, ``NAME_odmd.h``, ``NAME_odmd.c``, ``NAME_selftest.c``, ``CMakeLists.txt``
    and ``Makefile`` as text.

    ``header`` carries the strings the generated-file comment names: the
    source expression, the command and the versions (no paths, no times).
    """
    prefix = geom.source.name
    specs = geom.functions()
    funcs = [print_function(s, geom, prefix) for s in specs]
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
        "math_funcs": MATH_FUNCS,
        "param_values": [repr(v) for v in param_values],
        "cases": _selftest_cases(geom, param_values),
        "geodesic_len": 2 * geom.dim,
        "jacobi_len": 4 * geom.dim,
    }
    env = _environment()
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
        out[target] = env.get_template(template).render(**ctx)
    return out
