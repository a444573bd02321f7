"""User input: a potential ``F(x)`` whose graph is the manifold, or a general metric.

Both classes validate everything a later stage relies on: smooth whitelisted
functions only, no stray symbols, C-identifier names, a sampling domain.
"""

from __future__ import annotations

import keyword
import math
from collections.abc import Mapping, Sequence
from typing import Any

import sympy as sp

from .errors import InputError, ParseError
from .names import check_name
from .parser import CONSTANTS, FUNCTIONS, MAX_EXPONENT, parse_expr
from .probe import check_defined
from .signature import check_metric, declared

FLOAT_MAX = 3.4028234663852886e38
DEFAULT_BOX = (-2.0, 2.0)
_SMOOTH = tuple(f for f in FUNCTIONS.values() if isinstance(f, type))
_NONSMOOTH = {
    "Abs": "Abs is not smooth",
    "sign": "sign is not smooth",
    "Piecewise": "Piecewise is not smooth",
    "floor": "floor is not smooth",
    "ceiling": "ceiling is not smooth",
    "Heaviside": "Heaviside is not smooth",
    "Min": "Min is not smooth",
    "Max": "Max is not smooth",
    "DiracDelta": "DiracDelta is not a function",
    "re": "re is not smooth",
    "im": "im is not smooth",
}


def _check_symbol_name(sym: sp.Symbol, role: str) -> None:
    name = sym.name
    if not name.isidentifier() or keyword.iskeyword(name) or name in FUNCTIONS or name in CONSTANTS:
        raise InputError(f"{role} name {name!r} must be an identifier that is not a keyword, function or constant")
    if "__" in name or name.startswith("_"):
        raise InputError(f"{role} name {name!r} must not start with '_' or contain '__'")


def check_smooth(expr: sp.Expr, allowed: set[sp.Symbol], what: str = "expression") -> sp.Expr:
    """Reject anything that is not a smooth real expression over ``allowed`` symbols.

    Allowed: numbers, ``pi``, ``E``, ``+ * **`` and the whitelisted functions
    of :mod:`geoswarm.codegen.parser`. Rejected with a reason: non-smooth
    functions (Abs, sign, Piecewise, floor, Heaviside, Min/Max), complex
    numbers, infinities, and free symbols that are neither coordinates nor
    parameters.
    """
    if not isinstance(expr, sp.Basic):
        raise InputError(
            f"{what} must be a SymPy expression, got {type(expr).__name__} "
            "(for text, use Potential.parse / Metric.parse)"
        )
    for node in sp.preorder_traversal(expr):
        head = type(node).__name__
        if head in _NONSMOOTH:
            raise InputError(f"{what} rejected: {_NONSMOOTH[head]}")
        if node is sp.I or (node.is_Number and not node.is_real):
            raise InputError(f"{what} rejected: complex numbers are not supported")
        if node in (sp.oo, -sp.oo, sp.zoo, sp.nan):
            raise InputError(f"{what} rejected: it contains an infinity or NaN")
        if node.is_Symbol or node.is_Number or node in (sp.pi, sp.E) or isinstance(node, (sp.Add, sp.Mul, sp.Pow)):
            continue
        if isinstance(node, _SMOOTH):
            continue
        raise InputError(f"{what} rejected: {head} is not supported (allowed: {' '.join(FUNCTIONS)})")
    stray = expr.free_symbols - set(allowed)
    if stray:
        names = ", ".join(sorted(s.name for s in stray))
        raise InputError(f"{what} rejected: symbol(s) {names} are neither coordinates nor parameters")
    _check_values(expr, what)
    return expr


def _check_values(expr: sp.Basic, what: str) -> None:
    """Refuse what the later stages cannot hold: an exponent over MAX_EXPONENT after SymPy combined powers
    (``(x**200)**200`` is ``x**40000``), and a constant part that is not real (``acos(2)``,
    ``(-8)**(1/3)``) or does not fit a float (``exp(1000)``; both precisions are built)."""
    stack = [expr]
    while stack:
        node = stack.pop()
        if node.is_Pow and node.exp.is_Number and abs(node.exp) > MAX_EXPONENT:
            raise InputError(f"{what} rejected: the exponent {node.exp} in {node} is larger than {MAX_EXPONENT}")
        if node.is_number and not isinstance(node, (sp.Symbol, sp.NumberSymbol)):
            _check_constant(node, what)
            continue  # its parts are checked with it
        stack.extend(node.args)


def _check_constant(node: sp.Basic, what: str) -> None:
    value = complex(sp.N(node, 30))
    if not (math.isfinite(value.real) and math.isfinite(value.imag)):
        raise InputError(f"{what} rejected: {node} is not a finite number")
    if abs(value.imag) > 1e-25 * max(1.0, abs(value.real)):
        raise InputError(f"{what} rejected: {node} is not real (it is {value:.6g})")
    if abs(value.real) > FLOAT_MAX:
        raise InputError(f"{what} rejected: {node} = {value.real:.3g} is beyond the float range (±{FLOAT_MAX:.3g})")


def _real_number(value: object, what: str) -> sp.Expr:
    """A finite real SymPy number from a Python or SymPy number (text goes through the parser, not here)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, sp.Basic)):
        raise InputError(f"{what} must be a number, got {type(value).__name__} {value!r}")
    num = sp.nsimplify(value) if isinstance(value, float) else sp.sympify(value, strict=True)
    if not (num.is_number and num.is_real and num.is_finite):
        raise InputError(f"{what} = {value} is not a finite real number")
    return num


def _norm_params(params: Mapping[Any, Any] | None, coords: Sequence[sp.Symbol]) -> dict[sp.Symbol, sp.Expr | None]:
    out: dict[sp.Symbol, sp.Expr | None] = {}
    for sym, value in (params or {}).items():
        if isinstance(sym, str):
            sym = sp.Symbol(sym, real=True)
        if not isinstance(sym, sp.Symbol):
            raise InputError(f"parameter {sym!r} is not a symbol")
        _check_symbol_name(sym, "parameter")
        if sym in coords:
            raise InputError(f"{sym.name!r} is both a coordinate and a parameter")
        out[sym] = None if value is None else _real_number(value, f"parameter {sym.name}")
    return out


def _norm_domain(domain: Mapping[Any, Any] | None, coords: Sequence[sp.Symbol]) -> dict[str, tuple[float, float]]:
    domain = dict(domain or {})
    out: dict[str, tuple[float, float]] = {}
    for c in coords:
        lo, hi = domain.pop(c.name, domain.pop(c, DEFAULT_BOX))
        lo, hi = float(lo), float(hi)
        if not (abs(lo) <= 1e6 and abs(hi) <= 1e6):
            raise InputError(f"domain of {c.name} must lie within ±1e6 (got {lo:g}:{hi:g})")
        if not lo < hi:
            raise InputError(f"domain of {c.name} is empty: {lo} >= {hi}")
        out[c.name] = (lo, hi)
    if domain:
        raise InputError(f"domain names unknown coordinate(s): {', '.join(map(str, domain))}")
    return out


def _norm_defaults(defaults: Mapping[Any, Any] | None, runtime: Sequence[sp.Symbol]) -> dict[str, int | float]:
    names = {s.name for s in runtime}
    out: dict[str, int | float] = {}
    for key, value in (defaults or {}).items():
        key = key.name if isinstance(key, sp.Symbol) else str(key)
        if key not in names:
            raise InputError(
                f"default for {key!r}, which is not a runtime parameter (runtime: {', '.join(sorted(names)) or 'none'})"
            )
        value = _real_number(value, f"default {key}")
        out[key] = int(value) if value.is_Integer else float(value)
    return out


def _text_symbols(
    coords: Sequence[str], params: Mapping[Any, Any] | None
) -> tuple[list[sp.Symbol], dict[sp.Symbol, Any], dict[str, sp.Symbol]]:
    """Real symbols for coordinate and parameter names given as text, and the parser's name lookup."""
    if isinstance(coords, str) or not all(isinstance(c, str) for c in coords):
        raise InputError("coordinates must be a list of names")
    names = [c.strip() for c in coords]
    if "" in names:  # checked before the text is parsed: a bad list would be blamed on the expression
        raise InputError(f"coordinate {names.index('') + 1} of {len(names)} has an empty name")
    twice = next((c for i, c in enumerate(names) if c in names[:i]), None)
    if twice is not None:
        raise InputError(f"coordinate names must be distinct: {twice} is given twice")
    csyms = [sp.Symbol(c, real=True) for c in names]
    psyms = {sp.Symbol(str(k), real=True): v for k, v in (params or {}).items()}
    return csyms, psyms, {s.name: s for s in (*csyms, *psyms)}


class _Input:
    kind = ""

    def __init__(
        self,
        coords: Sequence[sp.Symbol | str],
        params: Mapping[Any, Any] | None,
        name: str,
        domain: Mapping[Any, Any] | None,
        defaults: Mapping[Any, Any] | None = None,
    ) -> None:
        if isinstance(coords, str) or not isinstance(coords, Sequence):
            raise InputError("coordinates must be a sequence of SymPy symbols or names")
        symbols: list[sp.Symbol] = []
        for c in coords:
            sym = sp.Symbol(c, real=True) if isinstance(c, str) else c
            if not isinstance(sym, sp.Symbol):
                raise InputError(f"coordinate {c!r} is not a symbol")
            _check_symbol_name(sym, "coordinate")
            symbols.append(sym)
        if len(symbols) < 2:
            raise InputError("at least two coordinates are needed")
        if len({c.name for c in symbols}) != len(symbols):
            raise InputError("coordinate names must be distinct")
        self.coords: tuple[sp.Symbol, ...] = tuple(symbols)
        self.name = check_name(name)
        self.params = _norm_params(params, self.coords)
        self.domain = _norm_domain(domain, self.coords)
        self.defaults = _norm_defaults(defaults, self.runtime_params)

    @property
    def dim(self) -> int:
        return len(self.coords)

    @property
    def runtime_params(self) -> tuple[sp.Symbol, ...]:
        """Parameters left as the generated functions' ``p`` input, in declaration order."""
        return tuple(s for s, v in self.params.items() if v is None)

    @property
    def baked(self) -> dict[sp.Symbol, sp.Expr]:
        """Parameters given a value, which is substituted into the expressions before derivation."""
        return {s: v for s, v in self.params.items() if v is not None}

    def _probe_values(self) -> dict[sp.Symbol, Any]:
        """The runtime parameters' values for the checks at construction: the defaults, else 1 (what the
        self-test and a run without --param use)."""
        return {s: self.defaults.get(s.name, 1) for s in self.runtime_params}

    def _named(self, sample: Mapping[sp.Symbol, Any]) -> dict[str, float]:
        """Every parameter's value as a refusal names it: the baked ones and ``sample``'s, in declaration order."""
        given = {**self.baked, **sample}
        return {s.name: float(given[s]) for s in self.params}

    def _symbols(self) -> dict[str, sp.Symbol]:
        return {s.name: s for s in (*self.coords, *self.params)}


class Potential(_Input):
    """A potential ``F(x_0..x_{n-1}; p)``; the manifold is its graph ``x ↦ (x, F(x))`` in R^{n+1}.

    The paper's agents live on this surface: its metric ``g_ij = δ_ij + F_i F_j``
    (docs/conventions.md) is what they measure distances with.
    """

    kind = "graph"

    def __init__(
        self,
        expr: sp.Expr,
        coords: Sequence[sp.Symbol | str],
        params: Mapping[Any, Any] | None = None,
        name: str = "potential",
        domain: Mapping[Any, Any] | None = None,
        *,
        defaults: Mapping[Any, Any] | None = None,
    ) -> None:
        super().__init__(coords, params, name, domain, defaults)
        self.expr = check_smooth(expr, set(self.coords) | set(self.params), "potential")
        self.F = self.expr.xreplace(self.baked)
        # F and ∇F at the values the self-test and a paramless run use: the defaults, else 1
        sample = self._probe_values()
        exprs = [e.xreplace(sample) for e in (self.F, *(sp.diff(self.F, c) for c in self.coords))]
        check_defined(exprs, self.coords, self.domain, "potential", self._named(sample))

    @property
    def signature(self) -> tuple[int, int]:
        """A graph's metric ``δ + ∇F ∇Fᵀ`` is positive definite wherever F is real: ``(n, 0)``."""
        return (self.dim, 0)

    riemannian = True

    @classmethod
    def parse(
        cls,
        text: str,
        coords: Sequence[str],
        params: Mapping[Any, Any] | None = None,
        name: str = "potential",
        domain: Mapping[Any, Any] | None = None,
        *,
        defaults: Mapping[Any, Any] | None = None,
    ) -> Potential:
        """Build a Potential from untrusted text with the whitelist parser."""
        csyms, psyms, lookup = _text_symbols(coords, params)
        try:
            expr = parse_expr(text, lookup)
        except ParseError as exc:
            raise InputError(f"potential rejected: {exc}") from None
        return cls(expr, csyms, psyms, name=name, domain=domain, defaults=defaults)


class Metric(_Input):
    """A general metric ``g_ij(x; p)`` given as a symmetric n×n SymPy matrix, with its declared signature.

    ``signature`` is ``"riemannian"`` (the default: positive definite),
    ``"lorentzian"`` or ``(p, q)``; g is sampled on the domain and refused when
    it is singular there or has another signature (docs/conventions.md).
    """

    kind = "metric"

    def __init__(
        self,
        g: Any,
        coords: Sequence[sp.Symbol | str],
        params: Mapping[Any, Any] | None = None,
        name: str = "metric",
        domain: Mapping[Any, Any] | None = None,
        *,
        defaults: Mapping[Any, Any] | None = None,
        signature: Any = None,
    ) -> None:
        super().__init__(coords, params, name, domain, defaults)
        wanted = declared(signature, self.dim)
        try:
            g = sp.Matrix(g)
        except (TypeError, ValueError, sp.SympifyError) as exc:
            raise InputError(f"metric must be an n x n SymPy matrix: {exc}") from None
        n = self.dim
        if g.shape != (n, n):
            raise InputError(f"metric must be {n}x{n} for {n} coordinates, got {g.shape[0]}x{g.shape[1]}")
        allowed = set(self.coords) | set(self.params)
        for i in range(n):
            for j in range(n):
                check_smooth(g[i, j], allowed, f"metric component g[{i},{j}]")
                if j > i and sp.expand(g[i, j] - g[j, i]) != 0:
                    raise InputError(f"metric is not symmetric: g[{i},{j}] != g[{j},{i}]")
        self.expr_matrix = g
        self.g = g.xreplace(self.baked)
        sample = self._probe_values()
        self.signature = check_metric(self.g.xreplace(sample), self.coords, self.domain, wanted, self._named(sample))

    @property
    def riemannian(self) -> bool:
        """True for a positive-definite metric (what the swarm and the graph closed forms need)."""
        return self.signature == (self.dim, 0)

    @classmethod
    def parse(
        cls,
        rows: Sequence[Sequence[str]],
        coords: Sequence[str],
        params: Mapping[Any, Any] | None = None,
        name: str = "metric",
        domain: Mapping[Any, Any] | None = None,
        *,
        defaults: Mapping[Any, Any] | None = None,
        signature: Any = None,
    ) -> Metric:
        """Build a Metric from untrusted component texts (row-major n×n)."""
        csyms, psyms, lookup = _text_symbols(coords, params)
        n = len(csyms)
        if not (
            isinstance(rows, (list, tuple))
            and len(rows) == n
            and all(isinstance(r, (list, tuple)) and len(r) == n for r in rows)
        ):
            raise InputError(f"metric must be given as {n} rows of {n} component texts")
        try:
            g = [[parse_expr(t, lookup) for t in row] for row in rows]
        except ParseError as exc:
            raise InputError(f"metric rejected: {exc}") from None
        return cls(sp.Matrix(g), csyms, psyms, name=name, domain=domain, defaults=defaults, signature=signature)
