"""``jet`` on a run's lattice: K from local polynomials in the lattice's own parameters (docs/sensing.md, "The
jet on a run's lattice").

A run's measured points form a lattice points[j, i] (communication time j, agent i) whose parameters every
agent knows exactly. Each coordinate x, y and height is fitted, over a rectangular window of the lattice
around each point, by a polynomial of total degree D in the window's scaled indices (u, v) ∈ [−1, 1]². On a
window the basis is a product of discrete orthonormal polynomials per axis, so the least-squares coefficients
are plain correlations, nested in D (the D + 2 fit for the bias shares the D fit's), and the covariance of
every derivative estimate is an inner product of basis values. Windows are shifted, never clipped, at the
lattice's edges. A pure function of the measured arrays and the declared noise.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .jet import BIAS_STEP, DEGREES, FixedFit, JetEstimate, estimate
from .lattice_choice import Plan, _check, _relative, choose, halves_of, plan, probes, spacings  # noqa: F401 (re-exported)
from .lattice_drift import drift

TOP = max(DEGREES) + BIAS_STEP  # the highest degree any candidate fits (its bias jet)
MIN_HALF = (TOP + 1) // 2  # the least window half-width that holds TOP + 1 points per axis
# (α, β): ∂^α/∂u^α ∂^β/∂v^β of the derivatives K needs: r_u, r_v, r_uu, r_uv, r_vv
ORDERS = ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
WINDOW_VALUES = 2**21  # window values gathered per batch of probes (16 MB)
BAND_POINTS = 2**18  # lattice points per band of rows (the edge bands' last bits depend on it; the centred
# windows' filters read 2·half_times rows more than they fill: a band of a few rows would mostly re-read)


@dataclass(frozen=True)
class Axis:
    """The discrete orthonormal polynomials P_0 … P_TOP on the 2·half + 1 points u = k / half of one window
    axis: their values there [W, TOP + 1] and their monomial coefficients [TOP + 1 (power), TOP + 1]."""

    half: int
    values: np.ndarray
    coef: np.ndarray

    @classmethod
    def of(cls, half: int) -> Axis:
        """The basis of a window of half-width ``half`` (Gram–Schmidt of 1, u, u², … by QR: nested in degree)."""
        u = np.arange(-half, half + 1) / half
        q, r = np.linalg.qr(np.vander(u, TOP + 1, increasing=True))
        return cls(half, q, np.linalg.inv(r))

    def derivatives(self, offset: np.ndarray) -> np.ndarray:
        """P_k^{(α)} at the scaled offsets [n] of the points from the window's centre: [n, 3 (α = 0, 1, 2), k]."""
        powers = np.arange(TOP + 1)
        out = np.empty((len(offset), 3, TOP + 1))
        for alpha in range(3):
            # d^α u^m / du^α = m (m−1) … (m−α+1) u^{m−α}
            falling = np.prod([powers - t for t in range(alpha)], axis=0) if alpha else np.ones(TOP + 1)
            mono = falling * np.where(powers >= alpha, offset[:, None] ** np.maximum(powers - alpha, 0), 0.0)
            out[:, alpha] = mono @ self.coef
        return out


def placement(index: np.ndarray, half: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The first lattice index of each point's window on an axis of n points (centred, shifted inwards at the
    edges) and the point's scaled offset from the window's centre."""
    start = np.clip(index - half, 0, n - 2 * half - 1)
    return start, (index - start - half) / half


def coefficients(points: np.ndarray, jj: np.ndarray, ii: np.ndarray, ax: tuple[Axis, Axis]) -> np.ndarray:
    """The coefficients c_kl [n, 3, TOP + 1, TOP + 1] of every coordinate on the window of each point (j, i):
    Σ P_k(u) Q_l(v) r over the window. On every window placement of a band of rows, one axis after the
    other (agents, then times), when the points use most of them (a band of the lattice); else window by
    window (probes)."""
    a, b = ax[0].half, ax[1].half
    j0, _ = placement(jj, b, points.shape[0])
    i0, _ = placement(ii, a, points.shape[1])
    (rows, jw), (cols, iw) = np.unique(j0, return_inverse=True), np.unique(i0, return_inverse=True)
    if len(rows) * len(cols) <= len(jj):
        span = points[rows[0] : rows[-1] + 2 * b + 1]
        win = np.lib.stride_tricks.sliding_window_view(span, 2 * a + 1, axis=1)  # [r, every start, 3, W]: a view
        # the windows gathered a chunk of columns at a time: the gathered copy of them all was most of a run's
        # jet memory, and each window's product is the same one matrix product whatever the chunk
        step = max(1, WINDOW_VALUES // win[:, :1].size)
        along = np.concatenate([win[:, cols[c : c + step]] @ ax[0].values for c in range(0, len(cols), step)], axis=1)
        tall = np.lib.stride_tricks.sliding_window_view(along, 2 * b + 1, axis=0)  # [r', c, 3, k, W]
        return np.asarray((tall[rows - rows[0]] @ ax[1].values)[jw, iw])
    windows = np.lib.stride_tricks.sliding_window_view(points, (2 * b + 1, 2 * a + 1), axis=(0, 1))
    out = np.empty((len(jj), 3, TOP + 1, TOP + 1))
    step = max(1, WINDOW_VALUES // windows[0, 0].size)
    for s in range(0, len(jj), step):
        sl = slice(s, s + step)
        along = windows[j0[sl], i0[sl]] @ ax[0].values  # [n, 3, Wb, k]
        out[sl] = np.swapaxes(along, 2, 3) @ ax[1].values
    return out


def triangle(D: int) -> np.ndarray:
    """The mask [TOP + 1, TOP + 1] of the terms P_k Q_l of total degree k + l ≤ D."""
    k = np.arange(TOP + 1)
    return np.asarray(k[:, None] + k[None, :] <= D, dtype=float)


def derivatives(C: np.ndarray, P: np.ndarray, Q: np.ndarray, D: int) -> np.ndarray:
    """r_u, r_v, r_uu, r_uv, r_vv [n, 5, 3] of the degree-D fit, from the coefficients C [n, 3, k, l] and the
    basis derivatives P, Q ([n, 3 (order), k]) at the points: P_α^T C Q_β per coordinate."""
    CQ = (C * triangle(D)) @ np.swapaxes(Q, 1, 2)[:, None]  # [n, 3, k, β]
    every = P[:, None] @ CQ  # [n, 3 (coordinate), α, β]
    return np.stack([every[:, :, al, be] for al, be in ORDERS], axis=1)


def gram(P: np.ndarray, Q: np.ndarray, D: int) -> np.ndarray:
    """The inner products [p, q, 5, 5] of the five derivative filters of ORDERS of the degree-D fit with each
    other, for each class of offsets (P [p, 3, k] along the agents, Q [q, 3, l] along the times): their
    covariance per coordinate under unit noise (the basis is orthonormal; the D + 2 fit's filters with the
    D fit's share the D fit's terms)."""
    Pm = P[:, [al for al, _ in ORDERS]]  # [p, 5, k]
    Qm = Q[:, [be for _, be in ORDERS]]
    PP = Pm[:, :, None, :] * Pm[:, None, :, :]  # [p, 5, 5, k]
    QQ = Qm[:, :, None, :] * Qm[:, None, :, :]
    QT = QQ @ triangle(D).T  # [q, 5, 5, k]: Σ_l over the terms k + l ≤ D
    return np.asarray(np.einsum("amok,bmok->abmo", PP, QT))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of rows of 3-vectors (np.cross's axis handling costs more than the product at these sizes)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )


def curvature(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K = (LN − M²)/(EG − F²) of the parametric surface from its derivatives d [n, 5, 3], and ∂K/∂d [n, 5, 3]."""
    ru, rv, ruu, ruv, rvv = (d[:, m] for m in range(5))
    W = _cross(ru, rv)  # the unnormalised normal: L' = r_uu·W etc., K = (L'N' − M'²)/|W|⁴
    w2 = np.einsum("nc,nc->n", W, W)
    L, M, N = (np.einsum("nc,nc->n", r, W) for r in (ruu, ruv, rvv))
    num = L * N - M * M
    K = num / w2**2
    g = (N[:, None] * ruu + L[:, None] * rvv - 2 * M[:, None] * ruv) / w2[:, None] ** 2
    h = g - 4 * (num / w2**3)[:, None] * W
    grad = np.stack(
        [
            _cross(rv, h),
            _cross(h, ru),
            (N / w2**2)[:, None] * W,
            (-2 * M / w2**2)[:, None] * W,
            (L / w2**2)[:, None] * W,
        ],
        axis=1,
    )
    return K, grad


def _quad(G: np.ndarray, g: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Σ_mo G_mo g_m·cov·g_o per point: the variance of a linear function g of the derivative estimates;
    ``cov`` [n, 3, 3], or [3] for a diagonal shared by every point."""
    Gg = G @ g  # [n, 5, 3]
    weighted = Gg * cov if cov.ndim == 1 else Gg @ cov
    return np.asarray(np.sum(g * weighted, axis=(1, 2)))


def _diagonal(noise: tuple[float, float, str]) -> np.ndarray:
    """The ambient model's noise covariance, its diagonal (S², S², H²)."""
    S, H, _ = noise
    return np.array([S * S, S * S, H * H])


def noise_covariance(d: np.ndarray, noise: tuple[float, float, str]) -> np.ndarray:
    """The 3 × 3 covariance [n, 3, 3] of one measured point's noise: diag(S², S², H²) for ``ambient``; for
    ``surface`` the height read at the perturbed chart point moves with it by ∇F, ∇F from the fitted r_u, r_v."""
    S, H, model = noise
    cov = np.zeros((len(d), 3, 3))
    cov[:, [0, 1, 2], [0, 1, 2]] = (S * S, S * S, H * H)
    if model == "surface":
        (xu, yu, hu), (xv, yv, hv) = d[:, 0].T, d[:, 1].T
        det = xu * yv - yu * xv  # ∇F from h_u = F_x x_u + F_y y_u, h_v likewise (Cramer: a fold gives NaN)
        grad = np.stack([(hu * yv - hv * yu) / det, (xu * hv - xv * hu) / det], axis=1)
        cov[:, 2, :2] = cov[:, :2, 2] = S * S * grad
        cov[:, 2, 2] += S * S * np.einsum("nc,nc->n", grad, grad)
    return cov


def fixed(
    points: np.ndarray,
    jj: np.ndarray,
    ii: np.ndarray,
    halves: tuple[int, int],
    degrees: tuple[int, ...],
    noise: tuple[float, float, str],
) -> list[FixedFit]:
    """K, the signed bias estimate K_D − K_{D+2} and their variances at the points (j, i) for each degree of
    ``degrees`` on windows of half-widths (agents, times) ``halves``; ``noise`` (S, H, model) already holds
    the round-off floor. NaN where a window holds a NaN point."""
    ax = (Axis.of(halves[0]), Axis.of(halves[1]))
    C = coefficients(points, jj, ii, ax)
    # the points fall in few classes of offsets per axis (0 inside, ±1 … ±half/half at the edges)
    p, pc = np.unique(placement(ii, halves[0], points.shape[1])[1], return_inverse=True)
    q, qc = np.unique(placement(jj, halves[1], points.shape[0])[1], return_inverse=True)
    Pc, Qc = ax[0].derivatives(p), ax[1].derivatives(q)
    P, Q = Pc[pc], Qc[qc]
    n = np.full(len(jj), (2 * halves[0] + 1) * (2 * halves[1] + 1))
    out = []
    jets: dict[int, tuple[np.ndarray, ...]] = {}  # degree: K, ∂K/∂d, the Gram matrices, the derivatives

    def jet(D: int) -> tuple[np.ndarray, ...]:
        if D not in jets:  # D + 2 of one degree is D of another: fitted once
            d = derivatives(C, P, Q, D)
            jets[D] = (*curvature(d), gram(Pc, Qc, D)[pc, qc], d)
        return jets[D]

    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for D in degrees:
            (K, g, G, d), (K2, g2, G2, _) = jet(D), jet(D + BIAS_STEP)
            cov = noise_covariance(d, noise) if noise[2] == "surface" else _diagonal(noise)
            var = _quad(G, g, cov)
            # Cov(d_D, d_{D+2}) = G_D (the D + 2 fit holds the D fit's terms), so Var(K_D − K_{D+2}) splits in two
            var_bias = _quad(G, g - g2, cov) + _quad(G2 - G, g2, cov)
            if noise[2] == "surface":  # the height's noise moves with ∇F across the window (lattice_drift)
                more = drift(ax, (p, q), (pc, qc), (Pc, Qc), d, D, (g, g2), noise[0])
                var, var_bias = var + more[0], var_bias + more[1]
            out.append(FixedFit(K, K - K2, var, var_bias, n))
    return out


def _bands(
    points: np.ndarray, halves: tuple[int, int], D: int, noise: tuple[float, float, str], threads: int = 1
) -> Iterator[tuple[int, FixedFit]]:
    """:func:`fixed` at every lattice point, band of rows by band of rows, in order: (the band's first row, its
    fit flattened row-major). The bands do not depend on who reads them or on ``threads`` (bands computed at
    once: NumPy releases the GIL in their array work), so every reader gets the one-shot call's numbers."""
    nj, ni = points.shape[:2]
    per = max(1, BAND_POINTS // ni)

    from .lattice_bands import band_fit  # the separable filters (it builds on this module's parts)

    def band(r0: int) -> tuple[int, FixedFit]:
        return r0, band_fit(points, r0, min(nj, r0 + per), halves, D, noise)

    starts = range(0, nj, per)
    if threads <= 1 or len(starts) == 1:
        yield from map(band, starts)
        return
    pool = ThreadPoolExecutor(max_workers=min(threads, len(starts)))
    try:
        yield from pool.map(band, starts)
    finally:  # a reader that stops early cancels the bands not started yet
        pool.shutdown(wait=True, cancel_futures=True)


@dataclass(frozen=True)
class LatticeFit:
    """The lattice jet's parts at every lattice point (each [times, agents]: K, the signed bias estimate
    K_D − K_{D+2}, their variances, the window's points) and the radius R and degree D they were fitted at
    (NaN and 0 when the lattice is too small for any window)."""

    fit: FixedFit
    radius: float
    degree: int


def _nowhere(shape: tuple[int, ...], R: float | None, D: int | None) -> LatticeFit:
    """The fit of a lattice too small for any window: NaN everywhere."""
    nan = np.full(shape, np.nan)
    return LatticeFit(FixedFit(nan, nan, nan, nan, np.zeros(shape, dtype=int)), float(R or np.nan), int(D or 0))


def lattice_fit(
    points: np.ndarray,
    sigma_pos: float,
    sigma_height: float | None = None,
    radius: float | None = None,
    degree: int | None = None,
    model: str = "ambient",
    exact: bool = False,
) -> LatticeFit:
    """:func:`lattice_jet`'s parts before the error bar is formed (its arguments; ``exact`` as
    :func:`choose`'s); ``design`` reads the signed bias of noise-free lattices here."""
    points = np.asarray(points, dtype=float)
    pl = plan(points, sigma_pos, sigma_height, radius, degree, model, exact)
    R, D, shape = pl.radius, pl.degree, points.shape[:2]
    if pl.halves is None or D is None or R is None:
        return _nowhere(shape, R, D)
    parts = [f for _, f in _bands(points, pl.halves, D, pl.noise)]
    f = FixedFit(*(np.concatenate([getattr(f, k) for f in parts]) for k in ("K", "bias", "var", "var_bias", "n")))
    return LatticeFit(FixedFit(*(np.reshape(v, shape) for v in (f.K, f.bias, f.var, f.var_bias, f.n))), R, D)


def lattice_jet_rows(
    points: np.ndarray,
    sigma_pos: float,
    sigma_height: float | None = None,
    radius: float | None = None,
    degree: int | None = None,
    model: str = "ambient",
    threads: int = 1,
) -> Iterator[tuple[slice, JetEstimate]]:
    """:func:`lattice_jet` band of rows by band of rows: (the rows, their estimate, each field [rows, agents]),
    the window and degree chosen once for the whole lattice, so that the bands are the one-shot call's
    numbers bit for bit while only a band's work is held (a run's jet writes K and E into its outputs);
    ``threads`` bands are filtered at once (the numbers do not depend on it)."""
    points = np.asarray(points, dtype=float)
    pl = plan(points, sigma_pos, sigma_height, radius, degree, model)
    R, D, (nj, ni) = pl.radius, pl.degree, points.shape[:2]
    if pl.halves is None or D is None or R is None:
        lf = _nowhere((nj, ni), R, D)
        yield slice(0, nj), estimate(lf.fit, lf.radius, lf.degree)
        return
    for r0, f in _bands(points, pl.halves, D, pl.noise, threads):
        rows = len(f.K) // ni
        shaped = FixedFit(*(np.reshape(v, (rows, ni)) for v in (f.K, f.bias, f.var, f.var_bias, f.n)))
        yield slice(r0, r0 + rows), estimate(shaped, R, D)


def lattice_jet(
    points: np.ndarray,
    sigma_pos: float,
    sigma_height: float | None = None,
    radius: float | None = None,
    degree: int | None = None,
    model: str = "ambient",
) -> JetEstimate:
    """K with its error bar E = √(bias² + std²) at every point of a run's measured lattice ``points``
    [times, agents, 3] (x, y, height), each field shaped [times, agents]: the lattice jet (module docstring).
    The noise: std ``sigma_pos`` on x and y, ``sigma_height`` (default sigma_pos) on the height, ``model`` as
    jet_curvature's. The window's radius R (chart units; half-widths R / spacing per axis) and the degree D
    are chosen from the noise (:func:`choose`) unless given; bias² is jet.bias_squared's. NaN where a window
    holds a NaN point, and everywhere on a lattice narrower than 2·MIN_HALF + 1 points. Raises InputError on
    unusable input."""
    lf = lattice_fit(points, sigma_pos, sigma_height, radius, degree, model)
    return estimate(lf.fit, lf.radius, lf.degree)
