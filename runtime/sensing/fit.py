"""Batched osculating-jet fits on padded balls of samples (docs/sensing.md): the PCA frame, the moments of the
sample cloud, the least-squares jets of degree D and D + 2, K at the point, and its first-order variance.

Every array here has a leading query axis ``q`` and, per query, ``k`` padded neighbour slots (``valid`` marks
the real ones); all work is batched matrix products over that axis, no Python loop over points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EPS = np.finfo(float).eps


def terms(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """The exponents (a, b) of the monomials u^a v^b with a + b ≤ degree, lowest degree first."""
    pairs = [(a, n - a) for n in range(degree + 1) for a in range(n, -1, -1)]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def n_terms(degree: int) -> int:
    """(D + 1)(D + 2)/2: the coefficients of a degree-D jet, the fewest samples that determine it."""
    return (degree + 1) * (degree + 2) // 2


@dataclass(frozen=True)
class Ball:
    """One chunk of queries and their neighbours in the local frame: the powers of the scaled tangent
    coordinates ``pu``, ``pv`` [q, P, k] (``pu[:, 0]`` is 1 on real samples, 0 on padding), heights ``w``
    [q, k] (0 on padding), ``valid`` [q, k], the frame ``E`` [q, 3, 3] (columns e_u, e_v, e_w) and the radius
    ``R`` that scales u and v."""

    pu: np.ndarray
    pv: np.ndarray
    w: np.ndarray
    valid: np.ndarray
    E: np.ndarray
    R: float


def local_frame(d: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The PCA frame of each query's samples ``d`` [q, k, 3] (0 on padding): eigenvectors of their covariance,
    largest first, the normal e_w (smallest) turned to point up (+z), right-handed."""
    n = np.maximum(valid.sum(axis=1), 1)[:, None]
    c = d.sum(axis=1) / n
    cov = np.swapaxes(d, 1, 2) @ d / n[..., None] - c[:, :, None] * c[:, None, :]
    _, vec = np.linalg.eigh(cov)
    E = vec[:, :, ::-1].copy()  # e_u, e_v, e_w
    E[:, :, 2] *= np.where(E[:, 2, 2] < 0, -1.0, 1.0)[:, None]
    E[:, :, 1] = np.cross(E[:, :, 2], E[:, :, 0])
    return E


def _powers(x: np.ndarray, first: np.ndarray, power: int) -> np.ndarray:
    out = np.empty((x.shape[0], power + 1, x.shape[1]))
    out[:, 0] = first
    out[:, 1] = x
    for j in range(2, power + 1):
        np.multiply(out[:, j - 1], x, out=out[:, j])
    return out


def ball(points: np.ndarray, valid: np.ndarray, origin: np.ndarray, R: float, power: int) -> Ball:
    """Neighbours [q, k, 3] (anything where not ``valid``) in the PCA frame about ``origin`` [q, 3], tangent
    coordinates scaled by R (so the monomials stay O(1)) and raised to the powers 0..power."""
    d = np.where(valid[..., None], points - origin[:, None, :], 0.0)
    E = local_frame(d, valid)
    loc = d @ E
    u, v = loc[..., 0] / R, loc[..., 1] / R
    return Ball(_powers(u, valid, power), _powers(v, np.ones(1), power), loc[..., 2], valid, E, R)


def poly_at_samples(b: Ball, C: np.ndarray) -> np.ndarray:
    """Σ C[a, b'] u^a v^b' at every sample [q, k], for coefficient grids C [q, A, B]."""
    A, B = C.shape[1:]
    return np.einsum("qbk,qbk->qk", np.swapaxes(C, 1, 2) @ b.pu[:, :A], b.pv[:, :B])


def grid_of(coef: np.ndarray, degree: int) -> np.ndarray:
    """A jet's coefficient vector [q, p] as a grid [q, D + 1, D + 1] indexed by the exponents (a, b)."""
    a, bb = terms(degree)
    C = np.zeros((coef.shape[0], degree + 1, degree + 1))
    C[:, a, bb] = coef
    return C


@dataclass(frozen=True)
class Jet:
    """A degree-D least-squares jet per query: coefficients (scaled coordinates), K at the evaluation point,
    the gradient (h_u, h_v) there, and t = G⁻¹∇K (so ∂K/∂w_i = t·a_i)."""

    degree: int
    coef: np.ndarray
    K: np.ndarray
    grad: np.ndarray
    t: np.ndarray


def solve(G: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Batched G x = r (r [q, p, m]) after Jacobi scaling; a singular system (samples on a curve) gives NaN
    for that query."""
    s = 1.0 / np.sqrt(np.maximum(np.einsum("qii->qi", G), 1e-300))
    Gs = G * s[:, :, None] * s[:, None, :]
    rs = r * s[..., None]
    try:
        x = np.linalg.solve(Gs, rs)
    except np.linalg.LinAlgError:
        x = np.full(r.shape, np.nan)
        for i in range(len(Gs)):
            try:
                x[i] = np.linalg.solve(Gs[i], rs[i])
            except np.linalg.LinAlgError:
                pass
    return x * s[..., None]


def derivative_rows(degree: int, u0: np.ndarray, v0: np.ndarray, R: float) -> np.ndarray:
    """Rows d [q, 5, p] with (h_u, h_v, h_uu, h_uv, h_vv) = d·c at the scaled point (u0, v0), in the
    unscaled units of the frame."""
    a, b = terms(degree)

    pu0 = u0[:, None] ** np.arange(degree + 1) if np.any(u0) else np.eye(1, degree + 1)
    pv0 = v0[:, None] ** np.arange(degree + 1) if np.any(v0) else np.eye(1, degree + 1)

    def falling(n: np.ndarray, k: int) -> np.ndarray:  # n (n − 1) … (n − k + 1): d^k/du^k of u^n over u^(n−k)
        return np.prod([np.maximum(n - j, 0) for j in range(k)], axis=0) if k else np.ones(len(n))

    def mono(da: int, db: int) -> np.ndarray:
        ea, eb = np.maximum(a - da, 0), np.maximum(b - db, 0)
        return falling(a, da) * falling(b, db) * pu0[:, ea] * pv0[:, eb] / R ** (da + db)

    rows = np.stack([mono(1, 0), mono(0, 1), mono(2, 0), mono(1, 1), mono(0, 2)], axis=1)
    return np.broadcast_to(rows, (len(u0), *rows.shape[1:]))


def jet(b: Ball, M: np.ndarray, Z: np.ndarray, degree: int, u0: np.ndarray, v0: np.ndarray) -> Jet:
    """The degree-``degree`` fit from the moment grids M[a, b] = Σ u^a v^b and Z[a, b] = Σ w u^a v^b, with K
    = (h_uu h_vv − h_uv²)/(1 + h_u² + h_v²)² at (u0, v0) and its gradient in the coefficients. One solve
    serves both: the coefficients G⁻¹r and G⁻¹d for the five derivative rows d (G is symmetric)."""
    a, bb = terms(degree)
    G = M[:, a[:, None] + a[None, :], bb[:, None] + bb[None, :]]
    d = derivative_rows(degree, u0, v0, b.R)
    X = solve(G, np.concatenate([Z[:, a, bb][..., None], np.swapaxes(d, 1, 2)], axis=2))
    coef = X[..., 0]
    hu, hv, huu, huv, hvv = np.einsum("qjp,qp->jq", d, coef)
    W = 1.0 + hu**2 + hv**2
    K = (huu * hvv - huv**2) / W**2
    dK = np.stack([-4 * K * hu / W, -4 * K * hv / W, hvv / W**2, -2 * huv / W**2, huu / W**2], axis=1)
    t = np.einsum("qpj,qj->qp", X[..., 1:], dK)
    return Jet(degree, coef, K, np.stack([hu, hv], axis=1), t)


def moments(b: Ball, power: int, zpower: int) -> tuple[np.ndarray, np.ndarray]:
    """Σ u^a v^b over each query's valid samples for a, b ≤ power, and Σ w u^a v^b for a, b ≤ zpower."""
    M = b.pu[:, : power + 1] @ np.swapaxes(b.pv[:, : power + 1], 1, 2)
    Z = (b.pu[:, : zpower + 1] * b.w[:, None, :]) @ np.swapaxes(b.pv[:, : zpower + 1], 1, 2)
    return M, Z


def residual_variance(b: Ball, J: Jet, sigma_pos: float, sigma_height: float, model: str) -> np.ndarray:
    """First-order variance of each sample's residual w_i − h(u_i, v_i) [q, k]: the noise δ projected on
    m = e_w − h_u e_u − h_v e_v (the fitted surface's unnormalised normal at the sample). ``ambient``: δ has
    std S on x, y and H on the height, Var = S²(m_x² + m_y²) + H² m_z²; ``surface``: the chart noise moves a
    sample along the surface (no first-order residual), Var = H² m_z²."""
    D = J.degree
    C = grid_of(J.coef, D)
    a = np.arange(1, D + 1)
    Cu = C[:, 1:, :] * a[None, :, None] / b.R
    Cv = C[:, :, 1:] * a[None, None, :] / b.R
    gu, gv = poly_at_samples(b, Cu), poly_at_samples(b, Cv)
    m = [b.E[:, c, 2, None] - gu * b.E[:, c, 0, None] - gv * b.E[:, c, 1, None] for c in range(3)]
    V = sigma_height**2 * m[2] ** 2
    if model == "ambient":
        V = V + sigma_pos**2 * (m[0] ** 2 + m[1] ** 2)
    return np.where(b.valid, V, 0.0)
