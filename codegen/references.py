"""Self-test reference values by a numeric path of its own: mpmath at 30 digits from the metric's derivatives.

The generated C evaluates the derivation's closed forms (for a graph) or its
symbolic Christoffel route (for a metric). The references instead take g, ∂g
and ∂²g at a point — lambdified SymPy derivatives of g's entries (of F for a
graph), evaluated by mpmath — and contract them numerically:

    Γ_a,bc = ½ (∂_b g_ac + ∂_c g_ab − ∂_a g_bc),   Γ^e_bc = g^ea Γ_a,bc,
    R_abcd = ½ (∂_b∂_c g_ad + ∂_a∂_d g_bc − ∂_a∂_c g_bd − ∂_b∂_d g_ac)
             + g_ef (Γ^e_bc Γ^f_ad − Γ^e_bd Γ^f_ac),
    S = g^ac g^bd R_abcd,   K = R_0101 / det g (n = 2).

That is a different formula from the generated code's, and linear in the
size of F or g instead of a 30-digit ``evalf`` of the whole derived tree.
"""

from __future__ import annotations

import math
from itertools import combinations_with_replacement
from typing import Any

import mpmath
import sympy as sp

from .geometry import Geometry
from .potential import Potential

DPS = 30
FRACTIONS = (0.3, 0.71)  # where in the domain box the self-test points sit (0.13 apart per coordinate)


def _metric_jets(geom: Geometry, point: list[Any], params: list[Any]) -> tuple[Any, Any, Any]:
    """g_ij, ∂_k g_ij and ∂_k∂_l g_ij at ``point`` as nested lists of mpf (``_d[i][j][k]``, ``_dd[i][j][k][l]``)."""
    n, x = geom.dim, geom.coords
    args = (*x, *geom.params)
    src = geom.source
    if isinstance(src, Potential):
        # g = I + ∇F ∇Fᵀ: every derivative of g is a product of derivatives of F up to order three.
        idx = [c for order in (1, 2, 3) for c in combinations_with_replacement(range(n), order)]
        exprs = [sp.diff(src.F, *[x[i] for i in c]) for c in idx]
        vals = dict(zip(idx, sp.lambdify(args, exprs, "mpmath")(*point, *params), strict=True))

        def D(*c: int) -> Any:
            return vals[tuple(sorted(c))]

        g = [[int(i == j) + D(i) * D(j) for j in range(n)] for i in range(n)]
        dg = [[[D(i, k) * D(j) + D(i) * D(j, k) for k in range(n)] for j in range(n)] for i in range(n)]
        ddg = [
            [
                [
                    [D(i, k, l) * D(j) + D(i, k) * D(j, l) + D(i, l) * D(j, k) + D(i) * D(j, k, l) for l in range(n)]
                    for k in range(n)
                ]
                for j in range(n)
            ]
            for i in range(n)
        ]
        return g, dg, ddg
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    kl = list(combinations_with_replacement(range(n), 2))
    exprs = [src.g[i, j] for i, j in pairs]
    exprs += [sp.diff(src.g[i, j], x[k]) for i, j in pairs for k in range(n)]
    exprs += [sp.diff(src.g[i, j], x[k], x[l]) for i, j in pairs for k, l in kl]
    it = iter(sp.lambdify(args, exprs, "mpmath")(*point, *params))
    G = {p: next(it) for p in pairs}
    dG = {(p, k): next(it) for p in pairs for k in range(n)}
    ddG = {(p, k, l): next(it) for p in pairs for k, l in kl}

    def key(i: int, j: int) -> tuple[int, int]:
        return (min(i, j), max(i, j))

    g = [[G[key(i, j)] for j in range(n)] for i in range(n)]
    dg = [[[dG[key(i, j), k] for k in range(n)] for j in range(n)] for i in range(n)]
    ddg = [
        [[[ddG[key(i, j), min(k, l), max(k, l)] for l in range(n)] for k in range(n)] for j in range(n)]
        for i in range(n)
    ]
    return g, dg, ddg


def curvature_at(geom: Geometry, point: list[float], params: list[float]) -> dict[str, float]:
    """Scalar curvature S (and K for n = 2) at ``point`` by the numeric contraction of the module docstring;
    non-finite or complex values (a point outside the source's domain) are left out."""
    n = geom.dim
    with mpmath.workdps(DPS):
        g, dg, ddg = _metric_jets(geom, [mpmath.mpf(v) for v in point], [mpmath.mpf(v) for v in params])
        gi = mpmath.matrix(g) ** -1
        low = [[[(dg[a][c][b] + dg[a][b][c] - dg[b][c][a]) / 2 for c in range(n)] for b in range(n)] for a in range(n)]
        up = [[[sum(gi[e, a] * low[a][b][c] for a in range(n)) for c in range(n)] for b in range(n)] for e in range(n)]

        def R(a: int, b: int, c: int, d: int) -> Any:
            second = (ddg[a][d][b][c] + ddg[b][c][a][d] - ddg[b][d][a][c] - ddg[a][c][b][d]) / 2
            # g_ef Γ^e_bc = Γ_f,bc: n products instead of n²
            return second + sum(low[f][b][c] * up[f][a][d] - low[f][b][d] * up[f][a][c] for f in range(n))

        S = sum(
            gi[a, c] * gi[b, d] * R(a, b, c, d)
            for a in range(n)
            for b in range(n)
            for c in range(n)
            for d in range(n)
            if a != b and c != d
        )
        out = {"scalar_curvature": S}
        if n == 2:
            out["gaussian_curvature"] = R(0, 1, 0, 1) / mpmath.det(mpmath.matrix(g))
    result = {}
    for name, val in out.items():
        z = complex(val)
        if math.isfinite(z.real) and abs(z.imag) < 1e-30:
            result[name] = z.real
    return result


def selftest_cases(geom: Geometry, param_values: list[float]) -> list[dict[str, Any]]:
    """The self-test's reference rows ``{"fn", "x", "ref"}`` at two points of the domain box."""
    box = [geom.source.domain[c.name] for c in geom.coords]
    cases: list[dict[str, Any]] = []
    for frac in FRACTIONS:
        pt = [lo + (hi - lo) * ((frac + 0.13 * i) % 1.0) for i, (lo, hi) in enumerate(box)]
        try:
            values = curvature_at(geom, pt, param_values)
        except (ZeroDivisionError, ValueError, TypeError):
            continue  # a singular metric or a point the source is undefined at: no reference there
        for name in ("scalar_curvature", "gaussian_curvature"):
            if name in values:
                cases.append({"fn": name, "x": [repr(v) for v in pt], "ref": repr(values[name])})
    return cases
