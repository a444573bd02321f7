"""User input: a potential ``F(x)`` whose graph is the manifold, or a general metric.

Both classes validate everything a later stage relies on: smooth whitelisted
functions only, no stray symbols, C-identifier names, a sampling domain.
"""

from __future__ import annotations

import keyword
import re
from collections.abc import Mapping, Sequence

import sympy as sp

from .parser import CONSTANTS, FUNCTIONS, ParseError, parse_expr

C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary main".split()
)
NAME_RE = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
DEFAULT_BOX = (-2.0, 2.0)
_SMOOTH = tuple(f for f in FUNCTIONS.values() if isinstance(f, type))
_NONSMOOTH = {
    "Abs": "Abs is not smooth", "sign": "sign is not smooth", "Piecewise": "Piecewise is not smooth",
    "floor": "floor is not smooth", "ceiling": "ceiling is not smooth",
    "Heaviside": "Heaviside is not smooth", "Min": "Min is not smooth", "Max": "Max is not smooth",
    "DiracDelta": "DiracDelta is not a function", "re": "re is not smooth", "im": "im is not smooth",
}


class InputError(ValueError):
    """A user input that geoswarm refuses; the message is one line, fit for the CLI."""


def check_name(name: str) -> str:
    """Return ``name`` if it is a lower-case C identifier ``[a-z][a-z0-9_]{0,31}`` and no C keyword."""
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise InputError(f"name {name!r} is not a C identifier of the form [a-z][a-z0-9_]{{0,31}}")
    if name in C_KEYWORDS:
        raise InputError(f"name {name!r} is a C keyword")
    return name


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
    expr = sp.sympify(expr, strict=True) if not isinstance(expr, sp.Basic) else expr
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
    return expr


def _norm_params(params: Mapping | None, coords: Sequence[sp.Symbol]) -> dict[sp.Symbol, sp.Expr | None]:
    out: dict[sp.Symbol, sp.Expr | None] = {}
    for sym, value in (params or {}).items():
        if isinstance(sym, str):
            sym = sp.Symbol(sym, real=True)
        if not isinstance(sym, sp.Symbol):
            raise InputError(f"parameter {sym!r} is not a symbol")
        _check_symbol_name(sym, "parameter")
        if sym in coords:
            raise InputError(f"{sym.name!r} is both a coordinate and a parameter")
        if value is not None:
            value = sp.nsimplify(value) if isinstance(value, float) else sp.sympify(value, strict=True)
            if not (value.is_number and value.is_real and value.is_finite):
                raise InputError(f"parameter {sym.name} = {value} is not a finite real number")
        out[sym] = value
    return out


def _norm_domain(domain: Mapping | None, coords: Sequence[sp.Symbol]) -> dict[str, tuple[float, float]]:
    domain = dict(domain or {})
    out = {}
    for c in coords:
        lo, hi = domain.pop(c.name, domain.pop(c, DEFAULT_BOX))
        lo, hi = float(lo), float(hi)
        if not lo < hi:
            raise InputError(f"domain of {c.name} is empty: {lo} >= {hi}")
        out[c.name] = (lo, hi)
    if domain:
        raise InputError(f"domain names unknown coordinate(s): {', '.join(map(str, domain))}")
    return out


def _norm_defaults(defaults: Mapping | None, runtime: Sequence[sp.Symbol]) -> dict[str, int | float]:
    names = {s.name for s in runtime}
    out = {}
    for key, value in (defaults or {}).items():
        key = key.name if isinstance(key, sp.Symbol) else str(key)
        if key not in names:
            raise InputError(f"default for {key!r}, which is not a runtime parameter (runtime: {', '.join(sorted(names)) or 'none'})")
        value = sp.sympify(value, strict=True) if not isinstance(value, sp.Basic) else value
        if not (value.is_number and value.is_real and value.is_finite):
            raise InputError(f"default {key} = {value} is not a finite real number")
        out[key] = int(value) if value.is_Integer else float(value)
    return out


def _text_symbols(coords: Sequence[str], params: Mapping | None):
    """Real symbols for coordinate and parameter names given as text, and the parser's name lookup."""
    if isinstance(coords, str) or not all(isinstance(c, str) for c in coords):
        raise InputError("coordinates must be a list of names")
    csyms = [sp.Symbol(c.strip(), real=True) for c in coords]
    psyms = {sp.Symbol(str(k), real=True): v for k, v in (params or {}).items()}
    return csyms, psyms, {s.name: s for s in (*csyms, *psyms)}


class _Input:
    kind = ""

    def __init__(self, coords, params, name, domain, defaults=None):
        coords = tuple(sp.Symbol(c, real=True) if isinstance(c, str) else c for c in coords)
        if len(coords) < 2:
            raise InputError("at least two coordinates are needed")
        for c in coords:
            if not isinstance(c, sp.Symbol):
                raise InputError(f"coordinate {c!r} is not a symbol")
            _check_symbol_name(c, "coordinate")
        if len(set(c.name for c in coords)) != len(coords):
            raise InputError("coordinate names must be distinct")
        self.coords = coords
        self.name = check_name(name)
        self.params = _norm_params(params, coords)
        self.domain = _norm_domain(domain, coords)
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
        return {s: v for s, v in self.params.items() if v is not None}

    def _symbols(self) -> dict[str, sp.Symbol]:
        return {s.name: s for s in (*self.coords, *self.params)}


class Potential(_Input):
    """A potential ``F(x_0..x_{n-1}; p)``; the manifold is its graph in R^{n+1} (DESIGN §1)."""

    kind = "graph"

    def __init__(self, expr: sp.Expr, coords: Sequence[sp.Symbol], params: Mapping | None = None,
                 name: str = "potential", domain: Mapping | None = None, *, defaults: Mapping | None = None):
        super().__init__(coords, params, name, domain, defaults)
        self.expr = check_smooth(expr, set(self.coords) | set(self.params), "potential")
        self.F = self.expr.xreplace(self.baked)

    @classmethod
    def parse(cls, text: str, coords: Sequence[str], params: Mapping | None = None,
              name: str = "potential", domain: Mapping | None = None, *,
              defaults: Mapping | None = None) -> "Potential":
        """Build a Potential from untrusted text with the whitelist parser."""
        csyms, psyms, lookup = _text_symbols(coords, params)
        try:
            expr = parse_expr(text, lookup)
        except ParseError as exc:
            raise InputError(f"potential rejected: {exc}") from None
        return cls(expr, csyms, psyms, name=name, domain=domain, defaults=defaults)


class Metric(_Input):
    """A general Riemannian metric ``g_ij(x; p)`` given as a symmetric n×n SymPy matrix."""

    kind = "metric"

    def __init__(self, g, coords: Sequence[sp.Symbol], params: Mapping | None = None,
                 name: str = "metric", domain: Mapping | None = None, *, defaults: Mapping | None = None):
        super().__init__(coords, params, name, domain, defaults)
        g = sp.Matrix(g)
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

    @classmethod
    def parse(cls, rows: Sequence[Sequence[str]], coords: Sequence[str], params: Mapping | None = None,
              name: str = "metric", domain: Mapping | None = None, *,
              defaults: Mapping | None = None) -> "Metric":
        """Build a Metric from untrusted component texts (row-major n×n)."""
        csyms, psyms, lookup = _text_symbols(coords, params)
        n = len(csyms)
        if not (isinstance(rows, (list, tuple)) and len(rows) == n
                and all(isinstance(r, (list, tuple)) and len(r) == n for r in rows)):
            raise InputError(f"metric must be given as {n} rows of {n} component texts")
        try:
            g = [[parse_expr(t, lookup) for t in row] for row in rows]
        except ParseError as exc:
            raise InputError(f"metric rejected: {exc}") from None
        return cls(sp.Matrix(g), csyms, psyms, name=name, domain=domain, defaults=defaults)
