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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import combinations_with_replacement, product
from typing import Any

import mpmath
import numpy as np
import sympy as sp

from .geometry import Geometry
from .potential import Metric, Potential
from .probe import evaluate, probe_points, real_finite

DPS = 30
FRACTIONS = (0.3, 0.71)  # where in the domain box the self-test points sit (0.13 apart per coordinate)
MIN_LENGTH = 1e-3  # the shortest length scale the self-test's steps follow
# The speed-drift check's coarse step in units of the time to cross one length scale: the drift is then
# ~(1/40)⁴ relative, far above double rounding and deep in RK4's O(h⁴) regime (halving h cuts it ~16-fold).
STEP_FRACTION = 1 / 40
DRIFT_STEPS = 25  # coarse steps of the speed-drift check (the fine run takes twice as many of half the step)


Jets = Callable[[list[Any], list[Any]], tuple[Any, Any, Any]]


def jet_function(geom: Geometry) -> Jets:
    """``(point, params) ↦`` g_ij, ∂_k g_ij and ∂_k∂_l g_ij there as nested lists of mpf (``dg[i][j][k]``,
    ``ddg[i][j][k][l]``), the derivatives taken and lambdified once: the self-test evaluates it at two points,
    and lambdify and the derivatives are most of its cost."""
    n, x = geom.dim, geom.coords
    args = (*x, *geom.params)
    src = geom.source
    if isinstance(src, Potential):
        # g = I + ∇F ∇Fᵀ: every derivative of g is a product of derivatives of F up to order three.
        idx = [c for order in (1, 2, 3) for c in combinations_with_replacement(range(n), order)]
        fn = sp.lambdify(args, [sp.diff(src.F, *[x[i] for i in c]) for c in idx], "mpmath")
        return lambda point, params: _graph_jets(n, dict(zip(idx, fn(*point, *params), strict=True)))
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    kl = list(combinations_with_replacement(range(n), 2))
    exprs = [src.g[i, j] for i, j in pairs]
    exprs += [sp.diff(src.g[i, j], x[k]) for i, j in pairs for k in range(n)]
    exprs += [sp.diff(src.g[i, j], x[k], x[l]) for i, j in pairs for k, l in kl]
    fn = sp.lambdify(args, exprs, "mpmath")
    return lambda point, params: _general_jets(n, pairs, kl, fn(*point, *params))


def _graph_jets(n: int, vals: dict[tuple[int, ...], Any]) -> tuple[Any, Any, Any]:
    """The jets of g = I + ∇F ∇Fᵀ from F's derivatives ``vals`` (keyed by sorted index tuples)."""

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


def _general_jets(n: int, pairs: list[tuple[int, int]], kl: list[tuple[int, int]], values: Any) -> tuple[Any, Any, Any]:
    """The jets of a metric from its upper triangle's values, first and second derivatives, in that order."""
    it = iter(values)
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


def _curvature(
    geom: Geometry, point: list[float], params: list[float], jets: Jets | None = None
) -> tuple[dict[str, Any], dict[str, Any], Any]:
    """S (and K) at ``point``, for each the sum of the absolute values of the terms it adds up (the size its
    rounding error is relative to: S of a flat metric is 0, its terms are not), and g there; ``jets`` is
    :func:`jet_function` of ``geom`` when the caller evaluates it at several points."""
    n = geom.dim
    jets = jets or jet_function(geom)
    g, dg, ddg = jets([mpmath.mpf(v) for v in point], [mpmath.mpf(v) for v in params])
    gi = mpmath.matrix(g) ** -1
    low = [[[(dg[a][c][b] + dg[a][b][c] - dg[b][c][a]) / 2 for c in range(n)] for b in range(n)] for a in range(n)]
    up = [[[sum(gi[e, a] * low[a][b][c] for a in range(n)) for c in range(n)] for b in range(n)] for e in range(n)]

    def R(a: int, b: int, c: int, d: int) -> tuple[Any, Any]:  # R_abcd, and the sum of its terms' sizes
        second = [ddg[a][d][b][c], ddg[b][c][a][d], -ddg[b][d][a][c], -ddg[a][c][b][d]]
        # g_ef Γ^e_bc = Γ_f,bc: n products instead of n²
        quad = [t for f in range(n) for t in (low[f][b][c] * up[f][a][d], -low[f][b][d] * up[f][a][c])]
        size = sum(abs(t) for t in second) / 2 + sum(abs(t) for t in quad)
        return sum(second) / 2 + sum(quad), size

    # S and its size in one pass, each term's products taken once (summed in the same order as two passes)
    gl = [[gi[i, j] for j in range(n)] for i in range(n)]
    value: Any = 0
    size: Any = 0
    for a, b, c, d in product(range(n), repeat=4):
        if a != b and c != d:
            r, r_size = R(a, b, c, d)
            w = gl[a][c] * gl[b][d]
            value, size = value + w * r, size + abs(w) * r_size
    values, sizes = {"scalar_curvature": value}, {"scalar_curvature": size}
    if n == 2:
        det = mpmath.det(mpmath.matrix(g))
        r, r_size = R(0, 1, 0, 1)
        values["gaussian_curvature"] = r / det
        sizes["gaussian_curvature"] = r_size / abs(det)
    return values, sizes, g


def _real(val: Any) -> float | None:
    z = complex(val)
    return z.real if math.isfinite(z.real) and abs(z.imag) < 1e-30 else None


def curvature_at(geom: Geometry, point: list[float], params: list[float]) -> dict[str, float]:
    """Scalar curvature S (and K for n = 2) at ``point`` by the numeric contraction of the module docstring;
    non-finite or complex values (a point outside the source's domain) are left out."""
    with mpmath.workdps(DPS):
        values, _, _ = _curvature(geom, point, params)
    return {name: v for name, v in ((k, _real(val)) for k, val in values.items()) if v is not None}


def length_scale(source: Potential | Metric, params: list[float], runtime: Sequence[sp.Symbol]) -> float:
    """The source's own length on the probe of its domain: the smaller of rms|∇F| / rms|Hess F| and
    1 / rms|Hess F| (rms|g| / rms|∂g| for a metric), clipped to [MIN_LENGTH, 1]; sin(20x) has about 1/280
    (the radius of its crests), a plane 1."""
    x = source.coords
    subs = dict(zip(runtime, map(sp.Float, params), strict=True))
    if isinstance(source, Potential):
        first = [sp.diff(source.F, xi) for xi in x]
        second = [sp.diff(f, xj) for f in first for xj in x]
    else:
        first = list(source.g)
        second = [sp.diff(e, xi) for e in first for xi in x]
    vals = evaluate([e.xreplace(subs) for e in first + second], x, probe_points(source.domain, x))
    vals = vals[real_finite(vals)].real
    num = float(np.sqrt(np.mean(vals[:, : len(first)] ** 2))) if len(vals) else 0.0
    den = float(np.sqrt(np.mean(vals[:, len(first) :] ** 2))) if len(vals) else 0.0
    if not (den > 0 and np.isfinite(num / den)):
        return 1.0
    # a graph also bends on 1/|Hess F| (its normal curvature where ∇F = 0): a steep sin(20x) has crests of
    # radius 1/(A·400), far below its 1/20, and a step that misses them leaves the drift out of its h^4 range
    bend = 1.0 / den if isinstance(source, Potential) else num / den
    return float(np.clip(min(num / den, bend), MIN_LENGTH, 1.0))


def drift_step(g: Any, ell: float) -> float:
    """The coarse RK4 step of the speed-drift check where the metric is ``g`` (n×n nested lists):
    STEP_FRACTION of the time the start velocity e_0 needs to cross the length ``ell``, its chart speed
    bounded by sqrt(|g_00| / min|eig g|) (a graph's chart speed never exceeds its metric speed, and for any
    g the bound holds at the start)."""
    eig = [abs(e) for e in mpmath.eigsy(mpmath.matrix(g))[0]]
    speed = max(1.0, math.sqrt(float(abs(g[0][0]) / min(eig))))
    return STEP_FRACTION * ell / speed


def _defined_at(geom: Geometry, points: list[list[float]], params: list[float]) -> list[bool]:
    """For each of ``points``, whether the source is finite and real there: F and ∇F for a graph
    (g = I + ∇F ∇Fᵀ can be real where F is not), g for a metric. One lambdify for all the points; a source
    that cannot be evaluated is defined nowhere."""
    src, x = geom.source, geom.coords
    exprs = [src.F, *(sp.diff(src.F, c) for c in x)] if isinstance(src, Potential) else list(src.g)
    subs = dict(zip(geom.params, map(sp.Float, params), strict=True))
    try:
        return [bool(ok) for ok in real_finite(evaluate([e.xreplace(subs) for e in exprs], x, np.array(points)))]
    except (ZeroDivisionError, ValueError, TypeError):
        return [False] * len(points)


@dataclass(frozen=True)
class SelftestCase:
    """One reference row of the self-test, as the C literals it prints: the quantity ``fn``, the point ``x``,
    the 30-digit value ``ref``, ``size`` (the sum of the absolute terms of ``ref``: its round-off floor's
    scale) and ``h`` (the coarse step of the speed-drift check there)."""

    fn: str
    x: tuple[str, ...]
    ref: str
    size: str
    h: str


def selftest_cases(geom: Geometry, param_values: list[float]) -> list[SelftestCase]:
    """The self-test's reference rows at two points of the domain box."""
    box = [geom.source.domain[c.name] for c in geom.coords]
    ell = length_scale(geom.source, param_values, geom.params)
    cases: list[SelftestCase] = []
    points = [[lo + (hi - lo) * ((frac + 0.13 * i) % 1.0) for i, (lo, hi) in enumerate(box)] for frac in FRACTIONS]
    try:
        with mpmath.workdps(DPS):
            jets = jet_function(geom)
    except (ZeroDivisionError, ValueError, TypeError):
        return cases  # the source's derivatives cannot be evaluated: no reference anywhere
    for pt, defined in zip(points, _defined_at(geom, points, param_values), strict=True):
        try:
            with mpmath.workdps(DPS):
                values, sizes, g = _curvature(geom, pt, param_values, jets)
                if not defined:
                    continue  # F or g is not real there (the C says outside): no reference there
                h = drift_step([[mpmath.re(v) for v in row] for row in g], ell)
        except (ZeroDivisionError, ValueError, TypeError):
            continue  # a singular metric or a point the source is undefined at: no reference there
        for name in ("scalar_curvature", "gaussian_curvature"):
            value, size = _real(values.get(name, mpmath.nan)), _real(sizes.get(name, mpmath.nan))
            if value is not None and size is not None:
                x = tuple(repr(v) for v in pt)
                cases.append(SelftestCase(name, x, repr(value), repr(size), repr(h)))
    return cases
