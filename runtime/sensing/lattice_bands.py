"""The lattice jet's fit on a band of rows (sensing/lattice_jet.py's ``_bands``): each point by the cheapest
filter that gives its window's numbers (docs/sensing.md, "The jet on a run's lattice").

A window is centred, or shifted inwards on one axis, or on both (the lattice's four corners). Centred on
both: the separable filters (lattice_filters.centred_derivatives) and one Gram matrix. Shifted on one axis:
the rows (or agents) of that edge share their window on it, so one correlation along the other axis serves
them all (lattice_filters.shifted_derivatives), with one Gram matrix per offset. The corners: the general
window-by-window fit (lattice_jet.fixed).
"""

from __future__ import annotations

import numpy as np

from .jet import BIAS_STEP, FixedFit
from .lattice_filters import COLUMNS, centred_derivatives, nonfinite_windows, shifted_derivatives
from .lattice_jet import Axis, _diagonal, _quad, curvature, fixed, gram, placement

SWAP = [1, 0, 4, 3, 2]  # ORDERS with the axes' roles swapped: (α, β) → (β, α)
Noise = tuple[float, float, str]


def _fit(d: dict[int, np.ndarray], G: np.ndarray, G2: np.ndarray, D: int, noise: Noise) -> list[np.ndarray]:
    """K, the bias estimate and their variances from the derivatives d [n, 5, 3] of the D and D + 2 fits and
    their Gram matrices (shared [5, 5] or per point [n, 5, 5]), as lattice_jet.fixed forms them."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        (K, g), (K2, g2) = curvature(d[D]), curvature(d[D + BIAS_STEP])
        cov = _diagonal(noise)
        return [K, K - K2, _quad(G, g, cov), _quad(G, g - g2, cov) + _quad(G2 - G, g2, cov)]


def _cross(a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """a × b of two 3-vectors of component rows [3, n]."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _curvature(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """lattice_jet.curvature on component rows: K [n] and ∂K/∂d [5, 3, n] from d [5, 3, n] (contiguous
    components: each product one pass over n numbers, not over strided [n, 5, 3] slices)."""
    ru, rv, ruu, ruv, rvv = d
    W = np.array(_cross(ru, rv))
    w2 = np.sum(W * W, axis=0)
    L, M, N = (np.sum(r * W, axis=0) for r in (ruu, ruv, rvv))
    num = L * N - M * M
    inv2 = 1.0 / w2**2
    K = num * inv2
    h = (N * ruu + L * rvv - 2 * M * ruv) * inv2 - 4 * (num / w2**3) * W
    grad = np.array([_cross(rv, h), _cross(h, ru), (N * inv2) * W, (-2 * M * inv2) * W, (L * inv2) * W])
    return K, grad


def _quad_shared(G: np.ndarray, g: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Σ_mo G_mo g_m·diag(cov)·g_o per point for one Gram matrix G [5, 5] and g [5, 3, n]."""
    Gg = np.tensordot(G, g, axes=(1, 0))  # one matrix product: [5, 3, n]
    Gg *= g
    Gg *= cov[:, None]
    return np.asarray(Gg.reshape(-1, g.shape[-1]).sum(axis=0))


def _fit_centred(d: dict[int, np.ndarray], G: np.ndarray, G2: np.ndarray, D: int, noise: Noise) -> list[np.ndarray]:
    """:func:`_fit` for the centred windows, on component rows d [5, 3, n] and one Gram matrix per degree."""
    cov = _diagonal(noise)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        (K, g), (K2, g2) = _curvature(d[D]), _curvature(d[D + BIAS_STEP])
        return [K, K - K2, _quad_shared(G, g, cov), _quad_shared(G, g - g2, cov) + _quad_shared(G2 - G, g2, cov)]


def _clean(seg: np.ndarray) -> np.ndarray:
    """``seg`` with its non-finite points zeroed (their windows are marked NaN after)."""
    return np.where(np.isfinite(seg), seg, 0.0) if not np.isfinite(seg).all() else seg


def _centred(points: np.ndarray, j0: int, j1: int, halves: tuple[int, int], D: int, noise: Noise) -> list[np.ndarray]:
    """The fit fields [rows, agents a … n − a − 1] of rows j0 … j1 − 1, every window centred, COLUMNS
    agents at a time (a wide lattice's temporaries stay small)."""
    (a, b), ni = halves, points.shape[1]
    ax = (Axis.of(a), Axis.of(b))
    Pd, Qd = ax[0].derivatives(np.zeros(1))[0], ax[1].derivatives(np.zeros(1))[0]
    G, G2 = (gram(Pd[None], Qd[None], deg)[0, 0] for deg in (D, D + BIAS_STEP))
    fields = [np.empty((j1 - j0, ni - 2 * a)) for _ in range(4)]
    for c0 in range(a, ni - a, COLUMNS):
        c1 = min(ni - a, c0 + COLUMNS)
        seg = points[j0 - b : j1 + b, c0 - a : c1 + a]
        bad = nonfinite_windows(seg, 2 * a + 1, 2 * b + 1)
        d = centred_derivatives(_clean(seg), ax[0].values, Pd, ax[1].values, Qd, (D, D + BIAS_STEP))
        for v, f in zip(fields, _fit_centred(d, G, G2, D, noise), strict=True):
            f[bad] = np.nan
            v[:, c0 - a : c1 - a] = f.reshape(j1 - j0, c1 - c0)
    return fields


def _shifted(
    seg: np.ndarray, ax: tuple[Axis, Axis], q: np.ndarray, D: int, noise: Noise, swap: bool
) -> list[np.ndarray]:
    """The fit fields [len(q), centred] of the lines of an edge band: ``seg`` [W_shifted, centred + 2·half,
    3] their shared window rows, ``q`` their offsets on the shifted axis, ``ax`` (centred axis, shifted
    axis). ``swap``: the shifted axis is the agents' (seg transposed), so the derivatives' roles swap back."""
    P, Q = ax
    Pd, Qds = P.derivatives(np.zeros(1))[0], Q.derivatives(q)
    d = shifted_derivatives(_clean(seg), P.values, Pd, Q.values, Qds, (D, D + BIAS_STEP))
    n = len(q) * (seg.shape[1] - P.values.shape[0] + 1)
    d = {k: v.reshape(n, 5, 3)[:, SWAP] if swap else v.reshape(n, 5, 3) for k, v in d.items()}
    G, G2 = (gram(Qds, Pd[None], deg)[:, 0] if swap else gram(Pd[None], Qds, deg)[0] for deg in (D, D + BIAS_STEP))
    per = n // len(q)
    G, G2 = np.repeat(G, per, axis=0), np.repeat(G2, per, axis=0)
    bad = np.repeat(~np.isfinite(seg).all(), n) if not np.isfinite(seg).all() else None
    fit = _fit(d, G, G2, D, noise)
    if bad is not None:  # a bad point in an edge band: the general path knows which windows hold it
        return [np.full((len(q), per), np.nan) for _ in fit]
    return [f.reshape(len(q), per) for f in fit]


def band_fit(points: np.ndarray, r0: int, r1: int, halves: tuple[int, int], D: int, noise: Noise) -> FixedFit:
    """lattice_jet.fixed at every point of rows r0 … r1 − 1 of ``points``, row-major, each window by its
    cheapest filter (module docstring); under the ``surface`` model, the general path for every window."""
    (nj, ni), (a, b) = points.shape[:2], halves
    if noise[2] == "surface":  # the drift of ∇F across a window (lattice_drift) is in the general path alone
        jj, ii = (g.ravel() for g in np.indices((r1 - r0, ni)))
        return fixed(points, jj + r0, ii, halves, (D,), noise)[0]
    ax = (Axis.of(a), Axis.of(b))
    fields = [np.full((r1 - r0, ni), np.nan) for _ in range(4)]
    done = np.zeros((r1 - r0, ni), dtype=bool)
    c0, c1 = max(r0, b), min(r1, nj - b)
    if c1 > c0:  # centred on both axes
        for v, f in zip(fields, _centred(points, c0, c1, halves, D, noise), strict=True):
            v[c0 - r0 : c1 - r0, a : ni - a] = f
        # the agents' edge columns: their windows shift on the agents, centred on the times
        for cols, w0 in ((range(0, a), 0), (range(ni - a, ni), ni - 2 * a - 1)):
            seg = points[c0 - b : c1 + b, w0 : w0 + 2 * a + 1].transpose(1, 0, 2)
            p = placement(np.array(cols), a, ni)[1]
            if np.isfinite(seg).all():
                for v, f in zip(fields, _shifted(seg, (ax[1], ax[0]), p, D, noise, True), strict=True):
                    v[c0 - r0 : c1 - r0, cols.start : cols.stop] = f.T
                done[c0 - r0 : c1 - r0, cols.start : cols.stop] = True
        done[c0 - r0 : c1 - r0, a : ni - a] = True
    for rows, w0 in ((range(r0, min(r1, b)), 0), (range(max(r0, nj - b), r1), nj - 2 * b - 1)):
        if not len(rows):
            continue
        q = placement(np.array(rows), b, nj)[1]
        for k0 in range(a, ni - a, COLUMNS):  # the times' edge rows, centred on the agents, COLUMNS at a time
            k1 = min(ni - a, k0 + COLUMNS)
            seg = points[w0 : w0 + 2 * b + 1, k0 - a : k1 + a]
            if np.isfinite(seg).all():
                for v, f in zip(fields, _shifted(seg, ax, q, D, noise, False), strict=True):
                    v[rows.start - r0 : rows.stop - r0, k0:k1] = f
                done[rows.start - r0 : rows.stop - r0, k0:k1] = True
    jj, ii = np.nonzero(~done)
    if len(jj):  # the corners, and the edge bands that hold a non-finite point
        edge = fixed(points, jj + r0, ii, halves, (D,), noise)[0]
        for v, e in zip(fields, (edge.K, edge.bias, edge.var, edge.var_bias), strict=True):
            v[jj, ii] = e
    K, bias, var, var_bias = (v.ravel() for v in fields)
    return FixedFit(K, bias, var, var_bias, np.full((r1 - r0) * ni, (2 * a + 1) * (2 * b + 1)))
