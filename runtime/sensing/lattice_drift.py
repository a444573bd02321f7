"""The on-surface noise's drift across a lattice jet's window (docs/sensing.md, "The jet on a run's lattice").

Under the ``surface`` model a sample's height is read at its perturbed chart point, so its noise is
J_s δ_s with J_s = (I; ∇F_sᵀ): the height's part moves with ∇F at that sample, not at the point the window
is fitted for. Taking ∇F at the point for every sample (lattice_jet.noise_covariance) misses the terms of
∇F_s − ∇F ≈ a Δu_s + b Δv_s (a, b = ∂∇F/∂u, ∂∇F/∂v, Δ the sample's scaled offset from the point); they grow
with the window (the std reads 7 % low at R = 15 spacings inside, 16 % at the edges, on the tests' waves).
Here they are added exactly to first order in the noise: the filters' inner products weighted by Δu, Δv and
their products, per class of offsets. Pure NumPy on the lattice jet's filter parts.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .lattice_jet import Axis

# the weights (power of Δu, power of Δv) of the five weighted inner products the drift needs
WEIGHTS = ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))


def moments(ax: Axis, offsets: np.ndarray) -> np.ndarray:
    """Σ_u P_k(u) P_k'(u) (u − p)^e over one window axis, for each offset p of ``offsets`` [p] and e = 0, 1, 2:
    [p, 3, k, k'] (e = 0 is the identity: the basis is orthonormal)."""
    u = np.arange(-ax.half, ax.half + 1) / ax.half
    V = ax.values
    du = u[None, :] - offsets[:, None]  # [p, W]
    return np.stack([np.einsum("wk,pw,wl->pkl", V, du**e, V) for e in range(3)], axis=1)


def weighted_grams(
    P: np.ndarray, Q: np.ndarray, Mu: np.ndarray, Mv: np.ndarray, masks: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Σ_s w_m(s) w'_o(s) Δu_s^e Δv_s^f [p, q, 5 (WEIGHTS), 5 (m), 5 (o)] per class of offsets, w the derivative
    filters of the fit of triangle mask ``masks[0]`` and w' of ``masks[1]`` (P [p, 5, k] and Q [q, 5, l] the
    basis derivatives at ORDERS, Mu and Mv the axes' :func:`moments`). The masks couple k with l only, so the
    sum splits into an agents' factor per (k, k') and a times' one with the masks inside it."""
    out = []
    for e, f in WEIGHTS:
        # agents: A[p, m, o, k, K] = P_mk P_oK Mu^e_kK
        A = P[:, :, None, :, None] * P[:, None, :, None, :] * Mu[:, e][:, None, None]
        # times: Z[q, m, o, k, K] = Σ_{l L} mask1[k, l] mask2[K, L] Q_ml Q_oL Mv^f_lL
        Y = Q[:, :, None, :, None] * Q[:, None, :, None, :] * Mv[:, f][:, None, None]  # [q, m, o, l, L]
        Z = masks[0] @ Y @ masks[1].T  # [q, m, o, k, K]
        n_p, n_q = len(P), len(Q)
        out.append(np.einsum("pmox,qmox->pqmo", A.reshape(n_p, 5, 5, -1), Z.reshape(n_q, 5, 5, -1)))
    return np.stack(out, axis=2)


def gradients(d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """∇F and its derivatives a = ∂∇F/∂u, b = ∂∇F/∂v [n, 2] at the points from the fitted r_u … r_vv d [n, 5, 3]:
    h_u = ∇F·X_u (X = (x, y)), and with Ĥ_uv = h_uv − ∇F·X_uv = X_uᵀ (Hess F) X_v, (a b) = J⁻¹ Ĥ, J = (X_u X_v)ᵀ."""
    (xu, yu), (xv, yv) = d[:, 0, :2].T, d[:, 1, :2].T
    det = xu * yv - yu * xv  # J⁻¹ by Cramer, as noise_covariance's ∇F: a fold gives NaN, not an error

    def solve(r: np.ndarray, s: np.ndarray) -> np.ndarray:  # J⁻¹ (r, s) for J = ((x_u, y_u), (x_v, y_v))
        return np.stack([(r * yv - s * yu) / det, (xu * s - xv * r) / det], axis=1)

    grad = solve(d[:, 0, 2], d[:, 1, 2])
    second = d[:, 2:, 2] - np.einsum("nmc,nc->nm", d[:, 2:, :2], grad)  # Ĥ_uu, Ĥ_uv, Ĥ_vv
    return grad, solve(second[:, 0], second[:, 1]), solve(second[:, 1], second[:, 2])


def drift_variance(
    grams: dict[tuple[int, int], np.ndarray],
    classes: tuple[np.ndarray, np.ndarray],
    d: np.ndarray,
    terms: Sequence[tuple[int, np.ndarray]],
    S: float,
) -> np.ndarray:
    """The variance [n] the drift of ∇F across the window adds to Σ_i g_i·(the degree-D_i fit's derivatives):
    ``terms`` (D_i, g_i [n, 5, 3]); ``grams`` {(D_i, D_j): :func:`weighted_grams`}, indexed per point by its
    offset ``classes``; ``d`` the fitted derivatives the drift is read from; S the chart noise's std.
    With γ_s = Σ_i Σ_m w_m(s) g_im the sample's weight, the extra is S² Σ_s [2 γ_s3 γ_s·J(aΔu + bΔv) +
    γ_s3² |aΔu + bΔv|²], J = (I; ∇Fᵀ)."""
    grad, a, b = gradients(d)
    Ja = np.concatenate([a, np.einsum("nc,nc->n", grad, a)[:, None]], axis=1)
    Jb = np.concatenate([b, np.einsum("nc,nc->n", grad, b)[:, None]], axis=1)
    aa, ab, bb = (np.einsum("nc,nc->n", x, y) for x, y in ((a, a), (a, b), (b, b)))
    pc, qc = classes
    out = np.zeros(len(d))
    for Di, gi in terms:
        for Dj, gj in terms:
            M = grams[Di, Dj][pc, qc]  # [n, 5 (weights), 5, 5]
            h3 = gi[:, :, 2]  # [n, m]: γ's height part per filter
            ga, gb = np.einsum("noc,nc->no", gj, Ja), np.einsum("noc,nc->no", gj, Jb)
            cross = 2 * (np.einsum("nm,nmo,no->n", h3, M[:, 0], ga) + np.einsum("nm,nmo,no->n", h3, M[:, 1], gb))
            weighted = aa[:, None, None] * M[:, 2] + 2 * ab[:, None, None] * M[:, 3] + bb[:, None, None] * M[:, 4]
            square = np.einsum("nm,nmo,no->n", h3, weighted, gj[:, :, 2])
            out += cross + square
    return S * S * out


def drift(
    ax: tuple[Axis, Axis],
    offsets: tuple[np.ndarray, np.ndarray],
    classes: tuple[np.ndarray, np.ndarray],
    basis: tuple[np.ndarray, np.ndarray],
    d: np.ndarray,
    D: int,
    g: tuple[np.ndarray, np.ndarray],
    S: float,
) -> tuple[np.ndarray, np.ndarray]:
    """What the drift adds to Var K_D and to Var(K_D − K_{D+2}) at the points of one lattice_jet.fixed call:
    its axes, the offsets of its classes per axis and each point's class, the basis derivatives per class
    (Pc [p, 3, k], Qc [q, 3, l]), the degree-D derivatives d, ∂K/∂d of the D and D + 2 fits, S."""
    from .lattice_jet import BIAS_STEP, ORDERS, triangle  # the filter's module calls this one

    P, Q = basis[0][:, [al for al, _ in ORDERS]], basis[1][:, [be for _, be in ORDERS]]
    Mu, Mv = moments(ax[0], offsets[0]), moments(ax[1], offsets[1])
    degrees = (D, D + BIAS_STEP)
    grams = {(Di, Dj): weighted_grams(P, Q, Mu, Mv, (triangle(Di), triangle(Dj))) for Di in degrees for Dj in degrees}
    var = drift_variance(grams, classes, d, [(D, g[0])], S)
    return var, drift_variance(grams, classes, d, [(D, g[0]), (D + BIAS_STEP, -g[1])], S)
