"""The pieces of a batched osculating-jet fit on padded balls of samples (docs/sensing.md): the PCA frame, the
powers and moments of the tangent coordinates, polynomials at the samples, the derivative rows at a point, and
the first-order variance of each sample's residual.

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
    return np.asarray(np.einsum("qbk,qbk->qk", np.swapaxes(C, 1, 2) @ b.pu[:, :A], b.pv[:, :B]))


def grid_of(coef: np.ndarray, degree: int) -> np.ndarray:
    """A jet's coefficient vector [q, p] as a grid [q, D + 1, D + 1] indexed by the exponents (a, b)."""
    a, bb = terms(degree)
    C = np.zeros((coef.shape[0], degree + 1, degree + 1))
    C[:, a, bb] = coef
    return C


FIRST_SECOND = ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
THIRD = ((3, 0), (2, 1), (1, 2), (0, 3))


def derivative_rows(
    degree: int, u0: np.ndarray, v0: np.ndarray, R: float, orders: tuple[tuple[int, int], ...] = FIRST_SECOND
) -> np.ndarray:
    """Rows d [q, n, p] with ∂^(i+j) h/∂u^i ∂v^j = d·c at the scaled point (u0, v0), in the unscaled units of
    the frame, for (i, j) in ``orders`` (default h_u, h_v, h_uu, h_uv, h_vv)."""
    a, b = terms(degree)

    pu0 = u0[:, None] ** np.arange(degree + 1) if np.any(u0) else np.eye(1, degree + 1)
    pv0 = v0[:, None] ** np.arange(degree + 1) if np.any(v0) else np.eye(1, degree + 1)

    def falling(n: np.ndarray, k: int) -> np.ndarray:  # n (n − 1) … (n − k + 1): d^k/du^k of u^n over u^(n−k)
        return np.prod([np.maximum(n - j, 0) for j in range(k)], axis=0) if k else np.ones(len(n))

    def mono(da: int, db: int) -> np.ndarray:
        ea, eb = np.maximum(a - da, 0), np.maximum(b - db, 0)
        return np.asarray(falling(a, da) * falling(b, db) * pu0[:, ea] * pv0[:, eb] / R ** (da + db))

    rows = np.stack([mono(i, j) for i, j in orders], axis=1)
    return np.broadcast_to(rows, (len(u0), *rows.shape[1:]))


def moments(b: Ball, power: int, zpower: int) -> tuple[np.ndarray, np.ndarray]:
    """Σ u^a v^b over each query's valid samples for a, b ≤ power, and Σ w u^a v^b for a, b ≤ zpower."""
    M = b.pu[:, : power + 1] @ np.swapaxes(b.pv[:, : power + 1], 1, 2)
    Z = (b.pu[:, : zpower + 1] * b.w[:, None, :]) @ np.swapaxes(b.pv[:, : zpower + 1], 1, 2)
    return M, Z


def residual_variance(
    b: Ball, coef: np.ndarray, degree: int, sigma_pos: float, sigma_height: float, model: str
) -> np.ndarray:
    """First-order variance of each sample's residual w_i − h(u_i, v_i) [q, k]: the noise δ projected on
    m = e_w − h_u e_u − h_v e_v (the fitted surface's unnormalised normal at the sample). ``ambient``: δ has
    std S on x, y and H on the height, Var = S²(m_x² + m_y²) + H² m_z²; ``surface``: the chart noise moves a
    sample along the surface (no first-order residual), Var = H² m_z²."""
    D = degree
    C = grid_of(coef, D)
    a = np.arange(1, D + 1)
    Cu = C[:, 1:, :] * a[None, :, None] / b.R
    Cv = C[:, :, 1:] * a[None, None, :] / b.R
    gu, gv = poly_at_samples(b, Cu), poly_at_samples(b, Cv)
    m = [b.E[:, c, 2, None] - gu * b.E[:, c, 0, None] - gv * b.E[:, c, 1, None] for c in range(3)]
    V = sigma_height**2 * m[2] ** 2
    if model == "ambient":
        V = V + sigma_pos**2 * (m[0] ** 2 + m[1] ** 2)
    return np.where(b.valid, V, 0.0)
