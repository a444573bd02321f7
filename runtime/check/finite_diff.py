"""Geometry from finite differences of F (or of g) alone: the independent numeric path of ``verify``.

Each level differentiates the previous one numerically with a Richardson-
extrapolated central difference, ``D = (4 D(h/2) − D(h)) / 3`` (error O(h⁴)):
F → ∇F → g → ∂g → Γ → ∂Γ → R^e_bcd (the formulas of docs/conventions.md, evaluated in NumPy).
Nothing here reads the symbolic derivation.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
# Step per level: the roundoff of level k grows like eps / h^k, the truncation
# like h^4, so three nested levels at h = 4e-3 keep both near 1e-9 relative.
STEP = 4e-3


def richardson_grad(f: Callable[[Array], Array], X: Array, h: float = STEP) -> Array:
    """∂f/∂x_i for rows ``X`` (count, n): returns (count, *f.shape[1:], n), O(h⁴) accurate."""
    n = X.shape[1]
    cols = []
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        d1 = (f(X + h * e) - f(X - h * e)) / (2 * h)
        d2 = (f(X + h / 2 * e) - f(X - h / 2 * e)) / h
        cols.append((4 * d2 - d1) / 3)
    return np.stack(cols, axis=-1)


def richardson_hessian(F: Callable[[Array], Array], X: Array, h: float = STEP) -> Array:
    """Hess F for rows ``X`` by differencing the Richardson gradient once more: (count, n, n)."""
    H = richardson_grad(lambda Y: richardson_grad(F, Y, h), X, h)
    return (H + np.swapaxes(H, -1, -2)) / 2


def graph_metric(F: Callable[[Array], Array], h: float = STEP) -> Callable[[Array], Array]:
    """g_ij = δ_ij + F_i F_j with ∇F by finite differences of F."""

    def g(X: Array) -> Array:
        dF = richardson_grad(F, X, h)
        return np.eye(X.shape[1]) + dF[:, :, None] * dF[:, None, :]

    return g


def christoffel_from_metric(g: Callable[[Array], Array], h: float = STEP) -> Callable[[Array], Array]:
    """Γ^a_bc = ½ g^ad (∂_c g_db + ∂_b g_dc − ∂_d g_bc) with ∂g by finite differences: (count, n, n, n)."""

    def gamma(X: Array) -> Array:
        G = g(X)
        dG = richardson_grad(g, X, h)  # dG[:, i, j, k] = ∂_k g_ij
        low = 0.5 * (np.einsum("xdbc->xdbc", dG) + np.einsum("xdcb->xdbc", dG) - np.einsum("xbcd->xdbc", dG))
        out: Array = np.einsum("xad,xdbc->xabc", np.linalg.inv(G), low)
        return out

    return gamma


def riemann_from_christoffel(gamma: Callable[[Array], Array], X: Array, h: float = STEP) -> Array:
    """R^e_bcd = ∂_c Γ^e_db − ∂_d Γ^e_cb + Γ^e_cλ Γ^λ_db − Γ^e_dλ Γ^λ_cb: (count, n, n, n, n)."""
    G = gamma(X)
    dG = richardson_grad(gamma, X, h)  # dG[:, e, b, c, k] = ∂_k Γ^e_bc
    term: Array = np.einsum("xedbc->xebcd", dG)  # ∂_c Γ^e_db  at [e, b, c, d]
    term = term - np.einsum("xecbd->xebcd", dG)  # ∂_d Γ^e_cb
    term = term + np.einsum("xecl,xldb->xebcd", G, G) - np.einsum("xedl,xlcb->xebcd", G, G)
    return term


def numeric_geometry(g: Callable[[Array], Array], X: Array, h: float = STEP) -> dict[str, Array]:
    """Metric, Christoffel, Riemann, Ricci, scalar and (n = 2) Gaussian curvature at rows ``X``, flattened as in §3."""
    count, n = X.shape
    gamma = christoffel_from_metric(g, h)
    G = g(X)
    R = riemann_from_christoffel(gamma, X, h)
    ricci = np.einsum("xabad->xbd", R)
    scalar = np.einsum("xbd,xbd->x", np.linalg.inv(G), ricci)
    out = {
        "metric": G.reshape(count, -1),
        "christoffel": gamma(X).reshape(count, -1),
        "riemann": R.reshape(count, -1),
        "ricci": ricci.reshape(count, -1),
        "scalar_curvature": scalar[:, None],
    }
    if n == 2:
        Rl = np.einsum("xae,xebcd->xabcd", G, R)
        out["gaussian_curvature"] = (Rl[:, 0, 1, 0, 1] / np.linalg.det(G))[:, None]
    return out
