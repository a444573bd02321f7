"""Symbolic Riemannian geometry of a graph potential or a general metric (docs/conventions.md).

No ``simplify`` on the hot path. For a graph ``x ↦ (x, F(x))`` every quantity
has an exact closed form in the derivatives of F (Sherman–Morrison inverse,
``Γ^a_bc = F_a F_bc / W²``, Gauss equation ``R_abcd = (F_ac F_bd − F_ad F_bc)/W²``);
``method="general"`` derives the same quantities from the metric alone, which
is what a :class:`Metric` always uses and what the tests compare against.
Symmetries (Γ^a_bc = Γ^a_cb, R^e_bcd = −R^e_bdc) halve the work.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

import sympy as sp

from .errors import InputError
from .general import metric_parts
from .names import POINT_QUANTITIES
from .potential import Metric, Potential


def state_symbols(prefix: str, n: int) -> tuple[sp.Symbol, ...]:
    """Symbols ``_<prefix>0..`` for velocity/Jacobi state slots (coordinates never start with '_')."""
    return tuple(sp.Symbol(f"_{prefix}{i}", real=True) for i in range(n))


@dataclass(frozen=True)
class FunctionSpec:
    """One generated function: its name, its array inputs and its flattened outputs.

    ``inputs`` is a tuple of (argument name, symbols); ``outputs`` the list of
    SymPy expressions in the flattened order of docs/conventions.md. A stepper has
    ``rhs`` set to the name of the right-hand side it integrates by RK4 and no
    outputs of its own.
    """

    name: str
    inputs: tuple[tuple[str, tuple[sp.Symbol, ...]], ...]
    outputs: tuple[sp.Expr, ...] = ()
    rhs: str | None = None
    doc: str = ""
    parts: tuple[str, ...] = ()  # the fused kernel: the point quantities it concatenates, in order

    @property
    def length(self) -> int:
        return len(self.outputs) if self.rhs is None else len(self.inputs[0][1])


def kernel_parts(kernel: Sequence[str] | None, n: int) -> tuple[str, ...]:
    """The fused kernel's parts in API order: ``kernel``'s names checked against the point quantities of an
    n-dimensional source (K exists only for n = 2), or all of them when ``kernel`` is None."""
    have = [q for q in POINT_QUANTITIES if q != "gaussian_curvature" or n == 2]
    if kernel is None:
        return tuple(have)
    unknown = [q for q in kernel if q not in have]
    if unknown or not kernel:
        raise InputError(
            f"kernel: {', '.join(unknown) or 'nothing'} is not a point quantity of this source "
            f"(choose from {','.join(have)})",
            param="kernel",
        )
    return tuple(q for q in have if q in kernel)


@dataclass
class Geometry:
    """Every derived quantity of docs/conventions.md as SymPy objects, in the geoswarm layouts.

    ``christoffel[a, b, c] = Γ^a_bc``, ``riemann[e, b, c, d] = R^e_bcd``,
    ``riemann_lower[a, b, c, d] = R_abcd``, ``dchristoffel[a, b, c, d] = ∂_d Γ^a_bc``.
    ``dchristoffel_of`` builds ∂Γ on first use: no generated function of a graph needs it (its Jacobi
    right-hand side has a closed form), and its n⁴ entries were a third of a graph's derivation.
    """

    source: Potential | Metric
    metric: sp.Matrix
    metric_inv: sp.Matrix
    christoffel: sp.Array
    dchristoffel_of: Callable[[], sp.Array]
    riemann: sp.Array
    riemann_lower: sp.Array
    ricci: sp.Matrix
    scalar_curvature: sp.Expr
    gaussian_curvature: sp.Expr | None
    geodesic_rhs: tuple[sp.Expr, ...]
    jacobi_rhs: tuple[sp.Expr, ...]
    method: str = "closed"
    kernel: tuple[str, ...] | None = None  # the fused kernel's parts; None: every point quantity
    _specs: list[FunctionSpec] | None = field(default=None, repr=False)
    _dchristoffel: sp.Array | None = field(default=None, repr=False)

    @property
    def dchristoffel(self) -> sp.Array:
        """∂_d Γ^a_bc at ``[a, b, c, d]``, built on first use."""
        if self._dchristoffel is None:
            self._dchristoffel = self.dchristoffel_of()
        return self._dchristoffel

    @property
    def coords(self) -> tuple[sp.Symbol, ...]:
        return self.source.coords

    @property
    def params(self) -> tuple[sp.Symbol, ...]:
        return self.source.runtime_params

    @property
    def dim(self) -> int:
        return self.source.dim

    def sectional_curvature(self, u: Sequence[Any], v: Sequence[Any]) -> sp.Expr:
        """κ(u,v) = R_abcd u^a v^b u^c v^d / (g(u,u) g(v,v) − g(u,v)²) (paper eq. sectional curvature).

        Uses the antisymmetry of R in (a,b) and (c,d): the numerator is
        Σ_{a<b, c<d} R_abcd ω^ab ω^cd with ω^ab = u^a v^b − u^b v^a.
        """
        n, R, g = self.dim, flat_entries(self.riemann_lower), self.metric
        pairs = list(combinations(range(n), 2))
        omega = {(a, b): u[a] * v[b] - u[b] * v[a] for a, b in pairs}
        num = sp.Add(
            *(R[((a * n + b) * n + c) * n + d] * omega[a, b] * omega[c, d] for a, b in pairs for c, d in pairs)
        )

        def guv(s: Sequence[Any], t: Sequence[Any]) -> sp.Expr:
            return sp.Add(*(g[i, j] * s[i] * t[j] for i in range(n) for j in range(n)))

        return num / (guv(u, u) * guv(v, v) - guv(u, v) ** 2)

    def kernel_parts(self) -> tuple[str, ...]:
        """The point quantities the fused kernel concatenates, in API order (all of them by default)."""
        return kernel_parts(self.kernel, self.dim)

    def functions(self) -> list[FunctionSpec]:
        """The generated API of docs/generated_folder.md and docs/c_api.md in a fixed order, shared by every
        emitter; computed once per Geometry."""
        if self._specs is None:
            self._specs = self._functions()
        return self._specs

    def _functions(self) -> list[FunctionSpec]:
        n, x = self.dim, self.coords
        flat = flat_entries
        v, J, Jd = state_symbols("v", n), state_symbols("J", n), state_symbols("Jd", n)
        u, w = state_symbols("u", n), state_symbols("w", n)
        specs = []
        if isinstance(self.source, Potential):  # the ambient estimator lifts agents to (x, F(x))
            specs.append(FunctionSpec("potential", (("x", x),), (self.source.F,), doc="F(x), the graph's height"))
        specs += [
            FunctionSpec("metric", (("x", x),), flat(self.metric), doc="g_ij = δ_ij + F_i F_j, g[i*n+j]"),
            FunctionSpec("metric_inv", (("x", x),), flat(self.metric_inv), doc="g^ij, g_inv[i*n+j]"),
            FunctionSpec("christoffel", (("x", x),), flat(self.christoffel), doc="Γ^a_bc at [(a*n+b)*n+c]"),
            FunctionSpec("riemann", (("x", x),), flat(self.riemann), doc="R^e_bcd at [((e*n+b)*n+c)*n+d]"),
            FunctionSpec("ricci", (("x", x),), flat(self.ricci), doc="R_bd = R^a_bad at [b*n+d]"),
            FunctionSpec("scalar_curvature", (("x", x),), (self.scalar_curvature,), doc="S = g^bd R_bd"),
        ]
        if self.gaussian_curvature is not None:
            specs.append(
                FunctionSpec("gaussian_curvature", (("x", x),), (self.gaussian_curvature,), doc="K = R_0101 / det g")
            )
        kappa = self.sectional_curvature(u, w)
        specs += [
            FunctionSpec(
                "sectional_curvature",
                (("x", x), ("u", u), ("v", w)),
                (kappa,),
                doc="κ(u,v) = R(u,v,u,v) / (g(u,u) g(v,v) − g(u,v)²)",
            ),
            FunctionSpec("geodesic_rhs", (("x", x + v),), self.geodesic_rhs, doc="state (x, v): (v, −Γ^a_bc v^b v^c)"),
            FunctionSpec(
                "jacobi_rhs",
                (("x", x + v + J + Jd),),
                self.jacobi_rhs,
                doc="state (x, v, J, J'): geodesic flow and its variational equation",
            ),
            FunctionSpec(
                "geodesic_rk4",
                (("state", x + v),),
                rhs="geodesic_rhs",
                doc="one classical RK4 step of geodesic_rhs, in place",
            ),
            FunctionSpec(
                "jacobi_rk4",
                (("state", x + v + J + Jd),),
                rhs="jacobi_rhs",
                doc="one classical RK4 step of jacobi_rhs, in place",
            ),
        ]
        parts = self.kernel_parts()
        by_name = {s.name: s for s in specs}
        fused = tuple(o for q in parts for o in by_name[q].outputs)
        doc = "fused kernel, one CSE: " + ", ".join(parts) + " concatenated"
        specs.append(FunctionSpec("kernel", (("x", x),), fused, doc=doc, parts=parts))
        return specs


Parts = tuple[Any, ...]  # the derivation's intermediate tuples (matrices, arrays, expressions)


def flat_entries(arr: Any) -> tuple[sp.Expr, ...]:
    """The entries of a matrix or an N-dim array in row-major order. A dense SymPy array holds them as its
    first argument: reading that is a thousand times faster than indexing (``sp.flatten`` indexes)."""
    if isinstance(arr, sp.ImmutableDenseNDimArray):
        return tuple(arr.args[0])
    return tuple(sp.flatten(arr))


def _sym_array(n: int, rank: int, fill: list[sp.Expr]) -> sp.Array:
    return sp.ImmutableDenseNDimArray(fill, (n,) * rank)


def _first_index(M: Any, T: Any, n: int) -> sp.Array:
    """``M_xa T^a_bcd``: moves the first index of a Riemann tensor with g (lower) or g⁻¹ (raise).

    Uses the antisymmetry in (c, d) of both sides: half the contractions, on plain lists (indexing a SymPy
    Array costs more than the products); a zero entry of T (R_aacd) adds nothing, so its product is skipped.
    """
    m = [[M[i, j] for j in range(n)] for i in range(n)]
    t = flat_entries(T) if isinstance(T, sp.NDimArray) else [T[k] for k in _indices(n)]
    out: list[sp.Expr] = [sp.S.Zero] * n**4
    for x in range(n):
        for b in range(n):
            for c in range(n):
                for d in range(c + 1, n):
                    terms = (t[((a * n + b) * n + c) * n + d] for a in range(n))
                    val = sp.Add(*(m[x][a] * ta for a, ta in enumerate(terms) if ta is not sp.S.Zero))
                    out[((x * n + b) * n + c) * n + d] = val
                    out[((x * n + b) * n + d) * n + c] = -val
    return _sym_array(n, 4, out)


def _indices(n: int) -> list[tuple[int, int, int, int]]:
    return [(a, b, c, d) for a in range(n) for b in range(n) for c in range(n) for d in range(n)]


def _gamma_contract(
    G: sp.Array,
    dG: sp.Array,
    x: Sequence[sp.Symbol],
    v: Sequence[sp.Symbol],
    J: Sequence[sp.Symbol],
    Jd: Sequence[sp.Symbol],
) -> tuple[tuple[sp.Expr, ...], tuple[sp.Expr, ...]]:
    """Geodesic and Jacobi right-hand sides (docs/conventions.md) by contraction of Γ and ∂Γ, using b↔c symmetry."""
    n = len(x)

    def quad(a: int, s: Sequence[sp.Symbol], t: Sequence[sp.Symbol]) -> sp.Expr:  # Σ_bc Γ^a_bc s^b t^c
        return sp.Add(*(G[a, b, c] * s[b] * t[c] for b in range(n) for c in range(n)))

    acc = [-quad(a, v, v) for a in range(n)]
    jacc = [
        -2 * quad(a, v, Jd)
        - sp.Add(*(dG[a, b, c, d] * v[b] * v[c] * J[d] for b in range(n) for c in range(n) for d in range(n)))
        for a in range(n)
    ]
    return tuple(v) + tuple(acc), tuple(v) + tuple(acc) + tuple(Jd) + tuple(jacc)


def _gauss_lower(d2: dict[tuple[int, int], sp.Expr], iW2: sp.Expr, n: int) -> list[sp.Expr]:
    """R_abcd = (F_ac F_bd − F_ad F_bc) / W² in row-major order. The four index orders (a,b,c,d), (b,a,d,c),
    (c,d,a,b), (d,c,b,a) give the same products of the same F_ij, so the same SymPy tree: each is built
    once and shared (building the n⁴ entries was a quarter of a graph's derivation)."""
    built: dict[tuple[int, int, int, int], sp.Expr] = {}
    out = []
    for a in range(n):
        for b in range(n):
            for c in range(n):
                for d in range(n):
                    key = min((a, b, c, d), (b, a, d, c), (c, d, a, b), (d, c, b, a))
                    if key not in built:
                        built[key] = (d2[a, c] * d2[b, d] - d2[a, d] * d2[b, c]) * iW2
                    out.append(built[key])
    return out


def _graph_parts(pot: Potential) -> Parts:
    """Closed forms for the graph of F: returns g, g⁻¹, Γ, a function building ∂Γ, R_lower, K and the two ODE
    right-hand sides."""
    x, F, n = pot.coords, pot.F, pot.dim
    d1 = [sp.diff(F, xi) for xi in x]
    d2 = {}
    for i in range(n):
        for j in range(i, n):
            d2[i, j] = d2[j, i] = sp.diff(d1[i], x[j])
    d3 = {}
    for i in range(n):
        for j in range(i, n):
            for k in range(j, n):
                val = sp.diff(d2[i, j], x[k])
                for key in {(i, j, k), (i, k, j), (j, i, k), (j, k, i), (k, i, j), (k, j, i)}:
                    d3[key] = val
    W2 = 1 + sp.Add(*(f * f for f in d1))
    iW2 = 1 / W2
    g = sp.Matrix(n, n, lambda i, j: sp.KroneckerDelta(i, j) + d1[i] * d1[j])
    ginv = sp.Matrix(n, n, lambda i, j: sp.KroneckerDelta(i, j) - d1[i] * d1[j] * iW2)
    G = _sym_array(n, 3, [d1[a] * d2[b, c] * iW2 for a in range(n) for b in range(n) for c in range(n)])
    dW2 = [2 * sp.Add(*(d1[k] * d2[k, d] for k in range(n))) for d in range(n)]

    def dG() -> sp.Array:
        return _sym_array(
            n,
            4,
            [
                (d2[a, d] * d2[b, c] + d1[a] * d3[b, c, d]) * iW2 - d1[a] * d2[b, c] * dW2[d] * iW2**2
                for a in range(n)
                for b in range(n)
                for c in range(n)
                for d in range(n)
            ],
        )

    Rl = _sym_array(n, 4, _gauss_lower(d2, iW2, n))
    K = (d2[0, 0] * d2[1, 1] - d2[0, 1] ** 2) * iW2**2 if n == 2 else None

    v, J, Jd = state_symbols("v", n), state_symbols("J", n), state_symbols("Jd", n)

    def hess(s: Sequence[Any], t: Sequence[Any]) -> sp.Expr:
        return sp.Add(*(d2[b, c] * s[b] * t[c] for b in range(n) for c in range(n)))

    Q = hess(v, v)
    dQ = sp.Add(*(d3[b, c, d] * v[b] * v[c] * J[d] for b in range(n) for c in range(n) for d in range(n)))
    dW2J = sp.Add(*(dW2[d] * J[d] for d in range(n)))
    HJ = [sp.Add(*(d2[a, d] * J[d] for d in range(n))) for a in range(n)]
    acc = [-d1[a] * Q * iW2 for a in range(n)]
    jacc = [
        -2 * d1[a] * hess(v, Jd) * iW2 - (HJ[a] * Q + d1[a] * dQ) * iW2 + d1[a] * Q * dW2J * iW2**2 for a in range(n)
    ]
    geo = tuple(v) + tuple(acc)
    return g, ginv, G, dG, Rl, K, geo, geo + tuple(Jd) + tuple(jacc)


def _general_parts(source: Potential | Metric) -> Parts:
    """The general path (:mod:`geoswarm.codegen.general`), then the contractions shared with the graph path."""
    x, n = source.coords, source.dim
    if isinstance(source, Potential):
        d1 = [sp.diff(source.F, xi) for xi in x]
        g = sp.Matrix(n, n, lambda i, j: sp.KroneckerDelta(i, j) + d1[i] * d1[j])
    else:
        g = source.g
    ginv, Gd, dGd, Ru = metric_parts(g, x)
    G = _sym_array(n, 3, [Gd[a, b, c] for a in range(n) for b in range(n) for c in range(n)])
    dG = _sym_array(n, 4, [dGd[a, b, c, d] for a in range(n) for b in range(n) for c in range(n) for d in range(n)])
    Rl = _first_index(g, Ru, n)
    K = Rl[0, 1, 0, 1] / g.det(method="berkowitz") if n == 2 else None
    v, J, Jd = state_symbols("v", n), state_symbols("J", n), state_symbols("Jd", n)
    geo, jac = _gamma_contract(G, dG, x, v, J, Jd)
    return g, ginv, G, dG, Rl, K, geo, jac, Ru


def _constant(value: sp.Array) -> Callable[[], sp.Array]:
    return lambda: value


def derive(source: Potential | Metric, method: str = "auto", kernel: Sequence[str] | None = None) -> Geometry:
    """Derive the geometry of docs/conventions.md for a potential's graph or a general metric.

    ``method="auto"`` uses the exact graph closed forms for a :class:`Potential`
    and the general formulas for a :class:`Metric`; ``"general"`` forces the
    general formulas (an independent path for tests). ``kernel`` names the point quantities the fused
    ``kernel`` function concatenates (default: all). Raised Riemann
    ``R^e_bcd = g^ea R_abcd``, Ricci ``R_bd = R^a_bad``, scalar ``S = g^bd R_bd``.
    """
    if method not in ("auto", "closed", "general"):
        raise ValueError(f"unknown method {method!r}")
    n = source.dim
    kernel_parts(kernel, n)  # a bad name fails before the derivation's work
    closed = isinstance(source, Potential) and method != "general"
    if isinstance(source, Potential) and closed:
        g, ginv, G, dG_of, Rl, K, geo, jac = _graph_parts(source)
        R = _first_index(ginv, Rl, n)
    else:
        g, ginv, G, dG, Rl, K, geo, jac, Ru = _general_parts(source)
        dG_of = _constant(dG)
        R = _sym_array(n, 4, [Ru[e, b, c, d] for e in range(n) for b in range(n) for c in range(n) for d in range(n)])
    Rf = flat_entries(R)
    ricci = sp.Matrix(n, n, lambda b, d: sp.Add(*(Rf[((a * n + b) * n + a) * n + d] for a in range(n))))
    scalar = sp.Add(*(ginv[b, d] * ricci[b, d] for b in range(n) for d in range(n)))
    return Geometry(
        source=source,
        metric=g,
        metric_inv=ginv,
        christoffel=G,
        dchristoffel_of=dG_of,
        riemann=R,
        riemann_lower=Rl,
        ricci=ricci,
        scalar_curvature=scalar,
        gaussian_curvature=K,
        geodesic_rhs=geo,
        jacobi_rhs=jac,
        method="closed" if closed else "general",
        kernel=None if kernel is None else tuple(kernel),
    )
