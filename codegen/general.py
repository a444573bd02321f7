"""The general path of the derivation, from the metric alone: what a :class:`Metric` always uses, and the
independent path the tests hold the graph closed forms against (docs/conventions.md).

It uses the metric's structure instead of brute force:

- g⁻¹ block by block: the coordinates split into the connected components of g's non-zero pattern (Kerr:
  {t, φ}, {r}, {θ}); a 1×1 block is 1/g, a 2×2 one its closed form, a larger one adjugate / determinant by
  Berkowitz's division-free algorithm, so no ``cancel`` at any step and no symbolic zero test of the
  determinant (SymPy's ``inv`` verifies invertibility with ``simplify``: nine tenths of Kerr–Newman's time).
- ∂_d Γ^a_bc without differentiating g⁻¹:  ∂_d g^ae = −g^ai (∂_d g_ij) g^je  and
  ∂_d Γ_e,bc = ½ (∂_d∂_c g_eb + ∂_d∂_b g_ec − ∂_d∂_e g_bc), so only g's own entries are differentiated
  (twice), never the large rational entries of g⁻¹.
- zero entries are skipped, and the symmetries Γ^a_bc = Γ^a_cb, R^e_bcd = −R^e_bdc halve the work.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import sympy as sp

Index3 = dict[tuple[int, int, int], sp.Expr]
Index4 = dict[tuple[int, int, int, int], sp.Expr]


def blocks(g: sp.Matrix) -> list[list[int]]:
    """The coordinates grouped into the connected components of g's non-zero off-diagonal pattern."""
    n = g.shape[0]
    seen: set[int] = set()
    out = []
    for start in range(n):
        if start in seen:
            continue
        comp, stack = [], [start]
        seen.add(start)
        while stack:
            i = stack.pop()
            comp.append(i)
            for j in range(n):
                if j not in seen and (g[i, j] != 0 or g[j, i] != 0):
                    seen.add(j)
                    stack.append(j)
        out.append(sorted(comp))
    return out


def block_inverse(g: sp.Matrix) -> sp.Matrix:
    """g⁻¹ block by block (module docstring); entries outside the blocks are exactly zero."""
    n = g.shape[0]
    inv = sp.zeros(n, n)
    for comp in blocks(g):
        sub = g.extract(comp, comp)
        if len(comp) == 1:
            part = sp.Matrix([[1 / sub[0, 0]]])
        elif len(comp) == 2:
            det = sub[0, 0] * sub[1, 1] - sub[0, 1] * sub[1, 0]
            part = sp.Matrix([[sub[1, 1], -sub[0, 1]], [-sub[1, 0], sub[0, 0]]]) / det
        else:
            part = sub.adjugate(method="berkowitz") / sub.det(method="berkowitz")
        for a, i in enumerate(comp):
            for b, j in enumerate(comp):
                inv[i, j] = part[a, b]
    return inv


def _sum(terms: Any) -> sp.Expr:
    return sp.Add(*[t for t in terms if t != 0])


def metric_parts(g: sp.Matrix, x: Sequence[sp.Symbol]) -> tuple[sp.Matrix, Index3, Index4, Index4]:
    """g⁻¹, Γ^a_bc, ∂_d Γ^a_bc and R^e_bcd = ∂_c Γ^e_db − ∂_d Γ^e_cb + Γ^e_cl Γ^l_db − Γ^e_dl Γ^l_cb
    (docs/conventions.md; paper eq. of the Christoffel symbols and the Riemann tensor) from g alone."""
    n = len(x)
    ginv = block_inverse(g)
    upper = {(i, j): [sp.diff(g[i, j], xk) for xk in x] for i in range(n) for j in range(i, n)}
    dg = [[upper[min(i, j), max(i, j)] for j in range(n)] for i in range(n)]
    ddg: dict[tuple[int, int, int, int], sp.Expr] = {}
    for i in range(n):
        for j in range(i, n):
            for k in range(n):
                for m in range(k, n):
                    ddg[i, j, k, m] = ddg[j, i, k, m] = ddg[i, j, m, k] = ddg[j, i, m, k] = sp.diff(dg[i][j][k], x[m])
    low: Index3 = {}
    for e in range(n):
        for b in range(n):
            for c in range(b, n):
                low[e, b, c] = low[e, c, b] = (dg[e][b][c] + dg[e][c][b] - dg[b][c][e]) / 2
    Gd: Index3 = {}
    for a in range(n):
        for b in range(n):
            for c in range(b, n):
                Gd[a, b, c] = Gd[a, c, b] = _sum(ginv[a, e] * low[e, b, c] for e in range(n))
    # ∂_d g^ae = −g^ai ∂_d g_ij g^je, symmetric in (a, e)
    dginv: Index3 = {}
    for d in range(n):
        for a in range(n):
            for e in range(a, n):
                val = -_sum(ginv[a, i] * dg[i][j][d] * ginv[j, e] for i in range(n) for j in range(n))
                dginv[a, e, d] = dginv[e, a, d] = val
    dGd: Index4 = {}
    for a in range(n):
        for b in range(n):
            for c in range(b, n):
                for d in range(n):
                    val = _sum(
                        dginv[a, e, d] * low[e, b, c]
                        + ginv[a, e] * (ddg[e, b, c, d] + ddg[e, c, b, d] - ddg[b, c, e, d]) / 2
                        for e in range(n)
                    )
                    dGd[a, b, c, d] = dGd[a, c, b, d] = val
    Ru: Index4 = {}
    for e in range(n):
        for b in range(n):
            for c in range(n):
                Ru[e, b, c, c] = sp.S.Zero
                for d in range(c + 1, n):
                    quad = _sum(Gd[e, c, m] * Gd[m, d, b] - Gd[e, d, m] * Gd[m, c, b] for m in range(n))
                    val = dGd[e, d, b, c] - dGd[e, c, b, d] + quad
                    Ru[e, b, c, d], Ru[e, b, d, c] = val, -val
    return ginv, Gd, dGd, Ru
