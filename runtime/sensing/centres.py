"""Jets fitted once per centre and evaluated at many query points: the centre's ball, frame and least-squares
jets of degree D and D + 2, with what the first-order variance needs (G⁻¹ and Σ V_i a_i a_iᵀ), so that each
query costs a few small matrix products instead of a pass over its own ball (docs/sensing.md)."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from . import fit


@dataclass(frozen=True)
class CentreFit:
    """Per centre [c]: the ball's origin, frame E (columns e_u, e_v, e_w) and radius R; the jets' coefficients
    (scaled coordinates) of degree D and D + 2 (``hi``), their inverse Gram matrices, and MV = Σ V_i a_i a_iᵀ
    over the degree-(D + 2) monomials (V_i: the first-order residual variance of sample i)."""

    origin: np.ndarray
    E: np.ndarray
    R: float
    degree: int
    coef: np.ndarray
    coef_hi: np.ndarray
    Ginv: np.ndarray
    Ginv_hi: np.ndarray
    MV: np.ndarray


def _gram(M: np.ndarray, degree: int) -> np.ndarray:
    a, b = fit.terms(degree)
    return M[:, a[:, None] + a[None, :], b[:, None] + b[None, :]]


def _inverse(G: np.ndarray) -> np.ndarray:
    """Batched G⁻¹ after Jacobi scaling; NaN for a singular G (samples on a curve)."""
    s = 1.0 / np.sqrt(np.maximum(np.einsum("qii->qi", G), 1e-300))
    Gs = G * s[:, :, None] * s[:, None, :]
    try:
        inv = np.linalg.inv(Gs)  # a batched LU inverse: 2-3× faster than solving against the identity
    except np.linalg.LinAlgError:
        inv = np.full(G.shape, np.nan)
        for i in range(len(G)):
            with contextlib.suppress(np.linalg.LinAlgError):
                inv[i] = np.linalg.inv(Gs[i])
    return np.asarray(inv * s[:, :, None] * s[:, None, :])


def fit_centres(
    pts: np.ndarray,
    valid: np.ndarray,
    origin: np.ndarray,
    R: float,
    degrees: tuple[int, ...],
    noise: tuple[float, float, str],
) -> list[CentreFit]:
    """The jets of each degree D and D + 2 on each centre's ball (neighbours [c, k, 3], ``valid`` [c, k]),
    from one frame and one set of moments. The residual variances V_i take the gradient of the lowest jet."""
    top = max(degrees) + 2
    b = fit.ball(pts, valid, origin, R, 2 * top)
    M, Z = fit.moments(b, 2 * top, top)
    r = {}
    coefs = {}
    for D in sorted({*degrees, *(d + 2 for d in degrees)}):
        a, bb = fit.terms(D)
        Ginv = _inverse(_gram(M, D))
        r[D] = Ginv
        coefs[D] = np.einsum("cij,cj->ci", Ginv, Z[:, a, bb])
    low = min(degrees)  # the least noisy gradient: at high noise, a noisy m_i would inflate V_i
    V = fit.residual_variance(b, coefs[low], low, *noise)
    MVg = (b.pu * V[:, None, :]) @ np.swapaxes(b.pv, 1, 2)
    return [CentreFit(origin, b.E, R, D, coefs[D], coefs[D + 2], r[D], r[D + 2], _gram(MVg, D + 2)) for D in degrees]


def _surface_uv(
    cf: CentreFit, c: np.ndarray, local: np.ndarray, chart: bool, steps: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """The scaled (u, v) of each query in its centre's frame: the projection of a 3-D query on the tangent
    plane, or for a chart query the fitted surface point with the query's (x, y) (Newton on the chart
    residual (origin + R(u e_u + v e_v) + h e_w)_xy − q)."""
    if not chart:
        return local[:, 0] / cf.R, local[:, 1] / cf.R
    E, coef, target = cf.E[c], cf.coef[c], local
    eu, ev, ew = E[:, :2, 0], E[:, :2, 1], E[:, :2, 2]
    u0, v0 = np.moveaxis(np.linalg.solve(cf.R * E[:, :2, :2], target[..., None])[..., 0], 1, 0)
    a, bb = fit.terms(cf.degree)
    for _ in range(steps):
        h = np.einsum("qp,qp->q", u0[:, None] ** a * v0[:, None] ** bb, coef)
        rows = fit.derivative_rows(cf.degree, u0, v0, cf.R)
        hu, hv = (np.einsum("qp,qp->q", rows[:, j], coef) * cf.R for j in (0, 1))
        f = cf.R * (u0[:, None] * eu + v0[:, None] * ev) + h[:, None] * ew - target
        jac = np.stack([cf.R * eu + hu[:, None] * ew, cf.R * ev + hv[:, None] * ew], axis=2)
        step = np.linalg.solve(jac, -f[..., None])[..., 0]
        u0, v0 = u0 + step[:, 0], v0 + step[:, 1]
    return u0, v0


def _k_and_t(
    coef: np.ndarray, Ginv: np.ndarray, degree: int, u0: np.ndarray, v0: np.ndarray, R: float
) -> tuple[np.ndarray, np.ndarray]:
    """K = (h_uu h_vv − h_uv²)/(1 + h_u² + h_v²)² at (u0, v0) and t = G⁻¹∇K, so that ∂K/∂w_i = t·a_i."""
    d = fit.derivative_rows(degree, u0, v0, R)
    hu, hv, huu, huv, hvv = np.einsum("qjp,qp->jq", d, coef)
    W = 1.0 + hu**2 + hv**2
    K = (huu * hvv - huv**2) / W**2
    dK = np.stack([-4 * K * hu / W, -4 * K * hv / W, hvv / W**2, -2 * huv / W**2, huu / W**2], axis=1)
    return K, np.einsum("qij,qj->qi", Ginv, np.einsum("qj,qjp->qp", dK, d))


def _k_only(coef: np.ndarray, degree: int, u0: np.ndarray, v0: np.ndarray, R: float) -> np.ndarray:
    """K = (h_uu h_vv − h_uv²)/(1 + h_u² + h_v²)² at (u0, v0)."""
    hu, hv, huu, huv, hvv = np.einsum("qjp,qp->jq", fit.derivative_rows(degree, u0, v0, R), coef)
    return np.asarray((huu * hvv - huv**2) / (1.0 + hu**2 + hv**2) ** 2)


def evaluate(
    cf: CentreFit, c: np.ndarray, at: np.ndarray, chart: bool, noise: tuple[float, float, str], variance: bool = True
) -> tuple[np.ndarray, ...]:
    """K, the bias estimate K_D − K_{D+2}, Var K_D and Var(K_D − K_{D+2}) at the queries ``at`` [q, 3] (or
    [q, 2] chart points, exact), query j on centre ``c[j]``; Var K_D includes the measured query's own
    displacement (:func:`_displacement_variance`). ``variance=False``: K and the bias estimate alone (the
    variances NaN), without the gathered [q, p, p] matrices the variances need."""
    local = at - cf.origin[c, :2] if chart else np.einsum("qi,qij->qj", at - cf.origin[c], cf.E[c])
    u0, v0 = _surface_uv(cf, c, local, chart)
    if not variance:
        K = _k_only(cf.coef[c], cf.degree, u0, v0, cf.R)
        nan = np.full(len(c), np.nan)
        return K, K - _k_only(cf.coef_hi[c], cf.degree + 2, u0, v0, cf.R), nan, nan
    K, t = _k_and_t(cf.coef[c], cf.Ginv[c], cf.degree, u0, v0, cf.R)
    K_hi, t_hi = _k_and_t(cf.coef_hi[c], cf.Ginv_hi[c], cf.degree + 2, u0, v0, cf.R)
    MV = cf.MV[c]
    p = t.shape[1]
    var = np.einsum("qi,qij,qj->q", t, MV[:, :p, :p], t)
    diff = -t_hi
    diff[:, :p] += t
    var_bias = np.einsum("qi,qij,qj->q", diff, MV, diff)
    if not chart:
        var = var + _displacement_variance(cf, c, u0, v0, noise)
    return K, K - K_hi, var, var_bias


def _displacement_variance(
    cf: CentreFit, c: np.ndarray, u0: np.ndarray, v0: np.ndarray, noise: tuple[float, float, str]
) -> np.ndarray:
    """|∇K|²-weighted variance of where a measured query point sits along the surface: K is read at the
    measured point, the truth at the true one, so the point's own tangential noise adds K_u²s_u² + K_v²s_v²
    (K_u to leading order, (h_uuu h_vv + h_uu h_uvv − 2 h_uv h_uuv)/W²). The
    only first-order error of on-surface (chart) noise with an exact height."""
    # the jet of degree D when it has third derivatives (less noisy), else the one of degree D + 2
    coef, D = (cf.coef[c], cf.degree) if cf.degree >= 3 else (cf.coef_hi[c], cf.degree + 2)
    h = np.einsum("qjp,qp->jq", fit.derivative_rows(D, u0, v0, cf.R), coef)
    t = np.einsum("qjp,qp->jq", fit.derivative_rows(D, u0, v0, cf.R, fit.THIRD), coef)
    _, _, huu, huv, hvv = h
    W2 = (1.0 + h[0] ** 2 + h[1] ** 2) ** 2
    Ku = (t[0] * hvv + huu * t[2] - 2 * huv * t[1]) / W2
    Kv = (t[1] * hvv + huu * t[3] - 2 * huv * t[2]) / W2
    S, H, model = noise
    E = cf.E[c]
    out = np.zeros(len(c))
    for Kd, e in ((Ku, E[:, :, 0]), (Kv, E[:, :, 1])):
        if model == "surface":  # a chart step (δx, δy) moves the point by (δx, δy, ∇F·δ), ∇F = −n_xy / n_z
            grad = -E[:, :2, 2] / E[:, 2:3, 2]
            s2 = S**2 * np.sum((e[:, :2] + grad * e[:, 2:3]) ** 2, axis=1) + H**2 * e[:, 2] ** 2
        else:
            s2 = S**2 * (e[:, 0] ** 2 + e[:, 1] ** 2) + H**2 * e[:, 2] ** 2
        out += Kd**2 * s2
    return out
